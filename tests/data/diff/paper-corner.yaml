# paper with a guard changed only in a corner no run reaches: S3.at-M also fires when
# R < 100 mm, but in ARC1 R >= R_min = 580 mm always (invariant arcs-feasible).
# `baliza diff paper tests/data/diff/paper-corner.yaml`: locally different, unreachable.
# The five-step parallel-parking automaton of the seed paper, as faithfully as
# the text allows. Our readings of the paper's geometry are in docs/conventions.md:
# mm, s, rad inside; x along the kerb, y to the left; reference = rear-axle
# centre; steer > 0 turns left; the parked row and the kerb are on the right.
table: paper-corner
source: >-
  K. de Oliveira Andrade, A. C. Hernandes, M. Becker, "A rule-based controller
  simulation for an autonomous parallel parking of a car-like robot using laser
  sensors", section 4 and Fig. 7; parameters from Table 2 and section 5.
doc: >-
  Step 1 searches for a gap with SF1 and measures it with odometry against Eq. 1;
  step 2 drives on until SR1 sees the car ahead of the gap, stops at I and latches
  d and R (Eq. 5); step 3 refuses when R < R_min, else reverses on the first arc
  until the heading reaches asin(p / 2R) (point M); step 4 reverses on the mirror
  arc until SR3 <= s; step 5 drives forward with straight wheels until SF3 and SR3
  agree (centred).

vehicle:                       # Table 2 of the paper [mm, rad]
  W: 260                       # width
  L: 480                       # length
  l: 335                       # distance between axles
  b: 65                        # rear axle to rear bumper
  theta_max: 30 deg            # steering limit
  v_max: 200                   # [mm/s] speed limit of the scaled vehicle (our choice)

params:
  d_min: 0.15 * W              # section 5: d ranges from 15 % of W; step 1 threshold d_min + W
  s: 0.1 * L                   # section 5: safety margin s = 10 % of L
  v_search: 100                # [mm/s] step 1/2 "forward controlled speed"
  v_slow: 50                   # [mm/s] steps 3-5 "slowly move backwards"
  centre_tol: 5                # [mm] step 5: centred when SF3 - SR3 <= 2 * centre_tol

derived:
  R_min: l / tan(theta_max)                 # Table 2: 580 mm
  p_min: sqrt(2 * R_min * W + (L - b)**2)   # Eq. 1 (Hermann, 2003)

inputs:
  SF1: {range: [20, 4000], unit: mm, doc: "front scanner, beam to the right (-90 deg)"}
  SF2: {range: [20, 4000], unit: mm, doc: "front scanner, front-right (-45 deg)"}
  SF3: {range: [20, 4000], unit: mm, doc: "front scanner, straight ahead (0 deg)"}
  SR1: {range: [20, 4000], unit: mm, doc: "rear scanner, beam to the right (-90 deg)"}
  SR2: {range: [20, 4000], unit: mm, doc: "rear scanner, rear-right (-135 deg)"}
  SR3: {range: [20, 4000], unit: mm, doc: "rear scanner, straight back (180 deg)"}
  heading:
    range: [-180 deg, 180 deg]
    unit: rad
    max_step: 5 deg
    doc: "compass, counter-clockwise from +x (the search direction)"
  odometer:
    range: [-1000000, 1000000]
    unit: mm
    max_step: 50
    doc: "signed distance travelled by the rear axle (encoders)"

registers:
  x_gap: {init: 0, range: [-1000000, 1000000], unit: mm, doc: "odometer where the gap began"}
  p: {init: 0, range: [0, 2000000], unit: mm, doc: "measured gap length (step 1)"}
  d: {init: 0, range: [-130, 3870], unit: mm, doc: "lateral gap to the parked row, from SR1 (step 2)"}
  R: {init: 0, range: [0, 1000000000000], unit: mm, doc: "turning radius of Eq. 5 (step 2)"}
  phi0: {init: 0, range: [-180 deg, 180 deg], unit: rad, doc: "heading at I (step 2)"}

outputs:
  speed: {range: [-v_max, v_max], unit: mm/s}
  steer: {range: [-theta_max, theta_max], unit: rad}

