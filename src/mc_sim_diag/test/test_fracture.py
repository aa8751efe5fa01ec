"""Insert-fracture detector on real simulated lathe signals (spec B.8 timeline).

Closed loop from ``benchmarks/lathe_sim.py`` (imported by path): PWM DC spindle drive at
dt = 20 us, turning process eq. (28) coupled every 1 ms tick (T_C held over the tick, from
the spindle speed of the previous tick), spindle current measured at 1 kHz by a
default-like sensor (300 Hz, 0.05 A rms, 12 bit over +-50 A, fixed seed). Runs are cached
per module.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_diag.fracture import (
    ERROR,
    OK,
    REQUIRED,
    WARN,
    FractureDetector,
    FractureDetectorParams,
    FractureEvent,
    detect_fracture,
    load_params,
)

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "benchmarks"))
import lathe_sim  # noqa: E402  (benchmarks/lathe_sim.py)

SEED = 11
_CACHE: dict = {}


def run(name: str) -> dict:
    """Simulated run by case name, cached for the module."""
    if name not in _CACHE:
        prog = lathe_sim.b8_program
        cases = {
            "healthy": lathe_sim.LatheRun(prog(), seed=SEED),
            "frac_1.3": lathe_sim.LatheRun(prog(), fracture=(2.5, 1.3), seed=SEED),
            "frac_0": lathe_sim.LatheRun(prog(), fracture=(1.5, 0.0), seed=SEED),
            "frac_1.15": lathe_sim.LatheRun(prog(), fracture=(1.6, 1.15), seed=SEED),
            "frac_0_entry": lathe_sim.LatheRun(prog(), fracture=(1.0, 0.0), seed=SEED),
            "feed_change": lathe_sim.LatheRun(prog(extra=[(1.5, {"f": 0.3})]), seed=SEED),
            "speed_change": lathe_sim.LatheRun(prog(extra=[(1.5, {"rpm": 800.0})]), seed=SEED),
        }
        _CACHE[name] = lathe_sim.simulate(cases[name])
    return _CACHE[name]


def stream(res: dict, params: FractureDetectorParams | None = None, marks=()):
    """Feed the samples one by one; returns (detector, returned events, states at the marks)."""
    det = FractureDetector(params, trace=True)
    sig = res["signals"]
    cols = {k: sig[k].tolist() for k in REQUIRED}
    returned, states = [], {}
    for i, t in enumerate(res["t"].tolist()):
        ev = det.update(t, {k: c[i] for k, c in cols.items()})
        if ev is not None:
            returned.append(ev)
        for m in marks:
            if abs(t - m) < 5e-4:
                states[m] = det.state
    return det, returned, states


def max_score(det: FractureDetector) -> float:
    return max(abs(r["score"]) for r in det.trace)


def test_simulated_signals_are_plausible():
    res = run("healthy")
    sig, t = res["signals"], res["t"]
    assert len(t) == 4001 and t[1] - t[0] == pytest.approx(1e-3)
    k = lambda s: int(round(s * 1000))  # noqa: E731
    # spec B.9 check 3: 7.95 A at d = 1 mm, f = 0.2 mm/rev, 1000 rpm; idle ~2.59 A
    assert np.mean(sig["spindle.I_S"][k(1.5):k(1.9)]) == pytest.approx(7.95, abs=0.05)
    assert np.mean(sig["spindle.I_S"][k(0.8):k(0.95)]) == pytest.approx(2.59, abs=0.05)
    assert np.std(sig["spindle.I_S"][k(1.5):k(1.9)]) == pytest.approx(0.05, rel=0.3)  # sensor noise
    assert sig["nc.omega_M_set"][k(0.5)] == pytest.approx(2 * 1000 * 2 * math.pi / 60)
    assert sig["nc.d"][k(2.5)] == pytest.approx(2e-3) and sig["nc.f"][k(2.5)] == pytest.approx(2e-4)


def test_healthy_b8_no_alarm_and_states():
    marks = (0.3, 0.9, 1.03, 1.2, 2.03, 2.5, 3.03, 3.5)
    det, returned, states = stream(run("healthy"), marks=marks)
    assert returned == [] and det.events == []
    # in the air (the idle level is learned once the spindle is at speed), blind after each
    # set-point change (entry, d -> 2 mm, exit), monitoring in between
    assert states == {0.3: "AIR", 0.9: "AIR", 1.03: "SETTLING", 1.2: "MONITORING", 2.03: "SETTLING", 2.5: "MONITORING",
                      3.03: "SETTLING", 3.5: "AIR"}
    assert max_score(det) < 0.4
    st = det.status
    assert st.level == OK
    # load-current observer: idle = Coulomb friction of the spindle referred to the motor, Gamma T_SF / K_T
    assert det.idle == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize("case", ["feed_change", "speed_change"])
def test_set_point_changes_do_not_alarm(case):
    det, returned, _ = stream(run(case))
    assert returned == [] and det.events == []
    assert max_score(det) < 0.5
    assert det.status.level == OK


def test_fracture_factor_1_3_found_within_50_ms():
    det, returned, _ = stream(run("frac_1.3"))
    assert len(returned) == 1
    ev = det.events[0]
    assert 2.5 <= ev.t <= 2.55
    assert ev.direction == "up" and ev.check == "step"
    assert 2.495 <= ev.t_onset <= ev.t
    # refined step: 0.3 x the cutting share at d = 2 mm (~10.1 A)
    assert ev.factor_est == pytest.approx(1.3, abs=0.05)
    assert ev.step_A == pytest.approx(0.3 * ev.level_A, rel=0.15)
    assert ev.level_A == pytest.approx(10.1, rel=0.05)
    st = det.status
    assert st.level == ERROR and "insert fracture" in st.message and "+" in st.message
    assert det.state == "ALARM"  # latched
    for key in ("t_detect", "direction", "step_A", "step_rel", "factor_est", "detections"):
        assert key in st.values
    assert st.values["t_detect"] == pytest.approx(ev.t)
    assert any(k == "direction" and v == "up" for k, v in st.key_values())


def test_fracture_tool_stops_cutting_found():
    det, returned, _ = stream(run("frac_0"))
    assert len(returned) == 1
    ev = det.events[0]
    assert 1.5 <= ev.t <= 1.55
    assert ev.direction == "down"
    assert ev.factor_est < 0.15
    assert "stopped cutting" in det.status.message


def test_small_fracture_factor_1_15_found():
    det, returned, _ = stream(run("frac_1.15"))
    assert len(returned) == 1
    ev = det.events[0]
    assert 1.6 <= ev.t <= 1.65
    assert ev.direction == "up"
    assert ev.factor_est == pytest.approx(1.15, abs=0.04)


def test_tool_lost_at_entry_found_by_no_cut_check():
    """Inside the blind window after the entry only the model-based no-cut check can see it."""
    det, returned, _ = stream(run("frac_0_entry"))
    assert len(returned) == 1
    ev = det.events[0]
    assert ev.check == "no_cut" and ev.direction == "down"
    assert 1.0 <= ev.t <= 1.15


def test_offline_equals_streaming():
    for case in ("frac_0", "frac_1.3", "healthy"):
        res = run(case)
        params = replace(FractureDetectorParams(), latch=False)
        offline = detect_fracture(res["t"], res["signals"], params)
        det, returned, _ = stream(res, params)
        assert [e.as_dict() for e in det.events] == [e.as_dict() for e in offline]
        assert len(returned) == len(offline)
        for r, e in zip(returned, offline):  # returned at detection, refined later
            assert isinstance(r, FractureEvent) and r.t == e.t and r.step_at_detection_A == e.step_at_detection_A
    # not latched: the lost insert is reported again when the next segment (d = 2 mm at
    # 2.0 s) learns no cutting load at all (no-cut check against the level before the fracture)
    events = detect_fracture(run("frac_0")["t"], run("frac_0")["signals"], replace(FractureDetectorParams(),
                                                                                   latch=False))
    assert [e.check for e in events] == ["step", "no_cut"] and events[1].t > 2.0


def test_bare_current_mode_with_longer_settling_also_works():
    """Without the observer (k_J = k_v = 0) the brief's plain moving mean with 0.15 s blanking."""
    params = replace(FractureDetectorParams(), k_J=0.0, k_v=0.0, settle_load_s=0.15, settle_speed_s=0.25)
    assert detect_fracture(run("healthy")["t"], run("healthy")["signals"], params) == []
    assert detect_fracture(run("speed_change")["t"], run("speed_change")["signals"], params) == []
    (ev,) = detect_fracture(run("frac_1.3")["t"], run("frac_1.3")["signals"], params)
    assert 2.5 <= ev.t <= 2.55 and ev.direction == "up"


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_robust_to_an_inertia_error(scale):
    """Chuck and workpiece vary: with k_J 20 % off still quiet on the set-point changes and
    the fracture still found (inertia_tol widens the threshold where the drive accelerates)."""
    params = replace(FractureDetectorParams(), k_J=0.155 * scale)
    for case in ("healthy", "speed_change", "feed_change"):
        assert detect_fracture(run(case)["t"], run(case)["signals"], params) == [], case
    (ev,) = detect_fracture(run("frac_1.15")["t"], run("frac_1.15")["signals"], params)
    assert 1.6 <= ev.t <= 1.65 and ev.direction == "up"


