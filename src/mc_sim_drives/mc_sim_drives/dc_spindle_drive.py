"""MAHO MC5 main (spindle) drive: DC motor with flux weakening (spec A.4, paper Fig. 6).

Signal chain, evaluated in this order every step ``dt``:

1. Tacho filter ``omega_M_filt``: ``T_fw y' + y = omega_M`` (implicit Euler).
2. Speed PI, output ``I_A_set`` limited to ``±I_A_max``.
3. Armature-current PI, output ``U_A_set`` limited to ``±U_A_max``.
4. Integrator updates with anti-windup. An integrator is frozen while its controller
   output is saturated *and* the error drives further into saturation (clamping). The
   speed integrator is also frozen by the external stop: the current controller is
   saturated in the direction that the speed error would push it.
5. Thyristor bridge: dead time as a ring buffer of ``round(T_t/dt)`` (>= 1) samples (half
   rounded up), then saturation ``±U_A_max``. The bridge is four-quadrant.
6. Flux weakening: clamped integrator ``dI_E += K_iU (U_fw - |U_A|) dt`` in
   ``[I_E_min - I_EN, 0]``, ``I_E_set = I_EN + dI_E``.
7. Field-current PI, ``U_E`` in ``[0, U_E_max]``, then the field circuit
   ``L_E I_E' = U_E - R_E I_E`` (implicit Euler) and the magnetisation curve
   ``Psi = Psi_N (1+a) x / (1 + a |x|)`` with ``x = I_E / I_EN``.
8. Armature ``L_A I_A' = U_A - R_A I_A - Psi omega_M`` (implicit in ``I_A``), ``M_M = Psi I_A``.
9. Mechanics: motor (M), intermediate shaft (W), spindle (SH), joined by the belt
   (``i_B``, ``c_B``, ``d_B``) and the gearbox (``i_G``, ``c_G``, ``d_G``)::

       M_B = c_B (phi_M - i_B phi_W) + d_B (omega_M - i_B omega_W)
       M_G = c_G (phi_W - i_G phi_SH) + d_G (omega_W - i_G omega_SH)
       J_M  omega_M'  = M_M - M_B - M_f,M
       J_W  omega_W'  = i_B M_B - M_G - M_f,W
       J_SH omega_SH' = i_G M_G - M_load - M_f,SH

   with Karnopp friction (:mod:`mc_sim_drives.friction`) on each body, integrated by
   symplectic Euler: all coupling torques from the old state, then the velocities, then the
   positions with the new velocities.

``M_load`` is the signed cutting torque on the spindle. It enters with a minus sign, so a
positive value opposes positive rotation.

Initial state (:func:`initial_state`): everything at rest, all angles 0, all currents and
voltages 0, **except the field, which is pre-excited in steady state**: ``I_E = I_EN``,
``Psi = Psi_N``, ``U_E = R_E I_EN`` and the field-PI integrator at the value that produces
that ``U_E`` with zero error. A real drive excites the field before it enables the
armature. Without pre-excitation the 0.3 s field time constant would dominate the first
spindle start of every scenario.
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

MODEL_NAME = "main_drive"


@dataclass(frozen=True)
class DcSpindleDriveParams:
    """Parameters of the DC main drive (spec A.4, Table A-2; all values [PROP])."""

    # --- rated data (information; used only by cross-checks) ---
    P_N: float = param("W", "rated power (information only)", gt=0, le=1e7)
    U_AN: float = param("V", "rated armature voltage (information only)", gt=0, le=1e5)
    I_AN: float = param("A", "rated armature current (information only)", gt=0, le=1e5)
    n_base: float = param("rpm", "base speed at full field (information only)", gt=0, le=1e6)
    n_max: float = param("rpm", "maximum motor speed (information only)", gt=0, le=1e6)
    # --- armature ---
    R_A: float = param("Ω", "armature resistance", gt=0, le=1e3)
    L_A: float = param("H", "armature inductance", gt=0, le=10)
    Psi_N: float = param("V·s/rad", "rated flux incl. machine constant (EMF / torque constant at I_EN)", gt=0, le=1e3)
    J_M: float = param("kg·m²", "inertia of rotor + motor pulley", gt=0, le=1e3)
    # --- field ---
    R_E: float = param("Ω", "field winding resistance", gt=0, le=1e5)
    L_E: float = param("H", "field winding inductance", gt=0, le=1e4)
    I_EN: float = param("A", "rated (full-field) exciting current", gt=0, le=1e5)
    I_E_min: float = param("A", "minimum exciting current set point in flux weakening", gt=0, le=1e5)
    U_E_max: float = param("V", "field converter voltage ceiling (U_E in [0, U_E_max])", gt=0, le=1e5)
    a_sat: float = param("-", "magnetisation saturation shape a in Psi = Psi_N(1+a)x/(1+a x)", ge=0, le=100)
    # --- converter ---
    T_t: float = param("s", "thyristor bridge dead time", gt=0, le=1)
    U_A_max: float = param("V", "bridge voltage ceiling (four-quadrant, ±U_A_max)", gt=0, le=1e5)
    U_fw: float = param("V", "armature voltage at which flux weakening starts", gt=0, le=1e5)
    I_A_max: float = param("A", "armature current set point limit (±I_A_max)", gt=0, le=1e5)
    # --- controllers ---
    K_pI: float = param("V/A", "armature-current PI gain", gt=0, le=1e5)
    T_nI: float = param("s", "armature-current PI reset time", gt=0, le=100)
    K_pw: float = param("A·s/rad", "speed PI gain", gt=0, le=1e5)
    T_nw: float = param("s", "speed PI reset time", gt=0, le=100)
    T_fw: float = param("s", "tacho filter time constant", gt=0, le=100)
    K_iU: float = param("A/(V·s)", "flux-weakening (armature voltage) integrator gain", ge=0, le=1e3)
    K_pE: float = param("V/A", "exciting-current PI gain", gt=0, le=1e7)
    T_nE: float = param("s", "exciting-current PI reset time", gt=0, le=100)
    # --- mechanics ---
    i_B: float = param("-", "belt ratio omega_M / omega_W", ge=1e-3, le=1e3)
    i_G: float = param("-", "gearbox ratio omega_W / omega_SH", ge=1e-3, le=1e3)
    c_B: float = param("N·m/rad", "belt torsional stiffness (motor side)", gt=0, le=1e9)
    d_B: float = param("N·m·s/rad", "belt damping (motor side)", ge=0, le=1e5)
    J_W: float = param("kg·m²", "inertia of driven pulley + shaft + gear input", gt=0, le=1e3)
    c_G: float = param("N·m/rad", "gearbox torsional stiffness (shaft side)", gt=0, le=1e9)
    d_G: float = param("N·m·s/rad", "gearbox damping (shaft side)", ge=0, le=1e5)
    J_SH: float = param("kg·m²", "inertia of gear output + spindle + tool", gt=0, le=1e3)
    M_C_M: float = param("N·m", "Coulomb friction torque, motor", ge=0, le=1e4)
    M_C_W: float = param("N·m", "Coulomb friction torque, intermediate shaft", ge=0, le=1e4)
    M_C_SH: float = param("N·m", "Coulomb friction torque, spindle", ge=0, le=1e4)
    d_M: float = param("N·m·s/rad", "viscous friction, motor", ge=0, le=1e3)
    d_W: float = param("N·m·s/rad", "viscous friction, intermediate shaft", ge=0, le=1e3)
    d_SH: float = param("N·m·s/rad", "viscous friction, spindle", ge=0, le=1e3)
    # --- numerical options ---
    stick_ratio: float = param("-", "peak stick / Coulomb friction ratio F_S/F_C [PROP]", ge=1, le=10, default=1.3)
    omega_eps: float = param("rad/s", "Karnopp stick velocity window", gt=0, le=1, default=1e-3)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping``)."""

        def key(name: str) -> str:
            return f"{prefix}.{name}" if prefix else name

        if not self.I_E_min < self.I_EN:
            raise ConfigError(
                source, key("I_E_min"), f"{self.I_E_min!r} A must be below I_EN = {self.I_EN!r} A (allowed: (0, I_EN))"
            )
        if not self.U_fw <= self.U_A_max:
            raise ConfigError(
                source, key("U_fw"), f"{self.U_fw!r} V must not exceed U_A_max = {self.U_A_max!r} V (allowed: (0, U_A_max])"
            )
        if not self.R_E * self.I_EN <= self.U_E_max:
            raise ConfigError(
                source,
                key("U_E_max"),
                f"{self.U_E_max!r} V cannot drive the rated field current: needs U_E_max >= R_E*I_EN = "
                f"{self.R_E * self.I_EN:g} V",
            )
        if not self.n_base < self.n_max:
            raise ConfigError(
                source, key("n_max"), f"{self.n_max!r} rpm must exceed n_base = {self.n_base!r} rpm (allowed: (n_base, inf))"
            )


