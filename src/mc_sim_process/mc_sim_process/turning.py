"""Turning process of paper B: regression model of the tangential force (spec B.6, eq. (28)).

The paper fits ``ln F_t`` as a cubic polynomial in ``x_1 = ln d`` and ``x_2 = ln f``
(paper eq. (27), MINITAB, 32 tests)::

    y = c0 + c_x1 x1 + c_x2 x2 + c_x1x1 x1^2 + c_x2x2 x2^2
           + c_x1x1x1 x1^3 + c_x2x2x2 x2^3 + c_x1x2 x1 x2,      F_t = exp(y)

with the depth of cut ``d`` **in mm**, the feed ``f`` **in mm/rev** and ``F_t`` in N (spec
B.6 [I]). Eq. (28), the refit without ``x1^2`` and ``x1^3``, is the default preset; the
full Table 1 model is the other (``config/turning_models.yaml``).

Interface units are SI: ``d`` in m, ``f`` in m/rev, ``F_t`` in N, ``T_C = r_WP F_t`` in
N·m. The millimetre conversion happens inside. With ``d <= 0`` or ``f <= 0`` the tool is
not engaged: ``F_t = 0``, no warning.

Validity box (spec B.6 [I]): ``d in [d_min_mm, d_max_mm]`` = [0.5, 3] mm and ``f in
[f_min_mm, f_max_mm]`` = [0.1, 0.5] mm/rev by default. An engaged cut outside the box is
handled by the policy ``out_of_range``:

* ``"warn"`` (default): evaluate the regression as it is (extrapolate) and warn,
* ``"refuse"``: raise :class:`RegressionRangeError` naming the inputs and the box,
* ``"clamp"``: clamp ``d`` and ``f`` into the box, evaluate there, and warn.

The pure function :func:`tangential_force` warns on every out-of-box call (Python's
warning filter then shows it once per call site). :class:`TurningProcess` warns once per
instance and counts every out-of-box evaluation in ``out_of_range_count``.

Speed does not enter the force (paper, citing Mackinnon et al.). A feed-rate input gives
``f = v_f / N_S`` (:func:`feed_per_rev`), a weak speed coupling.

Everything here is plain Python / numpy: the model is a static map.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import numpy as np

from mc_sim_core.errors import ConfigError, McSimError
from mc_sim_core.params import check_value, from_mapping, param

MODEL_NAME = "turning"

#: Allowed values of :attr:`TurningForceParams.out_of_range`.
OUT_OF_RANGE_POLICIES = ("warn", "refuse", "clamp")

#: Preset used when a machine or scenario names none.
DEFAULT_PRESET = "eq28"

TWO_PI = 2.0 * math.pi


class RegressionRangeWarning(UserWarning):
    """The turning-force regression was evaluated (or clamped) outside its validity box."""


class RegressionRangeError(McSimError, ValueError):
    """An engaged cut outside the validity box of the regression, with policy ``"refuse"``.

    Attributes:
        d_mm, f_mm: the requested depth of cut (mm) and feed (mm/rev).
        box: ``(d_min_mm, d_max_mm, f_min_mm, f_max_mm)``.
    """

    def __init__(self, d_mm: float, f_mm: float, box: tuple[float, float, float, float]) -> None:
        self.d_mm = d_mm
        self.f_mm = f_mm
        self.box = box
        super().__init__(
            f"turning force regression refuses d = {d_mm:g} mm, f = {f_mm:g} mm/rev: outside its validity box "
            f"d in [{box[0]:g}, {box[1]:g}] mm, f in [{box[2]:g}, {box[3]:g}] mm/rev (out_of_range = 'refuse')"
        )


_POLICY_META = {"unit": "-", "doc": "policy outside the validity box: warn, refuse or clamp",
                "gt": None, "ge": None, "lt": None, "le": None, "kind": str}


@dataclass(frozen=True)
class TurningForceParams:
    """Coefficients and validity box of the tangential-force regression (spec B.6).

    Build from a config mapping with :meth:`from_config` (``out_of_range`` is a string,
    which :func:`mc_sim_core.params.from_mapping` does not validate).
    """

    c0: float = param("-", "constant b_0 of ln F_t (F_t in N)", ge=-100, le=100)
    c_x1: float = param("-", "coefficient of x1 = ln(d / mm)", ge=-100, le=100)
    c_x2: float = param("-", "coefficient of x2 = ln(f / (mm/rev))", ge=-100, le=100)
    c_x2x2: float = param("-", "coefficient of x2^2", ge=-100, le=100)
    c_x2x2x2: float = param("-", "coefficient of x2^3", ge=-100, le=100)
    c_x1x2: float = param("-", "coefficient of x1 x2", ge=-100, le=100)
    c_x1x1: float = param("-", "coefficient of x1^2 (0 in eq. (28))", ge=-100, le=100, default=0.0)
    c_x1x1x1: float = param("-", "coefficient of x1^3 (0 in eq. (28))", ge=-100, le=100, default=0.0)
    d_min_mm: float = param("mm", "validity box: smallest depth of cut", gt=0, le=100, default=0.5)
    d_max_mm: float = param("mm", "validity box: largest depth of cut", gt=0, le=100, default=3.0)
    f_min_mm: float = param("mm/rev", "validity box: smallest feed", gt=0, le=10, default=0.1)
    f_max_mm: float = param("mm/rev", "validity box: largest feed", gt=0, le=10, default=0.5)
    out_of_range: str = dataclasses.field(default="warn", metadata=_POLICY_META)

    @property
    def box(self) -> tuple[float, float, float, float]:
        """``(d_min_mm, d_max_mm, f_min_mm, f_max_mm)``."""
        return (self.d_min_mm, self.d_max_mm, self.f_min_mm, self.f_max_mm)

    @classmethod
    def from_config(cls, mapping: Any, source: str, prefix: str = "") -> "TurningForceParams":
        """Validate a preset mapping (keys = the fields) and build the parameters.

        Raises:
            ConfigError: unknown or missing key, wrong type, an empty or inverted box, or
                an unknown ``out_of_range`` policy; names ``source`` and the key.
        """
        if not isinstance(mapping, Mapping):
            raise ConfigError(source, prefix or "(top level)",
                              f"expected a mapping of turning-force parameters, got {type(mapping).__name__}")
        rest = dict(mapping)
        policy = rest.pop("out_of_range", "warn")
        _check_policy(policy, source, f"{prefix}.out_of_range" if prefix else "out_of_range")
        obj = from_mapping(cls, rest, source, prefix)
        return dataclasses.replace(obj, out_of_range=policy)

    def check(self, source: str, prefix: str = "") -> None:
        """Cross-field checks (called by ``from_mapping`` and by :class:`TurningProcess`)."""

        def key(name: str) -> str:
            return f"{prefix}.{name}" if prefix else name

        if not self.d_min_mm < self.d_max_mm:
            raise ConfigError(source, key("d_max_mm"),
                              f"{self.d_max_mm!r} mm must exceed d_min_mm = {self.d_min_mm!r} mm (allowed: (d_min_mm, 100])")
        if not self.f_min_mm < self.f_max_mm:
            raise ConfigError(source, key("f_max_mm"),
                              f"{self.f_max_mm!r} mm/rev must exceed f_min_mm = {self.f_min_mm!r} mm/rev "
                              "(allowed: (f_min_mm, 10])")
        _check_policy(self.out_of_range, source, key("out_of_range"))


def _check_policy(policy: Any, source: str, key: str) -> None:
    if policy not in OUT_OF_RANGE_POLICIES:
        raise ConfigError(source, key, f"expected one of {', '.join(OUT_OF_RANGE_POLICIES)}, got {policy!r}")


def load_preset(path: str | Path, name: str = DEFAULT_PRESET) -> TurningForceParams:
    """One preset of ``config/turning_models.yaml`` (ConfigError names the file and the key)."""
    from mc_sim_core.yamlio import load_yaml

    data = load_yaml(path)
    if not isinstance(data, Mapping):
        raise ConfigError(str(path), "(top level)", f"expected a mapping of presets, got {type(data).__name__}")
    if name not in data:
        raise ConfigError(str(path), str(name), f"unknown turning-force preset; presets here: {', '.join(sorted(data))}")
    return TurningForceParams.from_config(data[name], str(path), str(name))


# --------------------------------------------------------------------------------------
# The regression (mm units inside)
# --------------------------------------------------------------------------------------
def log_force_mm(params: TurningForceParams, d_mm: Any, f_mm: Any) -> Any:
    """``y = ln(F_t / N)`` of the regression at ``d`` (mm) and ``f`` (mm/rev), no box check.

    Accepts scalars or numpy arrays (broadcast); both inputs must be > 0.
    """
    c = params
    x1 = np.log(d_mm)
    x2 = np.log(f_mm)
    return (c.c0 + x1 * (c.c_x1 + x1 * (c.c_x1x1 + x1 * c.c_x1x1x1))
            + x2 * (c.c_x2 + x2 * (c.c_x2x2 + x2 * c.c_x2x2x2)) + c.c_x1x2 * x1 * x2)


class LocalExponents(NamedTuple):
    """Local exponents of ``F_t ~ d^a_d f^a_f`` at one point (dimensionless)."""

    d: Any  #: d ln F_t / d ln d
    f: Any  #: d ln F_t / d ln f


def local_exponents(params: TurningForceParams, d_m: Any, f_m_per_rev: Any) -> LocalExponents:
    """``(d ln F_t / d ln d, d ln F_t / d ln f)`` at ``d`` (m) and ``f`` (m/rev); arrays allowed.

    Both are positive exactly where ``F_t`` increases with ``d`` and with ``f`` (spec B.6:
    in ``f`` for ``d > 0.2`` mm, in ``d`` for ``f > 0.009`` mm/rev with eq. (28)).
    """
    c = params
    x1 = np.log(np.asarray(d_m, dtype=float) * 1e3)
    x2 = np.log(np.asarray(f_m_per_rev, dtype=float) * 1e3)
    a_d = c.c_x1 + 2.0 * c.c_x1x1 * x1 + 3.0 * c.c_x1x1x1 * x1 * x1 + c.c_x1x2 * x2
    a_f = c.c_x2 + 2.0 * c.c_x2x2 * x2 + 3.0 * c.c_x2x2x2 * x2 * x2 + c.c_x1x2 * x1
    if np.ndim(a_d) == 0:
        return LocalExponents(float(a_d), float(a_f))
    return LocalExponents(a_d, a_f)


def in_box(params: TurningForceParams, d_m: float, f_m_per_rev: float) -> bool:
    """Whether ``(d, f)`` (m, m/rev) lies inside the validity box (boundary included)."""
    d_mm, f_mm = d_m * 1e3, f_m_per_rev * 1e3
    return params.d_min_mm <= d_mm <= params.d_max_mm and params.f_min_mm <= f_mm <= params.f_max_mm


def _policy_inputs(params: TurningForceParams, d_mm: float, f_mm: float) -> tuple[float, float, bool]:
    """Inputs (mm) after the out-of-range policy and whether they were outside the box.

    Raises:
        RegressionRangeError: outside the box with policy ``"refuse"``.
    """
    p = params
    outside = not (p.d_min_mm <= d_mm <= p.d_max_mm and p.f_min_mm <= f_mm <= p.f_max_mm)
    if outside:
        if p.out_of_range == "refuse":
            raise RegressionRangeError(d_mm, f_mm, p.box)
        if p.out_of_range == "clamp":
            d_mm = min(max(d_mm, p.d_min_mm), p.d_max_mm)
            f_mm = min(max(f_mm, p.f_min_mm), p.f_max_mm)
    return d_mm, f_mm, outside


def _warning_text(params: TurningForceParams, d_mm: float, f_mm: float, d_used: float, f_used: float) -> str:
    b = params.box
    what = (f"clamped to d = {d_used:g} mm, f = {f_used:g} mm/rev" if params.out_of_range == "clamp"
            else "extrapolating")
    return (f"turning force regression outside its validity box d in [{b[0]:g}, {b[1]:g}] mm, "
            f"f in [{b[2]:g}, {b[3]:g}] mm/rev: d = {d_mm:g} mm, f = {f_mm:g} mm/rev ({what})")


def tangential_force(params: TurningForceParams, d_m: float, f_m_per_rev: float) -> float:
    """Reference tangential force ``F_t`` in N at depth ``d`` (m) and feed ``f`` (m/rev).

    ``0`` when the tool is not engaged (``d <= 0`` or ``f <= 0``). Outside the validity box
    the policy ``params.out_of_range`` applies; ``"warn"`` and ``"clamp"`` issue a
    :class:`RegressionRangeWarning` on every such call.

    Raises:
        RegressionRangeError: outside the box with policy ``"refuse"``.
    """
    d_mm = float(d_m) * 1e3
    f_mm = float(f_m_per_rev) * 1e3
    if not (d_mm > 0.0 and f_mm > 0.0):
        return 0.0
    d_used, f_used, outside = _policy_inputs(params, d_mm, f_mm)
    if outside:
        warnings.warn(_warning_text(params, d_mm, f_mm, d_used, f_used), RegressionRangeWarning, stacklevel=2)
    return math.exp(log_force_mm(params, d_used, f_used))


def feed_per_rev(v_f_m_per_s: float, omega_S_rad_s: float) -> float:
    """Feed per revolution ``f = v_f / N_S`` in m/rev from a feed rate (m/s) and spindle speed (rad/s).

    ``N_S = |omega_S| / (2 pi)`` rev/s. Zero at standstill (``omega_S == 0``) and for a
    non-positive feed rate.
    """
    n_s = abs(float(omega_S_rad_s)) / TWO_PI
    v = float(v_f_m_per_s)
    if n_s <= 0.0 or v <= 0.0:
        return 0.0
    return v / n_s


# --------------------------------------------------------------------------------------
# Fault and the stateful process block
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InsertFracture:
    """Insert fracture at time ``t``: from then on the force level is multiplied by ``force_factor``.

    ``force_factor`` = 1.3 is a chipped edge cutting harder; 0 means the tool stops
    cutting. Build from configuration with ``from_mapping(InsertFracture, data, source, key)``.
    """

    t: float = param("s", "time of the insert fracture", ge=0, le=1e6)
    force_factor: float = param("-", "force multiplier after the fracture (0 = tool stops cutting)", ge=0, le=5)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_value(getattr(self, f.name), f.metadata, "InsertFracture", f.name)


class TurningResult(NamedTuple):
    """Outputs of one :meth:`TurningProcess.evaluate`."""

    F_t: float  #: tangential force, N
    T_C: float  #: cutting torque on the spindle r_WP F_t, N·m (positive opposes positive rotation)


_R_WP_META = {"unit": "m", "doc": "workpiece radius (T_C = r_WP F_t)", "gt": 0.0, "ge": None, "lt": None,
              "le": 1.0, "kind": float}


class TurningProcess:
    """Turning process block (spec B.6): inputs ``d``, ``f`` (or ``v_f``), ``omega_S``, ``t``;
    outputs ``F_t`` and ``T_C = r_WP F_t``.

    The tool cuts only while ``d > 0``, ``f > 0`` and the spindle turns forwards
    (``omega_S > 0``). A modelling choice beyond the spec: the regression is a static map
    without a speed term, and applying its force to a spindle at rest would drive the
    spindle backwards (an unphysical "negative cut").

    Fault state is explicit: :attr:`fault_active` (latched from the first evaluation at
    ``t >= fracture.t`` until :meth:`reset`) and :attr:`force_factor` (1 before).

    Out-of-box bookkeeping: :attr:`out_of_range_count` counts the engaged evaluations
    outside the box, :attr:`warned` tells whether this instance has issued its single
    :class:`RegressionRangeWarning`.

    Args:
        params: validated :class:`TurningForceParams`.
        r_WP: workpiece radius in m (> 0).
        fracture: optional insert fracture event.
        source: origin of the parameters, for error messages.
    """

    def __init__(self, params: TurningForceParams, r_WP: float, fracture: InsertFracture | None = None,
                 source: str = "<arguments>") -> None:
        params.check(source)
        self.params = params
        self.r_WP = check_value(r_WP, _R_WP_META, source, "r_WP")
        if fracture is not None and not isinstance(fracture, InsertFracture):
            raise ConfigError(source, "fracture", f"expected an InsertFracture, got {type(fracture).__name__}")
        self.fracture = fracture
        self.reset()

    def reset(self) -> None:
        """Clear the fault state, the warning flag and the counters."""
        self.fault_active = False
        self.force_factor = 1.0
        self.out_of_range_count = 0
        self.warned = False
        self.F_t = 0.0
        self.T_C = 0.0

    def _update_fault(self, t: float) -> None:
        if self.fracture is not None and not self.fault_active and t >= self.fracture.t:
            self.fault_active = True
            self.force_factor = self.fracture.force_factor

    def evaluate(self, d_m: float, f_m_per_rev: float, omega_S: float, t: float) -> TurningResult:
        """Force and torque at depth ``d`` (m), feed ``f`` (m/rev), spindle speed (rad/s), time ``t`` (s).

        Raises:
            RegressionRangeError: an engaged cut outside the box with policy ``"refuse"``.
        """
        self._update_fault(float(t))
        d_mm = float(d_m) * 1e3
        f_mm = float(f_m_per_rev) * 1e3
        F = 0.0
        if d_mm > 0.0 and f_mm > 0.0 and float(omega_S) > 0.0:
            d_used, f_used, outside = _policy_inputs(self.params, d_mm, f_mm)
            if outside:
                self.out_of_range_count += 1
                if not self.warned:
                    self.warned = True
                    warnings.warn(_warning_text(self.params, d_mm, f_mm, d_used, f_used) + " [warned once per model]",
                                  RegressionRangeWarning, stacklevel=2)
            F = math.exp(log_force_mm(self.params, d_used, f_used)) * self.force_factor
        self.F_t = F
        self.T_C = self.r_WP * F
        return TurningResult(self.F_t, self.T_C)

    def evaluate_feed_rate(self, d_m: float, v_f_m_per_s: float, omega_S: float, t: float) -> TurningResult:
        """As :meth:`evaluate`, with a feed rate ``v_f`` (m/s) turned into ``f = v_f / N_S``."""
        return self.evaluate(d_m, feed_per_rev(v_f_m_per_s, omega_S), omega_S, t)
