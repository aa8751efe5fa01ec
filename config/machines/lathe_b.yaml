# CNC lathe of paper B (Ebrahimi, Moughith & Victory, "Block Diagram Model of Lathe
# Machine"): spindle drive parameters (spec B.7). The paper prints no values; all are
# [PROP] from the spec (medium CNC lathe, ~5 kW PWM DC spindle drive). SI units.
#
# Derived, and therefore NOT keys here (spec B.4):
#   K_C   = 2 K_B r_S2^2 = 4.0e4 N·m/rad  (equivalent torsional belt stiffness)
#   Gamma = r_S1 / r_S2  = 0.5            (pulley ratio omega_2 / omega_1)
# Two-mass belt mode: sqrt(K_C (Gamma^2/J_SM + 1/J_S)) / (2 pi) = 114 Hz (spec B.7).
# The belt preload P_0 cancels out of K_C and is not a parameter.

machine: lathe_b
description: CNC lathe spindle drive (PWM DC motor, toothed belt, spindle) of paper B, spec part B

spindle_drive:         # PWM DC spindle drive, spec B.2-B.5
  model: pwm_dc        # model selector (not a parameter of PwmDcSpindleDriveParams)
  R: 0.5               # ohm, armature resistance (T_el = L/R = 10 ms) [PROP]
  L: 5.0e-3            # H, armature inductance [PROP]
  K_T: 1.0             # N·m/A, torque constant [PROP]
  K_b: 1.0             # V·s/rad, back-EMF constant (= K_T, ~2000 rpm at 222 V) [PROP]
  K_A: 32.0            # V/V, PWM amplifier gain (325 V bus, ±10 V command) [PROP]
  tau_PWM: 0.5e-3      # s, PWM amplifier time constant (the paper's K_PWM) [PROP]
  K_N: 0.2             # V/A, inner current feedback gain [PROP]
  K_tach: 0.0318310    # V·s/rad, tacho gain = 10 V / 314.16 rad/s (±10 V <-> ±3000 rpm motor) [PROP]
  K_P: 50.0            # V/V, speed PI gain (speed loop ~20 Hz) [PROP]
  T_I: 0.02            # s, speed PI integral time [PROP]
  u_max: 10.0          # V, speed PI output limit ±u_max [PROP]
  J_SM: 0.04           # kg·m², motor + gearbox + motor pulley [PROP]
  B_SM: 0.005          # N·m·s/rad, viscous friction, motor side [PROP]
  T_SMF: 0.0           # N·m, Coulomb friction motor + gearbox (0 in the first version; later 0.5) [PROP]
  r_S1: 0.05           # m, motor pulley radius [PROP]
  r_S2: 0.10           # m, spindle pulley radius (2:1 reduction) [PROP]
  K_B: 2.0e+6          # N/m, linear belt stiffness (HTD-8M/30 mm class, span ~0.4 m) [PROP]
  D_C: 5.0             # N·m·s/rad, belt torsional damping (optional, not in the paper; zeta ~0.05) [PROP]
  J_S: 0.15            # kg·m², spindle + Ø250 chuck + workpiece [PROP]
  B_S: 0.02            # N·m·s/rad, viscous friction, spindle bearings [PROP]
  T_SF: 1.0            # N·m, Coulomb friction, spindle bearings [PROP]
  stick_ratio: 1.3     # -, peak stick / Coulomb ratio F_S/F_C (spec §0) [PROP]
  omega_eps: 1.0e-3    # rad/s, Karnopp stick window (spec §0) [PROP]

turning:               # turning process (spec B.6); force model from config/turning_models.yaml
  force_model: eq28    # preset name in config/turning_models.yaml (eq28 = paper eq. (28))
  r_WP: 0.025          # m, workpiece radius, T_C = r_WP F_t (Ø50 mm bar) [PROP]
