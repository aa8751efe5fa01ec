"""``bag_recorder`` node: records the simulation topics into a rosbag2 bag (rosbags).

Subscribes raw (``raw=True``) and writes the serialized bytes as received, timestamped in
sim time (the header stamp; ``/clock`` by its own time). Parameters: ``bag`` (output
directory, must not exist), ``storage`` (mcap | sqlite3), ``topics`` (relative or absolute
names; empty: every topic of the topic table, the ground truth ``process/teeth`` and
``process/events``, and /clock), ``metadata`` (JSON object of custom metadata strings, e.g.
the scenario), ``comm_step`` (sim_clock's tick period), ``flush_period``, ``poll_period``
(wall seconds between two takes). Once every recorded topic has a publisher, the node
creates a publisher on ``~/ready`` (std_msgs/Empty, never published): sim_clock
(``wait_for``) starts only then, so the first ticks are never missed. Nothing stamped
before the first ``/clock`` is recorded.

The subscriptions are not served by the executor one message at a time: they belong to a
helper node, ``<name>_sink``, that no executor spins, and a wall-clock timer takes
everything queued in them every ``poll_period`` (reliable readers, history 10000 per
topic). A delivery then costs no executor wake-up and no Python callback in this process,
which matters because the recorder receives more messages per tick than any other node
(``benchmarks/bench_graph.py``).

Per-tick topics are written tick by tick up to the newest tick that every one of them has
reached (:class:`~mc_sim_bringup.tick_buffer.TickBuffer`), so the bag, every flushed chunk
and what a SIGKILL leaves end on one common tick; event topics are written as they come.
After every take the node publishes that tick on ``~/progress`` (rosgraph_msgs/Clock);
sim_clock (``recorder``) keeps the lockstep within ``max_recorder_lag`` of it and finishes
only once the recorder has the last tick. A per-tick topic whose stamps skip a tick (a lost
message) is logged at once with the topic and the missing ticks, the rest is still
recorded, the problems are stored in the bag's metadata and the node exits with
:data:`EXIT_INCOMPLETE`: a recording with a hole never passes for complete.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import LOCKSTEP_QOS, NS, declare, known_topics, exit_at_end, message_class, node_source, \
    number, pin_use_sim_time, raw_stamp_ns, share_clock, spin_node, with_sim_time
from mc_sim_core.topics import EVENTS_TOPIC, EVENTS_TYPE, TOPICS

from mc_sim_bringup.tick_buffer import EXIT_INCOMPLETE, TickBuffer, is_tick_topic

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
CLOCK = ("/clock", "rosgraph_msgs/msg/Clock")
#: stamped topics outside the topic table that the recorder knows
EXTRA = {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
#: relative topics outside the table: ground truth of the cutting process, diagnosis events
KNOWN = {"process/teeth": "sensor_msgs/msg/JointState", EVENTS_TOPIC: EVENTS_TYPE,
         "nc/cut": "geometry_msgs/msg/Vector3Stamped",
         "diagnosis/events": "diagnostic_msgs/msg/DiagnosticStatus"}
DEFAULT_TOPICS = [tp.name for tp in TOPICS] + ["process/teeth", EVENTS_TOPIC, "/clock"]
#: message types without a header: recorded at the newest /clock
UNSTAMPED = {"diagnostic_msgs/msg/DiagnosticStatus"}
#: custom metadata kept next to an open bag until it is closed (for ``mc-sim recover``)
RECOVERY_FILE = "mc_sim_recovery.json"


def flush_storage(writer: Writer) -> None:
    """Put everything written so far on disk: close rosbags' pending MCAP chunk (normally
    written when it reaches 1 MiB) and flush the file. Everything flushed survives a hard
    kill of the recorder (``mc-sim recover``). Storages without chunks are left alone."""
    st = getattr(writer, "storage", None)
    chunk = getattr(st, "chunk", None)
    if chunk is not None and hasattr(st, "close_chunk") and chunk.bio.tell():
        st.close_chunk()
        st.bio.flush()


class BagRecorderNode(Node):
    """Raw-bytes recorder; ``counts`` holds messages written per topic."""

    def __init__(self, **kwargs: Any) -> None:
        overrides = with_sim_time(kwargs)
        super().__init__(kwargs.pop("node_name", "bag_recorder"), parameter_overrides=overrides, **kwargs)
        pin_use_sim_time(self)
        src = node_source(self)
        declare(self, "bag", "", "output bag directory (must not exist)")
        declare(self, "storage", "mcap", "bag storage: mcap or sqlite3")
        declare(self, "topics", [""], "topics to record (empty: the whole topic table and /clock)")
        declare(self, "metadata", "{}", "custom metadata stored in the bag, a JSON object of strings")
        declare(self, "share_clock", True, "feed the node's sim-time clock from the recorded /clock subscription")
        declare(self, "flush_period", 0.1, "sim time between forced chunk writes to disk [s], [0, 10]; 0: only "
                "when a 1 MiB chunk is full. Bounds what a SIGKILL loses (mc-sim recover)")
        declare(self, "poll_period", 0.01, "wall-clock seconds between two takes of everything queued, (0, 1]")
        declare(self, "comm_step", 1.0e-3, "sim time between two /clock ticks [s] (sim_clock's comm_step), "
                "(0, 0.1]: a per-tick topic whose stamps skip a tick has a hole and fails the recording")
        path = self.get_parameter("bag").value
        if not path:
            raise ConfigError(src, "bag", "missing: the output bag directory")
        self.path = Path(path)
        if self.path.exists():
            raise ConfigError(src, "bag", f"{self.path} exists already; choose another directory")
        storage = self.get_parameter("storage").value
        if storage not in PLUGINS:
            raise ConfigError(src, "storage", f"unknown storage {storage!r}; allowed: mcap, sqlite3")
        try:
            meta = json.loads(self.get_parameter("metadata").value or "{}")
            assert isinstance(meta, dict)
        except (ValueError, AssertionError):
            raise ConfigError(src, "metadata", "expected a JSON object of strings") from None
        wanted = [t for t in self.get_parameter("topics").value if t] or DEFAULT_TOPICS
        topics = []
        table = known_topics()
        for name in wanted:
            if name == "/clock":
                topics.append(CLOCK)
                continue
            if name in EXTRA:
                topics.append((name, EXTRA[name]))
                continue
            rel = name.split("/", 2)[-1] if name.startswith("/") else name
            msgtype = table.get(rel, KNOWN.get(rel))
            if msgtype is None:
                raise ConfigError(src, "topics", f"{name!r} is not a topic of the topic table; known: "
                                  f"{', '.join(sorted({*table, *KNOWN, *EXTRA}))}")
            topics.append((self.resolve_topic_name(name), msgtype))
        self.flush_ns = int(number(self, "flush_period", ge=0.0, le=10.0, unit="s") * NS)
        poll = number(self, "poll_period", gt=0.0, le=1.0, unit="s")
        comm_ns = int(round(number(self, "comm_step", gt=0.0, le=0.1, unit="s") * NS))
        self._flushed_ns = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        from mc_sim_bringup.bag import JazzyWriter, offered_qos

        self.writer: Writer | None = JazzyWriter(self.path, version=9, storage_plugin=PLUGINS[storage])
        self.writer.open()
        for key, value in meta.items():
            self.writer.set_custom_data(str(key), str(value))
        from mc_sim_bringup.bag import fast_write
        # for `mc-sim recover` after a hard kill (metadata.yaml is only written at close)
        (self.path / RECOVERY_FILE).write_text(json.dumps({str(k): str(v) for k, v in meta.items()}))
        self._feed_clock = share_clock(self) if self.get_parameter("share_clock").value else None
        self._fast_write = None
        self._clock_ns = -1  # the newest /clock
        self.counts: dict[str, int] = {}
        self._conns = {}
        self._subs: list[tuple[Any, str]] = []  # (subscription, topic), /clock not among them
        self._event_topics: set[str] = set()
        self._stamped: set[str] = set()  # event topics with a header stamp
        self._early_events: list[tuple[str, int, bytes]] = []  # before the first /clock
        self.exit_code = 0
        self.error: str | None = None
        self._reported = 0  # problems of the buffer logged so far
        # the subscriptions live on a node no executor spins: taken in batches (_take)
        self.sink = Node(f"{self.get_name()}_sink", context=self.context, namespace=self.get_namespace(),
                          use_global_arguments=False, enable_rosout=False, start_parameter_services=False)
        tick_topics = ["/clock"]  # /clock paces the recording also when it is not recorded
        # the QoS every publisher of the graph (sim_clock's /clock included) offers, as a
        # player re-offers it; the connections exist before any publisher is matched
        qos = (offered_qos(LOCKSTEP_QOS),)
        for topic, msgtype in topics:
            self._conns[topic] = self.writer.add_connection(topic, msgtype, typestore=TYPESTORE,
                                                            offered_qos_profiles=qos)
            self.counts[topic] = 0
            if topic == "/clock":
                continue
            if is_tick_topic(topic):
                tick_topics.append(topic)
            else:
                self._event_topics.add(topic)
                if msgtype not in UNSTAMPED:
                    self._stamped.add(topic)
            sub = self.sink.create_subscription(message_class(msgtype), topic, _never, LOCKSTEP_QOS, raw=True)
            self._subs.append((sub, topic))
        self.buffer = TickBuffer(tick_topics, comm_ns)
        # /clock is taken also when it is not recorded: the recorder's time and tick grid
        self._clock_sub = self.sink.create_subscription(message_class(CLOCK[1]), "/clock", _never, LOCKSTEP_QOS,
                                                        raw=True)
        self._fast_write = fast_write(self.writer)
        from rclpy.clock import Clock, ClockType
        from rosgraph_msgs.msg import Clock as ClockMsg

        self.progress_ns = -1  # every tick-rate topic is written up to this stamp
        self._progress_msg = ClockMsg()
        self._progress_pub = self.create_publisher(ClockMsg, "~/progress", LOCKSTEP_QOS)
        # Ready = every recorded topic has a matched publisher; sim_clock waits for the
        # publisher of ~/ready (parameter wait_for) before tick 0, so nothing is missed.
        self.ready = False
        # wall-clock timers: this node runs on sim time, which stands still until tick 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._ready_timer = self.create_timer(0.02, self._check_ready, clock=steady)
        self._take_timer = self.create_timer(poll, self._take, clock=steady)
        declare(self, "end_timeout", 10.0, "with exit_at_end: wall seconds after the end of the run to wait for "
                "the publishers of event topics (the diagnosis node) to finish before closing, [0, 600]")
        self._end_timeout = number(self, "end_timeout", ge=0.0, le=600.0, unit="s")
        self._steady = steady
        self._end_since: float | None = None
        exit_at_end(self, self._on_finished)

    def _check_ready(self) -> None:
        if all(sub.get_publisher_count() >= 1 for sub in [self._clock_sub, *(sub for sub, _ in self._subs)]):
            from std_msgs.msg import Empty

            self._ready_pub = self.create_publisher(Empty, "~/ready", LOCKSTEP_QOS)
            self.ready = True
            self._ready_timer.cancel()

    def _take(self) -> None:
        """Take everything queued in the subscriptions, write what every per-tick topic has
        reached (tick by tick, :class:`~mc_sim_bringup.tick_buffer.TickBuffer`), report
        holes, flush every ``flush_period`` and publish the progress."""
        if self.writer is None:
            return
        buf = self.buffer
        for data in _drain(self._clock_sub):
            sec, nsec = struct.unpack_from("<iI", data, 4)
            t_ns = sec * NS + nsec
            if buf.t0_ns is None:
                buf.start(t_ns)
                self._events_from(t_ns)
            if t_ns > self._clock_ns:
                self._clock_ns = t_ns
                if self._feed_clock is not None:
                    self._feed_clock(t_ns)
            buf.add("/clock", t_ns, data)
        for sub, topic in self._subs:
            if topic in self._event_topics:
                for data in _drain(sub):
                    self._on_event(topic, data)
            else:
                add = buf.add
                for data in _drain(sub):
                    add(topic, raw_stamp_ns(data), data)
        write, conns, counts = self._fast_write, self._conns, self.counts
        for t_ns, topic, data in buf.release():
            if topic in conns:  # /clock is taken also when it is not recorded
                write(conns[topic], t_ns, data)
                counts[topic] += 1
        self._check_complete()
        progress = buf.horizon_ns
        if self.flush_ns and progress - self._flushed_ns >= self.flush_ns:
            self._flushed_ns = progress
            flush_storage(self.writer)
        if progress > self.progress_ns:
            self.progress_ns = progress
            msg = self._progress_msg
            msg.clock.sec, msg.clock.nanosec = progress // NS, progress % NS
            self._progress_pub.publish(msg)

    def _on_finished(self, t_end_ns: int) -> None:
        """sim_clock has finished: close once the event topics' publishers are gone (they
        exit after their last message) or ``end_timeout`` has passed; then exit."""
        import time

        if self._end_since is None:
            self._end_since = time.monotonic()
            self._end_timer = self.create_timer(0.05, self._end_check, clock=self._steady)

    def _end_check(self) -> None:
        import time

        if self.done.done():
            return
        left = [t for t in self._event_topics if self.sink.count_publishers(t)]
        if not left or time.monotonic() - self._end_since > self._end_timeout:
            if left:
                self.get_logger().warning(f"closing the bag {self._end_timeout:g} s after the end of the run; "
                                          f"still publishing: {', '.join(left)}")
            self._take()
            self.done.set_result(True)

    def _on_event(self, topic: str, data: bytes) -> None:
        """Write an event message at once (stamped by its header, else by the newest /clock)."""
        t0 = self.buffer.t0_ns
        t_ns = raw_stamp_ns(data) if topic in self._stamped else self._clock_ns
        if t0 is None:
            self._early_events.append((topic, t_ns, data))
        elif t_ns >= t0:
            self._fast_write(self._conns[topic], t_ns, data)
            self.counts[topic] += 1

    def _events_from(self, t0_ns: int) -> None:
        early, self._early_events = self._early_events, []
        for topic, t_ns, data in early:
            if t_ns >= t0_ns or topic not in self._stamped:
                self._fast_write(self._conns[topic], max(t_ns, t0_ns), data)
                self.counts[topic] += 1

    def _check_complete(self) -> None:
        """Log every new hole or off-grid message at once; the node then fails (exit_code)."""
        problems = self.buffer.problems()
        if len(problems) > self._reported:
            for line in problems[self._reported:]:
                topic = line.split(": ", 1)[0]
                who = ", ".join(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                                for i in self.sink.get_publishers_info_by_topic(topic))
                self.get_logger().error(f"the bag is incomplete: {line} (publishers of {topic}: {who or 'none'})")
            self._reported = len(problems)
            self.exit_code = EXIT_INCOMPLETE
            self.error = f"bag {self.path} is incomplete: " + "; ".join(problems)

    def close(self) -> None:
        """Take what is still queued, then finish the bag (metadata.yaml); safe to call twice.

        Every per-tick topic ends on the same tick: messages of later ticks that not every
        topic reached (a run stopped by Ctrl-C) are not written, and the log says how many.
        Holes found during the run are logged again and stored in the bag's custom metadata
        (``mc_sim.recording_problems``); :attr:`exit_code` is then EXIT_INCOMPLETE."""
        if self.writer is None:
            return
        try:
            self._take()
        except Exception:  # noqa: BLE001 - the context may be shut down already: keep what we have
            pass
        buf = self.buffer
        pending = buf.pending()
        if pending:
            newest = max(t for _, t in pending.values())
            n = buf.discard_pending()
            self.get_logger().warning(
                f"stopped with every per-tick topic written up to t = {max(buf.horizon_ns, 0) / NS:.6f} s; "
                f"{n} message(s) of later ticks (to t = {newest / NS:.6f} s) that not every topic reached "
                f"were not written")
        self._check_complete()
        problems = buf.problems()
        if problems:
            self.writer.set_custom_data("mc_sim.recording_problems", json.dumps(problems))
            self.get_logger().error(self.error or "")
        self.writer.close()
        self.writer = None
        (self.path / RECOVERY_FILE).unlink(missing_ok=True)

    def destroy_node(self) -> None:
        self.close()
        self.sink.destroy_node()
        super().destroy_node()


def _drain(sub: Any) -> list[bytes]:
    """Every message queued in raw subscription ``sub``, oldest first."""
    out = []
    with sub.handle:
        take = sub.handle.take_message
        cls = sub.msg_type
        while (got := take(cls, True)) is not None:
            out.append(got[0])
    return out


def _never(_msg: bytes) -> None:  # pragma: no cover - the sink node is never spun
    raise AssertionError("bag_recorder: sink subscriptions are taken, not spun")


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_bringup bag_recorder --ros-args -p bag:=runs/x``"""
    return spin_node(BagRecorderNode, args, defer_signals=True)


if __name__ == "__main__":
    sys.exit(main())
