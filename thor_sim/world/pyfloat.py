"""Compiled float functions that round exactly as CPython's do (numba).

Compiled kernels that replace plain-Python loops must give bit-identical results, so that
runs stay the same; libm's ``hypot`` (numba's ``math.hypot``) differs from CPython's in
about 0.6 % of cases, so :func:`py_hypot` reimplements CPython's algorithm. It agrees
with ``math.hypot`` bit for bit wherever the larger input is a normal number (checked on
millions of random pairs between 1e-300 and 1e300, ``tests/test_speed_paths.py``); for
subnormal inputs (below 2.2e-308) the last bit may differ.
"""

from __future__ import annotations

import math
from typing import Any

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_DBL_MIN = 2.2250738585072014e-308
_SPLIT = 134217729.0  # 2**27 + 1 (Veltkamp)


@intrinsic
def _bits(typingctx: Any, x: Any) -> Any:
    """The IEEE 754 bits of the double ``x`` as an int64 (a reinterpretation)."""
    if x != types.float64:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _from_bits(typingctx: Any, b: Any) -> Any:
    """The double whose IEEE 754 bits are the int64 ``b`` (a reinterpretation)."""
    if b != types.int64:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@njit(cache=True, inline="always")
def _square(x: float) -> tuple[float, float]:
    """``x * x`` and its rounding error, exactly (Dekker's product)."""
    z = x * x
    t = _SPLIT * x
    hi = t - (t - x)
    lo = x - hi
    return z, ((hi * hi - z) + 2.0 * hi * lo) + lo * lo


@njit(cache=True, inline="always")
def _product(x: float, y: float) -> tuple[float, float]:
    """``x * y`` and its rounding error, exactly (Dekker's product)."""
    z = x * y
    t = _SPLIT * x
    xh = t - (t - x)
    xl = x - xh
    t = _SPLIT * y
    yh = t - (t - y)
    yl = y - yh
    return z, ((xh * yh - z) + xh * yl + xl * yh) + xl * yl


@njit(cache=True)
def py_hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` exactly as CPython computes it (its ``vector_norm``: scaled
    squares summed with exact error terms, then one correction of the square root)."""
    x, y = abs(x), abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    big = x if x > y else y
    if big == 0.0:
        return big
    # frexp's exponent e of ``big`` (big = m * 2**e, 0.5 <= m < 1) from its bits; the
    # scales 2**-e and 2**e built from bits too, where both are normal numbers (then
    # ``h * 2**e`` is ``h / 2**-e`` exactly); libm's frexp / ldexp elsewhere.
    e = ((_bits(big) >> 52) & 0x7FF) - 1022
    if -1021 <= e <= 1022:
        scale = _from_bits((1023 - e) << 52)
        h = _norm(x * scale, y * scale)
        return h * _from_bits((1023 + e) << 52)
    unscale = 1.0
    _, e = math.frexp(big)
    if e < -1023:  # subnormal: make the numbers normal first
        x, y, big, unscale = x / _DBL_MIN, y / _DBL_MIN, big / _DBL_MIN, _DBL_MIN
        _, e = math.frexp(big)
    scale = math.ldexp(1.0, -e)
    return unscale * (_norm(x * scale, y * scale) / scale)


@njit(cache=True, inline="always")
def _norm(x: float, y: float) -> float:
    """CPython's norm of ``(x, y)`` scaled so that the larger is in [0.5, 1): the
    squares summed with exact error terms, then one correction of the square root."""
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x, y):
        hi, lo = _square(v)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _product(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    return h + (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
