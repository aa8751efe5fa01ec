"""Bulk MCAP writing of the one recording loop (BagSink, mcap_bulk): the file rosbags'
Writer writes for the same messages, byte for byte (uncompressed and zstd chunks),
compressed chunks (zstd, lz4) read back by rosbags and by the independent ``mcap`` reader,
the bag of an interrupted recording readable with every row written before, and clear
errors for an unknown or impossible compression."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin

from mc_sim_bringup.bag import LOCKSTEP_OFFERED, TYPESTORE, BagSink, JazzyWriter
from mc_sim_bringup.engines.recording import ArrayStepper, Recording, record_run
from mc_sim_bringup.scenario import load_scenario
from mc_sim_core.cdr import Status, pack_diagnostic_array
from mc_sim_core.errors import ConfigError
from mc_sim_core.topics import EVENTS_TOPIC, EVENTS_TYPE, TOPICS, TopicEncoder, teeth_topic

TOPIC_SET = (*TOPICS, teeth_topic(3))
SIGNALS = sorted({f.signal for tp in TOPIC_SET for f in tp.fields if f.signal})
EVENTS = {0: [Status(0, "runout", "r", "tool", (("tooth_1", "0.0"),))], 701: [Status(2, "break", "b", "tool", ())]}


def samples(n: int, seed: int = 1) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Stamps (ns, 1 kHz from 3 ns) and random signals, with a NaN, an inf and a -0.0."""
    rng = np.random.default_rng(seed)
    values = {s: rng.normal(scale=100.0, size=n) for s in SIGNALS}
    values[SIGNALS[0]][5] = np.nan
    values[SIGNALS[1]][6] = np.inf
    values[SIGNALS[2]][7] = -0.0
    return np.arange(n, dtype=np.int64) * 1_000_000 + 3, values


def write_bulk(path: Path, stamps: np.ndarray, values: dict, blocks: list[int], compression: str = "none") -> None:
    """The recording loop's way: events before the block they precede, then the block."""
    sink = BagSink(path, "mcap", "mc5", {"mc_sim.test": "bulk"}, topics=TOPIC_SET, events=True,
                   compression=compression)
    for lo, hi in zip(blocks[:-1], blocks[1:]):
        for i, st in EVENTS.items():
            if lo <= i < hi:
                sink.write_events(int(stamps[i]), st)
        sink.write(stamps[lo:hi], {k: v[lo:hi] for k, v in values.items()})
    sink.close()


def write_rosbags(path: Path, stamps: np.ndarray, values: dict, zstd: bool) -> None:
    """The same messages, one ``Writer.write`` each (rosbags' own storage compression)."""
    w = JazzyWriter(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if zstd:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    w.set_custom_data("mc_sim.test", "bulk")
    qos = (LOCKSTEP_OFFERED,)
    conns = [(w.add_connection(f"/mc5/{tp.name}", tp.msgtype, typestore=TYPESTORE, offered_qos_profiles=qos),
              TopicEncoder(tp)) for tp in TOPIC_SET]
    ev = w.add_connection(f"/mc5/{EVENTS_TOPIC}", EVENTS_TYPE, typestore=TYPESTORE, offered_qos_profiles=qos)
    for i, t in enumerate(stamps.tolist()):
        if i in EVENTS:
            w.write(ev, t, pack_diagnostic_array(t, EVENTS[i]))
        row = {k: float(v[i]) for k, v in values.items()}
        for conn, enc in conns:
            w.write(conn, t, enc.encode(t, row))
    w.close()


def mcap_messages(bag: Path) -> tuple[list, set[str]]:
    """(topic, log time, publish time, data) of every message and the chunk compressions,
    read with the ``mcap`` package."""
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        reader = make_reader(fh)
        msgs = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]
        comp = {ci.compression for ci in reader.get_summary().chunk_indexes}
    return msgs, comp


