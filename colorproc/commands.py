"""What the command-line tools of the toolkit share (``colorproc``, ``halftone``, ``render3d``,
``print-preview``).

- :class:`Parser`: argparse with its errors as one line, ``PROG: error: MESSAGE (see PROG --help)``,
  exit status 2, instead of the usage block followed by the message.
- :func:`run`: runs a command's body and maps what it raises to one line on stderr and an exit
  status: 2 for bad input or options, 130 for Ctrl-C, 143 for SIGTERM, 1 for an internal error (a
  bug of ours; ``--debug`` shows every traceback, the exit status stays the same).
- SIGTERM is raised in the main thread as :class:`Terminated` (a ``KeyboardInterrupt``) while a
  command runs, so the clean-up that Ctrl-C gets (temporary files, staging folders) runs for it too.
  Once: a second SIGTERM ends the process at once. Like Ctrl-C it takes effect when the running
  compiled kernel returns (between Python steps).
- Warnings are one line each, ``PROG: warning: MESSAGE``.
- :func:`ink_limit_percent`: the one unit of ``--ink-limit`` in every command (percent).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import math
import os
import signal
import sys
import threading
import traceback
import warnings

__all__ = ["UsageError", "Terminated", "Parser", "run", "ink_limit_percent", "one_line", "raise_terminated",
           "INK_LIMIT_FLOOR", "add_max_memory", "max_memory", "on_forced_stop", "STOP_GRACE_S",
           "stderr_is_terminal"]


class UsageError(ValueError):
    """Bad options or input found by a command itself (exit status 2)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that clean-up code runs as it does for Ctrl-C."""


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors raise :class:`UsageError` (one line, exit status 2),
    with ``--version`` (the toolkit's version)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        from . import __version__

        if "--version" not in self._option_string_actions:
            self.add_argument("--version", action="version", version=f"%(prog)s (printkit) {__version__}")

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)")


def stderr_is_terminal() -> bool:
    """Whether stderr is a terminal: progress bars are drawn only there (a log file gets no redrawn
    lines)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (its type's name when it has none)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def raise_terminated(signum, frame):
    """A SIGTERM handler: raise :class:`Terminated` in the main thread, so that the clean-up Ctrl-C
    gets runs for SIGTERM too (worker processes of a batch install it themselves)."""
    # once only: a second SIGTERM during the clean-up ends the process at once
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    raise Terminated()


@contextlib.contextmanager
def _sigterm_as_interrupt():
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        previous = signal.signal(signal.SIGTERM, raise_terminated)
    except (ValueError, OSError):  # pragma: no cover - no signals here (embedded interpreter)
        yield
        return
    try:
        yield
    finally:
        if previous is not None:  # None: a handler installed outside Python, which we cannot restore
            signal.signal(signal.SIGTERM, previous)


def run(prog: str, parser: argparse.ArgumentParser, body, argv=None, *, bad_input=(), compile_estimate=None) -> int:
    """Parse ``argv`` with ``parser`` and return the exit status of ``body(args)``.

    Exceptions of the types in ``bad_input`` (besides :class:`UsageError`, ``ValueError``,
    ``TypeError`` and ``OSError``) are bad input: one line ``PROG: error: ...`` and status 2.
    When ``body`` is about to compile kernels (a first use), the user is told so once on stderr
    (:func:`colorproc.jit.compile_notice`; not with ``--quiet``), with ``compile_estimate(args)``
    seconds as the expected time (None: no figure).
    """
    bad = (UsageError, ValueError, TypeError, OSError) + tuple(bad_input)
    args = None
    # a forced stop ends the process: only for a command line, not for main([...]) called in a
    # Python session (a notebook's interrupt would end its kernel)
    watch = _stop_watch(prog) if argv is None else contextlib.nullcontext()
    with _sigterm_as_interrupt(), watch:
        try:
            args = parser.parse_args(argv)
            from .jit import compile_notice

            notice = (contextlib.nullcontext() if getattr(args, "quiet", False) else
                      compile_notice(prog, compile_estimate(args) if compile_estimate else None, _say_above_bars))
            with notice, _warnings_as_lines(prog), _names_print_as_bytes(), _pillow_logs_quiet():
                return int(body(args) or 0)
        except bad as exc:
            if getattr(args, "debug", False):
                traceback.print_exc()
            print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:
            return _stopped(prog, exc)
        except SystemError as exc:
            # a signal whose handler ran inside a compiled function's dispatch (its arguments being
            # typed): the dispatcher reports "a result with an exception set", the stop as its cause
            stop = exc.__cause__ or exc.__context__
            if isinstance(stop, KeyboardInterrupt):
                return _stopped(prog, stop)
            return _internal(prog, parser, args, exc)
        except Exception as exc:  # a bug of ours: one line unless --debug
            return _internal(prog, parser, args, exc)


#: Seconds a command stopped by SIGTERM or Ctrl-C is given to end by its own clean-up before it is
#: ended for it (:func:`_stop_watch`).
STOP_GRACE_S = 1.5
_STOP_HOOKS: list = []


def on_forced_stop(hook):
    """Call ``hook()`` if the running command is ended for it (see :func:`_stop_watch`): a helper
    process to kill, say. Returns a function that takes the hook back."""
    _STOP_HOOKS.append(hook)
    return lambda: _STOP_HOOKS.remove(hook) if hook in _STOP_HOOKS else None


@contextlib.contextmanager
def _stop_watch(prog: str):
    """Within the block, a command stops within :data:`STOP_GRACE_S` of SIGTERM or Ctrl-C even while
    its main thread is inside one long call (a numpy operation over a whole page, a codec, a
    compiled kernel): Python runs a signal's handler only between such calls, so a watching thread
    is woken by the signal itself (:func:`signal.set_wakeup_fd`) and, when the command has not ended
    by its own clean-up within the grace time, removes its unfinished outputs
    (:func:`colorproc.outputs.remove_unfinished`), runs the :func:`on_forced_stop` hooks, says
    ``PROG: terminated`` (or ``interrupted``) and ends the process with status 143 (130)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        previous = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except (ValueError, OSError):  # pragma: no cover - no signals here
        os.close(r)
        os.close(w)
        yield
        return
    done = threading.Event()

    def watch():
        while True:
            try:
                data = os.read(r, 1)
            except OSError:
                return
            if not data or done.is_set():
                return
            if data[0] not in (signal.SIGTERM, signal.SIGINT) or done.wait(STOP_GRACE_S):
                continue
            from .outputs import COMMIT_LOCK, remove_unfinished

            COMMIT_LOCK.acquire(timeout=10.0)  # a set being moved into place goes in whole; held to the end
            remove_unfinished()
            for hook in list(_STOP_HOOKS):
                with contextlib.suppress(Exception):
                    hook()
            term = data[0] == signal.SIGTERM
            with contextlib.suppress(OSError, ValueError):
                sys.stdout.flush()
                sys.stderr.write(f"{prog}: {'terminated' if term else 'interrupted'}\n")
                sys.stderr.flush()
            os._exit(143 if term else 130)

    watcher = threading.Thread(target=watch, name="stop-watch", daemon=True)
    try:
        watcher.start()
        yield
    finally:
        done.set()
        try:
            signal.set_wakeup_fd(previous)
        finally:
            os.close(w)
            if watcher.is_alive():
                watcher.join(1.0)
            os.close(r)


def _stopped(prog: str, exc: KeyboardInterrupt) -> int:
    term = isinstance(exc, Terminated)
    print(f"{prog}: {'terminated' if term else 'interrupted'}", file=sys.stderr)
    return 143 if term else 130


def _internal(prog: str, parser, args, exc: Exception) -> int:
    """A bug of ours: one line unless ``--debug``, status 1."""
    if getattr(args, "debug", False):
        traceback.print_exc()
    has_debug = any("--debug" in a.option_strings for a in parser._actions)
    hint = " (run with --debug for the traceback)" if has_debug else ""
    print(f"{prog}: internal error: {type(exc).__name__}: {one_line(exc)}{hint}", file=sys.stderr)
    return 1


@contextlib.contextmanager
def _pillow_logs_quiet():
    """Within the block, Pillow's log records are not printed: it logs what it refuses in a file (a
    TIFF's sample count) before it raises, and the raised error becomes the command's one line."""
    quiet = logging.NullHandler()
    logger = logging.getLogger("PIL")
    logger.addHandler(quiet)
    try:
        yield
    finally:
        logger.removeHandler(quiet)


@contextlib.contextmanager
def _names_print_as_bytes():
    """Within the block, a file name that is not valid in the locale's encoding (bytes that are not
    UTF-8, held as surrogates) prints on stdout as its own bytes, as ``ls`` prints it, rather than
    failing the job after its files were written; stderr shows it escaped."""
    saved = []
    for stream, errors in ((sys.stdout, "surrogateescape"), (sys.stderr, "backslashreplace")):
        if hasattr(stream, "reconfigure") and getattr(stream, "errors", errors) == "strict":
            with contextlib.suppress(ValueError, OSError, io.UnsupportedOperation):
                stream.reconfigure(errors=errors)
                saved.append(stream)
    try:
        yield
    finally:
        for stream in saved:
            with contextlib.suppress(ValueError, OSError, io.UnsupportedOperation):
                stream.reconfigure(errors="strict")


@contextlib.contextmanager
def _warnings_as_lines(prog: str):
    """Within the block, a warning is one line ``PROG: warning: MESSAGE`` on stderr (not Python's
    file, line and source text), each message once."""
    seen = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        if text not in seen:
            seen.add(text)
            _say_above_bars(f"{prog}: warning: {text}")

    with warnings.catch_warnings():
        warnings.showwarning = show
        # the toolkit's own warnings (user warnings) are shown, whatever filter the caller set
        warnings.simplefilter("default", UserWarning)
        yield


def _say_above_bars(text: str) -> None:
    """A line on stderr that leaves a progress bar (tqdm) being drawn intact."""
    if "tqdm" in sys.modules:
        from tqdm import tqdm

        tqdm.write(text, file=sys.stderr)
    else:
        print(text, file=sys.stderr, flush=True)


#: The name that means standard input (as IN) or standard output (as OUT).
STDIO = "-"


@contextlib.contextmanager
def standard_streams(src, out, suffix: str = ".png"):
    """``(src, out)`` as paths a command reads and writes, where either may be :data:`STDIO`:
    standard input is copied into a temporary file first (formats are told by their content), and
    an output to standard output is written to a temporary ``out`` (``suffix`` chooses its format),
    then copied to standard output whole once the command has succeeded (nothing is written there
    when it fails). Messages about the temporary files name them ``<stdin>`` and ``<stdout>``."""
    import shutil
    import tempfile
    import warnings

    if src != STDIO and out != STDIO:
        yield src, out
        return
    with tempfile.TemporaryDirectory(prefix="printkit-stdio-") as tmp:
        names = {}
        if src == STDIO:
            src = os.path.join(tmp, "stdin")
            with open(src, "wb") as fh:  # streamed: the readers' size and memory limits then apply
                shutil.copyfileobj(sys.stdin.buffer, fh, 1 << 20)
            if os.path.getsize(src) == 0:
                raise UsageError("<stdin>: no image data on standard input")
            names[src] = "<stdin>"
        if out == STDIO:
            out = os.path.join(tmp, "stdout" + suffix)
            names[out] = "<stdout>"

        def renamed(text: str) -> str:
            for path, name in names.items():
                text = text.replace(path, name)
            return text

        caught: list = []
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                yield src, out
        except (ValueError, TypeError, OSError) as exc:  # bad input: the message names the streams
            text = one_line(exc)
            if not any(path in text for path in names):
                raise
            raise UsageError(renamed(text)) from None
        finally:  # the warnings, naming the streams, to the command's own handling
            for w in caught:
                message = w.message
                if renamed(str(message)) != str(message):
                    with contextlib.suppress(Exception):  # the same warning class, its other arguments kept
                        message = type(message)(renamed(str(message)), *message.args[1:])
                warnings.warn_explicit(message, w.category, w.filename, w.lineno)
        if names.get(out) == "<stdout>":
            sys.stdout.flush()
            with open(out, "rb") as fh:
                shutil.copyfileobj(fh, sys.stdout.buffer)
            sys.stdout.buffer.flush()


def catalog_lines(rows, indent: str = "") -> str:
    """``--list``: one line per ``(name, description, aliases)`` row, the names in a column."""
    width = max((len(name) for name, _, _ in rows), default=0)
    return "\n".join(f"{indent}{name:<{width}}  {text}" + (f" (also {', '.join(aliases)})" if aliases else "")
                     for name, text, aliases in rows)


def add_output_option(parser, help: str) -> None:
    """``-o OUT`` / ``--output OUT``: the output of every command (a command with a positional OUT
    takes that too; :func:`output_of`)."""
    parser.add_argument("-o", "--output", dest="output_option", metavar="OUT", help=help)


def output_of(args):
    """The output ``args`` name by ``-o`` or by the positional OUT (None when neither); a
    :class:`UsageError` when both are given."""
    given, option = getattr(args, "output", None), getattr(args, "output_option", None)
    if given is not None and option is not None:
        raise UsageError(f"give the output once, as -o {option} or as OUT {given}, not both")
    return option if option is not None else given


def add_max_memory(parser) -> None:
    """The ``--max-memory SIZE`` option of every command (the job's estimate is checked against it
    before the job allocates; :mod:`colorproc.memory`)."""
    parser.add_argument("--max-memory", metavar="SIZE",
                        help="the most memory the job may take (8G, 512M; default: three quarters of this "
                             "machine's, or PRINTKIT_MAX_MEMORY); a job estimated above it is refused before it starts")


def max_memory(args) -> int:
    """The byte limit of a command's job: ``--max-memory``, else :func:`colorproc.memory.memory_limit`."""
    from .memory import memory_limit, parse_bytes

    value = getattr(args, "max_memory", None)
    return memory_limit() if value is None else parse_bytes(value, "--max-memory")


