"""Page-size policy for the large arrays of whole-page jobs.

NumPy asks the kernel for transparent huge pages (``madvise(MADV_HUGEPAGE)``) on every allocation of
4 MiB or more. Where the kernel backs that with synchronous huge-page faults in a virtual machine
(``/sys/kernel/mm/transparent_hugepage/defrag`` = ``madvise``), each fresh 2 MiB page is expensive:
measured on the 2-core development VM, first touching a new 400 MB array took 2.3-4.5 s with the
advice and 0.15-0.18 s without it, and ``print_preview`` of an A4 page at 1200 dpi (750 MB of arrays
made and freed band by band) took 7.3-9.8 s with it and 4.2 s without. Our kernels stream through
their arrays row by row, so huge pages buy them nothing measurable.

:func:`small_pages` turns the advice off for the duration of a job and restores NumPy's setting
afterwards; ``PRINTKIT_HUGEPAGES=1`` in the environment keeps NumPy's default. ``print_preview`` and
the command lines (``colorproc``, ``python -m halftone``, ``python -m render3d``, ``print-preview``)
run inside it: ``colorproc equalize`` of a 12-megapixel PNG took 2.6-4.4 s with the advice and 1.3 s
without. Library functions called from scripts keep NumPy's setting (wrap a job in
``small_pages()`` to get the same effect).
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading

__all__ = ["small_pages", "with_small_pages"]

_lock = threading.Lock()
_depth = 0
_saved = None


def _setter():
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # NumPy < 2
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:
            return None
    return _set_madvise_hugepage


@contextlib.contextmanager
def small_pages():
    """Within the block, NumPy allocates without the huge-page advice (nested and thread-safe: the
    setting returns to NumPy's when the outermost block ends). A no-op where NumPy has no such
    switch or ``PRINTKIT_HUGEPAGES=1``."""
    global _depth, _saved
    setter = _setter()
    if setter is None or os.environ.get("PRINTKIT_HUGEPAGES", "") == "1":
        yield
        return
    with _lock:
        if _depth == 0:
            _saved = setter(False)
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                setter(bool(_saved))


def with_small_pages(fn):
    """Decorator: run ``fn`` inside :func:`small_pages`."""

    @functools.wraps(fn)
    def run(*args, **kwargs):
        with small_pages():
            return fn(*args, **kwargs)

    return run
