"""numba inner loops of halftone. Plain ``@njit(cache=True, nogil=True)`` functions over arrays
(:func:`colorproc.jit.njit`).

Each kernel is tested against an independent reference (Pillow, or a slow plain-Python version in the
tests). Light intensities: 0 = black, 1 = white.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import overload

from colorproc.jit import njit

from ._sync import STRIDE, _store_release, _wait

__all__ = ["range_check", "ordered_bilevel", "ordered_multilevel", "diffuse_float", "diffuse_int8",
           "fs_diffuse"]


@njit(cache=True, nogil=True)
def range_check(flat):
    """One pass: (number of NaN/inf, number below 0, number above 1)."""
    bad = 0
    below = 0
    above = 0
    for i in range(flat.size):
        v = flat[i]
        if v >= 0.0 and v <= 1.0:
            continue
        if v < 0.0:
            if v == -np.inf:
                bad += 1
            else:
                below += 1
        elif v > 1.0:
            if v == np.inf:
                bad += 1
            else:
                above += 1
        else:  # NaN compares false both ways
            bad += 1
    return bad, below, above


@njit(cache=True, nogil=True)
def ordered_bilevel(img, tiled, out):
    """Bi-level ordered dither: ``out = img > tiled[y mod h]`` (``out`` bool: True = white).

    ``img`` (H, W) and ``tiled`` (h, W) thresholds already repeated to the row width. Returns a flag,
    nonzero when some value was NaN or outside [0, 1] (checked in the same pass, so the data is read
    once; the caller then finds out which).
    """
    h = tiled.shape[0]
    H, W = img.shape
    flag = 0
    for y in range(H):
        trow = tiled[y % h]
        f = 0
        for x in range(W):
            v = img[y, x]
            out[y, x] = v > trow[x]
            f |= (v < 0) | (v > 1) | (v != v)
        flag |= f
    return flag


@njit(cache=True, nogil=True)
def ordered_multilevel(img, tiled, steps, out):
    """Ordered dither of ``img`` (H, W) to ``steps + 1`` levels against ``tiled`` (h, W) thresholds.

    ``v = I * steps``; ``b = clip(floor(v), 0, steps - 1)``; the output level is ``b + (v - b > t)``,
    written as ``level / steps``. Inputs outside [0, 1] land on 0 or 1. Returns the same flag as
    :func:`ordered_bilevel`.
    """
    h = tiled.shape[0]
    H, W = img.shape
    top = steps - 1
    flag = 0
    for y in range(H):
        trow = tiled[y % h]
        for x in range(W):
            v0 = img[y, x]
            flag |= (v0 < 0) | (v0 > 1) | (v0 != v0)
            v = v0 * steps
            b = np.floor(v)
            if b > top:
                b = top
            elif b < 0:
                b = 0.0
            q = b + 1.0 if v - b > trow[x] else b
            out[y, x] = q / steps  # division, so that k / steps is exactly the level value
    return flag


@njit(cache=True, nogil=True)
def diffuse_float(img, out, dy, dx, w, mids, lv_work, lv_out, serpentine):
    """Error diffusion of one channel in float64, generic over the kernel.

    ``img`` (H, W) float32/float64 working values (light, or linear light); ``out`` (H, W) receives
    ``lv_out[k]``. Neighbour ``t`` of a pixel is ``(y + dy[t], x + dx[t])`` (``dx`` mirrored on
    right-to-left rows when ``serpentine``) and receives ``e * w[t]`` where ``e = v - lv_work[k]`` and
    ``v`` is the pixel's value plus the error it has received. The level is ``k`` = the number of
    ``mids`` (ascending midpoints between the working levels) strictly below ``v``: ties go dark.
    Error leaving the image is dropped.
    """
    H, W = img.shape
    nt = dy.size
    nm = mids.size
    rows = 1
    pad = 0
    for t in range(nt):
        if dy[t] + 1 > rows:
            rows = dy[t] + 1
        if abs(dx[t]) > pad:
            pad = abs(dx[t])
    buf = np.zeros((rows, W + 2 * pad))
    tr = np.empty(nt, dtype=np.int64)
    tx = np.empty(nt, dtype=np.int64)
    for y in range(H):
        r = y % rows
        rev = serpentine and (y & 1) == 1
        for t in range(nt):
            tr[t] = (y + dy[t]) % rows
            tx[t] = pad - dx[t] if rev else pad + dx[t]
        for i in range(W):
            x = W - 1 - i if rev else i
            v = img[y, x] + buf[r, x + pad]
            k = 0
            while k < nm and v > mids[k]:
                k += 1
            out[y, x] = lv_out[k]
            e = v - lv_work[k]
            for t in range(nt):
                buf[tr[t], x + tx[t]] += e * w[t]
        buf[r, :] = 0.0


@njit(cache=True, nogil=True)
def diffuse_int8(img, out, dy, dx, wi, divisor, serpentine):
    """Bi-level error diffusion in 8-bit integers, as Pillow's ``convert("1")`` does it.

    ``img`` (H, W) uint8. Each pixel reads ``v = clamp(img + trunc(acc / divisor), 0, 255)`` where
    ``acc`` is the integer sum of ``e * wi[t]`` it has received (C division: toward zero); it is white
    (``out = 1``; ``out`` uint8, the bytes of a bool array) where ``v > 128``, and ``e = v - (255 or 0)`` is spread with the integer weights.
    Error leaving the image is dropped.
    """
    H, W = img.shape
    nt = dy.size
    rows = 1
    pad = 0
    for t in range(nt):
        if dy[t] + 1 > rows:
            rows = dy[t] + 1
        if abs(dx[t]) > pad:
            pad = abs(dx[t])
    buf = np.zeros((rows, W + 2 * pad), dtype=np.int64)
    tr = np.empty(nt, dtype=np.int64)
    tx = np.empty(nt, dtype=np.int64)
    for y in range(H):
        r = y % rows
        rev = serpentine and (y & 1) == 1
        for t in range(nt):
            tr[t] = (y + dy[t]) % rows
            tx[t] = pad - dx[t] if rev else pad + dx[t]
        for i in range(W):
            x = W - 1 - i if rev else i
            a = buf[r, x + pad]
            # C integer division truncates toward zero
            q = a // divisor if a >= 0 else -((-a) // divisor)
            v = np.int64(img[y, x]) + q
            if v < 0:
                v = 0
            elif v > 255:
                v = 255
            if v > 128:
                out[y, x] = 1
                e = v - 255
            else:
                out[y, x] = 0
                e = v
            for t in range(nt):
                buf[tr[t], x + tx[t]] += e * wi[t]
        buf[r, :] = 0


#: Columns between two publications of a band's progress (threaded Floyd-Steinberg).
CHUNK = 256


# --- Floyd-Steinberg fast paths ------------------------------------------------------------------------
#
# The same arithmetic as :func:`diffuse_float` / :func:`diffuse_int8` with the FS kernel, in the same
# order (so the same bits), restructured for speed. One error line serves the whole image: a pixel reads
# its column (the complete sum the row above gave it) and writes the column behind it, which the row
# above no longer needs. The next row's partial sums travel in registers: ``p0`` for the column the pixel
# is on (1/16 from the left neighbour above plus 5/16 from this one) and ``p1`` for the column ahead
# (1/16); the 7/16 for the right neighbour is ``c7``. So the float sums are ``((a1 + a5) + a3) + a7``,
# exactly as the generic kernel accumulates them. Raster order keeps four rows in flight, each two pixels
# behind the one above: their dependency chains are independent and the CPU overlaps them. Serpentine rows
# depend on the whole row above, so they run one at a time. The line has one padding cell at each end
# (index = column + 1), where error leaving the image goes.


def _fs_px(img, out, line, y, x, d, c7, p0, p1, mid, lo, hi):
    """One FS pixel in direction ``d`` (+1 or -1): returns the new ``(c7, p0, p1, flag)``. Integer
    (Pillow) arithmetic when ``line`` holds integers (errors times 16, ``img`` uint8), else float."""
    raise NotImplementedError  # compiled only, through the overload below


def _light(v):
    """A pixel as a light intensity: floats as they are, 8-bit ``v / 255`` (in float64, the value
    :func:`halftone._validate.as_light_image` gives it)."""
    raise NotImplementedError  # compiled only, through the overload below


#: The 8-bit values as light intensities (a constant of the compiled code).
_LIGHT8 = np.arange(256, dtype=np.float64) / 255.0


@overload(_light)
def _light_overload(v):
    if isinstance(v, types.Integer):
        return lambda v: _LIGHT8[np.uint8(v)]  # unsigned index: no wraparound
    return lambda v: v


def _fs_px_float(img, out, line, y, x, d, c7, p0, p1, mid, lo, hi):
    v0 = _light(img[y, x])
    v = min(max(v0, 0.0), 1.0)
    f = v != v0  # clamped, or NaN (NaN != anything)
    v = v + (line[x + 1] + c7)
    # bi-level Floyd-Steinberg works and writes in the levels 0 and 1 (``lo``, ``hi``: the callers'
    # contract, linear light included); one select, not a branch: the pattern is unpredictable
    q = 1.0 if v > mid else 0.0
    out[y, x] = q  # out: uint8, the bytes of the bool result (1 = white)
    e = v - q
    line[x + 1 - d] = p0 + e * 0.1875
    return e * 0.4375, p1 + e * 0.3125, e * 0.0625, f


def _fs_px_int(img, out, line, y, x, d, c7, p0, p1, mid, lo, hi):
    a = line[x + 1] + c7
    q = (a + ((a >> 63) & 15)) >> 4  # C division by 16: toward zero
    v = min(max(np.int64(img[y, x]) + q, 0), 255)
    b = v > 128
    out[y, x] = 1 if b else 0
    e = v - (255 if b else 0)
    line[x + 1 - d] = p0 + 3 * e
    return 7 * e, p1 + 5 * e, e, False


@overload(_fs_px)
def _fs_px_overload(img, out, line, y, x, d, c7, p0, p1, mid, lo, hi):
    return _fs_px_int if isinstance(line.dtype, types.Integer) else _fs_px_float


@njit(cache=True, nogil=True)
def _fs_row(img, out, line, y, rev, mid, lo, hi):
    """One row alone, left to right or (``rev``) right to left with the kernel mirrored."""
    W = img.shape[1]
    z = line[0] - line[0]  # zero of the line's type
    c7 = z
    p0 = z
    p1 = z
    flag = False
    if rev:
        for x in range(W - 1, -1, -1):
            c7, p0, p1, f = _fs_px(img, out, line, y, x, -1, c7, p0, p1, mid, lo, hi)
            flag |= f
        line[1] = p0
    else:
        for x in range(W):
            c7, p0, p1, f = _fs_px(img, out, line, y, x, 1, c7, p0, p1, mid, lo, hi)
            flag |= f
        line[W] = p0
    return flag


@njit(cache=True, nogil=True)
def _fs_edge_px(img, out, line, y, x, c7, p0, p1, mid, lo, hi):  # pragma: no cover - compiled
    """:func:`_fs_px` left to right where column ``x`` may be outside the image (nothing done); at
    the last column the row's carry is stored."""
    W = img.shape[1]
    f = False
    if 0 <= x < W:
        c7, p0, p1, f = _fs_px(img, out, line, y, x, 1, c7, p0, p1, mid, lo, hi)
        if x == W - 1:
            line[W] = p0
    return c7, p0, p1, f


