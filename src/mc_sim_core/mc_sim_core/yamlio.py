"""YAML loading with file-and-key error messages."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import re

import yaml

from mc_sim_core.errors import ConfigError


class _Loader(yaml.SafeLoader):
    """Safe loader that also reads ``1e-5`` and ``3.0e4`` as floats (YAML 1.2 style)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file; a missing, unreadable or malformed file raises ConfigError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(p), "", f"cannot read file: {exc.strerror or exc}") from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(str(p), "", f"not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None


def require_mapping(value: Any, source: str, key: str) -> dict:
    """``value`` as a dict, or ConfigError naming ``key``."""
    if not isinstance(value, dict):
        raise ConfigError(source, key or "(top level)", f"expected a mapping, got {type(value).__name__}")
    return value


def check_keys(data: dict, source: str, prefix: str, required: set[str], optional: set[str]) -> None:
    """Refuse unknown keys and report the first missing required key."""
    allowed = required | optional
    for k in data:
        if k not in allowed:
            key = f"{prefix}.{k}" if prefix else str(k)
            raise ConfigError(source, key, f"unknown key; allowed keys here: {', '.join(sorted(allowed))}")
    for k in sorted(required):
        if k not in data:
            key = f"{prefix}.{k}" if prefix else k
            raise ConfigError(source, key, "missing required key")


def number_in(data: dict, key: str, source: str, prefix: str, *, gt: float | None = None,
         ge: float | None = None, le: float | None = None, unit: str = "", default: Any = None) -> float:
    """A validated number from ``data[key]`` (``default`` when absent and given); ConfigError
    names ``source`` and ``prefix.key`` with the allowed range."""
    full = f"{prefix}.{key}" if prefix else key
    if key not in data:
        if default is None:
            raise ConfigError(source, full, "missing required key")
        return float(default)
    v = data[key]
    lo = gt if gt is not None else ge
    rng = f"{'(' if gt is not None else '['}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if le is None else f'{le:g}'}{']' if le is not None else ')'}"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ConfigError(source, full, f"expected a number in {rng} {unit}, got {v!r}")
    v = float(v)
    if (gt is not None and not v > gt) or (ge is not None and not v >= ge) or (le is not None and not v <= le):
        raise ConfigError(source, full, f"{v:g} is outside the allowed range {rng} {unit}")
    return v
