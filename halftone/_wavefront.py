"""Raster error diffusion on several threads at once: a wavefront over bands of rows.

A raster-order error diffusion is a chain, but not a single one: a pixel needs the row above only
up to the column ahead of it (Floyd-Steinberg: the row above must be two pixels further on), so row
``y + 1`` can run while row ``y`` is still going, a few pixels behind it. The single-thread kernel of
:mod:`halftone._kernels` already keeps four rows in flight this way (:func:`_kernels._fs_band4`); here
bands of four rows go to different threads, each band's first row trailing the previous band's last
row by at least two pixels. A thread takes the next band from an atomic counter whenever it is free
(the calling thread is one of them), so a thread that starts late (a sleeping core takes milliseconds
to wake) takes fewer bands instead of holding the others up. Each band publishes how far its last row
has got (an atomic store with release order, every :data:`halftone._kernels.CHUNK` columns) and the
next band waits for it (atomic loads with acquire order, yielding the processor while it waits), so
every pixel is
computed from exactly the values the serial kernel gives it, in the same arithmetic: the bits are the
serial kernel's (tested), for any number of threads, and waiting can never deadlock (the threads are
the operating system's, each band depending only on bands before it).

Serpentine rows depend on the whole row above and stay serial.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from colorproc.jit import njit

from ._kernels import _GPAD, _fs_row, _g_row, fs_band4_synced, g_band4_synced
from ._sync import STRIDE, _fetch_add


@njit(cache=True, nogil=True)
def _fs_worker(img, out, line, mid, lo, hi, prog, nbands):  # pragma: no cover - compiled
    """Claim the next band (an atomic counter after the progress slots) until none is left."""
    flag = False
    while True:
        b = _fetch_add(prog, nbands * STRIDE, 1)
        if b >= nbands:
            return flag
        flag |= fs_band4_synced(img, out, line, 4 * b, mid, lo, hi, prog, b)


@njit(cache=True, nogil=True)
def _g_worker(img, out, R, Q, w, mid, lo, hi, prog, nbands):  # pragma: no cover - compiled
    flag = False
    while True:
        b = _fetch_add(prog, nbands * STRIDE, 1)
        if b >= nbands:
            return flag
        flag |= g_band4_synced(img, out, R, Q, 4 * b, w, mid, lo, hi, prog, b)


def _run(worker, args, nbands: int, threads: int) -> bool:
    """``worker(*args, prog, nbands)`` on the calling thread and ``threads - 1`` pool threads; a thread
    that starts late (a sleeping core takes milliseconds to wake) just finds fewer bands left."""
    prog = np.zeros((nbands + 1) * STRIDE, dtype=np.int64)
    if threads <= 1:
        return bool(worker(*args, prog, nbands))
    pool = _pool(threads - 1)
    jobs = [pool.submit(worker, *args, prog, nbands) for _ in range(threads - 1)]
    flag = bool(worker(*args, prog, nbands))
    for job in jobs:
        flag |= bool(job.result())
    return flag


_POOL: dict = {}


def _pool(threads: int) -> ThreadPoolExecutor:
    """One lasting pool per thread count: a thread's first call into compiled code costs far more
    than the diffusion of a large image, so the threads are made once and kept."""
    pool = _POOL.get(threads)
    if pool is None:
        pool = _POOL[threads] = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="halftone-wavefront")
    return pool


def fs_diffuse_threads(img, out, line, mid, lo, hi, threads: int) -> bool:
    """:func:`halftone._kernels.fs_diffuse` in raster order (not serpentine) on ``threads`` threads:
    the same bits. Returns the NaN/range flag as the serial kernel does."""
    H = img.shape[0]
    nbands = H // 4
    flag = _run(_fs_worker, (img, out, line, mid, lo, hi), nbands, max(1, min(int(threads), nbands))) \
        if nbands else False
    for y in range(4 * nbands, H):
        flag |= _fs_row(img, out, line, y, False, mid, lo, hi)
    return bool(flag)


def fixed_diffuse_threads(img, out, w, mid, lo, hi, threads: int) -> bool:
    """:func:`halftone._kernels.fixed_diffuse` in raster order on ``threads`` threads: the same bits."""
    H, W = img.shape
    nbands = H // 4
    R = np.zeros(W + 2 * _GPAD)
    Q = np.zeros(W + 2 * _GPAD)
    flag = _run(_g_worker, (img, out, R, Q, w, mid, lo, hi), nbands, max(1, min(int(threads), nbands))) \
        if nbands else False
    for y in range(4 * nbands, H):
        flag |= _g_row(img, out, R, Q, y, 1, w, mid, lo, hi)
    return bool(flag)


#: Rows prepared ahead of the diffusing thread by :func:`varcoeff_pipelined`.
VC_RING = 8


def varcoeff_pipelined(src, work, out, tab, amp, key, mod, serp, zero, one, s255, white) -> bool:
    """:func:`halftone._kernels.varcoeff_fixed` on two threads, the same bits: serpentine rows depend
    on the whole row above, so the rows cannot overlap, but each row's preparation (clamp, check,
    levels, fixed-point values, Zhou-Fang's threshold noise: about a third of the time) can run
    ahead on a pool thread, :data:`VC_RING` rows at most, while the calling thread diffuses."""
    from ._kernels import vc_consume, vc_produce

    H, W = src.shape
    VI = np.empty((VC_RING, W), dtype=np.int64)
    KK = np.empty((VC_RING, W), dtype=np.int64)
    TH = np.empty((VC_RING, W if mod else 0), dtype=np.int64)
    prog = np.zeros(2 * STRIDE, dtype=np.int64)
    job = _pool(1).submit(vc_produce, src, work, amp, key, mod, zero, one, s255, VI, KK, TH, prog)
    try:
        vc_consume(out, tab, VI, KK, TH, prog, mod, serp, white)
    finally:
        flag = bool(job.result())
    return flag
