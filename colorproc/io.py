"""Reading and writing image files, camera RAW included.

Reading
-------
:func:`read_image` returns an :class:`ImageData`: the pixels as floats, channels last, plus what the
file says about them (bit depth, ICC profile, resolution). The policies, in one place:

Format detection
    The format is decided by the file's content (its magic bytes), never by its extension. A PNG
    named ``photo.jpg`` is read as the PNG it is and ``ImageData.format`` says ``"PNG"``. Content that
    matches none of PNG, JPEG, TIFF, BMP or WebP raises :class:`~colorproc.errors.ImageFileError`,
    unless the extension is a camera RAW extension (:data:`RAW_EXTENSIONS`) and LibRaw can open it.
    TIFF content is read as RAW when its extension is a RAW one or when it carries the DNG version
    tag or a colour filter array (the way DNG, CR2, NEF, ARW... are built on TIFF).
dtype
    float32 for every file of up to 16 bits per sample (float32 holds ``k / 65535`` exactly enough
    that writing it back at the same depth gives ``k`` again) and for float16/float32 TIFF; float64
    only for 32-bit integer and float64 TIFF samples. Integers are scaled from their full range,
    ``2**bits - 1`` (so a 12-bit TIFF reaches 1.0 at 4095), as :func:`skimage.util.img_as_float` does.
    Float TIFF samples are returned as stored, unclipped.
Layouts
    ``(H, W)`` grey, ``(H, W, 3)`` RGB, ``(H, W, 4)`` RGBA (only with ``alpha="keep"``) or
    ``(H, W, 4)`` CMYK ink coverage (CMYK TIFF and JPEG; 1 = full ink), or ``(H, W, 3)`` L*, a*, b*
    (``layout == "lab"``: a float CIELab TIFF, as ``write_image(mode="lab")`` writes). Palette images become RGB;
    bilevel images become grey 0.0/1.0 with 1.0 = white, whatever the file's photometric convention.
Alpha
    ``alpha="composite"`` (default) composites over ``background`` (default 1.0, white paper) on the
    stored, gamma-encoded values, as browsers and viewers display such files; CMYK with alpha gets
    ``coverage * alpha`` (paper shows through where transparent). ``alpha="drop"`` discards alpha;
    ``alpha="keep"`` returns straight (unassociated) RGBA, grey + alpha expanded to RGBA, and
    associated (premultiplied) TIFF alpha divided out.
Encoding
    ``ImageData.encoding`` is ``"srgb"`` for ordinary files (gamma-encoded; the ICC profile, when
    present, says exactly what), ``"linear"`` for camera RAW (linear light, sRGB primaries),
    ``"coverage"`` for CMYK and ``"cielab"`` for a float CIELab TIFF.
Orientation
    With ``orient=True`` (default) the EXIF/TIFF orientation is applied, so the pixels are as a viewer
    shows them (LibRaw does the same for RAW files).
Decompression bombs
    Images declaring more than ``max_pixels`` pixels (default :data:`DEFAULT_MAX_PIXELS`, Pillow's
    own hard limit of 178,956,970, about a 13,400 x 13,400 image) are refused from their header,
    before any pixel is decoded. Pass ``max_pixels=None`` or a larger number for files you trust.
Errors
    Every file problem (missing, a directory, unreadable, empty, truncated, corrupt, misnamed content
    of no supported format, an unsupported mode, too large) raises
    :class:`~colorproc.errors.ImageFileError` naming the file and the problem; exceptions from Pillow,
    tifffile, OpenCV and rawpy never escape bare.

Camera RAW
----------
RAW files are decoded by LibRaw (rawpy) to linear 16-bit data with the camera's white balance, no
automatic brightening and no rescaling of the white level (``gamma=(1, 1), no_auto_bright=True,
output_bps=16, use_camera_wb=True, adjust_maximum_thr=0``), in sRGB primaries but linear light. The
demosaic algorithm is selectable (:data:`DEMOSAIC_METHODS`). :func:`read_raw_mosaic` gives the undecoded
sensor mosaic with its black and white levels and colour filter pattern.

Writing
-------
:func:`write_image` writes PNG (1, 8, 16 bit), TIFF (1, 8, 16 bit, 32-bit float, CMYK), JPEG (8 bit,
grey, RGB, CMYK), BMP (1, 8 bit grey or RGB) and WebP (8 bit, lossless by default). Quantisation is the
only place values are clipped: to [0, 1] and rounded to the nearest level, with a
:class:`ClippingWarning` giving the count of values whose level the clipping changed (more than half a
step outside [0, 1]). NaN or infinite input
raises :class:`~colorproc.errors.ImageValueError`. Writes are atomic (a temporary file in the same
directory, fsync, :func:`os.replace`), so a failed write leaves any existing file untouched and no
partial file behind; ``protect=`` names files (typically the input) that must never be overwritten.
"""

from __future__ import annotations

import contextlib
import io as _io
import math
import os
import secrets
import stat
import struct
import warnings
import zlib
from dataclasses import dataclass, field

import numpy as np

from .checks import as_float_image, check_choice
from .errors import ImageFileError, ImageTypeError, ImageValueError, PageWarning
from .outputs import COMMIT_LOCK, StagedFile, check_output, track, untrack

__all__ = [
    "image_resolution",
    "ALPHA_POLICIES",
    "DEFAULT_MAX_PIXELS",
    "DEMOSAIC_METHODS",
    "RAW_EXTENSIONS",
    "WRITE_FORMATS",
    "ClippingWarning",
    "ImageData",
    "RawMosaic",
    "detect_format",
    "read_image",
    "encoded_srgb",
    "read_raw_mosaic",
    "image_size",
    "check_image_job",
    "PngStripWriter",
    "write_image",
]

#: Largest image (width x height) read without an explicit ``max_pixels``: Pillow's hard limit
#: (``2 * PIL.Image.MAX_IMAGE_PIXELS``), about 13,400 x 13,400 pixels or 2 GiB of float32 RGB.
DEFAULT_MAX_PIXELS = 178_956_970

#: File extensions handed to LibRaw (lower case, with the dot).
RAW_EXTENSIONS = frozenset(
    ".3fr .ari .arw .bay .cr2 .cr3 .crw .dcr .dng .erf .fff .iiq .k25 .kdc .mef .mos .mrw .nef .nrw "
    ".orf .pef .raf .raw .rw2 .rwl .sr2 .srf .srw .x3f".split()
)

#: Demosaic algorithms of the PyPI rawpy build (the others need LibRaw's GPL demosaic packs).
DEMOSAIC_METHODS = ("LINEAR", "VNG", "PPG", "AHD", "DCB", "DHT", "AAHD")
_DEMOSAIC_ALIASES = {"BILINEAR": "LINEAR"}

#: What :func:`read_image` can do with an alpha channel.
ALPHA_POLICIES = ("composite", "keep", "drop")

#: Output formats of :func:`write_image`, by file extension.
WRITE_FORMATS = {
    ".png": "PNG",
    ".tif": "TIFF",
    ".tiff": "TIFF",
    ".jpg": "JPEG",
    ".jpeg": "JPEG",
    ".jpe": "JPEG",
    ".bmp": "BMP",
    ".webp": "WEBP",
}

# format -> layout -> allowed bit depths
_WRITE_SUPPORT = {
    "PNG": {"grey": (8, 16), "rgb": (8, 16), "rgba": (8, 16), "1bit": (1,)},
    "TIFF": {"grey": (8, 16, 32), "rgb": (8, 16, 32), "rgba": (8, 16, 32), "cmyk": (8, 16), "1bit": (1,),
             "lab": (32,)},
    "JPEG": {"grey": (8,), "rgb": (8,), "cmyk": (8,)},
    "BMP": {"grey": (8,), "rgb": (8,), "1bit": (1,)},
    "WEBP": {"grey": (8,), "rgb": (8,), "rgba": (8,)},
}
_MODES = ("grey", "rgb", "rgba", "cmyk", "1bit", "lab")
_MODE_CHANNELS = {"grey": 1, "1bit": 1, "rgb": 3, "rgba": 4, "cmyk": 4, "lab": 3}
_TIFF_COMPRESSIONS = ("deflate", "none", "group4")

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class ClippingWarning(UserWarning):
    """Values more than half a step outside [0, 1] were clipped while quantising for a file; ``count``
    says how many."""

    def __init__(self, message: str, count: int = 0):
        super().__init__(message)
        self.count = count


