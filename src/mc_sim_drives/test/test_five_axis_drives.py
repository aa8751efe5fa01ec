"""Five-axis machine drives (spec C.5, C.6, C.9, C.11) with the config/machines/five_axis.yaml values:
equilibrium start, following error, reversal steps, compensator, twin-drive symmetry,
step-size convergence and refusal, configuration errors."""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from mc_sim_core.errors import ConfigError
from mc_sim_drives import ballscrew_axis as bx
from mc_sim_drives import direct_drive_axis as dd
from mc_sim_drives import twin_drive_axis as tw
from mc_sim_drives.five_axis_params import AXIS_NAMES, MODELS, axis_model, entry_of, load_five_axis_axes, \
    parse_five_axis_axes
from mc_sim_drives.stability import fastest_rate

AXES_YAML = Path(__file__).resolve().parents[3] / "config" / "machines" / "five_axis.yaml"
DT = 1e-4  # the proposed servo step of spec C.9
TICK = 10  # steps per 1 ms command interval (spec C.4)

#: Coulomb friction and compensator fields, zeroed for the linear servo response.
NONLINEAR = ("f_b", "f_t", "f", "f_b1", "f_b2", "f_t1", "f_t2", "B_c", "B_c1", "B_c2", "tau_fc", "tau_fc1", "tau_fc2")

#: A typical axis speed per axis (C.3 table: X 36 mm/s, Y 30 mm/s, Z 3.2 mm/s, B 2 deg/s, C 34 deg/s).
SPEED = {"x": 0.01, "y": 0.01, "z": 0.002, "b": math.radians(2.0), "c": math.radians(34.0)}


@pytest.fixture(scope="module")
def axes() -> dict[str, Any]:
    return load_five_axis_axes(AXES_YAML)


@pytest.fixture()
def raw() -> dict[str, Any]:
    with open(AXES_YAML, encoding="utf-8") as fh:
        return copy.deepcopy(yaml.safe_load(fh)["axes"])


def linear(p: Any, **changes: float) -> Any:
    """``p`` without Coulomb friction and compensator, then ``changes``."""
    zero = {f: 0.0 for f in NONLINEAR if hasattr(p, f)}
    return dataclasses.replace(p, **{**zero, **changes})


def triangle(p: Any, v: float, T: float, dt: float = DT, q0: float = 0.0) -> tuple[Any, np.ndarray]:
    """Command ``q0 + v t`` for ``T`` s, then back at ``-v`` for ``T`` s (one commanded
    reversal), fed as 1 ms linear holds; the axis starts in the first direction (its
    compensators at +-B_c/2, spec C.6). Returns the model and the axis position after each tick."""
    m = axis_model(p)(p, dt, q0=q0, s0=int(np.sign(v)))
    c = int(round(1e-3 / dt))
    n = int(round(T / 1e-3))
    out = []
    for i in range(n):
        m.advance_ramp(c, q0 + v * i * 1e-3, v)
        out.append(m.position)
    for i in range(n):
        m.advance_ramp(c, q0 + v * (n - i) * 1e-3, -v)
        out.append(m.position)
    return m, np.array(out)


# --------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------


def test_yaml_holds_the_c9_values(axes: dict[str, Any]) -> None:
    assert tuple(axes) == AXIS_NAMES
    x, y, z, b, c = (axes[a] for a in AXIS_NAMES)
    assert [axis_model(axes[a]) for a in AXIS_NAMES] == [bx.BallscrewAxis, tw.TwinDriveAxis, tw.TwinDriveAxis,
                                                         dd.DirectDriveAxis, dd.DirectDriveAxis]
    assert (x.J_m, x.K_a, x.lead, x.M_t, x.f_t, x.c_i) == (3.0e-3, 1.5e8, 0.012, 800.0, 250.0, 2.0e4)
    assert (y.M_t, y.J_t, y.d_t1, y.d_t2, y.f_t1, y.g_axis) == (1200.0, 64.0, 0.35, 0.25, 150.0, 0.0)
    assert (z.M_t, z.J_t, z.d_t1, z.d_t2, z.g_axis) == (500.0, 20.0, 0.25, 0.15, -9.81)
    assert y.lead == z.lead == x.lead  # decision: the Y/Z lead equals X's
    assert (b.J, b.c, b.f, b.M_g, c.J, c.f, c.M_g) == (6.0, 20.0, 15.0, 196.0, 4.0, 8.0, 0.0)
    for p in axes.values():
        assert (p.K_pp, p.f_vc, p.T_i, p.T_bc) == (30.0, 40.0, 0.02, 2e-3)
    assert x.B_c == y.B_c1 == y.B_c2 == z.B_c1 == z.B_c2 == 10e-6
    assert b.B_c == c.B_c == pytest.approx(math.radians(0.003), rel=1e-15)  # 0.003 deg stored in rad
    assert x.b_m == y.b_m1 == z.b_m2 == 0.0
    # K_vp = J_tot * 2 pi 40 Hz (spec C.9), computed from each axis's own inertia
    k = 0.012 / (2 * math.pi)
    w = 2 * math.pi * 40.0
    assert bx.velocity_gain(x) == pytest.approx((3e-3 + 800 * k * k) * w, rel=1e-12) == pytest.approx(1.4874, rel=1e-4)
    assert tw.velocity_gains(y) == pytest.approx(((3e-3 + 600 * k * k) * w,) * 2, rel=1e-12)
    assert tw.velocity_gains(z)[0] == pytest.approx(0.98317, rel=1e-4)
    assert (dd.velocity_gain(b), dd.velocity_gain(c)) == pytest.approx((6 * w, 4 * w), rel=1e-12)


