"""Five-axis machine, X axis: 2-DOF ball-screw feed drive with its servo (spec C.5, C.6).

States motor + screw angle ``theta_m`` and table position ``x_t``, with ``k = lead/(2 pi)``::

    F_a = K_a dz(k theta_m - x_t, b_m/2) + c_i (k omega_m - v_t)      (c_i only in contact)
    J_m omega_m' = tau - c_b omega_m - f_b sgn(omega_m) - k F_a
    M_t v_t'     = F_a - c_t v_t - f_t sgn(v_t) - F_load

Friction is Karnopp (spec §0, :mod:`mc_sim_drives.friction`): Coulomb ``f_b`` + viscous
``c_b`` on the motor (window ``omega_eps``), Coulomb ``f_t`` + viscous ``c_t`` on the table
(window ``v_eps``), stick levels ``stick_ratio`` times the Coulomb values.

Servo (:mod:`mc_sim_drives.servo`): semi-closed loop, ``theta_fb = theta_m``;
``theta_ref = q_ref/k``; the compensator's ``B_c`` (m, at the table) becomes ``B_c/k`` rad;
``K_vp = (J_m + M_t k^2) 2 pi f_vc``; the friction feed-forward ``tau_fc`` (N·m, the NC's
estimate ``f_b + k f_t`` of the Coulomb friction the motor sees) is added to the torque
command with the sign of the commanded direction. ``F_load`` is a process force on the table, N, signed
along +x (a positive value opposes motion in +x).

Decisions the spec leaves open: the optional mechanical backlash ``b_m`` (m) is a dead
zone of width ``b_m`` in the screw-nut spring, whose internal damping ``c_i`` acts only in
contact (``b_m = 0`` in C.9: the dead zone is off). Integration is semi-implicit
(symplectic) Euler at dt = 0.1 ms: controller and efforts from the old state, then the
velocities, then the positions with the new velocities.

Initial state (:func:`initial_state`): static equilibrium holding the offset command
``q0 + s0 B_c/2`` of the first commanded direction ``s0`` (spec C.6, revised), as after
coming to rest moving in ``s0`` (a homing move): ``theta_m = (q0 + s0 B_c/2)/k``, at rest,
``s_dir = s0``, the compensator offset and the friction feed-forward at their levels, the
guides and the motor holding their Coulomb friction ``s0 f_t``, ``s0 f_b`` by stiction (the
screw stretched by ``f_t/K_a``, the nut against its flank of the backlash gap), the motor
torque ``k F_a + s0 f_b`` from the feed-forward and the PI integrator. So a start in ``s0``
needs no friction build-up; with the matched compensator (``B_c = b_m + 2 f_t/K_a``) the
table sits on ``q0``. No static deflection under gravity (:func:`static_deflection` = 0).
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from mc_sim_core.jit import kernel
from mc_sim_core.params import param
from mc_sim_drives.friction import body_velocity_update
from mc_sim_drives.inline import inline_kernel
from mc_sim_drives.servo import TWO_PI, AxisModel, ServoParams, dead_zone, first_order, motion_direction, \
    in_contact, omega_vc, signal_value, speed_pi
from mc_sim_drives.stability import MAX_DT_RATE, MIN_STEPS_PER_LAG, fastest_rate, refuse_coarse_step

MODEL_NAME = "ballscrew_2dof"


@dataclass(frozen=True)
class BallscrewAxisParams(ServoParams):
    """X axis (spec C.5 2-DOF, C.9; all values [PROP], in the YAML)."""

    J_m: float = param("kg·m²", "inertia of motor + ball screw", gt=0, le=10)
    K_a: float = param("N/m", "equivalent axial stiffness of screw, nut and bearing", gt=0, le=1e11)
    lead: float = param("m", "ball screw lead l (k = l / 2 pi)", gt=0, le=1)
    c_b: float = param("N·m·s/rad", "viscous damping of bearings, ball screw and nut", ge=0, le=100)
    f_b: float = param("N·m", "Coulomb friction torque of bearings, ball screw and nut", ge=0, le=1e3)
    M_t: float = param("kg", "mass of the table", gt=0, le=1e5)
    c_t: float = param("N·s/m", "viscous damping of the linear ball guides", ge=0, le=1e7)
    f_t: float = param("N", "Coulomb friction force of the linear ball guides", ge=0, le=1e5)
    c_i: float = param("N·s/m", "internal (axial) damping of the screw-nut spring", ge=0, le=1e8)
    b_m: float = param("m", "mechanical backlash: dead-zone width of the screw-nut spring", ge=0, le=0.01)
    B_c: float = param("m", "backlash compensation value at the table", ge=0, le=0.01)
    tau_fc: float = param("N·m", "friction compensation: the NC's estimate of the Coulomb friction torque at the "
                          "motor, f_b + k f_t (0: off)", ge=0, le=1e4)
    v_eps: float = param("m/s", "Karnopp stick window of the table (spec §0)", gt=0, le=0.01)


STATE_NAMES: tuple[str, ...] = (
    "theta_m",  # motor + screw angle, rad
    "omega_m",  # motor speed, rad/s
    "x_t",  # table position, m
    "v_t",  # table velocity, m/s
    "tau",  # motor torque (= speed PI output, ideal current loop), N·m
    "omega_ref",  # motor speed command from the position loop, rad/s
    "int_e",  # speed PI integrator (integral of the speed error), rad
    "delta_bc",  # backlash compensator offset, motor angle, rad
    "tau_ff",  # friction compensation feed-forward, N·m
    "v_m",  # the compensators' motion model: commanded velocity through 1/(1 + s/K_pp), m/s
    "s_dir",  # expected motion direction, sign of the last non-zero v_m (-1, +1; 0 before any motion)
    "F_a",  # screw-nut force on the table, N
    "tau_f_m",  # friction torque on the motor, N·m
    "F_f_t",  # friction force on the table, N
    "q_ref",  # last axis command, m
    "v_ref",  # last commanded axis velocity, m/s
    "load",  # last process force on the table, N
)

(
    THETA_M,
    OMEGA_M,
    X_T,
    V_T,
    TAU,
    OMEGA_REF,
    INT_E,
    DELTA_BC,
    TAU_FF,
    V_M,
    S_DIR,
    F_A,
    TAU_F_M,
    F_F_T,
    Q_REF,
    V_REF,
    LOAD,
) = range(len(STATE_NAMES))

N_STATES = len(STATE_NAMES)


def _step_impl(s, p, q_ref, v, load, dt):  # type: ignore[no-untyped-def]
    """Advance the X axis by one step ``dt`` in place (command ``q_ref`` m, velocity ``v`` m/s)."""
    s[Q_REF] = q_ref
    s[V_REF] = v
    s[LOAD] = load
    k = p.lead * (1.0 / TWO_PI)
    theta = s[THETA_M]
    omega = s[OMEGA_M]
    x = s[X_T]
    vt = s[V_T]

    # servo: expected motion direction, compensator with backlash acceleration, friction
    # feed-forward, P position loop, PI speed loop
    motion_direction(s, V_M, S_DIR, v, p.K_pp, dt)
    d_old = s[DELTA_BC]
    d = first_order(d_old, s[S_DIR] * (0.5 * p.B_c * (TWO_PI / p.lead)), p.T_bc, dt)
    s[DELTA_BC] = d
    w_ref = p.K_pp * (q_ref * (TWO_PI / p.lead) + d - theta) + (d - d_old) * (1.0 / dt)
    s[OMEGA_REF] = w_ref
    ff = first_order(s[TAU_FF], s[S_DIR] * p.tau_fc, p.T_bc, dt)
    s[TAU_FF] = ff
    K_vp = (p.J_m + p.M_t * k * k) * (TWO_PI * p.f_vc)
    tau = speed_pi(s, INT_E, w_ref, omega, K_vp, p.T_i, ff, p.tau_max, dt)
    s[TAU] = tau

    # mechanics, symplectic Euler
    stretch = k * theta - x
    h = 0.5 * p.b_m
    Fa = p.K_a * dead_zone(stretch, h)
    if in_contact(stretch, h):
        Fa += p.c_i * (k * omega - vt)
    s[F_A] = Fa
    sr = p.stick_ratio
    w_new, tf = body_velocity_update(omega, tau - k * Fa, p.J_m, p.f_b, sr * p.f_b, p.c_b, p.omega_eps, dt)
    v_new, ff = body_velocity_update(vt, Fa - load, p.M_t, p.f_t, sr * p.f_t, p.c_t, p.v_eps, dt)
    s[TAU_F_M] = tf
    s[F_F_T] = ff
    s[OMEGA_M] = w_new
    s[V_T] = v_new
    s[THETA_M] = theta + w_new * dt
    s[X_T] = x + v_new * dt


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


def lead_ratio(params: BallscrewAxisParams) -> float:
    """``k = lead/(2 pi)``, m/rad."""
    return params.lead / TWO_PI


def velocity_gain(params: BallscrewAxisParams) -> float:
    """``K_vp = (J_m + M_t k^2) omega_vc``, N·m·s/rad."""
    k = lead_ratio(params)
    return (params.J_m + params.M_t * k * k) * omega_vc(params)


def initial_state(params: BallscrewAxisParams, q0: float, s0: float) -> np.ndarray:
    """Static equilibrium holding the offset command of the first direction ``s0`` (-1, 0,
    +1) at the command ``q0`` (m): see the module docstring."""
    p = params
    k = lead_ratio(p)
    s = np.zeros(N_STATES)
    s[S_DIR] = s0
    s[DELTA_BC] = s0 * 0.5 * p.B_c / k
    s[TAU_FF] = s0 * p.tau_fc
    s[THETA_M] = q0 / k + s[DELTA_BC]
    s[F_F_T] = s0 * p.f_t  # come to rest moving in s0: the guides hold their Coulomb force
    s[F_A] = s[F_F_T]
    h = 0.5 * p.b_m
    s[X_T] = k * s[THETA_M] - (s[F_A] / p.K_a + s0 * h)
    s[TAU_F_M] = s0 * p.f_b
    s[TAU] = k * s[F_A] + s[TAU_F_M]
    s[INT_E] = (s[TAU] - s[TAU_FF]) * p.T_i / velocity_gain(p)
    s[Q_REF] = q0
    return s


def static_deflection(params: BallscrewAxisParams) -> float:
    """Table position at the start equilibrium minus the offset command (m): 0, no gravity."""
    return 0.0


def mechanics_matrices(params: BallscrewAxisParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearised ``(M, D, K)`` of the mechanics, coordinates ``(theta_m, x_t)`` (friction: viscous part)."""
    p = params
    k = lead_ratio(p)
    M = np.diag([p.J_m, p.M_t])
    n = np.array([k, -1.0])
    K = p.K_a * np.outer(n, n)
    D = p.c_i * np.outer(n, n) + np.diag([p.c_b, p.c_t])
    return M, D, K


