"""numba inner loops of the colour conversions.

Every kernel reads a C-contiguous ``(N, 3)`` array and writes a preallocated ``(N, C)`` array of the
same float dtype, rows ``i0 .. i1 - 1`` per call (the last two arguments; the ranges run on numba's
threads, :func:`colorproc._array.run_kernel`). Arithmetic is done in float64 whatever the storage dtype (float32 data are widened on
load and rounded once on store), so float32 results are correctly rounded versions of the float64
ones up to one unit in the last place. Branches are written so that NaN propagates: a NaN input takes
the branch whose formula carries it through.

These are the exact kernels, used for float64 (and for float32 where noted); the float32 fast paths are
in :mod:`colorproc._fast32`. :func:`srgb_decode_lut` is the table-driven decoding offered to float64
callers who ask for speed (``srgb_to_linear(..., exact=False)``).

The kernels are tested against plain numpy formulas and against colour-science in
``tests/colorproc``.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit

TWO_PI = 2.0 * math.pi
SQRT3 = math.sqrt(3.0)

# sRGB (IEC 61966-2-1) transfer function. The decoding threshold is the standard's 0.04045; the
# encoding threshold is the image of that point under the linear segment, 0.04045 / 12.92, instead of
# the rounded 0.0031308, so that encode(decode(v)) == v to rounding everywhere (with 0.0031308 the two
# segments overlap on a 5e-9 wide interval and round trips there are off by 1e-9).
SRGB_DECODE_T = 0.04045
SRGB_ENCODE_T = 0.04045 / 12.92

# CIE 1976 L*a*b* constants, exact rationals.
CIE_E = 216.0 / 24389.0
CIE_K = 24389.0 / 27.0

# numpy's error model (x / 0 gives inf or NaN, as in numpy; no zero test before each division, which
# would also stop the loops from being vectorised)
_OPTS = dict(cache=True, nogil=True, error_model="numpy")


# ----------------------------------------------------------------------------------------------------
# scalar helpers (inlined)


@njit(**_OPTS)
def _decode(v):
    if v <= SRGB_DECODE_T:
        return v / 12.92
    return ((v + 0.055) / 1.055) ** 2.4


@njit(**_OPTS)
def _encode(v):
    if v <= SRGB_ENCODE_T:
        return v * 12.92
    return 1.055 * v ** (1.0 / 2.4) - 0.055


@njit(**_OPTS)
def _lut_eval(v, lut, lo, scale):
    # linear interpolation in a uniform table over [lo, lo + (len - 1) / scale]
    t = (v - lo) * scale
    k = int(t)
    f = t - k
    return lut[k] + f * (lut[k + 1] - lut[k])


@njit(**_OPTS)
def _decode_fast(v, lut, lo, scale):
    if v <= SRGB_DECODE_T:
        return v / 12.92
    if v <= 1.0:
        return _lut_eval(v, lut, lo, scale)
    return ((v + 0.055) / 1.055) ** 2.4


@njit(**_OPTS)
def _lab_f(t):
    if t > CIE_E:
        return np.cbrt(t)
    return (CIE_K * t + 16.0) / 116.0


@njit(**_OPTS)
def _lab_finv(f):
    f3 = f * f * f
    if f3 > CIE_E:
        return f3
    return (116.0 * f - 16.0) / CIE_K


@njit(**_OPTS)
def _entries(m):
    """The nine entries of a 3 x 3 matrix as scalars (read once, before the loop)."""
    return (m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2], m[2, 0], m[2, 1], m[2, 2])


@njit(**_OPTS)
def _mul3(t, a, b, c):
    """``M @ (a, b, c)`` with ``t = _entries(M)``, each row summed left to right (the order
    :data:`colorproc.cie.D65_WHITE` is computed in, so RGB white maps onto it bit for bit)."""
    return (t[0] * a + t[1] * b + t[2] * c, t[3] * a + t[4] * b + t[5] * c, t[6] * a + t[7] * b + t[8] * c)


@njit(**_OPTS)
def _lab_inverse(L, a, b, wx, wy, wz):
    """XYZ of one L*a*b* triple for the white (wx, wy, wz): the exact inverse of the Lab formulas."""
    L = np.float64(L)
    fy = (L + 16.0) / 116.0
    fx = fy + a / 500.0
    fz = fy - b / 200.0
    if L > CIE_K * CIE_E:
        yr = fy * fy * fy
    else:
        yr = L / CIE_K
    return _lab_finv(fx) * wx, yr * wy, _lab_finv(fz) * wz


# ----------------------------------------------------------------------------------------------------
# transfer functions (any number of channels: the arrays are flat)


@njit(**_OPTS)
def srgb_decode(src, dst, i0, i1):
    for i in range(i0, i1):
        dst[i] = _decode(src[i])


@njit(**_OPTS)
def srgb_decode_lut(src, dst, lut, lo, scale, i0, i1):
    for i in range(i0, i1):
        dst[i] = _decode_fast(src[i], lut, lo, scale)


@njit(**_OPTS)
def srgb_encode(src, dst, i0, i1):
    for i in range(i0, i1):
        dst[i] = _encode(src[i])


# ----------------------------------------------------------------------------------------------------
# linear maps


@njit(**_OPTS)
def matrix3(src, dst, m, i0, i1):
    mt = _entries(m)
    for i in range(i0, i1):
        a = np.float64(src[i, 0])
        b = np.float64(src[i, 1])
        c = np.float64(src[i, 2])
        dst[i, 0], dst[i, 1], dst[i, 2] = _mul3(mt, a, b, c)


@njit(**_OPTS)
def srgb_to_xyz(src, dst, m, i0, i1):
    mt = _entries(m)
    for i in range(i0, i1):
        a = _decode(np.float64(src[i, 0]))
        b = _decode(np.float64(src[i, 1]))
        c = _decode(np.float64(src[i, 2]))
        dst[i, 0], dst[i, 1], dst[i, 2] = _mul3(mt, a, b, c)


@njit(**_OPTS)
def xyz_to_srgb(src, dst, m, i0, i1):
    mt = _entries(m)
    for i in range(i0, i1):
        x = np.float64(src[i, 0])
        y = np.float64(src[i, 1])
        z = np.float64(src[i, 2])
        r, g, b = _mul3(mt, x, y, z)
        dst[i, 0] = _encode(r)
        dst[i, 1] = _encode(g)
        dst[i, 2] = _encode(b)


# ----------------------------------------------------------------------------------------------------
# CIE


@njit(**_OPTS)
def xyz_to_lab(src, dst, white, i0, i1):
    wx, wy, wz = white[0], white[1], white[2]
    for i in range(i0, i1):
        fx = _lab_f(src[i, 0] / wx)
        fy = _lab_f(src[i, 1] / wy)
        fz = _lab_f(src[i, 2] / wz)
        dst[i, 0], dst[i, 1], dst[i, 2] = 116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)


@njit(**_OPTS)
def srgb_to_lab(src, dst, m, white, i0, i1):
    mt = _entries(m)
    wx, wy, wz = white[0], white[1], white[2]
    for i in range(i0, i1):
        a = _decode(np.float64(src[i, 0]))
        b = _decode(np.float64(src[i, 1]))
        c = _decode(np.float64(src[i, 2]))
        x, y, z = _mul3(mt, a, b, c)
        fx = _lab_f(x / wx)
        fy = _lab_f(y / wy)
        fz = _lab_f(z / wz)
        dst[i, 0], dst[i, 1], dst[i, 2] = 116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)


@njit(**_OPTS)
def lab_to_xyz(src, dst, white, i0, i1):
    wx, wy, wz = white[0], white[1], white[2]
    for i in range(i0, i1):
        dst[i, 0], dst[i, 1], dst[i, 2] = _lab_inverse(src[i, 0], src[i, 1], src[i, 2], wx, wy, wz)


@njit(**_OPTS)
def lab_to_srgb(src, dst, minv, white, i0, i1):
    mt = _entries(minv)
    wx, wy, wz = white[0], white[1], white[2]
    for i in range(i0, i1):
        x, y, z = _lab_inverse(src[i, 0], src[i, 1], src[i, 2], wx, wy, wz)
        r, g, b = _mul3(mt, x, y, z)
        dst[i, 0] = _encode(r)
        dst[i, 1] = _encode(g)
        dst[i, 2] = _encode(b)


@njit(**_OPTS)
def xyz_to_xyy(src, dst, wx, wy, i0, i1):
    for i in range(i0, i1):
        x = np.float64(src[i, 0])
        y = np.float64(src[i, 1])
        z = np.float64(src[i, 2])
        s = x + y + z
        if s == 0.0:
            # black: chromaticity undefined, report the white point's (colour-science's convention)
            dst[i, 0] = wx
            dst[i, 1] = wy
        else:
            dst[i, 0] = x / s
            dst[i, 1] = y / s
        dst[i, 2] = y


@njit(**_OPTS)
def xyy_to_xyz(src, dst, i0, i1):
    for i in range(i0, i1):
        cx = np.float64(src[i, 0])
        cy = np.float64(src[i, 1])
        yy = np.float64(src[i, 2])
        if cy == 0.0:
            dst[i, 0] = 0.0
            dst[i, 1] = 0.0
            dst[i, 2] = 0.0
        else:
            k = yy / cy
            dst[i, 0] = cx * k
            dst[i, 1] = yy
            dst[i, 2] = (1.0 - cx - cy) * k


# ----------------------------------------------------------------------------------------------------
# HSI (Gonzalez-Woods), hue as a fraction of a turn


@njit(**_OPTS)
def rgb_to_hsi(src, dst, i0, i1):
    for i in range(i0, i1):
        r = np.float64(src[i, 0])
        g = np.float64(src[i, 1])
        b = np.float64(src[i, 2])
        inten = (r + g + b) / 3.0
        mn = min(r, min(g, b))
        mx = max(r, max(g, b))
        if mx == mn:
            # grey (and black): hue and saturation are undefined; report 0 for both
            h = 0.0
            s = 0.0
        else:
            h = math.atan2(SQRT3 * (g - b), 2.0 * r - g - b) / TWO_PI
            if h < 0.0:
                h += 1.0
            if h >= 1.0:
                h = 0.0
            h += 0.0  # no negative zero
            if inten == 0.0:
                s = 0.0
            else:
                s = 1.0 - mn / inten
        dst[i, 0] = h
        dst[i, 1] = s
        dst[i, 2] = inten


@njit(**_OPTS)
def hsi_to_rgb(src, dst, i0, i1):
    third = 1.0 / 3.0
    for i in range(i0, i1):
        h = np.float64(src[i, 0])
        s = np.float64(src[i, 1])
        inten = np.float64(src[i, 2])
        h = h - math.floor(h)  # wrap: hue 1.25 means 0.25
        if h >= 1.0:
            h = 0.0
        # sector 0: R-G (B is the minimum), 1: G-B (R minimum), 2: B-R (G minimum)
        if h < third:
            sector = 0
            u = h
        elif h < 2.0 * third:
            sector = 1
            u = h - third
        else:
            sector = 2
            u = h - 2.0 * third
        u *= TWO_PI
        lo = inten * (1.0 - s)
        hi = inten * (1.0 + s * math.cos(u) / math.cos(math.pi / 3.0 - u))
        rest = 3.0 * inten - (lo + hi)
        if sector == 0:
            dst[i, 0] = hi
            dst[i, 1] = rest
            dst[i, 2] = lo
        elif sector == 1:
            dst[i, 0] = lo
            dst[i, 1] = hi
            dst[i, 2] = rest
        else:
            dst[i, 0] = rest
            dst[i, 1] = lo
            dst[i, 2] = hi


def build_power_lut(func, lo: float, hi: float, size: int, dtype=np.float64):
    """Tabulate ``func`` on ``size`` uniform points over ``[lo, hi]``; returns (table, lo, scale).

    One extra entry past ``hi`` keeps the interpolation index in range at ``v == hi``.
    """
    scale = (size - 1) / (hi - lo)
    xs = lo + np.arange(size + 1, dtype=np.float64) / scale
    return np.asarray(func(xs), dtype=dtype), float(lo), float(scale)