def test_state_names_and_indices_agree() -> None:
    for mod, pos in ((bx, "x_t"), (tw, "q_t"), (dd, "theta")):
        assert len(mod.STATE_NAMES) == len(set(mod.STATE_NAMES)) == mod.N_STATES
        cls = next(e.model for e in MODELS.values() if e.module is mod)
        assert cls.STATE_NAMES == mod.STATE_NAMES and mod.STATE_NAMES[cls.POSITION] == pos


def test_stiffest_modes_from_the_linearised_matrices(axes: dict[str, Any]) -> None:
    """Axial / yaw modes of the mechanics (spec C.9 estimates 400-600 rad/s)."""
    x, y, z = axes["x"], axes["y"], axes["z"]
    k = x.lead / (2 * math.pi)
    m_motor = x.J_m / k**2  # the motor's inertia seen at the table, 822 kg
    assert fastest_rate(*bx.mechanics_matrices(x)) == pytest.approx(
        math.sqrt(x.K_a * (1 / x.M_t + 1 / m_motor)), rel=0.01)  # 608 rad/s: motor against table
    # twin drive, besides two rigid modes: the in-phase axial mode (both motors against the
    # translation) and the anti-phase yaw mode (motors against the yaw inertia seen at the
    # nuts, J_t/d_t2^2); the yaw mode is the fastest on Y, the axial one on Z
    for p, expect in ((y, 689.0), (z, 885.0)):
        M, D, K = tw.mechanics_matrices(p)
        w = np.sqrt(np.clip(np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real), 0.0, None))
        m_eq = p.J_m1 / k**2
        axial = math.sqrt(2 * p.K_a1 * (1 / (2 * m_eq) + 1 / p.M_t))
        yaw = math.sqrt(2 * p.K_a1 * (1 / (2 * m_eq) + p.d_t2**2 / p.J_t))
        assert w[2:] == pytest.approx(sorted([axial, yaw]), rel=1e-9)  # two rigid modes: translation, yaw
        assert fastest_rate(M, D, K) == pytest.approx(expect, rel=0.002)


# --------------------------------------------------------------------------------------
# static equilibrium start
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("axis,q0", [("x", 0.05), ("y", -0.068), ("z", 0.0599), ("b", math.radians(25.0)),
                                     ("c", 1.87)])
@pytest.mark.parametrize("friction", [True, False])
@pytest.mark.parametrize("s0", [0, 1, -1])
def test_static_equilibrium_start(axes: dict[str, Any], axis: str, q0: float, friction: bool, s0: int) -> None:
    """Held command at rest over 1 s, in either start direction (the compensators at their
    levels, the friction held as after a move in that direction): no start transient above
    0.1 um / 0.1 urad, without friction too (nothing is held by stiction then). The axis
    sits at the offset command minus the guides' friction stretch (semi-closed screws) and
    its static deflection, which is Z's gravity sag only."""
    p = axes[axis] if friction else linear(axes[axis])
    m = axis_model(p)(p, DT, q0=q0, s0=s0)
    B_c = p.B_c if hasattr(p, "B_c") else p.B_c1
    sag = 0.5 * p.M_t * abs(p.g_axis) * (1 / p.K_a1 + 1 / p.K_a2) / 2 if axis == "z" else 0.0
    assert m.static_deflection == pytest.approx(-sag, rel=1e-12, abs=0.0)
    stretch = {"x": lambda: p.f_t / p.K_a, "y": lambda: p.f_t1 / p.K_a1, "z": lambda: p.f_t1 / p.K_a1}
    lost = stretch[axis]() if axis in stretch else 0.0
    assert m.position == pytest.approx(q0 + s0 * (B_c / 2 - lost) - sag, rel=1e-12)
    x0 = m.position
    drift = 0.0
    for _ in range(1000):
        m.advance(TICK, q0)
        drift = max(drift, abs(m.position - x0))
    assert drift < 1e-7
    assert abs(m.velocity) < 1e-9
    assert m.finite_check() is None


