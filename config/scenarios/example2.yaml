# Paper A (Konrad & Isermann 1994), Example 2: radial run-out and breakage of tooth 5.
# Model: docs/models.md, part A.
name: example2
description: MAHO MC5 end milling of St 50 with z = 6, radial run-out, tooth 5 breaks at 1.0 s
machine: mc5
namespace: mc5
duration: 1.4                # s [R]
dt: 2.0e-5                   # s (paper: "IUS" [R], use <= 20 us)
output:
  period: 1.0e-3
  storage: mcap
process:
  model: milling
  material: st50
  a_p: 1.0e-3                # m [R]
  kappa_deg: 90.0
  y_W: 0.03
  dy: 1.0e-6
  x_A0: -0.0255
  y_A0: 0.015
  radii: [0.025, 0.025, 0.025, 0.02505, 0.02510, 0.025]   # m [R]: r4, r5 carry the run-out
setpoints:
  spindle_speed:
    - {t: 0.01, rpm: 1200}   # [P], start time [I]
  feed_x:
    - {t: 0.4, velocity: 0.024}    # [I] f_z = 0.2 mm with z = 6
sensors:                     # current measurement of spindle/current and feed/x/current (vector.x)
  profile: default           # config/sensors.yaml: 300 Hz anti-alias, noise, 12-bit ADC [PROP]; noise-free: off
  seed: 1                    # run seed of the sensor noise (channel c uses seed + c)
faults:
  - {type: tooth_breakage, t: 1.0, tooth: 5}   # [P]/[R]
