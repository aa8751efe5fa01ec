"""Export bags and data sets to Parquet for pandas / PyTorch users: ``mc-sim export``.

``mc-sim export BAG|DATASET --format parquet --out DIR`` reads with
:func:`mc_sim_diag.bagio.read_bag` (no rclpy; pyarrow is imported only here) and writes
one Parquet file per topic ("signal group"), named after the topic relative to the
machine namespace (``/mc5/spindle/current`` -> ``spindle_current.parquet``,
``/diagnostics`` -> ``diagnostics.parquet``), one row per message, in stamp order:

* every table starts with ``t_s`` (float64, s) and ``stamp_ns`` (int64, ns): the header
  stamp in sim time (the bag time for messages without a header, e.g. ``/clock``);
* topics of the machine's topic table (:mod:`mc_sim_core.topics`): one float64 column
  per signal field, named by its signal (``spindle.I_A``), its unit, meaning and ROS
  field in the Parquet field metadata (``unit``, ``meaning``, ``ros_field``) and in
  ``manifest.json``. Fields the table fills with a constant (0 or NaN, signal ``""``) are
  not columns; the manifest lists them (``constant_fields``);
* ``diagnostic_msgs/DiagnosticArray`` topics (``process/events``, ``/diagnostics``): one
  row per status, with ``msg_index`` (the message's number in the topic), ``frame_id``,
  ``level`` (0 OK, 1 WARN, 2 ERROR, 3 STALE), ``name``, ``message``, ``hardware_id`` and
  ``key_values`` (map string -> string, the values as sent); a message without any
  status is one row with null status fields;
* any other message type: one column per field, nested fields joined by ``.``, times
  (``builtin_interfaces/Time``, ``Duration``) as int64 ``<field>_ns``, arrays as list
  columns (``process/teeth``: ``h`` chip thickness per tooth in m, ``F_c`` force per
  tooth in N, ``velocity`` unused NaN, ``name`` the joint names), sequences of messages
  as JSON text.

A data set of ``mc-sim dataset`` (a directory with ``labels.json``) gives one Parquet
file per topic across all its runs, with an int32 ``run`` column first (the label
``index``; one row group per run, rows in run then stamp order), plus ``labels.parquet``:
one row per run, ``run`` first, then every label (``runout_um`` as a list, ``split``).
``manifest.json`` records the source, the tables with their rows, columns and units, and
for a bag its custom metadata (scenario, machine, sensors), for a data set the provenance
of ``labels.json``.

The export is written into a temporary sibling directory and renamed into place when
complete: an interrupted export leaves no directory that looks finished.
"""

from __future__ import annotations

import argparse
import json
import math
import secrets
import shutil
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_diag.bagio import DIAGNOSTIC_ARRAY, BagData, BagError, _join, _table, read_bag

FORMATS = ("parquet",)
#: Parquet compression of every file (zstd: about a third of the MCAP bag; pandas, polars, DuckDB read it)
COMPRESSION = "zstd"
MANIFEST = "manifest.json"
#: what ``manifest.json`` says it is (``--overwrite`` replaces only directories that say so)
MANIFEST_KIND = "mc-sim export"
#: layout version of the export; bump when tables or columns change meaning
EXPORT_FORMAT = 1

#: raw (non-table) topics whose array fields get names and units: topic -> field -> (column, unit, meaning)
KNOWN_FIELDS: dict[str, dict[str, tuple[str, str, str]]] = {
    "process/teeth": {
        "name": ("name", "", "joint names tooth_1 .. tooth_z"),
        "position": ("h", "m", "ground-truth chip thickness per tooth (> 0: engaged), list of z"),
        "velocity": ("velocity", "-", "unused (NaN), list of z"),
        "effort": ("F_c", "N", "ground-truth cutting force per tooth, list of z"),
    },
}
_TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")


@dataclass(frozen=True)
class Column:
    """One exported column: name, pyarrow type, values (a numpy array or a list), description."""

    name: str
    type: Any
    values: Any
    unit: str = ""
    meaning: str = ""
    ros_field: str = ""


