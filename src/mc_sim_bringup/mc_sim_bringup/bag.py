"""rosbag2 output of the direct engine, written with rosbags (no ROS install needed).

Messages are standard common_interfaces types serialized as CDR, stamped with sim time
(header stamp = bag timestamp = k * period). The bag is written chunk by chunk, so a run
that stops early (blow-up, Ctrl-C) still leaves a complete, readable bag of what ran.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Mapping

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mc_sim_core.errors import ConfigError
from mc_sim_core.topics import TOPICS, Topic

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


def _stamp(ns: int):
    Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


class _Builder:
    """Builds one topic's messages from signal arrays."""

    def __init__(self, topic: Topic) -> None:
        self.topic = topic
        self.cls = TYPESTORE.types[topic.msgtype]

    def message(self, stamp_ns: int, values: Mapping[str, float]):
        ts = TYPESTORE.types
        header = ts["std_msgs/msg/Header"](stamp=_stamp(stamp_ns), frame_id=self.topic.frame_id)
        tp = self.topic
        if tp.msgtype == "sensor_msgs/msg/JointState":
            n = len(tp.names)
            arrs = {"position": np.full(n, np.nan), "velocity": np.zeros(n), "effort": np.zeros(n)}
            for f in tp.fields:
                name, idx = f.path[:-1].split("[")
                if f.signal:
                    arrs[name][int(idx)] = values[f.signal]
            return self.cls(header=header, name=list(tp.names), **arrs)
        vec = {f.path: (values[f.signal] if f.signal else 0.0) for f in tp.fields}
        V3 = ts["geometry_msgs/msg/Vector3"]
        if tp.msgtype == "geometry_msgs/msg/Vector3Stamped":
            return self.cls(header=header, vector=V3(x=vec["vector.x"], y=vec["vector.y"], z=vec["vector.z"]))
        if tp.msgtype == "geometry_msgs/msg/WrenchStamped":
            force = V3(x=vec["wrench.force.x"], y=vec["wrench.force.y"], z=vec["wrench.force.z"])
            torque = V3(x=vec["wrench.torque.x"], y=vec["wrench.torque.y"], z=vec["wrench.torque.z"])
            return self.cls(header=header, wrench=ts["geometry_msgs/msg/Wrench"](force=force, torque=torque))
        raise TypeError(f"no builder for {tp.msgtype}")


class BagSink:
    """A rosbag2 bag receiving sampled signals.

    Args:
        path: bag directory; must not exist unless ``overwrite``.
        storage: ``mcap`` or ``sqlite3``.
        namespace: machine namespace, topics are ``/<namespace>/<topic>``.
        metadata: custom metadata (string key/values) stored in metadata.yaml.
        overwrite: remove an existing bag at ``path`` first.
    """

    def __init__(self, path: str | Path, storage: str, namespace: str, metadata: Mapping[str, str],
                 *, overwrite: bool = False) -> None:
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
            (self.writer.add_connection(f"{ns}/{tp.name}", tp.msgtype, typestore=TYPESTORE), _Builder(tp))
            for tp in TOPICS
        ]
        self.count = 0

    def write(self, stamps_ns: np.ndarray, signals: Mapping[str, np.ndarray]) -> None:
        """Write samples ``i`` of every topic; ``signals[name][i]`` belongs to ``stamps_ns[i]``."""
        for i, ns in enumerate(stamps_ns):
            ns = int(ns)
            values = {k: float(v[i]) for k, v in signals.items()}
            for conn, builder in self.connections:
                msg = builder.message(ns, values)
                self.writer.write(conn, ns, TYPESTORE.serialize_cdr(msg, conn.msgtype))
                self.count += 1

    def close(self) -> None:
        """Finish the bag (writes metadata.yaml); safe to call twice."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
