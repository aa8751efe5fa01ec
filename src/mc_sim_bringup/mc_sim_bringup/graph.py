"""The node graph of a scenario: per-node parameters, a params file, and the launch-free
in-process harness (all nodes in one process and one EventsExecutor).

``graph_parameters(scn)`` is the one translation of a scenario into ROS parameters; the
params file (``mc-sim ros-params``), the harness and the multi-process supervisor all use it.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mc_sim_core.machines import machine_kind

from mc_sim_bringup.engines.recording import bag_metadata
from mc_sim_process.timeline import to_parameter
from mc_sim_bringup.scenario import Scenario

#: node name -> (package, executable, "module:Class")
NODES: dict[str, tuple[str, str, str]] = {
    "nc_program": ("mc_sim_bringup", "nc_program", "mc_sim_bringup.nc_program_node:NcProgramNode"),
    "spindle_drive": ("mc_sim_drives", "spindle_drive", "mc_sim_drives.spindle_drive_node:SpindleDriveNode"),
    "feed_axes": ("mc_sim_drives", "feed_axes", "mc_sim_drives.feed_axes_node:FeedAxesNode"),
    "cutting_process": ("mc_sim_process", "cutting_process",
                        "mc_sim_process.cutting_process_node:CuttingProcessNode"),
    "tool_diagnosis": ("mc_sim_diag", "tool_diagnosis", "mc_sim_diag.tool_diagnosis_node:ToolDiagnosisNode"),
    "bag_recorder": ("mc_sim_bringup", "bag_recorder", "mc_sim_bringup.bag_recorder_node:BagRecorderNode"),
    "sim_clock": ("mc_sim_bringup", "sim_clock", "mc_sim_bringup.sim_clock_node:SimClockNode"),
}
#: participant -> the topic it publishes last in every tick (watched by sim_clock)
WATCHED = {
    "nc_program": "nc/setpoints",
    "spindle_drive": "spindle/joint_states",
    "feed_axes": "feed/x/joint_states",
    "cutting_process": "process/load",
}


def _fields(obj: Any, prefix: str) -> dict[str, Any]:
    return {f"{prefix}.{f.name}": getattr(obj, f.name) for f in dataclasses.fields(obj)}


def graph_parameters(scn: Scenario, *, bag: Path | None = None, timeout: float = 10.0,
                     real_time_factor: float = 0.0, passthrough: bool = False,
                     autostart: bool = True, diagnosis: bool = False,
                     share_clock: bool = True, lockstep_qos: str = "best_effort") -> dict[str, dict[str, Any]]:
    """ROS parameters of every node of the scenario's graph (flat dotted names).

    ``bag`` None leaves the recorder out; ``diagnosis`` adds the tool_diagnosis node (and
    ``/diagnostics`` to the recording); ``share_clock`` False gives every node rclpy's own
    extra /clock subscription and ``lockstep_qos`` "reliable" makes the lockstep readers
    reliable (benchmark comparisons).
    """
    common = {"dt": scn.dt, "comm_step": scn.comm_step, "use_sim_time": True, "passthrough": passthrough,
              "share_clock": share_clock, "lockstep_qos": lockstep_qos}
    return machine_kind(scn.kind).hook("graph_parameters")(scn, common, bag=bag, timeout=timeout,
                                                           real_time_factor=real_time_factor, autostart=autostart,
                                                           diagnosis=diagnosis)


def mc5_parameters(scn: Scenario, common: dict[str, Any], *, bag: Path | None, timeout: float,
                   real_time_factor: float, autostart: bool, diagnosis: bool) -> dict[str, dict[str, Any]]:
    """The MC5's graph: nc_program, spindle_drive, feed_axes (x), cutting_process (milling)."""
    lockstep_qos = common["lockstep_qos"]
    proc = scn.process
    timeline = to_parameter(scn.timeline)
    process = {"model": "milling", "timeline": timeline}
    process.update({f"process.{k}": getattr(proc, k) for k in ("a_p", "y_W", "x_A0", "y_A0", "kappa_deg", "dy")})
    process["process.radii"] = [float(r) for r in proc.radii]
    process.update(_fields(proc.material, "material"))
    sp = scn.machine.spindle
    from mc_sim_drives.measurement import NOISE_FREE

    def sensor(channel: str, prefix: str) -> dict[str, Any]:
        return {**_fields(scn.sensors.get(channel, NOISE_FREE), prefix), "sensor_seed": scn.sensor_seed}

    out: dict[str, dict[str, Any]] = {
        "nc_program": {**common, "timeline": timeline, "gear_ratio": sp.i_B * sp.i_G},
        "spindle_drive": {**common, "model": "dc_flux_weakening", **_fields(sp, "main_drive"),
                          **sensor("spindle.I_A", "sensor")},
        "feed_axes": {**common, "model": "pmsm_ballscrew", "axes": ["x"], **_fields(scn.machine.feed_x, "feed_x"),
                      **sensor("feed_x.I_MF", "sensor_x")},
        "cutting_process": {**common, **process},
        "sim_clock": {"comm_step": scn.comm_step, "end_time": scn.duration, "participants": list(WATCHED.values()),
                      "timeout": timeout, "real_time_factor": real_time_factor, "autostart": autostart,
                      "lockstep_qos": lockstep_qos},
    }
    if diagnosis:
        out["tool_diagnosis"] = {"use_sim_time": True, "z": len(proc.radii), "gear_ratio": sp.i_B * sp.i_G}
    if bag is not None:
        from mc_sim_bringup.bag_recorder_node import DEFAULT_TOPICS

        add_recorder(scn, out, bag, DEFAULT_TOPICS + (["/diagnostics"] if diagnosis else []), common["share_clock"])
    return out


