"""A recorder killed hard (SIGKILL) mid-run: the MCAP it leaves holds every chunk flushed
before the kill, and ``mc-sim recover`` rebuilds a complete, readable bag from it."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

from graph_helpers import cpu_hog, fresh_domain, short
from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
from mc_sim_bringup.recover import RecoveryError, recover
from mc_sim_bringup.supervisor import NodeFailure, run_processes
from mc_sim_bringup.tick_buffer import is_tick_topic
from mc_sim_diag.bagio import BagError, read_bag


def _kill_recorder_when(mcap_dir, params, min_bytes: int, found: list) -> None:
    """SIGKILL this run's recorder (the one started with ``params``, not any other on the
    machine) once its MCAP file has ``min_bytes``."""
    end = time.monotonic() + 120
    while time.monotonic() < end:
        files = list(mcap_dir.glob("*.mcap")) if mcap_dir.exists() else []
        if files and files[0].stat().st_size >= min_bytes:
            for pid in subprocess.run(["pgrep", "-f", f"bin/bag_recorder --ros-args --params-file {params} "],
                                      capture_output=True, text=True).stdout.split():
                os.kill(int(pid), signal.SIGKILL)
                found.append(int(pid))
            return
        time.sleep(0.005)


def test_sigkilled_recorder_leaves_a_recoverable_bag(tmp_path, monkeypatch):
    scn = short("example1", 1.7)
    bag = tmp_path / "bag"
    monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
    killed: list = []
    th = threading.Thread(target=_kill_recorder_when, args=(bag, tmp_path / "logs" / "params.yaml", 300_000, killed), daemon=True)
    th.start()
    hog = cpu_hog()  # the kill must leave a consistent bag also when the cores are busy
    try:
        with pytest.raises(NodeFailure, match="bag_recorder"):
            run_processes(scn, bag=bag, log_dir=tmp_path / "logs")
    finally:
        for p in hog:
            p.kill()
            p.wait()
    th.join(5)
    assert killed
    assert not (bag / "metadata.yaml").exists()  # the kill left no metadata: not a readable bag
    with pytest.raises(BagError):
        read_bag(bag)
    out, counts = recover(bag)
    data = read_bag(out)  # complete and readable
    assert data.metadata["mc_sim.scenario"]  # the custom metadata came back
    ref = LockstepEngine(scn).run(bag=False)
    n = len(data["spindle.I_A"])
    assert 100 <= n < scn.n_ticks + 1  # a prefix: the run went on, the recorder did not
    for sig, topic in (("spindle.I_A", "spindle.I_A_meas"), ("feed_x.x_T", "feed_x.x_T"),
                       ("process.M", "process.M")):
        t = data.t(sig)
        np.testing.assert_array_equal(np.round(t * 1e9), np.arange(len(t)) * 1e6)  # no gap before the kill
        np.testing.assert_array_equal(data[sig], ref.signals[topic][:len(t)])
    per_tick = {k: v for k, v in counts.items() if is_tick_topic(k)}
    assert set(per_tick.values()) == {n}, per_tick  # every per-tick topic ends on the same tick
    assert float(data.metadata["mc_sim.recovered_to"]) == pytest.approx((n - 1) * 1e-3)
    with pytest.raises(RecoveryError, match="exists"):
        recover(bag)


def test_recover_refuses_what_is_not_mcap(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "x.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(RecoveryError, match="bad magic"):
        recover(tmp_path / "x")
    with pytest.raises(RecoveryError, match="no .mcap"):
        recover(tmp_path)
