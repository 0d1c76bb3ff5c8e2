"""Input validation for halftone, done once, here (on top of :func:`colorproc.checks.as_float_image`).

Halftone inputs are LIGHT intensities (0 = black, 1 = white): grey ``(H, W)`` or ``(H, W, C)`` with
channels last, each channel halftoned on its own. Integer input is scaled from its full range, float32
stays float32. NaN and infinities are refused with :class:`colorproc.ImageValueError`. Values outside
[0, 1] are clipped by the quantiser (halftoning is a quantisation) with a
:class:`colorproc.ClippingWarning` that gives the count.
"""

from __future__ import annotations

import warnings

import numpy as np

from colorproc import ClippingWarning, ImageValueError
from colorproc.checks import as_float_image, choice_error

from . import _kernels as K

__all__ = ["as_light_image", "check_range", "unknown_name", "MAX_LEVELS"]

#: The most output levels a halftone method takes (16 bits).
MAX_LEVELS = 65536


def as_light_image(image, name: str = "image", *, check: bool = True, stacklevel: int = 4) -> np.ndarray:
    """Validate a light-intensity image and return it as float32 or float64 (no copy of floats).

    With ``check`` (the default) the values are checked here by :func:`check_range`; callers whose
    kernel flags bad values in its own pass (ordered dithering) pass ``check=False`` and call
    :func:`check_range` only when their kernel raised the flag.
    """
    arr = as_float_image(image, name, ndim=(2, 3))
    if check:
        lo, hi = float(np.min(arr)), float(np.max(arr))  # NaN propagates through both
        if not (lo >= 0.0 and hi <= 1.0):
            check_range(arr, name, stacklevel=stacklevel)
    return arr


def check_range(arr: np.ndarray, name: str = "image", *, stacklevel: int = 4) -> None:
    """Raise :class:`ImageValueError` for NaN/inf; warn with counts for values outside [0, 1]."""
    flat = arr.reshape(-1) if arr.flags.c_contiguous else np.ascontiguousarray(arr).reshape(-1)
    bad, below, above = K.range_check(flat)
    if bad:
        raise ImageValueError(
            f"{name}: {bad} values are NaN or infinite (shape {arr.shape}, dtype {arr.dtype}); "
            "halftoning needs finite light intensities in [0, 1]"
        )
    if below or above:
        n = below + above
        warnings.warn(
            ClippingWarning(
                f"{name}: {n} of {arr.size} values were outside [0, 1] ({below} below, {above} above) "
                "and are clipped by the halftone quantiser",
                n,
            ),
            stacklevel=stacklevel,
        )


def unknown_name(what: str, name, valid) -> ValueError:
    """The error for an unknown method name, listing the valid ones (:func:`colorproc.checks.choice_error`)."""
    return choice_error(what, name, valid)
