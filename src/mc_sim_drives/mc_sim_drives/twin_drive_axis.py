"""Five-axis machine, Y and Z axes: 4-DOF twin drive with two servo loops (spec C.5, C.6).

States: motor + screw angles ``theta_m1``, ``theta_m2``, translation ``q_t`` of the driven
part's centre (``y_t`` on Y, ``z_t`` on Z) and yaw ``psi`` (``theta_t`` in the paper).
Nuts ``y_n1,2 = q_t -/+ d_t2 psi``, guide carriages ``y_g1,2 = q_t -/+ d_t1 psi``,
``k = lead/(2 pi)``, ``j = 1, 2``::

    F_aj = K_aj dz(k theta_mj - y_nj, b_mj/2) + c_ij (k omega_mj - y_nj')   (c_ij only in contact)
    F_gj = c_tj y_gj'                                                       (viscous part)
    J_mj omega_mj' = tau_j - c_bj omega_mj - f_bj sgn(omega_mj) - k F_aj
    M_t q_t''      = F_a1 + F_a2 - F_g1 - F_g2 - F_f - F_load + M_t g_axis,  F_f: Karnopp of f_t1 + f_t2
    J_t psi''      = d_t2 (F_a2 - F_a1) - d_t1 (F_g2 - F_g1) - d_t1 F_f (f_t2 - f_t1) / (f_t1 + f_t2)

Each motor has its own servo loop and its own backlash compensator
(:mod:`mc_sim_drives.servo`, semi-closed: ``theta_fb = theta_mj``), both fed the same axis
command; ``K_vpj = (J_mj + (M_t/2) k^2) 2 pi f_vc``; ``B_cj`` (m at the table) becomes
``B_cj/k`` rad; motor j's friction feed-forward ``tau_fcj`` (N·m, the NC's estimate
``f_bj + k f_tj`` of the Coulomb friction it sees) is added to its torque command with the
sign of the commanded direction. Motor j's position loop gain is ``K_ppj`` if set (> 0: a servo mismatch,
an axis fault), else the axis's ``K_pp``. The axis position passed to the forward
kinematics is ``q_t``; the yaw's effect on the TCP is left out (optional in C.5).
``F_load`` is a process force on the driven part, N, signed along +axis (a positive value
opposes motion in +axis).

Decisions the spec leaves open (all values in the YAML):

* The screw lead of Y and Z equals X's 12 mm (parameter ``lead``).
* Guide friction: Karnopp stick-slip (spec §0) acts on the translation with the sum of
  both guides' Coulomb forces ``f_t1 + f_t2`` (stick level ``stick_ratio`` times that,
  window ``v_eps``); the guides' viscous forces ``c_tj y_gj'`` act on translation and yaw
  exactly; the yaw has no stick state of its own. (A ``tanh(v/v_eps)`` shortcut with the
  spec's ``v_eps`` is unstable at 0.1 ms on 1200 kg.) The translation's friction force
  ``F_f`` (sliding or sticking) is shared by the guides in proportion to their Coulomb
  levels, so unequal guides (``f_t1 != f_t2``, e.g. one damaged side) exert the yaw
  torque ``-d_t1 F_f (f_t2 - f_t1) / (f_t1 + f_t2)``; equal guides exert none (the term is
  not evaluated). Each motor has Karnopp friction ``f_bj`` + ``c_bj`` (window ``omega_eps``).
* Gravity: ``g_axis`` is the gravity acceleration along +axis (Z: -9.81 m/s², no
  counterbalance; Y: 0). It acts at the centre, so it exerts no yaw torque.
* Optional mechanical backlash ``b_mj``: a dead zone of width ``b_mj`` in screw-nut
  spring j (default 0).
* Semi-implicit (symplectic) Euler at dt = 0.1 ms.

Initial state (:func:`initial_state`): static equilibrium holding the offset command of
the first commanded direction ``s0`` (spec C.6, revised), as after coming to rest moving
in ``s0``: motor j at ``q0/k + Delta_bcj``, ``Delta_bcj = s0 B_cj/(2k)`` (semi-closed loop:
the feedback sits on the command), at rest, ``s_dir = s0``, the friction feed-forwards at
``s0 tau_fcj``, the guides holding their Coulomb friction ``s0 (f_t1 + f_t2)`` and the
motors ``s0 f_bj`` by stiction, the screws carrying it with gravity.
Each screw carries half of the gravity load ``-M_t g_axis/2`` (the yaw balance
needs equal forces) plus its guide's friction, so screw j is pre-deflected by
``delta_j = F_aj/K_aj`` (plus ``b_mj/2`` when it has backlash); the nuts sit at
``k theta_mj - delta_j``, the driven part at their mean with the yaw of their difference;
the PI integrators are pre-charged with the holding torques ``tau_j = k F_aj + s0 f_bj``
minus the feed-forwards. The static deflection of the
driven part's centre, ``-(delta_1 + delta_2)/2`` (Z: the sag ``M_t g / (K_a1 + K_a2)``
below the motors' command), is :func:`static_deflection`. Without gravity everything is relaxed at ``q_t = q0``
(with ``b_mj > 0`` the nuts sit in the middle of their gaps).
"""

