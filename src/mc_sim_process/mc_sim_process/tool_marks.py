"""Machined surface and tool marks of the cone frustum (paper C Fig. 8, spec C.8).

From the TCP and tool-axis time series in the W frame (FK of actual axis positions,
:func:`mc_sim_process.five_axis_path.forward_kinematics`):

1. **Sampling** at the tooth-passing instants ``t_k = t_0 + k 60 / (n z)`` (``t_0 = 0``,
   spindle at nominal speed), by linear interpolation of ``P_W`` and ``t_W``.
2. **Two profile planes** ``z_W = 0`` and ``z_W = a_p``: tool-axis point
   ``C_k = P_k + s_k t_k`` with ``s_k = (z_p - P_k,z) / t_k,z``.
3. **Cutting-edge trajectory**: the circle of radius ``R_t`` about ``C_k`` in the plane.
4. **Robust lower envelope** in polar coordinates ``(r, psi)`` about the cone axis:
   ``r_s(psi) = min_k [rho_k cos(psi - psi_k) - sqrt(R_t^2 - rho_k^2 sin^2(psi - psi_k))]``
   over the circles with ``|rho_k sin(psi - psi_k)| <= R_t`` (each circle's near branch,
   seen from the axis). The tool marks are the breakpoints where the argmin changes.
5. **Tool marks** of the two planes are joined when they separate the same circle pair.

The envelope (:func:`envelope`) is exact and windowed. Circles are sorted by ``psi``.
Each pair of neighbours whose centres are less than ``2 R_t`` apart is looked at once.
Take their inner intersection point (closer to the axis). If it lies on the near branch
of both circles, the branches cross there (two equal circles meet in at most two
points; the outer one is not used: for neighbours on the cone it lies on a far branch). The circle whose branch rises
faster at the crossing is the lower one before it. So it is cut off after the crossing,
and the other circle is cut off before it. If the inner point is not on both near
branches (a large radial offset against a small tangential one), one circle lies below
the other on their common angles. The higher circle then counts as fully superseded
(what it has outside the common angles lies near its range ends, where nearer circles
are lower). Each circle's envelope arc is what remains of its own angular range. This is
O(N W) for N circles and W neighbours per circle (about 230 with the C.2 values), in a
compiled loop (:func:`mc_sim_core.jit.kernel`), and it never builds an N x N matrix.
:func:`envelope_radius` evaluates the min formula above directly over the same window.
The tests use it to confirm the arcs and the marks.
:func:`pairwise_marks` is the simple form of C.8 step 4: consecutive circles only.

``rho_nominal`` (spec inconsistency, resolved here): the cutting edge is taken as a circle
of radius ``R_t`` in the profile plane (C.8 step 3). Its centre lies on the tool axis, at
``R_c(z_p) = R_TCP - z_p tan(beta)``. So the ideal envelope bottoms out at
``R_c(z_p) - R_t``, and that is the ``rho_nominal`` used here. C.3's cone radius
``R_TCP - z_p tan(beta) - R_t / cos(beta)`` belongs to the exact ellipse section and is
0.18 mm smaller (C.8 step 3 calls that refinement optional). It is not used. The ideal
marks are cusps ``~ delta^2 / 8 (1/R_t - 1/rho)`` above ``rho_nominal``, < 0.05 um.

A mark is **disturbed** when any of these holds:

* its spacing to the previous or to the next mark is more than 10 % off the nominal
  ``f_z (R_c(z_p) - R_t) / R_TCP``;
* the two circles it separates are not neighbours in ``psi`` order, i.e. a circle between
  them is fully superseded and contributes no envelope arc;
* the other profile plane has no mark between the same two circles (bottom and upper do
  not pair).

Angles in rad, ``psi`` unwrapped along the path (a window longer than one revolution is
treated in path order; re-cutting of an overlap is not modelled). Lengths in m.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mc_sim_core.errors import McSimError
from mc_sim_core.jit import kernel
from mc_sim_process.five_axis_path import FiveAxisParams, Pose, forward_kinematics

#: Relative spacing error above which a mark counts as disturbed (spec C.11.3 "uniform").
SPACING_TOLERANCE = 0.10


class EnvelopeError(McSimError, ValueError):
    """The circles do not form a closed envelope (a gap, or a circle around the axis)."""


# --------------------------------------------------------------------------------------
# Sampling and circle centres
# --------------------------------------------------------------------------------------
def tooth_instants(p: FiveAxisParams, t_start: float, t_end: float, t_0: float = 0.0) -> np.ndarray:
    """Tooth-passing instants ``t_k = t_0 + k 60 / (n z)`` within ``[t_start, t_end]`` (s)."""
    T = p.tooth_period
    k0 = math.ceil((t_start - t_0) / T - 1e-9)
    k1 = math.floor((t_end - t_0) / T + 1e-9)
    return t_0 + np.arange(k0, k1 + 1, dtype=float) * T


def sample_pose(t: np.ndarray, pose: Pose, t_k: np.ndarray) -> Pose:
    """``P_W``, ``t_W`` (N, 3) given at times ``t`` (N,) (s), interpolated linearly to
    ``t_k`` (K,); the tool axis is not renormalised (only its direction is used)."""
    t = np.asarray(t, dtype=float)
    if t_k.size and (t_k[0] < t[0] - 1e-12 or t_k[-1] > t[-1] + 1e-12):
        raise ValueError(f"sample times [{t_k[0]:g}, {t_k[-1]:g}] s outside the series [{t[0]:g}, {t[-1]:g}] s")
    P = np.stack([np.interp(t_k, t, pose.P_W[:, i]) for i in range(3)], axis=-1)
    a = np.stack([np.interp(t_k, t, pose.t_W[:, i]) for i in range(3)], axis=-1)
    return Pose(P, a)


def axis_points(pose: Pose, z_p: float) -> np.ndarray:
    """Tool-axis points ``C_k`` (K, 2), x and y in the plane ``z_W = z_p`` (m)."""
    P, a = pose.P_W, pose.t_W
    s = (z_p - P[:, 2]) / a[:, 2]
    return P[:, :2] + s[:, None] * a[:, :2]


def _polar(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rho = np.hypot(C[:, 0], C[:, 1])
    psi = np.unwrap(np.arctan2(C[:, 1], C[:, 0]))
    return rho, psi


def branch_radius(rho: np.ndarray, psi_c: np.ndarray, R_t: float, psi: np.ndarray) -> np.ndarray:
    """Near-branch radius ``rho cos(d) - sqrt(R_t^2 - rho^2 sin^2(d))``, ``d = psi - psi_c``
    (m), of circles of radius ``R_t`` centred at ``(rho, psi_c)`` (m, rad), at angles
    ``psi`` (rad); arrays broadcast. ``inf`` where ``|rho sin(d)| > R_t`` or ``cos(d) <= 0``."""
    d = psi - psi_c
    sd, cd = np.sin(d), np.cos(d)
    disc = R_t * R_t - (rho * sd) ** 2
    with np.errstate(invalid="ignore"):
        r = rho * cd - np.sqrt(disc)
    return np.where((disc >= 0.0) & (cd > 0.0), r, np.inf)


# --------------------------------------------------------------------------------------
# Envelope
# --------------------------------------------------------------------------------------
@kernel
def _pair_bounds(x, y, rs, ps, R_t, reach, lo, hi, dead):
    """Cut the arcs ``[lo, hi]`` of circles sorted by ``ps`` at the crossings of each
    neighbour pair (``ps[j] - ps[i] <= reach``, centres < 2 R_t apart), and mark ``dead``
    the circle that lies above a neighbour on all common angles (no crossing)."""
    K = x.shape[0]
    two_pi = 2.0 * math.pi
    for i in range(K):
        for j in range(i + 1, K):
            if ps[j] - ps[i] > reach:
                break
            dx = x[j] - x[i]
            dy = y[j] - y[i]
            dist = math.hypot(dx, dy)
            if dist >= 2.0 * R_t:
                continue
            if dist <= 1e-15:  # coincident circles: the later in psi order is superseded
                dead[j] = True
                continue
            mx = 0.5 * (x[i] + x[j])
            my = 0.5 * (y[i] + y[j])
            h = math.sqrt(R_t * R_t - 0.25 * dist * dist)
            nx = -dy / dist
            ny = dx / dist
            if mx * nx + my * ny > 0.0:  # the intersection closer to the axis
                nx = -nx
                ny = -ny
            px = mx + h * nx
            py = my + h * ny
            ui = (px - x[i]) * px + (py - y[i]) * py  # < 0: on the near branch of i
            uj = (px - x[j]) * px + (py - y[j]) * py
            if ui < 0.0 and uj < 0.0:
                a = math.atan2(py, px) - ps[i]
                psx = ps[i] + (a + math.pi) % two_pi - math.pi
                # d r / d psi = -r (p - C).e_psi / (p - C).e_r; (p - C).e_r = u / r
                r = math.hypot(px, py)
                wi = -((px - x[i]) * -py + (py - y[i]) * px) * r / ui
                wj = -((px - x[j]) * -py + (py - y[j]) * px) * r / uj
                if wi >= wj:  # i rises faster: below j before the crossing
                    if psx < hi[i]:
                        hi[i] = psx
                    if psx > lo[j]:
                        lo[j] = psx
                else:
                    if psx < hi[j]:
                        hi[j] = psx
                    if psx > lo[i]:
                        lo[i] = psx
            else:  # no crossing: compare the branches at the middle angle
                pm = 0.5 * (ps[i] + ps[j])
                if _near_r1(rs[i], ps[i], R_t, pm) <= _near_r1(rs[j], ps[j], R_t, pm):
                    dead[j] = True
                else:
                    dead[i] = True


@kernel
def _near_r1(rho, psi_c, R_t, psi):
    """Near-branch radius of one circle at ``psi``; inf outside its angular range."""
    d = psi - psi_c
    disc = R_t * R_t - (rho * math.sin(d)) ** 2
    if disc < 0.0 or math.cos(d) <= 0.0:
        return math.inf
    return rho * math.cos(d) - math.sqrt(disc)



@kernel
def _min_branch(psi, rs, ps, first, last, R_t, best, arg):
    """For each query ``psi[q]``: min and argmin of the near-branch radius over the sorted
    circles ``first[q] .. last[q] - 1``; circles out of range give inf."""
    for q in range(psi.shape[0]):
        for k in range(first[q], last[q]):
            r = _near_r1(rs[k], ps[k], R_t, psi[q])
            if r < best[q]:
                best[q] = r
                arg[q] = k


class Envelope(NamedTuple):
    """Lower envelope of the cutter circles of one profile plane.

    Circles are numbered in input (time) order. ``arcs`` lists the circles that
    contribute, in increasing ``psi``. Mark ``i`` separates ``arcs[i]`` and ``arcs[i+1]``.
    """

    arcs: np.ndarray  #: circle indices of the envelope arcs in increasing psi, (A,)
    arc_lo: np.ndarray  #: start angle of each arc (rad), (A,)
    arc_hi: np.ndarray  #: end angle of each arc (rad), (A,)
    psi: np.ndarray  #: mark angles (rad, unwrapped), (A-1,)
    r: np.ndarray  #: mark radius from the cone axis (m), (A-1,)
    points: np.ndarray  #: mark points x, y in the plane (m), (A-1, 2)
    pair: np.ndarray  #: circles meeting at the mark, (A-1, 2) int, input order, ascending
    skip: np.ndarray  #: the two circles are not neighbours in psi order, (A-1,) bool
    superseded: np.ndarray  #: circle contributes no arc, (K,) bool (input order)
    rho: np.ndarray  #: centre distance from the axis (m), (K,)
    psi_c: np.ndarray  #: centre angle (rad, unwrapped in input order), (K,)


def envelope(C: np.ndarray, R_t: float) -> Envelope:
    """Exact lower envelope of the circles of radius ``R_t`` (m) about ``C`` (K, 2) (m),
    in polar coordinates about the origin (the cone axis); see the module docstring.

    Raises:
        EnvelopeError: a circle reaches the axis (``rho <= R_t``), or two consecutive
            envelope arcs do not meet (a gap: circles more than 2 R_t apart).
    """
    C = np.asarray(C, dtype=float)
    K = C.shape[0]
    rho, psi_c = _polar(C)
    if K and rho.min() <= R_t:
        raise EnvelopeError(f"a cutter circle reaches the cone axis (rho = {rho.min():g} m <= R_t = {R_t:g} m)")
    order = np.argsort(psi_c, kind="stable")
    x, y, rs, ps = C[order, 0], C[order, 1], rho[order], psi_c[order]
    half = np.arcsin(np.minimum(R_t / rs, 1.0))
    lo, hi = ps - half, ps + half
    dead = np.zeros(K, dtype=np.bool_)
    if K:
        _pair_bounds(x, y, rs, ps, float(R_t), 2.0 * float(half.max()), lo, hi, dead)
    alive = (lo < hi) & ~dead
    arcs_sorted = np.nonzero(alive)[0]
    a_lo, a_hi = lo[arcs_sorted], hi[arcs_sorted]
    seq = np.argsort(a_lo, kind="stable")
    arcs_sorted, a_lo, a_hi = arcs_sorted[seq], a_lo[seq], a_hi[seq]
    gap = np.abs(a_hi[:-1] - a_lo[1:])
    tol = 1e-9 * max(1.0, float(np.abs(ps).max()) if K else 1.0)
    if gap.size and gap.max() > tol:
        g = int(np.argmax(gap))
        raise EnvelopeError(f"envelope arcs do not meet at psi = {a_hi[g]:.9f} rad (gap {gap[g]:.3g} rad): "
                            "unmachined gap between cutter circles")
    a, b = arcs_sorted[:-1], arcs_sorted[1:]
    psi_m = 0.5 * (a_hi[:-1] + a_lo[1:])
    r_m = branch_radius(rs[a], ps[a], R_t, psi_m)
    pts = np.stack([r_m * np.cos(psi_m), r_m * np.sin(psi_m)], axis=-1)
    pair = np.sort(np.stack([order[a], order[b]], axis=-1), axis=1)
    superseded = np.ones(K, dtype=bool)
    superseded[order[arcs_sorted]] = False
    return Envelope(order[arcs_sorted], a_lo, a_hi, psi_m, r_m, pts, pair, (b - a) != 1, superseded, rho, psi_c)


def envelope_radius(psi: np.ndarray, C: np.ndarray, R_t: float) -> tuple[np.ndarray, np.ndarray]:
    """The robust min formula evaluated directly: ``r_s(psi)`` (m) and its argmin (input
    index of the circle) at angles ``psi`` (Q,) rad, unwrapped like the centres of ``C``
    (K, 2) m. Only circles with ``|rho_k sin(psi - psi_k)| <= R_t`` are evaluated. They
    are found by a window search in psi order, not an N x N matrix."""
    psi = np.atleast_1d(np.asarray(psi, dtype=float))
    rho, psi_c = _polar(np.asarray(C, dtype=float))
    order = np.argsort(psi_c, kind="stable")
    rs, ps = rho[order], psi_c[order]
    half = float(np.arcsin(min(R_t / rs.min(), 1.0)))
    first = np.searchsorted(ps, psi - half, side="left")
    last = np.searchsorted(ps, psi + half, side="right")
    best = np.full(psi.shape, np.inf)
    arg = np.full(psi.shape, -1, dtype=np.int64)
    _min_branch(psi, rs, ps, first, last, float(R_t), best, arg)
    return best, np.where(arg >= 0, order[np.maximum(arg, 0)], -1)


def pairwise_marks(C: np.ndarray, R_t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intersections of consecutive circles ``k, k+1`` (spec C.8 step 4). For each pair
    the point closer to the axis is kept. Returns ``psi`` (rad, unwrapped near the
    centres), ``r`` (m) and ``points`` (K-1, 2) in input order. These are right only when
    no circle is superseded."""
    C = np.asarray(C, dtype=float)
    _, psi_c = _polar(C)
    d = C[1:] - C[:-1]
    dist = np.hypot(d[:, 0], d[:, 1])
    m = 0.5 * (C[1:] + C[:-1])
    n = np.stack([-d[:, 1], d[:, 0]], axis=-1) / dist[:, None]
    h = np.sqrt(np.maximum(R_t * R_t - 0.25 * dist * dist, 0.0))
    p1, p2 = m + h[:, None] * n, m - h[:, None] * n
    inner = np.where((np.hypot(p1[:, 0], p1[:, 1]) <= np.hypot(p2[:, 0], p2[:, 1]))[:, None], p1, p2)
    psi = psi_c[:-1] + np.angle(np.exp(1j * (np.arctan2(inner[:, 1], inner[:, 0]) - psi_c[:-1])))
    return psi, np.hypot(inner[:, 0], inner[:, 1]), inner


