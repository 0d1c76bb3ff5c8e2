"""Threshold (dither) matrices: Bayer's dispersed dots, clustered dots and the named maps.

A *threshold matrix* here is an integer array ``D`` of ranks ``0 .. K-1`` (each rank may occur more
than once, as in the angled screens, whose tile holds two identical dots). Intensities are LIGHT
(0 = black, 1 = white) and the rule is the syllabus': with the intensity scaled to ``0 .. K`` (``K``
= ``D.max() + 1``, which is ``n**2`` for an ``n x n`` Bayer matrix), the pixel at ``(x, y)`` is turned
*on* (white, no ink) where ``D(x mod n, y mod n)`` is *below* the scaled intensity. Level ``k`` of
``K + 1`` therefore lights exactly the pixels of rank ``< k``, and each level's pattern contains the
previous one. :func:`thresholds` turns ranks into the thresholds in [0, 1] that :mod:`.ordered`
compares against.

Growth orders used to *generate* the tables (none is copied from another program):

* Bayer matrices follow the syllabus' recurrence
  ``D_n = [[4 D_{n/2} + D_2(1,1) U, 4 D_{n/2} + D_2(1,2) U], [4 D_{n/2} + D_2(2,1) U, 4 D_{n/2} +
  D_2(2,2) U]]`` (``U`` all ones) from ``D_1 = [[0]]`` or from the syllabus' ``D_3``.
* Clustered dots (:func:`clustered_matrix`, ``cNxNw``): ranks ascend with the distance of the pixel
  centre from the cell centre, so the white dot grows from the centre; equal distances are ordered by
  angle ``atan2(dy, dx)`` from the +x axis (columns to the right), anticlockwise in image coordinates
  (row index down), starting at -pi; the syllabus' 3 x 3 table is returned as printed for ``n = 3``.
* ``cNxNb``: the same circle, but the *black* dot grows from the centre (the centre has the highest
  rank: it is the first pixel to go black as the intensity falls).
* ``hNxNo`` / ``hNxNa``: the Euclidean spot function of PostScript screens, ``1 - (x^2 + y^2)`` where
  ``|x| + |y| <= 1`` else ``(|x| - 1)^2 + (|y| - 1)^2 - 1`` with ``(x, y)`` in [-1, 1] across one dot
  cell; the pixel with the highest spot value goes black first (a round black dot in the highlights,
  a checkerboard at 50 %, a round white dot in the shadows). ``o`` cells are square to the pixel grid
  (one dot per ``N x N`` tile, ``N**2 + 1`` levels); ``a`` cells are at 45 degrees (two dots per tile,
  one at the tile corner and one at its centre, grown together: ``N**2 / 2 + 1`` levels). Ties: by
  angle, then by position.

The names are those users know from ImageMagick's ``thresholds.xml`` (``o8x8``, ``h6x6a``,
``c7x7w``...); the tables are generated from the definitions above, so they show the same kind of dot
and the same number of levels but need not equal ImageMagick's numbers entry for entry. ``o3x3`` is
the syllabus' ``D_3``.
"""

from __future__ import annotations

import math
import re

import numpy as np

from colorproc.checks import choice_error

__all__ = [
    "SYLLABUS_D2",
    "SYLLABUS_D3",
    "BAYER_D2",
    "SYLLABUS_CLUSTERED_3",
    "THRESHOLD_MAPS",
    "bayer_matrix",
    "clustered_matrix",
    "threshold_map",
    "thresholds",
    "is_threshold_map_name",
    "map_levels",
]

#: The syllabus' 2 x 2 dither matrix (four intensity levels plus black).
SYLLABUS_D2 = np.array([[3, 1], [0, 2]], dtype=np.int64)
#: The syllabus' 3 x 3 dither matrix (nine levels plus black).
SYLLABUS_D3 = np.array([[7, 2, 6], [4, 0, 1], [3, 8, 5]], dtype=np.int64)
#: The classic orientation of Bayer's 2 x 2 matrix.
BAYER_D2 = np.array([[0, 2], [3, 1]], dtype=np.int64)
#: The syllabus' 3 x 3 clustered-dot matrix (ten levels, grown from the centre).
SYLLABUS_CLUSTERED_3 = np.array([[6, 8, 4], [1, 0, 3], [5, 2, 7]], dtype=np.int64)

