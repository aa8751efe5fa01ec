"""Lathe spindle drive of paper B (spec B.2-B.5) with the B.7 values: spec B.9 checks 2-5,
numerics, energy, errors. Parameters come from config/machines/lathe_b.yaml."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping
from mc_sim_core.yamlio import load_yaml
from mc_sim_drives import pwm_dc_spindle_drive
from mc_sim_drives.pwm_dc_spindle_drive import PwmDcSpindleDrive, PwmDcSpindleDriveParams

LATHE_YAML = Path(__file__).resolve().parents[3] / "config" / "machines" / "lathe_b.yaml"
RPM = 2.0 * math.pi / 60.0
DT = 20e-6
N_SPINDLE = 1000.0  # rpm, spec B.8
R_WP = 0.025  # m, spec B.7
# spec B.6 reference forces (N) -> cutting torques T_C = r_WP F_t (N·m)
T_C_1_02 = R_WP * 428.9  # d = 1 mm, f = 0.2 mm/rev: 10.72 N·m
T_C_2_02 = R_WP * 806.3  # d = 2 mm, f = 0.2 mm/rev: 20.16 N·m


def steps(t: float, dt: float = DT) -> int:
    return int(round(t / dt))


@pytest.fixture(scope="module")
def lathe_raw() -> dict[str, Any]:
    """The parsed lathe_b.yaml (do not mutate; use ``copy.deepcopy``)."""
    return load_yaml(LATHE_YAML)


def drive_cfg(raw: dict[str, Any]) -> dict[str, Any]:
    """A mutable copy of the ``spindle_drive`` mapping without the ``model`` selector."""
    return {k: v for k, v in copy.deepcopy(raw["spindle_drive"]).items() if k != "model"}


@pytest.fixture(scope="module")
def params(lathe_raw: dict[str, Any]) -> PwmDcSpindleDriveParams:
    assert lathe_raw["machine"] == "lathe_b" and lathe_raw["spindle_drive"]["model"] == "pwm_dc"
    return from_mapping(PwmDcSpindleDriveParams, drive_cfg(lathe_raw), str(LATHE_YAML), "spindle_drive")


def omega_1_set(p: PwmDcSpindleDriveParams, n_spindle_rpm: float = N_SPINDLE) -> float:
    """Motor speed set point (rad/s) for a spindle speed in rpm."""
    return n_spindle_rpm * RPM / p.Gamma


def settled(p: PwmDcSpindleDriveParams, T_C: float = 0.0, t: float = 0.7, dt: float = DT) -> PwmDcSpindleDrive:
    """Run-up to 1000 rpm without load (0.8 s), then ``t`` s under the cutting torque ``T_C``."""
    d = PwmDcSpindleDrive(p, dt)
    d.advance(steps(0.8, dt), omega_1_set(p), 0.0)
    d.advance(steps(t, dt), omega_1_set(p), T_C)
    return d


def record(d: PwmDcSpindleDrive, t: float, w1_set: float, T_C: float, every: int = 1) -> np.ndarray:
    """States after each chunk of ``every`` steps, rows = samples."""
    n = steps(t, d.dt) // every
    out = np.empty((n, pwm_dc_spindle_drive.N_STATES))
    for k in range(n):
        d.advance(every, w1_set, T_C)
        out[k] = d.state
    return out


def closed_loop_matrices(p: PwmDcSpindleDriveParams) -> tuple[np.ndarray, np.ndarray]:
    """Independent linearisation of spec B.2-B.5 about a slipping operating point (friction
    reduced to its viscous part, the Coulomb torques are constant there).

    x = [int_e, V_SM, I_S, phi_1, omega_1, phi_S, omega_S]; x' = A x + b T_C.
    """
    A = np.zeros((7, 7))
    A[0, 4] = -p.K_tach  # int_e' = e = V_C - K_tach omega_1
    u = np.zeros(7)
    u[0] = p.K_P / p.T_I
    u[4] = -p.K_P * p.K_tach
    A[1] = p.K_A * u / p.tau_PWM
    A[1, 1] -= 1.0 / p.tau_PWM
    A[1, 2] -= p.K_A * p.K_N / p.tau_PWM
    A[2, 1] = 1.0 / p.L
    A[2, 2] = -p.R / p.L
    A[2, 4] = -p.K_b / p.L
    A[3, 4] = 1.0
    T_SD = np.zeros(7)
    T_SD[3], T_SD[4], T_SD[5], T_SD[6] = p.K_C * p.Gamma, p.D_C * p.Gamma, -p.K_C, -p.D_C
    A[4] = -p.Gamma * T_SD / p.J_SM
    A[4, 2] += p.K_T / p.J_SM
    A[4, 4] -= p.B_SM / p.J_SM
    A[5, 6] = 1.0
    A[6] = T_SD / p.J_S
    A[6, 6] -= p.B_S / p.J_S
    b = np.zeros(7)
    b[6] = -1.0 / p.J_S
    return A, b


# --------------------------------------------------------------------------- structure


def test_state_names_and_indices_agree() -> None:
    assert len(pwm_dc_spindle_drive.STATE_NAMES) == len(set(pwm_dc_spindle_drive.STATE_NAMES)) == pwm_dc_spindle_drive.N_STATES
    for name in ("I_S", "V_SM", "u", "int_e", "phi_1", "omega_1", "phi_S", "omega_S", "T_SG", "T_SD", "T_f_SM",
                 "T_f_S", "sat_u", "omega_1_set", "T_C"):
        assert name in pwm_dc_spindle_drive.STATE_NAMES
    assert pwm_dc_spindle_drive.STATE_NAMES[pwm_dc_spindle_drive.I_S] == "I_S"
    assert pwm_dc_spindle_drive.STATE_NAMES[pwm_dc_spindle_drive.OMEGA_S] == "omega_S"
    assert pwm_dc_spindle_drive.STATE_NAMES[pwm_dc_spindle_drive.T_SD] == "T_SD"
    assert pwm_dc_spindle_drive.STATE_NAMES[pwm_dc_spindle_drive.T_C_IN] == "T_C"
    assert pwm_dc_spindle_drive.MODEL_NAME == "lathe_spindle"


def test_initial_state_at_rest_and_inputs_recorded(params: PwmDcSpindleDriveParams) -> None:
    s = pwm_dc_spindle_drive.initial_state(params)
    assert s.shape == (pwm_dc_spindle_drive.N_STATES,) and not np.any(s)
    d = PwmDcSpindleDrive(params, DT)
    d.advance(steps(0.2), 0.0, 0.0)
    assert d.omega_1 == 0.0 and d.phi_S == 0.0 and d.I_S == 0.0 and d.V_SM == 0.0
    # a load below the spindle breakaway torque (stick_ratio * T_SF = 1.3 N·m) holds it at rest
    d.advance(steps(0.2), 0.0, 1.2)
    assert d.omega_S == 0.0 and d.phi_S == 0.0
    assert d.value("T_f_S") == pytest.approx(-1.2)  # friction balances the load while sticking
    assert d.value("T_C") == 1.2 and d.value("omega_1_set") == 0.0
    assert d.finite_check() is None
    assert d.t == pytest.approx(0.4)


def test_step_and_advance_are_bit_identical(params: PwmDcSpindleDriveParams) -> None:
    a = PwmDcSpindleDrive(params, DT)
    b = PwmDcSpindleDrive(params, DT)
    for _ in range(3000):
        a.step(omega_1_set(params), 3.0)
    b.advance(3000, omega_1_set(params), 3.0)
    assert np.array_equal(a.state, b.state)
    a.reset()
    assert not np.any(a.state) and a.steps == 0


# --------------------------------------------------------------------------- speed loop


def test_run_up_saturates_with_integrator_stop_and_settles(params: PwmDcSpindleDriveParams) -> None:
    p = params
    d = PwmDcSpindleDrive(p, DT)
    X = record(d, 1.0, omega_1_set(p), 0.0, every=50)  # 1 ms samples
    sat, u, ie = X[:, pwm_dc_spindle_drive.SAT_U], X[:, pwm_dc_spindle_drive.U], X[:, pwm_dc_spindle_drive.INT_E]
    # first 0.5 s: u at the +u_max limit, integrator stopped (clamping) at exactly 0
    first = slice(0, 500)
    assert np.all(sat[first] == 1.0) and np.all(u[first] == p.u_max)
    assert np.all(ie[first] == 0.0)
    assert np.all(np.abs(u) <= p.u_max)
    # with u = u_max, after the electrical transient: V = K_A (u_max - K_N I) = R I + K_b omega_1,
    # so I = (K_A u_max - K_b omega_1) / (R + K_A K_N): 46 A at rest, falling with the EMF
    quasi = slice(50, 500)
    I_qs = (p.K_A * p.u_max - p.K_b * X[quasi, pwm_dc_spindle_drive.OMEGA_1]) / (p.R + p.K_A * p.K_N)
    assert np.allclose(X[quasi, pwm_dc_spindle_drive.I_S], I_qs, rtol=0.01)
    assert I_qs[0] > 40.0 and I_qs[-1] < 25.0
    # little overshoot (< 0.2 %) and zero steady-state error
    target = N_SPINDLE * RPM
    assert np.max(X[:, pwm_dc_spindle_drive.OMEGA_S]) < 1.002 * target
    assert d.omega_S == pytest.approx(target, rel=1e-7)
    assert d.omega_1 == pytest.approx(target / p.Gamma, rel=1e-7)  # omega_S = Gamma omega_1 (B.9 check 3)


# --------------------------------------------------------------------------- B.9 check 2: belt


def test_belt_stiffness_is_derived_and_preload_free(params: PwmDcSpindleDriveParams, lathe_raw: dict[str, Any]) -> None:
    p = params
    assert p.K_C == pytest.approx(2.0 * p.K_B * p.r_S2**2) and p.K_C == pytest.approx(4.0e4)
    assert p.Gamma == pytest.approx(0.5)
    # neither K_C nor a preload P_0 is a parameter
    for key in ("K_C", "P_0", "Gamma"):
        cfg = drive_cfg(lathe_raw)
        cfg[key] = 1.0
        with pytest.raises(ConfigError, match=rf"spindle_drive\.{key}: unknown key"):
            from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
    # steady twist = T_SD / K_C with T_SD = T_C + B_S omega_S + T_SF
    d = settled(p, T_C_1_02)
    T_SD = T_C_1_02 + p.B_S * d.omega_S + p.T_SF
    assert d.T_SD == pytest.approx(T_SD, rel=1e-7)
    assert d.twist == pytest.approx(T_SD / p.K_C, rel=1e-6)
    assert d.twist == pytest.approx(pwm_dc_spindle_drive.steady_twist(p, N_SPINDLE * RPM, T_C_1_02), rel=1e-6)
    # half the belt stiffness K_B: K_C halves, the twist doubles, the current does not change
    cfg = drive_cfg(lathe_raw)
    cfg["K_B"] = p.K_B / 2.0
    p2 = from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
    d2 = settled(p2, T_C_1_02)
    assert d2.twist == pytest.approx(2.0 * d.twist, rel=1e-6)
    assert d2.I_S == pytest.approx(d.I_S, rel=1e-7)


# --------------------------------------------------------------------------- B.9 check 3: current


def test_steady_state_current_formula_value(params: PwmDcSpindleDriveParams) -> None:
    # spec B.9 check 3: 7.95 A for T_C = 10.72 N·m at 1000 rpm
    assert pwm_dc_spindle_drive.steady_state_current(params, N_SPINDLE * RPM, 10.72) == pytest.approx(7.95, abs=0.005)


@pytest.mark.parametrize("T_C", [0.0, T_C_1_02, T_C_2_02])
def test_settled_current_matches_formula(params: PwmDcSpindleDriveParams, T_C: float) -> None:
    p = params
    d = settled(p, T_C)
    I_ref = pwm_dc_spindle_drive.steady_state_current(p, N_SPINDLE * RPM, T_C)
    assert d.I_S == pytest.approx(I_ref, rel=0.005)
    # electrical steady state: V_SM = R I + K_b omega_1 and the amplifier equation
    assert d.V_SM == pytest.approx(p.R * d.I_S + p.K_b * d.omega_1, rel=1e-6)
    assert d.V_SM == pytest.approx(p.K_A * (d.u - p.K_N * d.I_S), rel=1e-6)
    assert d.value("sat_u") == 0.0


def test_motor_coulomb_friction_enters_the_current(params: PwmDcSpindleDriveParams, lathe_raw: dict[str, Any]) -> None:
    cfg = drive_cfg(lathe_raw)
    cfg["T_SMF"] = 0.5  # spec B.7: "then 0.5 N·m"
    p = from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
    d = settled(p, T_C_1_02)
    ref = pwm_dc_spindle_drive.steady_state_current(p, N_SPINDLE * RPM, T_C_1_02)
    assert ref - pwm_dc_spindle_drive.steady_state_current(params, N_SPINDLE * RPM, T_C_1_02) == pytest.approx(0.5 / p.K_T)
    assert d.I_S == pytest.approx(ref, rel=0.005)
    assert d.value("T_f_SM") == pytest.approx(p.T_SMF + p.B_SM * d.omega_1, rel=1e-7)


# --------------------------------------------------------------------------- B.9 checks 4 and 5: load step


@pytest.fixture(scope="module")
def load_steps(params: PwmDcSpindleDriveParams) -> dict[float, np.ndarray]:
    """Settled at 1000 rpm under T_C0 = 5 N·m, then a load step by dT; 0.6 s of every step."""
    out = {}
    base = settled(params, 5.0)
    for dT in (2.5, 5.0):
        d = PwmDcSpindleDrive(params, DT)
        d.state[:] = base.state
        out[dT] = record(d, 0.6, omega_1_set(params), 5.0 + dT)
    return out


def test_pi_removes_speed_error_and_dip_scales_with_load(params: PwmDcSpindleDriveParams,
                                                         load_steps: dict[float, np.ndarray]) -> None:
    p = params
    target = N_SPINDLE * RPM
    dips = {}
    for dT, X in load_steps.items():
        w = X[:, pwm_dc_spindle_drive.OMEGA_S]
        dips[dT] = target - w.min()
        assert dips[dT] > 0.0
        assert w.min() > 0.99 * target  # dip well below 1 %
        assert w[-1] == pytest.approx(target, rel=1e-6)  # PI: zero steady speed error
        assert X[-1, pwm_dc_spindle_drive.I_S] == pytest.approx(pwm_dc_spindle_drive.steady_state_current(p, target, 5.0 + dT), rel=1e-4)
        assert np.all(X[:, pwm_dc_spindle_drive.SAT_U] == 0.0)  # linear range: u never saturates
    assert dips[5.0] / dips[2.5] == pytest.approx(2.0, rel=0.05)


def test_dip_matches_linearised_closed_loop(params: PwmDcSpindleDriveParams, load_steps: dict[float, np.ndarray]) -> None:
    """Spindle-speed step response of the linearised loop x' = A x + b dT, via eigen-decomposition."""
    A, b = closed_loop_matrices(params)
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, b)  # modal input
    t = (np.arange(load_steps[5.0].shape[0]) + 1) * DT
    # x(t) = V diag((exp(lam t) - 1) / lam) c  (A is non-singular: the PI integrator pins omega)
    x = ((V[6] * c)[None, :] * (np.expm1(np.outer(t, lam)) / lam)[:, :]).sum(axis=1).real * 5.0
    sim = load_steps[5.0][:, pwm_dc_spindle_drive.OMEGA_S] - N_SPINDLE * RPM
    assert sim.min() == pytest.approx(x.min(), rel=0.02)
    assert t[np.argmin(sim)] == pytest.approx(t[np.argmin(x)], abs=5e-4)
    assert np.max(np.abs(sim - x)) < 0.02 * abs(x.min())


