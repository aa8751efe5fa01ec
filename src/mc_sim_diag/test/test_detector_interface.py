"""The detector interface: the three detectors of mc_sim_diag and the user example implement
it; classes load by name with clear errors; the baseline finds Example 2's breakage and stays
quiet without it; block updates equal sample updates; the score trace reproduces the alarms;
the Poisson upper bound of the scoring."""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_core.machines import MACHINES
from mc_sim_core.topics import machine_topics
from mc_sim_diag import baseline
from mc_sim_diag.breakage import BreakageDetector
from mc_sim_diag.detector import BUILTIN, CHANNELS, ERROR, OK, Alarm, Detector, DetectorStatus, MachineInfo, \
    load_detector_class, params_from_file, params_from_mapping
from mc_sim_diag.scoring import poisson_upper, rate_with_bound
from mc_sim_drives.measurement import CHANNELS as SENSORS, DEFAULTS, CurrentSensor, channel_seed

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE = ROOT / "examples" / "my_detector.py"
SPECS = [*BUILTIN.values(), f"{EXAMPLE}:RevolutionRippleRise"]
MACHINE = MachineInfo(z=6, gear_ratio=1.5)
_CACHE: dict = {}


def run(faults=None):
    """Example 2 (z = 6, tooth 5 breaks at 1.0 s) with the default sensor model at 1 kHz."""
    if faults not in _CACHE:
        from mc_sim_bringup.engines.mc5_direct import DirectEngine
        from mc_sim_bringup.scenario import load_scenario

        scn = load_scenario(ROOT / "config" / "scenarios" / "example2.yaml")
        if faults is not None:
            scn = replace(scn, timeline=replace(scn.timeline, faults=faults))
        res = DirectEngine(scn).run(bag=False)
        sig = {k: res.signals[k] for k in ("spindle.I_A", "feed_x.I_MF", "spindle.phi_SH", "spindle.omega_SH",
                                           "nc.omega_M_set", "nc.v_set")}
        for c, ch in enumerate(SENSORS):
            sig[ch] = CurrentSensor(DEFAULTS[ch], 1000.0, channel_seed(2024, c)).measure_array(sig[ch])
        _CACHE[faults] = (res.t, sig)
    return _CACHE[faults]


def lathe_sample(i: int) -> dict:
    """A steady sample of every machine's channels (the five-axis axes moving at constant
    rates with equal twin torques: nothing for a feed-drive detector to flag)."""
    return {"spindle.I_S": 5.0, "spindle.omega_S": 50.0, "nc.omega_M_set": 100.0, "nc.d": 1e-3, "nc.f": 2e-4,
            "spindle.phi_SH": 0.05 * i, "spindle.I_A": 5.0, "feed_x.I_MF": 1.0, "nc.v_set": 0.01,
            "spindle.omega_SH": 50.0, **{f"nc.{a}_rate": 0.01 for a in "xyz"}, "feed_x.tau": 1.0,
            **{f"feed_{a}.tau_{j}": 0.8 for a in "yz" for j in (1, 2)}}


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.rpartition(":")[2])
def test_every_detector_implements_the_interface(spec):
    """Loaded by name, each class has every member; an instance is a Detector, streams a
    sample and a block alike, reports a status with a valid level, a float score and alarms."""
    cls = load_detector_class(spec)
    params = params_from_mapping(cls, {}, "test", cls.config_section)
    assert params is None or params == cls.params_class()
    assert set(cls.machine_data) <= {"z", "gear_ratio"} and cls.tool_kind
    assert all(c in CHANNELS for c in (*cls.requires, *cls.optional))
    det = cls.create(params, MACHINE)
    assert isinstance(det, Detector)
    for i in range(50):
        det.update(i * 1e-3, lathe_sample(i))
    block = {k: np.array([lathe_sample(i)[k] for i in range(50, 80)]) for k in lathe_sample(0)}
    assert det.update_block(np.arange(50, 80) * 1e-3, block) == []
    st = det.status
    assert isinstance(st, DetectorStatus) and st.level in (OK, "WARN", ERROR) and isinstance(st.message, str)
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in st.key_values())
    assert isinstance(det.score, float)
    assert det.alarms() == []
    det.reset()
    assert det.alarms() == []


