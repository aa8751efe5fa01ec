"""A live graph driven the way the ros2 command-line tools drive it, with real rclpy clients
on the same services, types and QoS they use (ros2cli is not on PyPI; what each test stands
in for is named in its docstring), nothing mocked:

- ``ros2 node list`` / ``ros2 topic list -t`` / ``ros2 service call``: graph queries and
  sim_clock's std_srvs/Trigger services;
- ``ros2 param list/get/describe/set``: the rcl_interfaces parameter services, values typed
  as ros2param parses them (YAML scalars);
- ``ros2 param dump`` and ``ros2 run ... --params-file``: dumps load back and run the same graph;
- ``ros2 topic echo``: the QoS an observer gets by default and the one that gives live values;
- ``ros2 topic pub``: a publisher outside the graph on a lockstep topic.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from graph_helpers import TS, fresh_domain, read, short
from mc_sim_bringup.graph import NODES, InProcessGraph
from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
from mc_sim_core.errors import ConfigError, ForeignInputError
from mc_sim_core.ros import CLOCK_QOS, LOCKSTEP_QOS
from mc_sim_core.topics import machine_topics
from mc_sim_diag.bagio import read_bag


def _wait(executor, fut, timeout: float = 20.0):
    executor.spin_until_future_complete(fut, timeout_sec=timeout)
    assert fut.done(), "the service did not answer"
    return fut.result()


@pytest.fixture
def idle_graph(tmp_path):
    """An example1 graph whose sim_clock waits for ~/start, plus a parameter-client node."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    cli = Node("param_client", context=ctx)
    try:
        with InProcessGraph(short("example1", 0.1), bag=tmp_path / "bag", context=ctx, extra_nodes=(cli,),
                            diagnosis=True, overrides={"sim_clock": {"autostart": False}}) as g:
            yield g, cli
    finally:
        cli.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _client(g, cli, name: str) -> AsyncParameterClient:
    client = AsyncParameterClient(cli, g.nodes[name].get_fully_qualified_name())
    assert client.wait_for_services(timeout_sec=10.0)
    return client


def _call(executor, client, request, timeout: float = 20.0):
    """One service call as ``ros2 service call`` makes it: wait for the service, call, wait."""
    assert client.wait_for_service(timeout_sec=10.0), f"{client.srv_name}: no service"
    return _wait(executor, client.call_async(request), timeout)


# --- ros2 node list, ros2 topic list -t, ros2 service call ----------------------------------

def test_node_and_topic_lists_match_the_topic_table(idle_graph):
    """``ros2 node list`` shows every graph node in the machine namespace; ``ros2 topic list
    -t`` shows every per-tick topic of the generated topic table with its message type, and
    /clock as rosgraph_msgs/msg/Clock."""
    g, cli = idle_graph
    want = {f"/mc5/{tp.name}": [tp.msgtype] for tp in machine_topics("mc5")}
    end = time.monotonic() + 20
    while True:
        g.executor.spin_once(timeout_sec=0.05)
        nodes = {(n, ns) for n, ns in cli.get_node_names_and_namespaces()}
        topics = dict(cli.get_topic_names_and_types())
        if ({(n, "/mc5") for n in NODES} <= nodes and all(t in topics for t in want)) or time.monotonic() > end:
            break
    assert {(n, "/mc5") for n in NODES} <= nodes, nodes
    assert {t: topics.get(t) for t in want} == want
    assert topics["/clock"] == ["rosgraph_msgs/msg/Clock"]


