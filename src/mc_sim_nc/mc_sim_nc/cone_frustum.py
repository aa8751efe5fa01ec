"""The cone-frustum test of paper C (spec C.2) as a G-code program with G43.4.

:func:`cone_frustum_program` writes the path of :mod:`mc_sim_process.five_axis_path` (the
analytic S1 commands, ``five_axis_path.commands``) as a part program for the
``fanuc_5axis`` dialect:

* tool-centre-point control on (``G43.4 H1``): every path block gives the TCP in the cone
  frame W (x, y, z in mm; :meth:`~mc_sim_nc.kinematics.TcpKinematics.from_params` is the
  matching kinematics) and the B', C of the IK at that point (B' = -b, deg; C unwrapped,
  deg). The NC interpolates linearly in these coordinates and the kinematics makes joints
  of every set point, so the TCP runs on the chords of the TCP circle whatever B and C do
  in between.
* one block every ``block_deg`` of path angle, from ``theta_0`` for ``n_rev`` revolutions
  in the path's direction (the last block shorter if ``n_rev`` is not a whole number of
  blocks).
* **G93 inverse-time feed**, not G94: every block's F is ``60 / T_k`` (1/min), ``T_k`` the
  time the analytic path takes over that block's arc, ramp included. So each block ends
  at the analytic path's time of its end point: the start ramp (``s'' = F / T_ramp`` for
  ``T_ramp``) is in the program, block by block, with no dwell, and the TCP's speed on
  the chord is ``chord / T_k``, slightly below F, so that no time is gained on the chord
  (with G94 F600 every block would end early by (arc - chord) / F, about 1e-4 s over a
  revolution of 0.5 deg blocks, and the coordinates' rounding would change the timing).
  Rounding F to ``decimals`` changes a block time by at most 0.5e-decimals / F of it.
* the approach: ``G0`` with G43.4 on to the first point. When the axes stand at the first
  IK point, as the five-axis scenarios start (:func:`program_start` is that point for the
  interpreter's ``NcSetup.start``), it has zero length and the path starts at t = 0 from
  rest, as the analytic path does. Exact stop (G61) before the path and on its last block;
  G64 on the path (TCP moves are not rounded: each junction is passed at the speed whose
  per-axis velocity step fits one period of acceleration, so the G64 tolerance is unused).
* after the path: retract 10 mm along z_W (G0, still G43.4), G49, M5, M30.

:func:`compare_with_path` runs the comparison of the docs (``benchmarks/five_axis_program.py``
prints it); :func:`difference_bound` is the bound derived from the block length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mc_sim_nc.kinematics import MM, JointCommands, TcpKinematics
from mc_sim_process import five_axis_path as fa

#: program axes in the order of the ``fanuc_5axis`` dialect
AXES = ("X", "Y", "Z", "B", "C")
#: retract height above the path (mm, along z_W) after the last block
RETRACT_MM = 10.0


class ProgramPoints(NamedTuple):
    """The block end points of the program, exact (before rounding), each (K+1,):
    ``theta`` path angle (rad), ``t`` time of the analytic path there (s), ``position``
    (K+1, 5) program coordinates x, y, z (mm, in W), B', C (deg)."""

    theta: np.ndarray
    t: np.ndarray
    position: np.ndarray


def program_points(p: fa.FiveAxisParams, block_deg: float = 0.5) -> ProgramPoints:
    """Block end points every ``block_deg`` (deg) of path angle, from theta_0 over the
    whole path (``n_rev`` revolutions), with the analytic path's times."""
    if not (math.isfinite(block_deg) and 0.0 < block_deg <= 90.0):
        raise ValueError(f"block_deg must lie in (0, 90] deg, got {block_deg!r}")
    total = p.n_rev * 360.0
    k = int(math.ceil(total / block_deg - 1e-9))
    swept = np.minimum(np.arange(k + 1) * block_deg, total)
    theta = p.theta_0 + p.sense * np.radians(swept)
    t = np.array([fa.time_at_length(p, p.R_TCP * math.radians(a)) for a in swept])
    pose = fa.tcp_path_w(p, theta)
    ik = fa.inverse_kinematics(p, pose)
    position = np.column_stack([pose.P_W / MM, np.degrees(fa.to_nc(ik.b)), np.degrees(ik.c)])
    return ProgramPoints(theta, t, position)


