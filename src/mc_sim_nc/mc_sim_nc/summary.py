"""Per-block figures of an interpolated program (for the run summary)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from mc_sim_nc.canonical import CanonicalBlock
from mc_sim_nc.interpolator import Trajectory


@dataclass(frozen=True)
class BlockFigures:
    """One executed block: its canonical ``index``, source ``line``, ``n`` word and ``text``;
    the first tick ``t_start`` (s) at which it runs, its ``duration`` (s, ticks times the
    period), highest path speed ``max_feed`` (mm/min) and spindle speed command
    ``max_spindle_rpm`` (rpm) while it runs."""

    index: int
    line: int
    n: int | None
    text: str
    t_start: float
    duration: float
    max_feed: float
    max_spindle_rpm: float


def block_figures(blocks: Sequence[CanonicalBlock], trajectory: Trajectory, period: float) -> list[BlockFigures]:
    """The figures of every block that runs for at least one tick, in program order."""
    block = trajectory.block
    if block.size == 0:
        return []
    change = np.flatnonzero(np.diff(block)) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [block.size]))
    by_index = {b.index: b for b in blocks}
    out = []
    for a, b in zip(starts, ends):
        src = by_index[int(block[a])]
        out.append(BlockFigures(src.index, src.line, src.n, src.text, float(trajectory.t[a]), float((b - a) * period),
                                float(trajectory.path_speed[a:b].max() * 60.0),
                                float(trajectory.spindle_rpm[a:b].max())))
    return out
