"""Ground truth (per-tooth chip thickness and force, fault events) in every bag, and live
fault injection through the cutting_process node's ``inject_fault`` parameter (a real
parameter service call, nothing mocked). The scalar live-fault parameters set as ``ros2 param
set`` sets them are tested in ``test_ros2_tools.py``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock

from mc_sim_bringup.engines.mc5_direct import DirectEngine
from mc_sim_bringup.graph import InProcessGraph
from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
from mc_sim_process.timeline import Timeline
from mc_sim_diag.bagio import read_bag
from mc_sim_process.faults import ToothBreakage
from mc_sim_process.milling import cutting_forces
from graph_helpers import fresh_domain, read, short


def statuses(msgs: dict, topic: str = "/mc5/process/events") -> list[tuple[int, object]]:
    return [(ts, st) for ts, m in msgs.get(topic, []) for st in m.status]


def test_graph_ground_truth_equals_lockstep_bag(example2_graph, tmp_path):
    """The node graph's process/teeth and process/events equal the lockstep engine's bag."""
    scn, res, msgs = example2_graph
    LockstepEngine(replace(scn, output=replace(scn.output, bag=tmp_path / "ls"))).run()
    ref = read(tmp_path / "ls")
    for topic in ("/mc5/process/teeth", "/mc5/process/events"):
        assert len(msgs[topic]) == len(ref[topic]), topic
        for (ta, a), (tb, b) in zip(msgs[topic], ref[topic]):
            assert ta == tb
            if topic.endswith("teeth"):
                np.testing.assert_array_equal(a.position, b.position)
                np.testing.assert_array_equal(a.effort, b.effort)
                assert list(a.name) == [f"tooth_{i}" for i in range(1, 7)]
            else:
                assert [(s.name, s.level, [(v.key, v.value) for v in s.values]) for s in a.status] == \
                       [(s.name, s.level, [(v.key, v.value) for v in s.values]) for s in b.status]


def test_events_name_breakage_and_runout(example2_graph):
    """Example 2: run-out per tooth at t = 0, tooth 5 breaks at 1.0 s; after it, tooth 5
    never cuts again while the others do, and F_c follows the Kienzle law of h."""
    scn, res, msgs = example2_graph
    ev = statuses(msgs)
    assert ev[0][0] == 0 and ev[0][1].name == "cutter/runout"
    radii = {v.key: float(v.value) for v in ev[0][1].values}
    assert [radii[f"r_{i}"] for i in range(1, 7)] == pytest.approx(list(scn.process.radii), abs=0)
    assert sum(radii[f"runout_{i}"] for i in range(1, 7)) == pytest.approx(0.0, abs=1e-15)
    (t_ns, brk), = [(t, s) for t, s in ev if s.name == "cutter/tooth_breakage"]
    kv = {v.key: v.value for v in brk.values}
    assert kv["tooth"] == "5" and float(kv["t"]) == pytest.approx(1.0, abs=1e-12) and kv["origin"] == "scenario"
    assert brk.level == 2 and t_ns == 1_000_000_000
    teeth = msgs["/mc5/process/teeth"]
    t = np.array([ts for ts, _ in teeth]) / 1e9
    h = np.array([m.position for _, m in teeth])
    fc = np.array([m.effort for _, m in teeth])
    after = t > 1.0 + 1e-9
    assert np.all(h[after, 4] == 0.0) and np.all(fc[after, 4] == 0.0)
    assert h[(t > 0.9) & (t <= 1.0), 4].max() > 0.0
    assert all(h[after, i].max() > 0.0 for i in (0, 1, 2, 3, 5))
    np.testing.assert_allclose(fc, cutting_forces(scn.process, h), rtol=1e-12)
    engaged = (h > 0).sum(axis=1)
    assert engaged.max() <= 3 and engaged[(t > 0.6) & (t < 1.0)].min() >= 1  # 6 teeth, half immersion


def test_direct_engine_bag_has_ground_truth(tmp_path):
    """The direct engine's bag carries the same ground truth, readable with bagio."""
    scn = short("example2", 1.05)
    scn = replace(scn, output=replace(scn.output, bag=tmp_path / "d"))
    res = DirectEngine(scn).run()
    data = read_bag(tmp_path / "d")
    np.testing.assert_array_equal(data.truth_h, res.h)
    ev = data.fault_events()
    assert [(e["name"], e.get("tooth")) for e in ev] == [("cutter/runout", None), ("cutter/tooth_breakage", 5)]
    assert ev[1]["t"] == pytest.approx(1.0)


