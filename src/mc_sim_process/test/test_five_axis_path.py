"""Five-axis geometry of paper C (spec C.2-C.4, C.7): kinematics, command generation, ball bar.

Checks of spec C.11.1 (ideal axes), C.11.2 and the axis table of C.3, the ramp and the
linear hold of C.4, the Z-error signature of C.7 / C.11.5, and the configuration errors.
Every tolerance is stated where it is used. Parameters: config/five_axis/cone_frustum.yaml.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from mc_sim_core.errors import ConfigError
from mc_sim_core.steps import step_index
from mc_sim_process import five_axis_path as fa

CONFIG = Path(__file__).resolve().parents[3] / "config"
CONE_YAML = CONFIG / "five_axis" / "cone_frustum.yaml"
MM = 1e-3
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def p() -> fa.FiveAxisParams:
    return fa.load_cone_frustum(CONE_YAML)


@pytest.fixture(scope="module")
def one_rev(p):
    """Path angles of one CW revolution from theta_0, 0.01 deg apart, and their IK."""
    theta = p.theta_0 - np.linspace(0.0, 2.0 * math.pi, 36001)
    return theta, fa.axis_commands(p, theta)


def test_config_holds_the_spec_values(p):
    """The YAML carries the C.2 / C.4 values (a changed default would silently move every
    other check of this file)."""
    assert (p.beta_deg, p.alpha_deg, p.R_TCP, p.d_y, p.d_z, p.R_t, p.z) == (15.0, 10.0, 0.05, 0.06, 0.06, 0.005, 2)
    assert (p.n_rpm, p.F, p.a_p, p.theta_0_deg, p.T_ramp, p.direction) == (7000.0, 0.01, 0.002, 107.0, 0.2, "CW")
    assert (p.n_rev, p.T_ipo, p.dt_servo, p.steps_per_tick) == (1.1, 0.001, 0.0001, 10)
    assert p.f_z == pytest.approx(0.04286 * MM, rel=1e-4)  # spec C.2 [I]


# --------------------------------------------------------------------------------------
# C.11.1: ideal axes
# --------------------------------------------------------------------------------------
def test_ideal_axes_give_the_tcp_circle_and_the_generatrix_tool_axis(p, one_rev):
    """IK fed straight into the FK: TCP on the 50.000 mm circle in z_W = 0, tool axis at
    beta to z_W and tangent to the cone generatrix; errors < 1e-9 mm and < 1e-12 rad."""
    theta, q = one_rev
    P_W, t_W = fa.forward_kinematics(p, *q)
    radius = np.hypot(P_W[:, 0], P_W[:, 1])
    assert np.max(np.abs(radius - 50.0 * MM)) < 1e-9 * MM
    assert np.max(np.abs(P_W[:, 2])) < 1e-9 * MM
    assert np.max(np.abs(np.unwrap(np.arctan2(P_W[:, 1], P_W[:, 0])) - theta)) < 1e-12
    tilt = np.arctan2(np.hypot(t_W[:, 0], t_W[:, 1]), t_W[:, 2])
    assert np.max(np.abs(tilt - 15.0 * DEG)) < 1e-12
    # tangent to the generatrix: in the meridian plane of the TCP (no e_theta part),
    # leaning towards the axis (negative e_r part), i.e. equal to the nominal t_W
    e_r = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    e_t = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    assert np.max(np.abs(np.sum(t_W[:, :2] * e_t, axis=1))) < 1e-12
    assert np.max(np.abs(np.sum(t_W[:, :2] * e_r, axis=1) + math.sin(15.0 * DEG))) < 1e-12
    # spec C.3 check: R_y(b) R_z(c) t_T = e_z
    t_T = fa.tool_axis_in_table(p, fa.tcp_path_w(p, theta).t_W)
    ez = fa.tool_axis_in_machine(q.b, q.c, t_T)
    assert np.max(np.abs(ez - [0.0, 0.0, 1.0])) < 1e-12


def test_fk_inverts_the_ik_for_arbitrary_poses(p):
    """FK(IK(pose)) = pose for random TCPs and tool axes with b in (0, 40 deg): < 1e-15 m
    scale (1e-12 mm) and 1e-12 rad; the FK is not tied to the cone path."""
    rng = np.random.default_rng(7)
    n = 2000
    P = rng.uniform(-0.1, 0.1, (n, 3))
    tilt, az = rng.uniform(1.0 * DEG, 30.0 * DEG, n), rng.uniform(-math.pi, math.pi, n)
    t = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], axis=-1)
    q = fa.inverse_kinematics(p, fa.Pose(P, t))
    assert np.all(q.b >= 0.0)
    P2, t2 = fa.forward_kinematics(p, *q)
    assert np.max(np.abs(P2 - P)) < 1e-12 * MM
    assert np.max(np.abs(t2 - t)) < 1e-12


def test_ik_refuses_a_b_outside_the_machine_range(p):
    narrow = dataclasses.replace(p, B_max_deg=20.0)  # bypasses check(): the IK still refuses
    with pytest.raises(fa.AxisRangeError, match=r"b in \[5\.0000, 25\.0000\] deg.*\[-120, 20\] deg"):
        fa.axis_commands(narrow, np.linspace(0.0, 2.0 * math.pi, 361))


def test_nc_sign_convention_is_applied_at_one_interface(p, one_rev):
    """B' = -b (ISO 841) at to_nc / from_nc only; every other array is the physical b."""
    _, q = one_rev
    assert np.array_equal(fa.to_nc(q.b), -q.b) and np.array_equal(fa.from_nc(fa.to_nc(q.b)), q.b)
    assert fa.to_nc(0.25) == -0.25 and fa.from_nc(-0.25) == 0.25
    assert np.all(q.b > 0.0)  # the IK branch b >= 0, physical sign