def test_z_starts_hanging_on_pre_deflected_screws(axes: dict[str, Any]) -> None:
    """Semi-closed loop under gravity: the motors hold the command, each screw carries
    M_t g/2 and the driven part hangs by the screw deflection (no counterbalance)."""
    p = axes["z"]
    q0 = 0.04
    m = tw.TwinDriveAxis(p, DT, q0=q0)
    F = 0.5 * p.M_t * 9.81
    k = p.lead / (2 * math.pi)
    assert m.value("F_a1") == m.value("F_a2") == pytest.approx(F, rel=1e-12)
    assert m.value("theta_m1") * k == pytest.approx(q0, rel=1e-15)
    assert m.value("tau_1") == pytest.approx(k * F, rel=1e-12)
    sag = F / p.K_a1
    assert q0 - m.position == pytest.approx(sag, rel=1e-9)  # 16.35 um
    m.advance(10000, q0)
    assert q0 - m.position == pytest.approx(sag, rel=1e-6)
    assert m.value("tau_1") == pytest.approx(k * F, rel=1e-9)
    # unequal stiffness: equal forces (yaw balance), unequal deflections, a static yaw
    pa = dataclasses.replace(linear(p), K_a2=2 * p.K_a1)
    ma = tw.TwinDriveAxis(pa, DT, q0=q0)
    yaw = (F / pa.K_a1 - F / pa.K_a2) / (2 * pa.d_t2)
    assert ma.value("psi") == pytest.approx(yaw, rel=1e-9)
    x0 = ma.position
    ma.advance(10000, q0)
    assert abs(ma.position - x0) < 1e-7 and ma.value("psi") == pytest.approx(yaw, rel=1e-5)


@pytest.mark.parametrize("M_g", [196.0, -196.0])
def test_b_gravity_either_sign_starts_at_rest(axes: dict[str, Any], M_g: float) -> None:
    """B with a restoring (> 0) or overturning (< 0) gravity torque: the pre-charged PI
    holds q0 exactly; without the pre-charge the axis would sag noticeably."""
    p = linear(axes["b"], M_g=M_g)
    q0 = math.radians(20.0)
    m = dd.DirectDriveAxis(p, DT, q0=q0)
    assert m.value("tau") == pytest.approx(M_g * math.sin(q0), rel=1e-12)
    m.advance(10000, q0)
    assert abs(m.position - q0) < 1e-7
    assert m.value("tau") == pytest.approx(M_g * math.sin(q0), rel=1e-9)
    bare = dd.DirectDriveAxis(p, DT, q0=q0)
    bare.state[dd.INT_E] = 0.0
    bare.state[dd.TAU] = 0.0
    peak = 0.0
    for _ in range(100):
        bare.advance(TICK, q0)
        peak = max(peak, abs(bare.position - q0))
    assert peak > 1e-6  # the pre-charge is what keeps the start free of a transient
    assert math.copysign(1.0, q0 - bare.position) == math.copysign(1.0, M_g)  # sags along the torque
    # overturning gravity is still held against a ramp (the servo stiffness K_vp K_pp >> |M_g|)
    m.advance_ramp(5000, q0, SPEED["b"])
    assert m.velocity == pytest.approx(SPEED["b"], rel=1e-3)


# --------------------------------------------------------------------------------------
# linear servo response
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("axis", AXIS_NAMES)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ramp_following_error_is_v_over_Kpp(axes: dict[str, Any], axis: str, sign: float) -> None:
    """Spec C.11.6: without friction and compensator the steady following error is v/K_pp
    (the semi-closed loop adds the viscous spring deflection, nm; the ramp the one-sample
    offset v dt)."""
    p = linear(axes[axis], **({"M_g": 0.0} if axis == "b" else {}))  # M_g sin(theta): not linear
    v = sign * SPEED[axis]
    m = axis_model(p)(p, DT)
    sag = -m.position  # Z: the gravity deflection at the start
    m.advance_ramp(15000, 0.0, v)
    err = v * m.t - (m.position + sag)
    assert err == pytest.approx(v / p.K_pp, rel=0.01)
    if axis == "x":
        deflection = p.c_t * v / p.K_a  # viscous guide force carried by the screw, 0.1 um
    elif axis in ("y", "z"):
        deflection = (p.c_t1 + p.c_t2) * v / (p.K_a1 + p.K_a2)
    else:
        deflection = 0.0  # table encoder
    assert err == pytest.approx(v / p.K_pp - v * DT + deflection, rel=1e-6)
    assert m.velocity == pytest.approx(v, rel=1e-6)
    sig = m.signals(axis)
    assert sig[f"{axis}.following_error"] == pytest.approx(v * m.t - m.position, rel=1e-12)
    assert sig[f"{axis}.comp_offset"] == 0.0


