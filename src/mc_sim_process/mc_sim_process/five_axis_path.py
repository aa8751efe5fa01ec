"""Five-axis geometry of paper C (Sato et al. 2014): cone frustum on a table-tilting B/C machine.

Spec C.2 (geometry), C.3 (frames and kinematics), C.4 (command generation), C.7 (ball
bar). Pure numpy, no ROS, no wall clock; every function is vectorised over arrays of the
path angle ``theta`` or of time samples.

Frames (spec C.3):

* **M** machine frame, tool axis +Z; the TCP (tool-tip centre) is at ``(X, Y, Z)``
  relative to the rotation centre ``O_R`` (the ideal intersection of the B and C axes).
* **T** C-table frame, origin ``O_R``, ``z_T`` = C axis; coincides with M at b = c = 0.
* **W** cone frame: origin at the centre of the TCP circle in the cone's bottom plane,
  ``z_W`` = cone axis; ``p_T = R_y(alpha) p_W + d_T`` with ``d_T = (0, d_y, d_z)``.
* table rotation ``p_M = R_y(b) R_z(c) p_T``; ``b``, ``c`` are the *physical* right-hand
  table rotations (rad).

The frame changes are public (:func:`work_to_table`, :func:`table_to_work`,
:func:`table_to_machine`, :func:`machine_to_table`, :func:`tool_axis_table`,
:func:`table_offset`): the IK and FK here and the NC's tool-centre-point control
(``mc_sim_nc.kinematics``) use the same functions.

NC sign convention: every array of this module holds the physical ``b``, and so does
``nc/setpoints`` (the axis commands the NC sends its drives, in the drives' convention). A
part program's B word is ``B' = -b`` (ISO 841 primed table axis); :func:`to_nc` /
:func:`from_nc` are the one place where that sign is applied, for B words read or written
(C keeps its sign: the spec maps B only).

Path (spec C.3, C.4): ``theta(t) = theta_0 - s(t) / R_TCP`` for CW (``+`` for CCW), ``s``
from rest with ``s'' = F / T_ramp`` for ``T_ramp`` and then ``s' = F``;
``P_W = (R cos theta, R sin theta, 0)``, tool axis ``t_W = (-sin beta cos theta,
-sin beta sin theta, cos beta)`` (parallel to the cone generatrix).

Arrays: ``(N,)`` per-axis time/angle series, ``(N, 3)`` vectors (last axis x, y, z),
``(N, 5)`` joint vectors in the order :data:`JOINTS` = x, y, z, b, c (m, m, m, rad, rad).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import numpy as np

from mc_sim_core.errors import ConfigError, McSimError
from mc_sim_core.params import from_mapping, param

#: Joint names (and column order) of the axis vectors and of ``nc/setpoints``.
JOINTS = ("x", "y", "z", "b", "c")

#: Allowed values of :attr:`FiveAxisParams.direction`.
DIRECTIONS = ("CW", "CCW")

#: Sign of the NC's B word relative to the physical b (B' = -b, ISO 841); used only by
#: :func:`to_nc` and :func:`from_nc`.
NC_B_SIGN = -1.0

#: Smallest allowed |beta - alpha| (deg): the path's smallest b, kept off the b = 0
#: singularity of the IK (c is undefined there).
MIN_B_MARGIN_DEG = 0.1

_DIRECTION_META = {"unit": "-", "doc": "path direction: CW (theta decreasing) or CCW",
                   "gt": None, "ge": None, "lt": None, "le": None, "kind": str}


class AxisRangeError(McSimError, ValueError):
    """The inverse kinematics needs a b outside the machine's B range.

    Attributes:
        b_min, b_max: the extreme b of the requested path (rad).
        limits: ``(B_min, B_max)`` of the machine (rad).
    """

    def __init__(self, b_min: float, b_max: float, limits: tuple[float, float]) -> None:
        self.b_min, self.b_max, self.limits = b_min, b_max, limits
        super().__init__(
            f"five-axis IK: the path needs b in [{math.degrees(b_min):.4f}, {math.degrees(b_max):.4f}] deg, outside "
            f"the B range [{math.degrees(limits[0]):g}, {math.degrees(limits[1]):g}] deg (B_min_deg, B_max_deg)")


# --------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FiveAxisParams:
    """Cone-frustum geometry, cutting conditions and command generation (spec C.2, C.4).

    Lengths in m, times in s, feed in m/s; ``*_deg`` angles in degrees (the radian values
    are properties), ``n_rpm`` in rpm. Build from ``config/five_axis/cone_frustum.yaml``
    with :func:`load_cone_frustum` or from a mapping with :meth:`from_config`.
    """

    beta_deg: float = param("deg", "cone half apex angle beta", gt=0, lt=45)
    alpha_deg: float = param("deg", "inclination alpha of the cone axis about y_T", ge=0, lt=45)
    R_TCP: float = param("m", "TCP circle radius in the cone's bottom plane z_W = 0", gt=0, le=1)
    d_y: float = param("m", "offset of the W origin along y_T", ge=-1, le=1)
    d_z: float = param("m", "offset of the W origin along z_T", ge=-1, le=1)
    R_t: float = param("m", "tool radius", gt=0, le=0.05)
    z: int = param("-", "number of flutes", ge=1, le=64, kind=int)
    n_rpm: float = param("rpm", "spindle speed", gt=0, le=100000)
    F: float = param("m/s", "feed, TCP speed relative to the workpiece", gt=0, le=1)
    a_p: float = param("m", "axial depth of cut (upper profile plane z_W = a_p)", gt=0, le=0.05)
    theta_0_deg: float = param("deg", "start angle of the path from +x_W", ge=-360, le=360)
    T_ramp: float = param("s", "ramp time of the path parameter (s'' = F / T_ramp)", gt=0, le=10)
    n_rev: float = param("-", "revolutions of the path", gt=0, le=100)
    T_ipo: float = param("s", "interpolation period of the IK points", gt=0, le=0.1)
    dt_servo: float = param("s", "servo step of the linear hold (T_ipo / dt_servo whole)", gt=0, le=0.1)
    t_eval: float = param("s", "evaluation starts after this time", ge=0, le=1000)
    B_min_deg: float = param("deg", "B travel, lower limit (physical b)", ge=-180, le=180)
    B_max_deg: float = param("deg", "B travel, upper limit (physical b)", ge=-180, le=180)
    direction: str = dataclasses.field(default="CW", metadata=_DIRECTION_META)

    # ---- derived values ---------------------------------------------------------------
    @property
    def beta(self) -> float:
        """Cone half apex angle (rad)."""
        return math.radians(self.beta_deg)

    @property
    def alpha(self) -> float:
        """Inclination of the cone axis about y_T (rad)."""
        return math.radians(self.alpha_deg)

    @property
    def theta_0(self) -> float:
        """Start angle of the path (rad)."""
        return math.radians(self.theta_0_deg)

    @property
    def b_limits(self) -> tuple[float, float]:
        """``(B_min, B_max)`` of the physical b (rad)."""
        return math.radians(self.B_min_deg), math.radians(self.B_max_deg)

    @property
    def sense(self) -> float:
        """d theta / d s times R_TCP: -1 for CW, +1 for CCW."""
        return -1.0 if self.direction == "CW" else 1.0

    @property
    def f_z(self) -> float:
        """Feed per flute F / (n z) (m)."""
        return self.F * 60.0 / (self.n_rpm * self.z)

    @property
    def tooth_period(self) -> float:
        """Tooth-passing period 60 / (n z) (s)."""
        return 60.0 / (self.n_rpm * self.z)

    @property
    def period(self) -> float:
        """Time of one revolution at feed F, 2 pi R_TCP / F (s)."""
        return 2.0 * math.pi * self.R_TCP / self.F

    @property
    def path_length(self) -> float:
        """Arc length of the whole path, n_rev 2 pi R_TCP (m)."""
        return self.n_rev * 2.0 * math.pi * self.R_TCP

    @property
    def duration(self) -> float:
        """Time to travel :attr:`path_length` from rest (ramp included) (s)."""
        return time_at_length(self, self.path_length)

    @property
    def steps_per_tick(self) -> int:
        """Servo steps per interpolation period, T_ipo / dt_servo (whole number)."""
        return int(round(self.T_ipo / self.dt_servo))

    @classmethod
    def from_config(cls, mapping: Any, source: str, prefix: str = "") -> "FiveAxisParams":
        """Validate a mapping whose keys are the fields and build the parameters.

        Raises:
            ConfigError: unknown or missing key, wrong type, out-of-range value, an unknown
                ``direction``, or a failed cross-field check (:meth:`check`); the message
                names ``source``, the key and the allowed range.
        """
        if not isinstance(mapping, Mapping):
            raise ConfigError(source, prefix or "(top level)",
                              f"expected a mapping of five-axis parameters, got {type(mapping).__name__}")
        rest = dict(mapping)
        direction = rest.pop("direction", "CW")
        _check_direction(direction, source, _key(prefix, "direction"))
        obj = from_mapping(cls, rest, source, prefix)  # runs check() with direction = CW
        obj = dataclasses.replace(obj, direction=direction)
        obj.check(source, prefix)
        return obj

    def check(self, source: str, prefix: str = "") -> None:
        """Cross-field checks (raise ConfigError naming the key and what is allowed)."""
        _check_direction(self.direction, source, _key(prefix, "direction"))
        if not self.B_min_deg < self.B_max_deg:
            raise ConfigError(source, _key(prefix, "B_max_deg"),
                              f"{self.B_max_deg!r} deg must exceed B_min_deg = {self.B_min_deg!r} deg "
                              "(allowed: (B_min_deg, 180])")
        b_lo, b_hi = abs(self.beta_deg - self.alpha_deg), self.beta_deg + self.alpha_deg
        if b_lo < MIN_B_MARGIN_DEG:
            raise ConfigError(source, _key(prefix, "alpha_deg"),
                              f"{self.alpha_deg!r} deg is within {MIN_B_MARGIN_DEG:g} deg of beta_deg = "
                              f"{self.beta_deg!r} deg: the path would pass the b = 0 singularity of the IK "
                              f"(allowed: |alpha - beta| >= {MIN_B_MARGIN_DEG:g} deg)")
        if not (self.B_min_deg <= b_lo and b_hi <= self.B_max_deg):
            raise ConfigError(source, _key(prefix, "B_max_deg" if b_hi > self.B_max_deg else "B_min_deg"),
                              f"the path needs b in [{b_lo:g}, {b_hi:g}] deg (|beta - alpha| .. beta + alpha), "
                              f"outside the B range [{self.B_min_deg:g}, {self.B_max_deg:g}] deg")
        if not self.R_t < self.R_TCP * math.cos(self.beta) - self.a_p * math.sin(self.beta):
            raise ConfigError(source, _key(prefix, "R_t"),
                              f"{self.R_t!r} m leaves no cone: allowed (0, R_TCP cos(beta) - a_p sin(beta))")
        if self.a_p * math.tan(self.beta) >= self.R_TCP:
            raise ConfigError(source, _key(prefix, "a_p"),
                              f"{self.a_p!r} m reaches the cone apex: allowed (0, R_TCP / tan(beta))")
        ratio = self.T_ipo / self.dt_servo
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
            raise ConfigError(source, _key(prefix, "dt_servo"),
                              f"{self.dt_servo!r} s must divide T_ipo = {self.T_ipo!r} s into a whole number "
                              "of servo steps (allowed: T_ipo / k, k = 1, 2, ...)")


def _key(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _check_direction(value: Any, source: str, key: str) -> None:
    if value not in DIRECTIONS:
        raise ConfigError(source, key, f"expected one of {', '.join(DIRECTIONS)}, got {value!r}")


def load_cone_frustum(path: str | Path) -> FiveAxisParams:
    """The parameters of ``config/five_axis/cone_frustum.yaml`` (flat mapping, keys = the
    fields of :class:`FiveAxisParams`).

    Raises:
        ConfigError: a missing, unreadable or malformed file, or any refused value; the
            message names the file, the key and the allowed range.
    """
    from mc_sim_core.yamlio import load_yaml

    return FiveAxisParams.from_config(load_yaml(path), str(path))


# --------------------------------------------------------------------------------------
# NC sign convention (the one interface)
# --------------------------------------------------------------------------------------
def to_nc(b: Any) -> Any:
    """NC B word from the physical table rotation: ``B' = -b`` (rad in, rad out; any shape)."""
    return NC_B_SIGN * np.asarray(b, dtype=float) if np.ndim(b) else NC_B_SIGN * float(b)


