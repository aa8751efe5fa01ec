# Five-axis attribution run (scenario S3, spec C.10): friction and the mis-set backlash
# compensator of S1 on the Y axis only; every other axis without Coulomb friction and
# without compensator offset. Glitches in the TCP path and disturbed tool marks then
# appear only just after the path angles at which Y reverses (spec C.11.4).
name: five_axis_s3_y
description: attribution run, friction and compensator on the Y axis only (paper C, S3)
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
  x: {f_b: 0.0, f_t: 0.0, B_c: 0.0, tau_fc: 0.0}
  z: {f_b1: 0.0, f_b2: 0.0, f_t1: 0.0, f_t2: 0.0, B_c1: 0.0, B_c2: 0.0, tau_fc1: 0.0, tau_fc2: 0.0}
  b: {f: 0.0, B_c: 0.0, tau_fc: 0.0}
  c: {f: 0.0, B_c: 0.0, tau_fc: 0.0}
