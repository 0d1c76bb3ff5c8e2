"""Outputs written all or nothing, for every command and job of the toolkit.

- :func:`check_output`: may this path be written as an output (not an input, not a folder, in an
  existing folder)? Nothing is written.
- :func:`staged_outputs`: several files written as one, beside their targets, renamed in together
  (the files a failure part-way had replaced are put back).
- :func:`staged_folder`: a folder's whole set of files (print-preview's outputs) written into a
  staging folder beside it and swapped in whole, so that the old set or the new set is there, never a
  mix, even when the process is killed part-way; staging folders that killed runs left are removed
  by the next run.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import secrets
import shutil
import stat
import threading
import time

from .errors import ImageFileError, ImageTypeError

__all__ = ["check_output", "staged_outputs", "staged_folder", "exchange_paths", "StagedFile", "STAGING_MARK"]


def _path(path) -> str:
    """``path`` as a str, or :class:`ImageTypeError` for what is not a path."""
    try:
        return os.fsdecode(os.fspath(path))
    except TypeError:
        raise ImageTypeError(f"path: expected a file path (str or os.PathLike), got {type(path).__name__}") from None


def _protected_match(path: str, protect) -> str | None:
    if protect is None:
        return None
    if isinstance(protect, (str, bytes, os.PathLike)):
        protect = [protect]
    real = os.path.realpath(path)
    exists = os.path.exists(path)
    for q in protect:
        q = os.fsdecode(os.fspath(q))
        if os.path.realpath(q) == real:
            return q
        if exists:
            with contextlib.suppress(OSError):
                if os.path.samefile(q, path):
                    return q
    return None


def check_output(path, *, protect=(), overwrite: bool = True) -> str:
    """Check that ``path`` may be written as an output file, without writing anything.

    The checks :func:`colorproc.write_image` makes before it encodes: not one of the ``protect`` files (same
    real path or hard link), not a directory, not existing when ``overwrite`` is False, in an existing
    directory. Commands that write several files call it on every one first, so that a bad name
    stops them before the first file is written. Returns the path as a string; raises
    :class:`ImageFileError`.
    """
    p = _path(path)
    hit = _protected_match(p, protect)
    if hit is not None:
        raise ImageFileError(
            p, f"refusing to overwrite a protected file (it is {hit}, an input); choose another output"
        )
    if os.path.isdir(p):
        raise ImageFileError(p, "is a directory")
    if not overwrite and os.path.lexists(p):
        raise ImageFileError(p, "already exists, and overwriting is off")
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise ImageFileError(p, f"the directory {parent} does not exist")
    return p


@contextlib.contextmanager
def staged_outputs(paths, *, protect=(), overwrite: bool = True):
    """Write several files as one: all of them, or none and nothing touched.

    Every path is checked first (:func:`check_output`). The block gets ``{path: temporary path}``:
    each temporary is an empty file beside its target whose name ends with the target's extension,
    so :func:`colorproc.write_image` (or anything else) can write it as it would the target. When the block
    ends without an exception every temporary is renamed over its target; otherwise they are all
    removed and the existing files of those names are left as they were. If a rename fails part-way
    (or Ctrl-C comes then), the files already replaced are put back from hard links kept beside
    them, so the set is never mixed; a folder without hard links makes it an error before anything
    is replaced.

    >>> import os, tempfile
    >>> import numpy as np
    >>> from colorproc import write_image
    >>> with tempfile.TemporaryDirectory() as d:
    ...     names = [os.path.join(d, f"p-{c}.png") for c in "LAB"]
    ...     with staged_outputs(names) as tmp:
    ...         for i, name in enumerate(names):
    ...             _ = write_image(tmp[name], np.full((2, 2), i / 2))
    ...     sorted(os.listdir(d))
    ['p-A.png', 'p-B.png', 'p-L.png']
    """
    finals = [check_output(p, protect=protect, overwrite=overwrite) for p in paths]
    if len({os.path.realpath(p) for p in finals}) != len(finals):
        raise ImageFileError(finals[0], "two of the outputs are the same file")
    staged: dict[str, str] = {}
    try:
        for p in finals:
            staged[p] = _new_file_beside(p, f".tmp{os.path.splitext(p)[1]}")
        try:
            yield dict(staged)
        except OSError as exc:
            where = finals[0] if len(finals) == 1 else os.path.dirname(finals[0]) or "."
            named = _named_after(exc, {t: p for p, t in staged.items()}, where, len(finals) > 1)
            if named is exc:
                raise
            raise named from None
        with COMMIT_LOCK:
            _replace_all([(staged[p], p) for p in finals])
    finally:
        for tmp in staged.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            untrack(tmp)


#: The errors of a write that found no room or no way to store the data.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO}


def _named_after(exc: OSError, temporaries: dict, where: str, folder: bool = False) -> OSError:
    """``exc``, raised while a job wrote its staged outputs, as the user should read it: a temporary
    path in its message (a key of ``temporaries``, a file or a folder) becomes the final one, and a
    write error that names no file (a full disk: ``No space left on device``) names ``where`` (the
    output file, or with ``folder`` the folder of the outputs)."""
    if isinstance(exc, ImageFileError):
        path = exc.path
        for tmp, final in temporaries.items():
            if path == tmp or path.startswith(tmp + os.sep):
                return ImageFileError(final + path[len(tmp):], exc.problem)
        return exc
    if exc.errno in _WRITE_ERRNOS:
        name = os.fsdecode(exc.filename) if exc.filename else None
        if name is not None:  # an error that names a file is relabelled only when it is a temporary
            mine = [(tmp, final) for tmp, final in temporaries.items()
                    if name == tmp or name.startswith(tmp + os.sep)]
            if not mine:
                return exc
            tmp, final = mine[0]
            where, folder = final + name[len(tmp):], False
        problem = "the outputs could not be written there" if folder else "could not be written"
        return ImageFileError(where, f"{problem} ({exc.strerror or exc})")
    return exc


def _replace_all(moves) -> None:
    """Rename every ``(new, target)`` of ``moves`` over its target, all or none: hard links to the
    files about to be replaced are kept until every rename is made, so that a failure (or Ctrl-C)
    part-way puts back the ones already replaced."""
    backups: dict[str, str] = {}
    done: list[str] = []
    try:
        for _, p in moves:
            if os.path.lexists(p):
                backups[p] = _link_beside(p)
        for new, p in moves:
            try:
                os.replace(new, p)
            except OSError as exc:
                raise ImageFileError(p, f"could not be written ({exc.strerror or exc})") from None
            done.append(p)
    except BaseException:
        for p in reversed(done):  # undo the renames already made
            with contextlib.suppress(OSError):
                if p in backups:
                    os.replace(backups.pop(p), p)
                else:
                    os.unlink(p)
        raise
    finally:
        for b in backups.values():
            with contextlib.suppress(OSError):
                os.unlink(b)


def _free_name(directory: str, name_of, make, path: str, doing: str) -> str:
    """``make(name)`` for the first free ``directory/name_of(random hex)``; returns the name. Errors
    name ``path`` and say what could not be done (``doing``)."""
    for _ in range(100):
        name = os.path.join(directory, name_of(secrets.token_hex(6)))
        try:
            make(name)
            return name
        except FileExistsError:
            continue
        except OSError as exc:
            raise ImageFileError(path, f"cannot {doing} ({exc.strerror or exc})") from None
    raise ImageFileError(path, "cannot find a free name beside it")  # pragma: no cover


def _beside(path: str, suffix: str, make, doing: str) -> str:
    """``make(name)`` for a free name ``.<base>.<random><suffix>`` beside ``path``; returns the name."""
    base = os.path.basename(path)[:180]
    return _free_name(os.path.dirname(os.path.abspath(path)), lambda h: f".{base}.{h}{suffix}", make, path, doing)


def _new_file_beside(path: str, suffix: str) -> str:
    """An empty new file beside ``path`` (mode 0666 less the umask, as for any new file), tracked as
    unfinished (:func:`remove_unfinished`) until it is renamed into place or removed."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    return track(_beside(path, suffix, lambda name: os.close(os.open(name, flags, 0o666)), "create a file beside it"))


