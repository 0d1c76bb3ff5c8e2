"""Memory of whole-page jobs: the page-size policy of their large arrays, and the limit a job's
estimated bytes are checked against before it allocates them.

Memory limit
------------
:func:`memory_limit` is the default limit of a job: ``PRINTKIT_MAX_MEMORY`` (bytes, or with a
``K``/``M``/``G`` suffix) when set, else three quarters of the machine's physical memory (18 GiB
of the 24 GiB development VM). :func:`check_memory` refuses an estimate over the limit with a
:class:`MemoryLimitError` (an :class:`~colorproc.errors.ImageValueError`: bad input, exit status 2
in the commands) that gives both numbers and what to change; :func:`parse_bytes` reads the
``--max-memory`` values of the command lines.

Huge pages
----------

NumPy asks the kernel for transparent huge pages (``madvise(MADV_HUGEPAGE)``) on every allocation of
4 MiB or more. Where the kernel backs that with synchronous huge-page faults in a virtual machine
(``/sys/kernel/mm/transparent_hugepage/defrag`` = ``madvise``), each fresh 2 MiB page is expensive:
measured on the 2-core development VM, first touching a new 400 MB array took 2.3-4.5 s with the
advice and 0.15-0.18 s without it, and ``print_preview`` of an A4 page at 1200 dpi (750 MB of arrays
made and freed band by band) took 7.3-9.8 s with it and 4.2 s without. Our kernels stream through
their arrays row by row, so huge pages buy them nothing measurable.

:func:`small_pages` turns the advice off for the duration of a job and restores NumPy's setting
afterwards; ``PRINTKIT_HUGEPAGES=1`` in the environment keeps NumPy's default. ``print_preview`` and
the command lines (``colorproc``, ``halftone``, ``render3d``, ``print-preview``)
run inside it: ``colorproc equalize`` of a 12-megapixel PNG took 2.6-4.4 s with the advice and 1.3 s
without. Library functions called from scripts keep NumPy's setting (wrap a job in
``small_pages()`` to get the same effect).

Freed memory
------------

A banded job frees what each band allocated, but glibc's allocator keeps freed blocks in its
per-thread arenas, where they count in the process's resident memory until they are reused; with
several threads allocating bands of different sizes the free share grows (52 of the arenas' 184 MiB
at the peak of a page 9933 pixels wide). :func:`release_free_memory` hands the arenas' free pages back to the
system (glibc's ``malloc_trim``, as Dask's workers do); the banded print job calls it every few
bands: 374 MiB peak instead of 396 on a 9933 x 6000 page, 0.7 ms a call. Elsewhere (another C
library) it does nothing.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading

from .errors import ImageValueError

__all__ = ["small_pages", "with_small_pages", "MemoryLimitError", "memory_limit", "check_memory", "parse_bytes",
           "release_free_memory",
           "format_bytes"]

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


class MemoryLimitError(ImageValueError):
    """A job would need more memory than its limit; the message gives the estimate and the limit."""


_UNITS = {"": 1, "B": 1, "K": 1 << 10, "KB": 1 << 10, "KIB": 1 << 10, "M": 1 << 20, "MB": 1 << 20,
          "MIB": 1 << 20, "G": 1 << 30, "GB": 1 << 30, "GIB": 1 << 30, "T": 1 << 40, "TB": 1 << 40, "TIB": 1 << 40}


def parse_bytes(text, name: str = "max_memory") -> int:
    """A byte count: an integer, or a number with a unit (``512M``, ``2.5G``, ``1 GiB``; K, M, G and T
    are powers of 1024). ``ImageValueError`` naming ``name`` otherwise."""
    if isinstance(text, bool):
        raise ImageValueError(f"{name}: expected a positive number of bytes such as 8G or 512M, got {text!r}")
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value, unit = float(text), ""
    else:
        t = str(text).strip().upper().replace(" ", "")
        i = len(t)
        while i and not (t[i - 1].isdigit() or t[i - 1] == "."):
            i -= 1
        value_text, unit = t[:i], t[i:]
        try:
            value = float(value_text)
        except ValueError:
            value = float("nan")
    if unit not in _UNITS or not (value > 0 and value * _UNITS[unit] < 1 << 62):
        raise ImageValueError(f"{name}: expected a positive number of bytes such as 8G or 512M, got {text!r}")
    return int(value * _UNITS[unit])


def format_bytes(n: float) -> str:
    """``n`` bytes in GiB or MiB, as the messages give them."""
    if n >= 1 << 40:
        return f"{n / (1 << 40):.1f} TiB"
    if n >= 1 << 30:
        return f"{n / (1 << 30):.1f} GiB"
    if n >= 1 << 20:
        return f"{n / (1 << 20):.0f} MiB"
    return f"{n / (1 << 10):.0f} KiB" if n >= 1 << 10 else f"{int(n)} bytes"


def memory_limit() -> int:
    """The default memory limit of a job, in bytes (see the module)."""
    env = os.environ.get("PRINTKIT_MAX_MEMORY")
    if env:
        return parse_bytes(env, "PRINTKIT_MAX_MEMORY")
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        total = 8 << 30
    return int(total * 3 // 4)


def check_memory(estimate: float, limit: int | None, what: str, advice: str = "") -> None:
    """Refuse (:class:`MemoryLimitError`) a job of ``estimate`` bytes over ``limit`` (None: the
    :func:`memory_limit`); ``what`` names the job, ``advice`` says what would make it smaller."""
    limit = memory_limit() if limit is None else int(limit)
    if estimate > limit:
        raise MemoryLimitError(f"{what} needs about {format_bytes(estimate)} of memory, more than the limit of "
                               f"{format_bytes(limit)}{'; ' + advice if advice else ''} (or raise the limit: "
                               "max_memory=, --max-memory, PRINTKIT_MAX_MEMORY)")


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    """glibc's ``malloc_trim``, or None where the C library is not glibc."""
    import ctypes

    try:
        trim = ctypes.CDLL(None).malloc_trim  # the C library the process runs on
    except (OSError, AttributeError):
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


def release_free_memory() -> bool:
    """Give the allocator's free pages back to the system (see the module's notes); True where it
    could (glibc)."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
