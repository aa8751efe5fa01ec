"""Milling process model of paper A (Konrad & Isermann 1994): border-line chip thickness.

Spec sections A.2 (coordinates), A.3.1-A.3.5 (tooth kinematics, border-line algorithm,
Kienzle forces, decomposition). Pure numpy + numba; no ROS, no wall clock.

Conventions (spec A.3.1, kept exactly):

* tooth ``i = 1..z`` (1-based in every public API) has angle
  ``phi_i = phi_SH + (i-1) 2 pi / z`` and edge position
  ``x_i = x_A - r_i sin(phi_i)``, ``y_i = y_A - r_i cos(phi_i)`` with
  ``x_A = x_T + x_A0``, ``y_A = y_A0``;
* the cutting half is ``phi_i in (pi, 2 pi)`` (``sin(phi_i) < 0``); teeth enter at
  ``y = y_W`` and leave at ``y = 0`` (spindle M03);
* teeth pass a fixed angle in the order z, z-1, ..., 1: the **successor of tooth i is
  tooth i-1** and its predecessor is tooth i+1 (tooth z follows tooth 1).

Internally row ``i-1`` of the ``teeth`` array is tooth ``i``.

State (all float64, allocation-free kernel):

* ``xb[j]``, ``j = 0..N``, ``N = round(y_W/dy)``: x of the border line at ``y_j = j dy``
  (m), initialised to 0 (unmachined rectangular face) and never decreasing.
* ``teeth[z, NCOL]``: one row per tooth, columns ``COL_*`` below.

Kernel API: :func:`step` (one sample step, spec A.3.2 steps 1-4 + A.3.3 + A.3.4) with a
flat parameter tuple from :func:`kernel_params`; :func:`run_prescribed` runs ``step`` in
a compiled loop with prescribed kinematics (tests, benchmarks). Python API:
:class:`MillingProcess`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from mc_sim_core.errors import ConfigError, SimulationError
from mc_sim_core.jit import inline_kernel, kernel
from mc_sim_core.params import as_jit, check_value, from_mapping, param, range_text
from mc_sim_process.kienzle import KienzleMaterial

# --------------------------------------------------------------------------------------
# Column layout of the per-tooth state array ``teeth[z, NCOL]``.
# --------------------------------------------------------------------------------------
COL_R = 0  #: tooth radius r_i (m), including radial run-out
COL_BROKEN = 1  #: 1.0 if the tooth is broken (skips steps 2-4, carries no force)
COL_COS_OFF = 2  #: cos((i-1) 2 pi / z), constant
COL_SIN_OFF = 3  #: sin((i-1) 2 pi / z), constant
COL_X = 4  #: edge x at the latest step x_i(k) (m); "previous" position for step k+1
COL_Y = 5  #: edge y at the latest step y_i(k) (m)
COL_XP = 6  #: edge x one step earlier x_i(k-1) (m)
COL_YP = 7  #: edge y one step earlier y_i(k-1) (m)
COL_FZ = 8  #: actual feed (chip depth in x) f_z,i(k) (m)
COL_H = 9  #: chip thickness h_i(k) (m)
COL_FC = 10  #: cutting force F_c,i (N)
COL_FF = 11  #: feed force F_f,i (N)
COL_FP = 12  #: passive force F_p,i (N)
COL_INCUT = 13  #: 1.0 if in penetration at step k (f_z,i(k) > 0)
COL_FZ_RUN = 14  #: running max of f_z over the current pass (m)
COL_H_RUN = 15  #: running max of h over the current pass (m)
COL_FC_RUN = 16  #: running max of F_c over the current pass (N)
COL_NCUT_RUN = 17  #: number of in-cut steps in the current pass
COL_FZ_PASS = 18  #: max f_z of the last completed pass (m)
COL_H_PASS = 19  #: max h of the last completed pass (m)
COL_FC_PASS = 20  #: max F_c of the last completed pass (N)
COL_NCUT_PASS = 21  #: number of in-cut steps of the last completed pass
COL_PASS_DONE = 22  #: 1.0 only in the step in which the tooth left the material
COL_PASSES = 23  #: number of completed passes so far
NCOL = 24

#: Names of the columns, index -> name (for logs and finite checks).
COLUMN_NAMES = (
    "r", "broken", "cos_off", "sin_off", "x", "y", "x_prev", "y_prev", "f_z", "h",
    "F_c", "F_f", "F_p", "in_cut", "f_z_run_max", "h_run_max", "F_c_run_max",
    "n_cut_run", "f_z_pass_max", "h_pass_max", "F_c_pass_max", "n_cut_pass",
    "pass_done", "passes",
)
assert len(COLUMN_NAMES) == NCOL

#: Indices of the ``out`` vector written by :func:`step`.
OUT_FX, OUT_FY, OUT_FZ, OUT_M = 0, 1, 2, 3
N_OUT = 4

#: Columns of a pass record written by :func:`run_prescribed`.
PASS_T, PASS_TOOTH, PASS_FZ, PASS_H, PASS_FC, PASS_NCUT, PASS_XA = range(7)
N_PASS_COLS = 7

_MAX_CELLS = 10_000_000  # 80 MB border line: y_W = 10 m at 1 um
MAX_TEETH = 64  # the kernel keeps a 64-bit mask of the teeth whose chord updates x_B


# --------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MillingScalars:
    """Scalar keys of the ``milling`` config section (validated by from_mapping)."""

    a_p: float = param("m", "back engagement (axial depth of cut)", gt=0, le=0.1)
    y_W: float = param("m", "workpiece width in y (the machined face spans 0 <= y <= y_W; 10 m: the border-line "
                       "cell limit at dy = 1 um)", gt=0, le=10)
    x_A0: float = param("m", "initial cutter-axis x (cutter must start outside: x_A0 + max r_i < 0)", ge=-10, le=10)
    y_A0: float = param("m", "cutter-axis y (constant: only x is fed)", ge=-10, le=10)
    kappa_deg: float = param("deg", "tool cutting-edge angle kappa (90 for end milling)", gt=0, le=90, default=90.0)
    dy: float = param("m", "border-line resolution in y (must divide y_W)", gt=0, le=0.1, default=1e-6)


def _same(name: str) -> Any:
    """A fresh dataclass field with the default and schema of ``MillingScalars.name``."""
    f = MillingScalars.__dataclass_fields__[name]
    if f.default is dataclasses.MISSING:
        return dataclasses.field(metadata=f.metadata)
    return dataclasses.field(default=f.default, metadata=f.metadata)


_RADII_META = {"unit": "m", "doc": "per-tooth radii r_1..r_z incl. radial run-out (z = number of entries >= 1)",
               "gt": 0.0, "ge": None, "lt": None, "le": 1.0, "kind": float}
_MATERIAL_META = {"unit": "-", "doc": "Kienzle constants (KienzleMaterial, config/materials.yaml)",
                  "gt": None, "ge": None, "lt": None, "le": None, "kind": object}


@dataclass(frozen=True)
class MillingParams:
    """Parameters of the milling process model (spec A.2, A.3, A.7).

    Angles: ``kappa_deg`` is in **degrees** (the only non-radian angle; it is a tool
    geometry constant, written in degrees in every catalogue). Lengths in m; the kernel
    converts ``a_p`` and ``h`` to mm for the Kienzle law.

    Build from a config mapping with :meth:`from_config` (``radii`` is a list and
    ``material`` a separate object, so :func:`mc_sim_core.params.from_mapping` is not
    used on this class directly).
    """

    a_p: float = _same("a_p")
    y_W: float = _same("y_W")
    x_A0: float = _same("x_A0")
    y_A0: float = _same("y_A0")
    radii: tuple = dataclasses.field(metadata=_RADII_META)
    material: KienzleMaterial = dataclasses.field(metadata=_MATERIAL_META)
    kappa_deg: float = _same("kappa_deg")
    dy: float = _same("dy")

    @property
    def z(self) -> int:
        """Number of teeth."""
        return len(self.radii)

    @property
    def n_cells(self) -> int:
        """N = round(y_W / dy); the border line has N + 1 points."""
        return int(round(self.y_W / self.dy))

    @classmethod
    def from_config(cls, mapping: Any, material: KienzleMaterial, source: str, prefix: str = "milling") -> "MillingParams":
        """Validate a ``milling`` config mapping and build the parameters.

        Keys: ``a_p``, ``y_W``, ``x_A0``, ``y_A0``, ``radii`` (list, m), optional
        ``kappa_deg`` (default 90), ``dy`` (default 1e-6 m).

        Raises:
            ConfigError: unknown or missing key, wrong type, out-of-range value, empty
                ``radii`` (z < 1), a non-positive radius, ``dy`` not dividing ``y_W``,
                or a cutter that starts inside the workpiece (``x_A0 + max r_i >= 0``).
        """
        def key(name: str) -> str:
            return f"{prefix}.{name}" if prefix else name

        if not isinstance(mapping, Mapping):
            raise ConfigError(source, prefix or "(top level)",
                              f"expected a mapping of milling parameters, got {type(mapping).__name__}")
        allowed = sorted([f.name for f in dataclasses.fields(MillingScalars)] + ["radii"])
        unknown = sorted(str(k) for k in set(mapping) - set(allowed))
        if unknown:
            raise ConfigError(source, key(unknown[0]), f"unknown key; allowed keys here: {', '.join(allowed)}")
        if "radii" not in mapping:
            raise ConfigError(source, key("radii"), f"missing required key ({_RADII_META['doc']}; list of numbers in {range_text(_RADII_META)} m)")
        radii = _check_radii(mapping["radii"], source, key("radii"))
        if not isinstance(material, KienzleMaterial):
            raise ConfigError(source, key("material"), f"expected a KienzleMaterial, got {type(material).__name__}")
        rest = {k: v for k, v in mapping.items() if k != "radii"}
        s = from_mapping(MillingScalars, rest, source, prefix)
        obj = cls(a_p=s.a_p, y_W=s.y_W, x_A0=s.x_A0, y_A0=s.y_A0, radii=radii, material=material,
                  kappa_deg=s.kappa_deg, dy=s.dy)
        obj.check(source, prefix)
        return obj

    def check(self, source: str, prefix: str = "milling") -> None:
        """Cross-field checks (also usable on a directly constructed instance)."""
        def key(name: str) -> str:
            return f"{prefix}.{name}" if prefix else name

        _check_radii(self.radii, source, key("radii"))
        ratio = self.y_W / self.dy
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, n):
            raise ConfigError(source, key("dy"),
                              f"dy = {self.dy!r} m must divide y_W = {self.y_W!r} m into a whole number "
                              f"N >= 1 of cells (y_W/dy = {ratio:.9g})")
        if n > _MAX_CELLS:
            raise ConfigError(source, key("dy"),
                              f"y_W/dy = {n} border-line cells is more than the allowed {_MAX_CELLS}; increase dy")
        r_max = max(self.radii)
        if not self.x_A0 + r_max < 0.0:
            raise ConfigError(source, key("x_A0"),
                              f"cutter starts inside the workpiece: x_A0 + max(r_i) = {self.x_A0 + r_max:.6g} m; "
                              f"it must be < 0, i.e. x_A0 < {-r_max:.6g} m (spec A.3.2)")


def _check_radii(value: Any, source: str, key: str) -> tuple:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise ConfigError(source, key, f"expected a list of tooth radii in {range_text(_RADII_META)} m, got {value!r}")
    if len(value) < 1:
        raise ConfigError(source, key, "needs at least one tooth radius (z >= 1); got an empty list")
    if len(value) > MAX_TEETH:
        raise ConfigError(source, key, f"at most {MAX_TEETH} teeth are supported (1 <= z <= {MAX_TEETH}); got {len(value)}")
    out = []
    for i, r in enumerate(value):
        try:
            out.append(check_value(r, _RADII_META, source, key))
        except ConfigError as e:
            raise ConfigError(source, key, f"tooth {i + 1} (list entry {i + 1} of {len(value)}): {e.message}") from None
    return tuple(out)


@dataclass(frozen=True)
class MillingKernelParams:
    """Flat float parameters of :func:`step` (turned into a named tuple by as_jit)."""

    x_A0: float
    y_A0: float
    y_W: float
    dy: float
    inv_dy: float
    n_cells: float  # N, the last border-line index
    x_B0: float  # initial border-line value = lower bound of x_B for ever (x_B never decreases)
    sin_kappa: float
    K_c: float  # a_p[mm] / sin(kappa) * k_c11, N
    e_c: float  # 1 - m_c
    K_f: float
    e_f: float
    K_p: float
    e_p: float


def kernel_params(params: MillingParams) -> tuple:
    """The jit tuple ``p`` of :func:`step` for ``params``."""
    s_k = math.sin(math.radians(params.kappa_deg))
    if params.kappa_deg == 90.0:
        s_k = 1.0
    b = params.a_p * 1e3 / s_k
    m = params.material
    kp = MillingKernelParams(
        x_A0=params.x_A0, y_A0=params.y_A0, y_W=params.y_W, dy=params.dy, inv_dy=1.0 / params.dy,
        n_cells=float(params.n_cells), x_B0=0.0, sin_kappa=s_k,
        K_c=b * m.k_c11, e_c=m.one_minus_m_c, K_f=b * m.k_f11, e_f=m.one_minus_m_f,
        K_p=b * m.k_p11, e_p=m.one_minus_m_p,
    )
    return as_jit(kp)


def initial_state(params: MillingParams, phi0: float = 0.0, x_T0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Border line (all 0) and tooth array with the edge positions at ``(phi0, x_T0)``.

    Raises:
        ValueError: if z is outside 1..64 or the cutter at ``x_T0`` would already overlap
            the workpiece (the config check covers ``x_T0 = 0``).
    """
    z = params.z
    if not 1 <= z <= MAX_TEETH:
        raise ValueError(f"number of teeth z = {z} must be in 1..{MAX_TEETH}")
    r_max = max(params.radii)
    if not params.x_A0 + x_T0 + r_max < 0.0:
        raise ValueError(f"initial cutter position overlaps the workpiece: x_A0 + x_T0 + max r = "
                         f"{params.x_A0 + x_T0 + r_max:.6g} m must be < 0")
    xb = np.zeros(params.n_cells + 1, dtype=np.float64)
    teeth = np.zeros((z, NCOL), dtype=np.float64)
    x_A = x_T0 + params.x_A0
    s_phi, c_phi = math.sin(phi0), math.cos(phi0)
    for i in range(z):
        off = i * 2.0 * math.pi / z
        co, so = math.cos(off), math.sin(off)
        if i == 0:
            co, so = 1.0, 0.0
        r = params.radii[i]
        s = s_phi * co + c_phi * so
        c = c_phi * co - s_phi * so
        teeth[i, COL_R] = r
        teeth[i, COL_COS_OFF] = co
        teeth[i, COL_SIN_OFF] = so
        teeth[i, COL_X] = teeth[i, COL_XP] = x_A - r * s
        teeth[i, COL_Y] = teeth[i, COL_YP] = params.y_A0 - r * c
    return xb, teeth