def test_sim_clock_services_start_pause_resume(idle_graph, tmp_path):
    """``ros2 service call /mc5/sim_clock/{start,pause,resume} std_srvs/srv/Trigger``: with
    autostart false nothing ticks before start; start answers ``started`` (then ``already
    running``); pause holds sim time until resume; the run then ends normally with every
    tick of the bag equal to an uninterrupted run's."""
    g, cli = idle_graph
    srv = {s: cli.create_client(Trigger, f"/mc5/sim_clock/{s}") for s in ("start", "pause", "resume")}
    clock = g.clock
    for _ in range(20):
        g.executor.spin_once(timeout_sec=0.05)
    assert clock.ticks == 0 and not clock.running
    r = _call(g.executor, srv["resume"], Trigger.Request())
    assert not r.success  # nothing paused
    end = time.monotonic() + 30
    while not (r := _call(g.executor, srv["start"], Trigger.Request())).success and time.monotonic() < end:
        assert r.message.startswith("participants not up"), r.message  # what a user sees if too early
        time.sleep(0.2)
    assert r.success and r.message == "started", r.message
    r = _call(g.executor, srv["start"], Trigger.Request())
    assert not r.success and r.message == "already running"
    r = _call(g.executor, srv["pause"], Trigger.Request())
    assert r.success and r.message.startswith("paused at t = "), r.message
    for _ in range(10):  # the tick in flight completes, then nothing moves
        g.executor.spin_once(timeout_sec=0.05)
    t_paused, ticks = clock.t_ns, clock.ticks
    for _ in range(20):
        g.executor.spin_once(timeout_sec=0.05)
    assert (clock.t_ns, clock.ticks) == (t_paused, ticks)
    assert 0 < t_paused < round(g.scenario.duration * 1e9)
    r = _call(g.executor, srv["pause"], Trigger.Request())
    assert not r.success  # already paused
    r = _call(g.executor, srv["resume"], Trigger.Request())
    assert r.success and r.message.startswith("resumed at t = "), r.message
    res = g.run(wall_limit=300)
    assert res.exit_code == 0 and res.sim_s == pytest.approx(g.scenario.duration)
    with InProcessGraph(g.scenario, bag=tmp_path / "ref", domain_id=fresh_domain(), diagnosis=True) as ref_graph:
        assert ref_graph.run(wall_limit=300).exit_code == 0
    got, ref = _raw(g.bag), _raw(tmp_path / "ref")
    assert sorted(got) == sorted(ref)
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in ref.items()}
    assert all(_same_message(a, b) for t in ref for a, b in zip(got[t], ref[t]))


# --- ros2 param list/get/describe/set -----------------------------------------------------------

def test_use_sim_time_cannot_be_switched_at_run_time(idle_graph):
    """``ros2 param set /mc5/<node> use_sim_time false`` is refused with the reason (time
    belongs to sim_clock) on every node, and the value stays."""
    g, cli = idle_graph
    for name, node in g.nodes.items():
        before = node.get_parameter("use_sim_time").value
        assert before is (name != "sim_clock")
        client = _client(g, cli, name)
        res = _wait(g.executor, client.set_parameters([Parameter("use_sim_time", value=not before)]))
        (r,) = res.results
        assert not r.successful, name
        assert "sim_clock" in r.reason and "use_sim_time" in r.reason, r.reason
        assert node.get_parameter("use_sim_time").value is before
        ok = _wait(g.executor, client.set_parameters([Parameter("use_sim_time", value=before)]))
        assert ok.results[0].successful  # setting the current value again is harmless


def test_set_parameter_messages_name_the_problem(idle_graph):
    """A single injected fault mapping is named ``inject_fault.tooth`` (not ``inject_fault[0]``);
    a real_time_factor of the wrong type is a type error, not a range error."""
    g, cli = idle_graph
    proc = _client(g, cli, "cutting_process")
    (r,) = _wait(g.executor, proc.set_parameters(
        [Parameter("inject_fault", value="{type: tooth_breakage, tooth: 9}")])).results
    assert not r.successful and "inject_fault.tooth" in r.reason and "[1, 3]" in r.reason, r.reason
    assert "[0]" not in r.reason
    (r,) = _wait(g.executor, proc.set_parameters([Parameter("inject_fault", value="{type: meteor}")])).results
    assert not r.successful and "inject_fault.type" in r.reason, r.reason
    clock = _client(g, cli, "sim_clock")
    (r,) = _wait(g.executor, clock.set_parameters([Parameter("real_time_factor", value="fast")])).results
    assert not r.successful and "expected a number" in r.reason and "'fast'" in r.reason, r.reason
    assert "outside" not in r.reason
    (r,) = _wait(g.executor, clock.set_parameters([Parameter("real_time_factor", value=2000.0)])).results
    assert not r.successful and "outside the allowed range [0, 1000]" in r.reason, r.reason



