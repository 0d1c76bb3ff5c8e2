"""Ordered dithering: compare each pixel with a threshold matrix repeated over the image.

The syllabus' rule: scale the light intensity ``I`` (0 = black, 1 = white) to ``0 .. n**2`` and turn
the pixel at ``(x, y)`` on (white, no ink) where the scaled intensity exceeds
``D_n(x mod n, y mod n)``. Here the scaled intensity is rounded to the nearest of the ``n**2 + 1``
levels first (equivalently: lit where ``I > (D + 1/2) / n**2``, see
:func:`halftone.matrices.thresholds`), so a flat patch keeps its mean within half a level,
``1 / (2 n**2)``.

The work is memory-bound: the threshold block is tiled once to the full row width (channels
included) and one numba pass compares every row with its tiled threshold row while checking the values
for NaN and range, so the image is read once (the ``(H/n, n, W/n, n)`` broadcast layout is several times slower); a bi-level result is written
as bool, a byte a pixel.
"""

from __future__ import annotations

import functools

import numpy as np

from . import _kernels as K
from ._validate import MAX_LEVELS, as_light_image, check_range
from .matrices import threshold_map, thresholds

__all__ = ["ordered_dither", "tiled_thresholds"]


@functools.lru_cache(maxsize=64)
def _named_thresholds(name: str) -> np.ndarray:
    t = thresholds(threshold_map(name))
    t.flags.writeable = False
    return t


def _as_thresholds(matrix) -> np.ndarray:
    if isinstance(matrix, str):
        return _named_thresholds(matrix.strip().lower())
    m = np.asarray(matrix)
    if m.dtype.kind == "f" and m.ndim == 2 and m.size and not np.array_equal(m, np.round(m)):
        # float thresholds given directly (e.g. a blue-noise mask): must lie in [0, 1]
        if not (np.all(np.isfinite(m)) and m.min() >= 0 and m.max() <= 1):
            raise ValueError("threshold matrix: float thresholds must be finite and in [0, 1]")
        return m.astype(np.float64)
    return thresholds(m)


def tiled_thresholds(t: np.ndarray, width: int, dtype) -> np.ndarray:
    """The ``(h, w)`` threshold block repeated to ``(h, width)`` (C-contiguous, ``dtype``)."""
    h, w = t.shape
    reps = -(-width // w)
    return np.ascontiguousarray(np.tile(t, (1, reps))[:, :width], dtype=dtype)


def ordered_dither(image, matrix="o8x8", levels: int = 2) -> np.ndarray:
    """Ordered dither of a light-intensity image with a threshold matrix.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` or ``(H, W, C)`` light intensities (0 = black, 1 = white); each channel is dithered
        with the same matrix. Domain: [0, 1] (values outside are clipped, with a
        :class:`colorproc.ClippingWarning`); NaN raises :class:`colorproc.ImageValueError`. Integer
        input is scaled from its full range.
    matrix : str or array_like
        A name for :func:`halftone.matrices.threshold_map` (``"o8x8"``, ``"bayer16"``, ``"h6x6a"``,
        ``"clustered8"``...), an integer rank matrix (``0 .. K-1``, e.g. from
        :func:`~halftone.matrices.bayer_matrix`), or a float array of thresholds in [0, 1].
        Position ``(row y, column x)`` of the image uses entry ``(y mod h, x mod w)``.
    levels : int
        Output levels per channel, at least 2. With more, each interval between two output levels is
        dithered with the same matrix.

    Returns
    -------
    numpy.ndarray
        Same shape. ``levels=2``: bool, ``True`` = white (no ink), ``False`` = black (a dot). More
        levels: float32 for float32 input, float64 otherwise, exactly the values ``k / (levels - 1)``.

    Examples
    --------
    >>> import numpy as np
    >>> out = ordered_dither(np.full((4, 4), 0.25), "o4x4")
    >>> out.astype(int)
    array([[1, 0, 1, 0],
           [0, 0, 0, 0],
           [1, 0, 1, 0],
           [0, 0, 0, 0]])
    """
    arr = as_light_image(image, check=False)
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 2:
        raise ValueError(f"ordered_dither: levels must be an integer >= 2, got {levels!r}")
    if levels > MAX_LEVELS:
        raise ValueError(f"ordered_dither: levels = {levels} is over the limit of {MAX_LEVELS} (16 bits)")
    t = _as_thresholds(matrix)
    img = np.ascontiguousarray(arr)
    H, W = img.shape[:2]
    c = 1 if img.ndim == 2 else img.shape[2]
    tiled = tiled_thresholds(t, W, arr.dtype)
    if c > 1:  # channels last: every channel of a pixel uses the pixel's threshold
        tiled = np.ascontiguousarray(np.repeat(tiled, c, axis=1))
    flat = img.reshape(H, W * c)
    out = np.empty(img.shape, dtype=np.bool_ if levels == 2 else arr.dtype)
    oflat = out.reshape(H, W * c)
    if levels == 2:
        flag = K.ordered_bilevel(flat, tiled, oflat)
    else:
        flag = K.ordered_multilevel(flat, tiled, int(levels) - 1, oflat)
    if flag:
        check_range(arr, "image", stacklevel=3)
    return out