# --------------------------------------------------------------------------------------
# C.11.2 and the axis table of C.3
# --------------------------------------------------------------------------------------
#: spec C.3 table: span (mm or deg), max speed (mm/s or deg/s), reversals (deg, mod 360)
TABLE = {
    "X": ((-12.1, 107.7), 36.0, (69.0, 318.0)),
    "Y": ((-68.2, 68.2), 30.0, (134.0, 350.0)),
    "Z": ((28.4, 59.9), 3.2, (100.0, 280.0)),
    "b": ((5.0, 25.0), 2.0, (0.0, 180.0)),
}


def test_b_stays_in_beta_pm_alpha_and_c_is_monotonic(p, one_rev):
    """B within [beta - alpha, beta + alpha] = [5, 25] deg and reaching both ends (the
    0.01 deg grid hits theta = 0 and 180 deg up to 1e-9 deg); C monotonic, 360 deg per
    revolution."""
    _, q = one_rev
    b_deg = np.degrees(q.b)
    assert b_deg.min() >= 5.0 - 1e-9 and b_deg.max() <= 25.0 + 1e-9
    assert b_deg.min() == pytest.approx(5.0, abs=1e-6) and b_deg.max() == pytest.approx(25.0, abs=1e-6)
    dc = np.diff(q.c)
    assert np.all(dc > 0.0)  # CW path: c increases, never reverses
    assert q.c[-1] - q.c[0] == pytest.approx(2.0 * math.pi, abs=1e-12)


@pytest.mark.parametrize("axis", sorted(TABLE))
def test_axes_reverse_twice_per_revolution_at_the_table_angles(p, one_rev, axis):
    """X, Y, Z, B each reverse exactly twice per revolution, at the theta of the C.3 table.

    Tolerance 0.5 deg: the table gives whole degrees (computed: X 68.59/317.94, Y
    133.99/349.99, Z 99.85/279.85, B 0/180), and the 0.01 deg grid with the
    interpolated zero crossing adds < 0.01 deg."""
    theta, q = one_rev
    rev = np.degrees(fa.reversal_angles(theta, getattr(q, axis))) % 360.0
    assert len(rev) == 2, rev
    want = TABLE[axis][2]
    got = sorted(rev, key=lambda a: min(abs(a - w) % 360.0 for w in want))
    for w in want:
        assert min(abs((g - w + 180.0) % 360.0 - 180.0) for g in got) < 0.5, (axis, rev)