def spectral_peak(x: np.ndarray, dt: float, f_lo: float = 40.0, f_hi: float = 400.0) -> float:
    """Frequency (Hz) of the largest peak of the polynomial-detrended, Hann-windowed signal."""
    t = np.arange(x.size) * dt
    r = x - np.polyval(np.polyfit(t, x, 5), t)
    n_fft = 1 << 18
    F = np.abs(np.fft.rfft(r * np.hanning(r.size), n_fft))
    f = np.fft.rfftfreq(n_fft, dt)
    m = (f > f_lo) & (f < f_hi)
    return float(f[m][np.argmax(F[m])])


def test_two_mass_mode_in_load_step_transient(params: PwmDcSpindleDriveParams,
                                              load_steps: dict[float, np.ndarray]) -> None:
    p = params
    f_formula = pwm_dc_spindle_drive.resonance_hz(p)
    assert f_formula == pytest.approx(math.sqrt(p.K_C * (p.Gamma**2 / p.J_SM + 1.0 / p.J_S)) / (2 * math.pi))
    assert f_formula == pytest.approx(114.4, abs=0.1)
    X = load_steps[5.0][: steps(0.15)]
    f_speed = spectral_peak(X[:, pwm_dc_spindle_drive.OMEGA_S], DT)
    f_current = spectral_peak(X[:, pwm_dc_spindle_drive.I_S], DT)
    # spec B.9 check 5: the mode near 114 Hz (5 %)
    assert f_speed == pytest.approx(f_formula, rel=0.05)
    assert f_current == pytest.approx(f_formula, rel=0.05)
    # the speed loop shifts it slightly upwards: it is the lightly damped closed-loop pole
    lam = np.linalg.eigvals(closed_loop_matrices(p)[0])
    osc = lam[(lam.imag > 2 * math.pi * 60) & (lam.imag < 2 * math.pi * 160)]
    assert osc.size == 1
    f_cl = float(osc[0].imag) / (2 * math.pi)
    assert f_cl > f_formula
    assert f_speed == pytest.approx(f_cl, rel=0.01)
    assert f_current == pytest.approx(f_cl, rel=0.01)


