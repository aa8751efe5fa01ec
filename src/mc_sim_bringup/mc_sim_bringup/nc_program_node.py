"""``nc_program`` node: plays the scenario's NC program in lockstep.

The ``program`` parameter picks it from :data:`PROGRAM_TABLE`: ``timeline`` (the MC5 and
the lathe: set-point steps and ramps) or ``cone_frustum`` (the five-axis machine of
paper C: the IK of the cone-frustum path at every tick, ``path.*`` parameters, joints x,
y, z, b, c with the secant rate to the next tick, see
:class:`mc_sim_process.five_axis_path.PathProgram`). With ``timeline`` it publishes ``nc/setpoints`` (sensor_msgs/JointState, joints ``spindle_motor`` and ``x``) at
every tick: velocity[0] = main motor speed set point (rad/s, spindle set point times
``gear_ratio``), position[1] / velocity[1] = table x position / velocity set point (m, m/s).
Parameters: ``timeline`` (the scenario's set points and faults as
:func:`mc_sim_process.timeline.to_parameter` writes them; the faults are the cutting
process's business), ``gear_ratio`` (motor / spindle speed, i_B i_G), ``kind`` (``mc5``, or ``lathe``: joint
``spindle_motor`` only, plus ``nc/cut`` with the depth of cut and feed per revolution,
published before ``nc/setpoints``), ``dt``, ``comm_step``.
"""

from __future__ import annotations

import sys
from typing import Any

from mc_sim_core.errors import ConfigError
from mc_sim_core.machines import DEFAULT_KIND, MACHINES, machine_kind
from mc_sim_core.ros import LockstepParticipant, TopicPublisher, declare, declare_schema, node_source, number, \
    spin_node
from mc_sim_core.topics import machine_topics

from mc_sim_process.timeline import from_parameter


#: program -> set-up method of the node
PROGRAM_TABLE: dict[str, str] = {"timeline": "_init_timeline", "cone_frustum": "_init_cone_frustum"}


class NcProgramNode(LockstepParticipant):
    """Set-point player: the NC program evaluated at each tick (no inputs)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "nc_program"), **kwargs)
        src = node_source(self)
        declare(self, "kind", DEFAULT_KIND, "machine kind (registered: " + ", ".join(MACHINES) + "): its topic "
                "table gives nc/setpoints' joints (mc5: spindle + x; lathe: spindle; five_axis: x, y, z, b, c) and "
                "whether nc/cut is published")
        self.kind = machine_kind(self.get_parameter("kind").value, src, "kind").name
        declare(self, "program", "timeline", "NC program: " + ", ".join(PROGRAM_TABLE))
        program = self.get_parameter("program").value
        if program not in PROGRAM_TABLE:
            raise ConfigError(src, "program", f"unknown NC program {program!r}; allowed: {', '.join(PROGRAM_TABLE)}")
        topics = {tp.name: tp for tp in machine_topics(self.kind)}
        # nc/cut (depth of cut and feed per revolution) before nc/setpoints, the watched topic
        self.pub_cut = TopicPublisher(self, topics["nc/cut"]) if "nc/cut" in topics else None
        self.pub = TopicPublisher(self, topics["nc/setpoints"])
        getattr(self, PROGRAM_TABLE[program])(src)

    def _init_timeline(self, src: str) -> None:
        declare(self, "timeline", "{}", "NC timeline as JSON/YAML: {setpoints: {spindle_speed: [{t: s, rpm: spindle "
                "rpm}, ...], feed_x: [{t: s, velocity: m/s}, ...], cut: [{t: s, depth: m, feed: m/rev}, ...]}, faults: "
                "[...]} (the scenario's keys; the graph writes it with mc_sim_process.timeline.to_parameter)")
        declare(self, "gear_ratio", 1.5, "motor speed / spindle speed (i_B i_G of the spindle drive) [-], (0, 100]")
        ratio = number(self, "gear_ratio", gt=0.0, le=100.0)
        self.timeline = from_parameter(self.get_parameter("timeline").value, src)
        self.tables = self.timeline.tables(self.dt, ratio)
        self.tick = self._tick_timeline

    def _init_cone_frustum(self, src: str) -> None:
        from dataclasses import fields

        from mc_sim_process.five_axis_path import FiveAxisParams, PathProgram

        declare_schema(self, FiveAxisParams, "path")
        mapping = {f.name: self.get_parameter(f"path.{f.name}").value for f in fields(FiveAxisParams)}
        params = FiveAxisParams.from_config({k: v for k, v in mapping.items() if v is not None}, src, "path")
        for key, want, what in (("path.T_ipo", self.comm_ns / 1e9, "comm_step"), ("path.dt_servo", self.dt, "dt")):
            got = params.T_ipo if key == "path.T_ipo" else params.dt_servo
            if abs(got - want) > 1e-12:
                raise ConfigError(src, key, f"{got!r} s: must equal {what} = {want!r} s (the set points are the "
                                  "ticks' linear hold)")
        self.program = PathProgram(params)
        self.tick = self._tick_path

    def _tick_timeline(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        w, x, v, d, f = self.timeline.setpoint_at_step(self.tables, (t_ns // self.comm_ns) * self.substeps, self.dt)
        if self.pub_cut is not None:
            self.pub_cut.publish(t_ns, {"nc.d": d, "nc.f": f})
        self.pub.publish(t_ns, {"nc.omega_M_set": w, "nc.x_set": x, "nc.v_set": v})

    def _tick_path(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        self.pub.publish(t_ns, self.program.values(t_ns // self.comm_ns))


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_bringup nc_program --ros-args --params-file ...``"""
    return spin_node(NcProgramNode, args)


if __name__ == "__main__":
    sys.exit(main())
