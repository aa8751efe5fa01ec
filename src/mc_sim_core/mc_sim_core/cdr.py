"""Fast CDR (little-endian, XCDR1) packing and parsing of the stamped messages mc-sim
exchanges every tick: sensor_msgs/JointState, geometry_msgs/Vector3Stamped and
geometry_msgs/WrenchStamped.

The lockstep nodes publish and subscribe raw bytes with these codecs instead of building
Python message objects: the byte layout is the standard one (checked against rclpy's own
serialization in the tests), so any ROS tool reads the topics as usual. The same fixed
layouts encode many messages at once (:func:`put_stamps`, :func:`put_column`: one row of a
2-D byte array per message, written column by column with numpy), for the bag writer.
Pure Python and numpy, no rclpy.
"""

from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

import numpy as np

NS = 1_000_000_000
_HDR = b"\x00\x01\x00\x00"  # CDR little endian encapsulation
_STAMP = struct.Struct("<iI")


def _align(n: int, a: int) -> int:
    return (n + a - 1) // a * a


def _string(buf: bytearray, s: str) -> None:
    """Append a CDR string at the 4-aligned end of ``buf`` (offsets exclude the 4-byte header)."""
    data = s.encode() + b"\x00"
    pad = _align(len(buf) - 4, 4) - (len(buf) - 4)
    buf += b"\x00" * pad + struct.pack("<I", len(data)) + data


def _header(frame_id: str) -> bytearray:
    buf = bytearray(_HDR) + b"\x00" * 8
    _string(buf, frame_id)
    return buf


def _pad(buf: bytearray, a: int) -> None:
    buf += b"\x00" * (_align(len(buf) - 4, a) - (len(buf) - 4))