STATE_NAMES: tuple[str, ...] = (
    "I_A",  # armature current, A
    "I_E",  # exciting (field) current, A
    "U_A",  # armature voltage after dead time and bridge saturation, V
    "U_A_set",  # armature voltage set point (current-PI output), V
    "I_A_set",  # armature current set point (speed-PI output), A
    "I_E_set",  # exciting current set point, A
    "U_E",  # field voltage, V
    "Psi",  # flux incl. machine constant, V·s/rad
    "M_M",  # air-gap torque Psi*I_A, N·m
    "phi_M",  # motor angle, rad
    "omega_M",  # motor speed, rad/s
    "phi_W",  # intermediate shaft angle, rad
    "omega_W",  # intermediate shaft speed, rad/s
    "phi_SH",  # spindle angle, rad
    "omega_SH",  # spindle speed, rad/s
    "omega_M_filt",  # filtered tacho signal, rad/s
    "M_B",  # belt torque (motor side), N·m
    "M_G",  # gearbox torque (shaft side), N·m
    "M_f_M",  # friction torque on the motor, N·m
    "M_f_W",  # friction torque on the shaft, N·m
    "M_f_SH",  # friction torque on the spindle, N·m
    "int_w",  # speed-PI integrator (integral of the speed error), rad
    "int_I",  # current-PI integrator (integral of the current error), A·s
    "dI_E",  # flux-weakening integrator, A (in [I_E_min - I_EN, 0])
    "int_E",  # field-PI integrator (integral of the field-current error), A·s
    "sat_I",  # current-PI saturation flag: +1 / -1 / 0
    "dt_ptr",  # dead-time ring-buffer pointer (index stored as float)
    "omega_M_set",  # last speed set point input, rad/s
    "M_load",  # last load torque input, N·m
)