# --------------------------------------------------------------------------- energy


def test_energy_balance_run_up_and_load(params: PwmDcSpindleDriveParams) -> None:
    """Electrical input = copper + friction + belt damping + load work + stored energy change."""
    p = params
    d = PwmDcSpindleDrive(p, DT)
    X = np.vstack([pwm_dc_spindle_drive.initial_state(p)[None, :], record(d, 0.5, omega_1_set(p), 0.0),
                   record(d, 0.4, omega_1_set(p), T_C_1_02)])
    new, old = X[1:], X[:-1]
    w1 = 0.5 * (new[:, pwm_dc_spindle_drive.OMEGA_1] + old[:, pwm_dc_spindle_drive.OMEGA_1])  # mid-step speeds (symplectic Euler)
    wS = 0.5 * (new[:, pwm_dc_spindle_drive.OMEGA_S] + old[:, pwm_dc_spindle_drive.OMEGA_S])
    I = new[:, pwm_dc_spindle_drive.I_S]
    E_in = DT * np.sum(new[:, pwm_dc_spindle_drive.V_SM] * I)
    E_cu = DT * np.sum(p.R * I**2)
    E_fric = DT * np.sum(new[:, pwm_dc_spindle_drive.T_F_SM] * w1 + new[:, pwm_dc_spindle_drive.T_F_S] * wS)
    E_damp = DT * np.sum(p.D_C * (p.Gamma * old[:, pwm_dc_spindle_drive.OMEGA_1] - old[:, pwm_dc_spindle_drive.OMEGA_S]) * (p.Gamma * w1 - wS))
    E_load = DT * np.sum(new[:, pwm_dc_spindle_drive.T_C_IN] * wS)
    s = X[-1]
    E_kin = 0.5 * p.J_SM * s[pwm_dc_spindle_drive.OMEGA_1] ** 2 + 0.5 * p.J_S * s[pwm_dc_spindle_drive.OMEGA_S] ** 2
    E_spring = 0.5 * p.K_C * (p.Gamma * s[pwm_dc_spindle_drive.PHI_1] - s[pwm_dc_spindle_drive.PHI_S]) ** 2
    E_mag = 0.5 * p.L * s[pwm_dc_spindle_drive.I_S] ** 2
    assert E_kin > 0.3 * E_in and E_load > 0.1 * E_in and E_cu > 0.05 * E_in and E_fric > 0.05 * E_in
    # the discrete balance closes far inside the 1 % asked for (about 1e-6 at 20 µs)
    assert E_in == pytest.approx(E_cu + E_fric + E_damp + E_load + E_kin + E_spring + E_mag, rel=1e-4)
    # without the damping, spring and magnetic terms it still closes to 1 % (they are small)
    assert E_in == pytest.approx(E_cu + E_fric + E_load + E_kin, rel=0.01)


