"""`mc-sim export --format parquet`: every message of a bag of each machine kind is one row
with the identical values (checked against the messages as rosbags deserializes them, not
through mc_sim_diag.bagio), the counts per topic agree, a small data set exports with its
labels, and bad input gives clear errors that leave nothing half-written."""

from __future__ import annotations

import json
import math
import operator
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from rosbags.highlevel import AnyReader

from graph_helpers import TS, run_graph, short
from mc_sim_bringup import dataset as ds
from mc_sim_bringup.cli import main as cli_main
from mc_sim_core.errors import ConfigError
from mc_sim_core.machines import machine_kind
from mc_sim_core.topics import machine_topics
from mc_sim_diag.export import export

DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
#: short runs (about 1 s): early feed, fast entry, no set-point change or exit
SMALL = replace(ds.DatasetConfig(), t_feed=0.3, v_min_mm_s=30.0, settle_s=0.1, arm_rev=0.5, stationary_min_s=0.05,
                stationary_min_rev=3.0, change_probability=0.0, exit_probability=0.0, test_fraction=0.5)


def direct_bag(name: str, duration: float, bag: Path) -> Path:
    """A short run of a built-in scenario with the machine's direct engine, recorded."""
    scn = short(name, duration)
    scn = replace(scn, output=replace(scn.output, bag=bag))
    engine, _ = machine_kind(scn.kind).hook("engine")(scn, "direct")
    engine.run(bag=True)
    return bag


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    """An MC5 node-graph bag with /clock, the diagnosis node's /diagnostics and a tooth
    breakage event (0.15 s), a lathe and a five-axis bag of the direct engines."""
    root = tmp_path_factory.mktemp("export_bags")
    scn = short("example2", 0.15)
    scn = replace(scn, timeline=replace(scn.timeline, faults=(replace(scn.timeline.faults[0], t=0.1),)))
    res = run_graph(scn, root / "mc5", diagnosis=True)
    assert res.exit_code == 0
    return {"mc5": root / "mc5", "lathe": direct_bag("lathe_b8", 0.3, root / "lathe"),
            "five_axis": direct_bag("five_axis_s1", 0.2, root / "five_axis")}


def read(bag: Path) -> dict[str, list]:
    """Every topic of the bag (also those without messages) -> [(bag time, message)], by rosbags."""
    with AnyReader([bag], default_typestore=TS) as reader:
        out: dict[str, list] = {c.topic: [] for c in reader.connections}
        for conn, ts, raw in reader.messages():
            out[conn.topic].append((ts, reader.deserialize(raw, conn.msgtype)))
    return out


def _stamp(ts: int, msg) -> int:
    h = getattr(msg, "header", None)
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec) if h is not None else int(ts)


def _get(msg, path: str):
    if path.endswith("]"):
        name, i = path[:-1].split("[")
        return operator.attrgetter(name)(msg)[int(i)]
    return operator.attrgetter(path)(msg)