def _num(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    if float(text) == 0.0:
        text = f"{0.0:.{decimals}f}"   # no -0.0000
    return text


def _words(row, decimals: int, previous=None) -> list[str]:
    out = []
    for j, axis in enumerate(AXES):
        text = _num(row[j], decimals)
        if previous is None or text != previous[j]:
            out.append(f"{axis}{text}")
    return out


def program_start(p: fa.FiveAxisParams, block_deg: float = 0.5, decimals: int = 4) -> dict[str, float]:
    """The first point as the program writes it (mm, deg, in W): with this as
    ``NcSetup.start`` the approach G0 has zero length (the axes stand at the first IK
    point, as the five-axis scenarios start) and the path starts at t = 0."""
    row = program_points(p, block_deg).position[0]
    return {axis: float(_num(row[j], decimals)) for j, axis in enumerate(AXES)}


def cone_frustum_program(p: fa.FiveAxisParams, block_deg: float = 0.5, decimals: int = 4,
                         tool: int = 1, number: int = 23) -> str:
    """The cone-frustum test of C.2 as a ``fanuc_5axis`` program (see the module docstring).

    Args:
        p: the cone-frustum parameters (``config/five_axis/cone_frustum.yaml``).
        block_deg: path angle per block (deg).
        decimals: digits after the point of the coordinates (mm, deg) and of F (1/min);
            4 = the 0.1 um / 0.0001 deg increment of IS-C.
        tool: tool and tool-length offset number (T, H).
        number: the O number.
    """
    if not (isinstance(decimals, int) and 0 <= decimals <= 9):
        raise ValueError(f"decimals must be a whole number in [0, 9], got {decimals!r}")
    pts = program_points(p, block_deg)
    rows = pts.position
    blocks = len(rows) - 1
    lines = [
        "%",
        f"O{number:04d} (CONE FRUSTUM TEST OF PAPER C, SPEC C.2, TCP CONTROL G43.4)",
        "(written by mc_sim_nc.cone_frustum.cone_frustum_program from the cone-frustum parameters)",
        f"(beta {p.beta_deg:g} deg, alpha {p.alpha_deg:g} deg, R_TCP {p.R_TCP / MM:g} mm, "
        f"d_y {p.d_y / MM:g} mm, d_z {p.d_z / MM:g} mm)",
        f"(F {p.F / MM * 60.0:g} mm/min with a {p.T_ramp:g} s start ramp, {p.n_rev:g} rev {p.direction} "
        f"from theta_0 {p.theta_0_deg:g} deg, {blocks} blocks of {block_deg:g} deg)",
        "(X Y Z: the TCP in the cone frame W; B is B' = -b; F: inverse time, 1/min)",
        "(N5: the approach, of zero length when the axes stand at the first IK point as in S1)",
        "N1 G21 G90 G17 G40 G49 G54 G61 G94",
        f"N2 T{tool} M6",
        f"N3 S{p.n_rpm:g} M3",
        f"N4 G43.4 H{tool}",
        f"N5 G0 {' '.join(_words(rows[0], decimals))}",
    ]
    prev = [_num(v, decimals) for v in rows[0]]
    for k in range(1, blocks + 1):
        dt = pts.t[k] - pts.t[k - 1]
        words = _words(rows[k], decimals, prev)
        prev = [_num(v, decimals) for v in rows[k]]
        modes = ("G61 " if k == blocks else "G64 " if k == 1 else "") + ("G93 G1 " if k == 1 else "")
        lines.append(f"N{5 + k} {modes}{' '.join(words)} F{_num(60.0 / dt, decimals)}")
    n = 5 + blocks
    lines += [
        f"N{n + 1} G94 G0 Z{_num(rows[-1][2] + RETRACT_MM, decimals)}",
        f"N{n + 2} G49",
        f"N{n + 3} M5",
        f"N{n + 4} M30",
        "%",
    ]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# The program against the analytic path
# --------------------------------------------------------------------------------------
class DifferenceBound(NamedTuple):
    """Bounds of the program-vs-path differences, derived from the block length and the
    rounding (:func:`difference_bound`); lengths in m, angles in rad.

    * ``tcp``: TCP deviation in W, ``R (1 - cos h) + sqrt(3) r`` with ``h`` half the block
      angle and ``r`` half the last written digit in mm: the set points lie on the chords
      between the written points (the interpolator moves exactly along its segments; the
      chordal tolerance is for arcs and G64 does not round TCP moves), the chord's sagitta
      is ``R (1 - cos h)``, and rounding moves each written point by at most ``sqrt(3) r``.
    * ``joints`` (5,), at the same path angle: b and c are linear in the chord parameter
      between the written block ends; as a function ``g(f) = b(theta(f))`` of the chord
      fraction f, ``theta(f) = theta_mid + atan((2 f - 1) tan h)``, the linear-interpolation
      error is at most ``max|g''| / 8 <= tan(h)^2 max|b''| / 2 + tan(h)^3 max|b'|``
      (``b'``, ``b''`` by theta, of the analytic IK over the path), plus the rounding of
      the angle words ``r`` (in rad) and ``max|b'| sqrt(3) r / (R cos h - sqrt(3) r)``: the
      rounding of the coordinates moves the TCP, and so the path angle at which the analytic
      b is taken, by up to that angle; X, Y, Z add the rotation of the TCP by the b, c
      errors, ``(e_b + e_c) max|p_T|``, to the TCP deviation.
    * ``time_joints`` (5,) and ``time_tcp``: at the same time, after removing the NC's
      ramp lag (:func:`ramp_lag`): the above plus the joint rates times ``timing``.
    * ``timing`` (s): the set point's time error along the path (the measured lag's
      distance from :func:`ramp_lag`), (tangential rounding
      ``sqrt(3) r`` + the chord's parametrisation ``R h^3 / (9 sqrt 3)``) / F, plus the
      rounding of the inverse-time F words summed over the path (``sum T_k^2 r_F / 60``).
    """

    tcp: float
    joints: np.ndarray
    time_joints: np.ndarray
    time_tcp: float
    timing: float


def _ik_derivatives(p: fa.FiveAxisParams, step_deg: float = 0.01):
    """max |dq/dtheta|, max |d2q/dtheta2| (5,) of the analytic IK and max |p_T| (m) over
    the path, on a grid of ``step_deg`` (central differences)."""
    n = int(math.ceil(p.n_rev * 360.0 / step_deg)) + 1
    h = math.radians(step_deg)
    theta = p.theta_0 + p.sense * h * np.arange(-1, n + 1)
    q = fa.axis_commands(p, theta).stack()
    d1 = (q[2:] - q[:-2]) / (2 * h)
    d2 = (q[2:] - 2 * q[1:-1] + q[:-2]) / (h * h)
    p_T = fa.work_to_table(fa.tcp_path_w(p, theta).P_W, p.alpha, fa.table_offset(p))
    return np.abs(d1).max(axis=0), np.abs(d2).max(axis=0), float(np.linalg.norm(p_T, axis=1).max())


def difference_bound(p: fa.FiveAxisParams, block_deg: float = 0.5, decimals: int = 4) -> DifferenceBound:
    """The bounds of :class:`DifferenceBound` for the program of :func:`cone_frustum_program`
    with these ``block_deg`` and ``decimals``."""
    h = 0.5 * math.radians(block_deg)
    r_mm = 0.5 * 10.0 ** -decimals
    r = r_mm * MM                        # m
    r_ang = math.radians(r_mm)           # rad (angle words in deg, same digits)
    e_tcp = p.R_TCP * (1.0 - math.cos(h)) + math.sqrt(3.0) * r
    d1, d2, p_max = _ik_derivatives(p)
    th = math.tan(h)
    shift = math.sqrt(3.0) * r / (p.R_TCP * math.cos(h) - math.sqrt(3.0) * r)   # rad of path angle
    e_bc = th * th * d2[3:] / 2.0 + th ** 3 * d1[3:] + r_ang + d1[3:] * shift
    e_xyz = e_tcp + float(e_bc.sum()) * p_max
    joints = np.array([e_xyz, e_xyz, e_xyz, e_bc[0], e_bc[1]])
    pts = program_points(p, block_deg)
    block_t = np.diff(pts.t)
    timing = (math.sqrt(3.0) * r + p.R_TCP * h ** 3 / (9.0 * math.sqrt(3.0))) / p.F \
        + float(np.sum(block_t ** 2)) * r_mm / 60.0
    omega = p.F / p.R_TCP                 # d theta / dt after the ramp
    time_joints = joints + d1 * omega * timing
    return DifferenceBound(e_tcp, joints, time_joints, e_tcp + p.F * timing, timing)


def path_blocks(blocks) -> list[int]:
    """Indices of the canonical blocks that are path blocks (G1 with G43.4)."""
    return [b.index for b in blocks if any(m.kind == "linear" and m.tcp for m in b.motions)]


def junction_limited(blocks, config) -> bool:
    """Whether the NC slows down at some junction inside the path (its per-axis velocity
    step at cruise speed exceeds one period of acceleration): then the lag of
    :func:`ramp_lag` grows along the path and the comparison in time does not apply."""
    from mc_sim_nc.interpolator import build_items, cruise_speed

    wanted = set(path_blocks(blocks))
    segs = [it for it in build_items(blocks, config) if it.kind == "seg" and it.block in wanted]
    return any(s.v_end_max < min(cruise_speed(s, 1.0, 0.0), cruise_speed(n, 1.0, 0.0))
               for s, n in zip(segs[:-1], segs[1:]))


def ramp_lag(blocks, config, until: float) -> float:
    """The NC's time lag (s) behind the analytic path, from its acceleration: a
    trapezoidal segment entered at ``v_in`` and left at ``v_out`` (the junction speeds:
    the smaller cruise speed on either side, or the NC's junction limit if lower; 0 at
    the path's start and end) takes
    ``(vc - v_in)^2 / (2 a vc) + (vc - v_out)^2 / (2 a vc)`` longer than ``L / vc``,
    ``L / vc = 60 / F`` with G93. Summed over the path segments whose programmed end time
    is before ``until`` (s from the path start). Valid where every segment reaches its
    cruise speed (true for the cone program with the limits of the benchmark; the test
    checks the result against the measured lag). A constant after the ramp unless
    :func:`junction_limited`."""
    from mc_sim_nc.interpolator import build_items, cruise_speed

    wanted = set(path_blocks(blocks))
    segs = [it for it in build_items(blocks, config) if it.kind == "seg" and it.block in wanted]
    vcs = [cruise_speed(s, 1.0, 0.0) for s in segs]
    lag, t_end = 0.0, 0.0
    for k, (seg, vc) in enumerate(zip(segs, vcs)):
        v_in = min(vc, vcs[k - 1], segs[k - 1].v_end_max) if k else 0.0
        v_out = min(vc, vcs[k + 1], seg.v_end_max) if k + 1 < len(segs) else 0.0
        t_end += seg.length / vc
        if t_end > until:
            break
        lag += ((vc - v_in) ** 2 + (vc - v_out) ** 2) / (2.0 * seg.a_lim * vc)
    return lag


@dataclass(frozen=True)
class Comparison:
    """The program's joint commands against the analytic path (m, rad; per axis (5,) in
    the order x, y, z, b, c).

    Geometric, at the same path angle (every path tick, the whole path): ``joints_max``,
    ``joints_rms`` (joints minus the analytic IK at the TCP's own angle), ``tcp_max``,
    ``tcp_rms`` (TCP in W from the forward kinematics minus the nominal TCP there),
    ``d_n_max`` (largest |deviation along the surface normal|, spec C.7), ``tool_max``
    (largest angle between the tool axes).

    In time, over one revolution from ``t_eval`` (the S1 evaluation window):
    ``lag`` (s) the measured lag of the program behind ``five_axis_path.commands`` (mean)
    and ``lag_spread`` (max - min), ``lag_derived`` (:func:`ramp_lag`), ``lag_error`` the
    largest |measured lag - lag_derived|; ``time_max``,
    ``time_rms``, ``time_tcp_max`` against ``commands(p, t - lag_derived)``; ``raw_max``
    against ``commands(p, t)`` (the lag left in); ``rate_max`` the largest difference of the
    secant rates against the analytic ones at ``t - lag_derived`` (m/s, rad/s).
    """

    ticks: int
    joints_max: np.ndarray
    joints_rms: np.ndarray
    tcp_max: float
    tcp_rms: float
    d_n_max: float
    tool_max: float
    window: tuple[float, float]
    lag: float
    lag_spread: float
    lag_derived: float
    lag_error: float
    time_max: np.ndarray
    time_rms: np.ndarray
    time_tcp_max: float
    raw_max: np.ndarray
    rate_max: np.ndarray


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.arctan2(cross, np.sum(a * b, axis=-1))


def compare_with_path(p: fa.FiveAxisParams, blocks, commands: JointCommands, lag_derived: float) -> Comparison:
    """Compare the joint commands of the interpolated program with the analytic path (see
    :class:`Comparison`); ``blocks`` the canonical blocks (to find the path ticks),
    ``lag_derived`` from :func:`ramp_lag`."""
    on_path = np.isin(commands.block, path_blocks(blocks)) & commands.tcp
    t, q = commands.t[on_path], commands.position[on_path]
    pose = fa.forward_kinematics(p, *q.T)
    theta = np.unwrap(np.arctan2(pose.P_W[:, 1], pose.P_W[:, 0]))
    theta += 2.0 * np.pi * np.round((p.theta_0 - theta[0]) / (2.0 * np.pi))
    nominal = fa.axis_commands(p, theta).stack()
    dq = q - nominal
    # the analytic c is unwrapped from its own start: the same branch as the program's (tested)
    ideal = fa.tcp_path_w(p, theta)
    d_tcp = np.linalg.norm(pose.P_W - ideal.P_W, axis=1)
    bb = fa.ball_bar_from_pose(p, pose.P_W)
    # in time: one revolution from t_eval
    lo, hi = fa.evaluation_window(p, float(t[-1]))
    w = (t >= lo) & (t <= hi)
    tw, qw = t[w], q[w]
    theta_a = fa.path_angle(p, tw)
    lag_t = (theta[w] - theta_a) * p.sense * p.R_TCP / p.F      # > 0: ahead
    ref = fa.commands(p, tw - lag_derived)
    dt_q = qw - ref.q
    p_ref = fa.tcp_path_w(p, ref.theta).P_W
    raw = qw - fa.commands(p, tw).q
    period = float(commands.t[1] - commands.t[0])
    ref_next = fa.commands(p, tw + period - lag_derived).q
    rate_ref = (ref_next - ref.q) / period
    rate = commands.velocity[on_path][w]
    return Comparison(
        ticks=int(on_path.sum()),
        joints_max=np.abs(dq).max(axis=0), joints_rms=np.sqrt(np.mean(dq * dq, axis=0)),
        tcp_max=float(d_tcp.max()), tcp_rms=float(np.sqrt(np.mean(d_tcp ** 2))),
        d_n_max=float(np.abs(bb.d_n).max()), tool_max=float(_angle_between(pose.t_W, ideal.t_W).max()),
        window=(lo, hi), lag=float(-lag_t.mean()), lag_spread=float(lag_t.max() - lag_t.min()),
        lag_derived=lag_derived, lag_error=float(np.abs(-lag_t - lag_derived).max()),
        time_max=np.abs(dt_q).max(axis=0), time_rms=np.sqrt(np.mean(dt_q * dt_q, axis=0)),
        time_tcp_max=float(np.linalg.norm(pose.P_W[w] - p_ref, axis=1).max()),
        raw_max=np.abs(raw).max(axis=0), rate_max=np.abs(rate - rate_ref).max(axis=0),
    )


class Evaluation(NamedTuple):
    """Everything :func:`evaluate_program` computed: the program ``text``, its canonical
    ``blocks``, the interpolator's ``trajectory``, the ``commands`` (joints), the
    ``comparison`` and the ``bound``."""

    text: str
    blocks: list
    trajectory: object
    commands: JointCommands
    comparison: Comparison
    bound: DifferenceBound


def evaluate_program(p: fa.FiveAxisParams, config, block_deg: float = 0.5, decimals: int = 4,
                     setup=None) -> Evaluation:
    """Write the program, interpret it (``fanuc_5axis``), interpolate it offline with
    ``config`` (an :class:`~mc_sim_nc.interpolator.InterpolatorConfig` over X Y Z B C),
    make joints of it (:class:`TcpKinematics` of the cone frame) and compare with the
    analytic path. ``setup``: an :class:`~mc_sim_nc.interpreter.NcSetup` (default: tool
    offset 1 with no offsets); its ``start`` is set to :func:`program_start`, the axes
    standing at the first IK point."""
    import dataclasses

    from mc_sim_nc.interpolator import interpolate
    from mc_sim_nc.interpreter import NcSetup, interpret
    from mc_sim_nc.kinematics import joint_commands

    text = cone_frustum_program(p, block_deg, decimals)
    setup = NcSetup(tool_offsets={1: {}}) if setup is None else setup
    setup = dataclasses.replace(setup, start=program_start(p, block_deg, decimals))
    blocks = interpret(text, "fanuc_5axis", setup, source="cone_frustum.nc")
    trajectory = interpolate(blocks, config)
    commands = joint_commands(trajectory, TcpKinematics.from_params(p), config.period)
    comparison = compare_with_path(p, blocks, commands, ramp_lag(blocks, config, p.t_eval))
    return Evaluation(text, blocks, trajectory, commands, comparison, difference_bound(p, block_deg, decimals))
