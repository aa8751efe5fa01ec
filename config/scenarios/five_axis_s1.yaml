# Five-axis cone-frustum cutting test of paper C (scenario S1, spec C.10): the path of
# config/five_axis/cone_frustum.yaml on the machine of config/machines/five_axis.yaml, whose
# backlash compensators are deliberately mis-set on all axes (B_c = 10 um on X, Y, Z and
# 0.003 deg on B, C, spec C.9), so that every axis reversal leaves a glitch in the TCP
# path, the ball-bar trace and the machined surface's tool marks. 1.1 revolutions
# (34.6 s at 600 mm/min) plus the 0.2 s start ramp.
name: five_axis_s1
description: cone frustum, backlash compensators mis-set on all axes (paper C, S1)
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
