"""Parameter schemas: frozen dataclasses whose fields carry unit, range and description.

A model declares its parameters once::

    @dataclass(frozen=True)
    class BeltParams:
        c_B: float = param("N·m/rad", "belt stiffness, motor side", gt=0)

and gets validation from a YAML mapping (:func:`from_mapping`), a documentation table
(:func:`schema_rows`) and a numba-friendly named tuple (:func:`as_jit`) for free.
"""

from __future__ import annotations

import dataclasses
import math
from collections import namedtuple
from typing import Any, Mapping, TypeVar

from mc_sim_core.errors import ConfigError

T = TypeVar("T")

_NO_DEFAULT = dataclasses.MISSING


def param(
    unit: str,
    doc: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    kind: type = float,
    default: Any = _NO_DEFAULT,
) -> Any:
    """Declare a dataclass field with its unit, description and allowed range.

    Args:
        unit: SI unit (``"-"`` for dimensionless).
        doc: one-line description.
        gt, ge, lt, le: open/closed bounds of the allowed range.
        kind: ``float``, ``int`` or ``bool``.
        default: value used when the key is absent; without it the key is required.
    """
    meta = {"unit": unit, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le, "kind": kind}
    if default is _NO_DEFAULT:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def range_text(meta: Mapping[str, Any]) -> str:
    """Human-readable allowed range of a field, e.g. ``(0, inf)`` or ``[0, 1]``."""
    lo = meta["gt"] if meta["gt"] is not None else meta["ge"]
    hi = meta["lt"] if meta["lt"] is not None else meta["le"]
    left = "(" if meta["ge"] is None else "["
    right = ")" if meta["le"] is None else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}{right}"


def check_value(value: Any, meta: Mapping[str, Any], source: str, key: str) -> Any:
    """Validate one value against a field's kind and range; return it converted."""
    kind = meta["kind"]
    unit = meta["unit"]
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            source, key, f"expected a number in {range_text(meta)} {unit}, got {value!r} ({type(value).__name__})"
        )
    if kind is int and not float(value).is_integer():
        raise ConfigError(source, key, f"expected a whole number in {range_text(meta)}, got {value!r}")
    v = float(value)
    bad = (
        not math.isfinite(v)
        or (meta["gt"] is not None and not v > meta["gt"])
        or (meta["ge"] is not None and not v >= meta["ge"])
        or (meta["lt"] is not None and not v < meta["lt"])
        or (meta["le"] is not None and not v <= meta["le"])
    )
    if bad:
        raise ConfigError(source, key, f"{value!r} is outside the allowed range {range_text(meta)} {unit} ({meta['doc']})")
    return int(v) if kind is int else v


def from_mapping(cls: type[T], data: Any, source: str, prefix: str = "") -> T:
    """Build the parameter dataclass ``cls`` from a mapping, validating every key.

    Raises:
        ConfigError: for a non-mapping, unknown keys, missing keys, wrong types or
            out-of-range values; the message names ``source``, the key and the range.
    """
    where = prefix or "(top level)"
    if not isinstance(data, Mapping):
        raise ConfigError(source, where, f"expected a mapping of parameters, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else str(unknown[0])
        raise ConfigError(source, key, f"unknown key; allowed keys here: {', '.join(sorted(fields))}")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in data:
            if f.default is dataclasses.MISSING:
                meta = f.metadata
                raise ConfigError(
                    source, key, f"missing required key ({meta.get('doc', '')}; {range_text(meta)} {meta.get('unit', '')})"
                )
            continue
        values[name] = check_value(data[name], f.metadata, source, key)
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        check(source, prefix)
    return obj


def schema_rows(cls: type, prefix: str = "") -> list[tuple[str, str, str, str, str]]:
    """Rows ``(key, unit, range, default, description)`` documenting a parameter class."""
    rows = []
    for f in dataclasses.fields(cls):
        meta = f.metadata
        default = "required" if f.default is dataclasses.MISSING else repr(f.default)
        rows.append((prefix + f.name, meta["unit"], range_text(meta), default, meta["doc"]))
    return rows


_JIT_TYPES: dict[type, type] = {}


def as_jit(obj: Any) -> tuple:
    """The parameters as a flat named tuple of floats, for numba kernels (``p.R_A``)."""
    cls = type(obj)
    tup = _JIT_TYPES.get(cls)
    names = [f.name for f in dataclasses.fields(obj)]
    if tup is None:
        # Registered under this module so numba's on-disk cache can pickle and find it.
        tup = namedtuple(cls.__name__ + "Jit", names, module=__name__)  # type: ignore[misc]
        globals()[tup.__name__] = tup
        _JIT_TYPES[cls] = tup
    return tup(*(float(getattr(obj, n)) for n in names))