# --------------------------------------------------------------------------------------
# reversal steps (spec C.6, C.11.7)
# --------------------------------------------------------------------------------------


def reversal_step(p: Any, v: float, T: float = 0.6) -> tuple[float, np.ndarray]:
    """Steady table-side step at the commanded reversal: the difference to the linear
    response (no Coulomb friction, no compensator, no mechanical backlash) after minus
    before the reversal."""
    _, r = triangle(p, v, T)
    _, r_lin = triangle(linear(p, **{f: 0.0 for f in ("b_m", "b_m1", "b_m2") if hasattr(p, f)}), v, T)
    d = r - r_lin
    n = len(d) // 2
    assert abs(d[-1] - d[-20]) < 1e-9  # settled
    return d[-1] - d[n - 1], d[n - 1:] - d[n - 1]


def test_reversal_step_is_Bc_minus_friction_lost_motion(axes: dict[str, Any]) -> None:
    """X: reversing + to -, the table jumps by B_c - b_m - 2 f_t/K_a along the new direction."""
    p = axes["x"]
    lost = 2 * p.f_t / p.K_a  # 3.33 um semi-closed-loop friction lost motion
    step, _ = reversal_step(p, SPEED["x"])
    assert step == pytest.approx(-(p.B_c - p.b_m - lost), rel=0.01)  # -6.67 um
    # "original setting, no large error": B_c = b_m + 2 f_t/K_a leaves no step
    step, tr = reversal_step(dataclasses.replace(p, B_c=lost), SPEED["x"])
    assert abs(step) < 0.01e-6
    # at this abrupt reversal (10 mm/s to -10 mm/s in one tick) the matched friction
    # feed-forward of the C.9 machine file halves the transient of the Coulomb torque swing
    # against the speed loop (the path's smooth reversals: test/test_five_axis.py)
    _, tr_off = reversal_step(dataclasses.replace(p, B_c=lost, tau_fc=0.0), SPEED["x"])
    print(f"abrupt X reversal, matched B_c: transient {np.max(np.abs(tr)) * 1e6:.2f} um with the feed-forward, "
          f"{np.max(np.abs(tr_off)) * 1e6:.2f} um without")
    assert np.max(np.abs(tr)) < 0.5 * np.max(np.abs(tr_off))
    # mechanical backlash: a dead zone of b_m in the screw-nut spring
    pb = dataclasses.replace(p, b_m=4e-6)
    step, _ = reversal_step(pb, SPEED["x"])
    assert step == pytest.approx(-(pb.B_c - pb.b_m - lost), rel=0.01)  # -2.67 um
    step, _ = reversal_step(dataclasses.replace(pb, B_c=pb.b_m + lost), SPEED["x"])
    assert abs(step) < 0.01e-6


@pytest.mark.parametrize("axis", ["y", "z"])
def test_twin_drive_reversal_step(axes: dict[str, Any], axis: str) -> None:
    """Each screw carries one guide's friction: step B_c - 2 f_tj/K_aj (Z: under gravity)."""
    p = axes[axis]
    step, _ = reversal_step(p, SPEED[axis])
    assert step == pytest.approx(-(p.B_c1 - 2 * p.f_t1 / p.K_a1), rel=0.01)  # -8 um


@pytest.mark.parametrize("axis", ["b", "c"])
def test_rotary_reversal_step_is_Bc(axes: dict[str, Any], axis: str) -> None:
    """Table-encoder feedback: friction leaves no steady lost motion, the step is B_c."""
    p = axes[axis]
    step, _ = reversal_step(p, SPEED[axis])
    assert step == pytest.approx(-p.B_c, rel=0.01)


