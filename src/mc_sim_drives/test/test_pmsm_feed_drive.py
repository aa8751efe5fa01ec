"""x feed drive (spec A.5) with the Table A-2 values: following error, currents, stick, errors."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import from_mapping
from mc_sim_drives import pmsm_feed_drive
from mc_sim_drives.pmsm_feed_drive import PmsmFeedDrive, PmsmFeedDriveParams

DT = 20e-6


def steps(t: float, dt: float = DT) -> int:
    return int(round(t / dt))


def steady_current(p: PmsmFeedDriveParams, v: float, F_load: float) -> float:
    """Motor current at constant table velocity v > 0: friction + load reflected through screw and belt."""
    r = p.h_s / (2.0 * math.pi)
    F_table = p.F_C_T + p.d_T * v + F_load
    M_screw = r * F_table + p.M_C_S
    return (M_screw / p.i_BF + p.M_C_MF) / p.k_T


def test_state_names_and_indices_agree() -> None:
    assert len(pmsm_feed_drive.STATE_NAMES) == len(set(pmsm_feed_drive.STATE_NAMES)) == pmsm_feed_drive.N_STATES
    for name in ("I_MF", "I_set", "omega_MF_set", "phi_MF", "omega_MF", "phi_S", "omega_S", "x_T", "v_T", "F_S",
                 "int_n"):
        assert name in pmsm_feed_drive.STATE_NAMES
    assert pmsm_feed_drive.STATE_NAMES[pmsm_feed_drive.X_T] == "x_T" and pmsm_feed_drive.STATE_NAMES[pmsm_feed_drive.I_SET] == "I_set"


def test_rest_stays_at_rest(feed_params: PmsmFeedDriveParams) -> None:
    d = PmsmFeedDrive(feed_params, DT)
    d.advance(steps(0.5), 0.0, 0.0)
    assert d.x_T == 0.0 and d.v_T == 0.0 and d.I_MF == 0.0
    # a process force below the table's breakaway force (1.3 * 200 N) is held by stiction
    # plus the slightly compressed screw; the table barely moves
    d.advance(steps(0.5), 0.0, 150.0)
    assert abs(d.x_T) < 2e-6
    assert d.finite_check() is None


def test_ramp_following_error_is_v_over_Kv(feed_params: PmsmFeedDriveParams) -> None:
    """A.9 check 4: the steady following error at 12 mm/s is v_f/K_v = 0.72 mm."""
    p = feed_params
    v = 0.012
    d = PmsmFeedDrive(p, DT)
    d.advance_ramp(steps(1.5), 0.0, v)
    x_set = v * d.t
    err = x_set - d.x_T
    assert err == pytest.approx(v / p.K_v, rel=0.02)
    # the remaining difference is the one-sample offset of the set point (v*dt) only
    assert err == pytest.approx(v / p.K_v - v * DT, rel=1e-5)
    assert d.v_T == pytest.approx(v, rel=1e-6)
    assert d.omega_MF == pytest.approx(v * 2.0 * math.pi / p.h_s * p.i_BF, rel=1e-6)


@pytest.mark.parametrize(("v", "F_load"), [(0.012, 0.0), (0.012, 1000.0), (0.0096, 122.0)])
def test_steady_current_under_constant_load(feed_params: PmsmFeedDriveParams, v: float, F_load: float) -> None:
    p = feed_params
    d = PmsmFeedDrive(p, DT)
    d.advance_ramp(steps(0.4), 0.0, v, 0.0)
    d.advance_ramp(steps(1.0), v * d.t, v, F_load)
    expected = steady_current(p, v, F_load)
    assert d.I_MF == pytest.approx(expected, rel=0.005)
    assert d.I_set == pytest.approx(expected, rel=0.005)
    # screw force carries friction + load; friction on the table is Coulomb + viscous
    assert d.F_S == pytest.approx(p.F_C_T + p.d_T * v + F_load, rel=1e-4)
    assert d.value("F_f_T") == pytest.approx(p.F_C_T + p.d_T * v, rel=1e-9)


def test_negative_direction_is_symmetric(feed_params: PmsmFeedDriveParams) -> None:
    p = feed_params
    v = -0.012
    d = PmsmFeedDrive(p, DT)
    d.advance_ramp(steps(1.5), 0.0, v, -500.0)
    assert d.v_T == pytest.approx(v, rel=1e-6)
    assert d.I_MF == pytest.approx(-steady_current(p, -v, 500.0), rel=0.005)


def test_position_step_settles_and_table_sticks(feed_params: PmsmFeedDriveParams) -> None:
    p = feed_params
    d = PmsmFeedDrive(p, DT)
    d.advance(steps(0.7), 1e-3)
    assert d.x_T == pytest.approx(1e-3, abs=1e-6)  # within 1 µm of the target
    assert d.v_T == 0.0  # held by stiction (Karnopp stick, v set exactly to 0)
    assert abs(d.I_MF) < p.I_max
    assert d.x_T <= 1e-3 * 1.001  # the P position loop does not overshoot noticeably


def test_current_limit_and_anti_windup(feed_params: PmsmFeedDriveParams) -> None:
    p = feed_params
    d = PmsmFeedDrive(p, DT)
    I_peak = 0.0
    for _ in range(30):
        d.advance(steps(0.01), 0.05)  # 50 mm step: saturates the current set point
        I_peak = max(I_peak, abs(d.I_set))
    assert I_peak == p.I_max
    d.advance(steps(1.5), 0.05)
    assert d.x_T == pytest.approx(0.05, abs=2e-6)
    assert d.finite_check() is None


def _ramp_transient(p: PmsmFeedDriveParams, dt: float) -> np.ndarray:
    d = PmsmFeedDrive(p, dt)
    out = []
    m = int(round(0.005 / dt))
    for k in range(100):
        d.advance_ramp(m, 0.012 * d.t, 0.012, 500.0 if k * 0.005 >= 0.3 else 0.0)
        out.append((d.x_T, d.v_T))
    return np.array(out)


def test_step_size_convergence(feed_params: PmsmFeedDriveParams) -> None:
    r20, r10, r5 = (_ramp_transient(feed_params, dt) for dt in (20e-6, 10e-6, 5e-6))
    e1 = np.max(np.abs(r20 - r10), axis=0)
    e2 = np.max(np.abs(r10 - r5), axis=0)
    assert np.all(e2 < 0.75 * e1) and np.all(e2 > 0.25 * e1)
    assert e1[0] < 1e-6 and e1[1] < 2e-5  # 20 µs: position within 1 µm, speed within 0.02 mm/s


def test_step_and_advance_are_bit_identical(feed_params: PmsmFeedDriveParams) -> None:
    a = PmsmFeedDrive(feed_params, DT)
    b = PmsmFeedDrive(feed_params, DT)
    for _ in range(2000):
        a.step(1e-4, 50.0)
    b.advance(2000, 1e-4, 50.0)
    assert np.array_equal(a.state, b.state)


def test_finite_check(feed_params: PmsmFeedDriveParams) -> None:
    d = PmsmFeedDrive(feed_params, DT)
    assert d.finite_check() is None
    d.state[pmsm_feed_drive.V_T] = math.nan
    assert d.finite_check() == "v_T"


def test_config_errors(mc5_copy: dict[str, Any]) -> None:
    base = mc5_copy["feed_x"]
    bad = dict(base, m_T=-400.0)
    with pytest.raises(ConfigError, match=r"mc5\.yaml: feed_x\.m_T: -400.0 is outside the allowed range \(0, 100000\] kg"):
        from_mapping(PmsmFeedDriveParams, bad, "mc5.yaml", "feed_x")
    bad = dict(base, K_V=16.7)
    with pytest.raises(ConfigError, match=r"feed_x\.K_V: unknown key; allowed keys here: .*K_v"):
        from_mapping(PmsmFeedDriveParams, bad, "mc5.yaml", "feed_x")
    bad = dict(base)
    del bad["h_s"]
    with pytest.raises(ConfigError, match=r"feed_x\.h_s: missing required key \(ball screw lead"):
        from_mapping(PmsmFeedDriveParams, bad, "mc5.yaml", "feed_x")
    bad = dict(base, M_0=30.0)
    with pytest.raises(ConfigError, match=r"feed_x\.M_0: .*k_T\*I_max = 22 N·m"):
        from_mapping(PmsmFeedDriveParams, bad, "mc5.yaml", "feed_x")
    bad = dict(base, c_x="1.5e8")  # PyYAML reads 1.5e8 (no exponent sign) as a string
    with pytest.raises(ConfigError, match=r"feed_x\.c_x: expected a number"):
        from_mapping(PmsmFeedDriveParams, bad, "mc5.yaml", "feed_x")


def test_too_coarse_step_is_rejected(feed_params: PmsmFeedDriveParams) -> None:
    dt_max, why = pmsm_feed_drive.max_step(feed_params)
    assert dt_max == pytest.approx(1e-4) and "current loop" in why
    pmsm_feed_drive.check_step(feed_params, 1e-4, "run.yaml", "dt")
    with pytest.raises(ConfigError, match=r"run\.yaml: dt: step 0.0002 s is too coarse for the x feed drive"):
        PmsmFeedDrive(feed_params, 2e-4, "run.yaml", "dt")
    with pytest.raises(ConfigError, match="finite number > 0"):
        pmsm_feed_drive.check_step(feed_params, math.inf, "run.yaml", "dt")