def from_nc(B: Any) -> Any:
    """Physical table rotation from the NC B word: ``b = -B'`` (rad; any shape)."""
    return NC_B_SIGN * np.asarray(B, dtype=float) if np.ndim(B) else NC_B_SIGN * float(B)


# --------------------------------------------------------------------------------------
# Rotations (vectorised over the leading axis)
# --------------------------------------------------------------------------------------
def _rot_y(a: Any, v: np.ndarray) -> np.ndarray:
    """``R_y(a) v`` for ``v`` of shape (N, 3) and ``a`` scalar or (N,) (rad)."""
    ca, sa = np.cos(a), np.sin(a)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([ca * x + sa * z, y, -sa * x + ca * z], axis=-1)


def _rot_z(a: Any, v: np.ndarray) -> np.ndarray:
    """``R_z(a) v`` for ``v`` of shape (N, 3) and ``a`` scalar or (N,) (rad)."""
    ca, sa = np.cos(a), np.sin(a)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([ca * x - sa * y, sa * x + ca * y, z], axis=-1)


def table_offset(p: FiveAxisParams) -> np.ndarray:
    """``d_T = (0, d_y, d_z)`` (m): the origin of W in the table frame T."""
    return np.array([0.0, p.d_y, p.d_z])


# The four frame changes (spec C.3), vectorised over the leading axis of ``v`` (N, 3) and
# of the angles (scalar or (N,), rad): the one definition the IK, the FK and the NC's
# tool-centre-point control (mc_sim_nc.kinematics) share.
def work_to_table(v: np.ndarray, alpha: Any, d_T: Any = None) -> np.ndarray:
    """W to T: ``p_T = R_y(alpha) p_W + d_T`` (a direction: ``d_T`` None, rotation only)."""
    out = _rot_y(alpha, v)
    return out if d_T is None else out + d_T