@pytest.mark.parametrize("zstd", [False, True])
def test_bulk_bag_is_the_bag_rosbags_writes(tmp_path, zstd):
    """Blocks of 700, 1, 1099 rows with events between them (2.2 MB: chunks close inside
    blocks) give rosbags' file byte for byte: records, message index, chunk boundaries,
    summary, statistics, metadata.yaml; with zstd chunks too."""
    stamps, values = samples(1800)
    write_bulk(tmp_path / "bulk" / "bag", stamps, values, [0, 700, 701, 1800], "zstd" if zstd else "none")
    write_rosbags(tmp_path / "ref" / "bag", stamps, values, zstd)
    ref = (tmp_path / "ref" / "bag" / "bag.mcap").read_bytes()
    assert (tmp_path / "bulk" / "bag" / "bag.mcap").read_bytes() == ref
    assert (tmp_path / "bulk" / "bag" / "metadata.yaml").read_text() == \
        (tmp_path / "ref" / "bag" / "metadata.yaml").read_text()
    msgs, comp = mcap_messages(tmp_path / "bulk" / "bag")
    assert comp == ({"zstd"} if zstd else {""})
    assert len(msgs) == 1800 * len(TOPIC_SET) + len(EVENTS)
    if not zstd:
        assert len(ref) > 2 * 2**20  # several chunks


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_chunks_read_back_with_rosbags_and_mcap(tmp_path, compression):
    """zstd and lz4 chunks: rosbags' reader deserializes the values written, the mcap reader
    gives the uncompressed bag's messages; the compressed file is smaller."""
    stamps, values = samples(1200, seed=2)
    write_bulk(tmp_path / "plain", stamps, values, [0, 600, 1200])
    write_bulk(tmp_path / "comp", stamps, values, [0, 600, 1200], compression)
    plain, comp_plain = mcap_messages(tmp_path / "plain")
    packed, comp = mcap_messages(tmp_path / "comp")
    assert comp == {compression} and comp_plain == {""}
    assert packed == plain
    size = lambda p: next(p.glob("*.mcap")).stat().st_size  # noqa: E731
    assert size(tmp_path / "comp") < 0.8 * size(tmp_path / "plain")
    with AnyReader([tmp_path / "comp"], default_typestore=TYPESTORE) as reader:
        cur = [(ts, reader.deserialize(raw, c.msgtype)) for c, ts, raw in reader.messages()
               if c.topic == "/mc5/spindle/current"]
        wrench = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                  if c.topic == "/mc5/process/wrench"]
    np.testing.assert_array_equal([ts for ts, _ in cur], stamps)
    np.testing.assert_array_equal([m.vector.x for _, m in cur], values["spindle.I_A"])
    np.testing.assert_array_equal([m.vector.z for _, m in cur], values["spindle.I_A_set"])
    np.testing.assert_array_equal([m.wrench.torque.z for m in wrench], values["process.M"])
    assert all(m.wrench.torque.x == 0.0 for m in wrench)  # constant fields as the per-message encoder


class _Interrupted(ArrayStepper):
    """Rows replayed until row ``stop``; the next chunk raises (a crash mid-run)."""

    def __init__(self, stop: int, *args) -> None:
        super().__init__(*args)
        self.stop = stop

    def advance(self, hi: int):
        if hi > self.stop:
            raise RuntimeError("interrupted")
        return super().advance(hi)


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_interrupted_recording_leaves_a_readable_bag(make_scenario, tmp_path, compression):
    """An exception in the middle of record_run: the bag (compressed or not) is complete and
    readable by rosbags and mcap, with every row of the chunks written before it."""
    path = make_scenario("example1", {"duration": 0.6, "output.compression": compression})
    scn = load_scenario(path, bag=tmp_path / "bag")
    assert scn.output.compression == compression
    n, chunk = 600, 50
    stamps, values = samples(n, seed=3)
    rec = Recording(topics=TOPIC_SET, metadata={"mc_sim.test": "interrupted"}, events=[(0, EVENTS[0])],
                    measured=(), sample_rate=1000.0, chunk_rows=chunk)
    with pytest.raises(RuntimeError, match="interrupted"):
        record_run(scn, _Interrupted(7 * chunk + 3, stamps * 1e-9, values, 1_000_000), rec)
    done = 7 * chunk
    msgs, comp = mcap_messages(tmp_path / "bag")
    assert comp == {"" if compression == "none" else compression}
    assert len(msgs) == done * len(TOPIC_SET) + 1
    with AnyReader([tmp_path / "bag"], default_typestore=TYPESTORE) as reader:
        cur = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
               if c.topic == "/mc5/spindle/current"]
        assert reader.message_count == done * len(TOPIC_SET) + 1
    np.testing.assert_array_equal([m.vector.x for m in cur], values["spindle.I_A"][:done])
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == done * len(TOPIC_SET) + 1


