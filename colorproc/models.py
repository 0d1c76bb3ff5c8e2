"""Device and perceptual colour models on gamma-encoded sRGB: CMY, CMYK, HSI and YIQ.

All functions take arrays with channels last, ``(..., 3)`` (or ``(..., 4)`` for CMYK), keep float32 as
float32 and float64 as float64, scale integer input from its full range, pass out-of-range values
through unchanged and propagate NaN. The RGB they take and return is the gamma-encoded sRGB that
files hold, as these models are defined on the device signal (R'G'B').
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import _fast32 as F
from . import _kernels as K
from ._array import apply_pixelwise, transform3
from .checks import as_float_image, check_real
from .errors import ImageValueError

__all__ = [
    "rgb_to_cmy",
    "cmy_to_rgb",
    "rgb_to_cmyk",
    "cmyk_to_rgb",
    "InkLimitReport",
    "rgb_to_hsi",
    "hsi_to_rgb",
    "HSIUndefined",
    "rgb_to_yiq",
    "yiq_to_rgb",
    "YIQ_FROM_RGB",
    "RGB_FROM_YIQ",
]

# ----------------------------------------------------------------------------------------------------
# CMY / CMYK


def rgb_to_cmy(image) -> np.ndarray:
    """RGB to CMY: ``C, M, Y = 1 - R, 1 - G, 1 - B``.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Gamma-encoded sRGB. Domain [0, 1] (other values pass through).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Ink coverage C, M, Y (1 = full ink). Range [0, 1] for input in [0, 1].

    Examples
    --------
    >>> rgb_to_cmy([1.0, 0.25, 0.0]).tolist()
    [0.0, 0.75, 1.0]
    """
    arr = as_float_image(image, "image", channels=3)
    return 1.0 - arr


def cmy_to_rgb(image) -> np.ndarray:
    """CMY to RGB: ``R, G, B = 1 - C, 1 - M, 1 - Y`` (the inverse of :func:`rgb_to_cmy`).

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Ink coverage. Domain [0, 1] (other values pass through).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Gamma-encoded sRGB.
    """
    arr = as_float_image(image, "image", channels=3)
    return 1.0 - arr


@dataclass(frozen=True)
class InkLimitReport:
    """What :func:`rgb_to_cmyk` did to honour a total-ink limit.

    Attributes
    ----------
    ink_limit : float or None
        The limit asked for (3.0 = 300 %), or None when no limit was set.
    pixels : int
        Number of pixels converted.
    pixels_over_limit : int
        Pixels whose separation at the requested ``gcr`` exceeded the limit.
    pixels_more_black : int
        Of those, pixels brought under the limit by extra grey-component replacement alone (the
        colour is reproduced exactly, with more K and less C, M, Y).
    pixels_reduced : int
        Pixels that could not be brought under the limit without changing the colour: their chromatic
        inks (and K, if K alone exceeded the limit) were scaled down.
    max_total_before, max_total_after : float
        The highest total ink (sum of C, M, Y, K) before and after limiting (NaN pixels ignored).
    """

    ink_limit: float | None
    pixels: int
    pixels_over_limit: int
    pixels_more_black: int
    pixels_reduced: int
    max_total_before: float
    max_total_after: float


def _separate(cmy: np.ndarray, gcr):
    """CMY to C'M'Y'K with black ``K = gcr * min(C, M, Y)`` and ``X' = (X - K) / (1 - K)``."""
    k = gcr * cmy.min(axis=-1)
    denom = 1.0 - k
    with np.errstate(invalid="ignore", divide="ignore"):
        chroma = (cmy - k[..., None]) / denom[..., None]
    # K = 1 (solid black): the chromatic inks are undefined, use none
    chroma = np.where((denom == 0)[..., None], 0.0, chroma)
    return chroma, k


def rgb_to_cmyk(
    image,
    *,
    gcr: float = 1.0,
    ink_limit: float | None = None,
    return_report: bool = False,
):
    """RGB to CMYK with grey-component replacement and an optional total-ink limit.

    With ``C, M, Y = 1 - R, 1 - G, 1 - B``, black is generated as ``K = gcr * min(C, M, Y)`` and the
    chromatic inks become ``X' = (X - K) / (1 - K)`` (``X' = 0`` where ``K = 1``), so that
    :func:`cmyk_to_rgb`, ``R = (1 - C') (1 - K)``, returns the input for every ``gcr``.
    ``gcr=1`` is full grey-component replacement (the naive separation of colour-science's
    ``CMY_to_CMYK``); ``gcr=0`` prints with C, M, Y only.

    With ``ink_limit`` (for example 3.0 for 300 %), every pixel whose total ``C'+M'+Y'+K`` exceeds the
    limit is first given more black (extra grey-component replacement, found by bisection between
    ``gcr`` and full replacement, just enough to meet the limit; it keeps the colour exactly); pixels that still exceed it even at full
    replacement get their chromatic inks scaled down to meet the limit (and K clipped to the limit if K
    alone exceeds it), which changes their colour. The limit holds on every pixel afterwards.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Gamma-encoded sRGB. Domain [0, 1]; values outside give inks outside [0, 1], passed through.
    gcr : float
        Grey-component replacement in [0, 1].
    ink_limit : float, optional
        Maximum total ink per pixel, in [0, 4] (1 = 100 %).
    return_report : bool
        Also return an :class:`InkLimitReport`.

    Returns
    -------
    cmyk : numpy.ndarray, shape (..., 4)
        Ink coverage C, M, Y, K (1 = full ink), range [0, 1] for input in [0, 1].
    report : InkLimitReport
        Only with ``return_report=True``.

    Examples
    --------
    >>> rgb_to_cmyk([0.5, 0.25, 0.25]).round(6).tolist()
    [0.0, 0.5, 0.5, 0.5]
    >>> rgb_to_cmyk([0.5, 0.25, 0.25], gcr=0).tolist()
    [0.5, 0.75, 0.75, 0.0]
    """
    arr = as_float_image(image, "image", channels=3)
    gcr = check_real(gcr, "gcr")
    if not 0.0 <= gcr <= 1.0:
        raise ImageValueError(f"gcr: expected a value in [0, 1], got {gcr}")
    if ink_limit is not None:
        ink_limit = check_real(ink_limit, "ink_limit")
        if not 0.0 < ink_limit <= 4.0:
            raise ImageValueError(f"ink_limit: expected a total ink in (0, 4] (1 = 100 %), got {ink_limit}")
    # separate in float64 (X' = (X - K) / (1 - K) amplifies float32 rounding in dark colours), store once
    cmy = 1.0 - arr.astype(np.float64)
    chroma, k = _separate(cmy, gcr)
    total = chroma.sum(axis=-1) + k
    finite = np.isfinite(total)
    max_before = float(total[finite].max()) if finite.any() else float("nan")
    n_over = n_black = n_reduced = 0
    if ink_limit is not None:
        over = finite & (total > ink_limit)
        n_over = int(np.count_nonzero(over))
        if n_over:
            sub = cmy[over]
            full_chroma, full_k = _separate(sub, 1.0)
            full_total = full_chroma.sum(axis=-1) + full_k
            fixable = full_total <= ink_limit
            # bisection on gcr in [gcr, 1] for the fixable pixels: just enough replacement for the limit
            lo = np.full(sub.shape[0], gcr)
            hi = np.ones(sub.shape[0])
            for _ in range(48):
                mid = 0.5 * (lo + hi)
                c_mid, k_mid = _separate(sub, mid)
                ok = c_mid.sum(axis=-1) + k_mid <= ink_limit
                hi = np.where(ok, mid, hi)
                lo = np.where(ok, lo, mid)
            new_chroma, new_k = _separate(sub, hi)
            # pixels that full replacement cannot fix: scale the chromatic inks (and K) down
            bad = ~fixable
            if bad.any():
                kb = np.minimum(full_k[bad], ink_limit)
                cb = full_chroma[bad]
                room = ink_limit - kb
                csum = cb.sum(axis=-1)
                with np.errstate(invalid="ignore", divide="ignore"):
                    s = np.where(csum > 0, np.minimum(1.0, room / csum), 0.0)
                # a hair under the limit so that rounding of the sum never exceeds it
                new_chroma[bad] = cb * (s * (1.0 - 1e-12))[:, None]
                new_k[bad] = kb
            n_black = int(np.count_nonzero(fixable))
            n_reduced = int(np.count_nonzero(bad))
            chroma[over] = new_chroma
            k[over] = new_k
    chroma = chroma.astype(arr.dtype, copy=False)
    k = k.astype(arr.dtype, copy=False)
    if n_over:
        # float32 rounding of the stored inks may exceed the limit by an ulp: trim the largest ink
        for _ in range(8):
            total = chroma.astype(np.float64).sum(axis=-1) + k
            still = np.isfinite(total) & (total > ink_limit)
            if not still.any():
                break
            excess = total[still] - ink_limit
            cm = np.concatenate([chroma[still], k[still][:, None]], axis=-1)
            j = np.argmax(cm, axis=-1)
            rows = np.arange(cm.shape[0])
            trimmed = (cm[rows, j].astype(np.float64) - excess).astype(arr.dtype)
            cm[rows, j] = np.nextafter(trimmed, arr.dtype.type(-np.inf))
            chroma[still] = cm[:, :3]
            k[still] = cm[:, 3]
    out = np.concatenate([chroma, k[..., None]], axis=-1).astype(arr.dtype, copy=False)
    if not return_report:
        return out
    total = chroma.astype(np.float64).sum(axis=-1) + k
    finite_after = np.isfinite(total)
    report = InkLimitReport(
        ink_limit=ink_limit,
        pixels=int(np.prod(arr.shape[:-1])),
        pixels_over_limit=n_over,
        pixels_more_black=n_black,
        pixels_reduced=n_reduced,
        max_total_before=max_before,
        max_total_after=float(total[finite_after].max()) if finite_after.any() else float("nan"),
    )
    return out, report


def cmyk_to_rgb(image) -> np.ndarray:
    """CMYK to RGB: ``R = (1 - C) (1 - K)``, likewise G with M and B with Y.

    The inverse of :func:`rgb_to_cmyk` for every ``gcr`` (ink-limited pixels that had to be reduced
    come back as the printable colour, not the original).

    Parameters
    ----------
    image : array_like, shape (..., 4)
        Ink coverage C, M, Y, K. Domain [0, 1] (other values pass through).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Gamma-encoded sRGB.
    """
    arr = as_float_image(image, "image", channels=4)
    return (1.0 - arr[..., :3]) * (1.0 - arr[..., 3:4])


# ----------------------------------------------------------------------------------------------------
# HSI


class HSIUndefined(NamedTuple):
    """Where HSI components are undefined (both reported as 0 by :func:`rgb_to_hsi`).

    hue : bool array, shape (...)
        Greys, including black and white (R = G = B): no hue.
    saturation : bool array, shape (...)
        Black (I = 0): no saturation.
    """

    hue: np.ndarray
    saturation: np.ndarray


def rgb_to_hsi(image, *, return_undefined: bool = False):
    """RGB to HSI (hue, saturation, intensity), the Gonzalez-Woods model of the syllabus.

    ``I = (R + G + B) / 3``, ``S = 1 - min(R, G, B) / I`` and the circular hue measured from red
    towards green, computed as ``H = atan2(sqrt(3) (G - B), 2R - G - B) / 2 pi`` (mod 1), which is the
    same angle as Gonzalez and Woods' ``arccos`` form but exact near hue 0 (its round trip is about
    10^4 times more precise). On greys the hue, and at black the saturation, are undefined; both are
    returned as 0 there and ``return_undefined=True`` also returns masks of where they are.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Gamma-encoded sRGB. Domain [0, 1] (other values pass through).
    return_undefined : bool
        Also return an :class:`HSIUndefined` with the masks.

    Returns
    -------
    hsi : numpy.ndarray, shape (..., 3)
        H in [0, 1) as a fraction of a full turn (0 red, 1/3 green, 2/3 blue), S in [0, 1], I in [0, 1].
    undefined : HSIUndefined
        Only with ``return_undefined=True``.

    Examples
    --------
    >>> rgb_to_hsi([0.0, 1.0, 0.0]).round(6).tolist()
    [0.333333, 1.0, 0.333333]
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        out = apply_pixelwise(F.rgb_to_hsi, arr, 3, F.ATAN_C)
    else:
        out = apply_pixelwise(K.rgb_to_hsi, arr, 3)
    if not return_undefined:
        return out
    grey = (arr[..., 0] == arr[..., 1]) & (arr[..., 1] == arr[..., 2])
    black = out[..., 2] == 0
    return out, HSIUndefined(hue=grey, saturation=black)


