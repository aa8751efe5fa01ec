"""The tool_diagnosis node in the running graph: flags the Example 2 breakage on
/diagnostics exactly when the offline detector does on the recorded bag, and stays
without ERROR on Example 1 (entry transient, speed and feed changes)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from mc_sim_bringup.graph import InProcessGraph
from mc_sim_bringup.scenario import load_scenario
from mc_sim_diag.bagio import read_bag
from mc_sim_diag.breakage import detect

ROOT = Path(__file__).resolve().parents[1]
SIGNALS = ("spindle.I_A", "feed_x.I_MF", "spindle.phi_SH", "spindle.omega_SH", "nc.omega_M_set", "nc.v_set")


def run(name: str, duration: float, bag: Path, domain: int):
    scn = replace(load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml"), duration=duration)
    with InProcessGraph(scn, bag=bag, diagnosis=True, domain_id=domain) as g:
        res = g.run(wall_limit=300)
        detections = g.nodes["tool_diagnosis"].detections
    assert res.exit_code == 0
    return scn, read_bag(bag), detections


def test_breakage_flagged_live_as_offline(tmp_path):
    scn, data, detections = run("example2", 1.15, tmp_path / "bag", 201)
    (status,) = data.diagnostics().values()
    assert status.level[status.t < 1.0].max() < 2  # no ERROR before the breakage
    t_error = status.t[np.argmax(status.level >= 2)]
    assert 1.0 < t_error < 1.0 + 60 / 1200 * 1.5
    assert detections == 1
    events = detect(data.t("spindle.I_A"), {k: data[k] for k in SIGNALS}, len(scn.process.radii),
                    motor_per_spindle=1.5)
    assert len(events) == 1 and events[0].t == t_error and events[0].tooth == 5


def test_no_alarm_on_healthy_example1(tmp_path):
    _, data, detections = run("example1", 1.7, tmp_path / "bag", 202)
    (status,) = data.diagnostics().values()
    assert detections == 0 and status.level.max() < 2


def test_run_summary_names_the_first_alarm_or_none(tmp_path, capfd):
    """`mc-sim run --diagnosis` ends its summary with what the detector found: Example 2's
    first alarm (time and tooth 5, as the offline detector) at the first ERROR of the bag's
    /diagnostics; without the breakage, "no alarm". `mc-sim summary` of the bag reports the
    first ERROR of /diagnostics (the tooth as published then), or none."""
    import yaml

    from mc_sim_bringup.cli import main as cli_main

    doc = yaml.safe_load((ROOT / "config" / "scenarios" / "example2.yaml").read_text())
    config = tmp_path / "config"  # the machine, material and sensor files beside, as in config/
    (config / "scenarios").mkdir(parents=True)
    for entry in (ROOT / "config").iterdir():
        if entry.name != "scenarios":
            (config / entry.name).symlink_to(entry)
    run_lines, summary_lines = {}, {}
    for name, faults in (("broken", doc["faults"]), ("healthy", [])):
        path = config / "scenarios" / f"{name}.yaml"
        path.write_text(yaml.safe_dump({**doc, "duration": 1.15, "faults": faults}))
        bag = tmp_path / f"bag_{name}"
        assert cli_main(["run", str(path), "--diagnosis", "--out", str(bag)]) == 0
        run_lines[name] = [ln for ln in capfd.readouterr().out.splitlines() if ln.startswith("diagnosis")]
        assert cli_main(["summary", str(bag), "--scenario", str(path)]) == 0
        summary_lines[name] = [ln for ln in capfd.readouterr().out.splitlines() if ln.startswith("diagnosis")]
    (status,) = read_bag(tmp_path / "bag_broken").diagnostics().values()
    first = int(np.argmax(status.level >= 2))
    data = read_bag(tmp_path / "bag_broken")
    events = detect(data.t("spindle.I_A"), {k: data[k] for k in SIGNALS}, 6, motor_per_spindle=1.5)
    assert events[0].t == status.t[first] and events[0].tooth == 5
    assert run_lines["broken"] == [f"diagnosis (BreakageDetector): first alarm at t = {status.t[first]:.4f} s, "
                                   f"tooth 5, decided by {events[0].channel}"], run_lines
    assert run_lines["healthy"] == ["diagnosis (BreakageDetector): no alarm in 0-1.15 s"], run_lines
    (line,) = summary_lines["broken"]
    assert line.startswith(f"diagnosis mc_sim/tool/cutter (/diagnostics): first alarm at t = {status.t[first]:.4f} "
                           f"s, tooth ") and status.message[first] in line, line
    assert summary_lines["healthy"] == ["diagnosis mc_sim/tool/cutter (/diagnostics): no alarm (last status OK)"]