def test_unknown_or_impossible_compression_is_refused(make_scenario, tmp_path):
    from mc_sim_bringup import dataset as ds
    from mc_sim_bringup.cli import main as cli_main

    bad = make_scenario("example1", {"output.compression": "gzip"})
    with pytest.raises(ConfigError, match=r"output\.compression.*unknown chunk compression 'gzip'.*none, zstd, lz4"):
        load_scenario(bad)
    sqlite = make_scenario("example1", {"output.compression": "zstd", "output.storage": "sqlite3"}, name="sq")
    with pytest.raises(ConfigError, match=r"output\.compression.*needs storage 'mcap'"):
        load_scenario(sqlite)
    with pytest.raises(ConfigError, match=r"output\.compression.*'brotli'"):
        BagSink(tmp_path / "b", "mcap", "mc5", {}, compression="brotli")
    assert not (tmp_path / "b").exists()
    with pytest.raises(ConfigError, match=r"dataset: compression.*'gzip'"):
        ds.generate(1, 0, out=tmp_path / "set", compression="gzip")
    assert cli_main(["dataset", "--n", "1", "--compression", "gzip", "--out", str(tmp_path / "cli")]) == 2


def test_dataset_compression_reaches_every_bag(tmp_path):
    """``generate(compression=...)`` writes it into each run's scenario (``output.compression``)
    and the run's bag has chunks of that compression."""
    from dataclasses import replace

    from mc_sim_bringup import dataset as ds

    small = replace(ds.DatasetConfig(), stationary_min_s=0.1, stationary_min_rev=3.0, v_min_mm_s=10.0, exit_s=0.1)
    (rec,) = ds.generate(1, 5, out=tmp_path, bags=True, workers=1, cfg=small, compression="lz4")
    assert yaml.safe_load((tmp_path / "scenarios" / "run_0000.yaml").read_text())["output"]["compression"] == "lz4"
    msgs, comp = mcap_messages(Path(rec.bag))
    assert comp == {"lz4"}
    counts: dict[str, int] = {}
    for topic, *_ in msgs:
        counts[topic] = counts.get(topic, 0) + 1
    assert len(counts) == 10 and all(c == len(rec.t) for tp, c in counts.items() if tp != "/mc5/process/events")


def test_metadata_yaml_is_ruamels_text(tmp_path, monkeypatch):
    """JazzyWriter's metadata texts (bag_yaml.metadata_text) are ruamel's dumps of the same
    data, byte for byte: the dicts rosbags' own Writer.close dumps, with and without custom
    data (JSON with quotes and unicode, ': ' and ' #', an empty string, a long line), and a
    topic name that is no simple name (the fallback to ruamel); only custom_data and the
    fallback go through ruamel."""
    import copy
    import json

    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2 import writer as rw

    import mc_sim_bringup.bag_yaml as by

    seen = []

    class Capture(rw.YAML):
        def dump(self, data, stream=None, **kwargs):
            seen.append(copy.deepcopy(data))
            return super().dump(data, stream, **kwargs)

    monkeypatch.setattr(rw, "YAML", Capture)
    long = json.dumps({"description": "Fräsen µm: 'a' \"b\" # c " * 6, "radii": [0.025, 0.0251] * 20})
    cases = [({}, "/mc5/spindle/current"), ({"mc_sim.scenario": long, "mc_sim.x": "a: b # c", "mc_sim.e": ""},
                                            "/mc5/spindle/current"), ({"k": "v"}, "/mc5/odd topic: yes")]
    for i, (custom, odd) in enumerate(cases):
        w = Writer(tmp_path / f"b{i}", version=9, storage_plugin=StoragePlugin.MCAP)
        w.open()
        for key, value in custom.items():
            w.set_custom_data(key, value)
        for name in ("/mc5/nc/setpoints", odd):
            c = w.add_connection(name, "geometry_msgs/msg/Vector3Stamped", typestore=TYPESTORE,
                                 offered_qos_profiles=[LOCKSTEP_OFFERED])
            w.write(c, 5, b"\x00\x01\x00\x00" + bytes(32))
        w.close()
    metadata = [d for d in seen if isinstance(d, dict)]
    assert len(metadata) == 6  # metadata.yaml and the MCAP record of each bag
    calls = []
    ruamel = by._ruamel
    monkeypatch.setattr(by, "_ruamel", lambda data: calls.append(data) or ruamel(data))
    for d in metadata:
        calls.clear()
        assert by.metadata_text(d) == ruamel(d)
        if "odd" not in str(d):  # only custom_data went through ruamel
            assert all(list(c.get("rosbag2_bagfile_information", c)) == ["custom_data"] for c in calls)
