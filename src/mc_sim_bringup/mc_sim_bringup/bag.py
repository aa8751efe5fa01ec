"""rosbag2 output of the direct engine, written with rosbags (no ROS install needed).

Messages are standard common_interfaces types, encoded to CDR by the same
:class:`~mc_sim_core.topics.TopicEncoder` the nodes publish with, stamped with sim time
(header stamp = bag timestamp = k * period). The bag is written chunk by chunk, so a run
that stops early (blow-up, Ctrl-C) still leaves a complete, readable bag of what ran.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mc_sim_core.cdr import Status, pack_diagnostic_array
from mc_sim_core.errors import ConfigError
from mc_sim_core.topics import EVENTS_TOPIC, EVENTS_TYPE, TOPICS, Topic, TopicEncoder

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # MCAP message record: opcode, length, channel, sequence, log/publish time


def fast_write(writer: Writer) -> Callable[[Any, int, bytes], None]:
    """``write(connection, t_ns, data)`` for an open rosbags Writer, with rosbags' own
    record layout but a fraction of its per-message Python work.

    rosbags' ``Writer.write`` checks the connection against a list of dataclasses and packs
    each message record field by field (about 40 us per message here, most of the
    recorder's time). For the MCAP storage of rosbags 0.11 this appends the identical
    message record to the pending chunk in one ``struct`` call and keeps the same
    statistics, so the file is byte for byte the one ``Writer.write`` makes
    (``test_fast_write_is_byte_identical``); any other storage or version falls back to
    ``Writer.write``.
    """
    st = writer.storage
    chunk_attrs = ("chunk", "close_chunk", "channel_stats", "message_start_time", "message_end_time")
    if type(st).__name__ != "McapWriter" or not all(hasattr(st, a) for a in chunk_attrs) \
            or writer.compression_mode != writer.compression_mode.__class__.NONE:
        return writer.write
    counts, pack, limit = writer.counts, _MESSAGE_HEAD.pack, 2**20

    def write(connection: Any, t_ns: int, data: bytes) -> None:
        cid = connection.id
        ch = st.chunk
        if t_ns < ch.message_start_time:
            ch.message_start_time = t_ns
        if t_ns > ch.message_end_time:
            ch.message_end_time = t_ns
        if t_ns < st.message_start_time:
            st.message_start_time = t_ns
        if t_ns > st.message_end_time:
            st.message_end_time = t_ns
        st.channel_stats[cid] += 1
        bio = ch.bio
        ch.msgs[cid].append((t_ns, bio.tell()))
        bio.write(pack(0x05, 22 + len(data), cid, 0, t_ns, t_ns))
        bio.write(data)
        counts[cid] += 1
        if t_ns < writer.min_timestamp:
            writer.min_timestamp = t_ns
        if t_ns > writer.max_timestamp:
            writer.max_timestamp = t_ns
        if bio.tell() > limit:
            st.close_chunk()

    return write
_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


class BagSink:
    """A rosbag2 bag receiving sampled signals.

    Args:
        path: bag directory; must not exist unless ``overwrite``.
        storage: ``mcap`` or ``sqlite3``.
        namespace: machine namespace, topics are ``/<namespace>/<topic>``.
        metadata: custom metadata (string key/values) stored in metadata.yaml.
        overwrite: remove an existing bag at ``path`` first.
        topics: the per-sample topics (default: the MC5 table); ground-truth topics such
            as :func:`~mc_sim_core.topics.teeth_topic` are added here.
        events: also create the ``process/events`` topic (:meth:`write_events`).
    """

    def __init__(self, path: str | Path, storage: str, namespace: str, metadata: Mapping[str, str],
                 *, overwrite: bool = False, topics: Sequence[Topic] = TOPICS, events: bool = False) -> None:
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise ConfigError(str(self.path), "output.bag",
                                  "bag directory exists already; choose another --out or pass --overwrite")
            if not (self.path / "metadata.yaml").exists() and any(self.path.iterdir()):
                raise ConfigError(str(self.path), "output.bag",
                                  "exists and is not a rosbag2 directory; refusing to delete it")
            shutil.rmtree(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(self.path, version=9, storage_plugin=_PLUGINS[storage])
        self.writer.open()
        for key, value in metadata.items():
            self.writer.set_custom_data(key, value)
        ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
        self.connections = [
            (self.writer.add_connection(f"{ns}/{tp.name}", tp.msgtype, typestore=TYPESTORE), TopicEncoder(tp))
            for tp in topics
        ]
        self.events = (self.writer.add_connection(f"{ns}/{EVENTS_TOPIC}", EVENTS_TYPE, typestore=TYPESTORE)
                       if events else None)
        self._write = fast_write(self.writer)
        self.count = 0

    def write(self, stamps_ns: np.ndarray, signals: Mapping[str, np.ndarray]) -> None:
        """Write samples ``i`` of every topic; ``signals[name][i]`` belongs to ``stamps_ns[i]``."""
        names = sorted({f.signal for _, enc in self.connections for f in enc.topic.fields if f.signal})
        columns = {name: signals[name].tolist() for name in names}
        for i, ns in enumerate(stamps_ns.tolist()):
            values = {name: col[i] for name, col in columns.items()}
            for conn, encoder in self.connections:
                self._write(conn, ns, encoder.encode(ns, values))
                self.count += 1

    def write_events(self, t_ns: int, statuses: Sequence[Status]) -> None:
        """One ``process/events`` message (ground-truth fault events) stamped ``t_ns``."""
        if self.events is not None and statuses:
            self.writer.write(self.events, int(t_ns), pack_diagnostic_array(int(t_ns), statuses))
            self.count += 1

    def close(self) -> None:
        """Finish the bag (writes metadata.yaml); safe to call twice."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
