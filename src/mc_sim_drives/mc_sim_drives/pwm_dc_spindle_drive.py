"""CNC lathe spindle drive of paper B: PWM DC motor, toothed belt, spindle (spec B.1-B.5).

Signal chain, evaluated in this order every step ``dt``:

1. Velocity command ``V_C = K_tach omega_1_set``. The model input is the **motor** speed
   set point ``omega_1_set`` in rad/s, so the interface is the same as that of the MC5
   main drive. A spindle speed ``omega_S_set`` needs ``omega_1_set = omega_S_set / Gamma``.
2. Speed PI on the tacho voltage (spec B.2): ``e = V_C - K_tach omega_1``,
   ``u = sat(K_P (e + int_e / T_I), ±u_max)``. The integrator stops while ``u`` is
   saturated *and* the error drives further into saturation (clamping, the same
   anti-windup as the MC5 drives; ``sat_u`` = +1 / -1 / 0 records the saturation).
3. PWM amplifier and armature, solved together by implicit Euler (spec B.2, B.3)::

       tau_PWM V_SM' + V_SM = K_A (u - K_N I_S)
       L I_S'              = V_SM - R I_S - K_b omega_1

   The 2x2 linear system is solved exactly for ``(V_SM, I_S)`` at the end of the step,
   with ``u`` and ``omega_1`` from the start of the step. It is stable for any step,
   however strong the inner current feedback ``K_A K_N``. Then ``T_SG = K_T I_S``.
4. Mechanics, motor side (1) and spindle (S) joined by the toothed belt (spec B.4, B.5,
   with the corrected eq. (22))::

       K_C   = 2 K_B r_S2^2,     Gamma = r_S1 / r_S2       (derived, not parameters)
       T_SD  = K_C (Gamma phi_1 - phi_S) + D_C (Gamma omega_1 - omega_S)
       J_SM omega_1' = T_SG - Gamma T_SD - T_f,SM
       J_S  omega_S' = T_SD - T_C - T_f,S

   ``T_f,SM`` (Coulomb ``T_SMF`` + viscous ``B_SM``) and ``T_f,S`` (``T_SF`` + ``B_S``)
   are Karnopp friction torques (:mod:`mc_sim_drives.friction`, stick level
   ``stick_ratio`` times the Coulomb value). Integration is symplectic Euler: ``T_SD``
   from the old state, then the velocities, then the angles with the new velocities.

The belt preload ``P_0`` cancels out of the equivalent stiffness (spec B.4), so it is not
a parameter. ``T_C`` is the cutting torque on the spindle in N·m; a positive value
opposes positive rotation (:mod:`mc_sim_process.turning` gives ``T_C = r_WP F_t``).

Initial state (:func:`initial_state`): everything at rest, all angles, currents and
voltages 0, belt relaxed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mc_sim_core.jit import kernel
from mc_sim_core.params import as_jit, param
from mc_sim_drives.friction import body_velocity_update
from mc_sim_drives.inline import inline_kernel
from mc_sim_drives.wrapper import DriveModel
from mc_sim_drives.stability import MAX_DT_RATE, MIN_STEPS_PER_LAG, fastest_rate, refuse_coarse_step

MODEL_NAME = "lathe_spindle"


@dataclass(frozen=True)
class PwmDcSpindleDriveParams:
    """Parameters of the lathe spindle drive (spec B.7; all values [PROP]).

    ``K_C`` and ``Gamma`` are derived (read-only properties), not parameters.
    """

    # --- DC motor (spec B.3) ---
    R: float = param("Ω", "armature resistance", gt=0, le=1e3)
    L: float = param("H", "armature inductance", gt=0, le=10)
    K_T: float = param("N·m/A", "motor torque constant", gt=0, le=1e3)
    K_b: float = param("V·s/rad", "motor back-EMF constant", gt=0, le=1e3)
    # --- amplifier and velocity loop (spec B.2) ---
    K_A: float = param("V/V", "PWM amplifier gain", gt=0, le=1e4)
    tau_PWM: float = param("s", "PWM amplifier time constant (the paper's K_PWM)", gt=0, le=1)
    K_N: float = param("V/A", "inner current feedback gain", ge=0, le=1e3)
    K_tach: float = param("V·s/rad", "tachogenerator gain on the motor speed", gt=0, le=100)
    K_P: float = param("V/V", "speed PI gain", gt=0, le=1e5)
    T_I: float = param("s", "speed PI integral (reset) time", gt=0, le=100)
    u_max: float = param("V", "speed PI output limit (±u_max)", gt=0, le=1e4)
    # --- motor side mechanics (motor + gearbox + motor pulley) ---
    J_SM: float = param("kg·m²", "inertia of motor + gearbox + motor pulley", gt=0, le=1e3)
    B_SM: float = param("N·m·s/rad", "viscous friction, motor side", ge=0, le=1e3)
    T_SMF: float = param("N·m", "Coulomb friction, motor and gearbox (0 in the paper's first version)", ge=0, le=1e4)
    # --- toothed belt (spec B.4) ---
    r_S1: float = param("m", "motor pulley radius", gt=0, le=10)
    r_S2: float = param("m", "spindle pulley radius", gt=0, le=10)
    K_B: float = param("N/m", "linear stiffness of the toothed belt", gt=0, le=1e11)
    # --- spindle (spindle + pulley + chuck + workpiece) ---
    J_S: float = param("kg·m²", "inertia of spindle + pulley + chuck + workpiece", gt=0, le=1e3)
    B_S: float = param("N·m·s/rad", "viscous friction, spindle bearings", ge=0, le=1e3)
    T_SF: float = param("N·m", "Coulomb friction, spindle bearings", ge=0, le=1e4)
    # --- optional belt damping [PROP] (spec B.5: not in the paper) ---
    D_C: float = param("N·m·s/rad", "belt torsional damping at the spindle pulley (not in the paper)", ge=0, le=1e5,
                       default=0.0)
    # --- numerical options ---
    stick_ratio: float = param("-", "peak stick / Coulomb friction ratio F_S/F_C [PROP]", ge=1, le=10, default=1.3)
    omega_eps: float = param("rad/s", "Karnopp stick velocity window", gt=0, le=1, default=1e-3)

    @property
    def K_C(self) -> float:
        """Equivalent torsional belt stiffness at the spindle, ``2 K_B r_S2^2`` (N·m/rad, spec eq. 20)."""
        return 2.0 * self.K_B * self.r_S2 * self.r_S2

    @property
    def Gamma(self) -> float:
        """Pulley ratio ``r_S1 / r_S2`` = omega_2 / omega_1 (-, spec eq. 5)."""
        return self.r_S1 / self.r_S2


STATE_NAMES: tuple[str, ...] = (
    "I_S",  # armature current, A
    "V_SM",  # armature voltage (PWM amplifier output), V
    "u",  # speed PI output (limited), V
    "int_e",  # speed PI integrator (integral of the tacho-voltage error), V·s
    "phi_1",  # motor pulley angle, rad
    "omega_1",  # motor pulley speed, rad/s
    "phi_S",  # spindle angle, rad
    "omega_S",  # spindle speed, rad/s
    "T_SG",  # gross motor torque K_T I_S, N·m
    "T_SD",  # spindle drive torque of the belt at the spindle pulley, N·m
    "T_f_SM",  # friction torque on the motor side, N·m
    "T_f_S",  # friction torque on the spindle, N·m
    "sat_u",  # speed PI saturation flag: +1 / -1 / 0
    "V_C",  # velocity command K_tach omega_1_set, V
    "omega_1_set",  # last motor speed set point input, rad/s
    "T_C",  # last cutting torque input, N·m
)

(
    I_S,
    V_SM,
    U,
    INT_E,
    PHI_1,
    OMEGA_1,
    PHI_S,
    OMEGA_S,
    T_SG,
    T_SD,
    T_F_SM,
    T_F_S,
    SAT_U,
    V_C,
    OMEGA_1_SET_IN,
    T_C_IN,
) = range(len(STATE_NAMES))

N_STATES = len(STATE_NAMES)


def _step_impl(s, p, omega_1_set, T_C, dt):  # type: ignore[no-untyped-def]
    """Advance the lathe spindle drive by one step ``dt`` in place.

    Args:
        s: state vector (float64, indices as in ``STATE_NAMES``).
        p: ``as_jit(PwmDcSpindleDriveParams)``.
        omega_1_set: motor speed set point, rad/s.
        T_C: cutting torque on the spindle, N·m (positive opposes positive rotation).
        dt: step, s.
    """
    s[OMEGA_1_SET_IN] = omega_1_set
    s[T_C_IN] = T_C
    omega_1 = s[OMEGA_1]

    # Implementation note (as in dc_spindle_drive): every sub-expression that depends only
    # on p and dt is its own factor, so that LLVM hoists it out of fused loops.
    K_C = 2.0 * p.K_B * (p.r_S2 * p.r_S2)
    Gam = p.r_S1 * (1.0 / p.r_S2)

    # 1.-2. velocity command and speed PI with clamping anti-windup
    V_c = p.K_tach * omega_1_set
    s[V_C] = V_c
    e = V_c - p.K_tach * omega_1
    u_raw = p.K_P * (e + s[INT_E] * (1.0 / p.T_I))
    u = u_raw
    sat = 0.0
    if u > p.u_max:
        u = p.u_max
        sat = 1.0
    elif u < -p.u_max:
        u = -p.u_max
        sat = -1.0
    s[U] = u
    s[SAT_U] = sat
    if not ((sat > 0.0 and e > 0.0) or (sat < 0.0 and e < 0.0)):
        s[INT_E] += e * dt

    # 3. PWM lag + armature, implicit Euler, 2x2 system solved exactly:
    #   (tau + dt) V+ + dt K_A K_N I+ = tau V + dt K_A u
    #   -dt V+ + (L + dt R) I+        = L I - dt K_b omega_1
    r1 = p.tau_PWM * s[V_SM] + (dt * p.K_A) * u
    r2 = p.L * s[I_S] - (dt * p.K_b) * omega_1
    a11 = p.tau_PWM + dt
    a22 = p.L + dt * p.R
    g = dt * p.K_A * p.K_N
    inv_det = 1.0 / (a11 * a22 + dt * g)
    V_sm = r1 * (a22 * inv_det) - r2 * (g * inv_det)
    I_s = r2 * (a11 * inv_det) + r1 * (dt * inv_det)
    s[V_SM] = V_sm
    s[I_S] = I_s
    T_sg = p.K_T * I_s
    s[T_SG] = T_sg

    # 4. mechanics, symplectic Euler
    omega_S = s[OMEGA_S]
    T_sd = K_C * (Gam * s[PHI_1] - s[PHI_S]) + p.D_C * (Gam * omega_1 - omega_S)
    s[T_SD] = T_sd
    eps = p.omega_eps
    sr = p.stick_ratio
    w1, Tf1 = body_velocity_update(omega_1, T_sg - Gam * T_sd, p.J_SM, p.T_SMF, sr * p.T_SMF, p.B_SM, eps, dt)
    wS, TfS = body_velocity_update(omega_S, T_sd - T_C, p.J_S, p.T_SF, sr * p.T_SF, p.B_S, eps, dt)
    s[T_F_SM] = Tf1
    s[T_F_S] = TfS
    s[OMEGA_1] = w1
    s[OMEGA_S] = wS
    s[PHI_1] += w1 * dt
    s[PHI_S] += wS * dt


#: The step kernel, callable from Python and from other kernels.
step = kernel(_step_impl)

#: The same step, inlined at numba-IR level into the calling kernel (same numerics, bit
#: for bit); use it inside fused loops (see :mod:`mc_sim_drives.inline`).
step_inline = inline_kernel(_step_impl)


@kernel
def advance(s, p, n, omega_1_set, T_C, dt):  # type: ignore[no-untyped-def]
    """Run ``n`` steps of :func:`step` with held inputs."""
    for _ in range(n):
        step_inline(s, p, omega_1_set, T_C, dt)


def initial_state(params: PwmDcSpindleDriveParams) -> np.ndarray:
    """State at rest: all angles, speeds, currents, voltages and the integrator 0."""
    del params  # the rest state does not depend on the parameters
    return np.zeros(N_STATES)


def mechanics_matrices(params: PwmDcSpindleDriveParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearised ``(M, D, K)`` of the motor/spindle chain, coordinates (phi_1, phi_S)."""
    p = params
    M = np.diag([p.J_SM, p.J_S])
    b = np.array([p.Gamma, -1.0])
    K = p.K_C * np.outer(b, b)
    D = p.D_C * np.outer(b, b) + np.diag([p.B_SM, p.B_S])
    return M, D, K


