"""The print job behind ``print-preview`` as stages: image -> CMYK separation -> screened plates ->
simulated print -> preview, plates and report.

The lower-level steps are functions scripts can call and compose::

    rgb = load("photo.jpg")                       # gamma-encoded sRGB float32 (H, W, 3)
    cmyk, ink = separate(rgb, gcr=0.8, ink_limit=3.0)  # printer-model separation (relative intent)
    curves = tone_curves(1200, 150)                     # measured per-plate tone response
    plates = screen(cmyk, dpi=1200, lpi=150, ppi=150, curves=curves)  # (H*8, W*8, 4) bool, True = ink
    sim = simulate(plates, dpi=1200, ppi=150)           # simulated print at 150 ppi

The job's stages take the checked options (:class:`halftone.press.options.PressOptions`) and what
the stages before them made; :func:`print_preview` composes them and writes the outputs::

    opts = PressOptions(dpi=1200, lpi=150, ppi=300)
    source = load_source("photo.jpg", opts)            # or a scene, rendered
    separated = separate_page(equalise(source.original, opts), opts)
    screened = screen_page(separated.cmyk, opts, tone_stage(opts), separated.primaries, folder, pool)

Notes
-----
- Separation (``separation="model"``, the default) inverts the printer model of
  :mod:`halftone.press.printer` (:mod:`halftone.press.separation`: Levenberg-Marquardt on CIELAB at
  the nodes of a 17^3 table over sRGB, tetrahedral interpolation, black generation
  ``K = gcr * K_max``, the ink limit on every pixel, minimum-Delta E clipping of unprintable
  colours), with the rendering intent ``"relative"`` (display white -> paper) or ``"absolute"``.
  The model is given the overlap of the plates' dots measured on the screens it prints with
  (:func:`halftone.press.overlap.overlap_model`), so that four-ink colours come out as separated (a
  flat in-gamut colour through the whole pipeline: within 0.3 CIEDE2000 of the original, against up
  to 1.5 with Demichel's random overlap). ``separation="naive"`` is colorproc's GCR model
  (:func:`colorproc.rgb_to_cmyk` on the encoded sRGB), which ignores the printer.
- Tone linearisation (:func:`halftone.press.tone.tone_curves`): each plate's screen is measured on a
  flat patch (its exact staircase response: every pixel's threshold, the smallest float32 coverage
  that inks it) and its monotone inverse is applied to the contone plate before screening, so a flat
  patch prints the printable level nearest the wanted coverage; every curve applied is in
  ``report.json`` (sampled at 257 levels: requested, measured, correction).
- :func:`screen` upsamples the contone to device resolution by nearest neighbour (each device pixel
  takes the contone pixel whose area contains its centre), which keeps every pixel's ink total.
- The preview is in absolute colorimetry: the paper is printed as its standard colour (L* 95,
  b* -2), not mapped to display white; it is the print as the eye sees it at the viewing distance
  (:mod:`halftone.press.viewing`), and ``report["color_error"]`` is S-CIELAB there: the image as
  separated and the simulated print, both filtered as the eye sees them (media-relative for the
  relative intent). ``report["color_error_per_pixel"]`` compares the original with the unfiltered
  simulation pixel by pixel, the halftone's texture at preview resolution included;
  ``report["color_error_contone"]`` is the separation alone (the model's contone colour of the
  separation vs the image).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import colorproc
from colorproc.checks import check_choice, warn_if_narrow
from colorproc.commands import PRINT_DEFAULTS
from colorproc.errors import ImageFileError, ImageTypeError, ImageValueError
from colorproc.io import DEFAULT_MAX_PIXELS, ImageData, PngStripWriter, read_image, write_image
from colorproc.memory import check_memory, release_free_memory, with_small_pages
from colorproc.outputs import staged_folder

from ..screens import DEFAULT_ANGLES, screen_cmyk
from .options import (MAX_BANDED_PIXELS, MAX_WHOLE_PIXELS, SCREENINGS, SEPARATIONS, PressOptions, device_factor,
                      screening_method)
from .overlap import overlap_model
from .plates import BilevelTiffWriter, StripTiffWriter, unpack_plates, write_packed_plate, write_plate
from .printer import Simulation, contone_xyz, simulate_print, yule_nielsen_means
from .report import GAMUT_DE, PLATE_NAMES, build_report, screening_info
from .screening import FM_PIECE_DEVICE_PIXELS, PageScreener, finish_means, view_blocks
from .source import BAND_ROWS, ArraySource, band_rows, open_source
from .separation import DEFAULT_GRID, INTENTS, ink_totals, media_relative_xyz, separate_model
from .tone import linearize, tone_curves
from .maps import MAP_FILES, BlockMeans, map_images, write_maps
from .report_page import REPORT_PAGE, write_report_page
from .viewing import PrintViewing, along_rows, memory_bytes as viewing_memory

__all__ = ["PLATE_NAMES", "SEPARATIONS", "SCREENINGS", "MAX_BANDED_PIXELS", "MAX_WHOLE_PIXELS", "OUTPUT_FILES",
           "PressOptions", "load", "separate", "screen", "screen_plates", "screening_method", "simulate",
           "print_preview", "screening_info", "device_shape", "upsample", "write_separation",
           "Steps", "Source", "Separated", "Screened", "load_source", "check_page", "equalise", "separate_page",
           "tone_stage", "screen_page", "loupe", "compare", "view_page", "write_outputs", "output_names"]

#: The colour-error statistics of the report are taken over a jittered subsample of about this many
#: pixels: one pixel at a seeded random place in each ``k x k`` block (:func:`_subsample`). A regular
#: grid (every k-th row and column) aliases with the halftone texture the preview shows: on an A4 photo
#: at 300 ppi every 3rd pixel moved the mean CIEDE2000 by -0.15 and the 95th percentile by -0.66; the
#: jittered 262,144 pixels came within 0.004 and 0.009 of the full image's.
COMPARE_PIXELS = 1 << 18

#: Plate compressions written strip by strip while the page is screened (the others are written
#: from the whole packed plate once it is screened).
STREAMED_COMPRESSIONS = ("deflate", "none", "packbits")

#: zlib-style level of the preview PNG (:func:`colorproc.deflate.compress`; the plates' and the
#: separation's: :data:`halftone.press.plates.DEFLATE_LEVEL`). With ISA-L the A4 preview at 300 ppi
#: (26 MB of RGB) compresses in about 0.1 s to 15 MB.
PNG_LEVEL = 1

OUTPUT_FILES = ("preview.png", "loupe.png", "plate-C.tif", "plate-M.tif", "plate-Y.tif", "plate-K.tif",
                "separation.tif", *MAP_FILES, REPORT_PAGE, "report.json")
#: Every file a run may write (with a profile, ``soft-proof.png`` too): a folder holding only these
#: is an earlier run's, swapped whole for the new set (:func:`colorproc.outputs.staged_folder`).
ALL_OUTPUT_FILES = OUTPUT_FILES + ("soft-proof.png",)


@functools.lru_cache(maxsize=1)
def srgb_icc() -> bytes:
    """An sRGB ICC profile (LittleCMS's built-in, through Pillow's ImageCms; 588 bytes) to embed in
    the sRGB outputs."""
    import struct

    from PIL import ImageCms

    data = bytearray(ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes())
    # a fixed creation date (header bytes 24-35), so that the same image gives the same file bytes
    data[24:36] = struct.pack(">6H", 2000, 1, 1, 0, 0, 0)
    if any(data[84:100]):  # a profile ID (an MD5 of the header and tags) would have to be redone
        data[84:100] = bytes(16)
    return bytes(data)


def _is_render_result(obj) -> bool:
    import sys

    r3d = sys.modules.get("render3d")  # a RenderResult exists only once render3d is imported
    return r3d is not None and isinstance(obj, r3d.RenderResult)


def load(image) -> np.ndarray:
    """An image file (any format :func:`colorproc.read_image` reads; or the
    :class:`colorproc.io.ImageData` it returned) or array as encoded sRGB.

    Grey images are repeated into three channels, alpha is composited over white, camera RAW (linear)
    is encoded, CMYK files are converted with :func:`colorproc.cmyk_to_rgb`, a float CIELab TIFF
    with :func:`colorproc.convert`, a
    :class:`render3d.RenderResult` is exposed automatically and encoded
    (:func:`halftone.press.scene_input.encode_render`). Returns float32
    ``(H, W, 3)`` in [0, 1].
    """
    if isinstance(image, (str, os.PathLike, ImageData)):
        data = image if isinstance(image, ImageData) else read_image(image)
        arr, enc = data.pixels, data.encoding
        if enc == "linear":
            arr = colorproc.linear_to_srgb(np.clip(arr, 0.0, 1.0))
        elif enc == "coverage":
            arr = colorproc.cmyk_to_rgb(arr)
        elif enc == "cielab":
            arr = colorproc.convert(arr, "lab", "rgb")
    elif _is_render_result(image):
        from .scene_input import encode_render

        arr = encode_render(image)[0]
    else:
        try:
            arr = np.asarray(image)
        except (TypeError, ValueError):
            arr = np.asarray(None, dtype=object)
        if arr.dtype.kind not in "uifb":
            raise ImageTypeError(f"image: expected an image file's path, a numeric array, a render3d Scene or "
                                 f"RenderResult, got {type(image).__name__}")
        if arr.dtype.kind in "ui":
            if arr.dtype.itemsize > 2 and arr.size:
                warn_if_narrow(arr, "image")
            arr = arr.astype(np.float32) / np.float32(np.iinfo(arr.dtype).max)
    arr = np.asarray(arr, dtype=np.float32)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ImageValueError(f"image: expected (H, W), (H, W, 3) or (H, W, 4), got shape {arr.shape}")
    if arr.shape[2] == 4:  # straight RGBA over white paper
        a = arr[..., 3:]
        arr = arr[..., :3] * a + (1.0 - a)
    name = (image.path if isinstance(image, ImageData) else os.fspath(image)
            if isinstance(image, (str, os.PathLike)) else "image")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ImageValueError(f"{name}: empty image of shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ImageValueError(f"{name}: contains NaN or infinite values")
    return np.clip(arr, 0.0, 1.0)

def separate(rgb, gcr: float = 0.8, ink_limit: float | None = 3.0, *, method: str = "model",
             intent: str = "relative", yn_n: float = 1.7, grid: int = DEFAULT_GRID, overlap=None):
    """CMYK separation of encoded sRGB ``rgb`` (H, W, 3).

    ``method="model"``: through the printer model (:func:`halftone.press.separation.separate_model`, with
    ``intent``, ``yn_n``, a ``grid``^3 table and the screens' ``overlap``,
    :func:`halftone.press.overlap.overlap_model`; None: Demichel); ``method="naive"``: colorproc's GCR
    model (:func:`colorproc.rgb_to_cmyk`; ``intent``, ``yn_n``, ``grid`` and ``overlap`` unused).

    Returns ``(cmyk, report)``: float32 ``(H, W, 4)`` coverages in [0, 1] and a dict with at least
    ``method``, ``ink_limit``, ``pixels``, ``pixels_over_limit`` (naive: pixels whose separation
    exceeded the limit before limiting; model: pixels whose total ink is at the limit, i.e. that the
    limit shaped) and ``max_total_after``.
    """
    method = check_choice(method, SEPARATIONS, "separation")
    if method == "model":
        cmyk, rep = separate_model(rgb, gcr, ink_limit, yn_n, intent, grid, overlap)
        return cmyk, {**rep, "method": "model", "pixels_over_limit": rep["pixels_at_limit"],
                      "max_total_after": rep["max_total"]}
    check_choice(intent, INTENTS, "intent")
    cmyk, ink = colorproc.rgb_to_cmyk(np.asarray(rgb, dtype=np.float32), gcr=gcr, ink_limit=ink_limit,
                                      return_report=True)
    return np.clip(cmyk, 0.0, 1.0), {
        "method": "naive", "ink_limit": ink.ink_limit, "pixels": ink.pixels,
        "pixels_over_limit": ink.pixels_over_limit, "pixels_more_black": ink.pixels_more_black,
        "pixels_reduced": ink.pixels_reduced, "max_total_before": ink.max_total_before,
        "max_total_after": ink.max_total_after}

def device_shape(shape, dpi, ppi) -> tuple[int, int]:
    """``(height, width)`` in device pixels of an image of ``shape`` (its first two axes) at ``ppi``
    printed at ``dpi``: what :func:`upsample` makes of it."""
    f = device_factor(dpi, ppi)
    H, W = int(shape[0]), int(shape[1])
    return max(1, int(round(H * f))), max(1, int(round(W * f)))

def upsample(cmyk, dpi, ppi) -> np.ndarray:
    """Nearest-neighbour upsampling of a contone image at ``ppi`` to device resolution ``dpi``."""
    f = device_factor(dpi, ppi)
    arr = np.asarray(cmyk)
    H, W = arr.shape[:2]
    Hd, Wd = device_shape(arr.shape, dpi, ppi)
    if float(f).is_integer():
        k = int(f)
        return np.repeat(np.repeat(arr, k, axis=0), k, axis=1)
    rows = np.minimum(((np.arange(Hd) + 0.5) / f).astype(np.intp), H - 1)
    cols = np.minimum(((np.arange(Wd) + 0.5) / f).astype(np.intp), W - 1)
    return arr[rows][:, cols]


def screen(cmyk, dpi=PRINT_DEFAULTS["dpi"], lpi=PRINT_DEFAULTS["lpi"], angles=DEFAULT_ANGLES, spot="round", *, ppi=None, curves=None) -> np.ndarray:
    """Screen a contone CMYK image with AM screens at the device resolution.

    ``cmyk`` is at ``ppi`` (None: already at device resolution); ``curves`` (four
    :class:`halftone.press.tone.ToneCurve`, e.g. from :func:`halftone.press.tone.tone_curves` for
    the same dpi, lpi, angles and spot) linearise the plates first; the result is upsampled by nearest
    neighbour, then :func:`halftone.screen_cmyk` gives ``(H', W', 4)`` bool plates, True = ink (its
    ``ink=True`` bits, as plate files store them).
    """
    arr = np.asarray(cmyk, dtype=np.float32)
    if curves is not None:
        if len(curves) != 4:
            raise ValueError(f"curves: expected 4 tone curves (C, M, Y, K), got {len(curves)}")
        if arr.ndim != 3 or arr.shape[2] != 4:
            raise ValueError(f"screen: cmyk must be (H, W, 4) (C, M, Y, K), got shape {arr.shape}")
        if not (float(arr.min(initial=0)) >= 0.0 and float(arr.max(initial=0)) <= 1.0):
            raise ValueError("screen: cmyk coverages must be finite and in [0, 1]")
        arr = linearize(arr, curves).astype(np.float32)
    dev = arr if ppi is None else upsample(arr, dpi, ppi)
    return screen_cmyk(dev, dpi, lpi, angles, spot, ink=True)

def screen_plates(device_cmyk, screening: str) -> np.ndarray:
    """Plates (H, W, 4) bool (True = ink) of device-resolution coverages by FM screening (``fm``,
    ``fm-ed``) or a :func:`halftone.dither` method applied to each plate's light (1 - coverage)."""
    from .. import dither
    from ..fm import screen_cmyk_fm

    key = screening_method(screening)
    arr = np.asarray(device_cmyk, dtype=np.float32)
    if key == "fm":
        return screen_cmyk_fm(arr, "blue-noise", ink=True)
    if key == "fm-ed":
        return screen_cmyk_fm(arr, "error-diffusion", ink=True)
    if key == "am":
        raise ValueError("screen_plates: AM screens need their geometry; use screen()")
    out = np.empty(arr.shape, dtype=np.bool_)
    for k in range(4):
        np.logical_not(dither(1.0 - arr[..., k], key), out=out[..., k])  # True = white: ink where False
    return out

