"""Colour difference: CIEDE2000 over arrays of CIELAB pairs, and S-CIELAB (the difference the eye sees
at a viewing distance).

:func:`delta_e_2000` is the CIE 2000 colour-difference formula (Sharma, Wu and Dalal, "The CIEDE2000
color-difference formula: implementation notes, supplementary test data, and mathematical
observations", Color Research and Application 30(1), 2005), with the parametric factors
``k_L = k_C = k_H = 1``, in one parallel pass over the pixels (numba): the print pipeline takes it over
millions of pixels. Tested against the paper's published table and against colour-science.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit
from .parallel import run_kernel

__all__ = ["delta_e_2000", "scielab", "scielab_filter", "samples_per_degree", "SCIELABBands", "EyeResolutionBands",
           "HeldRows", "SCIELAB_FILTERS",
           "SCIELAB_OPPONENT"]


@njit(cache=True, nogil=True, error_model="numpy")
def _de2000(lab1, out, lab2, i0, i1):  # pragma: no cover - compiled
    """Rows ``i0 .. i1 - 1`` (x / 0: inf or NaN, numpy's error model)."""
    deg = math.pi / 180.0
    for i in range(i0, i1):
        L1, a1, b1 = lab1[i, 0], lab1[i, 1], lab1[i, 2]
        L2, a2, b2 = lab2[i, 0], lab2[i, 1], lab2[i, 2]
        C1 = math.sqrt(a1 * a1 + b1 * b1)
        C2 = math.sqrt(a2 * a2 + b2 * b2)
        Cm = 0.5 * (C1 + C2)
        Cm7 = Cm ** 7
        G = 0.5 * (1.0 - math.sqrt(Cm7 / (Cm7 + 25.0 ** 7)))
        a1p = (1.0 + G) * a1
        a2p = (1.0 + G) * a2
        C1p = math.sqrt(a1p * a1p + b1 * b1)
        C2p = math.sqrt(a2p * a2p + b2 * b2)
        h1p = 0.0 if (a1p == 0.0 and b1 == 0.0) else math.atan2(b1, a1p) % (2 * math.pi)
        h2p = 0.0 if (a2p == 0.0 and b2 == 0.0) else math.atan2(b2, a2p) % (2 * math.pi)
        dLp = L2 - L1
        dCp = C2p - C1p
        if C1p * C2p == 0.0:
            dhp = 0.0
        else:
            dhp = h2p - h1p
            if dhp > math.pi:
                dhp -= 2 * math.pi
            elif dhp < -math.pi:
                dhp += 2 * math.pi
        dHp = 2.0 * math.sqrt(C1p * C2p) * math.sin(dhp / 2.0)
        Lmp = 0.5 * (L1 + L2)
        Cmp = 0.5 * (C1p + C2p)
        if C1p * C2p == 0.0:
            hmp = h1p + h2p
        elif abs(h1p - h2p) <= math.pi:
            hmp = 0.5 * (h1p + h2p)
        elif h1p + h2p < 2 * math.pi:
            hmp = 0.5 * (h1p + h2p + 2 * math.pi)
        else:
            hmp = 0.5 * (h1p + h2p - 2 * math.pi)
        T = (1.0 - 0.17 * math.cos(hmp - 30 * deg) + 0.24 * math.cos(2 * hmp) + 0.32 * math.cos(3 * hmp + 6 * deg)
             - 0.20 * math.cos(4 * hmp - 63 * deg))
        dtheta = 30 * deg * math.exp(-(((hmp / deg) - 275.0) / 25.0) ** 2)
        Cmp7 = Cmp ** 7
        RC = 2.0 * math.sqrt(Cmp7 / (Cmp7 + 25.0 ** 7))
        SL = 1.0 + 0.015 * (Lmp - 50.0) ** 2 / math.sqrt(20.0 + (Lmp - 50.0) ** 2)
        SC = 1.0 + 0.045 * Cmp
        SH = 1.0 + 0.015 * Cmp * T
        RT = -math.sin(2.0 * dtheta) * RC
        tl, tc, th = dLp / SL, dCp / SC, dHp / SH
        out[i] = math.sqrt(tl * tl + tc * tc + th * th + RT * tc * th)


def delta_e_2000(lab1, lab2) -> np.ndarray:
    """CIEDE2000 colour difference of two CIELAB arrays.

    Parameters
    ----------
    lab1, lab2 : array_like
        ``(..., 3)`` L*, a*, b* (broadcast against each other), any white point, both the same.

    Returns
    -------
    numpy.ndarray
        float64 of the broadcast shape without the last axis.

    Examples
    --------
    >>> round(float(delta_e_2000([50.0, 2.6772, -79.7751], [50.0, 0.0, -82.7485])), 4)
    2.0425
    """
    a = np.asarray(lab1, dtype=np.float64)
    b = np.asarray(lab2, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    if a.shape[-1] != 3:
        raise ValueError(f"delta_e_2000: expected Lab arrays (..., 3), got shape {a.shape}")
    shape = a.shape[:-1]
    out = np.empty(int(np.prod(shape)), dtype=np.float64)
    run_kernel(_de2000, np.ascontiguousarray(a.reshape(-1, 3)), out, np.ascontiguousarray(b.reshape(-1, 3)))
    return out.reshape(shape)


# ---------------------------------------------------------------------------------------------------
# S-CIELAB: colour difference at a viewing distance
# ---------------------------------------------------------------------------------------------------

#: Zhang and Wandell's opponent colour space (from CIE XYZ): a luminance channel and the red-green
#: and blue-yellow channels (X. Zhang and B. A. Wandell, "A spatial extension of CIELAB for digital
#: color-image reproduction", Journal of the SID 5(1), 61-63, 1997; the transform of Poirson and
#: Wandell 1993).
SCIELAB_OPPONENT = np.array([[0.279, 0.72, -0.107],
                             [-0.449, 0.29, -0.077],
                             [0.086, -0.59, 0.501]])

#: The eye's spatial sensitivity per opponent channel, as published by Zhang and Wandell (1997):
#: ``(weight, spread in degrees of visual angle)`` of the Gaussians whose weighted sum is the
#: channel's filter. Each Gaussian is ``k exp(-(x**2 + y**2) / spread**2)`` with ``k`` making it sum to
#: 1, and each channel's weights sum to 1, so a flat field passes unchanged.
SCIELAB_FILTERS = {
    "luminance": ((1.00327, 0.0500), (0.114416, 0.2250), (-0.117686, 7.0000)),
    "red-green": ((0.616725, 0.0685), (0.383275, 0.8260)),
    "blue-yellow": ((0.567885, 0.0920), (0.432115, 0.6451)),
}

SCIELAB_BOUNDARIES = ("reflect", "wrap")
SCIELAB_METRICS = ("ciede2000", "cie76")


def samples_per_degree(ppi: float, viewing_distance_mm: float) -> float:
    """Image samples per degree of visual angle for an image printed (or shown) at ``ppi`` and seen
    from ``viewing_distance_mm``: one degree spans ``2 d tan(0.5 deg)`` millimetres there.

    >>> round(samples_per_degree(300, 300), 2)
    61.84
    """
    ppi, d = float(ppi), float(viewing_distance_mm)
    if not (np.isfinite(ppi) and np.isfinite(d)) or ppi <= 0 or d <= 0:
        raise ValueError(f"samples_per_degree: ppi and viewing distance must be positive, got {ppi}, {d}")
    return ppi / 25.4 * 2.0 * d * math.tan(math.radians(0.5))


def _gaussian_response(n: int, sigma: float) -> np.ndarray:
    """The DFT (length ``n``) of a normalised, periodically placed ``exp(-x**2 / sigma**2)``."""
    x = np.arange(n)
    x = np.minimum(x, n - x).astype(np.float64)
    g = np.exp(-(x / sigma) ** 2) if sigma > 0 else (x == 0).astype(np.float64)
    return np.fft.fft(g / g.sum())


def scielab_filter(xyz, samples_per_degree: float, *, boundary: str = "reflect") -> np.ndarray:
    """CIE XYZ ``(H, W, 3)`` as the eye sees it at ``samples_per_degree``: taken to the opponent
    space (:data:`SCIELAB_OPPONENT`), each channel filtered with its sum of Gaussians
    (:data:`SCIELAB_FILTERS`, spreads scaled to samples), and back to XYZ. The filtering is a
    convolution by FFT; ``boundary`` ``"reflect"`` mirrors the image at its edges first (photos),
    ``"wrap"`` takes it as periodic (tiles of a screen). float64."""
    from .checks import check_choice

    boundary = check_choice(boundary, SCIELAB_BOUNDARIES, "boundary")
    arr = np.asarray(xyz, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"scielab_filter: expected XYZ of shape (H, W, 3), got {arr.shape}")
    spd = float(samples_per_degree)
    if not np.isfinite(spd) or spd <= 0:
        raise ValueError(f"samples_per_degree: expected a positive number, got {samples_per_degree!r}")
    H, W = arr.shape[:2]
    opp = arr @ SCIELAB_OPPONENT.T
    if boundary == "reflect":
        opp = np.concatenate([opp, opp[::-1]], axis=0)
        opp = np.concatenate([opp, opp[:, ::-1]], axis=1)
    h, w = opp.shape[:2]
    out = np.empty_like(opp)
    for c, name in enumerate(("luminance", "red-green", "blue-yellow")):
        response = np.zeros((h, w // 2 + 1), dtype=np.complex128)
        for weight, spread in SCIELAB_FILTERS[name]:
            gy = _gaussian_response(h, spread * spd)
            gx = _gaussian_response(w, spread * spd)[: w // 2 + 1]
            response += weight * np.outer(gy, gx)
        out[..., c] = np.fft.irfft2(np.fft.rfft2(opp[..., c]) * response, s=(h, w))
    return out[:H, :W] @ np.linalg.inv(SCIELAB_OPPONENT).T


def scielab(reference, test, samples_per_degree: float, *, space: str = "srgb", boundary: str = "reflect",
            metric: str = "ciede2000", white=None) -> np.ndarray:
    """S-CIELAB: the colour difference of two images as seen at a viewing distance (Zhang and Wandell
    1996, 1997), per pixel.

    Both images are taken to CIE XYZ, filtered by :func:`scielab_filter` (the eye's spatial
    sensitivity at ``samples_per_degree``, e.g. :func:`samples_per_degree` of the print's resolution
    and the viewing distance), to CIELAB (``white``: XYZ of the reference white, default D65 of sRGB)
    and compared pixel by pixel: CIEDE2000 (:func:`delta_e_2000`, ``metric="ciede2000"``) or the
    original S-CIELAB's Delta E*ab (``"cie76"``). Texture finer than the eye resolves at that distance
    (a halftone screen) makes no difference; texture it sees does.

    Parameters
    ----------
    reference, test : array_like, shape (H, W, 3)
        Gamma-encoded sRGB in [0, 1] (``space="srgb"``) or CIE XYZ with Y = 1 for white
        (``space="xyz"``).
    samples_per_degree : float
        Image samples per degree of visual angle.

    Returns
    -------
    numpy.ndarray, shape (H, W)
        The difference at each pixel, float64.
    """
    from .checks import check_choice
    from .cie import D65_WHITE, rgb_to_xyz, xyz_to_lab

    space = check_choice(space, ("srgb", "xyz"), "space")
    metric = check_choice(metric, SCIELAB_METRICS, "metric")
    a, b = np.asarray(reference, np.float64), np.asarray(test, np.float64)
    if a.shape != b.shape or a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"scielab: expected two images of one shape (H, W, 3), got {a.shape} and {b.shape}")
    if space == "srgb":
        a, b = rgb_to_xyz(a), rgb_to_xyz(b)
    white = D65_WHITE if white is None else np.asarray(white, np.float64)
    lab_a = xyz_to_lab(scielab_filter(a, samples_per_degree, boundary=boundary), white=white)
    lab_b = xyz_to_lab(scielab_filter(b, samples_per_degree, boundary=boundary), white=white)
    if metric == "cie76":
        return np.sqrt(((lab_a - lab_b) ** 2).sum(axis=-1))
    return delta_e_2000(lab_a, lab_b)


#: Filter terms wider than this (degrees of visual angle; the luminance channel's 7-degree surround)
#: are taken by :class:`SCIELABBands` on a coarse grid of the whole page instead of band by band.
SURROUND_DEG = 2.0

#: :class:`SCIELABBands` convolves a filter term on a grid coarser by a power of two where the term's
#: standard deviation still spans this many of its samples (the eye's wider colour terms at 150 ppi
#: and 300 mm, 14 and 18 samples, on a grid of 4): a sixteenth of their work, the filtered XYZ
#: within 1e-3 of the full-resolution convolution on a noisy photograph (7e-4 measured; tested).
COARSE_SIGMA = 3.0


def _kernel(spread_samples: float) -> np.ndarray:
    """The sampled, normalised ``exp(-x**2 / s**2)`` out to four standard deviations (float32)."""
    r = max(1, int(math.ceil(4.0 * spread_samples / math.sqrt(2.0))))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-(x / spread_samples) ** 2)
    return (g / g.sum()).astype(np.float32)


class HeldRows:
    """The rows of a page that a filter reaching ``margin`` rows up and down needs, for filtering a
    page band by band: :meth:`add` takes the next rows and returns ``(y0, block, inner)`` once at
    least ``chunk`` rows (or the page's last rows) can be filtered: ``block`` the rows from
    ``y0 - margin`` to ``y1 + margin`` (cut at the page's edges, where a filter mirrors them),
    ``inner`` the slice of ``y0 .. y1`` in it; ``y1`` a multiple of ``align`` but at the page's end.
    Only those rows are held, in one buffer that the rows are copied into (no concatenation per
    band); ``block`` is a view of it, valid until the next :meth:`add`."""

    def __init__(self, height: int, margin: int, chunk: int, align: int = 1):
        self.height, self.margin, self.chunk = int(height), int(margin), max(1, int(chunk))
        self.align = max(1, int(align))
        self.held0, self.received, self.done = 0, 0, 0
        self._buf, self._n, self._drop = None, 0, 0  # the buffer, its rows in use (from held0), rows to let go

    def capacity(self, n: int) -> int:
        """The rows the buffer holds when bands of ``n`` rows are added (what :meth:`add` allocates)."""
        return self.chunk + 2 * self.margin + int(n)

    def add(self, rows: np.ndarray):
        rows = np.asarray(rows)
        n = rows.shape[0]
        if self.received + n > self.height:
            raise ValueError(f"more than the page's {self.height} rows")
        if self._drop:  # the rows the last block no longer needs, let go now that it has been used
            rest = self._n - self._drop
            # through the flat view: numpy moves overlapping 1-D data in place, a block of rows via a copy
            flat, k = self._buf.reshape(-1), self._buf[0].size
            flat[:rest * k] = flat[self._drop * k:self._n * k]
            self._n, self._drop = rest, 0
        need = self._n + n
        buf = self._buf
        if buf is None or buf.shape[0] < need or buf.shape[1:] != rows.shape[1:] or buf.dtype != rows.dtype:
            grown = np.empty((max(need, self.capacity(n)),) + rows.shape[1:], rows.dtype)
            if self._n:
                grown[:self._n] = buf[:self._n]
            self._buf = buf = grown
        buf[self._n:need] = rows
        self._n = need
        self.received += n
        last = self.received == self.height
        end = self.height if last else (self.received - self.margin) // self.align * self.align
        if end - self.done < (1 if last else self.chunk):
            return None
        y0, y1, m = self.done, end, self.margin
        b0, b1 = max(0, y0 - m), min(self.received, y1 + m)
        block = buf[b0 - self.held0:b1 - self.held0]
        self.done = y1
        keep = y1 - m if not last else self.received
        if keep > self.held0:
            self._drop = keep - self.held0
            self.held0 = keep
        return y0, block, slice(y0 - b0, y1 - b0)


def _check_rows(rows, width: int, who: str) -> np.ndarray:
    arr = np.asarray(rows)
    if arr.ndim != 3 or arr.shape[1] != width or arr.shape[2] != 3:
        raise ValueError(f"{who}: expected rows of shape (n, {width}, 3), got {arr.shape}")
    return arr


def _convolve(plane: np.ndarray, kernel: np.ndarray, inner: slice) -> np.ndarray:
    import cv2

    return cv2.sepFilter2D(np.ascontiguousarray(plane), cv2.CV_32F, kernel, kernel,
                           borderType=cv2.BORDER_REFLECT)[inner]


class EyeResolutionBands:
    """The eye's resolution at a viewing distance, over bands of rows: each channel convolved with the
    narrowest term of the S-CIELAB luminance filter (:data:`SCIELAB_FILTERS`, a spread of 0.05
    degrees), the page's edges mirrored. Detail finer than the eye resolves there (a halftone
    screen, and the moire a display would make of it) is gone; what it does resolve stays sharp, and
    the wider terms of the eye's response are left to the eye that looks at the result. Apply it in
    linear light (XYZ or linear RGB).

    :meth:`push` takes the next rows (float, ``(n, width, channels)``) and returns ``(row, rows)``:
    the filtered rows from ``row`` on that are complete, which may be none; after the page's last
    rows every row has come out.
    """

    def __init__(self, width: int, height: int, samples_per_degree: float):
        spd = _check_spd(samples_per_degree)
        self.width, self.height = _check_page(width, height, "EyeResolutionBands")
        self.kernel = _kernel(SCIELAB_FILTERS["luminance"][0][1] * spd)
        self.margin = len(self.kernel) // 2
        self._rows = HeldRows(self.height, self.margin, max(16, 2 * self.margin))

    def held_bytes(self, rows: int, channels: int = 3) -> int:
        """The bytes the filter holds between bands of ``rows`` rows of ``channels`` channels, with a
        band's result."""
        held = self._rows.capacity(rows)
        return int((held + int(rows)) * self.width * channels * 4)

    def push(self, rows):
        arr = np.asarray(rows, dtype=np.float32)
        if arr.ndim != 3 or arr.shape[1] != self.width:
            raise ValueError(f"EyeResolutionBands.push: expected rows of shape (n, {self.width}, channels), "
                             f"got {arr.shape}")
        ready = self._rows.add(arr)
        if ready is None:
            return self._rows.done, np.empty((0,) + arr.shape[1:], np.float32)
        y0, block, inner = ready
        out = np.empty((inner.stop - inner.start,) + arr.shape[1:], np.float32)
        for c in range(arr.shape[2]):
            out[..., c] = _convolve(block[..., c], self.kernel, inner)
        return y0, out


def _check_spd(samples_per_degree) -> float:
    spd = float(samples_per_degree)
    if not np.isfinite(spd) or spd <= 0:
        raise ValueError(f"samples_per_degree: expected a positive number, got {samples_per_degree!r}")
    return spd


def _check_page(width, height, who: str) -> tuple[int, int]:
    w, h = int(width), int(height)
    if w < 1 or h < 1:
        raise ValueError(f"{who}: expected a page of at least 1 x 1, got {width} x {height}")
    return w, h


def _cell_position(pos, cell, n: int) -> np.ndarray:
    """Where samples at ``pos`` (rows or columns) fall on a grid of cells of ``cell`` samples, in
    cells from the first cell's centre, clamped to the grid's ``n`` cells: bilinear interpolation
    starts on its floor."""
    return np.clip((np.asarray(pos) + 0.5) / cell - 0.5, 0, n - 1)


class _Grid:
    """One of :class:`SCIELABBands`' grids: the rows box-averaged by ``d`` (1: the rows as they come),
    its ``channels`` of the six opponent ones (reference, then test), held by ``rows``; ``pending``
    the rows short of a block of ``d``."""

    def __init__(self, d: int, channels: list, rows: HeldRows, width: int):
        self.d, self.channels, self.rows, self.width = int(d), channels, rows, int(width)
        self.pending = None
        self._starts = None

    def start_rows(self, ys_sorted: np.ndarray, height: int) -> np.ndarray:
        """The grid row on which each point's bilinear interpolation starts (its own row at d = 1),
        for the points' rows ``ys_sorted`` (sorted, so these are too)."""
        if self._starts is None:
            if self.d == 1:
                self._starts = ys_sorted
            else:
                self._starts = np.floor(_cell_position(ys_sorted, self.d, -(-int(height) // self.d))).astype(np.int32)
        return self._starts


class SCIELABBands:
    """S-CIELAB (:func:`scielab`) over bands of rows, for pages too large to hold: memory grows with
    the width and the filters' reach, not with the height.

    The images come as CIE XYZ bands, top to bottom (:meth:`push`). Each opponent channel's filter
    terms (:data:`SCIELAB_FILTERS`) narrower than :data:`SURROUND_DEG` are convolved on the rows
    (a separable convolution in chunks of rows, the kernels sampled and normalised as
    :func:`scielab_filter` samples them, out to four standard deviations, the page's edges mirrored;
    the wider terms on the rows box-averaged by a power of two, :data:`COARSE_SIGMA`, and
    interpolated bilinearly); the luminance surround (7 degrees, a spread of hundreds of samples) is
    taken at the end from a box-averaged coarse copy of the whole page (cells of at most an eighth of
    its standard deviation, fitted to the page) and interpolated bilinearly; each box's own variance
    is taken off its Gaussian's. The filtered values are kept only at ``points`` (a pipeline's
    subsample), so nothing of the page's size is held but the coarse copy. The filtered XYZ is within
    1e-3 of :func:`scielab_filter`'s (reflect boundary) on a noisy photograph (tested), and the
    rows may come in bands of any size.

    Parameters
    ----------
    width, height : int
        The page's size in samples.
    samples_per_degree : float
        Samples per degree of visual angle (:func:`samples_per_degree`).
    points : tuple of two integer arrays, optional
        Row and column of each pixel whose difference is wanted (any shape, the same for both);
        default every pixel (for images small enough to hold).
    white : array_like, optional
        XYZ of the reference white for CIELAB, default D65 of sRGB.
    metric : {"ciede2000", "cie76"}
        As :func:`scielab`.
    """

    def __init__(self, width: int, height: int, samples_per_degree: float, *, points=None, white=None,
                 metric: str = "ciede2000"):
        from .checks import check_choice
        from .cie import D65_WHITE

        self.width, self.height = W, H = _check_page(width, height, "SCIELABBands")
        self.samples_per_degree = spd = _check_spd(samples_per_degree)
        self.metric = check_choice(metric, SCIELAB_METRICS, "metric")
        self.white = D65_WHITE if white is None else np.asarray(white, np.float64)
        # the fine terms per opponent channel, (weight, kernel, step): a term of standard deviation
        # sigma is convolved on the rows box-averaged by the largest power of two "step" leaving
        # at least COARSE_SIGMA samples of the coarser grid (its kernel less the box's variance) and
        # interpolated bilinearly at the points
        self._fine = []
        for name in ("luminance", "red-green", "blue-yellow"):
            terms = []
            for w, spread in SCIELAB_FILTERS[name]:
                if spread >= SURROUND_DEG:
                    continue
                sigma = spread * spd / math.sqrt(2.0)
                d = 1
                while d < 8 and sigma / (2 * d) >= COARSE_SIGMA:
                    d *= 2
                coarse = math.sqrt(2.0 * max(sigma * sigma - (d * d - 1) / 12.0, 1e-6)) / d
                terms.append((np.float32(w), _kernel(coarse), d))
            self._fine.append(terms)
        (self._sw, spread), = [(w, s) for w, s in SCIELAB_FILTERS["luminance"] if s >= SURROUND_DEG]
        self._sigma = sigma = spread * spd / math.sqrt(2.0)
        cell = max(1.0, sigma / 8.0)
        self._coarse = np.zeros((2, max(1, math.ceil(H / cell)), max(1, math.ceil(W / cell))))
        self._row_weight = np.zeros(self._coarse.shape[1])
        # one grid per step d: the rows box-averaged by d as they come (the channels with a term
        # there), held for its terms' reach plus one row (the bilinear interpolation's second row)
        self._grids = []
        for d in sorted({d for terms in self._fine for _, _, d in terms}):
            channels = [3 * i + c for i in range(2) for c in range(3) if any(dd == d for _, _, dd in self._fine[c])]
            reach = max(len(k) // 2 for terms in self._fine for _, k, dd in terms if dd == d) + (d > 1)
            self._grids.append(_Grid(d, channels, HeldRows(-(-H // d), reach, max(64, 2 * reach)), -(-W // d)))
        self.margin = max(g.rows.margin * g.d for g in self._grids)  # full-resolution rows held, at most
        self._received = 0
        if points is None:
            ys, xs = np.indices((H, W))
        else:
            ys, xs = (np.asarray(p) for p in points)
            if ys.shape != xs.shape or not (np.issubdtype(ys.dtype, np.integer) and np.issubdtype(xs.dtype, np.integer)):
                raise ValueError("points: expected two integer arrays of one shape (rows, columns)")
            if ys.size and (ys.min() < 0 or ys.max() >= H or xs.min() < 0 or xs.max() >= W):
                raise ValueError(f"points: outside the page of {W} x {H}")
        self.shape = ys.shape
        self._ys, self._xs = ys.ravel().astype(np.int32), xs.ravel().astype(np.int32)
        self._order = np.argsort(self._ys, kind="stable").astype(np.int32)
        self._ys_sorted = self._ys[self._order]
        self._values = np.zeros((2, self._ys.size, 3), np.float32)  # the fine terms' opponent values at the points

    def held_bytes(self, rows: int) -> int:
        """The bytes the filter holds between bands of ``rows`` rows (each grid's held rows and a
        plane's copy with its filtered result), besides what is kept per point and the coarse copy."""
        total = 0
        for g in self._grids:
            held = g.rows.capacity(-(-int(rows) // g.d))
            total += held * g.width * len(g.channels) * 4 + 2 * held * g.width * 4
        return int(total)

    def push(self, reference, test) -> None:
        """Add the next rows of both images (XYZ, Y = 1 for white; ``(n, width, 3)`` each)."""
        ref = _check_rows(reference, self.width, "SCIELABBands.push: reference")
        tst = _check_rows(test, self.width, "SCIELABBands.push: test")
        if ref.shape != tst.shape:
            raise ValueError(f"SCIELABBands.push: reference and test bands differ: {ref.shape} and {tst.shape}")
        from .areas import block_mean, whole_blocks

        to_opp = SCIELAB_OPPONENT.T.astype(np.float32)
        opp = np.concatenate([ref.astype(np.float32, copy=False) @ to_opp,
                              tst.astype(np.float32, copy=False) @ to_opp], axis=2)
        if self._received + opp.shape[0] > self.height:
            raise ValueError(f"SCIELABBands.push: more than the page's {self.height} rows")
        self._add_coarse(opp[..., 0], opp[..., 3])
        self._received += opp.shape[0]
        last = self._received == self.height
        for grid in self._grids:
            rows = opp[..., grid.channels] if len(grid.channels) < 6 else opp
            if grid.d > 1:  # whole blocks of d rows (the page's last rows as they are), the rest for later
                rows, grid.pending = whole_blocks(grid.pending, rows, grid.d, last)
                if not rows.shape[0]:
                    continue
                rows = block_mean(rows, grid.d)
            ready = grid.rows.add(rows)
            if ready is not None:
                self._filter(grid, *ready)

    def _add_coarse(self, ref_lum, test_lum) -> None:
        """Box-average the band's luminance into the coarse grid: cells of ``H / Hc`` by ``W / Wc``
        samples (area-weighted where a row or column straddles two cells)."""
        from .areas import area_mean

        n, a = ref_lum.shape[0], self._received
        Hc, Wc = self._coarse.shape[1:]
        h = self.height / Hc
        y = np.arange(a, a + n, dtype=np.float64)
        i0 = np.minimum((y / h).astype(np.intp), Hc - 1)
        w0 = np.clip((i0 + 1) * h - y, 0.0, 1.0)  # each row's share in cell i0, the rest in i0 + 1
        i1 = np.minimum(i0 + 1, Hc - 1)
        for c, lum in enumerate((ref_lum, test_lum)):
            cols = area_mean(lum, n, Wc).astype(np.float64)
            np.add.at(self._coarse[c], i0, w0[:, None] * cols)
            np.add.at(self._coarse[c], i1, (1.0 - w0)[:, None] * cols)
        np.add.at(self._row_weight, i0, w0)
        np.add.at(self._row_weight, i1, 1.0 - w0)

    def _filter(self, grid, c0: int, block: np.ndarray, inner: slice) -> None:
        """The terms of ``grid`` on its rows ``c0 ..`` (``block[inner]``, with the rows around),
        added at the points whose interpolation starts on those rows."""
        import cv2

        d = grid.d
        c1 = c0 + inner.stop - inner.start
        # the grid row each point's interpolation starts on grows with the point's row
        lo, hi = np.searchsorted(grid.start_rows(self._ys_sorted, self.height), [c0, c1])
        idx = self._order[lo:hi]
        if not idx.size:
            return
        b0 = c0 - inner.start  # the block's first row on the grid
        if d == 1:
            at = None
            by, bx = self._ys[idx] - b0, self._xs[idx]
        else:
            nb = -(-self.height // d)
            u = _cell_position(self._ys[idx], d, nb)
            v = _cell_position(self._xs[idx], d, grid.width)
            i0, j0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
            i1, j1 = np.minimum(i0 + 1, nb - 1), np.minimum(j0 + 1, grid.width - 1)
            at = (i0 - b0, j0, i1 - b0, j1, (u - i0).astype(np.float32), (v - j0).astype(np.float32))
        for slot, ch in enumerate(grid.channels):
            i, c = divmod(ch, 3)
            plane = np.ascontiguousarray(block[..., slot])
            for weight, k, dd in self._fine[c]:
                if dd != d:
                    continue
                out = cv2.sepFilter2D(plane, cv2.CV_32F, k, k, borderType=cv2.BORDER_REFLECT)
                if at is None:
                    val = out[by, bx]
                else:
                    i0, j0, i1, j1, fu, fv = at
                    val = ((1 - fu) * ((1 - fv) * out[i0, j0] + fv * out[i0, j1])
                           + fu * ((1 - fv) * out[i1, j0] + fv * out[i1, j1]))
                self._values[i, idx, c] += weight * val

    def filtered(self) -> tuple[np.ndarray, np.ndarray]:
        """Both images as the eye sees them (XYZ, float64) at the points, ``(n, 3)`` each in the
        points' order (flattened), once every row was pushed."""
        import cv2

        if self._received != self.height:
            raise ValueError(f"SCIELABBands: {self._received} of the page's {self.height} rows pushed")
        values = self._values.astype(np.float64)
        Hc, Wc = self._coarse.shape[1:]
        hy, hx = self.height / Hc, self.width / Wc
        # the coarse Gaussian: the page's, less the box's own variance (a cell of h samples: h**2 / 12)
        ky = _kernel(math.sqrt(2.0 * max(self._sigma ** 2 - hy * hy / 12.0, 1e-6)) / hy).astype(np.float64)
        kx = _kernel(math.sqrt(2.0 * max(self._sigma ** 2 - hx * hx / 12.0, 1e-6)) / hx).astype(np.float64)
        u, v = _cell_position(self._ys, hy, Hc), _cell_position(self._xs, hx, Wc)
        i0, j0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
        i1, j1 = np.minimum(i0 + 1, Hc - 1), np.minimum(j0 + 1, Wc - 1)
        fu, fv = u - i0, v - j0
        for i in range(2):
            mean = self._coarse[i] / self._row_weight[:, None]
            wide = cv2.sepFilter2D(mean, cv2.CV_64F, kx, ky, borderType=cv2.BORDER_REFLECT)
            at = ((1 - fu) * ((1 - fv) * wide[i0, j0] + fv * wide[i0, j1])
                  + fu * ((1 - fv) * wide[i1, j0] + fv * wide[i1, j1]))
            values[i, :, 0] += self._sw * at
        inv = np.linalg.inv(SCIELAB_OPPONENT).T
        return values[0] @ inv, values[1] @ inv

    def difference(self) -> np.ndarray:
        """The S-CIELAB difference at the points (in the shape they were given), once every row was
        pushed."""
        from .cie import xyz_to_lab

        ref, test = self.filtered()
        lab_ref, lab_test = xyz_to_lab(ref, white=self.white), xyz_to_lab(test, white=self.white)
        if self.metric == "cie76":
            de = np.sqrt(((lab_ref - lab_test) ** 2).sum(axis=-1))
        else:
            de = delta_e_2000(lab_ref, lab_test)
        return de.reshape(self.shape)