@pytest.mark.parametrize("axis", sorted(TABLE))
def test_axis_spans_and_max_speeds_match_the_table(p, axis):
    """Spans and max speeds of the C.3 table, from the generated commands (the secant
    velocities of the linear hold) over one revolution after the ramp. Tolerances: half a
    unit of the table's last digit (0.05 mm, 0.05 deg; 0.5 mm/s for 36 and 30, 0.05 mm/s
    for 3.2, 0.05 deg/s for 2.0); computed max speeds 36.25, 29.63, 3.152 mm/s, 1.990 deg/s."""
    seg = fa.linear_hold(p)
    win = (seg.t >= p.t_eval) & (seg.t < p.t_eval + p.period)
    col = fa.JOINTS.index(axis.lower())
    scale = 1.0 / MM if axis != "b" else 1.0 / DEG
    pos, vel = seg.position[win, col] * scale, np.abs(seg.velocity[win, col]) * scale
    (lo, hi), vmax, _ = TABLE[axis]
    assert pos.min() == pytest.approx(lo, abs=0.05) and pos.max() == pytest.approx(hi, abs=0.05)
    digit = 1.0 if vmax >= 10 else 0.1
    assert vel.max() == pytest.approx(vmax, abs=0.5 * digit)


def test_c_speed_and_the_period(p):
    """C: 34 deg/s (tolerance 0.5 deg/s, computed 34.03); one revolution in 2 pi R / F
    = 31.4 s: theta advances by exactly -2 pi in p.period after the ramp."""
    seg = fa.linear_hold(p)
    win = (seg.t >= p.t_eval) & (seg.t < p.t_eval + p.period)
    assert np.degrees(np.abs(seg.velocity[win, 4]).max()) == pytest.approx(34.0, abs=0.5)
    assert np.all(seg.velocity[win, 4] > 0.0)
    assert round(p.period, 1) == 31.4
    t0 = p.t_eval
    d_theta = fa.path_angle(p, [t0 + p.period])[0] - fa.path_angle(p, [t0])[0]
    assert d_theta == pytest.approx(-2.0 * math.pi, abs=1e-12)


# --------------------------------------------------------------------------------------
# C.4: command generation
# --------------------------------------------------------------------------------------
def test_ramp_starts_from_rest_and_reaches_the_feed(p):
    """s(0) = 0, s'(0) = 0, s'' = F / 0.2 s during the ramp, s' = F after it; theta
    starts at theta_0 = 107 deg and decreases (CW)."""
    s, v = fa.path_parameter(p, [0.0, -1.0])
    assert s.tolist() == [0.0, 0.0] and v.tolist() == [0.0, 0.0]
    t = np.linspace(0.0, p.T_ramp, 201)
    s, v = fa.path_parameter(p, t)
    assert np.allclose(np.diff(v) / np.diff(t), p.F / 0.2, rtol=1e-9)
    assert s[-1] == pytest.approx(0.5 * p.F * 0.2, rel=1e-15) and v[-1] == pytest.approx(p.F, rel=1e-15)
    s2, v2 = fa.path_parameter(p, [0.2 + 1e-9, 5.0])
    assert np.allclose(v2, p.F, rtol=1e-15) and s2[1] == pytest.approx(0.001 + 4.8 * p.F, rel=1e-15)
    th = fa.path_angle(p, [0.0, 1.0, 2.0])
    assert th[0] == pytest.approx(107.0 * DEG, abs=1e-15) and th[0] > th[1] > th[2]
    cmd = fa.commands(p)
    assert cmd.t[0] == 0.0 and cmd.t[-1] >= p.duration
    assert p.duration == pytest.approx(0.1 + 1.1 * 2.0 * math.pi * 0.05 / 0.01, rel=1e-15)


