"""print-preview pipeline: image -> CMYK separation -> screened plates -> simulated print, as steps.

Each step is a function scripts can call and compose::

    rgb = load("photo.jpg")                       # gamma-encoded sRGB float32 (H, W, 3)
    cmyk, ink = separate(rgb, gcr=0.8, ink_limit=3.0)  # printer-model separation (relative intent)
    curves = tone_curves(600, 100)                      # measured per-plate tone response
    plates = screen(cmyk, dpi=600, lpi=100, ppi=150, curves=curves)   # (H*4, W*4, 4) bool, True = ink
    sim = simulate(plates, dpi=600, ppi=150)            # simulated print at 150 ppi

:func:`print_preview` runs them all and writes the outputs.

Notes
-----
- Separation (``method="model"``, the default) inverts the printer model of :mod:`halftone.press.printer`
  (:mod:`halftone.press.separation`: Levenberg-Marquardt on CIELAB at the nodes of a 17^3 table over sRGB,
  tetrahedral interpolation, black generation ``K = gcr * K_max``, the ink limit on every pixel,
  minimum-Delta E clipping of unprintable colours), with the rendering intent ``"relative"``
  (display white -> paper) or ``"absolute"``. :func:`print_preview` gives the model the overlap of
  the plates' dots measured on the screens it prints with (:func:`halftone.press.overlap.overlap_model`),
  so that four-ink colours come out as separated (a flat in-gamut colour through the whole pipeline:
  within 0.3 CIEDE2000 of the original, against up to 1.5 with Demichel's random overlap). ``method="naive"`` is colorproc's GCR model
  (:func:`colorproc.rgb_to_cmyk` on the encoded sRGB), which ignores the printer.
- Tone linearisation (:func:`halftone.press.tone.tone_curves`): each plate's screen is measured on a
  flat patch (its exact staircase response: every pixel's threshold, the smallest float32 coverage
  that inks it) and its monotone inverse is applied to the contone plate before screening, so a flat patch
  prints the printable level nearest the wanted coverage; every curve applied is in ``report.json``
  (sampled at 257 levels: requested, measured, correction).
- :func:`screen` upsamples the contone to device resolution by nearest neighbour (each device pixel
  takes the contone pixel whose area contains its centre), which keeps every pixel's ink total.
- The preview is in absolute colorimetry: the paper is printed as its standard colour (L* 95,
  b* -2), not mapped to display white. ``report["color_error"]`` compares it with the original as it
  is; ``report["color_error_media_relative"]`` first maps the paper back to display white (the
  relative intent's own yardstick). Both include the halftone texture the preview shows at its
  resolution (at 150 ppi a 100 lpi cell spans 1.5 preview pixels); ``report["color_error_contone"]``
  is the separation alone (the model's contone colour of the separation vs the image).
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

import colorproc
from colorproc.checks import warn_if_narrow
from colorproc.cie import xyz_d65_to_lab_d50
from colorproc.memory import with_small_pages
from colorproc.errors import ImageFileError, ImageTypeError, ImageValueError
from colorproc.io import ImageData, read_image, write_image

from .plates import (PLATE_COMPRESSIONS, BilevelTiffWriter, StripTiffWriter, unpack_plates,
                     write_packed_plate, write_plate)
from .screening import screen_simulate_bands
from .overlap import check_overlap_name, overlap_model
from ..screens import DEFAULT_ANGLES, TABLE_SIZE, _table_layout, screen_cmyk
from .separation import DEFAULT_GRID, INTENTS, ink_totals, media_relative_xyz, separate_model
from .tone import linearize, tone_curves
from .printer import PRIMARY_SOURCE, contone_xyz, simulate_print

__all__ = ["PLATE_NAMES", "SEPARATIONS", "SCREENINGS", "MAX_BANDED_PIXELS", "MAX_WHOLE_PIXELS", "load",
           "separate", "screen", "screen_plates", "screening_method", "simulate", "print_preview",
           "screening_info", "device_shape", "upsample"]

#: The colour-error statistics of the report are taken over a jittered subsample of about this many
#: pixels: one pixel at a seeded random place in each ``k x k`` block (:func:`_subsample`). A regular
#: grid (every k-th row and column) aliases with the halftone texture the preview shows: on an A4 photo
#: at 300 ppi every 3rd pixel moved the mean CIEDE2000 by -0.15 and the 95th percentile by -0.66; the
#: jittered 262,144 pixels came within 0.004 and 0.009 of the full image's.
COMPARE_PIXELS = 1 << 18

#: Plate compressions written strip by strip while the page is screened (the others are written by
#: Pillow from the whole packed plate once it is screened).
STREAMED_COMPRESSIONS = ("deflate", "none", "packbits")

#: zlib-style level of the preview PNG (:func:`colorproc._deflate.compress`; the plates' and the
#: separation's: :data:`halftone.press.plates.DEFLATE_LEVEL`). With ISA-L the A4 preview at 300 ppi
#: (26 MB of RGB) compresses in about 0.1 s to 15 MB.
PNG_LEVEL = 1

#: Separation methods of :func:`separate`.
SEPARATIONS = ("model", "naive")

PLATE_NAMES = ("C", "M", "Y", "K")
OUTPUT_FILES = ("preview.png", "loupe.png", "plate-C.tif", "plate-M.tif", "plate-Y.tif", "plate-K.tif",
                "separation.tif", "report.json")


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


def _check_choice(name, value, choices):
    key = str(value).strip().lower()
    if key not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(choices)}, got {value!r}")
    return key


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
    method = _check_choice("separation", method, SEPARATIONS)
    if method == "model":
        cmyk, rep = separate_model(rgb, gcr, ink_limit, yn_n, intent, grid, overlap)
        return cmyk, {**rep, "method": "model", "pixels_over_limit": rep["pixels_at_limit"],
                      "max_total_after": rep["max_total"]}
    _check_choice("intent", intent, INTENTS)
    cmyk, ink = colorproc.rgb_to_cmyk(np.asarray(rgb, dtype=np.float32), gcr=gcr, ink_limit=ink_limit,
                                      return_report=True)
    return np.clip(cmyk, 0.0, 1.0), {
        "method": "naive", "ink_limit": ink.ink_limit, "pixels": ink.pixels,
        "pixels_over_limit": ink.pixels_over_limit, "pixels_more_black": ink.pixels_more_black,
        "pixels_reduced": ink.pixels_reduced, "max_total_before": ink.max_total_before,
        "max_total_after": ink.max_total_after}


def _factor(dpi, ppi):
    dpi, ppi = float(dpi), float(ppi)
    if not (np.isfinite(dpi) and np.isfinite(ppi)) or dpi <= 0 or ppi <= 0:
        raise ValueError(f"dpi and ppi must be positive, got dpi={dpi}, ppi={ppi}")
    if ppi > dpi:
        raise ValueError(f"ppi ({ppi}) must not exceed the device dpi ({dpi})")
    return dpi / ppi


def device_shape(shape, dpi, ppi) -> tuple[int, int]:
    """``(height, width)`` in device pixels of an image of ``shape`` (its first two axes) at ``ppi``
    printed at ``dpi``: what :func:`upsample` makes of it."""
    f = _factor(dpi, ppi)
    H, W = int(shape[0]), int(shape[1])
    return max(1, int(round(H * f))), max(1, int(round(W * f)))


#: How each ``plate_compression`` is stored (TIFF Compression tag).
PLATE_TIFF_COMPRESSION = {"deflate": "Adobe Deflate (8)", "group4": "CCITT Group 4 (4)",
                          "packbits": "PackBits (32773)", "none": "uncompressed (1)"}

#: The largest plate :func:`print_preview` makes (device pixels per plate) when it screens in bands
#: (AM with a whole-number dpi / ppi): 4.3 G, an A0 page at 1200 dpi is 2.2 G. Override with
#: ``max_device_pixels``.
MAX_BANDED_PIXELS = 1 << 32
#: ... and when it holds the plates whole (FM, named methods, a fractional dpi / ppi): 268 M, about
#: 30 bytes each while screening and simulating (an A4 page at 1200 dpi is 140 M).
MAX_WHOLE_PIXELS = 1 << 28


def upsample(cmyk, dpi, ppi) -> np.ndarray:
    """Nearest-neighbour upsampling of a contone image at ``ppi`` to device resolution ``dpi``."""
    f = _factor(dpi, ppi)
    arr = np.asarray(cmyk)
    H, W = arr.shape[:2]
    Hd, Wd = device_shape(arr.shape, dpi, ppi)
    if float(f).is_integer():
        k = int(f)
        return np.repeat(np.repeat(arr, k, axis=0), k, axis=1)
    rows = np.minimum(((np.arange(Hd) + 0.5) / f).astype(np.intp), H - 1)
    cols = np.minimum(((np.arange(Wd) + 0.5) / f).astype(np.intp), W - 1)
    return arr[rows][:, cols]


def screen(cmyk, dpi=600, lpi=100, angles=DEFAULT_ANGLES, spot="round", *, ppi=None, curves=None) -> np.ndarray:
    """Screen a contone CMYK image with AM screens at the device resolution.

    ``cmyk`` is at ``ppi`` (None: already at device resolution); ``curves`` (four
    :class:`halftone.press.tone.ToneCurve`, e.g. from :func:`halftone.press.tone.tone_curves` for
    the same dpi, lpi, angles and spot) linearise the plates first; the result is upsampled by nearest
    neighbour, then :func:`halftone.screen_cmyk` gives ``(H', W', 4)`` bool plates, True = ink.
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
    return screen_cmyk(dev, dpi, lpi, angles, spot)


