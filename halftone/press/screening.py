"""Screening and simulation in one pass over bands of rows, for pages of any size.

AM screens are described below; FM screens (:data:`FM_SCREENINGS`) take the same road through
:class:`PageScreener`: each band upsampled by nearest neighbour, screened by
:class:`halftone.fm.FMBands` (the bits of :func:`halftone.screen_cmyk_fm` on the whole page) and
packed and simulated by :func:`_fm_band`, in pieces of :data:`FM_PIECE_DEVICE_PIXELS`.

:func:`screen_and_simulate` screens the four plates of a contone CMYK image with the AM screens of
:func:`halftone.screens.am_screen` at device resolution (an integer number ``f = dpi / ppi`` of
device pixels per contone pixel) and, in the same pass, accumulates the simulated print
(:func:`halftone.press.printer.simulate_print` with ``view_ppi = ppi``): each device pixel's ink
combination picks its Neugebauer primary (XYZ to the power 1/n), summed over the ``f x f`` device
pixels of each contone pixel. Nothing of device size is kept but the plates themselves, packed 8
pixels to a byte (most significant bit first as in a 1-bit TIFF row, bit 1 = white paper, bit 0 = ink;
the plate writers store them inverted, WhiteIsZero with bit 1 = ink), so an A4 page
at 1200 dpi (four plates of about 9,900 x 14,000 pixels) needs 4 x 17 MB for its plates instead of
4 x 139 MB as bool arrays (or 4 x 556 MB as the upsampled float32 coverage the step-by-step
functions make). Rows run in batches on numba's threads (:func:`colorproc.parallel.run_over`); every device pixel is computed from its
global position alone, so the bits are those of :func:`halftone.screens.screen_cmyk` exactly, and
the simulation equals :func:`halftone.press.printer.simulate_print` to float rounding (tested).
"""

from __future__ import annotations

import math

import numpy as np

from colorproc.jit import njit
from colorproc.parallel import run_over
from colorproc.transfer import SRGB_ENCODE_T
from colorproc.cie import LINEAR_RGB_FROM_XYZ

from ..screens import (_cell, _check_angle, _check_geometry, _fixed_geometry, _row_start, _spot_name, _table,
                      _table_layout, _u64)
from .printer import Simulation, _check_n, check_primaries

__all__ = ["FM_SCREENINGS", "LEVEL_BUCKETS", "PageScreener", "anti_alias_kernel", "finish_means", "level_tables",
           "screen_and_simulate", "screen_simulate_bands", "view_blocks"]

@njit(cache=True, nogil=True)
def _table_value(r, N):  # pragma: no cover - compiled
    """``(r + 1/2) / N`` as the table computes it (a power-of-two N divides exactly by multiplying)."""
    if N & (N - 1) == 0:
        return (r + 0.5) * (1.0 / N)
    return (r + 0.5) / N


@njit(cache=True, nogil=True)
def _level(v, N):  # pragma: no cover - compiled
    """How many of the table values ``(r + 1/2) / N``, r = 0 .. N-1, lie below ``v``, computed with
    the table's own float64 expression, so that ``v > T[j, i]`` exactly when ``_level(v) > rank[j, i]``."""
    L = int(math.floor(v * N - 0.5)) + 1
    if L < 0:
        L = 0
    elif L > N:
        L = N
    while L > 0 and _table_value(L - 1, N) >= v:
        L -= 1
    while L < N and _table_value(L, N) < v:
        L += 1
    return L


#: Buckets of coverage a :func:`level_tables` lookup starts from (a power of two: ``v * G`` is exact).
LEVEL_BUCKETS = 1 << 16


def _levels_of(v, N: int) -> np.ndarray:
    """:func:`_level` of the float32 values ``v`` for a table of ``N`` values, vectorised (the same
    float64 expressions, so the same counts)."""
    w = np.asarray(v, np.float32).astype(np.float64)
    inv = 1.0 / N

    def value(r):
        return (r + 0.5) * inv if N & (N - 1) == 0 else (r + 0.5) / N

    L = np.clip(np.floor(w * N - 0.5).astype(np.int64) + 1, 0, N)
    while True:
        down = (L > 0) & (value(L - 1) >= w)
        if not down.any():
            break
        L -= down
    while True:
        up = (L < N) & (value(L) < w)
        if not up.any():
            break
        L += up
    return L