def table_to_work(v: np.ndarray, alpha: Any, d_T: Any = None) -> np.ndarray:
    """T to W: ``p_W = R_y(alpha)^T (p_T - d_T)`` (a direction: ``d_T`` None)."""
    return _rot_y(-alpha, v if d_T is None else v - d_T)


def table_to_machine(b: Any, c: Any, v: np.ndarray) -> np.ndarray:
    """T to M by the table rotation: ``p_M = R_y(b) R_z(c) p_T`` (b, c physical, rad)."""
    return _rot_y(b, _rot_z(c, v))


def machine_to_table(b: Any, c: Any, v: np.ndarray) -> np.ndarray:
    """M to T: ``p_T = R_z(c)^T R_y(b)^T p_M`` (b, c physical, rad)."""
    return _rot_z(-c, _rot_y(-b, v))


def tool_axis_table(b: Any, c: Any) -> np.ndarray:
    """The tool axis e_z of M seen in T at table angles b, c (rad):
    ``t_T = R_z(c)^T R_y(b)^T e_z = (-sin b cos c, sin b sin c, cos b)`` (N, 3)."""
    b, c = np.broadcast_arrays(np.atleast_1d(np.asarray(b, dtype=float)), np.atleast_1d(np.asarray(c, dtype=float)))
    sb = np.sin(b)
    return np.stack([-sb * np.cos(c), sb * np.sin(c), np.cos(b)], axis=-1)


