"""Bulk MCAP writing into an open rosbags ``Writer``: many message records at once, chunks
with their message index and chunk index assembled from numpy arrays, optionally
compressed (zstd or lz4, as rosbag2's MCAP storage offers).

The file is the one rosbags 0.11's ``McapWriter`` writes for the same messages in the same
order: the same records, a chunk closing right after the message that takes it past
1 MiB (uncompressed), the same message index order (channels by their first message in
the chunk), the same statistics and summary (rosbags writes those at ``close`` from the
state kept here). zstd chunks are compressed with the function rosbags' own storage
compression uses, so also those bags are byte for byte rosbags' (see the tests); rosbags
cannot write lz4 chunks, its reader and the ``mcap`` reader read them. rosbags writes
``uncompressed_crc`` 0 (not computed), so does this.

The writer must be fresh: connections added, no message written through it yet.
"""

from __future__ import annotations

import struct
from io import BytesIO
from typing import Any, Callable

import numpy as np

from mc_sim_core.errors import ConfigError

#: chunk compressions of rosbag2's MCAP storage (``none``: uncompressed chunks)
COMPRESSIONS = ("none", "zstd", "lz4")
#: rosbags' (and fast_write's) chunk size: a chunk closes after the message that passes it
CHUNK_LIMIT = 2**20
#: MCAP message record head: opcode, record length, channel, sequence, log time, publish time
HEAD = struct.Struct("<BQHIQQ")
HEAD_SIZE = HEAD.size  # 31


def compressor(name: str) -> Callable[[bytes], bytes]:
    """The chunk compression function of ``name`` (one of :data:`COMPRESSIONS`).

    zstd is rosbags' own (its ``CompressionMode.STORAGE``: ``backports.zstd.compress`` at its
    default level); lz4 is an LZ4 frame (``lz4.frame.compress`` with its defaults), what the
    MCAP specification and rosbag2's MCAP storage mean by ``lz4``.
    """
    if name == "none":
        return lambda data: data
    if name == "zstd":
        from rosbags.rosbag2.storage_mcap import zstd

        return zstd.compress
    if name == "lz4":
        import lz4.frame

        return lz4.frame.compress
    raise ValueError(f"unknown chunk compression {name!r}; allowed: {', '.join(COMPRESSIONS)}")


def check_compression(compression: Any, storage: str, source: str, key: str) -> None:
    """Refuse an unknown chunk compression, or one with a storage that has no chunks."""
    if compression not in COMPRESSIONS:
        raise ConfigError(source, key, f"unknown chunk compression {compression!r}; allowed: {', '.join(COMPRESSIONS)}")
    if compression != "none" and storage != "mcap":
        raise ConfigError(source, key, f"chunk compression {compression!r} needs storage 'mcap' (the {storage} "
                          "storage has no chunks); use compression 'none' or storage 'mcap'")


def supports(writer: Any) -> bool:
    """Whether ``writer`` (an open rosbags Writer) has the MCAP storage layout of rosbags 0.11
    that :class:`BulkMcap` writes into."""
    st = writer.storage
    attrs = ("chunk", "chunks", "bio", "channel_stats", "message_start_time", "message_end_time", "compression",
             "compressor")
    return type(st).__name__ == "McapWriter" and all(hasattr(st, a) for a in attrs) \
        and writer.compression_mode == writer.compression_mode.__class__.NONE


