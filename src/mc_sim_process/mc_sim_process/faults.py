"""Fault events (pure), validated from configuration: tooth breakage (milling), insert
fracture (turning) and the axis faults of servo feed axes (:mod:`mc_sim_process.axis_faults`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

from mc_sim_core.cdr import Status
from mc_sim_core.errors import ConfigError
from mc_sim_process.axis_faults import AXIS_FAULT_KINDS, AxisFault, axis_fault_mapping, parse_axis_fault
from mc_sim_core.steps import step_index
from mc_sim_core.yamlio import check_keys, number_in, parse_yaml_text, require_mapping


@dataclass(frozen=True)
class ToothBreakage:
    """Tooth ``tooth`` (1-based, spec A.3.1 numbering) breaks at time ``t`` (s)."""

    t: float
    tooth: int
    origin: str = "scenario"  # "scenario" or "live" (injected while the graph runs)


def parse_faults(items: Any, source: str, duration: float, z: int, prefix: str = "faults",
                 kinds: tuple[str, ...] = ("tooth_breakage",), axes: Mapping[str, Any] | None = None) -> tuple:
    """Validate a ``faults`` list, sorted by time (stable): ``tooth_breakage`` events (milling,
    :class:`ToothBreakage`), ``insert_fracture`` events (turning, ``{t, force_factor}``,
    :class:`mc_sim_process.turning.InsertFracture`) or axis faults (servo feed axes,
    :class:`~mc_sim_process.axis_faults.AxisFault`, on the ``axes`` given: name -> parameters),
    as ``kinds`` allows."""
    if items is None:
        items = []
    if not isinstance(items, list):
        raise ConfigError(source, prefix, f"expected a list of fault events, got {type(items).__name__}")
    faults = [parse_fault(item, source, duration, z, f"{prefix}[{i}]", kinds, axes) for i, item in enumerate(items)]
    faults.sort(key=lambda f: f.t)
    return tuple(faults)


def parse_fault(item: Any, source: str, duration: float, z: int, key: str,
                kinds: tuple[str, ...] = ("tooth_breakage",), axes: Mapping[str, Any] | None = None) -> Any:
    """Validate one fault event (a mapping); messages name it ``key`` (``faults[2]`` in a
    list, ``inject_fault`` for a single mapping set at run time)."""
    item = require_mapping(item, source, key)
    kind = item.get("type")
    if kind not in kinds:
        raise ConfigError(source, f"{key}.type", f"unknown fault type {kind!r}; allowed: {', '.join(kinds)}")
    if kind in AXIS_FAULT_KINDS:
        return parse_axis_fault(item, source, duration, key, axes or {})
    if kind == "insert_fracture":
        from mc_sim_process.turning import InsertFracture

        check_keys(item, source, key, {"type", "t", "force_factor"}, set())
        t = number_in(item, "t", source, key, ge=0.0, le=duration if math.isfinite(duration) else None, unit="s")
        factor = number_in(item, "force_factor", source, key, ge=0.0, le=5.0, unit="(force multiplier)")
        return InsertFracture(t, factor)
    check_keys(item, source, key, {"type", "t", "tooth"}, set())
    t = number_in(item, "t", source, key, ge=0.0, le=duration if math.isfinite(duration) else None, unit="s")
    tooth = number_in(item, "tooth", source, key, ge=1, le=z, unit="(tooth number)")
    if not float(tooth).is_integer():
        raise ConfigError(source, f"{key}.tooth", f"expected a whole tooth number in [1, {z}], got {tooth:g}")
    return ToothBreakage(t, int(tooth))


def breakage_schedule(faults: tuple[ToothBreakage, ...], dt: float, substeps: int) -> dict[int, tuple[tuple[int, int], ...]]:
    """Communication tick -> ((substep j, tooth), ...) of the breakages inside that tick's
    process interval [t_k, t_{k+1}); the step of a fault is :func:`~mc_sim_core.steps.step_index`."""
    sched: dict[int, list[tuple[int, int]]] = {}
    for f in faults:
        k = step_index(f.t, dt)
        sched.setdefault(k // substeps, []).append((k % substeps, f.tooth))
    return {k: tuple(v) for k, v in sched.items()}


def fracture_step(t: float, step_ns: int, first: int = 0) -> int:
    """The step (size ``step_ns`` ns, from ``first`` on) at which an insert fracture at
    ``t`` (s) takes effect: the first k whose time ``k step_ns / 1e9`` reaches ``t``, which is
    where :class:`~mc_sim_process.turning.TurningProcess` latches it (evaluated at those times)."""
    k = max(first, int(math.floor(t * 1e9 / step_ns)) - 1)
    while k * step_ns / 1e9 < t:
        k += 1
    return k


def fault_mapping(fault: Any) -> dict[str, Any]:
    """A fault event as a scenario file writes it (what :func:`parse_fault` reads)."""
    if isinstance(fault, ToothBreakage):
        return {"type": "tooth_breakage", "t": fault.t, "tooth": fault.tooth}
    if isinstance(fault, AxisFault):
        return axis_fault_mapping(fault)
    return {"type": "insert_fracture", "t": fault.t, "force_factor": fault.force_factor}


def parse_live_fault(text: str, source: str, z: int, t_next: float, key: str = "inject_fault",
                     kinds: tuple[str, ...] = ("tooth_breakage",), axes: Mapping[str, Any] | None = None) -> Any:
    """A fault injected while the graph runs, as a YAML mapping, e.g. ``{type: tooth_breakage,
    tooth: 2}``, ``{type: insert_fracture, force_factor: 1.3}`` or ``{type: backlash_growth,
    axis: x, b_m: 2.0e-5}`` (at the next communication step ``t_next``) or with ``t`` (s,
    >= t_next); the one parser of live faults of every process and axis. A tooth breakage
    and an axis fault come back with origin ``live``."""
    item = dict(require_mapping(parse_yaml_text(text, source, key), source, key))
    item.setdefault("t", t_next)
    if isinstance(item["t"], (int, float)) and not isinstance(item["t"], bool) and item["t"] < t_next:
        raise ConfigError(source, f"{key}.t", f"{item['t']!r} s is in the past; allowed: [{t_next:g}, inf) s "
                          "(the next communication step), or leave t out")
    fault = parse_fault(item, source, math.inf, z, key, kinds, axes)
    if isinstance(fault, AxisFault):
        return dataclasses.replace(fault, origin="live")
    return ToothBreakage(fault.t, fault.tooth, "live") if isinstance(fault, ToothBreakage) else fault


def fracture_status(t: float, force_factor: float, origin: str = "scenario") -> Status:
    """Ground-truth event: the turning insert fractures at ``t`` (s, the tick it takes effect)."""
    return Status(2, "tool/insert_fracture", f"insert fractured at {t:.6f} s, force x {force_factor:g} ({origin})",
                  "cutting_process", (("t", repr(float(t))), ("force_factor", repr(float(force_factor))),
                                      ("origin", origin)))


def clean_length(x: float) -> float:
    """A length (m) rounded to 1e-12 m (a picometre, far below any run-out that matters):
    the float noise of a difference of equal radii (-3.5e-18) becomes 0.0, never -0.0."""
    return round(float(x), 12) + 0.0


def runout_status(radii: "tuple[float, ...] | list[float]") -> Status:
    """Ground-truth event: the tool's tooth radii r_i (m) and run-out r_i - mean(r) (m)."""
    mean = sum(radii) / len(radii)
    values = [(f"r_{i + 1}", repr(float(r))) for i, r in enumerate(radii)]
    values += [(f"runout_{i + 1}", repr(clean_length(r - mean))) for i, r in enumerate(radii)]
    return Status(0, "cutter/runout", f"z = {len(radii)}, max run-out {max(radii) - min(radii):.3g} m",
                  "cutting_process", tuple(values))


def breakage_status(fault: ToothBreakage, dt: float) -> Status:
    """Ground-truth event: tooth ``fault.tooth`` breaks; ``t`` is the step it takes effect
    (``step_index(t, dt) dt``, s)."""
    t_eff = step_index(fault.t, dt) * dt
    return Status(2, "cutter/tooth_breakage", f"tooth {fault.tooth} broken at {t_eff:.6f} s ({fault.origin})",
                  "cutting_process", (("t", repr(t_eff)), ("tooth", str(fault.tooth)), ("origin", fault.origin)))
