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