#: Screenings of :func:`print_preview` besides any :func:`halftone.dither` method name.
SCREENINGS = {"am": "AM (halftone.screen_cmyk)", "fm": "FM blue noise (halftone.screen_cmyk_fm)",
              "fm-ed": "FM error diffusion, Ostromoukhov (halftone.screen_cmyk_fm)"}


def screening_method(name) -> str:
    """The canonical screening name: ``am``, ``fm``, ``fm-ed`` or a :func:`halftone.dither` method
    (``ValueError`` listing them for anything else)."""
    from .. import METHODS

    key = str(name).strip().lower().replace("_", "-")
    key = {"blue-noise-fm": "fm", "stochastic": "fm", "fm-error-diffusion": "fm-ed"}.get(key, key)
    if key in SCREENINGS:
        return key
    from .. import dither

    try:
        dither(np.full((2, 2), 0.5), key)
    except ValueError:
        raise ValueError(f"screening: expected am, fm, fm-ed or a halftone method ({', '.join(METHODS)}), "
                         f"got {name!r}") from None
    return key


def screen_plates(device_cmyk, screening: str) -> np.ndarray:
    """Plates (H, W, 4) bool (True = ink) of device-resolution coverages by FM screening (``fm``,
    ``fm-ed``) or a :func:`halftone.dither` method applied to each plate's light (1 - coverage)."""
    from .. import dither
    from ..fm import screen_cmyk_fm

    key = screening_method(screening)
    arr = np.asarray(device_cmyk, dtype=np.float32)
    if key == "fm":
        return screen_cmyk_fm(arr, "blue-noise")
    if key == "fm-ed":
        return screen_cmyk_fm(arr, "error-diffusion")
    if key == "am":
        raise ValueError("screen_plates: AM screens need their geometry; use screen()")
    out = np.empty(arr.shape, dtype=np.bool_)
    for k in range(4):
        out[..., k] = np.asarray(dither(1.0 - arr[..., k], key)) < 0.5
    return out


