"""IR-level inlining of a step function into fused kernel loops.

``mc_sim_core.jit.kernel`` compiles stand-alone kernels. A kernel that calls another one
makes a real function call, and the flattened parameter tuple (about 40-60 scalar
arguments) goes through the stack on every call. The loop also cannot hoist the
divisions that depend only on the parameters. :func:`inline_kernel` compiles the same
Python function with ``inline="always"``, so numba pastes its IR into the caller. The
caller is an ``@kernel`` (cached, no fastmath), which owns the compiled code. The
numerics are identical: same operations, same order, no fastmath.
"""

from __future__ import annotations

from mc_sim_core.jit import inline_kernel

__all__ = ["inline_kernel"]