# --------------------------------------------------------------------------------------
# compensator
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("first", [1.0, -1.0])
def test_compensator_pure_step_and_direction_memory(axes: dict[str, Any], first: float) -> None:
    """Spec C.6 (revised start state), T_bc = 0: an axis started in its first direction has
    the offset +-B_c/2 in place at rest and sits on the offset command (no step at the
    first motion); a stop keeps the direction; each reversal is a pure step of B_c, in one
    step, when the NC's motion model reverses (ln 2 / K_pp after an abrupt commanded
    reversal). An axis whose first direction is not known (s0 = 0) has no offset until it
    first moves, then half a step."""
    p = linear(axes["x"], B_c=10e-6, T_bc=0.0)
    m = bx.BallscrewAxis(p, DT, q0=0.0, s0=first)
    assert m.value("s_dir") == first
    assert m.signals("x")["x.comp_offset"] == pytest.approx(first * p.B_c / 2, rel=1e-12)
    assert m.position == pytest.approx(first * p.B_c / 2, rel=1e-12)  # equilibrium at the offset command
    m.advance(500, 0.0)
    assert m.position == pytest.approx(first * p.B_c / 2, rel=1e-9) and abs(m.velocity) < 1e-12
    v = first * SPEED["x"]
    m.advance_ramp(3000, 0.0, v)
    assert m.signals("x")["x.comp_offset"] == pytest.approx(first * p.B_c / 2, rel=1e-12)
    m.advance(100, v * 0.3)  # a stop (zero velocity) keeps the direction
    assert m.value("s_dir") == first and m.signals("x")["x.comp_offset"] == pytest.approx(first * p.B_c / 2)
    m.advance_ramp(3000, v * 0.3, v)  # moving on: the motion model is at +v again
    # an abrupt commanded reversal: the motion model v_m = v (2 exp(-K_pp t) - 1) reverses
    # after ln(2) / K_pp, and there the offset steps by B_c, in one step
    q_rev = v * 0.3 + v * 0.3
    k_switch = math.log(2.0) / p.K_pp / DT
    m.advance_ramp(int(k_switch) - 1, q_rev, -v)
    assert m.signals("x")["x.comp_offset"] == pytest.approx(first * p.B_c / 2, rel=1e-12)
    m.advance_ramp(2, q_rev - v * (int(k_switch) - 1) * DT, -v)
    assert m.signals("x")["x.comp_offset"] == pytest.approx(-first * p.B_c / 2, rel=1e-12)
    m.advance_ramp(5000, q_rev - v * (int(k_switch) + 1) * DT, -v)
    # the table follows the stepped command: settled it is B_c/2 further along the new
    # direction than the ramp alone (following error -v/K_pp + v dt, and the screw's
    # deflection under the guides' viscous force c_t v / K_a) puts it
    q_ref = q_rev - v * (int(k_switch) + 5001) * DT
    ramp_alone = q_ref + v / p.K_pp - v * DT + p.c_t * v / p.K_a
    assert m.position - ramp_alone == pytest.approx(-first * p.B_c / 2, rel=1e-3)
    unknown = bx.BallscrewAxis(p, DT)
    unknown.advance(500, 0.0)
    assert unknown.value("s_dir") == 0.0 and unknown.signals("x")["x.comp_offset"] == 0.0
    unknown.advance_ramp(1, 0.0, v)
    assert unknown.signals("x")["x.comp_offset"] == pytest.approx(first * p.B_c / 2, rel=1e-12)


@pytest.mark.parametrize("axis", ["x", "y", "b"])
def test_friction_feed_forward_carries_the_coulomb_friction(axes: dict[str, Any], axis: str) -> None:
    """Spec C.6 (revised): in steady motion the matched feed-forward tau_fc = f_b + k f_t
    (per twin motor; f on B) carries the Coulomb friction, so the speed PI's integrator holds
    only the viscous part; it switches with the speed command's sign at the reversal,
    filtered by T_bc, and starts at the first direction's level, the motor torque at rest
    being the friction it holds (as after a move in that direction)."""
    p = dataclasses.replace(axes[axis], **({"M_g": 0.0} if axis == "b" else {}))
    fc = p.tau_fc if hasattr(p, "tau_fc") else p.tau_fc1
    name = "tau_ff" if hasattr(p, "tau_fc") else "tau_ff1"
    integ = "int_e" if hasattr(p, "tau_fc") else "int_e1"
    m = axis_model(p)(p, DT, q0=0.0, s0=1)
    assert m.value(name) == fc
    tau0 = m.value("tau") if hasattr(p, "tau_fc") else m.value("tau_1")
    assert tau0 == pytest.approx(fc, rel=1e-12)  # matched: the held friction is the feed-forward
    v = SPEED[axis]
    m.advance_ramp(20000, 0.0, v)
    K_vp = entry_of(p).module.velocity_gain(p) if hasattr(p, "tau_fc") else tw.velocity_gains(p)[0]
    pi_part = m.value(integ) * K_vp / p.T_i
    if axis == "x":
        viscous = p.c_b * v / bx.lead_ratio(p) + bx.lead_ratio(p) * p.c_t * v
    elif axis == "y":
        viscous = p.c_b1 * v / tw.lead_ratio(p) + tw.lead_ratio(p) * p.c_t1 * v
    else:
        viscous = p.c * v
    assert m.value(name) == pytest.approx(fc, rel=1e-12)
    assert pi_part == pytest.approx(viscous, rel=0.02)  # Coulomb carried by the feed-forward
    m.advance_ramp(1, v * 2.0, -v)
    assert m.value(name) == fc  # the speed command still points the old way
    m.advance_ramp(3000, v * 2.0 - v * DT, -v)
    assert m.value(name) == pytest.approx(-fc, rel=1e-9)


