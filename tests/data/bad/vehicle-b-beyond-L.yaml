# expect: 3:35: b (rear axle to rear bumper) must be in [0, L)
table: mini
vehicle: {W: 260, L: 480, l: 335, b: 500, theta_max: 30 deg}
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
