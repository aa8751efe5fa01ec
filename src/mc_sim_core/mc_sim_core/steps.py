"""Integration-step indices of event times: the one rule every engine, node and table uses."""

from __future__ import annotations

import math


def step_index(t: float, dt: float) -> int:
    """Index of the first integration step (size ``dt`` s) at or after time ``t`` (s):
    ``ceil(t / dt)``, with a 1e-9 tolerance so that ``t`` a float multiple of ``dt`` maps to
    its own step. A set point or fault at ``t`` takes effect at this step."""
    return int(math.ceil(t / dt - 1e-9))