@pytest.mark.parametrize("axis", AXIS_NAMES)
def test_compensator_step_switches_with_the_motion_and_is_taken_up_at_the_speed_loop(axes: dict[str, Any],
                                                                                     axis: str) -> None:
    """The table-side step of a compensator step (the machine's T_bc = 2 ms) at an abrupt
    reversal comes when the motion model reverses (ln 2 / K_pp = 23 ms after the command)
    and is taken up by the backlash acceleration within 2 / omega_vc (8 ms) of it; the
    speed PI's integrator, charged during the acceleration pulse, overshoots it by 17-23 %
    before it settles on B_c (linear axis otherwise; C at B's 2 deg/s, since at 34 deg/s
    the abrupt reversal's zero-crossing rule of the velocity update, see
    mc_sim_drives.friction, is no longer negligible against a 52 urad step)."""
    p = axes[axis]
    B_c = p.B_c if hasattr(p, "B_c") else p.B_c1
    on = {"B_c": B_c} if hasattr(p, "B_c") else {"B_c1": B_c, "B_c2": B_c}
    v = SPEED["b"] if axis == "c" else SPEED[axis]
    _, r = triangle(linear(p, **on), v, 0.3)
    _, r_lin = triangle(linear(p), v, 0.3)
    d = r - r_lin
    n = len(d) // 2
    x = -(d[n - 1:] - d[n - 1]) / B_c  # normalised step response, one sample per ms from the reversal
    t63 = np.argmax(x >= 1.0 - math.exp(-1.0)) * 1e-3
    assert 0.0 < t63 - math.log(2.0) / p.K_pp < 2.0 / (2 * math.pi * p.f_vc), t63
    assert 1.15 < x.max() < 1.25 and x[-1] == pytest.approx(1.0, abs=1e-3), x.max()


def test_compensator_filter(axes: dict[str, Any]) -> None:
    """T_bc = 2 ms: first-order approach of the B_c step (implicit Euler), from the step at
    which the motion model reverses."""
    p = linear(axes["x"], B_c=10e-6)
    m = bx.BallscrewAxis(p, DT, s0=1)
    m.advance_ramp(1000, 0.0, 0.01)
    assert m.signals("x")["x.comp_offset"] == pytest.approx(p.B_c / 2, rel=1e-12)
    q = 0.01 * 0.1
    vm0 = m.value("v_m")  # the motion model after 0.1 s from rest: 0.95 v
    k = 0
    while m.value("s_dir") > 0:
        m.advance_ramp(1, q - 0.01 * k * DT, -0.01)
        k += 1
    # v_m = -v + (vm0 + v) exp(-K_pp t) crosses zero at ln(1 + vm0 / v) / K_pp
    assert abs(k - math.log(1.0 + vm0 / 0.01) / (p.K_pp * DT)) <= 2.0, k
    a = DT / (p.T_bc + DT)
    assert m.signals("x")["x.comp_offset"] == pytest.approx(p.B_c / 2 - p.B_c * a, rel=1e-9)
    m.advance_ramp(19, q - 0.01 * k * DT, -0.01)  # t = T_bc after the switch
    assert m.signals("x")["x.comp_offset"] == pytest.approx(p.B_c / 2 - p.B_c * (1 - (1 - a) ** 20), rel=1e-9)
    assert (p.B_c / 2 - m.signals("x")["x.comp_offset"]) / p.B_c == pytest.approx(1 - math.exp(-1), abs=0.01)


# --------------------------------------------------------------------------------------
# twin drive
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("axis", ["y", "z"])
def test_twin_drive_symmetric_stays_without_yaw(axes: dict[str, Any], axis: str) -> None:
    """Symmetric parameters (the C.9 values), friction, compensator, gravity and a reversal:
    the yaw stays 0 and both motors are identical."""
    m, _ = triangle(axes[axis], SPEED[axis], 0.3, q0=0.02)
    s = m.state
    assert s[tw.PSI] == 0.0 and s[tw.OMEGA_PSI] == 0.0
    for a, b in ((tw.THETA_M1, tw.THETA_M2), (tw.OMEGA_M1, tw.OMEGA_M2), (tw.TAU_1, tw.TAU_2),
                 (tw.F_A1, tw.F_A2), (tw.DELTA_BC1, tw.DELTA_BC2)):
        assert s[a] == s[b]


def test_twin_drive_unequal_compensators_yaw_the_part(axes: dict[str, Any]) -> None:
    """Only motor 2 compensates: after the reversal nut 2 is B_c2/2 further along the new
    direction than nut 1 (before it, B_c2/2 along the old one), so the driven part yaws
    by about -B_c2 / (4 d_t2)."""
    p = linear(axes["y"], B_c2=10e-6)
    m, _ = triangle(p, SPEED["y"], 0.6)
    assert m.value("psi") == pytest.approx(-p.B_c2 / (4 * p.d_t2), rel=0.01)
    assert m.signals("y")["y.comp_offset_2"] == pytest.approx(-p.B_c2 / 2, rel=1e-9)


