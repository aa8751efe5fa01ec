# Tool-breakage diagnosis: detector settings (mc_sim_diag.breakage.BreakageDetectorParams)
# and data-set generator ranges (mc_sim_diag.dataset.DatasetConfig). Every key is optional;
# absent keys take the defaults shown. All values are [PROP]: tuned on a development set
# (seed 12345) and checked with benchmarks/bench_detection.py on other seeds.
# Load with mc_sim_diag.breakage.load_params_file(path) / mc_sim_diag.dataset.load_config(path),
# or `mc-sim dataset --config config/diagnosis.yaml`.

detector:
  engage_center_deg: 270.0    # deg, tooth angle phi_i at the middle of the engagement arc (270: cutter axis centred on the workpiece, spec A.7)
  lag_I_A_s: 0.006            # s, response lag of the spindle current to a tooth's load, time part [PROP]
  lag_I_MF_s: 0.003           # s, response lag of the feed current to a tooth's load, time part [PROP]
  lag_I_A_deg: 35.0           # deg, response lag of the spindle current, angle part (spindle angle) [PROP]
  lag_I_MF_deg: 20.0          # deg, response lag of the feed current, angle part (spindle angle) [PROP]
  drop_I_A_deg: -5.0          # deg, where a lost tooth shows in the spindle current: spindle angle past the tooth's engagement centre, angle part (names the tooth, pairs the channels) [PROP, fitted]
  drop_I_A_s: 0.0105          # s, the same, time part (times the spindle speed set point) [PROP, fitted]
  drop_I_MF_deg: -32.5        # deg, where a lost tooth shows in the feed current, angle part [PROP, fitted]
  drop_I_MF_s: 0.009          # s, the same, time part [PROP, fitted]
  settle_spindle_s: 0.3       # s, suspension after a spindle speed set-point change [PROP]
  settle_feed_s: 0.25         # s, suspension after a feed set-point change [PROP]
  speed_tol: 0.02             # -, relative spindle speed error below which the spindle counts as settled
  k_sigma: 5.3                # -, threshold in units of the learned residual scale [PROP]
  rel_I_A: 0.42               # -, model-based threshold: fraction of the spindle cutting current [PROP]
  rel_I_MF: 0.13              # -, model-based threshold: fraction of the feed cutting current [PROP]
  k_combined: 1.4             # -, alarm also when the two channels' scores of the same tooth pass sum to at least this [PROP]
  abs_min_I_A: 0.05           # A, smallest threshold, spindle current [PROP]
  abs_min_I_MF: 0.01          # A, smallest threshold, feed current [PROP]
  min_level_I_A: 0.2          # A, cutting current below which the spindle channel does not decide
  min_level_I_MF: 0.05        # A, cutting current below which the feed channel does not decide
  sigma_alpha: 0.02           # -, EWMA weight of a new |d| in the residual scale (per sector; only with sigma_window = 0)
  learn_rev: 1.0              # rev, revolutions of residuals that initialise the scale after the first arming
  learn_sectors: 12           # -, residuals of a scale estimate: the last ones in the air, and the fewest at the first arming when no air estimate exists [PROP]
  ref_suspect: 0.3            # -, one-revolution score of the reference sector above which the sector is also compared two revolutions back [PROP]
  air_speed_tol: 0.003        # -, relative spindle speed error within which air sectors count for the noise estimate [PROP]
  air_settle_s: 0.3           # s, air sectors (idle current, noise) count only when their whole history began at least this long after the spindle came within air_speed_tol of its set point: the field's flux-weakening transient goes on after the speed is on target (simulated MC5: idle current off by up to 1.2 A in the first 0.1 s, within 0.05 A after 0.3 s) [PROP, measured]
  idle_I_A_0: 0.8414          # A, no-load model of the spindle current (idle current of the spindle at speed, no cut): I_0 = (idle_I_A_0 + idle_I_A_per_rpm n) max(1, n / idle_fw_rpm), n the spindle speed set point; the current at zero speed [PROP, fitted from simulated air runs of the MC5]
  idle_I_A_per_rpm: 0.0005576 # A/rpm, no-load model: rise of the idle current with the spindle speed (viscous friction) [PROP, fitted]
  idle_fw_rpm: 1053.0         # rpm, no-load model: spindle speed above which flux weakening raises the idle current in proportion to the speed [PROP, fitted]
  idle_I_MF: 0.0              # A, feed current with the feed at rest, used when no air measurement exists (feed started during the spindle run-up) [PROP]
  resp_f_I_A: 47.0            # Hz, corner of the spindle current's response to a tooth's load: the model-based threshold rel_I_A L is scaled by 1 / sqrt(1 + (f_tooth / resp_f_I_A)^2), f_tooth the tooth-passing frequency (anti-alias filter and drive loops attenuate the drop) [PROP, fitted]
  resp_f_I_MF: 1000.0         # Hz, the same for the feed current (its drop relative to its level, which holds the table friction, was found flat up to 200 Hz) [PROP, fitted]
  sigma_window: 200           # -, residuals of the running scale: median |d| of the last sigma_window sectors below the warning level (0: EWMA with sigma_alpha) [PROP]
  name_margin: 2              # -, tooth naming: every tooth's passes from name_margin passes before the alarm's pass q0 to name_margin - 1 passes after q0 + z (about one revolution after the alarm) are compared with its pass one revolution before that span, in the spindle current averaged over one pitch centred where a lost tooth's drop shows (drop_I_A_*); the largest drop names the tooth [PROP]
  warn_ratio: 0.6             # -, score above which the status is WARN
  latch: true                 # -, stay in ERROR after the first detection (false: re-learn and go on; benchmarks count every alarm)

