"""Turning-force regression of paper B (spec B.6, eq. (28) and Table 1): spec B.9 checks 1
and 6, the out-of-range policies, the feed-rate input, the insert-fracture fault and the
configuration errors. Presets come from config/turning_models.yaml."""

from __future__ import annotations

import copy
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError, McSimError
from mc_sim_core.params import from_mapping
from mc_sim_core.yamlio import load_yaml
from mc_sim_process import turning as tu
from mc_sim_process.turning import (
    InsertFracture,
    RegressionRangeError,
    RegressionRangeWarning,
    TurningForceParams,
    TurningProcess,
    tangential_force,
)

CONFIG = Path(__file__).resolve().parents[3] / "config"
MODELS_YAML = CONFIG / "turning_models.yaml"
LATHE_YAML = CONFIG / "machines" / "lathe_b.yaml"
MM = 1e-3  # m per mm
RPM = 2.0 * math.pi / 60.0
OMEGA = 1000.0 * RPM  # spindle speed of spec B.8, rad/s


@pytest.fixture(scope="module")
def presets_raw() -> dict[str, Any]:
    return load_yaml(MODELS_YAML)


@pytest.fixture(scope="module")
def eq28() -> TurningForceParams:
    return tu.load_preset(MODELS_YAML, "eq28")


@pytest.fixture(scope="module")
def table1() -> TurningForceParams:
    return tu.load_preset(MODELS_YAML, "table1_full")


@pytest.fixture(scope="module")
def r_WP() -> float:
    raw = load_yaml(LATHE_YAML)
    assert raw["turning"]["force_model"] == tu.DEFAULT_PRESET == "eq28"
    return float(raw["turning"]["r_WP"])


def with_policy(p: TurningForceParams, policy: str) -> TurningForceParams:
    import dataclasses

    return dataclasses.replace(p, out_of_range=policy)


# --------------------------------------------------------------------------- B.9 check 1


@pytest.mark.parametrize(
    ("d_mm", "f_mm", "F_ref"),
    [(1.0, 0.1, 208.1), (1.0, 0.2, 428.9), (2.0, 0.2, 806.3), (2.0, 0.3, 1071.5), (1.0, 0.5, 800.6)],
)
def test_reference_forces(eq28: TurningForceParams, d_mm: float, f_mm: float, F_ref: float) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # all inside the box: no warning
        F = tangential_force(eq28, d_mm * MM, f_mm * MM)
    assert F == pytest.approx(F_ref, rel=1e-3)


def test_hand_evaluation_of_eq28_at_1mm_01mm(eq28: TurningForceParams) -> None:
    # spec B.6: x1 = 0, x2 = ln 0.1; y = 8.2748 - 8.2476 + 11.8163 - 6.5058 = 5.3377
    x2 = math.log(0.1)
    y = 8.2748 + 3.5819 * x2 + 2.2287 * x2**2 + 0.5329 * x2**3
    assert y == pytest.approx(5.3377, abs=2e-4)  # the spec rounds each term to 4 decimals
    assert tu.log_force_mm(eq28, 1.0, 0.1) == pytest.approx(y, abs=1e-12)
    # SI interface: metres give the same value as millimetres inside
    assert tangential_force(eq28, 1e-3, 1e-4) == pytest.approx(math.exp(y), rel=1e-12)


def test_x1_terms_vanish_at_1mm(eq28: TurningForceParams, table1: TurningForceParams) -> None:
    """At d = 1 mm the two presets differ only by their constants (8.2858 vs 8.2748)."""
    assert table1.c_x1x1 == pytest.approx(-0.02923) and table1.c_x1x1x1 == pytest.approx(0.0934)
    assert eq28.c_x1x1 == 0.0 and eq28.c_x1x1x1 == 0.0
    for f_mm in (0.1, 0.17, 0.25, 0.4, 0.5):
        ratio = tangential_force(table1, MM, f_mm * MM) / tangential_force(eq28, MM, f_mm * MM)
        assert ratio == pytest.approx(math.exp(8.2858 - 8.2748), rel=1e-12)
    # away from d = 1 mm the x1 terms matter
    assert tangential_force(table1, 2 * MM, 0.2 * MM) != pytest.approx(
        math.exp(8.2858 - 8.2748) * tangential_force(eq28, 2 * MM, 0.2 * MM), rel=1e-3)


