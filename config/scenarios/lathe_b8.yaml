# Paper B (Ebrahimi, Moughith & Victory), CNC lathe spindle drive with the eq. (28)
# turning-force regression. Model: docs/models.md, part B; the timeline is [PROP]
# (the paper gives only the inputs: velocity command, feed, depth of cut).
name: lathe_b8
description: CNC lathe, 1000 rpm spindle; d = 1 mm, f = 0.2 mm/rev at 1 s, d = 2 mm at 2 s, out at 3 s
machine: lathe_b             # config/machines/lathe_b.yaml (spindle_drive model pwm_dc)
namespace: lathe
duration: 4.0                # s [PROP] B.8
dt: 2.0e-5                   # s [PROP] B.8
output:
  period: 1.0e-3             # s, sampling period of recorded signals
  storage: mcap
process:
  model: turning
  force_model: eq28          # config/turning_models.yaml: eq28 (default) or table1_full
  r_WP: 0.025                # m, workpiece radius (Ø50 mm bar) [PROP] B.7
  out_of_range: warn         # outside d in [0.5, 3] mm, f in [0.1, 0.5] mm/rev: warn | refuse | clamp
setpoints:
  spindle_speed:             # spindle speed set point (at the spindle), steps
    - {t: 0.0, rpm: 1000}    # [PROP] B.8 (2000 rpm motor)
  cut:                       # depth of cut (m) and feed per revolution (m/rev), steps
    - {t: 1.0, depth: 1.0e-3, feed: 0.2e-3}   # [PROP] B.8 tool engages
    - {t: 2.0, depth: 2.0e-3, feed: 0.2e-3}   # [PROP] B.8
    - {t: 3.0, depth: 0.0, feed: 0.0}         # [PROP] B.8 tool disengages
sensors:
  profile: lathe             # config/sensors.yaml
  seed: 1
faults: []
