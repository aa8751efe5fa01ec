"""NC dialects as data: the modal-group table of a machine's G-code, read from YAML.

A dialect file (``mc_sim_nc/dialects/<name>.yaml``, or any file passed to
:func:`load_dialect`) maps every accepted code to a modal group and a *meaning*
(``G99: [feed_mode, per_rev]``); the interpreter implements meanings, never code numbers,
so a new dialect is a new file.  Keys:

``name``, ``description``; ``axes`` (axis words, in the order of the canonical positions),
``rotary_axes`` (in deg), ``diameter_axes`` (programmed in diameter, e.g. lathe X),
``incremental_axes`` (Fanuc lathe ``U: X``); ``words`` (other accepted letters),
``word_ranges`` (letter -> [min, max]); ``tool_word`` (``select``: T selects, M6 changes;
``tool_offset``: T0101 changes to tool 01 with offset 01); ``codes``; ``aliases``
(``G234: G43.4``); ``refused`` (code -> the message given); ``defaults`` (codes in force
at program start); ``cycle_clearance`` (mm, the G73/G83 back-off); optional
``dwell_p_scale`` (seconds per unit of P, default 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from mc_sim_core.errors import ConfigError
from mc_sim_core.yamlio import load_yaml, parse_yaml_text

#: modal (and non-modal) groups the interpreter knows, with the meanings each may carry
GROUP_MEANINGS: dict[str, frozenset[str]] = {
    "motion": frozenset({"rapid", "linear", "arc_cw", "arc_ccw", "cycle_drill", "cycle_drill_dwell",
                         "cycle_peck", "cycle_chip_break", "cycle_cancel"}),
    "plane": frozenset({"xy", "xz", "yz"}),
    "distance": frozenset({"absolute", "incremental"}),
    "feed_mode": frozenset({"per_minute", "per_rev", "inverse_time"}),
    "units": frozenset({"inch", "mm"}),
    "cutter_comp": frozenset({"off"}),
    "tool_length": frozenset({"on", "off", "tcp"}),
    "return_mode": frozenset({"initial", "r_plane"}),
    "coordinate_system": frozenset({"work_offset"}),
    "path_control": frozenset({"exact_stop", "blend"}),
    "spindle_mode": frozenset({"css", "rpm"}),
    "non_modal": frozenset({"dwell", "home", "machine_coordinates", "spindle_clamp"}),
    "stopping": frozenset({"program_stop", "optional_stop", "end", "end_rewind"}),
    "spindle": frozenset({"cw", "ccw", "stop"}),
    "tool_change": frozenset({"change"}),
    "coolant": frozenset({"mist", "flood", "off"}),
}
#: groups whose code stays in force (the others act in their block only)
MODAL_GROUPS = ("motion", "plane", "distance", "feed_mode", "units", "cutter_comp", "tool_length",
                "return_mode", "coordinate_system", "path_control", "spindle_mode")
#: letters with a fixed role: never listed under ``words``
_FIXED = frozenset("GMNO")
_KEYS = {"name", "description", "axes", "rotary_axes", "diameter_axes", "incremental_axes", "words",
         "word_ranges", "tool_word", "codes", "aliases", "refused", "defaults", "cycle_clearance",
         "dwell_p_scale"}
_REQUIRED = {"name", "axes", "codes", "defaults"}
BUILTIN = ("fanuc_mill", "fanuc_lathe", "iso_lathe", "fanuc_5axis")


@dataclass(frozen=True)
class Code:
    """One accepted code: its ``group`` and ``meaning``."""

    name: str
    group: str
    meaning: str


@dataclass(frozen=True)
class Dialect:
    """The modal-group table of one machine's G-code (see the module docstring)."""

    name: str
    description: str
    source: str
    axes: tuple[str, ...]
    rotary_axes: frozenset[str]
    diameter_axes: frozenset[str]
    incremental_axes: Mapping[str, str]
    words: frozenset[str]
    word_ranges: Mapping[str, tuple[float, float]]
    tool_word: str
    codes: Mapping[str, Code]
    aliases: Mapping[str, str]
    refused: Mapping[str, str]
    defaults: tuple[str, ...]
    cycle_clearance: float = 0.254
    dwell_p_scale: float = 1.0

    def lookup(self, code: str) -> Code | None:
        """The code that ``code`` (after its alias) stands for, or None if not accepted."""
        return self.codes.get(self.aliases.get(code, code))

    def meaning(self, group: str, meaning: str) -> bool:
        """Whether some code of this dialect has ``meaning`` in ``group``."""
        return any(c.group == group and c.meaning == meaning for c in self.codes.values())


