"""Plate files: streaming TIFF writers (rows in, compressed strips out as they come; 1-bit plates,
CMYK contone) and the writers of whole plates.

Pillow and tifffile both want a whole plate in memory before they write it, and tifffile wants it
unpacked (one byte per pixel: 139 MB for one plate of an A4 page at 1200 dpi). A screened plate is
made band by band, already packed 8 pixels to a byte, most significant bit first as in a 1-bit TIFF
row (bit 1 = paper there; the writer inverts the bits), so
:class:`BilevelTiffWriter` takes those bands as they are made: each full strip is compressed (a zlib
stream, TIFF's Adobe Deflate, compression 8) on a thread pool while the next band is screened (the
compressor releases the GIL), and handed in order to tifffile, which writes the container. The file
is a baseline TIFF 6.0 bilevel image (a BigTIFF where it could pass 4 GiB), little-endian,
PhotometricInterpretation WhiteIsZero with bit 1 = ink (the bilevel convention, as every plate of the
package is written; the rows come in as :func:`halftone.press.screening.screen_and_simulate` makes
them, bit 1 = paper, and are inverted on the way), resolution in dots per inch, PageName the ink.
:class:`StripTiffWriter`
is the general writer (also 8/16-bit CMYK separations, PhotometricInterpretation Separated with
InkSet CMYK), used for the pipeline's ``separation.tif``. Deflate is ISA-L's when installed
(:mod:`colorproc.deflate`: 5-6x zlib's speed at zlib -6's size). A file is written to a temporary
name beside ``path`` and renamed into place by :meth:`StripTiffWriter.close`; an error (or leaving
the ``with`` block by an exception) removes it.

:func:`write_packed_plate` writes a whole packed plate (deflate, PackBits and uncompressed through
:class:`BilevelTiffWriter`, Group 4 through libtiff), :func:`write_plate` an unpacked one, and
:func:`unpack_plates` unpacks a region of packed plates.
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
from concurrent.futures import Future
from fractions import Fraction

import numpy as np

from colorproc.deflate import compress as _deflate
from colorproc.jit import njit
from colorproc.outputs import StagedFile

__all__ = ["BilevelTiffWriter", "StripTiffWriter", "DEFLATE_LEVEL", "INK_NAMES", "PLATE_COMPRESSIONS",
           "unpack_plates", "write_packed_plate", "write_plate"]

#: zlib-style level of the strips (:func:`colorproc.deflate.compress`): with ISA-L the cyan plate of
#: an A4 photo page at 1200 dpi (16.6 MB packed) takes 0.04 s to 5.3 MB (zlib level 2: 0.24 s, 5.4 MB;
#: zlib's default 6: 1.02 s, 4.3 MB; Group 4 through libtiff: 14 s, 3.5 MB). The four plates stay
#: smaller than Ghostscript's Group 4 plates of the same page.
DEFLATE_LEVEL = 1

_SOFTWARE = "printkit halftone"
#: Files that could be this large or larger are written as BigTIFF: a classic TIFF's offsets are 32 bits.
BIGTIFF_BYTES = 1 << 32
#: TIFF Compression tag of each compression the writers take.
COMPRESSION_TAGS = {"deflate": 8, "none": 1, "packbits": 32773}
#: The PageName of each plate (the ink), by its letter.
INK_NAMES = {"C": "Cyan", "M": "Magenta", "Y": "Yellow", "K": "Black"}


@njit(cache=True, nogil=True)
def _packbits_rows(data, rows, row_bytes, out):  # pragma: no cover - compiled
    """PackBits (TIFF compression 32773, Apple's run-length code) of ``rows`` rows of ``row_bytes``
    bytes each, every row coded on its own as TIFF requires; returns the length written to ``out``.
    A header byte ``n`` in 0..127 is followed by ``n + 1`` literal bytes, ``257 - r`` (-1..-127 as a
    signed byte) by one byte repeated ``r`` (2..128) times."""
    o = 0
    for row in range(rows):
        base = row * row_bytes
        i = 0
        while i < row_bytes:
            j = i + 1
            while j < row_bytes and j - i < 128 and data[base + j] == data[base + i]:
                j += 1
            if j - i >= 2:
                out[o] = np.uint8(257 - (j - i))
                out[o + 1] = data[base + i]
                o += 2
                i = j
                continue
            start = i
            i += 1
            while i < row_bytes and i - start < 128:
                if i + 2 < row_bytes and data[base + i] == data[base + i + 1] == data[base + i + 2]:
                    break  # a run of three or more starts here: code it as a run
                i += 1
            n = i - start
            out[o] = np.uint8(n - 1)
            for k in range(n):
                out[o + 1 + k] = data[base + start + k]
            o += 1 + n
    return o


def packbits(data: bytes, row_bytes: int) -> bytes:
    """PackBits of whole rows of ``row_bytes`` bytes (see :func:`_packbits_rows`)."""
    arr = np.frombuffer(data, dtype=np.uint8)
    rows = arr.size // row_bytes
    out = np.empty(2 * arr.size + rows + 2, dtype=np.uint8)
    n = _packbits_rows(arr, rows, row_bytes, out)
    return out[:n].tobytes()


def _rational(v: float) -> tuple[int, int]:
    f = Fraction(float(v)).limit_denominator(1 << 16)
    if f.numerator >= 1 << 32 or f.numerator <= 0:
        raise ValueError(f"TIFF writer: resolution {v!r} cannot be stored")
    return f.numerator, f.denominator


class StripTiffWriter(StagedFile):
    """Write a ``width x height`` TIFF from rows, band by band, top to bottom.

    ``samples`` per pixel of ``bits`` each (1 for bilevel, 8 or 16), ``photometric`` (0 WhiteIsZero
    or 1 BlackIsZero, 5 Separated: CMYK with InkSet 1), ``invert``: store bilevel rows inverted
    (bit 1 in, bit 0 stored), ``page_name``: the PageName tag (e.g. the ink of a plate),
    ``compression`` ``"deflate"`` (level ``level``), ``"packbits"`` or ``"none"``, ``rows_per_strip``
    rows per strip (bands need not align with strips), ``pool``: an executor to compress strips on
    (default: the calling thread). Rows: ``(r, row_bytes)`` uint8 (packed, as stored) or, for 8/16
    bits, ``(r, width, samples)`` of uint8/uint16. Use as a context manager or call :meth:`close`.

    The strips are coded here (TIFF's rules: PackBits codes each row on its own) and the container
    is tifffile's: it takes the coded strips from a thread that writes them in order as they come,
    and writes the tags. A file whose uncompressed size could pass 4 GiB is a BigTIFF (64-bit
    offsets; tifffile, libtiff 4, ImageMagick and GDAL read it, Pillow does not), any other a
    classic TIFF."""

    def __init__(self, path, width: int, height: int, dpi: float, *, samples: int = 1, bits: int = 1,
                 photometric: int = 1, compression: str = "deflate", level: int = DEFLATE_LEVEL,
                 rows_per_strip: int = 256, pool=None, invert: bool = False, page_name: str | None = None):
        if compression not in COMPRESSION_TAGS:
            raise ValueError(f"TIFF writer: compression must be one of {', '.join(COMPRESSION_TAGS)}, "
                             f"got {compression!r}")
        width, height, rows_per_strip = int(width), int(height), int(rows_per_strip)
        if not (0 < width < 1 << 32 and 0 < height < 1 << 32 and rows_per_strip > 0):
            raise ValueError(f"TIFF writer: bad size {width} x {height} (rows per strip {rows_per_strip})")
        if not 1 <= int(level) <= 9:
            raise ValueError(f"TIFF writer: level must be 1 to 9, got {level!r}")
        if (bits, samples, photometric) not in ((1, 1, 0), (1, 1, 1), (8, 1, 1), (16, 1, 1), (8, 4, 5), (16, 4, 5)):
            raise ValueError(f"TIFF writer: {samples} samples of {bits} bits with photometric {photometric} "
                             "is not a layout it writes")
        self.path = os.fspath(path)
        self.width, self.height, self.rows_per_strip = width, height, min(rows_per_strip, height)
        self.samples, self.bits, self.photometric = int(samples), int(bits), int(photometric)
        self.row_bytes = (width * self.samples * self.bits + 7) // 8
        self.compression, self.level, self.pool = compression, int(level), pool
        if invert and bits != 1:
            raise ValueError("TIFF writer: invert is for bilevel rows")
        self.invert = bool(invert)
        # the padding bits of a row's last byte stay 0 when the row is inverted
        self._pad_mask = (0xFF << (8 - width % 8)) & 0xFF if bits == 1 and width % 8 else None
        self.page_name = None if page_name is None else str(page_name)
        self._res = _rational(dpi)
        raw = self.row_bytes * height
        # coded strips may pass their raw size a little (PackBits: a byte per 128, deflate: 5 per 16 KiB)
        self.bigtiff = raw + (raw >> 6) + (1 << 20) >= BIGTIFF_BYTES
        self._rows = 0
        self._buffer: list[np.ndarray] = []
        self._buffered = 0
        super().__init__(path)
        self._strips: queue.Queue = queue.Queue(maxsize=8)  # coded (or being coded), in order
        self._failure: BaseException | None = None
        self._thread = threading.Thread(target=self._container, name="tiff-container", daemon=True)
        self._thread.start()

    def _as_bytes_rows(self, rows) -> np.ndarray:
        rows = np.asarray(rows)
        if rows.ndim == 3 and self.bits in (8, 16):
            want = np.uint8 if self.bits == 8 else np.uint16
            if rows.shape[1:] != (self.width, self.samples) or rows.dtype != want:
                raise ValueError(f"TIFF writer: expected (r, {self.width}, {self.samples}) {np.dtype(want)} rows, "
                                 f"got {rows.shape} {rows.dtype}")
            rows = np.ascontiguousarray(rows.astype("<u2", copy=False) if self.bits == 16 else rows)
            return rows.reshape(rows.shape[0], -1).view(np.uint8)
        if rows.ndim != 2 or rows.shape[1] != self.row_bytes or rows.dtype != np.uint8:
            raise ValueError(f"TIFF writer: expected (r, {self.row_bytes}) uint8 packed rows, "
                             f"got {rows.shape} {rows.dtype}")
        if not self.invert:
            return rows
        rows = np.invert(rows)
        if self._pad_mask is not None:
            rows[:, -1] &= np.uint8(self._pad_mask)
        return rows

    # -- rows in -------------------------------------------------------------------------------
    def write_rows(self, rows) -> None:
        """Append rows (see the class). The caller may reuse ``rows`` once this returns (rows of an
        unfinished strip are copied)."""
        rows = self._as_bytes_rows(rows)
        if self._rows + rows.shape[0] > self.height:
            raise ValueError(f"TIFF writer: {self._rows + rows.shape[0]} rows for an image of {self.height}")
        self._rows += rows.shape[0]
        a = 0
        while a < rows.shape[0]:
            take = min(self.rows_per_strip - self._buffered, rows.shape[0] - a)
            part = rows[a:a + take]
            self._buffered += take
            a += take
            if self._buffered == self.rows_per_strip or self._rows == self.height and a == rows.shape[0]:
                self._buffer.append(part)
                self._emit()
            else:  # the start of a strip that a later call completes: keep a copy
                self._buffer.append(np.array(part))

    def _emit(self) -> None:
        parts, self._buffer, self._buffered = self._buffer, [], 0
        data = parts[0].tobytes() if len(parts) == 1 else b"".join(p.tobytes() for p in parts)
        if self.compression == "deflate":
            job = (self.pool.submit(_deflate, data, self.level) if self.pool is not None
                   else _done(_deflate(data, self.level)))
        elif self.compression == "packbits":
            job = (self.pool.submit(packbits, data, self.row_bytes) if self.pool is not None
                   else _done(packbits(data, self.row_bytes)))
        else:
            job = _done(data)
        self._put(job)

    def _put(self, item) -> None:
        """Hand a strip (or the end) to the container thread; its failure is raised here."""
        while True:
            if self._failure is not None:
                raise self._failure
            try:
                self._strips.put(item, timeout=0.05)
                return
            except queue.Full:
                if not self._thread.is_alive() and self._failure is None:
                    raise RuntimeError(f"TIFF writer: {self.path}: the writing thread stopped") from None

    # -- file out ------------------------------------------------------------------------------
    def _coded(self):
        """The coded strips in order, as the queue gives them; None (an abort) stops the file."""
        while True:
            job = self._strips.get()
            if job is _END:
                return
            if job is None:
                raise _Aborted
            yield job.result()

    def _container(self) -> None:
        try:
            shape = (self.height, self.width) if self.samples == 1 else (self.height, self.width, self.samples)
            dtype = {1: np.bool_, 8: np.uint8, 16: np.uint16}[self.bits]
            photometric = {0: "miniswhite", 1: "minisblack", 5: "separated"}[self.photometric]
            extratags = [] if self.page_name is None else [(285, "s", 0, self.page_name, True)]
            if self.photometric == 5:
                extratags.append((332, "H", 1, 1, True))  # InkSet: CMYK
            with _tifffile().TiffWriter(self._fh, bigtiff=self.bigtiff, byteorder="<") as tw:
                tw.write(self._coded(), shape=shape, dtype=dtype, photometric=photometric,
                         planarconfig="contig", compression=COMPRESSION_TAGS[self.compression],
                         rowsperstrip=self.rows_per_strip, resolution=(self._res, self._res),
                         resolutionunit="INCH", software=_SOFTWARE, metadata=None, extratags=extratags)
        except BaseException as exc:  # noqa: BLE001 - handed to the writing side
            self._failure = exc

    def _complete(self) -> None:
        if self._rows != self.height:
            raise ValueError(f"TIFF writer: {self._rows} of {self.height} rows were written")
        self._put(_END)
        self._thread.join()
        if self._failure is not None:
            raise self._failure

    def _drop(self) -> None:
        while True:  # the strips not yet written: cancelled
            try:
                job = self._strips.get_nowait()
            except queue.Empty:
                break
            if isinstance(job, Future):
                job.cancel()
        if self._thread.is_alive():
            with contextlib.suppress(queue.Full):
                self._strips.put(None, timeout=1.0)
            self._thread.join(timeout=5.0)


#: The end of a file's strips (:class:`StripTiffWriter`'s queue).
_END = object()


class _Aborted(Exception):
    """A file's strips stopped by :meth:`StripTiffWriter.abort`."""


def _tifffile():
    """tifffile, imported when the first container is written."""
    import tifffile

    return tifffile


class BilevelTiffWriter(StripTiffWriter):
    """A 1-bit plate (:class:`StripTiffWriter` with one 1-bit sample): rows come in packed
    ``(r, ceil(width / 8))`` uint8, most significant bit first, bit 1 = paper (as the screening
    kernels make them), and are stored WhiteIsZero with bit 1 = ink, PageName ``ink``."""

    def __init__(self, path, width: int, height: int, dpi: float, *, compression: str = "deflate",
                 level: int = DEFLATE_LEVEL, rows_per_strip: int | None = None, pool=None, ink: str | None = None):
        if rows_per_strip is None:  # uncompressed strips of about 64 KiB (TIFF 6.0 suggests 8 KiB)
            rows_per_strip = 256 if compression == "deflate" else max(1, (64 << 10) // ((int(width) + 7) // 8))
        super().__init__(path, width, height, dpi, samples=1, bits=1, photometric=0, compression=compression,
                         level=level, rows_per_strip=rows_per_strip, pool=pool, invert=True,
                         page_name=None if ink is None else INK_NAMES.get(ink, ink))


def _done(value) -> Future:
    """A finished future holding ``value`` (a strip compressed, or stored, in the calling thread)."""
    f = Future()
    f.set_result(value)
    return f


#: 1-bit TIFF compressions for :func:`write_packed_plate` (Pillow/libtiff names in parentheses):
#: ``deflate`` (Adobe Deflate: on rotated AM screens about 4x smaller and 20x faster to write than
#: Group 4 here), ``group4`` (CCITT T.6), ``packbits``, ``none``.
PLATE_COMPRESSIONS = {"deflate": "tiff_deflate", "group4": "group4", "packbits": "packbits", "none": None}


def unpack_plates(packed, width: int, rows=slice(None), cols=slice(None)) -> np.ndarray:
    """The ink of a region of packed plates as (h, w, 4) bool, True = ink."""
    sub = np.asarray(packed)[:, rows]
    bits = np.unpackbits(sub, axis=2, count=int(width))[:, :, cols]
    return np.moveaxis(bits == 0, 0, -1)


def write_packed_plate(path, plate, width: int, dpi: float, compression: str = "deflate", ink=None) -> str:
    """Write one packed plate ((H, ceil(W / 8)) uint8, bit 1 = paper) as a 1-bit TIFF at ``dpi``,
    WhiteIsZero with bit 1 = ink (the bilevel convention; every plate of the package is stored so,
    whatever the compression or the path that made it), and ``ink`` (``"C"``.., or a name) as its
    PageName. Deflate, PackBits and uncompressed plates go through
    :class:`BilevelTiffWriter` (uncompressed strips of about 64 KiB); Group 4
    through :func:`colorproc.io.write_group4` (Pillow's libtiff, without its slow inversion)."""
    if compression not in PLATE_COMPRESSIONS:
        raise ValueError(f"plate compression must be one of {', '.join(PLATE_COMPRESSIONS)}, got {compression!r}")
    plate = np.ascontiguousarray(plate, dtype=np.uint8)
    if compression != "group4":
        with BilevelTiffWriter(path, int(width), plate.shape[0], float(dpi), compression=compression, ink=ink) as w:
            w.write_rows(plate)
        return str(path)
    from colorproc.io import write_group4

    with open(path, "w+b") as f:  # the packed bits inverted: bit 1 = ink
        write_group4(f, np.invert(plate), packed_width=int(width), dpi=(float(dpi), float(dpi)),
                     tags=None if ink is None else {285: INK_NAMES.get(ink, str(ink))})
    return str(path)


def write_plate(path, ink, dpi: float, compression: str = "deflate", name=None) -> str:
    """:func:`write_packed_plate` of an unpacked plate: ``ink`` (H, W) bool, True = ink."""
    ink = np.asarray(ink, dtype=bool)
    return write_packed_plate(path, np.packbits(~ink, axis=1), ink.shape[1], dpi, compression, name)