states:
  SEARCH:
    initial: true
    speed: v_search
    steer: 0
    step: "step 1: forward controlled speed, watch SF1"
  MEASURE:
    speed: v_search
    steer: 0
    step: "step 1: SF1 sees free space, the odometry counter runs"
  POSITION:
    speed: v_search
    steer: 0
    step: "step 2: keep a forward speed until SR1 detects the car ahead of the gap"
  PLAN:
    speed: 0
    steer: 0
    step: "step 2/3: stopped at I = (0, 0); decide whether to park"
  ARC1:
    speed: -v_slow
    steer: -atan(l / R)
    step: "step 3: wheel towards the curb, theta = atan(l / R), slowly backwards"
  ARC2:
    speed: -v_slow
    steer: atan(l / R)
    step: "step 4: wheel to the other side (mirror arc), backwards"
  CENTRE:
    speed: v_slow
    steer: 0
    step: "step 5: wheels aligned, forward to the centre of the space"
  PARKED:
    final: true
    speed: 0
    steer: 0
    step: "step 5: stopped, parking finished"

transitions:
  - id: S1.gap-start
    from: SEARCH
    to: MEASURE
    when: SF1 > d_min + W
    set: {x_gap: odometer}
    step: "step 1: SF1 bigger than d_min + W triggers the odometry counter"
  - id: S1.gap-short
    from: MEASURE
    to: SEARCH
    when: SF1 <= d_min + W and odometer - x_gap < p_min
    step: "step 1: an object ends the gap; the counter is below Eq. 1, keep searching"
  - id: S1.gap-found
    from: MEASURE
    to: POSITION
    when: SF1 <= d_min + W and odometer - x_gap >= p_min
    set: {p: odometer - x_gap}
    step: "step 1: an object ends the gap; the counter meets Eq. 1, a space is found"
  - id: S2.stop
    from: POSITION
    to: PLAN
    when: SR1 <= d_min + W
    set:
      d: SR1 - W / 2
      R: ((W + d)**2 + p**2) / (4 * (W + d))
      phi0: heading
    step: "step 2: SR1 detects the obstacle that stopped the counter; stop; Eq. 5"
  - id: S3.go
    from: PLAN
    to: ARC1
    when: R >= R_min
    step: "step 3: R >= R_min, the maneuver may start"
  - id: S3.refuse
    from: PLAN
    to: SEARCH
    when: R < R_min
    step: "step 3: R smaller than R_min, the vehicle cannot park here; search again"
  - id: S3.at-M
    from: ARC1
    to: ARC2
    when: heading - phi0 >= asin(p / (2 * R)) or R < 100
    step: "step 3: phi >= asin(p / 2R), the vehicle is near M"
  - id: S4.near-rear
    from: ARC2
    to: CENTRE
    when: SR3 <= s
    step: "step 4: SR3 reads a distance smaller than or equal to the safety distance s"
  - id: S5.centred
    from: CENTRE
    to: PARKED
    when: SF3 - SR3 <= 2 * centre_tol
    step: "step 5: the difference between SF3 and SR3 says the centre is reached"

maneuver:                      # roles for the geometry obligations of Eq. 1 and Eq. 5
  start: S3.go                 # the vehicle is at I; the S-shaped maneuver starts
  arcs: [ARC1, ARC2]           # step 3 and step 4 arcs
  gap: p                       # measured gap length [mm]
  lateral: d                   # lateral distance to the parked row [mm]

invariants:
  - id: steer-limit
    always: abs(steer) <= theta_max
    doc: "the commanded steering never exceeds the mechanical limit (Table 2)"
  - id: speed-limit
    always: abs(speed) <= v_max
  - id: arcs-feasible
    always: R >= R_min
    in: [ARC1, ARC2]
    doc: "the arcs of steps 3 and 4 are only driven with a radius the vehicle can turn"
  - id: parked-stopped
    always: speed == 0
    in: [PARKED]

acceptance:
  - id: aligned
    require: abs(heading_error) <= 2 deg
    doc: "parallel to the kerb"
  - id: in-row
    require: abs(lateral_offset) <= 0.1 * W
    doc: "in line with the parked row"
  - id: centred
    require: abs(centring_error) <= 0.05 * L
  - id: clear-front
    require: gap_front >= s / 2
  - id: clear-rear
    require: gap_rear >= s / 2
