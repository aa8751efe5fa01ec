"""The recorder never loses a message silently (issue 11, part 1).

A recorder that lags (it takes its subscriptions in batches, and sim_clock lets it fall up
to ``max_recorder_lag`` behind) receives some topics far ahead of its ``/clock``; every
message is still written, each per-tick topic ends on one common tick, and a tick that is
really missing fails the recording with topic and ticks named. The slow tests run the
one-process-per-node graph again and again with a CPU hog competing for the cores, count
every stamp of every topic and compare every message with the lockstep engine's bag byte
for byte; others stop the graph with SIGINT at random moments.
"""

from __future__ import annotations

import json
import os
import random
import signal
import struct
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest
import rclpy
from rosbags.highlevel import AnyReader

from graph_helpers import ROOT, TS, cpu_hog, fresh_domain, short
from mc_sim_bringup.bag_recorder_node import BagRecorderNode
from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine
from mc_sim_bringup.tick_buffer import EXIT_INCOMPLETE, is_tick_topic
from mc_sim_core.ros import LOCKSTEP_QOS

MS = 1_000_000


def raw_messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of the bag as (log time ns, serialized bytes), per topic."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([bag], default_typestore=TS) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(raw)))
    return out


def decoded(topic: str, msgs: dict[str, list[tuple[int, bytes]]]) -> list:
    """The messages of an event topic, deserialized (their CDR padding bytes may differ)."""
    from mc_sim_core.topics import EVENTS_TYPE

    return [(t, TS.deserialize_cdr(d, EVENTS_TYPE)) for t, d in msgs[topic]]


