"""``cutting_process`` node: the milling process model behind ROS topics, in lockstep.

At tick k the node gets the spindle angle/speed (``spindle/joint_states`` position[1],
velocity[1]) and table travel/velocity (``feed/x/joint_states`` position[1], velocity[1])
of tick k-1 and hands them to :meth:`MillingProcess.advance_tick`: the border line is
advanced for good over [t_{k-2}, t_{k-1}) on the actual motion between the last two
states, and the interval [t_k, t_{k+1}), one tick ahead of the drives, is predicted from
there on extrapolated kinematics and thrown away after. It publishes ``process/wrench``
(instantaneous forces at t_k) and ``process/load`` (their mean over the interval, which
the drives apply; published last, watched by sim_clock). Ground truth, never used by diagnosis: ``process/teeth`` (chip
thickness and cutting force per tooth at t_k, every tick) and ``process/events`` (run-out
per tooth at t = 0, and each tooth breakage in the tick it takes effect).

Parameters: ``model``, ``process.*`` (geometry, radii per tooth), ``material.*`` (Kienzle
constants), ``timeline`` (the scenario's set points and faults as
:func:`mc_sim_process.timeline.to_parameter` writes them; this node uses the faults:
tooth_breakage events when milling, one insert_fracture when turning), ``ground_truth`` (publish the
two ground-truth topics). Faults injected while the graph runs, the only parameters that
can be set then: ``break_tooth`` (integer) on the milling machine, ``ros2 param set
/mc5/cutting_process break_tooth 2`` breaks tooth 2 at the next communication step;
``insert_force_factor`` (double) on the lathe, ``ros2 param set /lathe/cutting_process
insert_force_factor 1.3`` fractures the insert at the next communication step. Both are
plain scalars, typed and range-checked by their descriptors, so the command line needs no
quoting. ``inject_fault`` (a YAML mapping as a string, with an optional future ``t``) is the
same for programs that set parameters from code.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, \
    SetParametersResult
from sensor_msgs.msg import JointState

from mc_sim_core.cdr import DoublesView, JointStateView, Status, pack_diagnostic_array
from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import LOCKSTEP_QOS, NS, TOPIC_BY_NAME, LockstepParticipant, TopicPublisher, declare, \
    declare_schema, node_source, number, read_schema, spin_node
from mc_sim_core.topics import EVENTS_TOPIC, TURNING_PROCESS_TOPICS, teeth_topic
from mc_sim_process.faults import ToothBreakage, breakage_schedule, breakage_status, parse_live_fault, runout_status
from mc_sim_process.kienzle import KienzleMaterial
from mc_sim_process.timeline import from_parameter
from mc_sim_process.milling import MillingParams, MillingProcess, MillingScalars, cutting_forces

#: process model -> (set-up method, tick method) of the node
MODEL_TABLE: dict[str, tuple[str, str]] = {
    "milling": ("_init_milling", "_tick_milling"),
    "turning": ("_init_turning", "_tick_turning"),
}
MODELS = tuple(MODEL_TABLE)
TIMELINE_HELP = ("the scenario's set points and faults as JSON/YAML {setpoints: {...}, faults: [...]} "
                 "(mc_sim_process.timeline.to_parameter);")
OUT_NAMES = ("Fx", "Fy", "Fz", "M")


def check_kinematics(msg: JointStateView) -> str | None:
    """Refuse joint states without a finite second joint (spindle, or the x table)."""
    if len(msg.position) < 2 or len(msg.velocity) < 2:
        return "expected two joints (motor, load side)"
    vals = (msg.position[1], msg.velocity[1])
    return None if all(math.isfinite(v) for v in vals) else f"non-finite kinematics {vals}"


def check_cut(msg: DoublesView) -> str | None:
    """Refuse a cut set point (depth m, feed m/rev) that is negative or not finite."""
    d, f = msg.values[0], msg.values[1]
    if not (math.isfinite(d) and math.isfinite(f)) or d < 0 or f < 0 or d > 0.02 or f > 0.005:
        return f"cut set point d = {d!r} m, f = {f!r} m/rev outside d in [0, 0.02] m, f in [0, 0.005] m/rev"
    return None


TURNING_BY_NAME = {tp.name: tp for tp in TURNING_PROCESS_TOPICS}


class CuttingProcessNode(LockstepParticipant):
    """Thin adapter: messages -> :class:`MillingProcess` inputs -> messages."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "cutting_process"), **kwargs)
        src = node_source(self)
        declare(self, "model", "milling", f"cutting process model, one of: {', '.join(MODELS)}")
        model = self.get_parameter("model").value
        if model not in MODELS:
            raise ConfigError(src, "model", f"unknown process model {model!r}; allowed: {', '.join(MODELS)}")
        self.model_name = model
        init, tick = MODEL_TABLE[model]
        self._tick_model = getattr(self, tick)
        getattr(self, init)(src)

    # --- milling (paper A) ------------------------------------------------------------------
    def _init_milling(self, src: str) -> None:
        declare_schema(self, MillingScalars, "process")
        declare(self, "process.radii", None, "per-tooth radii r_1..r_z incl. radial run-out [m], each in (0, 1]")
        declare_schema(self, KienzleMaterial, "material")
        declare(self, "timeline", "{}", TIMELINE_HELP + " faults: [{type: tooth_breakage, t: s, tooth: 1..z}, ...]")
        material = read_schema(self, KienzleMaterial, "material")
        scalars = read_schema(self, MillingScalars, "process")
        mapping = {k: getattr(scalars, k) for k in scalars.__dataclass_fields__}
        radii = self.get_parameter("process.radii").value
        if radii is None:
            raise ConfigError(src, "process.radii", "missing required parameter (list of tooth radii in m)")
        mapping["radii"] = list(radii)
        self.params = MillingParams.from_config(mapping, material, src, "process")
        faults = from_parameter(self.get_parameter("timeline").value, src, z=self.params.z,
                                kinds=("tooth_breakage",)).faults
        declare(self, "ground_truth", True, "publish process/teeth and process/events (ground truth for scoring)")
        declare(self, "inject_fault", "", "set at run time to inject a fault: YAML mapping "
                "{type: tooth_breakage, tooth: N[, t: s]}; without t at the next communication step",
                read_only=False)
        self.declare_parameter("break_tooth", 0, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, read_only=False,
            integer_range=[IntegerRange(from_value=0, to_value=self.params.z, step=1)],
            description=f"set at run time: tooth N in [1, {self.params.z}] breaks at the next communication step "
                        "(ros2 param set <ns>/cutting_process break_tooth N); 0: none"))
        self.ground_truth = bool(self.get_parameter("ground_truth").value)
        self.breaks: dict[int, list[tuple[int, int]]] = {}
        self.events: dict[int, list[ToothBreakage]] = {}
        for f in faults:
            self._schedule(f)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.model = MillingProcess(self.params)
        self.model.warm_up()  # load the compiled kernel now, not in the first tick
        self.kin = (0.0, 0.0, 0.0, 0.0)  # phi_SH, omega_SH, x_T, v_T before tick 0: at rest
        self.add_input("spindle/joint_states", JointState, check_kinematics)
        self.add_input("feed/x/joint_states", JointState, check_kinematics)
        self.pub_wrench = TopicPublisher(self, TOPIC_BY_NAME["process/wrench"])
        self.pub_load = TopicPublisher(self, TOPIC_BY_NAME["process/load"])
        if self.ground_truth:
            self.pub_teeth = TopicPublisher(self, teeth_topic(self.params.z))
            self.pub_events = self.create_publisher(DiagnosticArray, EVENTS_TOPIC, LOCKSTEP_QOS)

    # --- turning (paper B) ------------------------------------------------------------------
    def _init_turning(self, src: str) -> None:
        """Turning: inputs spindle speed (``spindle/joint_states`` velocity[1]) and the cut
        (``nc/cut``) of tick k-1; outputs F_t and T_C for [t_k, t_{k+1}) (a static map)."""
        from geometry_msgs.msg import Vector3Stamped

        from mc_sim_process.turning import TurningForceParams, TurningProcess

        declare_schema(self, TurningForceParams, "turning")
        if not self.has_parameter("turning.out_of_range"):
            declare(self, "turning.out_of_range", "warn", "outside the validity box: warn (once), refuse or clamp")
        declare(self, "turning.r_WP", 0.025, "workpiece radius [m], (0, 1]: T_C = r_WP F_t")
        declare(self, "timeline", "{}", TIMELINE_HELP + " faults: [{type: insert_fracture, t: s, force_factor: "
                "[0, 5]}] (at most one)")
        declare(self, "ground_truth", True, "publish process/events (ground truth for scoring)")
        declare(self, "inject_fault", "", "set at run time to inject a fault: YAML mapping {type: insert_fracture, "
                "force_factor: x[, t: s]}; without t at the next communication step", read_only=False)
        mapping = {f.name: self.get_parameter(f"turning.{f.name}").value
                   for f in dataclasses.fields(TurningForceParams) if "unit" in f.metadata
                   and self.get_parameter(f"turning.{f.name}").value is not None}
        mapping["out_of_range"] = self.get_parameter("turning.out_of_range").value
        force = TurningForceParams.from_config(mapping, src, "turning")
        r_WP = number(self, "turning.r_WP", gt=0.0, le=1.0, unit="m")
        faults = from_parameter(self.get_parameter("timeline").value, src, z=1, kinds=("insert_fracture",)).faults
        if len(faults) > 1:
            raise ConfigError(src, "timeline.faults", "at most one insert_fracture per run (the insert is changed after it)")
        self.declare_parameter("insert_force_factor", 1.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE, read_only=False,
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=5.0, step=0.0)],
            description="set at run time: the insert fractures at the next communication step and the cutting "
                        "force becomes this multiple of the intact insert's, [0, 5] (ros2 param set "
                        "<ns>/cutting_process insert_force_factor 1.3); 1: intact"))
        self.ground_truth = bool(self.get_parameter("ground_truth").value)
        self.fracture_origin = "scenario"
        self.model = TurningProcess(force, r_WP, fracture=faults[0] if faults else None, source=src)
        self.turn_in = (0.0, 0.0, 0.0)  # d (m), f (m/rev), omega_S (rad/s) of tick k-1: at rest
        self.add_on_set_parameters_callback(self._on_set_turning)
        self.add_input("spindle/joint_states", JointState, check_kinematics)
        self.add_input("nc/cut", Vector3Stamped, check_cut)
        self.pub_wrench = TopicPublisher(self, TURNING_BY_NAME["process/wrench"])
        self.pub_load = TopicPublisher(self, TURNING_BY_NAME["process/load"])
        if self.ground_truth:
            self.pub_events = self.create_publisher(DiagnosticArray, EVENTS_TOPIC, LOCKSTEP_QOS)

    def _on_set_turning(self, params: list) -> SetParametersResult:
        """``inject_fault`` on the lathe: an insert fracture (replaces a scheduled one)."""
        for p in params:
            t_next = self.ticks * self.comm_ns / NS
            if p.name == "insert_force_factor":
                if p.value == 1.0:
                    return SetParametersResult(successful=False, reason="insert_force_factor: 1 is the intact "
                                               "insert; give the fractured insert's factor in [0, 5]")
                p = _as_mapping({"type": "insert_fracture", "t": t_next, "force_factor": float(p.value)})
            if p.name != "inject_fault" or not p.value:
                continue
            try:
                fault = parse_live_fault(str(p.value), node_source(self), 1, t_next, kinds=("insert_fracture",))
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            if self.model.fault_active:
                return SetParametersResult(successful=False, reason="the insert has fractured already")
            self.model.fracture = fault
            self.fracture_origin = "live"
            self.get_logger().info(f"fault injected: insert fracture x {fault.force_factor:g} at {fault.t:.6f} s")
        return SetParametersResult(successful=True)

    def _tick_turning(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        from mc_sim_process.faults import fracture_status

        if inputs is not None:
            cut, sp = inputs["nc/cut"], inputs["spindle/joint_states"]
            self.turn_in = (cut.values[0], cut.values[1], sp.velocity[1])
        active = self.model.fault_active
        if inputs is None or self.passthrough:
            F_t, T_C = self.model.F_t, self.model.T_C
        else:
            F_t, T_C = self.model.evaluate(*self.turn_in, t_ns / NS)
        values = {"process.F_t": F_t, "process.T_C": T_C, "process.load_F_t": F_t, "process.load_T_C": T_C}
        self.pub_wrench.publish(t_ns, values)
        if self.ground_truth and self.model.fault_active and not active:
            self.pub_events.publish(pack_diagnostic_array(
                t_ns, [fracture_status(t_ns / NS, self.model.force_factor, self.fracture_origin)]))
        self.pub_load.publish(t_ns, values)

    def _schedule(self, fault: ToothBreakage) -> None:
        """Put a breakage into the tick whose process interval contains its step."""
        for k, entries in breakage_schedule((fault,), self.dt, self.substeps).items():
            self.breaks.setdefault(k, []).extend(entries)
            self.events.setdefault(k, []).append(fault)

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        """Validate and schedule ``inject_fault``; refuse anything else at run time."""
        for p in params:
            t_next = self.ticks * self.comm_ns / NS
            if p.name == "break_tooth":
                if p.value == 0:
                    continue
                p = _as_mapping({"type": "tooth_breakage", "t": t_next, "tooth": int(p.value)})
            if p.name != "inject_fault" or not p.value:
                continue
            try:
                fault = parse_live_fault(str(p.value), node_source(self), self.params.z, t_next)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self._schedule(fault)
            self.get_logger().info(f"fault injected: tooth {fault.tooth} breaks at {fault.t:.6f} s")
        return SetParametersResult(successful=True)

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        self._tick_model(t_ns, inputs)

    def _tick_milling(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        if inputs is not None:
            sp, fx = inputs["spindle/joint_states"], inputs["feed/x/joint_states"]
            self.kin = (sp.position[1], sp.velocity[1], fx.position[1], fx.velocity[1])
        k = t_ns // self.comm_ns
        if self.passthrough:
            first = mean = self.model.out
        else:
            first, mean = self.model.advance_tick(k, self.substeps, self.kin, self.comm_step, self.dt,
                                                  tuple(self.breaks.pop(k, ())))
        values = {f"process.{n}": float(first[i]) for i, n in enumerate(OUT_NAMES)}
        values.update({f"process.load_{n}": float(mean[i]) for i, n in enumerate(OUT_NAMES)})
        self.pub_wrench.publish(t_ns, values)
        if self.ground_truth:
            self._publish_truth(t_ns, k)
        self.pub_load.publish(t_ns, values)

    def _publish_truth(self, t_ns: int, k: int) -> None:
        h = getattr(self.model, "first_h", None)
        if h is None:
            h = self.model.h
        fc = cutting_forces(self.params, h, self.model.p)
        truth = {f"truth.h_{i + 1}": float(v) for i, v in enumerate(h)}
        truth.update({f"truth.F_c_{i + 1}": float(v) for i, v in enumerate(fc)})
        self.pub_teeth.publish(t_ns, truth)
        statuses: list[Status] = [runout_status(self.params.radii)] if k == 0 else []
        statuses += [breakage_status(f, self.dt) for f in self.events.pop(k, ())]
        if statuses:
            self.pub_events.publish(pack_diagnostic_array(t_ns, statuses))


def _as_mapping(item: dict[str, Any]) -> Any:
    """A scalar live-fault parameter as the ``inject_fault`` mapping it stands for."""
    from rclpy.parameter import Parameter

    return Parameter("inject_fault", value=yaml.safe_dump(item, default_flow_style=True).strip())


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_process cutting_process --ros-args --params-file ...``"""
    return spin_node(CuttingProcessNode, args)


if __name__ == "__main__":
    sys.exit(main())
