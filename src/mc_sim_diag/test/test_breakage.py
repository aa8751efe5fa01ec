"""Tool-breakage detector on the paper's examples: finds the Example 2 breakage within one
revolution, stays quiet on Example 1 (entry, speed and feed changes) and on Example 2
without the breakage (run-out); streaming equals offline."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_diag.breakage import (
    ERROR,
    OK,
    BreakageDetector,
    BreakageDetectorParams,
    DetectionEvent,
    detect,
    load_params,
    load_params_file,
)
from mc_sim_drives.measurement import CHANNELS, DEFAULTS, CurrentSensor, channel_seed

ROOT = Path(__file__).resolve().parents[3]
SCENARIOS = ROOT / "config" / "scenarios"
KEYS = ("spindle.I_A", "feed_x.I_MF", "spindle.phi_SH", "spindle.omega_SH", "feed_x.x_T", "nc.omega_M_set",
        "nc.v_set")
_CACHE: dict = {}


def run(name: str, faults=None):
    """Direct-engine run (1 kHz recording, no bag), cached per session."""
    key = (name, faults)
    if key not in _CACHE:
        from mc_sim_bringup.engines.mc5_direct import DirectEngine
        from mc_sim_bringup.scenario import load_scenario

        scn = load_scenario(SCENARIOS / f"{name}.yaml")
        if faults is not None:
            scn = replace(scn, timeline=replace(scn.timeline, faults=faults))
        _CACHE[key] = DirectEngine(scn).run(bag=False)
    return _CACHE[key]


def signals(res, noisy: bool, seed: int = 2024) -> dict:
    """The control's view: measured currents (default sensor model at 1 kHz, or exact)."""
    sig = {k: res.signals[k] for k in KEYS}
    if noisy:
        for c, ch in enumerate(CHANNELS):
            sig[ch] = CurrentSensor(DEFAULTS[ch], 1000.0, channel_seed(seed, c)).measure_array(sig[ch])
    return sig


def ratio(res) -> float:
    m = res.scenario.machine.spindle
    return m.i_B * m.i_G


def first_entry_after(res, t_break: float, tooth: int) -> float:
    """Time the broken tooth next enters its engagement arc (first completely missed pass)."""
    p = res.scenario.process
    z = len(p.radii)
    a_in = 2 * math.pi - math.acos((p.y_A0 - p.y_W) / p.radii[tooth - 1])
    ph = res.signals["spindle.phi_SH"] + (tooth - 1) * 2 * math.pi / z - a_in
    turns = np.floor(ph / (2 * math.pi))
    k0 = int(np.searchsorted(res.t, t_break))
    return float(res.t[k0 + np.flatnonzero(turns[k0:] > turns[k0])[0]])


def revs(res, t0: float, t1: float) -> float:
    phi = res.signals["spindle.phi_SH"]
    return float((np.interp(t1, res.t, phi) - np.interp(t0, res.t, phi)) / (2 * math.pi))


@pytest.mark.parametrize("noisy", [False, True], ids=["exact", "sensor-model"])
def test_example2_breakage_found_within_one_revolution(noisy):
    res = run("example2")
    (fault,) = res.scenario.timeline.faults
    assert (fault.t, fault.tooth) == (1.0, 5)
    det = BreakageDetector(None, 6, ratio(res))
    events = detect(res.t, signals(res, noisy), 6, detector=det)
    assert len(events) == 1, events
    ev = events[0]
    assert ev.tooth == 5
    assert ev.t >= fault.t
    onset = first_entry_after(res, fault.t, 5)
    # tooth 5 had just left the cut at 1.0 s: its first missed pass starts ~0.8 rev later
    assert 0.7 < revs(res, fault.t, onset) < 0.9
    assert 0.0 <= revs(res, onset, ev.t) <= 1.0
    st = det.status
    assert st.level == ERROR and "tooth 5" in st.message
    assert st.values["tooth"] == 5 and st.values["t_detect"] == pytest.approx(ev.t)
    for k in ("score_I_A", "score_I_MF", "threshold_I_MF", "level_I_A", "idle_I_A", "idle_source_I_A"):
        assert k in st.values