# --------------------------------------------------------------------------------------
# Path in W and kinematics (spec C.3)
# --------------------------------------------------------------------------------------
class Pose(NamedTuple):
    """TCP and unit tool axis in the W frame: ``P_W`` (N, 3) m, ``t_W`` (N, 3) -."""

    P_W: np.ndarray
    t_W: np.ndarray


class AxisPositions(NamedTuple):
    """Axis positions, each (N,): X, Y, Z (m, TCP relative to O_R in M), b, c (rad, physical)."""

    X: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def stack(self) -> np.ndarray:
        """The joint vectors (N, 5) in the order :data:`JOINTS`."""
        return np.stack([self.X, self.Y, self.Z, self.b, self.c], axis=-1)

    @classmethod
    def from_stack(cls, q: np.ndarray) -> "AxisPositions":
        """From joint vectors (N, 5) in the order :data:`JOINTS`."""
        q = np.asarray(q, dtype=float)
        return cls(q[..., 0], q[..., 1], q[..., 2], q[..., 3], q[..., 4])


def tcp_path_w(p: FiveAxisParams, theta: Any) -> Pose:
    """Nominal TCP and tool axis in W at path angles ``theta`` (rad, (N,)), spec C.3."""
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    cb, sb = math.cos(p.beta), math.sin(p.beta)
    ct, st = np.cos(th), np.sin(th)
    P_W = np.stack([p.R_TCP * ct, p.R_TCP * st, np.zeros_like(th)], axis=-1)
    t_W = np.stack([-sb * ct, -sb * st, np.full_like(th, cb)], axis=-1)
    return Pose(P_W, t_W)