def hsi_to_rgb(image) -> np.ndarray:
    """HSI to RGB, the inverse of :func:`rgb_to_hsi` (Gonzalez and Woods' sector formulas).

    In the sector of hue ``u`` (turned to radians within its 120 degree sector) the minimum component
    is ``I (1 - S)``, the leading one ``I (1 + S cos u / cos(60 deg - u))`` and the third makes the sum
    ``3 I``. Hue wraps (1.25 means 0.25, -0.25 means 0.75).

    Parameters
    ----------
    image : array_like, shape (..., 3)
        H as a fraction of a turn (any real value), S and I in [0, 1]. About 31 % of that box lies
        outside the RGB cube: such triples give RGB outside [0, 1], passed through.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Gamma-encoded sRGB.
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return apply_pixelwise(F.hsi_to_rgb, arr, 3, F.SIN_C, F.COS_C)
    return apply_pixelwise(K.hsi_to_rgb, arr, 3)


# ----------------------------------------------------------------------------------------------------
# YIQ

#: RGB to YIQ: the syllabus' luminance weights and the NTSC (FCC 1953) I and Q rows, whose entries sum
#: to exactly zero, so that greys have I = Q = 0.
YIQ_FROM_RGB = np.array(
    [
        [0.299, 0.587, 0.114],
        [0.596, -0.274, -0.322],
        [0.211, -0.523, 0.312],
    ]
)
#: YIQ to RGB by exact inversion (not a rounded published table).
RGB_FROM_YIQ = np.linalg.inv(YIQ_FROM_RGB)
YIQ_FROM_RGB.setflags(write=False)
RGB_FROM_YIQ.setflags(write=False)


def rgb_to_yiq(image) -> np.ndarray:
    """RGB to YIQ (NTSC luminance, in-phase, quadrature).

    ``Y = 0.299 R + 0.587 G + 0.114 B``, ``I = 0.596 R - 0.274 G - 0.322 B``,
    ``Q = 0.211 R - 0.523 G + 0.312 B`` (:data:`YIQ_FROM_RGB`). scikit-image's ``rgb2yiq`` uses
    six-decimal I and Q rows (0.595716, -0.274453, -0.321263; 0.211456, -0.522591, 0.311135): I and Q
    differ from it by up to 1.2e-3 on the RGB cube, and its Q row sums to -1e-8.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Gamma-encoded sRGB. Domain [0, 1].

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Y in [0, 1], I in [-0.596, 0.596], Q in [-0.523, 0.523] for input in [0, 1].

    Examples
    --------
    >>> y, i, q = rgb_to_yiq([1.0, 1.0, 1.0])
    >>> round(float(y), 12), abs(float(i)) < 1e-15, abs(float(q)) < 1e-15
    (1.0, True, True)
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return transform3(arr, YIQ_FROM_RGB)
    return apply_pixelwise(K.matrix3, arr, 3, YIQ_FROM_RGB)


def yiq_to_rgb(image) -> np.ndarray:
    """YIQ to RGB with the exact inverse of :data:`YIQ_FROM_RGB` (first column exactly (1, 1, 1) to
    rounding, so adding dY to Y adds dY to R, G and B).

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Y, I, Q. Any values (those outside the image of the RGB cube give RGB outside [0, 1]).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Gamma-encoded sRGB.
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return transform3(arr, RGB_FROM_YIQ)
    return apply_pixelwise(K.matrix3, arr, 3, RGB_FROM_YIQ)