def test_ccw_runs_the_same_circle_the_other_way(p):
    """direction = CCW: theta increases by s / R_TCP, c decreases monotonically, and the
    ideal axes give the same TCP circle (1e-9 mm) and the same reversal angles."""
    ccw = fa.FiveAxisParams.from_config({**dataclasses.asdict(p), "direction": "CCW"}, "test")
    t = np.arange(1000, 33000) * 1e-3
    theta = fa.path_angle(ccw, t)
    assert np.all(np.diff(theta) > 0.0)
    assert theta[0] - p.theta_0 == pytest.approx(fa.path_parameter(p, t[:1])[0][0] / p.R_TCP, abs=1e-15)
    q = fa.axis_commands(ccw, theta)
    assert np.all(np.diff(q.c) < 0.0)
    P_W, _ = fa.forward_kinematics(ccw, *q)
    assert np.max(np.abs(np.hypot(P_W[:, 0], P_W[:, 1]) - p.R_TCP)) < 1e-12
    rev = np.sort(np.degrees(fa.reversal_angles(theta, q.X)) % 360.0)
    assert np.allclose(rev, [68.593, 317.940], atol=0.01)


def test_linear_hold_reproduces_the_ik_points_and_is_continuous(p):
    """At servo step k = i M of tick i the reference is the IK point q_i exactly; from
    segment i carried to j = M it meets q_{i+1} (continuity, to 1e-15 m / 1e-14 rad of
    rounding); in between it is the straight line; velocity = secant; the tick takes
    effect at step_index(t_i, dt) = i M."""
    cmd = fa.commands(p)
    seg = fa.linear_hold(p, cmd)
    m, n = seg.steps_per_tick, len(seg.t)
    assert m == 10 and seg.names == ("x", "y", "z", "b", "c")
    # IK points, recomputed independently at the tick times
    q_ik = fa.axis_commands(p, fa.path_angle(p, np.arange(n) * p.T_ipo)).stack()
    assert np.array_equal(seg.position, q_ik)
    assert all(step_index(seg.t[i], seg.dt) == i * m for i in range(0, n, 7))
    k = np.arange(n) * m
    assert np.array_equal(fa.hold_reference(seg, k), q_ik)  # exact at every tick
    end_of_seg = seg.position[:-1] + seg.velocity[:-1] * (m * seg.dt)
    assert np.max(np.abs(end_of_seg - q_ik[1:])[:, :3]) < 1e-15
    assert np.max(np.abs(end_of_seg - q_ik[1:])[:, 3:]) < 1e-14
    ks = np.arange(0, (n - 1) * m, 7)
    ref = fa.hold_reference(seg, ks)
    for col in range(5):
        lin = np.interp(ks * seg.dt, seg.t, seg.position[:, col])
        assert np.max(np.abs(ref[:, col] - lin)) < 1e-14
    assert np.array_equal(seg.velocity[:-1], np.diff(q_ik, axis=0) / p.T_ipo)
    assert np.all(seg.velocity[-1] == 0.0)
    # a servo reference of 0.1 ms from the hold jumps by no more than one step's motion
    ref_all = fa.hold_reference(seg, np.arange(0, 20 * m))
    assert np.max(np.abs(np.diff(ref_all, axis=0)[:, :3])) <= np.max(np.abs(seg.velocity[:20, :3])) * seg.dt * (1 + 1e-9)


def test_linear_hold_refuses_a_step_that_does_not_divide_the_tick(p):
    with pytest.raises(ValueError, match="does not divide"):
        fa.linear_hold(p, fa.commands(p, np.arange(5) * p.T_ipo), dt=3e-4)


