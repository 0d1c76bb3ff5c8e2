"""The page a print job reads, band by band: decoded as it is needed where the file allows it.

A :class:`PageSource` has a ``height``, a ``width`` and :meth:`PageSource.bands`, which yields the
page's rows top to bottom as encoded sRGB float32 ``(rows, W, 3)`` in [0, 1], exactly the values
:func:`halftone.press.pipeline.load` gives for the same rows; it can be read more than once (the
equalisation takes its histogram in a first pass).

- :class:`StreamedSource`: PNG, JPEG and TIFF files of 8 or 16 bits per sample, grey or RGB (PNG
  also with alpha), decoded sequentially by libvips (``pyvips``, whose wheel bundles it) one band at
  a time, so that the page is never held decoded. Measured on an A2 page (4961 x 7016, a 47 MB
  PNG): 0.51 s and 80 MiB for the whole decode in bands of 64 rows, against 2.06 s and 800 MiB for
  :func:`colorproc.read_image` of the whole image; the samples are the same as Pillow's (PNG and
  JPEG checked sample for sample).
- :class:`ArraySource`: everything else, decoded whole (:func:`halftone.press.pipeline.load`): an
  array, a rendered scene, camera RAW, CMYK or CIELab files, files with an EXIF orientation, palette
  or sub-byte samples, TIFF alpha; and every file when pyvips is not installed.

:func:`open_source` picks one.
"""

from __future__ import annotations

import os

import numpy as np

from colorproc.errors import ImageFileError, ImageValueError

__all__ = ["PageSource", "ArraySource", "StreamedSource", "open_source", "BAND_ROWS", "BAND_PIXELS", "band_rows"]

#: Rows per band of a page held whole, and the most a banded job takes at a time.
BAND_ROWS = 64
#: Pixels per band the banded job reads (64 rows of an A4 page at 300 ppi): a wider page is read in
#: fewer rows at a time (:func:`band_rows`), so that what a band holds (its screened device rows,
#: its fine simulation, the rows the filters hold) is the same on an A0 page as on an A4.
BAND_PIXELS = 64 * 2480
#: The fewest rows per band, however wide the page.
MIN_BAND_ROWS = 8


