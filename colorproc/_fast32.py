"""float32 kernels: the same conversions as :mod:`colorproc._kernels`, computed in float32 arithmetic
with tables and polynomials in place of libm's transcendental calls.

float64 input always takes the exact kernels; these serve float32 input, where an error of a few
float32 ulps is invisible and the libm calls (pow, cbrt, atan2, cos) would cost 5 to 15 times the
memory traffic. Every approximation is bounded and tested against the float64 kernels
(``tests/colorproc/test_fast32.py``):

- power functions (sRGB decoding ``u^2.4``, encoding ``L^(1/2.4)``, the Lab cube root) split as
  ``x = m 2^e``: a degree-9 polynomial for ``m^p`` on [1, 2) and ``2^(p e)`` from four selected
  powers over sixteen octaves, evaluated in float64 (relative error below 2e-9, so the float32 result is correctly rounded
  or one ulp off); the exact formula outside those octaves;
- the fused sRGB -> XYZ and XYZ -> sRGB kernels (:func:`srgb_to_xyz`, :func:`xyz_to_srgb`) take shorter
  versions (:func:`build_short_power_poly`, :data:`POW_DECODE_XYZ`, :data:`POW_ENCODE_XYZ`): degree 7
  for ``u^2.4`` (relative error 2.4e-9) with its five octave factors picked by selects (of
  ``u' = v + 0.055`` in [2^-4, 2), that is v < 1.9; larger values take the exact formula), degree 7
  for ``L^(1/2.4)`` (2.6e-8), both near-minimax (least squares on Chebyshev nodes) and evaluated in
  FLOAT32 (coefficients rounded to float32; twice the SIMD lanes of float64, which made these kernels
  1.3-1.5x faster): measured over 2e7 random float32, decoding is within 4.4 ulps of the exact value
  (mean 0.28 ulp), encoding within 4.8 (mean 0.34), that is below 3.5e-7 relative; the fused
  sRGB -> Lab kernel takes the same decoding and a degree-7 float32 cube root (:data:`POW_CBRT_LAB`;
  its Lab within 1.2e-4 (dE76) of the float64 kernel's, at half the time);
- ``atan`` by a least-squares polynomial of degree 8 in ``a^2`` on [0, 1] (error 1.2e-8 rad);
- ``sin``/``cos`` on [-pi/3, pi/3] by polynomials of degree 4 in ``v^2`` with float32 coefficients
  (error below 9e-9 and 1.5e-9, as low as degree 7 gets once its coefficients are float32).

Layout: the pixels are cut into chunks of :data:`CHUNK`; a kernel call takes the chunks of the pixel
range ``i0 .. i1 - 1`` (``i0`` a multiple of :data:`CHUNK`), and ranges run on numba's threads
(:func:`colorproc._array.run_kernel`); each chunk is copied into
three planar buffers (structure of arrays), transformed there by a branch-free loop that the compiler
vectorises (selects instead of branches, no table reads), and copied back interleaved. Where the
transfer function is applied to every value alike (sRGB -> XYZ decodes before its matrix, XYZ -> sRGB
encodes after it), it runs as one flat loop over the chunk's 3 x CHUNK values, which keeps the
polynomial's constants in registers (1.1-1.2x faster than the three channels in one loop). Values
outside a table's range (and NaN) are flagged by the vector loop and redone by the exact formula in a
scalar pass over that chunk only. Every kernel lets the compiler fuse ``a * b + c`` into one FMA
(``fastmath={"contract"}``, one rounding instead of two, nothing else relaxed), which halves the
polynomial work.
"""

from __future__ import annotations

import math

import numpy as np

from . import _kernels as K
from .jit import njit

# a * b + c fused into one FMA (one rounding instead of two); nothing else relaxed. The scalar pieces
# are compiled functions of their own that LLVM inlines, not copied into each caller by numba
# (inline="always"): that copying doubled the kernels' compile time for the same speed
_OPTS = dict(cache=True, nogil=True, fastmath={"contract"}, error_model="numpy")  # x / 0: inf or NaN, as numpy
CHUNK = 1024

def _fit_even(func, lo, hi, deg):
    v = (np.arange(8000) + 0.5) / 8000 * (hi - lo) + lo
    return np.polynomial.polynomial.polyfit(v * v, func(v), deg).astype(np.float32)


