"""One place for the numba settings of every physics kernel.

Kernels are compiled with ``cache=True`` (compiled once per machine, stored next to the
module) and without ``fastmath``, so results are bit-for-bit reproducible and identical
whether a kernel is called from the direct engine's fused loop or from a node.
"""

from __future__ import annotations

from typing import Any, Callable, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """Compile ``fn`` as an mc-sim physics kernel (nopython, cached, no fastmath)."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)(fn)  # type: ignore[return-value]
