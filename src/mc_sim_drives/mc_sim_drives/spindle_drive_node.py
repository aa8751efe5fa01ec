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
from dataclasses import dataclass
from typing import Any, Callable

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from mc_sim_core.cdr import DoublesView, JointStateView
from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import TOPIC_BY_NAME, LockstepParticipant, TopicPublisher, declare, declare_schema, \
    node_source, read_schema, spin_node
from mc_sim_core.topics import PWM_DC_SPINDLE_TOPICS, Topic, state_signals
from mc_sim_drives import dc_spindle_drive
from mc_sim_drives import pwm_dc_spindle_drive
from mc_sim_drives.measurement import CurrentSensorParams, make_sensor


@dataclass(frozen=True)
class SpindleModel:
    """One spindle drive model as the node sees it: parameters, wrapper, topics, limits."""

    module: Any  # the model module (STATE_NAMES, check_step)
    prefix: str  # parameter prefix (the machine file's section)
    params: type
    wrapper: type  # class with advance(n, omega_motor_set rad/s, load N·m) and .state
    topics: tuple[Topic, ...]  # published in this order; spindle/joint_states last (watched)
    current: str  # the measured current signal
    derived: bool  # the model has DERIVED signals (mc_sim_core.topics)
    w_max: Callable[[Any], float]  # largest motor speed set point, rad/s


def _by_name(names: tuple[str, ...], topics: tuple[Topic, ...]) -> tuple[Topic, ...]:
    return tuple(next(t for t in topics if t.name == n) for n in names)


_ORDER = ("spindle/current", "spindle/voltage", "spindle/joint_states")
MODEL_TABLE: dict[str, SpindleModel] = {
    "dc_flux_weakening": SpindleModel(dc_spindle_drive, "main_drive", dc_spindle_drive.DcSpindleDriveParams, dc_spindle_drive.DcSpindleDrive,
                                      _by_name(_ORDER, tuple(TOPIC_BY_NAME.values())), "spindle.I_A", True,
                                      lambda p: p.n_max * 2 * math.pi / 60),
    # paper B: the +-u_max (10 V) analogue velocity command V_C = K_tach omega_1,set
    "pwm_dc": SpindleModel(pwm_dc_spindle_drive, "spindle_drive", pwm_dc_spindle_drive.PwmDcSpindleDriveParams, pwm_dc_spindle_drive.PwmDcSpindleDrive,
                           _by_name(_ORDER, PWM_DC_SPINDLE_TOPICS), "spindle.I_S", False,
                           lambda p: p.u_max / p.K_tach),
}
MODELS = tuple(MODEL_TABLE)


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
    """Thin adapter: messages -> spindle drive model inputs (MODEL_TABLE) -> messages."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "spindle_drive"), **kwargs)
        declare(self, "model", "dc_flux_weakening", f"spindle drive model, one of: {', '.join(MODELS)} "
                "(parameters main_drive.* or spindle_drive.*)")
        model = self.get_parameter("model").value
        if model not in MODELS:
            raise ConfigError(node_source(self), "model", f"unknown spindle drive model {model!r}; allowed: {', '.join(MODELS)}")
        self.spec = m = MODEL_TABLE[model]
        declare_schema(self, m.params, m.prefix)
        self.params = read_schema(self, m.params, m.prefix)
        m.module.check_step(self.params, self.dt, node_source(self), "dt")
        self.model = m.wrapper(self.params, self.dt)
        self.model.advance(0, 0.0, 0.0)  # load the compiled kernel now, not in the first tick
        self.w_max = m.w_max(self.params)  # rad/s, motor
        self.sensor = declare_sensor(self, "sensor", m.current)
        self.add_input("nc/setpoints", JointState, self.check_setpoint)
        self.add_input("process/load", WrenchStamped, check_wrench)
        self.pubs = [TopicPublisher(self, tp) for tp in m.topics]

    def check_setpoint(self, msg: JointStateView) -> str | None:
        """Refuse a motor speed set point that is missing, not finite or beyond n_max."""
        if not msg.velocity:
            return "no velocity[0] (motor speed set point)"
        w = msg.velocity[0]
        if not math.isfinite(w) or abs(w) > self.w_max:
            return f"motor speed set point {w!r} rad/s outside [-{self.w_max:.4g}, {self.w_max:.4g}] (drive limit)"
        return None

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        if inputs is not None and not self.passthrough:
            self.model.advance(self.substeps, inputs["nc/setpoints"].velocity[0],
                               inputs["process/load"].values[5])
        m = self.spec
        values = state_signals("spindle", m.module.STATE_NAMES, self.model.state, self.params, m.derived)
        if self.sensor is not None:
            values[m.current] = self.sensor.measure(values[m.current])
        for pub in self.pubs:
            pub.publish(t_ns, values)


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_drives spindle_drive --ros-args --params-file ...``"""
    return spin_node(SpindleDriveNode, args)


if __name__ == "__main__":
    sys.exit(main())
