"""Amplitude-modulated (AM) halftone screens for CMYK plates: rotated, rank-linearised spot functions.

Conventions
-----------
* The input is INK COVERAGE, unlike the rest of :mod:`halftone` (which takes light intensities): the
  input ``coverage`` is 0 = no ink .. 1 = solid ink (as from :func:`colorproc.rgb_to_cmyk`). The
  output is the package's bi-level result: ``bool`` with ``True`` = paper (white, no ink), ``False``
  = ink (a dot), the light image of the printed plate; its inked fraction is ``(~plate).mean()``, and
  ``write_image(plate)`` writes it as a 1-bit file as it is (ink black).
* Geometry: the device pixel in row ``y``, column ``x`` of the array has its centre at the GLOBAL
  position ``X = x + origin[1] + 1/2``, ``Y = y + origin[0] + 1/2`` (device pixels, ``Y`` down the
  page). With the cell period ``p = dpi / lpi`` device pixels and the screen angle ``a`` (degrees,
  counter-clockwise as seen on the page, i.e. with ``Y`` pointing down)::

      s = (X cos a - Y sin a) / p        t = (X sin a + Y cos a) / p
      u = 2 (s - floor s) - 1            v = 2 (t - floor t) - 1          (u, v) in [-1, 1)^2

  so the screen's rows of dots run at angle ``a`` and repeat every ``p`` pixels along both cell axes
  (ruling ``lpi / dpi`` cycles per pixel). Every pixel is computed from its global position alone,
  hence a tile screened with ``origin=(y0, x0)`` gives exactly the bits of that region of the whole
  image.
* Spot functions ``S(u, v)`` (a larger value is inked at a lower coverage; only their order matters):

  ``round``
      ``S = 1 - (u^2 + v^2) / 2``: round dots that merge at the cell corners past 78.5 %.
  ``euclidean``
      ``S = 1 - (u^2 + v^2)`` where ``|u| + |v| <= 1``, else ``S = (1 - |u|)^2 + (1 - |v|)^2 - 1``:
      the classic Euclidean dot, round below 50 %, a square (a checkerboard) at 50 % and round white
      holes above.
  ``elliptical``
      ``S = 1 - (u^2 + (v / 0.7)^2) / (1 + 1 / 0.7^2)``: elliptical dots with axis ratio 0.7, long
      axis along the screen direction ``u``, that join first along ``u`` (chains).
  ``line``
      ``S = 1 - |v|``: lines along the screen direction that thicken with coverage.
  ``diamond``
      ``S = 1 - (|u| + |v|) / 2``: square dots turned 45 degrees to the screen.

* Tone linearisation by ranking: the spot function is sampled at the centres of a ``64 x 64`` grid of
  sub-cells, ``u_i = -1 + (2 i + 1) / 64``; the sub-cells are sorted by descending ``S`` (ties, from
  the symmetries of the spot, broken by a 64 x 64 Bayer order so that they fill evenly) and sub-cell
  of rank ``r`` gets the threshold ``T = (r + 1/2) / 64^2``. A pixel is inked where
  ``coverage > T(u, v)`` (``T`` looked up at the sub-cell holding ``(u, v)``). The inked AREA of a
  cell is therefore the coverage within ``1 / (2 * 64^2)``, whatever the spot shape; the inked
  fraction of device pixels of a flat patch adds the sampling of the cell by its ``p^2`` pixels: at
  most about ``1 / p^2`` per cell, and it averages out over many cells when the screen is rotated
  (measured in the tests). Without ranking (thresholding the raw spot value, e.g. inking where
  ``(S + 1) / 2 > 1 - coverage`` for the Euclidean dot) the tone is far from linear: 25 % coverage
  inks about 39 % of the page (see the tests). The table depends on the spot shape only; angle and
  period enter through the lookup.
* Unrotated screens (0/90/180/270 degrees) with a rational period ``p = n / k`` (``k <= 8``,
  ``n <= 256``, e.g. 8, 7.5, 60/7) sample the cell at the same ``n`` phases per axis in every
  supercell of ``n x n`` pixels; there the table has ``n x n`` entries placed on those phases, so the
  device pixels themselves are ranked and a flat patch of whole supercells is exact to
  ``1 / (2 n**2)`` (with the 64 x 64 table a symmetric dot on such a lattice grows by 4-8 pixels at a
  time: tone errors up to ``4 / p**2`` were measured).

The per-pixel work (rotation, lookup, compare) is one numba pass over the plate, the table position
held as a 64-bit fixed-point fraction of a cell (:func:`_fixed_geometry`) so that a step along a row
is one exact wrapping integer addition and no floor or modulo is paid per pixel; a 2048 x 2048 plate
takes a few milliseconds.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from colorproc import ImageValueError
from colorproc.checks import as_float_image
from colorproc.jit import njit

from ._validate import unknown_name
from .matrices import bayer_matrix

__all__ = ["SPOT_SHAPES", "DEFAULT_ANGLES", "TABLE_SIZE", "am_screen", "screen_cmyk", "spot_function",
           "spot_thresholds", "screen_thresholds", "CachedScreen"]

#: Default screen angles in degrees for the C, M, Y, K plates.
DEFAULT_ANGLES = (15.0, 75.0, 0.0, 45.0)

#: Sub-cells per cell side of the rank-linearised threshold table.
TABLE_SIZE = 64

_ELLIPSE_RATIO = 0.7


def _round(u, v):
    return 1.0 - (u * u + v * v) / 2.0


def _euclidean(u, v):
    au, av = np.abs(u), np.abs(v)
    inner = 1.0 - (u * u + v * v)
    outer = (1.0 - au) ** 2 + (1.0 - av) ** 2 - 1.0
    return np.where(au + av <= 1.0, inner, outer)


def _elliptical(u, v):
    r = _ELLIPSE_RATIO
    return 1.0 - (u * u + (v / r) ** 2) / (1.0 + 1.0 / (r * r))


def _line(u, v):
    return 1.0 - np.abs(v)


def _diamond(u, v):
    return 1.0 - (np.abs(u) + np.abs(v)) / 2.0


#: Spot functions ``S(u, v)`` by name (``u, v`` in [-1, 1); larger = inked at lower coverage).
SPOT_SHAPES = {
    "round": _round,
    "euclidean": _euclidean,
    "elliptical": _elliptical,
    "line": _line,
    "diamond": _diamond,
}


def _spot_name(spot) -> str:
    key = str(spot).strip().lower()
    if key not in SPOT_SHAPES:
        raise unknown_name("spot shape", spot, list(SPOT_SHAPES))
    return key


def spot_function(spot: str, u, v) -> np.ndarray:
    """The raw (unranked) spot function ``S(u, v)`` of ``spot`` (see the module notes)."""
    return np.asarray(SPOT_SHAPES[_spot_name(spot)](np.asarray(u, float), np.asarray(v, float)))


@functools.lru_cache(maxsize=32)
def _table(spot: str, n: int, edges: bool = False) -> np.ndarray:
    # sample S at the sub-cell centres (or, for ``edges``, at their left/top edges: see _table_size)
    c = -1.0 + (2.0 * np.arange(n) + (0.0 if edges else 1.0)) / n
    u, v = np.meshgrid(c, c)  # table[j, i] at u = c[i], v = c[j]
    s = SPOT_SHAPES[spot](u, v)
    tie = bayer_matrix(1 << (n - 1).bit_length())[:n, :n].astype(np.float64)
    order = np.lexsort((tie.ravel(), -s.ravel()))  # descending S, ties by Bayer order
    rank = np.empty(n * n, dtype=np.int64)
    rank[order] = np.arange(n * n)
    t = ((rank + 0.5) / (n * n)).reshape(n, n)
    t.flags.writeable = False
    return t


def spot_thresholds(spot: str = "round", n: int = TABLE_SIZE) -> np.ndarray:
    """The rank-linearised threshold table of ``spot``: ``(n, n)``, entry ``[j, i]`` for the sub-cell
    at ``u = -1 + (2 i + 1) / n``, ``v = -1 + (2 j + 1) / n``; values ``(rank + 1/2) / n**2``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2 or n & (n - 1):
        raise ValueError(f"spot_thresholds: n must be a power of two >= 2, got {n!r}")
    return _table(_spot_name(spot), int(n))


