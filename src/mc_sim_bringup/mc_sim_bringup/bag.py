"""rosbag2 output of the engines and data sets (:class:`BagSink`, used by the one recording
loop), and the Jazzy-complete writer of the recorder, written with rosbags (no ROS install).

Messages are standard common_interfaces types, encoded to CDR by the same
:class:`~mc_sim_core.topics.TopicEncoder` the nodes publish with, stamped with sim time
(header stamp = bag timestamp = k * period). For MCAP the messages of a block of samples
are encoded and appended in bulk (numpy rows of fixed-layout CDR, :mod:`.mcap_bulk`; the
file is the one rosbags writes), with optional zstd or lz4 chunk compression. The bag is
written block by block, so a run that stops early (blow-up, Ctrl-C) still leaves a
complete, readable bag of what ran.
:class:`JazzyWriter` (also the recorder's and ``mc-sim recover``'s) adds what rosbag2 Jazzy
writes and rosbags leaves out: offered QoS and type hash per channel, ``ros_distro`` jazzy.
"""

from __future__ import annotations

import functools
import re
import shutil
import struct
import threading
from io import BytesIO, StringIO
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML as _RuamelYAML

from mc_sim_core.cdr import Status, pack_diagnostic_array, put_column
from mc_sim_core.errors import ConfigError
from mc_sim_core.topics import EVENTS_TOPIC, EVENTS_TYPE, TOPICS, Topic, TopicEncoder

from mc_sim_bringup.bag_yaml import MetadataYaml, PlugInsOnce
from mc_sim_bringup.mcap_bulk import HEAD, HEAD_SIZE, BulkMcap, check_compression, supports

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

#: the ``ros_distro`` rosbag2 Jazzy writes into metadata.yaml and the MCAP ``rosbag2`` record
ROS_DISTRO = "jazzy"
_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE: {sec: 9223372036, nsec: 854775807}


def _time(ns: int) -> QosTime:
    return QosTime(*divmod(int(ns), 1_000_000_000))


