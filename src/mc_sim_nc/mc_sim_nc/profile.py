"""Trapezoidal velocity profiles along a path (pure functions, scalar and vectorised).

A profile runs a path parameter s (mm, or deg for rotary-only moves) over [0, L] from
speed ``v0`` to ``ve`` with cruise speed ``vc`` and acceleration ``a`` (both phases):
phase 1 accelerates (or decelerates, if v0 > vc) towards vc, phase 2 cruises, phase 3
decelerates to ve; if the path is too short to reach vc, the peak is lower (triangle).
The three phases are stored as start times, start positions, start speeds and
accelerations relative to the profile's own start, so that the online interpolator and the
vectorised offline path evaluate the same numbers.
"""

from __future__ import annotations

import math

import numpy as np


class Profile:
    """Phases of one trapezoid: ``t`` (phase ends, s), ``s0``/``v0``/``acc`` per phase."""

    __slots__ = ("t1", "t2", "t3", "s1", "s2", "v1", "v2", "a1", "a3", "v0", "length", "vc", "ve")

    def __init__(self, length: float, v0: float, vc: float, ve: float, a: float) -> None:
        self.length, self.vc = length, vc
        if vc <= 0.0 and v0 <= 0.0:  # no feed (e.g. per-revolution feed with the spindle stopped)
            self._set(v0, 0.0, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0, ve)
            return
        ve = min(ve, max(vc, 0.0)) if vc > 0 else 0.0
        # the highest end speed the length allows from v0 (never demand an impossible stop)
        floor = math.sqrt(max(v0 * v0 - 2.0 * a * length, 0.0))
        ve = max(ve, floor)
        if vc <= 0.0:
            d = v0 * v0 / (2.0 * a)
            if d < length:  # decelerate to rest within the length and hold there
                self._set(v0, -a, v0 / a, 0.0, 0.0, math.inf, d, 0.0, 0.0)
                return
            vc = v0  # no room to stop: brake along the whole length (the next segment stops)
        if v0 > vc:
            d1 = (v0 * v0 - vc * vc) / (2.0 * a)
            d3 = (vc * vc - ve * ve) / (2.0 * a)
            vp, a1 = vc, -a
            if d1 + d3 > length:  # only possible within rounding; decelerate straight to ve
                vp = math.sqrt(max((v0 * v0 + ve * ve) / 2.0 - a * length, ve * ve))
                vp = max(min(vp, v0), ve)
                d1 = (v0 * v0 - vp * vp) / (2.0 * a)
                d3 = (vp * vp - ve * ve) / (2.0 * a)
        else:
            d1 = (vc * vc - v0 * v0) / (2.0 * a)
            d3 = (vc * vc - ve * ve) / (2.0 * a)
            vp, a1 = vc, a
            if d1 + d3 > length:
                vp = math.sqrt((2.0 * a * length + v0 * v0 + ve * ve) / 2.0)
                vp = max(vp, v0, ve)
                d1 = (vp * vp - v0 * v0) / (2.0 * a)
                d3 = (vp * vp - ve * ve) / (2.0 * a)
        d2 = max(length - d1 - d3, 0.0)
        t1 = abs(vp - v0) / a
        t2 = d2 / vp if vp > 0 else 0.0
        t3 = (vp - ve) / a
        self._set(v0, a1, t1, t2, t3, None, d1, vp, ve, a=a)

    def _set(self, v0, a1, t1, t2, t3, hold, d1, vp, ve, a=0.0) -> None:
        self.v0, self.a1, self.v1, self.v2 = v0, a1, vp, vp
        self.ve = ve
        self.t1 = t1
        if hold is not None:  # rest after phase 1 forever
            self.t2 = self.t3 = math.inf
            self.s1 = self.s2 = d1
            self.a3 = 0.0
            self.v1 = self.v2 = 0.0
            return
        self.t2 = t1 + t2
        self.t3 = self.t2 + t3
        self.s1 = d1
        self.s2 = d1 + vp * t2
        self.a3 = a

    @property
    def duration(self) -> float:
        return self.t3

    def at_time(self, t: float, t0: float) -> tuple[float, float]:
        """Path position (mm) and speed (mm/s) at time ``t`` of a profile started at ``t0``
        (s), by the very operations of the vectorised offline path (bit-identical to it):
        in each phase a quadratic c0 + tau (c1 + c2 tau) from the phase's start time."""
        b1 = t0 + self.t1
        if t < b1:
            tau, c0, c1, c2 = t - t0, 0.0, self.v0, 0.5 * self.a1
        else:
            b2 = t0 + self.t2
            if t < b2:
                tau, c0, c1, c2 = t - b1, self.s1, self.v1, 0.0
            elif t < t0 + self.t3:
                tau, c0, c1, c2 = t - b2, self.s2, self.v1, -0.5 * self.a3
            else:
                return self.length, self.ve
        return c0 + tau * (c1 + c2 * tau), c1 + 2.0 * c2 * tau


def profiles(length: np.ndarray, v0: np.ndarray, vc: np.ndarray, ve: np.ndarray, a: np.ndarray) -> np.ndarray:
    """:class:`Profile` for arrays of segments (all vc > 0, v0 <= vc and ve already within
    reach, as the offline path guarantees); rows of t1 t2 t3 s1 s2 v0 v1 a1 a3 length ve.
    Rows of zero length (placeholders for dwells) come out as NaN, for the caller to replace."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return _profiles(length, v0, vc, ve, a)


def _profiles(length, v0, vc, ve, a) -> np.ndarray:
    ve = np.minimum(ve, vc)
    ve = np.maximum(ve, np.sqrt(np.maximum(v0 * v0 - 2.0 * a * length, 0.0)))
    d1 = (vc * vc - v0 * v0) / (2.0 * a)
    d3 = (vc * vc - ve * ve) / (2.0 * a)
    short = d1 + d3 > length
    vp = np.where(short, np.maximum(np.maximum(np.sqrt((2.0 * a * length + v0 * v0 + ve * ve) / 2.0), v0), ve), vc)
    d1 = np.where(short, (vp * vp - v0 * v0) / (2.0 * a), d1)
    d3 = np.where(short, (vp * vp - ve * ve) / (2.0 * a), d3)
    d2 = np.maximum(length - d1 - d3, 0.0)
    t1 = np.abs(vp - v0) / a
    t2 = t1 + d2 / vp
    t3 = t2 + (vp - ve) / a
    return np.stack([t1, t2, t3, d1, d1 + vp * (d2 / vp), v0, vp, a, a, length, ve], axis=1)