def level_tables(tn, curves=None) -> tuple[np.ndarray, np.ndarray]:
    """Each plate's coverage-to-level map as a table the AM kernel looks a level up in: the level of a
    float32 coverage ``v`` (how many of the plate's ``N = tn**2`` threshold-table values lie below it,
    :func:`_level`, after the tone correction of ``curves`` when given, rounded to float32 as the
    pipeline screens it) is the number of the plate's thresholds at or below ``v``, where threshold
    ``j`` is the smallest float32 coverage whose level is ``j`` or more (the map is monotone: the
    corrections are). Returns ``(starts, thresholds)``: ``thresholds`` ``(4, max N)`` float32 (2 where
    a level is never reached), ``starts[k, g]`` the number of plate ``k``'s thresholds below ``g /``
    :data:`LEVEL_BUCKETS`, so that a lookup compares only the thresholds inside one bucket (none or
    one while the corrected map rises by less than a level per bucket: so for the screens and tone
    curves measured at 600 to 2400 dpi). Found by bisection on the float32 bit patterns of [0, 1],
    the exact levels; tested against :func:`_level` over the whole range."""
    from .tone import linearize

    tn = np.asarray(tn, np.int64)
    nmax = int((tn * tn).max())
    one = int(np.float32(1.0).view(np.uint32))
    lo = np.zeros((nmax, 4), np.int64)  # the smallest bit pattern with the level, in (lo, hi]
    hi = np.full((nmax, 4), one + 1, np.int64)
    lo -= 1
    want = np.arange(1, nmax + 1)[:, None]

    def levels(bits):
        v = np.minimum(bits, one).astype(np.uint32).view(np.float32)
        if curves is not None:
            v = linearize(v, curves)
        return np.stack([_levels_of(v[:, k], int(tn[k]) ** 2) for k in range(4)], axis=1)

    while (hi - lo > 1).any():
        mid = (lo + hi) // 2
        ok = levels(np.maximum(mid, 0)) >= want
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    thresholds = np.where(hi <= one, np.minimum(hi, one).astype(np.uint32).view(np.float32), np.float32(2.0))
    thresholds = np.ascontiguousarray(thresholds.T.astype(np.float32))
    for k in range(4):  # levels past the plate's own count are never reached
        thresholds[k, int(tn[k]) ** 2:] = 2.0
    edges = np.arange(LEVEL_BUCKETS + 1, dtype=np.float64) / LEVEL_BUCKETS
    starts = np.stack([np.searchsorted(thresholds[k].astype(np.float64), edges, side="left") for k in range(4)])
    return np.ascontiguousarray(starts.astype(np.int32)), thresholds


@njit(cache=True, nogil=True)
def _table_level(v, starts, thresholds, k):  # pragma: no cover - compiled
    """The level of coverage ``v`` on plate ``k`` from :func:`level_tables`."""
    L = starts[k, int(v * np.float32(LEVEL_BUCKETS))]
    n = thresholds.shape[1]
    while L < n and thresholds[k, L] <= v:
        L += 1
    return L


_ENC_T32 = np.float32(SRGB_ENCODE_T)