from __future__ import annotations

import dataclasses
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

MODEL_NAME = "twin_drive_4dof"


@dataclass(frozen=True)
class TwinDriveAxisParams(ServoParams):
    """Y or Z axis (spec C.5 4-DOF, C.9; all values [PROP], in the YAML)."""

    lead: float = param("m", "ball screw lead l of both screws (k = l / 2 pi)", gt=0, le=1)
    M_t: float = param("kg", "mass of the driven part", gt=0, le=1e5)
    J_t: float = param("kg·m²", "inertia of the driven part about the yaw axis", gt=0, le=1e5)
    d_t1: float = param("m", "distance from the centre of the driven part to the guide ways", gt=0, le=10)
    d_t2: float = param("m", "distance from the centre of the driven part to the nuts", gt=0, le=10)
    g_axis: float = param("m/s²", "gravity acceleration along +axis (Z: -9.81, no counterbalance; Y: 0; at most "
                          "g = 9.81 in size on a real machine)", ge=-100, le=100)
    v_eps: float = param("m/s", "Karnopp stick window of the translation (spec §0)", gt=0, le=0.01)
    J_m1: float = param("kg·m²", "inertia of motor 1 + ball screw 1", gt=0, le=10)
    J_m2: float = param("kg·m²", "inertia of motor 2 + ball screw 2", gt=0, le=10)
    K_a1: float = param("N/m", "equivalent axial stiffness, side 1", gt=0, le=1e11)
    K_a2: float = param("N/m", "equivalent axial stiffness, side 2", gt=0, le=1e11)
    c_i1: float = param("N·s/m", "internal damping of screw-nut spring 1", ge=0, le=1e8)
    c_i2: float = param("N·s/m", "internal damping of screw-nut spring 2", ge=0, le=1e8)
    c_b1: float = param("N·m·s/rad", "viscous damping of bearings, screw and nut 1", ge=0, le=100)
    c_b2: float = param("N·m·s/rad", "viscous damping of bearings, screw and nut 2", ge=0, le=100)
    f_b1: float = param("N·m", "Coulomb friction torque of bearings, screw and nut 1", ge=0, le=1e3)
    f_b2: float = param("N·m", "Coulomb friction torque of bearings, screw and nut 2", ge=0, le=1e3)
    c_t1: float = param("N·s/m", "viscous damping of linear guide 1", ge=0, le=1e7)
    c_t2: float = param("N·s/m", "viscous damping of linear guide 2", ge=0, le=1e7)
    f_t1: float = param("N", "Coulomb friction force of linear guide 1", ge=0, le=1e5)
    f_t2: float = param("N", "Coulomb friction force of linear guide 2", ge=0, le=1e5)
    b_m1: float = param("m", "mechanical backlash of screw-nut pair 1 (dead-zone width)", ge=0, le=0.01)
    b_m2: float = param("m", "mechanical backlash of screw-nut pair 2 (dead-zone width)", ge=0, le=0.01)
    B_c1: float = param("m", "backlash compensation value of motor 1, at the table", ge=0, le=0.01)
    B_c2: float = param("m", "backlash compensation value of motor 2, at the table", ge=0, le=0.01)
    tau_fc1: float = param("N·m", "friction compensation of motor 1: the NC's estimate of its Coulomb friction "
                           "torque, f_b1 + k f_t1 (0: off)", ge=0, le=1e4)
    tau_fc2: float = param("N·m", "friction compensation of motor 2: the NC's estimate of its Coulomb friction "
                           "torque, f_b2 + k f_t2 (0: off)", ge=0, le=1e4)
    K_pp1: float = param("1/s", "position loop gain of motor 1 (a servo mismatch); 0: the axis's K_pp", ge=0, le=1e6,
                         default=0.0)
    K_pp2: float = param("1/s", "position loop gain of motor 2 (a servo mismatch); 0: the axis's K_pp", ge=0, le=1e6,
                         default=0.0)