(
    I_A,
    I_E,
    U_A,
    U_A_SET,
    I_A_SET,
    I_E_SET,
    U_E,
    PSI,
    M_M,
    PHI_M,
    OMEGA_M,
    PHI_W,
    OMEGA_W,
    PHI_SH,
    OMEGA_SH,
    OMEGA_M_FILT,
    M_B,
    M_G,
    M_F_M,
    M_F_W,
    M_F_SH,
    INT_W,
    INT_I,
    DI_E,
    INT_E,
    SAT_I,
    DT_PTR,
    OMEGA_M_SET_IN,
    M_LOAD_IN,
) = range(len(STATE_NAMES))

N_STATES = len(STATE_NAMES)


def dead_time_samples(T_t: float, dt: float) -> int:
    """Length of the dead-time ring buffer: ``round(T_t/dt)`` (half up), at least 1."""
    return max(1, int(math.floor(T_t / dt + 0.5)))


def flux(params: DcSpindleDriveParams, I_E_value: float) -> float:
    """Magnetisation curve ``Psi(I_E)`` (python helper, same formula as the kernel)."""
    x = I_E_value / params.I_EN
    return params.Psi_N * (1.0 + params.a_sat) * x / (1.0 + params.a_sat * abs(x))


def exciting_current_for_flux(params: DcSpindleDriveParams, Psi: float) -> float:
    """Inverse magnetisation curve ``I_E(Psi)`` for ``0 <= Psi < Psi_N (1+a)/a``."""
    r = Psi / params.Psi_N
    return params.I_EN * r / (1.0 + params.a_sat - params.a_sat * r)