def test_cutting_torque_is_r_WP_times_force(eq28: TurningForceParams, r_WP: float) -> None:
    proc = TurningProcess(eq28, r_WP)
    F_t, T_C = proc.evaluate(1 * MM, 0.2 * MM, OMEGA, 1.0)
    assert F_t == pytest.approx(428.9, rel=1e-3)
    assert T_C == pytest.approx(0.025 * F_t, rel=1e-12) and T_C == pytest.approx(10.72, rel=1e-3)
    assert (proc.F_t, proc.T_C) == (F_t, T_C)


# --------------------------------------------------------------------------- B.9 check 6: monotonicity


@pytest.mark.parametrize("preset", ["eq28", "table1_full"])
def test_monotonic_inside_the_box(preset: str) -> None:
    p = tu.load_preset(MODELS_YAML, preset)
    d = np.linspace(p.d_min_mm, p.d_max_mm, 61)
    f = np.linspace(p.f_min_mm, p.f_max_mm, 81)
    D, Fd = np.meshgrid(d, f, indexing="ij")
    F = np.exp(tu.log_force_mm(p, D, Fd))
    assert np.all(np.diff(F, axis=0) > 0.0)  # increasing in d
    assert np.all(np.diff(F, axis=1) > 0.0)  # increasing in f
    a = tu.local_exponents(p, D * MM, Fd * MM)
    assert np.all(a.d > 0.0) and np.all(a.f > 0.0)
    # the local exponents are the log-log slopes of F_t (central differences, h = 1e-5)
    h = 1e-5
    num_d = (tu.log_force_mm(p, D * math.exp(h), Fd) - tu.log_force_mm(p, D * math.exp(-h), Fd)) / (2 * h)
    num_f = (tu.log_force_mm(p, D, Fd * math.exp(h)) - tu.log_force_mm(p, D, Fd * math.exp(-h))) / (2 * h)
    assert np.allclose(a.d, num_d, atol=1e-7) and np.allclose(a.f, num_f, atol=1e-7)


def test_local_exponents_quoted_in_spec(eq28: TurningForceParams) -> None:
    a_f = [tu.local_exponents(eq28, MM, f * MM).f for f in (0.05, 0.1, 0.2, 0.4)]
    assert a_f[0] == pytest.approx(4.6, abs=0.05)  # steep below the box ...
    assert a_f[1] == pytest.approx(1.8, abs=0.05)
    assert a_f[2] == pytest.approx(0.55, abs=0.01)  # ... 0.53-0.84 inside
    assert a_f[3] == pytest.approx(0.84, abs=0.01)
    assert math.exp(tu.log_force_mm(eq28, 1.0, 0.05)) == pytest.approx(25.0, abs=1.0)  # "only 25 N"


def test_monotonicity_limits_of_eq28(eq28: TurningForceParams) -> None:
    """Spec B.6: increasing in d for f > 0.009 mm/rev, and in f for d > 0.2 mm."""
    f0 = math.exp(-eq28.c_x1 / eq28.c_x1x2)  # d ln F / d ln d = c_x1 + c_x1x2 ln f = 0
    assert f0 == pytest.approx(0.009, abs=0.0005)
    assert tu.local_exponents(eq28, MM, 0.98 * f0 * MM).d < 0.0 < tu.local_exponents(eq28, MM, 1.02 * f0 * MM).d
    f_grid = np.exp(np.linspace(math.log(1e-3), math.log(10.0), 4001)) * MM
    assert np.min(tu.local_exponents(eq28, 0.21 * MM, f_grid).f) > 0.0
    assert np.min(tu.local_exponents(eq28, 0.19 * MM, f_grid).f) < 0.0


# --------------------------------------------------------------------------- engagement, feed rate


