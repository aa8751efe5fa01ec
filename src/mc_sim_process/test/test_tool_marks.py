"""Tool marks of the cone frustum (spec C.8): sampling at the tooth-passing instants, the
robust lower envelope, mark pairing across the two profile planes, disturbed marks.

Checks of spec C.11.3 (uniform marks with ideal axes) and C.11.5 (a Z error leaves no
trace), and a synthetic radial step that must disturb the marks at the step only. Every
tolerance is stated where it is used. Parameters: config/five_axis/cone_frustum.yaml.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mc_sim_process import five_axis_path as fa
from mc_sim_process import tool_marks as tm

CONFIG = Path(__file__).resolve().parents[3] / "config"
CONE_YAML = CONFIG / "five_axis" / "cone_frustum.yaml"
UM = 1e-6
DEG = math.pi / 180.0
#: path angle of the synthetic steps: inside the evaluated window (theta runs from about
#: 96.7 deg down to -289 deg after t_eval), far from its ends
THETA_STEP = -90.0 * DEG


@pytest.fixture(scope="module")
def p() -> fa.FiveAxisParams:
    return fa.load_cone_frustum(CONE_YAML)


@pytest.fixture(scope="module")
def ideal_1ms(p):
    """Ideal axes at the 1 ms interpolation ticks (IK fed straight into the FK)."""
    cmd = fa.commands(p)
    return cmd, fa.forward_kinematics(p, *cmd.q.T)


@pytest.fixture(scope="module")
def ideal_exact(p):
    """Ideal axes evaluated exactly at the tooth-passing instants of one revolution."""
    t_k = tm.tooth_instants(p, p.t_eval, p.t_eval + p.period)
    q = fa.axis_commands(p, fa.path_angle(p, t_k))
    return t_k, fa.forward_kinematics(p, *q)


@pytest.fixture(scope="module")
def marks_1ms(p, ideal_1ms):
    cmd, pose = ideal_1ms
    return tm.tool_marks(p, cmd.t, pose)


def _radial_step(p, t, pose, dr):
    """The TCP (and with it the tool axis line) moved by ``dr`` along e_r once the path
    has passed THETA_STEP (CW: theta below it)."""
    theta = fa.path_angle(p, t)
    after = theta < THETA_STEP
    e_r = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)
    return fa.Pose(pose.P_W + np.where(after, dr, 0.0)[:, None] * e_r, pose.t_W)


# --------------------------------------------------------------------------------------
# C.11.3: uniform tool marks with ideal axes
# --------------------------------------------------------------------------------------
def test_nominal_spacing_and_rho_nominal(p):
    """f_z (R_c(z_p) - R_t) / R_TCP = 38.57 um at z_W = 0 and 38.11 um at z_W = 2 mm;
    rho_nominal is R_c(z_p) - R_t of the circle section (not C.3's R_t / cos(beta), 0.18 mm
    further in)."""
    assert round(tm.spacing_nominal(p, 0.0) / UM, 2) == 38.57
    assert round(tm.spacing_nominal(p, p.a_p) / UM, 2) == 38.11
    assert tm.rho_nominal(p, 0.0) == pytest.approx(0.045, abs=1e-15)
    c3 = p.R_TCP - p.R_t / math.cos(p.beta)
    assert tm.rho_nominal(p, 0.0) - c3 == pytest.approx(0.176e-3, abs=1e-6)


def test_sampling_at_the_tooth_passing_instants(p, ideal_1ms):
    """t_k = k 60 / (n z) (4.286 ms) from t_0 = 0; the sampled TCPs are f_z apart."""
    t_k = tm.tooth_instants(p, 1.0, 2.0)
    assert t_k[0] >= 1.0 and t_k[-1] <= 2.0 and len(t_k) == 233  # k = 234 .. 466
    assert np.allclose(np.diff(t_k), 60.0 / 14000.0, rtol=0, atol=1e-15)
    assert np.allclose(t_k / (60.0 / 14000.0), np.round(t_k / (60.0 / 14000.0)), atol=1e-9)
    cmd, pose = ideal_1ms
    P = tm.sample_pose(cmd.t, pose, t_k).P_W
    step = np.hypot(*np.diff(P[:, :2], axis=0).T)
    assert np.allclose(step, p.f_z, rtol=1e-6)  # chord vs arc: 1e-7 relative


def test_ideal_marks_are_uniform_with_no_disturbed_mark(p, ideal_exact):
    """Ideal axes sampled exactly at t_k: every spacing is the nominal one within 0.1 nm
    (the marks sit 0.04 um above rho_nominal, which stretches the chord by 1e-6), zero
    disturbed marks and superseded circles, every mark paired, cusp height < 0.05 um."""
    t_k, pose = ideal_exact
    res = tm.tool_marks(p, t_k, pose, t_k[0], t_k[-1])
    assert len(res.t_k) == len(t_k)
    for pl, nominal in ((res.bottom, 38.57 * UM), (res.upper, 38.11 * UM)):
        assert len(pl.psi) == len(t_k) - 1
        assert np.max(np.abs(pl.spacing - pl.spacing_nominal)) < 1e-4 * UM
        assert abs(pl.spacing.mean() - nominal) < 0.005 * UM
        assert pl.n_disturbed == 0 and pl.n_superseded == 0 and pl.paired.all()
        assert not pl.envelope.skip.any()
        # cusps: the marks above rho_nominal, the arc bottoms (at the centres' angles) on it
        bottoms, _ = tm.envelope_radius(pl.envelope.psi_c[1:-1], tm.axis_points(tm.sample_pose(t_k, pose, t_k),
                                                                                 pl.z_p), p.R_t)
        assert np.max(np.abs(bottoms - pl.rho_nominal)) < 1e-12
        cusp = pl.deviation.max() - (bottoms - pl.rho_nominal).min()
        assert 0.0 < cusp < 0.05 * UM
        assert pl.deviation.min() > 0.0
    assert len(res.joined) == len(res.bottom.psi)
    # joined marks: the same circle pair, at the same angle in both planes (ideal: the
    # tool axis lies in the meridian plane, so the mark line is a generatrix)
    b, u = res.joined.T
    assert np.array_equal(res.bottom.envelope.pair[b], res.upper.envelope.pair[u])
    assert np.max(np.abs(res.bottom.psi[b] - res.upper.psi[u])) < 1e-12


def test_ideal_marks_from_the_1ms_series(p, marks_1ms):
    """The same from the 1 ms IK points (linear interpolation to t_k, 1.1 revolutions):
    the chord sag of the interpolation (0.25 nm radially) moves cusps by < 0.05 um, so the
    spacings stay within 0.1 um (0.3 %) of nominal; no disturbed mark."""
    for pl in (marks_1ms.bottom, marks_1ms.upper):
        assert np.max(np.abs(pl.spacing - pl.spacing_nominal)) < 0.1 * UM
        assert pl.n_disturbed == 0 and pl.n_superseded == 0
        assert 0.0 < pl.deviation.min() and pl.deviation.max() < 0.05 * UM
    assert len(marks_1ms.t_k) > 1.05 * 2.0 * math.pi * p.R_TCP / p.f_z  # more than a revolution


def test_robust_envelope_equals_pairwise_intersections_in_the_ideal_case(p, ideal_exact):
    """Ideal case: the robust envelope and the consecutive-pair intersections of C.8
    step 4 give the same marks (positions within 1e-12 m, angles within 1e-12 rad)."""
    t_k, pose = ideal_exact
    sampled = tm.sample_pose(t_k, pose, t_k)
    for z_p in (0.0, p.a_p):
        C = tm.axis_points(sampled, z_p)
        env = tm.envelope(C, p.R_t)
        psi, r, pts = tm.pairwise_marks(C, p.R_t)
        order = np.argsort(psi)
        assert len(psi) == len(env.psi)
        assert np.max(np.abs(psi[order] - env.psi)) < 1e-12
        assert np.max(np.abs(pts[order] - env.points)) < 1e-12
        assert np.max(np.abs(r[order] - env.r)) < 1e-12
        k = np.arange(len(t_k) - 1)[order]
        assert np.array_equal(env.pair, np.stack([k, k + 1], axis=-1))


# --------------------------------------------------------------------------------------
# synthetic disturbances
# --------------------------------------------------------------------------------------
def _check_envelope_by_direct_min(env, C, R_t):
    """The envelope's arcs and marks against the min formula evaluated directly: the
    argmin at each arc's middle is that arc's circle, r_s at the marks is the mark radius
    (1e-12 m), and a dense grid (40 points per mark spacing within 2 deg of the step, 4
    elsewhere) never finds a superseded circle as argmin."""
    mid = 0.5 * (env.arc_lo + env.arc_hi)[1:-1]
    _, arg = tm.envelope_radius(mid, C, R_t)
    assert np.array_equal(arg, env.arcs[1:-1])
    r_s, _ = tm.envelope_radius(env.psi, C, R_t)
    assert np.max(np.abs(r_s - env.r)) < 1e-12
    grid = np.concatenate([np.linspace(env.psi[0], env.psi[-1], 4 * len(env.psi)),
                           np.linspace(THETA_STEP - 2.0 * DEG, THETA_STEP + 2.0 * DEG, 40 * 4 * 82)])
    _, arg = tm.envelope_radius(grid, C, R_t)
    assert not env.superseded[arg].any()


@pytest.mark.parametrize("dr", [1.0 * UM, -1.0 * UM])
def test_a_radial_step_disturbs_the_marks_at_the_step_only(p, ideal_1ms, dr):
    """A 1 um radial step of the TCP at theta = -90 deg: cusps move by ~ R_t dr / f_z
    (0.12 mm, spec C.8), circles are superseded, and disturbed marks appear in both
    planes, all within 1 deg (0.8 mm) of the step; elsewhere none."""
    cmd, pose = ideal_1ms
    res = tm.tool_marks(p, cmd.t, _radial_step(p, cmd.t, pose, dr))
    sampled = tm.sample_pose(cmd.t, _radial_step(p, cmd.t, pose, dr), res.t_k)
    for pl in (res.bottom, res.upper):
        assert pl.n_disturbed >= 1 and pl.n_superseded >= 1
        where = pl.psi[pl.disturbed]
        assert np.max(np.abs(where - THETA_STEP)) < 1.0 * DEG, np.degrees(where)
        assert pl.envelope.skip[pl.disturbed].any() or pl.spacing_off[pl.disturbed].any()
        _check_envelope_by_direct_min(pl.envelope, tm.axis_points(sampled, pl.z_p), p.R_t)
        # after the step the surface has moved by dr, before it not at all
        far = np.abs(pl.psi - THETA_STEP) > 1.0 * DEG
        before = far & (pl.psi > THETA_STEP)
        after = far & (pl.psi < THETA_STEP)
        assert np.max(np.abs(pl.deviation[before])) < 0.05 * UM
        assert np.max(np.abs(pl.deviation[after] - dr)) < 0.05 * UM
    # the same circle pairs in both planes: the step is along e_r in both
    assert len(res.joined) == len(res.bottom.psi) == len(res.upper.psi)


def test_a_tilt_error_breaks_the_pairing_of_bottom_and_upper_marks(p, ideal_1ms):
    """Tilting the tool axis by 0.5 mrad about e_theta from THETA_STEP on (pivot at the
    TCP) moves the upper circles by s a = 2.07 mm x 5e-4 = 1 um radially and the bottom
    ones not at all: the upper profile loses circles at the step (skip), the bottom one
    is uniform, yet some bottom marks find no upper mark between the same circles and
    count as disturbed (unpaired), near the step only."""
    cmd, pose = ideal_1ms
    theta = fa.path_angle(p, cmd.t)
    after = theta < THETA_STEP
    e_r = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)
    t_W = pose.t_W + np.where(after, 5e-4, 0.0)[:, None] * e_r
    res = tm.tool_marks(p, cmd.t, fa.Pose(pose.P_W, t_W))
    bot, up = res.bottom, res.upper
    assert not bot.spacing_off.any() and not bot.envelope.skip.any() and bot.n_superseded == 0
    assert bot.n_disturbed >= 1 and np.array_equal(bot.disturbed, ~bot.paired)
    assert up.envelope.skip.any() and up.n_superseded >= 1 and not up.paired.all()
    assert len(res.joined) == int(bot.paired.sum()) == int(up.paired.sum())
    for pl in (bot, up):
        where = pl.psi[pl.disturbed]
        assert np.max(np.abs(where - THETA_STEP)) < 1.0 * DEG, np.degrees(where)


def test_a_z_error_changes_the_ball_bar_but_leaves_no_mark(p, ideal_1ms, marks_1ms):
    """C.11.5: a 10 um step of the Z axis (along the tool axis) at THETA_STEP changes dL
    by -e_Z sin(beta) = -2.59 um (tolerance 1e-8 m, the O(e^2/R) term is 2e-9 m) and
    leaves the marks where they were (< 1e-9 m: only the interpolation across the step
    tick, ~ e_Z |d t_W| = 5e-10 m) with zero disturbed marks; the same step on X (not
    along the tool) disturbs the marks."""
    cmd, _ = ideal_1ms
    e = 10e-6
    theta = fa.path_angle(p, cmd.t)
    step = np.where(theta < THETA_STEP, e, 0.0)
    q = cmd.q.copy()
    q[:, 2] += step
    bb = fa.ball_bar(p, *q.T)
    assert np.max(np.abs(bb.dL + step * math.sin(p.beta))) < 1e-8
    assert np.max(np.abs(bb.d_n)) < 1e-15
    res = tm.tool_marks_from_axes(p, cmd.t, q)
    assert res.n_disturbed == 0
    for pl, ref in ((res.bottom, marks_1ms.bottom), (res.upper, marks_1ms.upper)):
        assert np.array_equal(pl.envelope.pair, ref.envelope.pair)
        assert np.max(np.abs(pl.envelope.points - ref.envelope.points)) < 1e-9
    qx = cmd.q.copy()
    qx[:, 0] += step
    assert tm.tool_marks_from_axes(p, cmd.t, qx).n_disturbed >= 1


def test_a_gap_between_circles_is_refused(p):
    """Circles more than 2 R_t apart leave unmachined material: EnvelopeError."""
    psi = np.array([0.0, 0.001, 0.3, 0.301])
    C = 0.045 * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    with pytest.raises(tm.EnvelopeError, match="do not meet"):
        tm.envelope(C, p.R_t)
    with pytest.raises(tm.EnvelopeError, match="reaches the cone axis"):
        tm.envelope(np.array([[0.004, 0.0], [0.0041, 0.0]]), p.R_t)


@pytest.mark.parametrize("noise", [0.2 * UM, 2.0 * UM, 50.0 * UM])
def test_envelope_of_noisy_circles_matches_the_direct_min(p, noise):
    """Circles f_z apart on the 45 mm arc with random radial offsets (0.2 to 50 um,
    i.e. up to many times the spacing, so that both crossing and fully covering pairs
    occur): the exact envelope agrees with the min formula evaluated on a dense grid (100
    points per spacing): same argmin everywhere except within 1e-9 rad of a mark, same
    radius to 1e-12 m; the pairwise form disagrees once circles are superseded."""
    rng = np.random.default_rng(11)
    n = 400
    psi = -np.arange(n) * p.f_z / p.R_TCP  # CW, in time order
    rho = 0.045 + rng.uniform(-noise, noise, n)
    C = rho[:, None] * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    env = tm.envelope(C, p.R_t)
    grid = np.linspace(env.psi[0] - 1e-4, env.psi[-1] + 1e-4, 100 * n)
    r_s, arg = tm.envelope_radius(grid, C, p.R_t)
    pos = np.searchsorted(np.concatenate([[-np.inf], env.psi, [np.inf]]), grid) - 1  # arc index at each grid point
    near_mark = np.min(np.abs(grid[:, None] - env.psi[None, :]), axis=1) < 1e-9
    assert np.array_equal(env.arcs[pos][~near_mark], arg[~near_mark])
    lo_hi = env.arcs[pos]
    r_env = tm.branch_radius(rho[lo_hi], np.unwrap(np.arctan2(C[:, 1], C[:, 0]))[lo_hi], p.R_t, grid)
    assert np.max(np.abs(r_env - r_s)) < 1e-12
    assert np.array_equal(env.superseded, ~np.isin(np.arange(n), arg))
    if noise > 1.0 * UM:
        assert env.superseded.any() and env.skip.any()
        psi_pw, _, _ = tm.pairwise_marks(C, p.R_t)
        assert len(psi_pw) != len(env.psi)


@pytest.mark.parametrize("drho, winners", [(0.1e-3, [0, 1, 3]), (-0.1e-3, [2])])
def test_nearly_concentric_circles_without_a_crossing(p, drho, winners):
    """Circle 2 sits 1 urad from circle 1 but 0.1 mm further out (or in): their near
    branches do not cross (the inner intersection lies on a far branch), so the higher one
    is below nowhere on their common angles. Outward: circle 2 is superseded. Inward: it
    alone is the envelope near the four circles. Both match the direct min over a grid."""
    psi = np.array([0.001, 0.0, 1e-6, -0.001])
    rho = np.array([0.045, 0.045, 0.045 + drho, 0.045])
    C = rho[:, None] * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
    env = tm.envelope(C, p.R_t)
    _, arg = tm.envelope_radius(np.linspace(-0.003, 0.004, 20001), C, p.R_t)
    assert sorted(set(arg.tolist())) == winners
    if drho > 0:
        assert env.superseded.tolist() == [False, False, True, False] and env.skip.any()
    else:
        assert 2 in env.arcs and not env.superseded[2]
