"""The supported G-code subset per dialect as Markdown, generated from the dialect files.

``docs/programs.md`` holds the output between the markers ``<!-- generated: mc_sim_nc
subset -->`` and ``<!-- end generated -->``; :func:`update_doc` rewrites it and a test
fails when :func:`stale` finds the page out of date.
"""

from __future__ import annotations

import re
from pathlib import Path

from mc_sim_nc.dialect import BUILTIN, Dialect, load_dialect

_BLOCK = re.compile(r"(<!-- generated: mc_sim_nc subset -->\n)(?P<body>.*?)(<!-- end generated -->)", re.DOTALL)
_MEANING = {
    "rapid": "rapid", "linear": "linear", "arc_cw": "arc CW", "arc_ccw": "arc CCW",
    "cycle_drill": "drilling cycle", "cycle_drill_dwell": "drilling cycle, dwell",
    "cycle_peck": "peck drilling cycle", "cycle_chip_break": "chip-break drilling cycle",
    "cycle_cancel": "cycle cancel", "xy": "XY plane", "xz": "XZ plane", "yz": "YZ plane",
    "absolute": "absolute", "incremental": "incremental", "per_minute": "feed per minute",
    "per_rev": "feed per revolution", "inverse_time": "inverse-time feed", "inch": "inch", "mm": "mm",
    "off": "off", "on": "tool length on", "tcp": "tool-centre-point control", "initial": "return to initial Z",
    "r_plane": "return to R", "work_offset": "work offset", "exact_stop": "exact stop",
    "blend": "blending (P tolerance)", "css": "constant surface speed", "rpm": "spindle rpm",
    "dwell": "dwell P", "home": "home (G28)", "machine_coordinates": "machine coordinates",
    "spindle_clamp": "spindle clamp S", "program_stop": "program stop", "optional_stop": "optional stop",
    "end": "program end", "end_rewind": "program end, rewind", "cw": "spindle CW", "ccw": "spindle CCW",
    "stop": "spindle stop", "change": "tool change", "mist": "mist coolant", "flood": "flood coolant",
}
_OFF = {"cutter_comp": "cutter comp. off", "tool_length": "tool length off", "coolant": "coolant off"}


def _sort_key(code: str) -> tuple:
    return (code[0] != "G", float(code[1:]))


def _cell(d: Dialect, code: str) -> str:
    if code in d.codes:
        c = d.codes[code]
        text = _OFF.get(c.group, "off") if c.meaning == "off" else _MEANING[c.meaning]
        return f"**{text}**" if code in d.defaults else text
    if code in d.aliases:
        return f"= {d.aliases[code]}"
    if code in d.refused:
        return "refused"
    return "-"


def subset_table(dialects: tuple[Dialect, ...] | None = None) -> str:
    """The codes of every dialect (bold: in force at program start; ``= G43.4``: alias;
    ``refused``: refused with the message of the second table; ``-``: not supported),
    the axes and words, then the refusal messages."""
    ds = dialects or tuple(load_dialect(name) for name in BUILTIN)
    header = "| | " + " | ".join(f"`{d.name}`" for d in ds) + " |"
    rule = "|---" * (len(ds) + 1) + "|"
    rows = [header, rule]
    rows.append("| description | " + " | ".join(d.description.replace("|", "/") for d in ds) + " |")
    rows.append("| axes | " + " | ".join(" ".join(d.axes) + (f" (diameter: {' '.join(sorted(d.diameter_axes))})"
                                                             if d.diameter_axes else "") for d in ds) + " |")
    rows.append("| other words | " + " | ".join(" ".join(sorted(d.words) + sorted(d.incremental_axes)) for d in ds)
                + " |")
    rows.append("| T word | " + " | ".join("T0101: tool and offset" if d.tool_word == "tool_offset" else
                                           "selects, M6 changes" for d in ds) + " |")
    codes = sorted({c for d in ds for c in (*d.codes, *d.aliases, *d.refused)}, key=_sort_key)
    for code in codes:
        rows.append(f"| {code} | " + " | ".join(_cell(d, code) for d in ds) + " |")
    rows += ["", "| dialect | refused code | message |", "|---|---|---|"]
    for d in ds:
        for code in sorted(d.refused, key=_sort_key):
            rows.append(f"| `{d.name}` | {code} | {d.refused[code].replace('|', '/')} |")
    return "\n".join(rows) + "\n"


def update_doc(text: str) -> str:
    """``text`` with its generated block replaced by the current table."""
    return _BLOCK.sub(lambda m: m.group(1) + subset_table() + m.group(3), text)


def stale(path: str | Path) -> bool:
    """Whether the generated block of ``path`` differs from the dialect files (or is missing)."""
    text = Path(path).read_text(encoding="utf-8")
    return _BLOCK.search(text) is None or update_doc(text) != text


if __name__ == "__main__":  # python -m mc_sim_nc.docs docs/programs.md: rewrite the table
    import sys

    target = Path(sys.argv[1])
    target.write_text(update_doc(target.read_text(encoding="utf-8")), encoding="utf-8")
