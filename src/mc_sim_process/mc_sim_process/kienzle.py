"""Kienzle specific-cutting-force law (spec A.3.3, König et al. 1981 / VDEh form).

Per tooth, with back engagement ``a_p`` and chip thickness ``h`` **in mm** and the
specific forces in N/mm² (the one non-SI corner of mc-sim, spec §0 "Units")::

    F_c = a_p / sin(kappa) * k_c11 * h ** (1 - m_c)      cutting (tangential) force, N
    F_f = a_p / sin(kappa) * k_f11 * h ** (1 - m_f)      feed force, N
    F_p = a_p / sin(kappa) * k_p11 * h ** (1 - m_p)      passive force, N

Material sets live in ``config/materials.yaml`` (Table A-3, all [PROP]); build one with
``from_mapping(KienzleMaterial, data, source, prefix)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mc_sim_core.params import param


@dataclass(frozen=True)
class KienzleMaterial:
    """Kienzle constants of one work material (spec Table A-3)."""

    k_c11: float = param("N/mm²", "specific cutting force at h = b = 1 mm", gt=0, le=1e5)
    one_minus_m_c: float = param("-", "cutting-force exponent 1 - m_c", gt=0, le=1)
    k_f11: float = param("N/mm²", "specific feed force at h = b = 1 mm", gt=0, le=1e5)
    one_minus_m_f: float = param("-", "feed-force exponent 1 - m_f", gt=0, le=1)
    k_p11: float = param("N/mm²", "specific passive force at h = b = 1 mm", gt=0, le=1e5)
    one_minus_m_p: float = param("-", "passive-force exponent 1 - m_p", gt=0, le=1)


def kienzle_forces(material: KienzleMaterial, a_p_mm: float, h_mm: float, sin_kappa: float = 1.0) -> tuple[float, float, float]:
    """Reference (pure Python) ``(F_c, F_f, F_p)`` in N for one tooth; ``a_p``, ``h`` in mm.

    Returns zeros for ``h <= 0``. The numba kernel in :mod:`mc_sim_process.milling`
    evaluates the same expressions.
    """
    if h_mm <= 0.0:
        return 0.0, 0.0, 0.0
    b = a_p_mm / sin_kappa
    return (
        b * material.k_c11 * math.pow(h_mm, material.one_minus_m_c),
        b * material.k_f11 * math.pow(h_mm, material.one_minus_m_f),
        b * material.k_p11 * math.pow(h_mm, material.one_minus_m_p),
    )