_MASK = (1 << 64) - 1


def _fixed_geometry(p, angle, n, edges):
    """The screen's integer geometry for the table lookup: ``(A, B, SH, n)``, the first three uint64.

    A device pixel with centre ``X = x + 1/2``, ``Y = y + 1/2`` (global) has screen coordinates
    ``s = (X cos a - Y sin a) / p`` and ``t = (X sin a + Y cos a) / p`` (in cells); its table cell is
    ``i = floor(n frac(s) + shift)`` (wrapped to ``n``), likewise ``j`` from ``t``. Here the fraction
    of a cell is held in 64-bit fixed point, in units of ``2**-64`` cell, where wrapping unsigned
    arithmetic *is* the ``frac``: with ``A = cos(a) / (2p) * 2**64`` and ``B = sin(a) / (2p) * 2**64``
    (rounded, two's complement)::

        S = (2x + 1) A - (2y + 1) B + SH   (mod 2**64),   T = (2x + 1) B + (2y + 1) A + SH,
        SH = shift / n * 2**64,            i = ((S >> 32) n) >> 32,   j = ((T >> 32) n) >> 32.

    All integer, so a pixel's cell is the same whether it is reached directly or by stepping along
    the row (``S += 2A``), at any distance from the origin, and a tile gives the bits of the whole
    page exactly. The rounding of ``A`` and ``B`` moves a pixel by at most ``|2x + 1| 2**-65`` cell
    (1e-12 cell ten million pixels out); keeping 32 bits of the fraction before scaling by ``n``
    moves a cell boundary by under ``n 2**-32`` of a sub-cell. Rational supercells place every pixel
    half a sub-cell from a boundary, so they are unaffected."""
    a = math.radians(float(angle))
    A = int(round(math.cos(a) / (2.0 * p) * 2.0 ** 64)) & _MASK
    B = int(round(math.sin(a) / (2.0 * p) * 2.0 ** 64)) & _MASK
    SH = int(round((0.5 if edges else 0.0) / n * 2.0 ** 64)) & _MASK
    return np.uint64(A), np.uint64(B), np.uint64(SH), np.uint64(n)


