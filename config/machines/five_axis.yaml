# Table-tilting B/C five-axis machining center (Sato et al. 2014): feed drives, servo
# loops and backlash compensators of the five axes (spec C.5, C.6, C.9).
# Paper C prints no value of Table 2 nor of the NC servo settings: every number here is
# [PROP] from spec C.9 (a mid-size vertical five-axis MC with DD trunnion and twin-driven
# Y/Z) unless marked [DECISION] (a choice the spec leaves open, documented in the model
# module). Units are SI; angles in rad.
#
# Layout: under 'axes', one mapping per axis (x, y, z, b, c, all required). 'model' picks the axis
# model (mc_sim_drives.five_axis_params.MODELS):
#   ballscrew_2dof     X, spec C.5 2-DOF          (mc_sim_drives.ballscrew_axis)
#   twin_drive_4dof    Y and Z, spec C.5 4-DOF    (mc_sim_drives.twin_drive_axis)
#   direct_drive_1dof  B and C, spec C.5 1-DOF    (mc_sim_drives.direct_drive_axis)
# The other keys are that model's parameter fields, all required.
#
# Servo (same on every axis, spec C.9):
#   K_pp = 30 1/s (equal on all axes, as contouring requires).
#   f_vc = 40 Hz: the code computes K_vp = J_tot * omega_vc with omega_vc = 2 pi f_vc
#     (251.3 rad/s) and J_tot = J_m + M_t k^2 (X), J_mj + (M_t/2) k^2 per motor (Y, Z),
#     J (B, C); k = lead / 2 pi. With these values:
#     X 1.4874, Y 1.3040 per motor, Z 0.98317 per motor, B 1508.0, C 1005.3 N·m·s/rad.
#   T_i = 0.02 s, tau_max = 0 (no torque limit: the ideal current loop of C.6).
# Compensator: B_c = 10 um (X, Y, Z; per motor on Y, Z), 0.003 deg = 5.235987755982989e-05 rad
#   (B, C); T_bc = 2 ms; mechanical backlash b_m = 0 (Table 2 has none).
# Friction compensation (spec C.6, revised): tau_fc, the NC's estimate of the Coulomb friction
#   torque each motor sees, fed forward with the sign of the commanded direction and filtered
#   by T_bc; the original setting matches it: f_b + k f_t = 0.5 + 0.012/(2 pi) * 250 = 0.97747
#   N·m (X), f_bj + k f_tj = 0.5 + 0.012/(2 pi) * 150 = 0.78648 N·m per twin motor (Y, Z),
#   f on B (15) and C (8). 0 switches it off.
# Friction windows: spec §0 (1e-3 rad/s on the motors, 1e-6 m/s on tables and guides;
#   1e-5 rad/s on the direct drives B and C, about 1 um/s at the TCP radius like the linear
#   axes). Stick ratio 1.0 (peak stick = Coulomb) [P]: paper C's feed-drive model (its
#   Table 2 and Fig. 6) has Coulomb and viscous friction only, identified from measured
#   motor torques; spec §0's default breakaway of 1.3 F_C [PROP] is not part of it (with it
#   every reversal of the original setting sticks about 60 ms: docs/five_axis.md).

machine: five_axis_trt
description: table-tilting B/C five-axis machining center of paper C (Sato et al. 2014), twin-driven Y and Z

