"""Read mc-sim rosbag2 bags into numpy arrays (for notebooks, plots and tests).

A bag written by ``mc-sim run`` (or recorded from the ROS nodes) holds the topics of
:data:`mc_sim_core.topics.TOPICS` under a machine namespace (``/mc5/...``).
:func:`read_bag` opens it read-only with :class:`rosbags.highlevel.AnyReader` (mcap or
sqlite3 storage, ROS 2 Jazzy message types) and splits every known topic into one array
per signal, e.g. ``/mc5/spindle/current`` into ``spindle.I_A``, ``spindle.I_E`` and
``spindle.I_A_set``::

    from mc_sim_diag.bagio import read_bag

    data = read_bag("runs/example1")
    t, i_a = data.t("spindle.I_A"), data["spindle.I_A"]      # s, A
    data.signals                      # ('nc.x_set', ..., 'process.M', ...)
    data.unit("process.M")            # 'N·m'
    data.scenario["faults"]           # parsed from metadata custom_data mc_sim.scenario
    data.raw["/diagnostics"]          # [(t, msg), ...] for topics not in the table

Times are header stamps in s (for messages without a header: the bag time stamp).
Values are in the SI units of the topic table. Topics not in the table (ground truth,
``diagnostic_msgs/msg/DiagnosticArray``, ...) are kept as deserialized messages in
:attr:`BagData.raw`; :meth:`BagData.diagnostics` turns DiagnosticArray topics into level
arrays. Nothing is ever written to the bag.
"""

from __future__ import annotations

import json
import operator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from mc_sim_core.errors import McSimError
from mc_sim_core.machines import DEFAULT_KIND, MACHINES
from mc_sim_core.topics import TOPICS, Topic, machine_topics

DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
#: DiagnosticStatus levels (diagnostic_msgs): OK, WARN, ERROR, STALE.
LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


class BagError(McSimError):
    """A bag is missing, unreadable, or lacks a topic / signal that was asked for.

    Args:
        path: the bag path.
        message: what is missing or wrong.
    """

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")


@dataclass
class Diagnostic:
    """Level history of one DiagnosticStatus name.

    Attributes:
        name: status name.
        t: message times in s, ascending.
        level: level per message: 0 OK, 1 WARN, 2 ERROR, 3 STALE.
        message: the status message text per message.
    """

    name: str
    t: np.ndarray
    level: np.ndarray
    message: list[str]


@dataclass(frozen=True)
class Coverage:
    """Which ticks (samples on the period grid ``k * period``) of one topic a bag holds.

    Attributes:
        topic: full topic name.
        present: ticks with at least one message, in ``0 .. expected - 1``.
        expected: ticks of the run (``duration / period + 1``; the newest tick seen if
            the bag names no duration).
        missing: inclusive tick ranges ``(k0, k1)`` without a message.
        period: tick period in s.
    """

    topic: str
    present: int
    expected: int
    missing: tuple[tuple[int, int], ...]
    period: float

    @property
    def complete(self) -> bool:
        return not self.missing

    def describe(self, max_ranges: int = 6) -> str:
        """One line, e.g. ``topic /x: 1639 of 1701 ticks, missing 1505-1569 (1.505-1.569 s)``."""
        if self.present == 0:
            return f"topic {self.topic}: 0 of {self.expected} ticks (no message)"
        if self.complete:
            return f"topic {self.topic}: {self.present} of {self.expected} ticks"
        rng = [f"{a}" if a == b else f"{a}-{b}" for a, b in self.missing[:max_ranges]]
        secs = [f"{a * self.period:.6g}" if a == b else f"{a * self.period:.6g}-{b * self.period:.6g}"
                for a, b in self.missing[:max_ranges]]
        more = f" and {len(self.missing) - max_ranges} more gaps" if len(self.missing) > max_ranges else ""
        return (f"topic {self.topic}: {self.present} of {self.expected} ticks, missing {', '.join(rng)}{more} "
                f"({', '.join(secs)} s)")


