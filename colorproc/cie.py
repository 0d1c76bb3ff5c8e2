"""CIE colour spaces: XYZ (from sRGB, D65), xyY chromaticity and CIE 1976 L*a*b*.

The sRGB to XYZ matrix is derived from the sRGB primaries (0.64, 0.33), (0.30, 0.60), (0.15, 0.06) and
the D65 chromaticity (0.3127, 0.3290) in float64, and its inverse is computed by exact inversion, so the
round trip is exact to rounding. Other libraries use rounded tables: scikit-image and OpenCV a
six-decimal one (XYZ from scikit-image's ``rgb2xyz`` differs from ours by up to 3.2e-4 on the RGB
cube; OpenCV's ``COLOR_RGB2XYZ`` moreover applies the matrix to the encoded values, without decoding),
colour-science the four-decimal IEC 61966-2-1 one (entries within 1e-4 of ours) with a separately
rounded inverse (its round trip is off by 3.0e-4). The D65 white used by Lab is the image of RGB white under the same matrix
(:data:`D65_WHITE`), so white is exactly L = 100, a = b = 0.

XYZ is scaled so that Y of the sRGB white is 1 (not 100).
"""

from __future__ import annotations

import numpy as np

from . import _fast32 as F
from . import _kernels as K
from ._array import apply_pixelwise, transform3
from .checks import as_float_image
from .errors import ImageValueError

__all__ = [
    "rgb_to_xyz",
    "xyz_to_rgb",
    "linear_rgb_to_xyz",
    "xyz_to_linear_rgb",
    "xyz_to_xyy",
    "xyy_to_xyz",
    "xyz_to_lab",
    "lab_to_xyz",
    "rgb_to_lab",
    "lab_to_rgb",
    "XYZ_FROM_LINEAR_RGB",
    "LINEAR_RGB_FROM_XYZ",
    "REC709_LUMA",
    "D65_WHITE",
    "D65_XY",
    "D50_XY",
    "D50_WHITE",
    "BRADFORD",
    "XYZ_D65_FROM_D50",
    "XYZ_D50_FROM_D65",
    "lab_d50_to_xyz_d65",
    "xyz_d65_to_lab_d50",
]

D65_XY = (0.3127, 0.3290)
_PRIMARIES_XY = ((0.64, 0.33), (0.30, 0.60), (0.15, 0.06))


def _rgb_to_xyz_matrix(primaries, white_xy) -> np.ndarray:
    def xyz(x, y):
        return np.array([x / y, 1.0, (1.0 - x - y) / y])

    p = np.stack([xyz(*c) for c in primaries], axis=1)
    s = np.linalg.solve(p, xyz(*white_xy))
    return p * s[None, :]


#: Linear sRGB to XYZ (D65, Y of white = 1), derived from the primaries and D65 chromaticity.
XYZ_FROM_LINEAR_RGB = _rgb_to_xyz_matrix(_PRIMARIES_XY, D65_XY)
#: Its exact inverse.
LINEAR_RGB_FROM_XYZ = np.linalg.inv(XYZ_FROM_LINEAR_RGB)
#: XYZ of sRGB white under :data:`XYZ_FROM_LINEAR_RGB`, summed in the order the kernels use, so that
#: RGB white maps onto it bit for bit.
D65_WHITE = np.array([(m[0] + m[1]) + m[2] for m in XYZ_FROM_LINEAR_RGB])
#: Rec. 709 luminance weights of linear RGB as the standard publishes them (four decimals; the Y row of
#: :data:`XYZ_FROM_LINEAR_RGB` within 5e-5): the luminance that renders' errors are measured in.
REC709_LUMA = np.array([0.2126, 0.7152, 0.0722])
for _a in (XYZ_FROM_LINEAR_RGB, LINEAR_RGB_FROM_XYZ, D65_WHITE, REC709_LUMA):
    _a.setflags(write=False)