# --------------------------------------------------------------------------------------
# Tool marks of both planes
# --------------------------------------------------------------------------------------
def rho_nominal(p: FiveAxisParams, z_p: float) -> float:
    """Nominal envelope radius ``R_c(z_p) - R_t = R_TCP - z_p tan(beta) - R_t`` (m) for the
    circle section of C.8 step 3. This is not C.3's ``... - R_t / cos(beta)``; see the
    module docstring."""
    return p.R_TCP - z_p * math.tan(p.beta) - p.R_t


def spacing_nominal(p: FiveAxisParams, z_p: float) -> float:
    """Nominal mark spacing ``f_z (R_c(z_p) - R_t) / R_TCP`` (m), spec C.11.3."""
    return p.f_z * rho_nominal(p, z_p) / p.R_TCP


class ProfileMarks(NamedTuple):
    """Tool marks of one profile plane ``z_W = z_p`` (M marks, K circles)."""

    z_p: float  #: plane height (m)
    envelope: Envelope  #: the envelope (arcs, marks, superseded circles)
    psi: np.ndarray  #: mark angles about the cone axis (rad, unwrapped), (M,)
    spacing: np.ndarray  #: chord from mark i to mark i+1 along the surface (m), (M-1,)
    deviation: np.ndarray  #: r_s - rho_nominal at the marks (m), (M,)
    spacing_off: np.ndarray  #: spacing to a neighbour mark > 10 % off nominal, (M,) bool
    paired: np.ndarray  #: the other plane has a mark between the same circles, (M,) bool
    disturbed: np.ndarray  #: spacing_off | skip | ~paired, (M,) bool
    rho_nominal: float  #: R_c(z_p) - R_t (m)
    spacing_nominal: float  #: f_z (R_c(z_p) - R_t) / R_TCP (m)

    @property
    def n_disturbed(self) -> int:
        """Number of disturbed marks."""
        return int(self.disturbed.sum())

    @property
    def n_superseded(self) -> int:
        """Number of circles that contribute no envelope arc."""
        return int(self.envelope.superseded.sum())


