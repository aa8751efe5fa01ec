"""Axis faults: validation naming file, key and range; the schedule of the parameters per
tick (step, midpoint-staircase ramp, the value in force as the start, later faults taking
over); the cuts of a compiled loop; the ground-truth event and its replay; the one
timeline and live-fault parser."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import as_jit, param
from mc_sim_process.axis_faults import AxisFault, AxisFaultSchedule, axis_fault_mapping, fault_schedules, \
    parse_axis_fault
from mc_sim_process.faults import parse_faults, parse_live_fault
from mc_sim_process.timeline import Timeline, from_parameter, to_parameter

KINDS = ("backlash_growth", "friction_change", "compensator_change", "twin_side_damage", "imbalance",
         "servo_mismatch")
MS = 1_000_000  # a communication step of 1 ms, in ns


@dataclass(frozen=True)
class Screw:
    K_pp: float = param("1/s", "position loop gain", gt=0)
    K_a: float = param("N/m", "axial stiffness", gt=0)
    f_t: float = param("N", "guide friction", ge=0)
    f_b: float = param("N·m", "bearing friction", ge=0)
    b_m: float = param("m", "backlash", ge=0)
    B_c: float = param("m", "compensation", ge=0)


@dataclass(frozen=True)
class Twin:
    K_pp: float = param("1/s", "position loop gain", gt=0)
    K_a1: float = param("N/m", "stiffness 1", gt=0)
    K_a2: float = param("N/m", "stiffness 2", gt=0)
    f_t1: float = param("N", "guide friction 1", ge=0)
    f_t2: float = param("N", "guide friction 2", ge=0)
    b_m1: float = param("m", "backlash 1", ge=0)
    b_m2: float = param("m", "backlash 2", ge=0)
    K_pp1: float = param("1/s", "gain of motor 1; 0: K_pp", ge=0, default=0.0)
    K_pp2: float = param("1/s", "gain of motor 2; 0: K_pp", ge=0, default=0.0)


@dataclass(frozen=True)
class Rotary:
    K_pp: float = param("1/s", "position loop gain", gt=0)
    f: float = param("N·m", "friction", ge=0)
    M_g: float = param("N·m", "gravity torque")
    B_c: float = param("rad", "compensation", ge=0)


AXES = {"x": Screw(30.0, 1.5e8, 250.0, 0.5, 0.0, 1e-5), "y": Twin(30.0, 1.5e8, 1.5e8, 150.0, 150.0, 0.0, 0.0),
        "b": Rotary(30.0, 15.0, 196.0, 5e-5)}


def fault(text: str, duration: float = 10.0) -> AxisFault:
    (f,) = parse_faults([__import__("yaml").safe_load(text)], "scn.yaml", duration, 0, "faults", KINDS, AXES)
    return f


def test_a_ramp_is_a_midpoint_staircase_from_the_value_in_force():
    """b_m ramps from 0 to 20 um over 4 ticks from t = 10 ms: each interval carries the
    ramp's value at its midpoint; a later step takes over from the value then in force."""
    grow = fault("{type: backlash_growth, t: 0.01, axis: x, b_m: 2.0e-5, ramp: 0.004}")
    s = AxisFaultSchedule(AXES["x"], MS, [grow])
    assert s.params(9) is AXES["x"] and s.params(-1) is AXES["x"]
    assert [s.params(i).b_m for i in range(10, 15)] == [2e-5 * (j + 0.5) / 4 for j in range(4)] + [2e-5]
    assert s.params(14).f_t == 250.0 and [i for i in range(30) if s.changes(i)] == list(range(10, 15))
    s.add(fault("{type: backlash_growth, t: 0.012, axis: x, b_m: 1.0e-5}"))
    assert [s.params(i).b_m for i in (11, 12, 13, 20)] == [2e-5 * 1.5 / 4, 1e-5, 1e-5, 1e-5]
    (ev,) = s.statuses_at(12)
    kv = dict(ev.values)
    assert float(kv["b_m_before"]) == 2e-5 * 1.5 / 4 and float(kv["b_m_after"]) == 1e-5
    assert s.event_ticks() == [10, 12]


