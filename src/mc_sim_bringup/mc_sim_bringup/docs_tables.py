"""The tables of ``mc-sim params`` (Markdown, generated from the code) and the generated
blocks of the docs that hold them.

A generated block in a Markdown file is the output of one ``mc-sim params`` command between
two markers; :func:`update_blocks` rewrites them, :func:`stale_blocks` lists those that no
longer match the code (a test fails on any)::

    <!-- generated: mc-sim params nodes spindle_drive -->
    ...
    <!-- end generated -->
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

#: what ``mc-sim params`` prints: model parameter tables, topic tables, node parameters
WHAT = ("params", "topics", "lathe-params", "lathe-topics", "five_axis-params", "five_axis-topics", "nodes")

_BLOCK = re.compile(r"(<!-- generated: mc-sim params(?P<args>[^>]*?)-->\n)(?P<body>.*?)(<!-- end generated -->)",
                    re.DOTALL)


def model_parameter_table(lathe: bool = False, five_axis: bool = False) -> str:
    """Every model parameter of the MC5 (or the lathe, or the five-axis machine) with unit,
    range, default, meaning."""
    from mc_sim_core.params import schema_rows

    if five_axis:
        from mc_sim_drives.five_axis_params import MODELS
        from mc_sim_process.five_axis_path import FiveAxisParams

        sets = tuple((entry.params, f"axes.<{name}>.") for name, entry in MODELS.items()) + \
            ((FiveAxisParams, "<path preset>."),)
    elif lathe:
        from mc_sim_drives.pwm_dc_spindle_drive import PwmDcSpindleDriveParams
        from mc_sim_process.turning import TurningForceParams

        sets = ((PwmDcSpindleDriveParams, "spindle_drive."), (TurningForceParams, "<force_model>."))
    else:
        from mc_sim_drives.dc_spindle_drive import DcSpindleDriveParams
        from mc_sim_drives.pmsm_feed_drive import PmsmFeedDriveParams
        from mc_sim_process.kienzle import KienzleMaterial

        sets = ((DcSpindleDriveParams, "main_drive."), (PmsmFeedDriveParams, "feed_x."),
                (KienzleMaterial, "<material>."))
    lines = ["| key | unit | range | default | meaning |", "|---|---|---|---|---|"]
    for cls, prefix in sets:
        for row in schema_rows(cls, prefix):
            lines.append("| " + " | ".join(f"`{row[0]}`" if i == 0 else row[i] for i in range(5)) + " |")
    return "\n".join(lines)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _default(value: object) -> str:
    if value is None:
        return "required"
    return f"`{str(value).lower() if isinstance(value, bool) else repr(value)}`"


def node_parameter_tables(names: list[str] | None = None) -> str:
    """The ROS parameters of each node (all of :data:`graph.NODES`, or ``names``), as its
    ``--help`` lists them: one table per node, model variants in tables of their own."""
    import importlib

    from mc_sim_core.errors import ConfigError
    from mc_sim_core.ros import node_parameters

    from mc_sim_bringup.graph import NODES

    unknown = [n for n in names or [] if n not in NODES]
    if unknown:
        raise ConfigError("mc-sim params nodes", "node", f"{', '.join(unknown)}: not a node; one of {', '.join(NODES)}")
    out: list[str] = []
    for name in names or list(NODES):
        pkg, exe, target = NODES[name]
        module, cls = target.split(":")
        _, sections = node_parameters(getattr(importlib.import_module(module), cls))
        out.append(f"#### `{exe}` (package `{pkg}`)")
        for label, decls in sections:
            out.append("")
            if label:
                out += [f"{label}:", ""]
            out += ["| parameter | default | description |", "|---|---|---|"]
            out += [f"| `{p}` | {_cell(_default(d))} | {_cell(desc)} |" for p, d, desc in decls]
        out.append("")
    return "\n".join(out).rstrip()


def render(what: str, names: list[str] | None = None) -> str:
    """The output of ``mc-sim params WHAT [NAMES]``."""
    from mc_sim_core.topics import topic_table_markdown

    if what.endswith("topics"):
        from mc_sim_core.machines import machine_kind

        kind = machine_kind(what.split("-")[0] if "-" in what else "mc5")
        return topic_table_markdown(kind.namespace, kind.name)
    if what.endswith("params"):
        return model_parameter_table(lathe=what == "lathe-params", five_axis=what == "five_axis-params")
    if what == "nodes":
        return node_parameter_tables(names)
    raise ValueError(f"{what!r}: not one of {', '.join(WHAT)}")


def _render_args(args: str) -> str:
    what, *names = shlex.split(args) or ["params"]
    return render(what, names)


def update_blocks(text: str) -> str:
    """``text`` with every generated block rendered from the code."""
    return _BLOCK.sub(lambda m: m.group(1) + _render_args(m.group("args")) + "\n" + m.group(4), text)


def stale_blocks(path: Path) -> list[str]:
    """The commands of the generated blocks of ``path`` whose text differs from the code's."""
    text = path.read_text(encoding="utf-8")
    return [f"mc-sim params{m.group('args').rstrip()}" for m in _BLOCK.finditer(text)
            if m.group("body") != _render_args(m.group("args")) + "\n"]