def command_line_value(text: str):
    """``text`` as ``ros2 param set`` sends it: parsed as YAML, a bool, integer, double or
    string ParameterValue (ros2param.api.get_parameter_value, scalars)."""
    v, value = yaml.safe_load(text), ParameterValue()
    if isinstance(v, bool):
        value.type, value.bool_value = ParameterType.PARAMETER_BOOL, v
    elif isinstance(v, int):
        value.type, value.integer_value = ParameterType.PARAMETER_INTEGER, v
    elif isinstance(v, float):
        value.type, value.double_value = ParameterType.PARAMETER_DOUBLE, v
    elif isinstance(v, str):
        value.type, value.string_value = ParameterType.PARAMETER_STRING, v
    else:
        raise TypeError(f"{text!r} is not a scalar on the command line")
    return value


class _CommandLine(Node):
    """Once sim time passes ``at``, calls ``<target>/set_parameters`` (rcl_interfaces
    SetParameters) once per ``(name, text)``, one parameter per request, as ``ros2 param
    set <target> <name> <text>`` does."""
    def __init__(self, context, target: str, at: float, commands: list[tuple[str, str]]) -> None:

        super().__init__("ros2cli_param_set", context=context)
        self.client = self.create_client(SetParameters, f"{target}/set_parameters")
        self.at, self.commands = at, list(commands)
        self.results: list = []
        self.create_subscription(Clock, "/clock", self._on_clock, 10)

    def _on_clock(self, msg: Clock) -> None:

        if msg.clock.sec + msg.clock.nanosec * 1e-9 < self.at or not self.commands:
            return
        name, text = self.commands.pop(0)
        req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=command_line_value(text))])
        self.results.append(None)
        i = len(self.results) - 1
        self.client.call_async(req).add_done_callback(lambda f: self.results.__setitem__(i, f.result().results[0]))


@pytest.mark.parametrize("machine,target,commands,check", [
    ("example1", "/mc5/cutting_process", [("break_tooth", "9"), ("break_tooth", "2")], "tooth"),
    ("lathe_b8", "/lathe/cutting_process", [("insert_force_factor", "9.0"), ("insert_force_factor", "0.0")],
     "insert"),
])
def test_live_fault_from_the_command_line(tmp_path, machine, target, commands, check):
    """The live-fault parameters are scalars a user types as ``ros2 param set <node>
    break_tooth 2`` (or ``insert_force_factor 0.0`` on the lathe): sent through the
    SetParameters service exactly as ros2cli sends them, an out-of-range value is refused
    with its range and the next one breaks the tool at the next communication step."""
    scn = short(machine, 0.9 if machine == "example1" else 1.3)
    at = 0.6 if machine == "example1" else 1.1
    bag = tmp_path / "bag"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        cli = _CommandLine(ctx, target, at, commands)
        with InProcessGraph(scn, bag=bag, context=ctx, extra_nodes=(cli,)) as g:
            res = g.run(wall_limit=300)
            while None in cli.results:  # pragma: no cover - normally answered during the run
                g.executor.spin_once(timeout_sec=0.05)
        cli.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert res.exit_code == 0
    bad, good = cli.results
    assert not bad.successful and good.successful, (bad.reason, good.reason)
    assert ("0, Max: 3" if check == "tooth" else "0.0, Max: 5.0") in bad.reason, bad.reason
    data = read_bag(bag)
    (ev,) = [e for e in data.fault_events() if e["name"] != "cutter/runout"]
    assert ev["origin"] == "live" and at <= ev["t"] < at + 0.1
    if check == "tooth":
        assert ev["tooth"] == 2
        h = data.truth_h
        k = int(round(ev["t"] / scn.comm_step))
        assert h[:k, 1].max() > 0 and np.all(h[k + 1:, 1] == 0.0)
    else:
        assert ev["force_factor"] == 0.0
        t, T_C = data.t("process.T_C"), data["process.T_C"]
        assert T_C[(t > 1.0) & (t < at)].min() > 10 and np.all(T_C[t >= ev["t"]] == 0.0)