def _same(a, b) -> bool:
    """Equal values, NaN equal to NaN (floats, lists of floats, strings)."""
    if isinstance(a, (list, tuple, np.ndarray)) or isinstance(b, (list, tuple, np.ndarray)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def check_topic(items: list, rows: list[dict], entry: dict, table_fields: dict) -> None:
    """The rows of one exported topic are its messages in stamp order, value for value."""
    items = sorted(items, key=lambda it: _stamp(*it))  # stable: bag order among equal stamps
    stamps = [_stamp(*it) for it in items]
    assert entry["messages"] == len(items)
    if entry["msgtype"] == DIAGNOSTIC_ARRAY:
        expect = []
        for k, ((_, m), st_ns) in enumerate(zip(items, stamps)):
            for st in m.status or [None]:
                expect.append({"stamp_ns": st_ns, "msg_index": k, "frame_id": m.header.frame_id,
                               "level": None if st is None else int(st.level), "name": st and st.name,
                               "message": st and st.message, "hardware_id": st and st.hardware_id,
                               "key_values": None if st is None else [(p.key, p.value) for p in st.values]})
        assert [{k: r[k] for k in expect[0]} for r in rows] == expect if expect else rows == []
        assert {r["msg_index"] for r in rows} == set(range(len(items)))
        return
    assert len(rows) == len(items) == entry["rows"]
    assert [r["stamp_ns"] for r in rows] == stamps
    assert all(r["t_s"] == s * 1e-9 for r, s in zip(rows, stamps))
    fields = table_fields.get(entry["topic"])
    cols = {c["name"]: c for c in entry["columns"][2:]}
    for r, (_, m) in zip(rows, items):
        if fields is not None:  # a topic of the machine's table: one column per signal field
            for f in fields:
                v = float(_get(m, f.path))
                if f.signal:
                    assert _same(r[f.signal], v), (entry["topic"], f.signal)
                else:  # left out: a constant of the table, 0 or NaN
                    assert v == 0.0 or math.isnan(v), (entry["topic"], f.path, v)
            assert set(cols) == {f.signal for f in fields if f.signal}
        else:
            for name, c in cols.items():
                v = _get(m, c["ros_field"])
                if c.get("unit") == "ns":
                    v = int(v.sec) * 1_000_000_000 + int(v.nanosec)
                assert _same(r[name], list(v) if isinstance(v, np.ndarray) else v), (entry["topic"], name)


def check_export(bag: Path, out: Path, run: int | None = None) -> dict:
    """Every topic of ``bag`` is one table of ``out`` (rows of ``run`` for a data set)."""
    msgs = read(bag)
    man = json.loads((out / "manifest.json").read_text())
    assert {e["topic"] for e in man["tables"].values()} == set(msgs)
    kind = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"][
        "mc_sim.kind"]
    fields = {e["topic"]: tp.fields for e in man["tables"].values() for tp in machine_topics(kind)
              if e["topic"].endswith("/" + tp.name) and e["msgtype"] == tp.msgtype}
    for name, entry in man["tables"].items():
        tab = pq.read_table(out / entry["file"])
        if run is not None:
            assert tab.column_names[0] == "run"
            rows = [r for r in tab.to_pylist() if r["run"] == run]
            n = sum(1 for _ in msgs[entry["topic"]])
            entry = {**entry, "messages": n, "rows": len(rows) if entry["msgtype"] == DIAGNOSTIC_ARRAY else n}
        else:
            rows = tab.to_pylist()
        check_topic(msgs[entry["topic"]], rows, entry, fields)
        for c in entry["columns"]:  # units in the parquet field metadata too
            md = tab.schema.field(c["name"]).metadata or {}
            assert md.get(b"unit", b"").decode() == c.get("unit", "")
    return man


@pytest.mark.parametrize("kind", ["mc5", "lathe", "five_axis"])
def test_bag_round_trip(bags, kind, tmp_path):
    out = tmp_path / "x"
    assert cli_main(["export", str(bags[kind]), "--format", "parquet", "--out", str(out)]) == 0
    man = check_export(bags[kind], out)
    assert man["source_kind"] == "bag" and man["machine_kind"] == kind
    assert man["bag_metadata"]["mc_sim.kind"] == kind and isinstance(man["bag_metadata"]["mc_sim.scenario"], dict)
    names = set(man["tables"])
    assert {"spindle_current", "nc_setpoints"} <= names if kind != "five_axis" else \
        {"feed_x_servo", "truth_tcp", "truth_ball_bar"} <= names
    if kind == "mc5":  # the graph's /clock, /diagnostics and the ground truth with a breakage
        assert {"clock", "diagnostics", "process_teeth", "process_events"} <= names
        ev = pq.read_table(out / "process_events.parquet").to_pylist()
        assert [e["name"] for e in ev] == ["cutter/runout", "cutter/tooth_breakage"]
        assert dict(ev[1]["key_values"])["tooth"] == "5" and ev[1]["level"] == 2
        teeth = pq.read_table(out / "process_teeth.parquet")
        assert teeth.schema.field("h").metadata[b"unit"] == b"m" and len(teeth["h"][0]) == 6
        cur = pq.read_table(out / "spindle_current.parquet")
        assert cur.schema.field("spindle.I_A").metadata[b"unit"] == b"A"
        assert man["tables"]["spindle_current"]["constant_fields"] == {}
        assert man["tables"]["feed_x_current"]["constant_fields"] == {"vector.z": "0 (unused)"}


