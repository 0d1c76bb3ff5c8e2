"""Histogram equalisation of luminance only, as the syllabus prescribes for colour images.

Equalising each of R, G and B separately changes the colours (on ``skimage.data.coffee()`` the hue
moves by 85 degrees on average). :func:`equalize` instead equalises one lightness channel and keeps
the chromatic ones:

``space="yiq"`` (default)
    Y of YIQ. Since the first column of the YIQ-to-RGB matrix is (1, 1, 1), replacing Y by Y' adds
    ``Y' - Y`` to each of R, G and B: I and Q, hence the YIQ hue ``atan2(Q, I)``, are unchanged until
    a channel leaves [0, 1].
``space="hsi"``
    I of HSI (H and S kept).
``space="lab"``
    L* of CIE Lab (a*, b* kept).
``space="rgb"``
    Each channel on its own, for comparison: it shifts hue.

Raising the lightness of a saturated colour can push it out of the RGB cube. ``gamut="scale"`` (the
default) moves such a pixel towards the grey of the same new lightness until it fits, which keeps its
YIQ hue (or HSI hue) and lightness and lowers its saturation; ``gamut="clip"`` clips each channel, which
keeps the channels that fit and shifts hue; ``gamut="none"`` returns the values as they are (outside
[0, 1]). In every case the fraction of pixels that left the gamut is reported.

``method="clahe"`` equalises the same channel adaptively (contrast-limited adaptive histogram
equalisation, scikit-image's implementation, on the same channel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import cie, models
from .checks import as_float_image, check_choice, check_int, check_real
from .errors import ImageValueError
from .jit import njit
from .parallel import BATCH, run_over

__all__ = ["equalize", "equalize_channel", "Equalization", "EqualizeReport", "EQUALIZE_SPACES"]

EQUALIZE_SPACES = ("yiq", "hsi", "lab", "rgb")
_GAMUTS = ("scale", "clip", "none")
_METHODS = ("global", "clahe")
_ALIASES = {"histogram": "global", "he": "global", "adaptive": "clahe", "y": "yiq", "luma": "yiq",
            "intensity": "hsi", "cielab": "lab", "l": "lab", "per-channel": "rgb"}

_YW = models.YIQ_FROM_RGB[0]


@dataclass(frozen=True)
class EqualizeReport:
    """What :func:`equalize` did.

    Attributes
    ----------
    space, method, gamut : str
        The choices made.
    pixels : int
        Number of pixels.
    pixels_out_of_gamut : int
        Pixels with a channel outside [0, 1] after equalisation, before gamut handling.
    fraction_out_of_gamut : float
        ``pixels_out_of_gamut / pixels``.
    """

    space: str
    method: str
    gamut: str
    pixels: int
    pixels_out_of_gamut: int
    fraction_out_of_gamut: float


# ----------------------------------------------------------------------------------------------------
# kernels


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _histogram_range(rgb, w, bins, lo, hi):  # pragma: no cover - compiled
    """Histogram of Y = w . rgb over ``bins`` levels centred on k / (bins - 1), pixels ``lo .. hi - 1``
    of an (N, 3) input."""
    hist = np.zeros(bins, dtype=np.int64)
    top = bins - 1
    for i in range(lo, hi):
        y = w[0] * rgb[i, 0] + w[1] * rgb[i, 1] + w[2] * rgb[i, 2]
        k = int(y * top + 0.5)
        k = min(max(k, 0), top)
        hist[k] += 1
    return hist


def _luma_histogram(rgb, w, bins):
    """Histogram of Y = w . rgb over ``bins`` levels (see :func:`_histogram_range`), over threads."""
    parts = []
    run_over(rgb.shape[0], lambda a, b: parts.append(_histogram_range(rgb, w, bins, a, b)), smallest=BATCH)
    return np.sum(parts, axis=0) if parts else np.zeros(bins, np.int64)


def _apply_luma_shift(rgb, out, w, scale, lut, gamut):
    """out = rgb + (T(Y) - Y) (1, 1, 1), T the piecewise-linear map through ``lut``; ``rgb`` is
    multiplied by ``scale`` on load (``w`` already includes it); gamut handling 0 scale, 1 clip,
    2 none (:func:`_shift_range`, over threads). Returns the number of pixels that left [0, 1]."""
    top = lut.shape[0] - 1
    counts = []
    run_over(rgb.shape[0], lambda a, b: counts.append(_shift_range(rgb, out, w, scale, lut, gamut, top, a, b)),
             smallest=BATCH)
    return int(sum(counts))


@njit(cache=True, nogil=True)
def _shift_range(rgb, out, w, scale, lut, gamut, top, lo, hi):
    """Pixels ``lo .. hi - 1`` of :func:`_apply_luma_shift`; returns how many left [0, 1]."""
    count = 0
    for i in range(lo, hi):
        r = rgb[i, 0] * scale
        g = rgb[i, 1] * scale
        b = rgb[i, 2] * scale
        y = w[0] * rgb[i, 0] + w[1] * rgb[i, 1] + w[2] * rgb[i, 2]
        t = y * top
        if t <= 0.0:
            yn = lut[0]
        elif t >= top:
            yn = lut[top]
        else:
            k = int(t)
            f = t - k
            yn = lut[k] + f * (lut[k + 1] - lut[k])
        d = yn - y
        r += d
        g += d
        b += d
        mn = min(r, min(g, b))
        mx = max(r, max(g, b))
        if mn < 0.0 or mx > 1.0:
            count += 1
            if gamut == 0:
                # towards the grey (yn, yn, yn), which has the same Y, until every channel fits
                s = 1.0
                if mx > 1.0:
                    s = min(s, (1.0 - yn) / (mx - yn))
                if mn < 0.0:
                    s = min(s, yn / (yn - mn))
                # the clamps remove rounding residue only (|residue| < 1e-15)
                r = min(max(yn + s * (r - yn), 0.0), 1.0)
                g = min(max(yn + s * (g - yn), 0.0), 1.0)
                b = min(max(yn + s * (b - yn), 0.0), 1.0)
            elif gamut == 1:
                r = min(max(r, 0.0), 1.0)
                g = min(max(g, 0.0), 1.0)
                b = min(max(b, 0.0), 1.0)
        out[i, 0] = r
        out[i, 1] = g
        out[i, 2] = b
    return count


# ----------------------------------------------------------------------------------------------------
# the channel mapping


def _equalization_lut(hist: np.ndarray) -> np.ndarray:
    """Map of each histogram level to its equalised value in [0, 1] (OpenCV's rule: the first
    occupied level goes to 0, the last to 1)."""
    cdf = np.cumsum(hist, dtype=np.float64)
    total = cdf[-1]
    first = cdf[np.flatnonzero(hist)[0]]
    if total == first:  # a single level: nothing to spread
        levels = np.arange(hist.size) / (hist.size - 1)
        return levels.astype(np.float64)
    return np.clip((cdf - first) / (total - first), 0.0, 1.0)


def _levels_histogram(values: np.ndarray, bins: int) -> np.ndarray:
    k = np.clip(np.rint(values * (bins - 1)), 0, bins - 1).astype(np.intp)
    return np.bincount(k.ravel(), minlength=bins)


def _map_through(values: np.ndarray, lut: np.ndarray) -> np.ndarray:
    centres = np.linspace(0.0, 1.0, lut.size)
    return np.interp(values, centres, lut)


def equalize_channel(channel, *, bins: int = 256, method: str = "global", clip_limit: float = 0.01,
                     tiles: int | tuple[int, int] = 8) -> np.ndarray:
    """Equalise the histogram of one channel with values in [0, 1].

    Global equalisation uses ``bins`` levels centred on ``k / (bins - 1)`` and maps each value through
    the cumulative histogram, interpolated linearly between levels (for 8-bit data and 256 bins this
    is :func:`cv2.equalizeHist` before its rounding). CLAHE is scikit-image's ``equalize_adapthist``
    with a kernel of the image size divided by ``tiles``.

    Parameters
    ----------
    channel : array_like, shape (H, W)
        Values in [0, 1]; finite.
    bins : int
        Histogram levels (2 to 65536).
    method : {"global", "clahe"}
    clip_limit : float
        CLAHE: the contrast limit, as scikit-image's ``equalize_adapthist`` defines it.
    tiles : int or (int, int)
        CLAHE: the number of tiles along each axis, at most the image's size (a larger number is
        taken as the size).

    Returns
    -------
    numpy.ndarray, shape (H, W)
        Equalised values in [0, 1], same float dtype.
    """
    arr = as_float_image(channel, "channel", allow_nan=False)
    method = _choice(method, _METHODS, "method")
    bins = check_int(bins, "bins", 2, 65536)
    if method == "global":
        lut = _equalization_lut(_levels_histogram(arr, bins))
        return _map_through(arr, lut).astype(arr.dtype, copy=False)
    return _clahe(arr, clip_limit, tiles).astype(arr.dtype, copy=False)


def _clahe(arr: np.ndarray, clip_limit: float, tiles) -> np.ndarray:
    import skimage.exposure

    if arr.ndim != 2:
        raise ImageValueError(f"channel: CLAHE needs a 2-D channel, got shape {arr.shape}")
    clip_limit = check_real(clip_limit, "clip_limit")
    if not 0 < clip_limit <= 1:
        raise ImageValueError(f"clip_limit: expected a fraction in (0, 1], got {clip_limit}")
    pair = (tiles, tiles) if np.isscalar(tiles) else tuple(tiles)
    if len(pair) != 2:
        raise ImageValueError(f"tiles: expected an integer or a (rows, columns) pair, got {tiles!r}")
    # at most one tile per pixel row or column: the default 8 works on images smaller than 8 x 8
    ty, tx = (min(check_int(t, "tiles", 1, 1 << 20), n) for t, n in zip(pair, arr.shape))
    # scikit-image's float implementation (OpenCV's is 8/16-bit only and its clip limit is relative to
    # the bin count, so a 16-bit quantisation would change the meaning of the limit)
    kernel = (max(1, arr.shape[0] // ty), max(1, arr.shape[1] // tx))
    return skimage.exposure.equalize_adapthist(
        np.clip(arr, 0.0, 1.0), kernel_size=kernel, clip_limit=clip_limit, nbins=256
    )


def _choice(value, valid, what):
    return check_choice(value, valid, what, aliases={k: v for k, v in _ALIASES.items() if v in valid},
                        error=ImageValueError)


# ----------------------------------------------------------------------------------------------------
# public entry point


def equalize(
    image,
    space: str = "yiq",
    *,
    method: str = "global",
    gamut: str = "scale",
    bins: int = 256,
    clip_limit: float = 0.01,
    tiles: int | tuple[int, int] = 8,
    dtype=None,
    return_report: bool = False,
):
    """Equalise the histogram of an image's lightness, keeping its chromaticity.

    Parameters
    ----------
    image : array_like, shape (H, W, 3) or (H, W)
        Gamma-encoded sRGB (or grey) in [0, 1]; integer images are scaled from their full range.
        Must be finite. An alpha channel is not accepted: separate it first.
    space : {"yiq", "hsi", "lab", "rgb"}
        The channel to equalise: Y (YIQ), I (HSI), L* (Lab), or each of R, G, B (shifts hue).
    method : {"global", "clahe"}
        Global histogram equalisation, or contrast-limited adaptive equalisation.
    gamut : {"scale", "clip", "none"}
        What to do with pixels pushed outside [0, 1]; see the module documentation.
    bins : int
        Histogram levels for global equalisation (256 matches 8-bit data level for level).
    clip_limit, tiles
        CLAHE parameters (see :func:`equalize_channel`).
    dtype : numpy.float32 or numpy.float64, optional
        Output dtype. By default float input keeps its dtype and 8- or 16-bit unsigned (and bool)
        images give float32, which represents their levels exactly and halves the memory of float64.
    return_report : bool
        Also return an :class:`EqualizeReport`.

    Returns
    -------
    out : numpy.ndarray
        Same shape; values in [0, 1] unless ``gamut="none"``.
    report : EqualizeReport
        Only with ``return_report=True``.
    """
    space = _choice(space, EQUALIZE_SPACES, "space")
    method = _choice(method, _METHODS, "method")
    gamut = _choice(gamut, _GAMUTS, "gamut")
    u8_input = isinstance(image, np.ndarray) and image.dtype == np.uint8
    int_input = isinstance(image, np.ndarray) and image.dtype.kind in "ub" and image.dtype.itemsize <= 2
    # a contiguous 8-bit RGB image equalised on Y is read as it is by the kernels: its float64 copy
    # (8 bytes a sample, and a pass to check it) would cost more than the equalisation itself
    raw_u8 = (u8_input and image.ndim == 3 and image.shape[-1] == 3 and image.size > 0
              and image.flags.c_contiguous and space == "yiq" and method == "global")
    arr = None if raw_u8 else as_float_image(image, "image", allow_nan=False, ndim=(2, 3))
    shape = image.shape if raw_u8 else arr.shape
    if len(shape) == 3 and shape[-1] != 3:
        raise ImageValueError(
            f"image: expected (H, W) grey or (H, W, 3) RGB, got shape {shape}"
            + (" (drop or composite the alpha channel first)" if shape[-1] == 4 else "")
        )
    if dtype is not None:
        out_dtype = np.dtype(dtype)
    else:
        # 8- and 16-bit images come back as float32, which holds their levels exactly (as read_image
        # returns them); float input keeps its dtype
        out_dtype = np.dtype(np.float32) if int_input else arr.dtype  # (arr is None only for uint8)
    if out_dtype not in (np.float32, np.float64):
        raise ImageValueError(f"dtype: expected float32 or float64, got {out_dtype}")
    kw = dict(bins=bins, method=method, clip_limit=clip_limit, tiles=tiles)
    n_pixels = int(np.prod(shape[:2]))

    if len(shape) == 2:  # grey: every space reduces to equalising the values
        out = equalize_channel(arr, **kw).astype(out_dtype, copy=False)
        return _finish(out, return_report, space, method, gamut, n_pixels, 0)

    if space == "rgb":
        out = np.stack([equalize_channel(arr[..., c], **kw) for c in range(3)], axis=-1)
        return _finish(out.astype(out_dtype, copy=False), return_report, space, method, gamut, n_pixels, 0)

    if space == "yiq":
        g = _GAMUTS.index(gamut)
        if method == "global":
            bins = check_int(bins, "bins", 2, 65536)
            # 8-bit images are read as they are (scaled by 1/255 inside the kernels): no float copy
            flat = (image if raw_u8 else np.ascontiguousarray(arr)).reshape(-1, 3)
            scale = 1.0 / 255.0 if raw_u8 else 1.0
            lut = _equalization_lut(_luma_histogram(flat, _YW * scale, int(bins)))
            out = np.empty(flat.shape, dtype=out_dtype)
            n_out = _apply_luma_shift(flat, out, _YW * scale, scale, lut, g)
            out = out.reshape(shape)
        else:
            y = models.rgb_to_yiq(arr)[..., 0]
            y_new = equalize_channel(y, **kw)
            out, n_out = _gamut_towards(arr.astype(np.float64) + (y_new - y)[..., None], y_new, gamut)
            out = out.astype(out_dtype, copy=False)
        return _finish(out, return_report, space, method, gamut, n_pixels, n_out)

    if space == "hsi":
        hsi = models.rgb_to_hsi(arr)
        hsi[..., 2] = equalize_channel(hsi[..., 2], **kw)
        rgb = models.hsi_to_rgb(hsi)
        grey = hsi[..., 2]
    else:  # lab
        lab = cie.rgb_to_lab(arr)
        lab[..., 0] = 100.0 * equalize_channel(lab[..., 0] / 100.0, **kw)
        rgb = cie.lab_to_rgb(lab)
        grey = cie.lab_to_rgb(np.stack([lab[..., 0], np.zeros_like(lab[..., 0]), np.zeros_like(lab[..., 0])], -1))[..., 0]
    rgb, n_out = _gamut_towards(rgb, grey, gamut)
    return _finish(rgb.astype(out_dtype, copy=False), return_report, space, method, gamut, n_pixels, n_out)


class Equalization:
    """Global luminance equalisation over bands of rows, in two passes, for images too large to hold.

    Pass 1: :meth:`add` every band (the lightness histogram is summed); pass 2: :meth:`apply` every
    band (each pixel mapped through the page's equalisation). The result equals
    :func:`equalize` of the whole image with ``method="global"``, value for value: the histogram is a
    sum over pixels and the mapping is per pixel.

    Parameters
    ----------
    space : {"yiq", "hsi", "lab"}
        The lightness channel, as for :func:`equalize`.
    gamut : {"scale", "clip", "none"}
        As for :func:`equalize`.
    bins : int
        Histogram levels (2 to 65536).

    Attributes
    ----------
    pixels, pixels_out_of_gamut : int
        Pixels added, and pixels pushed outside [0, 1] by the bands applied so far.
    """

    def __init__(self, space: str = "yiq", *, gamut: str = "scale", bins: int = 256):
        self.space = _choice(space, ("yiq", "hsi", "lab"), "space")
        self.gamut = _choice(gamut, _GAMUTS, "gamut")
        self.bins = check_int(bins, "bins", 2, 65536)
        self._hist = np.zeros(self.bins, dtype=np.int64)
        self._lut = None
        self.pixels = 0
        self.pixels_out_of_gamut = 0

    @staticmethod
    def _rgb(band) -> np.ndarray:
        arr = as_float_image(band, "band", allow_nan=False, channels=3)
        if arr.ndim != 3:
            raise ImageValueError(f"band: expected (rows, W, 3) RGB, got shape {arr.shape}")
        return arr

    def _lightness(self, arr):
        if self.space == "hsi":
            hsi = models.rgb_to_hsi(arr)
            return hsi, hsi[..., 2]
        lab = cie.rgb_to_lab(arr)
        return lab, lab[..., 0] / 100.0

    def add(self, band) -> None:
        """Pass 1: count the lightness of a band ``(rows, W, 3)`` of gamma-encoded sRGB."""
        if self._lut is not None:
            raise ImageValueError("Equalization.add: the bands are being applied; add every band first")
        arr = self._rgb(band)
        if self.space == "yiq":
            self._hist += _luma_histogram(np.ascontiguousarray(arr).reshape(-1, 3), _YW, self.bins)
        else:
            self._hist += _levels_histogram(self._lightness(arr)[1], self.bins)
        self.pixels += arr.shape[0] * arr.shape[1]

    def apply(self, band) -> np.ndarray:
        """Pass 2: the equalised band (same shape and float dtype)."""
        if self.pixels == 0:
            raise ImageValueError("Equalization.apply: no band was added")
        if self._lut is None:
            self._lut = _equalization_lut(self._hist)
        arr = self._rgb(band)
        if self.space == "yiq":
            flat = np.ascontiguousarray(arr).reshape(-1, 3)
            out = np.empty(flat.shape, dtype=arr.dtype)
            self.pixels_out_of_gamut += _apply_luma_shift(flat, out, _YW, 1.0, self._lut, _GAMUTS.index(self.gamut))
            return out.reshape(arr.shape)
        values, light = self._lightness(arr)
        mapped = _map_through(light, self._lut).astype(light.dtype, copy=False)
        if self.space == "hsi":
            values[..., 2] = mapped
            rgb, grey = models.hsi_to_rgb(values), values[..., 2]
        else:
            values[..., 0] = 100.0 * mapped
            L = values[..., 0]
            rgb = cie.lab_to_rgb(values)
            grey = cie.lab_to_rgb(np.stack([L, np.zeros_like(L), np.zeros_like(L)], -1))[..., 0]
        rgb, n_out = _gamut_towards(rgb, grey, self.gamut)
        self.pixels_out_of_gamut += n_out
        return rgb.astype(arr.dtype, copy=False)

    def report(self) -> EqualizeReport:
        """What the equalisation did, over the bands applied."""
        return EqualizeReport(space=self.space, method="global", gamut=self.gamut, pixels=self.pixels,
                              pixels_out_of_gamut=self.pixels_out_of_gamut,
                              fraction_out_of_gamut=self.pixels_out_of_gamut / max(1, self.pixels))


def _gamut_towards(rgb: np.ndarray, grey: np.ndarray, gamut: str):
    mn = rgb.min(axis=-1)
    mx = rgb.max(axis=-1)
    bad = (mn < 0) | (mx > 1)
    n_out = int(np.count_nonzero(bad))
    if gamut == "clip":
        rgb = np.clip(rgb, 0.0, 1.0)
    elif gamut == "scale" and n_out:
        c = np.clip(grey[bad], 0.0, 1.0)[..., None]
        hi, lo = mx[bad][..., None], mn[bad][..., None]
        with np.errstate(divide="ignore", invalid="ignore"):
            s_hi = np.where(hi > 1, (1 - c) / (hi - c), 1.0)
            s_lo = np.where(lo < 0, c / (c - lo), 1.0)
        s = np.clip(np.minimum(s_hi, s_lo), 0.0, 1.0)
        rgb = rgb.copy()
        rgb[bad] = np.clip(c + s * (rgb[bad] - c), 0.0, 1.0)  # clip only removes rounding residue
    return rgb, n_out


def _finish(out, return_report, space, method, gamut, n_pixels, n_out):
    if not return_report:
        return out
    return out, EqualizeReport(
        space=space, method=method, gamut=gamut, pixels=n_pixels,
        pixels_out_of_gamut=n_out, fraction_out_of_gamut=n_out / n_pixels,
    )
