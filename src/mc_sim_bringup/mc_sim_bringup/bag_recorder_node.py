"""``bag_recorder`` node: records the simulation topics into a rosbag2 bag (rosbags).

Subscribes raw (``raw=True``) and writes the serialized bytes as received, timestamped in
sim time (the header stamp; ``/clock`` by its own time). Nothing stamped before the first
``/clock`` is recorded (messages that overtake that first ``/clock`` on another topic are
held until it arrives, then written if stamped at or after it). The bag is closed (metadata written) on shutdown, Ctrl-C and node
destruction, so every message received up to then is in it. Parameters: ``bag`` (output
directory, must not exist), ``storage`` (mcap | sqlite3), ``topics`` (relative or absolute
names; empty: every topic of the topic table, the ground truth ``process/teeth`` and
``process/events``, and /clock), ``metadata`` (JSON object of
custom metadata strings, e.g. the scenario), ``poll_period`` (wall seconds between two
takes). Once every recorded topic has a publisher, the node creates a publisher on
``~/ready`` (std_msgs/Empty, never published): sim_clock (``wait_for``) starts only then,
so the first ticks are never missed.

The subscriptions are not served by the executor one message at a time: they belong to a
helper node, ``<name>_sink``, that no executor spins, and a wall-clock timer takes
everything queued in them every ``poll_period`` (reliable readers, history 10000 per
topic). A delivery then costs no executor wake-up and no Python callback in this process,
which matters because the recorder receives more messages per tick than any other node
(``benchmarks/bench_graph.py``). After every take the node publishes on ``~/progress``
(rosgraph_msgs/Clock) the sim time up to which every tick-rate topic is written; sim_clock
(``recorder``) keeps the lockstep within ``max_recorder_lag`` of it and finishes only once
the recorder has the last tick.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path
from typing import Any, Callable

from rclpy.node import Node
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mc_sim_core.errors import ConfigError
from mc_sim_core.ros import LOCKSTEP_QOS, NS, TOPIC_BY_NAME, declare, message_class, node_source, number, \
    raw_stamp_ns, share_clock, spin_node, with_sim_time
from mc_sim_core.topics import EVENTS_TOPIC, EVENTS_TYPE, TOPICS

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
#: topics published on events, not once per tick (name endings); all others count for progress
EVENT_TOPICS = (f"/{EVENTS_TOPIC}", "/diagnostics", "/diagnosis/events")
#: a message may run ahead of the newest /clock by at most this (it is published after its
#: tick's /clock); later stamps are stale history of an earlier run and are dropped
STALE_NS = 100_000_000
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
        src = node_source(self)
        declare(self, "bag", "", "output bag directory (must not exist)")
        declare(self, "storage", "mcap", "bag storage: mcap or sqlite3")
        declare(self, "topics", [""], "topics to record (empty: the whole topic table and /clock)")
        declare(self, "metadata", "{}", "custom metadata stored in the bag, a JSON object of strings")
        declare(self, "share_clock", True, "feed the node's sim-time clock from the recorded /clock subscription")
        declare(self, "flush_period", 0.1, "sim time between forced chunk writes to disk [s], [0, 10]; 0: only "
                "when a 1 MiB chunk is full. Bounds what a SIGKILL loses (mc-sim recover)")
        declare(self, "poll_period", 0.01, "wall-clock seconds between two takes of everything queued, (0, 1]")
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
        for name in wanted:
            if name == "/clock":
                topics.append(CLOCK)
                continue
            if name in EXTRA:
                topics.append((name, EXTRA[name]))
                continue
            rel = name.split("/", 2)[-1] if name.startswith("/") else name
            tp = TOPIC_BY_NAME.get(rel)
            msgtype = tp.msgtype if tp is not None else KNOWN.get(rel)
            if msgtype is None:
                raise ConfigError(src, "topics", f"{name!r} is not a topic of the topic table; known: "
                                  f"{', '.join(sorted([*TOPIC_BY_NAME, *KNOWN, *EXTRA]))}")
            topics.append((self.resolve_topic_name(name), msgtype))
        self.flush_ns = int(number(self, "flush_period", ge=0.0, le=10.0, unit="s") * NS)
        poll = number(self, "poll_period", gt=0.0, le=1.0, unit="s")
        self._flushed_ns = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer: Writer | None = Writer(self.path, version=9, storage_plugin=PLUGINS[storage])
        self.writer.open()
        for key, value in meta.items():
            self.writer.set_custom_data(str(key), str(value))
        from mc_sim_bringup.bag import fast_write
        # for `mc-sim recover` after a hard kill (metadata.yaml is only written at close)
        (self.path / RECOVERY_FILE).write_text(json.dumps({str(k): str(v) for k, v in meta.items()}))
        self._feed_clock = share_clock(self) if self.get_parameter("share_clock").value else None
        self.t0_ns: int | None = None  # time of the first /clock
        self._fast_write = None
        self._early: list[tuple[str, int, bytes]] = []
        self._last: dict[str, int] = {}
        self._clock_ns = 0
        self.counts: dict[str, int] = {}
        self._conns = {}
        self._subs: list[tuple[Any, str]] = []  # (subscription, topic), /clock not among them
        self._tick_topics = []
        self._held: list[tuple[str, int, bytes]] = []  # taken, stamped after the take's newest /clock
        # the subscriptions live on a node no executor spins: taken in batches (_take)
        self.sink = Node(f"{self.get_name()}_sink", context=self.context, namespace=self.get_namespace(),
                          use_global_arguments=False, enable_rosout=False, start_parameter_services=False)
        self._record_clock = False
        for topic, msgtype in topics:
            self._conns[topic] = self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            self.counts[topic] = 0
            if not topic.endswith(EVENT_TOPICS):
                self._tick_topics.append(topic)
            if topic == "/clock":
                self._record_clock = True
                continue
            sub = self.sink.create_subscription(message_class(msgtype), topic, _never, LOCKSTEP_QOS, raw=True)
            self._subs.append((sub, topic))
        # /clock is taken also when it is not recorded: the recorder's time and stale filter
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

    def _check_ready(self) -> None:
        if all(sub.get_publisher_count() >= 1 for sub in [self._clock_sub, *(sub for sub, _ in self._subs)]):
            from std_msgs.msg import Empty

            self._ready_pub = self.create_publisher(Empty, "~/ready", LOCKSTEP_QOS)
            self.ready = True
            self._ready_timer.cancel()

    def _take(self) -> None:
        """Take and write everything queued in the subscriptions, up to the newest /clock;
        messages stamped after it are held for the next take, so at the end of every take
        each topic is written up to the same tick (less what is still in flight) and a
        flushed chunk ends there too. Publish the progress."""
        if self.writer is None:
            return
        _drain(self._clock_sub, self._on_clock)
        limit = self._clock_ns
        held, self._held = self._held, []
        for topic, t_ns, data in held:
            self._on_msg(topic, data, limit, t_ns)
        for sub, topic in self._subs:
            _drain(sub, lambda data, t=topic: self._on_msg(t, data, limit))
        if self.flush_ns and self._clock_ns - self._flushed_ns >= self.flush_ns:
            self._flushed_ns = self._clock_ns
            flush_storage(self.writer)
        last = self._last
        progress = min((last.get(t, -1) for t in self._tick_topics), default=-1)
        if progress > self.progress_ns:
            self.progress_ns = progress
            msg = self._progress_msg
            msg.clock.sec, msg.clock.nanosec = progress // NS, progress % NS
            self._progress_pub.publish(msg)

    def _on_clock(self, data: bytes) -> None:
        sec, nsec = struct.unpack_from("<iI", data, 4)
        t_ns = sec * NS + nsec
        if self._feed_clock is not None:
            self._feed_clock(t_ns)
        if self.t0_ns is None:
            self.t0_ns = self._clock_ns = t_ns
            if self._record_clock:
                self._write("/clock", t_ns, data)
            early, self._early = self._early, []
            for topic, ts, msg in early:
                if t_ns <= ts <= t_ns + STALE_NS:
                    self._write(topic, ts, msg)
            return
        if self._clock_ns < t_ns <= self._clock_ns + STALE_NS:
            self._clock_ns = t_ns
            if self._record_clock:
                self._write("/clock", t_ns, data)

    def _on_msg(self, topic: str, data: bytes, limit: int, t_ns: int | None = None) -> None:
        """Write a message of ``topic`` if stamped in [first /clock, ``limit``]; hold it if
        stamped after ``limit`` (at most STALE_NS after the newest /clock: later is stale)."""
        if t_ns is None:
            t_ns = raw_stamp_ns(data)
        if self.t0_ns is None:
            self._early.append((topic, t_ns, bytes(data)))
        elif t_ns > self._clock_ns + STALE_NS or t_ns < self.t0_ns:
            return  # history of an earlier run
        elif t_ns > limit:
            self._held.append((topic, t_ns, bytes(data)))
        else:
            self._write(topic, t_ns, data)

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Write if newer than the topic's last message (drops stale history of earlier runs)."""
        if self.writer is not None and t_ns > self._last.get(topic, -1):
            self._last[topic] = t_ns
            self._fast_write(self._conns[topic], t_ns, bytes(data))
            self.counts[topic] += 1

    def close(self) -> None:
        """Take what is still queued, then finish the bag (metadata.yaml); safe to call twice."""
        if self.writer is not None:
            try:
                self._take()
            except Exception:  # noqa: BLE001 - the context may be shut down already: keep what we have
                pass
            for topic, t_ns, data in self._held:  # ahead of the last /clock that came
                self._write(topic, t_ns, data)
            self._held = []
            self.writer.close()
            self.writer = None
            (self.path / RECOVERY_FILE).unlink(missing_ok=True)

    def destroy_node(self) -> None:
        self.close()
        self.sink.destroy_node()
        super().destroy_node()


def _drain(sub: Any, handler: Callable[[bytes], None]) -> None:
    """Call ``handler`` with every message queued in raw subscription ``sub``, oldest first."""
    with sub.handle:
        take = sub.handle.take_message
        cls = sub.msg_type
        while (got := take(cls, True)) is not None:
            handler(got[0])


def _never(_msg: bytes) -> None:  # pragma: no cover - the sink node is never spun
    raise AssertionError("bag_recorder: sink subscriptions are taken, not spun")


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_bringup bag_recorder --ros-args -p bag:=runs/x``"""
    return spin_node(BagRecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
