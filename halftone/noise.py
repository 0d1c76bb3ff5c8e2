"""Random (white-noise) dither: each pixel compared with its own uniformly random threshold, seeded."""

from __future__ import annotations

import numpy as np

from . import _kernels as K
from ._validate import as_light_image

__all__ = ["random_dither"]


def random_dither(image, seed: int = 0, amplitude: float = 1.0) -> np.ndarray:
    """White (``True``) where ``I > 1/2 + amplitude * (u - 1/2)``, ``u`` uniform in [0, 1) per pixel
    (and channel), black (``False``) elsewhere: a bool array of the image's shape.

    ``u`` is :func:`halftone.varcoeff.threshold_noise` of the seed at the pixel's row and column (for
    colour, the column ``x * C + c``): a counter-based hash, so the same seed gives the same
    halftone, any tile of an image gets the bits of the whole, and no noise image is drawn (one pass,
    about the time of a copy). ``amplitude`` in [0, 1]: 1 spreads the thresholds over the whole range
    (the mean of a flat patch is then its level, up to sampling noise); 0 is a plain threshold at 1/2.
    """
    if not 0.0 <= float(amplitude) <= 1.0:
        raise ValueError(f"random_dither: amplitude must be in [0, 1], got {amplitude!r}")
    from .varcoeff import noise_key

    key = noise_key(seed)
    arr = as_light_image(image)
    flat = np.ascontiguousarray(arr).reshape(arr.shape[0], -1)
    out = np.empty(flat.shape, dtype=np.bool_)
    K.random_threshold(flat, out, key, float(amplitude))
    return out.reshape(arr.shape)
