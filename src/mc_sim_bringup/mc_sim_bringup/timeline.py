"""The NC program of a scenario: set-point timeline and fault events (pure, no ROS).

Times are converted to integer step indices once, so that the direct engine and the
node graph evaluate identical set points at identical steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mc_sim_process.faults import ToothBreakage


@dataclass(frozen=True)
class SpindleStep:
    """Spindle speed set point ``rpm`` (at the spindle) from time ``t`` (s) on."""

    t: float
    rpm: float


@dataclass(frozen=True)
class FeedSegment:
    """Table feed velocity set point ``velocity`` (m/s) from time ``t`` (s) on.

    The position set point ``x_set`` is the integral of the velocity set point, starting at 0.
    """

    t: float
    velocity: float


@dataclass(frozen=True)
class CutStep:
    """Turning: depth of cut ``depth`` (m) and feed per revolution ``feed`` (m/rev) from
    time ``t`` (s) on; depth 0 = the tool is out of the workpiece."""

    t: float
    depth: float
    feed: float


@dataclass(frozen=True)
class Timeline:
    """Set points and faults of one run, with step-index tables for the kernels.

    Attributes:
        spindle: spindle speed steps, ascending in time.
        feed_x: feed velocity segments of the x axis, ascending in time.
        faults: fault events, ascending in time.
    """

    spindle: tuple[SpindleStep, ...]
    feed_x: tuple[FeedSegment, ...]
    faults: tuple  # ToothBreakage (milling) or InsertFracture (turning) events
    cut: tuple[CutStep, ...] = ()  # turning only

    def cut_at(self, t: float) -> tuple[float, float]:
        """(depth m, feed m/rev) in force at time ``t`` (s); (0, 0) before the first step."""
        d = f = 0.0
        for c in self.cut:
            if c.t <= t + 1e-12:
                d, f = c.depth, c.feed
        return d, f

    def tables(self, dt: float, motor_per_spindle: float) -> dict[str, np.ndarray]:
        """Arrays for the step loop.

        Args:
            dt: integration step in s.
            motor_per_spindle: total ratio motor speed / spindle speed (i_B i_G).

        Returns:
            ``sp_k`` (int64 step index of each spindle step), ``sp_w`` (motor speed set
            point rad/s), ``fx_k`` (step index of each feed segment), ``fx_x0`` (position
            set point at segment start, m), ``fx_v`` (velocity, m/s), ``brk_k`` and
            ``brk_tooth`` (breakage step and 0-based tooth index).
        """
        sp_k = np.array([step_index(s.t, dt) for s in self.spindle], dtype=np.int64)
        sp_w = np.array([s.rpm * 2.0 * math.pi / 60.0 * motor_per_spindle for s in self.spindle])
        fx_k = np.array([step_index(s.t, dt) for s in self.feed_x], dtype=np.int64)
        fx_v = np.array([s.velocity for s in self.feed_x], dtype=np.float64)
        fx_x0 = np.zeros(len(fx_k))
        for i in range(1, len(fx_k)):
            fx_x0[i] = fx_x0[i - 1] + fx_v[i - 1] * (fx_k[i] - fx_k[i - 1]) * dt
        brk = [f for f in self.faults if isinstance(f, ToothBreakage)]
        brk_k = np.array([step_index(f.t, dt) for f in brk], dtype=np.int64)
        brk_tooth = np.array([f.tooth - 1 for f in brk], dtype=np.int64)
        return {"sp_k": sp_k, "sp_w": sp_w, "fx_k": fx_k, "fx_x0": fx_x0, "fx_v": fx_v,
                "brk_k": brk_k, "brk_tooth": brk_tooth}

    def setpoint_at_step(self, tables: dict[str, np.ndarray], k: int, dt: float) -> tuple[float, float, float]:
        """(motor speed set point rad/s, x position set point m, x velocity set point m/s) at
        integration step ``k``, from :meth:`tables`; the same formulas as the engine's loop."""
        w_set = 0.0
        for kk, w in zip(tables["sp_k"], tables["sp_w"]):
            if kk <= k:
                w_set = float(w)
        x_set = 0.0
        v_set = 0.0
        for kk, x0, v in zip(tables["fx_k"], tables["fx_x0"], tables["fx_v"]):
            if kk <= k:
                v_set = float(v)
                x_set = float(x0 + v * (k - kk) * dt)
        return w_set, x_set, v_set

    def change_times(self) -> list[float]:
        """Times at which any set point changes or a fault occurs, ascending."""
        ts = {s.t for s in self.spindle} | {s.t for s in self.feed_x} | {f.t for f in self.faults} | \
            {c.t for c in self.cut}
        return sorted(ts)

    def spindle_rpm(self, t: float) -> float:
        """Spindle speed set point (rpm) in force at time ``t``."""
        rpm = 0.0
        for s in self.spindle:
            if s.t <= t:
                rpm = s.rpm
        return rpm

    def feed_velocity(self, t: float) -> float:
        """Feed velocity set point (m/s) in force at time ``t``."""
        v = 0.0
        for s in self.feed_x:
            if s.t <= t:
                v = s.velocity
        return v


def step_index(t: float, dt: float) -> int:
    """Index of the first step at or after time ``t`` (s) for step ``dt`` (s)."""
    return int(math.ceil(t / dt - 1e-9))