def closed_loop_matrices(params: BallscrewAxisParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`mechanics_matrices` with the servo's P and speed-P action on the motor
    (stiffness ``K_vp K_pp``, damping ``K_vp``; the integrator is left out)."""
    M, D, K = mechanics_matrices(params)
    K_vp = velocity_gain(params)
    D[0, 0] += K_vp
    K[0, 0] += K_vp * params.K_pp
    return M, D, K


def max_step(params: BallscrewAxisParams) -> tuple[float, str]:
    """Largest allowed step and the rule that sets it (see :func:`check_step`)."""
    p = params
    lam = fastest_rate(*closed_loop_matrices(p))
    limits = [
        (MAX_DT_RATE / lam, f"mechanics + servo: dt*lambda_max <= {MAX_DT_RATE} with lambda_max = {lam:.6g} rad/s"),
        (p.T_i / MIN_STEPS_PER_LAG, f"speed PI: dt <= T_i/{MIN_STEPS_PER_LAG:g} with T_i = {p.T_i:g} s"),
    ]
    if p.T_bc > 0.0:
        limits.append((p.T_bc / MIN_STEPS_PER_LAG,
                       f"compensator filter: dt <= T_bc/{MIN_STEPS_PER_LAG:g} with T_bc = {p.T_bc:g} s"))
    return min(limits, key=lambda x: x[0])


def check_step(params: BallscrewAxisParams, dt: float, source: str, key: str) -> None:
    """Reject a step too coarse for the X axis.

    Rule: ``0 < dt <= min(0.5/lambda_max, T_i/10, T_bc/10)`` (the last only for ``T_bc > 0``).
    ``lambda_max`` is the fastest rate of the linearised motor/table chain with the servo's
    proportional actions (:func:`closed_loop_matrices`); with C.9 values the axial mode of
    the mechanics alone is 608 rad/s and the closed loop's fastest rate 561 rad/s, so the
    binding rule is T_bc/10 = 0.2 ms.

    Raises:
        ConfigError: naming ``source`` / ``key``, the allowed maximum and the binding rule.
    """
    refuse_coarse_step(dt, max_step(params), "X ball-screw axis", source, key)


def axis_signals(prefix: str, state: np.ndarray, params: BallscrewAxisParams) -> dict[str, float]:
    """Named signals in SI units (scalars of one state (N,), or arrays (n,) of a recorded (n, N) matrix), keys ``<prefix>.<name>``:

    ``command`` (m), ``command_velocity`` (m/s), ``position`` = x_t (m), ``velocity`` (m/s),
    ``following_error`` = command - position (m), ``comp_offset`` (compensator offset at
    the table, m), ``theta_m`` (rad), ``omega_m`` (rad/s), ``omega_ref`` (rad/s), ``tau``
    (N·m), ``tau_ff`` (friction feed-forward, N·m), ``servo_error`` = theta_ref + Delta_bc - theta_m (rad), ``F_a`` (N),
    ``F_f_t`` (N).
    """
    s = np.asarray(state).T  # (N,) or, for a recorded (n, N) matrix, (N, n): s[i] is one state
    k = lead_ratio(params)
    return {
        f"{prefix}.command": signal_value(s[Q_REF]),
        f"{prefix}.command_velocity": signal_value(s[V_REF]),
        f"{prefix}.position": signal_value(s[X_T]),
        f"{prefix}.velocity": signal_value(s[V_T]),
        f"{prefix}.following_error": signal_value(s[Q_REF] - s[X_T]),
        f"{prefix}.comp_offset": signal_value(s[DELTA_BC] * k),
        f"{prefix}.theta_m": signal_value(s[THETA_M]),
        f"{prefix}.omega_m": signal_value(s[OMEGA_M]),
        f"{prefix}.omega_ref": signal_value(s[OMEGA_REF]),
        f"{prefix}.tau": signal_value(s[TAU]),
        f"{prefix}.tau_ff": signal_value(s[TAU_FF]),
        f"{prefix}.servo_error": signal_value(s[Q_REF] / k + s[DELTA_BC] - s[THETA_M]),
        f"{prefix}.F_a": signal_value(s[F_A]),
        f"{prefix}.F_f_t": signal_value(s[F_F_T]),
    }


class BallscrewAxis(AxisModel):
    """X axis wrapper: ``BallscrewAxis(params, dt, source, key, q0)``, see :class:`AxisModel`."""

    STATE_NAMES = STATE_NAMES
    POSITION = X_T
    VELOCITY = V_T
    check_step = staticmethod(check_step)
    _initial_state = staticmethod(initial_state)
    _static_deflection = staticmethod(static_deflection)
    _advance_ramp = staticmethod(advance_ramp)
    _signals = staticmethod(axis_signals)