# --------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------
@kernel
def _finish_pass(teeth, i):
    """Tooth row ``i`` has just left the material: publish and reset its pass maxima."""
    teeth[i, COL_FZ_PASS] = teeth[i, COL_FZ_RUN]
    teeth[i, COL_H_PASS] = teeth[i, COL_H_RUN]
    teeth[i, COL_FC_PASS] = teeth[i, COL_FC_RUN]
    teeth[i, COL_NCUT_PASS] = teeth[i, COL_NCUT_RUN]
    teeth[i, COL_FZ_RUN] = 0.0
    teeth[i, COL_H_RUN] = 0.0
    teeth[i, COL_FC_RUN] = 0.0
    teeth[i, COL_NCUT_RUN] = 0.0
    teeth[i, COL_PASS_DONE] = 1.0
    teeth[i, COL_PASSES] += 1.0


def _step(xb, teeth, p, phi_SH, x_T, out):
    """One sample step of the border-line model (spec A.3.2 steps 1-4, A.3.3, A.3.4).

    Args:
        xb: border line x_B[0..N] (m), updated in place.
        teeth: per-tooth state ``[z, NCOL]``, updated in place.
        p: :func:`kernel_params` tuple.
        phi_SH: spindle angle (rad). x_T: feed travel of the cutter (m, + into the work).
        out: float64[4] <- F_x, F_y, F_z on the workpiece (N), spindle load torque M (N·m).

    Returns:
        Number of teeth that completed a pass (left the material) in this step (see
        :func:`_step_forces` for the details).
    """
    n_done, upd_mask = _step_forces_inline(xb, teeth, p, phi_SH, x_T, out)
    _update_border_inline(xb, teeth, p, upd_mask)
    return n_done


