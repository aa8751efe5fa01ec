"""Five-axis machine, B and C axes: 1-DOF direct drive with its servo (spec C.5, C.6).

State: table angle ``theta`` (the DD motor's rotor is the table)::

    J omega' = tau - c omega - f sgn(omega) - M_g sin(theta) - M_load

with Karnopp friction (spec §0, :mod:`mc_sim_drives.friction`): Coulomb ``f`` + viscous
``c``, stick level ``stick_ratio * f``, window ``omega_eps``. The gravity term is B's: a
positive ``M_g`` is restoring (centre of gravity below the axis), a negative one
overturning; C has ``M_g = 0``. ``M_load`` is a process torque on the table, N·m, signed
along +axis (a positive value opposes motion in +axis).

Servo (:mod:`mc_sim_drives.servo`) on the table encoder: ``theta_fb = theta`` and the
speed feedback is the table speed; ``theta_ref = q_ref`` (rad); ``B_c`` in rad;
``K_vp = J 2 pi f_vc``; the friction feed-forward ``tau_fc`` (N·m, the NC's estimate of
``f``) is added to the torque command with the sign of the commanded direction. Semi-implicit (symplectic) Euler at dt = 0.1 ms.

Initial state (:func:`initial_state`): static equilibrium holding the offset command
``q0 + s0 B_c/2`` of the first commanded direction ``s0`` (spec C.6, revised): ``theta``
on it at rest as after coming to rest moving in ``s0``, ``s_dir = s0``, the feed-forward
at ``s0 tau_fc``, the bearings holding their Coulomb torque ``s0 f`` by stiction, the motor
torque ``M_g sin(theta) + s0 f`` from the feed-forward and the pre-charged PI integrator
(a start in ``s0`` needs no friction build-up). The table encoder closes the loop and the
integrator holds the gravity torque: no static deflection (:func:`static_deflection` = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mc_sim_core.jit import kernel
from mc_sim_core.params import param
from mc_sim_drives.friction import body_velocity_update
from mc_sim_drives.inline import inline_kernel
from mc_sim_drives.servo import TWO_PI, AxisModel, ServoParams, first_order, motion_direction, omega_vc, \
    signal_value, speed_pi
from mc_sim_drives.stability import MAX_DT_RATE, MIN_STEPS_PER_LAG, fastest_rate, refuse_coarse_step

MODEL_NAME = "direct_drive_1dof"


@dataclass(frozen=True)
class DirectDriveAxisParams(ServoParams):
    """B or C axis (spec C.5 1-DOF, C.9; all values [PROP], in the YAML)."""

    J: float = param("kg·m²", "total inertia of the rotary axis (J_0 + M l^2)", gt=0, le=1e4)
    c: float = param("N·m·s/rad", "viscous damping of the bearings", ge=0, le=1e5)
    f: float = param("N·m", "Coulomb friction torque", ge=0, le=1e5)
    M_g: float = param("N·m", "maximum gravity torque M g l (> 0 restoring, < 0 overturning, 0 for C)",
                       ge=-1e6, le=1e6)
    B_c: float = param("rad", "backlash compensation value (0.1 rad = 5.7 deg)", ge=0, le=0.1)
    tau_fc: float = param("N·m", "friction compensation: the NC's estimate of the Coulomb friction torque f (0: off)",
                          ge=0, le=1e5)


STATE_NAMES: tuple[str, ...] = (
    "theta",  # table angle, rad
    "omega",  # table speed, rad/s
    "tau",  # motor torque, N·m
    "omega_ref",  # speed command from the position loop, rad/s
    "int_e",  # speed PI integrator (integral of the speed error), rad
    "delta_bc",  # backlash compensator offset, rad
    "tau_ff",  # friction compensation feed-forward, N·m
    "v_m",  # the compensators' motion model: commanded velocity through 1/(1 + s/K_pp), rad/s
    "s_dir",  # expected motion direction, sign of the last non-zero v_m (0 before any motion)
    "tau_g",  # gravity torque M_g sin(theta), N·m
    "tau_f",  # friction torque, N·m
    "q_ref",  # last axis command, rad
    "v_ref",  # last commanded axis velocity, rad/s
    "load",  # last process torque, N·m
)

(
    THETA,
    OMEGA,
    TAU,
    OMEGA_REF,
    INT_E,
    DELTA_BC,
    TAU_FF,
    V_M,
    S_DIR,
    TAU_G,
    TAU_F,
    Q_REF,
    V_REF,
    LOAD,
) = range(len(STATE_NAMES))

N_STATES = len(STATE_NAMES)


def _step_impl(s, p, q_ref, v, load, dt):  # type: ignore[no-untyped-def]
    """Advance the rotary axis by one step ``dt`` in place (command ``q_ref`` rad, velocity ``v`` rad/s)."""
    s[Q_REF] = q_ref
    s[V_REF] = v
    s[LOAD] = load
    theta = s[THETA]
    omega = s[OMEGA]

    motion_direction(s, V_M, S_DIR, v, p.K_pp, dt)
    d_old = s[DELTA_BC]
    d = first_order(d_old, s[S_DIR] * (0.5 * p.B_c), p.T_bc, dt)
    s[DELTA_BC] = d
    w_ref = p.K_pp * (q_ref + d - theta) + (d - d_old) * (1.0 / dt)
    s[OMEGA_REF] = w_ref
    ff = first_order(s[TAU_FF], s[S_DIR] * p.tau_fc, p.T_bc, dt)
    s[TAU_FF] = ff
    tau = speed_pi(s, INT_E, w_ref, omega, p.J * (TWO_PI * p.f_vc), p.T_i, ff, p.tau_max, dt)
    s[TAU] = tau

    tg = p.M_g * math.sin(theta)
    s[TAU_G] = tg
    w_new, tf = body_velocity_update(omega, tau - tg - load, p.J, p.f, p.stick_ratio * p.f, p.c, p.omega_eps, dt)
    s[TAU_F] = tf
    s[OMEGA] = w_new
    s[THETA] = theta + w_new * dt


#: The step kernel, callable from Python and from other kernels.
step = kernel(_step_impl)

#: The same step for IR inlining into fused kernel loops.
step_inline = inline_kernel(_step_impl)


@kernel
def advance(s, p, n, q_ref, load, dt):  # type: ignore[no-untyped-def]
    """Run ``n`` steps holding the command ``q_ref`` (commanded velocity 0)."""
    for _ in range(n):
        step_inline(s, p, q_ref, 0.0, load, dt)


@kernel
def advance_ramp(s, p, n, q0, v, load, dt):  # type: ignore[no-untyped-def]
    """Run ``n`` steps with ``q_ref = q0 + v*k*dt`` (k = 1..n), commanded velocity ``v``, held ``load``."""
    for k in range(n):
        step_inline(s, p, q0 + v * ((k + 1) * dt), v, load, dt)


@kernel
def follow_hold(s, p, k0, k1, n, dt, pos, vel, rec):  # type: ignore[no-untyped-def]
    """Ticks ``k0 <= k < k1`` of a linear-hold command (``pos``, ``vel``: the set point and
    rate of each tick): at tick k > 0 the ``n`` steps of :func:`advance_ramp` from
    ``pos[k-1] - vel[k-1] dt`` with rate ``vel[k-1]`` (what ``feed_axes`` does with the set
    point of tick k-1), then the state into ``rec[k]``. Returns the first tick with a
    non-finite state + 1, or 0."""
    for k in range(k0, k1):
        if k > 0:
            v = vel[k - 1]
            q0 = pos[k - 1] - v * dt
            for j in range(n):
                step_inline(s, p, q0 + v * ((j + 1) * dt), v, 0.0, dt)
        for i in range(s.shape[0]):
            x = s[i]
            if not math.isfinite(x):
                return k + 1
            rec[k, i] = x
    return 0


def velocity_gain(params: DirectDriveAxisParams) -> float:
    """``K_vp = J omega_vc``, N·m·s/rad."""
    return params.J * omega_vc(params)


def initial_state(params: DirectDriveAxisParams, q0: float, s0: float) -> np.ndarray:
    """Static equilibrium holding the offset command of the first direction ``s0`` (-1, 0,
    +1) at the command ``q0`` (rad), the gravity torque pre-charged in the PI integrator."""
    p = params
    s = np.zeros(N_STATES)
    s[S_DIR] = s0
    s[DELTA_BC] = s0 * 0.5 * p.B_c
    s[TAU_FF] = s0 * p.tau_fc
    s[THETA] = q0 + s[DELTA_BC]
    tg = p.M_g * math.sin(s[THETA])
    s[TAU_G] = tg
    s[TAU_F] = s0 * p.f  # come to rest moving in s0: the bearings hold their Coulomb torque
    s[TAU] = tg + s[TAU_F]
    s[INT_E] = (s[TAU] - s[TAU_FF]) * p.T_i / velocity_gain(p)
    s[Q_REF] = q0
    return s


def static_deflection(params: DirectDriveAxisParams) -> float:
    """Table angle at the start equilibrium minus the offset command (rad): 0 (table encoder,
    the integrator holds the gravity torque)."""
    return 0.0


def mechanics_matrices(params: DirectDriveAxisParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearised ``(M, D, K)`` (1 x 1): inertia, viscous damping, gravity stiffness ``|M_g|`` (worst case)."""
    p = params
    return np.array([[p.J]]), np.array([[p.c]]), np.array([[abs(p.M_g)]])


