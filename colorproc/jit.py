"""The compiled kernels' first use: where numba caches them, what compiling costs, and telling the user.

Every kernel of the toolkit is compiled by numba the first time a call needs it (seconds per kernel)
and cached on disk, so later runs load it in milliseconds. This module is the one place that deals
with that:

- :func:`ensure_cache` (run when :mod:`colorproc` is imported, before any kernel is defined) makes
  sure numba has somewhere to write its cache. numba writes next to the sources when it can, else
  into the user's cache folder (``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``); when neither is
  writable (a read-only install run by a user without a home, as containers often are) it would
  refuse to define the kernels at all, so a private folder under the system's temporary folder is
  used instead.
- :class:`CompileLog` records which kernels compile and how long each takes (exclusive of the kernels
  it calls), for ``python -m benchmarks compile``.
- :func:`compile_notice` tells the user once, when a command is about to compile, that it is doing so
  and about how long it takes.
- :func:`njit` is the decorator every kernel of the toolkit is defined with: numba's ``njit`` with one
  difference, that a kernel called from compiled code is compiled for its arguments' plain types,
  never for their literal values (see :class:`Kernel`).
"""

from __future__ import annotations

import contextlib
import inspect
import os
import stat
import sys
import tempfile
import time
from pathlib import Path

import numba
from numba.core import types
from numba.core.registry import CPUDispatcher

__all__ = ["CompileLog", "Kernel", "compile_notice", "ensure_cache", "cache_folder", "njit", "PACKAGES"]

#: The packages whose kernels numba caches (their folders sit side by side in an install).
PACKAGES = ("colorproc", "halftone", "render3d")

_ROOT = Path(__file__).resolve().parent.parent


def _writable_folder(path: Path) -> bool:
    """Whether a file can be created in ``path`` (created if missing), as numba itself tests it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _private_folder(path: Path) -> bool:
    """Whether ``path`` is (or was just made) a folder of this user's alone: numba's cache files are
    pickles, so a folder another user could write to must never be loaded from."""
    try:
        path.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError:
        return False
    try:
        st = os.lstat(path)
    except OSError:
        return False
    owner_ok = not hasattr(os, "getuid") or st.st_uid == os.getuid()
    return stat.S_ISDIR(st.st_mode) and owner_ok and not st.st_mode & 0o077 and _writable_folder(path)


def _user_cache_root() -> Path:
    from numba.misc.appdirs import AppDirs

    return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)


def _install_writable() -> bool:
    """Whether numba can cache beside the sources of every package (their ``__pycache__`` folders)."""
    return all(_writable_folder(_ROOT / p / "__pycache__") for p in PACKAGES if (_ROOT / p).is_dir())


def cache_folder() -> str:
    """Where this process's kernels are cached: ``NUMBA_CACHE_DIR`` when set (by the user, or by
    :func:`ensure_cache`), the packages' own ``__pycache__`` folders when they are writable, else
    the user's cache folder."""
    if numba.config.CACHE_DIR:
        return str(numba.config.CACHE_DIR)
    if _install_writable():
        return "__pycache__ beside the sources"
    return str(_user_cache_root())


def ensure_cache() -> str | None:
    """Make sure numba can cache the kernels; returns the folder chosen here, or None when numba's
    own choice (beside the sources, or the user's cache folder) works or the user set
    ``NUMBA_CACHE_DIR``. Called once, when :mod:`colorproc` is imported."""
    if numba.config.CACHE_DIR or _install_writable():
        return None
    if _writable_folder(_user_cache_root()):
        return None
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    folder = Path(tempfile.gettempdir()) / f"printkit-numba-{uid}"
    if not _private_folder(folder):
        folder = Path(tempfile.mkdtemp(prefix="printkit-numba-"))  # this run only: nothing else is safe
    numba.config.CACHE_DIR = str(folder)
    return str(folder)


def _kernel_name(event) -> str:
    func = event.data["dispatcher"].py_func
    return f"{func.__module__}.{func.__qualname__}"


