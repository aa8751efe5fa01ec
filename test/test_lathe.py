"""The lathe of paper B end to end: selected by configuration alone, run by the same node
graph, recorder, bag reader and plots as the MC5 (real rclpy nodes, nothing mocked)."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from graph_helpers import fresh_domain, read, run_graph, short
from mc_sim_bringup.graph import InProcessGraph
from mc_sim_bringup.engines.lathe import LatheEngine
from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.errors import ConfigError
from mc_sim_diag.bagio import read_bag
from mc_sim_diag.fracture import REQUIRED, detect_fracture
from mc_sim_diag.plots import render
from mc_sim_drives.pwm_dc_spindle_drive import steady_state_current
from mc_sim_process.turning import RegressionRangeError, RegressionRangeWarning

RPM = 60 / (2 * np.pi)


@pytest.fixture(scope="module")
def lathe_graph(tmp_path_factory):
    """lathe_fracture cut to 2.7 s (engagement, depth step, fracture at 2.5 s) as a node graph."""
    scn = short("lathe_fracture", 2.7)
    bag = tmp_path_factory.mktemp("lathe") / "bag"
    res = run_graph(scn, bag)
    return scn, res, bag, read(bag)


def test_lathe_graph_equals_lathe_engine(lathe_graph):
    """Same coupling, same numbers: the node graph equals the LatheEngine bit for bit."""
    scn, res, bag, msgs = lathe_graph
    assert res.exit_code == 0 and res.error is None
    assert "/lathe/feed/x/joint_states" not in msgs  # no feed drive on this machine
    ref = LatheEngine(scn).run(bag=False)
    got = {"spindle.I_S_meas": [m.vector.x for _, m in msgs["/lathe/spindle/current"]],
           "spindle.omega_S": [m.velocity[1] for _, m in msgs["/lathe/spindle/joint_states"]],
           "spindle.V_SM": [m.vector.x for _, m in msgs["/lathe/spindle/voltage"]],
           "process.T_C": [m.wrench.torque.z for _, m in msgs["/lathe/process/wrench"]],
           "process.F_t": [m.wrench.force.y for _, m in msgs["/lathe/process/load"]],
           "nc.d": [m.vector.x for _, m in msgs["/lathe/nc/cut"]]}
    for sig, values in got.items():
        np.testing.assert_array_equal(np.array(values), ref.signals[sig], err_msg=sig)
    for topic, items in msgs.items():
        if topic != "/lathe/process/events":
            assert len(items) == scn.n_ticks + 1, topic


def test_lathe_steady_states_and_fracture_event(lathe_graph):
    """Spec B.9 check 3 in the running graph (current formula, speed back on its set point
    after each load step) and the fracture as a ground-truth event with a current step."""
    scn, res, bag, msgs = lathe_graph
    data = read_bag(bag)
    t, w, i = data.t("spindle.I_S"), data["spindle.omega_S"], data["spindle.I_S"]
    T_C = data["process.T_C"]
    p = scn.machine.spindle
    for a, b in ((0.7, 1.0), (1.7, 2.0), (2.3, 2.5), (2.6, 2.7)):
        m = (t > a) & (t < b)
        assert w[m].mean() * RPM == pytest.approx(1000.0, abs=0.01)
        assert i[m].mean() == pytest.approx(steady_state_current(p, w[m].mean(), T_C[m].mean()), rel=0.01)
    assert T_C[(t > 1.5) & (t < 2.0)].mean() == pytest.approx(0.025 * 428.9, rel=1e-3)  # F_t(1, 0.2)
    ev = data.fault_events()
    assert [(e["name"], e["t"], e["force_factor"]) for e in ev] == [("tool/insert_fracture", 2.5, 1.3)]
    before, after = T_C[(t > 2.4) & (t < 2.5)].mean(), T_C[(t > 2.55) & (t < 2.7)].mean()
    assert after / before == pytest.approx(1.3, rel=1e-9)


def test_lathe_bag_plots(lathe_graph, tmp_path):
    """``mc-sim plot`` renders a lathe bag (speed/current, cut, zoom on the belt mode)."""
    scn, res, bag, msgs = lathe_graph
    written = render(bag, tmp_path)
    assert [p.name for p in written] == ["lathe_fracture_a_speed_current.png", "lathe_fracture_b_cut.png",
                                         "lathe_fracture_d_zoom.png"]
    assert all(p.stat().st_size > 20_000 for p in written)


def test_lockstep_coupling_error_is_small():
    """The 1 ms split against coupling at every 20 us step: RMS deviation below 2 % of the
    signal's RMS during the cut (the benchmark prints the same for the full run)."""
    scn = short("lathe_b8", 2.4)
    a = LatheEngine(scn).run(bag=False)
    b = LatheEngine(scn, tight=True).run(bag=False)
    m = (a.t > 0.9) & (a.t < 2.4)
    for sig in ("spindle.I_S", "spindle.omega_S", "spindle.T_SD"):
        dev = np.sqrt(np.mean((a.signals[sig][m] - b.signals[sig][m]) ** 2))
        assert dev < 0.02 * np.sqrt(np.mean(b.signals[sig][m] ** 2)), sig