# --------------------------------------------------------------------------------------
# C.7: ball bar and the normal deviation
# --------------------------------------------------------------------------------------
def test_ball_bar_of_ideal_axes_is_zero(p, one_rev):
    theta, q = one_rev
    bb = fa.ball_bar(p, *q)
    assert np.max(np.abs(bb.dL)) < 1e-15 * 1e3 and np.max(np.abs(bb.d_n)) < 1e-15 * 1e3
    assert np.max(np.abs(bb.theta - theta)) < 1e-12


def test_z_error_moves_the_ball_bar_but_not_the_surface_normal(p, one_rev):
    """A Z error e_Z (motion along the tool axis, spec C.7 / C.11.5): dL = -e_Z sin(beta)
    to O(e_Z^2 / R) (here 2e-9 m, tolerance 1e-8 m = 0.4 % of 2.6 um), d_n unchanged
    (< 1e-15 m scale); a radial X error instead shows in both."""
    theta, q = one_rev
    e = 10e-6
    bb = fa.ball_bar(p, q.X, q.Y, q.Z + e, q.b, q.c)
    assert np.max(np.abs(bb.dL + e * math.sin(15.0 * DEG))) < 1e-8
    assert np.max(np.abs(bb.d_n)) < 1e-12 * MM
    step = np.where(theta < theta[len(theta) // 2], e, 0.0)  # a Z step half-way
    bb = fa.ball_bar(p, q.X, q.Y, q.Z + step, q.b, q.c)
    assert np.max(np.abs(bb.dL + step * math.sin(15.0 * DEG))) < 1e-8
    assert np.max(np.abs(bb.d_n)) < 1e-12 * MM
    bb = fa.ball_bar(p, q.X + e, q.Y, q.Z, q.b, q.c)
    assert np.max(np.abs(bb.d_n)) > 0.5 * e * math.cos(15.0 * DEG)


# --------------------------------------------------------------------------------------
# configuration errors
# --------------------------------------------------------------------------------------
def _write(tmp_path: Path, edit: dict) -> Path:
    data = yaml.safe_load(CONE_YAML.read_text(encoding="utf-8"))
    for k, v in edit.items():
        if v is Ellipsis:
            data.pop(k)
        else:
            data[k] = v
    path = tmp_path / "cone_frustum.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@pytest.mark.parametrize("edit, key, text", [
    ({"beta_deg": 50.0}, "beta_deg", "(0, 45) deg"),
    ({"beta_deg": "15"}, "beta_deg", "expected a number in (0, 45) deg"),
    ({"R_TCP": -0.05}, "R_TCP", "(0, 1] m"),
    ({"z": 2.5}, "z", "whole number in [1, 64]"),
    ({"n_rpm": 0}, "n_rpm", "(0, 100000] rpm"),
    ({"F": 10.0}, "F", "(0, 1] m/s"),
    ({"R_TCP": ...}, "R_TCP", "missing required key"),
    ({"R_tcp": 0.05}, "R_tcp", "unknown key"),
    ({"direction": "up"}, "direction", "expected one of CW, CCW"),
    ({"alpha_deg": 15.0}, "alpha_deg", "b = 0 singularity"),
    ({"B_max_deg": 20.0}, "B_max_deg", "outside the B range [-120, 20] deg"),
    ({"B_min_deg": 130.0}, "B_max_deg", "must exceed B_min_deg"),
    ({"dt_servo": 3e-4}, "dt_servo", "whole number of servo steps"),
    ({"R_t": 0.049}, "R_t", "leaves no cone"),
    ({"T_ramp": 0.0}, "T_ramp", "(0, 10] s"),
])
def test_bad_values_are_refused_with_file_key_and_range(tmp_path, edit, key, text):
    path = _write(tmp_path, edit)
    with pytest.raises(ConfigError) as info:
        fa.load_cone_frustum(path)
    err = info.value
    assert err.source == str(path) and err.key == key, (err.source, err.key)
    assert text in err.message and str(path) in str(err), str(err)


def test_a_missing_or_broken_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="cannot read file"):
        fa.load_cone_frustum(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="expected a mapping of five-axis parameters"):
        fa.load_cone_frustum(bad)