class CompileLog:
    """Records the kernels numba compiles while it is active (``with CompileLog() as log:``).

    ``kernels``: name -> ``{"compiles": n, "seconds": s, "seconds_inclusive": s}``, where ``seconds``
    excludes the time spent compiling the kernels it calls (a caller compiles its callees as it is
    typed) and ``compiles`` counts signatures. ``total_s`` is the wall time of the outermost compiles.
    """

    def __init__(self):
        self.kernels: dict[str, dict] = {}
        self.total_s = 0.0
        self._stack: list[list[float]] = []
        self._listener = None

    def __enter__(self):
        from numba.core import event

        log = self

        class _Listener(event.Listener):
            def on_start(self, ev):
                log._stack.append([time.perf_counter(), 0.0])

            def on_end(self, ev):
                t0, inner = log._stack.pop()
                dt = time.perf_counter() - t0
                if log._stack:
                    log._stack[-1][1] += dt
                else:
                    log.total_s += dt
                rec = log.kernels.setdefault(_kernel_name(ev), {"compiles": 0, "seconds": 0.0,
                                                                "seconds_inclusive": 0.0})
                rec["compiles"] += 1
                rec["seconds"] += dt - inner
                rec["seconds_inclusive"] += dt

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc):
        from numba.core import event

        event.unregister("numba:compile", self._listener)
        return False


@contextlib.contextmanager
def compile_notice(prog: str, estimate_s: float | None = None, say=None):
    """While active, the first time numba starts compiling, ``say`` (default: a line on stderr) is
    told once: ``"{prog}: compiling kernels for first use, about N s; later runs skip this"``
    (``estimate_s``: the measured cold time of the command's usual job, rounded; None leaves the
    figure out)."""
    from numba.core import event

    if say is None:
        def say(text):
            print(text, file=sys.stderr, flush=True)

    about = f", about {max(1, round(estimate_s))} s" if estimate_s else ""
    told = []

    class _Notice(event.Listener):
        def on_start(self, ev):
            if not told:
                told.append(True)
                say(f"{prog}: compiling kernels for first use{about}; later runs skip this")

        def on_end(self, ev):
            pass

    listener = _Notice()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)



class Kernel(CPUDispatcher):
    """A numba CPU dispatcher whose calls from compiled code compile for the arguments' plain types.

    While numba infers a caller's types, it types a constant argument, and a loop variable that
    starts as a constant, as a literal (``Literal[int](0)``), and compiles the callee for that literal
    before compiling it again for ``int64``: every callee of a loop that starts at 0 was compiled
    twice, and a callee given the constants 1 and -1 once per constant. A kernel of this class is
    typed with :func:`numba.core.types.unliteral` of each argument, so it has one signature per set of
    plain types, except for the parameters named in ``literal_params``: a kernel that is meant to
    compile one lean variant per constant (a direction of +1 or -1 folded into its index arithmetic)
    names them, and gets numba's own typing for those.
    """

    #: The parameters typed as numba types them (names, and their positions).
    literal_params: frozenset = frozenset()
    literal_positions: frozenset = frozenset()

    def get_call_template(self, args, kws):
        keep = self.literal_positions
        args = tuple(a if i in keep else types.unliteral(a) for i, a in enumerate(args))
        kws = {k: v if k in self.literal_params else types.unliteral(v) for k, v in kws.items()}
        return super().get_call_template(args, kws)


def njit(func=None, *, cache: bool = False, literal: tuple[str, ...] = (), locals: dict | None = None,
         **options):
    """numba's ``njit`` with the same options (``cache``, ``nogil``, ``inline``, ``fastmath``,
    ``error_model``, ...), returning a :class:`Kernel`. ``literal``: names of the parameters whose
    constant values each compile a variant of their own (see :class:`Kernel`); every other argument
    is compiled for its plain type (``literal_params`` are not kept when a kernel is pickled to
    another process: there it compiles for plain types). ``@njit`` and ``@njit(**options)`` both
    work; signatures given up front are not taken (every kernel compiles on first use)."""
    if func is not None and not callable(func):
        raise TypeError("colorproc.jit.njit takes no signatures: kernels compile on first use")
    targetoptions = dict(options, nopython=True, boundscheck=options.get("boundscheck"))

    def wrap(fn):
        params = inspect.signature(fn).parameters
        positional = [n for n, q in params.items() if q.kind in (q.POSITIONAL_ONLY, q.POSITIONAL_OR_KEYWORD)]
        unknown = [n for n in literal if n not in positional]
        if unknown:
            raise TypeError(f"colorproc.jit.njit: {fn.__qualname__} has no positional parameter {unknown[0]!r} "
                            "(literal=)")
        if numba.config.DISABLE_JIT:  # NUMBA_DISABLE_JIT=1: the plain Python function, as numba's njit gives
            return fn
        disp = Kernel(py_func=fn, locals=dict(locals or {}), targetoptions=targetoptions)
        if literal:
            disp.literal_params = frozenset(literal)
            disp.literal_positions = frozenset(positional.index(n) for n in literal)
        if cache:
            disp.enable_caching()
        return disp

    return wrap(func) if func is not None else wrap