def missing_ranges(ticks: np.ndarray, expected: int) -> tuple[tuple[int, int], ...]:
    """Inclusive ranges of ``0 .. expected - 1`` that are not in ``ticks`` (any order, repeats allowed)."""
    have = np.zeros(max(expected, 0), bool)
    k = ticks[(ticks >= 0) & (ticks < expected)]
    have[k] = True
    miss = ~have
    if not miss.any():
        return ()
    d = np.diff(np.r_[0, miss.astype(np.int8), 0])
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return tuple((int(a), int(b)) for a, b in zip(starts, ends))


@dataclass
class BagData:
    """Signals of one bag as numpy arrays.

    Attributes:
        path: bag directory.
        namespace: machine namespace of the known topics (``"mc5"``; ``""`` for none).
        metadata: the bag's ``custom_data`` (string key/values, e.g. ``mc_sim.scenario``).
        topics: every topic of the bag (those read) -> ROS message type.
        raw: topics not in the topic table -> list of ``(t in s, message)``.
    """

    path: Path
    namespace: str
    metadata: dict[str, str]
    topics: dict[str, str]
    raw: dict[str, list[tuple[float, Any]]] = field(default_factory=dict)
    _values: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    _times: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    _topic_of: dict[str, str] = field(default_factory=dict, repr=False)
    _units: dict[str, str] = field(default_factory=dict, repr=False)

    @property
    def signals(self) -> tuple[str, ...]:
        """Names of all signals read (``<model>.<state>``), sorted."""
        return tuple(sorted(self._values))

    def __contains__(self, signal: object) -> bool:
        return signal in self._values

    def __getitem__(self, signal: str) -> np.ndarray:
        """Samples of ``signal`` (SI units, see :meth:`unit`)."""
        self._need(signal)
        return self._values[signal]

    def get(self, signal: str, default: Any = None) -> Any:
        """Samples of ``signal``, or ``default`` if the bag does not carry it."""
        return self._values.get(signal, default)

    def t(self, signal: str) -> np.ndarray:
        """Header-stamp times in s of the samples of ``signal``."""
        self._need(signal)
        return self._times[signal]

    def unit(self, signal: str) -> str:
        """Unit of ``signal`` as in the topic table (``"A"``, ``"rad/s"``, ...)."""
        self._need(signal)
        return self._units[signal]

    def topic(self, signal: str) -> str:
        """Full topic name the signal was read from."""
        self._need(signal)
        return self._topic_of[signal]

    def require(self, *signals: str) -> None:
        """Raise :class:`BagError` naming every one of ``signals`` that the bag lacks."""
        missing = [s for s in signals if s not in self._values]
        if missing:
            raise BagError(self.path, "missing " + ", ".join(f"signal {s!r} (topic {_expected_topic(self, s)})"
                                                             for s in missing))

    def _need(self, signal: str) -> None:
        if signal not in self._values:
            self.require(signal)

    @property
    def scenario(self) -> dict[str, Any] | None:
        """The scenario (parsed ``mc_sim.scenario`` metadata), or None if absent/invalid."""
        return self._json("mc_sim.scenario")

    @property
    def machine(self) -> dict[str, Any] | None:
        """The machine parameters (parsed ``mc_sim.machine`` metadata), or None."""
        return self._json("mc_sim.machine")

    def _json(self, key: str) -> dict[str, Any] | None:
        text = self.metadata.get(key)
        if not text:
            return None
        try:
            value = json.loads(text)
        except ValueError:
            return None
        return value if isinstance(value, dict) else None

    @property
    def faults(self) -> list[dict[str, Any]]:
        """Fault events of the scenario (``[{"type": ..., "t": s, ...}]``), sorted by time."""
        faults = (self.scenario or {}).get("faults") or []
        return sorted((f for f in faults if isinstance(f, dict) and "t" in f), key=lambda f: float(f["t"]))

    def _truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        topic = _join(self.namespace, "process/teeth")
        if topic not in self.raw:
            raise BagError(self.path, f"missing ground-truth topic {topic!r} (sensor_msgs/msg/JointState)")
        items = self.raw[topic]
        z = max((len(m.position) for _, m in items), default=0)
        bad = sum(1 for _, m in items if len(m.position) != z or len(m.effort) != z)
        if bad:
            raise BagError(self.path, f"malformed ground truth on {topic}: {bad} of {len(items)} messages have not "
                           f"{z} teeth in position and effort")
        t = np.array([ts for ts, _ in items], dtype=float)
        h = np.array([list(m.position) for _, m in items], dtype=float).reshape(len(items), z)
        fc = np.array([list(m.effort) for _, m in items], dtype=float).reshape(len(items), z)
        return t, h, fc

    @property
    def truth_t(self) -> np.ndarray:
        """Stamps (s) of the ground truth per tooth, shape (n,)."""
        return self._truth()[0]

    @property
    def truth_h(self) -> np.ndarray:
        """Ground-truth chip thickness per tooth, m, shape (n, z) (``process/teeth``)."""
        return self._truth()[1]

    @property
    def truth_F_c(self) -> np.ndarray:
        """Ground-truth cutting force per tooth, N, shape (n, z) (``process/teeth``)."""
        return self._truth()[2]

    def fault_events(self) -> list[dict[str, Any]]:
        """Ground-truth events of ``process/events`` in time order: one dict per status with
        ``stamp`` (s), ``name``, ``level``, ``message`` and its key-values: numbers (``t`` in
        s; ``tooth`` and ``side`` whole; run-out values ``r_i``/``runout_i`` in m; an axis
        fault's values, ramp and ``<field>_before``/``_after`` in SI units), and the texts
        ``origin``, ``type`` and ``axis``."""
        topic = _join(self.namespace, "process/events")
        if topic not in self.raw:
            raise BagError(self.path, f"missing ground-truth topic {topic!r} (diagnostic_msgs/msg/DiagnosticArray)")
        out = []
        for ts, msg in self.raw[topic]:
            for st in msg.status:
                ev: dict[str, Any] = {"stamp": ts, "name": st.name, "message": st.message,
                                      "level": int(st.level[0] if isinstance(st.level, (bytes, bytearray)) else st.level)}
                for kv in st.values:
                    ev[kv.key] = int(kv.value) if kv.key in ("tooth", "side") else kv.value \
                        if kv.key in ("origin", "type", "axis") else float(kv.value)
                out.append(ev)
        return out

    def diagnostics(self, topic: str | None = None) -> dict[str, Diagnostic]:
        """Level histories of the DiagnosticArray topic(s), keyed by status name.

        Args:
            topic: one DiagnosticArray topic; default: all of them (``/diagnostics``, ...)
                except the ground-truth ``process/events``.

        Returns:
            ``{status name: Diagnostic}``; empty if the bag has no DiagnosticArray topic.
        """
        names = [topic] if topic is not None else [k for k, v in self.topics.items()
                                                   if v == DIAGNOSTIC_ARRAY and not k.endswith("/process/events")]
        hist: dict[str, tuple[list[float], list[int], list[str]]] = {}
        for name in names:
            if name not in self.raw:
                raise BagError(self.path, f"missing topic {name!r} ({DIAGNOSTIC_ARRAY})")
            for t, msg in self.raw[name]:
                for st in msg.status:
                    h = hist.setdefault(st.name, ([], [], []))
                    h[0].append(t)
                    h[1].append(int(st.level[0] if isinstance(st.level, (bytes, bytearray)) else st.level))
                    h[2].append(st.message)
        out = {}
        for name, (ts, lv, ms) in hist.items():
            order = np.argsort(np.asarray(ts), kind="stable")
            out[name] = Diagnostic(name, np.asarray(ts)[order], np.asarray(lv, dtype=np.int64)[order],
                                   [ms[i] for i in order])
        return out

    # ----------------------------------------------------------- ticks and coverage

    def tick_period(self) -> float:
        """Tick period in s: the recorder's communication step (node-graph bags), else the
        sampling period of the metadata (``mc_sim.comm_step`` / ``mc_sim.period``), else the
        median stamp spacing of the fullest table topic."""
        for key in ("mc_sim.comm_step", "mc_sim.period"):
            try:
                v = float(self.metadata.get(key, "nan"))
            except ValueError:
                continue
            if np.isfinite(v) and v > 0:
                return v
        ts = [t for t in self._times.values() if t.size > 1]
        if ts:
            d = np.diff(max(ts, key=len))
            d = d[d > 0]
            if d.size:
                return float(np.median(d))
        raise BagError(self.path, "cannot tell the tick period (no mc_sim.period metadata, < 2 samples per topic)")

    def n_ticks(self) -> int:
        """Ticks the run should have: ``duration / period + 1`` from the scenario metadata,
        else one past the newest tick any table topic holds."""
        period = self.tick_period()
        dur = (self.scenario or {}).get("duration")
        if isinstance(dur, (int, float)) and not isinstance(dur, bool) and np.isfinite(dur) and dur > 0:
            return int(round(float(dur) / period)) + 1
        last = [t[-1] for t in self._times.values() if t.size]
        last += [items[-1][0] for items in self.raw.values() if items]
        return int(round(max(last) / period)) + 1 if last else 0

    def ticks(self, signal: str) -> np.ndarray:
        """Tick index ``round(t / period)`` of every sample of ``signal``."""
        return np.rint(self.t(signal) / self.tick_period()).astype(np.int64)

    def on_grid(self, signal: str, n: int | None = None) -> np.ndarray:
        """Samples of ``signal`` on the tick grid ``0 .. n - 1`` (default :meth:`n_ticks`),
        NaN where the bag has no message; a signal the bag lacks is all NaN."""
        n = self.n_ticks() if n is None else n
        out = np.full(n, np.nan)
        if signal in self._values:
            k = self.ticks(signal)
            ok = (k >= 0) & (k < n)
            out[k[ok]] = self._values[signal][ok]
        return out

    def truth_on_grid(self, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Ground truth (h, F_c) per tooth on the tick grid, shape (n, z), NaN rows where missing."""
        n = self.n_ticks() if n is None else n
        t, h, fc = self._truth()
        z = h.shape[1] if h.ndim == 2 else 0
        H, F = np.full((n, z), np.nan), np.full((n, z), np.nan)
        k = np.rint(t / self.tick_period()).astype(np.int64)
        ok = (k >= 0) & (k < n)
        H[k[ok]], F[k[ok]] = h[ok], fc[ok]
        return H, F

    def coverage(self, topics: Iterable[str] | None = None, n: int | None = None) -> list[Coverage]:
        """Tick coverage of the per-tick topics (the machine's topic table and the ground
        truth ``process/teeth``): every one the bag should hold unless ``topics`` is given,
        over ``n`` ticks (default :meth:`n_ticks`). A table topic absent from the bag
        counts as 0 ticks."""
        period = self.tick_period()
        n = self.n_ticks() if n is None else n
        if topics is None:
            names = [_join(self.namespace, tp.name) for tp in _table(self.metadata) if any(f.signal for f in tp.fields)]
            teeth = _join(self.namespace, "process/teeth")
            if teeth in self.topics:
                names.append(teeth)
        else:
            names = [tp if tp.startswith("/") else _join(self.namespace, tp) for tp in topics]
        out = []
        for name in names:
            if name in self.raw:
                k = np.rint(np.array([ts for ts, _ in self.raw[name]], dtype=float) / period).astype(np.int64)
            else:
                sig = next((s for s, tp in self._topic_of.items() if tp == name), None)
                k = self.ticks(sig) if sig is not None else np.zeros(0, np.int64)
            miss = missing_ranges(k, n)
            present = int(np.unique(k[(k >= 0) & (k < n)]).size)
            out.append(Coverage(name, present, n, miss, period))
        return out

    def gaps(self, n: int | None = None) -> list[str]:
        """One line per per-tick topic with missing ticks of ``0 .. n - 1`` (default
        :meth:`n_ticks`); empty: the bag is complete."""
        return [c.describe() for c in self.coverage(n=n) if not c.complete]

    def to_dataframe(self, signals: Iterable[str] | None = None):
        """The signals as a pandas DataFrame indexed by time in s (outer join on the stamps).

        Raises:
            ImportError: pandas is not installed (it is not a dependency of mc-sim).
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("BagData.to_dataframe() needs pandas (pip install pandas)") from exc
        names = list(signals) if signals is not None else list(self.signals)
        self.require(*names)
        series = [pd.Series(self._values[s], index=pd.Index(self._times[s], name="t"), name=s) for s in names]
        return pd.concat(series, axis=1) if series else pd.DataFrame()


def _table(metadata: dict[str, str]) -> tuple[Topic, ...]:
    """The topic table of the bag's machine kind (``mc_sim.kind``; default the MC5)."""
    kind = metadata.get("mc_sim.kind", DEFAULT_KIND)
    return machine_topics(kind) if kind in MACHINES else TOPICS


def _expected_topic(data: BagData, signal: str) -> str:
    for tp in _table(data.metadata):
        if any(f.signal == signal for f in tp.fields):
            return repr(_join(data.namespace, tp.name))
    return "unknown: not in the topic table"


def _join(namespace: str, name: str) -> str:
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"


def _match(topic: str, msgtype: str, table: tuple[Topic, ...] = TOPICS) -> tuple[str, Topic] | None:
    """(namespace, table entry) if ``topic`` is ``/<ns>/<table name>`` with the table's type."""
    for tp in table:
        if msgtype != tp.msgtype:
            continue
        if topic == "/" + tp.name:
            return "", tp
        suffix = "/" + tp.name
        if topic.endswith(suffix) and topic.startswith("/"):
            return topic[1:-len(suffix)], tp
    return None


def _getter(path: str):
    """Accessor of a message field path such as ``vector.x`` or ``velocity[1]``."""
    if path.endswith("]"):
        name, idx = path[:-1].split("[")
        i = int(idx)
        get = operator.attrgetter(name)
        return lambda msg: get(msg)[i]
    return operator.attrgetter(path)


def _stamp(msg: Any, bag_ns: int) -> int:
    header = getattr(msg, "header", None)
    if header is not None and hasattr(header, "stamp"):
        return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return int(bag_ns)


def _bag_dir(path: Path) -> Path:
    if not path.exists():
        raise BagError(path, "no such bag (path does not exist)")
    if path.is_file():
        if path.name == "metadata.yaml" or (path.parent / "metadata.yaml").exists():
            return path.parent
        raise BagError(path, "not a rosbag2 bag: pass the bag directory (the one holding metadata.yaml)")
    if not (path / "metadata.yaml").exists():
        raise BagError(path, "not a rosbag2 bag directory (no metadata.yaml)")
    return path


def _custom_data(bag: Path, reader: Any) -> dict[str, str]:
    """``custom_data`` of metadata.yaml (rosbags has no public accessor for it)."""
    storage = getattr(reader.readers[0], "storage", None)
    custom = getattr(getattr(storage, "metadata", None), "custom", None)
    if custom is None:
        import yaml

        info = (yaml.safe_load((bag / "metadata.yaml").read_text()) or {}).get("rosbag2_bagfile_information", {})
        custom = info.get("custom_data")
    return {str(k): str(v) for k, v in (custom or {}).items()}


def read_bag(path: str | Path, topics: Sequence[str] | None = None, *, namespace: str | None = None) -> BagData:
    """Read a bag's signals into numpy arrays.

    Args:
        path: rosbag2 bag directory (or a file inside it).
        topics: topics to read, absolute (``/mc5/spindle/current``, ``/diagnostics``) or
            relative to the namespace (``spindle/current``); default: all. Every one must
            exist in the bag.
        namespace: machine namespace of the table topics; default: found from the bag
            (an error if the bag holds several machines).

    Returns:
        :class:`BagData` with one array per signal of every table topic read, and the
        other topics' messages in ``raw``.

    Raises:
        BagError: missing path, not a bag, unreadable bag, an asked-for topic missing,
            or an ambiguous namespace.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    given = Path(path)
    bag = _bag_dir(given)
    try:
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for bad bags
        raise BagError(bag, f"cannot open bag: {exc}") from exc
    try:
        custom = _custom_data(bag, reader)
        all_topics = {c.topic: c.msgtype for c in reader.connections}
        table = _table(custom)
        matches = {tp: m for tp, typ in all_topics.items() if (m := _match(tp, typ, table)) is not None}
        spaces = sorted({m[0] for m in matches.values()})
        if namespace is None:
            if len(spaces) > 1:
                raise BagError(bag, f"topics of several namespaces {spaces}; pass namespace=")
            ns = spaces[0] if spaces else ""
        else:
            ns = namespace.strip("/")
        matches = {tp: m for tp, m in matches.items() if m[0] == ns}

        if topics is not None:
            wanted = {tp if tp.startswith("/") else _join(ns, tp) for tp in topics}
            missing = sorted(wanted - set(all_topics))
            if missing:
                raise BagError(bag, "missing topic(s) " + ", ".join(missing)
                               + f" (the bag has: {', '.join(sorted(all_topics)) or 'no topics'})")
        else:
            wanted = set(all_topics)

        data = BagData(path=bag, namespace=ns, metadata=custom,
                       topics={tp: typ for tp, typ in all_topics.items() if tp in wanted})
        conns = [c for c in reader.connections if c.topic in wanted]
        stamps: dict[str, list[int]] = {}
        columns: dict[str, list[list[float]]] = {}
        getters: dict[str, list[tuple[str, Any]]] = {}
        paths: dict[str, tuple[str, list[str]]] = {}
        for tp_name, (_, tp) in matches.items():
            if tp_name in wanted:
                sel = [f for f in tp.fields if f.signal]
                getters[tp_name] = [(f.signal, _getter(f.path)) for f in sel]
                paths[tp_name] = (all_topics[tp_name], [f.path for f in sel])
                stamps[tp_name] = []
                columns[tp_name] = [[] for _ in sel]
                for f in sel:
                    data._topic_of[f.signal] = tp_name
                    data._units[f.signal] = f.unit
        # the table topics in bulk where their layout allows (mcap_columns), the rest one by one
        from mc_sim_diag.mcap_columns import read_columns

        counts = {tp: sum(int(getattr(c, "msgcount", -1)) for c in reader.connections if c.topic == tp)
                  for tp in paths}
        bulk = read_columns(bag, paths, counts) if paths else None
        if bulk is not None:
            for tp_name, (st, cols) in bulk.items():
                stamps[tp_name] = st
                columns[tp_name] = cols
            conns = [c for c in conns if c.topic not in bulk]
        for conn, bag_ns, raw in reader.messages(connections=conns) if conns else ():
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise BagError(bag, f"cannot decode a {conn.msgtype} message on {conn.topic}: {exc}") from exc
            ns_stamp = _stamp(msg, bag_ns)
            if conn.topic in getters:
                try:
                    values = [float(get(msg)) for _, get in getters[conn.topic]]
                except (IndexError, AttributeError, TypeError, ValueError) as exc:
                    raise BagError(bag, f"malformed {conn.msgtype} message on {conn.topic}: {exc}") from exc
                stamps[conn.topic].append(ns_stamp)
                for col, v in zip(columns[conn.topic], values):
                    col.append(v)
            else:
                data.raw.setdefault(conn.topic, []).append((ns_stamp * 1e-9, msg))
    except BagError:
        raise
    except Exception as exc:
        raise BagError(bag, f"cannot read bag: {exc}") from exc
    finally:
        reader.close()

    for tp_name, gets in getters.items():
        st = np.asarray(stamps[tp_name], dtype=np.int64)
        order = np.argsort(st, kind="stable")
        t = st[order] * 1e-9
        for (signal, _), col in zip(gets, columns[tp_name]):
            data._values[signal] = np.asarray(col, dtype=float)[order]
            data._times[signal] = t
    for tp_name, items in data.raw.items():
        items.sort(key=lambda x: x[0])
    for tp_name in data.topics:
        if tp_name not in getters and tp_name not in data.raw:
            data.raw[tp_name] = []  # a table-less topic without messages
    return data