STATE_NAMES: tuple[str, ...] = (
    "theta_m1",  # motor 1 + screw 1 angle, rad
    "omega_m1",  # motor 1 speed, rad/s
    "theta_m2",  # motor 2 + screw 2 angle, rad
    "omega_m2",  # motor 2 speed, rad/s
    "q_t",  # translation of the driven part's centre (y_t / z_t), m
    "v_t",  # its velocity, m/s
    "psi",  # yaw angle of the driven part, rad
    "omega_psi",  # yaw rate, rad/s
    "tau_1",  # motor 1 torque, N·m
    "tau_2",  # motor 2 torque, N·m
    "omega_ref_1",  # motor 1 speed command, rad/s
    "omega_ref_2",  # motor 2 speed command, rad/s
    "int_e1",  # speed PI integrator, motor 1, rad
    "int_e2",  # speed PI integrator, motor 2, rad
    "delta_bc1",  # compensator offset, motor 1 angle, rad
    "delta_bc2",  # compensator offset, motor 2 angle, rad
    "tau_ff1",  # friction compensation feed-forward, motor 1, N·m
    "tau_ff2",  # friction compensation feed-forward, motor 2, N·m
    "v_m",  # the compensators' motion model: commanded velocity through 1/(1 + s/K_pp), m/s
    "s_dir",  # expected motion direction, sign of the last non-zero v_m (0 before any motion)
    "F_a1",  # screw-nut force 1 on the driven part, N
    "F_a2",  # screw-nut force 2 on the driven part, N
    "tau_f_m1",  # friction torque on motor 1, N·m
    "tau_f_m2",  # friction torque on motor 2, N·m
    "F_f_t",  # Coulomb/stick friction force of both guides on the translation, N
    "q_ref",  # last axis command, m
    "v_ref",  # last commanded axis velocity, m/s
    "load",  # last process force, N
)

(
    THETA_M1,
    OMEGA_M1,
    THETA_M2,
    OMEGA_M2,
    Q_T,
    V_T,
    PSI,
    OMEGA_PSI,
    TAU_1,
    TAU_2,
    OMEGA_REF_1,
    OMEGA_REF_2,
    INT_E1,
    INT_E2,
    DELTA_BC1,
    DELTA_BC2,
    TAU_FF1,
    TAU_FF2,
    V_M,
    S_DIR,
    F_A1,
    F_A2,
    TAU_F_M1,
    TAU_F_M2,
    F_F_T,
    Q_REF,
    V_REF,
    LOAD,
) = range(len(STATE_NAMES))

N_STATES = len(STATE_NAMES)


