"""The ROS 2 node graph (real rclpy nodes, nothing mocked): equality with the lockstep
engine, determinism, namespacing, isolation, participant failure, parameter errors, and
nodes started alone by their console scripts. The graph as the ros2 tools drive it (foreign
publishers, observers, parameter and service calls) is in ``test_ros2_tools.py``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mc_sim_bringup.graph import InProcessGraph, write_params_file
from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
from mc_sim_core.errors import ConfigError

from graph_helpers import TS, fresh_domain, read, run_graph, short


def test_graph_equals_lockstep_engine(example2_graph):
    """Node graph and lockstep engine give identical signals (bit for bit), breakage included."""
    scn, res, msgs = example2_graph
    assert res.exit_code == 0 and res.error is None
    ref = LockstepEngine(scn).run(bag=False)
    got = {
        "spindle.I_A_meas": [m.vector.x for _, m in msgs["/mc5/spindle/current"]],
        "spindle.U_A": [m.vector.x for _, m in msgs["/mc5/spindle/voltage"]],
        "spindle.omega_SH": [m.velocity[1] for _, m in msgs["/mc5/spindle/joint_states"]],
        "feed_x.x_T": [m.position[1] for _, m in msgs["/mc5/feed/x/joint_states"]],
        "feed_x.I_MF_meas": [m.vector.x for _, m in msgs["/mc5/feed/x/current"]],
        "process.M": [m.wrench.torque.z for _, m in msgs["/mc5/process/wrench"]],
        "process.load_Fx": [m.wrench.force.x for _, m in msgs["/mc5/process/load"]],
        "nc.x_set": [m.position[1] for _, m in msgs["/mc5/nc/setpoints"]],
    }
    for sig, values in got.items():
        np.testing.assert_array_equal(np.array(values), ref.signals[sig], err_msg=sig)
    assert max(got["process.M"]) > 20.0  # the cut and the breakage are in the run


def test_recorder_keeps_every_message(example2_graph):
    """No message lost: one message per tick on every topic, stamps = sim time of the tick,
    nothing before the first /clock."""
    scn, res, msgs = example2_graph
    ticks = scn.n_ticks + 1
    assert res.ticks == ticks
    assert "/mc5/process/events" in msgs  # events only when they happen (test_ground_truth.py)
    for topic, items in msgs.items():
        if topic == "/mc5/process/events":
            continue
        assert len(items) == ticks, topic
        stamps = np.array([ts for ts, _ in items])
        np.testing.assert_array_equal(stamps, np.arange(ticks) * 1_000_000)
    assert res.counts["/clock"] == ticks


def test_graph_is_deterministic(tmp_path):
    """The same scenario gives the same bag contents on every run."""
    scn = short("example1", 0.6)
    a, b = tmp_path / "a", tmp_path / "b"
    run_graph(scn, a)
    run_graph(scn, b)
    ma, mb = read(a), read(b)
    assert ma.keys() == mb.keys()
    for topic in ma:
        ra = [TS.serialize_cdr(m, type(m).__msgtype__) for _, m in ma[topic]]
        rb = [TS.serialize_cdr(m, type(m).__msgtype__) for _, m in mb[topic]]
        assert ra == rb, topic


def test_lost_messages_are_sent_again(tmp_path):
    """The lockstep readers are best effort: a lost message holds its tick until sim_clock
    repeats that tick's /clock and the participants publish their last outputs again. The
    run is still the lockstep engine's, bit for bit, and the bag has every message once."""
    scn = short("example2", 0.03)
    drops = {"nc_program": [3], "spindle_drive": [5, 6], "feed_axes": [9], "cutting_process": [0, 12]}
    with InProcessGraph(scn, bag=tmp_path / "bag", domain_id=fresh_domain(),
                        overrides={n: {"drop_ticks": d} for n, d in drops.items()}) as g:
        res = g.run(wall_limit=120)
        resends = g.clock.resends
        answered = {n: g.nodes[n].republished for n in drops}
    assert res.exit_code == 0 and res.error is None
    assert resends >= len(drops) + 1  # at least one repeated /clock per lost tick (5, 6 may share one)
    assert all(n >= 1 for n in answered.values()), answered
    msgs = read(tmp_path / "bag")
    ticks = scn.n_ticks + 1
    for topic, items in msgs.items():
        if topic != "/mc5/process/events":
            assert [ts for ts, _ in items] == [k * 1_000_000 for k in range(ticks)], topic
    ref = LockstepEngine(scn).run(bag=False)
    np.testing.assert_array_equal([m.vector.x for _, m in msgs["/mc5/spindle/current"]],
                                  ref.signals["spindle.I_A_meas"])
    np.testing.assert_array_equal([m.position[1] for _, m in msgs["/mc5/feed/x/joint_states"]],
                                  ref.signals["feed_x.x_T"])
    np.testing.assert_array_equal([m.position[1] for _, m in msgs["/mc5/nc/setpoints"]], ref.signals["nc.x_set"])


