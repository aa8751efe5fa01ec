"""MAHO MC5 x feed drive: PMSM, toothed belt, ball screw, table (spec A.5, paper Fig. 7).

Signal chain, evaluated in this order every step ``dt``:

1. Position P controller on the table position (linear scale):
   ``omega_MF_set = K_v (x_set - x_T) 2 pi i_BF / h_s``.
2. Speed PI ``I_PI = K_pn (e_n + int e_n / T_nF)`` with ``e_n = omega_MF_set - omega_MF``,
   then the first-order lag ``T_fF y' + y = I_PI`` (implicit Euler), whose state is
   clamped to ``±I_max``. The current set point is ``I_set = y``. The PI integrator is
   frozen while ``|I_PI| > I_max`` and the error drives further into the limit (clamping
   anti-windup).
3. Closed current loop as a first-order lag ``T_I I_MF' + I_MF = I_set`` (implicit Euler),
   motor torque ``M_MF = k_T I_MF``.
4. Mechanics: motor (MF), ball screw (S) and table (T)::

       M_BF = c_BF (phi_MF - i_BF phi_S) + d_BF (omega_MF - i_BF omega_S)
       F_S  = c_x (h_s/(2 pi) phi_S - x_T) + d_x (h_s/(2 pi) omega_S - v_T)
       J_MF omega_MF' = k_T I_MF - M_BF - M_f,MF
       J_S  omega_S'  = i_BF M_BF - h_s/(2 pi) F_S - M_f,S
       m_T  v_T'      = F_S - F_f,T - F_load

   with Karnopp friction (:mod:`mc_sim_drives.friction`): Coulomb ``M_C_MF`` / ``M_C_S``
   on motor and screw (no viscous part, none is given in Table A-2), and Coulomb
   ``F_C_T`` + viscous ``d_T`` on the table. Stick levels are ``stick_ratio`` times the
   Coulomb values, and the windows are ``omega_eps`` (rad/s) and ``v_eps`` (m/s).
   Integration is symplectic Euler: efforts from the old state, then velocities, then
   positions.

``F_load`` is the process force F_x on the workpiece / table in N, signed along +x. A
positive value opposes motion in +x.

Initial state (:func:`initial_state`): at rest, everything 0, springs relaxed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_core.jit import kernel
from mc_sim_core.params import as_jit, param
from mc_sim_drives.friction import body_velocity_update
from mc_sim_drives.inline import inline_kernel
from mc_sim_drives.wrapper import DriveModel
from mc_sim_drives.stability import MAX_DT_RATE, MIN_STEPS_PER_LAG, fastest_rate, refuse_coarse_step

MODEL_NAME = "feed_x"

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class PmsmFeedDriveParams:
    """Parameters of the x feed drive (spec A.5, Table A-2; all values [PROP])."""

    # --- rated data (information; used only by a cross-check) ---
    M_0: float = param("N·m", "motor standstill torque (information only)", gt=0, le=1e5)
    n_N: float = param("rpm", "motor rated speed (information only)", gt=0, le=1e6)
    # --- motor and current loop ---
    k_T: float = param("N·m/A", "torque constant (incl. pole-pair factors)", gt=0, le=1e3)
    I_max: float = param("A", "current set point limit (±I_max)", gt=0, le=1e5)
    J_MF: float = param("kg·m²", "inertia of rotor + motor pulley", gt=0, le=10)
    T_I: float = param("s", "closed current loop time constant", gt=0, le=10)
    # --- mechanics ---
    i_BF: float = param("-", "belt ratio omega_MF / omega_S", gt=0, le=1e3)
    c_BF: float = param("N·m/rad", "belt torsional stiffness (motor side)", gt=0, le=1e9)
    d_BF: float = param("N·m·s/rad", "belt damping (motor side)", ge=0, le=1e4)
    h_s: float = param("m", "ball screw lead (table travel per screw revolution)", gt=0, le=1)
    J_S: float = param("kg·m²", "ball screw inertia incl. driven pulley", gt=0, le=10)
    c_x: float = param("N/m", "axial stiffness screw + nut + bearing", gt=0, le=1e11)
    d_x: float = param("N·s/m", "axial damping screw + nut + bearing", ge=0, le=1e8)
    m_T: float = param("kg", "mass of table + vice + workpiece", gt=0, le=1e5)
    F_C_T: float = param("N", "table Coulomb friction force", ge=0, le=1e5)
    d_T: float = param("N·s/m", "table viscous friction", ge=0, le=1e7)
    M_C_S: float = param("N·m", "ball screw Coulomb friction torque", ge=0, le=1e3)
    M_C_MF: float = param("N·m", "motor Coulomb friction torque", ge=0, le=1e3)
    # --- controllers ---
    K_v: float = param("1/s", "position loop gain", gt=0, le=1e4)
    K_pn: float = param("A·s/rad", "speed PI gain", gt=0, le=1e4)
    T_nF: float = param("s", "speed PI reset time", gt=0, le=100)
    T_fF: float = param("s", "lag time constant after the speed PI", gt=0, le=10)
    # --- numerical options ---
    stick_ratio: float = param("-", "peak stick / Coulomb friction ratio F_S/F_C [PROP]", ge=1, le=10, default=1.3)
    omega_eps: float = param("rad/s", "Karnopp stick window, motor and screw", gt=0, le=1, default=1e-3)
    v_eps: float = param("m/s", "Karnopp stick window, table", gt=0, le=0.01, default=1e-6)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping``)."""
        key = f"{prefix}.M_0" if prefix else "M_0"
        if not self.M_0 <= self.k_T * self.I_max:
            raise ConfigError(
                source,
                key,
                f"standstill torque {self.M_0!r} N·m exceeds the peak torque k_T*I_max = {self.k_T * self.I_max:g} N·m "
                "(allowed: (0, k_T*I_max])",
            )


