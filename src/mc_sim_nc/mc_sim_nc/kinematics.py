"""Tool-centre-point control (G43.4) of the table-tilting XYZBC machine of paper C.

With G43.4 the interpolator's positions are not joint positions: the linear axes are the
tool tip in the workpiece frame (after the work offset, mm) and B and C are the angles as
programmed (deg). :class:`TcpKinematics` maps them to the machine's joints through the
machine's kinematics, which it takes from :mod:`mc_sim_process.five_axis_path` (the frame
changes there are the one definition the IK, the FK and this module share).

Frames (spec C.3, as in ``five_axis_path``):

* **M** machine frame, tool axis +z_M (fixed: the spindle does not tilt); the joints
  X, Y, Z are the TCP (tool-tip centre) relative to the rotation centre O_R. The linear
  axes are referenced to the tool tip, so the tool length (``Motion.tool_length``) does
  not enter the joints: with the tool axis fixed in M it would only shift the spindle's
  gauge point by a constant along z_M.
* **T** table frame, origin O_R, z_T = the C axis; it coincides with M at b = c = 0, and
  ``p_M = R_y(b) R_z(c) p_T`` (:func:`~mc_sim_process.five_axis_path.table_to_machine`).
* **W** workpiece frame of the program: ``p_T = R_y(alpha) p_W + d_T``
  (:func:`~mc_sim_process.five_axis_path.work_to_table`). By default ``alpha = 0`` and
  ``d_T = 0``: the program frame is T (a Fanuc "table coordinate system"; G54 then places
  the part by a translation). :meth:`TcpKinematics.from_params` takes the cone frame W of
  the cone-frustum test (inclination alpha about y_T, origin d_T = (0, d_y, d_z)), so that
  the cone program is written in the cone's own coordinates.

Sign convention: the joints hold the *physical* right-hand table rotations b, c (rad), as
every array of ``five_axis_path`` and ``nc/setpoints`` do; a part program's B word is
``B' = -b`` (ISO 841 primed table axis) and C keeps its sign. The conversion is
``five_axis_path.from_nc`` / ``to_nc``, applied here and nowhere else in this package.

Units: program positions in mm and deg, joints in m and rad, in the order
``five_axis_path.JOINTS`` = x, y, z, b, c. Ticks without G43.4 (``tcp`` False) are
machine coordinates already (X, Y, Z of the TCP relative to O_R in mm, B', C in deg): only
the units and the sign of B change. (With G43 the interpreter adds the tool length to Z, a
spindle gauge-point coordinate; how the machine file references its linear axes is for the
integration to settle. The cone program runs every move under G43.4.)

Joint velocities (:func:`joint_commands`): the secant of consecutive points,
``v_i = (q_{i+1} - q_i) / period`` (``five_axis_path.secant_rates``), the rate the NC sends
with each point, as ``PathProgram`` does for the analytic path; the last point is held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from mc_sim_process import five_axis_path as fa

#: joint names, the column order of :meth:`TcpKinematics.joints` (``five_axis_path.JOINTS``)
JOINTS = fa.JOINTS
MM = 1e-3  #: m per mm


@dataclass(frozen=True)
class TcpKinematics:
    """Program positions (x, y, z in W, mm; B', C in deg) to joints (X, Y, Z in m; b, c in
    rad, physical b) and back, for the table-tilting B/C machine.

    Args:
        alpha: inclination of W about y_T (rad).
        d_T: origin of W in T (m), three values.
    """

    alpha: float = 0.0
    d_T: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not math.isfinite(self.alpha):
            raise ValueError(f"TcpKinematics.alpha must be finite, got {self.alpha!r}")
        d = tuple(float(x) for x in self.d_T)
        if len(d) != 3 or not all(math.isfinite(x) for x in d):
            raise ValueError(f"TcpKinematics.d_T must be three finite lengths (m), got {self.d_T!r}")
        object.__setattr__(self, "d_T", d)

    @classmethod
    def from_params(cls, p: fa.FiveAxisParams) -> "TcpKinematics":
        """The cone frame W of the cone-frustum test as the program frame."""
        return cls(p.alpha, tuple(fa.table_offset(p)))

    def joints(self, position: Any, tcp: Any = True) -> np.ndarray:
        """Joints (N, 5) for program positions ``position`` (N, 5) or (5,) (mm, deg).

        ``tcp``: True, False or a per-row mask (``Trajectory.tcp``): rows with G43.4 go
        through the kinematics, ``X = R_y(b) R_z(c) (R_y(alpha) p_W + d_T)`` with
        ``b = -B'``, ``c = C``; the others are machine coordinates (units and B' only).
        """
        P = np.atleast_2d(np.asarray(position, dtype=float))
        if P.shape[-1] != 5:
            raise ValueError(f"positions over x, y, z, B, C expected, got shape {P.shape}")
        b = fa.from_nc(np.radians(P[:, 3]))
        c = np.radians(P[:, 4])
        xyz = P[:, :3] * MM
        mask = np.broadcast_to(np.asarray(tcp, dtype=bool), (P.shape[0],))
        if mask.any():
            rows = np.flatnonzero(mask) if not mask.all() else slice(None)
            p_T = fa.work_to_table(xyz[rows], self.alpha, np.asarray(self.d_T))
            xyz = xyz.copy()
            xyz[rows] = fa.table_to_machine(b[rows], c[rows], p_T)
        return np.column_stack([xyz, b, c])

    def program(self, q: Any) -> np.ndarray:
        """The inverse of :meth:`joints` with G43.4: program positions (N, 5) (x, y, z of the
        tool tip in W in mm, B', C in deg) of joints ``q`` (N, 5) or (5,) (m, rad)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        b, c = q[:, 3], q[:, 4]
        p_W = fa.table_to_work(fa.machine_to_table(b, c, q[:, :3]), self.alpha, np.asarray(self.d_T))
        return np.column_stack([p_W / MM, np.degrees(fa.to_nc(b)), np.degrees(c)])

    def tool_axis(self, q: Any) -> np.ndarray:
        """Unit tool axis in W (N, 3) at joints ``q`` (N, 5): ``R_y(alpha)^T t_T(b, c)``."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return fa.table_to_work(fa.tool_axis_table(q[:, 3], q[:, 4]), self.alpha)


class JointCommands(NamedTuple):
    """Joint set points of an interpolated program, one row per NC tick: ``t`` (K,) s,
    ``position`` (K, 5) and the secant ``velocity`` (K, 5) in m, m/s, rad, rad/s (order
    :data:`JOINTS`, physical b), ``block`` (K,) the canonical block index, ``tcp`` (K,)."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    block: np.ndarray
    tcp: np.ndarray

    names = JOINTS


def joint_commands(trajectory: Any, kinematics: TcpKinematics, period: float | None = None) -> JointCommands:
    """The joint commands of an offline :class:`~mc_sim_nc.interpolator.Trajectory`: its
    positions through :meth:`TcpKinematics.joints` (per tick, G43.4 or not), velocities
    by the secant to the next tick (``period`` default: the trajectory's tick spacing)."""
    t = np.asarray(trajectory.t, dtype=float)
    tcp = np.zeros(t.shape, dtype=bool) if trajectory.tcp is None else np.asarray(trajectory.tcp, dtype=bool)
    q = kinematics.joints(trajectory.position, tcp)
    if period is None:
        period = float(t[1] - t[0]) if t.size > 1 else 1.0
    return JointCommands(t, q, fa.secant_rates(q, period), np.asarray(trajectory.block), tcp)