# --- ros2 param dump, and starting the graph from the dumps -----------------------------------

def param_dump(executor, client: AsyncParameterClient, fqn: str) -> str:
    """What ``ros2 param dump <fqn>`` prints: ListParameters, GetParameters, names nested by
    dots under ``<fqn>: {ros__parameters: ...}``, ``yaml.dump(default_flow_style=False)``."""
    names = sorted(_wait(executor, client.list_parameters()).result.names)
    values = _wait(executor, client.get_parameters(names)).values
    params: dict = {}
    for name, value in zip(names, values):
        *parents, leaf = name.split(".")
        d = params
        for p in parents:
            d = d.setdefault(p, {})
        d[leaf] = parameter_value_to_python(value)
    return yaml.dump({fqn: {"ros__parameters": params}}, default_flow_style=False)


def _raw(path):


    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=TS) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, bytes(raw)))
    return out


def _nulls(tree, path=""):
    if isinstance(tree, dict):
        return [n for k, v in tree.items() for n in _nulls(v, f"{path}.{k}" if path else k)]
    return [path] if tree is None else []


@pytest.mark.parametrize("scenario", ["example1", "lathe_b8"])
def test_parameter_dumps_load_back_and_run_the_same_graph(tmp_path, scenario):
    """Dump every node of a live graph as ``ros2 param dump`` does; start every node's
    console script with ``--params-file`` its dump (nothing else but the namespace); the
    second run records the same bytes on every topic. No dumped value is null, every
    parameter has a description, test-only parameters are not shown."""
    scn = short(scenario, 0.3)
    bag = tmp_path / "bag"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    cli = Node("param_dumper", context=ctx)
    dumps: dict[str, Path] = {}
    try:
        with InProcessGraph(scn, bag=bag, context=ctx, extra_nodes=(cli,), diagnosis=True) as g:
            res = g.run(wall_limit=300)
            assert res.exit_code == 0, res.error
            for name, node in g.nodes.items():  # still alive: their parameter services answer
                fqn = node.get_fully_qualified_name()
                client = _client(g, cli, name)
                text = param_dump(g.executor, client, fqn)
                doc = yaml.safe_load(text)
                assert list(doc) == [fqn] and "use_sim_time" in doc[fqn]["ros__parameters"]
                assert _nulls(doc) == [], f"{fqn}: unset parameters in the dump: {_nulls(doc)}"
                assert "drop_ticks" not in doc[fqn]["ros__parameters"]
                names = _wait(g.executor, client.list_parameters()).result.names
                described = _wait(g.executor, client.describe_parameters(names)).descriptors
                bare = [d.name for d in described if not d.description and d.name not in
                        ("use_sim_time", "start_type_description_service")]
                assert bare == [], f"{fqn}: parameters without a description: {bare}"
                dumps[name] = tmp_path / f"{name}.yaml"
                dumps[name].write_text(text)
    finally:
        cli.destroy_node()
        rclpy.try_shutdown(context=ctx)
    first = _raw(bag)
    bag.rename(tmp_path / "bag_first")  # the dumped recorder writes to the same path again
    # second run: one process per node, parameters from its dump only (as ros2 run would)
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}

    procs, logs = {}, {}
    for name, path in dumps.items():
        logs[name] = tmp_path / f"{name}.log"
        with open(logs[name], "w") as log:
            procs[name] = subprocess.Popen([str(Path(sys.prefix) / "bin" / NODES[name][1]), "--ros-args",
                                            "--params-file", str(path), "-r", f"__ns:=/{scn.namespace}"],
                                           stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
    try:
        end = time.monotonic() + 300
        while procs["sim_clock"].poll() is None and time.monotonic() < end:
            early = {n: p.returncode for n, p in procs.items()  # 0: exited on sim_clock's end of run
                     if n != "sim_clock" and p.poll() not in (None, 0)}
            assert not early, {n: (c, logs[n].read_text()[-600:]) for n, c in early.items()}
            time.sleep(0.1)
        assert procs["sim_clock"].poll() == 0, logs["sim_clock"].read_text()[-800:]
        time.sleep(1.0)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {n: p.wait(timeout=60) for n, p in procs.items()}
    assert codes == {n: 0 for n in procs}, {n: logs[n].read_text()[-600:] for n, c in codes.items() if c}
    second = _raw(bag)
    assert sorted(second) == sorted(first)
    differ = {t: (len(first[t]), len(second[t]), next((i for i, (a, b) in enumerate(zip(first[t], second[t]))
                                                       if not _same_message(a, b)), None))
              for t in first if len(first[t]) != len(second[t])
              or not all(_same_message(a, b) for a, b in zip(first[t], second[t]))}
    assert differ == {}, differ


def _same_message(a: tuple[int, bytes], b: tuple[int, bytes]) -> bool:
    """Same stamp and serialized bytes, up to the (0..3 zero bytes) CDR end padding that
    differs between an in-process and a one-process-per-node writer."""
    (ta, ra), (tb, rb) = a, b
    n = min(len(ra), len(rb))
    return ta == tb and ra[:n] == rb[:n] and abs(len(ra) - len(rb)) < 4 and not (ra[n:] + rb[n:]).strip(b"\0")


def test_test_only_drop_ticks_is_hidden_unless_given():
    """drop_ticks (simulated message loss, tests only) is not declared unless given; given,
    it is an integer array; ``drop_ticks: null`` of an older dump (rcl reads it as the
    string 'null') loads as no drops instead of failing with exit 2."""
    from mc_sim_bringup.graph import _to_ros, graph_parameters
    from mc_sim_bringup.nc_program_node import NcProgramNode

    scn = short("example1", 0.05)
    base = graph_parameters(scn)["nc_program"]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        for extra, declared, drops in (({}, False, set()), ({"drop_ticks": [3, 7]}, True, {3, 7}),
                                       ({"drop_ticks": "null"}, True, set())):
            node = NcProgramNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros({**base, **extra}))
            try:
                assert node.has_parameter("drop_ticks") is declared
                assert node._drop_ticks == drops
            finally:
                node.destroy_node()
        with pytest.raises(ConfigError, match="drop_ticks"):
            NcProgramNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros({**base, "drop_ticks": "3"}))
    finally:
        rclpy.try_shutdown(context=ctx)