def _u64(v: int) -> np.uint64:
    """A Python int as uint64, two's complement (negative origins)."""
    return np.uint64(int(v) & _MASK)


@njit(cache=True, nogil=True, inline="always")
def _row_start(x2, y2, A, B, SH):  # pragma: no cover - compiled
    """``(S, T, 2A, 2B)`` (uint64) for the pixel with ``2x+1 = x2``, ``2y+1 = y2`` (uint64)."""
    return x2 * A - y2 * B + SH, x2 * B + y2 * A + SH, A + A, B + B


@njit(cache=True, nogil=True, inline="always")
def _cell(u, n):  # pragma: no cover - compiled
    """The sub-cell index ``floor(n frac)`` of a 64-bit cell fraction ``u``."""
    return ((u >> np.uint64(32)) * n) >> np.uint64(32)


@njit(cache=True, nogil=True)
def _screen_kernel(cov, table, A, B, SH, n, oy2, ox2, out):  # pragma: no cover - compiled
    H, W = cov.shape
    for y in range(H):
        us, ut, ds, dt = _row_start(ox2, oy2 + np.uint64(2 * y), A, B, SH)
        for x in range(W):
            out[y, x] = cov[y, x] > table[_cell(ut, n), _cell(us, n)]
            us += ds
            ut += dt


def _check_geometry(dpi, lpi, who):
    for name, val in (("dpi", dpi), ("lpi", lpi)):
        if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)) \
                or not math.isfinite(val) or val <= 0:
            raise ValueError(f"{who}: {name} must be a positive finite number, got {val!r}")
    if lpi >= dpi:
        raise ValueError(f"{who}: lpi ({lpi}) must be below dpi ({dpi}): a cell needs more than one "
                         "device pixel")
    return float(dpi) / float(lpi)


