"""Canonical blocks to set points at the NC interpolation period, online and offline.

Profile: a trapezoidal speed profile along the path of every segment (:mod:`profile`),
its speed and acceleration limits derived from the per-axis limits and the segment's
direction (:mod:`path`); no jerk limit.  By default every block ends in an exact stop
(G61).  With G64 (tolerance P, or the setup's default) two consecutive lines are blended
by a corner arc tangent to both that stays within the tolerance of the programmed corner
(:func:`~mc_sim_nc.path.corner_arc`); the speed through a tangent junction is limited by
both segments and by a backward pass over the following segments so that the path can
always stop at the next exact stop (look-ahead).  G0 runs at the per-axis rapid rates,
feed moves at F (per minute, per revolution of the *actual* spindle speed, or inverse
time) times the feed override, capped by the path limits.

:class:`Interpolator` runs online, tick by tick: :meth:`Interpolator.step` takes the live
inputs (feed override, spindle override, actual spindle speed, actual axis positions) and
re-plans the current segment from its present speed whenever the cruise speed or the end
speed they imply changes.  :func:`interpolate` is the vectorised offline path for fixed
inputs; both evaluate the same profiles by the same floating-point operations, so with
the same fixed inputs they give the same set points bit for bit (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import chain
from typing import Sequence

import numpy as np

from mc_sim_nc.canonical import CanonicalBlock, Dwell, End, Motion, Spindle, Stop
from mc_sim_nc.path import AxisLimits, Segment, arc_segment, corner_arc, line_segment
from mc_sim_nc.profile import Profile, profiles
from mc_sim_nc.tokenizer import paused_gc


#: most set points :func:`interpolate` computes (about 8 GB of arrays for five axes)
MAX_OFFLINE_TICKS = 100_000_000


@dataclass(frozen=True)
class InterpolatorConfig:
    """Interpolation settings.

    Args:
        limits: one :class:`AxisLimits` per axis of the dialect, in its order.
        rotary: per axis, whether it is rotary (deg); default none.
        period: interpolation period (s), default 1 ms.
        chord_tolerance: largest chord error between two set points on an arc (mm).
        max_spindle_rpm: the machine's highest spindle speed (rpm), also the G96 limit
            when no G50 S is programmed.
    """

    limits: tuple[AxisLimits, ...]
    rotary: tuple[bool, ...] = ()
    period: float = 1e-3
    chord_tolerance: float = 1e-3
    max_spindle_rpm: float = math.inf

    def __post_init__(self) -> None:
        if not self.limits or not all(isinstance(lim, AxisLimits) for lim in self.limits):
            raise ValueError("InterpolatorConfig.limits: one AxisLimits per axis")
        if self.rotary and len(self.rotary) != len(self.limits):
            raise ValueError("InterpolatorConfig.rotary: one flag per axis")
        if not 1e-6 <= self.period <= 0.1:
            raise ValueError(f"InterpolatorConfig.period must lie in [1e-6, 0.1] s, got {self.period!r}")
        if not self.chord_tolerance > 0:
            raise ValueError("InterpolatorConfig.chord_tolerance must be > 0 (mm)")


@dataclass(frozen=True)
class SetPoint:
    """The set point of one tick: time ``t`` (s), axis ``position`` and ``velocity``
    (mm, mm/s; deg, deg/s), ``path_speed`` (mm/s), commanded ``spindle_rpm`` (>= 0, with the
    override) and ``spindle_direction`` (+1, -1, 0), the executing canonical ``block`` index,
    the ``events`` that took effect since the previous tick, ``paused`` (waiting at M0/M1
    for :meth:`Interpolator.resume`), ``done`` (program finished) and ``tcp`` (the
    position is a G43.4 tool-tip position in the work frame with B/C, for the machine's
    inverse kinematics, not a joint position)."""

    t: float
    position: np.ndarray
    velocity: np.ndarray
    path_speed: float
    spindle_rpm: float
    spindle_direction: int
    block: int
    events: tuple
    paused: bool
    done: bool
    tcp: bool = False


class _Item:
    __slots__ = ("kind", "block", "seg", "seconds", "action")

    def __init__(self, kind: str, block: int, seg: Segment | None = None, seconds: float = 0.0, action=None):
        self.kind, self.block, self.seg, self.seconds, self.action = kind, block, seg, seconds, action


def build_items(blocks: Sequence[CanonicalBlock], config: InterpolatorConfig) -> list:
    """Work items in execution order: segments (a :class:`Segment` is its own item), dwells,
    pauses and instant actions; G64 corners blended, the look-ahead end speeds set."""
    n = len(config.limits)
    rotary = tuple(config.rotary or (False,) * n)
    items: list[_Item] = []
    for block in blocks:
        for action in block.actions:
            if isinstance(action, Motion):
                if len(action.start) != n:
                    raise ValueError(f"block {block.index}: motion over {len(action.start)} axes, limits for {n}")
                if action.arc is not None:
                    seg = arc_segment(block.index, action, rotary, config.limits, config.chord_tolerance, config.period)
                else:
                    seg = line_segment(block.index, action, rotary, config.limits)
                if seg is not None:
                    seg.blend = action.blend
                    items.append(seg)
            elif isinstance(action, Dwell):
                items.append(_Item("dwell", block.index, seconds=action.seconds))
            elif isinstance(action, Stop) and action.pause:
                items.append(_Item("pause", block.index, action=action))
            else:
                items.append(_Item("act", block.index, action=action))
    items = _blend(items, config, rotary)
    _look_ahead(items, config)
    return items


def _blendable(a: Segment, b: Segment, rotary_idx: list[int]) -> bool:
    return (a.blend is not None and not a.is_arc and not b.is_arc and not a.tcp and not b.tcp
            and a.feed_mode == b.feed_mode and a.feed_mode in ("rapid", "per_minute", "per_rev")
            and not any([a.u[i] or b.u[i] for i in rotary_idx]))


def _blend(items: list, config: InterpolatorConfig, rotary: tuple[bool, ...]) -> list:
    out: list = []
    rotary_idx = [i for i, rot in enumerate(rotary) if rot]
    count = len(items)
    limits, chord, period = config.limits, config.chord_tolerance, config.period
    for k, item in enumerate(items):
        out.append(item)
        if item.kind != "seg" or item.blend is None or k + 1 == count:
            continue
        nxt = items[k + 1]
        if nxt.kind != "seg" or not _blendable(item, nxt, rotary_idx):
            continue
        made = corner_arc(item.block, item, nxt, item.blend, limits, chord, period)
        if made is None:
            continue
        d, arc = made
        item.length -= d
        item.end = arc.p0
        nxt.p0 = arc.end
        nxt.length -= d
        arc.blend = item.blend
        out.append(arc)
    return [i for i in out if i.kind != "seg" or i.length > 1e-12]


def _look_ahead(items: list[_Item], config: InterpolatorConfig) -> None:
    following: Segment | None = None
    for item in reversed(items):
        if item.kind != "seg":
            following = None if item.kind in ("dwell", "pause") or isinstance(item.action, End) else following
            continue
        seg = item.seg
        v = 0.0
        if following is not None and seg.blend is not None:
            t_end = seg.u if not seg.is_arc else seg.end_tangent
            if t_end is None:
                t_end = tuple(seg.tangent(seg.length))
            t_next = following.u if not following.is_arc else following.start_tangent
            if t_next is None:
                t_next = tuple(following.tangent(0.0))
            v = min(seg.v_lim, following.v_lim)
            for x, y, lim in zip(t_end, t_next, config.limits):
                c = abs(y - x)
                if c > 1e-12:
                    v = min(v, lim.a_max * config.period / c)
            v = min(v, math.sqrt(following.v_end_max ** 2 + 2.0 * following.a_lim * following.length))
        seg.v_end_max = v
        following = seg


def cruise_speed(seg: Segment, feed_override: float, spindle_rpm: float) -> float:
    """The path speed (mm/s) a segment aims for with these inputs."""
    mode = seg.feed_mode
    if mode == "rapid":
        return seg.v_lim
    if mode == "per_minute":
        v = seg.feed / 60.0
    elif mode == "per_rev":
        v = seg.feed * abs(spindle_rpm) / 60.0
    else:
        v = seg.length * seg.feed / 60.0
    return min(v * feed_override, seg.v_lim)


def css_rpm(spindle: Spindle, position: np.ndarray, machine_max: float) -> float:
    """The programmed spindle speed (rpm) without override: S (G97) or
    1000 Vc / (pi D) clamped by G50 S (G96)."""
    if spindle.surface_speed is None:
        return spindle.rpm
    diameter = 2.0 * abs(float(position[spindle.css_axis]) - spindle.css_center)
    clamp = spindle.max_rpm if spindle.max_rpm is not None else machine_max
    if diameter <= 0.0:
        return clamp
    return min(1000.0 * spindle.surface_speed / (math.pi * diameter), clamp)


def _start_position(items: list[_Item], n: int, start) -> np.ndarray:
    if start is not None:
        return np.asarray(start, dtype=float).copy()
    for item in items:
        if item.kind == "seg":
            return np.asarray(item.seg.point(0.0), dtype=float).copy()
    return np.zeros(n)


class Interpolator:
    """The online interpolator: one :meth:`step` per NC period.

    The k-th call of :meth:`step` (k = 0, 1, ...) returns the set point at t = k period,
    advancing from t_(k-1) with the inputs given (the live values of the machine).
    """

    def __init__(self, blocks: Sequence[CanonicalBlock], config: InterpolatorConfig, start=None) -> None:
        self.config = config
        with paused_gc():
            self.items = build_items(blocks, config)
        self.n = len(config.limits)
        self.k = -1
        self.i = 0
        self.t0 = 0.0          # absolute start time of the current item's plan
        self.v = 0.0           # path speed at the end of the previous segment
        self.plan: Profile | None = None
        self.plan_s0 = 0.0
        self.plan_ve = 0.0
        self.hold = _start_position(self.items, self.n, start)
        self.spindle = Spindle(0, 0.0)
        self.paused = False
        self._resume = False
        self.last_block = blocks[0].index if blocks else 0

    @property
    def done(self) -> bool:
        return self.i >= len(self.items)

    def resume(self) -> None:
        """Continue after a pausing M0/M1 (cycle start); the program goes on at the next step."""
        self._resume = True

    def _targets(self, k: int, feed_override: float, spindle_rpm: float) -> tuple[float, float]:
        seg = self.items[k].seg
        vc = cruise_speed(seg, feed_override, spindle_rpm)
        ve = 0.0
        if seg.v_end_max > 0.0 and k + 1 < len(self.items) and self.items[k + 1].kind == "seg":
            ve = min(seg.v_end_max, vc, cruise_speed(self.items[k + 1].seg, feed_override, spindle_rpm))
        return vc, ve

    def step(self, feed_override: float = 1.0, spindle_override: float = 1.0, spindle_rpm: float = 0.0,
             position: np.ndarray | None = None) -> SetPoint:
        """Advance one period; see the class docstring.

        Args:
            feed_override: factor on F (>= 0; rapids are not overridden).
            spindle_override: factor on the programmed spindle speed (>= 0).
            spindle_rpm: the actual (simulated) spindle speed (rpm), for feed per revolution.
            position: the actual axis positions in machine coordinates (mm, deg; the
                lathe's X as a radius), for G96; default the set point.
        """
        if not (feed_override >= 0 and spindle_override >= 0 and math.isfinite(feed_override)
                and math.isfinite(spindle_override) and math.isfinite(spindle_rpm)):
            raise ValueError("overrides must be finite and >= 0, the spindle speed finite")
        self.k += 1
        period = self.config.period
        t_now = self.k * period
        t_prev = (self.k - 1) * period
        items = self.items
        events: list = []
        # re-plan the running segment when its targets changed
        if self.plan is not None and self.k > 0:
            vc, ve = self._targets(self.i, feed_override, spindle_rpm)
            if vc != self.plan.vc or ve != self.plan_ve:
                s, v = self.plan.at_time(t_prev, self.t0)
                seg = items[self.i].seg
                self.plan_s0 += s
                self.plan = Profile(seg.length - self.plan_s0, v, vc, ve, seg.a_lim)
                self.plan_ve = ve
                self.t0 = t_prev
        while self.i < len(items):
            item = items[self.i]
            if item.kind == "seg":
                if self.plan is None:
                    vc, ve = self._targets(self.i, feed_override, spindle_rpm)
                    self.plan = Profile(item.seg.length, self.v, vc, ve, item.seg.a_lim)
                    self.plan_s0, self.plan_ve = 0.0, ve
                end = self.t0 + self.plan.duration
                if end > t_now:
                    break
                self.v = self.plan.ve
                self.hold = np.asarray(item.seg.end, dtype=float)
                self.plan = None
                self.t0 = end
            elif item.kind == "dwell":
                end = self.t0 + item.seconds
                if end > t_now:
                    break
                self.t0 = end
                self.v = 0.0
            elif item.kind == "pause":
                if not self._resume:
                    if not self.paused:
                        events.append(item.action)
                    self.paused = True
                    break
                self._resume = False
                self.paused = False
                self.t0 = t_now
                self.v = 0.0
            else:
                events.append(item.action)
                if isinstance(item.action, Spindle):
                    self.spindle = item.action
            self.last_block = item.block
            self.i += 1
        if self.i < len(items) and items[self.i].kind == "seg" and self.plan is not None:
            seg = items[self.i].seg
            s, v = self.plan.at_time(t_now, self.t0)
            s += self.plan_s0
            pos = seg.point(s)
            vel = seg.tangent(s) * v
            block = seg.block
            tcp = seg.tcp
        else:
            tcp = False
            pos, vel, v = self.hold, np.zeros(self.n), 0.0
            block = items[self.i].block if self.i < len(items) else self.last_block
        sp = self.spindle
        rpm = css_rpm(sp, pos if position is None else position, self.config.max_spindle_rpm)
        rpm = min(rpm * spindle_override, self.config.max_spindle_rpm) if sp.direction else 0.0
        return SetPoint(t_now, pos, vel, v, rpm, sp.direction, block, tuple(events), self.paused, self.done, tcp)


@dataclass(frozen=True)
class Trajectory:
    """Per-tick arrays of the offline path: ``t`` (K,), ``position``/``velocity`` (K, axes),
    ``path_speed`` (K,), ``block`` (K,) canonical block index, ``spindle_rpm`` and
    ``spindle_direction`` (K,); ``duration`` the program time (s); ``events``
    (time, block, action) of the instant actions; ``tcp`` (K,) whether the tick's position is
    a G43.4 tool-tip position (see :class:`SetPoint`)."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    path_speed: np.ndarray
    block: np.ndarray
    spindle_rpm: np.ndarray
    spindle_direction: np.ndarray
    duration: float
    events: tuple
    tcp: np.ndarray | None = None


def interpolate(blocks: Sequence[CanonicalBlock], config: InterpolatorConfig, start=None,
                spindle_rpm: float = 0.0) -> Trajectory:
    """The set points of the whole program for override 1 (vectorised).

    Feed per revolution uses the constant ``spindle_rpm``; a pausing M0/M1 is a
    ValueError (offline there is no one to press cycle start).
    """
    with paused_gc():
        items = build_items(blocks, config)
        return _interpolate(items, config, start, spindle_rpm)


def _interpolate(items: list[_Item], config: InterpolatorConfig, start, spindle_rpm: float) -> Trajectory:
    n = len(config.limits)
    period = config.period
    hold = _start_position(items, n, start)
    inf = math.inf
    zero = (0.0,) * n
    # pass 1 (sequential, floats only): entry and end speeds along the chains
    rows_p0, rows_u, arcs, blocks_of, kinds, tcps = [], [], [], [], [], []
    lengths, v0s, vcs, ves, accs, dwells = [], [], [], [], [], []
    scalar: list[int] = []             # rows whose profile starts above its cruise speed
    instants: list[tuple[int, int, object]] = []   # (timed rows before it, block, action)
    v = 0.0
    count_items = len(items)
    for k, item in enumerate(items):
        kind = item.kind
        if kind == "seg":
            seg = item.seg
            vc = cruise_speed(seg, 1.0, spindle_rpm)
            if vc <= 0.0:
                raise ValueError(f"block {seg.block}: the move never ends (feed per revolution with the "
                                 "spindle at rest?)")
            ve = 0.0
            if seg.v_end_max > 0.0 and k + 1 < count_items and items[k + 1].kind == "seg":
                ve = min(seg.v_end_max, vc, cruise_speed(items[k + 1].seg, 1.0, spindle_rpm))
            length, acc = seg.length, seg.a_lim
            if v > vc:
                scalar.append(len(kinds))
            lengths.append(length)
            v0s.append(v)
            vcs.append(vc)
            accs.append(acc)
            ves.append(ve)
            dwells.append(0.0)
            v = max(min(ve, vc), math.sqrt(max(v * v - 2.0 * acc * length, 0.0)))
            if seg.is_arc:
                arcs.append((len(kinds), seg))
                rows_p0.append(zero)
                rows_u.append(zero)
            else:
                rows_p0.append(seg.p0)
                rows_u.append(seg.u)
            blocks_of.append(seg.block)
            tcps.append(seg.tcp)
            kinds.append(True)
            hold = seg.end
        elif kind == "dwell":
            lengths.append(0.0)
            v0s.append(0.0)
            vcs.append(1.0)
            accs.append(1.0)
            ves.append(0.0)
            dwells.append(item.seconds)
            rows_p0.append(tuple(hold))
            rows_u.append(zero)
            blocks_of.append(item.block)
            tcps.append(False)
            kinds.append(False)
            v = 0.0
        elif kind == "pause":
            raise ValueError(f"block {item.block}: a pausing {item.action.kind} cannot run offline; "
                             "set it to 'ignore' or use the online Interpolator")
        else:
            instants.append((len(kinds), item.block, item.action))
    # pass 2 (vectorised): the profiles, their start and end times
    m = len(kinds)
    is_seg = np.array(kinds, dtype=bool)
    fields = profiles(np.array(lengths), np.array(v0s), np.array(vcs), np.array(ves), np.array(accs)) \
        if m else np.zeros((0, 11))
    for j in scalar:
        prof = Profile(lengths[j], v0s[j], vcs[j], ves[j], accs[j])
        fields[j] = (prof.t1, prof.t2, prof.t3, prof.s1, prof.s2, prof.v0, prof.v1, prof.a1, prof.a3,
                     prof.length, prof.ve)
    durations = np.where(is_seg, fields[:, 2], np.array(dwells)) if m else np.zeros(0)
    fields[~is_seg] = (inf, inf, inf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ends = np.cumsum(durations)
    starts = np.concatenate(([0.0], ends[:-1])) if m else np.zeros(0)
    duration = float(ends[-1]) if m else 0.0
    events = tuple((float(ends[i - 1]) if i else 0.0, block, action) for i, block, action in instants)
    spindles: list[tuple[float, Spindle]] = [(-math.inf, Spindle(0, 0.0))]
    spindles += [(t_e, action) for t_e, _, action in events if isinstance(action, Spindle)]
    hold = np.asarray(hold, dtype=float)
    if duration / period > MAX_OFFLINE_TICKS:
        raise ValueError(f"the program lasts {duration:.6g} s, more than the {MAX_OFFLINE_TICKS} set points of "
                         f"{period:g} s the offline path computes at once; use the online Interpolator")
    count = int(math.ceil(duration / period - 1e-9)) + 1 if duration > 0 else 1
    t = np.arange(count) * period
    p0 = np.fromiter(chain.from_iterable(rows_p0), dtype=float, count=m * n).reshape(m, n)
    u = np.fromiter(chain.from_iterable(rows_u), dtype=float, count=m * n).reshape(m, n)
    is_arc = np.zeros(m, dtype=bool)
    is_arc[[j for j, _ in arcs]] = True
    center = np.zeros((m, n))
    e1 = np.zeros((m, n))
    e2 = np.zeros((m, n))
    h = np.zeros((m, n))
    geo = np.ones((m, 5))        # r0 dr a0 sweep length
    if arcs:
        rows = [j for j, _ in arcs]
        k = len(arcs)

        def gather(name: str) -> np.ndarray:
            values = chain.from_iterable([getattr(seg, name) for _, seg in arcs])
            return np.fromiter(values, dtype=float, count=k * n).reshape(k, n)

        center[rows], e1[rows], e2[rows], h[rows] = gather("center"), gather("e1"), gather("e2"), gather("h")
        geo[rows] = np.fromiter(chain.from_iterable([(seg.r0, seg.dr, seg.a0, seg.sweep, seg.length)
                                                     for _, seg in arcs]), dtype=float, count=5 * k).reshape(k, 5)
    blocks_of = np.array(blocks_of, dtype=np.int64)
    # every segment has three phases, each a quadratic s(tau) from its start time on; a dwell
    # row is one phase of s = 0 over [start, end)
    seg_rows = is_seg[:, None]
    t1, t2 = fields[:, 0], fields[:, 1]
    bounds = np.where(seg_rows, np.stack([starts + t1, starts + t2, ends], axis=1),
                      np.stack([starts, starts, ends], axis=1)).ravel()
    phase_t0 = np.where(seg_rows, np.stack([starts, starts + t1, starts + t2], axis=1),
                        np.stack([starts, starts, starts], axis=1)).ravel()
    zeros = np.zeros(m)
    c0 = np.where(seg_rows, np.stack([zeros, fields[:, 3], fields[:, 4]], axis=1), 0.0).ravel()
    c1 = np.where(seg_rows, np.stack([fields[:, 5], fields[:, 6], fields[:, 6]], axis=1), 0.0).ravel()
    c2 = np.where(seg_rows, np.stack([0.5 * fields[:, 7], zeros, -0.5 * fields[:, 8]], axis=1), 0.0).ravel()
    phase = np.searchsorted(bounds, t, side="right") if m else np.zeros(count, dtype=np.int64)
    running = phase < 3 * m
    position = np.empty((count, n))
    position[:] = hold
    velocity = np.zeros((count, n))
    speed = np.zeros(count)
    block = np.full(count, items[-1].block if items else 0, dtype=np.int64)
    tcp = np.zeros(count, dtype=bool)
    if m and running.any():
        k_run = int(np.count_nonzero(running))   # running ticks come first: t is sorted
        ph = phase[:k_run]
        tau = t[:k_run] - phase_t0[ph]
        q1, q2 = c1[ph], c2[ph]
        s = c0[ph] + tau * (q1 + q2 * tau)
        vv = q1 + 2.0 * q2 * tau
        jr = ph // 3
        speed[:k_run] = vv
        block[:k_run] = blocks_of[jr]
        tcp[:k_run] = np.array(tcps, dtype=bool)[jr]
        if not arcs:
            uj = u[jr]
            np.multiply(uj, vv[:, None], out=velocity[:k_run])
            np.multiply(uj, s[:, None], out=uj)
            np.add(p0[jr], uj, out=position[:k_run])
        else:
            arc = is_arc[jr]
            lin = ~arc
            rows = np.arange(k_run)
            position[rows[lin]] = p0[jr[lin]] + u[jr[lin]] * s[lin, None]
            velocity[rows[lin]] = u[jr[lin]] * vv[lin, None]
            ja = jr[arc]
            r0, dr, a0, sweep, length = geo[ja].T
            sa = s[arc]
            ff = sa / length
            phi = a0 + sweep * ff
            r = r0 + dr * ff
            c, sn = np.cos(phi), np.sin(phi)
            position[rows[arc]] = center[ja] + r[:, None] * (c[:, None] * e1[ja] + sn[:, None] * e2[ja]) \
                + h[ja] * ff[:, None]
            tangent = ((r * sweep)[:, None] * (-sn[:, None] * e1[ja] + c[:, None] * e2[ja])
                       + dr[:, None] * (c[:, None] * e1[ja] + sn[:, None] * e2[ja]) + h[ja]) / length[:, None]
            velocity[rows[arc]] = tangent * vv[arc, None]
    # spindle per tick: the state last set at or before t, speed from the set point
    times = np.array([x[0] for x in spindles])
    which = np.searchsorted(times, t, side="right") - 1
    rpm = np.zeros(count)
    direction = np.zeros(count, dtype=np.int64)
    for w in np.unique(which):
        sp = spindles[w][1]
        sel = which == w
        direction[sel] = sp.direction
        if not sp.direction:
            continue
        if sp.surface_speed is None:
            rpm[sel] = min(sp.rpm, config.max_spindle_rpm)
        else:
            diameter = 2.0 * np.abs(position[sel, sp.css_axis] - sp.css_center)
            clamp = sp.max_rpm if sp.max_rpm is not None else config.max_spindle_rpm
            with np.errstate(divide="ignore"):
                n_css = np.where(diameter > 0, 1000.0 * sp.surface_speed / (math.pi * diameter), clamp)
            rpm[sel] = np.minimum(np.minimum(n_css, clamp), config.max_spindle_rpm)
    return Trajectory(t, position, velocity, speed, block, rpm, direction, duration, events, tcp)