def _white(white) -> np.ndarray:
    if white is None:
        return D65_WHITE
    w = np.asarray(white, dtype=np.float64)
    if w.shape != (3,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ImageValueError(f"white: expected three positive finite XYZ values, got {white!r}")
    return w


def rgb_to_xyz(image) -> np.ndarray:
    """Gamma-encoded sRGB to CIE XYZ (D65): decode the sRGB transfer function, then apply
    :data:`XYZ_FROM_LINEAR_RGB`.

    float32 input is computed in float32 with the vectorised power of :func:`colorproc.srgb_to_linear`.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Gamma-encoded sRGB. Domain [0, 1] (other values pass through).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        X, Y, Z with Y = 1 for white; X in [0, 0.9505], Y in [0, 1], Z in [0, 1.089] for input in
        [0, 1].

    Examples
    --------
    >>> rgb_to_xyz([1.0, 1.0, 1.0]).round(5).tolist()
    [0.95046, 1.0, 1.08906]
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return apply_pixelwise(F.srgb_to_xyz, arr, 3, XYZ_FROM_LINEAR_RGB)
    return apply_pixelwise(K.srgb_to_xyz, arr, 3, XYZ_FROM_LINEAR_RGB)


def xyz_to_rgb(image) -> np.ndarray:
    """CIE XYZ (D65) to gamma-encoded sRGB: :data:`LINEAR_RGB_FROM_XYZ`, then the sRGB encoding.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        X, Y, Z with Y = 1 for white. Colours outside the sRGB gamut give values outside [0, 1],
        passed through (negative linear values follow the linear segment).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Gamma-encoded sRGB.
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return apply_pixelwise(F.xyz_to_srgb, arr, 3, LINEAR_RGB_FROM_XYZ)
    return apply_pixelwise(K.xyz_to_srgb, arr, 3, LINEAR_RGB_FROM_XYZ)


def linear_rgb_to_xyz(image) -> np.ndarray:
    """Linear-light sRGB to CIE XYZ (D65): the matrix :data:`XYZ_FROM_LINEAR_RGB` alone.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Linear-light RGB with sRGB primaries. Domain [0, 1].

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        X, Y, Z with Y = 1 for white.
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return transform3(arr, XYZ_FROM_LINEAR_RGB)
    return apply_pixelwise(K.matrix3, arr, 3, XYZ_FROM_LINEAR_RGB)


def xyz_to_linear_rgb(image) -> np.ndarray:
    """CIE XYZ (D65) to linear-light sRGB: :data:`LINEAR_RGB_FROM_XYZ`.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        X, Y, Z with Y = 1 for white.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Linear RGB; out-of-gamut colours give values outside [0, 1], passed through.
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return transform3(arr, LINEAR_RGB_FROM_XYZ)
    return apply_pixelwise(K.matrix3, arr, 3, LINEAR_RGB_FROM_XYZ)


def xyz_to_xyy(image, *, white=None) -> np.ndarray:
    """CIE XYZ to xyY: ``x = X / (X + Y + Z)``, ``y = Y / (X + Y + Z)``, Y unchanged.

    Black (X + Y + Z = 0) has no chromaticity; it gets that of the white point (colour-science's
    convention), so that it maps back to black.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        X, Y, Z.
    white : array_like of 3 floats, optional
        XYZ of the white whose chromaticity black gets; :data:`D65_WHITE` by default.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        x, y in [0, 1] for physical colours, and Y.

    Examples
    --------
    >>> xyz_to_xyy([0.95046, 1.0, 1.08906]).round(4).tolist()
    [0.3127, 0.329, 1.0]
    """
    arr = as_float_image(image, "image", channels=3)
    w = _white(white)
    s = w.sum()
    return apply_pixelwise(K.xyz_to_xyy, arr, 3, w[0] / s, w[1] / s)


def xyy_to_xyz(image) -> np.ndarray:
    """CIE xyY to XYZ: ``X = x Y / y``, ``Z = (1 - x - y) Y / y``; ``y = 0`` gives black.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        x, y chromaticity and luminance Y.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        X, Y, Z.
    """
    arr = as_float_image(image, "image", channels=3)
    return apply_pixelwise(K.xyy_to_xyz, arr, 3)


def xyz_to_lab(image, *, white=None) -> np.ndarray:
    """CIE XYZ to CIE 1976 L*a*b*.

    ``L = 116 f(Y/Yn) - 16``, ``a = 500 (f(X/Xn) - f(Y/Yn))``, ``b = 200 (f(Y/Yn) - f(Z/Zn))`` with
    ``f(t) = t^(1/3)`` for ``t > 216/24389`` and ``(24389/27 t + 16) / 116`` otherwise (the exact CIE
    constants, so the two pieces meet exactly).

    Parameters
    ----------
    image : array_like, shape (..., 3)
        X, Y, Z on the scale of ``white`` (Y = 1 for the default white).
    white : array_like of 3 floats, optional
        Reference white XYZ; :data:`D65_WHITE` by default.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        L in [0, 100] for Y in [0, Yn]; a, b roughly in [-128, 128] for sRGB colours.

    Examples
    --------
    >>> xyz_to_lab(D65_WHITE).tolist()
    [100.0, 0.0, 0.0]
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return apply_pixelwise(F.xyz_to_lab, arr, 3, _white(white), *F.POW_CBRT)
    return apply_pixelwise(K.xyz_to_lab, arr, 3, _white(white))


def lab_to_xyz(image, *, white=None) -> np.ndarray:
    """CIE 1976 L*a*b* to XYZ, the exact inverse of :func:`xyz_to_lab`.

    Parameters
    ----------
    image : array_like, shape (..., 3)
        L, a, b.
    white : array_like of 3 floats, optional
        Reference white XYZ; :data:`D65_WHITE` by default.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        X, Y, Z on the scale of ``white``.
    """
    arr = as_float_image(image, "image", channels=3)
    return apply_pixelwise(K.lab_to_xyz, arr, 3, _white(white))


def rgb_to_lab(image) -> np.ndarray:
    """Gamma-encoded sRGB to CIE L*a*b* (D65 white of the same matrix), in one pass.

    Equal to ``xyz_to_lab(rgb_to_xyz(image))`` computed in float64 throughout (float32 input is
    rounded once, at the end).

    Parameters
    ----------
    image : array_like, shape (..., 3)
        Gamma-encoded sRGB. Domain [0, 1].

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        L in [0, 100], a and b.

    Examples
    --------
    >>> rgb_to_lab([1.0, 1.0, 1.0]).tolist()
    [100.0, 0.0, 0.0]
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return apply_pixelwise(F.srgb_to_lab, arr, 3, XYZ_FROM_LINEAR_RGB, D65_WHITE)
    return apply_pixelwise(K.srgb_to_lab, arr, 3, XYZ_FROM_LINEAR_RGB, D65_WHITE)


def lab_to_rgb(image) -> np.ndarray:
    """CIE L*a*b* (D65) to gamma-encoded sRGB, in one pass (inverse of :func:`rgb_to_lab`).

    Parameters
    ----------
    image : array_like, shape (..., 3)
        L, a, b. Colours outside the sRGB gamut give values outside [0, 1], passed through.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Gamma-encoded sRGB.
    """
    arr = as_float_image(image, "image", channels=3)
    if arr.dtype == np.float32:
        return apply_pixelwise(F.lab_to_srgb, arr, 3, LINEAR_RGB_FROM_XYZ, D65_WHITE, *F.POW_ENCODE)
    return apply_pixelwise(K.lab_to_srgb, arr, 3, LINEAR_RGB_FROM_XYZ, D65_WHITE)


# ---------------------------------------------------------------------------------------------------
# D50 (the ICC profile connection space and ISO 13655 print measurement) and chromatic adaptation
# ---------------------------------------------------------------------------------------------------

#: CIE 1931 chromaticity of D50 (ISO 13655 / ICC PCS illuminant).
D50_XY = (0.3457, 0.3585)
#: XYZ of the D50 white (Y = 1), from :data:`D50_XY`.
D50_WHITE = np.array([D50_XY[0] / D50_XY[1], 1.0, (1.0 - D50_XY[0] - D50_XY[1]) / D50_XY[1]])

#: The Bradford cone-response matrix (Lam 1985, as used by the ICC and CIECAM97s).
BRADFORD = np.array([[0.8951, 0.2664, -0.1614], [-0.7502, 1.7135, 0.0367], [0.0389, -0.0685, 1.0296]])
#: Bradford (von Kries in its cone space) adaptation of XYZ from D50 to D65 (:data:`D65_WHITE`), and back.
XYZ_D65_FROM_D50 = np.linalg.inv(BRADFORD) @ np.diag((BRADFORD @ D65_WHITE) / (BRADFORD @ D50_WHITE)) @ BRADFORD
XYZ_D50_FROM_D65 = np.linalg.inv(XYZ_D65_FROM_D50)

_EPS = 216.0 / 24389.0
_KAPPA = 24389.0 / 27.0


def lab_d50_to_xyz_d65(lab) -> np.ndarray:
    """CIELAB of white point D50 (print measurements, ICC's connection space) to XYZ adapted to D65
    by Bradford (:data:`XYZ_D65_FROM_D50`), Y of the perfect white = 1; float64.

    Examples
    --------
    >>> np.allclose(lab_d50_to_xyz_d65([100.0, 0.0, 0.0]), D65_WHITE)
    True
    """
    lab = np.asarray(lab, dtype=np.float64)
    L, a, b = lab[..., 0], lab[..., 1], lab[..., 2]
    fy = (L + 16.0) / 116.0
    fx = fy + a / 500.0
    fz = fy - b / 200.0

    def finv(f):
        return np.where(f ** 3 > _EPS, f ** 3, (116.0 * f - 16.0) / _KAPPA)

    xyz50 = np.stack([finv(fx), np.where(L > _KAPPA * _EPS, fy ** 3, L / _KAPPA), finv(fz)], axis=-1)
    xyz50 = xyz50 * D50_WHITE
    return xyz50 @ XYZ_D65_FROM_D50.T


def xyz_d65_to_lab_d50(xyz) -> np.ndarray:
    """The inverse of :func:`lab_d50_to_xyz_d65`: XYZ (D65, Y = 1) adapted to D50 by Bradford, then
    CIELAB of white point D50; float64."""
    xyz50 = np.asarray(xyz, dtype=np.float64) @ XYZ_D50_FROM_D65.T
    t = xyz50 / D50_WHITE
    f = np.where(t > _EPS, np.cbrt(t), (_KAPPA * t + 16.0) / 116.0)
    return np.stack([116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]),
                     200.0 * (f[..., 1] - f[..., 2])], axis=-1)