@njit(cache=True, nogil=True)
def _fs_guarded(img, out, line, y, s, st, mid, lo, hi):  # pragma: no cover - compiled
    """Step ``s`` of a band of four rows (row ``j`` at column ``s - 2 j``), each row only where it is
    inside the image; a row at its last column stores its carry. ``st``: the rows' 12 carried values."""
    a7, a0, a1, b7, b0, b1, c7, c0, c1, d7, d0, d1 = st
    a7, a0, a1, f0 = _fs_edge_px(img, out, line, y, s, a7, a0, a1, mid, lo, hi)
    b7, b0, b1, f1 = _fs_edge_px(img, out, line, y + 1, s - 2, b7, b0, b1, mid, lo, hi)
    c7, c0, c1, f2 = _fs_edge_px(img, out, line, y + 2, s - 4, c7, c0, c1, mid, lo, hi)
    d7, d0, d1, f3 = _fs_edge_px(img, out, line, y + 3, s - 6, d7, d0, d1, mid, lo, hi)
    return (a7, a0, a1, b7, b0, b1, c7, c0, c1, d7, d0, d1), f0 | f1 | f2 | f3


@njit(cache=True, nogil=True)
def _fs_steady(img, out, line, y, t0, t1, st, mid, lo, hi):  # pragma: no cover - compiled
    """Steps ``t0 .. t1 - 1`` with all four rows inside the image and none at its last column."""
    a7, a0, a1, b7, b0, b1, c7, c0, c1, d7, d0, d1 = st
    flag = False
    for t in range(t0, t1):
        a7, a0, a1, f0 = _fs_px(img, out, line, y, t, 1, a7, a0, a1, mid, lo, hi)
        b7, b0, b1, f1 = _fs_px(img, out, line, y + 1, t - 2, 1, b7, b0, b1, mid, lo, hi)
        c7, c0, c1, f2 = _fs_px(img, out, line, y + 2, t - 4, 1, c7, c0, c1, mid, lo, hi)
        d7, d0, d1, f3 = _fs_px(img, out, line, y + 3, t - 6, 1, d7, d0, d1, mid, lo, hi)
        flag |= f0 | f1 | f2 | f3
    return (a7, a0, a1, b7, b0, b1, c7, c0, c1, d7, d0, d1), flag


