"""Direct binary search (DBS): the halftone that minimises the eye model's error, as a quality ceiling.

Model (Analoui and Allebach 1992; the efficient form of Lieberman and Allebach 1997): with the
continuous-tone image ``f``, the binary halftone ``g`` (0 = black dot, 1 = white; returned as bool) and
the eye's point spread function ``p`` (the Gaussian of :mod:`halftone.metrics`, ``sigma`` pixels), the error
is ``E = sum_x ((p * (g - f))(x))^2``. DBS starts from a halftone (Floyd-Steinberg by default) and
visits the pixels in raster order; at each it evaluates toggling the pixel and swapping it with each
of its 8 neighbours of the other value, and applies the change that lowers ``E`` most, if any. With
``e = g - f``, the autocorrelation ``c_pp = p (*) p`` and ``c_pe = c_pp * e`` (kept up to date),
a change of ``a0`` at ``m`` (and ``a1 = -a0`` at ``n`` for a swap) changes the error by::

    dE = a0^2 c_pp(0) + 2 a0 c_pe(m)                                             (toggle)
    dE = 2 c_pp(0) - 2 c_pp(m - n) + 2 a0 (c_pe(m) - c_pe(n))                    (swap, |a0| = 1)

and an accepted change adds ``a0 c_pp(. - m)`` (``+ a1 c_pp(. - n)``) to ``c_pe``. Outside the
image the error is 0 (the picture is printed on white paper with nothing around it); ``c_pp`` is
truncated at 4 of its standard deviations (``sigma sqrt 2``). A pass visits every pixel once; the
search stops after a pass that changes nothing (a local minimum: no single toggle or swap helps) or
after ``max_passes``. Serial and deterministic.

Cost: about 9 trial evaluations per pixel per pass plus ``(2 r + 1)^2`` updates per accepted change
(``r = ceil(4 sqrt 2 sigma)``, 9 for sigma 1.5); passes shrink fast (most changes happen in the
first two or three). Measured here on 512 x 512 (sigma 1.5): about 0.5 s per pass warm, 6-10 passes
to converge: seconds per megapixel, against milliseconds for error diffusion.
"""

from __future__ import annotations

import math

import numpy as np

from colorproc.checks import as_float_image
from colorproc.jit import njit

__all__ = ["direct_binary_search", "hvs_error", "autocorrelation"]


#: The widest eye filter (pixels) of :func:`autocorrelation`: a (2 * 182 + 1)^2 support.
MAX_SIGMA = 32.0


def autocorrelation(sigma: float) -> np.ndarray:
    """``c_pp``: the autocorrelation of the unit-sum Gaussian of ``sigma`` pixels, sampled on the
    pixel grid over ``(2 r + 1)^2`` with ``r = ceil(4 sqrt(2) sigma)`` (float64)."""
    if not (sigma > 0 and math.isfinite(sigma)):
        raise ValueError(f"sigma must be a positive number of pixels, got {sigma!r}")
    if sigma > MAX_SIGMA:
        raise ValueError(f"sigma {sigma:g} is over the limit of {MAX_SIGMA:g} pixels (the filter's support "
                         "grows with sigma squared; the eye's is 1 to 3 pixels at print resolutions)")
    # the autocorrelation of a sampled Gaussian is computed exactly by correlating the sampled PSF
    rp = int(math.ceil(4 * sigma))
    x = np.arange(-rp, rp + 1)
    g1 = np.exp(-0.5 * (x / sigma) ** 2)
    g1 /= g1.sum()
    p = np.outer(g1, g1)
    n = 2 * (2 * rp) + 1
    c = np.zeros((n, n))
    for dy in range(p.shape[0]):
        for dx in range(p.shape[1]):
            c[dy:dy + p.shape[0], dx:dx + p.shape[1]] += p[dy, dx] * p[::-1, ::-1]
    r = int(math.ceil(4 * math.sqrt(2) * sigma))
    mid = n // 2
    r = min(r, mid)
    return np.ascontiguousarray(c[mid - r:mid + r + 1, mid - r:mid + r + 1])


def _cpe(err: np.ndarray, cpp: np.ndarray) -> np.ndarray:
    from scipy.ndimage import correlate

    return correlate(err, cpp, mode="constant", cval=0.0)


def hvs_error(halftone, original, sigma: float = 1.5) -> float:
    """``E = sum (p * (g - f))^2`` (zero outside the image), the quantity DBS minimises, computed as
    ``sum e (c_pp * e)``."""
    g = np.asarray(halftone, dtype=np.float64)
    f = np.asarray(original, dtype=np.float64)
    e = g - f
    return float(np.sum(e * _cpe(e, autocorrelation(sigma))))