#: Below this many tone levels in one AM cell (``(dpi / lpi)**2 + 1``) the report warns.
MIN_CELL_LEVELS = 33


def _screen_warnings(dpi: float, lpi: float) -> list[str]:
    p = dpi / lpi
    levels = int(p * p) + 1
    if levels >= MIN_CELL_LEVELS:
        return []
    need = int(np.ceil(lpi * np.sqrt(MIN_CELL_LEVELS - 1)))
    return [f"the screen cell is {p:.2g} device pixels ({dpi:g} dpi / {lpi:g} lpi): one cell shows only "
            f"{levels} tone levels, so smooth tones band; raise the dpi (at least {need} for {lpi:g} lpi) "
            "or lower the lpi"]


def screening_info(dpi, lpi, angles=DEFAULT_ANGLES, spot="round") -> dict:
    """What the AM screens actually use: ruling, cell period, angle and number of tone levels per plate.

    Rulings and angles are used exactly as asked (no snapping). ``tone_levels``: distinct coverages
    of the threshold table, ``n**2 + 1`` for its ``n x n`` entries: for unrotated screens with a
    rational period the table ranks the device pixels of an ``n x n`` supercell (``kind``
    ``"supercell"``), so a flat patch prints exactly one of these levels; rotated screens use the
    ``64 x 64`` sub-cell table (``kind`` ``"rotated"``), sampled by ``period**2`` device pixels per cell.
    """
    p = float(dpi) / float(lpi)
    spots = [spot] * 4 if isinstance(spot, str) else list(spot)
    plates = {}
    for i, name in enumerate(PLATE_NAMES):
        a = float(angles[i])
        n, _ = _table_layout(p, a)
        exact = a % 90.0 == 0.0 and abs(n / p - round(n / p)) < 1e-9 and round(n / p) <= 8
        plates[name] = {"angle_deg": a, "spot": spots[i], "kind": "supercell" if exact else "rotated",
                        "table": [n, n], "tone_levels": n * n + 1,
                        "supercell_device_px": n if exact else None}
    return {"ruling_lpi": float(lpi), "dpi": float(dpi), "cell_period_device_px": p,
            "device_pixels_per_cell": p * p, "rotated_table_size": TABLE_SIZE, "plates": plates}


def simulate(plates, dpi=600, ppi=None, yn_n: float = 1.7, *, primaries=None):
    """The simulated print of ``plates`` seen at ``ppi`` (see :func:`halftone.press.printer.simulate_print`;
    ``primaries``: the printer's, e.g. :func:`halftone.press.icc.profile_primaries`)."""
    return simulate_print(plates, dpi, yn_n=yn_n, view_ppi=ppi, primaries=primaries)


