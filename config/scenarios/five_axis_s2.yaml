# Five-axis ball-bar test of paper C (scenario S2, spec C.10): the same path and machine as
# five_axis_s1 (compensators mis-set), evaluated by the ball bar: L = |P_W|, dL = L - R_TCP
# (spec C.7; `mc-sim plot` draws dL polar against theta at 5 um/div, paper Fig. 10). The
# axes are not loaded by the cut in paper C, so the motion equals S1's.
name: five_axis_s2
description: ball-bar test on the cone-frustum path, compensators mis-set (paper C, S2)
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
