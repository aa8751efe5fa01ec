"""Faults of servo feed axes for diagnosis research (pure): parameter changes of one axis.

A fault changes parameters of one axis (of the five-axis machine of paper C: spec C.5,
C.6) from its time ``t`` on, as a step or as a linear ramp over ``ramp`` seconds. Its
kinds (``type``) and the value keys each takes, in the units of the axis parameters:

==========================  ==============================================================
``backlash_growth``         ``b_m`` (m): mechanical backlash of the screw-nut pair(s)
``friction_change``         ``f_t`` (N, guides), ``f_b`` (N·m, motor/screw bearings) on a
                            screw axis; ``f`` (N·m) on a direct drive
``compensator_change``      ``B_c`` (m at the table, or rad): the backlash compensator
``twin_side_damage``        ``K_a`` (N/m) and/or ``f_t`` (N) of one screw of a twin drive
                            (``side`` 1 or 2 required)
``imbalance``               ``M_g`` (N·m): the gravity torque of a rotary axis (B)
``servo_mismatch``          ``K_pp`` (1/s): the position loop gain of the axis, or of one
                            motor of a twin drive (``side``)
==========================  ==============================================================

On a twin-driven axis (one with two screws: ``K_a1``, ``K_a2``, ``f_t1``, ``f_t2``) a
value key without ``side`` sets both sides' fields (``b_m`` -> ``b_m1`` and ``b_m2``), with
``side: j`` the field of side j only (``K_pp`` -> ``K_pp1``: motor 1's own gain, where 0
stands for the axis's ``K_pp``). Each value is the one the field reaches (a target, not an
increment), validated with the range of the field named like the key, else of the field
it sets (:func:`mc_sim_core.params.check_value`): ``K_pp`` > 0, ``b_m`` >= 0, ...

Timing, in communication steps (ticks of ``comm_step``): a fault at ``t`` starts with the
interval [t_i, t_{i+1}) of the first tick i at or after ``t``
(:func:`~mc_sim_core.steps.step_index`); over a ramp of n ticks (``ramp`` rounded up to
whole ticks) each interval carries the linear ramp's value at its midpoint, from the value
in force before the fault to the target; after it, the target. Interval i is integrated
at tick i + 1, so :meth:`AxisFaultSchedule.params` of interval i is what every engine and
the ``feed_axes`` node use for the steps of tick i + 1. The ground-truth event of a fault
(:meth:`AxisFaultSchedule.statuses_at`) is stamped t_i, its effective start.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from mc_sim_core.cdr import Status
from mc_sim_core.errors import ConfigError
from mc_sim_core.params import as_jit, check_value
from mc_sim_core.steps import step_index
from mc_sim_core.yamlio import check_keys, number_in, require_mapping

#: fault kind -> the value keys it takes (at least one)
AXIS_FAULT_KINDS: dict[str, tuple[str, ...]] = {
    "backlash_growth": ("b_m",),
    "friction_change": ("f_t", "f_b", "f"),
    "compensator_change": ("B_c",),
    "twin_side_damage": ("K_a", "f_t"),
    "imbalance": ("M_g",),
    "servo_mismatch": ("K_pp",),
}
KINDS = tuple(AXIS_FAULT_KINDS)
#: the fields of one side of a twin drive (with ``1`` or ``2`` appended) that make an axis twin-driven
TWIN_FIELDS = ("K_a", "f_t")


@dataclass(frozen=True)
class AxisFault:
    """Parameters of axis ``axis`` change from ``t`` (s) on (see the module docstring).

    Attributes:
        values: (value key, target) pairs in the order of :data:`AXIS_FAULT_KINDS`, SI units.
        side: 0 for the whole axis, 1 or 2 for one side of a twin drive.
        ramp: duration of the linear ramp, s (0: a step).
        origin: ``scenario`` or ``live`` (injected while the graph runs).
    """

    t: float
    axis: str
    kind: str
    values: tuple[tuple[str, float], ...]
    side: int = 0
    ramp: float = 0.0
    origin: str = "scenario"


def field_names(params: Any) -> set[str]:
    """The parameter field names of one axis's parameters (a dataclass instance)."""
    return {f.name for f in dataclasses.fields(params)}