STATE_NAMES: tuple[str, ...] = (
    "I_MF",  # motor current, A
    "I_set",  # current set point I_s (speed controller output after lag and limit), A
    "I_PI",  # speed PI output before the lag, A
    "omega_MF_set",  # motor speed set point from the position loop, rad/s
    "M_MF",  # motor torque k_T*I_MF, N·m
    "phi_MF",  # motor angle, rad
    "omega_MF",  # motor speed, rad/s
    "phi_S",  # ball screw angle, rad
    "omega_S",  # ball screw speed, rad/s
    "x_T",  # table position, m
    "v_T",  # table velocity, m/s
    "F_S",  # screw-nut force on the table, N
    "M_BF",  # belt torque (motor side), N·m
    "M_f_MF",  # friction torque on the motor, N·m
    "M_f_S",  # friction torque on the screw, N·m
    "F_f_T",  # friction force on the table, N
    "int_n",  # speed-PI integrator (integral of the speed error), rad
    "x_set",  # last position set point input, m
    "F_load",  # last process force input, N
)

(
    I_MF,
    I_SET,
    I_PI,
    OMEGA_MF_SET,
    M_MF,
    PHI_MF,
    OMEGA_MF,
    PHI_S,
    OMEGA_S,
    X_T,
    V_T,
    F_S,
    M_BF,
    M_F_MF,
    M_F_S,
    F_F_T,
    INT_N,
    X_SET_IN,
    F_LOAD_IN,
) = range(len(STATE_NAMES))

N_STATES = len(STATE_NAMES)