class ToolMarks(NamedTuple):
    """Tool marks of the bottom (``z_W = 0``) and upper (``z_W = a_p``) profile planes."""

    t_k: np.ndarray  #: tooth-passing instants (s), (K,)
    bottom: ProfileMarks
    upper: ProfileMarks
    joined: np.ndarray  #: (J, 2) int: mark index in bottom and in upper of each joined mark line

    @property
    def n_disturbed(self) -> int:
        """Disturbed marks of both planes together."""
        return self.bottom.n_disturbed + self.upper.n_disturbed


def _profile(p: FiveAxisParams, C: np.ndarray, z_p: float) -> tuple[Envelope, np.ndarray, np.ndarray, np.ndarray]:
    env = envelope(C, p.R_t)
    spacing = np.hypot(*np.diff(env.points, axis=0).T)
    nominal = spacing_nominal(p, z_p)
    bad = np.abs(spacing / nominal - 1.0) > SPACING_TOLERANCE
    off = np.zeros(env.psi.shape, dtype=bool)
    off[:-1] |= bad
    off[1:] |= bad
    return env, spacing, env.r - rho_nominal(p, z_p), off


def _pair_keys(pair: np.ndarray, K: int) -> np.ndarray:
    return pair[:, 0].astype(np.int64) * (K + 1) + pair[:, 1]


