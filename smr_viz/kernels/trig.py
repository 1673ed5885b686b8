"""sin, cos and atan for the kernels, written so that a loop over robots vectorizes.

The compiled kernels call these instead of ``math.sin`` / ``math.cos`` / ``math.atan``.
A call into the C library (libm) is opaque to LLVM's loop vectorizer, so a loop over
robots whose body calls libm runs one robot at a time; these functions are plain
arithmetic with no branches (only selects), so the batched stepper
(:func:`smr_viz.kernels.batch.run_batch`) runs several robots per SIMD instruction. The scalar
path calls the very same functions, so batched and one-by-one runs stay bit-identical.
They are plain ``njit`` functions, not numba-inlined ones: LLVM inlines them into the
vectorized loops all the same, and numba's IR-level inlining of them at every call site
made the first (cold) compile of the kernels 4x longer (55 s instead of 13 s).

Both are the FreeBSD/Sun fdlibm algorithms (``k_sin.c``, ``k_cos.c``, ``e_rem_pio2.c``,
``s_atan.c``; "Developed at SunPro ... Permission to use, copy, modify, and distribute
this software is freely granted, provided that this notice is preserved"), with their
coefficients, made branch-free:

- sin / cos: x = n pi/2 + y with n = round(x 2/pi) and y carried as y0 + y1 (the
  Cody-Waite reduction of ``e_rem_pio2.c``: pi/2 as three 33-bit parts, the second
  iteration always done), then the minimax polynomials of sin and cos on [-pi/4, pi/4]
  and the quadrant n mod 4 picking and signing one of the two. Accurate for
  |x| < 2^20 pi/2 (1.6e6 rad) - far beyond any angle of a run - and within 1 ulp of
  the correctly rounded value there (``tests/test_trig.py`` compares them with libm).
- atan: the argument reduced to [-7/16, 7/16] by one of four identities
  (atan x = atan c + atan((x - c)/(1 + c x)) with c = 1/2, 1, 3/2, infinity), then one
  odd minimax polynomial. Within 1 ulp.

NaN in gives NaN out; sin/cos of +-inf give NaN, atan(+-inf) = +-pi/2.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = ["atan", "cos", "sin", "sincos"]

# e_rem_pio2.c: 2/pi and pi/2 in three 33-bit parts (n * part is exact for |n| < 2^20) and tails
_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21

# k_sin.c, k_cos.c: minimax polynomials on [-pi/4, pi/4]
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit
def sincos(x):
    """(sin x, cos x)."""
    # x = n pi/2 + (y0 + y1)
    n = np.floor(x * _INVPIO2 + 0.5)  # np.floor: a float (math.floor gives an int)
    r = x - n * _PIO2_1
    w = n * _PIO2_2
    t = r
    r = t - w
    w = n * _PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    # k_sin.c and k_cos.c on (y0, y1)
    z = y0 * y0
    v = z * y0
    ps = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    ks = y0 - ((z * (0.5 * y1 - v * ps) - y1) - v * _S1)
    pc = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    hz = 0.5 * z
    wc = 1.0 - hz
    kc = wc + (((1.0 - wc) - hz) + (z * pc - y0 * y1))
    # quadrant n mod 4: (sin, cos) = (ks, kc), (kc, -ks), (-ks, -kc), (-kc, ks)
    q = n - 4.0 * np.floor(0.25 * n)
    s = kc if (q == 1.0 or q == 3.0) else ks
    c = ks if (q == 1.0 or q == 3.0) else kc
    s = -s if q >= 2.0 else s
    c = -c if (q == 1.0 or q == 2.0) else c
    return s, c


@njit
def sin(x):
    """sin x (see :func:`sincos`)."""
    return sincos(x)[0]


@njit
def cos(x):
    """cos x (see :func:`sincos`)."""
    return sincos(x)[1]


# s_atan.c: atan of 1/2, 1, 3/2, infinity as hi + lo, and the polynomial
_ATANHI_0 = 4.63647609000806093515e-01
_ATANHI_1 = 7.85398163397448278999e-01
_ATANHI_2 = 9.82793723247329054082e-01
_ATANHI_3 = 1.57079632679489655800e00
_ATANLO_0 = 2.26987774529616870924e-17
_ATANLO_1 = 3.06161699786838301793e-17
_ATANLO_2 = 1.39033110312309984516e-17
_ATANLO_3 = 6.12323399573676603587e-17
_AT0 = 3.33333333333329318027e-01
_AT1 = -1.99999999998764832476e-01
_AT2 = 1.42857142725034663711e-01
_AT3 = -1.11111104054623557880e-01
_AT4 = 9.09088713343650656196e-02
_AT5 = -7.69187620504482999495e-02
_AT6 = 6.66107313738753120669e-02
_AT7 = -5.83357013379057348645e-02
_AT8 = 4.97687799461593236017e-02
_AT9 = -3.65315727442169155270e-02
_AT10 = 1.62858201153657823623e-02


@njit
def atan(x):
    """atan x."""
    a = abs(x)
    # the reduced argument num / den and atan of the reduction point as hi + lo (0 below 7/16)
    num, den, hi, lo = a, 1.0, 0.0, 0.0
    if a >= 0.4375:
        num, den, hi, lo = 2.0 * a - 1.0, 2.0 + a, _ATANHI_0, _ATANLO_0
    if a >= 0.6875:
        num, den, hi, lo = a - 1.0, a + 1.0, _ATANHI_1, _ATANLO_1
    if a >= 1.1875:
        num, den, hi, lo = a - 1.5, 1.0 + 1.5 * a, _ATANHI_2, _ATANLO_2
    if a >= 2.4375:
        num, den, hi, lo = -1.0, a, _ATANHI_3, _ATANLO_3
    y = num / den
    z = y * y
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    # hi - ((y (s1 + s2) - lo) - y); with hi = lo = 0 this is y - y (s1 + s2), as in s_atan.c
    t = hi - ((y * (s1 + s2) - lo) - y)
    return math.copysign(t, x)