def _check_origin(origin, who):
    try:
        oy, ox = origin
    except (TypeError, ValueError):
        raise ValueError(f"{who}: origin must be a pair (y0, x0) of integers, got {origin!r}") from None
    for val in (oy, ox):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
            raise ValueError(f"{who}: origin must be a pair (y0, x0) of integers, got {origin!r}")
    return int(oy), int(ox)


def _check_coverage(arr, name):
    if arr.size == 0:
        return
    lo, hi = float(np.min(arr)), float(np.max(arr))
    if not (lo >= 0.0 and hi <= 1.0):  # NaN fails both comparisons
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        out = int(np.count_nonzero((arr < 0) | (arr > 1)))
        raise ImageValueError(
            f"{name}: ink coverage must be finite and in [0, 1] (0 = no ink, 1 = solid); "
            f"{bad} values are NaN or infinite and {out} outside [0, 1] (shape {arr.shape})"
        )


def _table_layout(p, angle):
    """``(n, edges)`` of the threshold table for period ``p`` at ``angle``.

    Rotated screens (and unrotated ones with an irrational-looking period): ``TABLE_SIZE`` sub-cells
    sampled at their centres. Unrotated screens (angle a multiple of 90 degrees) whose period is a
    fraction ``p = n / k`` with ``k <= 8`` and ``n <= 256``: a supercell of ``n x n`` device pixels
    holds ``k x k`` cells and its pixels sample the cell at exactly ``n`` phases per axis,
    ``k (x + 1/2) mod n`` (in ``1/n`` of a cell), so the table has ``n`` sub-cells per side placed on
    those phases (centres for odd ``k``, edges for even ``k``) and ranks the device pixels themselves:
    a flat patch over whole supercells is then exact to ``1 / (2 n**2)``.
    """
    if float(angle) % 90.0 == 0.0:
        for k in range(1, 9):
            n = round(p * k)
            if abs(p * k - n) < 1e-9 and n <= 256:
                return int(n), k % 2 == 0
    return TABLE_SIZE, False


@njit(cache=True, nogil=True)
def _threshold_kernel(table, A, B, SH, n, oy2, ox2, out):  # pragma: no cover - compiled
    H, W = out.shape
    for y in range(H):
        us, ut, ds, dt = _row_start(ox2, oy2 + np.uint64(2 * y), A, B, SH)
        for x in range(W):
            out[y, x] = table[_cell(ut, n), _cell(us, n)]
            us += ds
            ut += dt


def screen_thresholds(shape, dpi, lpi, angle=45.0, spot="round", *, origin=(0, 0), dtype=np.float32) -> np.ndarray:
    """The threshold of every device pixel of an AM screen, ``(H, W)`` of ``dtype``, such that
    ``am_screen(c, ...) == (c > screen_thresholds(...))`` bit for bit for any coverage ``c`` of that
    shape and dtype. float64 holds the table's values ``(rank + 1/2) / n^2`` as they are; float32
    holds each rounded *down* to float32 (exact for the 64 x 64 tables; for a supercell table whose
    values float32 cannot hold, ``x > round_down(T)`` and ``x > T`` agree for every float32 ``x``).
    Screening many plates of one geometry then costs one comparison per pixel: :class:`CachedScreen`."""
    p = _check_geometry(dpi, lpi, "screen_thresholds")
    name = _spot_name(spot)
    angle = _check_angle(angle, "screen_thresholds")
    origin = _check_origin(origin, "screen_thresholds")
    try:
        H, W = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"screen_thresholds: shape must be (H, W), got {shape!r}") from None
    if H < 0 or W < 0:
        raise ValueError(f"screen_thresholds: shape must be non-negative, got {shape!r}")
    n, edges = _table_layout(p, angle)
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"screen_thresholds: dtype must be float32 or float64, got {dtype}")
    table = _table(name, n, edges)
    if dtype == np.float32:
        t32 = table.astype(np.float32)
        up = t32.astype(np.float64) > table
        t32[up] = np.nextafter(t32[up], np.float32(-np.inf))
        table = t32
    out = np.empty((H, W), dtype=dtype)
    _threshold_kernel(np.ascontiguousarray(table), *_fixed_geometry(p, angle, n, edges),
                      _u64(2 * origin[0] + 1), _u64(2 * origin[1] + 1), out)
    return out