def dialect_path(name: str) -> Path:
    """The file of built-in dialect ``name``."""
    return Path(str(resources.files("mc_sim_nc") / "dialects" / f"{name}.yaml"))


def load_dialect(name_or_path: str | Path) -> Dialect:
    """A built-in dialect by name (``fanuc_mill``, ``fanuc_lathe``, ``iso_lathe``,
    ``fanuc_5axis``) or any dialect file by path; a bad file is a ConfigError naming it."""
    text = str(name_or_path)
    if text in BUILTIN:
        path = dialect_path(text)
    else:
        path = Path(text)
        if not path.is_file():
            raise ConfigError(text, "", f"no such dialect file; the built-in dialects are {', '.join(BUILTIN)}")
    return parse_dialect(load_yaml(path), str(path))


def parse_dialect_text(text: str, source: str = "<dialect>") -> Dialect:
    """A dialect from YAML text."""
    return parse_dialect(parse_yaml_text(text, source, ""), source)


def _letters(value: Any, source: str, key: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and len(v) == 1 and v.isalpha()
                                              and v.isupper() for v in value):
        raise ConfigError(source, key, f"expected a list of upper-case letters, got {value!r}")
    if set(value) & _FIXED:
        raise ConfigError(source, key, "G, M, N and O have fixed roles and are not listed")
    return tuple(value)


def _code_name(value: Any, source: str, key: str) -> str:
    if not isinstance(value, str) or len(value) < 2 or value[0] not in "GM":
        raise ConfigError(source, key, f"expected a G or M code such as G1 or M30, got {value!r}")
    try:
        number = float(value[1:])
    except ValueError:
        raise ConfigError(source, key, f"expected a G or M code such as G1 or M30, got {value!r}") from None
    from mc_sim_nc.tokenizer import code_name
    if code_name(value[0], number) != value:
        raise ConfigError(source, key, f"write the code as {code_name(value[0], number)}, not {value!r}")
    return value