step = kernel(_step)
#: :func:`step` inlined at numba-IR level into a fused loop (the same numbers; a real call
#: passes the parameter tuple flattened on every step)
step_inline = inline_kernel(_step)


@kernel
def step_saving(xb, teeth, p, phi_SH, x_T, out, bak, rng):
    """:func:`step` that first saves every border-line cell it is about to change, for the
    first time since ``rng`` was emptied, to ``bak`` (same length as ``xb``): afterwards
    ``xb[rng[0]:rng[1]+1] = bak[rng[0]:rng[1]+1]`` undoes all these steps (``rng[0] >
    rng[1]`` = nothing saved yet). Used for the co-simulation's predicted steps."""
    n_done, upd_mask = _step_forces(xb, teeth, p, phi_SH, x_T, out)
    _save_border(xb, teeth, p, upd_mask, bak, rng)
    _update_border(xb, teeth, p, upd_mask)
    return n_done


def _step_forces_py(xb, teeth, p, phi_SH, x_T, out):
    """Pass 1 of :func:`step` (same arguments): tooth positions, f_z from the border line
    as it stood after the previous step, h, forces, pass bookkeeping (spec A.3.2 steps 1-3,
    A.3.3, A.3.4); ``xb`` is only read.

    Returns:
        (n_done, upd_mask): number of teeth that completed a pass (left the material) in
        this step (their ``COL_PASS_DONE`` is 1 and ``COL_*_PASS`` hold the pass maxima),
        and the bit mask of the teeth whose chord :func:`_update_border` applies (step 4).

    Exactness notes: f_z of every tooth is read from the border line as it stood after
    the previous step, then all chord updates ``x_B[j] <- max(x_B[j], a y_j + b)`` are
    applied (spec's recommended one-line form). Work is skipped only where it provably
    changes nothing (both chord ends beyond the same y edge, or left of x_B0 = lower bound
    of x_B), plus teeth in the non-cutting half (sin phi_i >= 0) that are out of contact
    at both chord ends (see MillingProcess docs).
    """
    z = teeth.shape[0]
    n = int(p.n_cells)
    y_W = p.y_W
    inv_dy = p.inv_dy
    dy = p.dy
    x_floor = p.x_B0
    sin_k = p.sin_kappa
    x_A = x_T + p.x_A0
    y_A = p.y_A0
    s_phi = math.sin(phi_SH)
    c_phi = math.cos(phi_SH)
    f_x = 0.0
    f_y = 0.0
    f_zz = 0.0
    m_sp = 0.0
    n_done = 0
    upd_mask = 0  # bit i: update the border line along tooth i's chord (z <= 64)
    one = 1
    # ---- pass 1: positions, f_z from the old border line, h, forces, pass bookkeeping
    for i in range(z):
        co = teeth[i, COL_COS_OFF]
        so = teeth[i, COL_SIN_OFF]
        s = s_phi * co + c_phi * so  # sin(phi_i)
        c = c_phi * co - s_phi * so  # cos(phi_i)
        r = teeth[i, COL_R]
        x0 = teeth[i, COL_X]
        y0 = teeth[i, COL_Y]
        x1 = x_A - r * s
        y1 = y_A - r * c
        teeth[i, COL_XP] = x0
        teeth[i, COL_YP] = y0
        teeth[i, COL_X] = x1
        teeth[i, COL_Y] = y1
        if teeth[i, COL_PASS_DONE] != 0.0:
            teeth[i, COL_PASS_DONE] = 0.0
        was_in = teeth[i, COL_INCUT] > 0.0
        # Fast path: broken, or the chord P0->P1 lies beyond one y edge of the workpiece
        # or left of the lower bound x_B0 of the border line. Then f_z = 0, h = 0 and the
        # border-line update changes nothing, exactly.
        if (teeth[i, COL_BROKEN] != 0.0
                or (y0 > y_W and y1 > y_W) or (y0 < 0.0 and y1 < 0.0)
                or (x0 <= x_floor and x1 <= x_floor)):
            if was_in:
                _finish_pass(teeth, i)
                teeth[i, COL_INCUT] = 0.0
                teeth[i, COL_FZ] = 0.0
                teeth[i, COL_H] = 0.0
                teeth[i, COL_FC] = 0.0
                teeth[i, COL_FF] = 0.0
                teeth[i, COL_FP] = 0.0
                n_done += 1
            continue
        # step 2: chip depth in x, from the border line as it stood after step k-1
        fz = 0.0
        if y1 >= 0.0 and y1 <= y_W and x1 > x_floor:
            j = int(y1 * inv_dy + 0.5)
            if j > n:
                j = n
            d = x1 - xb[j]
            if d > 0.0:
                fz = d
        # step 4 is deferred to pass 2 (all f_z first). The cutting half always updates
        # (one-line max form); the non-cutting half only when in contact now or before.
        if y1 != y0 and (s < 0.0 or fz > 0.0 or was_in):
            upd_mask |= one << i
        # step 3: chip thickness, h = f_z sin(phi_i - pi) sin(kappa) = -f_z sin(phi_i) sin(kappa)
        h = -fz * s * sin_k
        fc = 0.0
        ff = 0.0
        fp = 0.0
        if h > 0.0:
            # A.3.3: Kienzle with h in mm: K h^e = K exp(e ln h)
            lh = math.log(h * 1e3)
            fc = p.K_c * math.exp(p.e_c * lh)
            ff = p.K_f * math.exp(p.e_f * lh)
            fp = p.K_p * math.exp(p.e_p * lh)
            # A.3.4: forces on the workpiece, spindle load torque
            f_x += -fc * c - ff * s
            f_y += fc * s - ff * c
            f_zz += fp
            m_sp += r * fc
        else:
            h = 0.0
        teeth[i, COL_FZ] = fz
        teeth[i, COL_H] = h
        teeth[i, COL_FC] = fc
        teeth[i, COL_FF] = ff
        teeth[i, COL_FP] = fp
        if fz > 0.0:
            teeth[i, COL_INCUT] = 1.0
            teeth[i, COL_NCUT_RUN] += 1.0
            if fz > teeth[i, COL_FZ_RUN]:
                teeth[i, COL_FZ_RUN] = fz
            if h > teeth[i, COL_H_RUN]:
                teeth[i, COL_H_RUN] = h
            if fc > teeth[i, COL_FC_RUN]:
                teeth[i, COL_FC_RUN] = fc
        elif was_in:
            _finish_pass(teeth, i)
            teeth[i, COL_INCUT] = 0.0
            n_done += 1
    out[0] = f_x
    out[1] = f_y
    out[2] = f_zz
    out[3] = m_sp
    return n_done, upd_mask