@njit(cache=True, nogil=True)
def _fs_band4(img, out, line, y, mid, lo, hi):  # pragma: no cover - compiled
    """Rows ``y .. y + 3`` left to right, row ``j`` at column ``s - 2 j`` at step ``s``: guarded steps
    where some row is outside the image or at its last column, the steady state in between."""
    W = img.shape[1]
    z = line[0] - line[0]
    st = (z, z, z, z, z, z, z, z, z, z, z, z)
    flag = False
    steady = W - 1 > 6
    for s in range(0, 6 if steady else W + 6):
        st, f = _fs_guarded(img, out, line, y, s, st, mid, lo, hi)
        flag |= f
    if steady:
        st, f = _fs_steady(img, out, line, y, 6, W - 1, st, mid, lo, hi)
        flag |= f
        for s in range(W - 1, W + 6):
            st, f = _fs_guarded(img, out, line, y, s, st, mid, lo, hi)
            flag |= f
    return flag


@njit(cache=True, nogil=True)
def fs_band4_synced(img, out, line, y, mid, lo, hi, prog, band):  # pragma: no cover - compiled
    """:func:`_fs_band4` as band ``band`` of the threaded wavefront (:mod:`halftone._wavefront`): before
    each stretch of :data:`CHUNK` steps it waits until band ``band - 1`` has finished enough of its
    last row (row ``y`` at column ``x`` needs the row above to have finished ``x + 2`` columns), and
    after it publishes its own last row's progress in ``prog[band * STRIDE]``."""
    W = img.shape[1]
    z = line[0] - line[0]
    st = (z, z, z, z, z, z, z, z, z, z, z, z)
    flag = False
    prev = band - 1
    steady = W - 1 > 6
    _wait(prog, prev, min(W, 7) if steady else W)  # the first steps reach column 5 of row y
    for s in range(0, 6 if steady else W + 6):
        st, f = _fs_guarded(img, out, line, y, s, st, mid, lo, hi)
        flag |= f
    if steady:
        t = 6
        while t < W - 1:
            t_end = min(t + CHUNK, W - 1)
            _wait(prog, prev, min(W, t_end + 1))  # row y reaches column t_end - 1
            st, f = _fs_steady(img, out, line, y, t, t_end, st, mid, lo, hi)
            flag |= f
            _store_release(prog, band * STRIDE, t_end - 6)  # row y + 3 has done columns 0 .. t_end - 7
            t = t_end
        _wait(prog, prev, W)  # the last steps finish row y
        for s in range(W - 1, W + 6):
            st, f = _fs_guarded(img, out, line, y, s, st, mid, lo, hi)
            flag |= f
    _store_release(prog, band * STRIDE, W)
    return flag