class JointStateCodec:
    """Packs JointState messages with fixed joint names and frame id (a byte template)."""

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        self.n = n = len(names)
        buf = _header(frame_id)
        _pad(buf, 4)
        buf += struct.pack("<I", n)
        for s in names:
            _string(buf, s)
        self.offsets = []
        for _ in range(3):  # position, velocity, effort
            _pad(buf, 4)
            buf += struct.pack("<I", n)
            if n:
                _pad(buf, 8)
            self.offsets.append(len(buf))
            buf += b"\x00" * (8 * n)
        self.template = buf
        self.fmt = struct.Struct(f"<{n}d")

    def pack(self, t_ns: int, position: Sequence[float], velocity: Sequence[float], effort: Sequence[float]) -> bytes:
        """CDR bytes of the message stamped ``t_ns`` (ns)."""
        buf = self.template
        _STAMP.pack_into(buf, 4, t_ns // NS, t_ns % NS)
        for off, vals in zip(self.offsets, (position, velocity, effort)):
            self.fmt.pack_into(buf, off, *vals)
        return bytes(buf)


class StampedDoublesCodec:
    """Packs Vector3Stamped (3 doubles) or WrenchStamped (6 doubles) with a fixed frame id."""

    def __init__(self, count: int, frame_id: str = "") -> None:
        buf = _header(frame_id)
        _pad(buf, 8)
        self.offset = len(buf)
        buf += b"\x00" * (8 * count)
        self.template = buf
        self.fmt = struct.Struct(f"<{count}d")

    def pack(self, t_ns: int, values: Sequence[float]) -> bytes:
        """CDR bytes of the message stamped ``t_ns`` (ns)."""
        buf = self.template
        _STAMP.pack_into(buf, 4, t_ns // NS, t_ns % NS)
        self.fmt.pack_into(buf, self.offset, *values)
        return bytes(buf)


def put_stamps(rows: np.ndarray, t_ns: np.ndarray) -> None:
    """Header stamps of many messages at once: ``rows`` (n, L) uint8, one message starting
    with a std_msgs/Header per row (a view with contiguous rows is fine); ``t_ns`` (n,) ns."""
    t = np.asarray(t_ns, dtype=np.int64)
    put_column(rows, 4, t // NS, "<i4")
    put_column(rows, 8, t % NS, "<u4")


def put_column(rows: np.ndarray, offset: int, values: np.ndarray, dtype: str = "<f8") -> None:
    """Write ``values`` (n,) as ``dtype`` at byte ``offset`` of every row of ``rows`` (n, L)
    uint8 (offsets count from the start of the row, i.e. include the 4-byte CDR header)."""
    size = np.dtype(dtype).itemsize
    rows[:, offset:offset + size].view(dtype)[:, 0] = values


class JointStateView(NamedTuple):
    """A parsed JointState: stamp (ns), names, position, velocity, effort."""

    stamp_ns: int
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class DoublesView(NamedTuple):
    """A parsed Vector3Stamped / WrenchStamped: stamp (ns) and the doubles in field order
    (x, y, z; or force x, y, z, torque x, y, z)."""

    stamp_ns: int
    values: tuple[float, ...]


def _read_string(data: bytes, off: int) -> tuple[str, int]:
    off = 4 + _align(off - 4, 4)
    (n,) = struct.unpack_from("<I", data, off)
    s = data[off + 4:off + 4 + n - 1].decode()
    return s, off + 4 + n


def stamp_of(data: bytes) -> int:
    """Header stamp (ns) of any message that starts with a std_msgs/Header."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * NS + nsec


def _header_and_count(data: bytes) -> tuple[int, int, int]:
    """(stamp ns, length of the first sequence, offset of its first element) of a message
    that is a std_msgs/Header followed by a sequence (JointState, DiagnosticArray)."""
    if data[:4] != _HDR:
        raise ValueError("not little-endian CDR")
    _, off = _read_string(data, 12)
    off = 4 + _align(off - 4, 4)
    (count,) = struct.unpack_from("<I", data, off)
    return stamp_of(data), count, off + 4


def parse_joint_state(data: bytes) -> JointStateView:
    """Parse CDR bytes of a sensor_msgs/JointState (any names, any lengths)."""
    t, count, off = _header_and_count(data)
    names = []
    for _ in range(count):
        s, off = _read_string(data, off)
        names.append(s)
    arrays = []
    for _ in range(3):
        off = 4 + _align(off - 4, 4)
        (m,) = struct.unpack_from("<I", data, off)
        off += 4
        if m:
            off = 4 + _align(off - 4, 8)
        arrays.append(struct.unpack_from(f"<{m}d", data, off))
        off += 8 * m
    return JointStateView(t, tuple(names), *arrays)


def parse_doubles(data: bytes, count: int) -> DoublesView:
    """Parse CDR bytes of a Vector3Stamped (count 3) or WrenchStamped (count 6)."""
    if data[:4] != _HDR:
        raise ValueError("not little-endian CDR")
    t = stamp_of(data)
    _, off = _read_string(data, 12)
    off = 4 + _align(off - 4, 8)
    return DoublesView(t, struct.unpack_from(f"<{count}d", data, off))


class Status(NamedTuple):
    """One diagnostic_msgs/DiagnosticStatus: level (0 OK, 1 WARN, 2 ERROR, 3 STALE), name,
    message, hardware id and (key, value) strings."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


def pack_diagnostic_array(t_ns: int, statuses: Sequence[Status], frame_id: str = "") -> bytes:
    """CDR bytes of a diagnostic_msgs/DiagnosticArray stamped ``t_ns`` (ns)."""
    buf = _header(frame_id)
    _STAMP.pack_into(buf, 4, t_ns // NS, t_ns % NS)
    _pad(buf, 4)
    buf += struct.pack("<I", len(statuses))
    for st in statuses:
        buf += struct.pack("<B", st.level)
        _string(buf, st.name)
        _string(buf, st.message)
        _string(buf, st.hardware_id)
        _pad(buf, 4)
        buf += struct.pack("<I", len(st.values))
        for key, value in st.values:
            _string(buf, key)
            _string(buf, value)
    return bytes(buf)


def parse_diagnostic_array(data: bytes) -> tuple[int, list[Status]]:
    """Parse CDR bytes of a diagnostic_msgs/DiagnosticArray: (stamp ns, statuses)."""
    t, count, off = _header_and_count(data)
    out = []
    for _ in range(count):
        level = data[off]
        off += 1
        name, off = _read_string(data, off)
        message, off = _read_string(data, off)
        hw, off = _read_string(data, off)
        off = 4 + _align(off - 4, 4)
        (m,) = struct.unpack_from("<I", data, off)
        off += 4
        values = []
        for _ in range(m):
            k, off = _read_string(data, off)
            v, off = _read_string(data, off)
            values.append((k, v))
        out.append(Status(level, name, message, hw, tuple(values)))
    return t, out