_step_forces = kernel(_step_forces_py)
_step_forces_inline = inline_kernel(_step_forces_py)


def _chord_cells_py(teeth, p, i):
    """Border-line cells jlo..jhi under tooth row ``i``'s chord P(k-1) -> P(k) and the chord
    x = a y + b (jhi < jlo: none)."""
    n = int(p.n_cells)
    y_W = p.y_W
    inv_dy = p.inv_dy
    x0 = teeth[i, COL_XP]
    y0 = teeth[i, COL_YP]
    x1 = teeth[i, COL_X]
    y1 = teeth[i, COL_Y]
    a = (x1 - x0) / (y1 - y0)
    if y0 < y1:
        ylo = y0
        yhi = y1
    else:
        ylo = y1
        yhi = y0
    if ylo < 0.0:
        ylo = 0.0
    if yhi > y_W:
        yhi = y_W
    jlo = int(math.ceil(ylo * inv_dy))
    jhi = int(math.floor(yhi * inv_dy))
    if jlo < 0:
        jlo = 0
    if jhi > n:
        jhi = n
    b = x1 - a * y1
    return jlo, jhi, a, b


_chord_cells = kernel(_chord_cells_py)
_chord_cells_inline = inline_kernel(_chord_cells_py)


def _update_border_py(xb, teeth, p, upd_mask):
    """Pass 2 of one sample step: border-line update along the chords of the teeth in
    ``upd_mask`` (spec A.3.2 step 4, one-line max form)."""
    dy = p.dy
    for i in range(teeth.shape[0]):
        if (upd_mask >> i) & 1 == 0:
            continue
        jlo, jhi, a, b = _chord_cells_inline(teeth, p, i)
        if jhi < jlo:
            continue
        # x on the chord at y_j = j dy: a y_j + b (spec A.3.2 step 4). A view with a
        # 0-based loop index and a select (not a branch) lets LLVM vectorise this loop.
        seg = xb[jlo:jhi + 1]
        for jj in range(seg.shape[0]):
            v = a * ((jlo + jj) * dy) + b
            old = seg[jj]
            seg[jj] = v if v > old else old