# --------------------------------------------------------------------------------------
# numerics
# --------------------------------------------------------------------------------------


def _ramp_response(p: Any, dt: float, v: float) -> np.ndarray:
    _, r = triangle(p, v, 0.15, dt=dt)
    return r


@pytest.mark.parametrize("axis", ["x", "z", "b"])
@pytest.mark.parametrize("friction", [False, True])
def test_halving_dt_converges_first_order(axes: dict[str, Any], axis: str, friction: bool) -> None:
    """Ramp + reversal response at dt = 0.1, 0.05, 0.025, 0.0125 ms: the change from halving
    dt shrinks first order, over two halvings to a quarter within 10 % (one halving alone
    is irregular where discrete events, the compensators' switch and a stick, move by a
    step: Z with friction 0.81 then 0.30), and at 0.1 ms it is below one set-point sample
    ``v dt`` (1 um on X at 10 mm/s; most of it is the set-point sampling offset v dt/2)."""
    p = axes[axis] if friction else linear(axes[axis])
    v = SPEED[axis]
    r1, r2, r3, r4 = (_ramp_response(p, dt, v) for dt in (1e-4, 5e-5, 2.5e-5, 1.25e-5))
    e1, e2, e3 = (np.max(np.abs(a - b)) for a, b in ((r1, r2), (r2, r3), (r3, r4)))
    assert e1 < v * DT
    assert e2 < e1 and e3 < e2 and 0.225 < e3 / e1 < 0.275, (e1, e2, e3)


def test_check_step_refuses_a_too_coarse_step(axes: dict[str, Any]) -> None:
    for a in AXIS_NAMES:
        p = axes[a]
        entry_of(p).module.check_step(p, DT, "run.yaml", "dt")
        dt_max, why = entry_of(p).module.max_step(p)
        assert dt_max == pytest.approx(2e-4) and why.startswith("compensator filter: dt <= T_bc/10")
    with pytest.raises(ConfigError, match=r"run\.yaml: dt: step 0\.0003 s is too coarse for the X ball-screw axis: "
                                          r"allowed \(0, 0\.0002\] s \(compensator filter"):
        bx.BallscrewAxis(axes["x"], 3e-4, "run.yaml", "dt")
    # without the filter the mechanics + servo rate binds: 0.5 / 875 rad/s on Z
    pz = dataclasses.replace(axes["z"], T_bc=0.0)
    with pytest.raises(ConfigError, match=r"dt: step 0\.001 s is too coarse for the twin-drive axis: allowed "
                                          r"\(0, 0\.000571\d\] s \(mechanics \+ servo: dt\*lambda_max <= 0\.5 with "
                                          r"lambda_max = 875\.\d+ rad/s\)"):
        tw.TwinDriveAxis(pz, 1e-3, "run.yaml", "dt")
    pb = dataclasses.replace(axes["b"], T_bc=0.0)
    assert dd.max_step(pb) == (pytest.approx(2e-3), "speed PI: dt <= T_i/10 with T_i = 0.02 s")
    pb = dataclasses.replace(pb, T_i=1.0)  # then the closed loop's fast pole, 220 rad/s
    assert dd.max_step(pb)[0] == pytest.approx(0.5 / 220.3, rel=1e-3)
    with pytest.raises(ConfigError, match="finite number > 0"):
        dd.check_step(pb, -1e-4, "run.yaml", "dt")
    with pytest.raises(ConfigError, match=r"q0: start position must be a finite number"):
        dd.DirectDriveAxis(pb, DT, q0=math.nan)


@pytest.mark.parametrize("mod", [bx, tw, dd])
def test_step_kernel_and_ramp_kernel_are_bit_identical(axes: dict[str, Any], mod: Any) -> None:
    p = next(axes[a] for a in AXIS_NAMES if entry_of(axes[a]).module is mod)
    cls = entry_of(p).model
    a, b = cls(p, DT, q0=0.01), cls(p, DT, q0=0.01)
    for k in range(3000):
        mod.step(a.state, a.p, 0.01 + 0.02 * ((k + 1) * DT), 0.02, 5.0, DT)
    b.advance_ramp(3000, 0.01, 0.02, 5.0)
    assert np.array_equal(a.state, b.state)


def test_torque_limit_with_anti_windup(axes: dict[str, Any]) -> None:
    p = linear(axes["c"], tau_max=50.0)
    m = dd.DirectDriveAxis(p, DT)
    peak = 0.0
    for _ in range(300):
        m.advance(TICK, 0.1)  # 0.1 rad step: saturates the torque
        peak = max(peak, abs(m.value("tau")))
    assert peak == 50.0
    m.advance(10000, 0.1)
    assert m.position == pytest.approx(0.1, abs=1e-7)
    assert m.finite_check() is None