def test_a_ramp_longer_than_any_run_costs_two_numbers():
    """A ramp of 1e300 s (the fuzzer's find) is scheduled as an interval, not as a set of
    its ticks: the schedule builds at once and cuts a compiled loop only inside its window."""
    slow = fault("{type: backlash_growth, t: 0.01, axis: x, b_m: 2.0e-5, ramp: 1.0e+300}")
    s = AxisFaultSchedule(AXES["x"], MS, [slow])
    assert s.changes(10) and s.changes(10**9) and not s.changes(9)
    parts = s.segments(0, 20)
    assert [(a, b) for a, b, _ in parts] == [(0, 11)] + [(k, k + 1) for k in range(11, 20)]


def test_sides_of_a_twin_drive():
    """A value without side sets both sides' fields, with a side that side's only; a
    motor's own K_pp starts from the axis's (0 stands for it)."""
    both = fault("{type: backlash_growth, t: 1.0, axis: y, b_m: 5.0e-6}")
    side = fault("{type: twin_side_damage, t: 1.0, axis: y, side: 2, K_a: 5.0e+7, f_t: 450.0}")
    gain = fault("{type: servo_mismatch, t: 2.0, axis: y, side: 1, K_pp: 20.0, ramp: 0.002}")
    s = fault_schedules([both, side, gain], AXES, MS)["y"]
    p = s.params(2001)
    assert (p.b_m1, p.b_m2, p.K_a1, p.K_a2, p.f_t1, p.f_t2) == (5e-6, 5e-6, 1.5e8, 5e7, 150.0, 450.0)
    assert [s.params(i).K_pp1 for i in (1999, 2000, 2001, 2002)] == [0.0, 30.0 - 10.0 * 0.25, 30.0 - 10.0 * 0.75, 20.0]
    assert s.params(2002).K_pp2 == 0.0 and s.params(2002).K_pp == 30.0
    whole = fault("{type: servo_mismatch, t: 1.0, axis: y, K_pp: 25.0}")
    assert fault_schedules([whole], AXES, MS)["y"].params(1000).K_pp == 25.0


def test_segments_and_tick_updates_follow_the_changes():
    """A compiled loop runs the ticks between changes in one call with the parameters of
    their intervals (tick k integrates interval k - 1); ticks run one by one get new
    parameters exactly where they change."""
    s = AxisFaultSchedule(AXES["x"], MS, [fault("{type: friction_change, t: 0.005, axis: x, f_t: 300.0, ramp: 0.002}")])
    segs = s.segments(0, 20)
    assert [(a, b) for a, b, _ in segs] == [(0, 6), (6, 7), (7, 8), (8, 20)]
    for a, b, p in segs:
        assert p == as_jit(s.params(a - 1)) and type(p) is type(as_jit(AXES["x"]))
    assert s.segments(7, 7) == [] and [(a, b) for a, b, _ in s.segments(6, 8)] == [(6, 7), (7, 8)]
    got = [k for k in range(1, 20) if s.update(k - 1) is not None]
    assert got == [1, 6, 7, 8]  # the first tick, then the intervals 5, 6, 7 that change
    assert s.update(3) is not None  # ticks out of order: recomputed


