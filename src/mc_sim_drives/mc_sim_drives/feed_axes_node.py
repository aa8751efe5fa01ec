"""``feed_axes`` node: any number of feed axes behind ROS topics, in lockstep.

The node hosts the axes named in ``axes`` (free names: ``x``, ``y``, ``z``, ``b``, ``c``,
...), each with its own model from :data:`AXIS_MODEL_TABLE` (``models``, parallel to
``axes``; empty: ``model`` for every axis). Per axis ``a``: parameters ``feed_a.*`` (the
model's parameter names), input (tick k-1) ``nc/setpoints`` (joint ``a``: position =
set point, velocity = its rate, in the axis's units: m and m/s, or rad and rad/s; the set
point ramps position + velocity (t - t_{k-1}) over the tick), outputs (tick k) the axis
model's topics, e.g. ``feed/a/current`` and ``feed/a/joint_states`` (published last,
watched by sim_clock). ``process/load`` is subscribed only when ``load_axes`` names axes:
its force components x, y, z load the axes of those names (the MC5: ``[x]``); a machine
without a cutting process leaves it empty. ``kinematics`` (:data:`KINEMATICS_TABLE`, e.g.
``cone_frustum`` with its ``path.*`` parameters) adds the machine's ground truth from the
forward kinematics of the actual axis positions at the tick, each minus its static
deflection at the start (the machine referenced at rest: Z's sag) (``truth/tcp``,
``truth/tool_axis``, ``truth/ball_bar``), published before the axes' topics.

Axis faults (:mod:`mc_sim_process.axis_faults`: backlash growth, friction and compensator
changes, a damaged twin side, imbalance, servo mismatch) come from ``timeline`` (the
scenario's faults as :func:`mc_sim_process.timeline.to_parameter` writes them) or are
injected while the graph runs through ``inject_fault``, a YAML mapping validated by the
one live-fault parser (:func:`mc_sim_process.faults.parse_live_fault`), e.g. ``ros2 param
set /five_axis/feed_axes inject_fault "'{type: backlash_growth, axis: x, b_m: 2.0e-5,
ramp: 5.0}'"``: from the next communication step on (or from its ``t``), the axis's
:class:`~mc_sim_process.axis_faults.AxisFaultSchedule` gives the parameters of every tick.
With ``ground_truth`` each fault's event goes to ``process/events`` in the tick it starts.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState

from mc_sim_core.cdr import JointStateView, pack_diagnostic_array
from mc_sim_core.errors import ConfigError
from mc_sim_core.machines import named
from mc_sim_core.ros import LOCKSTEP_QOS, NS, LockstepParticipant, TopicPublisher, declare, declare_schema, \
    node_source, number, read_schema, spin_node
from mc_sim_core.topics import EVENTS_TOPIC, Topic, axis_topics, ballscrew_axis_topics, direct_drive_axis_topics, \
    state_signals, twin_drive_axis_topics
from mc_sim_drives import ballscrew_axis, direct_drive_axis, five_axis_params, pmsm_feed_drive, twin_drive_axis
from mc_sim_drives.spindle_drive_node import check_wrench, declare_sensor
from mc_sim_process.axis_faults import KINDS as FAULT_KINDS, AxisFault, check_fault_step, fault_schedules
from mc_sim_process.faults import parse_live_fault
from mc_sim_process.timeline import from_parameter

#: force components of ``process/load`` by the axis name they load
LOAD_COMPONENTS = {"x": 0, "y": 1, "z": 2}
AXIS_NAME = re.compile(r"^[a-z][a-z0-9]*$")


@dataclass(frozen=True)
class AxisModel:
    """One feed-axis model as the node sees it: parameters, wrapper, topics, signals, limits."""

    params: type  # parameter dataclass, declared as ``feed_<axis>.<field>``
    wrapper: type  # (params, dt, source, key) -> .advance_ramp(n, q0, v, load), .state
    topics: Callable[[str], tuple[Topic, ...]]  # of axis a, in publish order (the watched one last)
    signals: Callable[[str, Any, Any], dict[str, float]]  # (axis, state, params) -> named signals
    current: str | None  # the measured current signal ``feed_<a>.<current>``, or None
    v_max: Callable[[Any], float]  # largest set-point rate (m/s or rad/s)
    start: bool = False  # starts at rest at ``feed_<a>.start``, direction ``feed_<a>.start_direction`` (q0, s0)


def _servo_axis(name: str, topics: Callable[[str], tuple[Topic, ...]]) -> AxisModel:
    """A five-axis servo axis of paper C (spec C.5, C.6), :data:`five_axis_params.MODELS`
    entry ``name``: no rated speed in the model (only finite set points are checked), no
    current sensor (ideal current loop)."""
    entry = five_axis_params.MODELS[name]
    return AxisModel(entry.params, entry.model, topics, lambda a, s, p: entry.module.axis_signals(f"feed_{a}", s, p),
                     None, lambda p: math.inf, True)


AXIS_MODEL_TABLE: dict[str, AxisModel] = {
    "pmsm_ballscrew": AxisModel(
        pmsm_feed_drive.PmsmFeedDriveParams, pmsm_feed_drive.PmsmFeedDrive, axis_topics,
        lambda a, s, p: state_signals(f"feed_{a}", pmsm_feed_drive.STATE_NAMES, s, p), "I_MF",
        lambda p: p.n_N / 60 * p.h_s / p.i_BF),
    ballscrew_axis.MODEL_NAME: _servo_axis(ballscrew_axis.MODEL_NAME, ballscrew_axis_topics),
    twin_drive_axis.MODEL_NAME: _servo_axis(twin_drive_axis.MODEL_NAME, twin_drive_axis_topics),
    direct_drive_axis.MODEL_NAME: _servo_axis(direct_drive_axis.MODEL_NAME, direct_drive_axis_topics),
}
MODELS = tuple(AXIS_MODEL_TABLE)

#: kinematics -> (parameter dataclass "module:Class" declared as ``path.*``, truth function
#: "module:function" (params, X, Y, Z, b, c) -> signals, its joints, its topics "module:NAME")
KINEMATICS_TABLE: dict[str, tuple[str, str, tuple[str, ...], str]] = {
    "cone_frustum": ("mc_sim_process.five_axis_path:FiveAxisParams", "mc_sim_process.five_axis_path:truth_signals",
                     ("x", "y", "z", "b", "c"), "mc_sim_core.topics:FIVE_AXIS_TRUTH_TOPICS"),
}


@dataclass
class Axis:
    """One hosted axis: its name, model entry, parameters, model instance, publishers."""

    name: str
    model: AxisModel
    params: Any
    drive: Any
    pubs: list[TopicPublisher]
    sensor: Any
    load: int | None  # index of its force component in process/load, or None


class FeedAxesNode(LockstepParticipant):
    """Thin adapter: messages -> one axis model per axis -> messages."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "feed_axes"), **kwargs)
        src = node_source(self)
        declare(self, "axes", ["x"], "feed axes hosted by this node: distinct lower-case names (x, y, z, b, c, ...)")
        declare(self, "model", "pmsm_ballscrew", f"feed drive model of every axis unless `models` says otherwise, "
                f"one of: {', '.join(MODELS)}")
        declare(self, "models", [], "per-axis models, parallel to `axes` (empty: `model` for all)")
        declare(self, "load_axes", [], "axes loaded by process/load (force x, y, z by axis name); empty: no "
                "cutting process, process/load is not subscribed")
        axes = self.get_parameter("axes").value
        if not isinstance(axes, (list, tuple)) or not axes or len(set(axes)) != len(axes) \
                or any(not isinstance(a, str) or not AXIS_NAME.match(a) for a in axes):
            raise ConfigError(src, "axes", f"expected distinct lower-case axis names (x, y, z, b, c, ...), got {axes!r}")
        models, key = list(self.get_parameter("models").value or []), "models"
        if not models:
            models, key = [self.get_parameter("model").value] * len(axes), "model"
        if len(models) != len(axes):
            raise ConfigError(src, "models", f"expected one model per axis ({len(axes)}: {list(axes)}), "
                              f"got {len(models)}")
        for m in models:
            if m not in AXIS_MODEL_TABLE:
                raise ConfigError(src, key, f"unknown feed drive model {m!r}; allowed: {', '.join(MODELS)}")
        loads = list(self.get_parameter("load_axes").value or [])
        for a in loads:
            if a not in axes or a not in LOAD_COMPONENTS:
                raise ConfigError(src, "load_axes", f"{a!r}: a hosted axis among {sorted(LOAD_COMPONENTS)} "
                                  f"(hosted: {list(axes)})")
        self.axes: list[Axis] = []
        for a, m in zip(axes, models):
            entry = AXIS_MODEL_TABLE[m]
            declare_schema(self, entry.params, f"feed_{a}")
            params = read_schema(self, entry.params, f"feed_{a}")
            if entry.start:
                declare(self, f"feed_{a}.start", 0.0, f"start position of axis {a} (m, or rad for a rotary axis): it "
                        "starts at rest in static equilibrium holding it (the NC's first set point)")
                declare(self, f"feed_{a}.start_direction", 0, f"first commanded direction of axis {a} (-1, 0 or "
                        "1, from the path): its backlash and friction compensators start at that direction's level")
                q0 = number(self, f"feed_{a}.start", unit="m or rad")
                s0 = self.get_parameter(f"feed_{a}.start_direction").value
                if isinstance(s0, bool) or s0 not in (-1, 0, 1):
                    raise ConfigError(src, f"feed_{a}.start_direction", f"expected -1, 0 or 1, got {s0!r}")
                drive = entry.wrapper(params, self.dt, src, "dt", q0=q0, s0=s0)
            else:
                drive = entry.wrapper(params, self.dt, src, "dt")
            drive.advance_ramp(0, 0.0, 0.0, 0.0)  # load the compiled kernel now, not in the first tick (0 steps)
            sensor = declare_sensor(self, f"sensor_{a}", f"feed_{a}.{entry.current}") if entry.current else None
            self.axes.append(Axis(a, entry, params, drive, [TopicPublisher(self, tp) for tp in entry.topics(a)],
                                  sensor, LOAD_COMPONENTS[a] if a in loads else None))
        self._init_kinematics(src)
        self._init_faults(src)
        self.add_input("nc/setpoints", JointState, self.check_setpoint)
        self.loaded = bool(loads)
        if self.loaded:
            self.add_input("process/load", WrenchStamped, check_wrench)

    def _init_kinematics(self, src: str) -> None:
        """The ``kinematics`` ground truth (none by default)."""
        from dataclasses import fields

        declare(self, "kinematics", "", "ground truth from the forward kinematics of the actual axis positions: "
                "'' (none) or one of " + ", ".join(KINEMATICS_TABLE) + " (with its path.* parameters)")
        name = self.get_parameter("kinematics").value
        self.truth = None
        if not name:
            return
        if name not in KINEMATICS_TABLE:
            raise ConfigError(src, "kinematics", f"unknown kinematics {name!r}; allowed: '' or "
                              f"{', '.join(KINEMATICS_TABLE)}")
        cls_spec, fn_spec, joints, topics_spec = KINEMATICS_TABLE[name]
        cls = named(cls_spec)
        hosted = [ax.name for ax in self.axes]
        if sorted(hosted) != sorted(joints):
            raise ConfigError(src, "kinematics", f"{name} needs the axes {', '.join(joints)}; hosted: {hosted}")
        declare_schema(self, cls, "path")
        mapping = {f.name: self.get_parameter(f"path.{f.name}").value for f in fields(cls)}
        params = cls.from_config({k: v for k, v in mapping.items() if v is not None}, src, "path")
        order = [hosted.index(a) for a in joints]
        ref = [ax.drive.static_deflection for ax in self.axes]  # the machine is referenced at rest (C.7)
        self.truth = (params, named(fn_spec), order, [TopicPublisher(self, tp) for tp in named(topics_spec)], ref)

    def _init_faults(self, src: str) -> None:
        """The scenario's axis faults (``timeline``), ``inject_fault`` and the events publisher."""
        declare(self, "timeline", "{}", "the scenario's axis faults as JSON/YAML {faults: [{type: "
                f"{'|'.join(FAULT_KINDS)}, t: s, axis: name, ...}}, ...]}} (mc_sim_process.timeline.to_parameter)")
        declare(self, "ground_truth", False, "publish process/events: the ground-truth event of each axis fault, "
                "in the tick it starts")
        declare(self, "inject_fault", "", "set at run time to inject an axis fault: YAML mapping {type: "
                f"{'|'.join(FAULT_KINDS)}, axis: name, <value>: x[, side: 1|2][, ramp: s][, t: s]}}; without t "
                "at the next communication step", read_only=False)
        self.base = {ax.name: ax.params for ax in self.axes}
        self.faults: list[AxisFault] = list(from_parameter(self.get_parameter("timeline").value, src,
                                                           kinds=FAULT_KINDS, axes=self.base).faults)
        self.schedules = fault_schedules(self.faults, self.base, self.comm_ns)
        for i, f in enumerate(self.faults):
            self._check_fault(self.schedules, f, src, f"timeline.faults[{i}]")
        self.pub_events = None
        if self.get_parameter("ground_truth").value:
            self.pub_events = self.create_publisher(DiagnosticArray, EVENTS_TOPIC, LOCKSTEP_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _check_fault(self, schedules: dict, fault: AxisFault, src: str, key: str) -> None:
        """Refuse a fault whose parameters make ``dt`` too coarse for its axis's model."""
        ax = next(a for a in self.axes if a.name == fault.axis)
        check_fault_step(ax.model.wrapper.check_step, schedules[fault.axis].reached(fault), self.dt, src, key, fault)

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        """Validate and schedule ``inject_fault``; refuse anything else at run time."""
        for p in params:
            if p.name != "inject_fault" or not p.value:
                continue
            t_next = self.ticks * self.comm_ns / NS
            src = node_source(self)
            try:
                fault = parse_live_fault(str(p.value), src, 0, t_next, kinds=FAULT_KINDS, axes=self.base)
                schedules = fault_schedules([*self.faults, fault], self.base, self.comm_ns)
                self._check_fault(schedules, fault, src, "inject_fault")
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.faults.append(fault)
            self.schedules = schedules
            self.get_logger().info(f"fault injected: {fault.kind} on axis {fault.axis} "
                                   f"({', '.join(f'{k} {v:g}' for k, v in fault.values)}) from {fault.t:.6f} s")
        return SetParametersResult(successful=True)

    def check_setpoint(self, msg: JointStateView) -> str | None:
        """Refuse set points missing an axis, not finite, or faster than the axis can go."""
        names = list(msg.name)
        for ax in self.axes:
            if ax.name not in names:
                return f"no set point for axis '{ax.name}'"
            i = names.index(ax.name)
            if i >= len(msg.position) or i >= len(msg.velocity):
                return f"axis '{ax.name}' lacks position/velocity"
            q, v = msg.position[i], msg.velocity[i]
            v_max = ax.model.v_max(ax.params)
            if not (math.isfinite(q) and math.isfinite(v)) or abs(v) > v_max:
                return f"axis '{ax.name}': set point {q!r}, rate {v!r} (allowed |rate| <= {v_max:.4g} per s)"
        return None

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        k = t_ns // self.comm_ns
        if inputs is not None and not self.passthrough:
            sp = inputs["nc/setpoints"]
            names = list(sp.name)
            load = inputs["process/load"].values if self.loaded else None
            for ax in self.axes:
                sched = self.schedules.get(ax.name)
                p = sched.update(k - 1) if sched is not None else None  # interval k - 1 is integrated now
                if p is not None:
                    ax.drive.set_kernel_params(p)
                i = names.index(ax.name)
                q0, v = sp.position[i], sp.velocity[i]
                f = load[ax.load] if ax.load is not None else 0.0
                ax.drive.advance_ramp(self.substeps, q0 - v * self.dt, v, f)
        out = []
        for ax in self.axes:
            values = ax.model.signals(ax.name, ax.drive.state, ax.params)
            if ax.sensor is not None:
                ch = f"feed_{ax.name}.{ax.model.current}"
                values[ch] = ax.sensor.measure(values[ch])
            out.append(values)
        if self.pub_events is not None and self.schedules:
            statuses = [st for ax in self.axes if ax.name in self.schedules for st in
                        self.schedules[ax.name].statuses_at(k)]
            if statuses:
                self.pub_events.publish(pack_diagnostic_array(t_ns, statuses))
        if self.truth is not None:
            params, fn, order, pubs, ref = self.truth
            q = [np.array([out[i][f"feed_{self.axes[i].name}.position"] - ref[i]]) for i in order]
            truth = {k: float(v[0]) for k, v in fn(params, *q).items()}
            for pub in pubs:
                pub.publish(t_ns, truth)
        for ax, values in zip(self.axes, out):
            for pub in ax.pubs:
                pub.publish(t_ns, values)


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_drives feed_axes --ros-args --params-file ...``"""
    return spin_node(FeedAxesNode, args)


if __name__ == "__main__":
    sys.exit(main())
