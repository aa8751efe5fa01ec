# Five-axis cone-frustum test with the compensators at the "original setting" (paper C:
# "no large error"): B_c matched to the lost motion at a reversal, b_m + 2 f_t / K_a per
# screw (spec C.6): X 2 * 250 N / 1.5e8 N/m = 3.333 um; Y and Z 2 * 150 N / 1.5e8 N/m =
# 2 um per screw; the direct-drive B and C have no screw and no backlash: 0. Everything
# else as five_axis_s1. What remains at a reversal is the quadrant glitch of the Coulomb
# friction against the speed loop, which no compensator offset removes (docs/five_axis.md).
name: five_axis_s1_matched
description: cone frustum, backlash compensators matched to the lost motion (paper C, original setting)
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