# --- ros2 topic echo ---------------------------------------------------------------------------

def test_live_observer_qos_gets_the_current_tick_not_history():
    """The topics keep 10 s of history for late reliable readers (the recorder, the
    diagnosis node), so an observer with the publishers' durability (what ``ros2 topic
    echo`` picks by default) first gets messages of that history: once the run has
    stopped, only old ones. With ``--qos-durability volatile`` (documented in the
    README) it gets only what is published after it subscribed: nothing, here."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    scn = short("example1", 0.2)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    try:
        obs = rclpy.create_node("observer", namespace="mc5", context=ctx)
        seen: dict[str, list] = {"latched": [], "live": []}
        with InProcessGraph(scn, context=ctx, extra_nodes=(obs,)) as g:
            assert g.run(wall_limit=120).exit_code == 0
            # the run has ended; the publishers are still there
            for key, durability in (("latched", DurabilityPolicy.TRANSIENT_LOCAL),
                                    ("live", DurabilityPolicy.VOLATILE)):
                qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=durability)
                obs.create_subscription(Vector3Stamped, "spindle/current", lambda m, k=key: seen[k].append(
                    m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), qos)
            end = time.monotonic() + 30
            while not seen["latched"] and time.monotonic() < end:
                g.executor.spin_once(timeout_sec=0.05)
            for _ in range(20):  # a little longer: the live one must stay empty
                g.executor.spin_once(timeout_sec=0.05)
        last = round(scn.duration * 1e9)
        assert seen["latched"] and max(seen["latched"]) <= last  # history of a run that has ended
        assert seen["live"] == []
    finally:
        rclpy.try_shutdown(context=ctx)


# --- ros2 topic pub ----------------------------------------------------------------------------

def _intruder(ctx, on_clock):
    """A node as ``ros2 topic pub`` starts one, in the graph's namespace: a JointState
    publisher on nc/setpoints with the graph's QoS; ``on_clock(pub, clock)`` on every /clock."""
    from sensor_msgs.msg import JointState


    node = rclpy.create_node("intruder", namespace="mc5", context=ctx)
    pub = node.create_publisher(JointState, "nc/setpoints", LOCKSTEP_QOS)
    node.create_subscription(Clock, "/clock", lambda clock: on_clock(pub, clock), CLOCK_QOS)
    return node


