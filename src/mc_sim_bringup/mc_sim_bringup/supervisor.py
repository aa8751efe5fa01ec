"""Run a scenario's node graph as one OS process per node (the realistic deployment).

Each node is started as its console script with ``--ros-args --params-file <generated>``
and ``-r __ns:=/<namespace>``, exactly as ``ros2 run <pkg> <node>`` would start it. The
supervisor waits for ``sim_clock`` to finish and every node to exit by itself (code 0) on
sim_clock's end-of-run message, the recorder once it has closed the bag; a node still
running after that is stopped with SIGINT (Ctrl-C semantics, so the bag is closed cleanly),
escalating to SIGTERM/SIGKILL only if it does not exit. If any node fails
early, everything is stopped and the run fails with that node's name and exit code; so
does a run whose recorder found a hole in the bag (exit code 5, topic and ticks named) or
exited without closing the bag.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from mc_sim_core.machines import machine_kind
from mc_sim_core.errors import McSimError

from mc_sim_bringup.graph import NODES, write_params_file
from mc_sim_bringup.scenario import Scenario
from mc_sim_bringup.tick_buffer import EXIT_INCOMPLETE

START_ORDER = ("bag_recorder", "tool_diagnosis", "nc_program", "spindle_drive", "feed_axes", "cutting_process",
               "sim_clock")


class NodeFailure(McSimError):
    """A node process exited before the end of the run."""


@dataclass
class ProcessRunResult:
    """Outcome: wall time of the whole run, exit codes per node, bag path, log directory."""

    wall_s: float
    sim_s: float
    exit_codes: dict[str, int]
    bag: Path | None
    log_dir: Path

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Child setup: get SIGTERM if the supervisor dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


def executable(name: str, plugin_nodes: dict[str, str] | None = None) -> list[str]:
    """Command of node ``name``: its console script in this environment's bin/, or for a
    node a plugin machine kind names (``plugin_nodes``: name -> ``module:Class``)
    ``python -m mc_sim_bringup.run_node module:Class``."""
    if name not in NODES:
        return [sys.executable, "-m", "mc_sim_bringup.run_node", (plugin_nodes or {})[name]]
    exe = Path(sys.prefix) / "bin" / NODES[name][1]
    return [str(exe)] if exe.exists() else [sys.executable, "-m", NODES[name][2].split(":")[0]]


def run_processes(scn: Scenario, *, bag: Path | None, log_dir: Path | None = None, timeout: float = 30.0,
                  passthrough: bool = False, real_time_factor: float = 0.0, wall_limit: float = 3600.0,
                  drain_s: float = 1.0, diagnosis: bool = False, share_clock: bool = True,
                  lockstep_qos: str = "best_effort") -> ProcessRunResult:
    """Start every node as its own process, supervise, stop them all; raise on failure."""
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix=f"mc-sim-{scn.name}-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    params = write_params_file(scn, log_dir / "params.yaml", bag=bag, timeout=timeout, passthrough=passthrough,
                               real_time_factor=real_time_factor, diagnosis=diagnosis, share_clock=share_clock,
                               lockstep_qos=lockstep_qos)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    from mc_sim_bringup.graph import graph_parameters

    graph = graph_parameters(scn, bag=bag, diagnosis=diagnosis)  # the nodes of this machine
    plugin_nodes = dict(machine_kind(scn.kind).nodes)
    # the recorder first, sim_clock last; a plugin's own nodes before sim_clock
    names = [n for n in START_ORDER[:-1] if n in graph] + [n for n in graph if n in plugin_nodes] + ["sim_clock"]
    unknown = [n for n in graph if n not in names]
    if unknown:
        raise NodeFailure(f"no command for node(s) {', '.join(unknown)}: neither an mc-sim node nor in machine kind "
                          f"{scn.kind!r}'s nodes")
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    t0 = time.perf_counter()
    try:
        for name in names:
            logs[name] = open(log_dir / f"{name}.log", "w")
            cmd = executable(name, plugin_nodes) + ["--ros-args", "--params-file", str(params), "-r", f"__ns:=/{scn.namespace}",
                                      "-r", f"__node:={name}"]
            procs[name] = subprocess.Popen(cmd, stdout=logs[name], stderr=subprocess.STDOUT, env=env,
                                           stdin=subprocess.DEVNULL, start_new_session=True,
                                           preexec_fn=_die_with_parent)
        clock = procs["sim_clock"]
        while True:
            code = clock.poll()
            if code is not None:
                break
            _check_alive(procs, log_dir)
            if time.perf_counter() - t0 > wall_limit:
                raise NodeFailure(f"run exceeded the wall-clock limit of {wall_limit:g} s")
            time.sleep(0.02)
        wall = time.perf_counter() - t0
        if code != 0:
            raise NodeFailure(f"node 'sim_clock' exited with code {code}: {_tail(log_dir / 'sim_clock.log')}")
        # every node exits by itself on sim_clock's ~/finished (the recorder once the bag is
        # closed); wait for that, then stop what is left (a node that ignored it)
        end = time.perf_counter() + drain_s + 20.0
        while time.perf_counter() < end and any(p.poll() is None for p in procs.values()):
            time.sleep(0.02)
        for name, p in procs.items():
            if p.poll() not in (None, 0):
                raise NodeFailure(f"node '{name}' exited with code {p.returncode} at the end of the run; "
                                  f"log: {log_dir / (name + '.log')}\n{_tail(log_dir / (name + '.log'))}")
    finally:
        codes = _stop_all(procs)
        for f in logs.values():
            f.close()
    if "bag_recorder" in codes:
        _check_recording(codes["bag_recorder"], bag, log_dir / "bag_recorder.log")
    return ProcessRunResult(wall_s=wall, sim_s=scn.duration, exit_codes=codes, bag=bag, log_dir=log_dir)


def _check_alive(procs: dict[str, subprocess.Popen], log_dir: Path) -> None:
    """Raise NodeFailure naming the first node other than sim_clock that has failed (a node
    exits 0 by itself once sim_clock has announced the end; if that happened too early,
    sim_clock stops with the missing participant named)."""
    for name, p in procs.items():
        if name != "sim_clock" and p.poll() not in (None, 0):
            raise NodeFailure(f"node '{name}' exited early with code {p.returncode}; "
                              f"log: {log_dir / (name + '.log')}\n{_tail(log_dir / (name + '.log'))}")


def _check_recording(code: int, bag: Path | None, log: Path) -> None:
    """Raise NodeFailure if the recorder found a hole (its exit code) or left the bag open."""
    if code == EXIT_INCOMPLETE:
        lines = [ln for ln in log.read_text(errors="replace").splitlines() if "incomplete" in ln]
        raise NodeFailure(f"node 'bag_recorder' exited with code {code}: the bag is incomplete; log: {log}\n"
                          + "\n".join(lines[-8:]))
    if bag is not None and not (bag / "metadata.yaml").exists():
        raise NodeFailure(f"node 'bag_recorder' exited with code {code} without closing the bag {bag} "
                          f"(`mc-sim recover {bag}` rebuilds what is on disk); log: {log}\n{_tail(log)}")


def _stop_all(procs: dict[str, subprocess.Popen], grace_s: float = 10.0) -> dict[str, int]:
    """SIGINT every running node, then SIGTERM, then SIGKILL; return the exit codes."""
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            break
        for p in alive:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        end = time.perf_counter() + wait
        while time.perf_counter() < end and any(p.poll() is None for p in alive):
            time.sleep(0.02)
    return {name: p.wait() for name, p in procs.items()}


def _tail(path: Path, n: int = 8) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""