def test_namespacing(tmp_path):
    """A machine in another namespace publishes all its topics under it."""
    scn = replace(short("example1", 0.05), namespace="cell2/mc5")
    res = run_graph(scn, tmp_path / "bag")
    topics = set(read(tmp_path / "bag"))
    assert res.exit_code == 0
    assert "/cell2/mc5/spindle/current" in topics and "/cell2/mc5/process/wrench" in topics
    assert all(t.startswith("/cell2/mc5/") or t == "/clock" for t in topics)


def test_two_runs_on_one_machine_do_not_see_each_other(tmp_path):
    """Two graphs running at the same time in different domains, one with a different
    spindle speed, each give exactly their own lockstep result."""
    s1 = short("example1", 0.3)
    s2 = replace(s1, timeline=replace(s1.timeline, spindle=(replace(s1.timeline.spindle[0], rpm=800.0),)))
    results = {}

    def worker(key, scn):
        results[key] = run_graph(scn, tmp_path / key)

    threads = [threading.Thread(target=worker, args=(k, s)) for k, s in (("a", s1), ("b", s2))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    for key, scn in (("a", s1), ("b", s2)):
        assert results[key].exit_code == 0
        ref = LockstepEngine(scn).run(bag=False)
        got = np.array([m.velocity[1] for _, m in read(tmp_path / key)["/mc5/spindle/joint_states"]])
        np.testing.assert_array_equal(got, ref.signals["spindle.omega_SH"])


def test_missing_participant_stops_clock_with_its_name():
    """A participant that never answers makes sim_clock stop within its timeout, naming it."""
    import rclpy
    from rclpy.parameter import Parameter

    from mc_sim_bringup.sim_clock_node import EXIT_TIMEOUT, SimClockNode
    from mc_sim_drives.spindle_drive_node import SpindleDriveNode

    scn = short("example1", 0.1)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        from mc_sim_bringup.graph import _to_ros, graph_parameters

        params = graph_parameters(scn, timeout=1.0)
        spindle = SpindleDriveNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros(params["spindle_drive"]))
        clock = SimClockNode(context=ctx, namespace="mc5",
                             parameter_overrides=[*_to_ros(params["sim_clock"]),
                                                  Parameter("participants", value=["spindle/joint_states",
                                                                                   "process/load"]),
                                                  Parameter("startup_timeout", value=2.0)])
        from rclpy.experimental import EventsExecutor

        ex = EventsExecutor(context=ctx)
        ex.add_node(spindle)
        ex.add_node(clock)
        t0 = time.perf_counter()
        while not clock.done.done() and time.perf_counter() - t0 < 20:
            ex.spin_until_future_complete(clock.done, timeout_sec=0.5)
        assert clock.done.done()
        assert clock.exit_code == EXIT_TIMEOUT
        assert "process/load" in clock.error and "spindle" not in clock.error.split("publisher on")[-1]
        assert time.perf_counter() - t0 < 10
    finally:
        rclpy.try_shutdown(context=ctx)