@pytest.mark.parametrize("text, key, words", [
    ("{type: backlash_growth, t: 1.0, axis: w, b_m: 1.0e-5}", "faults[0].axis", "allowed axes: x, y, b"),
    ("{type: backlash_growth, t: 1.0, axis: x, b_m: -1.0e-6}", "faults[0].b_m", "[0, inf) m"),
    ("{type: backlash_growth, t: 1.0, axis: x, b_m: 1.0e-5, ramp: -0.5}", "faults[0].ramp", "[0, inf) s"),
    ("{type: backlash_growth, t: 11.0, axis: x, b_m: 1.0e-5}", "faults[0].t", "[0, 10] s"),
    ("{type: backlash_growth, t: 1.0, axis: b, b_m: 1.0e-5}", "faults[0].b_m", "axis b has no b_m"),
    ("{type: backlash_growth, t: 1.0, axis: x, side: 1, b_m: 1.0e-5}", "faults[0].side", "not twin-driven"),
    ("{type: twin_side_damage, t: 1.0, axis: x, side: 1, K_a: 1.0e+8}", "faults[0].axis", "twin-driven axes: y"),
    ("{type: twin_side_damage, t: 1.0, axis: y, K_a: 1.0e+8}", "faults[0].side", "missing required key"),
    ("{type: twin_side_damage, t: 1.0, axis: y, side: 3, K_a: 1.0e+8}", "faults[0].side", "[1, 2]"),
    ("{type: twin_side_damage, t: 1.0, axis: y, side: 1, K_a: 0.0}", "faults[0].K_a", "(0, inf) N/m"),
    ("{type: friction_change, t: 1.0, axis: b}", "faults[0]", "needs a value: one of f"),
    ("{type: friction_change, t: 1.0, axis: x, f: 2.0}", "faults[0].f", "takes here: f_t, f_b"),
    ("{type: imbalance, t: 1.0, axis: x, M_g: 10.0}", "faults[0].M_g", "imbalance takes here: nothing"),
    ("{type: servo_mismatch, t: 1.0, axis: x, K_pp: 0.0}", "faults[0].K_pp", "(0, inf) 1/s"),
    ("{type: servo_mismatch, t: 1.0, axis: x}", "faults[0]", "needs a value: one of K_pp"),
    ("{type: wear, t: 1.0, axis: x}", "faults[0].type", "allowed: backlash_growth"),
])
def test_bad_faults_name_file_key_and_range(text, key, words):
    with pytest.raises(ConfigError) as exc:
        fault(text)
    assert exc.value.key == key, str(exc.value)
    assert words in str(exc.value) and "scn.yaml" in str(exc.value)


def test_the_event_replays_the_fault_and_the_timeline_carries_it():
    """The ground-truth event names type, t, axis, side, ramp (as in effect, whole ticks),
    the values and each field before and after; its keys as a scenario fault give the
    same schedule. The timeline parameter and the live parser carry axis faults too."""
    f = fault("{type: twin_side_damage, t: 0.0104, axis: y, side: 2, f_t: 450.0, ramp: 0.0025}")
    s = AxisFaultSchedule(AXES["y"], MS, [f])
    (ev,) = s.statuses_at(11)
    kv = dict(ev.values)
    assert ev.name == "axis/twin_side_damage" and ev.level == 1 and ev.hardware_id == "feed_axes"
    assert kv["t"] == repr(0.011) and kv["ramp"] == repr(0.003) and kv["side"] == "2" and kv["origin"] == "scenario"
    assert (kv["f_t2_before"], kv["f_t2_after"], kv["f_t"]) == ("150.0", "450.0", "450.0")
    replay = {k: kv[k] for k in ("type", "t", "axis", "side", "ramp", "f_t")}
    g = fault(str({k: v if k in ("type", "axis") else float(v) for k, v in replay.items()}))
    assert [AxisFaultSchedule(AXES["y"], MS, [g]).params(i) for i in range(8, 16)] == [s.params(i) for i in range(8, 16)]
    tl = Timeline((), (), (f,))
    assert from_parameter(to_parameter(tl), "node", kinds=KINDS, axes=AXES) == tl
    assert parse_axis_fault(axis_fault_mapping(f), "x", math.inf, "k", AXES) == f
    live = parse_live_fault("{type: backlash_growth, axis: x, b_m: 2e-5}", "node", 0, 1.25, kinds=KINDS, axes=AXES)
    assert live == AxisFault(1.25, "x", "backlash_growth", (("b_m", 2e-5),), 0, 0.0, "live")  # 2e-5: a number
    with pytest.raises(ConfigError, match="in the past"):
        parse_live_fault("{type: backlash_growth, axis: x, b_m: 2e-5, t: 1.0}", "node", 0, 1.25, kinds=KINDS, axes=AXES)
