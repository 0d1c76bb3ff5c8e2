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

__all__ = ["delta_e_2000", "scielab", "scielab_filter", "samples_per_degree", "SCIELAB_FILTERS",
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
