"""Canned drilling cycles G73, G81, G82, G83 expanded into canonical moves (G17).

Where the moves are (after LinuxCNC's G-code documentation; own code):

* preliminary: if the tool is below the retract plane R, rapid up to R; rapid in X/Y to
  the hole; rapid down to R;
* G81: feed to the bottom, rapid out to the clear level;  G82: the same with a dwell P at
  the bottom;
* G83: feed down by Q (or to the bottom), rapid out to R, rapid back down to the depth
  reached plus the clearance, feed down by the next Q, ... until the bottom; rapid out;
* G73: feed down by Q, rapid up by the clearance (chip break), feed on to the next depth,
  ... until the bottom; rapid out;
* the clear level is R (G99) or the higher of R and the Z at the start of the cycle (G98).
"""

from __future__ import annotations

from dataclasses import dataclass

from mc_sim_nc.canonical import Dwell, Motion


@dataclass(frozen=True)
class CycleWords:
    """The sticky words of a canned cycle as programmed: R, Z, Q, P (program units)."""

    r: float
    z: float
    q: float | None
    p: float


def expand_cycle(meaning: str, start: list[float], hole: list[float], zi: int, r: float, bottom: float,
                 clear: float, q: float, dwell: float, clearance: float, feed_mode: str,
                 feed: float) -> list:
    """The moves of one hole; machine coordinates (mm), ``hole`` the hole's X/Y with
    ``start``'s Z, ``zi`` the index of Z, ``q`` the peck depth, ``dwell`` in s."""
    out: list = []
    pos = list(start)

    def go(z: float | None = None, xy: list[float] | None = None, rapid: bool = True) -> None:
        nonlocal pos
        new = list(xy) if xy is not None else list(pos)
        new[zi] = pos[zi] if z is None else z
        if new == pos:
            return
        out.append(Motion("rapid", tuple(pos), tuple(new), "rapid", 0.0) if rapid else
                   Motion("linear", tuple(pos), tuple(new), feed_mode, feed))
        pos = new

    if pos[zi] < r:
        go(r)
    go(xy=hole)
    go(r)
    if meaning in ("cycle_drill", "cycle_drill_dwell"):
        go(bottom, rapid=False)
        if meaning == "cycle_drill_dwell" and dwell > 0:
            out.append(Dwell(dwell))
    else:
        depth = r
        while depth > bottom + 1e-12:
            target = max(depth - q, bottom)
            if meaning == "cycle_peck" and depth < r:
                go(depth + clearance)
            go(target, rapid=False)
            if target > bottom + 1e-12:
                if meaning == "cycle_peck":
                    go(r)
                else:
                    go(target + clearance)
            depth = target
    go(clear)
    if not out:  # a hole at the position where the tool already is, R = Z: nothing moves
        out.append(Motion("rapid", tuple(pos), tuple(pos), "rapid", 0.0))
    return out
