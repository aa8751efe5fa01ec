"""A third machine kind registered inside the test (``toy_machine.py``: one rotary axis, two
nodes) runs through the scenario loader, the lockstep engine, the in-process node graph
and the recorder, and reads back from its bag, with no edit of mc-sim: a machine is a plugin."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

import toy_machine
from graph_helpers import fresh_domain
from mc_sim_bringup.graph import InProcessGraph
from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.errors import ConfigError
from mc_sim_core.machines import machine_kind, register, unregister
from mc_sim_diag.bagio import read_bag


@pytest.fixture
def toy(tmp_path):
    """The toy kind registered, its machine file and a scenario (50 ms, dt 0.1 ms)."""
    register(toy_machine.KIND)
    (tmp_path / "toy.yaml").write_text(yaml.safe_dump({"machine": "toy", "toy_axis": {"tau": 0.01, "q_set": 1.5}}))
    scn = tmp_path / "toy1.yaml"
    scn.write_text(yaml.safe_dump({"name": "toy1", "machine": str(tmp_path / "toy.yaml"), "duration": 0.05,
                                   "dt": 1.0e-4, "process": {"model": "none"}}))
    try:
        yield scn
    finally:
        unregister("toy")


def test_a_third_machine_runs_through_engine_graph_and_recorder(toy, tmp_path):
    scn = load_scenario(toy)
    assert scn.kind == "toy" and scn.namespace == "toy" and scn.machine.spindle.q_set == 1.5
    engine, label = machine_kind(scn.kind).hook("engine")(scn, "lockstep")
    ref = engine.run(bag=False)
    # the lag's analytic step response at the last tick, within the explicit-Euler error
    t_end = scn.duration
    assert ref.signals["toy.q"][-1] == pytest.approx(1.5 * (1 - np.exp(-t_end / 0.01)), rel=2e-3)
    bag = tmp_path / "bag"
    with InProcessGraph(scn, bag=bag, domain_id=fresh_domain()) as g:
        assert set(g.nodes) == {"toy_axis", "sim_clock", "bag_recorder"}
        res = g.run(wall_limit=120)
    assert res.exit_code == 0, res.error
    data = read_bag(bag)
    assert data.metadata["mc_sim.kind"] == "toy"
    t, q, w = data.t("toy.q"), data["toy.q"], data["toy.w"]
    np.testing.assert_array_equal(np.round(t / scn.comm_step), np.arange(scn.n_ticks + 1))  # every tick once
    np.testing.assert_array_equal(q, ref.signals["toy.q"])  # the graph equals the lockstep engine bit for bit
    np.testing.assert_array_equal(w, ref.signals["toy.w"])
    # the plugin's engine records through mc-sim's one recording loop: its bag reads back the same
    eng_bag = tmp_path / "engine_bag"
    engine2, _ = machine_kind(scn.kind).hook("engine")(replace(scn, output=replace(scn.output, bag=eng_bag)), "lockstep")
    res2 = engine2.run(bag=True)
    assert res2.bag == eng_bag and res2.messages == len(toy_machine.TOPICS) * (scn.n_ticks + 1)
    back = read_bag(eng_bag)
    assert back.metadata["mc_sim.kind"] == "toy" and back.metadata["mc_sim.engine"] == "lockstep"
    np.testing.assert_array_equal(back["toy.q"], q)
    np.testing.assert_array_equal(back.t("toy.q"), t)


def test_an_unregistered_kind_is_refused_with_the_file_named(toy, tmp_path):
    unregister("toy")
    with pytest.raises(ConfigError) as exc:  # without the entry the file is not a machine file
        load_scenario(toy)
    assert "toy.yaml" in str(exc.value)


@pytest.mark.slow
def test_a_plugin_runs_one_process_per_node(toy, tmp_path, monkeypatch):
    """The supervisor starts the plugin's own node (``python -m mc_sim_bringup.run_node``)
    beside the shared ones; ``$MC_SIM_PLUGINS`` registers the kind in every node process.
    The bag equals the in-process graph's, every tick once."""
    import os

    from mc_sim_bringup.supervisor import executable, run_processes

    here = str(Path(__file__).resolve().parent)
    monkeypatch.setenv("MC_SIM_PLUGINS", "toy_machine:KIND")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    assert executable("toy_axis", {"toy_axis": "toy_machine:ToyAxisNode"})[-2:] == ["mc_sim_bringup.run_node",
                                                                                "toy_machine:ToyAxisNode"]
    scn = load_scenario(toy)
    run_processes(scn, bag=tmp_path / "procs", log_dir=tmp_path / "logs", wall_limit=300)
    assert (tmp_path / "logs" / "toy_axis.log").exists()
    ref, _ = machine_kind(scn.kind).hook("engine")(scn, "lockstep")
    ref = ref.run(bag=False)
    data = read_bag(tmp_path / "procs")
    np.testing.assert_array_equal(np.round(data.t("toy.q") / scn.comm_step), np.arange(scn.n_ticks + 1))
    np.testing.assert_array_equal(data["toy.q"], ref.signals["toy.q"])


def test_plugins_register_from_the_environment_and_bad_ones_are_named(toy):
    from mc_sim_core.machines import MACHINES, load_plugins

    unregister("toy")
    assert load_plugins("toy_machine:KIND") == ["toy"] and "toy" in MACHINES
    with pytest.raises(ConfigError) as exc:
        load_plugins("no_such_plugin_xyz:KIND")
    assert "no_such_plugin_xyz" in str(exc.value) and "MC_SIM_PLUGINS" in str(exc.value)
    with pytest.raises(ConfigError, match="expected a MachineKind"):
        load_plugins("toy_machine:TOPICS")