@njit(cache=True, nogil=True)
def _compare_kernel(cov, t, out):  # pragma: no cover - compiled
    """out = cov <= t (True = paper: no ink where the coverage does not pass the threshold), and the
    number of coverages that are NaN or outside [0, 1] (one pass, branch-free so that it vectorises)."""
    c1 = cov.ravel()
    t1 = t.ravel()
    o1 = out.ravel()
    k = 0
    for i in range(c1.shape[0]):
        c = c1[i]
        k += (c < 0.0) | (c > 1.0) | (c != c)
        o1[i] = c <= t1[i]
    return k


class CachedScreen:
    """One AM screen geometry (``dpi``, ``lpi``, ``angle``, ``spot``) whose thresholds are computed
    once per (shape, origin) and kept (the last ``keep``), so that screening is a single comparison
    per pixel: ``CachedScreen(1200, 150, 15)(coverage)`` equals ``am_screen(coverage, 1200, 150, 15)``."""

    def __init__(self, dpi, lpi, angle=45.0, spot="round", keep: int = 2):
        _check_geometry(dpi, lpi, "CachedScreen")
        self.dpi, self.lpi = float(dpi), float(lpi)
        self.angle = _check_angle(angle, "CachedScreen")
        self.spot = _spot_name(spot)
        self.keep = max(1, int(keep))
        self._cache: dict = {}

    def thresholds(self, shape, origin=(0, 0), dtype=np.float32) -> np.ndarray:
        key = (tuple(int(v) for v in shape), _check_origin(origin, "CachedScreen"), np.dtype(dtype).str)
        t = self._cache.pop(key, None)
        if t is None:
            t = screen_thresholds(key[0], self.dpi, self.lpi, self.angle, self.spot, origin=key[1], dtype=dtype)
            t.flags.writeable = False
        self._cache[key] = t
        while len(self._cache) > self.keep:
            self._cache.pop(next(iter(self._cache)))
        return t

    def __call__(self, coverage, *, origin=(0, 0), out=None) -> np.ndarray:
        cov = as_float_image(coverage, "coverage", ndim=(2,))
        t = self.thresholds(cov.shape, origin, np.float32 if cov.dtype == np.float32 else np.float64)
        if out is None:
            out = np.empty(cov.shape, dtype=np.bool_)
        elif out.shape != cov.shape or out.dtype != np.bool_ or not out.flags.c_contiguous:
            raise ValueError(f"CachedScreen: out must be a C-contiguous bool array of shape {cov.shape}")
        if cov.size and _compare_kernel(np.ascontiguousarray(cov), t, out):
            _check_coverage(cov, "coverage")  # raises with the counts
        return out


def _screen_plate(cov, p, angle, spot, origin, out):
    n, edges = _table_layout(p, angle)
    _screen_kernel(cov, _table(spot, n, edges), *_fixed_geometry(p, angle, n, edges),
                   _u64(2 * origin[0] + 1), _u64(2 * origin[1] + 1), out)


def _check_angle(angle, who):
    if isinstance(angle, bool) or not isinstance(angle, (int, float, np.integer, np.floating)) \
            or not math.isfinite(angle):
        raise ValueError(f"{who}: screen angle must be a finite number of degrees, got {angle!r}")
    return float(angle)