@njit(cache=True, nogil=True)
def fs_diffuse(img, out, line, serpentine, mid, lo, hi):
    """Bi-level Floyd-Steinberg of ``img`` (H, W) into ``out`` (uint8 0 / 1, the bytes of the bool
    result), bit for bit as the generic kernels with the FS weights.

    ``line``: zeros, ``W + 2`` long. int64: ``img`` is uint8 and the arithmetic is
    :func:`diffuse_int8`'s (Pillow's). float64: :func:`diffuse_float`'s with working levels ``lo``,
    ``hi`` and threshold ``mid`` (ties dark), the input clamped to [0, 1] on the fly. Returns True when
    some input was NaN or outside [0, 1] (float mode; the caller then reports it).
    """
    H = img.shape[0]
    flag = False
    y = 0
    if not serpentine:
        while y + 4 <= H:
            flag |= _fs_band4(img, out, line, y, mid, lo, hi)
            y += 4
    while y < H:
        flag |= _fs_row(img, out, line, y, serpentine and (y & 1) == 1, mid, lo, hi)
        y += 1
    return flag


# --- variable-coefficient error diffusion (Ostromoukhov 2001, Zhou-Fang 2003) --------------------------


#: Fixed point of the variable-coefficient kernel: values in units of 2^-FIX_BITS (the value 1 is
#: 2^FIX_BITS), weights in units of 2^-FIX_BITS of the error.
FIX_BITS = 28
_FIX_ONE = float(1 << FIX_BITS)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True, nogil=True)
def mix64(z):  # pragma: no cover - compiled
    """SplitMix64's finaliser of a uint64 (wrapping arithmetic): a bijection with good avalanche."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def noise24(key, y, x):  # pragma: no cover - compiled
    """A 24-bit uniform integer for pixel ``(y, x)`` under ``key`` (uint64): :func:`mix64` of
    ``key + (y << 32 | x)``. Counter-based, so any pixel's value is known without the others'."""
    return np.int64(mix64(key + ((np.uint64(y) << np.uint64(32)) | np.uint64(x))) >> np.uint64(40))


@njit(cache=True, nogil=True)
def noise_key(s):
    """The key of a seed already reduced to uint64 ``s``: :func:`mix64` of ``s`` + the golden gamma."""
    return mix64(s + np.uint64(0x9E3779B97F4A7C15))


@njit(cache=True, nogil=True)
def noise_plane(key, out):
    """``out[y, x] = noise24(key, y, x)`` (int64)."""
    for y in range(out.shape[0]):
        for x in range(out.shape[1]):
            out[y, x] = noise24(key, y, x)


@njit(cache=True, nogil=True)
def random_threshold(img, out, key, amp):
    """``out = img > 1/2 + amp (u - 1/2)`` (``out`` bool), ``u = noise24(key, y, x) / 2^24`` per
    element of the 2-D ``img`` (white-noise dither)."""
    for y in range(img.shape[0]):
        for x in range(img.shape[1]):
            u = noise24(key, y, x) * (1.0 / 16777216.0)
            out[y, x] = img[y, x] > 0.5 + amp * (u - 0.5)


@njit(cache=True, nogil=True)
def _vc_prepare(srow, wrow, lin, amp, key, y, mod, mid, zero, one, s255, vi, kk, th):
    """One row's per-pixel inputs of :func:`varcoeff_fixed`, in loops without a chain from pixel to
    pixel, kept out of the serial loop: clamp and check, level, fixed-point value and (``mod``) the
    threshold. Returns True when some input was NaN or outside [0, 1]."""
    n = srow.shape[0]
    f = False
    for x in range(n):
        v0 = _light(srow[x])  # 8-bit input: v / 255 in float64 (zero, one, s255 then float64)
        f |= not ((v0 >= zero) & (v0 <= one))
        vc = v0 if v0 >= zero else zero  # NaN goes to 0 (then reported)
        vc = vc if vc <= one else one
        kk[x] = np.int64(np.rint(vc * s255))
        vf = wrow[x] if lin else np.float64(vc)
        vi[x] = np.int64(vf * _FIX_ONE + 0.5)
    if mod:
        for x in range(n):
            th[x] = mid + ((amp[kk[x] & 255] * noise24(key, y, x)) >> 24)
    return f


@njit(cache=True, nogil=True, literal=("d", "mod"))
def _vc_row(orow, vi, kk, th, tab, R, d, mod, mid, white):  # pragma: no cover - compiled
    """One row of :func:`varcoeff_fixed` in direction ``d`` (a constant at each call site, as is
    ``mod``, so each of the four variants compiles to its own lean loop: 1.5 times as fast as one
    loop for both, measured A/B). ``orow``: uint8, the bytes of the bool result; ``white`` = 1. Returns the cell the row leaves behind its last pixel."""
    W = vi.shape[0]
    hi = np.int64(1) << FIX_BITS
    a = np.int64(0)
    x = W - 1 if d < 0 else 0
    n1 = R[x + 1]
    for _ in range(W):
        k = kk[x] & 255  # the mask tells the compiler 0 <= k: no wraparound
        wa = tab[k, 0]
        v = vi[x] + n1
        m = ((th[x] if mod else mid) - v) >> 63  # -1 where v > t (white), else 0
        orow[x] = white & m
        c0 = ((v * wa) >> FIX_BITS) - (wa & m)  # floor((v - q) wa / 2^28), q = hi & m: wa 2^28 | q wa
        e = v - (hi & m)
        c1 = (e * tab[k, 1]) >> FIX_BITS
        i = x + 1
        R[i - d] = a + c1
        a = e - c0 - c1
        n1 = R[i + d] + c0
        x += d
    return a


@njit(cache=True, nogil=True, literal=("mod",))
def _vc_diffuse_row(orow, vi, kk, th, tab, R, rev, mod, white):  # pragma: no cover - compiled
    """One prepared row of :func:`varcoeff_fixed`, right to left where ``rev``; stores the cell the
    row leaves behind its last pixel."""
    W = vi.shape[0]
    mid = (np.int64(1) << FIX_BITS) >> 1
    if rev:  # mod is a constant (see varcoeff_fixed): the two variants of its value only
        R[1] = _vc_row(orow, vi, kk, th, tab, R, -1, mod, mid, white)
    else:
        R[W] = _vc_row(orow, vi, kk, th, tab, R, 1, mod, mid, white)


def varcoeff_fixed(src, work, out, tab, amp, key, mod, serpentine, zero, one, s255, white, R, y0):
    """:func:`_varcoeff_rows` compiled for the one value of ``mod`` a call has (Ostromoukhov's
    method, or Zhou-Fang's threshold modulation), so a job compiles the row loops of its own method
    only (two of the four: one per direction)."""
    rows = _varcoeff_zhou_fang if mod else _varcoeff_ostromoukhov
    return rows(src, work, out, tab, amp, key, serpentine, zero, one, s255, white, R, y0)


@njit(cache=True, nogil=True)
def _varcoeff_ostromoukhov(src, work, out, tab, amp, key, serpentine, zero, one, s255, white, R, y0):  # pragma: no cover - compiled
    return _varcoeff_rows(src, work, out, tab, amp, key, False, serpentine, zero, one, s255, white, R, y0)


@njit(cache=True, nogil=True)
def _varcoeff_zhou_fang(src, work, out, tab, amp, key, serpentine, zero, one, s255, white, R, y0):  # pragma: no cover - compiled
    return _varcoeff_rows(src, work, out, tab, amp, key, True, serpentine, zero, one, s255, white, R, y0)


@njit(cache=True, nogil=True, literal=("mod",))
def _varcoeff_rows(src, work, out, tab, amp, key, mod, serpentine, zero, one, s255, white, R, y0):  # pragma: no cover - compiled
    """Bi-level variable-coefficient error diffusion (Ostromoukhov, Zhou-Fang) in 28-bit fixed point.

    ``src`` (H, W) float32/float64 input as given: clamped to [0, 1] (``zero``, ``one`` of its dtype);
    the level ``k = rint(255 * clamped)`` (in its dtype, as numpy does on the clipped array) picks the
    weights. The working value is ``floor(value * 2^28 + 1/2)`` (in float64) of the clamped input, or
    of ``work[y, x]`` where ``work`` is not empty (linear light); the levels are 0 and ``2^28``.
    ``tab`` (256, 2) int64 per level: the right and down-left weights times 2^28 (the down neighbour
    gets the rest of the error, so the error is conserved exactly). Threshold
    ``t = 2^27 + (amp[k] * u) >> 24`` with ``u`` = :func:`noise24` (``mod``), else ``2^27``; white
    where ``v > t``. The terms are ``floor(e * w / 2^28)``; the right one is computed as
    ``floor(v * w0 / 2^28) - w0 [white]``, the same integer (``q * w0`` is a multiple of 2^28), which
    keeps the multiplication off the chain from one pixel to the next. The decision is the sign of
    ``t - v`` used as a mask (|v|, |t| < 2^62: no overflow), not a compare and select: the compiler
    turns those into a branch, which the unpredictable pattern mispredicts at every other pixel.
    ``out`` (uint8, the bytes of the bool result) gets ``white`` (1) or 0. Right-to-left
    rows (``serpentine``, odd rows) mirror the kernel; error leaving the image is dropped. One line
    of ``W + 2`` (index = column + 1): ``R``, zero for the top of an image; a page diffused in bands
    of rows passes each band the line the band above left (updated in place) and ``y0``, the page
    row of ``src``'s first row (the rows' direction and the threshold noise follow it), and gets the
    bits of the whole page. Returns True when some input was NaN or outside [0, 1].
    """
    H, W = src.shape
    lin = work.shape[0] > 0
    mid = (np.int64(1) << FIX_BITS) >> 1
    vi = np.empty(W, dtype=np.int64)
    kk = np.empty(W, dtype=np.int64)
    th = np.empty(W if mod else 0, dtype=np.int64)
    flag = False
    for y in range(H):
        g = y0 + y
        flag |= _vc_prepare(src[y], work[y] if lin else work[0:0, 0:0].ravel(), lin, amp, key, g, mod,
                            mid, zero, one, s255, vi, kk, th)
        _vc_diffuse_row(out[y], vi, kk, th, tab, R, serpentine and (g & 1) == 1, mod, white)
    return flag


@njit(cache=True, nogil=True)
def vc_produce(src, work, amp, key, mod, zero, one, s255, VI, KK, TH, prog):  # pragma: no cover - compiled
    """The preparing half of :func:`varcoeff_fixed` on its own thread: row ``y`` into slot
    ``y % NS`` of the rings ``VI``, ``KK``, ``TH`` (NS, W) once the diffusing thread has finished row
    ``y - NS`` (``prog[STRIDE]``: rows diffused), then ``prog[0] = y + 1`` (release). Returns the
    NaN/range flag."""
    H = src.shape[0]
    NS = VI.shape[0]
    lin = work.shape[0] > 0
    mid = (np.int64(1) << FIX_BITS) >> 1
    flag = False
    for y in range(H):
        _wait(prog, 1, y - NS + 1)
        s = y % NS
        flag |= _vc_prepare(src[y], work[y] if lin else work[0:0, 0:0].ravel(), lin, amp, key, y, mod,
                            mid, zero, one, s255, VI[s], KK[s], TH[s])
        _store_release(prog, 0, y + 1)
    return flag


def vc_consume(out, tab, VI, KK, TH, prog, mod, serpentine, white):
    """:func:`_vc_consume_rows` compiled for ``mod``'s one value (as :func:`varcoeff_fixed`)."""
    rows = _vc_consume_zhou_fang if mod else _vc_consume_ostromoukhov
    return rows(out, tab, VI, KK, TH, prog, serpentine, white)