@dataclass
class Table:
    """The rows of one topic: ``t_s`` and ``stamp_ns`` plus :attr:`columns`."""

    name: str
    topic: str
    msgtype: str
    stamp_ns: np.ndarray
    columns: list[Column]
    messages: int
    constant_fields: dict[str, str] = field(default_factory=dict)

    @property
    def rows(self) -> int:
        return int(self.stamp_ns.size)

    def arrow(self, run: int | None = None):
        """The table as a ``pyarrow.Table`` (with an int32 ``run`` column first if given)."""
        pa = _pyarrow()
        cols = [Column("t_s", pa.float64(), self.stamp_ns * 1e-9, "s", "stamp in sim time"),
                Column("stamp_ns", pa.int64(), self.stamp_ns, "ns", "stamp in sim time, exact"), *self.columns]
        if run is not None:
            cols.insert(0, Column("run", pa.int32(), np.full(self.rows, run, np.int32), "-", "run index (labels)"))
        arrays = [pa.array(c.values, type=c.type) for c in cols]
        meta = [{k: v for k, v in (("unit", c.unit), ("meaning", c.meaning), ("ros_field", c.ros_field)) if v}
                for c in cols]
        schema = pa.schema([pa.field(c.name, c.type, metadata=m or None) for c, m in zip(cols, meta)],
                           metadata={"mc_sim.topic": self.topic, "mc_sim.msgtype": self.msgtype})
        return pa.Table.from_arrays(arrays, schema=schema)

    def describe(self) -> dict[str, Any]:
        """The manifest entry (without row counts)."""
        cols = [{"name": "t_s", "unit": "s"}, {"name": "stamp_ns", "unit": "ns"}]
        cols += [{k: v for k, v in (("name", c.name), ("unit", c.unit), ("meaning", c.meaning),
                                    ("ros_field", c.ros_field)) if v} for c in self.columns]
        return {"file": f"{self.name}.parquet", "topic": self.topic, "msgtype": self.msgtype, "columns": cols,
                "constant_fields": self.constant_fields}


def _pyarrow():
    try:
        import pyarrow
    except ImportError:  # pragma: no cover - pyarrow is pinned in requirements.txt
        raise ConfigError("--format", "parquet", "needs the pyarrow package (pip install pyarrow==26.0.1)") from None
    return pyarrow


# ---------------------------------------------------------------------------------------
# one bag -> tables
# ---------------------------------------------------------------------------------------
def relative_topic(topic: str, namespace: str) -> str:
    """``topic`` relative to the machine namespace (``/mc5/process/teeth`` -> ``process/teeth``;
    ``/clock`` -> ``clock``)."""
    prefix = _join(namespace, "")
    return topic[len(prefix):] if namespace and topic.startswith(prefix) else topic.lstrip("/")


def table_name(topic: str, namespace: str) -> str:
    """File stem of a topic: relative to the namespace, ``/`` -> ``_``."""
    return relative_topic(topic, namespace).replace("/", "_")


def bag_tables(data: BagData) -> list[Table]:
    """One :class:`Table` per topic of a bag read with :func:`read_bag`, sorted by name."""
    pa = _pyarrow()
    entries = {_join(data.namespace, tp.name): tp for tp in _table(data.metadata)}
    by_topic: dict[str, list[str]] = {}
    for sig in data.signals:
        by_topic.setdefault(data.topic(sig), []).append(sig)
    out: dict[str, Table] = {}
    for topic, msgtype in sorted(data.topics.items()):
        name = table_name(topic, data.namespace)
        if name in out:
            raise BagError(data.path, f"topics {out[name].topic} and {topic} would both export as {name}.parquet")
        if topic in by_topic:
            tp = entries[topic]
            t = data.t(by_topic[topic][0])
            cols = [Column(f.signal, pa.float64(), data[f.signal], f.unit, f.meaning, f.path)
                    for f in tp.fields if f.signal]
            consts = {f.path: f.meaning for f in tp.fields if not f.signal}
            out[name] = Table(name, topic, msgtype, _ns(t), cols, int(t.size), consts)
        else:
            items = data.raw.get(topic, [])
            conv = diagnostic_table if msgtype == DIAGNOSTIC_ARRAY else message_table
            out[name] = conv(name, topic, msgtype, items, KNOWN_FIELDS.get(relative_topic(topic, data.namespace)))
    return [out[k] for k in sorted(out)]


