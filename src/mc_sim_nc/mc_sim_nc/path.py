"""Canonical motions to path segments with their speed and acceleration limits.

A segment maps its path parameter s in [0, L] to axis positions.  L is the length in the
linear axes (mm), or in the rotary axes (deg) for a move of rotary axes only.  Lines move
every axis in proportion; arcs (the programmed ones and the G64 corner arcs) are
``c + r(s) (cos(a0 + phi) e1 + sin(a0 + phi) e2) + h s / L`` with phi = sweep s / L,
e1 and e2 orthonormal vectors of the arc plane (any two axes, or any plane for a corner arc)
and h the linear motion of the other axes (helix).

Limits along the path, from the per-axis limits (v_max, a_max, rapid rate):

* a line's speed limit is min over axes i of limit_i / |u_i| (u = dp/ds), its acceleration
  limit min a_max,i / |u_i|;
* an arc shares each plane axis' acceleration between the tangential and the centripetal
  part: tangential at most half the smallest plane-axis a_max, speed at most
  sqrt(a_max r / 2) (centripetal v^2/r within the other half), at most each plane axis'
  v_max, and small enough that the chord between two set points (one NC period apart)
  stays within the chordal tolerance: v <= 2 r acos(1 - tol / r) / period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mc_sim_nc.canonical import Motion


@dataclass(frozen=True)
class AxisLimits:
    """Limits of one axis: ``v_max`` (mm/s or deg/s) for feed moves, ``a_max`` (mm/s^2, deg/s^2),
    ``rapid`` the G0 rate (mm/s, deg/s; default ``v_max``)."""

    v_max: float
    a_max: float
    rapid: float | None = None

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"AxisLimits.{name} must be a finite number > 0, got {value!r}")
        if self.rapid is not None and not (math.isfinite(self.rapid) and self.rapid > 0):
            raise ValueError(f"AxisLimits.rapid must be a finite number > 0, got {self.rapid!r}")

    @property
    def rapid_rate(self) -> float:
        return self.v_max if self.rapid is None else self.rapid


class Segment:
    """One path segment (a line or an arc) of a canonical block; also the interpolator's
    work item for it (``kind`` ``"seg"``)."""

    kind = "seg"

    @property
    def seg(self) -> "Segment":
        return self

    __slots__ = ("block", "is_arc", "length", "p0", "u", "center", "e1", "e2", "r0", "dr", "a0", "sweep",
                 "h", "feed_mode", "feed", "v_lim", "a_lim", "blend", "end", "rotary_only", "tcp", "v_end_max",
                 "end_tangent", "start_tangent")

    def __init__(self, block: int) -> None:
        self.block = block
        self.v_end_max = 0.0
        self.blend = None
        self.tcp = False
        self.end_tangent = None  # dp/ds at the end and the start, as tuples, where known (corner arcs)
        self.start_tangent = None

    def point(self, s: float) -> np.ndarray:
        if not self.is_arc:
            return np.add(self.p0, np.multiply(self.u, s))
        f = s / self.length
        phi = self.a0 + self.sweep * f
        r = self.r0 + self.dr * f
        e1, e2 = np.asarray(self.e1), np.asarray(self.e2)
        return np.asarray(self.center) + r * (math.cos(phi) * e1 + math.sin(phi) * e2) + np.asarray(self.h) * f

    def tangent(self, s: float) -> np.ndarray:
        """dp/ds at ``s``."""
        if not self.is_arc:
            return np.asarray(self.u, dtype=float)
        f = s / self.length
        phi = self.a0 + self.sweep * f
        r = self.r0 + self.dr * f
        c, sn = math.cos(phi), math.sin(phi)
        e1, e2 = np.asarray(self.e1), np.asarray(self.e2)
        return ((r * self.sweep * (-sn * e1 + c * e2) + self.dr * (c * e1 + sn * e2))
                + np.asarray(self.h)) / self.length


def line_segment(block: int, motion: Motion, rotary: tuple[bool, ...], limits) -> Segment | None:
    """The line of ``motion`` (start and end as tuples); positions stay tuples (cheap)."""
    p0, p1 = motion.start, motion.end
    delta = [b - a for a, b in zip(p0, p1)]
    linear = math.sqrt(sum([d * d for d, rot in zip(delta, rotary) if not rot]))
    rot_only = linear <= 1e-12
    length = math.sqrt(sum([d * d for d, rot in zip(delta, rotary) if rot])) if rot_only else linear
    if length <= 1e-12:
        return None
    seg = Segment(block)
    seg.is_arc, seg.length, seg.p0 = False, length, p0
    u = seg.u = tuple([d / length for d in delta])
    seg.rotary_only = rot_only
    seg.end = p1
    rapid = motion.kind == "rapid"
    v, a = math.inf, math.inf
    for c, lim in zip(u, limits):
        if c:
            c = abs(c)
            v = min(v, (lim.rapid_rate if rapid else lim.v_max) / c)
            a = min(a, lim.a_max / c)
    seg.v_lim, seg.a_lim = v, a
    seg.feed_mode, seg.feed, seg.tcp = motion.feed_mode, motion.feed, motion.tcp
    return seg


def _feed(seg: Segment, motion: Motion) -> None:
    seg.feed_mode, seg.feed = motion.feed_mode, motion.feed
    seg.tcp = motion.tcp


def arc_segment(block: int, motion: Motion, rotary: tuple[bool, ...], limits, chord_tol: float, period: float) -> Segment | None:
    arc = motion.arc
    p0 = np.asarray(motion.start, dtype=float)
    p1 = np.asarray(motion.end, dtype=float)
    n = len(p0)
    i1, i2 = arc.axes
    e1, e2 = np.zeros(n), np.zeros(n)
    e1[i1], e2[i2] = 1.0, 1.0
    center = p0.copy()
    center[i1], center[i2] = arc.center
    h = p1 - p0
    h[i1] = h[i2] = 0.0
    a0 = math.atan2(p0[i2] - arc.center[1], p0[i1] - arc.center[0])
    r_mean = 0.5 * (arc.radius + arc.radius_end)
    lin_h = math.sqrt(sum(float(x) ** 2 for x, rot in zip(h, rotary) if not rot))
    length = math.hypot(r_mean * abs(arc.sweep), lin_h)
    if length <= 1e-12:
        return None
    seg = Segment(block)
    seg.is_arc, seg.length, seg.center, seg.e1, seg.e2 = True, length, center, e1, e2
    seg.r0, seg.dr, seg.a0, seg.sweep, seg.h = arc.radius, arc.radius_end - arc.radius, a0, arc.sweep, h
    seg.rotary_only = False
    seg.end = motion.end
    seg.p0 = motion.start
    _arc_limits(seg, limits, [i1, i2], min(arc.radius, arc.radius_end), chord_tol, period, motion.kind == "rapid")
    _feed(seg, motion)
    return seg


def _arc_limits(seg: Segment, limits, plane: list[int], r: float, chord_tol: float, period: float,
                rapid: bool = False) -> None:
    scale = r * abs(seg.sweep) / seg.length  # |dp_i/ds| bound of the plane axes
    v, a = math.inf, math.inf
    a_plane = math.inf
    for i, lim in enumerate(limits):
        c = scale if i in plane else abs(float(seg.h[i])) / seg.length
        if c > 1e-15:
            v = min(v, (lim.rapid_rate if rapid else lim.v_max) / c)
            a = min(a, lim.a_max / c)
        if i in plane:
            a_plane = min(a_plane, lim.a_max)
    a = min(a, 0.5 * a_plane)
    v = min(v, math.sqrt(0.5 * a_plane * r))
    if chord_tol < r:
        v = min(v, 2.0 * r * math.acos(1.0 - chord_tol / r) / period)
    seg.v_lim, seg.a_lim = v, a


def corner_arc(block: int, a: Segment, b: Segment, tol: float, limits, chord_tol: float,
               period: float) -> tuple[float, Segment] | None:
    """The G64 corner arc between lines ``a`` and ``b`` (which meet at a's end): the arc
    tangent to both whose midpoint lies ``tol`` (or less, on short lines) inside the
    corner; returns the distance d it cuts off both lines and the arc, or None (tangent or
    reversing lines).  Small vectors as tuples (pure Python is faster than numpy here)."""
    ua, ub = a.u, b.u
    cos_t = sum(x * y for x, y in zip(ua, ub))
    theta = math.acos(max(-1.0, min(1.0, cos_t)))
    if theta < 1e-6 or theta > math.pi - 1e-6:
        return None
    half = 0.5 * theta
    radius = tol * math.cos(half) / (2.0 * math.sin(0.5 * half) ** 2)  # 1 - cos(half), without cancellation
    d = radius * math.tan(half)
    d_max = 0.5 * min(a.length, b.length)
    if d > d_max:
        d = d_max
        radius = d / math.tan(half)
    corner = a.end
    t1 = tuple([c - x * d for c, x in zip(corner, ua)])
    normal = [y - cos_t * x for x, y in zip(ua, ub)]
    norm = math.sqrt(sum([x * x for x in normal]))
    normal = [x / norm for x in normal]
    seg = Segment(block)
    seg.is_arc = True
    seg.center = tuple([p + radius * x for p, x in zip(t1, normal)])   # tuples: point() converts
    seg.e1, seg.e2 = tuple([-x for x in normal]), ua
    seg.r0, seg.dr, seg.a0, seg.sweep = radius, 0.0, 0.0, theta
    seg.h = (0.0,) * len(ua)
    seg.length = radius * theta
    seg.rotary_only = False
    seg.p0 = t1
    seg.end = tuple([c + y * d for c, y in zip(corner, ub)])
    # the corner plane is not an axis plane: bound |dp_i/ds| by 1 for the axes involved
    involved = [lim for x, y, lim in zip(ua, ub, limits) if x or y]
    v = min([lim.v_max for lim in involved])
    a_plane = min([lim.a_max for lim in involved])
    v_arc = math.sqrt(0.5 * a_plane * radius)
    if v_arc < v:
        v = v_arc
    if chord_tol < radius:
        v_chord = 2.0 * radius * math.acos(1.0 - chord_tol / radius) / period
        if v_chord < v:
            v = v_chord
    seg.v_lim, seg.a_lim = v, 0.5 * a_plane
    seg.feed_mode, seg.feed, seg.tcp = a.feed_mode, min(a.feed, b.feed), a.tcp
    seg.start_tangent = ua
    st, ct = math.sin(theta), math.cos(theta)
    seg.end_tangent = tuple([st * n + ct * x for n, x in zip(normal, ua)])
    return d, seg