def _lab(rgb=None, xyz=None):
    """sRGB's Lab (D65) of encoded sRGB or of XYZ, float64."""
    if rgb is not None:
        return colorproc.rgb_to_lab(np.asarray(rgb, np.float64))
    return colorproc.xyz_to_lab(np.asarray(xyz, np.float64))


_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.uint8)


def _ink_fraction(packed_plate, width: int) -> float:
    """Fraction of device pixels inked on a packed plate (bit 0 = ink; row padding excluded)."""
    rows = packed_plate.shape[0]
    white = int(_POPCOUNT[packed_plate].sum(dtype=np.int64))
    return 1.0 - white / float(rows * width)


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
    cap = None if ink_limit is None or ink_limit >= 4.0 else int(np.floor(float(ink_limit) * 65535.0 + 1e-6))
    H, W = arr.shape[:2]
    with StripTiffWriter(path, W, H, ppi, samples=4, bits=16, photometric=5, rows_per_strip=rows) as w:
        for a in range(0, H, rows):
            q = np.clip(arr[a:a + rows], 0.0, 1.0) * np.float32(65535.0)
            np.rint(q, out=q)
            codes = q.astype(np.uint16)
            if cap is not None:
                _cap_total(codes, cap)
            w.write_rows(codes)
    return str(path)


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


def _ink_stats(cmyk):
    """(mean coverage per plate, max and mean total C+M+Y+K) of a separation, in one parallel pass."""
    st = ink_totals(cmyk)
    return st["mean"], st["max_total"], st["mean_total"]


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


def _stats(de):
    return {"mean": float(de.mean()), "p95": float(np.percentile(de, 95)), "max": float(de.max())}