def _step_impl(s, p, q_ref, v, load, dt):  # type: ignore[no-untyped-def]
    """Advance the twin-drive axis by one step ``dt`` in place (command ``q_ref`` m, velocity ``v`` m/s)."""
    s[Q_REF] = q_ref
    s[V_REF] = v
    s[LOAD] = load
    k = p.lead * (1.0 / TWO_PI)
    th1 = s[THETA_M1]
    w1 = s[OMEGA_M1]
    th2 = s[THETA_M2]
    w2 = s[OMEGA_M2]
    q = s[Q_T]
    vq = s[V_T]
    psi = s[PSI]
    wpsi = s[OMEGA_PSI]

    # servo: expected motion direction, one compensator (with backlash acceleration) +
    # friction feed-forward + P + PI per motor, same axis command
    motion_direction(s, V_M, S_DIR, v, p.K_pp, dt)
    sd = s[S_DIR]
    d1o = s[DELTA_BC1]
    d2o = s[DELTA_BC2]
    d1 = first_order(d1o, sd * (0.5 * p.B_c1 * (TWO_PI / p.lead)), p.T_bc, dt)
    d2 = first_order(d2o, sd * (0.5 * p.B_c2 * (TWO_PI / p.lead)), p.T_bc, dt)
    s[DELTA_BC1] = d1
    s[DELTA_BC2] = d2

    th_ref = q_ref * (TWO_PI / p.lead)
    kp1 = p.K_pp1 if p.K_pp1 > 0.0 else p.K_pp
    kp2 = p.K_pp2 if p.K_pp2 > 0.0 else p.K_pp
    wr1 = kp1 * (th_ref + d1 - th1) + (d1 - d1o) * (1.0 / dt)
    wr2 = kp2 * (th_ref + d2 - th2) + (d2 - d2o) * (1.0 / dt)
    s[OMEGA_REF_1] = wr1
    s[OMEGA_REF_2] = wr2
    ff1 = first_order(s[TAU_FF1], sd * p.tau_fc1, p.T_bc, dt)
    ff2 = first_order(s[TAU_FF2], sd * p.tau_fc2, p.T_bc, dt)
    s[TAU_FF1] = ff1
    s[TAU_FF2] = ff2
    Mk2 = 0.5 * p.M_t * k * k
    wvc = TWO_PI * p.f_vc
    tau1 = speed_pi(s, INT_E1, wr1, w1, (p.J_m1 + Mk2) * wvc, p.T_i, ff1, p.tau_max, dt)
    tau2 = speed_pi(s, INT_E2, wr2, w2, (p.J_m2 + Mk2) * wvc, p.T_i, ff2, p.tau_max, dt)
    s[TAU_1] = tau1
    s[TAU_2] = tau2

    # mechanics, symplectic Euler
    e1 = k * th1 - (q - p.d_t2 * psi)
    e2 = k * th2 - (q + p.d_t2 * psi)
    h1 = 0.5 * p.b_m1
    h2 = 0.5 * p.b_m2
    Fa1 = p.K_a1 * dead_zone(e1, h1)
    Fa2 = p.K_a2 * dead_zone(e2, h2)
    if in_contact(e1, h1):
        Fa1 += p.c_i1 * (k * w1 - (vq - p.d_t2 * wpsi))
    if in_contact(e2, h2):
        Fa2 += p.c_i2 * (k * w2 - (vq + p.d_t2 * wpsi))
    s[F_A1] = Fa1
    s[F_A2] = Fa2
    Fg1 = p.c_t1 * (vq - p.d_t1 * wpsi)
    Fg2 = p.c_t2 * (vq + p.d_t1 * wpsi)
    u_q = Fa1 + Fa2 - Fg1 - Fg2 - load + p.M_t * p.g_axis
    u_psi = p.d_t2 * (Fa2 - Fa1) - p.d_t1 * (Fg2 - Fg1)
    sr = p.stick_ratio
    w1n, tf1 = body_velocity_update(w1, tau1 - k * Fa1, p.J_m1, p.f_b1, sr * p.f_b1, p.c_b1, p.omega_eps, dt)
    w2n, tf2 = body_velocity_update(w2, tau2 - k * Fa2, p.J_m2, p.f_b2, sr * p.f_b2, p.c_b2, p.omega_eps, dt)
    f_t = p.f_t1 + p.f_t2
    vqn, ff = body_velocity_update(vq, u_q, p.M_t, f_t, sr * f_t, 0.0, p.v_eps, dt)
    if p.f_t1 != p.f_t2:  # unequal guides share F_f unequally: a yaw torque
        u_psi -= p.d_t1 * ff * ((p.f_t2 - p.f_t1) / f_t)
    wpsin = wpsi + u_psi * (dt / p.J_t)
    s[TAU_F_M1] = tf1
    s[TAU_F_M2] = tf2
    s[F_F_T] = ff
    s[OMEGA_M1] = w1n
    s[OMEGA_M2] = w2n
    s[V_T] = vqn
    s[OMEGA_PSI] = wpsin
    s[THETA_M1] = th1 + w1n * dt
    s[THETA_M2] = th2 + w2n * dt
    s[Q_T] = q + vqn * dt
    s[PSI] = psi + wpsin * dt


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


