"""`mc-sim dataset --machine lathe`: the lathe's generator through the machine registry.
A set is a function of its seed (labels byte for byte, every bag message equal, on one
worker or two), resumes after Ctrl-C to the set made in one go, exports, and `mc-sim
score` scores it with the lathe's insert-fracture detector, read from labels.json.

Every set is made under the same absolute path and moved aside afterwards (the labels and
bag metadata name their own paths)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mc_sim_bringup.cli import main as cli_main

MC_SIM = Path(sys.executable).parent / "mc-sim"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SEED = 7


@pytest.fixture(scope="module")
def space(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("lathe_sets")
    (root / "long.yaml").write_text(yaml.safe_dump({"lathe_dataset": {"long_fraction": 1.0, "long_cut_s": 40.0}}))
    return root


def made(space: Path, name: str, *args: str) -> Path:
    """`mc-sim dataset --machine lathe ARGS` at ``space/set``, then moved to ``space/name``."""
    target = space / "set"
    assert not target.exists()
    try:
        assert cli_main(["dataset", "--machine", "lathe", "--seed", str(SEED), "--out", str(target), "--quiet",
                         *args]) == 0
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
        assert len(ma) > 1000 and ma == mb, n


@pytest.fixture(scope="module")
def lathe_set(space) -> Path:
    return made(space, "one", "--n", "6", "--workers", "1")


def test_a_lathe_set_is_a_function_of_its_seed(space, lathe_set):
    """Labels: the lathe's columns, half the runs with an insert fracture inside the cut; the
    set made again on two workers is the same byte for byte, bag message for message, and
    with zstd chunk compression the same messages in smaller bags."""
    doc = json.loads((lathe_set / "labels.json").read_text())
    assert doc["machine"] == "lathe" and doc["detector"] == "insert_fracture" and doc["n"] == 6
    runs = doc["runs"]
    assert [r["broken"] for r in runs] == [False, True] * 3
    for r in runs:
        assert r["t_first_contact"] < r["t_cut_end"] < r["duration"] and 600 <= r["rpm"] <= 1400
        assert 0.5 <= r["d_mm"] <= 3 and 0.1 <= r["f_mm"] <= 0.5 and r["z"] == 1
        if r["broken"]:
            assert r["t_first_contact"] <= r["t_break"] < r["t_cut_end"] and r["tooth"] == 1
            assert r["force_factor"] == 0 or 1.15 <= r["force_factor"] <= 1.6
    header = (lathe_set / "labels.csv").read_text().splitlines()[0]
    assert header.startswith("index,split,broken,tooth,t_break,t_onset,force_factor,z,rpm,d_mm,f_mm")
    # the fracture is in the bag's ground truth where the label says
    with AnyReader([lathe_set / "bags" / "run_0001"], default_typestore=TYPESTORE) as reader:
        events = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                  if c.topic == "/lathe/process/events"]
    assert any(f"insert fractured at {runs[1]['t_break']:.6f} s" in st.message for e in events for st in e.status)
    assert_same_set(lathe_set, made(space, "two", "--n", "6", "--workers", "2"))
    # zstd-compressed chunks: the same messages (rosbags decompresses), smaller files
    z = made(space, "zstd", "--n", "6", "--workers", "2", "--compression", "zstd")
    for i in range(6):
        bag = f"run_{i:04d}"
        assert messages(z / "bags" / bag) == messages(lathe_set / "bags" / bag), bag
        assert "compression: zstd" in (z / "scenarios" / f"{bag}.yaml").read_text()
        assert (z / "bags" / bag / f"{bag}.mcap").stat().st_size < (lathe_set / "bags" / bag / f"{bag}.mcap").stat().st_size


def _markers(out: Path) -> list[int]:
    return sorted(int(p.stem[4:]) for p in (out / "complete").glob("run_*.json"))


def test_an_interrupted_lathe_set_resumes_to_the_set_made_in_one_go(space):
    """Ctrl-C while a long pass runs (exit 130, the complete runs kept), then the same
    command again: the complete runs are skipped untouched and the result equals the set
    made in one go."""
    n = 4
    ref = made(space, "ref", "--n", str(n), "--workers", "1", "--config", str(space / "long.yaml"))
    out = space / "set"
    cmd = [str(MC_SIM), "dataset", "--machine", "lathe", "--n", str(n), "--seed", str(SEED), "--out", str(out),
           "--workers", "1", "--config", str(space / "long.yaml")]
    try:
        p1 = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t_end = time.monotonic() + 120
        while not (out / "complete").is_dir() or not _markers(out):
            assert p1.poll() is None and time.monotonic() < t_end, p1.communicate()
            time.sleep(0.02)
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
    assert json.loads((ref / "labels.json").read_text())["runs"][0]["long"] is True


def test_score_uses_the_lathe_detector_and_export_reads_the_set(lathe_set, tmp_path, capsys):
    """Without --detector `mc-sim score` takes the detector labels.json names
    (insert_fracture) into score/insert_fracture; twice gives the same report byte for
    byte; the report names the machine and counts the set's fractures."""
    assert cli_main(["score", "--dataset", str(lathe_set), "--no-figures", "--quiet"]) == 0
    assert "mc_sim_diag.fracture:FractureDetector" in capsys.readouterr().out
    out = lathe_set / "score" / "insert_fracture"
    rep = json.loads((out / "report.json").read_text())
    assert rep["detector"] == "mc_sim_diag.fracture:FractureDetector" and rep["dataset"]["machine"] == "lathe"
    s = rep["summary"]
    assert (s["runs"], s["broken"]) == (6, 3) and s["tooth_named"] <= s["detected"] <= 3
    assert {"rpm", "d_mm", "f_mm", "noise_scale", "change"} <= set(rep["by"])
    assert cli_main(["score", "--dataset", str(lathe_set), "--no-figures", "--quiet", "--out", str(tmp_path / "b")]) == 0
    for name in ("report.json", "report.md"):
        assert (out / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert cli_main(["export", str(lathe_set), "--format", "parquet", "--out", str(tmp_path / "pq")]) == 0
    import pyarrow.parquet as pq

    labels = pq.read_table(tmp_path / "pq" / "labels.parquet")
    assert labels.num_rows == 6 and "force_factor" in labels.column_names
    assert set(pq.read_table(tmp_path / "pq" / "spindle_current.parquet").column("run").to_pylist()) == set(range(6))


def test_unknown_or_datasetless_machine_kinds_are_refused(tmp_path, capsys):
    import toy_machine
    from mc_sim_core.machines import register, unregister

    base = ["dataset", "--n", "1", "--out", str(tmp_path / "x"), "--quiet"]
    register(toy_machine.KIND)  # a plugin kind without a data-set generator
    try:
        assert cli_main([*base, "--machine", "toy"]) == 2
    finally:
        unregister("toy")
    err = capsys.readouterr().err
    assert "--machine: machine kind 'toy' has no data-set generator; kinds with one: mc5, lathe, five_axis" in err, err
    assert cli_main([*base, "--machine", "shaper"]) == 2
    assert "unknown machine kind 'shaper'" in capsys.readouterr().err
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("lathe_dataset:\n  rpm_min: 50\n")
    assert cli_main([*base, "--machine", "lathe", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert f"{cfg}: lathe_dataset.rpm_min" in err and "100" in err, err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_a_lathe_set_on_dask_is_the_pools(space, lathe_set):
    """`--scheduler local:2` (a Dask LocalCluster of 2 worker processes on loopback): the
    set of the process pool, byte for byte and message for message."""
    assert_same_set(lathe_set, made(space, "dask", "--n", "6", "--scheduler", "local:2"))
