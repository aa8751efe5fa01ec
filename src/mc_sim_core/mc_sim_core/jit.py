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


def inline_kernel(fn: F) -> F:
    """``fn`` compiled for numba-IR inlining into the kernel that calls it (no fastmath,
    numpy error model; the calling ``@kernel`` owns and caches the code). The numerics are
    those of :func:`kernel`: same operations, same order. A kernel calling another kernel
    makes a real call (a parameter tuple goes flattened through the stack on every call);
    fused loops call the inline variant instead (see ``mc_sim_drives.inline``)."""
    return numba.njit(inline="always", fastmath=False, error_model="numpy", nogil=True)(fn)  # type: ignore[return-value]
