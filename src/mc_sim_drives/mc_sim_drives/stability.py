"""Step-size rules shared by the drive models (plain numpy, evaluated once at start-up).

A drive's mechanics is a chain of lumped inertias joined by linear spring-dampers. Its
linearisation (friction reduced to its viscous part) is ``M q'' + D q' + K q = 0``. The
largest modulus of the eigenvalues of the first-order system matrix is the fastest rate
``lambda_max`` (rad/s) the integrator must resolve: for an under-damped mode it is the
natural angular frequency, for an over-damped one the fast real pole.

Symplectic Euler is stable for ``dt * lambda_max < 2`` and has a relative frequency error
``~ (dt * lambda_max)^2 / 24``. mc-sim requires ``dt * lambda_max <= MAX_DT_RATE`` = 0.5
(frequency error about 1 %, far inside the stability limit).
"""

from __future__ import annotations

import math

import numpy as np

#: Largest allowed ``dt * lambda_max`` of the mechanical chain.
MAX_DT_RATE = 0.5

#: Every first-order lag / time constant ``T`` must satisfy ``dt <= T / MIN_STEPS_PER_LAG``.
MIN_STEPS_PER_LAG = 10.0


def fastest_rate(M: np.ndarray, D: np.ndarray, K: np.ndarray) -> float:
    """Largest |eigenvalue| (rad/s) of ``M q'' + D q' + K q = 0``.

    Args:
        M: diagonal inertia / mass matrix (n x n).
        D: damping matrix (n x n).
        K: stiffness matrix (n x n).
    """
    n = M.shape[0]
    with np.errstate(all="ignore"):
        Minv = np.linalg.inv(M)
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Minv @ K
        A[n:, n:] = -Minv @ D
    if not np.all(np.isfinite(A)):  # parameters at the edge of float range: no step is fine enough
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def refuse_coarse_step(dt: float, limit: tuple[float, str], model: str, source: str, key: str) -> None:
    """Raise ConfigError unless ``0 < dt <= limit[0]``; ``limit`` = (dt_max in s, binding rule)."""
    import math

    from mc_sim_core.errors import ConfigError

    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ConfigError(source, key, f"step must be a finite number > 0 s, got {dt!r}")
    dt_max, why = limit
    if dt > dt_max:
        raise ConfigError(source, key, f"step {dt:g} s is too coarse for the {model}: allowed (0, {dt_max:.4g}] s ({why})")