class _Injector(Node):
    """Sets ``inject_fault`` on the cutting_process node once sim time passes ``at``."""

    def __init__(self, context, target: str, at: float, values: list[str]) -> None:
        super().__init__("injector", context=context)
        self.client = AsyncParameterClient(self, target)
        self.at, self.values = at, list(values)
        self.results: list = []
        self.create_subscription(Clock, "/clock", self._on_clock, 10)

    def _on_clock(self, msg: Clock) -> None:
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        if t >= self.at and self.values and not self.results:
            self.results.append(None)
            fut = self.client.set_parameters([Parameter("inject_fault", value=v) for v in self.values])
            fut.add_done_callback(lambda f: self.results.__setitem__(0, f.result()))
            self.values = []


def _run_injecting(scn, bag, node: str, at: float, values: list[str]):
    """Run ``scn``'s graph in process, setting ``inject_fault`` of ``node`` to each of
    ``values`` (one parameter call) at sim time ``at``; returns the run result and the
    set_parameters results."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        inj = _Injector(ctx, node, at, values)
        with InProcessGraph(scn, bag=bag, context=ctx, extra_nodes=(inj,)) as g:
            res = g.run(wall_limit=300)
            while inj.results and inj.results[0] is None:  # pragma: no cover - normally done
                g.executor.spin_once(timeout_sec=0.05)
        inj.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return res, inj.results[0].results

def test_live_fault_injection_and_replay(tmp_path):
    """A breakage injected through the parameter service while the graph runs lands in the
    bag as a live event; a bad one is refused with the allowed range. Replaying the event
    as a scenario fault reproduces the run bit for bit."""
    scn = short("example1", 0.9)
    bag = tmp_path / "live"
    res, results = _run_injecting(scn, bag, "/mc5/cutting_process", 0.6,
                                  ["{type: tooth_breakage, tooth: 9}", "{type: tooth_breakage, tooth: 2}"])
    assert res.exit_code == 0
    bad, good = results
    assert not bad.successful and "tooth" in bad.reason and "[1, 3]" in bad.reason
    assert good.successful
    msgs = read(bag)
    (t_ns, brk), = [(t, s) for t, s in statuses(msgs) if s.name == "cutter/tooth_breakage"]
    kv = {v.key: v.value for v in brk.values}
    assert kv["origin"] == "live" and kv["tooth"] == "2"
    t_brk = float(kv["t"])
    assert 0.6 <= t_brk < 0.9 and t_ns == round(t_brk * 1e9)
    h = np.array([m.position for _, m in msgs["/mc5/process/teeth"]])
    k = int(round(t_brk / scn.comm_step))
    assert h[:k, 1].max() > 0 and np.all(h[k + 1:, 1] == 0.0)
    # replay: the same fault from the scenario gives the same signals
    replay = replace(scn, timeline=Timeline(scn.timeline.spindle, scn.timeline.feed_x, (ToothBreakage(t_brk, 2),)))
    ref = LockstepEngine(replay).run(bag=False)
    np.testing.assert_array_equal([m.vector.x for _, m in msgs["/mc5/feed/x/current"]], ref.signals["feed_x.I_MF_meas"])
    np.testing.assert_array_equal([m.wrench.torque.z for _, m in msgs["/mc5/process/wrench"]], ref.signals["process.M"])


def test_tooth_passes_counted_from_the_recorded_ground_truth(example2_graph):
    """A graph run's summary counts tooth passes from process/teeth: the same passes (to
    one per tooth at the window edges) as the lockstep engine's own pass log."""
    from mc_sim_bringup.summary import passes_from_truth

    scn, res, msgs = example2_graph
    teeth = msgs["/mc5/process/teeth"]
    t = np.array([ts for ts, _ in teeth]) / 1e9
    h = np.array([m.position for _, m in teeth])
    fc = np.array([m.effort for _, m in teeth])
    rows = passes_from_truth(t, h, fc)
    ref = LockstepEngine(scn).run(bag=False).passes
    assert abs(len(rows) - len(ref)) <= 6
    assert set(rows[rows[:, 0] > 1.01, 1].astype(int)) == {1, 2, 3, 4, 6}  # tooth 5 broke at 1.0 s
    # h max of the successor of the broken tooth (0.45 mm, spec A.9), seen at 1 kHz as well
    assert rows[:, 3].max() == pytest.approx(ref[:, 3].max(), rel=0.02)


