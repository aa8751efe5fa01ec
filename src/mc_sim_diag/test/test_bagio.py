"""mc_sim_diag.bagio on a real bag written by `mc-sim run` (Example 2 shortened to 1.2 s)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from mc_sim_core.errors import McSimError
from mc_sim_core.topics import TOPICS
from mc_sim_diag.bagio import BagError, read_bag



def diag_copy(src: Path, dst: Path, t_detect: float = 1.03) -> Path:
    """Copy of bag ``src`` as sqlite3 plus /diagnostics (DiagnosticArray) and a ground-truth topic."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    if (dst / "metadata.yaml").exists():
        return dst
    info = yaml.safe_load((src / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    w = Writer(dst, version=9, storage_plugin=StoragePlugin.SQLITE3)
    w.open()
    for k, v in (info.get("custom_data") or {}).items():
        w.set_custom_data(k, v)
    with AnyReader([src], default_typestore=ts) as r:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts) for c in r.connections}
        for c, ns, raw in r.messages():
            w.write(conns[c.id], ns, raw)
    diag = w.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", typestore=ts)
    truth = w.add_connection("/mc5/truth/h", "std_msgs/msg/Float64MultiArray", typestore=ts)
    Status = T["diagnostic_msgs/msg/DiagnosticStatus"]
    for k in range(121):  # 10 ms
        ns = k * 10_000_000
        t = ns * 1e-9
        status = [Status(level=2 if t >= t_detect else 0, name="mc5/tool_breakage",
                         message="broken" if t >= t_detect else "ok", hardware_id="mc5", values=[]),
                  Status(level=1 if 0.45 <= t < 0.7 else 0, name="mc5/run_out", message="", hardware_id="mc5",
                         values=[])]
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        hdr = T["std_msgs/msg/Header"](stamp=stamp, frame_id="")
        w.write(diag, ns, ts.serialize_cdr(T["diagnostic_msgs/msg/DiagnosticArray"](header=hdr, status=status),
                                           diag.msgtype))
        arr = T["std_msgs/msg/Float64MultiArray"](layout=T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
                                                  data=np.array([t, 2 * t]))
        w.write(truth, ns, ts.serialize_cdr(arr, truth.msgtype))
    w.close()
    return dst


@pytest.fixture(scope="module")
def data(bag):
    return read_bag(bag)


def _counts(bag: Path) -> dict[str, int]:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {x["topic_metadata"]["name"]: x["message_count"] for x in info["topics_with_message_count"]}


def test_round_trip_every_table_signal(bag, data):
    counts = _counts(bag)
    assert data.namespace == "mc5"
    n_signals = 0
    for tp in TOPICS:
        topic = f"/mc5/{tp.name}"
        assert topic in counts
        for f in tp.fields:
            if not f.signal:
                continue
            n_signals += 1
            t, x = data.t(f.signal), data[f.signal]
            assert t.shape == x.shape == (counts[topic],), f.signal
            assert np.all(np.diff(t) > 0), f.signal
            assert np.all(np.isfinite(x)), f.signal
            assert data.unit(f.signal) == f.unit
            assert data.topic(f.signal) == topic
    assert len(data.signals) == n_signals
    t = data.t("spindle.I_A")
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.2)
    assert np.allclose(np.diff(t), 1e-3)
    rpm = data["spindle.omega_SH"][-50:] * 60 / (2 * math.pi)
    assert rpm.mean() == pytest.approx(1200, rel=0.01)
    assert data["nc.v_set"][-1] == pytest.approx(0.024)
    assert set(data.raw) == {"/mc5/process/teeth", "/mc5/process/events"}  # ground truth, not table topics
    assert data.truth_h.shape == data.truth_F_c.shape == (1201, data.truth_h.shape[1]) and data.truth_h.max() > 0
    assert [e["name"] for e in data.fault_events()] == ["cutter/runout", "cutter/tooth_breakage"]


def test_metadata_scenario_and_faults(data):
    assert data.metadata["mc_sim.engine"] == "direct"
    assert json.loads(data.metadata["mc_sim.scenario"])["duration"] == 1.2
    assert data.scenario["name"] == "example2"
    assert data.faults == [{"t": 1.0, "tooth": 5, "type": "tooth_breakage"}]
    assert data.machine["main_drive"]["i_B"] == 1.2