def test_clock_keeps_within_the_recorder_lag(tmp_path):
    """sim_clock never runs more than ``max_recorder_lag`` ahead of what the recorder has
    written, even when the recorder takes its messages only every 50 ms (about 50 ticks of
    this graph), and the bag is complete when the run is reported finished."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    scn = short("example1", 0.15)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        watcher = rclpy.create_node("watcher", namespace="mc5", context=ctx)
        seen = {"progress": -1, "lag": 0, "polls": 0}

        def on_progress(msg: Clock) -> None:
            seen["progress"] = msg.clock.sec * 10**9 + msg.clock.nanosec
            seen["polls"] += 1

        def on_clock(msg: Clock) -> None:
            t = msg.clock.sec * 10**9 + msg.clock.nanosec
            if seen["progress"] >= 0:
                seen["lag"] = max(seen["lag"], t - seen["progress"])

        watcher.create_subscription(Clock, "bag_recorder/progress", on_progress, 100)
        watcher.create_subscription(Clock, "/clock", on_clock, 100)
        overrides = {"bag_recorder": {"poll_period": 0.05}, "sim_clock": {"max_recorder_lag": 0.01}}
        with InProcessGraph(scn, bag=tmp_path / "bag", context=ctx, extra_nodes=(watcher,),
                            overrides=overrides) as g:
            res = g.run(wall_limit=120)
            progress = g.nodes["bag_recorder"].progress_ns
        assert res.exit_code == 0
        assert progress == round(scn.duration * 1e9)  # the last tick was written before the end
        assert all(n == res.ticks for t, n in res.counts.items() if not t.endswith("events"))
        assert seen["polls"] >= 10  # the clock had to wait for the recorder again and again
        assert 5_000_000 <= seen["lag"] <= 12_000_000  # the bound (10 ms) was reached, never passed
    finally:
        rclpy.try_shutdown(context=ctx)


def test_recorder_of_chosen_topics_without_clock(tmp_path):
    """A recorder asked for one topic (no /clock) still takes its time from /clock and
    records that topic complete, one message per tick."""
    scn = short("example1", 0.05)
    res = run_graph(scn, tmp_path / "bag", overrides={"bag_recorder": {"topics": ["spindle/current"]}})
    assert res.exit_code == 0
    assert res.counts == {"/mc5/spindle/current": res.ticks}
    assert list(read(tmp_path / "bag")) == ["/mc5/spindle/current"]


def test_paced_clock_keeps_to_its_real_time_factor():
    """Paced mode: sim time never runs ahead of real_time_factor x wall time; a factor set at
    run time outside [0, 1000] is refused with the range named."""
    from rclpy.parameter import Parameter

    scn = short("example1", 0.1)
    with InProcessGraph(scn, domain_id=fresh_domain(), overrides={"sim_clock": {"real_time_factor": 0.1}}) as g:
        refused = g.clock.set_parameters([Parameter("real_time_factor", value=-1.0)])[0]
        assert not refused.successful and "[0, 1000]" in refused.reason
        assert g.clock.rtf == 0.1
        res = g.run(wall_limit=60)
    assert res.exit_code == 0 and res.sim_s == scn.duration
    assert res.wall_s >= scn.duration / 0.1 * 0.99  # 0.1 s of sim time took at least 1 s


def test_recorder_without_progress_stops_clock_with_its_name(tmp_path):
    """A recorder that writes nothing within ``timeout`` stops sim_clock with exit code 4 and
    an error naming the recorder's progress topic: the run never goes on without the bag."""
    scn = short("example1", 0.2)
    overrides = {"bag_recorder": {"poll_period": 1.0}, "sim_clock": {"max_recorder_lag": 0.001, "timeout": 0.5}}
    with InProcessGraph(scn, bag=tmp_path / "bag", domain_id=fresh_domain(), overrides=overrides) as g:
        res = g.run(wall_limit=60)
    assert res.exit_code == 4
    assert "recorder (/mc5/bag_recorder/progress)" in res.error and "no progress within 0.5 s" in res.error



