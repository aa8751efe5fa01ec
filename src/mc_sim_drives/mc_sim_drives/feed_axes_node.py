"""``feed_axes`` node: the configured feed axes behind ROS topics, in lockstep.

The MC5 has one axis, ``x``. Per axis ``a``: parameters ``feed_a.*`` (PMSM feed drive,
Table A-2 names), inputs (tick k-1) ``nc/setpoints`` (joint ``a``: position = x_set m,
velocity = v_set m/s; the set point ramps x_set + v_set (t - t_{k-1}) over the tick) and
``process/load`` (force.x loads the x axis; other axes carry no process force), outputs
(tick k) ``feed/a/current`` and ``feed/a/joint_states`` (published last, watched by
sim_clock).
"""

from __future__ import annotations

import math
import sys
from typing import Any

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from mc_sim_core.cdr import JointStateView
from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import LockstepParticipant, TopicPublisher, declare, declare_schema, node_source, \
    read_schema, spin_node
from mc_sim_core.topics import axis_topics, state_signals
from mc_sim_drives import pmsm_feed_drive as fd
from mc_sim_drives.spindle_drive_node import check_wrench, declare_sensor

MODELS = ("pmsm_ballscrew",)
AXES = ("x", "y", "z")


class FeedAxesNode(LockstepParticipant):
    """Thin adapter: messages -> one :class:`PmsmFeedDrive` per axis -> messages."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "feed_axes"), **kwargs)
        declare(self, "axes", ["x"], f"feed axes hosted by this node, a subset of {list(AXES)}")
        declare(self, "model", "pmsm_ballscrew", f"feed drive model of every axis, one of: {', '.join(MODELS)}")
        axes = self.get_parameter("axes").value
        if not isinstance(axes, (list, tuple)) or not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
            raise ConfigError(node_source(self), "axes", f"expected distinct axis names from {list(AXES)}, got {axes!r}")
        model = self.get_parameter("model").value
        if model not in MODELS:
            raise ConfigError(node_source(self), "model", f"unknown feed drive model {model!r}; allowed: {', '.join(MODELS)}")
        self.axes: list[tuple[str, Any, Any, list[TopicPublisher]]] = []
        self.sensors: dict[str, Any] = {}
        for a in axes:
            declare_schema(self, fd.PmsmFeedDriveParams, f"feed_{a}")
            params = read_schema(self, fd.PmsmFeedDriveParams, f"feed_{a}")
            fd.check_step(params, self.dt, node_source(self), "dt")
            pubs = [TopicPublisher(self, tp) for tp in axis_topics(a)]  # current, then joint_states
            model = fd.PmsmFeedDrive(params, self.dt)
            model.advance_ramp(0, 0.0, 0.0, 0.0)  # load the compiled kernel now, not in the first tick
            self.axes.append((a, params, model, pubs))
            self.sensors[a] = declare_sensor(self, f"sensor_{a}", f"feed_{a}.I_MF")
        self.add_input("nc/setpoints", JointState, self.check_setpoint)
        self.add_input("process/load", WrenchStamped, check_wrench)

    def check_setpoint(self, msg: JointStateView) -> str | None:
        """Refuse set points missing an axis, not finite, or faster than the axis can go."""
        for a, params, _, _ in self.axes:
            if a not in msg.name:
                return f"no set point for axis '{a}'"
            i = list(msg.name).index(a)
            if i >= len(msg.position) or i >= len(msg.velocity):
                return f"axis '{a}' lacks position/velocity"
            x, v = msg.position[i], msg.velocity[i]
            v_max = params.n_N / 60 * params.h_s / params.i_BF
            if not (math.isfinite(x) and math.isfinite(v)) or abs(v) > v_max:
                return f"axis '{a}': set point x = {x!r} m, v = {v!r} m/s (allowed |v| <= {v_max:.4g} m/s)"
        return None

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        for a, params, model, pubs in self.axes:
            if inputs is not None and not self.passthrough:
                sp = inputs["nc/setpoints"]
                i = list(sp.name).index(a)
                x0, v = sp.position[i], sp.velocity[i]
                load = inputs["process/load"].values[0] if a == "x" else 0.0
                model.advance_ramp(self.substeps, x0 - v * self.dt, v, load)
            values = state_signals(f"feed_{a}", fd.STATE_NAMES, model.state, params)
            sensor = self.sensors[a]
            if sensor is not None:
                values[f"feed_{a}.I_MF"] = sensor.measure(values[f"feed_{a}.I_MF"])
            for pub in pubs:
                pub.publish(t_ns, values)


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_drives feed_axes --ros-args --params-file ...``"""
    return spin_node(FeedAxesNode, args)


if __name__ == "__main__":
    sys.exit(main())