def test_validity_box_warns_once_or_refuses(make_scenario):
    """A cut outside the regression's box warns once per run; with ``refuse`` it stops."""
    cut = [{"t": 0.3, "depth": 4.0e-3, "feed": 0.2e-3}]
    path = make_scenario("lathe_b8", {"duration": 0.5, "setpoints.cut": cut})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        eng = LatheEngine(load_scenario(path))
        eng.run(bag=False)
    hits = [w for w in caught if issubclass(w.category, RegressionRangeWarning)]
    assert len(hits) == 1 and "4" in str(hits[0].message)
    assert eng.process.out_of_range_count == 200  # every tick of the cut counted
    path = make_scenario("lathe_b8", {"duration": 0.5, "setpoints.cut": cut, "process.out_of_range": "refuse"},
                         name="refuse")
    with pytest.raises(RegressionRangeError):
        LatheEngine(load_scenario(path)).run(bag=False)


@pytest.mark.parametrize("edit,key,text", [
    ({"setpoints.feed_x": [{"t": 0.1, "velocity": 0.01}]}, "setpoints.feed_x", "no feed drive"),
    ({"process.model": "milling"}, "process.model", "allowed: turning"),
    ({"faults": [{"type": "tooth_breakage", "t": 1.0, "tooth": 1}]}, "faults[0].type", "insert_fracture"),
    ({"faults": [{"type": "insert_fracture", "t": 1.0, "force_factor": 7}]}, "faults[0].force_factor", "[0, 5]"),
    ({"faults": [{"type": "insert_fracture", "t": 9.0, "force_factor": 1.2}]}, "faults[0].t", "4"),
    ({"setpoints.cut": [{"t": 1.0, "depth": -1.0e-3, "feed": 2e-4}]}, "setpoints.cut[0].depth", "[0, 0.02]"),
    ({"process.r_WP": 0.0}, "process.r_WP", "(0, 1]"),
    ({"process.force_model": "nope"}, "nope", "eq28"),
])
def test_lathe_scenario_errors_name_key_and_range(make_scenario, edit, key, text):
    with pytest.raises(ConfigError) as exc:
        load_scenario(make_scenario("lathe_b8", edit))
    assert key in str(exc.value) and text in str(exc.value)


def test_live_insert_fracture_injection(tmp_path):
    """``inject_fault`` on the lathe's cutting_process: validated, then effective at the next tick."""
    from rclpy.parameter import Parameter

    scn = short("lathe_b8", 1.3)
    with InProcessGraph(scn, bag=tmp_path / "bag", domain_id=fresh_domain()) as g:
        node = g.nodes["cutting_process"]
        bad = node.set_parameters([Parameter("inject_fault", value="{type: insert_fracture, force_factor: 9}")])
        assert not bad[0].successful and "[0, 5]" in bad[0].reason
        ok = node.set_parameters([Parameter("inject_fault", value="{type: insert_fracture, t: 1.2, "
                                            "force_factor: 0}")])
        assert ok[0].successful
        assert g.run(wall_limit=120).exit_code == 0
    data = read_bag(tmp_path / "bag")
    (ev,) = data.fault_events()
    assert ev["origin"] == "live" and ev["t"] == pytest.approx(1.2) and ev["force_factor"] == 0.0
    t, T_C = data.t("process.T_C"), data["process.T_C"]
    assert T_C[(t > 1.1) & (t < 1.2)].min() > 10 and np.all(T_C[t >= 1.2] == 0.0)