def test_a_foreign_publisher_on_a_lockstep_topic_stops_the_run(tmp_path):
    """``ros2 topic pub --once nc/setpoints`` with the next tick's stamp and a valid set
    point (what a user may try): the drives see two different messages for one tick and
    the run stops with an error naming the topic's publishers, instead of going on with an
    input the bag may not hold."""
    from sensor_msgs.msg import JointState


    scn = short("example1", 0.3)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    sent = []

    def once(pub, clock: Clock) -> None:
        t = clock.clock.sec * 10**9 + clock.clock.nanosec
        if sent or t < 100_000_000:
            return
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t + 1_000_000, 10**9)
        msg.name = ["spindle_motor", "x"]
        msg.position, msg.velocity, msg.effort = [float("nan"), 0.0], [100.0, 0.0], [0.0, 0.0]
        pub.publish(msg)
        sent.append(t)

    try:
        intruder = _intruder(ctx, once)
        with InProcessGraph(scn, bag=tmp_path / "bag", context=ctx, extra_nodes=(intruder,)) as g:
            with pytest.raises(ForeignInputError) as exc:
                g.run(wall_limit=120)
        assert sent
        msg = str(exc.value)
        assert "/mc5/nc/setpoints" in msg and "t = 0.101000 s" in msg
        assert "/mc5/intruder" in msg and "/mc5/nc_program" in msg
    finally:
        rclpy.try_shutdown(context=ctx)


def test_invalid_runtime_setpoints_are_rejected(tmp_path):
    """A foreign set point (NaN, or beyond n_max) sent on every tick while the graph runs
    is refused by the drives and never integrated: the drives' signals equal the undisturbed
    lockstep result, and the recording fails (two messages on nc/setpoints for one tick)."""
    from sensor_msgs.msg import JointState

    scn = short("example1", 0.2)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    sent = []

    def inject(pub, clock: Clock) -> None:
        """On every tick, a bogus set point stamped like the NC's (NaN or beyond n_max)."""
        msg = JointState()
        msg.header.stamp = clock.clock
        msg.name = ["spindle_motor", "x"]
        msg.position = [float("nan"), float("nan")]  # refused by feed_axes too (a valid one stops the run)
        msg.velocity = [float("nan") if len(sent) % 2 else 1e6, 0.0]
        msg.effort = [0.0, 0.0]
        pub.publish(msg)
        sent.append(msg)

    try:
        intruder = _intruder(ctx, inject)
        with InProcessGraph(scn, bag=tmp_path / "bag", context=ctx, extra_nodes=(intruder,)) as g:
            res = g.run(wall_limit=120)
            rejected = g.nodes["spindle_drive"].rejected["nc/setpoints"]
            feed_rejected = g.nodes["feed_axes"].rejected["nc/setpoints"]
        # the drives refused every foreign set point; the bag would hold whichever message
        # came first for a tick, so the recording fails, naming the topic
        assert res.exit_code == 5 and "/mc5/nc/setpoints: a second, different message" in res.error
        assert len(sent) >= 100 and rejected >= len(sent) // 2 and feed_rejected >= len(sent) // 2
        ref = LockstepEngine(scn).run(bag=False)
        got = np.array([m.vector.x for _, m in read(tmp_path / "bag")["/mc5/spindle/current"]])
        np.testing.assert_array_equal(got, ref.signals["spindle.I_A_meas"])
    finally:
        rclpy.try_shutdown(context=ctx)