@njit(cache=True, nogil=True)
def _vc_consume_ostromoukhov(out, tab, VI, KK, TH, prog, serpentine, white):  # pragma: no cover - compiled
    _vc_consume_rows(out, tab, VI, KK, TH, prog, False, serpentine, white)


@njit(cache=True, nogil=True)
def _vc_consume_zhou_fang(out, tab, VI, KK, TH, prog, serpentine, white):  # pragma: no cover - compiled
    _vc_consume_rows(out, tab, VI, KK, TH, prog, True, serpentine, white)


@njit(cache=True, nogil=True, literal=("mod",))
def _vc_consume_rows(out, tab, VI, KK, TH, prog, mod, serpentine, white):  # pragma: no cover - compiled
    """The diffusing half: each row once :func:`vc_produce` has prepared it, then ``prog[STRIDE] = y
    + 1`` (release), which frees its slot."""
    H, W = out.shape
    NS = VI.shape[0]
    R = np.zeros(W + 2, dtype=np.int64)
    for y in range(H):
        _wait(prog, 0, y + 1)
        s = y % NS
        _vc_diffuse_row(out[y], VI[s], KK[s], TH[s], tab, R, serpentine and (y & 1) == 1, mod, white)
        _store_release(prog, STRIDE, y + 1)


# --- bi-level fast paths of the other fixed kernels ----------------------------------------------------
#
# The same arithmetic as :func:`diffuse_float` (bi-level), in the same order, so the same bits, for any
# kernel whose neighbours lie within (0, +1), (0, +2), (1, -2 .. +2), (2, -2 .. +2): every named kernel.
# The weights are a tuple whose length picks the compiled variant (zeros dropped where a whole kernel
# row or reach is missing): 12 (three rows, reach 2: JJN, Stucki, Sierra, Atkinson), 7 (two rows, reach
# 2: Burkes, Sierra-2), 6 (Atkinson's three-row layout, below) or 4 (two rows, reach 1: Sierra Lite). A zero weight that is kept adds a signed
# zero, which changes no sum.
#
# Sum order. The generic kernel adds into a cell the terms of the row two above (sources left to right in
# its direction), then of the row above, then of the own row; the first term lands on 0. Here the running
# partial sums travel in registers: ``A`` for the next row's cells ``x - d .. x + 2d`` (started from the
# two-rows-above terms that line ``Q`` holds for the column), ``B`` for the row after (started at 0), ``n1``
# / ``n2`` for the own row's next two pixels (started from line ``R``, the complete sum from above). A cell
# is finished when the source has passed it by two columns: it goes to ``R`` (row below) or ``Q`` (two rows
# below). Each row reads ``R`` / ``Q`` two columns ahead and writes them two columns behind, so one line of
# each serves the whole image. Raster rows run four in flight, each 4 columns behind the one above (the
# one below reads cells that the one above finished in the same step); serpentine rows run alone. Steps
# ``-2, -1`` and ``W, W + 1`` of each row are virtual (error 0) and start or finish the partial sums, so
# the lines carry 4 cells of padding at each end (index = column + 4).

