"""Tone linearisation of the AM screens.

A screened plate's mean coverage differs from the requested coverage by the screen's quantisation
(an unrotated 6-pixel cell has 37 levels; rotated screens sample their 64 x 64 threshold table
unevenly). :func:`tone_curves` measures, per plate, the exact staircase response of a flat patch
screened as the pipeline screens it (same dpi, lpi, angle, spot, global origin): every patch pixel's
threshold is found by bisection on the screen itself (:func:`pixel_thresholds`), and the response at
any level is the fraction of thresholds below it (:func:`tone_response` screens each level and is the
direct check). The correction curve (:class:`ToneCurve`) is the monotone inverse through the
plateau centres, applied to the contone plates before screening, so that the printed coverage is the
printable level nearest the requested one.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from colorproc.jit import njit
from colorproc.parallel import run_kernel

__all__ = ["ToneCurve", "tone_response", "tone_curves", "pixel_thresholds", "patch_thresholds",
           "plate_angles_spots", "curve_tables", "linearize"]



@dataclass(frozen=True, eq=False)
class ToneCurve:
    """One plate's measured tone response and its correction.

    The response of a flat patch is a staircase: the patch prints coverage ``levels[i]`` for any
    (float32) input in ``[steps[i], steps[i + 1])`` (0 below ``steps[0]``; ``levels[-1]`` is 1), the
    steps being the patch pixels' thresholds (:func:`pixel_thresholds`). ``requested`` /
    ``measured`` sample it at the reporting levels. The correction maps a wanted coverage ``t`` to the
    screen input through the CENTRES of the plateaus, with ``(0, 0)`` and ``(1, 1)`` as end points:
    on a coarse staircase (an unrotated 6-pixel cell has 37 levels) ``t`` gets the nearest printable
    level, and on a fine one (rotated screens: up to 4096 steps) it is the plain inverse.
    """

    plate: str
    angle: float
    steps: np.ndarray = field(repr=False)
    levels: np.ndarray = field(repr=False)
    requested: tuple = field(repr=False)

    def response(self, coverage) -> np.ndarray:
        """Printed (mean inked) coverage of flat patches of ``coverage`` (as float32, as screened)."""
        v = np.asarray(coverage, dtype=np.float32).astype(np.float64)
        i = np.searchsorted(self.steps, v, side="right")
        return np.concatenate([[0.0], self.levels])[i]

    @property
    def measured(self) -> tuple:
        return tuple(float(x) for x in self.response(np.asarray(self.requested)))

    @functools.cached_property
    def _knots(self):
        s, lv = self.steps, self.levels
        centres = np.empty(len(s) + 1)
        centres[0] = 0.0
        centres[1:-1] = 0.5 * (s[:-1] + s[1:])
        centres[-1] = 1.0
        return centres, np.concatenate([[0.0], lv])

    def correct(self, coverage) -> np.ndarray:
        """Screen input for the wanted ``coverage`` (array; float32 stays float32)."""
        cov = np.asarray(coverage)
        centres, lv = self._knots
        out = np.interp(cov.astype(np.float64), lv, centres)
        return out.astype(cov.dtype if cov.dtype.kind == "f" else np.float64)

    def as_dict(self) -> dict:
        req = np.asarray(self.requested)
        meas = np.asarray(self.measured)
        after = self.response(self.correct(req.astype(np.float32)))
        return {"plate": self.plate, "angle": self.angle, "requested": [float(v) for v in req],
                "measured": [float(v) for v in meas],
                "correction": [float(v) for v in self.correct(req)],
                "printable_levels": int(len(self.levels) + 1),
                "max_error_before": float(np.max(np.abs(meas - req))),
                "max_error_after": float(np.max(np.abs(after - req)))}


def _patch_size(dpi, lpi, size):
    if size is None:
        p = float(dpi) / float(lpi)
        size = int(min(1024, max(384, math.ceil(48 * p))))
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 8 <= size <= 4096:
        raise ValueError(f"size: expected a patch side of 8..4096 device pixels, got {size!r}")
    return int(size)


def pixel_thresholds(dpi, lpi, angle, spot="round", *, size=None) -> np.ndarray:
    """The smallest float32 coverage that inks each device pixel of a flat ``size x size`` patch
    screened by :func:`halftone.am_screen` at the global origin (as the pipeline screens it).

    A pixel inks exactly where ``coverage > T``, with ``T`` its threshold rounded down to float32
    (:func:`halftone.screens.screen_thresholds`), so the smallest float32 coverage that inks it is
    the next float32 above ``T``: exact for float32 input (checked against screening in the tests).
    ``size`` default: at least 48 cells and 384 pixels, at most 1024.
    """
    from ..screens import screen_thresholds

    size = _patch_size(dpi, lpi, size)
    t = screen_thresholds((size, size), dpi, lpi, angle, spot, dtype=np.float32)
    return np.nextafter(t, np.float32(np.inf))


@functools.lru_cache(maxsize=16)
def _patch_thresholds(dpi, lpi, angle, spot, size):
    t = pixel_thresholds(dpi, lpi, angle, spot, size=size)
    t.setflags(write=False)
    return t


def patch_thresholds(dpi, lpi, angle, spot="round", size=None) -> np.ndarray:
    """:func:`pixel_thresholds`, memoised and read-only: the tone curves and the overlap measurement
    (:func:`halftone.press.overlap.screen_overlap`) share one patch per plate."""
    return _patch_thresholds(float(dpi), float(lpi), float(angle), spot, _patch_size(dpi, lpi, size))


def tone_response(dpi, lpi, angle, spot="round", levels=None, *, size=None) -> np.ndarray:
    """Mean inked fraction of flat patches screened with :func:`halftone.am_screen` (global origin),
    measured by screening each level (the direct reference for :class:`ToneCurve`).

    ``levels``: requested coverages (default 0, 1/256, .., 1). Returns float64 like ``levels``.
    """
    from ..screens import am_screen

    levels = np.linspace(0.0, 1.0, 257) if levels is None else np.asarray(levels, np.float64)
    size = _patch_size(dpi, lpi, size)
    out = np.empty(len(levels))
    for i, v in enumerate(levels):
        plate = am_screen(np.full((size, size), v, np.float32), dpi, lpi, angle, spot)
        out[i] = np.logical_not(plate).mean(dtype=np.float64)  # am_screen: True = paper
    return out


@functools.lru_cache(maxsize=32)
def _curves(dpi, lpi, angles, spots, steps):
    requested = tuple(float(v) for v in np.linspace(0.0, 1.0, steps))
    out = []
    for i in range(4):
        t = np.sort(patch_thresholds(dpi, lpi, angles[i], spots[i]).ravel()).astype(np.float64)
        uniq, first = np.unique(t, return_index=True)
        ends = np.concatenate([first[1:], [t.size]])
        levels = ends / t.size  # coverage printed from each distinct threshold up
        uniq.setflags(write=False)
        levels.setflags(write=False)
        out.append(ToneCurve("CMYK"[i], angles[i], uniq, levels, requested))
    return tuple(out)


def tone_curves(dpi, lpi, angles=(15.0, 75.0, 0.0, 45.0), spot="round", steps: int = 257):
    """Measured tone responses and corrections of the four plates (cached per parameters): a tuple
    of :class:`ToneCurve`; ``steps`` reporting levels (0..1) for ``requested`` / ``measured``."""
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 2 <= steps <= 4097:
        raise ValueError(f"steps: expected an integer in [2, 4097], got {steps!r}")
    angles, spots = plate_angles_spots(angles, spot)
    return _curves(float(dpi), float(lpi), angles, spots, int(steps))


def plate_angles_spots(angles, spot) -> tuple[tuple, tuple]:
    """``(angles, spots)`` as 4-tuples (C, M, Y, K): a ``ValueError`` naming the problem otherwise."""
    angles = tuple(float(a) for a in angles)
    if len(angles) != 4:
        raise ValueError(f"angles: expected 4 angles (C, M, Y, K), got {angles!r}")
    spots = (spot,) * 4 if isinstance(spot, str) else tuple(spot)
    if len(spots) != 4:
        raise ValueError(f"spot: expected a name or 4 names (C, M, Y, K), got {spot!r}")
    return angles, spots


#: Buckets per unit of coverage of :func:`_interp_planes`' knot index (each bucket holds the knots
#: that can bracket a value in it, so a lookup searches one or two knots, not all of them).
_BUCKETS = 4096


@njit(cache=True, nogil=True)
def _interp_one(x, xp, fp, sl, m, seg, k):  # pragma: no cover - compiled
    """np.interp of ``x`` on plate ``k``'s knots (same formula, same exact-knot rule).
    ``seg[k, g]``: the last knot of plate k at or below ``g / G`` (-1 if none), so that a value in
    bucket ``g`` lies between knots ``seg[k, g]`` and ``seg[k, g + 1] + 1``: the binary search
    starts from that bracket and finds the same knot as over the whole plate. ``sl``: the segments'
    slopes, divided as np.interp divides them."""
    if not x >= xp[k, 0]:
        return fp[k, 0] if x == x else x
    if x >= xp[k, m - 1]:
        return fp[k, m - 1]
    G = seg.shape[1] - 1
    g = int(x * G)
    if g < 0:
        g = 0
    elif g > G - 1:
        g = G - 1
    lo = seg[k, g]
    if lo < 0:
        lo = 0
    hi = seg[k, g + 1] + 1
    if hi > m - 1:
        hi = m - 1
    if not (xp[k, lo] <= x and x < xp[k, hi]):  # outside the bracket (cannot happen): search all
        lo, hi = 0, m - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[k, mid] <= x:
            lo = mid
        else:
            hi = mid
    if x == xp[k, lo]:
        return fp[k, lo]
    return sl[k, lo] * (x - xp[k, lo]) + fp[k, lo]


@njit(cache=True, nogil=True)
def _interp_planes(arr, out, xp, fp, sl, n, seg, i0, i1):  # pragma: no cover - compiled
    """np.interp per plate (:func:`_interp_one`), planes interleaved, rows ``i0 .. i1 - 1``."""
    for r in range(i0, i1):
        for k in range(4):
            out[r, k] = _interp_one(np.float64(arr[r, k]), xp, fp, sl, n[k], seg, k)


def curve_tables(curves):
    """The knots of four :class:`ToneCurve` corrections as arrays for the compiled lookups:
    ``(xp, fp, sl, n, seg)`` (knot levels, corrected coverages, segment slopes, knots per plate,
    bucket index)."""
    knots = [curves[i]._knots for i in range(4)]
    m = max(len(c) for c, _ in knots)
    xp = np.full((4, m), np.inf)
    fp = np.zeros((4, m))
    n = np.zeros(4, np.int64)
    for i, (centres, lv) in enumerate(knots):
        n[i] = len(lv)
        xp[i, :len(lv)] = lv
        fp[i, :len(lv)] = centres
    grid = np.arange(_BUCKETS + 1) / _BUCKETS
    seg = np.stack([np.searchsorted(xp[i, :n[i]], grid, side="right") - 1 for i in range(4)]).astype(np.int64)
    sl = np.zeros((4, m))
    for i in range(4):
        k = n[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            sl[i, :k - 1] = (fp[i, 1:k] - fp[i, :k - 1]) / (xp[i, 1:k] - xp[i, :k - 1])
    return xp, fp, sl, n, seg


def linearize(cmyk, curves) -> np.ndarray:
    """Apply the four plates' corrections to contone ``cmyk`` (..., 4) before screening (each plate
    as :meth:`ToneCurve.correct` computes it, in one parallel pass)."""
    arr = np.asarray(cmyk)
    dtype = arr.dtype if arr.dtype.kind == "f" else np.float64
    if arr.shape[-1:] != (4,):
        raise ValueError(f"linearize: expected (..., 4) coverages, got shape {arr.shape}")
    xp, fp, sl, n, seg = curve_tables(curves)
    flat = np.ascontiguousarray(arr.reshape(-1, 4))
    out = np.empty(flat.shape, dtype=dtype)
    run_kernel(_interp_planes, flat, out, xp, fp, sl, n, seg)
    return out.reshape(arr.shape)
