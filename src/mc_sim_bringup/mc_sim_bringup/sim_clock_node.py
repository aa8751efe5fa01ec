"""``sim_clock`` node: the one owner of simulated time.

Publishes ``/clock`` (rosgraph_msgs/Clock) in lockstep: tick k+1 only after every
participant has published its tick-k output on its watched topic (``participants``: one
topic per participant, relative names resolve in this node's namespace). Modes: as fast
as possible (``real_time_factor`` 0) or paced to a target real-time factor. Services
(std_srvs/Trigger): ``~/start`` (when ``autostart`` is false), ``~/pause``, ``~/resume``.
The run ends after the tick at ``end_time``; if a participant has not answered within
``timeout`` wall seconds the node stops with an error naming it (exit code 4). A tick that
has not completed after ``resend_period`` wall seconds is published again (the lockstep
readers are best effort, see :data:`mc_sim_core.ros.LOCKSTEP_READER_QOS`): the
participants answer it with their last outputs, so a lost message costs time, never a tick.

With ``recorder`` set (the bag recorder's ``~/progress`` topic), the clock never runs more
than ``max_recorder_lag`` of sim time ahead of what the recorder has written (the writers'
histories hold 10 s, so a slow recorder slows the run down instead of losing messages),
and the run is finished only once the recorder has written the last tick: a supervisor may
stop every node as soon as sim_clock is done. At the end (or when it gives up) the node
publishes the last tick's time once on ``~/finished`` (rosgraph_msgs/Clock, reliable,
transient-local): every other node with ``exit_at_end`` (the default) exits on it by
itself, the recorder once it has closed the bag.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import CLOCK_QOS, LOCKSTEP_QOS, NS, declare, known_topics, message_class, node_source, number, \
    pin_use_sim_time, raw_stamp_ns, reader_qos, spin_node

EXIT_TIMEOUT = 4


class SimClockNode(Node):
    """Lockstep clock. ``done`` completes at the end (``exit_code`` 0) or on a timeout."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "sim_clock"), **kwargs)
        pin_use_sim_time(self)
        src = node_source(self)
        declare(self, "comm_step", 1.0e-3, "communication step: sim time between two /clock ticks [s], (0, 0.1]")
        declare(self, "end_time", 1.0, "simulated time of the last tick [s], [0, 1e6]")
        declare(self, "participants", ["spindle/joint_states"], "watched topics, one per lockstep participant: "
                "each publishes it last in every tick")
        declare(self, "timeout", 10.0, "wall-clock seconds to wait for a participant before giving up, (0, 3600]")
        declare(self, "real_time_factor", 0.0, "0: as fast as possible; > 0: pace sim time to this multiple of "
                "wall time, [0, 1000]", read_only=False)
        declare(self, "autostart", True, "start ticking as soon as every participant is up (else wait for ~/start)")
        declare(self, "wait_for", [""], "further topics that must have a publisher before tick 0 "
                "(e.g. bag_recorder/ready)")
        declare(self, "resend_period", 0.05, "wall-clock seconds after which an incomplete tick's /clock is "
                "published again, (0, 3600]")
        declare(self, "lockstep_qos", "best_effort", "reliability of the watch on the participants' outputs: "
                "best_effort or reliable")
        declare(self, "recorder", "", "progress topic of a bag recorder to keep up with (rosgraph_msgs/Clock, "
                "e.g. bag_recorder/progress); empty: none")
        declare(self, "max_recorder_lag", 1.0, "sim seconds the clock may run ahead of the recorder's progress, "
                "(0, 5] (the writers keep 10 s)")
        declare(self, "startup_timeout", 120.0, "wall-clock seconds to wait for every participant to come up "
                "(a publisher on its watched topic), (0, 3600]")
        self.comm_ns = int(round(number(self, "comm_step", gt=0.0, le=0.1, unit="s") * NS))
        self.end_ns = int(round(number(self, "end_time", ge=0.0, le=1e6, unit="s") * NS))
        self.timeout = number(self, "timeout", gt=0.0, le=3600.0, unit="s")
        self.startup_timeout = number(self, "startup_timeout", gt=0.0, le=3600.0, unit="s")
        self.rtf = number(self, "real_time_factor", ge=0.0, le=1000.0)
        self.resend_period = number(self, "resend_period", gt=0.0, le=3600.0, unit="s")
        self.max_lag_ns = int(round(number(self, "max_recorder_lag", gt=0.0, le=5.0, unit="s") * NS))
        recorder = self.get_parameter("recorder").value
        if not isinstance(recorder, str):
            raise ConfigError(src, "recorder", f"expected a topic name, got {recorder!r}")
        watch_qos = reader_qos(self)
        parts = self.get_parameter("participants").value
        if not isinstance(parts, (list, tuple)) or not parts or not all(isinstance(p, str) and p for p in parts):
            raise ConfigError(src, "participants", f"expected a non-empty list of topic names, got {parts!r}")
        types = []
        table = known_topics()
        for p in parts:
            msgtype = table.get(p.strip("/").split("/", 1)[-1] if p.startswith("/") else p)
            if msgtype is None:
                raise ConfigError(src, "participants", f"{p!r} is not a topic of the topic table "
                                  f"({', '.join(sorted(table))})")
            types.append(message_class(msgtype))
        self.participants = [self.resolve_topic_name(p) for p in parts]
        self.wait_for = [self.resolve_topic_name(t) for t in self.get_parameter("wait_for").value if t]
        self.recorder = self.resolve_topic_name(recorder) if recorder else None
        self.recorder_ns = -1  # the recorder's progress: every tick-rate topic written up to here
        self._lag_wall: float | None = None  # since when the clock has waited for the recorder
        self.done = Future()
        self.exit_code = 0
        self.error: str | None = None
        self.t_ns = 0
        self.ticks = 0
        self.waiting: set[str] = set()
        self.running = False
        self.paused = False
        self._ready = False  # all outputs of the current tick are in
        self._tick_wall = 0.0
        self._sent_wall = 0.0
        self.resends = 0  # ticks published again (lost messages, or late matching at start)
        self._clock_msg = Clock()
        self._wall0 = 0.0
        self._sim0 = 0
        self.pub = self.create_publisher(Clock, "/clock", CLOCK_QOS)
        self._finished_pub = self.create_publisher(Clock, "~/finished", LOCKSTEP_QOS)
        for topic, cls in zip(self.participants, types):
            self.create_subscription(cls, topic, lambda data, t=topic: self._on_output(t, data), watch_qos,
                                     raw=True)
        if self.recorder is not None:
            self.wait_for.append(self.recorder)
            self.create_subscription(Clock, self.recorder, self._on_progress, 10)
        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/pause", self._srv_pause)
        self.create_service(Trigger, "~/resume", self._srv_resume)
        self.create_timer(min(0.05, self.resend_period / 2), self._watchdog)
        self._pace_timer = None  # created when pacing is asked for (a 1 ms timer costs CPU)
        self.wall_start = time.perf_counter()
        self._created = time.perf_counter()
        self._autostart = bool(self.get_parameter("autostart").value)
        self._startup_timer = self.create_timer(0.02, self._startup)
        self.add_on_set_parameters_callback(self._check_params)
        self.add_post_set_parameters_callback(self._params_set)

    def _finish(self, ok: bool) -> None:
        """End the run: announce it on ``~/finished`` (the other nodes exit on it), then done."""
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = self.t_ns // NS, self.t_ns % NS
        self._finished_pub.publish(msg)
        self.done.set_result(ok)

    def close(self) -> None:
        """Before the process exits: wait until every node has the end-of-run message."""
        from mc_sim_core.ros import flush_publishers

        flush_publishers(self, timeout_s=5.0)

    def _check_params(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a real_time_factor set at run time outside [0, 1000]."""
        for p in params:
            v = p.value
            if p.name != "real_time_factor":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                return SetParametersResult(successful=False,
                                           reason=f"real_time_factor: expected a number in [0, 1000], got {v!r}")
            if not 0.0 <= v <= 1000.0:
                return SetParametersResult(successful=False,
                                           reason=f"real_time_factor: {v!r} is outside the allowed range [0, 1000]")
        return SetParametersResult(successful=True)

    def _params_set(self, params: list[Parameter]) -> None:
        """A new real_time_factor paces from now on (the pacing restarts at the current tick)."""
        for p in params:
            if p.name == "real_time_factor":
                self.rtf = float(p.value)
                self._wall0, self._sim0 = time.perf_counter(), self.t_ns

    def _startup(self) -> None:
        """Start once every participant is up (kernels loaded: its watched publisher exists)."""
        if self.running or self.done.done():
            self._startup_timer.cancel()
            return
        missing = [t for t in self.participants + self.wait_for if self.count_publishers(t) < 1]
        if not missing:
            if self._autostart:
                self._startup_timer.cancel()
                self.start()
            return
        if time.perf_counter() - self._created > self.startup_timeout:
            self.error = (f"sim_clock: participant(s) not up within {self.startup_timeout:g} s: no publisher on "
                          f"{', '.join(missing)}; stopping")
            self.get_logger().error(self.error)
            self.exit_code = EXIT_TIMEOUT
            self._finish(False)

    # --- control ---------------------------------------------------------------------
    def start(self) -> None:
        """Publish tick 0 (idempotent)."""
        if self.running or self.done.done():
            return
        self.running = True
        self.wall_start = time.perf_counter()
        self._wall0, self._sim0 = self.wall_start, 0
        self._publish(0)

    def _srv_start(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        missing = [t for t in self.participants + self.wait_for if self.count_publishers(t) < 1]
        res.success = not self.running and not missing
        res.message = ("started" if res.success else "already running" if self.running
                       else f"participants not up: {', '.join(missing)}")
        if res.success:
            self.start()
        return res

    def _srv_pause(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success = self.running and not self.paused
        self.paused = True
        res.message = f"paused at t = {self.t_ns / NS:.6f} s"
        return res

    def _srv_resume(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success = self.paused
        self.paused = False
        self._wall0, self._sim0 = time.perf_counter(), self.t_ns
        self._tick_wall = self._sent_wall = time.perf_counter()
        res.message = f"resumed at t = {self.t_ns / NS:.6f} s"
        self._advance()
        return res

    # --- lockstep ----------------------------------------------------------------------
    def _publish(self, t_ns: int) -> None:
        self.t_ns = t_ns
        self.waiting = set(self.participants)
        self._ready = False
        self._tick_wall = self._sent_wall = time.perf_counter()
        msg = self._clock_msg
        msg.clock.sec, msg.clock.nanosec = t_ns // NS, t_ns % NS
        self.pub.publish(msg)
        self.ticks += 1

    def _on_output(self, topic: str, data: bytes) -> None:
        if raw_stamp_ns(data) != self.t_ns or topic not in self.waiting:
            return
        self.waiting.discard(topic)
        if not self.waiting:
            self._ready = True
            self._advance()

    def _on_progress(self, msg: Clock) -> None:
        t_ns = msg.clock.sec * NS + msg.clock.nanosec
        if t_ns <= self.recorder_ns:
            return
        self.recorder_ns = t_ns
        if self._lag_wall is not None:
            self._lag_wall = time.perf_counter()  # progress: the timeout counts from here
            self._advance()

    def _recorder_behind(self) -> bool:
        """Whether the next tick (at the end: finishing the run) must wait for the recorder."""
        if self.recorder is None:
            return False
        need = self.t_ns if self.t_ns >= self.end_ns else self.t_ns + self.comm_ns - self.max_lag_ns
        if self.recorder_ns >= need:
            self._lag_wall = None
            return False
        if self._lag_wall is None:
            self._lag_wall = time.perf_counter()
        return True

    def _advance(self) -> None:
        if not self._ready or self.paused or self.done.done():
            return
        nxt = self.t_ns + self.comm_ns
        if self._recorder_behind():
            return  # _on_progress goes on
        if self.t_ns >= self.end_ns:
            self.wall_s = time.perf_counter() - self.wall_start
            self.get_logger().info(f"finished: {self.ticks} ticks to t = {self.t_ns / NS:g} s in {self.wall_s:.3f} s "
                                   f"wall ({self.t_ns / NS / max(self.wall_s, 1e-9):.2f}x real time; "
                                   f"{self.resends} tick(s) sent again)")
            self._finish(True)
            return
        rtf = self.rtf
        if rtf > 0 and time.perf_counter() < self._wall0 + (nxt - self._sim0) / NS / rtf:
            if self._pace_timer is None:
                self._pace_timer = self.create_timer(0.001, self._pace)
            return  # _pace publishes it when due
        self._publish(nxt)

    def _pace(self) -> None:
        if self._ready:
            self._advance()

    def _watchdog(self) -> None:
        if not self.running or self.paused or self.done.done():
            return
        now = time.perf_counter()
        if self._lag_wall is not None and now - self._lag_wall > self.timeout:
            self.error = (f"sim_clock: the recorder ({self.recorder}) has written up to t = "
                          f"{max(self.recorder_ns, 0) / NS:.6f} s and made no progress within {self.timeout:g} s "
                          f"(clock at t = {self.t_ns / NS:.6f} s); stopping")
            self.get_logger().error(self.error)
            self.exit_code = EXIT_TIMEOUT
            self._finish(False)
            return
        if not self.waiting:
            return
        if now - self._sent_wall > self.resend_period and now - self._tick_wall <= self.timeout:
            self._sent_wall = now
            self.resends += 1
            self.pub.publish(self._clock_msg)  # the same tick again
            return
        if now - self._tick_wall > self.timeout:
            missing = ", ".join(sorted(self.waiting))
            self.error = (f"sim_clock: no output for t = {self.t_ns / NS:.6f} s from participant(s) {missing} "
                          f"within {self.timeout:g} s; stopping")
            self.get_logger().error(self.error)
            self.exit_code = EXIT_TIMEOUT
            self._finish(False)


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_bringup sim_clock --ros-args -p end_time:=1.7 ...``; exit 4 on timeout."""
    code = spin_node(SimClockNode, args)
    return code


if __name__ == "__main__":
    sys.exit(main())