@pytest.mark.parametrize("noisy", [False, True], ids=["exact", "sensor-model"])
def test_example1_quiet_through_entry_speed_and_feed_changes(noisy):
    res = run("example1")
    det = BreakageDetector(None, 3, ratio(res))
    states = {}
    marks = (0.35, 0.45, 0.70, 1.05, 1.20, 1.45, 1.69)
    sig = signals(res, noisy)
    for i, t in enumerate(res.t):
        ev = det.update(t, {k: sig[k][i] for k in KEYS})
        assert ev is None, ev
        for m in marks:
            if abs(t - m) < 5e-4:
                states[m] = det.state
                if m == 0.70:
                    armed = det.status.values  # cutting at the first speed set point
    # idle in the air before the feed, monitoring through the entry transient (contact at
    # ~0.5 s, full engagement ~0.9 s), suspended after the spindle (1.1 s) and feed (1.4 s)
    # set-point changes, monitoring again at the end
    assert states == {0.35: "IDLE_SPINDLE", 0.45: "SUSPENDED", 0.70: "ARMED", 1.05: "ARMED", 1.20: "SUSPENDED",
                      1.45: "SUSPENDED", 1.69: "ARMED"}
    assert det.learned and det.status.level == OK and det.events == []
    # the feed starts 0.23 s after the spindle is on speed, before the field has settled
    # (air_settle_s): the idle current comes from the no-load model, near the air current
    assert det.ch["spindle.I_A"].idle is None and armed["idle_source_I_A"] == "model"
    assert armed["idle_I_A"] == pytest.approx(res.signals["spindle.I_A"][300:400].mean(), rel=0.1)


@pytest.mark.parametrize("noisy", [False, True], ids=["exact", "sensor-model"])
def test_example2_without_breakage_quiet_despite_runout(noisy):
    res = run("example2", faults=())
    assert len(set(res.scenario.process.radii)) == 3  # r4, r5 stand out
    det = BreakageDetector(None, 6, ratio(res))
    assert detect(res.t, signals(res, noisy), 6, detector=det) == []
    assert det.state == "ARMED" and det.learned and det.status.level == OK
    # run-out is a large static per-tooth pattern, but the synchronous residual stays small
    assert abs(det.status.values["score_I_A"]) < 0.5 and abs(det.status.values["score_I_MF"]) < 0.5


def test_streaming_equals_offline():
    res = run("example2")
    sig = signals(res, True, seed=9)
    offline = detect(res.t, sig, 6, replace(BreakageDetectorParams(), latch=False))
    det = BreakageDetector(replace(BreakageDetectorParams(), latch=False), 6)
    returned = []
    for i, t in enumerate(res.t):
        ev = det.update(float(t), {k: float(sig[k][i]) for k in KEYS})
        if ev is not None:
            returned.append(ev)
    assert [e.as_dict() for e in det.events] == [e.as_dict() for e in offline]
    assert len(returned) == len(offline) >= 1
    # what update() returned at the moment of detection is the same event, before the
    # tooth was refined one pass later
    for r, e in zip(returned, offline):
        assert isinstance(r, DetectionEvent) and r.t == e.t and r.tooth_at_detection == e.tooth_at_detection


def test_not_latched_counts_every_alarm_and_goes_on():
    res = run("example2")
    events = detect(res.t, signals(res, False), 6, replace(BreakageDetectorParams(), latch=False))
    assert events[0].tooth == 5
    assert all(e.t >= 1.0 for e in events)


def test_missing_input_and_bad_settings():
    det = BreakageDetector(None, 4)
    with pytest.raises(KeyError, match="nc.v_set"):
        det.update(0.0, {"spindle.I_A": 0.0, "feed_x.I_MF": 0.0, "spindle.phi_SH": 0.0, "nc.omega_M_set": 0.0})
    with pytest.raises(ConfigError, match="rel_I_A"):
        load_params({"rel_I_A": -0.1})
    with pytest.raises(ConfigError, match="unknown key"):
        load_params({"threshold": 1.0})
    with pytest.raises(ConfigError, match="number of teeth"):
        BreakageDetector(None, 0)
    assert load_params_file(str(ROOT / "config" / "diagnosis.yaml")) == BreakageDetectorParams()
