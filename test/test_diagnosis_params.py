"""tool_diagnosis started by hand: `mc-sim ros-params --diagnosis` writes its section with
the scenario's tooth count and gear ratio, and the node refuses to start without them
instead of assuming a cutter."""

from __future__ import annotations

import pytest
import rclpy
import yaml

from mc_sim_bringup.cli import main as cli_main
from mc_sim_bringup.graph import _to_ros, graph_parameters
from mc_sim_core.errors import ConfigError
from mc_sim_diag.tool_diagnosis_node import ToolDiagnosisNode

from graph_helpers import fresh_domain, short


@pytest.fixture
def ctx():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=fresh_domain())
    yield context
    rclpy.try_shutdown(context=context)


def test_ros_params_writes_the_diagnosis_section(tmp_path, ctx):
    """Example 2 (z = 6): the params file configures the node with z = 6 and the machine's
    i_B i_G, read by the node from the file itself (--params-file)."""
    path = tmp_path / "p.yaml"
    assert cli_main(["ros-params", "example2", "--diagnosis", "-o", str(path), "--bag", str(tmp_path / "b")]) == 0
    doc = yaml.safe_load(path.read_text())
    sec = doc["/**/tool_diagnosis"]["ros__parameters"]
    sp = short("example2", 0.1).machine.spindle
    assert sec["z"] == 6 and sec["gear_ratio"] == pytest.approx(sp.i_B * sp.i_G)
    assert "/diagnostics" in doc["/**/bag_recorder"]["ros__parameters"]["topics"]
    node = ToolDiagnosisNode(context=ctx, namespace="mc5", cli_args=["--ros-args", "--params-file", str(path)])
    try:
        assert node.detector.z == 6 and node.detector.ratio == pytest.approx(sp.i_B * sp.i_G)
    finally:
        node.destroy_node()
    plain = tmp_path / "plain.yaml"
    assert cli_main(["ros-params", "example2", "-o", str(plain)]) == 0
    assert "/**/tool_diagnosis" not in yaml.safe_load(plain.read_text())


@pytest.mark.parametrize("missing", ["z", "gear_ratio"])
def test_tool_diagnosis_refuses_to_start_without_machine_data(ctx, missing):
    """No silent default (once z = 3, gear ratio 1.5: wrong for Example 2): ConfigError
    naming node and parameter."""
    p = graph_parameters(short("example2", 0.1), diagnosis=True)["tool_diagnosis"]
    del p[missing]
    with pytest.raises(ConfigError) as info:
        ToolDiagnosisNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros(p))
    assert info.value.key == missing
    assert "node '/mc5/tool_diagnosis'" in str(info.value) and "missing" in str(info.value)


def test_graph_parameters_give_the_scenario_tooth_count(ctx):
    """The in-process graph and the supervisor pass z from the scenario's radii."""
    for name, z in (("example1", 3), ("example2", 6)):
        p = graph_parameters(short(name, 0.1), diagnosis=True)["tool_diagnosis"]
        node = ToolDiagnosisNode(context=ctx, namespace="mc5", parameter_overrides=_to_ros(p))
        try:
            assert node.detector.z == z
        finally:
            node.destroy_node()