def is_twin(names: set[str]) -> bool:
    """Whether an axis with these parameter fields is twin-driven (two screws)."""
    return all(f"{k}{j}" in names for k in TWIN_FIELDS for j in (1, 2))


def side_fields(key: str, side: int, names: set[str]) -> tuple[str, ...]:
    """The parameter fields a value ``key`` sets on an axis with fields ``names``: the field
    itself (whole axis), ``<key><side>`` (one side), or both sides' (a twin drive's key
    without a side); () if the axis has none."""
    if side:
        return (f"{key}{side}",) if f"{key}{side}" in names else ()
    if key in names:
        return (key,)
    both = (f"{key}1", f"{key}2")
    return both if all(n in names for n in both) else ()


def _twin_axes(axes: Mapping[str, Any]) -> str:
    return ", ".join(a for a, p in axes.items() if is_twin(field_names(p))) or "none"


def parse_axis_fault(item: Any, source: str, duration: float, key: str, axes: Mapping[str, Any]) -> AxisFault:
    """Validate one axis fault mapping ``{type, t, axis[, side][, ramp], <values>}``;
    ``axes`` maps the axis names to their parameters (the ranges of the values). Messages
    name ``key`` (``faults[2]``, ``inject_fault``) and the allowed range."""
    item = require_mapping(item, source, key)
    kind = item.get("type")
    vkeys = AXIS_FAULT_KINDS[kind]
    check_keys(item, source, key, {"type", "t", "axis"}, {"side", "ramp", *vkeys})
    t = number_in(item, "t", source, key, ge=0.0, le=duration if math.isfinite(duration) else None, unit="s")
    axis = item["axis"]
    if not isinstance(axis, str) or axis not in axes:
        raise ConfigError(source, f"{key}.axis", f"unknown axis {axis!r}; allowed axes: {', '.join(axes)}")
    names = field_names(axes[axis])
    twin = is_twin(names)
    if kind == "twin_side_damage" and not twin:
        raise ConfigError(source, f"{key}.axis", f"twin_side_damage needs a twin-driven axis; {axis} is not one "
                          f"(twin-driven axes: {_twin_axes(axes)})")
    side = 0
    if "side" in item:
        if not twin:
            raise ConfigError(source, f"{key}.side", f"axis {axis} is not twin-driven (no sides); twin-driven axes: "
                              f"{_twin_axes(axes)}")
        side = number_in(item, "side", source, key, ge=1, le=2, unit="(side of the twin drive)")
        if not float(side).is_integer():
            raise ConfigError(source, f"{key}.side", f"expected side 1 or 2, got {side:g}")
        side = int(side)
    if kind == "twin_side_damage" and not side:
        raise ConfigError(source, f"{key}.side", "missing required key (1 or 2: the damaged side)")
    ramp = number_in(item, "ramp", source, key, ge=0.0, unit="s (duration of the linear ramp; 0: a step)",
                     default=0.0)
    here = [k for k in vkeys if side_fields(k, side, names)]
    values = []
    for k in vkeys:
        if k not in item:
            continue
        fields = side_fields(k, side, names)
        if not fields:
            raise ConfigError(source, f"{key}.{k}", f"axis {axis} has no {k}{f' on side {side}' if side else ''}; "
                              f"{kind} takes here: {', '.join(here) or 'nothing (not for this axis)'}")
        meta = next(f.metadata for f in dataclasses.fields(axes[axis]) if f.name == (k if k in names else fields[0]))
        values.append((k, float(check_value(item[k], meta, source, f"{key}.{k}"))))
    if not values:
        raise ConfigError(source, key, f"{kind} needs a value: one of {', '.join(here) or ', '.join(vkeys)} "
                          f"(for axis {axis})")
    return AxisFault(t, axis, kind, tuple(values), side, ramp)


def axis_fault_mapping(fault: AxisFault) -> dict[str, Any]:
    """An axis fault as a scenario file writes it (what :func:`parse_axis_fault` reads)."""
    out: dict[str, Any] = {"type": fault.kind, "t": fault.t, "axis": fault.axis}
    if fault.side:
        out["side"] = fault.side
    if fault.ramp:
        out["ramp"] = fault.ramp
    out.update(dict(fault.values))
    return out


