"""``tool_diagnosis`` node: a fault detector on the machine's measured signals.

Runs any detector that implements :class:`mc_sim_diag.detector.Detector`: parameter
``detector_class`` (``module:Class`` on the Python path, or ``path/to/file.py:Class``), or, when
that is empty, the built-in ``detector_kind``: ``tooth_breakage``
(:class:`mc_sim_diag.breakage.BreakageDetector`, milling, the default), ``insert_fracture``
(:class:`mc_sim_diag.fracture.FractureDetector`, turning) or ``revolution_step`` (the baseline,
:class:`mc_sim_diag.baseline.RevolutionStepDetector`). It subscribes only to the topics of the
channels the detector asks for (:data:`mc_sim_diag.detector.CHANNELS`: currents, encoder, NC
set points; never forces or ground truth), joins the samples of one stamp and feeds them to
the detector (the same code as offline). Publishes ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, one status per monitored tool: OK / WARN / ERROR with
key-values; a feed-drive detector with per-axis ``statuses``: one status per axis,
``mc_sim/axis/<a>``) on every change and once per ``status_period`` s of sim time, and
``diagnosis/events`` (diagnostic_msgs/DiagnosticStatus) once per detection. Parameters:
``detector_class``, ``detector_kind``, ``z`` and ``gear_ratio`` (for detectors that need them:
required, no default), ``tool_name``, ``status_period``, ``detector.*`` (the detector's
settings, from its ``params_class``).
"""

from __future__ import annotations

import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from mc_sim_core.cdr import parse_doubles, parse_joint_state
from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import LOCKSTEP_QOS, NS, declare, declare_schema, exit_at_end, node_source, number, \
    pin_use_sim_time, read_schema, set_stamp, spin_node, with_sim_time
from mc_sim_diag.detector import BUILTIN, CHANNELS, MachineInfo, load_detector_class, undeclared_channel

LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}
VECTOR = {"vector.x": 0, "vector.y": 1, "vector.z": 2}