@pytest.mark.parametrize("node,params,key,text", [
    ("spindle_drive", {"main_drive.J_M": -1.0}, "main_drive.J_M", "(0, 1000]"),
    ("spindle_drive", {"model": "ac_servo"}, "model", "allowed: dc_flux_weakening"),
    ("feed_axes", {"axes": ["X"]}, "axes", "expected distinct lower-case axis names"),
    ("feed_axes", {"axes": ["x", "y"], "models": ["pmsm_ballscrew", "linear_motor"]}, "models",
     "allowed: pmsm_ballscrew"),
    ("feed_axes", {"axes": ["x", "y"], "models": ["pmsm_ballscrew"]}, "models", "one model per axis"),
    ("feed_axes", {"load_axes": ["y"]}, "load_axes", "hosted: ['x']"),
    ("feed_axes", {"feed_x.m_T": "heavy"}, "feed_x.m_T", "expected a number"),
    ("cutting_process", {"process.radii": [0.025, -1.0]}, "process.radii", "(0, 1]"),
    ("cutting_process", {"timeline": "{faults: [{type: tooth_breakage, t: 1.0, tooth: 9}]}"}, "timeline.faults[0].tooth",
     "[1, 3]"),
    ("nc_program", {"gear_ratio": 0.0}, "gear_ratio", "(0, 100]"),
    ("sim_clock", {"participants": ["no/such_topic"]}, "participants", "not a topic"),
    ("sim_clock", {"max_recorder_lag": 10.0}, "max_recorder_lag", "(0, 5]"),
])
def test_bad_parameters_are_refused_at_start(node, params, key, text):
    """Bad parameters: ConfigError naming the node and the parameter, before anything runs."""
    import importlib

    import rclpy

    from mc_sim_bringup.graph import NODES, _to_ros, graph_parameters

    scn = short("example1", 0.1)
    p = graph_parameters(scn)[node]
    p.update(params)
    module, cls = NODES[node][2].split(":")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        with pytest.raises(ConfigError) as info:
            getattr(importlib.import_module(module), cls)(context=ctx, namespace="mc5", parameter_overrides=_to_ros(p))
        assert info.value.key == key
        assert f"node '/mc5/{node}'" in str(info.value) and text in str(info.value)
    finally:
        rclpy.try_shutdown(context=ctx)


