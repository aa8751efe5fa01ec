"""rosbags' metadata YAML, the same text in a fraction of the time.

rosbags' ``Writer.close`` dumps the bag's metadata twice with ruamel (``metadata.yaml`` and
the MCAP ``rosbag2`` record); ruamel's representer spends some 20 ms per bag on the
topic entries (a QoS profile per topic). :class:`MetadataYaml` writes the parts made of
plain keys, integers and simple names itself, in ruamel's block layout (sorted keys,
sequences at the indentation of their key), and leaves ``custom_data`` (free text: JSON,
paths) to ruamel at the same indentation, so the text is ruamel's byte for byte
(``test_bag_bulk.py`` compares both on rosbags' own metadata). Anything else (a key or
value that is not a simple name, a float, ruamel without its C emitter, whose long lines
break differently) goes to ruamel unchanged.
"""

from __future__ import annotations

import re
from io import StringIO
from typing import Any

from ruamel.yaml import YAML

#: a scalar ruamel writes plain: a name of letters, digits, ``_./-`` that resolves to a string
_SIMPLE = re.compile(r"[A-Za-z_/][A-Za-z0-9_./-]*\Z")
_SPECIAL = {"true", "false", "null", "yes", "no", "on", "off", "y", "n", "inf", "nan"}


class _Fallback(Exception):
    """The value has a part this writer does not emit exactly as ruamel."""


def _scalar(v: Any) -> str:
    if v is None:
        return "null"
    if v is True:
        return "true"
    if v is False:
        return "false"
    if type(v) is int:
        return str(v)
    if type(v) is str:
        if v == "":
            return "''"
        if _SIMPLE.match(v) and v.lower() not in _SPECIAL:
            return v
    raise _Fallback


def _mapping(d: dict, indent: int, lines: list[str], first: str | None, raw: dict[str, str]) -> None:
    pad = " " * indent
    for i, key in enumerate(sorted(d)):
        head = first if i == 0 and first is not None else pad
        if type(key) is not str or not _SIMPLE.match(key) or key.lower() in _SPECIAL:
            raise _Fallback
        v = d[key]
        if key in raw:  # ruamel's own text of this entry at this indentation
            lines.append(head + raw[key][indent:])
        elif isinstance(v, dict) and v:
            lines.append(f"{head}{key}:")
            _nested(v, indent + 2, lines, None)
        elif isinstance(v, list) and v:
            lines.append(f"{head}{key}:")
            _sequence(v, indent, lines)
        elif isinstance(v, (dict, list)):
            lines.append(f"{head}{key}: {'{}' if isinstance(v, dict) else '[]'}")
        else:
            lines.append(f"{head}{key}: {_scalar(v)}")


#: (indent, first line's head, repr of a mapping) -> its lines: the parts of a bag's
#: metadata that repeat from bag to bag (a topic's name, type, QoS and hash) are written once
_LINES: dict[tuple[int, str | None, str], list[str]] = {}


def _nested(d: dict, indent: int, lines: list[str], first: str | None) -> None:
    """:func:`_mapping` of a nested mapping, from :data:`_LINES` when written before
    (``repr`` tells the values and their types apart: the same repr, the same text)."""
    key = (indent, first, repr(d))
    got = _LINES.get(key)
    if got is None:
        got = []
        _mapping(d, indent, got, first, {})
        if len(_LINES) >= 4096:
            _LINES.clear()
        _LINES[key] = got
    lines.extend(got)


def _sequence(items: list, indent: int, lines: list[str]) -> None:
    for item in items:
        if isinstance(item, dict) and item:
            _nested(item, indent + 2, lines, " " * indent + "- ")
        elif isinstance(item, (dict, list)):
            raise _Fallback
        else:
            lines.append(" " * indent + "- " + _scalar(item))


class PlugInsOnce(YAML):
    """ruamel's ``YAML`` that lists ruamel's plug-in directories once per process: ruamel
    globs its package directory on every construction (some 0.1 ms), and rosbags makes
    one per topic and two per bag closed. Everything else is ruamel's."""

    _found: list | None = None

    def official_plug_ins(self) -> Any:
        if PlugInsOnce._found is None:
            PlugInsOnce._found = list(super().official_plug_ins())
        return list(PlugInsOnce._found)


def _ruamel(data: Any) -> str:
    yaml = PlugInsOnce(typ="safe")
    yaml.default_flow_style = False
    out = StringIO()
    yaml.dump(data, out)
    return out.getvalue()


def metadata_text(data: dict) -> str:
    """``data`` as ruamel's safe dumper (block style) writes it; the fast way where it can
    (see the module docstring)."""
    import ruamel.yaml.main as rm

    try:
        if rm.CEmitter is None or not isinstance(data, dict):
            raise _Fallback
        nested = list(data) == ["rosbag2_bagfile_information"]
        info = data["rosbag2_bagfile_information"] if nested else data
        if not isinstance(info, dict):
            raise _Fallback
        raw = {}
        if isinstance(info.get("custom_data"), dict) and info["custom_data"]:
            text = _ruamel({"rosbag2_bagfile_information": {"custom_data": info["custom_data"]}} if nested
                           else {"custom_data": info["custom_data"]})
            block = text.split("\n", 1)[1] if nested else text
            raw["custom_data"] = block.rstrip("\n")
        lines: list[str] = []
        if nested:
            lines.append("rosbag2_bagfile_information:")
            _mapping(info, 2, lines, None, raw)
        else:
            _mapping(info, 0, lines, None, raw)
        return "\n".join(lines) + "\n"
    except _Fallback:
        return _ruamel(data)


class MetadataYaml(PlugInsOnce):
    """ruamel's ``YAML`` whose ``dump`` writes :func:`metadata_text` (what rosbags' writer
    dumps: the bag metadata and QoS profile lists); put in place of ``YAML`` in rosbags'
    writer module while a bag is opened and closed."""

    def dump(self, data: Any, stream: Any = None, **kwargs: Any) -> Any:
        if self.typ != ["safe"] or self.default_flow_style is not False or stream is None or kwargs:
            return super().dump(data, stream, **kwargs)
        stream.write(metadata_text(data))
        return None