axes:
  x:
    model: ballscrew_2dof
    J_m: 3.0e-3          # kg·m², motor + ball screw [PROP]
    K_a: 1.5e+8          # N/m, equivalent axial stiffness [PROP]
    lead: 0.012          # m, ball screw lead [PROP]
    c_b: 0.005           # N·m·s/rad, viscous damping of bearings, screw, nut [PROP]
    f_b: 0.5             # N·m, Coulomb friction torque of bearings, screw, nut [PROP]
    M_t: 800.0           # kg, table [PROP]
    c_t: 1500.0          # N·s/m, viscous damping of the linear guides [PROP]
    f_t: 250.0           # N, Coulomb friction of the linear guides [PROP]
    c_i: 2.0e+4          # N·s/m, internal damping (axial zeta about 0.03) [PROP]
    b_m: 0.0             # m, mechanical backlash (dead zone) [PROP]
    B_c: 10.0e-6         # m, backlash compensation at the table [PROP]
    tau_fc: 0.977464829275686  # N·m, friction compensation f_b + k f_t (matched) [PROP]
    v_eps: 1.0e-6        # m/s, Karnopp stick window, table (spec §0) [PROP]
    K_pp: 30.0           # 1/s, position loop gain [PROP]
    f_vc: 40.0           # Hz, velocity loop crossover (K_vp computed, see above) [PROP]
    T_i: 0.02            # s, speed PI integral time [PROP]
    tau_max: 0.0         # N·m, torque limit (0: none) [PROP]
    T_bc: 2.0e-3         # s, compensator filter time constant [PROP]
    stick_ratio: 1.0     # -, peak stick / Coulomb ratio: paper C models Coulomb friction only (see the header)
    omega_eps: 1.0e-3    # rad/s, Karnopp stick window, motor (spec §0) [PROP]

  y:
    model: twin_drive_4dof
    lead: 0.012          # m, ball screw lead, both screws [DECISION: equal to X's]
    M_t: 1200.0          # kg, driven part (column / saddle) [PROP]
    J_t: 64.0            # kg·m², driven part about the yaw axis [PROP]
    d_t1: 0.35           # m, centre to linear guide ways [PROP]
    d_t2: 0.25           # m, centre to nuts [PROP]
    g_axis: 0.0          # m/s², gravity along +y (horizontal axis) [PROP]
    v_eps: 1.0e-6        # m/s, Karnopp stick window, translation (spec §0) [PROP]
    J_m1: 3.0e-3         # kg·m², motor 1 + screw 1 [PROP]
    J_m2: 3.0e-3         # kg·m², motor 2 + screw 2 [PROP]
    K_a1: 1.5e+8         # N/m, axial stiffness, side 1 [PROP]
    K_a2: 1.5e+8         # N/m, axial stiffness, side 2 [PROP]
    c_i1: 2.0e+4         # N·s/m, internal damping, side 1 [PROP]
    c_i2: 2.0e+4         # N·s/m, internal damping, side 2 [PROP]
    c_b1: 0.005          # N·m·s/rad, viscous damping, motor/screw 1 [PROP]
    c_b2: 0.005          # N·m·s/rad, viscous damping, motor/screw 2 [PROP]
    f_b1: 0.5            # N·m, Coulomb friction torque, motor/screw 1 [PROP]
    f_b2: 0.5            # N·m, Coulomb friction torque, motor/screw 2 [PROP]
    c_t1: 1000.0         # N·s/m, viscous damping, guide 1 [PROP]
    c_t2: 1000.0         # N·s/m, viscous damping, guide 2 [PROP]
    f_t1: 150.0          # N, Coulomb friction, guide 1 [PROP]
    f_t2: 150.0          # N, Coulomb friction, guide 2 [PROP]
    b_m1: 0.0            # m, mechanical backlash, side 1 [PROP]
    b_m2: 0.0            # m, mechanical backlash, side 2 [PROP]
    B_c1: 10.0e-6        # m, backlash compensation, motor 1 [PROP]
    B_c2: 10.0e-6        # m, backlash compensation, motor 2 [PROP]
    tau_fc1: 0.7864788975654116  # N·m, friction compensation f_b1 + k f_t1, motor 1 (matched) [PROP]
    tau_fc2: 0.7864788975654116  # N·m, friction compensation f_b2 + k f_t2, motor 2 (matched) [PROP]
    K_pp: 30.0           # 1/s [PROP]
    f_vc: 40.0           # Hz [PROP]
    T_i: 0.02            # s [PROP]
    tau_max: 0.0         # N·m, per motor (0: none) [PROP]
    T_bc: 2.0e-3         # s [PROP]
    stick_ratio: 1.0     # - (paper C: Coulomb friction only)
    omega_eps: 1.0e-3    # rad/s [PROP]

  z:
    model: twin_drive_4dof
    lead: 0.012          # m [DECISION: equal to X's]
    M_t: 500.0           # kg, spindle head [PROP]
    J_t: 20.0            # kg·m² [PROP]
    d_t1: 0.25           # m [PROP]
    d_t2: 0.15           # m [PROP]
    g_axis: -9.81        # m/s², gravity along +z (tool axis up): no counterbalance [PROP]
    v_eps: 1.0e-6        # m/s [PROP]
    J_m1: 3.0e-3         # kg·m² [PROP]
    J_m2: 3.0e-3         # kg·m² [PROP]
    K_a1: 1.5e+8         # N/m [PROP]
    K_a2: 1.5e+8         # N/m [PROP]
    c_i1: 2.0e+4         # N·s/m [PROP]
    c_i2: 2.0e+4         # N·s/m [PROP]
    c_b1: 0.005          # N·m·s/rad [PROP]
    c_b2: 0.005          # N·m·s/rad [PROP]
    f_b1: 0.5            # N·m [PROP]
    f_b2: 0.5            # N·m [PROP]
    c_t1: 1000.0         # N·s/m [PROP]
    c_t2: 1000.0         # N·s/m [PROP]
    f_t1: 150.0          # N [PROP]
    f_t2: 150.0          # N [PROP]
    b_m1: 0.0            # m [PROP]
    b_m2: 0.0            # m [PROP]
    B_c1: 10.0e-6        # m [PROP]
    B_c2: 10.0e-6        # m [PROP]
    tau_fc1: 0.7864788975654116  # N·m, f_b1 + k f_t1 (matched) [PROP]
    tau_fc2: 0.7864788975654116  # N·m, f_b2 + k f_t2 (matched) [PROP]
    K_pp: 30.0           # 1/s [PROP]
    f_vc: 40.0           # Hz [PROP]
    T_i: 0.02            # s [PROP]
    tau_max: 0.0         # N·m [PROP]
    T_bc: 2.0e-3         # s [PROP]
    stick_ratio: 1.0     # - (paper C: Coulomb friction only)
    omega_eps: 1.0e-3    # rad/s [PROP]

  b:
    model: direct_drive_1dof
    J: 6.0               # kg·m², total incl. M l^2 [PROP]
    c: 20.0              # N·m·s/rad, viscous damping of the bearings [PROP]
    f: 15.0              # N·m, Coulomb friction torque [PROP]
    M_g: 196.0           # N·m, max gravity torque 200 kg * 9.81 * 0.10 m; > 0 restoring, < 0 overturning [PROP]
    B_c: 5.235987755982989e-05  # rad (= 0.003 deg), backlash compensation [PROP]
    tau_fc: 15.0         # N·m, friction compensation = f (matched) [PROP]
    K_pp: 30.0           # 1/s [PROP]
    f_vc: 40.0           # Hz [PROP]
    T_i: 0.02            # s [PROP]
    tau_max: 0.0         # N·m [PROP]
    T_bc: 2.0e-3         # s [PROP]
    stick_ratio: 1.0     # - (paper C: Coulomb friction only)
    omega_eps: 1.0e-5    # rad/s, direct drive: table stick window (spec §0, revised) [PROP]

  c:
    model: direct_drive_1dof
    J: 4.0               # kg·m², 500 mm table + jig + workpiece [PROP]
    c: 10.0              # N·m·s/rad [PROP]
    f: 8.0               # N·m [PROP]
    M_g: 0.0             # N·m, no gravity torque about C [PROP]
    B_c: 5.235987755982989e-05  # rad (= 0.003 deg) [PROP]
    tau_fc: 8.0          # N·m, friction compensation = f (matched) [PROP]
    K_pp: 30.0           # 1/s [PROP]
    f_vc: 40.0           # Hz [PROP]
    T_i: 0.02            # s [PROP]
    tau_max: 0.0         # N·m [PROP]
    T_bc: 2.0e-3         # s [PROP]
    stick_ratio: 1.0     # - (paper C: Coulomb friction only)
    omega_eps: 1.0e-5    # rad/s, direct drive: table stick window (spec §0, revised) [PROP]
