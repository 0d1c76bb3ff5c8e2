"""Reading files that come from elsewhere: only regular files, with a size limit, inside the folders
the caller trusts.

A scene, an MTL file or an image's metadata names other files. What they name is data, not an
instruction: :func:`resolve_inside` resolves a name against the folder it came from and refuses
anything that lands outside that folder or the extra folders the caller allows (``..`` that climbs
out, absolute paths, symbolic links pointing out). :func:`read_regular` reads a file only when it is
a regular file (a FIFO, a device such as ``/dev/zero`` or a folder is refused without a read that
could block or never end) and no larger than a limit. Their messages name the file as it was named
and never show its content; a missing file and an unreadable one get the same message, so that the
messages do not tell whether a path exists.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import ImageFileError

__all__ = ["UNREADABLE", "read_regular", "check_regular", "resolve_inside"]

#: The one message for a file that is missing, unreadable or not a regular file.
UNREADABLE = "cannot be read (missing, not a regular file, or not readable)"


def check_regular(path) -> int:
    """The size in bytes of ``path`` if it is a regular file that can be opened for reading, else
    :class:`ImageFileError` (:data:`UNREADABLE`). Opens without blocking (a FIFO is refused, not
    waited on)."""
    name = os.fsdecode(os.fspath(path))
    try:
        fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError:
        raise ImageFileError(name, UNREADABLE) from None
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    if not stat.S_ISREG(st.st_mode):
        raise ImageFileError(name, UNREADABLE)
    return int(st.st_size)


def read_regular(path, limit: int, what: str = "file") -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them: a larger file (or one that
    grows past the limit while it is read) is refused with the limit in the message."""
    name = os.fsdecode(os.fspath(path))
    try:
        fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError:
        raise ImageFileError(name, f"{what} {UNREADABLE}") from None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise ImageFileError(name, f"{what} {UNREADABLE}")
        if st.st_size > limit:
            raise ImageFileError(name, f"{what} of {st.st_size:,} bytes is larger than the limit of {limit:,}")
        try:
            data = fh.read(limit + 1)
        except OSError:
            raise ImageFileError(name, f"{what} {UNREADABLE}") from None
    if len(data) > limit:
        raise ImageFileError(name, f"{what} grew past the limit of {limit:,} bytes while it was read")
    return data


def resolve_inside(value: str, base, roots=None, what: str = "file") -> Path:
    """``value`` (a file name a data file gave) resolved against the folder ``base``; an
    :class:`ImageFileError` unless the result lies inside one of the folders ``roots`` (default
    ``[base]``; symbolic links are followed before the check)."""
    base = Path(base)
    path = (base / value).resolve()
    roots = [Path(r).resolve() for r in ([base] if roots is None else roots)]
    if not any(path == r or path.is_relative_to(r) for r in roots):
        raise ImageFileError(str(value), f"{what} is outside the folder {roots[0]}; the files a scene names must "
                                         "be in its own folder or a subfolder (allow another folder with "
                                         "allow_paths= or --allow-path DIR)")
    return path