def _step_impl(s, p, x_set, F_load, dt):  # type: ignore[no-untyped-def]
    """Advance the feed drive by one step ``dt`` in place.

    Args:
        s: state vector (float64, indices as in ``STATE_NAMES``).
        p: ``as_jit(PmsmFeedDriveParams)``.
        x_set: table position set point, m.
        F_load: process force F_x on the table, N (positive opposes +x motion).
        dt: step, s.
    """
    s[X_SET_IN] = x_set
    s[F_LOAD_IN] = F_load
    r = p.h_s / TWO_PI
    omega_MF = s[OMEGA_MF]
    omega_S = s[OMEGA_S]
    x_T = s[X_T]
    v_T = s[V_T]

    # 1. position P controller
    # (parameter-only factors are grouped so that fused loops hoist them; see dc_spindle_drive)
    w_set = (x_set - x_T) * (p.K_v * p.i_BF / r)
    s[OMEGA_MF_SET] = w_set

    # 2. speed PI + lag + limit, clamping anti-windup
    e_n = w_set - omega_MF
    u = p.K_pn * (e_n + s[INT_N] * (1.0 / p.T_nF))
    s[I_PI] = u
    if not ((u > p.I_max and e_n > 0.0) or (u < -p.I_max and e_n < 0.0)):
        s[INT_N] += e_n * dt
    # implicit Euler: y+ = (y + a u)/(1 + a) = y + dt/(T + dt) (u - y)
    y = s[I_SET]
    y = y + (dt / (p.T_fF + dt)) * (u - y)
    if y > p.I_max:
        y = p.I_max
    elif y < -p.I_max:
        y = -p.I_max
    s[I_SET] = y

    # 3. current loop (first order) and motor torque
    I_m = s[I_MF]
    I_m = I_m + (dt / (p.T_I + dt)) * (y - I_m)
    s[I_MF] = I_m
    M_m = p.k_T * I_m
    s[M_MF] = M_m

    # 4. mechanics, symplectic Euler
    Mb = p.c_BF * (s[PHI_MF] - p.i_BF * s[PHI_S]) + p.d_BF * (omega_MF - p.i_BF * omega_S)
    Fs = p.c_x * (r * s[PHI_S] - x_T) + p.d_x * (r * omega_S - v_T)
    s[M_BF] = Mb
    s[F_S] = Fs
    sr = p.stick_ratio
    eps = p.omega_eps
    wM, MfM = body_velocity_update(omega_MF, M_m - Mb, p.J_MF, p.M_C_MF, sr * p.M_C_MF, 0.0, eps, dt)
    wS, MfS = body_velocity_update(omega_S, p.i_BF * Mb - r * Fs, p.J_S, p.M_C_S, sr * p.M_C_S, 0.0, eps, dt)
    vT, FfT = body_velocity_update(v_T, Fs - F_load, p.m_T, p.F_C_T, sr * p.F_C_T, p.d_T, p.v_eps, dt)
    s[M_F_MF] = MfM
    s[M_F_S] = MfS
    s[F_F_T] = FfT
    s[OMEGA_MF] = wM
    s[OMEGA_S] = wS
    s[V_T] = vT
    s[PHI_MF] += wM * dt
    s[PHI_S] += wS * dt
    s[X_T] = x_T + vT * dt


#: The step kernel, callable from Python and from other kernels.
step = kernel(_step_impl)

#: The same step for IR inlining into fused kernel loops (see :mod:`mc_sim_drives.inline`).
step_inline = inline_kernel(_step_impl)


@kernel
def advance(s, p, n, x_set, F_load, dt):  # type: ignore[no-untyped-def]
    """Run ``n`` steps of :func:`step` with held inputs."""
    for _ in range(n):
        step_inline(s, p, x_set, F_load, dt)


@kernel
def advance_ramp(s, p, n, x0, v, F_load, dt):  # type: ignore[no-untyped-def]
    """Run ``n`` steps with the ramp set point ``x_set = x0 + v*k*dt`` (k = 1..n) and held ``F_load``."""
    for k in range(n):
        step_inline(s, p, x0 + v * ((k + 1) * dt), F_load, dt)


def initial_state(params: PmsmFeedDriveParams) -> np.ndarray:
    """State at rest: all positions, speeds, currents and integrators 0."""
    return np.zeros(N_STATES)