def am_screen(coverage, dpi, lpi, angle=45.0, spot="round", *, origin=(0, 0)) -> np.ndarray:
    """Screen one plate of ink coverage with a rotated, rank-linearised AM screen.

    Parameters
    ----------
    coverage : array_like
        ``(H, W)`` ink coverage, 0 = no ink .. 1 = solid (integer input is scaled from its full range).
        NaN or values outside [0, 1] raise :class:`colorproc.ImageValueError`.
    dpi, lpi : float
        Device resolution and screen ruling; the cell period is ``p = dpi / lpi`` device pixels
        (``0 < lpi < dpi``, else :class:`ValueError`).
    angle : float
        Screen angle in degrees, counter-clockwise on the page.
    spot : str
        One of :data:`SPOT_SHAPES` (``round``, ``euclidean``, ``elliptical``, ``line``, ``diamond``).
    origin : (int, int)
        Global position ``(y0, x0)`` of the array's first pixel (for screening tiles of a larger image).

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` bool, ``True`` = paper, ``False`` = ink (the package's one polarity).

    Examples
    --------
    >>> import numpy as np
    >>> plate = am_screen(np.full((64, 64), 0.25), dpi=1200, lpi=150, angle=0)
    >>> float((~plate).mean())  # the inked fraction
    0.25
    """
    p = _check_geometry(dpi, lpi, "am_screen")
    name = _spot_name(spot)
    angle = _check_angle(angle, "am_screen")
    origin = _check_origin(origin, "am_screen")
    cov = as_float_image(coverage, "coverage", ndim=(2,))
    _check_coverage(cov, "coverage")
    out = np.empty(cov.shape, dtype=np.bool_)
    _screen_plate(cov, p, angle, name, origin, out)
    return np.logical_not(out, out=out)


def screen_cmyk(cmyk, dpi, lpi, angles=DEFAULT_ANGLES, spot="round", *, origin=(0, 0),
                ink: bool = False) -> np.ndarray:
    """Screen the four plates of a CMYK coverage image with AM screens at their own angles.

    Parameters
    ----------
    cmyk : array_like
        ``(H, W, 4)`` ink coverages C, M, Y, K in [0, 1] (0 = no ink), e.g. from
        :func:`colorproc.rgb_to_cmyk`. NaN or values outside [0, 1] raise
        :class:`colorproc.ImageValueError`.
    dpi, lpi : float
        Device resolution and screen ruling (``0 < lpi < dpi``).
    angles : sequence of 4 floats
        Screen angles in degrees for C, M, Y, K; default 15, 75, 0, 45.
    spot : str or sequence of 4 str
        Spot shape for every plate, or one per plate (see :data:`SPOT_SHAPES`).
    origin : (int, int)
        Global position ``(y0, x0)`` of the first pixel: a tile gives the bits of the whole image.
    ink : bool
        Give the ink bits (``True`` = ink) instead of the light image of the plates.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 4)`` bool plates, ``True`` = paper, ``False`` = ink (the package's one polarity);
        with ``ink=True`` the complement: the bits plate files store, without a pass to invert them.
    """
    p = _check_geometry(dpi, lpi, "screen_cmyk")
    arr = as_float_image(cmyk, "cmyk", ndim=(3,))
    if arr.shape[2] != 4:
        raise ValueError(f"screen_cmyk: cmyk must be (H, W, 4) (C, M, Y, K), got shape {arr.shape}")
    try:
        angles = [_check_angle(a, "screen_cmyk") for a in angles]
    except TypeError:
        raise ValueError(f"screen_cmyk: angles must be 4 numbers (C, M, Y, K), got {angles!r}") from None
    if len(angles) != 4:
        raise ValueError(f"screen_cmyk: angles must be 4 numbers (C, M, Y, K), got {angles!r}")
    spots = [spot] * 4 if isinstance(spot, str) else list(spot)
    if len(spots) != 4:
        raise ValueError(f"screen_cmyk: spot must be a name or 4 names (C, M, Y, K), got {spot!r}")
    spots = [_spot_name(s) for s in spots]
    origin = _check_origin(origin, "screen_cmyk")
    _check_coverage(arr, "cmyk")
    H, W = arr.shape[:2]
    out = np.empty((H, W, 4), dtype=np.bool_)
    plate = np.empty((H, W), dtype=np.bool_)
    for k in range(4):
        cov = np.ascontiguousarray(arr[:, :, k])
        _screen_plate(cov, p, angles[k], spots[k], origin, plate)
        if ink:
            out[:, :, k] = plate
        else:
            np.logical_not(plate, out=out[:, :, k])
    return out
