"""The sRGB transfer function (IEC 61966-2-1): gamma-encoded sRGB values to linear light and back.

Files hold gamma-encoded sRGB; physics (XYZ, averaging, error diffusion, rendering) needs linear light.
Both directions accept any shape (grey, RGB, RGBA: the function applies to every value), keep float32
as float32 and float64 as float64, pass out-of-range values through (negative values follow the linear
segment, values above 1 the power segment) and propagate NaN.
"""

from __future__ import annotations

import numpy as np

from . import _fast32 as F
from . import _kernels as K
from ._array import apply_elementwise
from .checks import as_float_image

__all__ = ["srgb_to_linear", "linear_to_srgb", "SRGB_ENCODE_T"]

#: The linear-light value below which sRGB encoding is linear (``12.92 v``): 0.04045 / 12.92
#: (IEC 61966-2-1). Compiled kernels elsewhere that encode sRGB use it.
SRGB_ENCODE_T = K.SRGB_ENCODE_T


def _decode_exact(v):
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= K.SRGB_DECODE_T, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


# table decoding for float64 callers who ask for speed (exact=False): a 4097-entry table over the power
# segment [0.04045, 1] with linear interpolation; maximum error 1.4e-7. Measured in tests.
_DECODE_LUT = K.build_power_lut(_decode_exact, K.SRGB_DECODE_T, 1.0, 4097)


def srgb_to_linear(image, *, exact: bool | None = None) -> np.ndarray:
    """Decode gamma-encoded sRGB values to linear light.

    ``L = V / 12.92`` for ``V <= 0.04045``, else ``((V + 0.055) / 1.055) ** 2.4``.

    Parameters
    ----------
    image : array_like
        Encoded values, any shape. Domain: nominally [0, 1]; other values pass through.
    exact : bool, optional
        Evaluate the formula with libm's ``pow`` for every value. By default float64 input is
        evaluated so and float32 input through a vectorised polynomial evaluation of the power (float32
        results correctly rounded or one ulp off), which is several times faster; ``exact=False`` on
        float64 uses a table with linear interpolation (error 1.4e-7).

    Returns
    -------
    numpy.ndarray
        Linear-light values, same shape and float dtype. Range: [0, 1] for input in [0, 1].

    Examples
    --------
    >>> float(srgb_to_linear(0.5))
    0.21404114048223255
    """
    arr = as_float_image(image, "image")
    if exact is None:
        exact = arr.dtype == np.float64
    if exact:
        return apply_elementwise(K.srgb_decode, arr)
    if arr.dtype == np.float32:
        return apply_elementwise(F.srgb_decode, arr, *F.POW_DECODE)
    return apply_elementwise(K.srgb_decode_lut, arr, *_DECODE_LUT)


def linear_to_srgb(image) -> np.ndarray:
    """Encode linear-light values as gamma-encoded sRGB.

    ``V = 12.92 L`` for ``L <= 0.04045 / 12.92``, else ``1.055 L ** (1 / 2.4) - 0.055``. The
    threshold is the image of the decoding threshold under the linear segment (3.1308050e-3) rather
    than the rounded 0.0031308 of the standard: the two differ by 5e-9 and with the rounded one the
    round trip is off by up to 1e-9 on that sliver; outside it the results are identical.

    Parameters
    ----------
    image : array_like
        Linear-light values, any shape. Domain: nominally [0, 1]; other values pass through
        (negative values follow the linear segment).

    Returns
    -------
    numpy.ndarray
        Encoded values, same shape and float dtype. float32 input is encoded through a vectorised
        polynomial evaluation of the power (correctly rounded or one ulp off).

    Examples
    --------
    >>> round(float(linear_to_srgb(0.21404114048223255)), 12)
    0.5
    """
    arr = as_float_image(image, "image")
    if arr.dtype == np.float32:
        return apply_elementwise(F.srgb_encode, arr, *F.POW_ENCODE)
    return apply_elementwise(K.srgb_encode, arr)
