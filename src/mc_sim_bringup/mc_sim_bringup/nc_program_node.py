"""``nc_program`` node: plays the scenario's NC set-point timeline in lockstep.

Publishes ``nc/setpoints`` (sensor_msgs/JointState, joints ``spindle_motor`` and ``x``) at
every tick: velocity[0] = main motor speed set point (rad/s, spindle set point times
``gear_ratio``), position[1] / velocity[1] = table x position / velocity set point (m, m/s).
Parameters: ``setpoints`` (YAML mapping, the scenario's ``setpoints`` section),
``gear_ratio`` (motor / spindle speed, i_B i_G), ``kind`` (``mc5``, or ``lathe``: joint
``spindle_motor`` only, plus ``nc/cut`` with the depth of cut and feed per revolution,
published before ``nc/setpoints``), ``dt``, ``comm_step``.
"""

from __future__ import annotations

import sys
from typing import Any

import yaml

from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import TOPIC_BY_NAME, LockstepParticipant, TopicPublisher, declare, node_source, \
    number, spin_node
from mc_sim_core.topics import NC_CUT_TOPIC, NC_LATHE_TOPIC

from mc_sim_bringup.scenario import parse_cut, parse_setpoints
from mc_sim_bringup.timeline import Timeline


class NcProgramNode(LockstepParticipant):
    """Set-point player: the timeline evaluated at each tick (no inputs)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "nc_program"), **kwargs)
        src = node_source(self)
        declare(self, "setpoints", "{}", "NC timeline as YAML: {spindle_speed: [{t: s, rpm: spindle rpm}, ...], "
                "feed_x: [{t: s, velocity: m/s}, ...]}")
        declare(self, "gear_ratio", 1.5, "motor speed / spindle speed (i_B i_G of the spindle drive) [-], (0, 100]")
        ratio = number(self, "gear_ratio", gt=0.0, le=100.0)
        try:
            data = yaml.safe_load(self.get_parameter("setpoints").value or "{}")
        except yaml.YAMLError as exc:
            raise ConfigError(src, "setpoints", f"not valid YAML: {exc}") from None
        declare(self, "kind", "mc5", "machine kind: mc5 (spindle + x set points) or lathe (spindle + nc/cut)")
        self.kind = self.get_parameter("kind").value
        if self.kind not in ("mc5", "lathe"):
            raise ConfigError(src, "kind", f"unknown machine kind {self.kind!r}; allowed: mc5, lathe")
        spindle, feed = parse_setpoints(data, src, "setpoints")
        self.timeline = Timeline(spindle, feed, (), parse_cut(data, src, "setpoints"))
        self.tables = self.timeline.tables(self.dt, ratio)
        if self.kind == "lathe":
            self.pub_cut = TopicPublisher(self, NC_CUT_TOPIC)
            self.pub = TopicPublisher(self, NC_LATHE_TOPIC)
        else:
            self.pub = TopicPublisher(self, TOPIC_BY_NAME["nc/setpoints"])

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        w, x, v = self.timeline.setpoint_at_step(self.tables, (t_ns // self.comm_ns) * self.substeps, self.dt)
        if self.kind == "lathe":
            d, f = self.timeline.cut_at((t_ns // self.comm_ns) * self.substeps * self.dt)
            self.pub_cut.publish(t_ns, {"nc.d": d, "nc.f": f})
        self.pub.publish(t_ns, {"nc.omega_M_set": w, "nc.x_set": x, "nc.v_set": v})


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_bringup nc_program --ros-args --params-file ...``"""
    return spin_node(NcProgramNode, args)


if __name__ == "__main__":
    sys.exit(main())
