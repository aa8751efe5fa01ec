# Current measurement models (mc_sim_drives.measurement.CurrentSensorParams), per channel.
# Chain per input sample: first-order low-pass (sensor bandwidth / anti-alias filter),
# sample and hold at sample_rate, additive Gaussian noise, clipping to +-full_scale,
# quantisation to lsb. Every effect is off at 0; the profile `noise-free` switches all off.
# Noise seeds: channel c (order spindle.I_A = 0, feed_x.I_MF = 1) of a run with seed s
# uses seed s + c (mc_sim_drives.measurement.channel_seed).
#
# All values are [PROP] (no paper gives them); reasoning:
# * transducers: closed-loop Hall-effect current transducers (LEM LA-type) have > 100 kHz
#   bandwidth and ~0.5 % accuracy, so the measured bandwidth is the analogue RC
#   anti-alias filter in front of the control's ADC: first order at 300 Hz for a 1 kHz
#   monitoring sample rate (attenuates the 6-pulse 300 Hz thyristor ripple and PWM residue,
#   passes tooth frequencies up to ~200 Hz with <= 1.5 dB loss);
# * ADC: 12 bit bipolar over about twice the drive's peak current:
#   spindle I_A: +-100 A (I_A_max = 56 A) -> lsb = 200 A / 4096 = 48.8 mA;
#   feed I_MF:   +-25 A  (I_max = 20 A)   -> lsb = 50 A / 4096 = 12.2 mA;
# * noise (rms per conversion): transducer noise + residual converter ripple after the
#   filter, ~2 lsb: spindle 0.10 A (0.05 % of range + ripple of the thyristor bridge,
#   which the drive model does not produce itself), feed 0.02 A;
# * sample_rate 1000 Hz: the 1 kHz current recording of the data set / bags. The input
#   rate is the caller's (10 kHz engine recording in the data-set generator: the filter
#   acts on the quasi-continuous current, then the ADC samples every 10th value; a node
#   applying the model to 1 kHz messages uses sample_rate = 1000 = input rate).
profiles:
  default:
    spindle.I_A:
      cutoff_hz: 300.0       # Hz [PROP] anti-alias RC
      noise_rms: 0.10        # A  [PROP]
      lsb: 0.048828125       # A  [PROP] 12 bit over +-100 A
      full_scale: 100.0      # A  [PROP] ~1.8 x I_A_max
      sample_rate: 1000.0    # Hz
    feed_x.I_MF:
      cutoff_hz: 300.0       # Hz [PROP]
      noise_rms: 0.02        # A  [PROP]
      lsb: 0.01220703125     # A  [PROP] 12 bit over +-25 A
      full_scale: 25.0       # A  [PROP] 1.25 x I_max
      sample_rate: 1000.0    # Hz
  noise-free:
    spindle.I_A: noise-free
    feed_x.I_MF: noise-free
  lathe:                     # paper B lathe: PWM DC spindle drive, I_S <= ~50 A in run-up [PROP]
    spindle.I_S:
      cutoff_hz: 300.0       # Hz [PROP] anti-alias RC, as the MC5
      noise_rms: 0.05        # A  [PROP] ~2 lsb
      lsb: 0.0244140625      # A  [PROP] 12 bit over +-50 A
      full_scale: 50.0       # A  [PROP] ~2 x the 25 A class rating
      sample_rate: 1000.0    # Hz
  five_axis:                 # paper C five-axis machine, the NC's own signals [PROP]
    # Feed motor torques = K_T x the drive's current feedback (ideal current loop): the
    # current chain in N·m. X, Y, Z servo motors: 12 bit over +-10 N·m (about 3 x the
    # largest torque of the cone frustum) -> lsb 4.88 mN·m, ~2 lsb noise; B, C torque
    # motors: 12 bit over +-400 N·m -> lsb 0.195 N·m, ~2 lsb noise.
    feed_x.tau: {cutoff_hz: 300.0, noise_rms: 0.01, lsb: 0.0048828125, full_scale: 10.0, sample_rate: 1000.0}
    feed_y.tau_1: {cutoff_hz: 300.0, noise_rms: 0.01, lsb: 0.0048828125, full_scale: 10.0, sample_rate: 1000.0}
    feed_y.tau_2: {cutoff_hz: 300.0, noise_rms: 0.01, lsb: 0.0048828125, full_scale: 10.0, sample_rate: 1000.0}
    feed_z.tau_1: {cutoff_hz: 300.0, noise_rms: 0.01, lsb: 0.0048828125, full_scale: 10.0, sample_rate: 1000.0}
    feed_z.tau_2: {cutoff_hz: 300.0, noise_rms: 0.01, lsb: 0.0048828125, full_scale: 10.0, sample_rate: 1000.0}
    feed_b.tau: {cutoff_hz: 300.0, noise_rms: 0.4, lsb: 0.1953125, full_scale: 400.0, sample_rate: 1000.0}
    feed_c.tau: {cutoff_hz: 300.0, noise_rms: 0.4, lsb: 0.1953125, full_scale: 400.0, sample_rate: 1000.0}
    # Motor encoders of the screw axes: 2^20 counts per revolution, quantisation only.
    feed_x.theta_m: {lsb: 5.992112452678286e-06, sample_rate: 1000.0}
    feed_y.theta_m1: {lsb: 5.992112452678286e-06, sample_rate: 1000.0}
    feed_y.theta_m2: {lsb: 5.992112452678286e-06, sample_rate: 1000.0}
    feed_z.theta_m1: {lsb: 5.992112452678286e-06, sample_rate: 1000.0}
    feed_z.theta_m2: {lsb: 5.992112452678286e-06, sample_rate: 1000.0}