def tick_gaps(msgs: dict[str, list[tuple[int, bytes]]], comm_ns: int = MS) -> dict[str, str]:
    """Per per-tick topic whose stamps are not 0, 1, ... ticks: what is wrong."""
    bad = {}
    for topic, items in msgs.items():
        if not is_tick_topic(topic):
            continue
        ticks = [t // comm_ns for t, _ in items]
        if ticks != list(range(len(ticks))):
            missing = sorted(set(range(max(ticks) + 1)) - set(ticks))
            bad[topic] = f"{len(ticks)} messages, missing ticks {missing[:5]}..., repeated {len(ticks) - len(set(ticks))}"
    return bad


def _stamped(t_ns: int, *values: float) -> bytes:
    """A serialized Vector3Stamped stamped t_ns."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = t_ns // 10**9, t_ns % 10**9
    msg.vector.x, msg.vector.y, msg.vector.z = values
    return serialize_message(msg)


def _clock(t_ns: int) -> bytes:
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = t_ns // 10**9, t_ns % 10**9
    return serialize_message(msg)


class _Feeder:
    """A recorder of ``spindle/current`` and /clock, and publishers the test drives by hand."""

    def __init__(self, tmp_path: Path) -> None:
        from geometry_msgs.msg import Vector3Stamped
        from rosgraph_msgs.msg import Clock

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=fresh_domain())
        self.rec = BagRecorderNode(context=self.ctx, namespace="mc5", parameter_overrides=[
            rclpy.parameter.Parameter("bag", value=str(tmp_path / "bag")),
            rclpy.parameter.Parameter("topics", value=["spindle/current", "/clock"])])
        self.pub = rclpy.create_node("feeder", namespace="mc5", context=self.ctx)
        self.clock = self.pub.create_publisher(Clock, "/clock", LOCKSTEP_QOS)
        self.current = self.pub.create_publisher(Vector3Stamped, "spindle/current", LOCKSTEP_QOS)
        end = time.monotonic() + 20
        while time.monotonic() < end and (self.clock.get_subscription_count() < 1
                                          or self.current.get_subscription_count() < 1):
            time.sleep(0.01)

    def publish(self, clocks=(), currents=()) -> None:
        for k in clocks:
            self.clock.publish(_clock(k * MS))
        for k in currents:
            self.current.publish(_stamped(k * MS, float(k), 0.0, 0.0))

    def take(self, expect: int) -> None:
        """Wait until ``expect`` messages were written in all, taking every 50 ms (10 s at most)."""
        end = time.monotonic() + 10
        while time.monotonic() < end:
            time.sleep(0.05)
            self.rec._take()
            if sum(self.rec.counts.values()) >= expect:
                return

    def close(self) -> None:
        self.rec.destroy_node()
        self.pub.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def test_topic_far_ahead_of_the_recorders_clock_is_recorded_complete(tmp_path):
    """The recorder's /clock reader lags 290 ticks behind a topic: nothing of it is dropped
    (it used to drop what ran more than 100 ms ahead, leaving a hole the progress skipped)."""
    f = _Feeder(tmp_path)
    try:
        f.publish(clocks=range(0, 11), currents=range(0, 301))
        time.sleep(0.5)  # all of it queued before one take
        f.rec._take()
        assert f.rec.progress_ns == 10 * MS  # written up to the tick both topics reached
        f.publish(clocks=range(11, 301))
        f.take(expect=602)
        assert f.rec.progress_ns == 300 * MS and f.rec.exit_code == 0
    finally:
        f.close()
    msgs = raw_messages(tmp_path / "bag")
    assert not tick_gaps(msgs)
    assert [struct.unpack_from("<d", d, 20)[0] for _, d in msgs["/mc5/spindle/current"]] == list(range(301))


def test_a_missing_tick_fails_the_recording_with_topic_and_ticks(tmp_path):
    """A hole is logged and named, everything around it is kept, the bag's metadata holds
    the problem and the node's exit code is EXIT_INCOMPLETE."""
    from mc_sim_diag.bagio import read_bag

    f = _Feeder(tmp_path)
    try:
        f.publish(clocks=range(0, 50), currents=[*range(0, 5), *range(8, 50)])
        f.take(expect=97)
        assert f.rec.exit_code == EXIT_INCOMPLETE
        assert "/mc5/spindle/current: 3 tick(s) missing, t = 0.005000 to 0.007000 s" in f.rec.error
        assert f.rec.progress_ns == 49 * MS  # the rest is recorded; the run fails at its end
    finally:
        f.close()
    data = read_bag(tmp_path / "bag")
    assert json.loads(data.metadata["mc_sim.recording_problems"]) == [
        "/mc5/spindle/current: 3 tick(s) missing, t = 0.005000 to 0.007000 s"]
    assert len(raw_messages(tmp_path / "bag")["/mc5/spindle/current"]) == 47


def test_recorder_process_exits_non_zero_and_names_the_hole(tmp_path):
    """As its own process (``ros2 run mc_sim_bringup bag_recorder``), the recorder that
    found a hole exits with EXIT_INCOMPLETE after Ctrl-C and says which ticks are missing."""
    from geometry_msgs.msg import Vector3Stamped
    from rosgraph_msgs.msg import Clock

    domain = fresh_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    exe = Path(sys.prefix) / "bin" / "bag_recorder"
    proc = subprocess.Popen([str(exe), "--ros-args", "-r", "__ns:=/mc5", "-p", f"bag:={tmp_path / 'bag'}",
                             "-p", "topics:=[spindle/current, /clock]"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        node = rclpy.create_node("feeder", namespace="mc5", context=ctx)
        clock = node.create_publisher(Clock, "/clock", LOCKSTEP_QOS)
        current = node.create_publisher(Vector3Stamped, "spindle/current", LOCKSTEP_QOS)
        end = time.monotonic() + 30
        while time.monotonic() < end and (clock.get_subscription_count() < 1 or current.get_subscription_count() < 1):
            time.sleep(0.05)
        for k in range(20):
            clock.publish(_clock(k * MS))
            if k != 12:
                current.publish(_stamped(k * MS, 1.0, 2.0, 3.0))
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == EXIT_INCOMPLETE, out
    assert "/mc5/spindle/current: 1 tick(s) missing, t = 0.012000 s" in out
    assert len(raw_messages(tmp_path / "bag")["/mc5/spindle/current"]) == 19


# --- the one-process-per-node graph under load -----------------------------------------


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.kill()
        p.wait()


def lockstep_bag(scn, path: Path) -> dict[str, list[tuple[int, bytes]]]:
    LockstepEngine(replace(scn, output=replace(scn.output, bag=path))).run()
    return raw_messages(path)


RUNS = int(os.environ.get("MC_SIM_STRESS_RUNS", "20"))


def renice_recorder(params: Path, nice: int, stop: threading.Event) -> None:
    """Lower the priority of the recorder started with ``params`` (this run's, no other),
    so that it, not the lockstep, is the node that falls behind under load."""
    while not stop.is_set():
        pids = subprocess.run(["pgrep", "-f", f"bin/bag_recorder --ros-args --params-file {params} "],
                              capture_output=True, text=True).stdout.split()
        if pids:
            for pid in pids:
                try:
                    os.setpriority(os.PRIO_PROCESS, int(pid), nice)
                except (ProcessLookupError, PermissionError):
                    pass
            return
        time.sleep(0.01)


@pytest.mark.slow
def test_process_graph_under_cpu_load_records_every_message(tmp_path, monkeypatch):
    """Repeated one-process-per-node runs with two busy processes on the two cores, the
    recorder at a lower priority in every other run (then it lags by up to
    ``max_recorder_lag`` and its takes are preempted): every per-tick topic holds every
    tick once, and every message of every topic equals the lockstep engine's byte for
    byte."""
    from mc_sim_bringup.supervisor import run_processes

    scn = short("example1", 0.6)
    ref = lockstep_bag(scn, tmp_path / "ref")
    assert not tick_gaps(ref)
    hog = cpu_hog()
    failures = []
    try:
        for run in range(RUNS):
            monkeypatch.setenv("ROS_DOMAIN_ID", str(fresh_domain()))
            bag = tmp_path / f"run{run}"
            stop = threading.Event()
            if run % 2 == 0:
                threading.Thread(target=renice_recorder, args=(tmp_path / f"logs{run}" / "params.yaml", 10, stop),
                                 daemon=True).start()
            try:
                run_processes(scn, bag=bag, log_dir=tmp_path / f"logs{run}", timeout=60.0)
            finally:
                stop.set()
            got = raw_messages(bag)
            gaps = tick_gaps(got)
            if gaps or set(got) != {*ref, "/clock"} or len(got["/clock"]) != scn.n_ticks + 1:
                failures.append(f"run {run}: {gaps or sorted({*ref, '/clock'} ^ set(got))}")
                continue
            for topic, items in ref.items():
                if got[topic] != items and (is_tick_topic(topic) or decoded(topic, got) != decoded(topic, ref)):
                    failures.append(f"run {run}: {topic} differs from the lockstep engine")
    finally:
        _stop(hog)
    assert not failures, "\n".join(failures)


@pytest.mark.slow
def test_sigint_at_a_random_moment_leaves_every_topic_on_one_common_tick(tmp_path):
    """``mc-sim run --engine processes`` stopped with Ctrl-C (SIGINT) at a random moment,
    under CPU load: the bag is closed, every per-tick topic ends on the same tick with no
    gap, and what is there equals the lockstep engine's."""
    scn_file = ROOT / "config" / "scenarios" / "example1.yaml"
    ref = lockstep_bag(short("example1", 1.7), tmp_path / "ref")
    rng = random.Random(11)
    hog = cpu_hog()
    failures = []
    try:
        for run in range(int(os.environ.get("MC_SIM_SIGINT_RUNS", "6"))):
            bag = tmp_path / f"run{run}"
            env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain()))
            proc = subprocess.Popen([str(Path(sys.prefix) / "bin" / "mc-sim"), "run", str(scn_file), "--engine",
                                     "processes", "--out", str(bag)], env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True)
            # wait for the first chunk on disk (the graph runs), then interrupt somewhere
            end = time.monotonic() + 120
            while time.monotonic() < end and not any(f.stat().st_size > 10_000 for f in bag.glob("*.mcap")):
                time.sleep(0.02)
            time.sleep(rng.uniform(0.0, 4.0))
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=120)
            if not (bag / "metadata.yaml").exists():
                failures.append(f"run {run}: bag not closed (exit {proc.returncode}): {out[-400:]}")
                continue
            got = raw_messages(bag)
            gaps = tick_gaps(got)
            ends = {topic: len(items) for topic, items in got.items() if is_tick_topic(topic)}
            if gaps or len(set(ends.values())) != 1:
                failures.append(f"run {run}: {gaps or ends}")
                continue
            n = next(iter(ends.values()))
            for topic, items in got.items():
                if topic != "/clock" and is_tick_topic(topic) and items != ref[topic][:n]:
                    failures.append(f"run {run}: {topic} differs from the lockstep engine")
    finally:
        _stop(hog)
    assert not failures, "\n".join(failures)