@dataclass(frozen=True, eq=False)
class ImageData:
    """An image read from a file, with what the file says about it.

    Attributes
    ----------
    pixels : numpy.ndarray
        float32 (float64 for 32-bit integer or float64 TIFF), channels last: ``(H, W)`` grey,
        ``(H, W, 3)`` RGB, ``(H, W, 4)`` RGBA (``layout == "rgba"``) or CMYK coverage
        (``layout == "cmyk"``). Integer data is scaled to [0, 1]; float TIFF data is as stored.
    path : str
        The file read.
    format : str
        The format found in the content: ``"PNG"``, ``"JPEG"``, ``"TIFF"``, ``"BMP"``, ``"WEBP"`` or,
        for camera RAW, the upper-case extension (``"DNG"``, ``"NEF"``...).
    bit_depth : int
        Bits per sample in the file: 1 (bilevel), 2, 4, 8, 16, 32 (float or integer), 64. Palette
        images give the depth of the palette entries; RAW files give 16 (LibRaw's output).
    layout : str
        ``"grey"``, ``"rgb"``, ``"rgba"``, ``"cmyk"`` or ``"lab"`` (a float CIELab TIFF).
    encoding : str
        ``"srgb"`` (gamma-encoded values, as ordinary files hold; see ``icc_profile``), ``"linear"``
        (linear light in sRGB primaries: camera RAW), ``"coverage"`` (CMYK ink, 1 = full ink) or
        ``"cielab"`` (L*, a*, b* as stored, D65, as :func:`colorproc.rgb_to_lab` gives them).
    is_raw : bool
        True for camera RAW files decoded by LibRaw.
    icc_profile : bytes or None
        The embedded ICC profile, unparsed.
    dpi : tuple of float or None
        Horizontal and vertical resolution in pixels per inch, when the file states one. PNG and BMP
        store whole pixels per metre (300 dpi is stored as 11811, 299.9994 dpi); a value within half
        a pixel per metre of a whole number of dpi is given as that number.
    had_alpha : bool
        Whether the file had an alpha channel (whatever the alpha policy did with it).
    float_samples : bool
        The file stores floating-point samples (a float TIFF, any bit depth): :attr:`pixels` are the
        stored values, not scaled from an integer range.
    """

    pixels: np.ndarray = field(repr=False)
    path: str
    format: str
    bit_depth: int
    layout: str
    encoding: str
    is_raw: bool = False
    icc_profile: bytes | None = field(default=None, repr=False)
    dpi: tuple[float, float] | None = None
    had_alpha: bool = False
    float_samples: bool = False

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of :attr:`pixels`."""
        return self.pixels.shape


@dataclass(frozen=True, eq=False)
class RawMosaic:
    """The undemosaiced sensor data of a camera RAW file (see :func:`read_raw_mosaic`).

    Attributes
    ----------
    mosaic : numpy.ndarray
        ``(H, W)`` uint16, a copy of the visible sensor area, as recorded (black level not subtracted,
        not oriented).
    cfa_pattern : str
        Colours of the repeating filter tile in row-major order, as letters of ``color_desc``:
        ``"RGGB"`` for a 2x2 Bayer tile starting with red at the top-left of ``mosaic``.
    color_indices : numpy.ndarray
        The repeating tile as channel indices (``(2, 2)`` for Bayer, ``(6, 6)`` for X-Trans), relative
        to the top-left of ``mosaic``; 3 marks the second green.
    color_desc : str
        Names of the channel indices, usually ``"RGBG"``.
    black_level : tuple of int
        Black level per channel index.
    white_level : int
        Saturation level of the raw values.
    camera_whitebalance : tuple of float
        As-shot white balance multipliers per channel index (LibRaw's ``cam_mul``).
    path : str
        The file read.
    """

    mosaic: np.ndarray = field(repr=False)
    cfa_pattern: str
    color_indices: np.ndarray = field(repr=False)
    color_desc: str
    black_level: tuple[int, ...]
    white_level: int
    camera_whitebalance: tuple[float, ...]
    path: str


# --------------------------------------------------------------------------------------------------
# Lazy imports: importing colorproc must not pay for OpenCV, Pillow, tifffile and rawpy.


def _path(path) -> str:
    """``path`` as a str, or :class:`ImageTypeError` for what is not a path."""
    try:
        return os.fsdecode(os.fspath(path))
    except TypeError:
        raise ImageTypeError(f"path: expected a file path (str or os.PathLike), got {type(path).__name__}") from None


def _pil():
    from PIL import (
        BmpImagePlugin,
        Image,
        JpegImagePlugin,
        PngImagePlugin,
        TiffImagePlugin,
        WebPImagePlugin,
    )

    return Image, {
        "PNG": PngImagePlugin.PngImageFile,
        "JPEG": JpegImagePlugin.JpegImageFile,
        "BMP": BmpImagePlugin.BmpImageFile,
        "WEBP": WebPImagePlugin.WebPImageFile,
        "TIFF": TiffImagePlugin.TiffImageFile,
    }


def _cv2():
    import cv2

    return cv2


def _tifffile():
    import tifffile

    return tifffile


def _rawpy():
    import rawpy

    return rawpy


# --------------------------------------------------------------------------------------------------
# Small helpers


def _detail(exc: BaseException) -> str:
    """A library exception as readable text (LibRaw's messages are bytes)."""
    if isinstance(exc, OSError) and exc.strerror:  # without the "[Errno 28]" of its str()
        return exc.strerror
    arg = exc.args[0] if len(exc.args) == 1 else None
    text = arg.decode("utf-8", "replace") if isinstance(arg, bytes) else str(exc)
    return text or type(exc).__name__


@contextlib.contextmanager
def _library_errors(path: str, doing: str):
    """Turn any exception of a third-party library into an ImageFileError naming the file."""
    try:
        yield
    except (ImageFileError, ImageValueError, MemoryError):
        raise
    except Exception as exc:  # Pillow, tifffile, OpenCV and LibRaw raise many unrelated types
        raise ImageFileError(path, f"{doing} ({_detail(exc)})") from exc


def _choice(value, valid, name: str, aliases=None) -> str:
    return check_choice(value, valid, name, aliases=aliases, error=ImageValueError)


def _check_max_pixels(max_pixels):
    if max_pixels is None:
        return None
    if isinstance(max_pixels, bool) or not isinstance(max_pixels, (int, np.integer)) or max_pixels < 1:
        raise ImageValueError(f"max_pixels: expected a positive integer or None, got {max_pixels!r}")
    return int(max_pixels)


def _check_pixels(path: str, width: int, height: int, max_pixels) -> None:
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise ImageFileError(path, f"the header declares an empty image ({width} x {height} pixels)")
    n = width * height
    if max_pixels is not None and n > max_pixels:
        raise ImageFileError(
            path,
            f"the header declares {width} x {height} = {n:,} pixels, more than max_pixels={max_pixels:,} "
            "(a guard against decompression bombs); if you trust the file, pass max_pixels=None or a "
            "larger number",
        )


def _check_decode(path: str, width: int, height: int, samples: int, bits: int, max_memory, *,
                  channels: int | None = None, working: int = 0) -> None:
    """Refuse (:class:`colorproc.memory.MemoryLimitError`) to decode an image whose header declares
    more bytes than ``max_memory`` allows (None: :func:`colorproc.memory.memory_limit`): the decoded
    samples, the float32 pixels of the ``channels`` made from them (default: the samples, at most
    four; a palette's three or four), twice (scaled, then arranged), and ``working`` bytes a pixel of
    the decoder's own. A 122-byte TIFF header can declare terabytes; the pixel count alone does not
    bound it."""
    from .memory import check_memory

    samples = max(int(samples), 1)
    channels = min(samples, 4) if channels is None else int(channels)
    per_pixel = samples * max(-(-int(bits) // 8), 1) + 2 * 4 * channels + int(working)
    check_memory(float(width) * float(height) * per_pixel, max_memory,
                 f"{path}: decoding its {width} x {height} pixels of {samples} sample{'s' * (samples != 1)} "
                 f"of {bits} bits")


def _read_header(path: str, size: int = 64) -> bytes:
    try:
        # opened without blocking and checked before any read: a FIFO would wait for a writer and a
        # device such as /dev/zero never ends
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
        with os.fdopen(fd, "rb") as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if stat.S_ISDIR(mode):
                raise IsADirectoryError
            if not stat.S_ISREG(mode):
                raise ImageFileError(path, "is not a regular file (a pipe, device or socket); only files are read")
            header = fh.read(size)
    except FileNotFoundError:
        raise ImageFileError(path, "no such file") from None
    except IsADirectoryError:
        raise ImageFileError(path, "is a directory, not an image file") from None
    except PermissionError:
        raise ImageFileError(path, "permission denied") from None
    except ImageFileError:
        raise
    except OSError as exc:
        raise ImageFileError(path, f"cannot be opened ({exc.strerror or exc})") from None
    if not header:
        raise ImageFileError(path, "the file is empty (0 bytes)")
    return header


def image_resolution(path) -> tuple[float, float] | None:
    """The resolution tag of an image file, ``(x, y)`` dots per inch, from its header only (PNG
    ``pHYs``, JPEG JFIF or EXIF, TIFF, BMP, WebP as Pillow reads them), or None when it states none,
    is another format (camera RAW) or cannot be read (what :func:`read_image` then says)."""
    try:
        fmt = _sniff(_read_header(os.fspath(path)))
    except (ImageFileError, TypeError):
        return None
    if fmt is None:
        return None
    from PIL import Image

    try:
        with Image.open(os.fspath(path)) as im:  # lazy: the header, not the pixels
            dpi = im.info.get("dpi")
    except Exception:  # noqa: BLE001 - a hostile header: no resolution; read_image names the problem
        return None
    try:
        x, y = (float(v) for v in dpi)
    except (TypeError, ValueError):
        return None
    if not (x > 0 and y > 0 and math.isfinite(x) and math.isfinite(y)):
        return None
    # PNG stores whole pixels per metre: 300 dpi comes back as 299.9994; the inch value it was written from
    snap = lambda v: float(round(v)) if abs(v - round(v)) < 0.01 else v  # noqa: E731
    return snap(x), snap(y)


def _sniff(header: bytes) -> str | None:
    if header.startswith(_PNG_SIGNATURE):
        return "PNG"
    if header[:3] == b"\xff\xd8\xff":
        return "JPEG"
    if header[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return "TIFF"
    if header[:2] == b"BM":
        return "BMP"
    if header[:4] == b"RIFF" and header[8:12] == b"WEBP":
        return "WEBP"
    return None


def _extension(path: str) -> str:
    return os.path.splitext(path)[1].lower()


def _unknown_format(header: bytes) -> str:
    """The message for content of no supported format. It says what the content looks like (text,
    an archive, a PDF...) but never shows it: the file may be anything a scene or a user named."""
    if header.startswith(b"%PDF"):
        kind = "a PDF document"
    elif header[:2] in (b"PK", b"\x1f\x8b") or header.startswith(b"7z\xbc\xaf"):
        kind = "an archive"
    elif all(32 <= b < 127 or b in (9, 10, 13) for b in header):
        kind = "text"
    else:
        kind = "binary data of no image format"
    return (f"not a supported image format (its content is {kind}; supported are PNG, JPEG, TIFF, BMP and "
            "WebP, recognised by content, and camera RAW files, recognised by extension)")


def image_size(path) -> tuple[int, int] | None:
    """``(height, width)`` of an image file from its header, without decoding its pixels (before the
    EXIF orientation is applied); None when the header does not say (camera RAW, an unknown format).
    For jobs that check their memory before they read a page whole."""
    p = _path(path)
    header = _read_header(p)
    fmt = _sniff(header)
    if fmt is None:
        return None
    if fmt == "TIFF":  # every layout tifffile reads (Pillow's TIFF class refuses float RGB, for one)
        try:
            with _tifffile().TiffFile(p) as tf:
                page = tf.pages[0]
                return int(page.imagelength), int(page.imagewidth)
        except Exception:  # noqa: BLE001 - read_image gives the reason
            return None
    _, classes = _pil()
    try:  # the format's own class, as read_image opens it (Image.open warns of bombs: ours is max_pixels)
        with open(p, "rb") as fh, classes[fmt](fh) as im:
            w, h = im.size
    except Exception:  # noqa: BLE001 - read_image gives the reason
        return None
    return int(h), int(w)


def check_image_job(path, doing: str, per_pixel: float, limit: int | None, advice: str = "") -> None:
    """Refuse (:class:`colorproc.memory.MemoryLimitError`) a job on the image file ``path`` that
    holds ``per_pixel`` bytes for each pixel its header declares, over ``limit`` (None:
    :func:`colorproc.memory.memory_limit`), before the file is decoded: ``"PATH: DOING its W x H
    pixels needs about ..."``. Nothing is checked when the header gives no size (camera RAW; a
    missing file, which the reader reports)."""
    from .memory import check_memory

    shape = image_size(path) if path and os.path.isfile(path) else None
    if shape is not None:
        check_memory(shape[0] * shape[1] * per_pixel, limit, f"{path}: {doing} its {shape[1]} x {shape[0]} pixels",
                     advice)


def detect_format(path) -> str | None:
    """The image format of a file's content, from its magic bytes.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    str or None
        ``"PNG"``, ``"JPEG"``, ``"TIFF"``, ``"BMP"``, ``"WEBP"``, or None for anything else (camera RAW
        formats other than the TIFF-based ones have no common magic and give None).

    Raises
    ------
    ImageFileError
        If the file is missing, a directory, unreadable or empty.
    """
    p = _path(path)
    return _sniff(_read_header(p))


def _scale_uint(arr: np.ndarray, bits: int) -> np.ndarray:
    """Unsigned integers of ``bits`` significant bits (or bool) to floats in [0, 1]."""
    if arr.dtype == np.bool_:
        return arr.astype(np.float32)
    dtype = np.float32 if bits <= 16 else np.float64
    out = arr.astype(dtype)
    out /= dtype(2**bits - 1)
    return out


def _orient(arr: np.ndarray, code) -> np.ndarray:
    """Apply an EXIF/TIFF orientation code (1-8) so the array is as a viewer displays it."""
    try:
        code = int(code)
    except (TypeError, ValueError):
        return arr
    if code == 2:
        arr = arr[:, ::-1]
    elif code == 3:
        arr = arr[::-1, ::-1]
    elif code == 4:
        arr = arr[::-1]
    elif code == 5:
        arr = arr.swapaxes(0, 1)
    elif code == 6:
        arr = np.rot90(arr, -1)
    elif code == 7:
        arr = arr.swapaxes(0, 1)[::-1, ::-1]
    elif code == 8:
        arr = np.rot90(arr, 1)
    return np.ascontiguousarray(arr)


@dataclass
class _Decoded:
    """What a format reader hands to the common finishing step."""

    color: np.ndarray  # float (H, W), (H, W, 3) or (H, W, 4) CMYK
    alpha: np.ndarray | None  # float (H, W) or None
    layout: str  # "grey", "rgb", "cmyk", "lab"
    bit_depth: int
    format: str
    associated: bool = False  # premultiplied alpha
    icc_profile: bytes | None = None
    dpi: tuple[float, float] | None = None
    orientation: int | None = None
    float_samples: bool = False


def _finish(path: str, d: _Decoded, alpha: str, background, orient: bool) -> ImageData:
    color, a = d.color, d.alpha
    if orient and d.orientation not in (None, 1):
        color = _orient(color, d.orientation)
        a = None if a is None else _orient(a, d.orientation)
    layout = d.layout
    had_alpha = a is not None
    if a is not None:
        aa = a[..., None] if color.ndim == 3 else a
        if alpha == "drop":
            if d.associated:
                color = _unpremultiply(color, aa)
        elif alpha == "composite":
            if layout == "cmyk":
                color = color if d.associated else color * aa
            else:
                bg = np.asarray(background, dtype=color.dtype)
                if bg.ndim == 1 and color.ndim == 2:
                    if np.all(bg == bg[0]):
                        bg = bg[0]
                    else:
                        color, aa = np.repeat(color[..., None], 3, axis=2), aa[..., None]
                        layout = "rgb"
                if d.associated:
                    color = color + bg * (1 - aa)
                else:
                    color = color * aa + bg * (1 - aa)
        else:  # keep
            if layout == "cmyk":
                raise ImageFileError(
                    path, "a CMYK image with alpha cannot be returned with alpha='keep'; use "
                    "alpha='composite' or alpha='drop'"
                )
            if d.associated:
                color = _unpremultiply(color, aa)
            if color.ndim == 2:
                color = np.repeat(color[..., None], 3, axis=2)
            color = np.concatenate([color, a[..., None].astype(color.dtype)], axis=2)
            layout = "rgba"
    encoding = {"cmyk": "coverage", "lab": "cielab"}.get(layout, "srgb")
    return ImageData(
        pixels=np.ascontiguousarray(color),
        path=path,
        format=d.format,
        bit_depth=int(d.bit_depth),
        layout=layout,
        encoding=encoding,
        is_raw=False,
        icc_profile=d.icc_profile,
        dpi=d.dpi,
        had_alpha=had_alpha,
        float_samples=d.float_samples,
    )


def _unpremultiply(color: np.ndarray, a: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(a > 0, color / np.where(a > 0, a, 1), 0)
    return out.astype(color.dtype, copy=False)


def _check_background(background):
    try:
        bg = np.asarray(background, dtype=np.float64)
    except (TypeError, ValueError):
        bg = None
    if bg is None or not (bg.ndim == 0 or bg.shape == (3,)) or not np.isfinite(bg).all():
        raise ImageValueError(
            f"background: expected a number or an (R, G, B) triple of finite values, got {background!r}"
        )
    return background if bg.ndim == 0 else tuple(float(v) for v in bg)


# --------------------------------------------------------------------------------------------------
# Pillow formats: PNG (up to 8 bits), JPEG, BMP, WebP, and TIFF that tifffile cannot decompress


def _pil_to_decoded(im, path: str, fmt: str, bit_depth: int) -> _Decoded:
    """Pixels of a loaded Pillow image as floats, with alpha separated."""
    mode = im.mode
    info = im.info
    if mode in ("P", "PA"):
        has_alpha = mode == "PA" or "transparency" in info or getattr(im.palette, "mode", "") == "RGBA"
        im = im.convert("RGBA" if has_alpha else "RGB")
    elif mode in ("1", "L") and "transparency" in info:
        im = im.convert("LA")
    elif mode == "RGB" and "transparency" in info:
        im = im.convert("RGBA")
    elif mode == "YCbCr":
        im = im.convert("RGB")
    mode = im.mode
    arr = np.asarray(im)
    associated = mode in ("La", "RGBa")
    if mode == "1":
        return _Decoded(arr.astype(np.float32), None, "grey", 1, fmt)
    if mode.startswith("I;16"):
        return _Decoded(_scale_uint(arr.astype(np.uint16), 16), None, "grey", 16, fmt)
    if mode == "F":
        return _Decoded(arr.astype(np.float32), None, "grey", 32, fmt)
    if mode not in ("L", "LA", "La", "RGB", "RGBX", "RGBA", "RGBa", "CMYK"):
        raise ImageFileError(path, f"unsupported image mode {mode!r} in this {fmt} file")
    f = _scale_uint(arr, 8)
    if mode == "L":
        return _Decoded(f, None, "grey", bit_depth, fmt)
    if mode in ("LA", "La"):
        return _Decoded(f[..., 0], f[..., 1], "grey", bit_depth, fmt, associated)
    if mode in ("RGB", "RGBX"):
        return _Decoded(f[..., :3], None, "rgb", bit_depth, fmt)
    if mode == "CMYK":
        return _Decoded(f, None, "cmyk", bit_depth, fmt)
    return _Decoded(f[..., :3], f[..., 3], "rgb", bit_depth, fmt, associated)


def _exif_orientation(im) -> int | None:
    try:
        return im.getexif().get(274)
    except Exception:  # a broken EXIF block must not make an otherwise good image unreadable
        return None


def _whole_dpi(dpi: float) -> float:
    """PNG and BMP store whole pixels per metre: 300 dpi comes back as 299.9994. A value within half
    a pixel per metre of a whole dpi is that whole dpi."""
    r = round(dpi)
    return float(r) if r > 0 and abs(dpi - r) <= 0.0254 / 2 else dpi


def _read_pillow(path: str, fmt: str, header: bytes, max_pixels, max_memory=None) -> _Decoded:
    Image, classes = _pil()
    png_depth = png_type = None
    if fmt == "PNG" and len(header) >= 26 and header[12:16] == b"IHDR":
        png_depth, png_type = header[24], header[25]
    with open(path, "rb") as fh:
        with _library_errors(path, f"cannot read the {fmt} header"):
            im = classes[fmt](fh)
        with im:
            _check_pixels(path, im.size[0], im.size[1], max_pixels)
            bands = len(im.getbands())
            _check_decode(path, im.size[0], im.size[1], bands, png_depth or 8, max_memory,
                          channels=4 if im.mode in ("P", "PA") else None)  # a palette gives RGB(A)
            icc = im.info.get("icc_profile") or None
            dpi = im.info.get("dpi")
            dpi = (float(dpi[0]), float(dpi[1])) if dpi and dpi[0] and dpi[1] else None
            if dpi is not None and fmt in ("PNG", "BMP"):
                dpi = (_whole_dpi(dpi[0]), _whole_dpi(dpi[1]))
            if png_depth == 16:
                return _read_png16(path, im, png_type, icc, dpi)
            with _library_errors(path, f"cannot decode the {fmt} data"):
                im.load()
            orientation = _exif_orientation(im)
            depth = png_depth if png_depth and png_type in (0, 4) else 8
            with _library_errors(path, f"cannot convert the {fmt} pixels"):
                d = _pil_to_decoded(im, path, fmt, depth)
    d.icc_profile, d.dpi, d.orientation = icc, dpi, orientation
    return d


def _read_png16(path: str, im, png_type: int, icc, dpi) -> _Decoded:
    """16-bit PNG: Pillow reduces 16-bit colour to 8 bits, so OpenCV decodes the pixels."""
    _, classes = _pil()
    exif = im.info.get("exif")
    orientation = None
    if exif:
        with contextlib.suppress(Exception):
            from PIL import Image

            e = Image.Exif()
            e.load(exif)
            orientation = e.get(274)
    with open(path, "rb") as fh:
        data = fh.read()
    with _library_errors(path, "the PNG file is damaged or truncated"):
        classes["PNG"](_io.BytesIO(data)).verify()  # chunk structure and CRCs, without decoding
    cv2 = _cv2()
    with _library_errors(path, "OpenCV cannot decode the 16-bit PNG data"):
        arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None or arr.dtype != np.uint16:
        raise ImageFileError(path, "OpenCV cannot decode the 16-bit PNG data (damaged or truncated)")
    a = None
    if arr.ndim == 3 and arr.shape[2] == 2:
        color, a = arr[..., 0], arr[..., 1]
    elif arr.ndim == 3 and arr.shape[2] == 4:
        color, a = arr[..., 2::-1], arr[..., 3]
    elif arr.ndim == 3:
        color = arr[..., 2::-1]
    else:
        color = arr
    if png_type in (0, 4) and color.ndim == 3:  # grey stored, OpenCV expanded it to BGR
        color = color[..., 0]
    layout = "grey" if color.ndim == 2 else "rgb"
    return _Decoded(
        _scale_uint(color, 16),
        None if a is None else _scale_uint(a, 16),
        layout,
        16,
        "PNG",
        icc_profile=icc,
        dpi=dpi,
        orientation=orientation,
    )


# --------------------------------------------------------------------------------------------------
# TIFF (tifffile; Pillow for compressions tifffile cannot decode without imagecodecs)

_RAW = object()  # marker: this TIFF is a camera RAW file
_PHOTOMETRIC_NAMES = {
    0: "MinIsWhite", 1: "MinIsBlack", 2: "RGB", 3: "Palette", 4: "Mask", 5: "Separated", 6: "YCbCr",
    8: "CIELab", 9: "ICCLab", 10: "ITULab", 32803: "CFA", 32844: "LogL", 32845: "LogLuv", 34892: "LinearRaw",
}


def _tag(page, code, default=None):
    tag = page.tags.get(code)
    return default if tag is None else tag.value


def _tiff_dpi(page):
    xr, yr = _tag(page, 282), _tag(page, 283)
    unit = int(_tag(page, 296, 2))
    if xr is None or unit not in (2, 3):
        return None
    yr = xr if yr is None else yr

    def value(r):
        if isinstance(r, tuple):
            return r[0] / r[1] if r[1] else 0.0
        return float(r)

    x, y = value(xr), value(yr)
    if not (x > 0 and y > 0):
        return None
    if unit == 3:  # per centimetre
        x, y = x * 2.54, y * 2.54
    return (float(x), float(y))


def _read_tiff(path: str, max_pixels, max_memory=None):
    tifffile = _tifffile()
    with _library_errors(path, "cannot read the TIFF structure"):
        tf = tifffile.TiffFile(path)
    with tf:
        with _library_errors(path, "cannot read the first TIFF image directory"):
            page = tf.pages[0]
            photometric = int(page.photometric)
        if photometric == 32803 or 50706 in page.tags:  # CFA or DNGVersion
            return _RAW
        _check_pixels(path, page.imagewidth, page.imagelength, max_pixels)
        _check_decode(path, page.imagewidth, page.imagelength, page.samplesperpixel, page.bitspersample,
                      max_memory)
        _warn_pages(path, tf)
        icc = _tag(page, 34675)
        icc = bytes(icc) if icc is not None else None
        dpi = _tiff_dpi(page)
        orientation = _tag(page, 274)
        bits = int(page.bitspersample)
        sampleformat = int(page.sampleformat)
        name = _PHOTOMETRIC_NAMES.get(photometric, "unknown")
        if photometric not in (0, 1, 2, 3, 5, 6, 8):
            raise ImageFileError(
                path, f"unsupported TIFF photometric interpretation {name} ({photometric})"
            )
        if photometric == 8 and sampleformat != 3:
            raise ImageFileError(path, "unsupported TIFF: CIELab with integer samples (float CIELab is read)")
        if photometric == 5 and int(_tag(page, 332, 1)) != 1:
            raise ImageFileError(path, "unsupported TIFF ink set (only CMYK separations are read)")
        if sampleformat not in (1, 3):
            kind = {2: "signed integer", 4: "untyped", 5: "complex integer", 6: "complex float"}
            raise ImageFileError(
                path, f"unsupported TIFF sample format ({kind.get(sampleformat, sampleformat)} samples)"
            )
        if photometric == 6 or int(page.compression) not in tifffile.TIFF.DECOMPRESSORS:
            d = _read_tiff_pillow(path, bits)
        else:
            with _library_errors(path, "cannot decode the TIFF data (damaged or truncated)"):
                arr = page.asarray()
                d = _tiff_array(path, page, arr, photometric, bits, sampleformat)
    d.icc_profile, d.dpi, d.orientation = icc or None, dpi, orientation
    return d


def _warn_pages(path: str, tf) -> None:
    """A :class:`PageWarning` when the TIFF holds more full-resolution images than the first (reduced-
    resolution subfiles, previews and pyramid levels, are not counted)."""
    with _library_errors(path, "cannot read the TIFF image directories"):
        pages = [p for p in tf.pages[1:MAX_PAGES_COUNTED] if not int(getattr(p, "subfiletype", 0) or 0) & 1]
    if pages:
        n = len(pages) + 1
        count = f"{n}" if n < MAX_PAGES_COUNTED else f"{MAX_PAGES_COUNTED} or more"
        warnings.warn(PageWarning(f"{path}: the TIFF holds {count} images; only the first was read"),
                      stacklevel=4)


#: How many image directories of a TIFF are looked at to count its pages.
MAX_PAGES_COUNTED = 1000


def _tiff_array(path, page, arr, photometric, bits, sampleformat) -> _Decoded:
    axes = page.axes
    if axes.startswith("S") and arr.ndim == 3:
        arr = np.moveaxis(arr, 0, -1)
        axes = axes[1:] + "S"
    if axes not in ("YX", "YXS"):
        raise ImageFileError(path, f"unsupported TIFF layout (axes {page.axes})")
    if arr.ndim == 2:
        arr = arr[..., None]
    nsamples = arr.shape[2]
    base = {0: 1, 1: 1, 2: 3, 3: 1, 5: 4, 8: 3}[photometric]
    if nsamples < base:
        raise ImageFileError(path, f"TIFF has {nsamples} samples per pixel, too few for its photometric")
    extras = tuple(int(e) for e in (page.extrasamples or ()))
    alpha_raw, associated = None, False
    if nsamples > base and extras and extras[0] in (1, 2) and photometric != 8:
        alpha_raw, associated = arr[..., base], extras[0] == 1
    color_raw = arr[..., :base]
    if photometric == 3:
        cmap = page.colormap
        if cmap is None:
            raise ImageFileError(path, "palette TIFF without a colour map")
        rgb = np.moveaxis(np.asarray(cmap)[:, color_raw[..., 0]], 0, -1)
        color_raw, base, bits = rgb.astype(np.uint16), 3, 16
    if sampleformat == 3:
        color = color_raw.astype(np.float32 if bits <= 32 else np.float64, copy=False)
        alpha = None if alpha_raw is None else alpha_raw.astype(color.dtype, copy=False)
    else:
        if color_raw.dtype.kind not in "ub":
            raise ImageFileError(path, f"unsupported TIFF sample type {color_raw.dtype}")
        color = _scale_uint(color_raw, bits)
        alpha = None if alpha_raw is None else _scale_uint(alpha_raw, bits)
    if photometric == 0:
        color = 1 - color
    layout = "lab" if photometric == 8 else {1: "grey", 3: "rgb", 4: "cmyk"}[base]
    if layout == "grey":
        color = color[..., 0]
    return _Decoded(np.ascontiguousarray(color), alpha, layout, bits, "TIFF", associated,
                    float_samples=sampleformat == 3)


def _read_tiff_pillow(path: str, bits: int) -> _Decoded:
    _, classes = _pil()
    with open(path, "rb") as fh:
        with _library_errors(path, "Pillow cannot read this TIFF"):
            im = classes["TIFF"](fh)
        with im:
            problem = "cannot decode the TIFF data (damaged, truncated or an unsupported codec)"
            with _library_errors(path, problem):
                im.load()
                d = _pil_to_decoded(im, path, "TIFF", min(bits, 8))
    if bits > 8 and d.bit_depth <= 8:
        raise ImageFileError(
            path, f"{bits}-bit samples with this TIFF compression need the imagecodecs package"
        )
    return d


# --------------------------------------------------------------------------------------------------
# Camera RAW


def _demosaic_name(name) -> str:
    return _choice(name, DEMOSAIC_METHODS, "raw_demosaic", _DEMOSAIC_ALIASES)


def _open_raw(path: str, max_pixels, max_memory=None):
    rawpy = _rawpy()
    raw = rawpy.RawPy()
    try:
        try:
            raw.open_file(path)
        except rawpy.LibRawFileUnsupportedError as exc:
            raise ImageFileError(
                path, f"not a camera RAW file that LibRaw can read ({_detail(exc)})"
            ) from exc
        except Exception as exc:
            raise ImageFileError(path, f"LibRaw cannot open the RAW file ({_detail(exc)})") from exc
        sizes = raw.sizes
        _check_pixels(path, sizes.raw_width, sizes.raw_height, max_pixels)
        # one 16-bit sample a pixel (the mosaic), LibRaw's 4-channel 16-bit working image and the
        # 16-bit RGB it gives, then three float32 channels
        _check_decode(path, sizes.raw_width, sizes.raw_height, 1, 16, max_memory, channels=3, working=(4 + 3) * 2)
        with _library_errors(path, "LibRaw cannot unpack the RAW data (damaged or truncated)"):
            raw.unpack()
    except BaseException:
        raw.close()
        raise
    return raw


def _raw_format_name(path: str) -> str:
    ext = _extension(path)
    return ext[1:].upper() if ext in RAW_EXTENSIONS else "DNG"


def _read_raw(path: str, demosaic: str, max_pixels, orient: bool, max_memory=None) -> ImageData:
    rawpy = _rawpy()
    with _open_raw(path, max_pixels, max_memory) as raw:
        with _library_errors(path, "LibRaw cannot process the RAW data"):
            rgb = raw.postprocess(
                demosaic_algorithm=rawpy.DemosaicAlgorithm[demosaic],
                gamma=(1, 1),
                no_auto_bright=True,
                output_bps=16,
                use_camera_wb=True,
                adjust_maximum_thr=0.0,
                output_color=rawpy.ColorSpace.sRGB,
                user_flip=None if orient else 0,
            )
    return ImageData(
        pixels=_scale_uint(rgb, 16),
        path=path,
        format=_raw_format_name(path),
        bit_depth=16,
        layout="rgb",
        encoding="linear",
        is_raw=True,
    )


def read_raw_mosaic(path, *, max_pixels=DEFAULT_MAX_PIXELS) -> RawMosaic:
    """Read the undemosaiced sensor mosaic of a camera RAW file.

    Parameters
    ----------
    path : str or os.PathLike
        A camera RAW file that LibRaw can open (DNG, CR2, NEF, ARW...).
    max_pixels : int or None
        Refuse sensors with more pixels than this (from the header, before unpacking).

    Returns
    -------
    RawMosaic
        The visible mosaic as uint16 in the camera's raw units (range [0, ``white_level``], black level
        not subtracted), its colour filter pattern, black and white levels and as-shot white balance.

    Raises
    ------
    ImageFileError
        If the file cannot be read, is not a RAW file, is too large, or has no colour filter mosaic
        (linear DNG, Foveon).
    """
    p = _path(path)
    max_pixels = _check_max_pixels(max_pixels)
    _read_header(p)
    with _open_raw(p, max_pixels) as raw:
        with _library_errors(p, "LibRaw cannot read the mosaic"):
            mosaic = raw.raw_image_visible
            pattern = raw.raw_pattern
            if pattern is None or mosaic.ndim != 2:
                raise ImageFileError(p, "the RAW file has no colour filter mosaic (linear or Foveon data)")
            n = pattern.shape[0]
            indices = np.array(raw.raw_colors_visible[:n, :n], dtype=np.uint8)
            desc = raw.color_desc.decode("ascii", "replace")
            return RawMosaic(
                mosaic=np.array(mosaic, dtype=np.uint16, copy=True),
                cfa_pattern="".join(desc[i] for i in indices.ravel()),
                color_indices=indices,
                color_desc=desc,
                black_level=tuple(int(b) for b in raw.black_level_per_channel),
                white_level=int(raw.white_level),
                camera_whitebalance=tuple(float(w) for w in raw.camera_whitebalance),
                path=p,
            )


# --------------------------------------------------------------------------------------------------
# read_image


def encoded_srgb(data: ImageData) -> np.ndarray:
    """``data``'s pixels as gamma-encoded sRGB, the values a halftone or a palette takes: a float
    CIELab image converted (its colours, not L*, a*, b* taken as R, G, B), linear light clipped to
    [0, 1] and encoded, any other encoding as it is. CMYK coverage is for the caller to refuse."""
    px = np.asarray(data.pixels)
    if data.encoding == "cielab":
        from .convert import convert

        return convert(px, "lab", "rgb")
    if data.encoding == "linear":
        from .transfer import linear_to_srgb

        return linear_to_srgb(np.clip(px, 0, 1))
    return px


def read_image(
    path,
    *,
    alpha: str = "composite",
    background=1.0,
    raw_demosaic: str = "AHD",
    max_pixels=DEFAULT_MAX_PIXELS,
    orient: bool = True,
    max_memory=None,
) -> ImageData:
    """Read an image file or a camera RAW file as floating-point pixels.

    Parameters
    ----------
    path : str or os.PathLike
        PNG, JPEG, TIFF, BMP or WebP (recognised by content), or a camera RAW file (recognised by
        extension, see :data:`RAW_EXTENSIONS`, or for TIFF-based RAW by its tags).
    alpha : {"composite", "keep", "drop"}
        What to do with an alpha channel (see the module documentation): composite over
        ``background`` (default), keep it as a fourth channel of straight RGBA, or drop it.
    background : float or (float, float, float)
        Backdrop for ``alpha="composite"``, in the file's encoding, in [0, 1]; 1.0 is white paper.
    raw_demosaic : str
        Demosaic algorithm for RAW files, one of :data:`DEMOSAIC_METHODS` (case-insensitive;
        ``"bilinear"`` means ``"LINEAR"``). Checked even when the file is not RAW.
    max_pixels : int or None
        Refuse images whose header declares more pixels than this (decompression-bomb guard);
        None disables the check.
    orient : bool
        Apply the EXIF/TIFF orientation (RAW: LibRaw's flip) so the pixels are upright.
    max_memory : int, str or None
        Refuse (:class:`colorproc.memory.MemoryLimitError`) images whose header declares more
        bytes of samples than this takes to decode (bytes, or a text such as ``"8G"``; None:
        :func:`colorproc.memory.memory_limit`), before any is decoded.

    Returns
    -------
    ImageData
        ``pixels`` in [0, 1] (float TIFF: as stored), float32 for files of up to 16 bits per sample,
        ``(H, W)``, ``(H, W, 3)`` or ``(H, W, 4)`` (RGBA with ``alpha="keep"``, or CMYK coverage);
        ``encoding`` ``"srgb"`` for ordinary files, ``"linear"`` for RAW, ``"coverage"`` for CMYK.

    Raises
    ------
    ImageFileError
        For any file problem; the message names the file and the problem.
    ImageValueError
        For an unknown ``alpha`` policy or ``raw_demosaic`` name, or a bad ``max_pixels`` or
        ``background``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = write_image(os.path.join(d, "ramp.png"), np.linspace(0, 1, 12).reshape(3, 4), bit_depth=16)
    ...     img = read_image(path)
    >>> img.pixels.dtype, img.pixels.shape, img.layout, img.bit_depth, img.encoding
    (dtype('float32'), (3, 4), 'grey', 16, 'srgb')
    >>> float(img.pixels[2, 3])
    1.0
    """
    alpha = _choice(alpha, ALPHA_POLICIES, "alpha")
    demosaic = _demosaic_name(raw_demosaic)
    max_pixels = _check_max_pixels(max_pixels)
    background = _check_background(background)
    if max_memory is not None:
        from .memory import parse_bytes

        max_memory = parse_bytes(max_memory)
    p = _path(path)
    header = _read_header(p)
    fmt = _sniff(header)
    is_raw_ext = _extension(p) in RAW_EXTENSIONS
    if fmt in ("PNG", "JPEG", "BMP", "WEBP"):
        decoded = _read_pillow(p, fmt, header, max_pixels, max_memory)
    elif fmt == "TIFF" and not is_raw_ext:
        decoded = _read_tiff(p, max_pixels, max_memory)
        if decoded is _RAW:
            return _read_raw(p, demosaic, max_pixels, orient, max_memory)
    elif is_raw_ext:
        return _read_raw(p, demosaic, max_pixels, orient, max_memory)
    else:
        raise ImageFileError(
            p,
            _unknown_format(header),
        )
    return _finish(p, decoded, alpha, background, orient)


# --------------------------------------------------------------------------------------------------
# Writing


def _quantise(f: np.ndarray, bits: int, path: str, stacklevel: int) -> np.ndarray:
    """Scale to ``2**bits - 1``, round to nearest and clip to the codes (the same codes as clipping
    to [0, 1] first), in bands of rows of about 4 MiB so that no full-size temporary is made. The
    warning counts the values whose code the clipping changed: a value a rounding step outside
    [0, 1] (L* = -6e-8 on black) rounds to the end code anyway and is not counted."""
    out = np.empty(f.shape, dtype=np.uint8 if bits == 8 else np.uint16)
    scale = f.dtype.type(2**bits - 1) if f.dtype.kind == "f" else 2**bits - 1
    rows = max(1, (4 << 20) // max(1, f[:1].nbytes)) if f.ndim else 1
    n = 0
    for a in range(0, f.shape[0] if f.ndim else 1, rows):
        part = f[a:a + rows] if f.ndim else f
        q = part * scale
        np.rint(q, out=q)
        n += int(np.count_nonzero(q < 0)) + int(np.count_nonzero(q > scale))
        np.clip(q, 0, scale, out=q)
        if f.ndim:
            out[a:a + rows] = q
        else:
            out[...] = q
    if n:
        warnings.warn(
            ClippingWarning(
                f"{path}: {n} of {f.size} values were more than half a step outside [0, 1] and were "
                f"clipped to write {bits}-bit data",
                n,
            ),
            stacklevel=stacklevel,
        )
    return out


def _prepare(image, mode, bit_depth, fmt: str, path: str):
    """Validate and quantise ``image`` for ``fmt``; returns (data, mode, bit_depth)."""
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim not in (2, 3):
        raise ImageValueError(
            f"image: expected (H, W) or (H, W, C), got shape {arr.shape} and dtype {arr.dtype}"
        )
    channels = 1 if arr.ndim == 2 else arr.shape[2]
    support = _WRITE_SUPPORT[fmt]
    if mode is None:
        if arr.dtype == np.bool_ and channels == 1 and "1bit" in support:
            mode = "1bit"
        else:
            mode = {1: "grey", 3: "rgb", 4: "rgba"}.get(channels)
            if mode is None:
                raise ImageValueError(
                    f"image: expected 1, 3 or 4 channels on the last axis, got shape {arr.shape}"
                )
    else:
        mode = _choice(mode, _MODES, "mode", {"GRAY": "grey", "1": "1bit", "BILEVEL": "1bit"})
        if _MODE_CHANNELS[mode] != channels:
            raise ImageValueError(
                f"image: mode={mode!r} needs {_MODE_CHANNELS[mode]} channel(s), got shape {arr.shape}"
            )
    if mode not in support:
        raise ImageValueError(
            f"mode: {fmt} cannot store {mode!r} images; it can store {', '.join(support)}"
        )
    allowed = support[mode]
    if bit_depth is None:
        if mode == "1bit":
            bit_depth = 1
        elif arr.dtype == np.uint16 and 16 in allowed:
            bit_depth = 16
        else:
            bit_depth = 8
    if isinstance(bit_depth, bool) or bit_depth not in allowed:
        raise ImageValueError(
            f"bit_depth: {fmt} {mode} images can be written with bit_depth "
            f"{' or '.join(map(str, allowed))}, got {bit_depth!r}"
        )
    if mode == "1bit":
        if arr.dtype == np.bool_:
            data = arr
        else:
            f = as_float_image(arr, "image", allow_nan=False)
            if not np.all((f == 0) | (f == 1)):
                raise ImageValueError(
                    "image: 1-bit output needs values that are exactly 0 or 1 (or a bool array); "
                    "threshold or halftone the image first"
                )
            data = f == 1
    elif bit_depth == 32:
        data = as_float_image(arr, "image", allow_nan=False).astype(np.float32, copy=False)
    elif (arr.dtype == np.uint8 and bit_depth == 8) or (arr.dtype == np.uint16 and bit_depth == 16):
        data = arr
    else:
        f = as_float_image(arr, "image", allow_nan=False)
        data = _quantise(f, bit_depth, path, stacklevel=4)
    return np.ascontiguousarray(data), mode, bit_depth


def _png_chunk(ctype: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + ctype + data + struct.pack(">I", zlib.crc32(ctype + data))


def _two_level(arr: np.ndarray) -> bool:
    """Whether an image holds only 0 and its type's largest value (a halftone written as grey)."""
    top = np.iinfo(arr.dtype).max
    return not np.count_nonzero((arr != 0) & (arr != top))


def _png_rows(arr: np.ndarray, filtered: bool, above=None) -> tuple[np.ndarray, np.ndarray]:
    """PNG scanlines of ``arr`` ((n, w[, c]) uint8 or uint16), each its filter byte and its bytes,
    and the last row's raw bytes (the next band's ``above``): filter type 2 (Up: each byte less the
    byte above, ``above`` the raw row before the first, none at the image's top) when ``filtered``,
    else type 0 (none). Up costs one subtraction a byte and takes photos and previews 25-40 %
    smaller (coffee 621 -> 468 kB at level 6; Pillow's adaptive filters 438 kB at 4x the time); a
    halftone of two levels compresses best unfiltered."""
    n = arr.shape[0]
    payload = arr.astype(">u2", copy=False) if arr.dtype == np.uint16 else np.ascontiguousarray(arr)
    raw = payload.reshape(n, -1).view(np.uint8)
    rows = np.empty((n, 1 + raw.shape[1]), dtype=np.uint8)
    rows[:, 0] = 2 if filtered else 0
    if not filtered:
        rows[:, 1:] = raw
        return rows, raw[-1]
    np.subtract(raw[1:], raw[:-1], out=rows[1:, 1:])  # uint8: modulo 256, as PNG defines it
    if above is None:
        rows[0, 1:] = raw[0]
    else:
        np.subtract(raw[0], above, out=rows[0, 1:])
    return rows, raw[-1]


def _png_bytes(data: np.ndarray, mode: str, dpi, icc, level: int = 6) -> bytes:
    """An 8- or 16-bit grey, RGB or RGBA PNG: rows filtered Up (type 2; unfiltered for an image of
    two levels, :func:`_png_rows`) in one zlib stream (:func:`colorproc.deflate.compress`: ISA-L
    when installed), then ``pHYs`` and ``iCCP`` chunks after ``IHDR``."""
    from .deflate import compress

    chunk = _png_chunk

    arr = np.ascontiguousarray(data)
    h, w = arr.shape[:2]
    channels = 1 if arr.ndim == 2 else arr.shape[2]
    bits = 16 if arr.dtype == np.uint16 else 8
    color_type = {1: 0, 3: 2, 4: 6}[channels]
    rows, _ = _png_rows(arr, not _two_level(arr))

    out = [_PNG_SIGNATURE, chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bits, color_type, 0, 0, 0))]
    if dpi is not None:
        ppm = [int(round(v / 0.0254)) for v in dpi]
        out.append(chunk(b"pHYs", struct.pack(">IIB", ppm[0], ppm[1], 1)))
    if icc is not None:
        out.append(chunk(b"iCCP", b"ICC profile\x00\x00" + zlib.compress(icc)))
    stream = compress(rows.data, level)
    step = 1 << 30  # IDAT chunks under PNG's 2**31 - 1 limit
    out.extend(chunk(b"IDAT", stream[i:i + step]) for i in range(0, max(1, len(stream)), step))
    out.append(chunk(b"IEND", b""))
    return b"".join(out)


class PngStripWriter(StagedFile):
    """An 8- or 16-bit grey, RGB or RGBA PNG written band by band, for images too large to hold.

    ``write_rows`` takes the next rows in page order: floats in [0, 1] (clipped, warning with a count,
    scaled and rounded as :func:`write_image` does) or unsigned integers as stored; each band is
    filtered (Up, each row less the one above, the first less the last of the band before:
    :func:`_png_rows`; ``filtered=False`` for none, as for a halftone) and fed to one streaming deflate
    (:func:`colorproc.deflate.compressor`), whose output goes out as IDAT chunks of up to 1 MiB.
    ``dpi`` gives a ``pHYs`` chunk and ``icc_profile`` an ``iCCP`` chunk after ``IHDR``. The file is
    written to a new name beside ``path`` and renamed into place by :meth:`close` once every row has
    come; :meth:`abort` (or leaving the ``with`` block by an exception) removes it. The pixels equal
    :func:`write_image`'s (the compressed bytes may differ).
    """

    _CHUNK = 1 << 20

    def __init__(self, path, width: int, height: int, channels: int = 3, *, bits: int = 8, dpi=None,
                 icc_profile: bytes | None = None, compress_level: int = 6, filtered: bool = True):
        from .deflate import compressor

        if channels not in (1, 3, 4) or bits not in (8, 16):
            raise ImageValueError(f"PngStripWriter: channels 1, 3 or 4 and bits 8 or 16, got {channels}, {bits}")
        if int(width) < 1 or int(height) < 1:
            raise ImageValueError(f"PngStripWriter: an image of {width} x {height} pixels is empty")
        super().__init__(path, ".tmp.png")
        self.width, self.height, self.channels, self.bits = int(width), int(height), int(channels), int(bits)
        self.rows_written = 0
        self._filtered, self._above = bool(filtered), None
        self._z = compressor(compress_level)
        self._pending = bytearray()
        try:
            head = [_PNG_SIGNATURE, _png_chunk(b"IHDR", struct.pack(">IIBBBBB", self.width, self.height, bits,
                                                                    {1: 0, 3: 2, 4: 6}[channels], 0, 0, 0))]
            if dpi is not None:
                ppm = [int(round(v / 0.0254)) for v in _check_dpi(dpi)]
                head.append(_png_chunk(b"pHYs", struct.pack(">IIB", ppm[0], ppm[1], 1)))
            if icc_profile is not None:
                head.append(_png_chunk(b"iCCP", b"ICC profile\x00\x00" + zlib.compress(icc_profile)))
            self._fh.write(b"".join(head))
        except BaseException:
            self.abort()
            raise

    def write_rows(self, rows) -> None:
        """Append rows ``(n, width[, channels])`` to the image."""
        arr = np.asarray(rows)
        if arr.ndim == 2 and self.channels == 1:
            arr = arr[..., None]
        if arr.ndim != 3 or arr.shape[1:] != (self.width, self.channels):
            raise ImageValueError(f"{self.path}: rows of shape {arr.shape} for a {self.width}-pixel wide image of "
                                  f"{self.channels} channels")
        if self.rows_written + arr.shape[0] > self.height:
            raise ImageValueError(f"{self.path}: more than the image's {self.height} rows")
        if arr.dtype.kind == "f":
            arr = _quantise(arr, self.bits, self.path, stacklevel=3)
        elif arr.dtype != (np.uint8 if self.bits == 8 else np.uint16):
            raise ImageTypeError(f"{self.path}: rows of dtype {arr.dtype} for a {self.bits}-bit PNG")
        n = arr.shape[0]
        if not n:
            return
        lines, last = _png_rows(arr, self._filtered, self._above)
        self._above = last.copy()  # the next band's first row is filtered against it
        self._pending += self._z.compress(lines.data)
        self._emit(final=False)
        self.rows_written += n

    def _emit(self, final: bool) -> None:
        while len(self._pending) >= self._CHUNK or (final and self._pending):
            part = bytes(self._pending[:self._CHUNK])
            del self._pending[:self._CHUNK]
            self._fh.write(_png_chunk(b"IDAT", part))

    def _complete(self) -> None:
        if self.rows_written != self.height:
            raise ImageValueError(f"{self.path}: {self.rows_written} of its {self.height} rows were written")
        self._pending += self._z.flush()
        self._emit(final=True)
        self._fh.write(_png_chunk(b"IEND", b""))


def _pil_image(data: np.ndarray, mode: str):
    Image, _ = _pil()
    if mode == "cmyk":
        return Image.frombytes("CMYK", (data.shape[1], data.shape[0]), data.tobytes())
    return Image.fromarray(data)  # bool -> "1", uint8 -> "L", "RGB" or "RGBA"


def _encode(fh, data, mode, bits, fmt, dpi, icc, quality, lossless, compression, level=6) -> None:
    if fmt == "PNG" and mode != "1bit":
        fh.write(_png_bytes(data, mode, dpi, icc, level))
        return
    if fmt == "TIFF" and compression != "group4":
        tifffile = _tifffile()
        kw = {}
        if mode == "1bit":
            data, photometric = ~data, "miniswhite"  # bit 1 = black, the bilevel convention
        elif mode == "grey":
            photometric = "minisblack"
        elif mode == "cmyk":
            photometric = "separated"
            kw["extratags"] = [(332, "H", 1, 1, True)]  # InkSet = CMYK
        elif mode == "lab":
            # float L*, a*, b* as they are. TIFF defines CIELab for integer samples only: the tag keeps
            # readers from taking the values for R, G, B, but one that takes float samples as 0..1
            # (ImageMagick) clips L*; read_image and colorproc read the values back exactly
            photometric = "cielab"
        else:
            photometric = "rgb"
            if mode == "rgba":
                kw["extrasamples"] = ("unassalpha",)
        if dpi is not None:
            kw["resolution"] = (float(dpi[0]), float(dpi[1]))
            kw["resolutionunit"] = "INCH"
        row_bytes = max(1, data[0].nbytes if data.ndim and data.shape[0] else 1)
        if mode == "1bit":
            row_bytes = max(1, (row_bytes + 7) // 8)  # stored 8 pixels a byte
        if compression == "deflate":
            kw.update(compression="zlib", compressionargs={"level": int(level)},
                      rowsperstrip=max(1, (256 << 10) // row_bytes), maxworkers=os.cpu_count() or 1)
        else:  # uncompressed: strips of at most 64 KiB, not one strip of the whole image
            kw.update(rowsperstrip=max(1, (64 << 10) // row_bytes))
        tifffile.imwrite(fh, data, photometric=photometric, iccprofile=icc, metadata=None, **kw)
        return
    if fmt == "TIFF" and mode == "1bit":  # Group 4 (the rest went to tifffile above)
        write_group4(fh, ~data, dpi=dpi, icc=icc)
        return
    im = _pil_image(data, mode)
    params = {}
    if dpi is not None and fmt == "JPEG" and mode == "cmyk":
        # in EXIF: Pillow would write it in a JFIF APP0 marker, and JFIF allows 1 or 3 components only
        # (a CMYK JPEG is Adobe's: APP14, inverted CMYK)
        exif = _pil()[0].Exif()
        exif[282], exif[283], exif[296] = float(dpi[0]), float(dpi[1]), 2  # X/YResolution, inches
        params["exif"] = exif.tobytes()
    elif dpi is not None:
        params["dpi"] = (float(dpi[0]), float(dpi[1]))
    if icc is not None:
        params["icc_profile"] = icc
    if fmt == "JPEG":
        params.update(quality=quality, subsampling=0)  # 4:4:4: keep the colour detail
    elif fmt == "WEBP":
        params.update(lossless=lossless, quality=100 if lossless else quality, exact=True)
    elif fmt == "PNG":
        params.update(compress_level=int(level))
    im.save(fh, format=fmt, **params)


def write_group4(fh, black, *, dpi=None, icc=None, tags=None, packed_width=None) -> None:
    """Write a 1-bit CCITT Group 4 TIFF of ``black`` ((H, W) bool, True = black: ink) to the binary
    file ``fh`` (opened for writing), WhiteIsZero (bit 1 = black), as bilevel files are.
    With ``packed_width`` (W), ``black`` is already packed: (H, ceil(W / 8)) uint8, most significant
    bit first, bit 1 = black (no unpacked copy is made).

    Pillow's libtiff codes the bits it is given; asked for WhiteIsZero it first inverts the image in a
    Python loop (about 0.1 us a pixel, 20 s for an A4 plate at 1200 dpi). So it is given the bits to
    store, tagged BlackIsZero, and the tag is set to WhiteIsZero afterwards: the same coded bits, read
    the same by Pillow and ImageMagick as Pillow's own WhiteIsZero file. ``tags``: more TIFF tags
    for Pillow's ``tiffinfo`` (e.g. ``{285: "Cyan"}``, PageName)."""
    Image = _pil()[0]
    tifffile = _tifffile()
    if packed_width is None:
        im = Image.fromarray(np.ascontiguousarray(black, dtype=bool))  # mode "1": bit 1 = True
    else:
        packed = np.ascontiguousarray(black, dtype=np.uint8)
        im = Image.frombytes("1", (int(packed_width), packed.shape[0]), packed.tobytes())
    params = {"compression": "group4", "tiffinfo": dict(tags or {})}
    if dpi is not None:
        params["dpi"] = (float(dpi[0]), float(dpi[1]))
    if icc is not None:
        params["icc_profile"] = icc
    if fh.tell() != 0:
        raise ValueError("write_group4: the file must be empty (offsets are from its start)")
    # coded in memory (a coded plate is usually a fraction of its bits; noise-like FM plates can be
    # larger), so that a failing write is ours to report: libtiff writing to the file itself prints
    # its own lines and returns a code
    buf = _io.BytesIO()
    im.save(buf, format="TIFF", **params)
    coded = buf.getbuffer()
    with tifffile.TiffFile(_io.BytesIO(coded)) as tf:
        tag = tf.pages[0].tags[262]
        if tag.value != 1 or tag.count != 1:  # pragma: no cover - a Pillow that writes otherwise
            raise ImageValueError(f"unexpected photometric {tag.value} written for a bilevel image")
        where = tag.valueoffset
    coded[where:where + 2] = b"\x00\x00"  # PhotometricInterpretation 0, WhiteIsZero (a SHORT 0 in either order)
    fh.write(coded)
    del coded


def _check_dpi(dpi):
    if dpi is None:
        return None
    vals = np.atleast_1d(np.asarray(dpi, dtype=object))
    try:
        vals = np.asarray(vals, dtype=np.float64)
    except (TypeError, ValueError):
        vals = None
    if vals is None or vals.shape not in ((1,), (2,)) or not np.all(np.isfinite(vals) & (vals > 0)):
        raise ImageValueError(f"dpi: expected a positive number or an (x, y) pair, got {dpi!r}")
    return (float(vals[0]), float(vals[-1]))


def _atomic_write(path: str, write) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)[:180]
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = os.path.join(directory, f".{base}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, flags, 0o666)  # the umask applies, as for any new file
            break
        except FileExistsError:
            continue
        except OSError as exc:
            raise ImageFileError(
                path, f"cannot create a file in {directory} ({exc.strerror or exc})"
            ) from None
    else:  # pragma: no cover - 100 random name collisions
        raise ImageFileError(path, "cannot find a free temporary file name")
    os.close(fd)  # reopened by name: tifffile needs a file object whose name is a path
    track(tmp)
    try:
        with open(tmp, "r+b") as fh:
            with _library_errors(path, "could not be written"):
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
        try:
            with COMMIT_LOCK:
                os.replace(tmp, path)
                untrack(tmp)
        except OSError as exc:
            raise ImageFileError(path, f"could not be written ({exc.strerror or exc})") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        untrack(tmp)
    with contextlib.suppress(OSError, AttributeError):  # make the rename durable (POSIX)
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def write_image(
    path,
    image,
    *,
    bit_depth: int | None = None,
    mode: str | None = None,
    format: str | None = None,
    dpi=None,
    icc_profile: bytes | None = None,
    quality: int = 95,
    lossless: bool = True,
    compression: str | None = None,
    compress_level: int | None = None,
    protect=(),
    overwrite: bool = True,
) -> str:
    """Write an image file atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; its extension chooses the format (:data:`WRITE_FORMATS`) unless ``format`` is
        given.
    image : array_like
        ``(H, W)`` grey, ``(H, W, 3)`` RGB, ``(H, W, 4)`` RGBA or, with ``mode="cmyk"``, CMYK ink
        coverage (1 = full ink). Floats in [0, 1]; uint8/uint16 are written as they are when
        ``bit_depth`` matches, otherwise scaled; bool (or exactly 0/1) for ``mode="1bit"``, where
        True/1 is white (paper) and False/0 black, as for any grey image.
    bit_depth : {1, 8, 16, 32}, optional
        Bits per sample. Default: 1 for bilevel, 16 for uint16 input where the format allows, else 8.
        32 writes float32 TIFF, unclipped.
    mode : {"grey", "rgb", "rgba", "cmyk", "1bit", "lab"}, optional
        Default from the channel count (and bool input means ``"1bit"`` for PNG, TIFF and BMP).
        ``"cmyk"``: separated TIFF (InkSet CMYK) or Adobe CMYK JPEG. ``"1bit"``: bilevel PNG, BMP or
        TIFF (MinIsWhite, CCITT Group 4 unless ``compression`` says otherwise). ``"lab"``: CIE L*, a*,
        b* values as a float TIFF (``bit_depth=32``, PhotometricInterpretation CIELab), read back by
        :func:`read_image` with ``layout == "lab"``.
    format : {"PNG", "TIFF", "JPEG", "BMP", "WEBP"}, optional
        Overrides the extension.
    dpi : float or (float, float), optional
        Resolution to record (PNG, TIFF, JPEG, BMP; WebP cannot store it).
    icc_profile : bytes, optional
        ICC profile to embed (PNG, TIFF, JPEG, WebP).
    quality : int
        JPEG quality, and WebP quality when ``lossless=False``; 1 to 100.
    lossless : bool
        WebP only: lossless (exact) by default.
    compression : {"deflate", "none", "group4"}, optional
        TIFF only. Default ``"deflate"`` for contone and ``"group4"`` for 1-bit images.
    compress_level : int, optional
        zlib-style level (1 fastest .. 9 smallest) for PNG and deflate TIFF; default 6. PNG deflate is
        ISA-L's when installed (:mod:`colorproc.deflate`, levels mapped onto its 1-3). A deflate TIFF
        is written in strips of about 256 KiB compressed side by side on all cores (any level).
    protect : path or iterable of paths
        Files that must not be overwritten (pass the input file): an output resolving to one of them
        (same real path, or the same file through a hard link) raises :class:`ImageFileError`.
        Other existing files are replaced atomically (a symbolic link at ``path`` is replaced by
        the new file, not written through).
    overwrite : bool
        If False, an existing output file raises :class:`ImageFileError`.

    Returns
    -------
    str
        The path written.

    Warns
    -----
    ClippingWarning
        When values outside [0, 1] were clipped while quantising; the message and ``count`` give the
        number of values.

    Raises
    ------
    ImageValueError
        NaN or infinite values, a layout, bit depth or option the format cannot store.
    ImageTypeError
        A non-numeric array.
    ImageFileError
        An unknown extension, a protected or existing (``overwrite=False``) output, a missing
        directory, or a failure while writing (the target is then left untouched).

    Examples
    --------
    >>> import os, tempfile, warnings
    >>> import numpy as np
    >>> rgb = np.array([[[0.0, 0.5, 1.2]]])  # 1.2 is out of range: clipped, with a warning
    >>> with tempfile.TemporaryDirectory() as d, warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     path = write_image(os.path.join(d, "out.tif"), rgb, bit_depth=16, dpi=300)
    ...     img = read_image(path)
    >>> caught[0].message.count, img.dpi, (img.pixels * 65535).round().tolist()
    (1, (300.0, 300.0), [[[0.0, 32768.0, 65535.0]]])
    """
    p = _path(path)
    if format is None:
        fmt = WRITE_FORMATS.get(_extension(p))
        if fmt is None:
            exts = ", ".join(sorted(WRITE_FORMATS))
            raise ImageFileError(p, f"unknown output extension; use one of {exts} or pass format=")
    else:
        fmt = _choice(format, tuple(_WRITE_SUPPORT), "format", {"TIF": "TIFF", "JPG": "JPEG"})
    dpi = _check_dpi(dpi)
    if icc_profile is not None:
        if not isinstance(icc_profile, (bytes, bytearray, memoryview)) or len(icc_profile) == 0:
            raise ImageValueError(f"icc_profile: expected non-empty bytes, got {type(icc_profile).__name__}")
        icc_profile = bytes(icc_profile)
    if isinstance(quality, bool) or not isinstance(quality, (int, np.integer)) or not 1 <= quality <= 100:
        raise ImageValueError(f"quality: expected an integer from 1 to 100, got {quality!r}")
    if dpi is not None and fmt == "WEBP":
        raise ImageValueError("dpi: WebP files cannot store a resolution; pass dpi=None")
    if icc_profile is not None and fmt == "BMP":
        raise ImageValueError("icc_profile: BMP files are written without ICC profiles; use PNG or TIFF")
    if compression is not None:
        if fmt != "TIFF":
            raise ImageValueError(f"compression: only TIFF output takes a compression, not {fmt}")
        aliases = {"ZLIB": "deflate", "G4": "group4"}
        compression = _choice(compression, _TIFF_COMPRESSIONS, "compression", aliases)
    if compress_level is None:
        level = 6
    elif isinstance(compress_level, bool) or not isinstance(compress_level, (int, np.integer)) \
            or not 1 <= compress_level <= 9:
        raise ImageValueError(f"compress_level: expected an integer from 1 to 9, got {compress_level!r}")
    else:
        level = int(compress_level)

    check_output(p, protect=protect, overwrite=overwrite)
    data, mode, bits = _prepare(image, mode, bit_depth, fmt, p)
    if fmt == "TIFF":
        if compression is None:
            compression = "group4" if mode == "1bit" else "deflate"
        elif compression == "group4" and mode != "1bit":
            raise ImageValueError("compression: 'group4' is for 1-bit images only")
    def encode(fh):
        _encode(fh, data, mode, bits, fmt, dpi, icc_profile, int(quality), bool(lossless), compression, level)

    _atomic_write(p, encode)
    return p
