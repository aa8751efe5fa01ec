"""Five-axis: tool-centre-point kinematics (G43.4) and the cone-frustum program of paper C
against the analytic path of mc_sim_process.five_axis_path."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from mc_sim_nc.cone_frustum import (cone_frustum_program, difference_bound, evaluate_program, junction_limited,
                                    path_blocks, program_points, program_start)
from mc_sim_nc.interpreter import NcSetup, interpret, interpret_file
from mc_sim_nc.kinematics import TcpKinematics, joint_commands
from mc_sim_process import five_axis_path as fa

ROOT = Path(__file__).resolve().parents[3]
CONE = ROOT / "config" / "five_axis" / "cone_frustum.yaml"


@pytest.fixture(scope="module")
def p() -> fa.FiveAxisParams:
    return fa.load_cone_frustum(CONE)


def _program_positions(p, theta):
    """Program coordinates (mm, deg; B' = -b) of the analytic path at path angles theta."""
    pose = fa.tcp_path_w(p, theta)
    ik = fa.inverse_kinematics(p, pose)
    return np.column_stack([pose.P_W * 1e3, np.degrees(-ik.b), np.degrees(ik.c)]), ik.stack(), pose


# -- kinematics ---------------------------------------------------------------------------
def test_kinematics_matches_the_ik_and_fk_of_five_axis_path(p):
    kin = TcpKinematics.from_params(p)
    theta = p.theta_0 - np.linspace(0.0, 2.2 * np.pi, 997)
    prog, q_ik, pose = _program_positions(p, theta)
    q = kin.joints(prog)
    np.testing.assert_allclose(q, q_ik, rtol=0, atol=1e-12)             # 1e-9 mm, 1e-12 rad
    # FK of five_axis_path on perturbed joints against the inverse map of the kinematics
    rng = np.random.default_rng(23)
    q_any = q_ik + rng.normal(0.0, [1e-3, 1e-3, 1e-3, 1e-2, 1e-2], q_ik.shape)
    fk = fa.forward_kinematics(p, *q_any.T)
    back = kin.program(q_any)
    np.testing.assert_allclose(back[:, :3], fk.P_W * 1e3, rtol=0, atol=1e-9)
    np.testing.assert_allclose(kin.tool_axis(q_any), fk.t_W, rtol=0, atol=1e-15)
    # round trip both ways
    np.testing.assert_allclose(kin.joints(back), q_any, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.program(kin.joints(prog)), prog, rtol=0, atol=1e-9)
    # the tool axis of the programmed B', C is the cone generatrix
    np.testing.assert_allclose(kin.tool_axis(q), pose.t_W, rtol=0, atol=1e-12)


def test_b_word_is_minus_the_physical_b():
    """B' = -b (ISO 841): B10 is b = -10 deg; R_y(-10 deg) takes a point on +x_T upwards."""
    kin = TcpKinematics()                              # program frame = table frame T
    (q,) = kin.joints([10.0, 0.0, 0.0, 10.0, 0.0])
    assert q[3] == pytest.approx(-math.radians(10.0), abs=1e-15) and q[4] == 0.0
    np.testing.assert_allclose(q[:3], [0.01 * math.cos(math.radians(10)), 0.0, 0.01 * math.sin(math.radians(10))],
                               rtol=0, atol=1e-15)
    (c_only,) = kin.joints([10.0, 0.0, 0.0, 0.0, 90.0])   # C keeps its sign: R_z(+90 deg)
    np.testing.assert_allclose(c_only, [0.0, 0.01, 0.0, 0.0, math.pi / 2], rtol=0, atol=1e-15)
    assert kin.program(q)[0, 3] == pytest.approx(10.0, abs=1e-12)


def test_ticks_without_tcp_are_machine_coordinates(p):
    kin = TcpKinematics.from_params(p)
    rows = np.array([[10.0, 20.0, 30.0, 5.0, 40.0], [10.0, 20.0, 30.0, 5.0, 40.0]])
    q = kin.joints(rows, tcp=[False, True])
    np.testing.assert_allclose(q[0], [0.01, 0.02, 0.03, -math.radians(5.0), math.radians(40.0)], rtol=0, atol=1e-15)
    assert not np.allclose(q[1, :3], q[0, :3])
    with pytest.raises(ValueError, match="x, y, z, B, C"):
        kin.joints(np.zeros((3, 4)))


def test_joint_velocities_are_the_secant_to_the_next_tick(p, machines):
    ev = evaluate_program(p, machines["fanuc_5axis"].config, 1.0)
    jc = ev.commands
    np.testing.assert_array_equal(jc.velocity[:-1], (jc.position[1:] - jc.position[:-1]) / 1e-3)
    assert not jc.velocity[-1].any()
    np.testing.assert_array_equal(jc.position, TcpKinematics.from_params(p).joints(ev.trajectory.position,
                                                                                     ev.trajectory.tcp))
    assert joint_commands(ev.trajectory, TcpKinematics.from_params(p)).velocity.shape == jc.velocity.shape


# -- the program --------------------------------------------------------------------------
def test_example_file_is_what_the_function_writes(p, programs):
    assert (programs / "five_axis_cone_frustum.nc").read_text() == cone_frustum_program(p)


def test_program_end_points_lie_on_the_cone(p, programs, machines):
    m = machines["fanuc_5axis"]
    blocks = interpret_file(programs / "five_axis_cone_frustum.nc", m.dialect, m.setup)
    path = set(path_blocks(blocks))
    moves = [mv for b in blocks if b.index in path for mv in b.motions]
    assert len(moves) == 792 and all(mv.feed_mode == "inverse_time" and mv.tcp for mv in moves)
    ends = np.array([mv.end for mv in moves])
    starts = np.array([mv.start for mv in moves])
    r = 0.5e-4                                                          # half the last digit, mm / deg
    # TCP on the TCP circle in the bottom plane z_W = 0
    rho = np.hypot(ends[:, 0], ends[:, 1])
    assert np.abs(rho - 50.0).max() <= math.sqrt(2) * r and not ends[:, 2].any()
    theta = np.unwrap(np.arctan2(ends[:, 1], ends[:, 0]))
    theta += 2 * np.pi * np.round((p.theta_0 - 0.5 * math.pi / 180 - theta[0]) / (2 * np.pi))
    expect = p.theta_0 - np.radians(0.5) * np.arange(1, 793)
    assert np.abs(theta - expect).max() <= math.sqrt(2) * r / 50.0
    assert expect[-1] == pytest.approx(p.theta_0 - 1.1 * 2 * np.pi, abs=1e-12)
    # the first move starts at theta_0 (the approach's end)
    assert math.atan2(starts[0, 1], starts[0, 0]) == pytest.approx(p.theta_0, abs=r / 50.0)
    # the tool axis of every block end is the cone generatrix there (B', C the IK, B' = -b)
    kin = TcpKinematics.from_params(p)
    t_prog = kin.tool_axis(kin.joints(ends))
    t_cone = fa.tcp_path_w(p, expect).t_W
    angle = np.arccos(np.clip(np.sum(t_prog * t_cone, axis=1), -1, 1))
    assert angle.max() <= 2 * math.radians(r) + 1e-9
    _, q_ik, _ = _program_positions(p, expect)
    np.testing.assert_allclose(ends[:, 3], -np.degrees(q_ik[:, 3]), rtol=0, atol=r)
    np.testing.assert_allclose(ends[:, 4], np.degrees(q_ik[:, 4]), rtol=0, atol=r)
    # inverse time: the blocks' times add up to the analytic path's duration, ramp included
    total = sum(60.0 / mv.feed for mv in moves)
    assert total == pytest.approx(p.duration, abs=792 * 0.05 * 0.5e-4 / 60)
    # the tool-length offset is the kinematics', not the program coordinates'
    assert moves[0].tool_length == 100.0


def test_program_points_and_refusals(p):
    pts = program_points(p, 0.5)
    assert len(pts.theta) == 793 and pts.t[0] == 0.0 and pts.t[-1] == pytest.approx(p.duration, rel=1e-12)
    odd = program_points(p, 0.7)                                        # 396 / 0.7: a shorter last block
    assert odd.theta[-1] == pytest.approx(p.theta_0 - 1.1 * 2 * np.pi, abs=1e-12)
    start = program_start(p)
    assert set(start) == {"X", "Y", "Z", "B", "C"} and start["B"] < 0            # b > 0 on the path
    for bad in (0.0, -1.0, math.nan, 91.0):
        with pytest.raises(ValueError, match="block_deg"):
            program_points(p, bad)
    with pytest.raises(ValueError, match="decimals"):
        cone_frustum_program(p, decimals=12)


# -- the program against the analytic path ------------------------------------------------
@pytest.mark.parametrize("block_deg, decimals, direction", [(0.5, 4, "CW"), (1.0, 6, "CW"), (0.25, 4, "CCW")])
def test_program_reproduces_the_analytic_path_within_the_derived_bound(p, machines, block_deg, decimals, direction):
    """Interpreter, offline interpolator (1 ms) and TCP kinematics against
    five_axis_path.commands: every difference within the bound derived from the block
    length and the rounding (cone_frustum.difference_bound), not a tuned tolerance."""
    p = dataclasses.replace(p, direction=direction)
    ev = evaluate_program(p, machines["fanuc_5axis"].config, block_deg, decimals)
    c, b = ev.comparison, ev.bound
    h = 0.5 * math.radians(block_deg)
    # the bound is the chord error of the blocks plus the rounding
    assert b.tcp == pytest.approx(p.R_TCP * (1 - math.cos(h)) + math.sqrt(3) * 0.5 * 10.0 ** -decimals * 1e-3, rel=1e-12)
    if block_deg == 0.5:
        assert p.R_TCP * (1 - math.cos(h)) == pytest.approx(0.476e-6, abs=1e-9)
    # geometric, at the same path angle, over the whole path
    assert c.tcp_max <= b.tcp and abs(c.d_n_max) <= b.tcp
    assert np.all(c.joints_max <= b.joints), (c.joints_max, b.joints)
    # the chord error is reached (the bound is not loose by orders of magnitude)
    assert c.tcp_max >= 0.5 * p.R_TCP * (1 - math.cos(h))
    # in time over the S1 revolution: the NC's lag from its acceleration at the ramp's feed
    # steps is what ramp_lag derives, then the differences are the geometric ones again.
    # With 1 deg blocks C's velocity step at a junction exceeds a_max T at 10 mm/s, so the
    # NC slows there and the lag grows along the path: no comparison in time then.
    if junction_limited(ev.blocks, machines["fanuc_5axis"].config):
        assert block_deg == 1.0
        return
    assert c.lag_error <= b.timing and c.lag == pytest.approx(c.lag_derived, abs=b.timing)
    assert np.all(c.time_max <= b.time_joints), (c.time_max, b.time_joints)
    assert c.time_tcp_max <= b.time_tcp
    # the whole path in TCP mode and on time: every set point of the path is a G43.4 one
    on = np.isin(ev.commands.block, path_blocks(ev.blocks))
    assert ev.commands.tcp[on].all()


def test_tcp_program_needs_the_five_axis_dialect(p):
    from mc_sim_nc.errors import ProgramError

    with pytest.raises(ProgramError, match="G43.4"):
        interpret(cone_frustum_program(p, 30.0), "fanuc_mill", NcSetup(tool_offsets={1: {}}))


def test_difference_bound_shrinks_with_the_block(p):
    coarse, fine = difference_bound(p, 1.0, 8), difference_bound(p, 0.5, 8)
    assert fine.tcp == pytest.approx(coarse.tcp / 4, rel=1e-3)              # sagitta ~ h^2
    assert np.all(fine.joints[3:] < coarse.joints[3:] / 3.9)


def test_online_interpolator_gives_the_same_joints(p, machines):
    """The online Interpolator (what the nc_program node will step) and the offline path
    give the same G43.4 set points, hence the same joints, bit for bit."""
    from mc_sim_nc.interpolator import Interpolator, interpolate

    cfg = machines["fanuc_5axis"].config
    setup = dataclasses.replace(machines["fanuc_5axis"].setup, start=program_start(p, 5.0))
    blocks = interpret(cone_frustum_program(p, 5.0), "fanuc_5axis", setup)
    tr = interpolate(blocks, cfg)
    ip = Interpolator(blocks, cfg)
    online = [ip.step() for _ in range(len(tr.t))]
    assert online[-1].done
    kin = TcpKinematics.from_params(p)
    np.testing.assert_array_equal(kin.joints(np.array([s.position for s in online]), [s.tcp for s in online]),
                                  kin.joints(tr.position, tr.tcp))