def test_feed_axes_hosts_freely_named_axes_and_needs_no_cutting_process():
    """feed_axes: any axis names, a model per axis, and process/load only with load_axes."""
    import rclpy

    from mc_sim_bringup.graph import _to_ros, graph_parameters
    from mc_sim_drives.feed_axes_node import FeedAxesNode

    mc5 = graph_parameters(short("example1", 0.1))["feed_axes"]
    two = {k: v for k, v in mc5.items() if k != "load_axes"}
    two.update({"axes": ["x", "b2"], "models": ["pmsm_ballscrew", "pmsm_ballscrew"]})
    two.update({k.replace("feed_x.", "feed_b2."): v for k, v in mc5.items() if k.startswith("feed_x.")})
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        with_load = FeedAxesNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros(mc5))
        without = FeedAxesNode(context=ctx, namespace="m2", node_name="feed_axes_2", parameter_overrides=_to_ros(two))
        subs = {n: sorted(s.topic_name for s in node.subscriptions) for n, node in
                (("mc5", with_load), ("m2", without))}
        pubs = sorted(p.topic_name for p in without.publishers)
        assert "/mc5/process/load" in subs["mc5"] and [ax.load for ax in with_load.axes] == [0]
        assert not any(t.endswith("process/load") for t in subs["m2"]) and "/m2/nc/setpoints" in subs["m2"]
        assert {"/m2/feed/b2/joint_states", "/m2/feed/b2/current", "/m2/feed/x/joint_states"} <= set(pubs)
        assert [ax.name for ax in without.axes] == ["x", "b2"] and [ax.load for ax in without.axes] == [None, None]
        with_load.destroy_node()
        without.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_console_script_refuses_bad_params_file(tmp_path):
    """A node started alone by its console script with a bad params file exits 2 with a
    message naming node and parameter."""
    scn = short("example1", 0.1)
    params = write_params_file(scn, tmp_path / "params.yaml")
    text = params.read_text().replace("J_M: 0.06", "J_M: -0.06")
    params.write_text(text)
    env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain()))
    exe = Path(sys.prefix) / "lib" / "mc_sim_drives" / "spindle_drive"
    proc = subprocess.run([str(exe), "--ros-args", "--params-file", str(params), "-r", "__ns:=/mc5"],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2
    assert "node '/mc5/spindle_drive'" in proc.stderr and "main_drive.J_M" in proc.stderr


def test_each_node_as_its_own_process(tmp_path):
    """The realistic deployment: every node is its own OS process started by its console
    script with the generated params file; the bag equals the lockstep engine's result."""
    from mc_sim_bringup.supervisor import run_processes

    scn = short("example1", 0.3)
    env_domain = str(fresh_domain())
    old = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = env_domain
    try:
        res = run_processes(scn, bag=tmp_path / "bag", log_dir=tmp_path / "logs", timeout=60.0)
    finally:
        if old is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = old
    assert all(code in (0, -2, 130) for code in res.exit_codes.values()), res.exit_codes
    msgs = read(tmp_path / "bag")
    ref = LockstepEngine(scn).run(bag=False)
    got = np.array([m.vector.x for _, m in msgs["/mc5/feed/x/current"]])
    np.testing.assert_array_equal(got, ref.signals["feed_x.I_MF_meas"])
    assert len(msgs["/clock"]) == scn.n_ticks + 1


def test_nodes_run_on_sim_time_with_one_clock_subscription(tmp_path):
    """Every lockstep node's ROS clock shows the sim time of the last tick, fed from its one
    /clock subscription (rclpy's TimeSource subscription is removed, share_clock)."""
    scn = short("example1", 0.05)
    with InProcessGraph(scn, bag=tmp_path / "bag", domain_id=fresh_domain()) as g:
        res = g.run(wall_limit=60)
        assert res.exit_code == 0
        for name in ("nc_program", "spindle_drive", "feed_axes", "cutting_process", "bag_recorder"):
            node = g.nodes[name]
            assert node.get_parameter("use_sim_time").value is True
            assert node.get_clock().now().nanoseconds == scn.n_ticks * 1_000_000, name
            # the recorder takes its messages from a helper node that is never spun
            subs = [*node.subscriptions, *(node.sink.subscriptions if name == "bag_recorder" else [])]
            clock_subs = [s for s in subs if s.topic_name == "/clock"]
            assert len(clock_subs) == 1, name


def _start_by_hand(scn, tmp_path, extra: list[str] = ()) -> dict:
    """Every node of the graph started as ``ros2 run`` would (console script, params file),
    with no supervisor: the processes by node name."""
    from mc_sim_bringup.graph import NODES, graph_parameters
    from mc_sim_bringup.supervisor import START_ORDER, executable

    params = write_params_file(scn, tmp_path / "params.yaml", bag=tmp_path / "bag")
    env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain()))
    names = [n for n in START_ORDER if n in graph_parameters(scn, bag=tmp_path / "bag")]
    assert set(names) <= set(NODES)
    return {n: subprocess.Popen(executable(n) + ["--ros-args", "--params-file", str(params), "-r",
                                                 f"__ns:=/{scn.namespace}", *extra],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for n in names}


def test_hand_started_graph_finishes_by_itself(tmp_path):
    """Started by hand, every node exits 0 by itself at the end of the run (sim_clock's
    ~/finished), the recorder once it has closed a complete bag."""
    scn = short("example1", 0.2)
    procs = _start_by_hand(scn, tmp_path)
    try:
        codes = {n: p.wait(timeout=180) for n, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    assert codes == {n: 0 for n in procs}
    assert (tmp_path / "bag" / "metadata.yaml").exists()
    msgs = read(tmp_path / "bag")
    assert {len(v) for k, v in msgs.items() if not k.endswith("events")} == {scn.n_ticks + 1}


def test_exit_at_end_false_keeps_the_nodes_running(tmp_path):
    """``exit_at_end: false`` (interactive use): the nodes outlive the run until stopped."""
    scn = short("example1", 0.1)
    procs = _start_by_hand(scn, tmp_path, ["-p", "exit_at_end:=false"])
    try:
        assert procs["sim_clock"].wait(timeout=180) == 0
        time.sleep(3.0)
        alive = [n for n, p in procs.items() if p.poll() is None]
        assert set(alive) == set(procs) - {"sim_clock"}
        for n in alive:
            procs[n].send_signal(signal.SIGINT)
        assert {n: procs[n].wait(timeout=60) for n in alive} == {n: 0 for n in alive}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    assert (tmp_path / "bag" / "metadata.yaml").exists()