# --------------------------------------------------------------------------- numerics


def _transient(p: PwmDcSpindleDriveParams, dt: float) -> np.ndarray:
    """Run-up to 1000 rpm, T_C = 10.72 N·m load step at 0.7 s; (omega_S, phi_S, I_S) every 5 ms to 0.8 s."""
    d = PwmDcSpindleDrive(p, dt)
    out = []
    for k in range(160):
        d.advance(int(round(0.005 / dt)), omega_1_set(p), T_C_1_02 if k * 0.005 >= 0.7 else 0.0)
        out.append((d.omega_S, d.phi_S, d.I_S))
    return np.array(out)


def test_step_size_convergence(params: PwmDcSpindleDriveParams) -> None:
    r20, r10, r5 = (_transient(params, dt) for dt in (20e-6, 10e-6, 5e-6))
    e1 = np.max(np.abs(r20 - r10), axis=0)
    e2 = np.max(np.abs(r10 - r5), axis=0)
    # first order (or better): halving dt at least roughly halves the difference
    assert np.all(e2 < 0.6 * e1)
    assert np.all(e2 > 0.3 * e1)
    # absolute accuracy at 20 µs: speed within 0.05 rad/s (of 105), angle within 5 mrad, current within 0.05 A
    assert e1[0] < 0.05 and e1[1] < 5e-3 and e1[2] < 0.05


