"""The bags are rosbag2 Jazzy's: metadata.yaml version 9 with every topic's offered QoS
(a YAML list of profiles) and RIHS01 type hash, MCAP channels with ``offered_qos_profiles``
and ``topic_type_hash``, ``ros_distro`` jazzy. Checked with an MCAP reader independent of
rosbags (the ``mcap`` package) and with rosbags' AnyReader; the recorder's QoS and hashes
against what the rmw reports for the graph's publishers."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore

from mc_sim_bringup.bag import LOCKSTEP_OFFERED, JazzyWriter, offered_qos
from mc_sim_bringup.engines.mc5_direct import DirectEngine
from mc_sim_bringup.scenario import load_scenario

from graph_helpers import fresh_domain, short

TS = get_typestore(Stores.ROS2_JAZZY)
INF = {"sec": 9223372036, "nsec": 854775807}
#: LOCKSTEP_QOS as rosbag2 Jazzy writes a profile (metadata version 9)
PROFILE = {"history": "keep_last", "depth": 10000, "reliability": "reliable", "durability": "transient_local",
           "deadline": INF, "lifespan": INF, "liveliness": "automatic", "liveliness_lease_duration": INF,
           "avoid_ros_namespace_conventions": False}


def check_bag(bag: Path, storage: str = "mcap") -> dict[str, dict[str, str]]:
    """Assert the Jazzy fields; returns the MCAP channels' metadata by topic."""
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["ros_distro"] == "jazzy"
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics
    for name, t in topics.items():
        meta = t["topic_metadata"]
        assert meta["offered_qos_profiles"] == [PROFILE], name
        assert meta["type_description_hash"] == TS.hash_rihs01(meta["type"]), name
        assert meta["type_description_hash"].startswith("RIHS01_") and len(meta["type_description_hash"]) == 71
    with AnyReader([bag], default_typestore=TS) as reader:
        assert reader.readers[0].ros_distro == "jazzy"
        for conn in reader.connections:
            assert conn.ext.offered_qos_profiles == [LOCKSTEP_OFFERED], conn.topic
            assert conn.digest == topics[conn.topic]["topic_metadata"]["type_description_hash"]
    if storage == "sqlite3":
        db = sqlite3.connect(next(bag.glob("*.db3")))
        assert db.execute("SELECT ros_distro FROM schema").fetchall() == [("jazzy",)]
        (text,) = db.execute("SELECT metadata FROM metadata").fetchone()
        assert "ros_distro: jazzy" in text
        return {}
    channels: dict[str, dict[str, str]] = {}
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        for cid, ch in summary.channels.items():
            schema = summary.schemas[ch.schema_id]
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}, ch.topic
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == [PROFILE], ch.topic
            assert ch.metadata["topic_type_hash"] == TS.hash_rihs01(schema.name), ch.topic
            assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert summary.statistics.channel_message_counts.get(cid, 0) == topics[ch.topic]["message_count"]
            channels[ch.topic] = dict(ch.metadata)
        assert set(channels) == set(topics)
        assert summary.statistics.message_count == info["message_count"]
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        assert records["rosbag2"]["ROS_DISTRO"] == "jazzy"
        assert yaml.safe_load(records["rosbag2"]["serialized_metadata"])["ros_distro"] == "jazzy"
    return channels


@pytest.mark.parametrize("engine,storage", [("direct", "mcap"), ("direct", "sqlite3"), ("lockstep", "mcap")])
def test_engine_bag_is_rosbag2_jazzy(make_scenario, tmp_path, engine, storage):
    """The direct and lockstep engines' bags (BagSink) offer the graph's QoS on every topic."""
    from mc_sim_bringup.engines.mc5_lockstep import LockstepEngine

    scn = load_scenario(make_scenario("example1", {"duration": 0.05}), bag=tmp_path / "bag", storage=storage)
    (DirectEngine if engine == "direct" else LockstepEngine)(scn).run()
    check_bag(tmp_path / "bag", storage)


def test_offered_qos_of_lockstep_qos():
    """LOCKSTEP_OFFERED, used without rclpy by the engines, is LOCKSTEP_QOS as offered."""
    from mc_sim_core.ros import LOCKSTEP_QOS

    assert offered_qos(LOCKSTEP_QOS) == LOCKSTEP_OFFERED
    assert parse_qos([PROFILE]) == [LOCKSTEP_OFFERED]


def test_recorder_bag_records_the_publishers_qos_and_type_hash(tmp_path):
    """The live recorder's bag: every topic offers what the matched publishers offer (rmw's
    report: reliability, durability, deadline, lifespan, liveliness and lease; history and
    depth, which discovery does not carry, are LOCKSTEP_QOS's) and its topic_type_hash is
    the hash the rmw reports for the publishers' type. ``mc-sim recover`` keeps both."""
    from mc_sim_bringup.graph import InProcessGraph
    from mc_sim_bringup.recover import recover
    from mc_sim_core.ros import LOCKSTEP_QOS

    bag = tmp_path / "bag"
    with InProcessGraph(short("example1", 0.05), bag=bag, domain_id=fresh_domain()) as g:
        assert g.run(wall_limit=120).exit_code == 0
        rec = g.nodes["bag_recorder"]
        published = {topic: rec.get_publishers_info_by_topic(topic) for topic in rec.counts}
    channels = check_bag(bag)
    assert set(channels) == set(published)
    for topic, infos in published.items():
        assert infos, topic
        (recorded,) = parse_qos(channels[topic]["offered_qos_profiles"])
        for info in infos:
            assert str(info.topic_type_hash) == channels[topic]["topic_type_hash"], topic
            q = offered_qos(info.qos_profile)
            assert q._replace(history=recorded.history, depth=recorded.depth) == recorded, (topic, q)
        assert (recorded.history.value, recorded.depth) == (LOCKSTEP_QOS.history.value, LOCKSTEP_QOS.depth)
    out, counts = recover(bag, tmp_path / "recovered")
    assert check_bag(out) == channels


@pytest.mark.parametrize("fast", [False, True])
def test_jazzy_writer_leaves_messages_to_rosbags(tmp_path, fast):
    """JazzyWriter changes only channel and bag metadata: the message records are the plain
    Writer's (fast_write included), so the bags differ only in what they say about topics."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from mc_sim_bringup.bag import fast_write

    out = []
    for cls in (Writer, JazzyWriter):
        w = cls(tmp_path / f"{cls.__name__}{fast}" / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
        w.open()
        c = w.add_connection("/t", "std_msgs/msg/String", typestore=TS, offered_qos_profiles=[LOCKSTEP_OFFERED])
        write = fast_write(w) if fast else w.write
        for i in range(100):
            write(c, 1000 * i, b"\x00\x01\x00\x00" + bytes(8))
        w.close()
        with open(next((tmp_path / f"{cls.__name__}{fast}" / "bag").glob("*.mcap")), "rb") as fh:
            out.append([(m.log_time, m.data) for _, _, m in make_reader(fh).iter_messages()])
    assert out[0] == out[1] and len(out[0]) == 100
