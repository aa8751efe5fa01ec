"""rosbag2 output of the direct engine, written with rosbags (no ROS install needed).

Messages are standard common_interfaces types, encoded to CDR by the same
:class:`~mc_sim_core.topics.TopicEncoder` the nodes publish with, stamped with sim time
(header stamp = bag timestamp = k * period). The bag is written chunk by chunk, so a run
that stops early (blow-up, Ctrl-C) still leaves a complete, readable bag of what ran.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mc_sim_core.cdr import Status, pack_diagnostic_array
from mc_sim_core.errors import ConfigError
from mc_sim_core.topics import EVENTS_TOPIC, EVENTS_TYPE, TOPICS, Topic, TopicEncoder

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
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
        self.count = 0

    def write(self, stamps_ns: np.ndarray, signals: Mapping[str, np.ndarray]) -> None:
        """Write samples ``i`` of every topic; ``signals[name][i]`` belongs to ``stamps_ns[i]``."""
        names = sorted({f.signal for _, enc in self.connections for f in enc.topic.fields if f.signal})
        columns = {name: signals[name].tolist() for name in names}
        for i, ns in enumerate(stamps_ns.tolist()):
            values = {name: col[i] for name, col in columns.items()}
            for conn, encoder in self.connections:
                self.writer.write(conn, ns, encoder.encode(ns, values))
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
