"""The five-axis machine of paper C as the third machine kind: scenario loading and its
errors, the node graph and one process per node against the engine bit for bit, and the
system-level sanity checks of spec C.11 (equal gains, attribution, Z errors, tool marks)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from graph_helpers import fresh_domain, read, run_graph
from mc_sim_bringup.engines.five_axis import FiveAxisEngine
from mc_sim_bringup.machines.five_axis import evaluate
from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.errors import ConfigError
from mc_sim_process.five_axis_path import commands, reversal_angles

ROOT = Path(__file__).resolve().parents[1]
AXES = ("x", "y", "z", "b", "c")
#: Coulomb friction and compensator offsets off, per axis model (the "ideal" machine of C.11.6)
NO_FRICTION = {
    "x": {"f_b": 0.0, "f_t": 0.0, "B_c": 0.0},
    "y": {"f_b1": 0.0, "f_b2": 0.0, "f_t1": 0.0, "f_t2": 0.0, "B_c1": 0.0, "B_c2": 0.0},
    "z": {"f_b1": 0.0, "f_b2": 0.0, "f_t1": 0.0, "f_t2": 0.0, "B_c1": 0.0, "B_c2": 0.0},
    "b": {"f": 0.0, "B_c": 0.0},
    "c": {"f": 0.0, "B_c": 0.0},
}


def scenario_file(tmp_path: Path, base: str, *, duration: float, axes: dict | None = None, **top) -> Path:
    """A copy of a built-in five-axis scenario with another duration and axis overrides."""
    data = yaml.safe_load((ROOT / "config" / "scenarios" / f"{base}.yaml").read_text())
    data.update(duration=duration, machine=str(ROOT / "config" / "machines" / "five_axis.yaml"), **top)
    data["process"]["path"] = str(ROOT / "config" / "five_axis" / "cone_frustum.yaml")
    if axes is not None:
        data["axes"] = axes
    path = tmp_path / f"{data['name']}_{duration:g}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run(path: Path):
    scn = load_scenario(path)
    return scn, FiveAxisEngine(scn).run(bag=False)


def reversal_deg(scn, axis: str) -> np.ndarray:
    """Path angles (deg, mod 360) at which the command of ``axis`` reverses."""
    cmd = commands(scn.process.path)
    return np.degrees(reversal_angles(cmd.theta, cmd.q[:, AXES.index(axis)])) % 360


def disturbed_deg(ev) -> np.ndarray:
    """Angles about the cone axis (deg, mod 360) of the disturbed marks of both planes."""
    return np.concatenate([np.degrees(prof.psi[prof.disturbed]) % 360 for prof in (ev.marks.bottom, ev.marks.upper)])


def near(angles: np.ndarray, targets: np.ndarray, before: float, after: float) -> np.ndarray:
    """Which ``angles`` lie within [target - after, target + before] of a target (deg). The
    path runs CW (theta decreasing), so "after a reversal" is a smaller angle."""
    d = (angles[:, None] - targets[None, :] + 180.0) % 360.0 - 180.0
    return ((d >= -after) & (d <= before)).any(axis=1)


# --- the scenario files ----------------------------------------------------------------------
@pytest.mark.parametrize("name", ["five_axis_s1", "five_axis_s1_matched", "five_axis_s2", "five_axis_s3_x",
                                  "five_axis_s3_y", "five_axis_s3_z", "five_axis_s3_b", "five_axis_s3_c"])
def test_built_in_scenarios_load(name):
    scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
    assert scn.kind == "five_axis" and scn.namespace == "five_axis"
    assert scn.process.path.T_ipo == scn.comm_step and scn.process.path.dt_servo == scn.dt
    assert set(scn.machine.axes) == set(AXES)


def test_matched_compensators_are_the_lost_motion():
    """S1-matched: B_c = b_m + 2 f_t / K_a per screw (spec C.6), 0 on the direct drives."""
    axes = load_scenario(ROOT / "config" / "scenarios" / "five_axis_s1_matched.yaml").machine.axes
    x = axes["x"]
    assert x.B_c == pytest.approx(x.b_m + 2 * x.f_t / x.K_a, rel=1e-12)
    for a in ("y", "z"):
        p = axes[a]
        assert p.B_c1 == pytest.approx(p.b_m1 + 2 * p.f_t1 / p.K_a1, rel=1e-12)
        assert p.B_c2 == pytest.approx(p.b_m2 + 2 * p.f_t2 / p.K_a2, rel=1e-12)
    assert axes["b"].B_c == 0.0 and axes["c"].B_c == 0.0


@pytest.mark.parametrize("edit, key, words", [
    ({"axes": {"q": {"B_c": 0.0}}}, "axes.q", "allowed axes: x, y, z, b, c"),
    ({"axes": {"x": {"B_c1": 0.0}}}, "axes.x.B_c1", "ballscrew_2dof"),
    ({"axes": {"y": {"f_t1": -1.0}}}, "axes.y.f_t1", "[0, inf)"),
    ({"setpoints": {"spindle_speed": [{"t": 0.0, "rpm": 100.0}]}}, "setpoints", "path program"),
    ({"process": {"model": "cone_frustum", "T_ipo": 0.002}}, "process.T_ipo", "unknown key"),
    ({"process": {"model": "cone_frustum", "alpha_deg": 15.0}}, "process.alpha_deg", "singularity"),
    ({"dt": 5.0e-4}, "dt", "too coarse"),
])
def test_bad_five_axis_scenarios_name_the_key(tmp_path, edit, key, words):
    data = yaml.safe_load(scenario_file(tmp_path, "five_axis_s1", duration=1.0).read_text())
    for k, v in edit.items():
        if k == "process":
            data["process"] = {**data["process"], **v}
        else:
            data[k] = v
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert exc.value.key == key and words in str(exc.value) and "bad.yaml" in str(exc.value)


# --- the node graph equals the engine ----------------------------------------------------------
@pytest.mark.slow
def test_graph_and_processes_equal_the_engine_bit_for_bit(tmp_path):
    """In-process graph and one process per node record exactly the engine's messages, every
    tick once (nc_program with the path program, feed_axes with three axis models)."""
    from mc_sim_bringup.supervisor import run_processes

    scn = load_scenario(scenario_file(tmp_path, "five_axis_s1", duration=0.6))
    eng = FiveAxisEngine(replace(scn, output=replace(scn.output, bag=tmp_path / "engine"))).run(bag=True)
    res = run_graph(scn, tmp_path / "graph")
    assert res.exit_code == 0, res.error
    env = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain())
    try:
        run_processes(scn, bag=tmp_path / "processes", log_dir=tmp_path / "logs", wall_limit=300)
    finally:
        if env is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = env
    ref = read(eng.bag)
    ticks = scn.n_ticks + 1
    for other in ("graph", "processes"):
        got = read(tmp_path / other)
        for topic, msgs in ref.items():
            assert [ts for ts, _ in got[topic]] == [ts for ts, _ in msgs] and len(msgs) == ticks, (other, topic)
            for (_, a), (_, b) in zip(msgs, got[topic]):
                if hasattr(a, "position"):
                    assert list(a.name) == list(b.name)
                    for f in ("position", "velocity", "effort"):
                        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f"{other} {topic} {f}")
                else:
                    assert (a.vector.x, a.vector.y, a.vector.z) == (b.vector.x, b.vector.y, b.vector.z), (other, topic)
    # the figures of paper C from the recorded bag
    out = subprocess.run([str(Path(sys.prefix) / "bin" / "mc-sim"), "plot", str(tmp_path / "graph"), "--out",
                          str(tmp_path / "plots")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    names = sorted(p.name.removeprefix(f"{scn.name}_") for p in (tmp_path / "plots").glob("*.png"))
    assert names == ["a_ball_bar.png", "b_tcp_deviation.png", "c_following.png", "d_tool_marks.png"]


# --- spec C.11 at system level -----------------------------------------------------------------
@pytest.mark.slow
def test_equal_gains_without_nonlinearities(tmp_path):
    """C.11.6 and C.11.3: no friction, no compensator offset: each axis lags its command by
    v / K_pp (Z also hangs M_t g / 2 K_a lower, the static sag), the ball bar stays within a
    few um, and the tool marks are uniform (no disturbed mark)."""
    scn, res = run(scenario_file(tmp_path, "five_axis_s1", duration=5.0, axes=NO_FRICTION))
    m = res.t >= scn.process.path.t_eval
    for a in AXES:
        p = scn.machine.axes[a]
        lag = res.signals[f"nc.{a}_rate"][m] / p.K_pp
        sag = p.M_t * abs(p.g_axis) / (p.K_a1 + p.K_a2) if a == "z" else 0.0
        e = res.signals[f"feed_{a}.following_error"][m]
        assert np.max(np.abs(e - lag - sag)) < 0.03 * np.max(np.abs(lag)), a
    ev = evaluate(scn, res.t, res.signals)
    assert np.max(np.abs(ev.dL)) < 5e-6 and np.max(np.abs(ev.d_n)) < 2e-6
    assert ev.marks.n_disturbed == 0
    for prof in (ev.marks.bottom, ev.marks.upper):
        np.testing.assert_allclose(prof.spacing, prof.spacing_nominal, rtol=0.01)


@pytest.mark.slow
def test_glitches_only_where_the_axis_reverses(tmp_path):
    """C.11.4: friction and B_c on X only: the TCP glitch and the disturbed tool marks sit
    just after X reverses (path angle 68.6 deg), nowhere else."""
    scn, res = run(scenario_file(tmp_path, "five_axis_s3_x", duration=5.0))
    ev = evaluate(scn, res.t, res.signals)
    rev = reversal_deg(scn, "x")
    bad = disturbed_deg(ev)
    assert bad.size > 0  # a glitch exists
    assert near(bad, rev, before=0.5, after=3.0).all(), np.sort(bad)
    # the normal deviation steps after the reversal: larger there than a degree before it
    deg = np.degrees(ev.theta) % 360
    after = near(deg, rev, before=0.0, after=3.0)
    before = near(deg, rev + 4.0, before=0.0, after=3.0)
    assert np.ptp(ev.d_n[after]) > 3 * np.ptp(ev.d_n[before])


@pytest.mark.slow
def test_z_errors_leave_no_trace_on_the_surface(tmp_path):
    """C.11.5: friction and B_c on Z only change the ball bar at the Z reversal (280 deg) but
    disturb no tool mark: the tool moves along its own axis, parallel to the generatrix."""
    scn, res = run(scenario_file(tmp_path, "five_axis_s3_z", duration=18.0))
    ideal_scn, ideal = run(scenario_file(tmp_path, "five_axis_s1", duration=18.0, axes=NO_FRICTION))
    ev, ev0 = evaluate(scn, res.t, res.signals), evaluate(ideal_scn, ideal.t, ideal.signals)
    assert ev.marks.n_disturbed == 0 and ev0.marks.n_disturbed == 0
    rev = reversal_deg(scn, "z")
    deg = np.degrees(ev.theta) % 360
    around = near(deg, rev, before=0.0, after=5.0)
    assert around.any()
    assert np.max(np.abs(ev.dL - ev0.dL)[around]) > 0.5e-6  # the ball bar sees the Z step
    # and the normal deviation moves far less than the ball bar (the error is along the tool axis)
    assert np.max(np.abs(ev.d_n - ev0.d_n)[around]) < 0.3 * np.max(np.abs(ev.dL - ev0.dL)[around])
    assert math.isfinite(float(ev.dL.max()))