def test_channel_table_matches_the_topic_tables():
    """Every channel names the topic, field and unit a machine's topic table gives it (a
    signal name may sit elsewhere on another machine: the five-axis NC's ``nc.x_set`` is
    joint 0 of five, the MC5's joint 1 of two)."""
    fields: dict[str, set] = {}
    for kind in MACHINES:
        for tp in machine_topics(kind):
            for f in tp.fields:
                if f.signal:
                    fields.setdefault(f.signal, set()).add((tp.name, f.path, f.unit))
    for c in CHANNELS.values():
        assert (c.topic, c.path, c.unit) in fields[c.name], c


@pytest.mark.parametrize("spec, what", [
    ("", "expected module:Class"),
    ("mc_sim_diag.breakage", "expected module:Class"),
    ("no_such_module_xyz:Det", "module 'no_such_module_xyz' not found"),
    ("mc_sim_diag.breakage:NoSuch", "has no attribute 'NoSuch'"),
    ("mc_sim_diag.breakage:detect", "not a class"),
    ("mc_sim_diag.breakage:BreakageDetectorParams", "lacks requires"),
    ("examples/no_such_file.py:Det", "no such file"),
])
def test_bad_module_class_names_the_parameter_and_what_is_wrong(spec, what):
    with pytest.raises(ConfigError) as info:
        load_detector_class(spec, "node '/mc5/tool_diagnosis' parameters", "detector_class")
    assert info.value.key == "detector_class" and what in str(info.value), str(info.value)


def test_example_loads_from_the_python_path_too(monkeypatch):
    """``module:Class`` with examples/ on sys.path (PYTHONPATH=examples) or the file path."""
    monkeypatch.syspath_prepend(str(EXAMPLE.parent))
    a = load_detector_class("my_detector:RevolutionRippleRise")
    b = load_detector_class(f"{EXAMPLE}:RevolutionRippleRise")
    assert a.__name__ == b.__name__ == "RevolutionRippleRise" and a.params_class().rise_A == 1.0
    sys.modules.pop("my_detector", None)


def test_baseline_settings_and_config_errors(tmp_path):
    cls = load_detector_class("revolution_step")
    assert params_from_file(cls, ROOT / "config" / "diagnosis.yaml") == baseline.RevolutionStepParams()
    bad = tmp_path / "d.yaml"
    bad.write_text("baseline_detector:\n  threshold: 0.4\n")
    with pytest.raises(ConfigError) as info:
        params_from_file(cls, bad)
    assert info.value.source == str(bad) and info.value.key == "baseline_detector.threshold"
    assert "unknown key" in str(info.value) and "threshold_A" in str(info.value)
    bad.write_text("baseline_detector:\n  threshold_A: -1\n")
    with pytest.raises(ConfigError, match=r"threshold_A.*outside the allowed range \(0, 100\]"):
        params_from_file(cls, bad)
    bad.write_text("detector: {}\n")
    with pytest.raises(ConfigError, match="missing section"):
        params_from_file(cls, bad)
    with pytest.raises(ConfigError, match="number of teeth"):
        baseline.RevolutionStepDetector(None, 0)
    with pytest.raises(ConfigError, match="tooth count"):
        cls.create(None, MachineInfo())


def test_baseline_finds_the_example2_breakage_and_names_the_tooth():
    t, sig = run()
    det = baseline.RevolutionStepDetector(replace(baseline.RevolutionStepParams(), latch=False), 6, 1.5)
    events = det.update_block(t, sig)
    assert events and all(e.t >= 1.0 for e in events)
    first = events[0]
    assert isinstance(first, Alarm) and first.t < 1.0 + 2 * 60 / 1200 and first.tooth == 5
    det = baseline.RevolutionStepDetector(None, 6, 1.5)  # latched
    det.update_block(t, sig)
    assert len(det.alarms()) == 1 and det.status.level == ERROR and "tooth 5" in det.status.message