def test_errors_leave_nothing_half_written(bags, tmp_path, capsys):
    bag = str(bags["lathe"])
    assert cli_main(["export", str(tmp_path / "nope")]) == 2
    assert "no such bag" in capsys.readouterr().err
    (tmp_path / "plain").mkdir()
    assert cli_main(["export", str(tmp_path / "plain"), "--out", str(tmp_path / "o1")]) == 2
    assert "not a rosbag2 bag directory (no metadata.yaml)" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli_main(["export", bag, "--format", "csv", "--out", str(tmp_path / "o2")])
    assert exc.value.code == 2 and "invalid choice: 'csv'" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="unknown format 'csv'; allowed: parquet"):
        export(bag, tmp_path / "o2", "csv")
    # an existing directory: refused without --overwrite; --overwrite replaces only an export
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    assert cli_main(["export", bag, "--out", str(other)]) == 2
    assert "exists already; choose another --out or pass --overwrite" in capsys.readouterr().err
    assert cli_main(["export", bag, "--out", str(other), "--overwrite"]) == 2
    assert "is not an export of mc-sim export" in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "keep" and sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    out = tmp_path / "exp"
    assert cli_main(["export", bag, "--out", str(out)]) == 0
    first = (out / "spindle_current.parquet").read_bytes()
    assert cli_main(["export", bag, "--out", str(out)]) == 2
    assert cli_main(["export", bag, "--out", str(out), "--overwrite"]) == 0
    assert (out / "spindle_current.parquet").read_bytes() == first  # the same bytes again
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no partial dirs
    (tmp_path / "ref").mkdir()
    assert out.stat().st_mode == (tmp_path / "ref").stat().st_mode  # an ordinary directory, not mkdtemp's 0700


def test_dataset_export(tmp_path, capsys):
    """Two runs with bags: one table per topic across the runs, each run's rows equal to
    its bag's messages; labels.parquet equal to labels.json; a missing bag fails cleanly."""
    root = tmp_path / "set"
    ds.generate(2, 5, out=root, bags=True, workers=1, cfg=SMALL)
    out = tmp_path / "set-parquet"
    assert cli_main(["export", str(root)]) == 0  # default --out: <source>-parquet
    doc = json.loads((root / "labels.json").read_text())
    man = None
    for r in doc["runs"]:
        man = check_export(root / "bags" / f"run_{r['index']:04d}", out, run=r["index"])
    labels = pq.read_table(out / "labels.parquet").to_pylist()
    assert [{("index" if k == "run" else k): v for k, v in row.items()} for row in labels] == doc["runs"]
    assert {row["split"] for row in labels} <= {"train", "test"}
    assert man["source_kind"] == "dataset" and man["runs"] == man["runs_with_bags"] == 2
    assert man["dataset"]["seed"] == 5 and man["dataset"]["generator_format"] == ds.GENERATOR_FORMAT
    teeth = pq.read_table(out / "process_teeth.parquet")
    assert teeth.column_names[:3] == ["run", "t_s", "stamp_ns"]
    z = {r["index"]: r["z"] for r in doc["runs"]}
    assert all(len(h) == z[k] for k, h in zip(teeth["run"].to_pylist(), teeth["h"].to_pylist()))
    assert pq.ParquetFile(out / "spindle_current.parquet").num_row_groups == 2  # one per run
    capsys.readouterr()
    shutil.rmtree(root / "bags" / "run_0001")
    assert cli_main(["export", str(root), "--out", str(tmp_path / "again")]) == 2
    assert "runs[1].bag" in capsys.readouterr().err
    assert not (tmp_path / "again").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