_update_border = kernel(_update_border_py)
_update_border_inline = inline_kernel(_update_border_py)


@kernel
def _save_border(xb, teeth, p, upd_mask, bak, rng):
    """Extend the saved range ``rng`` = [lo, hi] of ``bak`` over the cells that
    :func:`_update_border` is about to change (cells are saved before their first change)."""
    for i in range(teeth.shape[0]):
        if (upd_mask >> i) & 1 == 0:
            continue
        jlo, jhi, a, b = _chord_cells(teeth, p, i)
        if jhi < jlo:
            continue
        lo = rng[0]
        hi = rng[1]
        if lo > hi:
            bak[jlo:jhi + 1] = xb[jlo:jhi + 1]
            rng[0] = jlo
            rng[1] = jhi
            continue
        if jlo < lo:
            bak[jlo:lo] = xb[jlo:lo]
            rng[0] = jlo
        if jhi > hi:
            bak[hi + 1:jhi + 1] = xb[hi + 1:jhi + 1]
            rng[1] = jhi


@kernel
def log_passes(teeth, passes, n_pass, t, x_A):
    """Append one row per tooth whose pass completed in the last step (``COL_PASS_DONE``):
    (t s, tooth 1..z, f_z max m, h max m, F_c max N, in-cut steps, cutter axis x_A m).
    Rows beyond the capacity of ``passes`` are counted but dropped; returns the new count."""
    cap = passes.shape[0]
    for i in range(teeth.shape[0]):
        if teeth[i, COL_PASS_DONE] > 0.0:
            if n_pass < cap:
                passes[n_pass, 0] = t
                passes[n_pass, 1] = i + 1.0
                passes[n_pass, 2] = teeth[i, COL_FZ_PASS]
                passes[n_pass, 3] = teeth[i, COL_H_PASS]
                passes[n_pass, 4] = teeth[i, COL_FC_PASS]
                passes[n_pass, 5] = teeth[i, COL_NCUT_PASS]
                passes[n_pass, 6] = x_A
            n_pass += 1
    return n_pass


@kernel
def run_prescribed(xb, teeth, p, out, k0, n_steps, dt, phi0, omega, x_T0, v_f, t_feed,
                   rec_out, rec_cols, rec_teeth, passes, n_pass0):
    """Run :func:`step` with prescribed kinematics (no drives), in a compiled loop.

    Step ``k`` (global index ``k0 + k``, k = 0..n_steps-1) is at ``t = (k0+k+1) dt`` with
    ``phi_SH = phi0 + omega t`` and ``x_T = x_T0 + v_f max(0, t - t_feed)``.

    Recording (pass arrays with first dimension 0 to disable):
        rec_out[k, :] <- out (F_x, F_y, F_z, M).
        rec_teeth[k, i, c] <- teeth[i, rec_cols[c]].
        passes[n, :] <- (t, tooth 1..z, f_z max, h max, F_c max, in-cut steps, x_A) for
        every completed pass, starting at row n_pass0 (rows beyond capacity are dropped).

    Returns:
        n_pass0 + number of passes completed in this call.
    """
    z = teeth.shape[0]
    n_rec = rec_out.shape[0]
    n_rt = rec_teeth.shape[0]
    n_cols = rec_cols.shape[0]
    cap = passes.shape[0]
    n_pass = n_pass0
    for k in range(n_steps):
        t = (k0 + k + 1) * dt
        phi = phi0 + omega * t
        tf = t - t_feed
        if tf < 0.0:
            tf = 0.0
        x_T = x_T0 + v_f * tf
        nd = step(xb, teeth, p, phi, x_T, out)
        if k < n_rec:
            for c in range(4):
                rec_out[k, c] = out[c]
        if k < n_rt:
            for i in range(z):
                for c in range(n_cols):
                    rec_teeth[k, i, c] = teeth[i, rec_cols[c]]
        if nd > 0:
            n_pass = log_passes(teeth, passes, n_pass, t, x_T + p.x_A0)
    return n_pass


