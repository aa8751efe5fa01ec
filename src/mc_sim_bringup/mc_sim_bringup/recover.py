"""``mc-sim recover``: rebuild a complete bag from the MCAP file of a recorder killed hard.

A recorder that is stopped normally (end of run, Ctrl-C, SIGTERM, a failing node) closes
its bag: the MCAP summary and ``metadata.yaml`` are written. A SIGKILL (or a power cut)
leaves the MCAP data section without summary, footer or ``metadata.yaml``, which rosbag2
readers refuse. Everything in it is still there: the recorder writes a chunk every
``flush_period`` of sim time (0.1 s by default) and flushes the file, so a hard kill loses
at most that much, the last, partly written chunk. Every per-tick topic of the result ends
on the same tick (a chunk closed because it was full may end inside a tick; the messages of
that tick are left out and ``mc_sim.recovered_to`` in the metadata says where the bag ends).
This module scans the data section
record by record (MCAP spec: opcode, length, content), keeps every complete chunk, and
writes a new bag with the same topics, types, offered QoS and messages, plus the custom metadata the
recorder kept in ``mc_sim_recovery.json`` while the bag was open.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mc_sim_core.errors import McSimError

from mc_sim_bringup.tick_buffer import common_tick, is_tick_topic

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F


class RecoveryError(McSimError):
    """The file is not an MCAP file, or nothing in it can be recovered."""

    def __init__(self, path: Path, message: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}")

    def __reduce__(self):
        return (type(self), (self.path, str(self).split(": ", 1)[-1]))


@dataclass
class Scan:
    """What a scan of an MCAP data section found."""

    schemas: dict[int, str] = field(default_factory=dict)  # schema id -> message type
    channels: dict[int, tuple[str, int]] = field(default_factory=dict)  # channel id -> (topic, schema id)
    channel_metadata: dict[int, dict[str, str]] = field(default_factory=dict)  # e.g. offered_qos_profiles
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)  # (channel id, log time ns, data)
    chunks: int = 0
    complete: bool = False  # the file ends with a summary (it was closed normally)
    lost_bytes: int = 0  # bytes of the truncated tail


def _string(buf: bytes, off: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, off)
    return buf[off + 4:off + 4 + n].decode(), off + 4 + n


def _records(buf: bytes, scan: Scan) -> None:
    off = 0
    while off + 9 <= len(buf):
        op, n = buf[off], struct.unpack_from("<Q", buf, off + 1)[0]
        body = buf[off + 9:off + 9 + n]
        off += 9 + n
        if op == OP_SCHEMA:
            sid = struct.unpack_from("<H", body, 0)[0]
            scan.schemas[sid], _ = _string(body, 2)
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, p = _string(body, 4)
            _encoding, p = _string(body, p)
            (n_meta,) = struct.unpack_from("<I", body, p)
            meta, p, end = {}, p + 4, p + 4 + n_meta
            while p < end:
                key, p = _string(body, p)
                meta[key], p = _string(body, p)
            scan.channels[cid] = (topic, sid)
            scan.channel_metadata[cid] = meta
        elif op == OP_MESSAGE:
            cid, _seq, log_time = struct.unpack_from("<HIQ", body, 0)
            scan.messages.append((cid, log_time, bytes(body[22:])))


def scan_mcap(path: Path) -> Scan:
    """Every schema, channel and message of the complete chunks of an MCAP file."""
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise RecoveryError(path, "not an MCAP file (bad magic)")
    scan = Scan()
    off = len(MAGIC)
    while off + 9 <= len(data):
        op, n = data[off], struct.unpack_from("<Q", data, off + 1)[0]
        if off + 9 + n > len(data):
            break  # the record the kill interrupted
        body = data[off + 9:off + 9 + n]
        off += 9 + n
        if op == OP_CHUNK:
            _, _, size, _ = struct.unpack_from("<QQQI", body, 0)
            comp, p = _string(body, 28)
            (m,) = struct.unpack_from("<Q", body, p)
            records = body[p + 8:p + 8 + m]
            if comp == "zstd":
                try:
                    from compression import zstd  # type: ignore[import-not-found]
                except ImportError:
                    from backports import zstd  # type: ignore[import-not-found,no-redef]
                records = zstd.decompress(records)
            elif comp:
                raise RecoveryError(path, f"unsupported chunk compression {comp!r}")
            _records(records, scan)
            scan.chunks += 1
        elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
            _records(data[off - 9 - n:off], scan)
        elif op == OP_DATA_END:
            scan.complete = True
            break
    scan.lost_bytes = 0 if scan.complete else len(data) - off
    return scan


def recover(bag: str | Path, out: str | Path | None = None) -> tuple[Path, dict[str, int]]:
    """Write a complete bag (default ``<bag>-recovered``) from a killed recorder's bag.

    Returns:
        (output directory, messages per topic).

    Raises:
        RecoveryError: no MCAP file, or no complete chunk in it.
    """
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.typesys import Stores, get_typestore

    from mc_sim_bringup.bag import JazzyWriter

    bag = Path(bag)
    files = sorted(bag.glob("*.mcap")) if bag.is_dir() else [bag]
    if not files or not files[0].exists():
        raise RecoveryError(bag, "no .mcap file to recover (sqlite3 bags: use sqlite3's own recovery)")
    scan = scan_mcap(files[0])
    if not scan.messages:
        raise RecoveryError(files[0], "no complete chunk: nothing was on disk when the recorder stopped")
    out = Path(out) if out is not None else bag.with_name(bag.name + "-recovered")
    if out.exists():
        raise RecoveryError(out, "output exists already; choose another --out")
    ts = get_typestore(Stores.ROS2_JAZZY)
    writer = JazzyWriter(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    meta_file = (bag if bag.is_dir() else bag.parent) / "mc_sim_recovery.json"
    if meta_file.exists():
        for key, value in json.loads(meta_file.read_text()).items():
            writer.set_custom_data(key, value)
    writer.set_custom_data("mc_sim.recovered_from", str(files[0]))
    # the recorded offered QoS carries over (the type hash is the typestore's, as recorded)
    conns = {cid: writer.add_connection(topic, scan.schemas[sid], typestore=ts, offered_qos_profiles=parse_qos(
                 scan.channel_metadata.get(cid, {}).get("offered_qos_profiles", "")))
             for cid, (topic, sid) in scan.channels.items()}
    # The recorder writes tick by tick; a chunk closed because it was full may end inside
    # a tick: keep every per-tick topic up to the newest tick all of them reached.
    newest: dict[str, int] = {}
    for cid, t, _ in scan.messages:
        topic = scan.channels[cid][0]
        newest[topic] = max(newest.get(topic, -1), t)
    cut = common_tick(newest.items())
    keep = [m for m in scan.messages if m[1] <= cut or not is_tick_topic(scan.channels[m[0]][0])]
    if cut >= 0:
        writer.set_custom_data("mc_sim.recovered_to", f"{cut / 1e9:.9f}")
    counts: dict[str, int] = {}
    try:
        for cid, t, data in sorted(keep, key=lambda m: m[1]):
            writer.write(conns[cid], t, data)
            counts[scan.channels[cid][0]] = counts.get(scan.channels[cid][0], 0) + 1
    finally:
        writer.close()
    return out, counts
