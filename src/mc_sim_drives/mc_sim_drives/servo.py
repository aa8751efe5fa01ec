"""Servo loops and backlash compensator of the five-axis machine (spec C.6, paper Fig. 7).

Per motor, in motor-angle units (rad), evaluated in this order every step ``dt``:

1. **Direction memory** (:func:`direction_update`). ``s_dir`` is the direction (-1 or +1)
   of the last non-zero commanded axis velocity ``v``; a zero ``v`` keeps it. Before the
   first motion ``s_dir = 0``. ``s_first`` is the direction of the first motion (set once).
2. **Backlash compensator** (:func:`comp_offset`). The offset ``Delta_bc`` follows the
   target ``(s_dir - s_first) * B_c/2`` through ``T_bc Delta' + Delta = target`` (implicit
   Euler, ``Delta += dt/(T_bc + dt) (target - Delta)``); ``T_bc = 0`` is a pure step.

   *Decision (documented here, spec C.6 leaves it open):* spec C.6 writes the target as
   ``s_dir B_c/2`` with ``s_dir`` initialised to the first motion direction "so that there
   is no step at the start". The axes start in static equilibrium at the commanded
   position ``q0`` (offset 0), and the first motion direction is not known then. So the
   target is shifted by the constant ``s_first B_c/2``: it is 0 until the first commanded
   reversal, and every commanded reversal steps it by ``±B_c`` exactly as C.6 says. The
   shift only moves the axis reference by the constant ``B_c/2``.
   ``B_c`` is configured at the table (m for linear axes, rad for rotary axes); a linear
   axis converts it to motor angle with ``theta = x/k``, ``k = lead/(2 pi)``.
3. **Position P loop**: ``omega_ref = K_pp (theta_ref + Delta_bc - theta_fb)``, with
   ``theta_ref = q_ref/k`` for linear axes and the table angle for rotary axes.
4. **Speed PI loop** (:func:`speed_pi`):
   ``tau = K_vp [(omega_ref - omega) + (1/T_i) int (omega_ref - omega) dt]``. The current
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

    K_pp: float = param("1/s", "position loop gain (equal on all axes for contouring)", gt=0)
    f_vc: float = param("Hz", "velocity loop crossover; K_vp = J_tot * 2 pi f_vc", gt=0)
    T_i: float = param("s", "speed PI integral time", gt=0)
    tau_max: float = param("N·m", "symmetric motor torque limit per motor (0: no limit)", ge=0)
    T_bc: float = param("s", "backlash compensator filter time constant (0: pure step)", ge=0)
    stick_ratio: float = param("-", "peak stick / Coulomb friction ratio F_S/F_C (spec §0)", ge=1)
    omega_eps: float = param("rad/s", "Karnopp stick window, rotating bodies (spec §0)", gt=0)


def omega_vc(params: Any) -> float:
    """Velocity loop crossover ``2 pi f_vc`` in rad/s."""
    return TWO_PI * float(params.f_vc)


# --------------------------------------------------------------------------------------
# kernels (inlined into the axis step kernels)
# --------------------------------------------------------------------------------------


def _direction_impl(s, i_dir, i_first, v):  # type: ignore[no-untyped-def]
    """Direction memory: ``s[i_dir]`` = sign of the last non-zero ``v``; ``s[i_first]`` the first."""
    d = s[i_dir]
    if v > 0.0:
        d = 1.0
    elif v < 0.0:
        d = -1.0
    s[i_dir] = d
    if s[i_first] == 0.0:
        s[i_first] = d


#: Direction memory update, for inlining.
direction_update = inline_kernel(_direction_impl)


def _offset_impl(delta, s_dir, s_first, B_c, T_bc, dt):  # type: ignore[no-untyped-def]
    """New compensator offset (same unit as ``B_c``): target ``(s_dir - s_first) B_c/2``
    through the first-order filter ``T_bc`` (implicit Euler; ``T_bc = 0``: the target)."""
    target = 0.5 * B_c * (s_dir - s_first)
    if T_bc > 0.0:
        return delta + (dt / (T_bc + dt)) * (target - delta)
    return target


#: Backlash compensator offset update, for inlining.
comp_offset = inline_kernel(_offset_impl)


def _speed_pi_impl(s, i_int, w_ref, omega, K_vp, T_i, tau_max, dt):  # type: ignore[no-untyped-def]
    """Speed PI with optional symmetric torque limit and clamping anti-windup.

    Uses the integrator ``s[i_int]`` (integral of the speed error, rad) from the start of
    the step, then integrates it. Returns the motor torque, N·m.
    """
    e = w_ref - omega
    u = K_vp * (e + s[i_int] * (1.0 / T_i))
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
    (state indices of the axis position and velocity), ``_initial_state(params, q0, dt)``,
    ``_advance_ramp(s, p, n, q0, v, load, dt)`` (kernel) and ``_signals(prefix, state,
    params)`` (static).

    Args:
        params: validated axis parameters.
        dt: fixed step in s, refused by ``check_step`` when too coarse.
        source, key: origin of ``dt`` for error messages.
        q0: commanded start position (m, or rad for rotary axes): the model starts in static
            equilibrium holding it.
    """

    POSITION: int = -1
    VELOCITY: int = -1
    _initial_state: Callable[..., np.ndarray]
    _advance_ramp: Callable[..., None]
    _signals: Callable[..., dict]

    def __init__(self, params: Any, dt: float, source: str = "<arguments>", key: str = "dt", q0: float = 0.0) -> None:
        if isinstance(q0, bool) or not isinstance(q0, (int, float)) or not math.isfinite(q0):
            raise ConfigError(source, "q0", f"start position must be a finite number, got {q0!r}")
        self.q0 = float(q0)
        super().__init__(params, dt, source, key)

    def _initial(self) -> None:
        self.state = type(self)._initial_state(self.params, self.q0, self.dt)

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
