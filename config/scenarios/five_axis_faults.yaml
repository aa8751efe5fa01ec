# Five-axis cone-frustum test with axis faults for diagnosis research: the machine of
# five_axis_s1_matched (compensators at the "original setting") develops mechanical
# backlash on X, growing linearly from 0 to 20 um between 5 and 10 s (before X's second
# reversal at 317.9 deg, about 13.2 s; its first, at 68.6 deg, about 3.6 s, has none),
# and one side of the Y twin drive is damaged from 15 s on (screw-nut stiffness of side
# 2 at a third, its guide's Coulomb friction tripled; Y's first reversal, at 350 deg,
# about 10.4 s, is before it, the second, at 134 deg, about 29.3 s, after it). Each fault
# is recorded as a ground-truth event on process/events (docs/five_axis.md, "Faults").
name: five_axis_faults
description: cone frustum, backlash growth on X (ramp) and a damaged twin side on Y (paper C machine)
machine: five_axis
duration: 35.0
dt: 1.0e-4
comm_step: 1.0e-3
process:
  model: cone_frustum
  path: cone_frustum
output:
  period: 1.0e-3
  storage: mcap
axes:
  x: {B_c: 3.3333333333333333e-06}
  y: {B_c1: 2.0e-06, B_c2: 2.0e-06}
  z: {B_c1: 2.0e-06, B_c2: 2.0e-06}
  b: {B_c: 0.0}
  c: {B_c: 0.0}
faults:
  - {type: backlash_growth, t: 5.0, axis: x, b_m: 2.0e-5, ramp: 5.0}        # m, s
  - {type: twin_side_damage, t: 15.0, axis: y, side: 2, K_a: 5.0e+7, f_t: 450.0}   # N/m, N