class ToolDiagnosisNode(Node):
    """Thin adapter: measured-signal messages -> detector samples -> diagnostics."""

    def __init__(self, **kwargs: Any) -> None:
        overrides = with_sim_time(kwargs)
        super().__init__(kwargs.pop("node_name", "tool_diagnosis"), parameter_overrides=overrides, **kwargs)
        pin_use_sim_time(self)
        declare(self, "detector_kind", "tooth_breakage", "built-in detector when `detector_class` is empty: "
                "tooth_breakage (milling), insert_fracture (turning), revolution_step (milling baseline), "
                "lost_motion, twin_asymmetry (five-axis feed drives; one status per axis) or their baselines "
                "lost_motion_threshold, twin_torque_threshold")
        declare(self, "detector_class", "", "detector class, module:Class (importable) or path/to/file.py:Class, "
                "implementing mc_sim_diag.detector.Detector; empty: detector_kind")
        self.kind = self.get_parameter("detector_kind").value
        spec = self.get_parameter("detector_class").value
        if spec:
            cls = load_detector_class(str(spec), node_source(self), "detector_class")
        elif self.kind in BUILTIN:
            cls = load_detector_class(BUILTIN[self.kind], node_source(self), "detector_kind")
        else:
            raise ConfigError(node_source(self), "detector_kind",
                              f"unknown detector {self.kind!r}; allowed: {', '.join(BUILTIN)} (or set `detector_class` "
                              "to module:Class)")
        self.detector_class = cls
        need = set(cls.machine_data)
        z = ratio = None
        if "z" in need:
            # tool and machine data: no default, a wrong guess would mis-time every tooth period
            declare(self, "z", None, "number of teeth of the monitored cutter, [1, 64] (required)")
        if "gear_ratio" in need:
            declare(self, "gear_ratio", None, "main motor speed / spindle speed (i_B i_G), (0, 100] (required)")
        declare(self, "tool_name", cls.tool_kind, "name of the monitored tool in the diagnostic status")
        declare(self, "status_period", 0.1, "sim-time period of the /diagnostics heartbeat [s], (0, 10]")
        if cls.params_class is not None:
            declare_schema(self, cls.params_class, "detector")
        if "z" in need:
            _require(self, "z", "the tooth count of the monitored cutter (e.g. -p z:=6, or the params file of "
                     "`mc-sim ros-params --diagnosis`)")
            zv = number(self, "z", ge=1, le=64)
            if not zv.is_integer():
                raise ConfigError(node_source(self), "z", f"expected a whole number of teeth in [1, 64], got {zv:g}")
            z = int(zv)
        if "gear_ratio" in need:
            _require(self, "gear_ratio", "main motor speed / spindle speed i_B i_G of the machine (e.g. -p "
                     "gear_ratio:=1.5, or the params file of `mc-sim ros-params --diagnosis`)")
            ratio = number(self, "gear_ratio", gt=0.0, le=100.0)
        params = read_schema(self, cls.params_class, "detector") if cls.params_class is not None else None
        self.detector = cls.create(params, MachineInfo(z=z, gear_ratio=ratio))
        channels = [c for c in dict.fromkeys((*self.detector.requires, *self.detector.optional))]
        self.n_parts = len(channels)
        by_topic: dict[str, list[str]] = {}
        for c in channels:
            by_topic.setdefault(CHANNELS[c].topic, []).append(c)
        self._common({topic: self._subscriber(topic, names) for topic, names in by_topic.items()})

    def _subscriber(self, topic: str, names: list[str]) -> tuple[type, Any]:
        """(message type, raw callback) of ``topic`` that adds the channels ``names`` to the sample."""
        paths = [CHANNELS[c].path for c in names]
        if all(p in VECTOR for p in paths):
            idx = [VECTOR[p] for p in paths]

            def on_vector(data: bytes) -> None:
                v = parse_doubles(data, 3)
                self._add(v.stamp_ns, {c: v.values[i] for c, i in zip(names, idx)})

            return Vector3Stamped, on_vector
        fields = []
        for p in paths:
            name, _, rest = p.partition("[")
            fields.append((name, int(rest.rstrip("]"))))

        def on_joints(data: bytes) -> None:
            j = parse_joint_state(data)
            self._add(j.stamp_ns, {c: getattr(j, f)[i] for c, (f, i) in zip(names, fields)})

        return JointState, on_joints

    def _common(self, subs: dict[str, tuple[type, Any]]) -> None:
        """State and publishers of both detectors; raw subscriptions ``{topic: (type, callback)}``."""
        self.tool = str(self.get_parameter("tool_name").value)
        self.period_ns = int(number(self, "status_period", gt=0.0, le=10.0, unit="s") * NS)
        self._parts: dict[int, dict[str, float]] = {}
        self._next_status = 0
        self._last_level = None
        self.detections = 0
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", LOCKSTEP_QOS)
        self.pub_event = self.create_publisher(DiagnosticStatus, "diagnosis/events", LOCKSTEP_QOS)
        for topic, (cls, cb) in subs.items():
            self.create_subscription(cls, topic, cb, LOCKSTEP_QOS, raw=True)
        self._processed_ns = -1  # newest sample given to the detector
        self._end_ns: int | None = None  # the run's last tick, once sim_clock has finished
        exit_at_end(self, self._on_finished)
        if getattr(self, "done", None) is not None:
            # inputs that never complete the last sample must not keep the node alive
            from rclpy.clock import Clock as WallClock, ClockType

            steady = WallClock(clock_type=ClockType.STEADY_TIME)
            self._end_timer = self.create_timer(1.0, self._end_check, clock=steady)
            self._end_wait = 0

    def _on_finished(self, t_end_ns: int) -> None:
        """sim_clock has finished: exit once every sample up to its last tick is processed."""
        self._end_ns = t_end_ns
        if self._processed_ns >= t_end_ns:
            self.done.set_result(True)

    def _end_check(self) -> None:
        if self._end_ns is not None and not self.done.done():
            self._end_wait += 1
            if self._end_wait >= 10:
                self.get_logger().warning(f"run finished at t = {self._end_ns / NS:.6f} s, last complete sample "
                                          f"at {self._processed_ns / NS:.6f} s; exiting")
                self.done.set_result(True)

    def _add(self, t_ns: int, values: dict[str, float]) -> None:
        part = self._parts.setdefault(t_ns, {})
        part.update(values)
        if len(part) < self.n_parts:
            return
        del self._parts[t_ns]
        for old in [s for s in self._parts if s < t_ns]:
            del self._parts[old]  # an incomplete older sample can no longer complete in order
        try:
            event = self.detector.update(t_ns / NS, part)
        except KeyError as exc:
            spec = self.get_parameter("detector_class").value or self.kind
            err = undeclared_channel(exc, self.detector, part, t_ns / NS, spec,
                                     f"in node {self.get_fully_qualified_name()}")
            if err is None:
                raise
            raise err from None
        if event is not None:
            self.detections += 1
            self.pub_event.publish(self._status(t_ns))
        self._publish_status(t_ns)
        self._processed_ns = t_ns
        if self._end_ns is not None and t_ns >= self._end_ns and not self.done.done():
            self.done.set_result(True)

    # --- diagnostics --------------------------------------------------------------------
    def _status(self, t_ns: int) -> DiagnosticStatus:
        st = self.detector.status
        msg = DiagnosticStatus(level=LEVELS[st.level], name=f"mc_sim/tool/{self.tool}", message=st.message,
                               hardware_id=self.get_namespace().strip("/") or "machine")
        msg.values = [KeyValue(key=k, value=v) for k, v in st.key_values()]
        return msg

    def _axis_statuses(self) -> list[DiagnosticStatus]:
        """One status per monitored axis (``mc_sim/axis/<a>``) of a detector with ``statuses``."""
        hw = self.get_namespace().strip("/") or "machine"
        out = []
        for axis, st in self.detector.statuses.items():
            msg = DiagnosticStatus(level=LEVELS[st.level], name=f"mc_sim/axis/{axis}", message=st.message,
                                   hardware_id=hw)
            msg.values = [KeyValue(key=k, value=v) for k, v in st.key_values()]
            out.append(msg)
        return out

    def _publish_status(self, t_ns: int) -> None:
        per_axis = hasattr(self.detector, "statuses")
        level = (tuple(st.level for st in self.detector.statuses.values()) if per_axis
                 else self.detector.status.level)
        if level == self._last_level and t_ns < self._next_status:
            return
        self._last_level = level
        self._next_status = t_ns + self.period_ns
        arr = DiagnosticArray()
        set_stamp(arr, t_ns)
        arr.status = self._axis_statuses() if per_axis else [self._status(t_ns)]
        self.pub_diag.publish(arr)


def _require(node: Node, name: str, what: str) -> None:
    """ConfigError naming node and parameter unless ``name`` was given (it has no default)."""
    if node.get_parameter(name).value is None:
        raise ConfigError(node_source(node), name, f"missing: {what}; there is no default")


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_diag tool_diagnosis --ros-args -p z:=6``"""
    return spin_node(ToolDiagnosisNode, args)


if __name__ == "__main__":
    sys.exit(main())