#: ``--ink-limit`` (percent of total ink) lies above this and at most 400 (four solid inks); 4 or
#: less reads as the library's fraction (3.0 = 300 %) given by mistake.
INK_LIMIT_FLOOR = 4.0

#: The print defaults every command shares: print-preview, halftone's cmyk-* methods and
#: ``colorproc convert --to cmyk`` (grey-component replacement and total ink in percent), and the
#: device resolution, screen ruling and input resolution of the screened ones (1200 dpi / 150 lpi:
#: 8 device pixels a cell, 65 tone levels a plate; print-preview's options take them too).
PRINT_DEFAULTS = {"dpi": 1200.0, "lpi": 150.0, "ppi": 150.0, "gcr": 0.8, "ink_limit_percent": 300.0,
                  "viewing_distance_mm": 300.0}

#: A resolution tag below this (72 and 96 are what cameras and screens write) is not a print's: an
#: input tagged so is printed at :data:`PRINT_DEFAULTS`' ``ppi`` unless ``--ppi`` says otherwise.
MIN_PRINT_PPI = 100.0


def input_ppi(given, file_dpi) -> tuple[float, str]:
    """The resolution an input image is printed at, and why: ``given`` (``--ppi``) when not None;
    else the file's resolution tag ``file_dpi`` (``(x, y)`` dots per inch, or None) when it is a
    print resolution (:data:`MIN_PRINT_PPI` or more; x when x and y differ); else the default."""
    default = PRINT_DEFAULTS["ppi"]
    if given is not None:
        return float(given), "given"
    if not file_dpi:
        return default, f"the default {default:g} (the file states no resolution)"
    x = float(file_dpi[0])
    if math.isfinite(x) and abs(x - round(x)) < 0.01:  # PNG's pixels per metre: 299.9994 for 300
        x = float(round(x))
    if not math.isfinite(x) or x < MIN_PRINT_PPI:
        return default, (f"the default {default:g} (the file says {x:g} dpi, a screen's resolution, not a "
                         "print's)")
    return x, "the file's resolution"


#: The ``--ink-limit`` help of every command (the range :func:`ink_limit_percent` takes).
INK_LIMIT_HELP = f"total ink limit in percent, above {INK_LIMIT_FLOOR:g} and at most 400 (e.g. 300)"


def ink_limit_percent(value, flag: str = "--ink-limit") -> float:
    """``--ink-limit`` in percent, checked, as the fraction the library takes (300 -> 3.0)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{flag}: expected a percentage of total ink (e.g. 300), got {value!r}") from None
    if not math.isfinite(v) or not INK_LIMIT_FLOOR < v <= 400.0:
        hint = f" (did you mean {v * 100:g}?)" if math.isfinite(v) and 0 < v <= INK_LIMIT_FLOOR else ""
        raise UsageError(f"{flag}: the total ink limit is in percent, above {INK_LIMIT_FLOOR:g} and at most "
                         f"400 (e.g. 300); got {v:g}{hint}")
    return v / 100.0