def lead_ratio(params: TwinDriveAxisParams) -> float:
    """``k = lead/(2 pi)``, m/rad."""
    return params.lead / TWO_PI


def velocity_gains(params: TwinDriveAxisParams) -> tuple[float, float]:
    """``K_vpj = (J_mj + (M_t/2) k^2) omega_vc`` of motors 1 and 2, N·m·s/rad."""
    p = params
    Mk2 = 0.5 * p.M_t * lead_ratio(p) ** 2
    w = omega_vc(p)
    return (p.J_m1 + Mk2) * w, (p.J_m2 + Mk2) * w


def _sgn(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _screw_forces(p: TwinDriveAxisParams, s0: float) -> tuple[float, float, float]:
    """At rest after moving in ``s0``: the guides' Coulomb friction ``F_f = s0 (f_t1 + f_t2)``
    and the screw forces ``F_a1``, ``F_a2`` (N) that hold it and gravity with the yaw in
    balance (unequal guides share ``F_f`` in proportion, a yaw torque the screws carry)."""
    F_f = s0 * (p.f_t1 + p.f_t2)
    total = F_f - p.M_t * p.g_axis
    diff = 0.0
    if p.f_t1 != p.f_t2:
        diff = (p.d_t1 / p.d_t2) * F_f * (p.f_t2 - p.f_t1) / (p.f_t1 + p.f_t2)
    return F_f, 0.5 * (total - diff), 0.5 * (total + diff)


def _screw_deflections(p: TwinDriveAxisParams, F_a1: float, F_a2: float) -> tuple[float, float]:
    """The deflections ``k theta_mj - y_nj`` (m) under the screw forces (plus half the
    backlash gap in the force's direction)."""
    return (F_a1 / p.K_a1 + _sgn(F_a1) * 0.5 * p.b_m1, F_a2 / p.K_a2 + _sgn(F_a2) * 0.5 * p.b_m2)


def initial_state(params: TwinDriveAxisParams, q0: float, s0: float) -> np.ndarray:
    """Static equilibrium holding the offset command of the first direction ``s0`` (-1, 0,
    +1) at the command ``q0`` (m), gravity included: see the module docstring."""
    p = params
    k = lead_ratio(p)
    F_f, F1, F2 = _screw_forces(p, s0)
    delta1, delta2 = _screw_deflections(p, F1, F2)
    s = np.zeros(N_STATES)
    s[S_DIR] = s0
    s[DELTA_BC1] = s0 * 0.5 * p.B_c1 / k
    s[DELTA_BC2] = s0 * 0.5 * p.B_c2 / k
    s[TAU_FF1] = s0 * p.tau_fc1
    s[TAU_FF2] = s0 * p.tau_fc2
    s[THETA_M1] = q0 / k + s[DELTA_BC1]
    s[THETA_M2] = q0 / k + s[DELTA_BC2]
    n1, n2 = k * s[THETA_M1] - delta1, k * s[THETA_M2] - delta2  # the nuts
    s[Q_T] = 0.5 * (n1 + n2)
    s[PSI] = (n2 - n1) / (2.0 * p.d_t2)
    s[F_A1], s[F_A2], s[F_F_T] = F1, F2, F_f
    s[TAU_F_M1], s[TAU_F_M2] = s0 * p.f_b1, s0 * p.f_b2
    K1, K2 = velocity_gains(p)
    s[TAU_1] = k * F1 + s[TAU_F_M1]
    s[TAU_2] = k * F2 + s[TAU_F_M2]
    s[INT_E1] = (s[TAU_1] - s[TAU_FF1]) * p.T_i / K1
    s[INT_E2] = (s[TAU_2] - s[TAU_FF2]) * p.T_i / K2
    s[Q_REF] = q0
    return s


def static_deflection(params: TwinDriveAxisParams) -> float:
    """Position of the driven part's centre at the start equilibrium minus the offset
    command (m): ``-(delta_1 + delta_2)/2``, Z's sag under gravity (0 without gravity).
    With unequal compensator values the offset command is the mean of both motors'."""
    _, F1, F2 = _screw_forces(dataclasses.replace(params, f_t1=0.0, f_t2=0.0), 0.0)
    delta1, delta2 = _screw_deflections(params, F1, F2)
    return -0.5 * (delta1 + delta2)


def mechanics_matrices(params: TwinDriveAxisParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearised ``(M, D, K)``, coordinates ``(theta_m1, theta_m2, q_t, psi)`` (friction: viscous part)."""
    p = params
    k = lead_ratio(p)
    M = np.diag([p.J_m1, p.J_m2, p.M_t, p.J_t])
    n1 = np.array([k, 0.0, -1.0, p.d_t2])
    n2 = np.array([0.0, k, -1.0, -p.d_t2])
    g1 = np.array([0.0, 0.0, 1.0, -p.d_t1])
    g2 = np.array([0.0, 0.0, 1.0, p.d_t1])
    K = p.K_a1 * np.outer(n1, n1) + p.K_a2 * np.outer(n2, n2)
    D = (p.c_i1 * np.outer(n1, n1) + p.c_i2 * np.outer(n2, n2) + p.c_t1 * np.outer(g1, g1)
         + p.c_t2 * np.outer(g2, g2) + np.diag([p.c_b1, p.c_b2, 0.0, 0.0]))
    return M, D, K


def position_gains(params: TwinDriveAxisParams) -> tuple[float, float]:
    """Position loop gains of motors 1 and 2, 1/s: ``K_ppj`` if set (> 0), else ``K_pp``."""
    p = params
    return (p.K_pp1 if p.K_pp1 > 0.0 else p.K_pp), (p.K_pp2 if p.K_pp2 > 0.0 else p.K_pp)


def closed_loop_matrices(params: TwinDriveAxisParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`mechanics_matrices` with both servos' P and speed-P actions (integrators left out)."""
    M, D, K = mechanics_matrices(params)
    for j, (K_vp, K_pp) in enumerate(zip(velocity_gains(params), position_gains(params))):
        D[j, j] += K_vp
        K[j, j] += K_vp * K_pp
    return M, D, K


def max_step(params: TwinDriveAxisParams) -> tuple[float, str]:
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


def check_step(params: TwinDriveAxisParams, dt: float, source: str, key: str) -> None:
    """Reject a step too coarse for the twin drive.

    Rule: ``0 < dt <= min(0.5/lambda_max, T_i/10, T_bc/10)`` (the last only for ``T_bc > 0``).
    ``lambda_max`` is the fastest rate of the linearised motors/translation/yaw chain with
    both servos' proportional actions (:func:`closed_loop_matrices`). With C.9 values the
    mechanics' fastest mode is the anti-phase yaw mode on Y (689 rad/s; in-phase axial
    mode 658 rad/s) and the in-phase axial mode on Z (885 rad/s; yaw 721 rad/s), a little
    above the spec's estimate of 400-600 rad/s; the closed loop's are 661 and 875 rad/s, so the binding rule is T_bc/10 = 0.2 ms.

    Raises:
        ConfigError: naming ``source`` / ``key``, the allowed maximum and the binding rule.
    """
    refuse_coarse_step(dt, max_step(params), "twin-drive axis", source, key)


def axis_signals(prefix: str, state: np.ndarray, params: TwinDriveAxisParams) -> dict[str, float]:
    """Named signals in SI units (scalars of one state (N,), or arrays (n,) of a recorded (n, N) matrix), keys ``<prefix>.<name>``:

    ``command`` (m), ``command_velocity`` (m/s), ``position`` = q_t (m), ``velocity``
    (m/s), ``following_error`` = command - position (m), ``comp_offset`` (motor 1's
    compensator offset at the table, m), ``yaw`` (rad), ``yaw_rate`` (rad/s), and per
    motor j = 1, 2: ``theta_mj`` (rad), ``omega_mj`` (rad/s), ``omega_ref_j`` (rad/s),
    ``tau_j`` (N·m), ``tau_ff_j`` (friction feed-forward, N·m), ``servo_error_j`` = theta_ref + Delta_bcj - theta_mj (rad),
    ``comp_offset_j`` (m), ``F_aj`` (N); ``F_f_t`` (N, guides' Coulomb/stick force).
    """
    s = np.asarray(state).T  # (N,) or, for a recorded (n, N) matrix, (N, n): s[i] is one state
    k = lead_ratio(params)
    th_ref = s[Q_REF] / k
    out = {
        f"{prefix}.command": signal_value(s[Q_REF]),
        f"{prefix}.command_velocity": signal_value(s[V_REF]),
        f"{prefix}.position": signal_value(s[Q_T]),
        f"{prefix}.velocity": signal_value(s[V_T]),
        f"{prefix}.following_error": signal_value(s[Q_REF] - s[Q_T]),
        f"{prefix}.comp_offset": signal_value(s[DELTA_BC1] * k),
        f"{prefix}.yaw": signal_value(s[PSI]),
        f"{prefix}.yaw_rate": signal_value(s[OMEGA_PSI]),
        f"{prefix}.F_f_t": signal_value(s[F_F_T]),
    }
    for j, (th, w, wr, tau, dlt, fa, ff) in enumerate(
        ((THETA_M1, OMEGA_M1, OMEGA_REF_1, TAU_1, DELTA_BC1, F_A1, TAU_FF1),
         (THETA_M2, OMEGA_M2, OMEGA_REF_2, TAU_2, DELTA_BC2, F_A2, TAU_FF2)), start=1):
        out[f"{prefix}.theta_m{j}"] = signal_value(s[th])
        out[f"{prefix}.omega_m{j}"] = signal_value(s[w])
        out[f"{prefix}.omega_ref_{j}"] = signal_value(s[wr])
        out[f"{prefix}.tau_{j}"] = signal_value(s[tau])
        out[f"{prefix}.tau_ff_{j}"] = signal_value(s[ff])
        out[f"{prefix}.servo_error_{j}"] = signal_value(th_ref + s[dlt] - s[th])
        out[f"{prefix}.comp_offset_{j}"] = signal_value(s[dlt] * k)
        out[f"{prefix}.F_a{j}"] = signal_value(s[fa])
    return out


class TwinDriveAxis(AxisModel):
    """Y / Z axis wrapper: ``TwinDriveAxis(params, dt, source, key, q0)``, see :class:`AxisModel`."""

    STATE_NAMES = STATE_NAMES
    POSITION = Q_T
    VELOCITY = V_T
    check_step = staticmethod(check_step)
    _initial_state = staticmethod(initial_state)
    _static_deflection = staticmethod(static_deflection)
    _advance_ramp = staticmethod(advance_ramp)
    _signals = staticmethod(axis_signals)