def test_axis_signals_names_and_units(axes: dict[str, Any]) -> None:
    common = {"command", "command_velocity", "position", "velocity", "following_error", "comp_offset"}
    for a in AXIS_NAMES:
        p = axes[a]
        m, _ = triangle(p, SPEED[a], 0.1)
        sig = m.signals(a)
        names = {k.split(".", 1)[1] for k in sig}
        assert common <= names and all(k.startswith(f"{a}.") for k in sig)
        assert sig[f"{a}.position"] == m.position and sig[f"{a}.velocity"] == m.velocity
        assert sig[f"{a}.command_velocity"] == -SPEED[a]
        # the compensator offset at the table after the reversal: -B_c/2 filtered (T_bc << 50 ms)
        B_c = getattr(p, "B_c", None) or p.B_c1
        assert sig[f"{a}.comp_offset"] == pytest.approx(-B_c / 2, rel=1e-9)
        if a in ("y", "z"):
            assert {"theta_m1", "theta_m2", "tau_1", "tau_2", "F_a1", "F_a2", "yaw", "servo_error_2"} <= names
            assert sig[f"{a}.tau_1"] == m.value("tau_1")
        else:
            assert {"theta_m", "omega_m", "tau", "servo_error"} <= names
            assert sig[f"{a}.tau"] == m.value("tau")
        assert all(isinstance(v, float) and math.isfinite(v) for v in sig.values())


def test_one_second_of_five_axes_stays_finite(axes: dict[str, Any]) -> None:
    """One simulated second of the five axes at their C.3 speeds, in one compiled ramp
    call per axis (not timed)."""
    models = [axis_model(axes[a])(axes[a], DT) for a in AXIS_NAMES]
    for mdl, a in zip(models, AXIS_NAMES):
        mdl.advance_ramp(10000, 0.0, SPEED[a])
        assert mdl.finite_check() is None and mdl.t == pytest.approx(1.0)


# --------------------------------------------------------------------------------------
# configuration errors
# --------------------------------------------------------------------------------------


def _write(tmp_path: Path, data: Any) -> Path:
    f = tmp_path / "axes.yaml"
    f.write_text(yaml.safe_dump({"axes": data}), encoding="utf-8")
    return f


@pytest.mark.parametrize("edit,match", [
    (lambda d: d["x"].update(M_t=-800.0), r"axes\.yaml: axes\.x\.M_t: -800\.0 is outside the allowed range \(0, 100000\] kg"),
    (lambda d: d["b"].update(B_c=-1e-5), r"axes\.yaml: axes\.b\.B_c: -1e-05 is outside the allowed range \[0, 0\.1\] rad"),
    (lambda d: d["z"].update(T_bc=-0.002), r"z\.T_bc: -0\.002 is outside the allowed range \[0, 10\] s"),
    (lambda d: d["y"].update(stick_ratio=0.5), r"y\.stick_ratio: 0\.5 is outside the allowed range \[1, 10\]"),
    (lambda d: d["y"].update(K_a3=1e8), r"y\.K_a3: unknown key; allowed keys here: .*K_a1, K_a2"),
    (lambda d: d["c"].pop("f_vc"), r"c\.f_vc: missing required key \(velocity loop crossover"),
    (lambda d: d["x"].update(model="pmsm"), r"x\.model: unknown axis model 'pmsm'; allowed: ballscrew_2dof, "),
    (lambda d: d["x"].pop("model"), r"x\.model: missing required key"),
    (lambda d: d["y"].update(model=["twin_drive_4dof"]), r"y\.model: unknown axis model \['twin_drive_4dof'\]"),
    (lambda d: d.pop("c"), r"axes\.yaml: axes\.c: missing axis"),
    (lambda d: d.update(a={}), r"axes\.yaml: axes\.a: unknown axis; allowed axes: x, y, z, b, c"),
    (lambda d: d.update(b=[1, 2]), r"axes\.yaml: axes\.b: expected a mapping, got a list"),
    (lambda d: d["x"].update(K_pp="30"), r"x\.K_pp: expected a number in \(0, 1e\+06\] 1/s"),
])
def test_bad_yaml_values_are_refused(tmp_path: Path, raw: dict[str, Any], edit: Any, match: str) -> None:
    edit(raw)
    with pytest.raises(ConfigError, match=match):
        load_five_axis_axes(_write(tmp_path, raw))


def test_bad_files_are_refused(tmp_path: Path, raw: dict[str, Any]) -> None:
    with pytest.raises(ConfigError, match=r"missing\.yaml: cannot read file"):
        load_five_axis_axes(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match=r"axes\.yaml: axes: expected a mapping, got a list"):
        parse_five_axis_axes([raw], "axes.yaml")
    assert load_five_axis_axes(_write(tmp_path, raw)) == load_five_axis_axes(AXES_YAML)
