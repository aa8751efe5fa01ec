# Cone-frustum test of paper C (Sato et al. 2014) on a table-tilting B/C five-axis machine.
#
# Geometry and cutting conditions: spec C.2; command generation: spec C.4.
# Keys are exactly the fields of mc_sim_process.five_axis_path.FiveAxisParams (load with
# five_axis_path.load_cone_frustum). Lengths in m, times in s, feed in m/s; angles carry
# their unit in the key name (_deg); the spindle speed is in rpm (n_rpm).
# Tags: [P] printed, [R] reconstructed from the OCR, [I] inferred, [PROP] proposed.

# --- geometry (spec C.2) ---
beta_deg: 15.0          # deg, cone half apex angle [P]
alpha_deg: 10.0         # deg, inclination of the cone axis, about y_T (spec C.2 "inclination axis") [R]/[I]
R_TCP: 0.050            # m, TCP circle radius (100 mm diameter) [R]
d_y: 0.060              # m, centre offset of the W origin along y_T [R]
d_z: 0.060              # m, centre offset of the W origin along z_T [R]
R_t: 0.005              # m, tool radius (square end mill, 10 mm) [R]
z: 2                    # -, number of flutes [P]
n_rpm: 7000.0           # rpm, spindle speed [R]
F: 0.01                 # m/s, feed (600 mm/min), TCP speed relative to the workpiece [R]
a_p: 0.002              # m, axial depth of cut (upper profile plane z_W = a_p) [P]

# --- command generation (spec C.4) ---
theta_0_deg: 107.0      # deg, start angle of the path, from +x_W, away from the reversals [PROP]
T_ramp: 0.2             # s, ramp time of the path parameter: s'' = F / T_ramp for T_ramp [PROP]
direction: CW           # CW (theta decreasing, paper Fig. 10) [P] or CCW
n_rev: 1.1              # -, revolutions of the path after the ramp start [PROP]
T_ipo: 0.001            # s, interpolation period of the IK points [PROP]
dt_servo: 0.0001        # s, servo step of the linear hold (a whole fraction of T_ipo) [PROP]
t_eval: 1.0             # s, evaluation starts after this time (ramp transients gone) [PROP]

# --- machine (spec C.1, C.3) ---
B_min_deg: -120.0       # deg, B travel, lower limit (physical b, right-hand about y_M) [PROP]
B_max_deg: 120.0        # deg, B travel, upper limit [PROP]