@kernel
def _apply_breaks(teeth, brk_g, brk_row, g):
    """Breakages taking effect at global step ``g``: tooth rows ``brk_row[e]`` where ``brk_g[e] == g``."""
    for e in range(brk_g.shape[0]):
        if brk_g[e] == g:
            teeth[brk_row[e], COL_BROKEN] = 1.0


@kernel
def advance_cosim(xb, teeth, p, out, n, dt, tc, g_c, kin_a, kin_b, acc, brk_g, brk_row,
                  teeth_p, bak, rng, first, first_h, mean, passes, n_pass0):
    """One communication step of the co-simulation as a predictor-corrector (tick k).

    The actual kinematics are known at t_{k-2} (``kin_a``) and t_{k-1} (``kin_b``), each
    (phi_SH, omega_SH, x_T, v_T); ``g_c = (k-2) n`` is the global index of the step at
    t_{k-2} (steps are at g dt, ``n`` steps per interval of ``tc`` s).

    Corrector (commits): the ``n`` steps of [t_{k-2}, t_{k-1}) on the actual motion,
    interpolated between the two known states by cubic Hermite polynomials (position and
    velocity at both ends), advance ``xb`` and ``teeth`` for good. Only these steps ever
    remove material, so a prediction error cannot cut anything the actual motion does not.

    Predictor (throw-away): from the committed state, the ``2 n`` steps of [t_{k-1},
    t_{k+1}) on the kinematics extrapolated from ``kin_b`` with the accelerations ``acc``
    = (d omega/dt, d v/dt): phi = phi_b + omega_b tau + acc_phi tau^2 / 2 (tau = t -
    t_{k-1}), the same for x_T, on the copy ``teeth_p`` of the tooth array; ``xb`` is
    changed in place with every changed cell saved in ``bak`` (see :func:`step_saving`)
    and restored at the end.

    Breakages: tooth row ``brk_row[e]`` breaks at global step ``brk_g[e]`` (in both parts).

    Outputs: ``first`` <- out at t_k (predicted step n), ``first_h`` <- h_i at t_k;
    ``mean`` <- mean of out over [t_k, t_{k+1}) (the load the drives apply over the
    interval). Passes completed in the corrector go to ``passes`` from row ``n_pass0`` on
    (time g dt), as in :func:`run_prescribed`.

    Returns:
        n_pass0 + number of passes completed (committed).
    """
    z = teeth.shape[0]
    n_pass = n_pass0
    # ---- corrector: [t_{k-2}, t_{k-1}) on the actual motion
    for j in range(n):
        g = g_c + j
        _apply_breaks(teeth, brk_g, brk_row, g)
        s = j / n
        s2 = s * s
        s3 = s2 * s
        h00 = 2.0 * s3 - 3.0 * s2 + 1.0
        h10 = (s3 - 2.0 * s2 + s) * tc
        h01 = 3.0 * s2 - 2.0 * s3
        h11 = (s3 - s2) * tc
        phi = h00 * kin_a[0] + h10 * kin_a[1] + h01 * kin_b[0] + h11 * kin_b[1]
        x_T = h00 * kin_a[2] + h10 * kin_a[3] + h01 * kin_b[2] + h11 * kin_b[3]
        nd = step(xb, teeth, p, phi, x_T, out)
        if nd > 0:
            n_pass = log_passes(teeth, passes, n_pass, g * dt, x_T + p.x_A0)
    # ---- predictor: [t_{k-1}, t_{k+1}) on extrapolated motion, undone afterwards
    for i in range(z):
        for c in range(teeth.shape[1]):
            teeth_p[i, c] = teeth[i, c]
    rng[0] = 1
    rng[1] = 0
    for c in range(4):
        mean[c] = 0.0
    for j in range(2 * n):
        _apply_breaks(teeth_p, brk_g, brk_row, g_c + n + j)
        tau = j * dt
        phi = kin_b[0] + kin_b[1] * tau + 0.5 * acc[0] * tau * tau
        x_T = kin_b[2] + kin_b[3] * tau + 0.5 * acc[1] * tau * tau
        step_saving(xb, teeth_p, p, phi, x_T, out, bak, rng)
        if j == n:
            for c in range(4):
                first[c] = out[c]
            for i in range(z):
                first_h[i] = teeth_p[i, COL_H]
        if j >= n:
            for c in range(4):
                mean[c] += out[c]
    for c in range(4):
        mean[c] = mean[c] / n
    lo = rng[0]
    hi = rng[1]
    if lo <= hi:
        xb[lo:hi + 1] = bak[lo:hi + 1]
    return n_pass


@kernel
def first_nonfinite(xb, teeth, out):
    """-1 if all finite; else a code: 0..3 out index, 100 + col (teeth), 1000 (xb)."""
    for c in range(out.shape[0]):
        if not math.isfinite(out[c]):
            return c
    for i in range(teeth.shape[0]):
        for c in range(teeth.shape[1]):
            if not math.isfinite(teeth[i, c]):
                return 100 + c
    for j in range(xb.shape[0]):
        if not math.isfinite(xb[j]):
            return 1000
    return -1


# --------------------------------------------------------------------------------------
# Python wrapper
# --------------------------------------------------------------------------------------
def _entry_point(dispatcher: Any, args: tuple) -> Any:
    """The compiled entry point of ``dispatcher`` for ``args`` (about 3 us less per call from
    Python than the dispatcher, whose typeof of the parameter named tuple is slow); falls
    back to the dispatcher itself."""
    try:
        import numba

        sig = tuple(numba.typeof(a) for a in args)
        return dispatcher.overloads[sig].entry_point
    except Exception:  # pragma: no cover - numba internals changed
        return dispatcher