def _atan_coeffs():
    a = (np.arange(8000) + 0.5) / 8000
    c = np.polynomial.polynomial.polyfit(a * a, np.arctan(a) / a, 8)
    return c.astype(np.float32)


def _encode_exact(v):
    v = np.asarray(v, dtype=np.float64)
    return 1.055 * v ** (1.0 / 2.4) - 0.055


def build_power_poly(p: float, emin: int):
    """``x ** p`` for ``x`` in [2**emin, 2**(emin + 16)) as ``m ** p * 2 ** (p e)`` with ``x = m 2**e``,
    ``m`` in [1, 2): a degree-9 least-squares polynomial in ``m - 1.5`` (relative error < 2e-9, far
    below float32's 6e-8) and ``2 ** (p e)`` as ``2 ** (p emin)`` times the powers ``2 ** (p 2**b)``
    selected by the bits ``b`` of ``e - emin``. Returns the 10 coefficients, the 5 factors (float64
    tuples) and ``(emin, upper bound)``."""
    m = 1.0 + (np.arange(8000) + 0.5) / 8000
    coef = np.polynomial.polynomial.polyfit(m - 1.5, m**p, 9)
    factors = (2.0 ** (p * emin), 2.0**p, 2.0 ** (2 * p), 2.0 ** (4 * p), 2.0 ** (8 * p))
    return tuple(float(c) for c in coef), tuple(float(f) for f in factors), (emin, 2.0 ** (emin + 16))


def build_short_power_poly(p: float, emin: int, octaves: int, deg: int):
    """``x ** p`` for ``x`` in [2**emin, 2**(emin + octaves)) as ``m ** p * 2 ** (p e)`` (``x = m 2**e``,
    ``m`` in [1, 2)): a degree-``deg`` polynomial in ``m - 1.5``, least squares in relative error on
    Chebyshev nodes (near-minimax), and the ``octaves`` factors ``2 ** (p e)`` themselves (picked by a
    chain of selects). Returns the coefficients, the factors (float64 tuples) and ``(emin, upper bound)``;
    :func:`poly_rel_error` gives the polynomial's relative error."""
    t = 0.5 * np.cos(np.pi * (np.arange(4000) + 0.5) / 4000)
    coef = np.polynomial.polynomial.polyfit(t, (1.5 + t) ** p, deg, w=(1.5 + t) ** -p)
    factors = tuple(float(2.0 ** (p * e)) for e in range(emin, emin + octaves))
    return tuple(float(c) for c in coef), factors, (emin, 2.0 ** (emin + octaves))


def poly_rel_error(p: float, coef) -> float:
    """Largest relative error of ``polyval(m - 1.5, coef)`` against ``m ** p`` on [1, 2] (dense grid)."""
    m = np.linspace(1.0, 2.0, 400_001)
    return float(np.abs(np.polynomial.polynomial.polyval(m - 1.5, coef) / m**p - 1.0).max())