def resonance_hz(params: PwmDcSpindleDriveParams) -> float:
    """Undamped two-mass belt mode ``sqrt(K_C (Gamma^2/J_SM + 1/J_S)) / (2 pi)`` in Hz (spec B.7)."""
    p = params
    return math.sqrt(p.K_C * (p.Gamma**2 / p.J_SM + 1.0 / p.J_S)) / (2.0 * math.pi)


def _sgn(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def steady_state_current(params: PwmDcSpindleDriveParams, omega_S: float, T_C: float) -> float:
    """Armature current at constant spindle speed ``omega_S`` (rad/s) under load ``T_C`` (N·m).

    Spec B.9 check 3, with ``omega_1 = omega_S / Gamma``::

        I_S = [Gamma (T_C + B_S omega_S + T_SF sgn omega_S) + B_SM omega_1 + T_SMF sgn omega_1] / K_T
    """
    p = params
    omega_1 = omega_S / p.Gamma
    T_SD = T_C + p.B_S * omega_S + p.T_SF * _sgn(omega_S)
    return (p.Gamma * T_SD + p.B_SM * omega_1 + p.T_SMF * _sgn(omega_1)) / p.K_T


def motor_per_spindle(params: PwmDcSpindleDriveParams) -> float:
    """Motor speed / spindle speed: 1 / Gamma (Gamma = spindle / motor pulley ratio)."""
    return 1.0 / params.Gamma


def max_speed_no_load(params: PwmDcSpindleDriveParams) -> tuple[float, str]:
    """Highest steady motor speed ``omega_1`` in rad/s without cutting load, and how it follows.

    With the speed PI at its limit ``u = u_max`` the amplifier and armature settle at
    ``K_A (u_max - K_N I_S) = R I_S + K_b omega_1`` while ``I_S`` carries only the
    friction (:func:`steady_state_current` at ``T_C = 0``, linear in ``omega_1``).
    Faster set points saturate the speed loop for good.
    """
    p = params
    g = p.Gamma
    a = (g * p.T_SF + p.T_SMF) / p.K_T  # A, Coulomb part of the no-load current
    b = (g * g * p.B_S + p.B_SM) / p.K_T  # A·s/rad, viscous part per rad/s of omega_1
    r = p.R + p.K_A * p.K_N
    w = (p.K_A * p.u_max - r * a) / (p.K_b + r * b)
    return max(w, 0.0), (f"u_max = {p.u_max:g} V x K_A = {p.K_A:g}, K_N = {p.K_N:g} V/A, R = {p.R:g} ohm, "
                         f"K_b = {p.K_b:g} V·s/rad, no-load friction")


def steady_twist(params: PwmDcSpindleDriveParams, omega_S: float, T_C: float) -> float:
    """Belt twist ``Gamma phi_1 - phi_S = T_SD / K_C`` (rad) at constant speed (spec B.9 check 2)."""
    p = params
    return (T_C + p.B_S * omega_S + p.T_SF * _sgn(omega_S)) / p.K_C


def max_step(params: PwmDcSpindleDriveParams) -> tuple[float, str]:
    """Largest allowed step and the constraint that sets it (see :func:`check_step`)."""
    p = params
    lam = fastest_rate(*mechanics_matrices(p))
    limits = [
        (MAX_DT_RATE / lam, f"mechanics: dt*lambda_max <= {MAX_DT_RATE} with lambda_max = {lam:.6g} rad/s"),
        (p.L / p.R / MIN_STEPS_PER_LAG, f"armature: dt <= (L/R)/{MIN_STEPS_PER_LAG:g}"),
        (p.tau_PWM / MIN_STEPS_PER_LAG, f"PWM lag: dt <= tau_PWM/{MIN_STEPS_PER_LAG:g} with tau_PWM = {p.tau_PWM:g} s"),
    ]
    return min(limits, key=lambda x: x[0])


def check_step(params: PwmDcSpindleDriveParams, dt: float, source: str, key: str) -> None:
    """Reject a step that is too coarse for this drive.

    Rule: ``0 < dt <= min(0.5/lambda_max, (L/R)/10, tau_PWM/10)``. ``lambda_max`` is the
    fastest rate of the linearised motor/spindle chain
    (:func:`mc_sim_drives.stability.fastest_rate`, 719 rad/s with spec B.7: the 114 Hz belt
    mode). With spec B.7 the PWM lag binds: dt <= 50 µs.

    Raises:
        ConfigError: naming ``source`` / ``key``, the allowed maximum and the binding rule.
    """
    refuse_coarse_step(dt, max_step(params), "lathe spindle drive", source, key)


class PwmDcSpindleDrive(DriveModel):
    """Stateful wrapper around the lathe spindle-drive kernels.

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

    def step(self, omega_1_set: float, T_C: float = 0.0) -> None:
        """One step with motor speed set point ``omega_1_set`` (rad/s) and cutting torque ``T_C`` (N·m)."""
        step(self.state, self.p, float(omega_1_set), float(T_C), self.dt)
        self.steps += 1

    def advance(self, n: int, omega_1_set: float, T_C: float = 0.0) -> None:
        """``n`` steps with held inputs (loop inside a kernel)."""
        advance(self.state, self.p, int(n), float(omega_1_set), float(T_C), self.dt)
        self.steps += int(n)

    # main outputs (read-only)
    @property
    def I_S(self) -> float:
        """Armature (motor) current, A: output of paper Fig. 10."""
        return float(self.state[I_S])

    @property
    def omega_S(self) -> float:
        """Spindle speed, rad/s: output of paper Fig. 11."""
        return float(self.state[OMEGA_S])

    @property
    def phi_S(self) -> float:
        """Spindle angle, rad."""
        return float(self.state[PHI_S])

    @property
    def omega_1(self) -> float:
        """Motor pulley speed, rad/s."""
        return float(self.state[OMEGA_1])

    @property
    def phi_1(self) -> float:
        """Motor pulley angle, rad."""
        return float(self.state[PHI_1])

    @property
    def V_SM(self) -> float:
        """Armature voltage, V."""
        return float(self.state[V_SM])

    @property
    def u(self) -> float:
        """Speed PI output, V."""
        return float(self.state[U])

    @property
    def T_SG(self) -> float:
        """Gross motor torque, N·m."""
        return float(self.state[T_SG])

    @property
    def T_SD(self) -> float:
        """Belt drive torque at the spindle pulley, N·m."""
        return float(self.state[T_SD])

    @property
    def twist(self) -> float:
        """Belt twist ``Gamma phi_1 - phi_S``, rad."""
        return self.params.Gamma * float(self.state[PHI_1]) - float(self.state[PHI_S])
