"""Canonical blocks: what the interpreter makes of a program, in machine coordinates.

Positions are tuples over the dialect's ``axes`` (mm for linear axes, the lathe's X as a
radius; deg for rotary axes), after work offset, tool offset and unit conversion.  One
canonical block per executed program block, its actions in the RS-274/NGC order of
execution (a canned cycle gives several motions in one block).  The frequent types
(:class:`Motion`, :class:`Arc`, :class:`CanonicalBlock`) are NamedTuples, cheap to build
by the hundred thousand; the others are frozen dataclasses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

#: feed modes of a :class:`Motion`
FEED_MODES = ("rapid", "per_minute", "per_rev", "inverse_time")


class Arc(NamedTuple):
    """Circular (or, with ``radius_end`` != ``radius``, slightly spiral) motion in a plane.

    ``axes`` are the indices of the plane's first and second axis (G17: X, Y; G18: Z, X;
    G19: Y, Z), ``center`` the centre in those two coordinates (mm), ``radius`` and
    ``radius_end`` the distance of start and end point from it (mm), ``sweep`` the signed
    angle (rad, > 0 counter-clockwise from the first towards the second axis).  Axes not in
    the plane move linearly with the angle (helix).
    """

    axes: tuple[int, int]
    center: tuple[float, float]
    radius: float
    radius_end: float
    sweep: float


class Motion(NamedTuple):
    """A rapid, linear or arc move from ``start`` to ``end`` (machine coordinates).

    ``feed`` by ``feed_mode``: ``per_minute`` in mm/min (deg/min for a move of rotary axes
    only), ``per_rev`` in mm per spindle revolution, ``inverse_time`` in 1/min (the move
    takes 1/feed minutes), 0 for ``rapid``.  ``tcp``: tool-centre-point control is on
    (G43.4); then ``start``/``end`` are the tool tip in the work frame (linear axes) and the
    B/C angles, for the machine's inverse kinematics, and ``tool_length`` (mm) is the
    active tool length.  ``blend``: the G64 path tolerance (mm) with which the end of this
    move may be rounded into the next, None for exact stop (G61).
    """

    kind: str
    start: tuple[float, ...]
    end: tuple[float, ...]
    feed_mode: str
    feed: float
    arc: Arc | None = None
    tcp: bool = False
    tool_length: float = 0.0
    blend: float | None = None


@dataclass(frozen=True)
class Dwell:
    """Hold position for ``seconds`` (G4, G82)."""

    seconds: float


@dataclass(frozen=True)
class Spindle:
    """The spindle state from here on.

    ``direction`` +1 (M3, clockwise), -1 (M4), 0 (M5, stopped); ``rpm`` the programmed
    speed (G97); with constant surface speed (G96) ``surface_speed`` in m/min and the
    speed is ``1000 surface_speed / (pi D)``, D the diameter of the tool tip (2 |x -
    ``css_center``| on the ``css_axis``-th axis), clamped to ``max_rpm`` (G50 S).
    """

    direction: int
    rpm: float
    surface_speed: float | None = None
    max_rpm: float | None = None
    css_axis: int = 0
    css_center: float = 0.0


@dataclass(frozen=True)
class ToolChange:
    """Tool ``tool`` into the spindle (M6) or turret position (lathe T word); ``offset``
    the offset number applied with it (lathe), None for a mill."""

    tool: int
    offset: int | None = None


@dataclass(frozen=True)
class Event:
    """An M function recorded as an event: ``code`` as written (``M8``), ``meaning``
    (``flood``, ``mist``, ``off``)."""

    code: str
    meaning: str


@dataclass(frozen=True)
class Stop:
    """M0 (``program_stop``) or M1 (``optional_stop``); ``pause``: the interpolator waits for
    :meth:`~mc_sim_nc.interpolator.Interpolator.resume` (else the stop is only recorded)."""

    kind: str
    pause: bool


@dataclass(frozen=True)
class End:
    """Program end (M2 or M30)."""

    code: str


Action = Motion | Dwell | Spindle | ToolChange | Event | Stop | End


class CanonicalBlock(NamedTuple):
    """One executed block: ``index`` (0-based among executed blocks), 1-based ``line`` and
    ``column`` in ``source``, the ``n`` word, the block ``text`` and its ``actions``."""

    index: int
    line: int
    column: int
    n: int | None
    text: str
    actions: tuple[Action, ...]

    @property
    def motions(self) -> tuple[Motion, ...]:
        return tuple(a for a in self.actions if isinstance(a, Motion))