def simulate(plates, dpi=PRINT_DEFAULTS["dpi"], ppi=None, yn_n: float = 1.7, *, primaries=None):
    """The simulated print of ``plates`` seen at ``ppi`` (see :func:`halftone.press.printer.simulate_print`;
    ``primaries``: the printer's, e.g. :func:`halftone.press.icc.profile_primaries`)."""
    return simulate_print(plates, dpi, yn_n=yn_n, view_ppi=ppi, primaries=primaries)


def _lab(rgb=None, xyz=None):
    """sRGB's Lab (D65) of encoded sRGB or of XYZ, float64."""
    if rgb is not None:
        return colorproc.rgb_to_lab(np.asarray(rgb, np.float64))
    return colorproc.xyz_to_lab(np.asarray(xyz, np.float64))

def write_separation(path, cmyk, ppi: float, rows: int = 64, ink_limit: float | None = None) -> str:
    """Write a CMYK separation (H, W, 4) coverages in [0, 1] as a 16-bit CMYK TIFF (Separated, InkSet
    CMYK, deflate) at ``ppi``: quantised and compressed in bands of ``rows`` rows
    (:class:`halftone.press.plates.StripTiffWriter`), so no 16-bit copy of the page is made.

    ``ink_limit`` (total ink, 3.0 = 300 %): the stored codes of every pixel sum to at most
    ``floor(ink_limit * 65535)``, which rounding each channel on its own can exceed by a few codes
    (a preflight with no tolerance would flag 300.002 %); the excess is taken off the pixel's largest
    channel."""
    arr = np.asarray(cmyk)
    if arr.ndim != 3 or arr.shape[2] != 4 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"write_separation: expected (H, W, 4) coverages, got shape {arr.shape}")
    H, W = arr.shape[:2]
    with StripTiffWriter(path, W, H, ppi, samples=4, bits=16, photometric=5, rows_per_strip=rows) as w:
        for a in range(0, H, rows):
            w.write_rows(separation_codes(arr[a:a + rows], ink_limit))
    return str(path)


