# Paper A (Konrad & Isermann 1994), Example 1: variable spindle and feed speed, entry
# transient. Model: docs/models.md, part A. Tags: [P] printed, [R] reconstructed,
# [I] inferred, [PROP] proposed.
name: example1
description: MAHO MC5 end milling of St 50 with z = 3; spindle 1200 -> 960 rpm, feed 12 -> 9.6 mm/s
machine: mc5                 # config/machines/mc5.yaml
namespace: mc5
duration: 1.7                # s [P]
dt: 2.0e-5                   # s, integration step of all models (spec A.3.5: <= 20 us coupled)
output:
  period: 1.0e-3             # s, sampling period of recorded signals
  storage: mcap
process:
  model: milling
  material: st50             # config/materials.yaml, Table A-3 [PROP]
  a_p: 1.0e-3                # m, depth of cut [R]
  kappa_deg: 90.0            # deg, tool cutting edge angle [P]
  y_W: 0.03                  # m, workpiece width in y [P]
  dy: 1.0e-6                 # m, border-line resolution [P]
  x_A0: -0.0255              # m, initial cutter axis x [P]
  y_A0: 0.015                # m, cutter axis y [P]
  radii: [0.025, 0.025, 0.025]   # m, per tooth, z = 3 [P]
setpoints:
  spindle_speed:             # spindle speed set point (at the spindle), steps
    - {t: 0.01, rpm: 1200}   # [P]
    - {t: 1.1, rpm: 960}     # [P] 80 %
  feed_x:                    # table feed velocity set point, m/s; x_set ramps from 0
    - {t: 0.4, velocity: 0.012}    # [P] f_z = 0.2 mm
    - {t: 1.4, velocity: 0.0096}   # [P] 80 %
sensors:                     # current measurement of spindle/current and feed/x/current (vector.x)
  profile: default           # config/sensors.yaml: 300 Hz anti-alias, noise, 12-bit ADC [PROP]; noise-free: off
  seed: 1                    # run seed of the sensor noise (channel c uses seed + c)
faults: []