@njit(cache=True, nogil=True)
def _encode32(v):  # pragma: no cover - compiled
    """The sRGB encoding of a float32 linear value, in float32 arithmetic."""
    if v <= _ENC_T32:
        return v * np.float32(12.92)
    return np.float32(1.055) * v ** np.float32(1.0 / 2.4) - np.float32(0.055)


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _am_band(cov, f, ranks, tn, A, B, SH, lut, row0, starts, thresholds, yn, m_rgb,
              packed, srgb, xyz, ink, s, hk, vfine, finish, lo, hi):  # pragma: no cover - compiled
    """Contone rows ``lo .. hi - 1``, each with its f device rows, 4 plates, bits packed 8 to a byte, the primaries'
    XYZ^(1/n) summed per contone pixel and turned into the simulated XYZ and sRGB at the row's end.

    Each contone pixel's coverage becomes its level on each plate's threshold table once, tone
    correction included (``starts``, ``thresholds``: :func:`level_tables`); a device pixel is
    inked where that level exceeds the rank of its table cell, found in the fixed-point geometry of
    :func:`halftone.screens._fixed_geometry` (one integer step per pixel): the bits of
    :func:`halftone.screens.am_screen` exactly. ``vfine`` ((rows s, W, 3) float32) gets the mean
    XYZ^(1/n) of each ``f/s x f/s`` block of device pixels, ``s`` blocks a contone pixel, filtered
    along the row by ``hk`` and taken once per contone pixel (:func:`_finish_fine`)."""
    H, W = cov.shape[0], cov.shape[1]
    Wd = W * f
    n0, n1, n2, n3 = np.uint64(tn[0]), np.uint64(tn[1]), np.uint64(tn[2]), np.uint64(tn[3])
    R0, R1, R2, R3 = ranks[0], ranks[1], ranks[2], ranks[3]
    inv_area = 1.0 / (f * f)
    g = f // s
    for r in range(lo, hi):
        lev = np.empty((W, 4), np.int32)
        acc = np.zeros((W, 3))
        facc = np.zeros((W * s, 3))
        i0 = i1 = i2 = i3 = 0
        for c in range(W):
            for k in range(4):
                lev[c, k] = _table_level(cov[r, c, k], starts, thresholds, k)
        for dy in range(f):
            yd = r * f + dy
            y2 = row0 + np.uint64(2 * yd)
            one = np.uint64(1)
            s0, t0, ds0, dt0 = _row_start(one, y2, A[0], B[0], SH[0])
            s1, t1, ds1, dt1 = _row_start(one, y2, A[1], B[1], SH[1])
            s2, t2, ds2, dt2 = _row_start(one, y2, A[2], B[2], SH[2])
            s3, t3, ds3, dt3 = _row_start(one, y2, A[3], B[3], SH[3])
            b0 = b1 = b2 = b3 = 0
            for c in range(W):
                l0, l1, l2, l3 = lev[c, 0], lev[c, 1], lev[c, 2], lev[c, 3]
                for j in range(s):
                    a0 = 0.0
                    a1 = 0.0
                    a2 = 0.0
                    for dx in range(j * g, j * g + g):
                        xd = c * f + dx
                        k0 = 1 if l0 > R0[_cell(t0, n0), _cell(s0, n0)] else 0
                        k1 = 1 if l1 > R1[_cell(t1, n1), _cell(s1, n1)] else 0
                        k2 = 1 if l2 > R2[_cell(t2, n2), _cell(s2, n2)] else 0
                        k3 = 1 if l3 > R3[_cell(t3, n3), _cell(s3, n3)] else 0
                        s0 += ds0
                        t0 += dt0
                        s1 += ds1
                        t1 += dt1
                        s2 += ds2
                        t2 += dt2
                        s3 += ds3
                        t3 += dt3
                        idx = (k0 << 3) | (k1 << 2) | (k2 << 1) | k3
                        i0 += k0
                        i1 += k1
                        i2 += k2
                        i3 += k3
                        b0 = (b0 << 1) | (1 - k0)
                        b1 = (b1 << 1) | (1 - k1)
                        b2 = (b2 << 1) | (1 - k2)
                        b3 = (b3 << 1) | (1 - k3)
                        if (xd & 7) == 7:
                            q = xd >> 3
                            packed[0, yd, q] = b0
                            packed[1, yd, q] = b1
                            packed[2, yd, q] = b2
                            packed[3, yd, q] = b3
                            b0 = b1 = b2 = b3 = 0
                        a0 += lut[idx, 0]
                        a1 += lut[idx, 1]
                        a2 += lut[idx, 2]
                    _add_block(facc, acc, c * s + j, c, a0, a1, a2)
            _pack_tail(packed, yd, Wd, b0, b1, b2, b3)
            if (dy + 1) % g == 0:
                _finish_fine(facc, 1.0 / (g * g), s, hk, vfine, r * s + dy // g)
        ink[r, 0] = i0
        ink[r, 1] = i1
        ink[r, 2] = i2
        ink[r, 3] = i3
        _finish_row(acc, inv_area, yn, m_rgb, srgb, xyz, r, finish)


@njit(cache=True, nogil=True)
def _pack_tail(packed, yd, Wd, b0, b1, b2, b3):  # pragma: no cover - compiled
    """The last, partial byte of row ``yd`` (``Wd`` device pixels), its bits at the top."""
    rem = Wd & 7
    if rem:
        q = packed.shape[2] - 1
        packed[0, yd, q] = b0 << (8 - rem)
        packed[1, yd, q] = b1 << (8 - rem)
        packed[2, yd, q] = b2 << (8 - rem)
        packed[3, yd, q] = b3 << (8 - rem)


@njit(cache=True, nogil=True)
def _add_block(facc, acc, q, c, a0, a1, a2):  # pragma: no cover - compiled
    """A block's sum of XYZ^(1/n) into its fine cell ``q`` and its contone pixel ``c``."""
    facc[q, 0] += a0
    facc[q, 1] += a1
    facc[q, 2] += a2
    acc[c, 0] += a0
    acc[c, 1] += a1
    acc[c, 2] += a2


@njit(cache=True, nogil=True)
def _finish_fine(facc, inv_area, s, hk, vfine, row):  # pragma: no cover - compiled
    """Row ``row`` of ``vfine`` (W, 3) from ``facc`` (W s, 3), each block's sum of XYZ^(1/n): the
    blocks' means filtered along the row by ``hk`` (:func:`anti_alias_kernel`, centred on each
    contone pixel's middle, the row's ends mirrored as OpenCV's ``BORDER_REFLECT`` mirrors them) and
    taken once per contone pixel (float32); ``facc`` is zeroed for the next row of blocks."""
    n = facc.shape[0]
    L = hk.shape[0]
    off = s // 2 - L // 2
    for x in range(vfine.shape[1]):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for k in range(L):
            p = s * x + off + k
            if p < 0:
                p = -p - 1
            elif p >= n:
                p = 2 * n - p - 1
            w = hk[k]
            a0 += w * facc[p, 0]
            a1 += w * facc[p, 1]
            a2 += w * facc[p, 2]
        vfine[row, x, 0] = np.float32(a0 * inv_area)
        vfine[row, x, 1] = np.float32(a1 * inv_area)
        vfine[row, x, 2] = np.float32(a2 * inv_area)
    for q in range(n):
        facc[q, 0] = 0.0
        facc[q, 1] = 0.0
        facc[q, 2] = 0.0


@njit(cache=True, nogil=True)
def _finish_row(acc, inv_area, yn, m_rgb, srgb, xyz, r, finish):  # pragma: no cover - compiled
    """Contone row ``r`` of the simulated print from ``acc`` (W, 3), each pixel's sum of XYZ^(1/n)
    over its device pixels: the mean to the power n (Yule-Nielsen) into ``xyz``, encoded sRGB into
    ``srgb``; the powers in float32 (the outputs' precision: powf is several times cheaper than pow).
    Without ``finish``, ``xyz`` gets the mean itself (float32) and ``srgb`` nothing:
    :func:`finish_means` finishes the pixels a caller needs, to the same bits."""
    if not finish:
        for c in range(acc.shape[0]):
            xyz[r, c, 0] = np.float32(acc[c, 0] * inv_area)
            xyz[r, c, 1] = np.float32(acc[c, 1] * inv_area)
            xyz[r, c, 2] = np.float32(acc[c, 2] * inv_area)
        return
    yn32 = np.float32(yn)
    for c in range(acc.shape[0]):
        X = np.float32(max(acc[c, 0] * inv_area, 0.0)) ** yn32
        Y = np.float32(max(acc[c, 1] * inv_area, 0.0)) ** yn32
        Z = np.float32(max(acc[c, 2] * inv_area, 0.0)) ** yn32
        xyz[r, c, 0] = X
        xyz[r, c, 1] = Y
        xyz[r, c, 2] = Z
        for ch in range(3):
            lin = m_rgb[ch, 0] * np.float64(X) + m_rgb[ch, 1] * np.float64(Y) + m_rgb[ch, 2] * np.float64(Z)
            srgb[r, c, ch] = _encode32(np.float32(min(max(lin, 0.0), 1.0)))


@njit(cache=True, nogil=True)
def _fm_band(plates, f, lut, yn, m_rgb, packed, srgb, xyz, ink, s, hk, vfine, r0, finish, lo, hi):  # pragma: no cover - compiled
    """Contone rows ``r0 + lo .. r0 + hi - 1`` of a band from the screened device plates ``plates``
    of its rows from ``r0`` on ((rows f, W f, 4) bool, True = ink): each device pixel's ink
    combination picks its primary's XYZ^(1/n) in ``lut`` (16, 3), summed per contone pixel and finished by
    :func:`_finish_row` (and per ``f/s x f/s`` block into ``vfine``, filtered along the row, as
    :func:`_am_band`); the plates packed 8
    pixels to a byte as :func:`_am_band` packs them, and the inked device pixels counted per
    contone row. The inner loop repeats :func:`_am_band`'s: sharing it through a row of ink
    flags made the AM pass 5-8 % slower (A/B on 2500 x 1200 at 1200 / 300), and the bit packing
    through a helper returning the four accumulators 1.4-1.7 times as slow (A/B on 1240 x 1754);
    the row's last byte is shared (:func:`_pack_tail`)."""
    W = xyz.shape[1]
    Wd = W * f
    inv_area = 1.0 / (f * f)
    g = f // s
    for r in range(r0 + lo, r0 + hi):
        acc = np.zeros((W, 3))
        facc = np.zeros((W * s, 3))
        i0 = i1 = i2 = i3 = 0
        for dy in range(f):
            yd = r * f + dy
            row = plates[yd - r0 * f]
            b0 = b1 = b2 = b3 = 0
            for c in range(W):
                for j in range(s):
                    a0 = 0.0
                    a1 = 0.0
                    a2 = 0.0
                    for dx in range(j * g, j * g + g):
                        xd = c * f + dx
                        k0, k1, k2, k3 = int(row[xd, 0]), int(row[xd, 1]), int(row[xd, 2]), int(row[xd, 3])
                        idx = (k0 << 3) | (k1 << 2) | (k2 << 1) | k3
                        i0 += k0
                        i1 += k1
                        i2 += k2
                        i3 += k3
                        b0 = (b0 << 1) | (1 - k0)
                        b1 = (b1 << 1) | (1 - k1)
                        b2 = (b2 << 1) | (1 - k2)
                        b3 = (b3 << 1) | (1 - k3)
                        if (xd & 7) == 7:
                            q = xd >> 3
                            packed[0, yd, q] = b0
                            packed[1, yd, q] = b1
                            packed[2, yd, q] = b2
                            packed[3, yd, q] = b3
                            b0 = b1 = b2 = b3 = 0
                        a0 += lut[idx, 0]
                        a1 += lut[idx, 1]
                        a2 += lut[idx, 2]
                    _add_block(facc, acc, c * s + j, c, a0, a1, a2)
            _pack_tail(packed, yd, Wd, b0, b1, b2, b3)
            if (dy + 1) % g == 0:
                _finish_fine(facc, 1.0 / (g * g), s, hk, vfine, r * s + dy // g)
        ink[r, 0] = i0
        ink[r, 1] = i1
        ink[r, 2] = i2
        ink[r, 3] = i3
        _finish_row(acc, inv_area, yn, m_rgb, srgb, xyz, r, finish)


def finish_means(means, yn_n: float) -> tuple[np.ndarray, np.ndarray]:
    """``(srgb, xyz)`` of the simulated print from its Yule-Nielsen means (XYZ^(1/n) per contone pixel,
    float32: :attr:`PageScreener.means`), for any shape ``(..., 3)``: the screening kernels' own
    finishing (:func:`_finish_row`), so the same bits as a pass that finishes every pixel."""
    m = np.asarray(means, np.float32)
    shape = m.shape
    flat = np.ascontiguousarray(m.reshape(-1, 3), np.float64)
    srgb = np.empty((1, flat.shape[0], 3), np.float32)
    xyz = np.empty((1, flat.shape[0], 3), np.float32)
    if flat.shape[0]:
        _finish_row(flat, 1.0, float(yn_n), LINEAR_RGB_FROM_XYZ, srgb, xyz, 0, True)
    return srgb.reshape(shape), xyz.reshape(shape)


def view_blocks(f: int) -> int:
    """Blocks a side per contone pixel of the fine simulation the viewing stage filters
    (:mod:`halftone.press.viewing`): 2 for an even ``f`` (device pixels per contone pixel), ``f`` up to
    3, else 1 (the contone pixel itself)."""
    f = int(f)
    return 2 if f % 2 == 0 else f if f <= 3 else 1


def anti_alias_kernel(s: int) -> np.ndarray:
    """The viewing stage's anti-aliasing filter for ``s`` blocks a contone pixel
    (:mod:`halftone.press.viewing`): three boxes of ``s`` blocks convolved, a quadratic B-spline of
    ``3 s - 2`` taps (1, 3, 3, 1 over 8 for ``s = 2``; 1 for ``s = 1``), centred on each contone
    pixel's middle, block ``s i + s // 2`` with the tap ``len // 2``. float64."""
    box = np.ones(int(s)) / int(s)
    return np.convolve(np.convolve(box, box), box)


def _check_cmyk(arr, who):
    if arr.ndim != 3 or arr.shape[2] != 4:
        raise ValueError(f"{who}: cmyk must be (H, W, 4), got shape {arr.shape}")
    if arr.size and not (float(arr.min()) >= 0.0 and float(arr.max()) <= 1.0):
        from colorproc import ImageValueError

        raise ImageValueError(f"{who}: coverages must be finite and in [0, 1]")


def _whole_factor(dpi, ppi, who) -> int:
    """``dpi / ppi``, which must be a whole number."""
    ratio = float(dpi) / float(ppi)
    f = int(round(ratio))
    if f < 1 or abs(ratio - f) > 1e-9:
        raise ValueError(f"{who}: dpi / ppi must be a whole number, got {dpi} / {ppi}")
    return f


class _BandScreens:
    """The screens of one page prepared for :func:`_am_band`: rank tables and fixed-point geometry."""

    def __init__(self, dpi, ppi, lpi, angles, spot, yn_n, who, primaries=None):
        p = _check_geometry(dpi, lpi, who)
        f = _whole_factor(dpi, ppi, who)
        spots = [spot] * 4 if isinstance(spot, str) else list(spot)
        angles = [_check_angle(a, who) for a in angles]
        if len(angles) != 4 or len(spots) != 4:
            raise ValueError(f"{who}: give 4 angles and 1 or 4 spot shapes (C, M, Y, K)")
        layouts = [_table_layout(p, a) for a in angles]
        nmax = max(n for n, _ in layouts)
        self.ranks = np.zeros((4, nmax, nmax), np.uint16)
        self.tn = np.zeros(4, np.int64)
        geometry = np.zeros((4, 3), np.uint64)
        for k, ((n, edges), s, a) in enumerate(zip(layouts, spots, angles)):
            # the table's values are (rank + 1/2) / n^2 with every rank once: recover the ranks exactly
            self.ranks[k, :n, :n] = np.rint(_table(_spot_name(s), n, edges) * (n * n) - 0.5).astype(np.uint16)
            self.tn[k] = n
            geometry[k] = _fixed_geometry(p, a, n, edges)[:3]
        self.A, self.B, self.SH = (np.ascontiguousarray(geometry[:, i]) for i in range(3))
        self.n = _check_n(yn_n)
        self.lut = np.ascontiguousarray(check_primaries(primaries, who) ** (1.0 / self.n))
        self.f = f
        self.hk = anti_alias_kernel(view_blocks(f))
        self._levels = None  # the screens' own level tables, made at the first band

    def run(self, arr, row0, who, check=True, levels=None, packed=None, finish=True):
        """``(packed, srgb, xyz, ink, vfine)`` of a band: packed plates, the simulated print (float32;
        without ``finish``, ``srgb`` is None and ``xyz`` its Yule-Nielsen means: :func:`finish_means`),
        the inked device pixels per contone row and plate and the fine simulation's XYZ^(1/n)
        (:func:`view_blocks` rows per contone row, filtered along the rows and taken once per
        contone pixel: :func:`anti_alias_kernel`; ``check=False``: the band is known to be
        valid; ``levels``: :func:`level_tables` of the screens and their tone corrections, default
        the screens' own, uncorrected)."""
        arr = np.ascontiguousarray(np.asarray(arr, dtype=np.float32))
        if check:
            _check_cmyk(arr, who)
        H, W = arr.shape[:2]
        f = self.f
        shape = (4, H * f, (W * f + 7) // 8)
        if packed is None or packed.shape != shape:
            packed = np.empty(shape, dtype=np.uint8)
        srgb = np.empty((H, W, 3) if finish else (1, 1, 3), dtype=np.float32)
        xyz = np.empty((H, W, 3), dtype=np.float32)
        ink = np.empty((H, 4), dtype=np.int64)
        s = view_blocks(f)
        vfine = np.empty((H * s, W, 3), dtype=np.float32)
        if levels is None:
            if self._levels is None:
                self._levels = level_tables(self.tn)
            levels = self._levels
        starts, thresholds = levels
        y2 = _u64(2 * int(row0) + 1)

        def rows(a, b):
            _am_band(arr, f, self.ranks, self.tn, self.A, self.B, self.SH, self.lut, y2, starts, thresholds,
                     self.n, LINEAR_RGB_FROM_XYZ, packed, srgb, xyz, ink, s, self.hk, vfine, finish, a, b)

        run_over(H, rows, smallest=max(1, 65536 // max(1, W * f * f)))  # about 64 K device pixels at least
        return packed, srgb if finish else None, xyz, ink, vfine


class _FMBandScreens:
    """FM screening (:class:`halftone.fm.FMBands`) and the simulated print of one page's bands, with
    :meth:`_BandScreens.run`'s products: the band's coverages upsampled to device resolution by
    nearest neighbour, screened, then packed and simulated in one pass (:func:`_fm_band`: each
    contone pixel the Yule-Nielsen mean of its ``f x f`` device pixels, as
    :func:`halftone.press.printer.simulate_print` computes it, to float rounding)."""

    def __init__(self, width, dpi, ppi, method, yn_n, who, primaries=None):
        from ..fm import FMBands

        self.f = _whole_factor(dpi, ppi, who)
        self.n = _check_n(yn_n)
        self.lut = np.ascontiguousarray(check_primaries(primaries, who) ** (1.0 / self.n))
        self._fm = FMBands(int(width) * self.f, method, ink=True)
        self.hk = anti_alias_kernel(view_blocks(self.f))

    def run(self, arr, row0, who, check=True, levels=None, packed=None, finish=True):
        arr = np.ascontiguousarray(np.asarray(arr, dtype=np.float32))
        if check:
            _check_cmyk(arr, who)
        if int(row0) != self._fm.rows_done:
            raise ValueError(f"{who}: FM bands come in page order (device row {self._fm.rows_done} next, "
                             f"got {row0})")
        H, W = arr.shape[:2]
        f = self.f
        shape = (4, H * f, (W * f + 7) // 8)
        if packed is None or packed.shape != shape:
            packed = np.empty(shape, dtype=np.uint8)
        srgb = np.empty((H, W, 3) if finish else (1, 1, 3), dtype=np.float32)
        xyz = np.empty((H, W, 3), dtype=np.float32)
        ink = np.empty((H, 4), dtype=np.int64)
        s = view_blocks(f)
        vfine = np.empty((H * s, W, 3), dtype=np.float32)
        # in pieces of about FM_PIECE_DEVICE_PIXELS: the device-resolution temporaries (the
        # upsampled coverages, the plates, each plate's light) are a piece's, not the band's
        step = max(1, FM_PIECE_DEVICE_PIXELS // max(1, W * f * f))
        for a0 in range(0, H, step):
            piece = arr[a0:a0 + step]
            device = np.repeat(np.repeat(piece, f, axis=0), f, axis=1) if f > 1 else piece
            plates = self._fm.push(device, check=False)

            def rows(a, b, plates=plates, r0=a0):
                _fm_band(plates, f, self.lut, self.n, LINEAR_RGB_FROM_XYZ, packed, srgb, xyz, ink, s, self.hk, vfine, r0,
                         finish, a, b)

            run_over(piece.shape[0], rows, smallest=max(1, 65536 // max(1, W * f * f)))
        return packed, srgb if finish else None, xyz, ink, vfine


#: Device pixels an FM band is screened and simulated in at a time (its temporaries about 60 bytes each).
FM_PIECE_DEVICE_PIXELS = 1 << 22
#: The FM screenings a :class:`PageScreener` runs in bands, and their :class:`halftone.fm.FMBands` method.
FM_SCREENINGS = {"fm": "blue-noise", "fm-ed": "error-diffusion"}


def screen_and_simulate(cmyk, dpi, ppi, lpi, angles=(15.0, 75.0, 0.0, 45.0), spot="round", *, yn_n: float = 1.7,
                        row0: int = 0, primaries=None):
    """Screen ``cmyk`` ((H, W, 4) coverage in [0, 1] at ``ppi``; ``dpi / ppi`` an integer) and simulate
    its print at ``ppi`` in one pass. ``row0``: the global device row of the first row (bands of a
    page). Returns ``(packed, simulation)``: ``packed`` (4, H f, ceil(W f / 8)) uint8 plates C, M, Y,
    K (bit 1 = paper, 0 = ink, most significant bit first) and the :class:`halftone.press.printer.Simulation`
    (``primaries``: the printer's, as for :func:`halftone.press.printer.simulate_print`)."""
    job = _BandScreens(dpi, ppi, lpi, angles, spot, yn_n, "screen_and_simulate", primaries)
    packed, srgb, xyz, _, _ = job.run(cmyk, row0, "screen_and_simulate")
    lin = (xyz.astype(np.float64) @ LINEAR_RGB_FROM_XYZ.T).astype(np.float32)
    return packed, Simulation(lin, srgb, xyz)


class PageScreener:
    """The four screens and the simulated print of one page, fed its contone bands in page order.

    ``width``, ``height``: the page in contone pixels; ``dpi``, ``ppi`` (``dpi / ppi`` a whole number
    ``f``), ``lpi``, ``angles``, ``spot``, ``yn_n``, ``primaries`` as for :func:`screen_and_simulate`;
    ``screening``: ``"am"`` (those AM screens), or FM: ``"fm"`` (blue noise) or ``"fm-ed"``
    (Ostromoukhov's error diffusion), the bits of :func:`halftone.screen_cmyk_fm` on the page
    upsampled by nearest neighbour (``lpi``, ``angles``, ``spot`` then unused; no ``curves``);
    ``curves``: four :class:`halftone.press.tone.ToneCurve` applied inside the pass (monotone maps
    of [0, 1]); ``sinks``: four callables (C, M, Y, K), each given every band's ``(rows, ceil(W f /
    8))`` packed rows in page order (:meth:`halftone.press.plates.BilevelTiffWriter.write_rows`; the
    array is reused for the next band, so a sink that keeps rows must copy them); ``keep_rows``: a
    device-row range ``(y0, y1)`` whose packed rows are kept (:attr:`kept`: ``(4, y1 - y0, nb)``, a
    loupe). AM and blue-noise pixels are computed from their page position, error diffusion carries
    each plate's error from band to band, so any split into bands gives the whole page's bits.

    :meth:`push` screens and simulates the next band and returns its simulated print
    ``(srgb, xyz)``, float32 ``(rows, W, 3)``; with ``finish=False`` it returns ``(None, None)`` and
    leaves the print as its Yule-Nielsen means in :attr:`means` (XYZ^(1/n), float32), for a job that
    needs the print at some pixels only (:func:`finish_means` gives them the same bits), the powers
    and the encoding of the others skipped; :attr:`fine` is then the band's fine simulation,
    XYZ^(1/n) of blocks of ``f / s`` device pixels a side (:attr:`blocks` ``= s``,
    :func:`view_blocks`), filtered along each row by :func:`anti_alias_kernel` and taken once per
    contone pixel, ``(rows s, W, 3)`` float32, what the viewing stage filters down the columns;
    :attr:`ink` counts the inked device pixels per plate.
    """

    def __init__(self, width, height, dpi, ppi, lpi, angles=(15.0, 75.0, 0.0, 45.0), spot="round", *,
                 yn_n: float = 1.7, curves=None, sinks=None, keep_rows=None, primaries=None,
                 who: str = "PageScreener", screening: str = "am", finish: bool = True):
        if screening == "am":
            self._job = _BandScreens(dpi, ppi, lpi, angles, spot, yn_n, who, primaries)
        elif screening in FM_SCREENINGS:
            if curves is not None:
                raise ValueError(f"{who}: tone curves are for AM screens; FM dots are one device pixel")
            self._job = _FMBandScreens(width, dpi, ppi, FM_SCREENINGS[screening], yn_n, who, primaries)
        else:
            raise ValueError(f"{who}: screening must be am, {' or '.join(FM_SCREENINGS)}, got {screening!r}")
        self.who = who
        self.finish = bool(finish)
        self.means = None
        self.f = f = self._job.f
        self.blocks = view_blocks(f)
        self.fine = None
        self.width, self.height = int(width), int(height)
        self.ink = np.zeros(4, np.int64)
        self.kept = None
        self._keep = None
        if keep_rows is not None:
            y0, y1 = (int(v) for v in keep_rows)
            if not 0 <= y0 <= y1 <= self.height * f:
                raise ValueError(f"{who}: keep_rows {keep_rows!r} outside the page's {self.height * f} device rows")
            self._keep = (y0, y1)
            self.kept = np.empty((4, y1 - y0, (self.width * f + 7) // 8), np.uint8)
        self._levels = None
        if screening == "am":  # each plate's coverage-to-level table, tone correction included
            self._levels = level_tables(self._job.tn, curves)
        self._sinks = sinks
        self._packed = None
        self.rows_done = 0

    def push(self, cmyk, check: bool = True):
        """Screen and simulate the page's next band of contone rows ((rows, W, 4) coverages in
        [0, 1]; ``check=False``: known to be valid). Returns ``(srgb, xyz)`` of the band."""
        arr = np.asarray(cmyk)
        if check:
            _check_cmyk(arr, self.who)
        if arr.shape[1] != self.width or self.rows_done + arr.shape[0] > self.height:
            raise ValueError(f"{self.who}: a band of shape {arr.shape} does not continue a page of "
                             f"{self.width} x {self.height} at row {self.rows_done}")
        a, f = self.rows_done, self.f
        b = a + arr.shape[0]
        packed, srgb, xyz, band_ink, vfine = self._job.run(arr, a * f, self.who, check=False, levels=self._levels,
                                                           packed=self._packed, finish=self.finish)
        self.fine = vfine
        if not self.finish:
            self.means, xyz = xyz, None
        self._packed = packed
        self.ink += band_ink.sum(axis=0)
        if self._keep is not None:
            y0, y1 = self._keep
            lo, hi = max(y0, a * f), min(y1, b * f)
            if lo < hi:
                self.kept[:, lo - y0:hi - y0] = packed[:, lo - a * f:hi - a * f]
        if self._sinks is not None:
            for k in range(4):
                self._sinks[k](packed[k])
        self.rows_done = b
        return srgb, xyz


def screen_simulate_bands(cmyk, dpi, ppi, lpi, angles=(15.0, 75.0, 0.0, 45.0), spot="round", *,
                          yn_n: float = 1.7, curves=None, sinks=None, keep_rows=None, band_rows=None,
                          progress=None, primaries=None, screening: str = "am"):
    """:func:`screen_and_simulate` over a whole page band by band, keeping no plate in memory
    (a :class:`PageScreener` fed bands of ``band_rows`` contone rows, default about 256 device rows).

    ``curves``, ``sinks``, ``keep_rows``, ``primaries``, ``screening`` as for :class:`PageScreener`; ``progress``:
    optional callable given the number of contone rows done after each band.

    Returns ``(simulation, ink_pixels, kept)``: the :class:`halftone.press.printer.Simulation` of the
    page (its ``linear_rgb`` is None: not kept), inked device pixels per plate (4,) and the kept packed
    rows ``(4, y1 - y0, nb)`` or None. AM bits and simulation equal :func:`screen_and_simulate` on the
    whole page; FM bits equal :func:`halftone.screen_cmyk_fm` on the upsampled page, the simulation
    :func:`halftone.press.printer.simulate_print` of them to float rounding (tested)."""
    who = "screen_simulate_bands"
    arr = np.asarray(cmyk)
    _check_cmyk(arr, who)
    H, W = arr.shape[:2]
    page = PageScreener(W, H, dpi, ppi, lpi, angles, spot, yn_n=yn_n, curves=curves, sinks=sinks,
                        keep_rows=keep_rows, primaries=primaries, who=who, screening=screening)
    if band_rows is None:
        band_rows = max(1, 256 // page.f)
    band_rows = int(band_rows)
    if band_rows < 1:
        raise ValueError(f"{who}: band_rows must be >= 1, got {band_rows}")
    srgb = np.empty((H, W, 3), np.float32)
    xyz = np.empty((H, W, 3), np.float32)
    for a in range(0, H, band_rows):
        b = min(H, a + band_rows)
        srgb[a:b], xyz[a:b] = page.push(arr[a:b], check=False)
        if progress is not None:
            progress(b)
    return Simulation(None, srgb, xyz), page.ink, page.kept