def test_no_force_when_not_engaged(eq28: TurningForceParams, r_WP: float) -> None:
    proc = TurningProcess(with_policy(eq28, "refuse"), r_WP)  # not even "refuse" complains
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for d, f in ((0.0, 0.2 * MM), (1 * MM, 0.0), (-1 * MM, 0.2 * MM), (1 * MM, -0.1 * MM)):
            assert tangential_force(eq28, d, f) == 0.0
            assert proc.evaluate(d, f, OMEGA, 1.0) == (0.0, 0.0)
        # a spindle at rest or turning backwards does not cut
        assert proc.evaluate(1 * MM, 0.2 * MM, 0.0, 1.0) == (0.0, 0.0)
        assert proc.evaluate(1 * MM, 0.2 * MM, -OMEGA, 1.0) == (0.0, 0.0)
    assert proc.out_of_range_count == 0 and not proc.warned


def test_feed_per_rev_from_feed_rate(eq28: TurningForceParams, r_WP: float) -> None:
    # 2 mm/s at 600 rpm (10 rev/s) is 0.2 mm/rev
    assert tu.feed_per_rev(2e-3, 600.0 * RPM) == pytest.approx(0.2 * MM, rel=1e-12)
    assert tu.feed_per_rev(2e-3, -600.0 * RPM) == pytest.approx(0.2 * MM, rel=1e-12)
    assert tu.feed_per_rev(2e-3, 0.0) == 0.0  # standstill: no feed per revolution
    assert tu.feed_per_rev(0.0, OMEGA) == 0.0
    # weak speed coupling: same feed rate, half the speed -> double the feed per rev
    assert tu.feed_per_rev(2e-3, 300.0 * RPM) == pytest.approx(2 * tu.feed_per_rev(2e-3, 600.0 * RPM))
    proc = TurningProcess(eq28, r_WP)
    v_f = 0.2 * MM * OMEGA / (2 * math.pi)  # 0.2 mm/rev at 1000 rpm
    F_rate = proc.evaluate_feed_rate(1 * MM, v_f, OMEGA, 1.0)
    assert F_rate.F_t == pytest.approx(428.9, rel=1e-3)
    assert proc.evaluate_feed_rate(1 * MM, v_f, 0.0, 1.0).F_t == 0.0


# --------------------------------------------------------------------------- out-of-range policies


def test_warn_once_per_model_instance(eq28: TurningForceParams, r_WP: float) -> None:
    assert eq28.out_of_range == "warn"
    proc = TurningProcess(eq28, r_WP)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        proc.evaluate(1 * MM, 0.2 * MM, OMEGA, 0.0)  # inside: nothing
        assert rec == [] and not proc.warned
        F1 = proc.evaluate(4 * MM, 0.2 * MM, OMEGA, 0.1).F_t
        F2 = proc.evaluate(1 * MM, 0.05 * MM, OMEGA, 0.2).F_t
        proc.evaluate(1 * MM, 0.2 * MM, OMEGA, 0.3)
    assert len(rec) == 1 and issubclass(rec[0].category, RegressionRangeWarning)
    assert "d = 4 mm" in str(rec[0].message) and "d in [0.5, 3] mm, f in [0.1, 0.5] mm/rev" in str(rec[0].message)
    assert proc.warned and proc.out_of_range_count == 2  # every out-of-box use is counted
    # "warn" extrapolates: the regression itself, unclamped
    assert F1 == pytest.approx(math.exp(tu.log_force_mm(eq28, 4.0, 0.2)), rel=1e-12)
    assert F2 == pytest.approx(math.exp(tu.log_force_mm(eq28, 1.0, 0.05)), rel=1e-12)
    # a second model instance warns again; reset() re-arms the warning
    other = TurningProcess(eq28, r_WP)
    with pytest.warns(RegressionRangeWarning):
        other.evaluate(4 * MM, 0.2 * MM, OMEGA, 0.0)
    proc.reset()
    assert not proc.warned and proc.out_of_range_count == 0
    with pytest.warns(RegressionRangeWarning):
        proc.evaluate(4 * MM, 0.2 * MM, OMEGA, 0.0)