def test_topic_selection_relative_and_absolute(bag):
    d = read_bag(bag, topics=["spindle/current", "/mc5/process/wrench"])
    assert set(d.signals) == {"spindle.I_A", "spindle.I_E", "spindle.I_A_set",
                              "process.Fx", "process.Fy", "process.Fz", "process.M"}
    assert set(d.topics) == {"/mc5/spindle/current", "/mc5/process/wrench"}
    # a file inside the bag directory is accepted too
    mcap = next(bag.glob("*.mcap"))
    assert read_bag(mcap, topics=["feed/x/current"]).signals == ("feed_x.I_MF", "feed_x.I_set")


def test_missing_topic_and_signal_name_path_and_what(bag, data):
    with pytest.raises(BagError) as exc:
        read_bag(bag, topics=["spindle/current", "diagnostics_nope"])
    msg = str(exc.value)
    assert str(bag) in msg and "/mc5/diagnostics_nope" in msg and "spindle/current" in msg
    d = read_bag(bag, topics=["spindle/current"])
    with pytest.raises(BagError, match="feed_x.I_MF.*'/mc5/feed/x/current'"):
        d["feed_x.I_MF"]
    with pytest.raises(BagError, match="process.M"):
        d.require("spindle.I_A", "process.M")
    assert "feed_x.I_MF" not in d and d.get("feed_x.I_MF") is None
    with pytest.raises(BagError, match="not in the topic table"):
        data.t("no.such_signal")


def test_missing_path_and_non_bag_directory(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(BagError, match="does not exist") as exc:
        read_bag(missing)
    assert str(missing) in str(exc.value)
    assert isinstance(exc.value, McSimError)
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "x.txt").write_text("hello")
    with pytest.raises(BagError, match="no metadata.yaml"):
        read_bag(tmp_path / "notabag")
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        read_bag(tmp_path / "notabag" / "x.txt")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(BagError, match="cannot open bag|cannot read bag") as exc:
        read_bag(broken)
    assert str(broken) in str(exc.value)


def test_reading_never_writes(bag):
    before = {p: (p.stat().st_mtime_ns, p.stat().st_size) for p in bag.rglob("*")}
    read_bag(bag, topics=["process/wrench"])
    assert {p: (p.stat().st_mtime_ns, p.stat().st_size) for p in bag.rglob("*")} == before


def test_sqlite3_raw_topics_and_diagnostics(bag, data, tmp_path_factory):
    dst = diag_copy(bag, tmp_path_factory.getbasetemp() / "mc_sim_diag_example2_diag")
    d = read_bag(dst)
    assert d.signals == data.signals
    assert np.array_equal(d["process.M"], data["process.M"])
    assert set(d.raw) == {"/diagnostics", "/mc5/truth/h", "/mc5/process/teeth", "/mc5/process/events"}
    t_truth = [t for t, _ in d.raw["/mc5/truth/h"]]  # no header: bag time stamps
    assert len(t_truth) == 121 and t_truth[-1] == pytest.approx(1.2)
    assert list(d.raw["/mc5/truth/h"][10][1].data) == pytest.approx([0.1, 0.2])
    diags = d.diagnostics()
    assert set(diags) == {"mc5/tool_breakage", "mc5/run_out"}
    tb = diags["mc5/tool_breakage"]
    assert np.all(np.diff(tb.t) > 0) and tb.t[-1] == pytest.approx(1.2)
    assert set(tb.level.tolist()) == {0, 2}
    assert tb.t[np.argmax(tb.level == 2)] == pytest.approx(1.03)
    assert diags["mc5/run_out"].level.max() == 1
    with pytest.raises(BagError, match="/nope"):
        d.diagnostics("/nope")
    assert data.diagnostics() == {}


def test_to_dataframe_optional(data):
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            data.to_dataframe()
    else:  # pragma: no cover - pandas is not part of the venv
        df = data.to_dataframe(["spindle.I_A", "process.M"])
        assert list(df.columns) == ["spindle.I_A", "process.M"] and len(df) == data["process.M"].size