def test_five_axis_live_axis_fault_and_its_replay(tmp_path):
    """An axis fault injected through feed_axes' ``inject_fault`` while the five-axis graph
    runs takes effect at the next tick and lands in the bag as a live event (a fault on an
    axis without that parameter is refused, naming key and allowed values); the recorded
    event as the scenario's fault gives the same messages on every topic bit for bit."""
    from mc_sim_bringup.engines.five_axis import FiveAxisEngine
    from mc_sim_process.axis_faults import KINDS
    from mc_sim_process.faults import parse_faults

    scn = short("five_axis_s1", 0.5)
    bag = tmp_path / "live"
    res, results = _run_injecting(scn, bag, "/five_axis/feed_axes", 0.2,
                                  ["{type: backlash_growth, axis: b, b_m: 1.0e-5}",
                                   "{type: backlash_growth, axis: x, b_m: 2e-5, ramp: 0.05}"])
    assert res.exit_code == 0
    bad, good = results
    assert not bad.successful and "inject_fault.b_m" in bad.reason and "axis b has no b_m" in bad.reason
    assert good.successful
    (ev,) = read_bag(bag).fault_events()
    assert ev["name"] == "axis/backlash_growth" and ev["origin"] == "live" and ev["axis"] == "x"
    assert 0.2 <= ev["t"] < 0.45 and ev["stamp"] == pytest.approx(ev["t"], abs=1e-12) and ev["ramp"] == 0.05
    assert (ev["b_m_before"], ev["b_m_after"], ev["b_m"]) == (0.0, 2e-5, 2e-5)
    # replay: the recorded event as the scenario's fault
    mapping = {k: ev[k] for k in ("type", "t", "axis", "ramp", "b_m")}
    faults = parse_faults([mapping], scn.source, scn.duration, 0, "faults", KINDS, scn.machine.axes)
    replay = replace(scn, timeline=Timeline((), (), faults), output=replace(scn.output, bag=tmp_path / "replay"))
    FiveAxisEngine(replay, compiled=True).run(bag=True)
    got, ref = read(bag), read(tmp_path / "replay")
    assert set(got) == set(ref) | {"/clock"}
    for topic, msgs in ref.items():
        assert [ts for ts, _ in got[topic]] == [ts for ts, _ in msgs], topic
        for (_, a), (_, b) in zip(msgs, got[topic]):
            if hasattr(a, "status"):
                rows = [[(v.key, v.value) for v in s.values if v.key != "origin"] for s in a.status]
                assert rows == [[(v.key, v.value) for v in s.values if v.key != "origin"] for s in b.status]
            elif hasattr(a, "position"):
                for f in ("position", "velocity", "effort"):
                    np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=topic)
            else:
                va, vb = getattr(a, "vector", None) or a.point, getattr(b, "vector", None) or b.point
                assert (va.x, va.y, va.z) == (vb.x, vb.y, vb.z), topic
    x = [m.position[1] for _, m in got["/five_axis/feed/x/joint_states"]]
    k = int(round(ev["t"] / scn.comm_step))
    no_fault = FiveAxisEngine(scn, compiled=True).run(bag=False).signals["feed_x.position"]
    # the fault starts with interval [t_k, t_k+1), integrated at tick k + 1: the states up to tick k are unchanged
    np.testing.assert_array_equal(x[:k + 1], no_fault[:k + 1])
    assert x[k + 1] != no_fault[k + 1] and np.max(np.abs(np.asarray(x) - no_fault)) > 1e-7