def mechanics_matrices(params: PmsmFeedDriveParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearised ``(M, D, K)`` of motor/screw/table, coordinates (phi_MF, phi_S, x_T)."""
    p = params
    r = p.h_s / TWO_PI
    M = np.diag([p.J_MF, p.J_S, p.m_T])
    b = np.array([1.0, -p.i_BF, 0.0])
    n = np.array([0.0, r, -1.0])
    K = p.c_BF * np.outer(b, b) + p.c_x * np.outer(n, n)
    D = p.d_BF * np.outer(b, b) + p.d_x * np.outer(n, n) + np.diag([0.0, 0.0, p.d_T])
    return M, D, K


def max_step(params: PmsmFeedDriveParams) -> tuple[float, str]:
    """Largest allowed step and the constraint that sets it (see :func:`check_step`)."""
    p = params
    lam = fastest_rate(*mechanics_matrices(p))
    limits = [
        (MAX_DT_RATE / lam, f"mechanics: dt*lambda_max <= {MAX_DT_RATE} with lambda_max = {lam:.6g} rad/s"),
        (p.T_I / MIN_STEPS_PER_LAG, f"current loop: dt <= T_I/{MIN_STEPS_PER_LAG:g} with T_I = {p.T_I:g} s"),
        (p.T_fF / MIN_STEPS_PER_LAG, f"speed-PI lag: dt <= T_fF/{MIN_STEPS_PER_LAG:g} with T_fF = {p.T_fF:g} s"),
    ]
    return min(limits, key=lambda x: x[0])


def check_step(params: PmsmFeedDriveParams, dt: float, source: str, key: str) -> None:
    """Reject a step that is too coarse for this drive.

    Rule: ``0 < dt <= min(0.5/lambda_max, T_I/10, T_fF/10)``. ``lambda_max`` is the
    fastest rate of the linearised motor/screw/table chain
    (:func:`mc_sim_drives.stability.fastest_rate`, 1.26e3 rad/s with Table A-2: the 200 Hz
    mode).
    With Table A-2 the binding limit is T_I/10 = T_fF/10 = 100 µs.

    Raises:
        ConfigError: naming ``source`` / ``key``, the allowed maximum and the binding rule.
    """
    refuse_coarse_step(dt, max_step(params), "x feed drive", source, key)


class PmsmFeedDrive(DriveModel):
    """Stateful wrapper around the feed-drive kernels.

    Args:
        params: validated parameters.
        dt: fixed step in s (checked by :func:`check_step`).
        source: origin of ``dt`` for error messages.
        key: key of ``dt`` for error messages.
    """

    STATE_NAMES = STATE_NAMES
    check_step = staticmethod(check_step)

    def _initial(self) -> None:
        self.state = initial_state(self.params)

    def step(self, x_set: float, F_load: float = 0.0) -> None:
        """One step with table set point ``x_set`` (m) and process force ``F_load`` (N)."""
        step(self.state, self.p, float(x_set), float(F_load), self.dt)
        self.steps += 1

    def advance(self, n: int, x_set: float, F_load: float = 0.0) -> None:
        """``n`` steps with held inputs (loop inside a kernel)."""
        advance(self.state, self.p, int(n), float(x_set), float(F_load), self.dt)
        self.steps += int(n)

    def advance_ramp(self, n: int, x0: float, v: float, F_load: float = 0.0) -> None:
        """``n`` steps following ``x_set = x0 + v*k*dt``, k = 1..n (a ramp), with held ``F_load``."""
        advance_ramp(self.state, self.p, int(n), float(x0), float(v), float(F_load), self.dt)
        self.steps += int(n)

    @property
    def x_T(self) -> float:
        """Table position, m."""
        return float(self.state[X_T])

    @property
    def v_T(self) -> float:
        """Table velocity, m/s."""
        return float(self.state[V_T])

    @property
    def I_MF(self) -> float:
        """Motor current, A."""
        return float(self.state[I_MF])

    @property
    def I_set(self) -> float:
        """Current set point I_s, A."""
        return float(self.state[I_SET])

    @property
    def omega_MF(self) -> float:
        """Motor speed, rad/s."""
        return float(self.state[OMEGA_MF])

    @property
    def F_S(self) -> float:
        """Screw-nut force on the table, N."""
        return float(self.state[F_S])
