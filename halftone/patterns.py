"""Pixel-grid halftone patterns (resolution-increasing) and the syllabus' image enlargement.

Halftone patterns: each input pixel becomes an ``n x n`` block of bi-level pixels, with ``n**2 + 1``
tones: 3 x 3 blocks for ten levels, 2 x 2 for five. The pixels of a block light up (white, no ink) in
the order of the syllabus' ``D_3`` (``[[7, 2, 6], [4, 0, 1], [3, 8, 5]]``) and ``D_2`` (``[[3, 1],
[0, 2]]``), "the same order as the pixel mask", so that each level's pattern is a subset of the next.
Light intensities: 0 = black, 1 = white.
"""

from __future__ import annotations

import numpy as np

from colorproc.checks import as_float_image

from ._validate import as_light_image, unknown_name
from .matrices import SYLLABUS_D2, SYLLABUS_D3, bayer_matrix
from .ordered import ordered_dither

__all__ = ["pattern_halftone", "pattern_table", "enlarge", "ENLARGE_METHODS"]

ENLARGE_METHODS = ("interpolate", "replicate")


def pattern_table(n: int = 3) -> np.ndarray:
    """The ``n**2 + 1`` patterns of :func:`pattern_halftone`, as a ``(n**2 + 1, n, n)`` 0/1 array.

    Pattern ``k`` (light intensity ``k / n**2``) lights the pixels whose rank in the pixel mask is
    below ``k``. ``n = 2`` and ``n = 3`` use the syllabus' masks; larger ``n`` a power of two uses the
    Bayer matrix of :func:`halftone.matrices.bayer_matrix` with the syllabus' ``D_2`` as base.

    Examples
    --------
    >>> pattern_table(2)[2]
    array([[0, 1],
           [1, 0]])
    """
    d = _mask(n)
    return (d[None, :, :] < np.arange(n * n + 1)[:, None, None]).astype(np.int64)


#: The largest pattern block (``n x n`` device pixels per image pixel): 256 levels.
MAX_PATTERN = 16


def _mask(n: int) -> np.ndarray:
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > MAX_PATTERN:
        raise ValueError(f"pattern_halftone: n = {n} is over the limit of {MAX_PATTERN} (each pixel becomes an "
                         f"n x n block; {MAX_PATTERN} x {MAX_PATTERN} already gives 257 levels)")
    if n == 2:
        return SYLLABUS_D2.copy()
    if n == 3:
        return SYLLABUS_D3.copy()
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1 and not n & (n - 1):
        return bayer_matrix(int(n), base="d2")
    raise ValueError(f"pattern_halftone: n must be 2, 3 or a power of two, got {n!r}")


def pattern_halftone(image, n: int = 3) -> np.ndarray:
    """Halftone with ``n x n`` pixel-grid patterns: the output is ``n`` times larger on both axes.

    Each pixel's intensity ``I`` is rounded to the nearest of the ``n**2 + 1`` levels ``k / n**2``
    (ties to the darker) and replaced by pattern ``k`` of :func:`pattern_table`.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` or ``(H, W, C)`` light intensities (0 = black, 1 = white). Domain [0, 1] (values
        outside are clipped, with a :class:`colorproc.ClippingWarning`); NaN raises
        :class:`colorproc.ImageValueError`.
    n : int
        Block size: 3 (ten levels, the default) or 2 (five levels); powers of two above use Bayer
        masks.

    Returns
    -------
    numpy.ndarray
        ``(n H, n W[, C])`` bool, ``True`` = white, ``False`` = black.

    Examples
    --------
    >>> import numpy as np
    >>> pattern_halftone(np.array([[0.5]]), n=2).astype(int)
    array([[0, 1],
           [1, 0]])
    """
    d = _mask(n)
    # NaN and clipping are reported for the input's pixels (once), not the enlarged image's
    arr = np.clip(as_light_image(image, "image", stacklevel=4), 0.0, 1.0)
    big = np.repeat(np.repeat(arr, n, axis=0), n, axis=1)
    # the block of pixel (i, j) is rows n i .. n i + n - 1: ordered dithering with the mask as matrix
    # lights rank r where I > (r + 1/2) / n**2, i.e. exactly pattern round(n**2 I)
    return ordered_dither(big, d)


def enlarge(image, method: str = "interpolate") -> np.ndarray:
    """Double the size of an image, by the syllabus' interpolation or by pixel replication.

    ``"interpolate"`` (the syllabus): ``I'(2i, 2j) = I(i, j)``,
    ``I'(2i, 2j+1) = (I(i, j) + I(i, j+1)) / 2``, ``I'(2i+1, 2j) = (I(i, j) + I(i+1, j)) / 2``,
    ``I'(2i+1, 2j+1) = (I(i, j) + I(i, j+1) + I(i+1, j) + I(i+1, j+1)) / 4``. The last row and column
    have no neighbour below or to the right; the image is extended by replicating them, so the new
    last row and column repeat the old ones (no blending with anything outside the image).
    ``"replicate"``: every pixel becomes a 2 x 2 block.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` or ``(H, W, C)``; any values (nothing is clipped; NaN propagates to its neighbours).
    method : {"interpolate", "replicate"}

    Returns
    -------
    numpy.ndarray
        ``(2 H, 2 W[, C])``, float32 for float32 input else float64. Range: that of the input.

    Examples
    --------
    >>> import numpy as np
    >>> enlarge(np.array([[0.0, 1.0], [1.0, 1.0]])).tolist()
    [[0.0, 0.5, 1.0, 1.0], [0.5, 0.75, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]]
    """
    if method not in ENLARGE_METHODS:
        raise unknown_name("enlarge method", method, ENLARGE_METHODS)
    a = as_float_image(image, "image", ndim=(2, 3))
    if method == "replicate":
        return np.repeat(np.repeat(a, 2, axis=0), 2, axis=1)
    h, w = a.shape[:2]
    pad = ((0, 1), (0, 1)) + (((0, 0),) if a.ndim == 3 else ())
    p = np.pad(a, pad, mode="edge")
    out = np.empty((2 * h, 2 * w) + a.shape[2:], dtype=a.dtype)
    half = a.dtype.type(0.5)
    quarter = a.dtype.type(0.25)
    right, down, diag = p[:-1, 1:], p[1:, :-1], p[1:, 1:]
    out[0::2, 0::2] = a
    out[0::2, 1::2] = (a + right) * half
    out[1::2, 0::2] = (a + down) * half
    out[1::2, 1::2] = (a + right + down + diag) * quarter
    return out
