# expect: 9:21: params.d_min: 'late' is defined later, at line 10; vehicle constants, params and derived values are evaluated in order and may only use names defined above them
# expect: 19:40: states.DONE.steer: unknown name 'foo'
# expect: 23:9: transitions[0](go).to: unknown state 'DONNE' in 'to' (did you mean 'DONE'?); states: SEARCH, DONE
# expect: 25:14: transitions[0](go).set.p: unknown name 'SF9' (did you mean 'SF1'?)
# expect: 25:19: transitions[0](go).set.d_min: cannot assign to 'd_min': it is a constant (vehicle/param/derived)
table: mini
vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg}
params:
  d_min: 0.15 * W + late
  late: 1
inputs:
  SF1: {range: [20, 4000], unit: mm}
registers: {p: 0}
outputs:
  speed: {range: [-200, 200]}
  steer: {range: [-30 deg, 30 deg]}
states:
  SEARCH: {initial: true, speed: 100, steer: 0}
  DONE: {final: true, speed: 0, steer: foo}
transitions:
  - id: go
    from: SEARCH
    to: DONNE
    when: SF1 > d_min + W
    set: {p: SF9, d_min: 1}