class BulkMcap:
    """Message records appended in bulk to the chunks of an open rosbags MCAP ``Writer``.

    Args:
        writer: an open rosbags ``Writer`` with MCAP storage (:func:`supports`).
        compression: chunk compression, one of :data:`COMPRESSIONS`.
    """

    def __init__(self, writer: Any, compression: str = "none") -> None:
        if not supports(writer):
            raise ValueError("BulkMcap needs an open rosbags 0.11 Writer with MCAP storage and no file compression")
        self.writer, self.st = writer, writer.storage
        self.compress = compressor(compression)
        # rosbags' own chunk closing (unused here) would compress the same way
        self.st.compression = "" if compression == "none" else compression
        self.st.compressor = self.compress
        self._parts: list[Any] = []  # uncompressed chunk content, in order
        self._size = 0
        self._index: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # channel, log time, offset
        self._t0 = 2**63 - 1
        self._t1 = 0

    def write_one(self, cid: int, t_ns: int, data: bytes) -> None:
        """One message record (channel ``cid``, log and publish time ``t_ns``)."""
        head = HEAD.pack(0x05, 22 + len(data), cid, 0, t_ns, t_ns)
        buf = np.frombuffer(head + bytes(data), dtype=np.uint8)
        self.append(buf, np.array([0]), np.array([buf.size]), np.array([cid]), np.array([t_ns]))

    def append(self, buf: np.ndarray, starts: np.ndarray, ends: np.ndarray, cids: np.ndarray,
               times: np.ndarray) -> None:
        """Append message records: ``buf`` (b,) uint8 holds ``m`` whole records back to back,
        record ``i`` at ``buf[starts[i]:ends[i]]`` (ascending, ``starts[0] = 0``, ``ends[-1] =
        b``) on channel ``cids[i]`` at log time ``times[i]`` ns. Chunks close where rosbags'
        writer closes them."""
        self._adopt()
        st, w = self.st, self.writer
        m = len(starts)
        ends = np.asarray(ends, dtype=np.int64)
        times = np.asarray(times, dtype=np.int64)
        cids = np.asarray(cids, dtype=np.int64)
        i = pos = 0
        while i < m:
            # first record j >= i that ends past the limit: rosbags closes the chunk after it
            j = max(int(np.searchsorted(ends, CHUNK_LIMIT - self._size + pos, side="right")), i)
            stop = min(j, m - 1)
            end = int(ends[stop])
            self._parts.append(buf[pos:end])
            self._index.append((cids[i:stop + 1], times[i:stop + 1],
                                np.asarray(starts[i:stop + 1], dtype=np.int64) - pos + self._size))
            self._size += end - pos
            self._t0 = min(self._t0, int(times[i:stop + 1].min()))
            self._t1 = max(self._t1, int(times[i:stop + 1].max()))
            pos, i = end, stop + 1
            if j < m:
                self.close_chunk()
        if m:
            t0, t1 = int(times.min()), int(times.max())
            st.message_start_time = min(st.message_start_time, t0)
            st.message_end_time = max(st.message_end_time, t1)
            w.min_timestamp = min(w.min_timestamp, t0)
            w.max_timestamp = max(w.max_timestamp, t1)
            ids, counts = np.unique(cids, return_counts=True)
            for cid, c in zip(ids.tolist(), counts.tolist()):
                st.channel_stats[cid] += c
                w.counts[cid] += c

    def _adopt(self) -> None:
        """Take over what rosbags wrote into its pending chunk (schema and channel records)."""
        ch = self.st.chunk
        if ch.bio.tell():
            if any(ch.msgs.values()):
                raise RuntimeError("BulkMcap: messages were written through rosbags; use one path per bag")
            data = ch.bio.getvalue()
            self._parts.append(np.frombuffer(data, dtype=np.uint8))
            self._size += len(data)
            ch.bio.seek(0)
            ch.bio.truncate()

    def close_chunk(self) -> None:
        """Write the pending chunk, its message index records and its chunk index entry, as
        rosbags' ``McapWriter.close_chunk`` does."""
        st = self.st
        if len(self._parts) > 1:
            data: Any = b"".join(self._parts)
        elif self._parts:  # one block: no copy where the chunk is stored as it is
            data = memoryview(self._parts[0]) if not st.compression else bytes(self._parts[0])
        else:
            data = b""
        comp = st.compression.encode()
        packed = self.compress(data)
        chunk_start = st.bio.tell()
        st.bio.write(struct.pack("<BQQQQI", 0x06, 8 * 3 + 4 + 4 + len(comp) + 8 + len(packed), self._t0, self._t1,
                                 len(data), 0))
        st.bio.write(struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(packed)))
        st.bio.write(packed)
        chunk_end = st.bio.tell()
        offsets = []
        if self._index:
            cids = np.concatenate([c for c, _, _ in self._index]).astype(np.uint16)  # MCAP channel ids: uint16
            times = np.concatenate([t for _, t, _ in self._index])
            offs = np.concatenate([o for _, _, o in self._index])
            # the records grouped by channel, each channel's in chunk order (a stable sort)
            perm = np.argsort(cids, kind="stable")
            grouped = cids[perm]
            starts = np.flatnonzero(np.r_[True, grouped[1:] != grouped[:-1]])
            ends = np.r_[starts[1:], len(grouped)]
            entries = np.empty((len(perm), 2), dtype="<u8")
            entries[:, 0] = times[perm]
            entries[:, 1] = offs[perm]
            # one message index record per channel, channels by their first record in the chunk
            for g in np.argsort(perm[starts], kind="stable").tolist():
                cid, block = int(grouped[starts[g]]), entries[starts[g]:ends[g]]
                offsets.append((cid, st.bio.tell()))
                st.bio.write(struct.pack("<BQHI", 0x07, 6 + block.nbytes, cid, block.nbytes))
                st.bio.write(block.tobytes())
        rec = BytesIO()
        rec.write(struct.pack("<QQQQI", self._t0, self._t1, chunk_start, chunk_end - chunk_start, 10 * len(offsets)))
        for cid, off in offsets:
            rec.write(struct.pack("<HQ", cid, off))
        rec.write(struct.pack("<QI", st.bio.tell() - chunk_end, len(comp)) + comp)
        rec.write(struct.pack("<QQ", len(packed), len(data)))
        st.chunks.append(rec)
        self._parts, self._size, self._index = [], 0, []
        self._t0, self._t1 = 2**63 - 1, 0

    def flush(self) -> None:
        """Close the pending chunk if it holds anything (rosbags' ``close`` then writes the
        summary from the chunk index entries and statistics kept here)."""
        self._adopt()
        if self._size:
            self.close_chunk()