def band_rows(width: int) -> int:
    """Rows per band of the banded job for a page ``width`` pixels wide: :data:`BAND_PIXELS` a band,
    between :data:`MIN_BAND_ROWS` and :data:`BAND_ROWS` rows (64 up to A4 at 300 ppi, 15 for A0;
    a strip of the separation TIFF)."""
    return int(min(BAND_ROWS, max(MIN_BAND_ROWS, BAND_PIXELS // max(1, int(width)))))


class PageSource:
    """A page read in bands (see the module); subclasses give ``height``, ``width``, ``name`` and
    ``_read(a, b)``."""

    height: int
    width: int
    name: str
    streamed = False

    def bands(self, rows: int = BAND_ROWS):
        """``(first row, band)`` for every band of ``rows`` rows, top to bottom."""
        rows = int(rows)
        if rows < 1:
            raise ValueError(f"bands: rows must be >= 1, got {rows}")
        for a, band in self._read(rows):
            yield a, band

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.height, self.width, 3)


class ArraySource(PageSource):
    """A page held whole: encoded sRGB float32 (H, W, 3) as :func:`halftone.press.pipeline.load`
    gives it."""

    def __init__(self, rgb: np.ndarray, name: str = "image"):
        arr = np.asarray(rgb)
        if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.float32:
            raise ValueError(f"ArraySource: expected float32 (H, W, 3), got {arr.dtype} {arr.shape}")
        self.array = arr
        self.height, self.width = arr.shape[:2]
        self.name = name

    def _read(self, rows):
        for a in range(0, self.height, rows):
            yield a, self.array[a:a + rows]


def _vips():
    try:
        import pyvips
    except (ImportError, OSError):  # not installed, or its libvips cannot be loaded
        return None
    pyvips.cache_set_max(0)  # a band is read once: libvips' operation cache would only hold memory
    return pyvips


#: libvips loaders and the interpretations whose samples :class:`StreamedSource` reads as
#: :func:`colorproc.read_image` does.
_LOADERS = {"pngload": ("srgb", "b-w", "rgb16", "grey16"), "jpegload": ("srgb", "b-w"),
            "tiffload": ("srgb", "b-w", "rgb16", "grey16")}


class StreamedSource(PageSource):
    """A PNG, JPEG or TIFF file decoded band by band by libvips (sequential access): see the module.
    Made by :func:`open_source` when the file qualifies."""

    streamed = True

    def __init__(self, path: str, image):
        self.path = self.name = path
        self.height, self.width = int(image.height), int(image.width)
        self._bands = int(image.bands)
        self._dtype = np.uint8 if image.format == "uchar" else np.uint16

    @classmethod
    def open(cls, path: str, max_pixels):
        """The file as a :class:`StreamedSource`, or None when it does not qualify (or pyvips is
        missing)."""
        pyvips = _vips()
        if pyvips is None:
            return None
        try:
            path.encode("utf-8")
        except UnicodeEncodeError:  # a file name that is not UTF-8: libvips takes UTF-8 names only
            return None
        if _is_tiff(path) and not _plain_tiff(path):
            return None  # before libvips sees it: its libtiff prints its own lines about odd files
        try:
            image = pyvips.Image.new_from_file(path, access="sequential", fail_on="truncated")
            loader = image.get("vips-loader")
            fields = set(image.get_fields())
            bits = image.get("bits-per-sample") if "bits-per-sample" in fields else None
            orientation = image.get("orientation") if "orientation" in fields else 1
        except pyvips.Error:
            return None  # read_image gives the reason
        depth = {"uchar": 8, "ushort": 16}.get(image.format)
        plain = (loader in _LOADERS and image.interpretation in _LOADERS[loader] and depth is not None
                 and bits in (None, depth) and orientation in (None, 1) and "palette" not in fields
                 and image.bands in ((1, 2, 3, 4) if loader == "pngload" else (1, 3))
                 and _same_channels(path, loader, image.bands))
        if not plain:
            return None
        if max_pixels is not None and image.width * image.height > max_pixels:
            return None  # read_image refuses it from its header, with its message
        return cls(path, image)

    def _read(self, rows):
        pyvips = _vips()
        try:
            # a truncated or damaged file is an error, as read_image makes it (libvips would fill the rows)
            image = pyvips.Image.new_from_file(self.path, access="sequential", fail_on="truncated")
            region = pyvips.Region.new(image)
            for a in range(0, self.height, rows):
                n = min(rows, self.height - a)
                raw = np.frombuffer(region.fetch(0, a, self.width, n), dtype=self._dtype)
                yield a, self._encode(raw.reshape(n, self.width, self._bands), a)
        except pyvips.Error as exc:
            detail = str(exc).strip().splitlines()
            raise ImageFileError(self.path, f"cannot decode the image data ({detail[-1] if detail else exc})") from None

    def _encode(self, raw: np.ndarray, row: int) -> np.ndarray:
        """The band's samples as :func:`colorproc.read_image` then ``load`` make them: scaled to
        float32, alpha composited over white on the encoded values, grey repeated, clipped."""
        scale = np.float32(255.0 if raw.dtype == np.uint8 else 65535.0)
        has_alpha = self._bands in (2, 4)
        colour = raw[..., :self._bands - 1] if has_alpha else raw
        colour = colour.astype(np.float32)
        colour /= scale
        if has_alpha:
            a = raw[..., self._bands - 1:].astype(np.float32)
            a /= scale
            bg = np.asarray(1.0, dtype=np.float32)
            colour = colour * a + bg * (1 - a)
        if colour.shape[2] == 1:
            colour = np.repeat(colour, 3, axis=2)
        if not np.all(np.isfinite(colour)):  # pragma: no cover - integers scale to finite values
            raise ImageValueError(f"{self.path}: contains NaN or infinite values (row {row})")
        return np.clip(colour, 0.0, 1.0)


def _same_channels(path: str, loader: str, bands: int) -> bool:
    """Whether libvips gives the channels :func:`colorproc.read_image` gives: a PNG's colour type
    says how many it stores (libvips adds an alpha band for a transparent colour, ``tRNS``, which
    read_image's 16-bit reader ignores); a TIFF was checked before libvips opened it
    (:func:`_plain_tiff`)."""
    if loader == "pngload":
        with open(path, "rb") as fh:
            header = fh.read(26)
        return len(header) == 26 and {0: 1, 2: 3, 4: 2, 6: 4}.get(header[25]) == bands
    return True


def _is_tiff(path: str) -> bool:
    with open(path, "rb") as fh:
        return fh.read(4) in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")


def _plain_tiff(path: str) -> bool:
    """A TIFF libvips reads as :func:`colorproc.read_image` does: one page, BlackIsZero or RGB (not
    WhiteIsZero, which libvips inverts by integers and read_image in floats), 1 or 3 samples of 8 or
    16 bits."""
    import tifffile

    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            return (len(tif.pages) == 1 and int(page.photometric) in (1, 2) and int(page.samplesperpixel) in (1, 3)
                    and int(page.bitspersample) in (8, 16))
    except Exception:  # noqa: BLE001 - read_image gives the reason
        return False


def open_source(image, load, max_pixels, before_whole=None, *, stream: bool = True) -> PageSource:
    """The :class:`PageSource` of a print job's input: a :class:`StreamedSource` for a file that
    qualifies (and ``stream``), else an :class:`ArraySource` of ``load(image)``;
    ``before_whole(shape)`` is called with the file's ``(height, width)`` from its header before it
    is decoded whole (a job checks its memory there)."""
    if isinstance(image, (str, os.PathLike)):
        path = os.fsdecode(os.fspath(image))
        if os.path.isfile(path):
            src = StreamedSource.open(path, max_pixels) if stream else None
            if src is not None:
                return src
            if before_whole is not None:
                from colorproc.io import image_size

                shape = image_size(path)
                if shape is not None:
                    before_whole(shape)
    name = os.fsdecode(os.fspath(image)) if isinstance(image, (str, os.PathLike)) else "image"
    return ArraySource(load(image), name)