def parse_dialect(data: Any, source: str) -> Dialect:
    """Validate a parsed dialect mapping (every key checked, errors name file and key)."""
    if not isinstance(data, dict):
        raise ConfigError(source, "", "a dialect file is a mapping")
    unknown = set(data) - _KEYS
    if unknown:
        raise ConfigError(source, sorted(unknown)[0], f"unknown key; allowed: {', '.join(sorted(_KEYS))}")
    missing = _REQUIRED - set(data)
    if missing:
        raise ConfigError(source, sorted(missing)[0], "required key missing")
    name = data["name"]
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(source, "name", f"expected an identifier, got {name!r}")
    axes = _letters(data["axes"], source, "axes")
    rotary = _letters(data.get("rotary_axes", []), source, "rotary_axes")
    diameter = _letters(data.get("diameter_axes", []), source, "diameter_axes")
    for key, group in (("rotary_axes", rotary), ("diameter_axes", diameter)):
        if not set(group) <= set(axes):
            raise ConfigError(source, key, f"every entry must be one of axes {list(axes)}")
    incremental = data.get("incremental_axes", {}) or {}
    if not isinstance(incremental, dict) or not all(isinstance(k, str) and v in axes for k, v in incremental.items()):
        raise ConfigError(source, "incremental_axes", f"expected letter: axis (one of {list(axes)})")
    words = _letters(data.get("words", []), source, "words")
    letters = set(axes) | set(words) | set(incremental)
    if len(letters) != len(axes) + len(words) + len(incremental):
        raise ConfigError(source, "words", "a letter is listed twice among axes, incremental_axes and words")
    ranges: dict[str, tuple[float, float]] = {}
    for letter, rng in (data.get("word_ranges", {}) or {}).items():
        key = f"word_ranges.{letter}"
        if letter not in letters:
            raise ConfigError(source, key, "not an accepted word of this dialect")
        if (not isinstance(rng, list) or len(rng) != 2 or not all(isinstance(v, (int, float)) for v in rng)
                or not rng[0] <= rng[1]):
            raise ConfigError(source, key, f"expected [min, max] with min <= max, got {rng!r}")
        ranges[letter] = (float(rng[0]), float(rng[1]))
    tool_word = data.get("tool_word", "select")
    if tool_word not in ("select", "tool_offset"):
        raise ConfigError(source, "tool_word", f"expected select or tool_offset, got {tool_word!r}")
    if not isinstance(data["codes"], dict) or not data["codes"]:
        raise ConfigError(source, "codes", "expected a mapping code: [group, meaning]")
    codes: dict[str, Code] = {}
    for raw, entry in data["codes"].items():
        code = _code_name(raw, source, f"codes.{raw}")
        if (not isinstance(entry, list) or len(entry) != 2 or entry[0] not in GROUP_MEANINGS
                or entry[1] not in GROUP_MEANINGS[entry[0]]):
            groups = "; ".join(f"{g}: {', '.join(sorted(m))}" for g, m in GROUP_MEANINGS.items())
            raise ConfigError(source, f"codes.{raw}", f"expected [group, meaning] with one of {groups}; got {entry!r}")
        if (code[0] == "M") != (entry[0] in ("stopping", "spindle", "tool_change", "coolant")):
            raise ConfigError(source, f"codes.{raw}", "G codes belong to G groups, M codes to stopping, "
                                                      "spindle, tool_change or coolant")
        codes[code] = Code(code, entry[0], entry[1])
    aliases: dict[str, str] = {}
    for raw, target in (data.get("aliases", {}) or {}).items():
        code = _code_name(raw, source, f"aliases.{raw}")
        if target not in codes or code in codes:
            raise ConfigError(source, f"aliases.{raw}", f"an alias names an accepted code and is none itself; "
                                                        f"got {raw} -> {target!r}")
        aliases[code] = target
    refused: dict[str, str] = {}
    for raw, message in (data.get("refused", {}) or {}).items():
        code = _code_name(raw, source, f"refused.{raw}")
        if code in codes or code in aliases or not isinstance(message, str):
            raise ConfigError(source, f"refused.{raw}", "a refused code is not accepted and has a message")
        refused[code] = message
    defaults = data["defaults"]
    if not isinstance(defaults, list) or not all(isinstance(c, str) and c in codes and codes[c].group in MODAL_GROUPS
                                                 for c in defaults):
        raise ConfigError(source, "defaults", "expected a list of modal codes of this dialect")
    groups = [codes[c].group for c in defaults]
    if len(set(groups)) != len(groups):
        raise ConfigError(source, "defaults", "two defaults of the same modal group")
    values = {}
    for key, default in (("cycle_clearance", 0.254), ("dwell_p_scale", 1.0)):
        value = data.get(key, default)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0 < value <= 1000:
            raise ConfigError(source, key, f"expected a number in (0, 1000], got {value!r}")
        values[key] = float(value)
    return Dialect(
        name=name, description=str(data.get("description", "")), source=source, axes=axes,
        rotary_axes=frozenset(rotary), diameter_axes=frozenset(diameter), incremental_axes=dict(incremental),
        words=frozenset(words), word_ranges=ranges, tool_word=tool_word, codes=codes, aliases=aliases,
        refused=refused, defaults=tuple(defaults), **values)