def add_recorder(scn: Scenario, out: dict[str, dict[str, Any]], bag: Path, topics: list[str],
                 share_clock: bool = True) -> None:
    """Add the bag recorder of ``topics`` to the graph parameters ``out`` (sim_clock waits
    for it and keeps within its lag); the bag's metadata describes ``scn``."""
    out["sim_clock"]["wait_for"] = ["bag_recorder/ready"]
    out["sim_clock"]["recorder"] = "bag_recorder/progress"
    meta = bag_metadata(scn, "node_graph", comm_step=repr(scn.comm_step))
    out["bag_recorder"] = {"bag": str(bag), "storage": scn.output.storage, "use_sim_time": True,
                           "metadata": json.dumps(meta), "topics": topics, "comm_step": scn.comm_step,
                           "share_clock": share_clock}


#: the lathe's participants and the topic each publishes last in a tick
LATHE_WATCHED = {"nc_program": "nc/setpoints", "spindle_drive": "spindle/joint_states",
                 "cutting_process": "process/load"}


def lathe_parameters(scn: Scenario, common: dict[str, Any], *, bag: Path | None, timeout: float,
                     real_time_factor: float, autostart: bool, diagnosis: bool) -> dict[str, dict[str, Any]]:
    """The lathe's graph: the same node types with the lathe's models, no feed_axes node."""
    from mc_sim_core.topics import EVENTS_TOPIC, machine_topics
    from mc_sim_drives.measurement import NOISE_FREE

    ratio = scn.machine.motor_per_spindle
    force = scn.process.force
    timeline = to_parameter(scn.timeline)
    process = {**common, "model": "turning", "timeline": timeline, "turning.r_WP": scn.process.r_WP,
               **{f"turning.{k}": getattr(force, k) for k in force.__dataclass_fields__}}
    out: dict[str, dict[str, Any]] = {
        "nc_program": {**common, "kind": "lathe", "timeline": timeline, "gear_ratio": ratio},
        "spindle_drive": {**common, "model": "pwm_dc", **_fields(scn.machine.spindle, "spindle_drive"),
                          **_fields(scn.sensors.get("spindle.I_S", NOISE_FREE), "sensor"),
                          "sensor_seed": scn.sensor_seed},
        "cutting_process": process,
        "sim_clock": {"comm_step": scn.comm_step, "end_time": scn.duration,
                      "participants": list(LATHE_WATCHED.values()), "timeout": timeout,
                      "real_time_factor": real_time_factor, "autostart": autostart,
                      "lockstep_qos": common["lockstep_qos"]},
    }
    if diagnosis:
        sp = scn.machine.spindle  # machine data known to the control: the observer gains
        out["tool_diagnosis"] = {"use_sim_time": True, "detector_kind": "insert_fracture",
                                 "detector.spindle_per_motor": sp.Gamma,
                                 "detector.k_J": (sp.J_SM / sp.Gamma + sp.Gamma * sp.J_S) / sp.K_T,
                                 "detector.k_v": (sp.Gamma * sp.B_S + sp.B_SM / sp.Gamma) / sp.K_T}
    if bag is not None:
        topics = [tp.name for tp in machine_topics(scn.kind)] + [EVENTS_TOPIC, "/clock"]
        add_recorder(scn, out, bag, topics + (["/diagnostics"] if diagnosis else []), common["share_clock"])
    return out