def cutting_forces(params: MillingParams, h: np.ndarray, kp: tuple | None = None) -> np.ndarray:
    """Per-tooth cutting force F_c,i (N) for chip thicknesses ``h`` (m, shape (z,) or (n, z)):
    the kernel's Kienzle law (spec A.3.3), 0 where h <= 0 (tooth not engaged or broken).
    ``kp``: :func:`kernel_params` of ``params`` if the caller has it (per-tick callers)."""
    kp = kernel_params(params) if kp is None else kp
    h = np.asarray(h, dtype=np.float64)
    out = np.zeros_like(h)
    cut = h > 0.0
    out[cut] = kp.K_c * np.exp(kp.e_c * np.log(h[cut] * 1e3))
    return out


def predictor_acceleration(kin_a: np.ndarray, kin_b: np.ndarray, tc: float) -> np.ndarray:
    """Accelerations (d omega_SH/dt, d v_T/dt) at t_{k-1} the predictor of :func:`advance_cosim`
    extrapolates with: the second derivative at the end of the cubic Hermite polynomial
    through the states ``kin_a`` at t_{k-2} and ``kin_b`` at t_{k-1} (the motion the
    corrector commits), continuous with it in position, velocity and acceleration."""
    acc = np.zeros(2)
    for c, (pos, vel) in enumerate(((0, 1), (2, 3))):
        acc[c] = (6.0 * (kin_a[pos] - kin_b[pos]) + tc * (2.0 * kin_a[vel] + 4.0 * kin_b[vel])) / (tc * tc)
    return acc