def inverse_kinematics(p: FiveAxisParams, pose: Pose, check_range: bool = True) -> AxisPositions:
    """Axis positions for TCP poses in W (spec C.3 IK), vectorised over N poses.

    ``b = arccos(t_T,z)`` on the branch ``b >= 0``; ``c = atan2(t_T,y, -t_T,x)`` unwrapped
    along the array (continuous, starting in (-pi, pi]); ``[X, Y, Z] = R_y(b) R_z(c) p_T``.

    Raises:
        AxisRangeError: with ``check_range``, when some b is outside [B_min, B_max].
    """
    P_W = np.atleast_2d(np.asarray(pose.P_W, dtype=float))
    t_W = np.atleast_2d(np.asarray(pose.t_W, dtype=float))
    p_T = work_to_table(P_W, p.alpha, table_offset(p))
    t_T = work_to_table(t_W, p.alpha)
    t_T = t_T / np.linalg.norm(t_T, axis=-1, keepdims=True)
    b = np.arccos(np.clip(t_T[:, 2], -1.0, 1.0))
    c = np.unwrap(np.arctan2(t_T[:, 1], -t_T[:, 0]))
    if check_range:
        lo, hi = p.b_limits
        if b.size and (b.min() < lo or b.max() > hi):
            raise AxisRangeError(float(b.min()), float(b.max()), (lo, hi))
    M = table_to_machine(b, c, p_T)
    return AxisPositions(M[:, 0], M[:, 1], M[:, 2], b, c)


def axis_commands(p: FiveAxisParams, theta: Any) -> AxisPositions:
    """IK of the nominal path at path angles ``theta`` (rad, (N,)): X, Y, Z (m), b, c (rad)."""
    return inverse_kinematics(p, tcp_path_w(p, theta))


def forward_kinematics(p: FiveAxisParams, X: Any, Y: Any, Z: Any, b: Any, c: Any) -> Pose:
    """TCP and tool axis in W from (actual) axis positions (spec C.3 FK), each (N,).

    ``p_T = R_z(c)^T R_y(b)^T [X, Y, Z]``, ``t_T = (-sin b cos c, sin b sin c, cos b)``,
    ``P_W = R_y(alpha)^T (p_T - d_T)``, ``t_W = R_y(alpha)^T t_T``. X, Y, Z in m, b, c in
    rad (physical). Returns ``P_W`` (N, 3) m and the unit ``t_W`` (N, 3).
    """
    X, Y, Z, b, c = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (X, Y, Z, b, c))
    M = np.stack(np.broadcast_arrays(X, Y, Z), axis=-1)
    p_T = machine_to_table(b, c, M)
    t_T = tool_axis_table(b, c)
    return Pose(table_to_work(p_T, p.alpha, table_offset(p)), table_to_work(t_T, p.alpha))


def tool_axis_in_machine(b: Any, c: Any, t_T: np.ndarray) -> np.ndarray:
    """``R_y(b) R_z(c) t_T`` (N, 3): equals e_z when (b, c) is the IK of ``t_T`` (spec C.3 check)."""
    return table_to_machine(np.asarray(b, dtype=float), np.asarray(c, dtype=float), np.atleast_2d(t_T))


def tool_axis_in_table(p: FiveAxisParams, t_W: np.ndarray) -> np.ndarray:
    """``t_T = R_y(alpha) t_W`` (N, 3)."""
    return work_to_table(np.atleast_2d(np.asarray(t_W, dtype=float)), p.alpha)