_GPAD = 4
_GLAG = 4


def _g_step(img, out, R, Q, y, x, d, st, w, mid, lo, hi, real):
    raise NotImplementedError  # compiled only, through the overload below


def _g_decide(img, out, y, x, n1, mid, lo, hi, real):
    raise NotImplementedError


@overload(_g_decide)
def _g_decide_ov(img, out, y, x, n1, mid, lo, hi, real):
    def impl(img, out, y, x, n1, mid, lo, hi, real):
        if real:
            v0 = _light(img[y, x])
            v = min(max(v0, 0.0), 1.0)
            f = v != v0  # clamped, or NaN (NaN != anything)
            v = v + n1
            q = 1.0 if v > mid else 0.0  # the levels 0 and 1 (the callers' contract): one select
            out[y, x] = q  # uint8: the bytes of the bool result
            return v - q, f
        return 0.0 * n1, False

    return impl


def _g_step12(img, out, R, Q, y, x, d, st, w, mid, lo, hi, real):
    n1, n2, a1, a2, a3, a4, b1, b2, b3, b4 = st
    e, f = _g_decide(img, out, y, x, n1, mid, lo, hi, real)
    i = x + _GPAD
    R[i - 2 * d] = a1 + e * w[2]
    Q[i - 2 * d] = b1 + e * w[7]
    return (n2 + e * w[0], R[i + 2 * d] + e * w[1],
            a2 + e * w[3], a3 + e * w[4], a4 + e * w[5], Q[i + 2 * d] + e * w[6],
            b2 + e * w[8], b3 + e * w[9], b4 + e * w[10], e * w[11]), f