#: Pixels visited per kernel call (a stop request waits at most one call, well under a second).
CALL_PIXELS = 1 << 20


@njit(cache=True, nogil=True)
def _search(g, cpe, cpp, y0, y1):
    """Rows ``y0:y1`` of one pass in raster order: each pixel toggled or swapped with a neighbour when
    that lowers the perceived error; ``g`` and ``cpe`` updated in place; returns the changes made."""
    H, W = g.shape
    r = cpp.shape[0] // 2
    c0 = cpp[r, r]
    changes = 0
    for y in range(y0, y1):
        for x in range(W):
            a0 = 1.0 - 2.0 * g[y, x]  # +1 turns a black pixel white, -1 white to black
            best = a0 * a0 * c0 + 2.0 * a0 * cpe[y, x]
            by, bx = -1, -1
            for dy in range(-1, 2):
                yy = y + dy
                if yy < 0 or yy >= H:
                    continue
                for dx in range(-1, 2):
                    xx = x + dx
                    if (dy == 0 and dx == 0) or xx < 0 or xx >= W or g[yy, xx] == g[y, x]:
                        continue
                    d = 2.0 * c0 - 2.0 * cpp[r + dy, r + dx] + 2.0 * a0 * (cpe[y, x] - cpe[yy, xx])
                    if d < best:
                        best, by, bx = d, yy, xx
            if not best < -1e-12:
                continue
            changes += 1
            g[y, x] += a0
            for ky in range(max(0, y - r), min(H, y + r + 1)):
                for kx in range(max(0, x - r), min(W, x + r + 1)):
                    cpe[ky, kx] += a0 * cpp[ky - y + r, kx - x + r]
            if by >= 0:
                g[by, bx] -= a0
                for ky in range(max(0, by - r), min(H, by + r + 1)):
                    for kx in range(max(0, bx - r), min(W, bx + r + 1)):
                        cpe[ky, kx] -= a0 * cpp[ky - by + r, kx - bx + r]
    return changes


def _passes(g, cpe, cpp, max_passes: int):
    """Up to ``max_passes`` passes of :func:`_search` (each in calls of about :data:`CALL_PIXELS`
    pixels, in raster order: the same visits as one call), stopping after a pass without a change.
    Returns (passes, changes per pass)."""
    H, W = g.shape
    rows = max(1, CALL_PIXELS // W)
    per_pass = np.zeros(max_passes, np.int64)
    for it in range(max_passes):
        per_pass[it] = sum(_search(g, cpe, cpp, y0, min(H, y0 + rows)) for y0 in range(0, H, rows))
        if per_pass[it] == 0:
            return it + 1, per_pass
    return max_passes, per_pass


def direct_binary_search(image, sigma: float = 1.5, *, initial=None, max_passes: int = 20,
                         return_info: bool = False):
    """Halftone a grey ``image`` (H, W) of light intensities in [0, 1] by DBS (see the module docstring).

    ``initial``: the starting halftone (same shape, bool or values 0/1); default Floyd-Steinberg's.
    ``max_passes`` bounds the passes. Returns bool, True = white (the package's convention), and with
    ``return_info`` a dict ``{"passes", "changes_per_pass", "error_start", "error_end"}``.
    """
    f = np.asarray(as_float_image(image, "image", ndim=(2,)), dtype=np.float64)
    if f.size == 0:
        raise ValueError("direct_binary_search: empty image")
    if not np.all(np.isfinite(f)):
        from colorproc import ImageValueError

        raise ImageValueError("direct_binary_search: image contains NaN or infinite values")
    f = np.clip(f, 0.0, 1.0)
    if isinstance(max_passes, bool) or not isinstance(max_passes, (int, np.integer)) or max_passes < 1:
        raise ValueError(f"max_passes must be a positive integer, got {max_passes!r}")
    cpp = autocorrelation(sigma)
    if initial is None:
        from .diffusion import error_diffusion

        g = np.asarray(error_diffusion(f, "floyd-steinberg"), dtype=np.float64).copy()
    else:
        g = np.array(initial, dtype=np.float64)
        if g.shape != f.shape:
            raise ValueError(f"initial halftone shape {g.shape} differs from the image's {f.shape}")
        if not np.all((g == 0) | (g == 1)):
            raise ValueError("initial halftone must hold only 0 and 1")
    e0 = g - f
    cpe = _cpe(e0, cpp)
    start = float(np.sum(e0 * cpe))
    passes, per_pass = _passes(g, cpe, cpp, int(max_passes))
    if not return_info:
        return g == 1
    e1 = g - f
    info = {"passes": int(passes), "changes_per_pass": per_pass[:passes].tolist(), "error_start": start,
            "error_end": float(np.sum(e1 * _cpe(e1, cpp)))}
    return g == 1, info