# polynomial powers (see build_power_poly): decoding u**2.4 with u = (v + 0.055) / 1.055 >= 0.0905 > 2**-4;
# encoding L**(1/2.4) for L > 3.13e-3 > 2**-9; the Lab cube root for t > 8.86e-3 > 2**-7
POW_DECODE = build_power_poly(2.4, -4)
POW_ENCODE = build_power_poly(1.0 / 2.4, -9)
POW_CBRT = build_power_poly(1.0 / 3.0, -7)
# the fused sRGB -> XYZ and XYZ -> sRGB kernels: degree 7 for u**2.4 (relative error 2.4e-9) over the
# five octaves u' = v + 0.055 in [2**-4, 2) (v < 1.9: every in-gamut value and some headroom); degree
# 7 for L**(1/2.4) (2.6e-8) over L in [2**-9, 2**7); both evaluated in float32
POW_DECODE_XYZ = build_short_power_poly(2.4, -4, 5, 7)
POW_ENCODE_XYZ = (build_short_power_poly(1.0 / 2.4, -9, 16, 7)[0],) + POW_ENCODE[1:]
_EX_R = POW_ENCODE_XYZ[2]
_EX_EMIN = np.int32(_EX_R[0])
# ... evaluated in float32 (twice the SIMD lanes of float64): the coefficients rounded to float32;
# decoding takes the mantissa of u' = v + 0.055 (one rounding) and folds 1.055 ** -2.4 into the
# octave factors; encoding folds the 1.055 into its first factor
_DX_C = tuple(np.float32(c) for c in POW_DECODE_XYZ[0])
_DX_F = tuple(np.float32(f / 1.055**2.4) for f in POW_DECODE_XYZ[1])
_EX_C = tuple(np.float32(c) for c in POW_ENCODE_XYZ[0])
_EX_F = (np.float32(1.055 * POW_ENCODE_XYZ[1][0]),) + tuple(np.float32(f) for f in POW_ENCODE_XYZ[1][1:])
# the fused sRGB -> Lab kernel: the XYZ decoding above and the cube root t**(1/3) for t in [2**-7, 2**9)
# by a degree-7 polynomial on the mantissa (POW_CBRT's octave factors), also in float32
POW_CBRT_LAB = (build_short_power_poly(1.0 / 3.0, -7, 16, 7)[0],) + POW_CBRT[1:]
_CB_C = tuple(np.float32(c) for c in POW_CBRT_LAB[0])
_CB_F = tuple(np.float32(f) for f in POW_CBRT_LAB[1])
_CB_EMIN = np.int32(POW_CBRT_LAB[2][0])
_CB_HI = np.float32(POW_CBRT_LAB[2][1])
ATAN_C = _atan_coeffs()
# degree 4 in v^2: with float32 coefficients degree 4 and 7 both come within 9e-9 (sin) and 1.5e-9 (cos)
SIN_C = _fit_even(lambda v: np.sin(v) / v, -math.pi / 3, math.pi / 3, 4)
COS_C = _fit_even(np.cos, -math.pi / 3, math.pi / 3, 4)

F_DECODE_T = np.float32(K.SRGB_DECODE_T)
F_ENCODE_T = np.float32(K.SRGB_ENCODE_T)
F_CIE_E = np.float32(K.CIE_E)
F_CIE_K = np.float32(K.CIE_K)


# ----------------------------------------------------------------------------------------------------
# scalar pieces, branch-free (inlined into the vector loops)


@njit(**_OPTS)
def _powm(x, c, tab, emin):
    """``x ** p`` by :func:`build_power_poly`'s pieces; ``x`` float64 within their range (any other
    value gives a wrong but finite-or-NaN result that the caller replaces)."""
    eb, t = _mant(x)
    e = eb - np.int64(1023)
    p = (((((((((c[9] * t + c[8]) * t + c[7]) * t + c[6]) * t + c[5]) * t + c[4]) * t + c[3]) * t + c[2])
          * t + c[1]) * t + c[0])
    k = e - emin
    one = 1.0
    f = tab[0] * (tab[1] if (k & 1) != 0 else one) * (tab[2] if (k & 2) != 0 else one)
    f = f * (tab[3] if (k & 4) != 0 else one) * (tab[4] if (k & 8) != 0 else one)
    return p * f


@njit(**_OPTS)
def _mant(x):
    """``x`` float64 > 0 as (biased exponent, ``m - 1.5``) with ``x = m 2**e``, ``m`` in [1, 2)."""
    bits = np.float64(x).view(np.int64)
    t = np.int64((bits & np.int64(0xFFFFFFFFFFFFF)) | np.int64(0x3FF0000000000000)).view(np.float64) - 1.5
    return bits >> np.int64(52), t


@njit(**_OPTS)
def _mant32(x):
    """``x`` float32 > 0 as (biased exponent, ``m - 1.5``) with ``x = m 2**e``, ``m`` in [1, 2)."""
    bits = np.float32(x).view(np.int32)
    t = np.int32((bits & np.int32(0x7FFFFF)) | np.int32(0x3F800000)).view(np.float32) - np.float32(1.5)
    return bits >> np.int32(23), t


