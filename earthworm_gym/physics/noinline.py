"""``out_of_line()``: keep the calling kernel's body out of its callers at the LLVM level.

Numba compiles every ``@njit`` function into its own library and links the libraries of
its callees into it; LLVM then inlines a small or single-call callee into each caller and
re-optimises and emits the inlined copy there, once per calling library. For the friction
solve's fallback stages, which are large and taken in a minority of steps, that copies
them several times into every kernel (into ``dynamic_step``, then into each kernel that
calls it). A function whose body starts with ``out_of_line()`` is marked ``noinline``: it
stays one function in each library that links it, called like any other. Arithmetic and
its order are unchanged (no fast-math), so results are bit-identical; only where the
code sits changes (``benchmarks/compile_times.py`` measures the compile time).
"""

from __future__ import annotations

from numba import types
from numba.extending import intrinsic

__all__ = ["out_of_line"]


@intrinsic
def out_of_line(typingctx):
    """Mark the function being compiled ``noinline`` (no code; call it first thing)."""

    def codegen(context, builder, signature, args):
        attrs = builder.function.attributes
        attrs.discard("alwaysinline")  # inherited from a forceinline caller (see above)
        attrs.add("noinline")
        return context.get_dummy_value()

    return types.none(), codegen