def _ns(t: np.ndarray) -> np.ndarray:
    """Stamps in s back to the exact int64 ns of the bag (exact below about 10^6 s)."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def diagnostic_table(name: str, topic: str, msgtype: str, items: list[tuple[float, Any]],
                     known: Mapping[str, tuple[str, str, str]] | None = None) -> Table:
    """A DiagnosticArray topic: one row per status (module docstring)."""
    pa = _pyarrow()
    stamps, idx, frame, level, sname, text, hw, kv = [], [], [], [], [], [], [], []
    for i, (t, msg) in enumerate(items):
        sts = list(msg.status) or [None]
        for st in sts:
            stamps.append(t)
            idx.append(i)
            frame.append(msg.header.frame_id)
            if st is None:
                for col in (level, sname, text, hw, kv):
                    col.append(None)
                continue
            lv = st.level
            level.append(int(lv[0] if isinstance(lv, (bytes, bytearray)) else lv))
            sname.append(st.name)
            text.append(st.message)
            hw.append(st.hardware_id)
            kv.append([(p.key, p.value) for p in st.values])
    cols = [Column("msg_index", pa.int64(), idx, "-", "number of the message in the topic (0-based)"),
            Column("frame_id", pa.string(), frame, "", "", "header.frame_id"),
            Column("level", pa.int8(), level, "-", "0 OK, 1 WARN, 2 ERROR, 3 STALE", "status[].level"),
            Column("name", pa.string(), sname, "", "", "status[].name"),
            Column("message", pa.string(), text, "", "", "status[].message"),
            Column("hardware_id", pa.string(), hw, "", "", "status[].hardware_id"),
            Column("key_values", pa.map_(pa.string(), pa.string()), kv, "", "key -> value as sent",
                   "status[].values")]
    return Table(name, topic, msgtype, _ns(np.asarray(stamps, dtype=float)), cols, len(items))


def message_table(name: str, topic: str, msgtype: str, items: list[tuple[float, Any]],
                  known: Mapping[str, tuple[str, str, str]] | None = None) -> Table:
    """Any other message type: one column per (nested) field (module docstring); the
    columns follow the first message, every other must have the same fields and kinds."""
    known = known or {}
    leaves = [list(_flatten(msg)) for _, msg in items]
    first = leaves[0] if leaves else []
    kinds = _column_kinds(first)
    for i, row in enumerate(leaves[1:], 1):
        if [c[:2] for c in row] != [c[:2] for c in first] or _column_kinds(row) != kinds:
            raise BagError(topic, f"message {i} ({msgtype}) has other fields than message 0: cannot be one table")
    cols = []
    for j, (col, ros_field, unit, _) in enumerate(first):
        col, unit, meaning = known.get(ros_field, (col, unit, ""))
        cols.append(Column(col, kinds[j], [row[j][3] for row in leaves], unit, meaning, ros_field))
    return Table(name, topic, msgtype, _ns(np.asarray([t for t, _ in items], dtype=float)), cols, len(items))


def _flatten(msg: Any, prefix: str = "") -> Iterable[tuple[str, str, str, Any]]:
    """(column, ROS field, unit, value) of every leaf of a deserialized message; the header
    stamp is the row's stamp, times become int64 ns."""
    for f in fields(msg):
        if f.name.startswith("__"):
            continue
        v = getattr(msg, f.name)
        path = prefix + f.name
        if path == "header":
            yield "frame_id", "header.frame_id", "", v.frame_id
        elif is_dataclass(v) and getattr(v, "__msgtype__", "") in _TIME_TYPES:
            yield path + "_ns", path, "ns", int(v.sec) * 1_000_000_000 + int(v.nanosec)
        elif is_dataclass(v):
            yield from _flatten(v, path + ".")
        elif isinstance(v, list) and v and is_dataclass(v[0]):
            yield path, path, "JSON", json.dumps([_to_plain(x) for x in v], sort_keys=True)
        else:
            yield path, path, "", v


def _to_plain(msg: Any) -> Any:
    if is_dataclass(msg):
        return {f.name: _to_plain(getattr(msg, f.name)) for f in fields(msg) if not f.name.startswith("__")}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, list):
        return [_to_plain(x) for x in msg]
    if isinstance(msg, float) and not math.isfinite(msg):
        return repr(msg)
    return msg


