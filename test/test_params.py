"""Node parameters as ros2cli sees them: through the rcl_interfaces parameter services of
live nodes (ListParameters, GetParameters, SetParameters, DescribeParameters), with a real
rclpy client, nothing mocked."""

from __future__ import annotations

import math

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from graph_helpers import fresh_domain, short
from mc_sim_bringup.graph import InProcessGraph
from mc_sim_core.errors import ConfigError
from mc_sim_process.faults import parse_live_fault, runout_status


def _wait(executor, fut, timeout: float = 20.0):
    executor.spin_until_future_complete(fut, timeout_sec=timeout)
    assert fut.done(), "parameter service did not answer"
    return fut.result()


@pytest.fixture
def idle_graph():
    """An example1 graph whose sim_clock waits for ~/start, plus a parameter-client node."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    cli = Node("param_client", context=ctx)
    try:
        with InProcessGraph(short("example1", 0.05), bag=None, context=ctx, extra_nodes=(cli,), diagnosis=True,
                            overrides={"sim_clock": {"autostart": False}}) as g:
            yield g, cli
    finally:
        cli.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _client(g, cli, name: str) -> AsyncParameterClient:
    client = AsyncParameterClient(cli, g.nodes[name].get_fully_qualified_name())
    assert client.wait_for_services(timeout_sec=10.0)
    return client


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


def test_live_fault_messages_name_the_single_mapping():
    with pytest.raises(ConfigError) as exc:
        parse_live_fault("{type: tooth_breakage, tooth: 4}", "node", 3, 0.0)
    assert "inject_fault.tooth" in str(exc.value) and "[0]" not in str(exc.value)


def test_runout_of_equal_radii_is_zero():
    """Equal radii have no run-out: 0.0, not the float noise of r - mean(r) (-3.47e-18)."""
    r = 0.025
    assert r - sum([r] * 3) / 3 != 0.0  # the float noise this guards against
    st = runout_status([r] * 3)
    kv = dict(st.values)
    assert [kv[f"runout_{i}"] for i in (1, 2, 3)] == ["0.0"] * 3
    st = runout_status([0.025, 0.025, 0.025, 0.02505, 0.02510, 0.025])
    vals = [float(v) for k, v in st.values if k.startswith("runout_")]
    assert vals[4] == pytest.approx(0.02510 - (0.025 * 4 + 0.02505 + 0.02510) / 6, abs=1e-12)
    assert all(math.copysign(1.0, v) == 1.0 for v in vals if v == 0.0)  # 0.0, never -0.0


# --- ros2 param dump, and starting the graph from the dumps -----------------------------------

def param_dump(executor, client: AsyncParameterClient, fqn: str) -> str:
    """What ``ros2 param dump <fqn>`` prints: ListParameters, GetParameters, names nested by
    dots under ``<fqn>: {ros__parameters: ...}``, ``yaml.dump(default_flow_style=False)``."""
    import yaml
    from rclpy.parameter import parameter_value_to_python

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
    from rosbags.highlevel import AnyReader

    from graph_helpers import TS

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
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import yaml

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
    from mc_sim_bringup.graph import NODES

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
