"""``bag_recorder`` node: records the simulation topics into a rosbag2 bag (rosbags).

Subscribes raw (``raw=True``) and writes the serialized bytes as received, timestamped in
sim time (the header stamp; ``/clock`` by its own time). Nothing stamped before the first
``/clock`` is recorded (messages that overtake that first ``/clock`` on another topic are
held until it arrives, then written if stamped at or after it). The bag is closed (metadata written) on shutdown, Ctrl-C and node
destruction, so every message received up to then is in it. Parameters: ``bag`` (output
directory, must not exist), ``storage`` (mcap | sqlite3), ``topics`` (relative or absolute
names; empty: every topic of the topic table, the ground truth ``process/teeth`` and
``process/events``, and /clock), ``metadata`` (JSON object of
custom metadata strings, e.g. the scenario). Once every recorded topic has a publisher,
the node creates a publisher on ``~/ready`` (std_msgs/Empty, never published): sim_clock
(``wait_for``) starts only then, so the first ticks are never missed.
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
        self._subs = []
        for topic, msgtype in topics:
            self._conns[topic] = self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            self.counts[topic] = 0
            cb = self._on_clock if topic == "/clock" else (lambda data, t=topic: self._on_msg(t, data))
            self._subs.append(self.create_subscription(message_class(msgtype), topic, cb, LOCKSTEP_QOS, raw=True))
        self._fast_write = fast_write(self.writer)
        # Ready = every recorded topic has a matched publisher; sim_clock waits for the
        # publisher of ~/ready (parameter wait_for) before tick 0, so nothing is missed.
        self.ready = False
        from rclpy.clock import Clock, ClockType

        # wall-clock timer: this node runs on sim time, which stands still until tick 0
        self._ready_timer = self.create_timer(0.02, self._check_ready, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _check_ready(self) -> None:
        if all(sub.get_publisher_count() >= 1 for sub in self._subs):
            from std_msgs.msg import Empty

            self._ready_pub = self.create_publisher(Empty, "~/ready", LOCKSTEP_QOS)
            self.ready = True
            self._ready_timer.cancel()

    def _on_clock(self, data: bytes) -> None:
        sec, nsec = struct.unpack_from("<iI", data, 4)
        t_ns = sec * NS + nsec
        if self._feed_clock is not None:
            self._feed_clock(t_ns)
        if self.t0_ns is None:
            self.t0_ns = t_ns
            self._write("/clock", t_ns, data)
            for topic, ts, early in self._early:
                if t_ns <= ts <= t_ns + STALE_NS:
                    self._write(topic, ts, early)
            self._early = []
            return
        if t_ns <= self._clock_ns + STALE_NS:
            self._write("/clock", t_ns, data)

    def _on_msg(self, topic: str, data: bytes) -> None:
        t_ns = raw_stamp_ns(data)
        if self.t0_ns is None:
            self._early.append((topic, t_ns, bytes(data)))
        elif self.t0_ns <= t_ns <= self._clock_ns + STALE_NS:
            self._write(topic, t_ns, data)

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Write if newer than the topic's last message (drops stale history of earlier runs)."""
        if self.writer is not None and t_ns > self._last.get(topic, -1):
            self._last[topic] = t_ns
            if topic == "/clock":
                self._clock_ns = t_ns
            self._fast_write(self._conns[topic], t_ns, bytes(data))
            self.counts[topic] += 1
            if topic == "/clock" and self.flush_ns and t_ns - self._flushed_ns >= self.flush_ns:
                self._flushed_ns = t_ns
                flush_storage(self.writer)

    def close(self) -> None:
        """Finish the bag (metadata.yaml); safe to call twice."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
            (self.path / RECOVERY_FILE).unlink(missing_ok=True)

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """``ros2 run mc_sim_bringup bag_recorder --ros-args -p bag:=runs/x``"""
    return spin_node(BagRecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
