"""``tool_diagnosis`` node: the tool-breakage detector on the machine's measured signals.

Subscribes only to what a real control knows: ``spindle/current`` (I_A), ``feed/x/current``
(I_MF), ``spindle/joint_states`` (spindle angle and speed from the encoder) and
``nc/setpoints``; never to forces or ground truth. Samples of one stamp are joined and fed
to :class:`mc_sim_diag.breakage.BreakageDetector` (the same code as offline ``detect``).
Publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, one status per monitored tool:
OK / WARN / ERROR with key-values) on every change and once per ``status_period`` s of sim
time, and ``diagnosis/events`` (diagnostic_msgs/DiagnosticStatus) once per detection.
Parameters: ``detector_kind`` (``tooth_breakage``: the milling detector above; or
``insert_fracture``: :class:`mc_sim_diag.fracture.FractureDetector` for the lathe, on
``spindle/current`` (I_S), ``spindle/joint_states`` (spindle speed), ``nc/setpoints`` and
``nc/cut``), ``z`` and ``gear_ratio`` (tooth_breakage: required, no default), ``tool_name``, ``status_period``, ``detector.*``.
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
from mc_sim_diag.breakage import BreakageDetector, BreakageDetectorParams

LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}
INPUTS = ("spindle/current", "feed/x/current", "spindle/joint_states", "nc/setpoints")


class ToolDiagnosisNode(Node):
    """Thin adapter: measured-signal messages -> detector samples -> diagnostics."""

    def __init__(self, **kwargs: Any) -> None:
        overrides = with_sim_time(kwargs)
        super().__init__(kwargs.pop("node_name", "tool_diagnosis"), parameter_overrides=overrides, **kwargs)
        pin_use_sim_time(self)
        declare(self, "detector_kind", "tooth_breakage", "tooth_breakage (milling) or insert_fracture (turning)")
        self.kind = self.get_parameter("detector_kind").value
        if self.kind not in ("tooth_breakage", "insert_fracture"):
            raise ConfigError(node_source(self), "detector_kind",
                              f"unknown detector {self.kind!r}; allowed: tooth_breakage, insert_fracture")
        if self.kind == "insert_fracture":
            self._init_fracture()
            return
        # tool and machine data: no default, a wrong guess would mis-time every tooth period
        declare(self, "z", None, "number of teeth of the monitored cutter, [1, 64] (required)")
        declare(self, "gear_ratio", None, "main motor speed / spindle speed (i_B i_G), (0, 100] (required)")
        declare(self, "tool_name", "cutter", "name of the monitored tool in the diagnostic status")
        declare(self, "status_period", 0.1, "sim-time period of the /diagnostics heartbeat [s], (0, 10]")
        declare_schema(self, BreakageDetectorParams, "detector")
        _require(self, "z", "the tooth count of the monitored cutter (e.g. -p z:=6, or the params file of "
                 "`mc-sim ros-params --diagnosis`)")
        _require(self, "gear_ratio", "main motor speed / spindle speed i_B i_G of the machine (e.g. -p "
                 "gear_ratio:=1.5, or the params file of `mc-sim ros-params --diagnosis`)")
        z = number(self, "z", ge=1, le=64)
        if not z.is_integer():
            raise ConfigError(node_source(self), "z", f"expected a whole number of teeth in [1, 64], got {z:g}")
        self.detector = BreakageDetector(read_schema(self, BreakageDetectorParams, "detector"), int(z),
                                         number(self, "gear_ratio", gt=0.0, le=100.0))
        self.n_parts = 6
        self._common({"spindle/current": (Vector3Stamped, self._on_current_sp),
                      "feed/x/current": (Vector3Stamped, self._on_current_x),
                      "spindle/joint_states": (JointState, self._on_spindle),
                      "nc/setpoints": (JointState, self._on_setpoints)})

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

    def _init_fracture(self) -> None:
        """The lathe: insert fracture from the spindle motor current (turning, no teeth)."""
        from mc_sim_diag.fracture import FractureDetector, FractureDetectorParams

        declare(self, "tool_name", "insert", "name of the monitored tool in the diagnostic status")
        declare(self, "status_period", 0.1, "sim-time period of the /diagnostics heartbeat [s], (0, 10]")
        declare_schema(self, FractureDetectorParams, "detector")
        self.detector = FractureDetector(read_schema(self, FractureDetectorParams, "detector"))
        self.n_parts = 5
        self._common({"spindle/current": (Vector3Stamped, self._on_current_is),
                      "spindle/joint_states": (JointState, self._on_spindle_lathe),
                      "nc/setpoints": (JointState, self._on_setpoints_lathe),
                      "nc/cut": (Vector3Stamped, self._on_cut)})

    def _on_current_is(self, data: bytes) -> None:
        v = parse_doubles(data, 3)
        self._add(v.stamp_ns, {"spindle.I_S": v.values[0]})

    def _on_spindle_lathe(self, data: bytes) -> None:
        j = parse_joint_state(data)
        self._add(j.stamp_ns, {"spindle.omega_S": j.velocity[1]})

    def _on_setpoints_lathe(self, data: bytes) -> None:
        j = parse_joint_state(data)
        self._add(j.stamp_ns, {"nc.omega_M_set": j.velocity[0]})

    def _on_cut(self, data: bytes) -> None:
        v = parse_doubles(data, 3)
        self._add(v.stamp_ns, {"nc.d": v.values[0], "nc.f": v.values[1]})

    # --- message -> sample parts ---------------------------------------------------------
    def _on_current_sp(self, data: bytes) -> None:
        v = parse_doubles(data, 3)
        self._add(v.stamp_ns, {"spindle.I_A": v.values[0]})

    def _on_current_x(self, data: bytes) -> None:
        v = parse_doubles(data, 3)
        self._add(v.stamp_ns, {"feed_x.I_MF": v.values[0]})

    def _on_spindle(self, data: bytes) -> None:
        j = parse_joint_state(data)
        self._add(j.stamp_ns, {"spindle.phi_SH": j.position[1], "spindle.omega_SH": j.velocity[1]})

    def _on_setpoints(self, data: bytes) -> None:
        j = parse_joint_state(data)
        self._add(j.stamp_ns, {"nc.omega_M_set": j.velocity[0], "nc.v_set": j.velocity[1]})

    def _add(self, t_ns: int, values: dict[str, float]) -> None:
        part = self._parts.setdefault(t_ns, {})
        part.update(values)
        if len(part) < self.n_parts:
            return
        del self._parts[t_ns]
        for old in [s for s in self._parts if s < t_ns]:
            del self._parts[old]  # an incomplete older sample can no longer complete in order
        event = self.detector.update(t_ns / NS, part)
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

    def _publish_status(self, t_ns: int) -> None:
        level = self.detector.status.level
        if level == self._last_level and t_ns < self._next_status:
            return
        self._last_level = level
        self._next_status = t_ns + self.period_ns
        arr = DiagnosticArray()
        set_stamp(arr, t_ns)
        arr.status = [self._status(t_ns)]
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