@njit(**_OPTS)
def _decode5(v, c, f):
    """sRGB decoding of float32 ``v`` by POW_DECODE_XYZ in float32 (8 coefficients, 5 octave factors
    with 1.055 ** -2.4 folded in, of ``u' = v + 0.055``); right for ``v < 1.9`` (see
    :func:`_decode5_ok`), finite or NaN otherwise."""
    eb, t = _mant32(v + np.float32(0.055))
    p = ((((((c[7] * t + c[6]) * t + c[5]) * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0]
    k = eb - np.int32(127 - 4)
    fk = f[0]
    fk = f[1] if k >= 1 else fk
    fk = f[2] if k >= 2 else fk
    fk = f[3] if k >= 3 else fk
    fk = f[4] if k >= 4 else fk
    pw = p * fk
    return v * np.float32(1.0 / 12.92) if v <= F_DECODE_T else pw


@njit(**_OPTS)
def _decode5_ok(v):
    return v < np.float32(1.9)  # False for NaN; u' = v + 0.055 < 2 stays in the five octaves


@njit(**_OPTS)
def _pow16(x, c, tab, emin):
    """``x ** p`` in float32 for float32 ``x`` > 0 over 16 octaves from ``2 ** emin``: a degree-7
    polynomial ``c`` on the mantissa times ``2 ** (p e)`` from the four factors ``tab`` selected by
    the bits of the exponent, as in :func:`_powm` (wrong but finite or NaN outside the octaves)."""
    eb, t = _mant32(x)
    p = ((((((c[7] * t + c[6]) * t + c[5]) * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0]
    k = eb - np.int32(127) - emin
    one = np.float32(1.0)
    f = tab[0] * (tab[1] if (k & 1) != 0 else one) * (tab[2] if (k & 2) != 0 else one)
    f = f * (tab[3] if (k & 4) != 0 else one) * (tab[4] if (k & 8) != 0 else one)
    return p * f


@njit(**_OPTS)
def _encode16(v, c, tab, emin):
    """sRGB encoding of float32 ``v`` by POW_ENCODE_XYZ in float32 (:func:`_pow16`, 1.055 folded into
    the first factor); right where :func:`_encode_ok` holds."""
    pw = _pow16(v, c, tab, emin) - np.float32(0.055)  # one FMA
    return v * np.float32(12.92) if v <= F_ENCODE_T else pw


@njit(**_OPTS)
def _cbrt16(t, c, tab, emin):
    """The CIE function f of float32 ``t`` with the cube root by POW_CBRT_LAB in float32
    (:func:`_pow16`); right for ``t < _CB_HI``."""
    return _pow16(t, c, tab, emin) if t > F_CIE_E else (F_CIE_K * t + np.float32(16.0)) * np.float32(1.0 / 116.0)


@njit(**_OPTS)
def _decode_v(v, pc, pt, prange_):
    u = (np.float64(v) + 0.055) * (1.0 / 1.055)
    pw = np.float32(_powm(u, pc, pt, prange_[0]))
    return v * np.float32(1.0 / 12.92) if v <= F_DECODE_T else pw


@njit(**_OPTS)
def _decode_ok(v):
    return v < np.float32(4096.0)  # False for NaN and values beyond the polynomial's 2**12 (u < 4096)


@njit(**_OPTS)
def _decode_exact(v):
    if v <= F_DECODE_T:
        return v / np.float32(12.92)
    return np.float32(((np.float64(v) + 0.055) / 1.055) ** 2.4)


@njit(**_OPTS)
def _encode_v(v, pc, pt, prange_):
    pw = np.float32(1.055 * _powm(np.float64(v), pc, pt, prange_[0]) - 0.055)
    return v * np.float32(12.92) if v <= F_ENCODE_T else pw


@njit(**_OPTS)
def _encode_ok(v, prange_):
    return v < prange_[1]  # False for NaN and values above the polynomial's range


@njit(**_OPTS)
def _encode_exact(v):
    if v <= F_ENCODE_T:
        return v * np.float32(12.92)
    return np.float32(1.055 * np.float64(v) ** (1.0 / 2.4) - 0.055)


@njit(**_OPTS)
def _lab_f_v(t, pc, pt, prange_):
    pw = np.float32(_powm(np.float64(t), pc, pt, prange_[0]))
    return pw if t > F_CIE_E else (F_CIE_K * t + np.float32(16.0)) * np.float32(1.0 / 116.0)


@njit(**_OPTS)
def _lab_f_exact(t):
    if t > F_CIE_E:
        return np.float32(np.cbrt(np.float64(t)))
    return (F_CIE_K * t + np.float32(16.0)) / np.float32(116.0)


@njit(**_OPTS)
def _lab_finv32(f):
    f3 = f * f * f
    return f3 if f3 > F_CIE_E else (np.float32(116.0) * f - np.float32(16.0)) / F_CIE_K


@njit(**_OPTS)
def _mul3(mm, a, b, c):
    """``mm @ (a, b, c)`` for a 3 x 3 float32 matrix."""
    return (
        mm[0, 0] * a + mm[0, 1] * b + mm[0, 2] * c,
        mm[1, 0] * a + mm[1, 1] * b + mm[1, 2] * c,
        mm[2, 0] * a + mm[2, 1] * b + mm[2, 2] * c,
    )


@njit(**_OPTS)
def _lab_out(fx, fy, fz):
    """L*, a*, b* from the three values of the CIE function f."""
    return (
        np.float32(116.0) * fy - np.float32(16.0),
        np.float32(500.0) * (fx - fy),
        np.float32(200.0) * (fy - fz),
    )


@njit(**_OPTS)
def _load3(src, a, m, X, Y, Z):
    # through the flat view: 1-D indexing with stride 3 runs at copy speed, 2-D indexing 1.5x slower
    s = src.reshape(src.size)[3 * a: 3 * (a + m)]
    for j in range(m):
        X[j] = s[3 * j]
        Y[j] = s[3 * j + 1]
        Z[j] = s[3 * j + 2]


@njit(**_OPTS)
def _chunk(src, c):
    """Chunk ``c`` of an (N, 3) array: its first pixel, its length and its three planes (copies)."""
    n = src.shape[0]
    a = c * CHUNK
    cnt = min(n, a + CHUNK) - a
    buf = np.empty((3, CHUNK), dtype=np.float32)
    X, Y, Z = buf[0], buf[1], buf[2]
    _load3(src, a, cnt, X, Y, Z)
    return a, cnt, X, Y, Z


@njit(**_OPTS)
def _store3(dst, a, m, X, Y, Z):
    d = dst.reshape(dst.size)[3 * a: 3 * (a + m)]
    for j in range(m):
        d[3 * j] = X[j]
        d[3 * j + 1] = Y[j]
        d[3 * j + 2] = Z[j]


@njit(**_OPTS)
def _m3(m, scale_rows, scale_cols):
    """float32 copy of ``m`` with rows divided by ``scale_rows`` and columns multiplied by ``scale_cols``."""
    out = np.empty((3, 3), dtype=np.float32)
    for r in range(3):
        for c in range(3):
            out[r, c] = np.float32(m[r, c] / scale_rows[r] * scale_cols[c])
    return out


# ----------------------------------------------------------------------------------------------------
# kernels over C-contiguous (N, 3) float32, or flat (N,) for the transfer functions


@njit(**_OPTS)
def matrix3(src, dst, m, i0, i1):
    m00, m01, m02 = np.float32(m[0, 0]), np.float32(m[0, 1]), np.float32(m[0, 2])
    m10, m11, m12 = np.float32(m[1, 0]), np.float32(m[1, 1]), np.float32(m[1, 2])
    m20, m21, m22 = np.float32(m[2, 0]), np.float32(m[2, 1]), np.float32(m[2, 2])
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        for i in range(c * CHUNK, min(n, c * CHUNK + CHUNK)):
            a = src[i, 0]
            b = src[i, 1]
            d = src[i, 2]
            dst[i, 0] = m00 * a + m01 * b + m02 * d
            dst[i, 1] = m10 * a + m11 * b + m12 * d
            dst[i, 2] = m20 * a + m21 * b + m22 * d


@njit(**_OPTS)
def srgb_decode(src, dst, dc, dt, dr, i0, i1):
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a = c * CHUNK
        b = min(n, a + CHUNK)
        ok = True
        for i in range(a, b):
            v = src[i]
            dst[i] = _decode_v(v, dc, dt, dr)
            ok &= _decode_ok(v)
        if not ok:
            for i in range(a, b):
                if not _decode_ok(src[i]):
                    dst[i] = _decode_exact(src[i])


@njit(**_OPTS)
def srgb_encode(src, dst, ec, et, er, i0, i1):
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a = c * CHUNK
        b = min(n, a + CHUNK)
        ok = True
        for i in range(a, b):
            v = src[i]
            dst[i] = _encode_v(v, ec, et, er)
            ok &= _encode_ok(v, er)
        if not ok:
            for i in range(a, b):
                if not _encode_ok(src[i], er):
                    dst[i] = _encode_exact(src[i])


@njit(**_OPTS)
def _m3_scalars(m):
    mm = _m3(m, np.ones(3), np.ones(3))
    return (mm[0, 0], mm[0, 1], mm[0, 2], mm[1, 0], mm[1, 1], mm[1, 2], mm[2, 0], mm[2, 1], mm[2, 2]), mm


@njit(**_OPTS)
def srgb_to_xyz(src, dst, m, i0, i1):
    # the shorter POW_DECODE_XYZ, as module constants (numba folds them into the code). The decoding
    # runs over the chunk's interleaved values as one flat loop (one value per lane: the constants
    # stay in registers), the matrix as the chunk is written back
    (m00, m01, m02, m10, m11, m12, m20, m21, m22), mm = _m3_scalars(m)
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a = c * CHUNK
        cnt = min(n, a + CHUNK) - a
        buf = np.empty(3 * CHUNK, dtype=np.float32)
        s = src.reshape(src.size)[3 * a: 3 * (a + cnt)]
        ok = True
        for j in range(3 * cnt):
            v = s[j]
            ok &= _decode5_ok(v)
            buf[j] = _decode5(v, _DX_C, _DX_F)
        if not ok:
            for j in range(3 * cnt):
                if not _decode5_ok(s[j]):
                    buf[j] = _decode_exact(s[j])
        d = dst.reshape(dst.size)[3 * a: 3 * (a + cnt)]
        for j in range(cnt):
            r, g, b = buf[3 * j], buf[3 * j + 1], buf[3 * j + 2]
            d[3 * j] = m00 * r + m01 * g + m02 * b
            d[3 * j + 1] = m10 * r + m11 * g + m12 * b
            d[3 * j + 2] = m20 * r + m21 * g + m22 * b


@njit(**_OPTS)
def xyz_to_srgb(src, dst, m, i0, i1):
    # POW_ENCODE_XYZ, as module constants (numba folds them into the code). The matrix fills three
    # planes of the chunk; the encoding runs over them as one flat loop (one value per lane: the
    # constants stay in registers); values outside the polynomial's range take the exact formula
    (m00, m01, m02, m10, m11, m12, m20, m21, m22), mm = _m3_scalars(m)
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a = c * CHUNK
        cnt = min(n, a + CHUNK) - a
        buf = np.empty(3 * CHUNK, dtype=np.float32)
        if cnt < CHUNK:
            buf[:] = 0.0  # the planes' unused tails, encoded but never stored
        s = src.reshape(src.size)[3 * a: 3 * (a + cnt)]
        for j in range(cnt):
            x, y, z = s[3 * j], s[3 * j + 1], s[3 * j + 2]
            buf[j] = m00 * x + m01 * y + m02 * z
            buf[CHUNK + j] = m10 * x + m11 * y + m12 * z
            buf[2 * CHUNK + j] = m20 * x + m21 * y + m22 * z
        ok = True
        for j in range(3 * CHUNK):
            v = buf[j]
            ok &= _encode_ok(v, _EX_R)
            buf[j] = _encode16(v, _EX_C, _EX_F, _EX_EMIN)
        if not ok:
            for j in range(cnt):
                r, g, b = _mul3(mm, s[3 * j], s[3 * j + 1], s[3 * j + 2])
                if not (_encode_ok(r, _EX_R) & _encode_ok(g, _EX_R) & _encode_ok(b, _EX_R)):
                    buf[j], buf[CHUNK + j], buf[2 * CHUNK + j] = _encode_exact(r), _encode_exact(g), _encode_exact(b)
        d = dst.reshape(dst.size)[3 * a: 3 * (a + cnt)]
        for j in range(cnt):
            d[3 * j], d[3 * j + 1], d[3 * j + 2] = buf[j], buf[CHUNK + j], buf[2 * CHUNK + j]


@njit(**_OPTS)
def srgb_to_lab(src, dst, m, white, i0, i1):
    # POW_DECODE_XYZ and POW_CBRT_LAB in float32, as module constants (numba folds them into the code)
    chi = _CB_HI
    mm = _m3(m, white.copy(), np.ones(3))  # X / Xn directly (a writable copy: one _m3 for all callers)
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a, cnt, X, Y, Z = _chunk(src, c)
        ok = True
        for j in range(cnt):
            r0, g0, b0 = X[j], Y[j], Z[j]
            r = _decode5(r0, _DX_C, _DX_F)
            g = _decode5(g0, _DX_C, _DX_F)
            b = _decode5(b0, _DX_C, _DX_F)
            tx, ty, tz = _mul3(mm, r, g, b)
            ok &= _decode5_ok(r0) & _decode5_ok(g0) & _decode5_ok(b0) & (tx < chi) & (ty < chi) & (tz < chi)
            fx = _cbrt16(tx, _CB_C, _CB_F, _CB_EMIN)
            fy = _cbrt16(ty, _CB_C, _CB_F, _CB_EMIN)
            fz = _cbrt16(tz, _CB_C, _CB_F, _CB_EMIN)
            X[j], Y[j], Z[j] = _lab_out(fx, fy, fz)
        if not ok:
            for j in range(cnt):
                r = _decode_exact(src[a + j, 0])
                g = _decode_exact(src[a + j, 1])
                b = _decode_exact(src[a + j, 2])
                tx, ty, tz = _mul3(mm, r, g, b)
                if not (_decode5_ok(src[a + j, 0]) & _decode5_ok(src[a + j, 1]) & _decode5_ok(src[a + j, 2])
                        & (tx < chi) & (ty < chi) & (tz < chi)):
                    fx, fy, fz = _lab_f_exact(tx), _lab_f_exact(ty), _lab_f_exact(tz)
                    X[j], Y[j], Z[j] = _lab_out(fx, fy, fz)
        _store3(dst, a, cnt, X, Y, Z)


@njit(**_OPTS)
def xyz_to_lab(src, dst, white, cc, ct, cr, i0, i1):
    chi = cr[1]
    iw = np.empty(3, dtype=np.float32)
    for k in range(3):
        iw[k] = np.float32(1.0 / white[k])
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a, cnt, X, Y, Z = _chunk(src, c)
        ok = True
        for j in range(cnt):
            tx, ty, tz = X[j] * iw[0], Y[j] * iw[1], Z[j] * iw[2]
            ok &= (tx < chi) & (ty < chi) & (tz < chi)
            fx = _lab_f_v(tx, cc, ct, cr)
            fy = _lab_f_v(ty, cc, ct, cr)
            fz = _lab_f_v(tz, cc, ct, cr)
            X[j], Y[j], Z[j] = _lab_out(fx, fy, fz)
        if not ok:
            for j in range(cnt):
                tx, ty, tz = src[a + j, 0] * iw[0], src[a + j, 1] * iw[1], src[a + j, 2] * iw[2]
                if not ((tx < chi) & (ty < chi) & (tz < chi)):
                    fx, fy, fz = _lab_f_exact(tx), _lab_f_exact(ty), _lab_f_exact(tz)
                    X[j], Y[j], Z[j] = _lab_out(fx, fy, fz)
        _store3(dst, a, cnt, X, Y, Z)


@njit(**_OPTS)
def lab_to_srgb(src, dst, minv, white, ec, et, er, i0, i1):
    mm = _m3(minv, np.ones(3), white.copy())  # X / Xn in directly (a writable copy, as above)
    ke = np.float32(K.CIE_K * K.CIE_E)
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a, cnt, X, Y, Z = _chunk(src, c)
        ok = True
        for j in range(cnt):
            L = X[j]
            fy = (L + np.float32(16.0)) * np.float32(1.0 / 116.0)
            fx = fy + Y[j] * np.float32(1.0 / 500.0)
            fz = fy - Z[j] * np.float32(1.0 / 200.0)
            yr = fy * fy * fy if L > ke else L * np.float32(1.0 / K.CIE_K)
            xr = _lab_finv32(fx)
            zr = _lab_finv32(fz)
            r, g, b = _mul3(mm, xr, yr, zr)
            ok &= _encode_ok(r, er) & _encode_ok(g, er) & _encode_ok(b, er)
            X[j] = _encode_v(r, ec, et, er)
            Y[j] = _encode_v(g, ec, et, er)
            Z[j] = _encode_v(b, ec, et, er)
        if not ok:
            for j in range(cnt):
                L = src[a + j, 0]
                fy = (L + np.float32(16.0)) * np.float32(1.0 / 116.0)
                fx = fy + src[a + j, 1] * np.float32(1.0 / 500.0)
                fz = fy - src[a + j, 2] * np.float32(1.0 / 200.0)
                yr = fy * fy * fy if L > ke else L * np.float32(1.0 / K.CIE_K)
                xr = _lab_finv32(fx)
                zr = _lab_finv32(fz)
                r, g, b = _mul3(mm, xr, yr, zr)
                if not (_encode_ok(r, er) & _encode_ok(g, er) & _encode_ok(b, er)):
                    X[j], Y[j], Z[j] = _encode_exact(r), _encode_exact(g), _encode_exact(b)
        _store3(dst, a, cnt, X, Y, Z)


@njit(**_OPTS)
def rgb_to_hsi(src, dst, coef, i0, i1):
    c0, c1, c2, c3, c4 = coef[0], coef[1], coef[2], coef[3], coef[4]
    c5, c6, c7, c8 = coef[5], coef[6], coef[7], coef[8]
    sqrt3 = np.float32(math.sqrt(3.0))
    third = np.float32(1.0 / 3.0)
    inv2pi = np.float32(1.0 / (2.0 * math.pi))
    half_pi = np.float32(math.pi / 2)
    pi = np.float32(math.pi)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a, cnt, X, Y, Z = _chunk(src, c)
        for j in range(cnt):
            r, g, b = X[j], Y[j], Z[j]
            inten = (r + g + b) * third
            mn = min(r, min(g, b))
            mx = max(r, max(g, b))
            y = sqrt3 * (g - b)
            x = np.float32(2.0) * r - g - b
            ax = abs(x)
            ay = abs(y)
            t = min(ax, ay) / max(ax, ay)
            s2 = t * t
            p = ((((((((c8 * s2 + c7) * s2 + c6) * s2 + c5) * s2 + c4) * s2 + c3) * s2 + c2) * s2 + c1) * s2
                 + c0)
            ang = t * p  # atan(t) in [0, pi/4]
            ang = half_pi - ang if ay > ax else ang
            ang = pi - ang if x < zero else ang
            ang = -ang if y < zero else ang
            h = ang * inv2pi
            h = h + one if h < zero else h
            h = zero if h >= one else h
            grey = mx == mn
            X[j] = zero if grey else h + zero
            sat = one - mn / inten
            Y[j] = zero if (grey | (inten == zero)) else sat
            Z[j] = inten
        _store3(dst, a, cnt, X, Y, Z)


@njit(**_OPTS)
def hsi_to_rgb(src, dst, c_sin, c_cos, i0, i1):
    s0, s1, s2, s3, s4 = c_sin[0], c_sin[1], c_sin[2], c_sin[3], c_sin[4]
    k0, k1, k2, k3, k4 = c_cos[0], c_cos[1], c_cos[2], c_cos[3], c_cos[4]
    third = np.float32(1.0 / 3.0)
    two_thirds = np.float32(2.0 / 3.0)
    half_sqrt3 = np.float32(math.sqrt(3.0) / 2.0)
    two_pi = np.float32(2.0 * math.pi)
    sixth = np.float32(1.0 / 6.0)
    one = np.float32(1.0)
    zero = np.float32(0.0)
    n = src.shape[0]
    for c in range(i0 // CHUNK, (i1 + CHUNK - 1) // CHUNK):
        a, cnt, X, Y, Z = _chunk(src, c)
        for j in range(cnt):
            h, s, inten = X[j], Y[j], Z[j]
            h = h - np.floor(h)  # wrap: hue 1.25 means 0.25
            h = zero if h >= one else h
            sec1 = h >= third
            sec2 = h >= two_thirds
            u = h - (two_thirds if sec2 else (third if sec1 else zero))
            # v = u - 60 deg in [-pi/3, pi/3): cos u / cos(60 deg - u) = 0.5 - (sqrt 3 / 2) tan v
            v = (u - sixth) * two_pi
            w = v * v
            sn = v * ((((s4 * w + s3) * w + s2) * w + s1) * w + s0)
            cs = (((k4 * w + k3) * w + k2) * w + k1) * w + k0
            lo = inten * (one - s)
            hi = inten * (one + s * (np.float32(0.5) - half_sqrt3 * sn / cs))
            rest = np.float32(3.0) * inten - (lo + hi)
            # sector 0: (hi, rest, lo); 1: (lo, hi, rest); 2: (rest, lo, hi)
            X[j] = rest if sec2 else (lo if sec1 else hi)
            Y[j] = lo if sec2 else (hi if sec1 else rest)
            Z[j] = hi if sec2 else (rest if sec1 else lo)
        _store3(dst, a, cnt, X, Y, Z)
