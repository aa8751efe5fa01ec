"""Bulk reading of a bag's fixed-layout topics (the writer's counterpart of
``mc_sim_bringup.mcap_bulk``): the message records of an MCAP file's chunks parsed once, and
the header stamps and numeric fields of every ``sensor_msgs/JointState``,
``geometry_msgs/Vector3Stamped`` or ``PointStamped`` message of a topic gathered with numpy
at the byte offsets of its first message, instead of deserialising message by message.

Only where every message of a topic has the first message's length (the same names and
array sizes: what mc-sim writes) are the offsets valid; otherwise (and for another storage,
an unknown record layout or compression) :func:`read_columns` returns None and the caller
reads the bag the ordinary way. The numbers are the same: the same little-endian doubles at
the same places (``test/test_dataset_five_axis.py`` compares both readers).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

MAGIC = b"\x89MCAP0\r\n"
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
#: message types whose fields this reader places by offset
TYPES = ("sensor_msgs/msg/JointState", "geometry_msgs/msg/Vector3Stamped", "geometry_msgs/msg/PointStamped")


def _align(off: int, a: int) -> int:
    """``off`` (a position in the serialised message, after its 4-byte CDR header) rounded up
    to ``a`` relative to the CDR data start."""
    return 4 + (-(-(off - 4) // a)) * a


def _header_end(d: bytes) -> int:
    """Position after std_msgs/Header (stamp, frame_id)."""
    n = _U32.unpack_from(d, 12)[0]
    return 16 + n


def field_offsets(msgtype: str, d: bytes, paths: Sequence[str]) -> list[int] | None:
    """Byte offsets of the doubles ``paths`` (``position[1]``, ``vector.x``) in message ``d``."""
    if d[:2] != b"\x00\x01":  # little-endian plain CDR only
        return None
    off = _header_end(d)
    places: dict[str, int] = {}
    if msgtype == "sensor_msgs/msg/JointState":
        off = _align(off, 4)
        n = _U32.unpack_from(d, off)[0]
        off += 4
        for _ in range(n):
            off = _align(off, 4)
            off += 4 + _U32.unpack_from(d, off)[0]
        for name in ("position", "velocity", "effort"):
            off = _align(off, 4)
            m = _U32.unpack_from(d, off)[0]
            off += 4
            if m:
                off = _align(off, 8)
            for i in range(m):
                places[f"{name}[{i}]"] = off + 8 * i
            off += 8 * m
    else:
        off = _align(off, 8)
        base = "vector" if msgtype.endswith("Vector3Stamped") else "point"
        for i, c in enumerate("xyz"):
            places[f"{base}.{c}"] = off + 8 * i
        off += 24
    if off != len(d) or any(p not in places for p in paths):
        return None
    return [places[p] for p in paths]


def _decompress(kind: str, data: bytes, size: int) -> bytes | None:
    if kind == "":
        return data
    if kind == "zstd":
        from rosbags.rosbag2.storage_mcap import zstd

        return zstd.decompress(data)
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    return None


def read_columns(bag: Path, wanted: Mapping[str, tuple[str, Sequence[str]]],
                 counts: Mapping[str, int] | None = None) -> dict | None:
    """:func:`_read_columns`, None on anything unexpected (a truncated file: the caller's
    per-message reader, which recovers what it can, decides)."""
    try:
        return _read_columns(bag, wanted, counts)
    except Exception:  # noqa: BLE001 - any malformed or unusual file: the ordinary reader
        return None


def _read_columns(bag: Path, wanted: Mapping[str, tuple[str, Sequence[str]]],
                  counts: Mapping[str, int] | None = None) -> dict | None:
    """``{topic: (stamps ns int64 in file order, [column float64 per path])}`` of the topics
    ``wanted`` (topic -> (message type, field paths)) of the bag directory ``bag``; None when
    this reader cannot (module docstring), or when a topic's message count differs from
    ``counts`` (the bag's own count per topic: a chunk without a message index)."""
    files = sorted(Path(bag).glob("*.mcap"))
    if len(files) != 1 or any(typ not in TYPES for typ, _ in wanted.values()):
        return None
    raw = files[0].read_bytes()
    if not raw.startswith(MAGIC):
        return None
    top = []  # (opcode, content start, content length) of every top-level record
    pos = len(MAGIC)
    while pos < len(raw) - 9:
        op = raw[pos]
        (n,) = _U64.unpack_from(raw, pos + 1)
        if pos + 9 + n > len(raw):  # truncated (a recorder killed mid-write)
            return None
        top.append((op, pos + 9, n))
        if op == 0x02:  # footer
            break
        pos += 9 + n
    channels: dict[int, str] = {}
    for op, body, n in top:
        if op == 0x04:  # Channel: id u16, schema id u16, topic string, ...
            (cid,) = _U16.unpack_from(raw, body)
            (ln,) = _U32.unpack_from(raw, body + 4)
            channels[cid] = raw[body + 8:body + 8 + ln].decode()
    ids = {cid: tp for cid, tp in channels.items() if tp in wanted}
    if set(ids.values()) != set(wanted):
        return None
    parts: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {cid: [] for cid in ids}
    u8 = None
    for op, body, n in top:
        if op == 0x06:  # Chunk: start u64, end u64, size u64, crc u32, compression string, records
            (size,) = _U64.unpack_from(raw, body + 16)
            (ln,) = _U32.unpack_from(raw, body + 28)
            kind = raw[body + 32:body + 32 + ln].decode()
            (rlen,) = _U64.unpack_from(raw, body + 32 + ln)
            start = body + 40 + ln
            content = _decompress(kind, raw[start:start + rlen], size)
            if content is None:
                return None
            u8 = np.frombuffer(content, dtype=np.uint8)
        elif op == 0x07:  # MessageIndex of the chunk before: channel u16, (log time u64, offset u64)[]
            (cid,) = _U16.unpack_from(raw, body)
            if cid not in ids or u8 is None:
                continue
            (ln,) = _U32.unpack_from(raw, body + 2)
            pairs = np.frombuffer(raw, dtype="<u8", count=ln // 8, offset=body + 6).reshape(-1, 2)
            offs = pairs[:, 1].astype(np.int64)
            if offs.size and (u8[offs] != 0x05).any():
                return None
            parts[cid].append((u8, offs))
        elif op == 0x05:  # a message outside the chunks: not what mc-sim writes
            return None
    out: dict = {}
    k8, k4 = np.arange(8), np.arange(4)
    for cid, tp in ids.items():
        typ, paths = wanted[tp]
        layout = None
        stamps, cols = [], [[] for _ in paths]
        for buf, offs in parts[cid]:
            if not offs.size:
                continue
            rec_len = buf[(offs + 1)[:, None] + k8].copy().view("<u8").ravel().astype(np.int64)
            starts, lens = offs + 31, rec_len - 22
            if layout is None:
                s0, l0 = int(starts[0]), int(lens[0])
                layout = (l0, field_offsets(typ, buf[s0:s0 + l0].tobytes(), paths))
                if layout[1] is None:
                    return None
            if (lens != layout[0]).any():
                return None
            sec = buf[(starts + 4)[:, None] + k4].copy().view("<i4").ravel().astype(np.int64)
            nsec = buf[(starts + 8)[:, None] + k4].copy().view("<u4").ravel().astype(np.int64)
            stamps.append(sec * 1_000_000_000 + nsec)
            for col, o in zip(cols, layout[1]):
                col.append(buf[(starts + o)[:, None] + k8].copy().view("<f8").ravel())
        out[tp] = (np.concatenate(stamps) if stamps else np.zeros(0, np.int64),
                   [np.concatenate(c) if c else np.zeros(0) for c in cols])
        if counts is not None and out[tp][0].size != counts.get(tp):
            return None
    return out