def write_params_file(scn: Scenario, path: str | Path, **kwargs: Any) -> Path:
    """Write the graph's ``ros__parameters`` YAML (one section per node, any namespace)."""
    params = graph_parameters(scn, **kwargs)
    doc = {f"/**/{name}": {"ros__parameters": _nest(p)} for name, p in params.items()}
    path = Path(path)
    header = (f"# ROS 2 parameters of every mc-sim node for scenario '{scn.name}' ({scn.source}).\n"
              f"# Generated by `mc-sim ros-params`; use with --ros-args --params-file {path.name}\n")
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False, width=120))
    return path


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def _to_ros(params: dict[str, Any]) -> list:
    from rclpy.parameter import Parameter

    return [Parameter(k, value=v) for k, v in params.items()]


@dataclass
class GraphResult:
    """Outcome of a node-graph run: wall time, ticks, exit code, bag, error text."""

    wall_s: float
    ticks: int
    sim_s: float
    exit_code: int
    bag: Path | None
    error: str | None
    counts: dict[str, int]

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")


class InProcessGraph:
    """All nodes of a scenario composed in one process with one EventsExecutor (no launch).

    Args:
        scenario: validated scenario.
        bag: bag directory to record, or None for no recorder.
        context: an rclpy Context to use (default: a new one, initialised here and shut
            down by :meth:`close`), e.g. with a private domain id.
        passthrough: replace the physics by pass-through (the lockstep floor benchmark).
        real_time_factor: 0 for as fast as possible, else paced.
        overrides: further parameters per node name, e.g. ``{"sim_clock": {"timeout": 5.0}}``.
    """

    def __init__(self, scenario: Scenario, *, bag: Path | None = None, context: Any = None,
                 passthrough: bool = False, real_time_factor: float = 0.0, timeout: float = 10.0,
                 domain_id: int | None = None, extra_nodes: tuple = (), diagnosis: bool = False,
                 overrides: dict[str, dict[str, Any]] | None = None) -> None:
        import importlib

        import rclpy
        from rclpy.experimental import EventsExecutor

        self.scenario = scenario
        self._own_context = context is None
        if context is None:
            context = rclpy.Context()
            rclpy.init(context=context, domain_id=domain_id)
        self.context = context
        params = graph_parameters(scenario, bag=bag, timeout=timeout, real_time_factor=real_time_factor,
                                  passthrough=passthrough, diagnosis=diagnosis)
        for name, extra in (overrides or {}).items():
            if name not in params:
                raise KeyError(f"overrides: no node '{name}' in this graph ({', '.join(params)})")
            params[name] = {**params[name], **extra}
        self.nodes: dict[str, Any] = {}
        kind_nodes = machine_kind(scenario.kind).nodes
        try:
            for name, p in params.items():
                module, cls = (NODES[name][2] if name in NODES else kind_nodes[name]).split(":")
                node_cls = getattr(importlib.import_module(module), cls)
                self.nodes[name] = node_cls(context=context, namespace=scenario.namespace,
                                            parameter_overrides=_to_ros(p))
        except BaseException:
            self.close()
            raise
        self.executor = EventsExecutor(context=context)
        for node in [*self.nodes.values(), *extra_nodes]:
            self.executor.add_node(node)
        self.bag = bag

    @property
    def clock(self) -> Any:
        return self.nodes["sim_clock"]

    def run(self, wall_limit: float | None = None) -> GraphResult:
        """Spin until sim_clock is done (end time or participant timeout).

        Ctrl-C (SIGINT, when called from the main thread) ends the spin between two
        callbacks, never inside one: the recorder closes the bag on one common tick, then
        KeyboardInterrupt is raised."""
        import signal
        import threading

        t0 = time.perf_counter()
        end = t0 + (wall_limit if wall_limit is not None else float("inf"))
        stop: list[int] = []
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, lambda signum, _frame: stop.append(signum)) if main else None
        try:
            # bounded slices: EventsExecutor's spin_until_future_complete may not return otherwise
            while not self.clock.done.done() and time.perf_counter() < end and not stop:
                self.executor.spin_until_future_complete(self.clock.done,
                                                         timeout_sec=min(0.1, end - time.perf_counter()))
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        wall = time.perf_counter() - t0
        rec = self.nodes.get("bag_recorder")
        if rec is not None:
            rec.close()  # sim_clock finished only once the recorder had the last tick
        if stop:
            raise KeyboardInterrupt
        clock = self.clock
        code, error = clock.exit_code, clock.error
        if rec is not None and rec.exit_code and not code:  # a hole in the bag fails the run
            code, error = rec.exit_code, rec.error
        return GraphResult(wall_s=wall, ticks=clock.ticks, sim_s=clock.t_ns / 1e9, exit_code=code,
                           bag=self.bag, error=error, counts=dict(rec.counts) if rec is not None else {})

    def close(self) -> None:
        """Destroy every node (closing the bag) and shut the private context down."""
        import rclpy

        for node in self.nodes.values():
            node.destroy_node()
        self.nodes = {}
        if self._own_context:
            rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> "InProcessGraph":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def help_samples(make: Any) -> list[tuple[str, dict[str, Any], Any]]:
    """Parameter sets that build the node class ``make`` once per model, for its ``--help``
    (:func:`mc_sim_core.ros.node_help`): ``(section label, parameters, cleanup or None)``.

    The first set is that of the mc5 scenario example1; the lathe scenario lathe_b8 adds the
    parameters of the node's lathe model. The recorder gets a bag path in a temporary
    directory (removed by the cleanup) and sim_clock its defaults.
    """
    import shutil
    import tempfile

    from mc_sim_bringup.cli import builtin_config_dir
    from mc_sim_bringup.scenario import load_scenario

    target = f"{getattr(make, '__module__', '')}:{getattr(make, '__qualname__', '')}"
    name = next((n for n, spec in NODES.items() if spec[2] == target), None)
    if name in (None, "sim_clock"):
        return [("", {}, None)]
    out: list[tuple[str, dict[str, Any], Any]] = []
    for scenario in ("example1", "lathe_b8"):
        try:
            scn = load_scenario(builtin_config_dir() / "scenarios" / f"{scenario}.yaml")
        except Exception:  # noqa: BLE001 - help without the config files: what can be declared
            continue
        tmp = Path(tempfile.mkdtemp(prefix="mc-sim-help-"))
        params = graph_parameters(scn, bag=tmp / "bag", diagnosis=True).get(name)
        if params is None:
            shutil.rmtree(tmp, ignore_errors=True)
            continue
        label = "" if not out else (f"model={params['model']} ({scn.kind} scenario {scn.name}) adds"
                                    if "model" in params else f"{scn.kind} scenario {scn.name} adds")
        out.append((label, params, lambda d=tmp: shutil.rmtree(d, ignore_errors=True)))
    return out or [("", {}, None)]
