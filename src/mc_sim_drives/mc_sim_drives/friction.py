"""Karnopp "Coulomb + peak stick" friction and the matching one-body velocity update.

Spec §0 (friction model), applied to a body with velocity ``v`` and net driving effort
``u`` (the sum of every other force or torque acting on the body):

* ``|v| > v_eps``: slipping, ``F_f = F_C sgn(v) + d v``.
* ``|v| <= v_eps`` and ``|u| <= F_S``: sticking, ``F_f = u`` and the body is held (``v = 0``).
* ``|v| <= v_eps`` and ``|u| > F_S``: breakaway, ``F_f = F_C sgn(u)``.

``F_S >= F_C`` is the peak stick (breakaway) effort. Rotary and linear bodies use the same
kernels (torque / rad/s or force / m/s).

The velocity update is the velocity half of a symplectic (semi-implicit) Euler step: the
caller updates all velocities of a chain from efforts evaluated at the old state, then the
positions with the *new* velocities.
"""

from __future__ import annotations

from mc_sim_core.jit import kernel


@kernel
def karnopp(v: float, u: float, F_C: float, F_S: float, d: float, v_eps: float) -> tuple[float, bool]:
    """Karnopp friction effort on one body.

    Args:
        v: body velocity (m/s or rad/s).
        u: net driving effort on the body without friction (N or N·m).
        F_C: Coulomb (sliding) friction effort, >= 0.
        F_S: peak stick (breakaway) effort, >= F_C.
        d: viscous coefficient (N·s/m or N·m·s/rad), only used while slipping outside the window.
        v_eps: half width of the stick velocity window, > 0.

    Returns:
        ``(F_f, stick)``: the friction effort (acting against ``v``, or balancing ``u`` while
        sticking) and whether the body sticks this step.
    """
    if v > v_eps:
        return F_C + d * v, False
    if v < -v_eps:
        return -F_C + d * v, False
    if abs(u) <= F_S:
        return u, True
    if u > 0.0:
        return F_C, False
    return -F_C, False


@kernel
def body_velocity_update(
    v: float, u: float, J: float, F_C: float, F_S: float, d: float, v_eps: float, dt: float
) -> tuple[float, float]:
    """Velocity half-step of symplectic Euler for one body with Karnopp friction.

    * Sticking: the new velocity is exactly 0 (acceleration 0).
    * Slipping: ``v_new = v + (u - F_f) dt/J``. If the velocity changes sign within the
      step (a zero crossing while slipping) it is set to 0, so that the next step can
      evaluate the stick condition at rest instead of overshooting through zero.

    Args:
        v: velocity at the start of the step.
        u: net driving effort (without friction) evaluated at the start of the step.
        J: inertia (kg·m²) or mass (kg), > 0.
        F_C, F_S, d, v_eps: friction parameters, see :func:`karnopp`.
        dt: step in s.

    Returns:
        ``(v_new, F_f)``: velocity at the end of the step and the friction effort used.
    """
    F_f, stick = karnopp(v, u, F_C, F_S, d, v_eps)
    if stick:
        return 0.0, F_f
    v_new = v + (u - F_f) * (dt / J)  # dt/J: hoisted out of fused loops
    if v_new * v < 0.0:
        v_new = 0.0
    return v_new, F_f