def separation_codes(cmyk, ink_limit: float | None = None) -> np.ndarray:
    """The 16-bit codes of CMYK coverages (..., 4) as :func:`write_separation` stores them: rounded,
    and with ``ink_limit`` no pixel's codes summing above ``floor(ink_limit * 65535)``."""
    q = np.clip(cmyk, 0.0, 1.0) * np.float32(65535.0)
    np.rint(q, out=q)
    codes = q.astype(np.uint16)
    if ink_limit is not None and ink_limit < 4.0:
        _cap_total(codes, int(np.floor(float(ink_limit) * 65535.0 + 1e-6)))
    return codes


def _cap_total(codes: np.ndarray, cap: int) -> None:
    """Lower, in place, the largest channel of each (..., 4) uint16 pixel whose codes sum above ``cap``."""
    over = codes.sum(axis=-1, dtype=np.int64) - cap
    hit = over > 0
    if not hit.any():
        return
    px = codes[hit].astype(np.int64)
    ov = over[hit]
    rows = np.arange(px.shape[0])
    for _ in range(4):  # each pass empties the largest channel's share of the excess
        j = px.argmax(axis=-1)
        take = np.minimum(ov, px[rows, j])
        px[rows, j] -= take
        ov -= take
        if not ov.any():
            break
    codes[hit] = px.astype(np.uint16)