def test_compiled_tight_loop_equals_the_coupling_at_every_step(tmp_path):
    """The lathe's direct engine (compiled loop, the process force per NC segment from the
    model) gives bit for bit what the lockstep scheme gives with comm_step = dt."""
    scn = short("lathe_fracture", 2.6)
    per_step = replace(scn, comm_step=scn.dt, output=replace(scn.output, period=scn.dt))
    ref = LatheEngine(per_step).run(bag=False)
    res = LatheEngine(replace(scn, output=replace(scn.output, bag=tmp_path / "b")), tight=True).run()
    idx = np.arange(len(res.t)) * scn.decimation
    for sig in ("spindle.I_S", "spindle.omega_S", "spindle.T_SD", "process.T_C", "nc.d", "nc.f"):
        np.testing.assert_array_equal(res.signals[sig], ref.signals[sig][idx], err_msg=sig)
    (ev,) = read_bag(tmp_path / "b").fault_events()
    assert ev["t"] == pytest.approx(2.5) and ev["force_factor"] == 1.3


@pytest.mark.parametrize("name,fracture", [("lathe_fracture", True), ("lathe_b8", False)])
def test_insert_fracture_flagged_live_as_offline(tmp_path, name, fracture):
    """The tool_diagnosis node (detector_kind insert_fracture) on the lathe graph raises
    ERROR within 20 ms of the fracture, at the sample where the offline detector does on the
    recorded bag; no alarm on the healthy B.8 run (entry, depth step, exit)."""
    scn = short(name, 3.2)
    with InProcessGraph(scn, bag=tmp_path / "bag", domain_id=fresh_domain(), diagnosis=True) as g:
        assert g.run(wall_limit=300).exit_code == 0
        params = g.nodes["tool_diagnosis"].detector.p  # as configured from the machine data
    sp = scn.machine.spindle
    assert params.k_J == pytest.approx((sp.J_SM / sp.Gamma + sp.Gamma * sp.J_S) / sp.K_T)
    data = read_bag(tmp_path / "bag")
    (status,) = data.diagnostics().values()
    sig = {k: data[k] for k in REQUIRED}
    offline = detect_fracture(data.t("spindle.I_S"), sig, params)
    from mc_sim_diag import plots

    fig = plots.fig_diagnosis(data, (0.0, 3.2))  # status over time above the lathe's motor current
    assert fig.axes[1].get_ylabel() == "I$_S$ (A)" and len(fig.axes[1].lines[0].get_xdata()) > 3000
    if fracture:
        t_err = status.t[np.argmax(status.level >= 2)]
        assert status.level[status.t < 2.5].max() < 2
        assert 2.5 < t_err < 2.52
        assert len(offline) == 1 and offline[0].t == pytest.approx(t_err, abs=1e-9)
    else:
        assert status.level.max() < 2 and offline == []


def test_lathe_nodes_as_their_own_processes(tmp_path, monkeypatch):
    """The lathe's nodes, each started by its console script with the generated params
    file (no feed_axes process): the bag equals the LatheEngine's result."""
    from mc_sim_bringup.supervisor import run_processes

    scn = short("lathe_b8", 1.2)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    res = run_processes(scn, bag=tmp_path / "bag", log_dir=tmp_path / "logs", timeout=60.0)
    assert set(res.exit_codes) == {"bag_recorder", "nc_program", "spindle_drive", "cutting_process", "sim_clock"}
    assert all(code in (0, -2, 130) for code in res.exit_codes.values()), res.exit_codes
    msgs = read(tmp_path / "bag")
    ref = LatheEngine(scn).run(bag=False)
    np.testing.assert_array_equal([m.vector.x for _, m in msgs["/lathe/spindle/current"]], ref.signals["spindle.I_S_meas"])
    np.testing.assert_array_equal([m.wrench.torque.z for _, m in msgs["/lathe/process/load"]], ref.signals["process.T_C"])
