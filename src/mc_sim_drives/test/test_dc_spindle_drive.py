"""DC main drive (spec A.4) with the Table A-2 values: control, flux weakening, energy, errors."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping
from mc_sim_drives import dc_spindle_drive as dc
from mc_sim_drives.dc_spindle_drive import DcSpindleDrive, DcSpindleDriveParams

RPM = 2.0 * math.pi / 60.0
DT = 20e-6


def steps(t: float, dt: float = DT) -> int:
    return int(round(t / dt))


def no_load_friction_at_motor(p: DcSpindleDriveParams, omega_M: float) -> float:
    """Steady friction torque of all three bodies reflected to the motor shaft, N·m."""
    w_W = omega_M / p.i_B
    w_SH = w_W / p.i_G
    return (
        p.M_C_M
        + p.d_M * omega_M
        + (p.M_C_W + p.d_W * w_W) / p.i_B
        + (p.M_C_SH + p.d_SH * w_SH) / (p.i_B * p.i_G)
    )


def settled(p: DcSpindleDriveParams, n_rpm: float, M_load: float = 0.0, t: float = 2.0) -> DcSpindleDrive:
    d = DcSpindleDrive(p, DT)
    d.advance(steps(t), n_rpm * RPM, M_load)
    return d


# --------------------------------------------------------------------------- structure


def test_state_names_and_indices_agree() -> None:
    assert len(dc.STATE_NAMES) == len(set(dc.STATE_NAMES)) == dc.N_STATES
    for name in ("I_A", "I_E", "U_A", "U_A_set", "I_A_set", "I_E_set", "U_E", "Psi", "M_M", "phi_M", "omega_M",
                 "phi_W", "omega_W", "phi_SH", "omega_SH", "omega_M_filt", "M_B", "M_G", "dt_ptr"):
        assert name in dc.STATE_NAMES
    assert dc.STATE_NAMES[dc.I_A] == "I_A"
    assert dc.STATE_NAMES[dc.PSI] == "Psi"
    assert dc.STATE_NAMES[dc.OMEGA_SH] == "omega_SH"
    assert dc.STATE_NAMES[dc.DT_PTR] == "dt_ptr"


def test_initial_state_is_at_rest_with_preexcited_field(main_params: DcSpindleDriveParams) -> None:
    p = main_params
    s, buf = dc.initial_state(p, DT)
    assert buf.shape == (84,)  # round(1.67 ms / 20 µs) = round(83.5), half up
    assert s[dc.I_E] == p.I_EN and s[dc.PSI] == p.Psi_N
    assert s[dc.U_E] == pytest.approx(p.R_E * p.I_EN)
    for i in (dc.I_A, dc.U_A, dc.OMEGA_M, dc.OMEGA_SH, dc.PHI_SH, dc.PHI_M):
        assert s[i] == 0.0
    # at zero set point nothing moves and the field stays in steady state
    d = DcSpindleDrive(p, DT)
    d.advance(steps(0.5), 0.0)
    assert d.omega_M == 0.0 and d.phi_SH == 0.0 and d.I_A == 0.0
    assert d.I_E == pytest.approx(p.I_EN, rel=1e-12)
    assert d.finite_check() is None


def test_dead_time_samples() -> None:
    assert dc.dead_time_samples(1.67e-3, 20e-6) == 84
    assert dc.dead_time_samples(1.67e-3, 10e-6) == 167
    assert dc.dead_time_samples(1e-5, 1e-4) == 1  # never shorter than one sample


def test_dead_time_delays_armature_voltage(main_params: DcSpindleDriveParams) -> None:
    d = DcSpindleDrive(main_params, DT)
    n_t = d.buffer.shape[0]
    d.step(100.0 * RPM)
    assert d.value("U_A_set") > 0.0
    first = d.value("U_A_set")
    for _ in range(n_t - 1):
        d.step(100.0 * RPM)
        assert d.U_A == 0.0
    d.step(100.0 * RPM)
    assert d.U_A == first  # exactly n_t steps later


def test_step_and_advance_are_bit_identical(main_params: DcSpindleDriveParams) -> None:
    a = DcSpindleDrive(main_params, DT)
    b = DcSpindleDrive(main_params, DT)
    for _ in range(3000):
        a.step(1000.0 * RPM, 2.0)
    b.advance(3000, 1000.0 * RPM, 2.0)
    assert np.array_equal(a.state, b.state)
    assert np.array_equal(a.buffer, b.buffer)


# --------------------------------------------------------------------------- speed control


def test_speed_step_to_1800_rpm_settles_without_steady_state_error(main_params: DcSpindleDriveParams) -> None:
    d = DcSpindleDrive(main_params, DT)
    target = 1800.0 * RPM
    w = []
    for _ in range(200):  # 2 s in 10 ms chunks
        d.advance(steps(0.01), target)
        w.append(d.omega_M)
        assert d.finite_check() is None
    w_arr = np.array(w)
    assert abs(d.I_A_set) <= main_params.I_A_max
    assert np.max(w_arr) < 1.03 * target  # overshoot below 3 %
    t_95 = (np.flatnonzero(w_arr > 0.95 * target)[0] + 1) * 0.01
    assert t_95 < 0.25  # current-limited run-up: about 0.15 s
    # zero steady-state error (PI): motor, shaft and spindle at the ratio-scaled speeds
    assert d.omega_M == pytest.approx(target, rel=1e-8)
    assert d.omega_W == pytest.approx(target / main_params.i_B, rel=1e-8)
    assert d.omega_SH == pytest.approx(target / (main_params.i_B * main_params.i_G), rel=1e-8)


def test_four_quadrant_reverse_and_braking(main_params: DcSpindleDriveParams) -> None:
    d = DcSpindleDrive(main_params, DT)
    d.advance(steps(1.0), -1000.0 * RPM)
    assert d.omega_M == pytest.approx(-1000.0 * RPM, rel=1e-6)
    assert d.U_A < 0.0 and d.I_A < 0.0
    # active braking: reverse to +1000 rpm passes through negative torque at negative speed
    d.advance(steps(1.5), 1000.0 * RPM)
    assert d.omega_M == pytest.approx(1000.0 * RPM, rel=1e-6)
    assert d.finite_check() is None


# --------------------------------------------------------------------------- flux weakening (A.9 check 7)


def expected_field_current(p: DcSpindleDriveParams, omega_M: float) -> float:
    """Analytic steady state above base speed: |U_A| = U_fw = R_A I_A + Psi omega_M, Psi I_A = friction."""
    M_f = no_load_friction_at_motor(p, omega_M)
    # Psi^2 omega - U_fw Psi + R_A M_f = 0, larger root
    Psi = (p.U_fw + math.sqrt(p.U_fw**2 - 4.0 * omega_M * p.R_A * M_f)) / (2.0 * omega_M)
    return dc.exciting_current_for_flux(p, Psi)


def test_flux_weakening_speed_sweep(main_params: DcSpindleDriveParams) -> None:
    p = main_params
    speeds = [300.0, 900.0, 1200.0, 1500.0, 1650.0, 1800.0, 2100.0, 2400.0]
    I_E = []
    for n in speeds:
        d = settled(p, n, t=2.0)
        assert d.omega_M == pytest.approx(n * RPM, rel=1e-6)
        I_E.append(d.I_E)
        if n <= 1500.0:
            assert d.I_E == pytest.approx(p.I_EN, rel=0.01)
            assert abs(d.U_A) < p.U_fw
        else:
            assert abs(d.U_A) == pytest.approx(p.U_fw, rel=1e-5)
            assert d.I_E == pytest.approx(expected_field_current(p, n * RPM), rel=1e-4)
            # Psi roughly proportional to 1/omega_M: Psi*omega_M = U_fw - R_A I_A
            assert d.Psi * d.omega_M == pytest.approx(p.U_fw - p.R_A * d.I_A, rel=1e-5)
    above = [ie for n, ie in zip(speeds, I_E) if n > 1500.0]
    assert all(a > b for a, b in zip(above, above[1:]))  # strictly decreasing above base speed
    assert above[0] < 0.99 * p.I_EN
    # spec A.9 check 7: "I_E ≈ 1.22 A at 1800 rpm". That value is rounded to 3 digits; the
    # analytic steady state is 1.2194 A. Allow 1 % around the spec number.
    I_E_1800 = I_E[speeds.index(1800.0)]
    assert I_E_1800 == pytest.approx(1.22, rel=0.01)


def test_field_returns_to_rated_after_step_to_1440_rpm(main_params: DcSpindleDriveParams) -> None:
    """Example 1 main-drive timeline: 1800 rpm (flux weakening), then 80 % = 1440 rpm (full field)."""
    p = main_params
    d = settled(p, 1800.0, t=1.1)
    assert d.I_E < 0.85 * p.I_EN
    d.advance(steps(1.0), 1440.0 * RPM)
    assert d.omega_M == pytest.approx(1440.0 * RPM, rel=1e-6)
    assert d.I_E == pytest.approx(p.I_EN, rel=0.01)
    assert d.value("I_E_set") == p.I_EN


# --------------------------------------------------------------------------- energy (A.9 check 8)


def power_terms(d: DcSpindleDrive, M_load: float) -> tuple[float, float, float]:
    s, p = d.state, d.params
    P_air = s[dc.M_M] * s[dc.OMEGA_M]
    P_out = (
        M_load * s[dc.OMEGA_SH]
        + s[dc.M_F_M] * s[dc.OMEGA_M]
        + s[dc.M_F_W] * s[dc.OMEGA_W]
        + s[dc.M_F_SH] * s[dc.OMEGA_SH]
    )
    P_damp = p.d_B * (s[dc.OMEGA_M] - p.i_B * s[dc.OMEGA_W]) ** 2 + p.d_G * (s[dc.OMEGA_W] - p.i_G * s[dc.OMEGA_SH]) ** 2
    return P_air, P_out, P_damp


@pytest.mark.parametrize(("n_rpm", "M_load"), [(1200.0, 7.0), (1800.0, 7.0), (1800.0, 0.0)])
def test_steady_state_energy_balance(main_params: DcSpindleDriveParams, n_rpm: float, M_load: float) -> None:
    p = main_params
    d = settled(p, n_rpm, M_load, t=2.0)
    P_air, P_out, P_damp = power_terms(d, M_load)
    # Psi I_A omega_M = (M + friction) omega_SH + damping losses (tolerance 1 %; the
    # reference implementation closes the balance to ~1e-7 in steady state)
    assert P_air == pytest.approx(P_out + P_damp, rel=0.01)
    assert P_damp < 1e-6 * P_air
    # friction torques are the Coulomb + viscous values of §0 at the steady speeds
    assert d.value("M_f_SH") == pytest.approx(p.M_C_SH + p.d_SH * d.omega_SH, rel=1e-9)
    # electrical side: U_A I_A = R_A I_A^2 + Psi omega_M I_A
    assert d.U_A * d.I_A == pytest.approx(p.R_A * d.I_A**2 + P_air, rel=1e-4)
    # mechanical steady state: air-gap torque = load and friction reflected to the motor
    expected = no_load_friction_at_motor(p, n_rpm * RPM) + M_load / (p.i_B * p.i_G)
    assert d.M_M == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("n_rpm", [1200.0, 1800.0])
def test_armature_current_rise_under_load_step(main_params: DcSpindleDriveParams, n_rpm: float) -> None:
    p = main_params
    M = 7.0
    d = settled(p, n_rpm, 0.0, t=1.5)
    I0, Psi0 = d.I_A, d.Psi
    dip = d.omega_M
    for _ in range(20):
        d.advance(steps(0.01), n_rpm * RPM, M)
        dip = min(dip, d.omega_M)
    d.advance(steps(1.3), n_rpm * RPM, M)
    assert n_rpm * RPM - dip > 0.0  # the load step causes a speed dip ...
    assert (n_rpm * RPM - dip) < 0.01 * n_rpm * RPM  # ... below 1 %
    assert d.omega_M == pytest.approx(n_rpm * RPM, rel=1e-6)  # ... and is corrected
    dI = d.I_A - I0
    # torque balance: Psi_1 I_1 - Psi_0 I_0 = M / (i_B i_G) exactly in steady state
    assert d.Psi * d.I_A - Psi0 * I0 == pytest.approx(M / (p.i_B * p.i_G), rel=1e-4)
    # A.9 check 8: dI_A ≈ M/(i_B i_G Psi) (2 %; in flux weakening Psi drops by ~0.3 %
    # under load because of the extra R_A I_A drop at U_A = U_fw)
    assert dI == pytest.approx(M / (p.i_B * p.i_G * d.Psi), rel=0.02)
    if n_rpm < 1500.0:
        assert dI == pytest.approx(M / (p.i_B * p.i_G * p.Psi_N), rel=1e-4)  # full field


# --------------------------------------------------------------------------- numerics


def _transient(p: DcSpindleDriveParams, dt: float) -> np.ndarray:
    """Speed step to 1800 rpm, 7 N·m load step at 0.4 s; sampled every 5 ms up to 0.6 s."""
    d = DcSpindleDrive(p, dt)
    out = []
    for k in range(120):
        d.advance(int(round(0.005 / dt)), 1800.0 * RPM, 7.0 if k * 0.005 >= 0.4 else 0.0)
        out.append((d.omega_M, d.phi_SH))
    return np.array(out)


def test_step_size_convergence(main_params: DcSpindleDriveParams) -> None:
    r20, r10, r5 = (_transient(main_params, dt) for dt in (20e-6, 10e-6, 5e-6))
    e1 = np.max(np.abs(r20 - r10), axis=0)
    e2 = np.max(np.abs(r10 - r5), axis=0)
    # first-order scheme: halving dt roughly halves the difference
    assert np.all(e2 < 0.75 * e1)
    assert np.all(e2 > 0.25 * e1)
    # absolute accuracy at 20 µs: speed within 0.05 rad/s (of 188 rad/s), angle within 5 mrad
    assert e1[0] < 0.05 and e1[1] < 5e-3


def test_finite_check_names_first_bad_state(main_params: DcSpindleDriveParams) -> None:
    d = DcSpindleDrive(main_params, DT)
    assert d.finite_check() is None
    d.state[dc.OMEGA_W] = math.nan
    d.state[dc.PHI_SH] = math.inf
    assert d.finite_check() == "omega_W"
    d.reset()
    d.buffer[3] = math.nan
    assert d.finite_check() == "dead_time_buffer"


# --------------------------------------------------------------------------- configuration errors


def test_negative_inertia_is_rejected(mc5_copy: dict[str, Any]) -> None:
    cfg = mc5_copy["main_drive"]
    cfg["J_M"] = -0.06
    with pytest.raises(ConfigError) as ei:
        from_mapping(DcSpindleDriveParams, cfg, "mc5.yaml", "main_drive")
    msg = str(ei.value)
    assert "mc5.yaml" in msg and "main_drive.J_M" in msg and "(0, 1000]" in msg and "kg·m²" in msg


def test_unknown_and_missing_keys_are_rejected(mc5_copy: dict[str, Any]) -> None:
    cfg = dict(mc5_copy["main_drive"])
    cfg["J_X"] = 1.0
    with pytest.raises(ConfigError, match=r"main_drive\.J_X: unknown key; allowed keys here: .*J_M"):
        from_mapping(DcSpindleDriveParams, cfg, "mc5.yaml", "main_drive")
    cfg = dict(mc5_copy["main_drive"])
    del cfg["c_B"]
    with pytest.raises(ConfigError, match=r"main_drive\.c_B: missing required key .*N·m/rad"):
        from_mapping(DcSpindleDriveParams, cfg, "mc5.yaml", "main_drive")


def test_defaults_of_numerical_options(mc5_copy: dict[str, Any]) -> None:
    cfg = dict(mc5_copy["main_drive"])
    del cfg["stick_ratio"], cfg["omega_eps"]
    p = from_mapping(DcSpindleDriveParams, cfg, "mc5.yaml", "main_drive")
    assert p.stick_ratio == 1.3 and p.omega_eps == 1e-3


@pytest.mark.parametrize(
    ("key", "value", "pattern"),
    [
        ("I_E_min", 1.5, r"main_drive\.I_E_min: .*below I_EN"),
        ("U_fw", 500.0, r"main_drive\.U_fw: .*U_A_max"),
        ("U_E_max", 150.0, r"main_drive\.U_E_max: .*R_E\*I_EN = 199.5 V"),
    ],
)
def test_cross_field_checks(mc5_copy: dict[str, Any], key: str, value: float, pattern: str) -> None:
    cfg = mc5_copy["main_drive"]
    cfg[key] = value
    with pytest.raises(ConfigError, match=pattern):
        from_mapping(DcSpindleDriveParams, cfg, "mc5.yaml", "main_drive")


def test_too_coarse_step_is_rejected(main_params: DcSpindleDriveParams) -> None:
    dt_max, why = dc.max_step(main_params)
    assert dt_max == pytest.approx(main_params.T_t / 10.0)  # the dead time binds with Table A-2
    assert "dead time" in why
    dc.check_step(main_params, dt_max, "run.yaml", "dt")  # the limit itself is allowed
    with pytest.raises(ConfigError, match=r"run\.yaml: dt: step 0.0004 s is too coarse .*allowed \(0, 0.000167\] s"):
        DcSpindleDrive(main_params, 4e-4, "run.yaml", "dt")
    for bad in (0.0, -1e-5, math.nan):
        with pytest.raises(ConfigError, match="finite number > 0"):
            dc.check_step(main_params, bad, "run.yaml", "dt")


def test_mechanics_rule_binds_for_a_stiff_gearbox(mc5_copy: dict[str, Any]) -> None:
    cfg = mc5_copy["main_drive"]
    cfg["c_G"] = 3.0e7  # 1000x stiffer gearbox -> ~9 kHz mode
    p = from_mapping(DcSpindleDriveParams, cfg, "mc5.yaml", "main_drive")
    dt_max, why = dc.max_step(p)
    assert "mechanics" in why
    M, D, K = dc.mechanics_matrices(p)
    w = np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    assert dt_max == pytest.approx(0.5 / w, rel=0.01)
    with pytest.raises(ConfigError, match="mechanics"):
        dc.check_step(p, 20e-6, "run.yaml", "dt")