def motor_per_spindle(params: DcSpindleDriveParams) -> float:
    """Motor speed / spindle speed: the belt and gearbox ratios i_B i_G."""
    return params.i_B * params.i_G


def max_speed_no_load(params: DcSpindleDriveParams) -> tuple[float, str]:
    """Highest steady motor speed in rad/s without cutting load, and how it follows.

    At the top of the flux-weakening range the field is at ``I_E_min`` (flux
    ``Psi_min = flux(I_E_min)``) and the bridge at its ceiling ``U_A_max``; the armature
    current carries only the friction of the three bodies (Coulomb and viscous, reflected
    to the motor), so ``U_A_max = R_A I_A + Psi_min omega_M`` with
    ``Psi_min I_A = M_f(omega_M)``. Faster set points saturate the drive for good.
    """
    p = params
    psi = flux(p, p.I_E_min)
    # motor-side friction torque a + b omega_M (steady state: omega_W = omega_M / i_B,
    # omega_SH = omega_W / i_G, each body's friction reflected through the ratios)
    a = p.M_C_M + p.M_C_W / p.i_B + p.M_C_SH / (p.i_B * p.i_G)
    b = p.d_M + p.d_W / p.i_B**2 + p.d_SH / (p.i_B * p.i_G) ** 2
    w = (p.U_A_max - p.R_A * a / psi) / (psi + p.R_A * b / psi)
    return max(w, 0.0), (f"U_A_max = {p.U_A_max:g} V at the weakest field I_E_min = {p.I_E_min:g} A "
                         f"(Psi = {psi:.4g} V·s/rad), R_A = {p.R_A:g} ohm, no-load friction")


