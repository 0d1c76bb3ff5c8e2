"""Work split into batches and run on a few threads, stoppable between batches.

Compiled kernels that release the GIL (``nogil=True``) run in parallel on Python threads. A long job
is cut into batches, one kernel call each, handed to whichever thread is free; between batches the
threads look for a stop request, so a job ends within one batch of a signal or an error, and its
progress can be shown. The packages use this instead of numba's parallel loops (``prange``): a
parallel loop makes numba compile its body a second time, inside a function of its own optimised
with every kernel it calls (a quarter of the ray tracer's compile time; 6.6 s for one reduction of
the separation), and a range kernel of the same body runs as fast. The range kernels take their
range as the last two arguments (:func:`run_kernel`).
"""

from __future__ import annotations

import threading

__all__ = ["BATCH", "run_in_batches", "run_kernel", "run_over", "thread_count"]


def thread_count() -> int:
    """Threads for parallel work: numba's current count (``NUMBA_NUM_THREADS``, or
    ``numba.set_num_threads``), at least 1."""
    import numba

    return max(1, int(numba.get_num_threads()))


def run_in_batches(n: int, run, batch: int, *, threads: int | None = None, progress=None) -> None:
    """Call ``run(a, b)`` for consecutive ranges ``[a, b)`` of ``batch`` items covering ``range(n)``,
    on ``threads`` threads (default :func:`thread_count`), each range to the next free thread.

    ``progress(k)``, when given, is called (under a lock) after each range of ``k`` items. When any
    call raises, or the calling thread is interrupted (``KeyboardInterrupt``, or ``SystemExit`` from a
    signal handler), the other threads finish the call they are in, take no more, and the exception
    is raised here. ``run`` must be safe to call from several threads at once on distinct ranges."""
    n, batch = int(n), max(1, int(batch))
    threads = thread_count() if threads is None else max(1, int(threads))
    threads = min(threads, -(-n // batch)) if n > 0 else 1
    starts = iter(range(0, n, batch))
    lock = threading.Lock()
    stop = threading.Event()
    errors: list[BaseException] = []

    def work():
        while not stop.is_set():
            with lock:
                a = next(starts, None)
            if a is None:
                return
            b = min(n, a + batch)
            try:
                run(a, b)
                if progress is not None:
                    with lock:
                        progress(b - a)
            except BaseException as exc:  # noqa: BLE001 - handed to the caller below
                errors.append(exc)
                stop.set()
                return

    if threads == 1:
        work()
    else:
        workers = [threading.Thread(target=work, name=f"printkit-batch-{i}", daemon=True) for i in range(threads)]
        for t in workers:
            t.start()
        try:
            for t in workers:
                while t.is_alive():
                    t.join(0.05)  # short waits keep the main thread responsive to signals
        except BaseException:
            stop.set()
            for t in workers:
                t.join()
            raise
    if errors:
        raise errors[0]


def run_over(n: int, run, *, smallest: int = 1 << 16, multiple: int = 1, per_thread: int = 4) -> None:
    """:func:`run_in_batches` over ``n`` independent items (pixels) with batches sized for the
    threads: ``per_thread`` a thread (more balance the load when items differ in cost), at least
    ``smallest`` items each (a small job stays on the calling thread), rounded up to a multiple of
    ``multiple``."""
    threads = thread_count()
    batch = max(int(smallest), -(-int(n) // (int(per_thread) * threads)))
    batch = -(-batch // int(multiple)) * int(multiple)
    run_in_batches(n, run, batch, threads=threads)


#: Items (pixels or values) per kernel call at least in :func:`run_kernel`; a multiple of the float32
#: colour kernels' chunk (:data:`colorproc._fast32.CHUNK`), which they require of every range but the
#: last.
BATCH = 1 << 16


def run_kernel(kernel, src, dst, *args) -> None:
    """``kernel(src, dst, *args, i0, i1)`` over the rows ``i0 .. i1 - 1`` of ``src`` in ranges of at
    least :data:`BATCH` rows, on numba's threads (:func:`run_over`): the calling convention of the
    range kernels that replace numba parallel loops."""
    run_over(src.shape[0], lambda a, b: kernel(src, dst, *args, a, b), smallest=BATCH, multiple=BATCH)