def _check_outdir(outdir: Path) -> Path:
    if outdir.exists() and not outdir.is_dir():
        raise ImageFileError(str(outdir), "output directory exists and is not a directory")
    parent = outdir.parent
    if not parent.is_dir():
        raise ImageFileError(str(outdir), f"parent directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (outdir.is_dir() and not os.access(outdir, os.W_OK | os.X_OK)):
        raise ImageFileError(str(outdir), "output directory is not writable")
    return outdir


def _protected(paths, protect):
    for p in paths:
        if not p.exists():
            continue
        for q in protect:
            try:
                if os.path.samefile(p, q):
                    raise ImageFileError(str(p), "refusing to overwrite the input file")
            except FileNotFoundError:
                pass


@with_small_pages
def print_preview(image, outdir, *, dpi=600, lpi=100, ppi=150, gcr=0.8, ink_limit=3.0,
                  angles=DEFAULT_ANGLES, spot="round", yn_n=1.7, equalize=None, loupe_size=128,
                  loupe_zoom=4, progress=None, separation="model", intent="relative",
                  linearize_tone=True, plate_compression="deflate", render_method="auto",
                  print_width_mm=None, screening="am", profile=None, black_point_compensation=False,
                  overlap="screen", max_device_pixels=None) -> dict:
    """Run the whole pipeline on ``image`` (path or array) and write its outputs into ``outdir``.

    The image is taken to be at ``ppi``: the preview has its size, the plates are ``dpi / ppi`` times
    larger. Outputs (all staged in a temporary directory beside ``outdir`` and moved in only when
    everything succeeded, so a failure leaves nothing behind; never over the input file):
    ``preview.png`` (sRGB, 8 bit, at ``ppi``), ``loupe.png`` (a ``loupe_size`` device-pixel crop of the
    centre at device resolution, magnified ``loupe_zoom`` times by nearest neighbour),
    ``plate-C.tif`` .. ``plate-K.tif`` (1-bit, deflate by default, at ``dpi``; black = ink), ``separation.tif``
    (CMYK contone, 16 bit) and ``report.json`` (returned as a dict too).

    ``equalize``: None or ``"yiq"``, ``"hsi"``, ``"lab"`` (luminance equalisation before separation).
    ``progress``: optional callable ``progress(step_name)`` called before each step.
    ``separation``: ``"model"`` (printer-model inverse, the default) or ``"naive"`` (colorproc's GCR
    model); ``intent``: ``"relative"`` (display white -> paper, the default) or ``"absolute"`` (model
    separation only). ``linearize_tone``: measure each plate's tone response and apply its correction
    before screening (the curves are in the report; AM only). ``screening``: ``"am"`` (rotated AM
    screens: ``lpi``, ``angles``, ``spot``), ``"fm"`` (blue-noise FM), ``"fm-ed"`` (FM by error
    diffusion) or any :func:`halftone.dither` method name applied to each plate (see
    :func:`screen_plates`). ``plate_compression``: ``"deflate"`` (default),
    ``"group4"``, ``"packbits"`` or ``"none"`` for the 1-bit plate TIFFs.
    ``max_device_pixels``: the largest plate (device pixels) to make, checked before any
    separation or screening; default :data:`MAX_BANDED_PIXELS` when the plates are screened in
    bands, else :data:`MAX_WHOLE_PIXELS` (they are then held whole).

    ``profile``: an ICC output profile (path or bytes) that replaces the printer model
    (:mod:`halftone.press.icc`): the separation is LittleCMS's (``intent`` ``relative``, ``absolute`` or
    ``perceptual``; ``black_point_compensation``), the simulation of the plates prints with the
    profile's paper and solid inks (:func:`halftone.press.icc.profile_primaries`), and ``soft-proof.png``
    (the profile's own prediction of the separation, absolute colorimetric) is written too, with its
    colour error in the report. ``gcr`` is then the profile's (unused); ``ink_limit`` is enforced.

    ``overlap``: how the printer model weights the ink combinations: ``"screen"`` (the default) by
    the overlap of the plates' dots measured on the screens used (:func:`halftone.press.overlap.overlap_model`:
    AM and blue-noise FM; Demichel for screenings without thresholds), ``"demichel"`` by Demichel's
    random-overlap products. The separation inverts that model and the report's contone colour
    error uses it.

    ``image`` may also be a scene (:func:`halftone.press.scene_input.is_scene_input`: ``"demo"`` = the
    bundled ``still-life``, a bundled scene name, a JSON or OBJ scene file, a
    :class:`render3d.Scene`): it is rendered with ``render_method`` (``"auto"``: the cheapest method
    that draws it right) at ``print_width_mm`` millimetres wide at ``ppi`` (default: the scene
    camera's resolution), exposed and encoded to sRGB (:func:`halftone.press.scene_input.render_scene`;
    the report's ``render`` says how).

    When ``dpi / ppi`` is a whole number the tone curves, screens and simulation run fused in one
    pass, band by band (:func:`halftone.press.screening.screen_simulate_bands`: the same bits), and each band's
    plate rows are compressed and written while the next is screened
    (:class:`halftone.press.plates.BilevelTiffWriter`, deflate or none; Group 4 and PackBits go through
    Pillow once a plate is done), so no plate is ever held whole: an A4 page at 1200 dpi runs in
    under 1 GB. The preview, loupe and separation are encoded on a thread pool while the colour
    error is measured. Otherwise (or for FM and named methods) step by step (:func:`screen`,
    :func:`simulate`). NumPy's huge-page advice is off while it runs
    (:func:`colorproc.memory.small_pages`: on the development VM it halved the A4 page's time).
    """
    t_all = time.perf_counter()
    times = {}
    say = progress or (lambda name: None)
    if not isinstance(outdir, (str, os.PathLike)):
        raise TypeError(f"outdir: expected a folder path, got {type(outdir).__name__}")
    outdir = _check_outdir(Path(os.fspath(outdir)))
    for name, v, top in (("loupe_size", loupe_size, 4096), ("loupe_zoom", loupe_zoom, 64)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= top:
            raise ValueError(f"{name}: expected an integer from 1 to {top}, got {v!r}")
    factor = _factor(dpi, ppi)
    lpi = float(lpi)
    if not 0 < lpi < float(dpi):
        raise ValueError(f"lpi must be in (0, dpi), got {lpi}")
    if equalize is not None and equalize not in ("yiq", "hsi", "lab"):
        raise ValueError(f"equalize: expected yiq, hsi or lab, got {equalize!r}")
    separation = _check_choice("separation", separation, SEPARATIONS)
    overlap = check_overlap_name(overlap)
    screening = screening_method(screening)
    primaries = None
    if profile is None and black_point_compensation:
        raise ValueError("black-point compensation applies to an ICC separation: give a profile")
    if profile is not None:
        from . import icc

        if separation != "model":
            raise ValueError(f"separation {separation!r} and an ICC profile exclude each other: the profile "
                             "separates")

        intent = _check_choice("intent", intent, tuple(icc.ICC_INTENTS))
        icc_profile = icc.load_profile(profile)
        primaries = icc.profile_primaries(icc_profile)
        separation = "icc"
    else:
        intent = _check_choice("intent", intent, INTENTS)
    if plate_compression not in PLATE_COMPRESSIONS:
        raise ValueError(f"plate_compression: expected one of {', '.join(PLATE_COMPRESSIONS)}, "
                         f"got {plate_compression!r}")
    from .scene_input import is_scene_input, render_scene

    scene = is_scene_input(image)
    protect = [image] if isinstance(image, (str, os.PathLike)) and not scene else []
    if scene and isinstance(image, (str, os.PathLike)) and os.path.exists(image):
        protect = [image]
    render_info = None

    if scene:
        say("render")
        t = time.perf_counter()
        original, render_info = render_scene(image, ppi=float(ppi), print_width_mm=print_width_mm,
                                             method=render_method)
        times["render"] = time.perf_counter() - t
    else:
        say("load")
        t = time.perf_counter()
        original = load(image)
        times["load"] = time.perf_counter() - t
    am = screening == "am"
    fused = am and float(factor).is_integer()
    Hd, Wd = device_shape(original.shape, dpi, ppi)
    limit = max_device_pixels if max_device_pixels is not None else (
        MAX_BANDED_PIXELS if fused else MAX_WHOLE_PIXELS)
    if isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit < 1:
        raise ValueError(f"max_device_pixels: expected a positive integer or None, got {max_device_pixels!r}")
    if Hd * Wd > limit:
        why = "" if max_device_pixels is not None else (
            " (screened in bands)" if fused else " (held whole: FM, a named method or a fractional dpi / ppi)")
        raise ValueError(f"{Wd} x {Hd} device pixels per plate ({original.shape[1]} x {original.shape[0]} pixels "
                         f"at {float(ppi):g} ppi, printed at {float(dpi):g} dpi) is more than the limit of "
                         f"{int(limit):,}{why}; lower the dpi, raise the ppi, or pass a larger max_device_pixels")
    rgb = original
    if equalize is not None:
        say("equalize")
        t = time.perf_counter()
        rgb = colorproc.equalize(original, equalize).astype(np.float32)
        times["equalize"] = time.perf_counter() - t

    say("separate")
    t = time.perf_counter()
    ink_overlap = overlap_model(overlap, screening, float(dpi), lpi, angles, spot)
    if profile is not None:
        cmyk, ink = icc.separate_icc(rgb, icc_profile, intent=intent, ink_limit=ink_limit,
                                     black_point_compensation=black_point_compensation)
    else:
        cmyk, ink = separate(rgb, gcr=gcr, ink_limit=ink_limit, method=separation, intent=intent, yn_n=yn_n,
                             overlap=ink_overlap)
    times["separate"] = time.perf_counter() - t

    curves = None
    if linearize_tone and screening == "am":
        say("tone curves")
        t = time.perf_counter()
        curves = tone_curves(dpi, lpi, angles, spot)
        times["tone_curves"] = time.perf_counter() - t

    names = OUTPUT_FILES + (("soft-proof.png",) if profile is not None else ())
    final = [outdir / name for name in names]
    _protected(final + [outdir], protect)
    try:
        stage = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.partial-", dir=outdir.parent))
    except OSError as exc:
        raise OSError(f"{outdir}: cannot write beside it in {outdir.parent} "
                      f"({exc.strerror or type(exc).__name__})") from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=os.cpu_count() or 1)
    writers = []
    try:
        if fused:
            say("screen + simulate")
            t = time.perf_counter()
            f = int(factor)
            Hd, Wd = cmyk.shape[0] * f, cmyk.shape[1] * f
            s = min(int(loupe_size), Hd, Wd)
            y0, x0 = (Hd - s) // 2, (Wd - s) // 2
            if plate_compression in STREAMED_COMPRESSIONS:
                # plates are compressed and written strip by strip while the next band is screened
                writers = [BilevelTiffWriter(stage / f"plate-{n}.tif", Wd, Hd, float(dpi),
                                             compression=plate_compression, pool=pool, ink=n)
                           for n in PLATE_NAMES]
                sinks = [w.write_rows for w in writers]
            else:
                bands = [[] for _ in PLATE_NAMES]
                sinks = [lambda rows, b=b: b.append(rows.copy()) for b in bands]  # the pass reuses its rows
            sim, inked, kept = screen_simulate_bands(cmyk, dpi, ppi, lpi, angles, spot, yn_n=yn_n, curves=curves,
                                                     sinks=sinks, keep_rows=(y0, y0 + s), primaries=primaries)
            for w in writers:
                w.close()
            if plate_compression not in STREAMED_COMPRESSIONS:
                jobs = [pool.submit(write_packed_plate, stage / f"plate-{n}.tif", np.concatenate(bands[i]), Wd,
                                    float(dpi), plate_compression, n) for i, n in enumerate(PLATE_NAMES)]
                del bands, sinks
                for job in jobs:
                    job.result()
            times["screen_simulate"] = time.perf_counter() - t
            t = time.perf_counter()
            area = {n: float(inked[i]) / float(Hd * Wd) for i, n in enumerate(PLATE_NAMES)}
            crop = unpack_plates(kept, Wd, slice(None), slice(x0, x0 + s))
        else:
            say("screen")
            t = time.perf_counter()
            if screening == "am":
                plates = screen(cmyk, dpi, lpi, angles, spot, ppi=ppi, curves=curves)
            else:
                plates = screen_plates(upsample(cmyk, dpi, ppi), screening)
            times["screen"] = time.perf_counter() - t
            say("simulate")
            t = time.perf_counter()
            sim = simulate(plates, dpi, ppi, yn_n, primaries=primaries)
            Hd, Wd = plates.shape[:2]
            area = {n: float(plates[..., i].mean()) for i, n in enumerate(PLATE_NAMES)}
            s = min(int(loupe_size), Hd, Wd)
            y0, x0 = (Hd - s) // 2, (Wd - s) // 2
            crop = plates[y0:y0 + s, x0:x0 + s]
        preview = sim.srgb
        if preview.shape[:2] != original.shape[:2]:  # non-integer dpi/ppi rounding: compare at the smaller
            h, w = min(preview.shape[0], original.shape[0]), min(preview.shape[1], original.shape[1])
            preview_cmp, original_cmp = preview[:h, :w], original[:h, :w]
        else:
            preview_cmp, original_cmp = preview, original
        loupe = simulate_print(crop, dpi, yn_n=yn_n, primaries=primaries).srgb
        loupe = np.repeat(np.repeat(loupe, int(loupe_zoom), axis=0), int(loupe_zoom), axis=1)
        times["loupe" if fused else "simulate"] = time.perf_counter() - t
        # the contone outputs are encoded on the pool while the colour error is measured
        srgb = srgb_icc()  # the previews are sRGB: say so, for viewers that colour-manage
        writes = [pool.submit(write_image, stage / "preview.png", preview, bit_depth=8, dpi=float(ppi),
                              compress_level=PNG_LEVEL, icc_profile=srgb),
                  pool.submit(write_image, stage / "loupe.png", loupe, bit_depth=8, icc_profile=srgb),
                  pool.submit(write_separation, stage / "separation.tif", cmyk, float(ppi), ink_limit=ink_limit)]
        if profile is not None:
            proof = icc.soft_proof(cmyk, icc_profile, intent="absolute")
            writes.append(pool.submit(write_image, stage / "soft-proof.png", proof, bit_depth=8, dpi=float(ppi),
                                      compress_level=PNG_LEVEL, icc_profile=srgb))
        if not fused:
            for i, n in enumerate(PLATE_NAMES):
                writes.append(pool.submit(write_plate, stage / f"plate-{n}.tif", plates[..., i], float(dpi),
                                          plate_compression, n))
        say("compare")
        t = time.perf_counter()
        # colour errors on a jittered subsample of about COMPARE_PIXELS pixels (one per k x k block)
        sub, k = _subsample(preview_cmp.shape[:2])
        # CIEDE2000 (colorproc.difference.delta_e_2000) in sRGB's Lab (D65); each image's Lab made once
        lab_original = _lab(rgb=original_cmp[sub])
        de = colorproc.delta_e_2000(lab_original, _lab(rgb=preview_cmp[sub]))
        xyz_cmp = sim.xyz[:preview_cmp.shape[0], :preview_cmp.shape[1]][sub]
        paper = None if primaries is None else primaries[0]
        de_rel = colorproc.delta_e_2000(lab_original, _lab(xyz=media_relative_xyz(xyz_cmp, paper)))
        # the separation alone (the model's contone colour, no screening): separation + gamut error
        xyz_contone = contone_xyz(cmyk[sub], yn_n, primaries, overlap=ink_overlap)
        rel = separation in ("model", "icc") and intent == "relative"
        lab_separated = lab_original if rgb is original and original_cmp is original else _lab(rgb=rgb[sub])
        de_contone = colorproc.delta_e_2000(lab_separated, _lab(xyz=media_relative_xyz(xyz_contone, paper) if rel
                                                      else xyz_contone))
        de_proof = None
        if profile is not None:  # LittleCMS's own prediction of the separation (absolute, as the preview)
            de_proof = colorproc.delta_e_2000(lab_original, _lab(rgb=proof[:preview_cmp.shape[0], :preview_cmp.shape[1]][sub]))
        times["compare"] = time.perf_counter() - t

        mean_ink, max_total, mean_total = _ink_stats(cmyk)
        warnings_ = _screen_warnings(float(dpi), lpi) if am else []
        report = {
            "warnings": warnings_,
            "input": str(image) if isinstance(image, (str, os.PathLike)) else (
                "<scene>" if scene else "<render>" if _is_render_result(image) else "<array>"),
            "sizes": {"image": list(original.shape[:2]), "device": [Hd, Wd], "preview": list(preview.shape[:2]),
                      "loupe": list(loupe.shape[:2]), "loupe_origin_device": [y0, x0],
                      "loupe_crop_device": s, "loupe_zoom": int(loupe_zoom)},
            "parameters": {"dpi": float(dpi), "lpi": lpi if am else None, "ppi": float(ppi),
                           "device_pixels_per_image_pixel": factor,
                           "gcr": float(gcr), "ink_limit": None if ink_limit is None else float(ink_limit),
                           "ink_limit_percent": None if ink_limit is None else round(100.0 * float(ink_limit), 6),
                           "angles": [float(a) for a in angles] if am else None,
                           "spot": (spot if isinstance(spot, str) else list(spot)) if am else None,
                           "yn_n": float(yn_n),
                           "equalize": equalize, "screening": SCREENINGS.get(screening, f"halftone.dither({screening!r}) per plate"),
                           "screening_pass": "banded (halftone.press.screening)" if fused else "step by step",
                           "plate_compression": plate_compression,
                           "plate_format": "1-bit TIFF, WhiteIsZero (bit 1 = ink), PageName = the ink, "
                                           f"{PLATE_TIFF_COMPRESSION[plate_compression]}",
                           "upsampling": "nearest",
                           "separation": separation, "intent": intent if separation in ("model", "icc") else None,
                           "tone_linearisation": curves is not None,
                           "printer_model": "Neugebauer + Yule-Nielsen, " + (
                               PRIMARY_SOURCE if profile is None else
                               "primaries from the ICC profile (absolute colorimetric, 8-bit Lab through "
                               "LittleCMS)"),
                           "ink_overlap": ink_overlap.describe()},
            "profile": None if profile is None else {
                **icc.profile_info(icc_profile), "black_point_compensation": bool(black_point_compensation),
                "primaries_lab_d50": {n: [round(float(v), 2) for v in lab] for n, lab in zip(
                    ("paper", "C", "M", "Y", "K", "CM", "CY", "MY", "CMY"),
                    xyz_d65_to_lab_d50(primaries[[0, 8, 4, 2, 1, 12, 10, 6, 14]]))}},
            "separation": ink,
            "screening": screening_info(dpi, lpi, angles, spot) if screening == "am" else {"method": screening},
            "tone_curves": None if curves is None else {c.plate: c.as_dict() for c in curves},
            "ink": {
                "definitions": {"area_touched": "fraction of device pixels inked on the plate (Ghostscript's "
                                                "inkcov)",
                                "mean_ink": "mean contone coverage of the separation (ink_cov)",
                                "max_total, mean_total": "total C+M+Y+K of the separation per pixel"},
                "area_touched": area,
                "mean_ink": {n: float(mean_ink[i]) for i, n in enumerate(PLATE_NAMES)},
                "max_total": max_total,
                "mean_total": mean_total,
                "limit_report": {key: ink[key] for key in ("ink_limit", "pixels", "pixels_over_limit",
                                                           "max_total_after") if key in ink},
            },
            "color_error": {"metric": "CIEDE2000, original vs preview, at preview resolution (sRGB, D65)",
                            "subsample": (f"one pixel at a seeded random place in each {k} x {k} block"
                                          if k > 1 else "every pixel"),
                            **_stats(de)},
            "color_error_media_relative": {
                "metric": "CIEDE2000, original vs preview with the paper mapped back to display white "
                          "(XYZ scaled by white / paper), the relative intent's yardstick", **_stats(de_rel)},
            "color_error_contone": {
                "metric": "CIEDE2000, separated image (after equalisation) vs the printer model's contone "
                          "colour of its separation (no screening), media-relative for the relative intent: "
                          "the separation and gamut-mapping error without the halftone's texture",
                **_stats(de_contone)},
            "color_error_soft_proof": None if de_proof is None else {
                "metric": "CIEDE2000, original vs the ICC profile's own rendering of the separation "
                          "(soft-proof.png: LittleCMS, absolute colorimetric, no screening)", **_stats(de_proof)},
            "render": render_info,
            "files": list(names),
            "time_s": times,
        }

        say("write")
        t = time.perf_counter()
        for job in writes:
            job.result()
        times["write"] = time.perf_counter() - t  # what remained of the encoding after the compare
        times["total"] = time.perf_counter() - t_all
        with open(stage / "report.json", "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2)
            fh.write("\n")
        if not outdir.exists():
            os.rename(stage, outdir)
        else:
            _protected(final, protect)
            for name in names:
                os.replace(stage / name, outdir / name)
            os.rmdir(stage)
    except BaseException:
        for w in writers:
            w.abort()
        pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(stage, ignore_errors=True)
        raise
    pool.shutdown(wait=True)
    return report
