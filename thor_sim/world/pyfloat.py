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

from numba import njit

_DBL_MIN = 2.2250738585072014e-308
_SPLIT = 134217729.0  # 2**27 + 1 (Veltkamp)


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
    unscale = 1.0
    _, e = math.frexp(big)
    if e < -1023:  # subnormal: make the numbers normal first
        x, y, big, unscale = x / _DBL_MIN, y / _DBL_MIN, big / _DBL_MIN, _DBL_MIN
        _, e = math.frexp(big)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x * scale, y * scale):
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
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return unscale * (h / scale)
