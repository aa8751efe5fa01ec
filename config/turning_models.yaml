# Tangential-force regression models of the turning process (paper B, spec B.6).
#
# Form (paper eq. (27)), with x1 = ln(d / mm) and x2 = ln(f / (mm/rev)):
#   ln(F_t / N) = c0 + c_x1 x1 + c_x2 x2 + c_x1x1 x1^2 + c_x2x2 x2^2
#                 + c_x1x1x1 x1^3 + c_x2x2x2 x2^3 + c_x1x2 x1 x2
# Units d in mm, f in mm/rev, F_t in N are [I] (spec B.6: metres give absurd forces).
# The model interface (mc_sim_process.turning) takes SI (d in m, f in m/rev) and converts.
# Keys of each preset are exactly the fields of mc_sim_process.turning.TurningForceParams
# (load with TurningForceParams.from_config or turning.load_preset).
#
# Validity box [I] (spec B.6): d in [0.5, 3] mm, f in [0.1, 0.5] mm/rev. Outside it the
# policy out_of_range applies: warn (default, warn once per model), refuse, or clamp.
#
# Speed does not enter (the paper cites Mackinnon et al. 1986).

# Default preset: paper eq. (28), the refit after dropping x1^2 and x1^3 [P].
# Checks (spec B.9 check 1): F_t(1, 0.1) = 208.1 N, F_t(1, 0.2) = 428.9 N,
# F_t(2, 0.2) = 806.3 N, F_t(2, 0.3) = 1071.5 N, F_t(1, 0.5) = 800.6 N.
eq28:
  c0: 8.2748             # - [P] eq. (28)
  c_x1: 1.3844           # - [P] eq. (28)
  c_x2: 3.5819           # - [P] eq. (28)
  c_x2x2: 2.2287         # - [P] eq. (28)
  c_x2x2x2: 0.5329       # - [P] eq. (28)
  c_x1x2: 0.2944         # - [P] eq. (28)
  c_x1x1: 0.0            # - dropped in eq. (28) (high P value in Table 1)
  c_x1x1x1: 0.0          # - dropped in eq. (28) (high P value in Table 1)
  d_min_mm: 0.5          # mm, validity box [I] spec B.6
  d_max_mm: 3.0          # mm, validity box [I] spec B.6
  f_min_mm: 0.1          # mm/rev, validity box [I] spec B.6
  f_max_mm: 0.5          # mm/rev, validity box [I] spec B.6
  out_of_range: warn     # warn | refuse | clamp

# Full third-order model of paper Table 1 (before dropping x1^2 and x1^3).
# Constant and x1 coefficient are quoted in spec B.6 (8.2858, 1.34161). The x1^2 and x1^3
# coefficients are read from Table 1 of the seed text (001_d65d7a9dda7cee62.txt); they
# are legible there: -0.02923 (std. error 0.03743, t = -0.78) and 0.0934 (std. error
# 0.1477, t = 0.63). Each coefficient / std. error reproduces its printed t value, so the
# OCR is consistent. Note that Table 1 prints the same x2, x2^2, x2^3 coefficients as
# eq. (28); x1x2 is 0.29442 (eq. (28): 0.2944).
# At d = 1 mm this model gives F_t(1, 0.2) = 434 N (eq. (28): 428.9 N).
table1_full:
  c0: 8.2858             # - [P] Table 1
  c_x1: 1.34161          # - [P] Table 1
  c_x2: 3.5819           # - [P] Table 1
  c_x2x2: 2.2287         # - [P] Table 1
  c_x2x2x2: 0.5329       # - [P] Table 1
  c_x1x2: 0.29442        # - [P] Table 1
  c_x1x1: -0.02923       # - [P] Table 1 (legible in the seed text; P = 0.443)
  c_x1x1x1: 0.0934       # - [P] Table 1 (legible in the seed text; P = 0.533)
  d_min_mm: 0.5          # mm, validity box [I] spec B.6
  d_max_mm: 3.0          # mm, validity box [I] spec B.6
  f_min_mm: 0.1          # mm/rev, validity box [I] spec B.6
  f_max_mm: 0.5          # mm/rev, validity box [I] spec B.6
  out_of_range: warn     # warn | refuse | clamp
