"""Servo loops and backlash compensator of the five-axis machine (spec C.6, paper Fig. 7).

Per motor, in motor-angle units (rad), evaluated in this order every step ``dt``:

1. **Expected motion direction** (:func:`motion_direction`). The NC's model of the axis
   motion: ``v_m`` follows the commanded axis velocity ``v`` through the position loop's
   first-order lag, ``v_m' = K_pp (v - v_m)``, and ``s_dir`` (-1 or +1) is the sign of the
   last non-zero ``v_m``: it reverses about ``1/K_pp`` after the commanded reversal, when
   the axis itself reverses. It starts at the axis's first commanded direction ``s0``,
   known from the path (spec C.6, revised start state); ``s0 = 0`` (an axis that never
   moves) leaves it 0 until the first motion.
2. **Backlash compensator** with its acceleration, and **friction compensation**
   (:func:`first_order`). The offset ``Delta_bc`` follows the target ``s_dir B_c/2`` and
   the friction feed-forward ``tau_ff`` the target ``s_dir tau_fc`` through
   ``T_bc x' + x = target`` (implicit Euler, ``x += dt/(T_bc + dt) (target - x)``;
   ``T_bc = 0`` is a pure step). Every reversal steps the position command by ``+-B_c``
   and the feed-forward by ``+-2 tau_fc``. The offset's rate ``Delta_bc'`` is also fed
   forward into the speed command ("backlash acceleration"), so that the motor takes up
   the offset at the speed loop's pace, in the few ms in which the screw's friction lost
   motion flips, instead of over the position loop's ``1/K_pp``. ``B_c`` is configured at
   the table (m for linear axes, rad for rotary axes); a linear axis converts it to motor
   angle with ``theta = x/k``, ``k = lead/(2 pi)``. ``tau_fc`` is the NC's estimate of the
   Coulomb friction torque the motor sees (``f_b + k f_t`` on a ball screw, per motor of a
   twin drive, ``f`` on a direct drive); 0 switches it off.

   *Decisions (spec C.6 switches both at the commanded reversal, the offset through the
   position loop only):* switched there, both lead the friction's own reversal by about
   ``1/K_pp``; the offset then reaches the table over ``1/K_pp`` while the lost motion
   ``2 f_t/K_a`` flips at once when the table reverses. At the original setting that left
   0.9-1.3 um glitches at the X reversals and a 63 % settling time of 1.6/K_pp
   (docs/five_axis.md gives the numbers of both designs). Timing both by the expected
   motion and accelerating the offset is what NCs offer for it (backlash acceleration,
   quadrant-glitch compensation).

   *Start state (spec C.6, revised):* both start at their level for ``s0``
   (``Delta_bc = s0 B_c/2``, ``tau_ff = s0 tau_fc``), the axis at rest in static
   equilibrium at the offset command, as after coming to rest moving in ``s0``: no step at
   the start, and the symmetric levels ``+-B_c/2`` from the first tick. (A real NC's
   one-sided offset, 0 or ``B_c`` relative to its homing direction, is this with the
   machine zero shifted by ``B_c/2``; it is not offered.)
3. **Position P loop**: ``omega_ref = K_pp (theta_ref + Delta_bc - theta_fb)``, with
   ``theta_ref = q_ref/k`` for linear axes and the table angle for rotary axes.
4. **Speed PI loop** (:func:`speed_pi`) plus the friction feed-forward:
   ``tau = K_vp [(omega_ref - omega) + (1/T_i) int (omega_ref - omega) dt] + tau_ff``. The current
   loop is ideal (torque = command). ``tau_max > 0`` limits the torque symmetrically to
   ``±tau_max`` with clamping anti-windup (the integrator is frozen while the output is
   limited and the error drives further into the limit); ``tau_max = 0`` means no limit.

   *Decision:* ``K_vp`` is not configured directly. The YAML holds the velocity-loop
   crossover ``f_vc`` (Hz) and the code computes ``K_vp = J_tot * 2 pi f_vc`` (spec C.9)
   from the axis's own inertia: ``J_tot = J_m + M_t k^2`` (ball screw), ``J_mj + (M_t/2) k^2``
   per motor of a twin drive, ``J`` for a direct drive. Changing a mass keeps the loop
   tuning consistent.

The kernels here are ``inline_kernel`` functions pasted into each axis step kernel. The
axis models are :mod:`mc_sim_drives.ballscrew_axis` (X), :mod:`mc_sim_drives.twin_drive_axis`
(Y, Z) and :mod:`mc_sim_drives.direct_drive_axis` (B, C); :class:`AxisModel` is their common
wrapper interface, so one node can host any of them through a per-axis model table
(:mod:`mc_sim_drives.five_axis_params`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_core.params import param
from mc_sim_drives.inline import inline_kernel
from mc_sim_drives.wrapper import DriveModel

TWO_PI = 2.0 * math.pi


def signal_value(x: Any) -> Any:
    """A signal of ``axis_signals``: a float for one state, the array for a recorded matrix."""
    return x if isinstance(x, np.ndarray) else float(x)


@dataclass(frozen=True)
class ServoParams:
    """Servo, compensator-filter and friction-window values every axis has (spec C.6, C.9, §0).

    All values are [PROP] and live in the YAML (no defaults). The axis parameter classes
    derive from this one and add their mechanics and their ``B_c``.
    """

    K_pp: float = param("1/s", "position loop gain (equal on all axes for contouring; machines use 10-100, "
                        "and the step rule refuses gains far below the bound)", gt=0, le=1e6)
    f_vc: float = param("Hz", "velocity loop crossover; K_vp = J_tot * 2 pi f_vc", gt=0, le=1e4)
    T_i: float = param("s", "speed PI integral time", gt=0, le=100)
    tau_max: float = param("N·m", "symmetric motor torque limit per motor (0: no limit)", ge=0, le=1e5)
    T_bc: float = param("s", "backlash compensator filter time constant (0: pure step)", ge=0, le=10)
    stick_ratio: float = param("-", "peak stick / Coulomb friction ratio F_S/F_C (spec §0)", ge=1, le=10)
    omega_eps: float = param("rad/s", "Karnopp stick window, rotating bodies (spec §0)", gt=0, le=1)


def omega_vc(params: Any) -> float:
    """Velocity loop crossover ``2 pi f_vc`` in rad/s."""
    return TWO_PI * float(params.f_vc)


# --------------------------------------------------------------------------------------
# kernels (inlined into the axis step kernels)
# --------------------------------------------------------------------------------------


def _motion_direction_impl(s, i_v, i_dir, v, K_pp, dt):  # type: ignore[no-untyped-def]
    """The NC's motion model: ``s[i_v]`` follows the commanded velocity ``v`` through
    ``v_m' = K_pp (v - v_m)`` (implicit Euler); ``s[i_dir]`` = sign of the last non-zero
    ``v_m`` (kept through zero)."""
    vm = s[i_v] + (dt * K_pp / (1.0 + dt * K_pp)) * (v - s[i_v])
    s[i_v] = vm
    if vm > 0.0:
        s[i_dir] = 1.0
    elif vm < 0.0:
        s[i_dir] = -1.0


#: Expected motion direction of the compensators, for inlining.
motion_direction = inline_kernel(_motion_direction_impl)


def _first_order_impl(x, target, T, dt):  # type: ignore[no-untyped-def]
    """New value of ``x`` following ``target`` through ``T x' + x = target`` (implicit Euler;
    ``T = 0``: the target). The compensator offset and the friction feed-forward."""
    if T > 0.0:
        return x + (dt / (T + dt)) * (target - x)
    return target


#: First-order follower of the compensator offset and the friction feed-forward, for inlining.
first_order = inline_kernel(_first_order_impl)


def _speed_pi_impl(s, i_int, w_ref, omega, K_vp, T_i, ff, tau_max, dt):  # type: ignore[no-untyped-def]
    """Speed PI plus the torque feed-forward ``ff`` (N·m), with optional symmetric torque
    limit on the sum and clamping anti-windup.

    Uses the integrator ``s[i_int]`` (integral of the speed error, rad) from the start of
    the step, then integrates it. Returns the motor torque, N·m.
    """
    e = w_ref - omega
    u = K_vp * (e + s[i_int] * (1.0 / T_i)) + ff
    if tau_max > 0.0:
        if u > tau_max:
            if e < 0.0:
                s[i_int] += e * dt
            return tau_max
        if u < -tau_max:
            if e > 0.0:
                s[i_int] += e * dt
            return -tau_max
    s[i_int] += e * dt
    return u


#: Speed PI update, for inlining.
speed_pi = inline_kernel(_speed_pi_impl)


def _dead_zone_impl(x, h):  # type: ignore[no-untyped-def]
    """``dz(x, h)``: 0 for ``|x| <= h``, else ``x - h sgn(x)`` (spec C.6, mechanical backlash)."""
    if x > h:
        return x - h
    if x < -h:
        return x + h
    return 0.0


#: Dead zone of the screw-nut spring, for inlining.
dead_zone = inline_kernel(_dead_zone_impl)


def _in_contact_impl(x, h):  # type: ignore[no-untyped-def]
    """Whether the screw-nut pair is in contact (outside the backlash gap of half width ``h``)."""
    return h == 0.0 or x > h or x < -h


#: Contact test of the screw-nut pair (its damping acts only in contact), for inlining.
in_contact = inline_kernel(_in_contact_impl)


# --------------------------------------------------------------------------------------
# common wrapper
# --------------------------------------------------------------------------------------


class AxisModel(DriveModel):
    """Interface shared by the five-axis axis models (ball screw, twin drive, direct drive).

    Subclasses set ``STATE_NAMES``, ``check_step`` (static), ``POSITION`` / ``VELOCITY``
    (state indices of the axis position and velocity), ``_initial_state(params, q0, s0)``,
    ``_static_deflection(params)``,
    ``_advance_ramp(s, p, n, q0, v, load, dt)`` (kernel) and ``_signals(prefix, state,
    params)`` (static).

    Args:
        params: validated axis parameters.
        dt: fixed step in s, refused by ``check_step`` when too coarse.
        source, key: origin of ``dt`` for error messages.
        q0: commanded start position (m, or rad for rotary axes): the model starts in static
            equilibrium holding it.
        s0: the axis's first commanded direction (-1, 0 or +1, from the path): the
            compensator and the friction feed-forward start at its level.
    """

    POSITION: int = -1
    VELOCITY: int = -1
    _initial_state: Callable[..., np.ndarray]
    _static_deflection: Callable[..., float]
    _advance_ramp: Callable[..., None]
    _signals: Callable[..., dict]

    def __init__(self, params: Any, dt: float, source: str = "<arguments>", key: str = "dt", q0: float = 0.0,
                 s0: float = 0.0) -> None:
        if isinstance(q0, bool) or not isinstance(q0, (int, float)) or not math.isfinite(q0):
            raise ConfigError(source, "q0", f"start position must be a finite number, got {q0!r}")
        if s0 not in (-1, 0, 1) or isinstance(s0, bool):
            raise ConfigError(source, "s0", f"start direction must be -1, 0 or 1, got {s0!r}")
        self.q0 = float(q0)
        self.s0 = float(s0)
        super().__init__(params, dt, source, key)

    def _initial(self) -> None:
        self.state = type(self)._initial_state(self.params, self.q0, float(self.s0))

    @property
    def static_deflection(self) -> float:
        """The axis position at the start equilibrium minus the offset command it holds (m or
        rad): the static deflection under gravity a machine referenced at rest has in its
        zero (Z's sag; 0 on X, Y and the table-encoder axes B, C), removed by the
        evaluation (spec C.7, revised reference state)."""
        return type(self)._static_deflection(self.params)

    def advance_ramp(self, n: int, q0: float, v: float, load: float = 0.0) -> None:
        """``n`` steps following the linear-hold command ``q_ref = q0 + v*k*dt`` (k = 1..n).

        ``v`` (m/s or rad/s) is also the commanded velocity the compensator's direction
        memory sees; ``load`` is the process force (N) or torque (N·m) on the table, signed
        along +axis (a positive value opposes motion in +axis).
        """
        type(self)._advance_ramp(self.state, self.p, int(n), float(q0), float(v), float(load), self.dt)
        self.steps += int(n)

    def advance(self, n: int, q: float, load: float = 0.0) -> None:
        """``n`` steps holding the command ``q`` (zero commanded velocity)."""
        self.advance_ramp(n, q, 0.0, load)

    @property
    def position(self) -> float:
        """Axis position for the forward kinematics: table position in m, or table angle in rad."""
        return float(self.state[self.POSITION])

    @property
    def velocity(self) -> float:
        """Axis velocity, m/s or rad/s."""
        return float(self.state[self.VELOCITY])

    def signals(self, prefix: str) -> dict[str, float]:
        """The named signals of this axis (see the module's ``axis_signals``)."""
        return type(self)._signals(prefix, self.state, self.params)