def reversal_angles(theta: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Path angles (rad) where ``q(theta)`` changes direction: zeros of the finite
    difference of ``q`` along the samples, placed by linear interpolation of the
    central difference between the two samples around each sign change. ``theta`` and
    ``q`` (N,), sampled densely and in path order; exact zeros are counted once."""
    th = np.asarray(theta, dtype=float)
    dq = np.diff(np.asarray(q, dtype=float))
    mid = 0.5 * (th[1:] + th[:-1])
    s = np.sign(dq)
    nz = s != 0
    s, dq, mid = s[nz], dq[nz], mid[nz]
    idx = np.nonzero(s[1:] != s[:-1])[0]
    w = dq[idx] / (dq[idx] - dq[idx + 1])
    return mid[idx] + w * (mid[idx + 1] - mid[idx])


# --------------------------------------------------------------------------------------
# Command generation (spec C.4)
# --------------------------------------------------------------------------------------
def time_at_length(p: FiveAxisParams, s: float) -> float:
    """Time (s) at which the ramped path parameter reaches arc length ``s`` (m, >= 0): the
    inverse of :func:`path_parameter`."""
    s_ramp = 0.5 * p.F * p.T_ramp
    if s <= s_ramp:
        return math.sqrt(2.0 * s * p.T_ramp / p.F)
    return p.T_ramp + (s - s_ramp) / p.F


def path_parameter(p: FiveAxisParams, t: Any) -> tuple[np.ndarray, np.ndarray]:
    """Arc length ``s(t)`` (m) and speed ``s'(t)`` (m/s) at times ``t`` (s, (N,)).

    From rest at t = 0: ``s = F t^2 / (2 T_ramp)`` for ``0 <= t <= T_ramp``, then
    ``s = F T_ramp / 2 + F (t - T_ramp)``; ``s = 0`` for ``t < 0``.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    a = p.F / p.T_ramp
    tc = np.clip(t, 0.0, p.T_ramp)
    s = 0.5 * a * tc * tc + p.F * np.maximum(t - p.T_ramp, 0.0)
    v = a * tc
    return s, v


def path_angle(p: FiveAxisParams, t: Any) -> np.ndarray:
    """Path angle ``theta(t) = theta_0 -/+ s(t) / R_TCP`` (rad, (N,)); minus for CW."""
    s, _ = path_parameter(p, t)
    return p.theta_0 + p.sense * s / p.R_TCP


class Commands(NamedTuple):
    """IK points at the interpolation ticks ``t_i = i T_ipo``, i = 0..N (all (N+1,) or (N+1, 5))."""

    t: np.ndarray  #: tick times (s)
    theta: np.ndarray  #: path angle (rad)
    q: np.ndarray  #: joint positions x, y, z (m), b, c (rad), physical b


def interpolation_ticks(p: FiveAxisParams) -> np.ndarray:
    """Tick times ``t_i = i T_ipo`` (s), i = 0..N, N = ceil(duration / T_ipo)."""
    n = int(math.ceil(p.duration / p.T_ipo - 1e-9))
    return np.arange(n + 1, dtype=float) * p.T_ipo


def commands(p: FiveAxisParams, t: Any | None = None) -> Commands:
    """IK of the ramped path at the interpolation ticks (default :func:`interpolation_ticks`)
    or at the given times ``t`` (s, (N,))."""
    t = interpolation_ticks(p) if t is None else np.atleast_1d(np.asarray(t, dtype=float))
    theta = path_angle(p, t)
    return Commands(t, theta, axis_commands(p, theta).stack())


class HoldSegments(NamedTuple):
    """Linear hold of the IK points: what ``nc/setpoints`` carries at every tick.

    Row i is published at tick ``t_i = i T_ipo`` and holds for servo steps
    ``k = i M .. (i+1) M - 1`` (``M = steps_per_tick``), i.e. ``t in [t_i, t_{i+1})``:
    ``q_ref(k) = position[i] + velocity[i] (k - i M) dt``. The last row (the last IK
    point) has velocity 0 and holds from then on.
    """

    t: np.ndarray  #: tick times t_i (s), (N+1,)
    names: tuple  #: joint names, :data:`JOINTS`
    position: np.ndarray  #: q_i = IK(theta(t_i)) (N+1, 5), m and rad (physical b)
    velocity: np.ndarray  #: secant (q_{i+1} - q_i) / T_ipo (N+1, 5), m/s and rad/s; last row 0
    steps_per_tick: int  #: M = T_ipo / dt servo steps per tick
    dt: float  #: servo step (s)


def secant_rates(q: np.ndarray, period: float) -> np.ndarray:
    """Secant rates of points one ``period`` (s) apart along the first axis:
    ``v_i = (q_{i+1} - q_i) / period``, the last row 0 (the last point held); same shape as
    ``q``. The rate the NC sends with each point (:func:`linear_hold`)."""
    q = np.asarray(q, dtype=float)
    v = np.zeros_like(q)
    v[:-1] = (q[1:] - q[:-1]) / period
    return v


def linear_hold(p: FiveAxisParams, cmd: Commands | None = None, dt: float | None = None) -> HoldSegments:
    """Per-axis ``(q0, v)`` segments of the linear hold between the 1 ms IK points.

    Tick/segment alignment: the message of tick i (time ``t_i = i T_ipo``) carries the IK
    point ``q_i`` and the secant velocity ``v_i = (q_{i+1} - q_i) / T_ipo``; it takes
    effect at servo step ``k = i M`` (``M = T_ipo / dt``, ``step_index(t_i, dt) = i M``)
    and holds for ``k = i M .. (i+1) M - 1``. A drive following ``q_i + v_i j dt``,
    ``j = k - i M = 0..M-1``, reproduces the linear interpolation of the IK points: at
    ``j = 0`` exactly ``q_i``, and at ``j = M`` (the next tick's first step) exactly
    ``q_{i+1}`` (to rounding), with no delay: the reference at ``t_i`` is the IK at ``t_i``.
    The message of tick i needs ``q_{i+1}``: the NC interpolates one tick ahead, which it
    can since the path is known in advance. After the last point the hold is constant.

    Args:
        cmd: IK points at the ticks (default :func:`commands` of ``p``); the ticks must
            be ``i T_ipo``.
        dt: servo step (s); default ``p.dt_servo``; ``T_ipo / dt`` must be whole.
    """
    cmd = commands(p) if cmd is None else cmd
    dt = p.dt_servo if dt is None else float(dt)
    ratio = p.T_ipo / dt
    m = int(round(ratio))
    if m < 1 or abs(ratio - m) > 1e-6 * ratio:
        raise ValueError(f"servo step dt = {dt!r} s does not divide T_ipo = {p.T_ipo!r} s into whole steps")
    q = np.asarray(cmd.q, dtype=float)
    return HoldSegments(np.asarray(cmd.t, dtype=float), JOINTS, q, secant_rates(q, p.T_ipo), m, dt)


def hold_reference(seg: HoldSegments, k: Any) -> np.ndarray:
    """Reference ``q_ref`` (K, 5) at servo steps ``k`` (int, (K,)), ``k >= 0``: segment
    ``i = min(k // M, N)``, ``q_i + v_i (k - i M) dt``."""
    k = np.atleast_1d(np.asarray(k, dtype=np.int64))
    i = np.minimum(k // seg.steps_per_tick, seg.position.shape[0] - 1)
    j = (k - i * seg.steps_per_tick).astype(float)
    return seg.position[i] + seg.velocity[i] * (j * seg.dt)[:, None]


def evaluation_window(p: FiveAxisParams, t_end: float) -> tuple[float, float]:
    """The window a run is judged in (s), by the summary, the tests and the figures alike:
    from ``t_eval`` (the start ramp's transient gone) for one revolution of the path, or to
    the end of the run or of the path if that comes first. One revolution: the surface is
    cut once (1.1 revolutions cut the first 0.1 again), and the path's end (a stop without
    deceleration ramp) stays outside."""
    return p.t_eval, min(t_end, p.t_eval + p.period, p.duration)


# --------------------------------------------------------------------------------------
# Ball bar and TCP deviation (spec C.7)
# --------------------------------------------------------------------------------------
class BallBar(NamedTuple):
    """Ball-bar output and normal deviation of the TCP, each (N,)."""

    theta: np.ndarray  #: angle of the TCP about z_W from +x_W, unwrapped (rad)
    L: np.ndarray  #: ball-bar length |P_W| (m)
    dL: np.ndarray  #: L - R_TCP (m)
    d_n: np.ndarray  #: TCP deviation along e_n = e_r cos(beta) + e_z sin(beta) (m)


def ball_bar_from_pose(p: FiveAxisParams, P_W: np.ndarray) -> BallBar:
    """Ball bar and normal deviation from TCP positions in W (N, 3), m.

    ``L = |P_W|`` (table ball at the W origin), ``dL = L - R_TCP``. ``d_n`` is the
    deviation of the TCP from the nominal TCP cone ``rho = R_TCP - z tan(beta)`` along its
    normal ``e_n`` at the TCP's own angle: ``d_n = (rho_P - R_TCP) cos(beta) + P_z sin(beta)``
    (positive away from the cone axis). A motion along the tool axis leaves ``d_n``
    unchanged but moves ``dL`` by about ``-e sin(beta)`` (spec C.7, C.11.5).
    """
    P = np.atleast_2d(np.asarray(P_W, dtype=float))
    rho = np.hypot(P[:, 0], P[:, 1])
    L = np.sqrt(rho * rho + P[:, 2] * P[:, 2])
    theta = np.unwrap(np.arctan2(P[:, 1], P[:, 0]))
    d_n = (rho - p.R_TCP) * math.cos(p.beta) + P[:, 2] * math.sin(p.beta)
    return BallBar(theta, L, L - p.R_TCP, d_n)


def ball_bar(p: FiveAxisParams, X: Any, Y: Any, Z: Any, b: Any, c: Any) -> BallBar:
    """Ball bar ``L``, ``dL`` and the normal deviation from actual axis positions (FK),
    each input (N,) in m / rad."""
    return ball_bar_from_pose(p, forward_kinematics(p, X, Y, Z, b, c).P_W)


# --------------------------------------------------------------------------------------
# The NC of the cone-frustum test (what nc_program plays, tick by tick)
# --------------------------------------------------------------------------------------
def first_direction(rate: np.ndarray) -> int:
    """The sign (-1 or +1) of the first non-zero commanded rate of one axis, 0 if it never
    moves: the direction its compensators start in (spec C.6, revised start state)."""
    nz = np.flatnonzero(np.asarray(rate) != 0.0)
    return int(np.sign(rate[nz[0]])) if nz.size else 0


class PathProgram:
    """The cone-frustum path as an NC program: at tick ``i`` (time ``i T_ipo``) the
    ``nc/setpoints`` values of :func:`linear_hold` row ``min(i, N)``.

    ``values(i)`` -> ``{"nc.<a>_set": q_i (m or rad), "nc.<a>_rate": v_i (m/s or rad/s)}``
    for the joints x, y, z, b, c (physical b). The engine and the ``nc_program`` node call
    the same method, so both feed the axes identical set points. :attr:`start` and
    :attr:`start_direction` are each axis's first set point and first commanded direction
    (-1, 0, +1): the axes start at rest there, compensators at that direction's level.

    Args:
        p: validated parameters; ``T_ipo`` must be the communication step and ``dt_servo``
            the integration step of the run (the scenario loader sets both).
    """

    def __init__(self, p: FiveAxisParams) -> None:
        self.params = p
        self.hold = linear_hold(p)
        self.start = {a: float(self.hold.position[0, j]) for j, a in enumerate(JOINTS)}
        self.start_direction = {a: first_direction(self.hold.velocity[:, j]) for j, a in enumerate(JOINTS)}

    def values(self, i: int) -> dict[str, float]:
        """Set points of tick ``i`` (>= 0); after the last IK point the last one, held."""
        row = min(int(i), self.hold.position.shape[0] - 1)
        q, v = self.hold.position[row], self.hold.velocity[row]
        out = {f"nc.{a}_set": float(q[j]) for j, a in enumerate(JOINTS)}
        out.update({f"nc.{a}_rate": float(v[j]) for j, a in enumerate(JOINTS)})
        return out


def truth_signals(p: FiveAxisParams, X: Any, Y: Any, Z: Any, b: Any, c: Any) -> dict[str, np.ndarray]:
    """Ground truth of actual axis positions (each (N,)), elementwise (the same numbers for
    one sample or a whole run): the TCP ``truth.tcp_x/y/z`` (m) and the unit tool axis
    ``truth.tool_x/y/z`` in W (FK), the ball-bar length ``truth.L``, ``truth.dL`` = L -
    R_TCP and the deviation along the surface normal ``truth.d_n`` (m, spec C.7)."""
    pose = forward_kinematics(p, X, Y, Z, b, c)
    P, t = pose.P_W, pose.t_W
    rho = np.hypot(P[:, 0], P[:, 1])
    L = np.sqrt(rho * rho + P[:, 2] * P[:, 2])
    out = {f"truth.tcp_{k}": P[:, i] for i, k in enumerate("xyz")}
    out.update({f"truth.tool_{k}": t[:, i] for i, k in enumerate("xyz")})
    out["truth.L"] = L
    out["truth.dL"] = L - p.R_TCP
    out["truth.d_n"] = (rho - p.R_TCP) * math.cos(p.beta) + P[:, 2] * math.sin(p.beta)
    return out