def _column_kinds(leaves: list[tuple[str, str, str, Any]]) -> list[Any]:
    """The pyarrow type of each leaf value."""
    pa = _pyarrow()
    out = []
    for _, path, _, v in leaves:
        if isinstance(v, (bool, np.bool_)):
            out.append(pa.bool_())
        elif isinstance(v, (int, np.integer)):
            out.append(pa.int64())
        elif isinstance(v, (float, np.floating)):
            out.append(pa.float64())
        elif isinstance(v, str):
            out.append(pa.string())
        elif isinstance(v, (bytes, bytearray)):
            out.append(pa.binary())
        elif isinstance(v, np.ndarray):
            out.append(pa.list_(pa.from_numpy_dtype(v.dtype)))
        elif isinstance(v, list):
            out.append(pa.list_(pa.string() if all(isinstance(x, str) for x in v) else pa.float64()))
        else:
            raise TypeError(f"field {path}: cannot export a {type(v).__name__}")
    return out


# ---------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------
def export(source: str | Path, out: str | Path | None = None, fmt: str = "parquet", *,
           overwrite: bool = False) -> dict[str, Any]:
    """Export a bag or a data set (a directory with ``labels.json``) into directory ``out``
    (default ``<source>-parquet``); returns the manifest (also ``out/manifest.json``).

    Raises:
        ConfigError: unknown format, ``out`` exists (without ``overwrite``, or it is not
            an export), a data set run without its bag.
        BagError: ``source`` is neither a data set nor a readable bag.
    """
    if fmt not in FORMATS:
        raise ConfigError("--format", "", f"unknown format {fmt!r}; allowed: {', '.join(FORMATS)}")
    _pyarrow()
    src = Path(source)
    dest = Path(out) if out is not None else default_out(src)
    _check_dest(dest, overwrite)
    is_dataset = (src / "labels.json").is_file()
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = _fresh_dir(dest, "partial")
    try:
        manifest = _export_dataset(src, tmp) if is_dataset else _export_bag(src, tmp)
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=False) + "\n")
        if dest.exists():
            old = _fresh_dir(dest, "old")
            dest.rename(old / "x")
            tmp.rename(dest)
            shutil.rmtree(old)
        else:
            tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


def default_out(source: str | Path) -> Path:
    """The default output directory of an export: ``<source>-parquet`` beside the source."""
    src = Path(source)
    return src.parent / f"{src.name}-parquet"


def _fresh_dir(dest: Path, what: str) -> Path:
    """A new hidden sibling directory of ``dest`` (mode as the umask gives, unlike mkdtemp's 0700)."""
    for _ in range(100):
        p = dest.parent / f".{dest.name}.{what}-{secrets.token_hex(4)}"
        try:
            p.mkdir()
            return p
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary directory next to {dest}")  # pragma: no cover


def _check_dest(dest: Path, overwrite: bool) -> None:
    if not dest.exists():
        return
    if not overwrite:
        raise ConfigError(str(dest), "--out", "exists already; choose another --out or pass --overwrite")
    if not dest.is_dir():
        raise ConfigError(str(dest), "--out", "exists and is not a directory: not replaced")
    if any(dest.iterdir()):
        try:
            kind = json.loads((dest / MANIFEST).read_text()).get("format")
        except (OSError, ValueError, AttributeError):
            kind = None
        if kind != MANIFEST_KIND:
            raise ConfigError(str(dest), "--out", f"is not an export of mc-sim export (no {MANIFEST}): --overwrite "
                              "replaces only those; choose another --out")


def _header(kind: str, src: Path) -> dict[str, Any]:
    from mc_sim_core import __version__

    return {"format": MANIFEST_KIND, "export_format": EXPORT_FORMAT, "mc_sim_version": __version__,
            "source": str(src), "source_kind": kind}


def _export_bag(bag: Path, dest: Path) -> dict[str, Any]:
    import pyarrow.parquet as pq

    data = read_bag(bag)
    tables = bag_tables(data)
    for t in tables:
        pq.write_table(t.arrow(), dest / f"{t.name}.parquet", compression=COMPRESSION)
    meta = {}
    for k, v in sorted(data.metadata.items()):
        try:
            meta[k] = json.loads(v) if v[:1] in "{[" else v
        except ValueError:
            meta[k] = v
    return {**_header("bag", bag), "namespace": data.namespace, "machine_kind": data.metadata.get("mc_sim.kind"),
            "layout": "one file per topic, one row per message (DiagnosticArray: per status), stamp order",
            "tables": {t.name: {**t.describe(), "rows": t.rows, "messages": t.messages} for t in tables},
            "bag_metadata": meta}