def _g_step7(img, out, R, Q, y, x, d, st, w, mid, lo, hi, real):
    n1, n2, a1, a2, a3, a4 = st
    e, f = _g_decide(img, out, y, x, n1, mid, lo, hi, real)
    i = x + _GPAD
    R[i - 2 * d] = a1 + e * w[2]
    return (n2 + e * w[0], R[i + 2 * d] + e * w[1],
            a2 + e * w[3], a3 + e * w[4], a4 + e * w[5], e * w[6]), f


def _g_step4(img, out, R, Q, y, x, d, st, w, mid, lo, hi, real):
    n1, a1, a2 = st
    e, f = _g_decide(img, out, y, x, n1, mid, lo, hi, real)
    i = x + _GPAD
    R[i - d] = a1 + e * w[1]
    return (R[i + d] + e * w[0], a2 + e * w[2], e * w[3]), f


def _g_step6(img, out, R, Q, y, x, d, st, w, mid, lo, hi, real):
    # Atkinson's layout: (0,1) (0,2) (1,-1) (1,0) (1,1) (2,0); the row after gets one term per column
    n1, n2, a1, a2 = st
    e, f = _g_decide(img, out, y, x, n1, mid, lo, hi, real)
    i = x + _GPAD
    R[i - d] = a1 + e * w[2]
    Q[i] = e * w[5]
    return (n2 + e * w[0], R[i + 2 * d] + e * w[1], a2 + e * w[3], Q[i + d] + e * w[4]), f


@overload(_g_step)
def _g_step_ov(img, out, R, Q, y, x, d, st, w, mid, lo, hi, real):
    return {12: _g_step12, 7: _g_step7, 6: _g_step6, 4: _g_step4}[len(w)]


def _g_zero(w):
    raise NotImplementedError


@overload(_g_zero)
def _g_zero_ov(w):
    n = {12: 10, 7: 6, 6: 4, 4: 3}[len(w)]
    if n == 4:
        return lambda w: (0.0, 0.0, 0.0, 0.0)
    if n == 10:
        return lambda w: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if n == 6:
        return lambda w: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return lambda w: (0.0, 0.0, 0.0)


@njit(cache=True, nogil=True)
def _g_any(img, out, R, Q, y, s, d, st, w, mid, lo, hi):
    """Step ``s`` of a row (in its own direction): real inside the row, virtual at the two steps before
    and after it, nothing further out."""
    W = img.shape[1]
    if d > 0:
        k = s
    else:
        k = W - 1 - s
    if 0 <= k < W:
        return _g_step(img, out, R, Q, y, k, d, st, w, mid, lo, hi, True)
    if -2 <= k < W + 2:
        return _g_step(img, out, R, Q, y, k, d, st, w, mid, lo, hi, False)
    return st, False


@njit(cache=True, nogil=True)
def _g_row(img, out, R, Q, y, d, w, mid, lo, hi):
    W = img.shape[1]
    st = _g_zero(w)
    flag = False
    for s in range(-2, 0):
        st, f = _g_any(img, out, R, Q, y, s, d, st, w, mid, lo, hi)
    if d > 0:
        for x in range(W):
            st, f = _g_step(img, out, R, Q, y, x, 1, st, w, mid, lo, hi, True)
            flag |= f
    else:
        for x in range(W - 1, -1, -1):
            st, f = _g_step(img, out, R, Q, y, x, -1, st, w, mid, lo, hi, True)
            flag |= f
    for s in range(W, W + 2):
        st, f = _g_any(img, out, R, Q, y, s, d, st, w, mid, lo, hi)
    return flag


@njit(cache=True, nogil=True)
def _g_guarded(img, out, R, Q, y, s, sa, sb, sc, sd, w, mid, lo, hi):  # pragma: no cover - compiled
    """Step ``s`` of a band of four rows (row ``j`` at column ``s - 4 j``), real or virtual per row."""
    L = _GLAG
    sa, f0 = _g_any(img, out, R, Q, y, s, 1, sa, w, mid, lo, hi)
    sb, f1 = _g_any(img, out, R, Q, y + 1, s - L, 1, sb, w, mid, lo, hi)
    sc, f2 = _g_any(img, out, R, Q, y + 2, s - 2 * L, 1, sc, w, mid, lo, hi)
    sd, f3 = _g_any(img, out, R, Q, y + 3, s - 3 * L, 1, sd, w, mid, lo, hi)
    return sa, sb, sc, sd, f0 | f1 | f2 | f3