def test_finite_check_names_first_bad_state(params: PwmDcSpindleDriveParams) -> None:
    d = PwmDcSpindleDrive(params, DT)
    d.advance(100, omega_1_set(params), 0.0)
    assert d.finite_check() is None
    d.state[pwm_dc_spindle_drive.T_SD] = math.inf
    d.state[pwm_dc_spindle_drive.OMEGA_S] = math.nan
    assert d.finite_check() == "omega_S"  # first in STATE_NAMES order
    d.state[pwm_dc_spindle_drive.OMEGA_S] = 0.0
    assert d.finite_check() == "T_SD"
    d.reset()
    d.state[pwm_dc_spindle_drive.PHI_S] = math.nan
    d.advance(1, omega_1_set(params), 0.0)  # the NaN spreads through the belt torque to the motor ...
    assert d.finite_check() == "phi_1"
    d.advance(1, omega_1_set(params), 0.0)  # ... and through the speed loop to the current
    assert d.finite_check() == "I_S"


# --------------------------------------------------------------------------- step-size and configuration errors


def test_too_coarse_step_is_rejected(params: PwmDcSpindleDriveParams) -> None:
    dt_max, why = pwm_dc_spindle_drive.max_step(params)
    assert dt_max == pytest.approx(params.tau_PWM / 10.0)  # the PWM lag binds with spec B.7
    assert "PWM lag" in why
    pwm_dc_spindle_drive.check_step(params, dt_max, "run.yaml", "sim.dt")  # the limit itself is allowed
    with pytest.raises(ConfigError, match=r"run\.yaml: sim\.dt: step 0.0001 s is too coarse .*allowed \(0, 5e-05\] s"):
        PwmDcSpindleDrive(params, 1e-4, "run.yaml", "sim.dt")
    for bad in (0.0, -1e-5, math.nan):
        with pytest.raises(ConfigError, match="finite number > 0"):
            pwm_dc_spindle_drive.check_step(params, bad, "run.yaml", "sim.dt")


