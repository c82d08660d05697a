"""3 x 3 products inside compiled kernels (numba), rounded as NumPy's batched ``@`` rounds them.

NumPy's ``R @ x`` on (F, 3, 3) matrices and (F, 3, 1) vectors calls BLAS ``dgemv`` once per frame
(about a microsecond each with its set-up, cold caches included); NumPy's build (OpenBLAS, its
Haswell ``dgemv_t`` kernel on x86-64 with FMA) computes each row as

    y_i = fma(R_i2, x_2, fma(R_i0, x_0, R_i1 x_1)),

and a 3 x 3 by 3 x 3 product (``dgemm``) each entry as ``fma(a_2, b_2, fma(a_1, b_1, a_0 b_0))``.
The helpers here do the same arithmetic with LLVM's ``fma`` intrinsic (one rounding), so that a
kernel can replace those batched products bit for bit on such a host (the tests compare with NumPy).
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):  # noqa: ARG001 (numba's intrinsic signature)
    """``a b + c`` with one rounding (LLVM ``llvm.fma.f64``), in compiled code only."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        double = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [double], ir.FunctionType(double, [double] * 3))
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def gemv_row(r0: float, r1: float, r2: float, x0: float, x1: float, x2: float) -> float:
    """One row of NumPy's ``R @ x`` (3 x 3 by 3): ``fma(r2, x2, fma(r0, x0, r1 x1))``."""
    return fma(r2, x2, fma(r0, x0, r1 * x1))