# Data-set generator (mc-sim dataset); speeds with n z / 60 <= tooth_freq_max (1 kHz recording).
dataset:
  broken_fraction: 0.5        # -, fraction of runs with a tooth breakage
  z_min: 2          # -, fewest teeth
  z_max: 8          # -, most teeth
  radius_min_mm: 16.0      # mm, smallest nominal cutter radius (must exceed the distance from the cutter axis to either workpiece edge: the cutter covers the width)
  radius_max_mm: 40.0      # mm, largest nominal cutter radius, uniform in [min, max]
  runout_max_um: 25.0       # um, radial run-out per tooth, uniform in [0, max]
  entry_gap_mm: 0.5        # mm, air gap between the cutter and the workpiece edge at the feed start (x_A0 = -(r + gap); larger than the run-out)
  c45_share: 0.5        # -, share of the runs cut in C45 (materials.yaml c45); the rest in St 50 (st50)
  rpm_min: 400.0      # rpm, lowest spindle speed (also after a change)
  rpm_max: 2400.0     # rpm, highest spindle speed (also after a change)
  tooth_freq_max: 200.0      # Hz, highest tooth-passing frequency n z / 60 (1 kHz recording)
  fz_min_mm: 0.05       # mm, smallest feed per tooth (also after a change)
  fz_max_mm: 0.25       # mm, largest feed per tooth (also after a change)
  a_p_min_mm: 0.3        # mm, smallest depth of cut
  a_p_max_mm: 3.0        # mm, largest depth of cut
  v_min_mm_s: 3.0        # mm/s, slowest feed velocity (entry length 5.5 mm / v)
  power_max_kw: 7.0        # kW, highest mean cutting power (10 kW main drive)
  change_probability: 0.6        # -, probability of a set-point change in the cut
  speed_change_share: 0.5        # -, share of the changes that are spindle speed steps (rest: feed)
  change_min: 0.1        # -, smallest relative size of a set-point change
  change_max: 0.25       # -, largest relative size of a set-point change
  exit_probability: 0.3        # -, probability of an exit (feed reversal) at the end
  noise_scale_min: 0.0        # -, smallest factor on the sensor profile's rms noise
  noise_scale_max: 2.0        # -, largest factor on the sensor profile's rms noise
  t_spindle: 0.01       # s, spindle start
  t_feed: 0.8        # s, feed start (spindle idle before)
  runup_start_probability: 0.2        # -, probability that the feed starts while the spindle still runs up: feed start uniform in [t_spindle + runup_feed_min_s, t_spindle + runup_feed_max_s] instead of t_feed
  runup_feed_min_s: 0.02       # s, earliest feed start after the spindle start in a run-up run
  runup_feed_max_s: 0.4        # s, latest feed start after the spindle start in a run-up run
  runup_settle_s: 1.0        # s, time after the spindle start before which no stationary cut (and no breakage) starts: the spindle is at speed under load
  stationary_min_s: 0.25       # s, shortest stationary phase
  stationary_min_rev: 5.0        # rev, shortest stationary phase in spindle revolutions
  settle_s: 0.35       # s, settling time after a set-point change (no breakage within settle_s + arm_rev revolutions)
  arm_rev: 2.0        # rev, revolutions after settle_s (and after the entry) before the stationary cut starts
  margin_rev: 3.0        # rev, revolutions between a breakage and the next change / the end
  long_fraction: 0.0        # -, share of the healthy runs that are long passes (false-alarm exposure: hours of healthy cutting)
  long_cut_s: 120.0      # s, stationary cut of a long pass (split in two by a set-point change; shorter when travel_max_mm ends it first)
  travel_max_mm: 1000.0     # mm, longest x travel of a pass, entry included (bounds a long pass)
  exit_s: 0.3        # s, simulated time after the exit starts
  record_rate: 10000.0    # Hz, engine recording rate (sensor-model input)
  sample_rate: 1000.0     # Hz, ADC / bag sampling rate of the data set
  test_fraction: 0.2        # -, share of the runs in the test split (by master seed and run index; no effect on the draws)

# Baseline detector (mc_sim_diag.baseline.RevolutionStepParams, `--detector revolution_step`):
# a fixed threshold on the revolution-to-revolution change of the spindle current's
# tooth-sector means. Every key is optional; all values are [PROP] choices, not tuned.
baseline_detector:
  threshold_A: 0.5        # A, alarm when a tooth sector's mean spindle current dropped by at least this within one revolution [PROP]
  engage_center_deg: 270.0      # deg, tooth angle at the middle of the engagement arc (spec A.7)
  lag_deg: 60.0       # deg, fixed angle by which the sector grid trails the tooth in the middle of its arc (response lag of the current; fits about 1200 rpm) [PROP]
  settle_s: 0.35       # s, suspension after a change of the spindle speed or feed set point [PROP]
  min_sector_samples: 2          # -, fewest samples of a sector that give a feature
  warn_ratio: 0.6        # -, score above which the status is WARN
  latch: true       # -, stay in ERROR after the first alarm (scoring sets false: every alarm counts)