def closed_loop_matrices(params: DirectDriveAxisParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`mechanics_matrices` with the servo's P and speed-P actions (integrator left out)."""
    M, D, K = mechanics_matrices(params)
    K_vp = velocity_gain(params)
    D[0, 0] += K_vp
    K[0, 0] += K_vp * params.K_pp
    return M, D, K


def max_step(params: DirectDriveAxisParams) -> tuple[float, str]:
    """Largest allowed step and the rule that sets it (see :func:`check_step`)."""
    p = params
    lam = fastest_rate(*closed_loop_matrices(p))
    limits = [
        (MAX_DT_RATE / lam, f"servo + mechanics: dt*lambda_max <= {MAX_DT_RATE} with lambda_max = {lam:.6g} rad/s"),
        (p.T_i / MIN_STEPS_PER_LAG, f"speed PI: dt <= T_i/{MIN_STEPS_PER_LAG:g} with T_i = {p.T_i:g} s"),
    ]
    if p.T_bc > 0.0:
        limits.append((p.T_bc / MIN_STEPS_PER_LAG,
                       f"compensator filter: dt <= T_bc/{MIN_STEPS_PER_LAG:g} with T_bc = {p.T_bc:g} s"))
    return min(limits, key=lambda x: x[0])


def check_step(params: DirectDriveAxisParams, dt: float, source: str, key: str) -> None:
    """Reject a step too coarse for the direct drive.

    Rule: ``0 < dt <= min(0.5/lambda_max, T_i/10, T_bc/10)`` (the last only for ``T_bc > 0``).
    The rigid 1-DOF mechanics has no structural mode; ``lambda_max`` is the fastest rate
    of the closed loop with the servo's proportional actions (about 2.2e2 rad/s with C.9
    values, the velocity loop), so the binding rule is T_bc/10 = 0.2 ms.

    Raises:
        ConfigError: naming ``source`` / ``key``, the allowed maximum and the binding rule.
    """
    refuse_coarse_step(dt, max_step(params), "direct-drive rotary axis", source, key)


def axis_signals(prefix: str, state: np.ndarray, params: DirectDriveAxisParams) -> dict[str, float]:
    """Named signals in SI units (scalars of one state (N,), or arrays (n,) of a recorded (n, N) matrix), keys ``<prefix>.<name>``:

    ``command`` (rad), ``command_velocity`` (rad/s), ``position`` = table angle (rad),
    ``velocity`` (rad/s), ``following_error`` = command - position (rad), ``comp_offset``
    (rad), ``theta_m`` (rad, = the table angle: direct drive), ``omega_m`` (rad/s),
    ``omega_ref`` (rad/s), ``tau`` (N·m), ``tau_ff`` (friction feed-forward, N·m), ``servo_error`` = command + Delta_bc - theta
    (rad), ``tau_g`` (N·m), ``tau_f`` (N·m).
    """
    s = np.asarray(state).T  # (N,) or, for a recorded (n, N) matrix, (N, n): s[i] is one state
    return {
        f"{prefix}.command": signal_value(s[Q_REF]),
        f"{prefix}.command_velocity": signal_value(s[V_REF]),
        f"{prefix}.position": signal_value(s[THETA]),
        f"{prefix}.velocity": signal_value(s[OMEGA]),
        f"{prefix}.following_error": signal_value(s[Q_REF] - s[THETA]),
        f"{prefix}.comp_offset": signal_value(s[DELTA_BC]),
        f"{prefix}.theta_m": signal_value(s[THETA]),
        f"{prefix}.omega_m": signal_value(s[OMEGA]),
        f"{prefix}.omega_ref": signal_value(s[OMEGA_REF]),
        f"{prefix}.tau": signal_value(s[TAU]),
        f"{prefix}.tau_ff": signal_value(s[TAU_FF]),
        f"{prefix}.servo_error": signal_value(s[Q_REF] + s[DELTA_BC] - s[THETA]),
        f"{prefix}.tau_g": signal_value(s[TAU_G]),
        f"{prefix}.tau_f": signal_value(s[TAU_F]),
    }


class DirectDriveAxis(AxisModel):
    """B / C axis wrapper: ``DirectDriveAxis(params, dt, source, key, q0)``, see :class:`AxisModel`."""

    STATE_NAMES = STATE_NAMES
    POSITION = THETA
    VELOCITY = OMEGA
    check_step = staticmethod(check_step)
    _initial_state = staticmethod(initial_state)
    _static_deflection = staticmethod(static_deflection)
    _advance_ramp = staticmethod(advance_ramp)
    _signals = staticmethod(axis_signals)