@njit(cache=True, nogil=True)
def _g_steady(img, out, R, Q, y, t0, t1, sa, sb, sc, sd, w, mid, lo, hi):  # pragma: no cover - compiled
    """Steps ``t0 .. t1 - 1`` with all four rows inside the image."""
    L = _GLAG
    flag = False
    for t in range(t0, t1):
        sa, f0 = _g_step(img, out, R, Q, y, t, 1, sa, w, mid, lo, hi, True)
        sb, f1 = _g_step(img, out, R, Q, y + 1, t - L, 1, sb, w, mid, lo, hi, True)
        sc, f2 = _g_step(img, out, R, Q, y + 2, t - 2 * L, 1, sc, w, mid, lo, hi, True)
        sd, f3 = _g_step(img, out, R, Q, y + 3, t - 3 * L, 1, sd, w, mid, lo, hi, True)
        flag |= f0 | f1 | f2 | f3
    return sa, sb, sc, sd, flag


@njit(cache=True, nogil=True)
def _g_band4(img, out, R, Q, y, w, mid, lo, hi):  # pragma: no cover - compiled
    """Rows ``y .. y + 3`` left to right, row ``j`` at column ``s - 4 j`` at step ``s``."""
    W = img.shape[1]
    L = _GLAG
    sa = sb = sc = sd = _g_zero(w)
    flag = False
    steady = 3 * L < W
    for s in range(-2, 3 * L if steady else W + 2 + 3 * L):
        sa, sb, sc, sd, f = _g_guarded(img, out, R, Q, y, s, sa, sb, sc, sd, w, mid, lo, hi)
        flag |= f
    if steady:
        sa, sb, sc, sd, f = _g_steady(img, out, R, Q, y, 3 * L, W, sa, sb, sc, sd, w, mid, lo, hi)
        flag |= f
        for s in range(W, W + 2 + 3 * L):
            sa, sb, sc, sd, f = _g_guarded(img, out, R, Q, y, s, sa, sb, sc, sd, w, mid, lo, hi)
            flag |= f
    return flag


@njit(cache=True, nogil=True)
def g_band4_synced(img, out, R, Q, y, w, mid, lo, hi, prog, band):  # pragma: no cover - compiled
    """:func:`_g_band4` as band ``band`` of the threaded wavefront (:mod:`halftone._wavefront`).

    A row at column ``x`` reads the lines two columns ahead, which the row above writes when it is at
    ``x + 4`` (and the row two above at ``x + 4`` of its own): so band ``band`` waits until band
    ``band - 1``'s last row has done ``x + 5`` columns, counting its two virtual steps after the last
    column (``W + 2`` in all), and publishes its own last row's count in ``prog[band * STRIDE]``."""
    W = img.shape[1]
    L = _GLAG
    sa = sb = sc = sd = _g_zero(w)
    flag = False
    prev = band - 1
    steady = 3 * L < W
    full = W + 2
    _wait(prog, prev, min(full, 4 * L) if steady else full)  # the first steps reach column 3L - 1 of row y
    for s in range(-2, 3 * L if steady else W + 2 + 3 * L):
        sa, sb, sc, sd, f = _g_guarded(img, out, R, Q, y, s, sa, sb, sc, sd, w, mid, lo, hi)
        flag |= f
    if steady:
        t = 3 * L
        while t < W:
            t_end = min(t + CHUNK, W)
            _wait(prog, prev, min(full, t_end + 4))  # row y reaches column t_end - 1
            sa, sb, sc, sd, f = _g_steady(img, out, R, Q, y, t, t_end, sa, sb, sc, sd, w, mid, lo, hi)
            flag |= f
            _store_release(prog, band * STRIDE, t_end - 3 * L)  # row y + 3 has done columns .. t_end - 3L - 1
            t = t_end
        _wait(prog, prev, full)
        for s in range(W, W + 2 + 3 * L):
            sa, sb, sc, sd, f = _g_guarded(img, out, R, Q, y, s, sa, sb, sc, sd, w, mid, lo, hi)
            flag |= f
    _store_release(prog, band * STRIDE, full)
    return flag


@njit(cache=True, nogil=True)
def fixed_diffuse(img, out, w, serpentine, mid, lo, hi):
    """Bi-level error diffusion of ``img`` (H, W) into ``out`` (uint8 0 / 1, the bytes of the bool
    result) with a fixed kernel, bit for bit as :func:`diffuse_float`; ``w`` is the weight tuple described above (12, 7 or 4 long, in the
    order ``(0,1) (0,2) (1,-2) .. (1,2) (2,-2) .. (2,2)``, reach-1 kernels ``(0,1) (1,-1) (1,0) (1,1)``).
    Working levels ``lo``, ``hi``, threshold ``mid`` (ties dark); the input is clamped to [0, 1] on the
    fly. Returns True when some input was NaN or outside [0, 1] (the caller then reports it).
    """
    H, W = img.shape
    R = np.zeros(W + 2 * _GPAD)
    Q = np.zeros(W + 2 * _GPAD)
    flag = False
    y = 0
    if not serpentine:
        while y + 4 <= H:
            flag |= _g_band4(img, out, R, Q, y, w, mid, lo, hi)
            y += 4
    while y < H:
        flag |= _g_row(img, out, R, Q, y, -1 if (serpentine and (y & 1) == 1) else 1, w, mid, lo, hi)
        y += 1
    return flag