def targets(fault: AxisFault, params: Any) -> dict[str, float]:
    """Parameter field -> the value it reaches, of ``fault`` on an axis with ``params``."""
    names = field_names(params)
    return {f: v for k, v in fault.values for f in side_fields(k, fault.side, names)}


@dataclass
class _Entry:
    """A scheduled fault: start interval i0, ramp ticks n, start and target values per field."""

    fault: AxisFault
    i0: int
    n: int
    target: dict[str, float]
    start: dict[str, float] = field(default_factory=dict)

    def value(self, name: str, i: int) -> float:
        v0, v1 = self.start[name], self.target[name]
        if self.n == 0 or i >= self.i0 + self.n:
            return v1
        return v0 + (v1 - v0) * ((i - self.i0 + 0.5) / self.n)


class AxisFaultSchedule:
    """The parameters of one axis over the tick intervals of a run: its base parameters
    with its faults applied (see the module docstring); the one answer the engines and the
    ``feed_axes`` node use.

    Args:
        base: the axis's parameters without faults (a frozen parameter dataclass).
        period_ns: the communication step in ns.
        faults: its faults, applied in this order (a scenario's: sorted by time).
    """

    def __init__(self, base: Any, period_ns: int, faults: tuple[AxisFault, ...] | list[AxisFault] = ()) -> None:
        self.base = base
        self._names = field_names(base)
        self._jit = as_jit(base)
        self.period_ns = int(period_ns)
        self.entries: list[_Entry] = []
        #: (first, last) interval of each fault whose parameters may differ from the one before
        #: (the start and every interval of its ramp); intervals, not sets: a ramp of an hour
        #: is two numbers
        self._spans: list[tuple[int, int]] = []
        self._last: int | None = None
        for f in faults:
            self.add(f)

    def tick_of(self, t: float) -> int:
        """The tick at or after ``t`` (s): where a fault at ``t`` starts."""
        return step_index(t, self.period_ns / 1e9)

    def add(self, fault: AxisFault) -> None:
        """Schedule ``fault`` (after the faults starting no later than it)."""
        e = _Entry(fault, self.tick_of(fault.t), self.tick_of(fault.ramp), targets(fault, self.base))
        at = next((j for j, o in enumerate(self.entries) if o.i0 > e.i0), len(self.entries))
        self.entries.insert(at, e)
        for j, o in enumerate(self.entries):  # every start value from the faults before it
            o.start = {n: self._start(n, o.i0 - 1, j) for n in o.target}
        self._spans = sorted((o.i0, o.i0 + o.n) for o in self.entries)
        self._last = None

    def changes(self, i: int) -> bool:
        """Whether the parameters of interval ``i`` may differ from those of interval ``i - 1``."""
        return any(a <= i <= b for a, b in self._spans)

    def _start(self, name: str, i: int, upto: int) -> float:
        """The value a fault ramps ``name`` from: the one in force at interval ``i``; for a
        side's own value of a field the axis has too (``K_pp1`` beside ``K_pp``), 0 stands
        for the axis's value."""
        v = self._value(name, i, upto)
        if v == 0.0 and name[-1:] in ("1", "2") and name[:-1] in self._names:
            v = self._value(name[:-1], i, upto)
        return v

    def _value(self, name: str, i: int, upto: int | None = None) -> float:
        for e in reversed(self.entries[:upto]):
            if e.i0 <= i and name in e.target:
                return e.value(name, i)
        return float(getattr(self.base, name))

    def values(self, i: int) -> dict[str, float]:
        """The fields the faults have changed by interval ``i``, with their values then."""
        names = sorted({n for e in self.entries if e.i0 <= i for n in e.target})
        return {n: self._value(n, i) for n in names}

    def params(self, i: int) -> Any:
        """The parameters in force over interval ``i`` (integrated at tick i + 1; i < 0: the base)."""
        vals = self.values(i)
        return dataclasses.replace(self.base, **vals) if vals else self.base

    def kernel_params(self, i: int) -> tuple:
        """:meth:`params` of interval ``i`` as the kernels' tuple (``as_jit`` of it, the same floats)."""
        return self._jit._replace(**self.values(i))

    def segments(self, k0: int, k1: int) -> list[tuple[int, int, tuple]]:
        """Ticks ``k0 <= k < k1`` cut where the parameters change, as (first tick, end tick,
        kernel parameters of their intervals k - 1): what a compiled loop runs in one call."""
        if k1 <= k0:
            return []
        inner = sorted({i for a, b in self._spans for i in range(max(a, k0), min(b, k1 - 2) + 1)})
        cuts = [k0, *(i + 1 for i in inner), k1]
        return [(a, b, self.kernel_params(a - 1)) for a, b in zip(cuts, cuts[1:])]

    def update(self, i: int) -> tuple | None:
        """Ticks run in order: the kernel parameters of interval ``i`` if they differ from
        those of the interval before (or on the first call), else None."""
        first, self._last = self._last is None or self._last != i - 1, i
        return self.kernel_params(i) if first or self.changes(i) else None

    @property
    def faults(self) -> list[AxisFault]:
        """The faults, in schedule order (adding them in this order rebuilds the schedule)."""
        return [e.fault for e in self.entries]

    def reached(self, fault: AxisFault) -> Any:
        """The parameters once ``fault`` (one of the scheduled) has fully taken effect."""
        e = next(e for e in self.entries if e.fault is fault)
        return self.params(e.i0 + e.n)

    def statuses_at(self, i: int) -> list[Status]:
        """Ground-truth events of the faults starting at tick ``i``, in schedule order."""
        return [_status(e, self.period_ns) for e in self.entries if e.i0 == i]

    def event_ticks(self) -> list[int]:
        """The ticks at which faults start, ascending."""
        return sorted({e.i0 for e in self.entries})