#: The temporaries and staging folders this process is writing, until each is renamed into place
#: or removed: what :func:`remove_unfinished` deletes.
_UNFINISHED: dict = {}
#: Held while outputs are moved into place (or put back): a forced stop waits for it, so that a set
#: is never left half replaced.
COMMIT_LOCK = threading.RLock()


def track(path: str, folder: bool = False) -> str:
    """Record ``path`` (a temporary file, or with ``folder`` a staging folder) as unfinished; returns it."""
    _UNFINISHED[path] = folder
    return path


def untrack(path: str) -> None:
    """``path`` is finished: renamed into place, or removed."""
    _UNFINISHED.pop(path, None)


def remove_unfinished() -> None:
    """Delete every unfinished output of this process (for a command that is stopped while its job is
    inside a long call and cannot run its own clean-up; :func:`colorproc.commands.run`). The caller
    holds :data:`COMMIT_LOCK`, so no set is being moved into place meanwhile."""
    for path, folder in list(_UNFINISHED.items()):
        for _ in range(3):  # a job thread may still be adding a file to a folder
            if folder:
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    os.unlink(path)
            if not os.path.lexists(path):
                break
        untrack(path)


class StagedFile:
    """A file written in parts (a writer's base): into a new file beside ``path`` (named as
    :func:`staged_outputs` names its temporaries; mode 0666 less the umask), completed by
    :meth:`close`, which lets the subclass write the rest (:meth:`_complete`), makes it durable and
    renames it into place; :meth:`abort`, or leaving the ``with`` block by an exception, removes it.
    Subclasses write to ``self._fh`` and may drop work of their own in :meth:`_drop`."""

    def __init__(self, path, suffix: str = ".tmp"):
        self.path = _path(path)
        self._tmp = _new_file_beside(self.path, suffix)
        self._fh = open(self._tmp, "r+b")

    def _complete(self) -> None:
        """Check that every part came and write what ends the file (subclasses)."""

    def _drop(self) -> None:
        """Cancel work still pending (subclasses)."""

    def close(self) -> str:
        """Complete the file and rename it into place; returns its path."""
        if self._fh is None:
            return self.path
        try:
            self._complete()
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            self._fh = None
            with COMMIT_LOCK:
                os.replace(self._tmp, self.path)
                untrack(self._tmp)
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self) -> None:
        """Remove the unfinished file."""
        self._drop()
        if self._fh is not None:
            with contextlib.suppress(OSError):
                self._fh.close()
            self._fh = None
        with contextlib.suppress(OSError):
            os.unlink(self._tmp)
        untrack(self._tmp)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


