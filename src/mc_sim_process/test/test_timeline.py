"""The timeline: one serialisation pair to the nodes, one set-point function, one step rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mc_sim_core.errors import ConfigError
from mc_sim_core.steps import step_index
from mc_sim_process.faults import ToothBreakage, parse_live_fault
from mc_sim_process.timeline import CutStep, FeedSegment, SpindleStep, Timeline, from_parameter, segment_at, \
    setpoint_at, to_parameter
from mc_sim_process.turning import InsertFracture

DT = 1e-4


def _timeline() -> Timeline:
    return Timeline(spindle=(SpindleStep(0.0, 0.0), SpindleStep(0.1 + 0.2, 1234.5678901)),
                    feed_x=(FeedSegment(0.45, 1.0 / 3.0 * 1e-3), FeedSegment(1.7, -2e-3)),
                    faults=(ToothBreakage(1.23456789, 3),), cut=(CutStep(0.5, 1.5e-3, 0.2e-3), CutStep(2.0, 0.0, 0.0)))


def test_parameter_round_trip_is_exact():
    tl = _timeline()
    back = from_parameter(to_parameter(tl), "test", z=6)
    assert back == tl  # every float bit for bit, faults included
    lathe = Timeline((SpindleStep(0.0, 800.0),), (), (InsertFracture(2.5, 1.3),), (CutStep(0.5, 1e-3, 1e-4),))
    assert from_parameter(to_parameter(lathe), "test", kinds=("insert_fracture",)) == lathe
    assert from_parameter("", "test") == Timeline((), (), (), ())


@pytest.mark.parametrize("text, key, words", [
    ("{setpoints: [1, 2]", "timeline", "not valid YAML"),
    ("{setpoints: {}, fautls: []}", "timeline.fautls", "fautls"),
    ("{faults: [{type: tooth_breakage, t: 1.0, tooth: 9}]}", "timeline.faults[0].tooth", "[1, 6]"),
    ("{faults: [{type: insert_fracture, t: 1.0, force_factor: 1.2}]}", "timeline.faults[0].type", "tooth_breakage"),
    ("{setpoints: {spindle_speed: [{t: 1.0, rpm: 5}, {t: 0.5, rpm: 6}]}}", "timeline.setpoints.spindle_speed[1].t",
     "increase"),
])
def test_bad_parameter_names_the_key(text, key, words):
    with pytest.raises(ConfigError) as exc:
        from_parameter(text, "node /mc5/cutting_process", z=6, kinds=("tooth_breakage",))
    assert exc.value.key == key and words in str(exc.value)
    assert "cutting_process" in str(exc.value)


def _reference(tl: Timeline, k: int) -> tuple[float, ...]:
    """Independent reference: the last entry whose step index is <= k; x from the ramp sum."""
    w = 0.0
    for s in tl.spindle:
        if step_index(s.t, DT) <= k:
            w = s.rpm * 2 * math.pi / 60 * 1.5
    x = v = 0.0
    ks = [step_index(s.t, DT) for s in tl.feed_x]
    for i, s in enumerate(tl.feed_x):
        if ks[i] <= k:
            x0 = sum(tl.feed_x[j].velocity * (ks[j + 1] - ks[j]) * DT for j in range(i))
            v, x = s.velocity, x0 + s.velocity * (k - ks[i]) * DT
    d = f = 0.0
    for c in tl.cut:
        if step_index(c.t, DT) <= k:
            d, f = c.depth, c.feed
    return w, x, v, d, f


def test_setpoint_at_switches_at_the_step_index_and_follows_the_ramp():
    tl = _timeline()
    tb = tl.tables(DT, 1.5)
    k_sp = step_index(0.1 + 0.2, DT)
    assert k_sp == 3000  # 0.30000000000000004 s is the step of 0.3 s, not the next one
    assert tl.setpoint_at_step(tb, k_sp - 1, DT)[0] == 0.0
    assert tl.setpoint_at_step(tb, k_sp, DT)[0] == pytest.approx(1234.5678901 * 2 * math.pi / 60 * 1.5, rel=1e-15)
    assert tl.setpoint_at_step(tb, 0, DT) == (0.0, 0.0, 0.0, 0.0, 0.0)
    for k in (0, 4499, 4500, 4501, 4999, 5000, 12345, 16999, 17000, 17001, 19999, 20000, 30000):
        got = tl.setpoint_at_step(tb, k, DT)
        np.testing.assert_allclose(got, _reference(tl, k), rtol=1e-12, atol=1e-15)
    # the position is continuous across the feed change (a ramp, no jump)
    x_before, x_at = tl.setpoint_at_step(tb, 16999, DT)[1], tl.setpoint_at_step(tb, 17000, DT)[1]
    assert x_at - x_before == pytest.approx(1.0 / 3.0 * 1e-3 * DT, rel=1e-6)


def test_segment_at():
    keys = np.array([0, 10, 20], dtype=np.int64)
    assert [segment_at(k, keys) for k in (-1, 0, 9, 10, 19, 20, 99)] == [-1, 0, 0, 1, 1, 2, 2]
    assert segment_at(5, np.zeros(0, dtype=np.int64)) == -1
    assert setpoint_at(3, DT, *(np.zeros(0, dtype=t) for t in (np.int64, float, np.int64, float, float, np.int64,
                                                                   float, float))) == (0.0, 0.0, 0.0, 0.0, 0.0)


def test_live_faults_of_both_processes_go_through_one_parser():
    f = parse_live_fault("{type: tooth_breakage, tooth: 2}", "node", 4, 1.25)
    assert f == ToothBreakage(1.25, 2, "live")
    g = parse_live_fault("{type: insert_fracture, force_factor: 1.3}", "node", 1, 0.5, kinds=("insert_fracture",))
    assert g == InsertFracture(0.5, 1.3)
    with pytest.raises(ConfigError, match="in the past"):
        parse_live_fault("{type: insert_fracture, force_factor: 1.3, t: 0.1}", "node", 1, 0.5, kinds=("insert_fracture",))
    with pytest.raises(ConfigError, match="allowed: insert_fracture"):
        parse_live_fault("{type: tooth_breakage, tooth: 1}", "node", 1, 0.5, kinds=("insert_fracture",))
