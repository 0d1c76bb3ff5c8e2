"""Pixelwise plumbing of colorproc's conversions: kernels over flattened images, OpenCV's 3 x 3
transform on bands of pixels, the shared thread pool. Images reach here validated
(:func:`colorproc.checks.as_float_image`)."""

from __future__ import annotations

import numpy as np

from .parallel import run_kernel

__all__ = ["float_dtype_of", "apply_pixelwise", "apply_elementwise", "transform3"]


def float_dtype_of(*arrays: np.ndarray) -> np.dtype:
    """The result dtype of float arrays combined: float32 only if all are float32."""
    return np.result_type(*[a.dtype for a in arrays])


def apply_pixelwise(kernel, image: np.ndarray, out_channels: int, *args) -> np.ndarray:
    """Run a ``(N, C_in) -> (N, C_out)`` kernel over an image with channels last (:func:`run_kernel`).

    ``image`` must already be validated (float32 or float64); the result has its dtype and its
    leading shape.
    """
    lead = image.shape[:-1]
    flat = np.ascontiguousarray(image).reshape(-1, image.shape[-1])
    out = np.empty((flat.shape[0], out_channels), dtype=image.dtype)
    run_kernel(kernel, flat, out, *args)
    return out.reshape(lead + (out_channels,))


def apply_elementwise(kernel, image: np.ndarray, *args) -> np.ndarray:
    """Run a flat elementwise kernel ``(N,) -> (N,)`` over an array of any shape (:func:`run_kernel`)."""
    flat = np.ascontiguousarray(image).reshape(-1)
    out = np.empty_like(flat)
    run_kernel(kernel, flat, out, *args)
    return out.reshape(image.shape)


def transform3(image: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``m @ pixel`` for every pixel of a float32 ``(..., 3)`` image, by OpenCV's ``cv2.transform``.

    OpenCV's vectorised loop is as fast as its own ``cvtColor`` per core, but runs on one thread; the
    pixels are split into one band per numba thread, transformed concurrently (OpenCV releases the
    GIL). float32 arithmetic, NaN propagates, nothing is clipped.
    """
    import cv2

    lead = image.shape[:-1]
    flat = np.ascontiguousarray(image).reshape(-1, 1, 3)
    n = flat.shape[0]
    m = np.asarray(m, dtype=np.float64)
    out = np.empty((n, 1, 3), dtype=np.float32)
    bands = _bands(n, limit=2**31 - 1)
    if len(bands) == 1:
        cv2.transform(flat, m, dst=out)
    else:
        pool = _thread_pool()
        list(pool.map(lambda ab: cv2.transform(flat[ab[0]:ab[1]], m, dst=out[ab[0]:ab[1]]), bands))
    return out.reshape(lead + (3,))


_POOL = None


def _thread_pool():
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        import numba

        _POOL = ThreadPoolExecutor(max_workers=int(numba.config.NUMBA_NUM_THREADS), thread_name_prefix="colorproc")
    return _POOL


def _threads() -> int:
    import numba

    return max(1, int(numba.get_num_threads()))


def _bands(n: int, limit: int) -> list[tuple[int, int]]:
    """Split ``n`` pixels into bands: one per thread for large images (at least 256 K pixels each),
    and never more than ``limit`` (OpenCV's row limit) in one band."""
    k = max(1, min(_threads(), n // 262_144))
    k = max(k, -(-n // limit))
    step = -(-n // k)
    return [(a, min(n, a + step)) for a in range(0, n, step)]