def test_pure_function_warns_on_each_call(eq28: TurningForceParams) -> None:
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        tangential_force(eq28, 0.2 * MM, 0.2 * MM)
        tangential_force(eq28, 1 * MM, 0.6 * MM)
        tangential_force(eq28, 3 * MM, 0.5 * MM)  # the box boundary is inside
    assert [r.category for r in rec] == [RegressionRangeWarning, RegressionRangeWarning]
    assert tu.in_box(eq28, 3 * MM, 0.5 * MM) and not tu.in_box(eq28, 3.01 * MM, 0.5 * MM)


def test_refuse_raises_naming_inputs_and_box(eq28: TurningForceParams, r_WP: float) -> None:
    p = with_policy(eq28, "refuse")
    pattern = r"d = 4 mm, f = 0.2 mm/rev: outside its validity box d in \[0.5, 3\] mm, f in \[0.1, 0.5\] mm/rev"
    with pytest.raises(RegressionRangeError, match=pattern) as ei:
        tangential_force(p, 4 * MM, 0.2 * MM)
    assert isinstance(ei.value, McSimError) and isinstance(ei.value, ValueError)
    assert ei.value.d_mm == pytest.approx(4.0) and ei.value.box == (0.5, 3.0, 0.1, 0.5)
    proc = TurningProcess(p, r_WP)
    with pytest.raises(RegressionRangeError, match=r"f = 0.05 mm/rev"):
        proc.evaluate(1 * MM, 0.05 * MM, OMEGA, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert proc.evaluate(1 * MM, 0.2 * MM, OMEGA, 0.0).F_t == pytest.approx(428.9, rel=1e-3)


def test_clamp_clamps_into_the_box_and_warns_once(eq28: TurningForceParams, r_WP: float) -> None:
    p = with_policy(eq28, "clamp")
    proc = TurningProcess(p, r_WP)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        hi = proc.evaluate(4 * MM, 0.6 * MM, OMEGA, 0.0).F_t
        lo = proc.evaluate(0.2 * MM, 0.05 * MM, OMEGA, 0.0).F_t
        mix = proc.evaluate(5 * MM, 0.2 * MM, OMEGA, 0.0).F_t
    assert len(rec) == 1 and "clamped to d = 3 mm, f = 0.5 mm/rev" in str(rec[0].message)
    assert proc.out_of_range_count == 3
    assert hi == pytest.approx(tangential_force(eq28, 3 * MM, 0.5 * MM), rel=1e-12)
    assert lo == pytest.approx(tangential_force(eq28, 0.5 * MM, 0.1 * MM), rel=1e-12)
    assert mix == pytest.approx(tangential_force(eq28, 3 * MM, 0.2 * MM), rel=1e-12)
    with pytest.warns(RegressionRangeWarning, match="clamped"):
        assert tangential_force(p, 4 * MM, 0.6 * MM) == pytest.approx(hi, rel=1e-12)


def test_configurable_box(presets_raw: dict[str, Any]) -> None:
    cfg = copy.deepcopy(presets_raw["eq28"])
    cfg.update(d_max_mm=5.0, out_of_range="refuse")
    p = TurningForceParams.from_config(cfg, str(MODELS_YAML), "eq28")
    assert p.box == (0.5, 5.0, 0.1, 0.5) and p.out_of_range == "refuse"
    assert tangential_force(p, 4 * MM, 0.2 * MM) == pytest.approx(math.exp(tu.log_force_mm(p, 4.0, 0.2)))


# --------------------------------------------------------------------------- insert fracture


def test_insert_fracture_scales_force_from_fault_time(eq28: TurningForceParams, r_WP: float) -> None:
    proc = TurningProcess(eq28, r_WP, InsertFracture(t=0.5, force_factor=1.3))
    F0 = proc.evaluate(2 * MM, 0.2 * MM, OMEGA, 0.499).F_t
    assert not proc.fault_active and proc.force_factor == 1.0
    assert F0 == pytest.approx(806.3, rel=1e-3)
    F1, T1 = proc.evaluate(2 * MM, 0.2 * MM, OMEGA, 0.5)
    assert proc.fault_active and proc.force_factor == 1.3
    assert F1 == pytest.approx(1.3 * F0, rel=1e-12) and T1 == pytest.approx(r_WP * 1.3 * F0, rel=1e-12)
    # the fracture is latched: an earlier time does not heal the insert
    assert proc.evaluate(2 * MM, 0.2 * MM, OMEGA, 0.4).F_t == pytest.approx(1.3 * F0, rel=1e-12)
    proc.reset()
    assert not proc.fault_active and proc.evaluate(2 * MM, 0.2 * MM, OMEGA, 0.4).F_t == pytest.approx(F0)


def test_broken_insert_with_factor_zero_stops_cutting(eq28: TurningForceParams, r_WP: float) -> None:
    proc = TurningProcess(eq28, r_WP, InsertFracture(t=1.0, force_factor=0.0))
    assert proc.evaluate(1 * MM, 0.2 * MM, OMEGA, 0.9).T_C > 10.0
    assert proc.evaluate(1 * MM, 0.2 * MM, OMEGA, 1.0) == (0.0, 0.0)


def test_insert_fracture_ranges() -> None:
    with pytest.raises(ConfigError, match=r"force_factor: 6.0 is outside the allowed range \[0, 5\]"):
        InsertFracture(t=1.0, force_factor=6.0)
    with pytest.raises(ConfigError, match=r"InsertFracture: t: -1.0 is outside the allowed range \[0, 1e\+06\] s"):
        InsertFracture(t=-1.0, force_factor=1.3)
    with pytest.raises(ConfigError, match=r"scn\.yaml: faults\[0\]\.force_factor: -0.5 is outside"):
        from_mapping(InsertFracture, {"t": 1.0, "force_factor": -0.5}, "scn.yaml", "faults[0]")
    ok = from_mapping(InsertFracture, {"t": 2.5, "force_factor": 1.3}, "scn.yaml", "faults[0]")
    assert ok == InsertFracture(2.5, 1.3)


# --------------------------------------------------------------------------- configuration errors


def test_preset_config_errors(presets_raw: dict[str, Any], eq28: TurningForceParams, r_WP: float) -> None:
    src = str(MODELS_YAML)
    cfg = copy.deepcopy(presets_raw["eq28"])
    cfg["out_of_range"] = "ignore"
    with pytest.raises(ConfigError, match=r"eq28\.out_of_range: expected one of warn, refuse, clamp, got 'ignore'"):
        TurningForceParams.from_config(cfg, src, "eq28")
    cfg = copy.deepcopy(presets_raw["eq28"])
    cfg["d_max_mm"] = 0.4
    with pytest.raises(ConfigError, match=r"turning_models\.yaml: eq28\.d_max_mm: 0.4 mm must exceed d_min_mm"):
        TurningForceParams.from_config(cfg, src, "eq28")
    cfg = copy.deepcopy(presets_raw["eq28"])
    cfg["f_min_mm"] = 0.0
    with pytest.raises(ConfigError, match=r"eq28\.f_min_mm: 0.0 is outside the allowed range \(0, 10\] mm/rev"):
        TurningForceParams.from_config(cfg, src, "eq28")
    cfg = copy.deepcopy(presets_raw["eq28"])
    del cfg["c0"]
    with pytest.raises(ConfigError, match=r"eq28\.c0: missing required key"):
        TurningForceParams.from_config(cfg, src, "eq28")
    cfg = copy.deepcopy(presets_raw["eq28"])
    cfg["c_x3"] = 1.0
    with pytest.raises(ConfigError, match=r"eq28\.c_x3: unknown key"):
        TurningForceParams.from_config(cfg, src, "eq28")
    with pytest.raises(ConfigError, match=r"eq29: unknown turning-force preset; presets here: eq28, table1_full"):
        tu.load_preset(MODELS_YAML, "eq29")
    with pytest.raises(ConfigError, match=r"r_WP: .*outside the allowed range \(0, 1\] m"):
        TurningProcess(eq28, -r_WP)
