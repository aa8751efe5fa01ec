"""``spindle_drive`` node: the spindle drive model behind ROS topics, in lockstep.

Inputs (tick k-1): ``nc/setpoints`` (velocity[0] = motor speed set point, rad/s) and
``process/load`` (torque.z = spindle load torque, N·m). Outputs (tick k, state at t_k):
``spindle/current``, ``spindle/voltage``, ``spindle/joint_states`` (published last; it is
the topic sim_clock watches). Parameters: ``model`` and ``main_drive.*`` (Table A-2 names,
units and ranges in each parameter's description), ``dt``, ``comm_step``, and the current
sensor of ``spindle/current`` vector.x: ``sensor.*`` (low-pass, noise, ADC; all 0 =
noise-free, the default) and ``sensor_seed``, applied once per tick.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from mc_sim_core.cdr import DoublesView, JointStateView
from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import TOPIC_BY_NAME, LockstepParticipant, TopicPublisher, declare, declare_schema, \
    node_source, read_schema, spin_node
from mc_sim_core.topics import state_signals
from mc_sim_drives import dc_spindle_drive as sd
from mc_sim_drives.measurement import CurrentSensorParams, make_sensor

MODELS = ("dc_flux_weakening",)


def check_wrench(msg: DoublesView) -> str | None:
    """Refuse a load (force x, y, z, torque x, y, z) that is not finite."""
    return None if all(math.isfinite(v) for v in msg.values) else f"non-finite load {msg.values}"


def declare_sensor(node: LockstepParticipant, prefix: str, channel: str) -> Any:
    """Declare ``<prefix>.*`` (CurrentSensorParams) and ``sensor_seed``; the sensor of
    ``channel`` fed once per tick, or None if noise-free."""
    declare_schema(node, CurrentSensorParams, prefix)
    if not node.has_parameter("sensor_seed"):
        declare(node, "sensor_seed", 0, "run seed of the current-sensor noise (channel c uses seed + c), >= 0")
    seed = node.get_parameter("sensor_seed").value
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(node_source(node), "sensor_seed", f"expected a whole number >= 0, got {seed!r}")
    params = read_schema(node, CurrentSensorParams, prefix)
    return make_sensor(params, 1.0 / node.comm_step, seed, channel, source=node_source(node), key=prefix)


class SpindleDriveNode(LockstepParticipant):
    """Thin adapter: messages -> :class:`DcSpindleDrive` inputs -> messages."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "spindle_drive"), **kwargs)
        declare(self, "model", "dc_flux_weakening", f"spindle drive model, one of: {', '.join(MODELS)}")
        model = self.get_parameter("model").value
        if model not in MODELS:
            raise ConfigError(node_source(self), "model", f"unknown spindle drive model {model!r}; allowed: {', '.join(MODELS)}")
        declare_schema(self, sd.DcSpindleDriveParams, "main_drive")
        self.params = read_schema(self, sd.DcSpindleDriveParams, "main_drive")
        sd.check_step(self.params, self.dt, node_source(self), "dt")
        self.model = sd.DcSpindleDrive(self.params, self.dt)
        self.model.advance(0, 0.0, 0.0)  # load the compiled kernel now, not in the first tick
        self.w_max = self.params.n_max * 2 * math.pi / 60  # rad/s, motor
        self.sensor = declare_sensor(self, "sensor", "spindle.I_A")
        self.add_input("nc/setpoints", JointState, self.check_setpoint)
        self.add_input("process/load", WrenchStamped, check_wrench)
        self.pubs = [TopicPublisher(self, TOPIC_BY_NAME[n]) for n in
                     ("spindle/current", "spindle/voltage", "spindle/joint_states")]

    def check_setpoint(self, msg: JointStateView) -> str | None:
        """Refuse a motor speed set point that is missing, not finite or beyond n_max."""
        if not msg.velocity:
            return "no velocity[0] (motor speed set point)"
        w = msg.velocity[0]
        if not math.isfinite(w) or abs(w) > self.w_max:
            return f"motor speed set point {w!r} rad/s outside [-{self.w_max:.4g}, {self.w_max:.4g}] (n_max)"
        return None

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        if inputs is not None and not self.passthrough:
            self.model.advance(self.substeps, inputs["nc/setpoints"].velocity[0],
                               inputs["process/load"].values[5])
        values = state_signals("spindle", sd.STATE_NAMES, self.model.state, self.params)
        if self.sensor is not None:
            values["spindle.I_A"] = self.sensor.measure(values["spindle.I_A"])
        for pub in self.pubs:
            pub.publish(t_ns, values)


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_drives spindle_drive --ros-args --params-file ...``"""
    return spin_node(SpindleDriveNode, args)


if __name__ == "__main__":
    sys.exit(main())