def _step_impl(s, buf, p, omega_M_set, M_load, dt):  # type: ignore[no-untyped-def]
    """Advance the main drive by one step ``dt`` in place.

    Args:
        s: state vector (float64, indices as in ``STATE_NAMES``).
        buf: dead-time ring buffer (float64, length ``round(T_t/dt)``).
        p: ``as_jit(DcSpindleDriveParams)``.
        omega_M_set: motor speed set point, rad/s.
        M_load: cutting torque on the spindle, N·m (positive opposes positive rotation).
        dt: step, s.
    """
    s[OMEGA_M_SET_IN] = omega_M_set
    s[M_LOAD_IN] = M_load
    omega_M = s[OMEGA_M]
    I_a = s[I_A]

    # Implementation note: every sub-expression that depends only on p and dt is written
    # as its own factor (e.g. ``x * (1.0 / p.T_nw)``, ``dt / (p.T_fw + dt)``), so that in a
    # fused loop (``advance``, ``step_inline``) LLVM hoists all those divisions out of the
    # loop. No division by a parameter is left on a loop-carried dependency chain.

    # 1. tacho filter, implicit Euler: y+ = (y + a w)/(1 + a) = y + dt/(T + dt) (w - y)
    w_f = s[OMEGA_M_FILT]
    w_f = w_f + (dt / (p.T_fw + dt)) * (omega_M - w_f)
    s[OMEGA_M_FILT] = w_f

    # 2. speed PI
    e_w = omega_M_set - w_f
    u_w = p.K_pw * (e_w + s[INT_W] * (1.0 / p.T_nw))
    I_As = u_w
    if I_As > p.I_A_max:
        I_As = p.I_A_max
    elif I_As < -p.I_A_max:
        I_As = -p.I_A_max
    s[I_A_SET] = I_As

    # 3. armature-current PI
    e_I = I_As - I_a
    u_I = p.K_pI * (e_I + s[INT_I] * (1.0 / p.T_nI))
    U_As = u_I
    sat_I = 0.0
    if U_As > p.U_A_max:
        U_As = p.U_A_max
        sat_I = 1.0
    elif U_As < -p.U_A_max:
        U_As = -p.U_A_max
        sat_I = -1.0
    s[U_A_SET] = U_As
    s[SAT_I] = sat_I

    # 4. anti-windup (clamping) and the external integrator stop of the speed PI
    if not ((sat_I > 0.0 and e_I > 0.0) or (sat_I < 0.0 and e_I < 0.0)):
        s[INT_I] += e_I * dt
    stop_w = (u_w > p.I_A_max and e_w > 0.0) or (u_w < -p.I_A_max and e_w < 0.0)
    stop_w = stop_w or (sat_I > 0.0 and e_w > 0.0) or (sat_I < 0.0 and e_w < 0.0)
    if not stop_w:
        s[INT_W] += e_w * dt

    # 5. thyristor bridge: dead time (ring buffer) + saturation
    n_buf = buf.shape[0]
    k = int(s[DT_PTR])
    if k < 0 or k >= n_buf:  # guard against a state/buffer mismatch (no bounds checks in kernels)
        k = 0
    U_a = buf[k]
    buf[k] = U_As
    k += 1
    if k >= n_buf:
        k = 0
    s[DT_PTR] = k
    if U_a > p.U_A_max:
        U_a = p.U_A_max
    elif U_a < -p.U_A_max:
        U_a = -p.U_A_max
    s[U_A] = U_a

    # 6. flux weakening: clamped integrator on |U_A|
    dI = s[DI_E] + p.K_iU * (p.U_fw - abs(U_a)) * dt
    lo = p.I_E_min - p.I_EN
    if dI < lo:
        dI = lo
    elif dI > 0.0:
        dI = 0.0
    s[DI_E] = dI
    I_Es = p.I_EN + dI
    s[I_E_SET] = I_Es

    # 7. field PI, field circuit, magnetisation
    I_e = s[I_E]
    e_E = I_Es - I_e
    u_E = p.K_pE * (e_E + s[INT_E] * (1.0 / p.T_nE))
    U_e = u_E
    if U_e > p.U_E_max:
        U_e = p.U_E_max
    elif U_e < 0.0:
        U_e = 0.0
    if not ((u_E > p.U_E_max and e_E > 0.0) or (u_E < 0.0 and e_E < 0.0)):
        s[INT_E] += e_E * dt
    s[U_E] = U_e
    # implicit Euler: I+ = (I + dt/L_E U)/(1 + dt R_E/L_E)
    I_e = I_e * (p.L_E / (p.L_E + dt * p.R_E)) + U_e * (dt / (p.L_E + dt * p.R_E))
    s[I_E] = I_e
    x = I_e * (1.0 / p.I_EN)
    Psi = p.Psi_N * (1.0 + p.a_sat) * x / (1.0 + p.a_sat * abs(x))
    s[PSI] = Psi

    # 8. armature circuit (implicit in I_A), air-gap torque
    I_a = I_a * (p.L_A / (p.L_A + dt * p.R_A)) + (U_a - Psi * omega_M) * (dt / (p.L_A + dt * p.R_A))
    s[I_A] = I_a
    M_m = Psi * I_a
    s[M_M] = M_m

    # 9. mechanics, symplectic Euler
    omega_W = s[OMEGA_W]
    omega_SH = s[OMEGA_SH]
    Mb = p.c_B * (s[PHI_M] - p.i_B * s[PHI_W]) + p.d_B * (omega_M - p.i_B * omega_W)
    Mg = p.c_G * (s[PHI_W] - p.i_G * s[PHI_SH]) + p.d_G * (omega_W - p.i_G * omega_SH)
    s[M_B] = Mb
    s[M_G] = Mg
    eps = p.omega_eps
    sr = p.stick_ratio
    wM, MfM = body_velocity_update(omega_M, M_m - Mb, p.J_M, p.M_C_M, sr * p.M_C_M, p.d_M, eps, dt)
    wW, MfW = body_velocity_update(omega_W, p.i_B * Mb - Mg, p.J_W, p.M_C_W, sr * p.M_C_W, p.d_W, eps, dt)
    wS, MfS = body_velocity_update(omega_SH, p.i_G * Mg - M_load, p.J_SH, p.M_C_SH, sr * p.M_C_SH, p.d_SH, eps, dt)
    s[M_F_M] = MfM
    s[M_F_W] = MfW
    s[M_F_SH] = MfS
    s[OMEGA_M] = wM
    s[OMEGA_W] = wW
    s[OMEGA_SH] = wS
    s[PHI_M] += wM * dt
    s[PHI_W] += wW * dt
    s[PHI_SH] += wS * dt


