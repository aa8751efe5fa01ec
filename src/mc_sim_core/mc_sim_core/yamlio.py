"""YAML loading with file-and-key error messages."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import re

import yaml

from mc_sim_core.errors import ConfigError


#: Larger files are refused before reading: no configuration file comes near it.
MAX_YAML_BYTES = 4 * 1024 * 1024


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """Safe loader that also reads ``1e-5`` and ``3.0e4`` as floats (YAML 1.2 style); on
    libyaml's parser where PyYAML has it (the same documents, several times faster)."""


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
    if p.is_dir():
        raise ConfigError(str(p), "", "is a directory, expected a YAML file")
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise ConfigError(str(p), "", f"cannot read file: {exc.strerror or exc}") from None
    if size > MAX_YAML_BYTES:
        raise ConfigError(str(p), "", f"file of {size} bytes is too large for a configuration file "
                          f"(at most {MAX_YAML_BYTES} bytes); is it the right file?")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(str(p), "", f"cannot read file: {exc.strerror or exc}") from None
    return _parse(p, raw)


#: (path, file bytes) -> parsed document of :func:`load_yaml_shared`
_SHARED: dict[tuple[str, bytes], Any] = {}


def load_yaml_shared(path: str | Path) -> Any:
    """:func:`load_yaml`, parsed once per file content and process (a data set's runs
    share one base scenario and one machine file). The document is shared: do not change
    it (copy first)."""
    p = Path(path)
    try:
        small = p.is_file() and p.stat().st_size <= MAX_YAML_BYTES
        raw = p.read_bytes() if small else None
    except OSError:
        raw = None
    if raw is None:
        return load_yaml(p)  # its error, or an uncached document
    key = (str(p), raw)
    if key not in _SHARED:
        if len(_SHARED) >= 16:
            _SHARED.clear()
        _SHARED[key] = _parse(p, raw)
    return _SHARED[key]


def _parse(p: Path, raw: bytes) -> Any:
    """The YAML document of file ``p`` whose bytes are ``raw`` (ConfigError naming ``p``)."""
    if b"\0" in raw[:8192]:
        raise ConfigError(str(p), "", "binary file (NUL bytes), expected UTF-8 YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ConfigError(str(p), "", f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}, "
                          f"line {line}); expected a UTF-8 YAML file") from None
    if not text.strip() or all(not ln.strip() or ln.lstrip().startswith("#") for ln in text.splitlines()):
        raise ConfigError(str(p), "", "file is empty (no YAML content), expected a mapping of keys")
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ConfigError(str(p), "", f"not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise ConfigError(str(p), "", "not valid YAML: nested too deeply") from None


def parse_yaml_text(text: str, source: str, key: str, what: str = "YAML") -> Any:
    """Parse a YAML (or JSON) text given as a parameter value with the loader of the files
    (``2e-5`` is a float, as in YAML 1.2 and JSON); ConfigError names ``source`` / ``key``."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise ConfigError(source, key, f"not valid {what}: {exc}") from None


def require_mapping(value: Any, source: str, key: str) -> dict:
    """``value`` as a dict, or ConfigError naming ``key``."""
    if not isinstance(value, dict):
        got = {type(None): "nothing (null)", list: "a list", str: "plain text"}.get(type(value), type(value).__name__)
        raise ConfigError(source, key or "(top level)", f"expected a mapping, got {got}")
    return value


def require_list(value: Any, source: str, key: str) -> list:
    """``value`` as a list (``None``: empty), or ConfigError naming ``key``."""
    if value is None:
        return []
    if not isinstance(value, list):
        got = {dict: "a mapping", str: "plain text", bool: "true/false"}.get(type(value), type(value).__name__)
        raise ConfigError(source, key or "(top level)", f"expected a list, got {got}")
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