class MillingProcess:
    """Milling process block (spec A.3): inputs phi_SH, x_T; outputs F_x, F_y, F_z, M.

    Modelling choice beyond the spec: a tooth in the non-cutting half (sin phi_i >= 0,
    where h = 0 anyway) updates the border line only if it is in penetration at step k or
    was at k-1. For the paper's geometry (and any with the workpiece y-range well inside
    (y_A - r, y_A + r)) the non-cutting half stays far left of x_B and this is exactly the
    spec's algorithm; it only differs in the degenerate case that the back of the tool
    grazes material between two samples without being in it at either sample.

    Pass bookkeeping: a pass starts when f_z,i becomes > 0 and ends in the first step with
    f_z,i = 0 (``passes_completed`` > 0, ``completed_passes()``). Because f_z is read at
    ``round(y_i/dy)``, a tooth whose y moves less than dy/2 per step (spindle almost at
    rest while feeding) can read its own last chord and see a spurious exit; at the
    paper's conditions a cutting tooth moves about 50 um in y per 20 us step.

    The arrays ``xb``, ``teeth`` and ``out`` are modified in place and must not be replaced
    (``step`` calls the compiled entry point directly, without numba's type checks).

    Args:
        params: validated :class:`MillingParams`.
        phi0, x_T0: kinematic state before the first :meth:`step` (defines the
            "previous" tooth positions of the first border-line chord).
    """

    def __init__(self, params: MillingParams, phi0: float = 0.0, x_T0: float = 0.0) -> None:
        params.check("MillingParams", "milling")
        self.params = params
        self.p = kernel_params(params)
        self.xb, self.teeth = initial_state(params, phi0, x_T0)
        self.out = np.zeros(N_OUT, dtype=np.float64)
        self.passes_completed = 0  #: teeth that completed a pass in the last step
        self._entry = None  # compiled entry point of `step` (skips numba's per-call typeof)
        # co-simulation (advance_tick): next tick, state at t_{k-2}, breakages not yet committed,
        # scratch of the predictor (tooth array copy, saved border-line cells and their range)
        self._tick = 0
        self._kin_prev = np.array([float(phi0), 0.0, float(x_T0), 0.0])
        self._breaks: list[tuple[int, int]] = []
        self._teeth_p = np.empty_like(self.teeth)
        self._bak = np.empty_like(self.xb)
        self._rng = np.zeros(2, dtype=np.int64)

    @property
    def z(self) -> int:
        return self.params.z

    def step(self, phi_SH: float, x_T: float) -> None:
        """Advance one sample step to spindle angle ``phi_SH`` (rad) and travel ``x_T`` (m)."""
        if self._entry is None:
            self.passes_completed = step(self.xb, self.teeth, self.p, float(phi_SH), float(x_T), self.out)
            self._entry = _entry_point(step, (self.xb, self.teeth, self.p, 0.0, 0.0, self.out))
            return
        self.passes_completed = self._entry(self.xb, self.teeth, self.p, float(phi_SH), float(x_T), self.out)

    def advance_tick(self, k: int, n: int, kin: Sequence[float], tc: float, dt: float,
                     breaks: tuple[tuple[int, int], ...] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Tick ``k`` of the co-simulation (ticks 0, 1, 2, ... in order): the predictor-corrector
        of :func:`advance_cosim`, ``n`` steps of ``dt`` per communication step of ``tc`` s.

        ``kin`` = (phi_SH rad, omega_SH rad/s, x_T m, v_T m/s) at t_{k-1}, the drives' tick
        k-1 outputs (the machine at rest before tick 0); the state at t_{k-2} is the
        ``kin`` of the previous call (at rest before the first). The corrector commits the
        interval [t_{k-2}, t_{k-1}) on the motion between these two states, the predictor
        gives the forces of [t_k, t_{k+1}) from there, extrapolating with the acceleration
        of :func:`predictor_acceleration`. ``breaks`` lists the (j, tooth) breakage events
        of interval k (tooth 1-based, broken from step k n + j on). Committed passes are
        appended to :attr:`pass_log` (the last two intervals of a run are never committed).

        Returns:
            (first, mean): forces [F_x, F_y, F_z, M] at t_k and their mean over [t_k,
            t_{k+1}) (N, N·m); ``self.first_h`` holds h_i at t_k (m).
        """
        if k != self._tick:
            raise ValueError(f"co-simulation ticks must come in order: expected tick {self._tick}, got {k}")
        kin_b = np.array([float(v) for v in kin], dtype=np.float64)
        kin_a = self._kin_prev
        for j, tooth in breaks:
            self._breaks.append((k * n + int(j), self._row(tooth)))
        brk = np.array(self._breaks, dtype=np.int64).reshape(-1, 2)
        first = np.zeros(N_OUT)
        mean = np.zeros(N_OUT)
        self.first_h = np.zeros(self.z)
        self._grow_log()
        self._n_log = advance_cosim(
            self.xb, self.teeth, self.p, self.out, n, dt, tc, (k - 2) * n, kin_a, kin_b,
            predictor_acceleration(kin_a, kin_b, tc), brk[:, 0].copy(), brk[:, 1].copy(),
            self._teeth_p, self._bak, self._rng, first, self.first_h, mean, self._log, self._n_log)
        self._kin_prev = kin_b
        self._breaks = [b for b in self._breaks if b[0] >= (k - 1) * n]  # not yet committed
        self._tick = k + 1
        return first, mean

    def warm_up(self) -> None:
        """Load (or compile) the co-simulation kernel without changing any state."""
        self._grow_log()
        z4 = np.zeros(N_OUT)
        empty = np.zeros(0, dtype=np.int64)
        advance_cosim(self.xb, self.teeth, self.p, z4.copy(), 0, 1.0, 1.0, 0, np.zeros(4), np.zeros(4),
                      np.zeros(2), empty, empty, self._teeth_p, self._bak, self._rng, z4.copy(), np.zeros(self.z),
                      z4.copy(), self._log, self._n_log)

    def _grow_log(self) -> None:
        if not hasattr(self, "_log"):
            self._log = np.zeros((1024, N_PASS_COLS))
            self._n_log = 0
        if self._n_log > self._log.shape[0] - 4 * self.z - 64:
            self._log = np.concatenate([self._log, np.zeros_like(self._log)])

    @property
    def pass_log(self) -> np.ndarray:
        """Completed (committed) passes of :meth:`advance_tick` calls, rows as :data:`N_PASS_COLS`."""
        if not hasattr(self, "_log"):
            return np.zeros((0, N_PASS_COLS))
        return self._log[: self._n_log]

    # outputs
    @property
    def Fx(self) -> float:
        """Force on the workpiece in x (N): the load of the x feed drive."""
        return float(self.out[OUT_FX])

    @property
    def Fy(self) -> float:
        return float(self.out[OUT_FY])

    @property
    def Fz(self) -> float:
        return float(self.out[OUT_FZ])

    @property
    def M(self) -> float:
        """Spindle load torque (N·m, opposing rotation): the load of the main drive."""
        return float(self.out[OUT_M])

    @property
    def h(self) -> np.ndarray:
        """Chip thickness per tooth (m), index 0 = tooth 1."""
        return self.teeth[:, COL_H].copy()

    @property
    def f_z(self) -> np.ndarray:
        """Actual feed (chip depth in x) per tooth (m), index 0 = tooth 1."""
        return self.teeth[:, COL_FZ].copy()

    @property
    def F_c(self) -> np.ndarray:
        """Cutting force per tooth (N), index 0 = tooth 1."""
        return self.teeth[:, COL_FC].copy()

    @property
    def in_cut(self) -> np.ndarray:
        return self.teeth[:, COL_INCUT] > 0.0

    @property
    def radii(self) -> np.ndarray:
        return self.teeth[:, COL_R].copy()

    def completed_passes(self) -> list[tuple[int, float, float, float, int]]:
        """Passes finished in the last step: (tooth 1..z, f_z max m, h max m, F_c max N, steps in cut)."""
        rows = np.nonzero(self.teeth[:, COL_PASS_DONE] > 0.0)[0]
        return [(int(i) + 1, float(self.teeth[i, COL_FZ_PASS]), float(self.teeth[i, COL_H_PASS]),
                 float(self.teeth[i, COL_FC_PASS]), int(self.teeth[i, COL_NCUT_PASS])) for i in rows]

    # events
    def _row(self, tooth: int) -> int:
        if isinstance(tooth, bool) or not isinstance(tooth, (int, np.integer)) or not 1 <= tooth <= self.z:
            raise ValueError(f"tooth number must be an integer 1..{self.z} (spec A.3.1 numbering), got {tooth!r}")
        return int(tooth) - 1

    def break_tooth(self, tooth: int) -> None:
        """Break tooth ``tooth`` (1-based, spec numbering): from the next step on it no
        longer reaches the border line and carries no force (spec A.3.2 step 6)."""
        self.teeth[self._row(tooth), COL_BROKEN] = 1.0

    def set_radius(self, tooth: int, radius: float) -> None:
        """Set the radius (m) of one tooth (1-based), e.g. a run-out event."""
        row = self._row(tooth)
        if not (isinstance(radius, (int, float, np.floating)) and math.isfinite(radius) and radius > 0.0):
            raise ValueError(f"radius of tooth {tooth} must be a finite number > 0 m, got {radius!r}")
        self.teeth[row, COL_R] = float(radius)

    def set_runout(self, radii: Sequence[float]) -> None:
        """Set all tooth radii r_1..r_z (m, incl. radial run-out) at once."""
        if len(radii) != self.z:
            raise ValueError(f"expected {self.z} radii (r_1..r_{self.z}), got {len(radii)}")
        for i, r in enumerate(radii):
            self.set_radius(i + 1, r)

    def finite_check(self, t: float = float("nan")) -> None:
        """Raise :class:`SimulationError` if any output or state is NaN/inf."""
        code = first_nonfinite(self.xb, self.teeth, self.out)
        if code < 0:
            return
        if code < N_OUT:
            name, value = ("F_x", "F_y", "F_z", "M")[code], float(self.out[code])
        elif code < 1000:
            col = code - 100
            rows = np.nonzero(~np.isfinite(self.teeth[:, col]))[0]
            name, value = f"teeth[{int(rows[0]) + 1}].{COLUMN_NAMES[col]}", float(self.teeth[rows[0], col])
        else:
            j = int(np.nonzero(~np.isfinite(self.xb))[0][0])
            name, value = f"x_B[{j}]", float(self.xb[j])
        raise SimulationError("milling", name, t, value)