def test_baseline_quiet_on_healthy_example2():
    t, sig = run(faults=())
    det = baseline.RevolutionStepDetector(replace(baseline.RevolutionStepParams(), latch=False), 6, 1.5)
    scores = []
    for i, ti in enumerate(t):
        det.update(float(ti), {k: float(v[i]) for k, v in sig.items()})
        scores.append(det.score)
    assert det.alarms() == [] and det.status.level == OK and det.state == "MONITORING"
    s = np.array(scores)
    assert np.isfinite(s).sum() > 50 and np.nanmax(s) < 0.6  # decided often, well below the threshold


def test_score_trace_reproduces_the_alarms():
    """``score >= 1`` at exactly the samples where the detector raised its alarms (not latched),
    for the breakage detector and for the baseline; lowering the baseline's threshold by a
    factor lambda alarms exactly where its trace reaches lambda."""
    t, sig = run()
    for det in (BreakageDetector(replace(BreakageDetector.params_class(), latch=False), 6, 1.5),
                baseline.RevolutionStepDetector(replace(baseline.RevolutionStepParams(), latch=False), 6, 1.5)):
        hits = []
        trace = []
        for i, ti in enumerate(t):
            if det.update(float(ti), {k: float(v[i]) for k, v in sig.items()}) is not None:
                hits.append(float(ti))
            trace.append(det.score)
        trace = np.array(trace)
        assert hits and [a.t for a in det.alarms()] == hits
        assert set(t[trace >= 1.0].tolist()) >= set(hits)
        if isinstance(det, baseline.RevolutionStepDetector):
            assert t[trace >= 1.0].tolist() == hits
            low = baseline.RevolutionStepDetector(replace(det.p, threshold_A=det.p.threshold_A / 0.5), 6, 1.5)
            low.update_block(t, sig)
            assert [a.t for a in low.alarms()] == t[trace >= 2.0].tolist()


def test_poisson_upper_bound():
    """Exact one-sided 95 % bound: -ln(0.05) = 2.996 (the 'rule of three') for no event; half
    the chi-square quantiles with 2k + 2 degrees of freedom otherwise (tables: 4.744, 6.296,
    16.96 for 1, 2, 10 events)."""
    assert poisson_upper(0) == pytest.approx(-math.log(0.05), rel=1e-9)
    assert poisson_upper(0) == pytest.approx(3.0, abs=0.005)
    for k, ref in ((1, 4.7439), (2, 6.2958), (10, 16.962), (0, 2.9957)):
        assert poisson_upper(k) == pytest.approx(ref, abs=2e-3)
    assert poisson_upper(0, 0.99) == pytest.approx(-math.log(0.01), rel=1e-9)
    rate, upper = rate_with_bound(0, 0.1124)
    assert rate == 0.0 and round(upper) == 27  # docs/diagnosis.md: 0 in 0.1124 h, bound 27 /h
    rate, upper = rate_with_bound(3, 0.5)
    assert rate == 6.0 and upper == pytest.approx(2 * 7.7537, abs=5e-3)
    assert math.isnan(rate_with_bound(0, 0.0)[1])
    with pytest.raises(ValueError):
        poisson_upper(-1)


def test_block_updates_equal_the_offline_detector():
    """The built-in breakage detector fed in blocks (interface) gives the events of
    ``breakage.detect`` bit for bit (its numbers are unchanged by the interface)."""
    from mc_sim_diag.breakage import detect

    t, sig = run()
    params = replace(BreakageDetector.params_class(), latch=False)
    offline = detect(t, sig, 6, params)
    det = BreakageDetector.create(params, MACHINE)
    returned = det.update_block(t[:700], {k: v[:700] for k, v in sig.items()})
    returned += det.update_block(t[700:], {k: v[700:] for k, v in sig.items()})
    assert [e.as_dict() for e in det.events] == [e.as_dict() for e in offline] and len(returned) == len(offline) >= 1
    assert [(a.t, a.tooth, a.channel, a.score) for a in det.alarms()] == [(e.t, e.tooth, e.channel, e.score)
                                                                           for e in offline]