def _subsample(shape, limit: int = COMPARE_PIXELS, seed: int = 0):
    """``(index, k)``: a fancy index picking one seeded random pixel in each ``k x k`` block of an
    image of ``shape`` (H, W), ``k`` the smallest block giving at most about ``limit`` pixels."""
    H, W = int(shape[0]), int(shape[1])
    k = max(1, int(np.ceil(np.sqrt(H * W / float(limit)))))
    if k == 1:
        return (slice(None), slice(None)), 1
    nby, nbx = max(1, H // k), max(1, W // k)
    rng = np.random.default_rng(seed)
    ys = np.minimum((np.arange(nby) * k)[:, None] + rng.integers(0, k, (nby, nbx)), H - 1)
    xs = np.minimum((np.arange(nbx) * k)[None, :] + rng.integers(0, k, (nby, nbx)), W - 1)
    return (ys, xs), k


def _check_outdir(outdir: Path) -> Path:
    if outdir.exists() and not outdir.is_dir():
        raise ImageFileError(str(outdir), "output directory exists and is not a directory")
    parent = outdir.parent
    if not parent.is_dir():
        raise ImageFileError(str(outdir), f"parent directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (outdir.is_dir() and not os.access(outdir, os.W_OK | os.X_OK)):
        raise ImageFileError(str(outdir), "output directory is not writable")
    return outdir


# ---------------------------------------------------------------------------------------------------
# The job as stages: each takes the checked options and what the stages before it made
# ---------------------------------------------------------------------------------------------------

class Steps:
    """Times a job's steps (``times``, seconds by step) and tells ``progress(name)`` each one as it
    starts."""

    def __init__(self, progress=None):
        self.times: dict = {}
        self._say = progress or (lambda name: None)
        self._t0 = time.perf_counter()

    @contextlib.contextmanager
    def step(self, name: str, key: str | None = None, *, announce: bool = True):
        if announce:
            self._say(name)
        t = time.perf_counter()
        yield
        key = key or name
        self.times[key] = self.times.get(key, 0.0) + time.perf_counter() - t  # bands add up

    def total(self) -> float:
        self.times["total"] = time.perf_counter() - self._t0
        return self.times["total"]


def planned_steps(image, opts: PressOptions) -> tuple[str, ...]:
    """The steps :func:`print_preview` announces to its ``progress`` callback for ``image`` with
    ``opts``, in order (a progress bar's total and labels)."""
    from .scene_input import is_scene_input

    first = "render" if is_scene_input(image) else "load"
    eq = ("equalize",) if opts.equalize is not None else ()
    tone = ("tone curves",) if opts.linearize_tone and opts.am else ()  # as tone_stage
    if opts.banded:
        return (first,) + tone + eq + ("separate", "separate + screen + simulate, in bands", "write")
    return (first,) + eq + ("separate",) + tone + ("screen", "simulate", "compare", "write")


@dataclass
class Source:
    """The loaded input: ``page`` the :class:`halftone.press.source.PageSource` to read in bands,
    ``original`` the encoded sRGB float32 (H, W, 3) when it is held whole (None when the page is
    decoded band by band), the ``render`` report of a scene (None for an image), and the files it
    came from (never to be overwritten)."""

    original: np.ndarray | None
    page: object
    scene: bool
    render_result: bool
    render: dict | None
    protect: list

    @property
    def shape(self) -> tuple:
        return self.page.shape


def load_source(image, opts: PressOptions, steps: Steps | None = None, *, stream: bool = False) -> Source:
    """Load stage: an image file, array or :class:`render3d.RenderResult` (:func:`load`), or a scene
    rendered at ``opts.ppi`` (:func:`halftone.press.scene_input.render_scene`). ``stream``: a file
    that libvips can decode band by band is not decoded here
    (:func:`halftone.press.source.open_source`; :attr:`Source.original` is then None)."""
    from .scene_input import is_scene_input, render_scene

    steps = steps or Steps()
    scene = is_scene_input(image)
    path = isinstance(image, (str, os.PathLike))
    protect = [image] if path and (not scene or os.path.exists(image)) else []
    if scene:
        with steps.step("render"):
            original, info = render_scene(image, ppi=opts.ppi, print_width_mm=opts.print_width_mm,
                                          method=opts.render_method, allow_paths=opts.allow_paths,
                                          max_memory=opts.memory_limit(), **_render_targets(opts))
        protect = protect + info["files"]  # every file the scene read is an input too
        return Source(original, ArraySource(original, "<scene>"), True, False, info, protect)
    def check(shape):  # a page decoded whole: its job's memory checked from the file's header first
        check_page(shape, opts)

    with steps.step("load"):
        page = open_source(image, load, DEFAULT_MAX_PIXELS, before_whole=check, stream=stream)
    original = page.array if isinstance(page, ArraySource) else None
    return Source(original, page, False, _is_render_result(image), None, protect)


#: Bytes a job holds per pixel of a band (decoded, equalised and separated rows, the simulation,
#: the plates' packed rows), besides ``4 f**2`` per pixel for the device rows (``f = dpi / ppi``);
#: calibrated on the pipeline benchmark (peaks of 278, 310 and 365 MiB for pages 2480, 4961 and
#: 9933 pixels wide at f = 4, the interpreter and its libraries about 230 MiB of each).
BAND_BYTES_PER_PIXEL = 130
#: ... and, for FM screens, per device pixel of the piece of a band screened at a time
#: (:data:`halftone.press.screening.FM_PIECE_DEVICE_PIXELS`: the upsampled coverages, the plates, a
#: plate's light and halftone on each thread): calibrated on a 2500 x 2500 page at f = 4, whose FM
#: pieces of 2.56 M device pixels peaked 95 (blue noise) and 152 MiB (error diffusion) above AM's.
FM_BAND_BYTES_PER_DEVICE_PIXEL = 64
#: ... and, held whole, per input pixel (the page, its equalisation, separation, simulation and the
#: comparison's copies) and per device pixel (the upsampled coverages and the plates).
WHOLE_BYTES_PER_PIXEL = 100
WHOLE_BYTES_PER_DEVICE_PIXEL = 30


def estimate_memory(shape, opts: PressOptions, *, held: bool) -> int:
    """The bytes a job on a page of ``shape`` (input pixels) holds at its peak, beyond the interpreter
    and its libraries: for a banded job the bands (and, when the input is ``held`` whole, the page;
    with Group 4 plates, the packed plates); for a step-by-step job the page's arrays at input and at
    device resolution (with the fine simulation the viewing stage filters); and the viewing stage's
    rows (:func:`halftone.press.viewing.memory_bytes`)."""
    H, W = int(shape[0]), int(shape[1])
    f2 = opts.factor ** 2
    fixed = COMPARE_PIXELS * 96 + 4 * opts.loupe_size ** 2 * (4 + 3 * opts.loupe_zoom ** 2)
    blocks = view_blocks(int(opts.factor)) if float(opts.factor).is_integer() else 2 if opts.factor >= 2 else 1
    rows = band_rows(W) if opts.banded else BAND_ROWS
    fixed += viewing_memory(W, opts, blocks, rows)
    if opts.banded:
        band = W * rows * (BAND_BYTES_PER_PIXEL + 4 * f2)
        if not opts.am:  # a piece of the band at a time, at least one contone row
            band += FM_BAND_BYTES_PER_DEVICE_PIXEL * min(W * rows * f2, max(FM_PIECE_DEVICE_PIXELS, W * f2))
        # Group 4 plates are coded from the whole packed plate: the four of them kept, and a plate's
        # inverted copy while it is coded
        whole_plates = 0 if opts.plate_compression in STREAMED_COMPRESSIONS else H * W * f2 * 5 / 8
        return int(fixed + band + whole_plates + (H * W * 27 if held else 0))
    return int(fixed + H * W * (WHOLE_BYTES_PER_PIXEL + 12 * blocks * blocks)
               + H * W * f2 * WHOLE_BYTES_PER_DEVICE_PIXEL)


def check_page(shape, opts: PressOptions, *, held: bool = True) -> tuple[int, int]:
    """The plates' ``(height, width)`` in device pixels for an input of ``shape`` at ``opts.ppi``;
    a ``ValueError`` naming the sizes when a plate would exceed :meth:`PressOptions.device_limit`,
    and a :class:`colorproc.memory.MemoryLimitError` with the estimate when the job would take more
    than :meth:`PressOptions.memory_limit` (:func:`estimate_memory`; ``held``: the input is held
    whole). Checked before any separation or screening."""
    Hd, Wd = device_shape(shape, opts.dpi, opts.ppi)
    limit = opts.device_limit()
    if Hd * Wd > limit:
        why = "" if opts.max_device_pixels is not None else (
            " (screened in bands)" if opts.banded else " (held whole: a named method or a fractional dpi / ppi)")
        raise ValueError(f"{Wd} x {Hd} device pixels per plate ({shape[1]} x {shape[0]} pixels "
                         f"at {opts.ppi:g} ppi, printed at {opts.dpi:g} dpi) is more than the limit of "
                         f"{limit:,}{why}; lower the dpi, raise the ppi, or pass a larger max_device_pixels")
    advice = ("lower the dpi or raise the ppi" if opts.banded else
              "AM and FM screening with a whole number of device pixels per input pixel run in bands; "
              "or lower the dpi")
    check_memory(estimate_memory(shape, opts, held=held), opts.memory_limit(),
                 f"a {shape[1]} x {shape[0]} page at {opts.ppi:g} ppi printed at {opts.dpi:g} dpi"
                 f" ({'in bands' if opts.banded else 'held whole'})", advice)
    return Hd, Wd


def equalise(rgb, opts: PressOptions, steps: Steps | None = None) -> np.ndarray:
    """Equalise stage: luminance equalisation in ``opts.equalize`` (:func:`colorproc.equalize`), or
    ``rgb`` itself when none is asked for."""
    if opts.equalize is None:
        return rgb
    with (steps or Steps()).step("equalize"):
        return colorproc.equalize(rgb, opts.equalize).astype(np.float32)


@dataclass
class Separated:
    """The separation stage's product: ``cmyk`` coverages (H, W, 4) float32, its ``report``, the ink
    ``overlap`` model it inverted, the printer's ``primaries`` (None: the standard ones) and
    ``ink_stats`` (mean coverage per plate, max and mean total ink)."""

    cmyk: np.ndarray
    report: dict
    overlap: object
    primaries: np.ndarray | None
    ink_stats: tuple


def _printer(opts: PressOptions):
    """``(ink overlap, primaries)`` of the job's printer: the overlap of the dots of the screens that
    will print (:func:`halftone.press.overlap.overlap_model`) and the ICC profile's Neugebauer
    primaries (None: the standard ones)."""
    ink_overlap = overlap_model(opts.overlap, opts.screening, opts.dpi, opts.lpi, opts.angles, opts.spot)
    if opts.icc_profile is None:
        return ink_overlap, None
    from . import icc

    return ink_overlap, icc.profile_primaries(opts.icc_profile)


def _separate_rgb(rgb, opts: PressOptions, ink_overlap):
    """``(cmyk, report)`` of encoded sRGB through the ICC profile when there is one, else the printer
    model inverting ``ink_overlap``, or the naive GCR model."""
    if opts.icc_profile is not None:
        from . import icc

        return icc.separate_icc(rgb, opts.icc_profile, intent=opts.intent, ink_limit=opts.ink_limit,
                                black_point_compensation=opts.black_point_compensation)
    return separate(rgb, gcr=opts.gcr, ink_limit=opts.ink_limit, method=opts.separation, intent=opts.intent,
                    yn_n=opts.yn_n, overlap=ink_overlap)


def separate_page(rgb, opts: PressOptions, steps: Steps | None = None) -> Separated:
    """Separate stage: through the ICC profile when there is one, else the printer model (with the
    ink overlap of the screens that will print, :func:`halftone.press.overlap.overlap_model`) or
    the naive GCR model."""
    with (steps or Steps()).step("separate"):
        ink_overlap, primaries = _printer(opts)
        cmyk, ink = _separate_rgb(rgb, opts, ink_overlap)
    st = ink_totals(cmyk)
    return Separated(cmyk, ink, ink_overlap, primaries, (st["mean"], st["max_total"], st["mean_total"]))


def tone_stage(opts: PressOptions, steps: Steps | None = None):
    """The AM plates' tone curves (:func:`halftone.press.tone.tone_curves`), or None (FM, named
    methods, or ``linearize_tone`` off)."""
    if not (opts.linearize_tone and opts.am):
        return None
    with (steps or Steps()).step("tone curves", "tone_curves"):
        return tone_curves(opts.dpi, opts.lpi, opts.angles, opts.spot)


@dataclass
class Screened:
    """The screen and simulate stage's product: the simulated print ``sim`` at ``ppi``
    (:class:`halftone.press.printer.Simulation`; None when it went to the preview band by band),
    the inked ``area`` per plate, the plates' ``device`` size, the loupe's ``crop`` (s, s, 4) bool and
    where it lies, ``plates`` (H', W', 4) bool when they were held whole (None when they went to the
    plate files band by band) and the preview's ``preview_shape``; ``fine``, the fine simulation the
    viewing stage filters (:attr:`halftone.press.screening.PageScreener.fine` of the whole page,
    ``blocks`` a side per pixel) when the banded pass kept it."""

    sim: object
    area: dict
    device: tuple
    crop: np.ndarray
    loupe_origin: tuple
    loupe_crop: int
    plates: np.ndarray | None
    preview_shape: tuple
    fine: np.ndarray | None = None
    blocks: int = 1


class _PlateFiles:
    """The four plate files of a banded pass: :attr:`sinks` take the packed rows band by band. Deflate,
    PackBits and uncompressed plates are written strip by strip as the rows come (compressed on
    ``pool``); Group 4 plates are kept packed and coded whole by :meth:`close`. ``writers`` collects
    the open writers (to abort on failure)."""

    def __init__(self, folder: Path, width: int, height: int, opts: PressOptions, pool, writers: list):
        self._folder, self._width, self._opts, self._pool = folder, width, opts, pool
        if opts.plate_compression in STREAMED_COMPRESSIONS:
            self._bands = None
            plates = [BilevelTiffWriter(folder / f"plate-{n}.tif", width, height, opts.dpi,
                                        compression=opts.plate_compression, pool=pool, ink=n) for n in PLATE_NAMES]
            writers.extend(plates)
            self.sinks = [w.write_rows for w in plates]
        else:
            self._bands = [[] for _ in PLATE_NAMES]
            self.sinks = [lambda rows, b=b: b.append(rows.copy()) for b in self._bands]  # the pass reuses its rows

    def close(self) -> None:
        """Write the plates kept whole (the streamed ones are closed with the other writers)."""
        if self._bands is None:
            return
        opts = self._opts
        jobs = [self._pool.submit(write_packed_plate, self._folder / f"plate-{n}.tif", np.concatenate(self._bands[i]),
                                  self._width, opts.dpi, opts.plate_compression, n) for i, n in enumerate(PLATE_NAMES)]
        self._bands = self.sinks = None
        for job in jobs:
            job.result()


def _loupe_window(Hd, Wd, size):
    s = min(int(size), Hd, Wd)
    return s, (Hd - s) // 2, (Wd - s) // 2


def screen_page(cmyk, opts: PressOptions, curves, primaries, folder: Path, pool, steps: Steps | None = None,
                writers: list | None = None) -> Screened:
    """Screen and simulate stage. Banded (:attr:`PressOptions.banded`): tone correction, the four
    screens and the simulation in one pass over bands of rows (a
    :class:`halftone.press.screening.PageScreener` fed about 256 device rows at a time, its fine
    simulation kept for :func:`view_page`), each band's plate rows compressed on
    ``pool`` and written into ``folder`` as they come (deflate, none, PackBits; Group 4 once a plate
    is done), so no plate is held whole; ``writers`` collects the open plate writers (to abort on
    failure). Otherwise step by step (:func:`screen` or :func:`screen_plates`, then
    :func:`simulate`); the plates are then written by :func:`write_outputs`."""
    steps = steps or Steps()
    writers = [] if writers is None else writers
    dpi = opts.dpi
    if opts.banded:
        with steps.step("screen + simulate", "screen_simulate"):
            f = int(opts.factor)
            Hd, Wd = cmyk.shape[0] * f, cmyk.shape[1] * f
            s, y0, x0 = _loupe_window(Hd, Wd, opts.loupe_size)
            plates = _PlateFiles(folder, Wd, Hd, opts, pool, writers)
            H, W = cmyk.shape[:2]
            page = PageScreener(W, H, dpi, opts.ppi, opts.lpi, opts.angles, opts.spot, yn_n=opts.yn_n,
                                curves=curves, sinks=plates.sinks, keep_rows=(y0, y0 + s), primaries=primaries,
                                who="screen_page", screening=opts.screening)
            b = page.blocks
            srgb, xyz = np.empty((H, W, 3), np.float32), np.empty((H, W, 3), np.float32)
            fine = np.empty((H * b, W, 3), np.float32)
            rows = max(1, 256 // f)  # about 256 device rows a band
            for a in range(0, H, rows):
                srgb[a:a + rows], xyz[a:a + rows] = page.push(cmyk[a:a + rows])
                fine[a * b:(a + rows) * b] = page.fine
            for w in writers:
                w.close()
            plates.close()
        area = {n: float(page.ink[i]) / float(Hd * Wd) for i, n in enumerate(PLATE_NAMES)}
        crop = unpack_plates(page.kept, Wd, slice(None), slice(x0, x0 + s))
        sim = Simulation(None, srgb, xyz)
        return Screened(sim, area, (Hd, Wd), crop, (y0, x0), s, None, (H, W), fine, b)
    with steps.step("screen"):
        if opts.am:
            plates = screen(cmyk, dpi, opts.lpi, opts.angles, opts.spot, ppi=opts.ppi, curves=curves)
        else:
            plates = screen_plates(upsample(cmyk, dpi, opts.ppi), opts.screening)
    with steps.step("simulate"):
        sim = simulate(plates, dpi, opts.ppi, opts.yn_n, primaries=primaries)
    Hd, Wd = plates.shape[:2]
    area = {n: float(plates[..., i].mean()) for i, n in enumerate(PLATE_NAMES)}
    s, y0, x0 = _loupe_window(Hd, Wd, opts.loupe_size)
    return Screened(sim, area, (Hd, Wd), plates[y0:y0 + s, x0:x0 + s], (y0, x0), s, plates, sim.srgb.shape[:2])


def loupe(screened: Screened, opts: PressOptions, primaries=None) -> np.ndarray:
    """The loupe: the crop's simulated print at device resolution, magnified ``opts.loupe_zoom``
    times by nearest neighbour (encoded sRGB float32)."""
    img = simulate_print(screened.crop, opts.dpi, yn_n=opts.yn_n, primaries=primaries).srgb
    z = int(opts.loupe_zoom)
    return np.repeat(np.repeat(img, z, axis=0), z, axis=1)


def compare(original, rgb, screened: Screened, separated: Separated, opts: PressOptions, proof=None,
            steps: Steps | None = None, viewing: PrintViewing | None = None) -> dict:
    """Compare stage: CIEDE2000 (:func:`colorproc.delta_e_2000`, in sRGB's Lab, D65) on a jittered
    subsample of about :data:`COMPARE_PIXELS` pixels (one per ``k x k`` block): the original against
    the unfiltered simulated print pixel by pixel (``preview``), the separated image against the
    model's contone colour of the separation (``contone``), and against the soft ``proof`` when there
    is one (``soft_proof``); ``k``; and the S-CIELAB differences (``scielab``) and viewing conditions
    (``viewing``) of ``viewing`` (made by :func:`view_page` when not given)."""
    with (steps or Steps()).step("compare"):
        sim = screened.sim
        preview = sim.srgb
        if preview.shape[:2] != original.shape[:2]:  # non-integer dpi/ppi rounding: compare at the smaller
            h, w = min(preview.shape[0], original.shape[0]), min(preview.shape[1], original.shape[1])
            preview_cmp, original_cmp = preview[:h, :w], original[:h, :w]
        else:
            preview_cmp, original_cmp = preview, original
        h, w = preview_cmp.shape[:2]
        sub, k = _subsample((h, w))
        de2000 = colorproc.delta_e_2000
        lab_original = _lab(rgb=original_cmp[sub])  # each image's Lab made once
        paper = None if separated.primaries is None else separated.primaries[0]
        errors = {"k": k, "preview": de2000(lab_original, _lab(rgb=preview_cmp[sub]))}
        # the separation alone (the model's contone colour, no screening): separation + gamut error
        xyz_contone = contone_xyz(separated.cmyk[sub], opts.yn_n, separated.primaries, overlap=separated.overlap)
        relative = opts.separation_method in ("model", "icc") and opts.intent == "relative"
        lab_separated = lab_original if rgb is original and original_cmp is original else _lab(rgb=rgb[sub])
        errors["contone"] = de2000(lab_separated, _lab(xyz=media_relative_xyz(xyz_contone, paper) if relative
                                                       else xyz_contone))
        # LittleCMS's own prediction of the separation (absolute, as the preview)
        errors["soft_proof"] = None if proof is None else de2000(lab_original, _lab(rgb=proof[:h, :w][sub]))
        if viewing is None:
            viewing = view_page(rgb, screened, opts, separated.primaries)[1]
        errors["scielab"], errors["viewing"] = viewing.errors(), viewing.describe()
        blocks = BlockMeans(h, w, k, 8)
        for a in range(0, h, BAND_ROWS):
            blocks.add(_block_channels(original_cmp[a:a + BAND_ROWS], separated.cmyk[a:a + BAND_ROWS, :w],
                                       opts.ink_limit))
        errors["blocks"] = blocks.means
    return errors


def view_page(rgb, screened: Screened, opts: PressOptions, primaries=None):
    """The print seen at the viewing distance, for a page held whole: ``(preview, viewing)``, the
    preview (:class:`halftone.press.viewing.PrintViewing`, encoded sRGB float32 of the simulation's
    shape) and the viewing whose :meth:`~halftone.press.viewing.PrintViewing.errors` give the
    S-CIELAB differences of ``rgb`` (the image as separated) and the print of ``screened.plates``
    (its fine simulation: the screening pass's, or :func:`halftone.press.printer.yule_nielsen_means` of
    blocks of about half a pixel a side, :func:`halftone.press.screening.view_blocks`, filtered along
    the rows by :func:`halftone.press.viewing.along_rows`)."""
    H, W = screened.sim.xyz.shape[:2]
    if screened.fine is not None:
        fine, s = screened.fine, screened.blocks
    else:
        f = opts.factor
        s = view_blocks(int(f)) if float(f).is_integer() else 2 if f >= 2 else 1
        fine = along_rows(yule_nielsen_means(screened.plates, (H * s, W * s), opts.yn_n, primaries), s)
    ref = np.asarray(rgb)[:H, :W]
    if ref.shape[:2] != (H, W):  # a fractional dpi / ppi rounds the print a pixel larger
        ref = np.pad(ref, ((0, H - ref.shape[0]), (0, W - ref.shape[1]), (0, 0)), mode="edge")
    viewing = PrintViewing(H, W, opts, None if primaries is None else primaries[0], _subsample, s)
    preview = np.empty((H, W, 3), np.float32)
    for a in range(0, H, BAND_ROWS):
        row, seen = viewing.push(ref[a:a + BAND_ROWS], fine[a * s:(a + BAND_ROWS) * s])
        preview[row:row + seen.shape[0]] = seen
    return preview, viewing


# ---------------------------------------------------------------------------------------------------
# The banded job: every stage over bands of rows, memory flat in the page
# ---------------------------------------------------------------------------------------------------

#: Separation-report fields that add up over bands (the others are the same in every band, or, for
#: the lookup table's build time and source, what the first band found).
_SUMMED = ("pixels", "pixels_at_limit", "pixels_out_of_gamut", "pixels_over_limit", "pixels_more_black",
           "pixels_reduced", "interpolation_s")
_MAXED = ("max_total", "max_total_before", "max_total_after")


def merge_separation_reports(total: dict | None, band: dict) -> dict:
    """The separation report of a page from its bands' (:func:`separate` reports): counts and times
    summed, maxima taken, the rest kept from the first band."""
    if total is None:
        return dict(band)
    for key, value in band.items():
        if key in _SUMMED:
            total[key] = total[key] + value
        elif key in _MAXED:
            total[key] = max(total[key], value)
    return total


class BandComparison:
    """The compare stage over bands: the same jittered subsample (:func:`_subsample`) and the same
    differences as :func:`compare`, each pixel's taken when its band comes, kept in the subsample's
    order (so the statistics equal the whole page's)."""

    def __init__(self, height: int, width: int, separated: Separated, opts: PressOptions, *,
                 equalised: bool, proof: bool):
        self.sub, self.k = _subsample((height, width))
        self.shape = (height, width) if self.k == 1 else self.sub[0].shape
        keys = ["preview", "contone"] + (["soft_proof"] if proof else [])
        self.out = {key: np.empty(self.shape) for key in keys}
        self._separated, self._opts, self._equalised = separated, opts, equalised
        self._relative = opts.separation_method in ("model", "icc") and opts.intent == "relative"
        self.blocks = BlockMeans(height, width, self.k, 8)

    def add(self, a: int, original, rgb, means, cmyk, proof=None) -> None:
        """Take the subsample's pixels of the band starting at row ``a`` (and its block means); ``means``:
        the band's simulated print as its Yule-Nielsen means (:attr:`halftone.press.screening.PageScreener.means`),
        finished at those pixels only."""
        self.blocks.add(_block_channels(original, cmyk, self._opts.ink_limit))
        n = original.shape[0]
        if self.k == 1:
            pick, dest = (slice(None), slice(None)), (slice(a, a + n),)
        else:
            ys, xs = self.sub
            dest = (ys >= a) & (ys < a + n)
            if not dest.any():
                return
            pick = (ys[dest] - a, xs[dest])
        sep, opts, de2000 = self._separated, self._opts, colorproc.delta_e_2000
        paper = None if sep.primaries is None else sep.primaries[0]
        lab_original = _lab(rgb=original[pick])
        self.out["preview"][dest] = de2000(lab_original, _lab(rgb=finish_means(means[pick], opts.yn_n)[0]))
        xyz_contone = contone_xyz(cmyk[pick], opts.yn_n, sep.primaries, overlap=sep.overlap)
        lab_separated = _lab(rgb=rgb[pick]) if self._equalised else lab_original
        self.out["contone"][dest] = de2000(lab_separated, _lab(xyz=media_relative_xyz(xyz_contone, paper)
                                                               if self._relative else xyz_contone))
        if proof is not None:
            self.out["soft_proof"][dest] = de2000(lab_original, _lab(rgb=proof[pick]))

    def errors(self) -> dict:
        """The differences, as :func:`compare` returns them."""
        return {"k": self.k, "soft_proof": None, **self.out, "blocks": self.blocks.means}


def _block_channels(original, cmyk, ink_limit) -> np.ndarray:
    """What the pictures (:mod:`halftone.press.maps`) average per block: the original's sRGB, the
    separation's C, M, Y, K and 1 where the total ink is at the limit (within 0.001, as the
    separation report counts it)."""
    at = np.zeros(cmyk.shape[:2] + (1,), np.float32)
    if ink_limit is not None:
        at[..., 0] = cmyk.sum(axis=-1) >= ink_limit - 1e-3
    return np.concatenate([np.asarray(original, np.float32), np.asarray(cmyk, np.float32), at], axis=-1)


class _InkSums:
    """Mean coverage per plate and the max and mean total ink of a separation, over bands."""

    def __init__(self):
        self.n, self.sums, self.total, self.max = 0, np.zeros(4), 0.0, 0.0

    def add(self, cmyk) -> None:
        st = ink_totals(cmyk)
        self.n += st["pixels"]
        self.sums += st["mean"] * st["pixels"]
        self.total += st["mean_total"] * st["pixels"]
        self.max = max(self.max, st["max_total"])

    def stats(self) -> tuple:
        n = max(1, self.n)
        return self.sums / n, self.max, self.total / n


#: The banded job gives the allocator's free pages back every this many bands
#: (:func:`colorproc.memory.release_free_memory`).
TRIM_BANDS = 8


def _compare_band(comparison: BandComparison, viewing: PrintViewing, preview_writer, a, original, rgb, means, cmyk,
                  fine, proof) -> None:
    """One band's share of the comparison, and the preview's rows it completes."""
    comparison.add(a, original, rgb, means, cmyk, proof)
    _, seen = viewing.push(rgb, fine)
    if seen.shape[0]:
        preview_writer.write_rows(seen)


def stream_page(source, opts: PressOptions, curves, folder: Path, pool, steps: Steps | None = None,
                writers: list | None = None):
    """The banded job (:attr:`PressOptions.banded`) on a :class:`halftone.press.source.PageSource`:
    each band of rows is equalised (the histogram taken in a first pass over the source), separated,
    tone-corrected, screened and simulated (:class:`halftone.press.screening.PageScreener`); its
    plate rows and separation codes go to their files in ``folder`` as they come (the plates and the
    separation compressed on ``pool``); on a thread of its own, one band behind, its share of the
    colour-error subsample is compared (:class:`BandComparison`) and the viewing stage
    (:class:`halftone.press.viewing.PrintViewing`) takes its fine simulation for the S-CIELAB error and
    writes the preview's rows it completes. Its ink is counted. Nothing of the page's size is held
    but the loupe's rows, the subsample's differences and the viewing stage's coarse copy, so memory
    is flat in the page.

    Returns ``(separated, screened, errors)``: the :class:`Separated` (its ``cmyk`` is None: not
    kept), the :class:`Screened` (``sim`` and ``plates`` None) and the comparison; the files are
    closed. ``writers`` collects the open writers (to abort on failure)."""
    steps = steps or Steps()
    writers = [] if writers is None else writers
    H, W = source.height, source.width
    rows = band_rows(W)  # the same pixels a band, however wide the page
    f = int(opts.factor)
    Hd, Wd = H * f, W * f
    s, y0, x0 = _loupe_window(Hd, Wd, opts.loupe_size)
    eq = None
    if opts.equalize is not None:
        with steps.step("equalize"):  # pass 1: the page's lightness histogram
            eq = colorproc.Equalization(opts.equalize)
            for _, band in source.bands(rows):
                eq.add(band)
    with steps.step("separate"):
        ink_overlap, primaries = _printer(opts)
    steps._say("separate + screen + simulate, in bands")
    srgb_profile = srgb_icc()
    plates = _PlateFiles(folder, Wd, Hd, opts, pool, writers)
    sep_writer = StripTiffWriter(folder / "separation.tif", W, H, opts.ppi, samples=4, bits=16, photometric=5,
                                 rows_per_strip=rows, pool=pool)
    writers.append(sep_writer)
    preview_writer = PngStripWriter(folder / "preview.png", W, H, dpi=opts.ppi, icc_profile=srgb_profile,
                                    compress_level=PNG_LEVEL)
    writers.append(preview_writer)
    proof_writer = None
    if opts.icc_profile is not None:
        proof_writer = PngStripWriter(folder / "soft-proof.png", W, H, dpi=opts.ppi, icc_profile=srgb_profile,
                                      compress_level=PNG_LEVEL)
        writers.append(proof_writer)
    screener = PageScreener(W, H, opts.dpi, opts.ppi, opts.lpi, opts.angles, opts.spot, yn_n=opts.yn_n,
                            curves=curves, sinks=plates.sinks, keep_rows=(y0, y0 + s), primaries=primaries,
                            who="print_preview", screening=opts.screening, finish=False)
    separated = Separated(None, None, ink_overlap, primaries, None)
    comparison = BandComparison(H, W, separated, opts, equalised=eq is not None, proof=proof_writer is not None)
    viewing = PrintViewing(H, W, opts, None if primaries is None else primaries[0], _subsample, screener.blocks)
    ink, report = _InkSums(), None
    reading = iter(source.bands(rows))
    pending = None
    # each band compared on a thread of its own while the next is screened, one band at a time, in
    # page order (so the results are those of a serial run)
    with ThreadPoolExecutor(1, thread_name_prefix="compare") as comparing:
        while True:
            with steps.step("load", announce=False):  # the band decoded, where the file is read in bands
                a, original = next(reading, (None, None))
            if original is None:
                break
            rgb = original
            if eq is not None:
                with steps.step("equalize", announce=False):
                    rgb = eq.apply(original).astype(np.float32, copy=False)
            with steps.step("separate", announce=False):
                cmyk, rep = _separate_rgb(rgb, opts, ink_overlap)
                report = merge_separation_reports(report, rep)
                ink.add(cmyk)
            with steps.step("screen_simulate", announce=False):  # the print's Yule-Nielsen means
                screener.push(cmyk)
            with steps.step("write", announce=False):
                sep_writer.write_rows(separation_codes(cmyk, opts.ink_limit))
                proof = None
                if proof_writer is not None:
                    from . import icc

                    proof = icc.soft_proof(cmyk, opts.icc_profile, intent="absolute")
                    proof_writer.write_rows(proof)
            with steps.step("compare", announce=False):  # what the job waits for the band before
                if pending is not None:
                    pending.result()
                pending = comparing.submit(_compare_band, comparison, viewing, preview_writer, a, original, rgb,
                                           screener.means, cmyk, screener.fine, proof)
            if (a // rows) % TRIM_BANDS == TRIM_BANDS - 1:  # what the bands freed, back to the system
                release_free_memory()
        with steps.step("compare", announce=False):
            if pending is not None:
                pending.result()
    with steps.step("write", announce=False):
        for w in writers:
            w.close()
        plates.close()
    separated.report, separated.ink_stats = report, ink.stats()
    area = {n: float(screener.ink[i]) / float(Hd * Wd) for i, n in enumerate(PLATE_NAMES)}
    crop = unpack_plates(screener.kept, Wd, slice(None), slice(x0, x0 + s))
    screened = Screened(None, area, (Hd, Wd), crop, (y0, x0), s, None, (H, W))
    with steps.step("compare", announce=False):
        errors = comparison.errors()
        errors["scielab"], errors["viewing"] = viewing.errors(), viewing.describe()
    return separated, screened, errors


def output_names(opts: PressOptions) -> tuple[str, ...]:
    """The files a job writes."""
    return OUTPUT_FILES + (("soft-proof.png",) if opts.icc_profile is not None else ())


def write_outputs(folder: Path, preview, separated: Separated, screened: Screened, opts: PressOptions, pool,
                  proof=None) -> list:
    """Write stage of the step-by-step job, started on ``pool`` (the returned futures finish it):
    the preview (8-bit sRGB PNG with an sRGB profile), the 16-bit separation, the soft proof, and
    the plates when they were held whole."""
    srgb = srgb_icc()  # the previews are sRGB: say so, for viewers that colour-manage
    jobs = [pool.submit(write_image, folder / "preview.png", preview, bit_depth=8, dpi=opts.ppi,
                        compress_level=PNG_LEVEL, icc_profile=srgb),
            pool.submit(write_separation, folder / "separation.tif", separated.cmyk, opts.ppi,
                        ink_limit=opts.ink_limit)]
    if proof is not None:
        jobs.append(pool.submit(write_image, folder / "soft-proof.png", proof, bit_depth=8, dpi=opts.ppi,
                                compress_level=PNG_LEVEL, icc_profile=srgb))
    if screened.plates is not None:
        for i, n in enumerate(PLATE_NAMES):
            jobs.append(pool.submit(write_plate, folder / f"plate-{n}.tif", screened.plates[..., i], opts.dpi,
                                    opts.plate_compression, n))
    return jobs


def _render_targets(opts) -> dict:
    """The render's ``target_error`` / ``time_budget`` options that ``opts`` asks for."""
    return {k: v for k, v in (("target_error", opts.render_target_error), ("time_budget", opts.render_time_budget))
            if v is not None}


@with_small_pages
def print_preview(image, outdir, options: PressOptions | None = None, *, progress=None, **option_fields) -> dict:
    """Run the whole job on ``image`` and write its outputs into ``outdir``; returns the report.

    ``image``: an image file or array (taken to be at ``ppi``), a :class:`render3d.RenderResult`, or
    a scene (:func:`halftone.press.scene_input.is_scene_input`: ``"demo"`` = the bundled
    ``still-life``, a bundled scene name, a JSON or OBJ scene file, a :class:`render3d.Scene`),
    rendered with ``render_method`` at ``print_width_mm`` millimetres wide at ``ppi`` (default: the
    scene camera's resolution). The options are a :class:`halftone.press.options.PressOptions`, or
    its fields as keywords (``dpi=1200, lpi=150``...), checked before anything is loaded.
    ``progress``: optional callable ``progress(step_name)`` called before each step (the steps of
    :func:`planned_steps`).

    Outputs, written into a staging folder beside ``outdir`` and swapped in whole only when
    everything succeeded (:func:`colorproc.outputs.staged_folder`: the earlier run's set or the new
    one is there, never a mix, even after a kill; never over an input): ``preview.png`` (sRGB, 8
    bit, at ``ppi``), ``loupe.png`` (a ``loupe_size`` device-pixel crop of the centre at device
    resolution, magnified ``loupe_zoom`` times), ``plate-C.tif`` .. ``plate-K.tif`` (1-bit at
    ``dpi``, WhiteIsZero with bit 1 = ink), ``separation.tif`` (CMYK contone, 16 bit),
    ``soft-proof.png`` with a ``profile`` (the profile's own rendering of the separation, absolute
    colorimetric), and ``report.json`` (:func:`halftone.press.report.build_report`).

    AM and FM screens with a whole number of device pixels per input pixel (:attr:`PressOptions.banded`,
    the usual case) run as one pass over bands of rows (:func:`stream_page`): the input is decoded
    band by band where the file allows it (:func:`halftone.press.source.open_source`), and every
    stage works on the band, so memory is flat in the page. Otherwise the stages run on the whole
    page: :func:`equalise`, :func:`separate_page`, :func:`screen_page` (the plates held whole, up to
    :data:`MAX_WHOLE_PIXELS`), :func:`write_outputs` (encoding on a thread pool while
    :func:`compare` measures the colour error). Both begin with :func:`load_source`,
    :func:`check_page` and :func:`tone_stage` and end with :func:`loupe` and the report. NumPy's
    huge-page advice is off while it runs (:func:`colorproc.memory.small_pages`).
    """
    if options is not None and option_fields:
        raise TypeError("print_preview: give options= or option keywords, not both")
    opts = options if options is not None else PressOptions(**option_fields)
    if not isinstance(opts, PressOptions):
        raise TypeError(f"options: expected a PressOptions, got {type(opts).__name__}")
    opts, ppi_source = opts.for_input(image)
    steps = Steps(progress)
    if not isinstance(outdir, (str, os.PathLike)):
        raise TypeError(f"outdir: expected a folder path, got {type(outdir).__name__}")
    outdir = _check_outdir(Path(os.fspath(outdir)))
    source = load_source(image, opts, steps, stream=opts.banded)
    held = source.original is not None  # else decoded band by band
    check_page(source.shape, opts, held=held)
    memory = {"estimate_bytes": estimate_memory(source.shape, opts, held=held), "limit_bytes": opts.memory_limit(),
              "input_decoded": "whole" if held else "in bands"}
    if not opts.banded:  # the step-by-step stages on the whole page
        original = source.original
        rgb = equalise(original, opts, steps)
        separated = separate_page(rgb, opts, steps)
    curves = tone_stage(opts, steps)
    names = output_names(opts)
    with staged_folder(outdir, names, protect=source.protect, owned=ALL_OUTPUT_FILES) as staging, \
            ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        stage = Path(staging)
        writers: list = []
        try:
            if opts.banded:
                separated, screened, errors = stream_page(source.page, opts, curves, stage, pool, steps, writers)
            else:
                screened = screen_page(separated.cmyk, opts, curves, separated.primaries, stage, pool, steps,
                                       writers)
            with steps.step("loupe", announce=False):
                loupe_image = loupe(screened, opts, separated.primaries)
            writes = [pool.submit(write_image, stage / "loupe.png", loupe_image, bit_depth=8, icc_profile=srgb_icc())]
            if not opts.banded:
                proof = None
                if opts.icc_profile is not None:
                    from . import icc

                    proof = icc.soft_proof(separated.cmyk, opts.icc_profile, intent="absolute")
                with steps.step("compare", announce=False):
                    preview, viewing = view_page(rgb, screened, opts, separated.primaries)
                writes += write_outputs(stage, preview, separated, screened, opts, pool, proof)
                errors = compare(original, rgb, screened, separated, opts, proof, steps, viewing)
            images = map_images(errors["blocks"], errors["scielab"], errors["contone"], opts.ink_limit, GAMUT_DE)
            writes.append(pool.submit(write_maps, stage, images, srgb_icc()))
            report = build_report(opts=opts, image=image, source=source, page=source.shape, separation=separated,
                                  curves=curves, screened=screened, loupe_shape=loupe_image.shape, errors=errors,
                                  files=names, times=steps.times, memory=memory)
            report["parameters"]["ppi_source"] = ppi_source
            with steps.step("write"):  # what remained of the encoding after the compare
                for job in writes:
                    job.result()
            steps.total()
            write_report_page(stage, report, names)
            with open(stage / "report.json", "w", encoding="utf-8") as fh:
                json.dump(report, fh, indent=2)
                fh.write("\n")
        except BaseException:  # the pool's work stops before the staging folder is removed
            for w in writers:
                w.abort()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return report
