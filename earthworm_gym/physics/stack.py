"""Scratch arrays on the stack of a compiled kernel: :func:`stack_vector`, :func:`stack_matrix`.

Why. A physics step works on some 26 small scratch arrays (shape, plate geometry,
friction rows, solver state). Allocated with ``np.empty`` they live on the heap behind
Numba's reference-counted memory records, and LLVM cannot prove that one of them does
not overlap another or the kernel's arguments: every store to one forces the others to
be reloaded, and loops keep their accumulators in memory. Buffers reserved with
``alloca`` in the kernel's entry block are provably distinct objects, so the optimiser
keeps values in registers. Same arithmetic in the same order: results are bit-identical
to the heap workspace (``benchmarks/bench_physics.py`` measures the step time,
docs/performance.md reports it).

Rules (the arrays carry no memory record, so nothing keeps their storage alive):

* call these only from ``inline="always"`` helpers or from the kernel itself, so that
  the reservation is made in the frame of the kernel that uses the arrays;
* never return such an array from a function that is not inlined, store it in a
  container that outlives the kernel, or hand it back to Python;
* the requested shape must fit the capacity: the kernels check
  ``n_segments <= MAX_SEGMENTS`` (:mod:`earthworm_gym.params`) before making them.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from ..params import MAX_SEGMENTS
from .actuator import PLAN_SIZE

#: float64 elements reserved per array: a vector of 2 (n + 1) entries or a matrix of
#: 2 (n + 1) rows of 3, at the largest n allowed
VECTOR_CAPACITY = 2 * (MAX_SEGMENTS + 1)
MATRIX_CAPACITY = 3 * VECTOR_CAPACITY
#: float64 elements of a robot's actuator plans (2n, PLAN_SIZE) at the largest n allowed
PLAN_CAPACITY = 2 * MAX_SEGMENTS * PLAN_SIZE


def _stack_array(ndim: int, capacity: int):
    """An intrinsic ``f(shape)`` -> C-contiguous float64 array of ``ndim`` dimensions, its
    storage ``capacity`` elements reserved in the entry block of the lowering function."""

    @intrinsic
    def stack_array(typingctx, shape):
        if not (isinstance(shape, types.UniTuple) and len(shape) == ndim
                and isinstance(shape.dtype, types.Integer)):
            return None
        arrty = types.Array(types.float64, ndim, "C")

        def codegen(context, builder, signature, args):
            (shp,) = args
            data = cgutils.alloca_once(builder, context.get_value_type(types.float64),
                                       size=capacity)
            ary = make_array(arrty)(context, builder)
            dims = cgutils.unpack_tuple(builder, shp, ndim)
            intp = context.get_value_type(types.intp)
            strides = []
            stride = ir.Constant(intp, 8)
            for d in reversed(dims):  # C order: the last index is contiguous
                strides.insert(0, stride)
                stride = builder.mul(stride, d)
            populate_array(ary, data=data, shape=dims, strides=strides,
                           itemsize=context.get_constant(types.intp, 8), meminfo=None)
            return ary._getvalue()

        return arrty(shape), codegen

    return stack_array


#: ``stack_vector((k,))``: float64 (k,), k <= VECTOR_CAPACITY, uninitialised
stack_vector = _stack_array(1, VECTOR_CAPACITY)
#: ``stack_matrix((r, c))``: float64 (r, c), r c <= MATRIX_CAPACITY, uninitialised
stack_matrix = _stack_array(2, MATRIX_CAPACITY)
#: ``stack_plans((2n, PLAN_SIZE))``: a copy of a robot's actuator plans, uninitialised
stack_plans = _stack_array(2, PLAN_CAPACITY)
