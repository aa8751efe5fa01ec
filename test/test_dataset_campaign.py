"""Data-set campaigns: Dask distributed gives the process pool's data set (real
LocalClusters on loopback, 1 and 2 workers, one of them SIGKILLed mid-run), and a
campaign killed mid-run (a SIGKILLed pool worker, then Ctrl-C) resumes: complete runs
untouched, partial ones redone, no half-written bag under a final name, the end result
equal to a set made in one go.

Every set is made under the same absolute path (``made``) and moved aside afterwards:
labels and bag metadata name their own paths, so equal sets are equal byte for byte."""

from __future__ import annotations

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

from mc_sim_bringup import dataset as ds
from mc_sim_bringup.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"stationary_min_s": 0.1, "stationary_min_rev": 3.0, "v_min_mm_s": 10.0, "exit_s": 0.1}
CFG = ds.config_from_mapping(SMALL)
SEED = 5
MC_SIM = Path(sys.executable).parent / "mc-sim"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope="module")
def space(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("campaign")
    (root / "small.yaml").write_text(yaml.safe_dump({"dataset": SMALL}))
    return root


def made(space: Path, name: str, make) -> Path:
    """Make a set at ``space/set`` with ``make(path)``, then move it to ``space/name``."""
    target = space / "set"
    assert not target.exists()
    try:
        make(target)
    finally:
        if target.exists():
            target.rename(space / name)
    return space / name


def bag_content(bag: Path) -> tuple:
    """metadata.yaml, every message (topic, type, stamp, CDR bytes: equal bytes decode
    equal), and the decoded spindle currents of a bag."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        msgs = [(c.topic, c.msgtype, ts, bytes(raw)) for c, ts, raw in reader.messages()]
        current = [reader.deserialize(raw, c.msgtype).vector.x for c, _, raw in reader.messages()
                   if c.topic == "/mc5/spindle/current"]
    return meta, msgs, current


def assert_same_set(a: Path, b: Path, bags: bool) -> None:
    for name in ("labels.csv", "labels.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    names = sorted(p.name for p in (a / "bags").glob("run_*")) if bags else []
    assert names == sorted(p.name for p in (b / "bags").glob("run_*"))
    assert bool(names) == bags and not (b / "bags" / ".partial").exists()
    for n in names:
        ma, msgs_a, cur_a = bag_content(a / "bags" / n)
        mb, msgs_b, cur_b = bag_content(b / "bags" / n)
        assert ma == mb, n
        assert len(msgs_a) > 1000 and msgs_a == msgs_b, n
        assert len(cur_a) > 1000 and cur_a == cur_b, n


def completion_order(root: Path) -> list[int]:
    markers = sorted((root / "complete").glob("run_*.json"), key=lambda p: p.stat().st_mtime_ns)
    return [int(p.stem[4:]) for p in markers]


@pytest.mark.slow
def test_dask_gives_the_process_pools_data_set(space):
    """The local pool (``--workers 2`` without bags, 4 runs; ``--workers 1`` with bags, 3
    runs) against Dask: a LocalCluster on loopback started here and reached by its tcp://
    address (1 worker), and ``mc-sim dataset --scheduler local:2`` (2 worker processes),
    one of which is SIGKILLed while it writes a bag: Dask redoes that run elsewhere."""
    from distributed import LocalCluster

    cfg_file = str(space / "small.yaml")
    pool4 = made(space, "pool4", lambda p: ds.generate(4, SEED, out=p, bags=False, workers=2, cfg=CFG))
    pool3 = made(space, "pool3", lambda p: ds.generate(3, SEED, out=p, bags=True, workers=1, cfg=CFG))
    # one worker (a thread of this process) behind a real scheduler, over TCP on 127.0.0.1
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        tcp4 = made(space, "tcp4", lambda p: ds.generate(4, SEED, out=p, bags=False, scheduler=address, cfg=CFG))
        tcp3 = made(space, "tcp3", lambda p: ds.generate(3, SEED, out=p, bags=True, scheduler=address, cfg=CFG))
    local3 = made(space, "local3", lambda p: _local_cluster_with_a_killed_worker(p, cfg_file))
    assert_same_set(pool4, tcp4, bags=False)
    assert_same_set(pool3, tcp3, bags=True)
    assert_same_set(pool3, local3, bags=True)
    # the runs were submitted longest first, so they completed out of index order
    durations = [r["duration"] for r in yaml.safe_load((pool4 / "labels.json").read_text())["runs"]]
    assert completion_order(tcp4) == sorted(range(4), key=lambda i: -durations[i]) != list(range(4))


def _local_cluster_with_a_killed_worker(out: Path, cfg_file: str) -> None:
    proc = subprocess.Popen([str(MC_SIM), "dataset", "--n", "3", "--seed", str(SEED), "--out", str(out),
                             "--config", cfg_file, "--scheduler", "local:2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    os.kill(_wait_for(proc, lambda: list((out / "complete").glob("run_*")) and _bag_writer(proc.pid)),
            signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err


def test_dask_and_tqdm_are_imported_lazily():
    code = ("import sys, mc_sim_bringup.cli, mc_sim_bringup.dataset, mc_sim_diag.scoring; "
            "print([m for m in ('dask', 'distributed', 'tqdm') if m in sys.modules])")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "[]\n"


def test_bad_scheduler_and_options_of_another_campaign(space, tmp_path, capsys):
    """Errors before anything runs: a malformed --scheduler, a scheduler that does not answer;
    a directory made with other options names campaign.json and the key; --overwrite starts
    over."""
    out = tmp_path / "set"
    base = ["dataset", "--n", "1", "--seed", str(SEED), "--out", str(out), "--no-bags", "--workers", "1",
            "--config", str(space / "small.yaml")]
    assert cli_main([*base, "--scheduler", "local:0"]) == 2
    assert cli_main([*base, "--scheduler", "tcp:/nowhere"]) == 2
    assert "expected tcp://HOST:PORT" in capsys.readouterr().err and not out.exists()
    import socket

    with socket.socket() as s:  # a free loopback port, nobody listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert cli_main([*base, "--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    assert "no Dask scheduler answered" in capsys.readouterr().err
    assert cli_main(base) == 0
    before = (out / "labels.json").read_text()
    for opt, key in ((["--seed", "6"], "seed"), (["--n", "2"], "n"), (["--profile", "noise-free"], "sensors."),
                     (["--config", str(ROOT / "config" / "diagnosis.yaml")], "config.")):
        assert cli_main([*base, *opt]) == 2
        err = capsys.readouterr().err
        assert f"{out / 'campaign.json'}: {key}" in err and "--overwrite" in err, err
    assert (out / "labels.json").read_text() == before
    assert cli_main([*base, "--seed", "6", "--overwrite"]) == 0
    assert '"seed": 6' in (out / "labels.json").read_text()
    # a bag directory of unknown origin is not deleted without --overwrite
    other = tmp_path / "old"
    (other / "bags" / "run_0000").mkdir(parents=True)
    assert cli_main([*base[:6], str(other), *base[7:]]) == 2
    assert "bag directory exists already" in capsys.readouterr().err


def _children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(c) for c in (task / "children").read_text().split()]
    return kids


def _bag_writer(pid: int) -> int | None:
    """The pool worker (forked or spawned) of the CLI process ``pid`` that has a bag under
    its temporary name open (not multiprocessing's resource tracker), or None."""
    for kid in _children(pid):
        try:
            if b"resource_tracker" in Path(f"/proc/{kid}/cmdline").read_bytes():
                continue
            if any("/.partial/" in os.readlink(fd) for fd in Path(f"/proc/{kid}/fd").iterdir()):
                return kid
        except OSError:  # it just ended, or a descriptor closed while we looked
            continue
    return None


def _wait_for(proc: subprocess.Popen, ready):
    """Poll the campaign every millisecond until ``ready()`` is true, return it (the test
    fails if the command ends first; a short run has its bag open for a few ms only)."""
    deadline = time.monotonic() + 300
    while not (value := ready()):
        assert proc.poll() is None, f"the command ended before the interruption point: {proc.communicate()}"
        assert time.monotonic() < deadline
        time.sleep(0.001)
    return value


def _stats(root: Path, runs: list[int]) -> dict:
    files = [root / "complete" / f"run_{i:04d}.json" for i in runs]
    files += [f for i in runs for f in sorted((root / "bags" / f"run_{i:04d}").iterdir())]
    return {f: (f.stat().st_ino, f.stat().st_mtime_ns) for f in files}


@pytest.mark.slow
def test_killed_campaign_resumes(space):
    """`mc-sim dataset` (5 runs, bags): SIGKILL of a pool worker once a run is complete,
    then Ctrl-C of a rerun in one process once another is; the third command finishes. The
    complete runs are never touched again (inode, mtime), a bag whose checksum no longer
    matches is redone, and the result equals the set made in one go."""
    n = 5
    ref = made(space, "ref5", lambda p: ds.generate(n, SEED, out=p, bags=True, workers=1, cfg=CFG))
    out = space / "set"
    cmd = [str(MC_SIM), "dataset", "--n", str(n), "--seed", str(SEED), "--out", str(out),
           "--config", str(space / "small.yaml")]
    markers = lambda: sorted(int(p.stem[4:]) for p in (out / "complete").glob("run_*.json"))  # noqa: E731
    partial = lambda: list((out / "bags" / ".partial").glob("*/run_*"))  # noqa: E731
    try:
        # 1. a pool worker killed while a bag is being written
        p1 = subprocess.Popen([*cmd, "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        os.kill(_wait_for(p1, lambda: markers() and partial() and _bag_writer(p1.pid)), signal.SIGKILL)
        _, err = p1.communicate(timeout=120)
        assert p1.returncode == 3 and "worker process died" in err and "run the same command again" in err, err
        done1 = markers()
        assert 1 <= len(done1) <= n - 3 and not (out / "labels.json").exists()
        assert sorted(int(p.name[4:]) for p in (out / "bags").glob("run_*")) == done1  # no half bag at a final name
        assert partial()  # what was cut short stays under its temporary name
        # 2. the same command again in one process, interrupted (Ctrl-C) in a later run
        p2 = subprocess.Popen([*cmd, "--workers", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # interrupted in a run that is not the last: a Ctrl-C sent while the last run's bag is
        # renamed could arrive after the command has finished (exit 0, nothing to resume)
        _wait_for(p2, lambda: len(done1) < len(markers()) <= n - 2 and partial())
        p2.send_signal(signal.SIGINT)
        _, err = p2.communicate(timeout=120)
        assert p2.returncode == 130 and f"{len(done1)} of {n} runs complete" in err and "to resume" in err, err
        done2 = markers()
        assert set(done1) < set(done2) and len(done2) < n and not partial()
        assert sorted(int(p.name[4:]) for p in (out / "bags").glob("run_*")) == done2
        # a complete run's bag damaged behind the campaign's back: its checksum gives it away
        damaged = done2[0]
        mcap = out / "bags" / f"run_{damaged:04d}" / f"run_{damaged:04d}.mcap"
        with open(mcap, "ab") as fh:
            fh.write(b"\0")
        kept = [i for i in done2 if i != damaged]
        before = _stats(out, kept)
        p3 = subprocess.run([*cmd, "--workers", "1"], capture_output=True, text=True, timeout=300)
        assert p3.returncode == 0, p3.stderr
        assert f"{len(kept)} of {n} runs complete" in p3.stderr and f"{n - len(kept)} to run" in p3.stderr
        assert "sim-s/s" not in p3.stderr  # no progress bar into a pipe
        assert _stats(out, kept) == before  # skipped: the same files, not rewritten
        assert markers() == list(range(n))
    finally:
        if out.exists():
            out.rename(space / "resumed5")
    assert_same_set(ref, space / "resumed5", bags=True)


def test_plots_inside_a_bag_do_not_break_the_data_set(space, tmp_path, capsys):
    """`mc-sim plot` of a bag of a data set writes `<bag>/plots`; the documented resume
    (the same `mc-sim dataset` again) still verifies that run, leaves every file as it
    was and exits 0; the bag still reads. A bag damaged behind the campaign's back is
    redone even with plots in it (they show the old bag and go with it)."""
    from mc_sim_diag.bagio import read_bag

    out = tmp_path / "set"
    cmd = ["dataset", "--n", "2", "--seed", str(SEED), "--out", str(out), "--workers", "1",
           "--config", str(space / "small.yaml"), "--quiet"]
    assert cli_main(cmd) == 0
    bag = out / "bags" / "run_0000"
    assert cli_main(["plot", str(bag)]) == 0
    assert sorted((bag / "plots").glob("*.png"))
    labels = (out / "labels.json").read_bytes()
    before = _stats(out, [0, 1])
    capsys.readouterr()
    assert cli_main(cmd) == 0, capsys.readouterr().err
    assert _stats(out, [0, 1]) == before and (out / "labels.json").read_bytes() == labels
    assert read_bag(bag, topics=["spindle/current"]).topics  # the reader ignores the plots
    # damaged: redone, the stale plots removed with the old bag, the set as before
    with open(bag / "run_0000.mcap", "ab") as fh:
        fh.write(b"\0")
    assert cli_main(cmd) == 0, capsys.readouterr().err
    assert not (bag / "plots").exists() and (out / "labels.json").read_bytes() == labels
    # anything else a user put into a bag that must be redone is not deleted
    (bag / "notes.txt").write_text("mine")
    with open(bag / "run_0000.mcap", "ab") as fh:
        fh.write(b"\0")
    assert cli_main(cmd) == 2
    err = capsys.readouterr().err
    assert "notes.txt" in err and str(bag) in err and "redone" in err, err