#: The step kernel, callable from Python and from other kernels.
step = kernel(_step_impl)

#: The same step, inlined at numba-IR level into the calling kernel (same numerics, bit
#: for bit). Use it inside fused loops: a normal call of :func:`step` passes about 60
#: arguments (the parameter tuple is flattened) and cannot hoist the parameter-only
#: divisions, which roughly doubles the cost of a step.
step_inline = inline_kernel(_step_impl)


@kernel
def advance(s, buf, p, n, omega_M_set, M_load, dt):  # type: ignore[no-untyped-def]
    """Run ``n`` steps of :func:`step` with held inputs."""
    for _ in range(n):
        step_inline(s, buf, p, omega_M_set, M_load, dt)


def initial_state(params: DcSpindleDriveParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """State at rest with the field pre-excited in steady state, and an empty dead-time buffer.

    Returns:
        ``(state, buffer)``: float64 arrays of length ``len(STATE_NAMES)`` and
        ``round(T_t/dt)``.
    """
    s = np.zeros(N_STATES)
    s[I_E] = params.I_EN
    s[I_E_SET] = params.I_EN
    s[U_E] = params.R_E * params.I_EN
    s[INT_E] = s[U_E] * params.T_nE / params.K_pE
    s[PSI] = params.Psi_N
    buf = np.zeros(dead_time_samples(params.T_t, dt))
    return s, buf


def mechanics_matrices(params: DcSpindleDriveParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearised ``(M, D, K)`` of the motor/shaft/spindle chain, coordinates (phi_M, phi_W, phi_SH)."""
    p = params
    M = np.diag([p.J_M, p.J_W, p.J_SH])
    b = np.array([1.0, -p.i_B, 0.0])
    g = np.array([0.0, 1.0, -p.i_G])
    K = p.c_B * np.outer(b, b) + p.c_G * np.outer(g, g)
    D = p.d_B * np.outer(b, b) + p.d_G * np.outer(g, g) + np.diag([p.d_M, p.d_W, p.d_SH])
    return M, D, K


def max_step(params: DcSpindleDriveParams) -> tuple[float, str]:
    """Largest allowed step and the constraint that sets it (see :func:`check_step`)."""
    p = params
    lam = fastest_rate(*mechanics_matrices(p))
    limits = [
        (MAX_DT_RATE / lam, f"mechanics: dt*lambda_max <= {MAX_DT_RATE} with lambda_max = {lam:.6g} rad/s"),
        (p.T_t / MIN_STEPS_PER_LAG, f"dead time: dt <= T_t/{MIN_STEPS_PER_LAG:g} with T_t = {p.T_t:g} s"),
        (p.L_A / p.R_A / MIN_STEPS_PER_LAG, f"armature: dt <= (L_A/R_A)/{MIN_STEPS_PER_LAG:g}"),
        (p.L_E / p.R_E / MIN_STEPS_PER_LAG, f"field: dt <= (L_E/R_E)/{MIN_STEPS_PER_LAG:g}"),
        (p.T_fw / MIN_STEPS_PER_LAG, f"tacho filter: dt <= T_fw/{MIN_STEPS_PER_LAG:g} with T_fw = {p.T_fw:g} s"),
    ]
    return min(limits, key=lambda x: x[0])


def check_step(params: DcSpindleDriveParams, dt: float, source: str, key: str) -> None:
    """Reject a step that is too coarse for this drive.

    Rule: ``0 < dt <= min(0.5/lambda_max, T_t/10, (L_A/R_A)/10, (L_E/R_E)/10, T_fw/10)``.
    ``lambda_max`` is the fastest rate of the linearised mechanics
    (:func:`mc_sim_drives.stability.fastest_rate`, 1.83e3 rad/s with Table A-2: the 291 Hz
    gearbox mode). The
    symplectic Euler stability limit is 2, and at 0.5 the modal frequency error is about 1 %.
    Each time constant gets at least 10 steps, and so does the dead time (its
    quantisation by ``round(T_t/dt)`` is then at most 5 %). With Table A-2 the dead time
    is the binding limit: dt <= 167 µs.

    Raises:
        ConfigError: naming ``source`` / ``key``, the allowed maximum and the binding rule.
    """
    refuse_coarse_step(dt, max_step(params), "main drive", source, key)


class DcSpindleDrive(DriveModel):
    """Stateful wrapper around the main-drive kernels (for tests, nodes and the engine).

    Args:
        params: validated parameters.
        dt: fixed step in s (checked by :func:`check_step`).
        source: origin of ``dt`` for error messages.
        key: key of ``dt`` for error messages.
    """

    STATE_NAMES = STATE_NAMES
    check_step = staticmethod(check_step)

    def _initial(self) -> None:
        self.state, self.buffer = initial_state(self.params, self.dt)
        self.buffers = {"dead_time_buffer": self.buffer}

    def step(self, omega_M_set: float, M_load: float = 0.0) -> None:
        """One step with motor speed set point ``omega_M_set`` (rad/s) and load ``M_load`` (N·m)."""
        step(self.state, self.buffer, self.p, float(omega_M_set), float(M_load), self.dt)
        self.steps += 1

    def advance(self, n: int, omega_M_set: float, M_load: float = 0.0) -> None:
        """``n`` steps with held inputs (loop inside a kernel)."""
        advance(self.state, self.buffer, self.p, int(n), float(omega_M_set), float(M_load), self.dt)
        self.steps += int(n)

    # main outputs (read-only)
    @property
    def phi_SH(self) -> float:
        """Spindle angle, rad."""
        return float(self.state[PHI_SH])

    @property
    def omega_SH(self) -> float:
        """Spindle speed, rad/s."""
        return float(self.state[OMEGA_SH])

    @property
    def omega_M(self) -> float:
        """Motor speed, rad/s."""
        return float(self.state[OMEGA_M])

    @property
    def omega_W(self) -> float:
        """Intermediate shaft speed, rad/s."""
        return float(self.state[OMEGA_W])

    @property
    def I_A(self) -> float:
        """Armature current, A."""
        return float(self.state[I_A])

    @property
    def I_A_set(self) -> float:
        """Armature current set point, A."""
        return float(self.state[I_A_SET])

    @property
    def I_E(self) -> float:
        """Exciting current, A."""
        return float(self.state[I_E])

    @property
    def U_A(self) -> float:
        """Armature voltage, V."""
        return float(self.state[U_A])

    @property
    def U_E(self) -> float:
        """Field voltage, V."""
        return float(self.state[U_E])

    @property
    def Psi(self) -> float:
        """Flux incl. machine constant, V·s/rad."""
        return float(self.state[PSI])

    @property
    def M_M(self) -> float:
        """Air-gap torque, N·m."""
        return float(self.state[M_M])