def test_sub_threshold_step_warns_then_is_absorbed():
    """A step above warn_ratio but below the threshold: WARN while the baseline is held
    (hold_s), then the sliding baseline follows it and the status returns to OK."""
    params = replace(FractureDetectorParams(), rel_min=0.2)  # threshold 0.2 L > the 0.15 L step
    res = run("frac_1.15")
    det = FractureDetector(params)
    sig = res["signals"]
    levels = {}
    for i, t in enumerate(res["t"].tolist()):
        assert det.update(t, {k: float(sig[k][i]) for k in REQUIRED}) is None
        for m in (1.55, 1.63, 1.8):
            if abs(t - m) < 5e-4:
                levels[m] = det.status.level
    assert levels == {1.55: OK, 1.63: WARN, 1.8: OK}
    assert det.events == []


def test_missing_input_and_bad_settings():
    det = FractureDetector()
    with pytest.raises(KeyError, match="nc.f"):
        det.update(0.0, {"spindle.I_S": 0.0, "spindle.omega_S": 0.0, "nc.omega_M_set": 0.0, "nc.d": 0.0})
    with pytest.raises(KeyError, match="nc.d"):
        detect_fracture([0.0], {"spindle.I_S": [0.0]})
    with pytest.raises(ConfigError, match="rel_min"):
        load_params({"rel_min": -0.1})
    with pytest.raises(ConfigError, match="unknown key"):
        load_params({"threshold": 1.0})
    with pytest.raises(ConfigError, match="ref_s"):
        load_params({"ref_s": 0.01, "learn_min_s": 0.02})
    assert load_params({}) == FractureDetectorParams()
    assert load_params({"latch": False, "k_sigma": 5}).k_sigma == 5.0
    # the status of a fresh detector
    assert det.status.level == OK and det.status.values["state"] == "IDLE"