def offered_qos(profile: Any) -> Qos:
    """A rosbags :class:`Qos` of an rclpy QoSProfile (duck-typed, no rclpy import here), as
    the rmw reports a publisher's offered QoS: an unset (0) deadline, lifespan or lease is
    infinite and a system-default liveliness is automatic. rclpy's and rosbags' policy
    enums share their numbers (rmw's)."""
    def dur(d: Any) -> QosTime:
        ns = int(d.nanoseconds)
        return _time(_INFINITE_NS if ns in (0, _INFINITE_NS) or ns < 0 else ns)

    liveliness = int(profile.liveliness)
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)), deadline=dur(profile.deadline),
               lifespan=dur(profile.lifespan),
               liveliness=QosLiveliness(liveliness or QosLiveliness.AUTOMATIC.value),
               liveliness_lease_duration=dur(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


#: what every publisher of the node graph offers (mc_sim_core.ros.LOCKSTEP_QOS: reliable,
#: transient-local, keep-last 10000; ``offered_qos(LOCKSTEP_QOS)``, checked by the tests);
#: the offered QoS of every topic of the engines' bags, which stand for the graph's
LOCKSTEP_OFFERED = Qos(history=QosHistory.KEEP_LAST, depth=10000, reliability=QosReliability.RELIABLE,
                       durability=QosDurability.TRANSIENT_LOCAL, deadline=_time(_INFINITE_NS),
                       lifespan=_time(_INFINITE_NS), liveliness=QosLiveliness.AUTOMATIC,
                       liveliness_lease_duration=_time(_INFINITE_NS), avoid_ros_namespace_conventions=False)

_CLOSE_LOCK = threading.RLock()  # while rosbags' writer module has a name swapped (below)


class JazzyWriter(Writer):
    """A rosbags Writer (version 9) whose bag carries what rosbag2 Jazzy writes and rosbags
    0.11 leaves out: every MCAP channel has ``topic_type_hash`` (the RIHS01 type hash
    rosbags computes from the Jazzy typestore, equal to the hash the rmw reports for the
    rclpy types, see the tests) next to ``offered_qos_profiles``; ``ros_distro`` is
    ``jazzy`` in metadata.yaml, in the metadata stored in the bag and, for MCAP, as
    ``ROS_DISTRO`` of the ``rosbag2`` metadata record. Messages are written by rosbags
    unchanged (:func:`fast_write` applies). Pass ``offered_qos_profiles`` to
    :meth:`add_connection` (rosbag2 Jazzy: one profile per publisher)."""

    def open(self) -> None:
        from rosbags.rosbag2 import storage_mcap as sm

        with _CLOSE_LOCK:  # the MCAP header names rosbags' version: looked up once per process
            version = sm.version
            sm.version = _package_version
            try:
                super().open()
            finally:
                sm.version = version
        st = self.storage
        close = st.close
        if type(st).__name__ == "McapWriter":
            st.add_connection = lambda connection, qos: _mcap_add_connection(st, connection, qos)
            st.close = lambda version, metadata: _mcap_close(close, version, _distro(metadata))
        else:  # sqlite3: the schema table names the distro too
            def close_sqlite(version: int, metadata: str) -> None:
                st.cursor.execute("UPDATE schema SET ros_distro = ?", (ROS_DISTRO,))
                close(version, _distro(metadata))

            st.close = close_sqlite

    def add_connection(self, topic: str, msgtype: str, *, typestore: Any = None, msgdef: str | None = None,
                       rihs01: str | None = None, **kwargs: Any) -> Any:
        """rosbags' ``add_connection``; the message definition and RIHS01 hash of a type of
        :data:`TYPESTORE` are generated once per process, not once per bag."""
        if typestore is TYPESTORE and (msgdef is None or rihs01 is None):
            msgdef, rihs01 = _msgdef(msgtype)
        from rosbags.rosbag2 import writer as rw

        with _CLOSE_LOCK:  # rosbags dumps the QoS profiles with ruamel: once per distinct list
            rw.YAML = _QosYaml
            try:
                return super().add_connection(topic, msgtype, typestore=typestore, msgdef=msgdef, rihs01=rihs01,
                                              **kwargs)
            finally:
                rw.YAML = _RuamelYAML

    def close(self) -> None:
        """rosbags' ``close``; its two dumps of the bag metadata written by
        :class:`_JazzyMetadataYaml` (ruamel's text, without most of its cost, with
        ``ros_distro: jazzy``)."""
        from rosbags.rosbag2 import writer as rw

        with _CLOSE_LOCK:
            rw.YAML = _JazzyMetadataYaml
            try:
                super().close()
            finally:
                rw.YAML = _RuamelYAML


_MSGDEFS: dict[str, tuple[str, str]] = {}
_QOS_TEXT: dict[str, str] = {}


@functools.lru_cache(maxsize=None)
def _package_version(name: str) -> str:
    """``importlib.metadata.version`` (it scans the installed distributions on every call)."""
    from importlib.metadata import version

    return version(name)


class _QosYaml(PlugInsOnce):
    """ruamel's YAML whose ``dump`` of a value dumped before writes the same text again."""

    def dump(self, data: Any, stream: Any = None, **kwargs: Any) -> Any:
        key = repr(data)
        if key not in _QOS_TEXT:
            out = StringIO()
            super().dump(data, out, **kwargs)
            _QOS_TEXT[key] = out.getvalue()
        stream.write(_QOS_TEXT[key])


class _JazzyMetadataYaml(MetadataYaml):
    """:class:`~.bag_yaml.MetadataYaml` whose text has rosbag2 Jazzy's ``ros_distro``
    (:func:`_distro`), so that rosbags writes metadata.yaml as it stays."""

    def dump(self, data: Any, stream: Any = None, **kwargs: Any) -> Any:
        if stream is None:
            return super().dump(data, stream, **kwargs)
        out = StringIO()
        super().dump(data, out, **kwargs)
        stream.write(_distro(out.getvalue()))
        return None


def _msgdef(msgtype: str) -> tuple[str, str]:
    """(message definition, RIHS01 hash) of ``msgtype`` in :data:`TYPESTORE`, as rosbags'
    ``add_connection`` generates them."""
    if msgtype not in _MSGDEFS:
        _MSGDEFS[msgtype] = (TYPESTORE.generate_msgdef(msgtype, ros_version=2)[0], TYPESTORE.hash_rihs01(msgtype))
    return _MSGDEFS[msgtype]


def _distro(yaml_text: str) -> str:
    """rosbags' metadata YAML with ``ros_distro: jazzy`` instead of ``rosbags``."""
    return re.sub(r"^(\s*ros_distro: )rosbags$", rf"\g<1>{ROS_DISTRO}", yaml_text, flags=re.M)


def _mcap_add_connection(st: Any, connection: Any, offered_qos_profiles: str) -> None:
    """rosbags' McapWriter.add_connection with rosbag2 Jazzy's channel metadata."""
    from rosbags.rosbag2.storage_mcap import Channel, write_channel, write_string

    metadata = BytesIO()
    for key, value in (("offered_qos_profiles", offered_qos_profiles), ("topic_type_hash", connection.digest)):
        write_string(metadata, key)
        write_string(metadata, value)
    st.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                               connection.ext.serialization_format, metadata.getvalue()))
    st.channel_stats[connection.id] = 0
    write_channel(st.chunk.bio, st.channels[-1], st.schemas)