def _link_beside(path: str) -> str:
    """A hard link beside ``path`` to the file (or symbolic link) it names now."""
    return _beside(path, ".bak", lambda name: os.link(path, name, follow_symlinks=False),
                   "keep the file it replaces")


# ---------------------------------------------------------------------------------------------------
# A folder's set of files, swapped in whole
# ---------------------------------------------------------------------------------------------------

#: What the staging folders beside a target folder are called: ``.<name><STAGING_MARK><random>``;
#: the old set, between the swap and its removal, is ``.<name>.old-<random>``.
STAGING_MARK = ".partial-"
_OLD_MARK = ".old-"
#: A staging folder this old (seconds since it last changed) whose lock no process holds was left
#: by a killed run and is removed by the next run into the same folder.
STALE_AFTER_S = 60.0

_RENAME_EXCHANGE = 2
_libc = None


def _renameat2():
    global _libc
    if _libc is None:
        try:
            _libc = ctypes.CDLL(None, use_errno=True)
            _libc.renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                                        ctypes.c_uint]
        except (OSError, AttributeError):
            _libc = False
    return _libc.renameat2 if _libc else None


def exchange_paths(a, b) -> bool:
    """Swap the two existing paths ``a`` and ``b`` in one atomic step (Linux ``renameat2`` with
    ``RENAME_EXCHANGE``): every observer, and a crash at any moment, sees either both as they were or
    both swapped. Returns False where the system or the file system cannot (nothing is changed);
    raises ``OSError`` for any other failure."""
    fn = _renameat2()
    if fn is None:
        return False
    at_fdcwd = -100
    if fn(at_fdcwd, os.fsencode(os.fspath(a)), at_fdcwd, os.fsencode(os.fspath(b)), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), os.fspath(a))


