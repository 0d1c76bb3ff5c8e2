"""Area means: each cell of a coarser grid the mean of what it covers, the shared downsampling of the
toolkit (mipmaps, the simulated print's pixels, the viewing stage's grids, the report's pictures).

:func:`area_mean` is OpenCV's ``INTER_AREA`` (area-weighted where a cell's edge cuts a sample: 38 ms
against 499 for numpy's block mean, 4000 x 3000 to 1000 x 750), four channels at a time. OpenCV
sums float32 in float32: within 4e-7 for cells of up to 16 x 16 samples, 1e-4 off for one cell of
384 x 384; larger cells are therefore summed from a float64 copy (exact to 1e-8), as float64 input
always is. :func:`block_mean` takes ``q x q`` blocks, a block cut by the bottom or right edge taking
the last row or column in place of the missing ones.
"""

from __future__ import annotations

import numpy as np

__all__ = ["area_mean", "block_mean", "whole_blocks", "FLOAT32_CELL"]

#: The largest cell side (samples) summed in float32 (:func:`area_mean`).
FLOAT32_CELL = 16


def area_mean(image, height: int, width: int) -> np.ndarray:
    """``image`` ((H, W) or (H, W, C), float) as a ``height x width`` grid of area means, in its dtype."""
    import cv2

    arr = np.asarray(image)
    flat = arr.ndim == 2
    if flat:
        arr = arr[..., None]
    H, W, C = arr.shape
    height, width = int(height), int(width)
    wide = max(H / height, W / width) > FLOAT32_CELL
    work = np.float64 if (wide or arr.dtype == np.float64) else np.float32
    src = np.ascontiguousarray(arr, work)
    out = np.empty((height, width, C), work)
    for c0 in range(0, C, 4):  # OpenCV resizes up to four channels a call
        part = cv2.resize(np.ascontiguousarray(src[..., c0:c0 + 4]), (width, height), interpolation=cv2.INTER_AREA)
        out[..., c0:c0 + 4] = part.reshape(height, width, -1)
    out = out.astype(arr.dtype if arr.dtype.kind == "f" else work, copy=False)
    return out[..., 0] if flat else out


def block_mean(image, q: int) -> np.ndarray:
    """The mean of each ``q x q`` block of ``image`` ((H, W[, C])); a block cut by the bottom or the
    right edge takes the image's last row or column in place of the missing ones."""
    arr = np.asarray(image)
    q = int(q)
    if q == 1:
        return arr
    n, w = arr.shape[:2]
    nb, wb = -(-n // q), -(-w // q)
    if (nb * q, wb * q) != (n, w):
        pad = ((0, nb * q - n), (0, wb * q - w)) + ((0, 0),) * (arr.ndim - 2)
        arr = np.pad(arr, pad, mode="edge")
    return area_mean(arr, nb, wb)


def whole_blocks(pending, rows, q: int, last: bool):
    """Rows of a page coming in bands, in whole blocks of ``q`` rows for :func:`block_mean`:
    ``(take, pending)``, where ``take`` is the rows held back by the last call (``pending``, or None)
    followed by ``rows``, cut to a multiple of ``q`` (all of them when ``last``: the page's last
    block as it is), and the new ``pending`` the rest, copied (None when there is none)."""
    arr = np.asarray(rows)
    if pending is not None:
        arr = np.concatenate([pending, arr])
    keep = arr.shape[0] if last else arr.shape[0] // int(q) * int(q)
    return arr[:keep], (arr[keep:].copy() if keep < arr.shape[0] else None)
