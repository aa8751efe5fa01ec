"""`mc-sim dataset --machine five_axis` and the feed-drive detectors: the five-axis
generator through the machine registry. A set is a function of its seed (labels byte for
byte, every bag message equal, on one worker or two, and on Dask), resumes after Ctrl-C to
the set made in one go, carries the sensor model in its bags, `mc-sim score` scores it with
the kind's own scoring (twice: the same report), and the tool_diagnosis node on the live
five-axis graph raises its per-axis alarm where the offline detector does on the bag.

The sets are tiny (short random cones: a few seconds each); every set is made under the same
absolute path and moved aside afterwards (the labels and bag metadata name their own paths)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mc_sim_bringup.cli import main as cli_main

MC_SIM = Path(sys.executable).parent / "mc-sim"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SEED = 11
#: short random cones: R 20 mm at 2400 mm/min is one revolution in 3.1 s
TINY = {"cone_share": 0.0, "R_min_mm": 20.0, "R_max_mm": 22.0, "F_min_mm_min": 2300.0, "F_max_mm_min": 2400.0,
        "n_rev_min": 1.0, "n_rev_max": 1.1, "onset_min_s": 0.5, "onset_margin_s": 0.5, "ramp_max_s": 1.0}


@pytest.fixture(scope="module")
def space(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("five_axis_sets")
    (root / "tiny.yaml").write_text(yaml.safe_dump({"five_axis_dataset": TINY}))
    (root / "longer.yaml").write_text(yaml.safe_dump({"five_axis_dataset": {**TINY, "n_rev_min": 2.5,
                                                                             "n_rev_max": 3.0}}))
    return root


def made(space: Path, name: str, *args: str, config: str = "tiny.yaml") -> Path:
    """`mc-sim dataset --machine five_axis ARGS` at ``space/set``, then moved to ``space/name``."""
    target = space / "set"
    assert not target.exists()
    try:
        assert cli_main(["dataset", "--machine", "five_axis", "--seed", str(SEED), "--out", str(target), "--quiet",
                         "--config", str(space / config), *args]) == 0
    finally:
        if target.exists():
            target.rename(space / name)
    return space / name


def messages(bag: Path) -> list:
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        return [(c.topic, ts, bytes(raw)) for c, ts, raw in reader.messages()]


def assert_same_set(a: Path, b: Path) -> None:
    for name in ("labels.csv", "labels.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    names = sorted(p.name for p in (a / "bags").glob("run_*"))
    assert names and names == sorted(p.name for p in (b / "bags").glob("run_*"))
    for n in names:
        ma, mb = messages(a / "bags" / n), messages(b / "bags" / n)
        assert len(ma) > 10000 and ma == mb, n


@pytest.fixture(scope="module")
def five_set(space) -> Path:
    return made(space, "one", "--n", "6", "--workers", "1")


def test_a_five_axis_set_is_a_function_of_its_seed(space, five_set):
    """Labels: the five-axis columns, every second run with an axis fault of a kind, axis
    and side it applies to, its onset inside the run and its ground-truth event in the bag;
    the motor torques in the bags carry the sensor model (12-bit steps, noise); the set made
    again on two workers is the same byte for byte, bag message for message."""
    from mc_sim_diag.bagio import read_bag
    from mc_sim_bringup.dataset.fiveaxis import FAULT_AXES

    doc = json.loads((five_set / "labels.json").read_text())
    assert doc["machine"] == "five_axis" and doc["detector"] == "lost_motion" and doc["n"] == 6
    runs = doc["runs"]
    assert [r["broken"] for r in runs] == [False, True] * 3
    header = (five_set / "labels.csv").read_text().splitlines()[0]
    assert header.startswith("index,split,broken,fault,axis,side,t_onset,t_break,ramp,magnitude,magnitude_unit")
    for r in runs:
        assert r["path"] == "random_cone" and 20 <= r["R_TCP_mm"] <= 22 and r["direction"] in ("CW", "CCW")
        assert 3.0 < r["duration"] < 5.0
        if r["broken"]:
            assert r["axis"] in FAULT_AXES[r["fault"]] and 0.5 <= r["t_onset"] <= r["duration"] - 0.5
            assert r["side"] in ((1, 2) if r["fault"] == "twin_side_damage" else (0, 1, 2)) and r["magnitude"] > 0
            (ev,) = read_bag(five_set / "bags" / f"run_{r['index']:04d}", topics=["process/events"]).fault_events()
            assert ev["t"] == pytest.approx(r["t_onset"]) and ev["axis"] == r["axis"]
        else:
            assert r["fault"] == "none" and r["axis"] is None and r["t_onset"] is None
    data = read_bag(five_set / "bags" / "run_0000", topics=["feed/x/joint_states"])
    tau = data["feed_x.tau"]
    lsb = 10.0 / 2048
    assert np.allclose(tau / lsb, np.round(tau / lsb), atol=1e-9)  # quantised by the torque channel's ADC
    assert np.std(np.diff(tau[100:600])) > lsb  # and noisy
    assert_same_set(five_set, made(space, "two", "--n", "6", "--workers", "2"))


def test_a_compressed_five_axis_set_holds_the_same_messages(space, five_set):
    """`--compression zstd`: the same messages (rosbags decompresses) in smaller bags."""
    z = made(space, "zstd", "--n", "6", "--workers", "2", "--compression", "zstd")
    for i in range(6):
        bag = f"run_{i:04d}"
        assert messages(z / "bags" / bag) == messages(five_set / "bags" / bag), bag
        assert "compression: zstd" in (z / "scenarios" / f"{bag}.yaml").read_text()
        assert (z / "bags" / bag / f"{bag}.mcap").stat().st_size < (five_set / "bags" / bag / f"{bag}.mcap").stat().st_size


def test_the_bulk_reader_gives_the_per_message_readers_numbers(five_set, monkeypatch):
    """read_bag reads the table topics of an MCAP bag in bulk (mcap_columns: numpy at the
    first message's offsets); the same arrays and times, signal for signal, as the
    per-message reader it falls back to, and the events still decoded."""
    from mc_sim_diag import bagio, mcap_columns

    bag = five_set / "bags" / "run_0001"
    fast = bagio.read_bag(bag)
    assert mcap_columns.read_columns(bag, {"/five_axis/feed/x/joint_states": (
        "sensor_msgs/msg/JointState", ["effort[0]"])}) is not None  # the bulk path is taken
    monkeypatch.setattr(mcap_columns, "read_columns", lambda *a, **k: None)
    slow = bagio.read_bag(bag)
    assert len(fast._values) > 60 and set(fast._values) == set(slow._values)
    for k in fast._values:
        assert np.array_equal(fast._values[k], slow._values[k]) and np.array_equal(fast.t(k), slow.t(k)), k
    assert fast.fault_events() == slow.fault_events() and len(fast.fault_events()) == 1


def _markers(out: Path) -> list[int]:
    return sorted(int(p.stem[4:]) for p in (out / "complete").glob("run_*.json"))


def test_an_interrupted_five_axis_set_resumes_to_the_set_made_in_one_go(space):
    """Ctrl-C after the first complete run (exit 130, the complete runs kept), then the same
    command again: the complete runs are skipped untouched and the result equals the set
    made in one go."""
    n = 3
    ref = made(space, "ref", "--n", str(n), "--workers", "1", config="longer.yaml")
    out = space / "set"
    cmd = [str(MC_SIM), "dataset", "--machine", "five_axis", "--n", str(n), "--seed", str(SEED), "--out", str(out),
           "--workers", "1", "--config", str(space / "longer.yaml")]
    try:
        p1 = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t_end = time.monotonic() + 120
        while not (out / "complete").is_dir() or not _markers(out):
            assert p1.poll() is None and time.monotonic() < t_end, p1.communicate()
            time.sleep(0.01)
        p1.send_signal(signal.SIGINT)
        _, err = p1.communicate(timeout=120)
        assert p1.returncode == 130 and "to resume" in err, err
        done = _markers(out)
        assert 1 <= len(done) < n and not (out / "labels.json").exists()
        stats = {i: os.stat(out / "bags" / f"run_{i:04d}" / f"run_{i:04d}.mcap").st_mtime_ns for i in done}
        p2 = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert p2.returncode == 0, p2.stderr
        assert f"{len(done)} of {n} runs complete" in p2.stderr
        assert {i: os.stat(out / "bags" / f"run_{i:04d}" / f"run_{i:04d}.mcap").st_mtime_ns for i in done} == stats
    finally:
        if out.exists():
            out.rename(space / "resumed")
    assert_same_set(ref, space / "resumed")


def test_a_five_axis_set_on_dask_is_the_pools(space, five_set):
    """`--scheduler local:2` (a Dask LocalCluster of 2 worker processes on loopback): the
    set of the process pool, byte for byte and message for message."""
    assert_same_set(five_set, made(space, "dask", "--n", "6", "--scheduler", "local:2"))


def test_score_uses_the_five_axis_scoring_twice_the_same(five_set, tmp_path, capsys):
    """Without --detector `mc-sim score` takes lost_motion (labels.json) into
    score/lost_motion with the five-axis figures (per fault kind, healthy-motion hours, the
    Poisson bound, ROC); twice gives the same report byte for byte; the twin detector and
    the baselines score the same set; export reads it."""
    assert cli_main(["score", "--dataset", str(five_set), "--no-figures", "--quiet"]) == 0
    assert "mc_sim_diag.feed_drives:LostMotionDetector" in capsys.readouterr().out
    out = five_set / "score" / "lost_motion"
    rep = json.loads((out / "report.json").read_text())
    assert rep["dataset"]["machine"] == "five_axis"
    s = rep["summary"]
    doc = json.loads((five_set / "labels.json").read_text())
    healthy = sum(r["duration"] for r in doc["runs"] if not r["broken"]) + \
        sum(r["t_onset"] for r in doc["runs"] if r["broken"])
    assert (s["runs"], s["broken"]) == (6, 3)
    assert s["healthy_motion_s"] == pytest.approx(healthy, abs=0.01)  # up to the last tick of each run
    from mc_sim_diag.scoring import poisson_upper

    assert s["false_alarms_per_h_upper95"] == pytest.approx(poisson_upper(s["false_alarms"]) / s["healthy_motion_h"],
                                                            rel=1e-5)
    faults = [r["fault"] for r in doc["runs"] if r["broken"]]
    per: dict = {}
    for k in rep["by_fault"]:  # a kind with magnitudes in two units has a row per unit
        per[k["fault"].split(" ")[0]] = per.get(k["fault"].split(" ")[0], 0) + k["runs"]
    assert per == {f: faults.count(f) for f in faults}
    assert len(rep["roc"]) > 5 and "## By fault kind" in (out / "report.md").read_text()
    assert cli_main(["score", "--dataset", str(five_set), "--no-figures", "--quiet", "--out", str(tmp_path / "b")]) == 0
    for name in ("report.json", "report.md"):
        assert (out / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    for det in ("twin_asymmetry", "lost_motion_threshold", "twin_torque_threshold"):
        assert cli_main(["score", "--dataset", str(five_set), "--detector", det, "--quiet"]) == 0
        assert (five_set / "score" / det / "detection.png").is_file()
    assert cli_main(["export", str(five_set), "--format", "parquet", "--out", str(tmp_path / "pq")]) == 0
    import pyarrow.parquet as pq

    labels = pq.read_table(tmp_path / "pq" / "labels.parquet")
    assert labels.num_rows == 6 and {"fault", "axis", "side", "magnitude"} <= set(labels.column_names)


def test_five_axis_config_errors_name_file_key_and_range(tmp_path, capsys):
    base = ["dataset", "--machine", "five_axis", "--n", "1", "--out", str(tmp_path / "x"), "--quiet"]
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("five_axis_dataset:\n  alpha_max_deg: 20\n")
    assert cli_main([*base, "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert f"{cfg}: five_axis_dataset.alpha_max_deg" in err and "14" in err and "Traceback" not in err, err
    cfg.write_text("five_axis_dataset:\n  R_min_mm: 50\n  R_max_mm: 30\n")
    assert cli_main([*base, "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "five_axis_dataset.R_min_mm" in err and "R_max_mm" in err, err
    assert not (tmp_path / "x").exists()


def test_feed_detectors_see_what_they_are_for():
    """On the five_axis_faults scenario (backlash growing on X from 5 s, Y side 2 damaged
    from 15 s): the twin detector names Y side 2 within one block of steady motion after the
    damage and nothing before; on the healthy original setting (five_axis_s1_matched) no
    detector but the fixed-threshold lost-motion baseline alarms. The lost-motion detector sees
    each axis reverse only once in each direction on this 1.1-revolution path (Z's first, at
    0.72 s, is inside the start's min_hold_s), so it learns them all and decides nothing:
    its reference needs a repeated path (the data set's random cones run 2-3 revolutions)."""
    from mc_sim_bringup.engines.five_axis import FiveAxisEngine
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_diag.detector import MachineInfo, load_detector_class

    root = Path(__file__).resolve().parents[1] / "config" / "scenarios"
    out = {}
    for name in ("five_axis_s1_matched", "five_axis_faults"):
        eng = FiveAxisEngine(load_scenario(root / f"{name}.yaml"), compiled=True)
        eng.advance(eng.n_rows)
        out[name] = (np.arange(eng.n_rows) * 1e-3, eng.signals(0, eng.n_rows))
    for det in ("lost_motion", "twin_asymmetry", "lost_motion_threshold", "twin_torque_threshold"):
        cls = load_detector_class(det)
        d = cls.create(None, MachineInfo())
        t, sig = out["five_axis_s1_matched"]
        d.update_block(t, {k: sig[k] for k in d.requires})
        assert d.alarms() == [] or det == "lost_motion_threshold", det
    t, sig = out["five_axis_faults"]
    d = load_detector_class("lost_motion").create(None, MachineInfo())
    d.update_block(t, {k: sig[k] for k in d.requires})
    decided = [e for e in d.events if not np.isnan(e["score"])]
    assert decided == [] and len(d.events) >= 5 and d.alarms() == []
    d = load_detector_class("twin_asymmetry").create(None, MachineInfo())
    d.update_block(t, {k: sig[k] for k in d.requires})
    first = d.alarms()[0]
    assert (first.axis, first.side) == ("y", 2) and 15.0 <= first.t <= 15.0 + 0.3 + 0.25 + 0.01
    assert d.statuses["y"].level == "ERROR" and d.statuses["z"].level == "OK"


def test_five_axis_graph_refuses_a_noisy_sensor_profile():
    from mc_sim_bringup.graph import graph_parameters
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_core.errors import ConfigError
    from mc_sim_drives.measurement import CurrentSensorParams

    scn = load_scenario(Path(__file__).resolve().parents[1] / "config" / "scenarios" / "five_axis_s1_matched.yaml")
    noisy = dataclasses.replace(scn, sensors={"feed_x.tau": CurrentSensorParams(noise_rms=0.01, sample_rate=1000.0)})
    with pytest.raises(ConfigError, match="no sensor model .*feed_x.tau.*--engine direct or lockstep"):
        graph_parameters(noisy, bag=None, timeout=10.0, real_time_factor=0.0, passthrough=False, diagnosis=False)


def test_twin_asymmetry_flagged_live_as_offline(tmp_path):
    """The tool_diagnosis node (detector_kind twin_asymmetry) on the live five-axis graph
    publishes one status per twin axis; Y's first ERROR is at the sample where the offline
    detector's first alarm is on the recorded bag (side 2 named), Z stays OK."""
    from graph_helpers import fresh_domain
    from mc_sim_bringup.graph import InProcessGraph
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_diag.bagio import read_bag
    from mc_sim_diag.detector import MachineInfo
    from mc_sim_diag.feed_drives import TwinAsymmetryDetector
    from mc_sim_process.axis_faults import AxisFault
    from mc_sim_process.timeline import Timeline

    scn = load_scenario(Path(__file__).resolve().parents[1] / "config" / "scenarios" / "five_axis_s1_matched.yaml")
    path = dataclasses.replace(scn.process.path, R_TCP=0.02, F=0.04, n_rev=1.0)
    fault = AxisFault(t=2.0, axis="y", kind="twin_side_damage", values=(("f_t", 450.0),), side=2)
    scn = dataclasses.replace(scn, duration=3.3, process=dataclasses.replace(scn.process, path=path),
                              timeline=Timeline((), (), (fault,)))
    with InProcessGraph(scn, bag=tmp_path / "bag", domain_id=fresh_domain(), diagnosis=True,
                        overrides={"tool_diagnosis": {"detector_kind": "twin_asymmetry"}}) as g:
        assert g.run(wall_limit=300).exit_code == 0
    data = read_bag(tmp_path / "bag")
    diag = data.diagnostics()
    assert set(diag) == {"mc_sim/axis/y", "mc_sim/axis/z"}
    y, z = diag["mc_sim/axis/y"], diag["mc_sim/axis/z"]
    det = TwinAsymmetryDetector(None, MachineInfo())
    det.update_block(data.t(det.requires[0]), {k: data[k] for k in det.requires})
    first = det.alarms()[0]
    assert (first.axis, first.side) == ("y", 2) and 2.0 < first.t < 2.6
    assert y.level[y.t < 2.0].max() < 2 and y.t[np.argmax(y.level >= 2)] == pytest.approx(first.t, abs=1e-9)
    assert z.level.max() == 0