def _lock(fd) -> bool:
    """Take the exclusive lock of an open folder without waiting: False if a live process holds it."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no locks, nothing is taken for stale
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


#: The file every staging folder holds while it is written (removed just before the swap): with the
#: 12-hex-digit suffix of its name, what tells a staging folder a killed run left from a folder of
#: the user's that happens to be named alike.
_MARKER = ".printkit-staging"
_SUFFIX = re.compile(r"[0-9a-f]{12}")


def _is_cwd(folder: str) -> bool:
    try:
        return os.path.samefile(folder, os.getcwd())
    except OSError:
        return False


def _staging_places(folder: str) -> list[str]:
    """Where the staging folders of ``folder`` are made, first: beside it; inside it when it cannot
    be exchanged whole anyway and its parent may not be writable (a mount point, whose files a
    rename cannot take out of its file system; the working directory; a link) or when its parent is
    not writable. Stale ones are looked for in both places."""
    parent = os.path.dirname(folder)
    if os.path.isdir(folder) and (os.path.ismount(folder) or os.path.islink(folder) or _is_cwd(folder)
                                  or not os.access(parent, os.W_OK | os.X_OK)):
        return [folder, parent]
    return [parent] + ([folder] if os.path.isdir(folder) else [])


def _remove_stale(folder: str) -> list[str]:
    """Remove the staging folders of ``folder`` that killed runs left: named as this module names
    them, holding its marker (an old set: not needed), unlocked and unchanged for
    :data:`STALE_AFTER_S`; without the marker only when empty (a run killed before it wrote one). An old set left between the two renames of a system without the atomic
    exchange is put back when ``folder`` is missing. Returns what was removed."""
    name = os.path.basename(folder)
    removed = []
    for place in _staging_places(folder):
        try:
            entries = os.listdir(place)
        except OSError:
            continue
        for entry in sorted(entries):
            for mark in (STAGING_MARK, _OLD_MARK):
                prefix = f".{name}{mark}"
                if entry.startswith(prefix) and _SUFFIX.fullmatch(entry[len(prefix):]):
                    break
            else:
                continue
            path = os.path.join(place, entry)
            try:
                if not os.path.isdir(path) or os.path.islink(path):
                    continue
                stale = time.time() - os.stat(path).st_mtime >= STALE_AFTER_S
                if mark == STAGING_MARK and not os.path.isfile(os.path.join(path, _MARKER)):
                    if stale:  # a run killed between making the folder and its marker: still empty
                        try:
                            os.rmdir(path)  # fails unless empty: nothing of anyone's is lost
                            removed.append(path)
                        except OSError:
                            pass
                    continue
                if not stale:
                    continue
                fd = os.open(path, os.O_RDONLY)
            except OSError:
                continue
            try:
                if not _lock(fd):
                    continue
                if mark == _OLD_MARK and not os.path.lexists(folder):
                    os.rename(path, folder)  # the old set, put back where it was
                    continue
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
            except OSError:
                continue
            finally:
                os.close(fd)
    return removed


def _new_folder_in(place: str, folder: str, mark: str) -> str:
    """A new folder ``.<name><mark><random>`` in ``place`` (0777 less the umask, as any new folder)."""
    name = os.path.basename(folder)
    return _free_name(place, lambda h: f".{name}{mark}{h}", os.mkdir, folder, f"write beside it in {place}")


def _refuse_protected(paths, protect) -> None:
    for p in paths:
        hit = _protected_match(p, protect)
        if hit is not None:
            raise ImageFileError(p, f"refusing to overwrite a protected file (it is {hit}, an input); "
                                    "choose another output folder")


def _swappable(folder: str, stage: str, present: set, owned: set, protect) -> bool:
    """Whether the whole folder may be exchanged for the staging one: the staging folder is beside
    it, it holds only earlier outputs, none of them an input, and it is not a link, a mount point or
    the working directory (whose processes would be left in the removed folder)."""
    if os.path.dirname(stage) != os.path.dirname(folder) or not present <= owned:
        return False
    if os.path.islink(folder) or os.path.ismount(folder) or _is_cwd(folder):
        return False
    if any(_protected_match(os.path.join(folder, n), protect) is not None for n in present):
        return False
    if isinstance(protect, (str, bytes, os.PathLike)):
        protect = [protect]
    for q in protect or ():
        real = os.path.realpath(os.fsdecode(os.fspath(q)))
        if real == folder or real.startswith(folder + os.sep):
            return False
    return True


def _take_attributes(stage: str, folder: str) -> None:
    """Give the staging folder the mode (and, where allowed, the owner) of the folder it replaces."""
    st = os.stat(folder)
    os.chmod(stage, stat.S_IMODE(st.st_mode))
    with contextlib.suppress(OSError, AttributeError):
        os.chown(stage, st.st_uid, st.st_gid)


@contextlib.contextmanager
def staged_folder(folder, names, *, protect=(), owned=None):
    """Write the files ``names`` of ``folder`` as one set: the old set or the new one, never a mix.

    The block gets a new, empty staging folder beside ``folder`` (``.<name>.partial-<random>``,
    locked while the process lives; inside ``folder`` when that is a mount point, a link or the
    working directory, or its parent is not writable) to write every file of ``names`` into. When the block ends without an exception the set goes in:

    - ``folder`` does not exist: the staging folder is renamed to it. A folder that holds only files
      of ``owned`` (default ``names``: an earlier run's outputs), none of them an input, and is not a
      link, a mount point or the working directory, is exchanged for the staging folder in one atomic
      step (:func:`exchange_paths`; the staging folder takes its mode and owner first), after which
      the old set is removed. A kill at any moment leaves the old set or the new one.
    - Any other folder (one that also holds other files, such as the current one, or is empty and
      the working directory, a link or a mount point) gets the new files one by one, and the ones
      they replace are kept as hard links until all are in, so an error part-way puts the old files
      back; a kill part-way can leave a mix there.

    On an exception the staging folder is removed and ``folder`` is left as it was. No file of
    ``names`` may be one of the ``protect`` files (checked before the block and again before the
    swap). Staging folders that killed runs left are removed first.
    """
    folder = os.path.abspath(os.fspath(folder))
    names = [os.fspath(n) for n in names]
    owned = set(names if owned is None else owned) | set(names)
    if os.path.lexists(folder) and not os.path.isdir(folder):
        raise ImageFileError(folder, "output directory exists and is not a directory")
    _refuse_protected([os.path.join(folder, n) for n in names] + [folder], protect)
    _remove_stale(folder)
    stage = track(_new_folder_in(_staging_places(folder)[0], folder, STAGING_MARK), folder=True)
    first_stage = stage
    fd = os.open(stage, os.O_RDONLY)
    _lock(fd)
    marker = os.path.join(stage, _MARKER)
    try:
        with open(marker, "xb"):
            pass
        try:
            yield stage
        except OSError as exc:
            named = _named_after(exc, {stage: folder}, folder, True)
            if named is exc:
                raise
            raise named from None
        _refuse_protected([os.path.join(folder, n) for n in names], protect)
        missing = [n for n in names if not os.path.isfile(os.path.join(stage, n))]
        if missing:
            raise ImageFileError(folder, f"the job did not write {', '.join(missing)}")
        os.unlink(marker)
        try:
            present = set(os.listdir(folder))
        except FileNotFoundError:
            present = None
        with COMMIT_LOCK:
            leftover = _commit_folder(stage, folder, present, names, owned, protect)
        if leftover is not None:
            shutil.rmtree(leftover, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    finally:
        untrack(first_stage)
        os.close(fd)


def _commit_folder(stage: str, folder: str, present, names, owned, protect) -> str | None:
    """Move the staged set of :func:`staged_folder` into ``folder`` (``present``: its entries, or None
    when it does not exist); returns the folder left to remove (the old set, or the emptied stage)."""
    try:
        if present is None:
            os.rename(stage, folder)
            return None
        if _swappable(folder, stage, present - {os.path.basename(stage)}, owned, protect):
            _take_attributes(stage, folder)
            if not exchange_paths(stage, folder):
                old = _new_folder_in(os.path.dirname(folder), folder, _OLD_MARK)
                os.rmdir(old)
                os.rename(folder, old)
                os.rename(stage, folder)
                return old
            return stage  # the old set
        _replace_all([(os.path.join(stage, n), os.path.join(folder, n)) for n in names])
        return stage
    except ImageFileError:
        raise
    except OSError as exc:
        raise ImageFileError(folder, f"the outputs could not be moved into it ({exc.strerror or exc})") from None
