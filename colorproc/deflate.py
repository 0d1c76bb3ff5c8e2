"""Deflate (zlib streams, RFC 1950) for the image writers: Intel ISA-L's through ``isal`` when it is
installed, else Python's zlib.

ISA-L's level 1 compresses about as well as zlib's default level 6 at five to six times zlib level
1's speed (measured here: a 16.6 MB 1-bit plate in 0.04 s to 5.3 MB, against zlib level 2's 0.24 s
to 5.4 MB; a 70 MB 16-bit CMYK separation in 0.16 s to 35 MB against 0.92 s). Both produce standard
zlib streams that every TIFF and PNG reader decodes; the functions release the GIL, so strips can be
compressed side by side on threads.
"""

from __future__ import annotations

import zlib

try:  # pragma: no cover - depends on the installation
    from isal import isal_zlib as _isal
except ImportError:  # pragma: no cover
    _isal = None

__all__ = ["compress", "compressor", "BACKEND", "crc32"]

#: Which library compresses: ``"isal"`` or ``"zlib"``.
BACKEND = "isal" if _isal is not None else "zlib"

crc32 = zlib.crc32


def compress(data, level: int = 1) -> bytes:
    """A zlib stream of ``data`` at a zlib-style ``level`` (1 fastest .. 9 smallest). With ISA-L,
    levels 1-3 take its level 1, 4-6 its level 2 and 7-9 its level 3 (ISA-L's 1 already matches
    zlib's 6 in size); without it, zlib's own level."""
    level = int(level)
    if not 1 <= level <= 9:
        raise ValueError(f"compress: level must be 1 to 9, got {level}")
    if _isal is not None:
        return _isal.compress(data, 1 if level <= 3 else (2 if level <= 6 else 3))
    return zlib.compress(data, level)


def compressor(level: int = 1):
    """A streaming zlib compressor (``compress(data)`` then ``flush()``, as :func:`zlib.compressobj`)
    at the zlib-style ``level`` of :func:`compress`: for files written band by band."""
    level = int(level)
    if not 1 <= level <= 9:
        raise ValueError(f"compressor: level must be 1 to 9, got {level}")
    if _isal is not None:
        return _isal.compressobj(1 if level <= 3 else (2 if level <= 6 else 3))
    return zlib.compressobj(level)
