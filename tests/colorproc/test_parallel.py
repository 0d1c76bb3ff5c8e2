"""The batch runner (colorproc.parallel): every item once, errors and interrupts stop the others."""

from __future__ import annotations

import threading
import time

import pytest

from colorproc.parallel import run_in_batches


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("n, batch", [(0, 4), (1, 4), (10, 3), (64, 1), (7, 100)])
def test_run_in_batches_covers_every_item_once(threads, n, batch):
    seen, sizes = [], []
    lock = threading.Lock()

    def run(a, b):
        assert 0 <= a < b <= n and b - a <= batch
        with lock:
            seen.extend(range(a, b))

    run_in_batches(n, run, batch, threads=threads, progress=sizes.append)
    assert sorted(seen) == list(range(n))
    assert sum(sizes) == n


def test_run_in_batches_stops_the_other_threads_after_an_error():
    calls = []

    def run(a, b):
        calls.append(a)
        if a == 2:
            raise ValueError("bad batch")
        time.sleep(0.01)

    with pytest.raises(ValueError, match="bad batch"):
        run_in_batches(1000, run, 1, threads=2)
    assert len(calls) < 20  # the rest were never started


def test_run_in_batches_stops_on_an_interrupt_of_the_caller():
    """A KeyboardInterrupt raised in the calling thread (as a signal handler does) ends the run within
    one batch: the threads take no more batches."""
    calls = []
    main = threading.get_ident()

    def run(a, b):
        calls.append(a)
        time.sleep(0.02)

    import _thread

    timer = threading.Timer(0.1, _thread.interrupt_main)
    timer.start()
    t = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        run_in_batches(10_000, run, 1, threads=2)
    assert time.perf_counter() - t < 1.0
    assert len(calls) < 100
    assert threading.get_ident() == main
