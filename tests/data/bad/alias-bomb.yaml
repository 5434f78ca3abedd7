# expect: 3:6: anchor '&a' is not allowed: rule files may not use anchors or aliases
doc: x
lol: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
l0: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
l1: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
l2: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
l3: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
l4: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
l5: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
l6: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
l7: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]
vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg}
params:
  d_min: 0.15 * W
inputs:
  SF1: {range: [20, 4000], unit: mm}
registers: {p: 0}
outputs:
  speed: {range: [-200, 200]}
  steer: {range: [-30 deg, 30 deg]}
states:
  SEARCH: {initial: true, speed: 100, steer: 0}
  DONE: {final: true, speed: 0, steer: 0}
transitions:
  - id: go
    from: SEARCH
    to: DONE
    when: SF1 > d_min + W
    set: {p: SF1}
table: mini
