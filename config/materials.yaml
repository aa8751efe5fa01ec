# Kienzle material constants for the milling process model (spec A.3.3, Table A-3).
#
# Form (König et al. 1981, VDEh):  F = a_p / sin(kappa) * k_11 * h^(1 - m)
# with a_p and h in mm, k_11 in N/mm^2, F in N (the one non-SI corner of mc-sim).
# Keys of each set are exactly the fields of mc_sim_process.kienzle.KienzleMaterial.
#
# The seed paper (Konrad & Isermann 1994) cites König et al. (1981) but prints no
# numbers. Both sets are König/Essel-type values recalled from secondary
# reproductions and could NOT be checked against the original tables: every value
# is [PROP]. Cross-checks in spec Table A-3 (ISCAR: k_c1 = 1500 N/mm^2, m_c = 0.22
# for non-alloy steel >= 0.25 %C annealed; Tungaloy: k_c = 1800 N/mm^2 for S55C at
# f_z = 0.2 mm) put the k_c values in the right range.
#
# Check with the default set at h = 0.2 mm, a_p = 1 mm, kappa = 90 deg:
#   F_c = 478 N, F_f = 217 N, F_p = 120 N per tooth.

# St 50-2 (ST50, E295, 1.0050): default work material of paper A (Examples 1 and 2).
# Confidence: k_c11 / 1 - m_c fairly confident; k_f11, k_p11 and their exponents medium.
st50:
  k_c11: 1499.0          # N/mm^2 [PROP] fairly confident
  one_minus_m_c: 0.71    # -      [PROP] fairly confident (m_c = 0.29)
  k_f11: 351.0           # N/mm^2 [PROP] medium confidence
  one_minus_m_f: 0.30    # -      [PROP] medium confidence
  k_p11: 274.0           # N/mm^2 [PROP] medium confidence
  one_minus_m_p: 0.51    # -      [PROP] medium confidence

# C45 (Ck45N, 1.1191), normalised.
# Confidence: k_c11 / 1 - m_c medium; k_f11, k_p11 and exponents low.
# Verify before any quantitative use.
c45:
  k_c11: 1659.0          # N/mm^2 [PROP] medium confidence
  one_minus_m_c: 0.79    # -      [PROP] medium confidence (m_c = 0.21)
  k_f11: 266.0           # N/mm^2 [PROP] low confidence
  one_minus_m_f: 0.29    # -      [PROP] low confidence
  k_p11: 237.0           # N/mm^2 [PROP] low confidence
  one_minus_m_p: 0.41    # -      [PROP] low confidence