for _m in (SYLLABUS_D2, SYLLABUS_D3, BAYER_D2, SYLLABUS_CLUSTERED_3):
    _m.flags.writeable = False

_BASES = ("bayer", "d2", "d3")


def _recur(d: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """One step of the syllabus' recurrence: an ``m x m`` matrix to ``2m x 2m``."""
    q = 4 * d
    return np.block([[q + d2[0, 0], q + d2[0, 1]], [q + d2[1, 0], q + d2[1, 1]]])


#: The largest order :func:`bayer_matrix` makes (16.7 M entries).
MAX_ORDER = 4096


def bayer_matrix(n: int, base: str = "bayer") -> np.ndarray:
    """Dispersed-dot (Bayer) dither matrix of order ``n`` by the syllabus' recurrence.

    ``D_n = [[4 D_{n/2} + D_2(1,1) U, 4 D_{n/2} + D_2(1,2) U], [4 D_{n/2} + D_2(2,1) U,
    4 D_{n/2} + D_2(2,2) U]]`` with ``U`` the all-ones matrix of order ``n/2``.

    Parameters
    ----------
    n : int
        Order. A power of two (1, 2, 4, 8, ...) for ``base="bayer"`` and ``"d2"``; three times a power
        of two (3, 6, 12, ...) for ``base="d3"``.
    base : {"bayer", "d2", "d3"}
        ``"bayer"``: the classic orientation ``D_2 = [[0, 2], [3, 1]]``; ``"d2"``: the syllabus'
        ``D_2 = [[3, 1], [0, 2]]``; ``"d3"``: start from the syllabus' ``D_3 = [[7, 2, 6], [4, 0, 1],
        [3, 8, 5]]`` and double with the syllabus' ``D_2``.

    Returns
    -------
    numpy.ndarray
        ``(n, n)`` int64 array holding each of ``0 .. n**2 - 1`` once. Use with the rule "light the
        pixel where ``D < n**2 I``" (``I`` light intensity in [0, 1]).

    Examples
    --------
    >>> bayer_matrix(4)
    array([[ 0,  8,  2, 10],
           [12,  4, 14,  6],
           [ 3, 11,  1,  9],
           [15,  7, 13,  5]])
    >>> bayer_matrix(2, base="d2")
    array([[3, 1],
           [0, 2]])
    """
    if base not in _BASES:
        raise choice_error("bayer_matrix: base", base, _BASES)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"bayer_matrix: n must be a positive integer, got {n!r}")
    if n > MAX_ORDER:
        raise ValueError(f"bayer_matrix: n = {n} is over the limit of {MAX_ORDER} ({MAX_ORDER}**2 levels "
                         "are already far more than 16-bit input holds)")
    n = int(n)
    if base == "d3":
        if n % 3 or (n // 3) & (n // 3 - 1):
            raise ValueError(f"bayer_matrix: base 'd3' needs n = 3 * 2**k, got {n}")
        d, d2 = SYLLABUS_D3.copy(), SYLLABUS_D2
        size = 3
    else:
        if n & (n - 1):
            raise ValueError(
                f"bayer_matrix: n must be a power of two for base {base!r}, got {n} "
                "(use base='d3' for 3 * 2**k)"
            )
        d, d2 = np.zeros((1, 1), dtype=np.int64), (BAYER_D2 if base == "bayer" else SYLLABUS_D2)
        size = 1
    while size < n:
        d = _recur(d, d2)
        size *= 2
    return d


def _rank(keys: list[tuple]) -> np.ndarray:
    """Dense ranks (0 ..) of hashable, sortable keys, in sorted order."""
    uniq = sorted(set(keys))
    index = {k: i for i, k in enumerate(uniq)}
    return np.array([index[k] for k in keys], dtype=np.int64)


def _angle(dx: int, dy: int) -> float:
    return math.atan2(dy, dx)


def _distance_order(n: int, black: bool) -> np.ndarray:
    """Ranks by distance of each pixel centre from the cell centre (see the module docstring)."""
    keys = []
    for i in range(n):
        for j in range(n):
            dy, dx = 2 * i + 1 - n, 2 * j + 1 - n  # doubled offsets: integers, exact ties
            r2 = dx * dx + dy * dy
            keys.append((-r2 if black else r2, _angle(dx, dy), i, j))
    return _rank(keys).reshape(n, n)


#: The largest order :func:`clustered_matrix` makes: 65,536 levels (its ranking is a sort in Python).
MAX_CLUSTERED_ORDER = 256


def clustered_matrix(n: int = 3) -> np.ndarray:
    """Clustered-dot ordered-dither matrix of order ``n``, grown from the cell centre.

    ``n = 3`` gives the syllabus' table ``[[6, 8, 4], [1, 0, 3], [5, 2, 7]]`` (ten levels); other
    orders rank the pixels by the distance of their centre from the cell centre (ties by angle, see the
    module docstring), so that each level's pattern contains the previous one and the lit (white)
    pixels stay one cluster. The syllabus asks for 8 x 8 (64 levels) or 10 x 10 (100 levels) for high
    quality.

    Parameters
    ----------
    n : int
        Order, at least 1.

    Returns
    -------
    numpy.ndarray
        ``(n, n)`` int64 array holding each of ``0 .. n**2 - 1`` once; rank 0 at (or next to) the
        centre. The pixel is lit (light intensity 1, no ink) where the rank is below ``n**2 I``.

    Examples
    --------
    >>> clustered_matrix(3)
    array([[6, 8, 4],
           [1, 0, 3],
           [5, 2, 7]])
    >>> int(clustered_matrix(10)[4:6, 4:6].max())
    3
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"clustered_matrix: n must be a positive integer, got {n!r}")
    if n > MAX_CLUSTERED_ORDER:
        raise ValueError(f"clustered_matrix: n = {n} is over the limit of {MAX_CLUSTERED_ORDER} "
                         f"({MAX_CLUSTERED_ORDER}**2 = {MAX_CLUSTERED_ORDER ** 2:,} levels, 16 bits)")
    if n == 3:
        return SYLLABUS_CLUSTERED_3.copy()
    return _distance_order(int(n), black=False)


def _euclid_spot(x: int, y: int, s: int) -> int:
    """``s**2`` times the Euclidean spot function at ``(x/s, y/s)``, in exact integers."""
    x, y = abs(x), abs(y)
    if x + y <= s:
        return s * s - (x * x + y * y)
    return (x - s) ** 2 + (y - s) ** 2 - s * s


def _orthogonal_halftone(n: int) -> np.ndarray:
    keys = []
    for i in range(n):
        for j in range(n):
            dy, dx = 2 * i + 1 - n, 2 * j + 1 - n  # in units of 1/(2) pixel; the cell half-width is n
            keys.append((_euclid_spot(dx, dy, n), _angle(dx, dy), i, j))
    return _rank(keys).reshape(n, n)


def _angled_halftone(n: int) -> np.ndarray:
    """45-degree Euclidean dots: tile ``n x n`` (``n`` even) with dots at its corner and centre."""
    if n % 2:
        raise ValueError("angled halftone cells need an even size")
    h = n // 2
    keys = []
    for i in range(n):
        for j in range(n):
            # rotated lattice coordinates of the pixel centre, in units of 1/n: a = x + y, b = x - y
            # (x = j + 1/2, y = i + 1/2); dot centres at integer multiples of n in both
            a, b = i + j + 1, j - i
            ra, rb = (a + h) % n - h, (b + h) % n - h  # offset from the nearest dot, in [-h, h)
            # both dots of the tile give the same (ra, rb): they grow together
            keys.append((_euclid_spot(ra, rb, h), _angle(ra, rb), ra, rb))
    return _rank(keys).reshape(n, n)


def _maps() -> dict[str, tuple]:
    m: dict[str, tuple] = {
        "o2x2": (lambda: bayer_matrix(2), "ordered 2x2 (Bayer, dispersed)"),
        "o3x3": (lambda: SYLLABUS_D3.copy(), "ordered 3x3 (the syllabus' D_3, dispersed)"),
        "o4x4": (lambda: bayer_matrix(4), "ordered 4x4 (Bayer, dispersed)"),
        "o8x8": (lambda: bayer_matrix(8), "ordered 8x8 (Bayer, dispersed)"),
    }
    for s in (4, 6, 8):
        m[f"h{s}x{s}a"] = (lambda s=s: _angled_halftone(s), f"halftone {s}x{s}, 45-degree Euclidean dots")
    for s in (4, 6, 8, 16):
        m[f"h{s}x{s}o"] = (lambda s=s: _orthogonal_halftone(s), f"halftone {s}x{s}, 0-degree Euclidean dot")
    for s in (5, 6, 7):
        m[f"c{s}x{s}b"] = (lambda s=s: _distance_order(s, True), f"circle {s}x{s}, black dot")
        m[f"c{s}x{s}w"] = (lambda s=s: _distance_order(s, False), f"circle {s}x{s}, white dot")
    return m


_MAPS = _maps()
#: Named threshold maps: name -> one-line description.
THRESHOLD_MAPS: dict[str, str] = {k: v[1] for k, v in _MAPS.items()}
_PATTERNS = {
    "bayer<N>": (re.compile(r"bayer(\d+)$"), lambda n: bayer_matrix(n), "Bayer N x N, N a power of two"),
    "clustered<N>": (re.compile(r"clustered(\d+)$"), lambda n: clustered_matrix(n), "clustered dot N x N"),
}


def is_threshold_map_name(name) -> bool:
    """Whether ``name`` names a threshold map (:data:`THRESHOLD_MAPS`, ``bayer<N>``, ``clustered<N>``),
    whatever its order (:func:`threshold_map` checks that)."""
    key = str(name).strip().lower()
    return key in _MAPS or any(p.match(key) for p, _, _ in _PATTERNS.values())


def threshold_map(name: str) -> np.ndarray:
    """A threshold matrix by name.

    Parameters
    ----------
    name : str
        One of :data:`THRESHOLD_MAPS` (``o2x2``, ``o3x3``, ``o4x4``, ``o8x8``, ``h4x4a``, ``h6x6a``,
        ``h8x8a``, ``h4x4o``, ``h6x6o``, ``h8x8o``, ``h16x16o``, ``c5x5b``, ``c5x5w``, ``c6x6b``,
        ``c6x6w``, ``c7x7b``, ``c7x7w``), or ``bayer<N>`` (``N`` a power of two, e.g. ``bayer16``) or
        ``clustered<N>`` (e.g. ``clustered8``). Case and surrounding blanks are ignored.

    Returns
    -------
    numpy.ndarray
        int64 ranks ``0 .. K-1`` (a fresh copy); :func:`map_levels` gives the number of tones.

    Raises
    ------
    ValueError
        For an unknown name; the message lists the valid ones.

    Examples
    --------
    >>> threshold_map("o2x2")
    array([[0, 2],
           [3, 1]])
    >>> map_levels(threshold_map("h4x4a"))
    9
    """
    key = str(name).strip().lower()
    if key in _MAPS:
        return _MAPS[key][0]()
    for pattern, make, _ in _PATTERNS.values():
        match = pattern.match(key)
        if match:
            return make(int(match.group(1)))
    raise choice_error("threshold map", name, list(_MAPS) + list(_PATTERNS))


def map_levels(matrix) -> int:
    """Number of tones a rank matrix reproduces: ``max + 2`` (all-black plus one per rank)."""
    return int(np.max(matrix)) + 2


def thresholds(matrix) -> np.ndarray:
    """Thresholds in (0, 1) of a rank matrix: ``(D + 0.5) / K`` with ``K = D.max() + 1``.

    Comparing the light intensity ``I`` with them (lit where ``I > t``) is the syllabus' rule applied to
    ``K I`` rounded to the nearest integer level (``K I > D + 1/2``): an exact level ``k / K`` lights
    exactly the ``k`` lowest ranks, and a flat patch keeps its mean within ``1 / (2 K)``.

    Parameters
    ----------
    matrix : array_like
        2-D array of non-negative integer ranks.

    Returns
    -------
    numpy.ndarray
        float64 array of the same shape.
    """
    d = np.asarray(matrix)
    if d.ndim != 2 or d.size == 0:
        raise ValueError(f"threshold matrix: expected a non-empty 2-D array, got shape {d.shape}")
    if d.dtype.kind not in "iu":
        if d.dtype.kind != "f" or not np.all(np.isfinite(d)) or not np.array_equal(d, np.round(d)):
            raise ValueError("threshold matrix: expected integer ranks 0 .. K-1")
    if d.min() < 0:
        raise ValueError("threshold matrix: ranks must be non-negative")
    k = float(d.max()) + 1.0
    return (d.astype(np.float64) + 0.5) / k