def tool_marks(p: FiveAxisParams, t: np.ndarray, pose: Pose, t_start: float | None = None,
               t_end: float | None = None) -> ToolMarks:
    """Tool marks from TCP / tool-axis time series (spec C.8).

    Args:
        t: sample times of the series (s), (N,), ascending.
        pose: ``P_W`` (N, 3) m and ``t_W`` (N, 3) in the W frame (FK of the actual axes).
        t_start, t_end: window of the tooth-passing instants (s); default
            ``[p.t_eval, t[-1]]``.
    """
    t = np.asarray(t, dtype=float)
    t_k = tooth_instants(p, p.t_eval if t_start is None else t_start, t[-1] if t_end is None else t_end)
    sampled = sample_pose(t, pose, t_k)
    K = t_k.size
    planes = []
    for z_p in (0.0, p.a_p):
        planes.append((z_p, *_profile(p, axis_points(sampled, z_p), z_p)))
    keys = [_pair_keys(pl[1].pair, K) for pl in planes]
    paired = [np.isin(keys[0], keys[1]), np.isin(keys[1], keys[0])]
    out = []
    for (z_p, env, spacing, dev, off), pr in zip(planes, paired):
        disturbed = off | env.skip | ~pr
        out.append(ProfileMarks(z_p, env, env.psi, spacing, dev, off, pr, disturbed,
                                rho_nominal(p, z_p), spacing_nominal(p, z_p)))
    common, ib, iu = np.intersect1d(keys[0], keys[1], return_indices=True)
    joined = np.stack([ib, iu], axis=-1)[np.argsort(ib)] if common.size else np.zeros((0, 2), dtype=np.int64)
    return ToolMarks(t_k, out[0], out[1], joined)


def tool_marks_from_axes(p: FiveAxisParams, t: np.ndarray, q: np.ndarray, t_start: float | None = None,
                         t_end: float | None = None) -> ToolMarks:
    """:func:`tool_marks` from actual axis positions ``q`` (N, 5): x, y, z (m), b, c (rad)."""
    q = np.asarray(q, dtype=float)
    return tool_marks(p, t, forward_kinematics(p, *q.T), t_start, t_end)