def _export_dataset(root: Path, dest: Path) -> dict[str, Any]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from mc_sim_diag.scoring import bag_of, load_labels

    doc = load_labels(root)
    runs = doc["runs"]
    labels = [{"run": int(r["index"]), **{k: v for k, v in r.items() if k != "index"}} for r in runs]
    pq.write_table(pa.Table.from_pylist(labels), dest / "labels.parquet", compression=COMPRESSION)
    has_bags = any(r.get("bag") for r in runs) or (root / "bags").is_dir()
    bags = [bag_of(root, r) for r in runs] if has_bags else []  # every bag there before anything is read
    writers: dict[str, Any] = {}
    info: dict[str, dict[str, Any]] = {}
    empty: dict[str, Any] = {}
    try:
        for r, bag in zip(runs, bags):
            run = int(r["index"])
            for t in bag_tables(read_bag(bag)):
                entry = info.setdefault(t.name, {**t.describe(), "rows": 0, "messages": 0, "runs": 0})
                if (entry["topic"], entry["msgtype"]) != (t.topic, t.msgtype):
                    raise BagError(bag, f"topic {t.topic} ({t.msgtype}) does not match "
                                   f"{entry['topic']} ({entry['msgtype']}) of the earlier runs")
                entry["rows"] += t.rows
                entry["messages"] += t.messages
                entry["runs"] += 1
                tab = t.arrow(run)
                if not t.rows:
                    empty.setdefault(t.name, tab)
                    continue
                w = writers.get(t.name)
                if w is None:
                    w = writers[t.name] = pq.ParquetWriter(dest / f"{t.name}.parquet", tab.schema,
                                                           compression=COMPRESSION)
                elif not tab.schema.equals(w.schema, check_metadata=False):
                    raise BagError(bag, f"topic {t.topic}: other columns than in the earlier runs "
                                   f"({tab.schema.names} against {w.schema.names})")
                w.write_table(tab)
    finally:
        for w in writers.values():
            w.close()
    for name, tab in empty.items():
        if name not in writers:
            pq.write_table(tab, dest / f"{name}.parquet", compression=COMPRESSION)
    provenance = {k: v for k, v in doc.items() if k != "runs"}
    return {**_header("dataset", root), "runs": len(runs), "runs_with_bags": len(runs) if has_bags else 0,
            "layout": "one file per topic across all runs (column run first, one row group per run, run then "
                      "stamp order), labels.parquet one row per run; join on run",
            "labels": {"file": "labels.parquet", "rows": len(labels), "columns": list(labels[0])},
            "tables": {k: info[k] for k in sorted(info)}, "dataset": provenance}


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------
def cmd_export(args: argparse.Namespace) -> int:
    """``mc-sim export``: export, print one line per table."""
    import time

    t0 = time.perf_counter()
    man = export(args.source, args.out, args.format, overwrite=args.overwrite)
    dest = args.out if args.out is not None else default_out(args.source)
    for name, t in man["tables"].items():
        print(f"  {t['file']}: {t['rows']} rows ({t['topic']}, {t['msgtype']})")
    if "labels" in man:
        print(f"  labels.parquet: {man['labels']['rows']} rows")
        if not man["runs_with_bags"]:
            print("  (the data set has no bags: labels only)")
    print(f"exported {man['source_kind']} {args.source} to {dest}: {len(man['tables'])} topic tables "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``export`` to an ``argparse`` sub-parser set (as ``mc-sim export``)."""
    p = subparsers.add_parser("export", help="export a bag or a data set to Parquet tables (pandas, PyTorch)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("source", type=Path, help="bag directory, or data set directory (with labels.json)")
    p.add_argument("--format", choices=FORMATS, default="parquet", help="output format (default parquet)")
    p.add_argument("--out", type=Path, help="output directory (default: <source>-parquet)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier export at --out")
    p.set_defaults(fn=cmd_export)
    return p


__all__ = ["FORMATS", "Column", "Table", "relative_topic", "table_name", "bag_tables", "diagnostic_table",
           "message_table", "export", "default_out", "cmd_export", "add_parser"]