def test_mechanics_rule_binds_for_a_stiff_belt(lathe_raw: dict[str, Any]) -> None:
    cfg = drive_cfg(lathe_raw)
    cfg["K_B"] = 2.0e10  # 10^4 x stiffer belt -> 11.4 kHz mode
    p = from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
    dt_max, why = pwm_dc_spindle_drive.max_step(p)
    assert "mechanics" in why
    assert dt_max == pytest.approx(0.5 / (2 * math.pi * pwm_dc_spindle_drive.resonance_hz(p)), rel=0.01)
    with pytest.raises(ConfigError, match=r"dt: .*mechanics"):
        pwm_dc_spindle_drive.check_step(p, 20e-6, "run.yaml", "dt")


@pytest.mark.parametrize(
    ("key", "value", "pattern"),
    [
        ("J_SM", -0.04, r"spindle_drive\.J_SM: -0.04 is outside the allowed range \(0, 1000\] kg·m²"),
        ("T_SF", -1.0, r"spindle_drive\.T_SF: -1.0 is outside the allowed range \[0, 10000\] N·m"),
        ("stick_ratio", 0.9, r"spindle_drive\.stick_ratio: 0.9 is outside the allowed range \[1, 10\]"),
        ("K_B", "2e6", r"spindle_drive\.K_B: expected a number in \(0, 1e\+11\] N/m"),
    ],
)
def test_parameter_range_errors_name_file_and_key(lathe_raw: dict[str, Any], key: str, value: Any, pattern: str) -> None:
    cfg = drive_cfg(lathe_raw)
    cfg[key] = value
    with pytest.raises(ConfigError, match=pattern) as ei:
        from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
    assert str(ei.value).startswith(str(LATHE_YAML)) and ei.value.key == f"spindle_drive.{key}"


def test_missing_key_and_optional_defaults(lathe_raw: dict[str, Any]) -> None:
    cfg = drive_cfg(lathe_raw)
    del cfg["r_S2"]
    with pytest.raises(ConfigError, match=r"spindle_drive\.r_S2: missing required key .*\(0, 10\] m"):
        from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
    cfg = drive_cfg(lathe_raw)
    del cfg["D_C"], cfg["stick_ratio"], cfg["omega_eps"]
    p = from_mapping(PwmDcSpindleDriveParams, cfg, str(LATHE_YAML), "spindle_drive")
    assert p.D_C == 0.0 and p.stick_ratio == 1.3 and p.omega_eps == 1e-3