def _mcap_close(close: Callable[[int, str], None], version: int, metadata: str) -> None:
    """rosbags' McapWriter.close, its ``rosbag2`` metadata record (0x0C) with rosbag2's
    ``ROS_DISTRO`` next to rosbags' ``serialized_metadata``."""
    from rosbags.rosbag2 import storage_mcap as sm

    original = sm.write_record

    def write_record(bio: Any, op: int, rec: BytesIO) -> None:
        if op == 0x0C:
            rec, sub = BytesIO(), BytesIO()
            sm.write_string(rec, "rosbag2")
            for key, value in (("ROS_DISTRO", ROS_DISTRO), ("serialized_metadata", metadata)):
                sm.write_string(sub, key)
                sm.write_string(sub, value)
            sm.write_uint32(rec, sub.tell())
            rec.write(sub.getbuffer())
        original(bio, op, rec)

    with _CLOSE_LOCK:
        sm.write_record = write_record
        try:
            close(version, metadata)
        finally:
            sm.write_record = original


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
        compression: MCAP chunk compression, ``none``, ``zstd`` or ``lz4`` (mcap storage only).
        digest: keep the SHA-256 of the bag's files, :attr:`sha256` after :meth:`close`
            (the MCAP file's hashed as it is written, not read again).
    """

    def __init__(self, path: str | Path, storage: str, namespace: str, metadata: Mapping[str, str],
                 *, overwrite: bool = False, topics: Sequence[Topic] = TOPICS, events: bool = False,
                 compression: str = "none", digest: bool = False) -> None:
        self.path = Path(path)
        check_compression(compression, storage, str(self.path), "output.compression")
        if self.path.exists():
            if not overwrite:
                raise ConfigError(str(self.path), "output.bag",
                                  "bag directory exists already; choose another --out or pass --overwrite")
            if not (self.path / "metadata.yaml").exists() and any(self.path.iterdir()):
                raise ConfigError(str(self.path), "output.bag",
                                  "exists and is not a rosbag2 directory; refusing to delete it")
            shutil.rmtree(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = JazzyWriter(self.path, version=9, storage_plugin=_PLUGINS[storage])
        self.writer.open()
        #: file name -> hex SHA-256 of the closed bag's files (``digest``; empty before close)
        self.sha256: dict[str, str] = {}
        self._hashing = _HashingFile.wrap(self.writer.storage) if digest else None
        for key, value in metadata.items():
            self.writer.set_custom_data(key, value)
        ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
        qos = (LOCKSTEP_OFFERED,)  # the graph's publishers' QoS, which this bag stands for
        self.connections = [
            (self.writer.add_connection(f"{ns}/{tp.name}", tp.msgtype, typestore=TYPESTORE, offered_qos_profiles=qos),
             TopicEncoder(tp))
            for tp in topics
        ]
        self.events = (self.writer.add_connection(f"{ns}/{EVENTS_TOPIC}", EVENTS_TYPE, typestore=TYPESTORE,
                                                  offered_qos_profiles=qos)
                       if events else None)
        self._write = fast_write(self.writer)
        self.count = 0
        self._bulk = BulkMcap(self.writer, compression) if supports(self.writer) else None
        if self._bulk is None and compression != "none":
            self.writer.abort()
            shutil.rmtree(self.path, ignore_errors=True)
            raise ConfigError(str(self.path), "output.compression", "chunk compression needs rosbags 0.11's MCAP "
                              "writer (another rosbags version is installed); use compression 'none'")
        if self._bulk is not None:
            # one row per sample: every topic's message record (head + CDR) in connection order
            heads = []
            for conn, enc in self.connections:
                template, _ = enc.layout()
                heads.append(HEAD.pack(0x05, 22 + len(template), conn.id, 0, 0, 0) + template)
            sizes = np.array([len(h) for h in heads], dtype=np.int64)
            self._row = np.frombuffer(b"".join(heads), dtype=np.uint8)
            self._starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
            self._sizes = sizes
            self._cids = np.array([conn.id for conn, _ in self.connections], dtype=np.int64)

    def write(self, stamps_ns: np.ndarray, signals: Mapping[str, np.ndarray]) -> None:
        """Write samples ``i`` of every topic; ``signals[name][i]`` belongs to ``stamps_ns[i]``."""
        if self._bulk is not None:
            self._write_bulk(np.asarray(stamps_ns, dtype=np.int64), signals)
            return
        names = sorted({f.signal for _, enc in self.connections for f in enc.topic.fields if f.signal})
        columns = {name: signals[name].tolist() for name in names}
        for i, ns in enumerate(stamps_ns.tolist()):
            values = {name: col[i] for name, col in columns.items()}
            for conn, encoder in self.connections:
                self._write(conn, ns, encoder.encode(ns, values))
                self.count += 1

    def _write_bulk(self, t: np.ndarray, signals: Mapping[str, np.ndarray]) -> None:
        """:meth:`write` for MCAP: all records of the block as rows of one byte array."""
        n, k = len(t), len(self.connections)
        if n == 0:
            return
        rows = np.empty((n, self._row.size), dtype=np.uint8)
        rows[:] = self._row
        for (conn, enc), o, size in zip(self.connections, self._starts.tolist(), self._sizes.tolist()):
            put_column(rows, o + 15, t, "<u8")  # log time
            put_column(rows, o + 23, t, "<u8")  # publish time
            enc.encode_rows(rows[:, o + HEAD_SIZE:o + size], t, signals)
        starts = (np.arange(n, dtype=np.int64)[:, None] * self._row.size + self._starts[None, :]).ravel()
        self._bulk.append(rows.reshape(-1), starts, starts + np.tile(self._sizes, n), np.tile(self._cids, n),
                          np.repeat(t, k))
        self.count += n * k

    def write_events(self, t_ns: int, statuses: Sequence[Status]) -> None:
        """One ``process/events`` message (ground-truth fault events) stamped ``t_ns``."""
        if self.events is not None and statuses:
            data = pack_diagnostic_array(int(t_ns), statuses)
            if self._bulk is not None:
                self._bulk.write_one(self.events.id, int(t_ns), data)
            else:
                self.writer.write(self.events, int(t_ns), data)
            self.count += 1

    def close(self) -> None:
        """Finish the bag (writes metadata.yaml); safe to call twice."""
        if self.writer is not None:
            writer, self.writer = self.writer, None
            try:
                if self._bulk is not None:
                    self._bulk.flush()
            finally:
                writer.close()
            if self._hashing is not None:
                self.sha256 = self._hashing.digests(self.path)


class _HashingFile:
    """The MCAP storage's output file, hashed (SHA-256) as rosbags writes it (it only
    writes and tells, never seeks); :meth:`digests` of the closed bag: that hash for the
    MCAP file if its size is the size written (else the file is read), metadata.yaml read."""

    def __init__(self, fh: Any, name: str) -> None:
        import hashlib

        self.fh, self.name = fh, name
        fh.flush()
        with open(fh.name, "rb") as head:  # what the storage wrote when it opened (magic, header)
            self.hash = hashlib.sha256(head.read())
        self.size = fh.tell()

    @classmethod
    def wrap(cls, storage: Any) -> "_HashingFile | None":
        fh = getattr(storage, "bio", None)
        if type(storage).__name__ != "McapWriter" or fh is None or not hasattr(fh, "name"):
            return None
        wrapped = cls(fh, Path(fh.name).name)
        storage.bio = wrapped
        return wrapped

    def write(self, data: Any) -> int:
        self.hash.update(data)
        n = self.fh.write(data)
        self.size += n
        return n

    def __getattr__(self, name: str) -> Any:  # tell, flush, close, ...: the file's own
        return getattr(self.fh, name)

    def digests(self, bag: Path) -> dict[str, str]:
        import hashlib

        out = {}
        for p in sorted(bag.iterdir()):
            if p.name == self.name and p.stat().st_size == self.size:
                out[p.name] = self.hash.hexdigest()
            else:
                out[p.name] = hashlib.sha256(p.read_bytes()).hexdigest()
        return out