def fault_schedules(faults: Any, axes: Mapping[str, Any], period_ns: int) -> dict[str, AxisFaultSchedule]:
    """One :class:`AxisFaultSchedule` per axis that has faults (the axis faults among
    ``faults``, in their order), on the axes' parameters ``axes`` (name -> parameters)."""
    out: dict[str, AxisFaultSchedule] = {}
    for f in faults:
        if isinstance(f, AxisFault):
            out.setdefault(f.axis, AxisFaultSchedule(axes[f.axis], period_ns)).add(f)
    return out


def check_fault_step(check_step: Callable[..., None], params: Any, dt: float, source: str, key: str,
                     fault: AxisFault) -> None:
    """Refuse a fault whose parameters (``params``, reached at its end) make ``dt`` too
    coarse for the axis model (``check_step(params, dt, source, key)``, e.g. a K_pp raised
    too far); the message names ``key`` and the fault's values."""
    try:
        check_step(params, dt, source, key)
    except ConfigError as exc:
        what = ", ".join(f"{k} = {v:g}" for k, v in fault.values)
        raise ConfigError(source, key, f"with {what} on axis {fault.axis}: {exc.message}") from None


def _status(e: _Entry, period_ns: int) -> Status:
    """Ground-truth event of one scheduled fault (``t`` and ``ramp`` as in effect, s)."""
    f = e.fault
    t, ramp = e.i0 * period_ns / 1e9, e.n * period_ns / 1e9
    mapping = axis_fault_mapping(dataclasses.replace(f, t=t, ramp=ramp))
    values = [(k, v if isinstance(v, str) else repr(v)) for k, v in mapping.items()]
    values += [("ramp", repr(ramp))] + [(f"{n}_before", repr(e.start[n])) for n in e.target] + \
        [(f"{n}_after", repr(e.target[n])) for n in e.target] + [("origin", f.origin)]
    change = ", ".join(f"{n} {e.start[n]:.6g} -> {e.target[n]:.6g}" for n in e.target)
    how = f"over {ramp:g} s" if e.n else "step"
    return Status(1, f"axis/{f.kind}", f"axis {f.axis}: {change} at {t:.6f} s, {how} ({f.origin})", "feed_axes",
                  tuple(dict(values).items()))
