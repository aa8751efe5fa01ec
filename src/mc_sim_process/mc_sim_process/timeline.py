"""The NC program of a scenario: set-point timeline and fault events (pure, no ROS).

The one source of truth of set points and faults for the engines and the nodes:

* :func:`parse_setpoints`, :func:`parse_cut` (and :func:`~mc_sim_process.faults.parse_faults`)
  validate a scenario's ``setpoints`` and ``faults``;
* :func:`to_parameter` / :func:`from_parameter` are the one serialisation pair by which the
  graph hands a parsed timeline to its nodes (``nc_program`` and ``cutting_process`` get the
  same ``timeline`` parameter), and back;
* times become integer step indices once (:meth:`Timeline.tables`,
  :func:`~mc_sim_core.steps.step_index`), and :func:`setpoint_at` is the one function that
  says which set point is in force at step k: the compiled loops call it, and so do the
  lockstep engines and ``nc_program`` (through :meth:`Timeline.setpoint_at_step`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_core.jit import inline_kernel, kernel
from mc_sim_core.steps import step_index
from mc_sim_core.yamlio import check_keys, number_in, parse_yaml_text, require_list, require_mapping
from mc_sim_process.faults import ToothBreakage, fault_mapping, parse_faults


@dataclass(frozen=True)
class SpindleStep:
    """Spindle speed set point ``rpm`` (at the spindle) from time ``t`` (s) on."""

    t: float
    rpm: float


@dataclass(frozen=True)
class FeedSegment:
    """Table feed velocity set point ``velocity`` (m/s) from time ``t`` (s) on.

    The position set point ``x_set`` is the integral of the velocity set point, starting at 0.
    """

    t: float
    velocity: float


@dataclass(frozen=True)
class CutStep:
    """Turning: depth of cut ``depth`` (m) and feed per revolution ``feed`` (m/rev) from
    time ``t`` (s) on; depth 0 = the tool is out of the workpiece."""

    t: float
    depth: float
    feed: float


@dataclass(frozen=True)
class Timeline:
    """Set points and faults of one run, with step-index tables for the kernels.

    Attributes:
        spindle: spindle speed steps, ascending in time.
        feed_x: feed velocity segments of the x axis, ascending in time.
        faults: fault events, ascending in time.
    """

    spindle: tuple[SpindleStep, ...]
    feed_x: tuple[FeedSegment, ...]
    faults: tuple  # ToothBreakage (milling), InsertFracture (turning) or AxisFault (feed axes) events
    cut: tuple[CutStep, ...] = ()  # turning only

    def tables(self, dt: float, motor_per_spindle: float) -> dict[str, np.ndarray]:
        """Arrays for the step loop.

        Args:
            dt: integration step in s.
            motor_per_spindle: total ratio motor speed / spindle speed (i_B i_G).

        Returns:
            ``sp_k`` (int64 step index of each spindle step), ``sp_w`` (motor speed set
            point rad/s), ``fx_k`` (step index of each feed segment), ``fx_x0`` (position
            set point at segment start, m), ``fx_v`` (velocity, m/s), ``brk_k`` and
            ``brk_tooth`` (breakage step and 0-based tooth index), ``cut_k`` (step index
            of each turning cut step), ``cut_d`` (depth, m), ``cut_f`` (feed, m/rev).
        """
        sp_k = np.array([step_index(s.t, dt) for s in self.spindle], dtype=np.int64)
        sp_w = np.array([s.rpm * 2.0 * math.pi / 60.0 * motor_per_spindle for s in self.spindle])
        fx_k = np.array([step_index(s.t, dt) for s in self.feed_x], dtype=np.int64)
        fx_v = np.array([s.velocity for s in self.feed_x], dtype=np.float64)
        fx_x0 = np.zeros(len(fx_k))
        for i in range(1, len(fx_k)):
            fx_x0[i] = fx_x0[i - 1] + fx_v[i - 1] * (fx_k[i] - fx_k[i - 1]) * dt
        brk = [f for f in self.faults if isinstance(f, ToothBreakage)]
        brk_k = np.array([step_index(f.t, dt) for f in brk], dtype=np.int64)
        brk_tooth = np.array([f.tooth - 1 for f in brk], dtype=np.int64)
        cut_k = np.array([step_index(c.t, dt) for c in self.cut], dtype=np.int64)
        cut_d = np.array([c.depth for c in self.cut], dtype=np.float64)
        cut_f = np.array([c.feed for c in self.cut], dtype=np.float64)
        return {"sp_k": sp_k, "sp_w": sp_w, "fx_k": fx_k, "fx_x0": fx_x0, "fx_v": fx_v,
                "brk_k": brk_k, "brk_tooth": brk_tooth, "cut_k": cut_k, "cut_d": cut_d, "cut_f": cut_f}

    def setpoint_at_step(self, tables: dict[str, np.ndarray], k: int, dt: float) -> tuple[float, ...]:
        """(motor speed set point rad/s, x position set point m, x velocity set point m/s,
        depth of cut m, feed m/rev) at integration step ``k``, from :meth:`tables`
        (:func:`setpoint_at`)."""
        tb = tables
        return setpoint_at(k, dt, tb["sp_k"], tb["sp_w"], tb["fx_k"], tb["fx_x0"], tb["fx_v"], tb["cut_k"],
                           tb["cut_d"], tb["cut_f"])

    def change_times(self) -> list[float]:
        """Times at which any set point changes or a fault occurs, ascending."""
        ts = {s.t for s in self.spindle} | {s.t for s in self.feed_x} | {f.t for f in self.faults} | \
            {c.t for c in self.cut}
        return sorted(ts)

    def in_force(self, t: float) -> tuple[float, float, float, float]:
        """For reports in the scenario's units: (spindle rpm, feed velocity m/s, depth of cut
        m, feed m/rev) of the last entries with time <= ``t`` (s); the step-exact set points
        the models follow come from :func:`setpoint_at`."""
        last = lambda seq: next((e for e in reversed(seq) if e.t <= t + 1e-12), None)  # noqa: E731
        s, v, c = last(self.spindle), last(self.feed_x), last(self.cut)
        return (s.rpm if s else 0.0, v.velocity if v else 0.0, c.depth if c else 0.0, c.feed if c else 0.0)


def _segment_at(k, keys):
    """Index of the table entry in force at step ``k``: the last i with ``keys[i] <= k``
    (``keys`` ascending step indices), -1 before the first."""
    j = -1
    for i in range(keys.shape[0]):
        if keys[i] <= k:
            j = i
    return j


segment_at = kernel(_segment_at)
_segment_at_inline = inline_kernel(_segment_at)


def _setpoint_at(k, dt, sp_k, sp_w, fx_k, fx_x0, fx_v, cut_k, cut_d, cut_f):
    """The set points in force at integration step ``k`` (step ``dt`` s), from the tables of
    :meth:`Timeline.tables`: (motor speed rad/s, x position m, x velocity m/s, depth of cut
    m, feed m/rev); 0 before the first entry of each. The position follows the velocity
    ramp from its segment's start. The one definition, compiled: the engines' loops and
    the nodes call it."""
    i = _segment_at_inline(k, sp_k)
    w_set = sp_w[i] if i >= 0 else 0.0
    i = _segment_at_inline(k, fx_k)
    x_set = fx_x0[i] + fx_v[i] * (k - fx_k[i]) * dt if i >= 0 else 0.0
    v_set = fx_v[i] if i >= 0 else 0.0
    i = _segment_at_inline(k, cut_k)
    d = cut_d[i] if i >= 0 else 0.0
    f = cut_f[i] if i >= 0 else 0.0
    return w_set, x_set, v_set, d, f


setpoint_at = kernel(_setpoint_at)
#: :func:`setpoint_at` inlined at numba-IR level into a fused loop (the same numbers; a
#: real call passes the eight tables flattened on every step)
setpoint_at_inline = inline_kernel(_setpoint_at)


def parse_cut(sp: Any, source: str, prefix: str = "setpoints") -> tuple[CutStep, ...]:
    """Validate the ``cut`` list of a turning ``setpoints`` mapping: {t, depth (m), feed (m/rev)}."""
    sp = require_mapping(sp if sp is not None else {}, source, prefix)
    out: list[CutStep] = []
    for i, item in enumerate(require_list(sp.get("cut"), source, f"{prefix}.cut")):
        key = f"{prefix}.cut[{i}]"
        item = require_mapping(item, source, key)
        check_keys(item, source, key, {"t", "depth", "feed"}, set())
        out.append(CutStep(number_in(item, "t", source, key, ge=0.0, unit="s"),
                           number_in(item, "depth", source, key, ge=0.0, le=0.02, unit="m"),
                           number_in(item, "feed", source, key, ge=0.0, le=0.005, unit="m/rev")))
        if i and out[i].t <= out[i - 1].t:
            raise ConfigError(source, f"{key}.t", f"times must increase: {out[i].t:g} s is not after {out[i - 1].t:g} s")
    return tuple(out)


def parse_setpoints(sp: Any, source: str, prefix: str = "setpoints") -> tuple[tuple[SpindleStep, ...], tuple[FeedSegment, ...]]:
    """Validate a ``setpoints`` mapping (spindle_speed steps, feed_x segments; ``cut`` is
    read by :func:`parse_cut`)."""
    sp = require_mapping(sp if sp is not None else {}, source, prefix)
    check_keys(sp, source, prefix, set(), {"spindle_speed", "feed_x", "cut"})
    spindle: list[SpindleStep] = []
    for i, item in enumerate(require_list(sp.get("spindle_speed"), source, f"{prefix}.spindle_speed")):
        key = f"{prefix}.spindle_speed[{i}]"
        item = require_mapping(item, source, key)
        check_keys(item, source, key, {"t", "rpm"}, set())
        spindle.append(SpindleStep(number_in(item, "t", source, key, ge=0.0, unit="s"),
                                   number_in(item, "rpm", source, key, ge=0.0, le=1.0e5, unit="rpm")))
    feed: list[FeedSegment] = []
    for i, item in enumerate(require_list(sp.get("feed_x"), source, f"{prefix}.feed_x")):
        key = f"{prefix}.feed_x[{i}]"
        item = require_mapping(item, source, key)
        check_keys(item, source, key, {"t", "velocity"}, set())
        feed.append(FeedSegment(number_in(item, "t", source, key, ge=0.0, unit="s"),
                                number_in(item, "velocity", source, key, ge=-1.0, le=1.0, unit="m/s")))
    for name, seq in (("spindle_speed", spindle), ("feed_x", feed)):
        for i in range(1, len(seq)):
            if seq[i].t <= seq[i - 1].t:
                raise ConfigError(source, f"{prefix}.{name}[{i}].t",
                                  f"times must increase: {seq[i].t:g} s is not after {seq[i - 1].t:g} s")
    return tuple(spindle), tuple(feed)


def parse_timeline(data: Any, source: str, duration: float, z: int, *, prefix: str = "",
                   kinds: tuple[str, ...] = ("tooth_breakage",), axes: Any = None) -> Timeline:
    """A timeline from a mapping with ``setpoints`` (``spindle_speed``, ``feed_x``,
    ``cut``) and ``faults`` (of the allowed ``kinds``; teeth numbered up to ``z``; axis
    faults on the ``axes`` given, name -> parameters), as a scenario file has them;
    ``prefix`` names the mapping in messages."""
    data = require_mapping(data if data is not None else {}, source, prefix or "(top level)")
    key = f"{prefix}." if prefix else ""
    sp = data.get("setpoints", {})
    spindle, feed = parse_setpoints(sp, source, f"{key}setpoints")
    faults = parse_faults(data.get("faults", []), source, duration, z, f"{key}faults", kinds, axes)
    return Timeline(spindle, feed, faults, parse_cut(sp, source, f"{key}setpoints"))


def to_parameter(tl: Timeline) -> str:
    """The timeline as the nodes' ``timeline`` parameter: JSON of ``{setpoints: {...},
    faults: [...]}`` in the scenario file's keys and units (floats exact, as ``repr``).
    :func:`from_parameter` reads it back to an equal :class:`Timeline`."""
    setpoints: dict[str, list] = {}
    if tl.spindle:
        setpoints["spindle_speed"] = [{"t": s.t, "rpm": s.rpm} for s in tl.spindle]
    if tl.feed_x:
        setpoints["feed_x"] = [{"t": s.t, "velocity": s.velocity} for s in tl.feed_x]
    if tl.cut:
        setpoints["cut"] = [{"t": c.t, "depth": c.depth, "feed": c.feed} for c in tl.cut]
    return json.dumps({"setpoints": setpoints, "faults": [fault_mapping(f) for f in tl.faults]}, sort_keys=True)


def from_parameter(text: str, source: str, key: str = "timeline", *, z: int = 64,
                   kinds: tuple[str, ...] = ("tooth_breakage", "insert_fracture"), axes: Any = None) -> Timeline:
    """The :class:`Timeline` of a ``timeline`` parameter (:func:`to_parameter`; YAML or
    JSON), validated as a scenario's (axis faults on the ``axes`` given): messages name
    ``<key>.setpoints...``/``<key>.faults...``."""
    data = parse_yaml_text(text or "{}", source, key, "YAML/JSON")
    data = require_mapping(data if data is not None else {}, source, key)
    check_keys(data, source, key, set(), {"setpoints", "faults"})
    return parse_timeline(data, source, math.inf, z, prefix=key, kinds=kinds, axes=axes)
