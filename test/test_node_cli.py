"""The node console scripts as ``ros2 run`` starts them: exit codes of a requested
shutdown (SIGTERM, SIGINT, SIGINT while the starting shell ignores it) and ``--help``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy

from graph_helpers import ROOT, fresh_domain
from mc_sim_bringup.graph import NODES, write_params_file
from mc_sim_bringup.scenario import load_scenario

BIN = Path(sys.prefix) / "bin"
#: a parameter every node's --help must list (besides the common ones)
OWN_PARAM = {"nc_program": "timeline", "spindle_drive": "main_drive.R_A", "feed_axes": "feed_x.m_T",
             "cutting_process": "process.radii", "tool_diagnosis": "detector_kind", "bag_recorder": "flush_period",
             "sim_clock": "end_time"}


def _ignore_sigint() -> None:  # pragma: no cover - runs in the child
    """What ``sh -c 'node &'`` does to a background job: SIGINT ignored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("sig,shell_ignores_sigint", [
    (signal.SIGTERM, False), (signal.SIGINT, False), (signal.SIGINT, True)],
    ids=["sigterm", "sigint", "sigint-background"])
def test_requested_shutdown_exits_0(tmp_path, sig, shell_ignores_sigint):
    """Every node started as its console script and stopped once it is up exits 0."""
    scn = load_scenario(ROOT / "config" / "scenarios" / "example1.yaml")
    params = write_params_file(scn, tmp_path / "params.yaml", bag=tmp_path / "bag", diagnosis=True,
                               autostart=False)
    domain = fresh_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    procs = {}
    for name, (_pkg, exe, _cls) in NODES.items():
        procs[name] = subprocess.Popen(
            [str(BIN / exe), "--ros-args", "--params-file", str(params), "-r", f"__ns:=/{scn.namespace}"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
            preexec_fn=_ignore_sigint if shell_ignores_sigint else None)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        watcher = rclpy.create_node("exit_code_watcher", context=ctx)
        end = time.monotonic() + 120
        up: set[str] = set()
        while time.monotonic() < end and not set(NODES) <= up:
            up = {n for n, ns in watcher.get_node_names_and_namespaces() if ns == f"/{scn.namespace}"}
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            assert not dead, {n: procs[n].communicate()[0].decode()[-800:] for n in dead}
            time.sleep(0.2)
        assert set(NODES) <= up, f"not up: {set(NODES) - up}"
        time.sleep(1.0)  # every node is past its constructor and spinning
        watcher.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(sig)
    codes, logs = {}, {}
    for name, p in procs.items():
        try:
            out, _ = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
        codes[name], logs[name] = p.returncode, out.decode(errors="replace")[-800:]
    assert codes == {n: 0 for n in NODES}, {n: logs[n] for n, c in codes.items() if c}


def test_help_prints_usage_and_parameters():
    """``--help`` and ``-h`` print the node's usage and its parameters (name, default,
    description) and exit 0 without starting the node."""
    runs = {(name, flag): subprocess.Popen([str(BIN / NODES[name][1]), flag], stdout=subprocess.PIPE,
                                           stderr=subprocess.PIPE, env={**os.environ, "ROS_DOMAIN_ID": "0"})
            for name in NODES for flag in (("--help", "-h") if name == "spindle_drive" else ("--help",))}
    for (name, flag), p in runs.items():
        out, err = p.communicate(timeout=120)
        out = out.decode()
        assert p.returncode == 0, (name, flag, err.decode()[-800:])
        assert out.startswith(f"usage: {NODES[name][1]}"), out[:200]
        assert OWN_PARAM[name] in out, (name, out)
        if name not in ("sim_clock", "bag_recorder", "tool_diagnosis"):
            assert "  dt (default 2e-05)\n      integration step" in out
        if name == "spindle_drive":  # required parameters, and the lathe model's own section
            assert "  main_drive.R_A (required)\n      armature resistance [Ω]" in out
            assert "model=pwm_dc" in out and "spindle_drive.K_T (required)" in out


_SHUTDOWN_MID_CALLBACK = """
import os, signal, sys, time
import rclpy
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from mc_sim_core.ros import spin_node

class Racer(Node):
    def __init__(self):
        super().__init__("racer")
        if sys.argv[1] == "shutdown-in-constructor":
            rclpy.shutdown()  # SIGINT while the node still loads (kernels), before it spins
            self.create_subscription(Clock, "/clock", print, 10)  # -> RCLError: context is invalid
        self.create_timer(0.01, self._tick)
        self.done, self.exit_code = Future(), 0

    def close(self):  # a supervisor's SIGINT arrives while the node is exiting by itself
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.2)

    def _tick(self):
        if sys.argv[1] == "late-signal":
            self.done.set_result(True)  # the end of the run, as sim_clock's ~/finished
        elif sys.argv[1] == "shutdown":
            rclpy.shutdown()  # what rclpy's SIGTERM handler does from its own thread, mid-callback
            self.count_publishers("/clock")  # -> RCLError: rcl node's context is invalid
        else:
            raise RuntimeError("a real failure inside a callback")

code = spin_node(Racer, ["racer"])
os.kill(os.getpid(), signal.SIGINT)  # and once more while the interpreter finalizes
time.sleep(0.2)
sys.exit(code)
"""


@pytest.mark.parametrize("mode,expect_ok", [("shutdown", True), ("shutdown-in-constructor", True),
                                            ("late-signal", True), ("fail", False)])
def test_signals_racing_the_exit_are_a_requested_shutdown(mode, expect_ok):
    """A signal that shuts the context down while a callback or the constructor is inside an
    rcl call (sim_clock's start-up timer counting publishers; a node still creating its
    subscriptions) exits 0, not with the RCLError traceback; so does a
    SIGINT that reaches a node already closing at the end of the run (not -2, the default
    action); a genuine exception in a callback on a live context still fails the process."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(fresh_domain()), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    p = subprocess.run([sys.executable, "-c", _SHUTDOWN_MID_CALLBACK, mode], capture_output=True, env=env,
                       timeout=120)
    err = p.stderr.decode(errors="replace")
    if expect_ok:
        assert p.returncode == 0, err[-800:]
        assert "Traceback" not in err, err[-800:]
    else:
        assert p.returncode != 0 and "a real failure inside a callback" in err, err[-800:]
