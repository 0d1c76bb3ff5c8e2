"""The ``halftone`` command (also ``python -m halftone``): halftone an image file by any method of the package.

``halftone IN OUT --method floyd-steinberg [--serpentine] [--linear] [--levels N]``;
``halftone IN OUT --palette COLOURS [--space linear|lab]`` dithers the colour image to a palette
(:mod:`halftone.palette`; an image file of the colours or ``#rrggbb,...``);
``halftone IN OUT --method cmyk-am --lpi 150 --dpi 1200`` (or ``cmyk-fm``, FM blue noise;
``cmyk-fm-ed``, FM error diffusion) separates the image into CMYK (:func:`halftone.press.pipeline.separate`,
``--gcr``, ``--ink-limit``), takes it to be at ``--ppi`` (default: the file's resolution when 100 ppi or more, else 150),
upsamples it to ``--dpi`` and screens the four plates (``--angles``, ``--spot``); they are written as
four 1-bit TIFF files at the device dpi beside OUT (``OUT`` = ``plates.tif`` gives ``plates-C.tif`` ..
``plates-K.tif``). ``--list`` prints every method. Colour input is halftoned as its grey (Rec. 709 luma of the encoded
values; linear-light RAW input is encoded to sRGB first). Bi-level output is written as a 1-bit PNG or
TIFF (CCITT Group 4), more levels as 8-bit grey. Bad input prints one line, ``halftone: error: ...``,
and exits with status 2; the input file is never overwritten and the output is written atomically.
"""

from __future__ import annotations

import argparse

import numpy as np

from colorproc.commands import (INK_LIMIT_HELP, MIN_PRINT_PPI, PRINT_DEFAULTS, input_ppi, STDIO, Parser, catalog_lines, UsageError as _UsageError, add_max_memory, add_output_option,
                                ink_limit_percent, max_memory, output_of, run, standard_streams)
from colorproc.cie import REC709_LUMA as _LUMA
from colorproc.memory import with_small_pages

__all__ = ["main"]

def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="halftone", description="Halftone an image file by any method of the package.",
               formatter_class=argparse.RawDescriptionHelpFormatter,
               epilog="examples:\n"
                      "  halftone photo.png dots.png\n"
                      "      Floyd-Steinberg error diffusion, a 1-bit PNG\n"
                      "  halftone photo.png dots.tif --method ostromoukhov --linear\n"
                      "      Ostromoukhov's variable coefficients in linear light, a Group 4 TIFF\n"
                      "  halftone photo.png ordered.png --method bayer8 --levels 4\n"
                      "      8x8 Bayer ordered dither to four grey levels\n"
                      "  halftone photo.png eink.png --palette '#000000,#ffffff,#c81e1e'\n"
                      "      Floyd-Steinberg to a three-ink e-paper palette, in linear light\n"
                      "  halftone photo.jpg plates.tif --method cmyk-am --lpi 150 --dpi 1200\n"
                      "      four AM plates plates-C.tif .. plates-K.tif\n"
                      "  halftone --list\n"
                      "      every method with a line on what it does and its other names")
    p.add_argument("input", nargs="?", help="image file to read (PNG, JPEG, TIFF, BMP, WebP, RAW; - reads "
                   "standard input)")
    p.add_argument("output", nargs="?", help="file to write (.png, .tif: 1-bit when bi-level; - writes a PNG to "
                   "standard output)")
    add_output_option(p, "file to write, instead of the positional output")
    p.add_argument("--method", "-m", default="floyd-steinberg", help="halftone method (see --list)")
    p.add_argument("--serpentine", action="store_true", help="error diffusion: alternate row direction")
    p.add_argument("--linear", action="store_true", help="error diffusion: diffuse in linear light")
    p.add_argument("--levels", type=int, default=2, help="output levels (default 2: black and white)")
    p.add_argument("--palette", metavar="COLOURS", default=None,
                   help="dither the colour image to these colours: an image file of them (its distinct "
                        "colours) or #rrggbb,#rrggbb,... (an error-diffusion kernel or a threshold map)")
    p.add_argument("--space", choices=("linear", "lab"), default="linear",  # used with --palette only
                   help="with --palette: compare colours and spread the error in linear light (default) or CIELAB")
    d = PRINT_DEFAULTS
    p.add_argument("--lpi", type=float, default=d["lpi"], help=f"cmyk-am: screen ruling (default {d['lpi']:g})")
    p.add_argument("--dpi", type=float, default=d["dpi"], help=f"cmyk-*: device resolution (default {d['dpi']:g})")
    p.add_argument("--ppi", type=float, default=None,
                   help=f"cmyk-*: input resolution (default: the file's when it is {MIN_PRINT_PPI:g} or more, "
                        f"else {d['ppi']:g})")
    p.add_argument("--angles", default="15,75,0,45", help="cmyk-am: C,M,Y,K screen angles in degrees")
    p.add_argument("--spot", default="round", help="cmyk-am: spot shape (round, euclidean, elliptical, line, diamond)")
    p.add_argument("--gcr", type=float, default=d["gcr"], help=f"cmyk-*: grey-component replacement 0..1 (default {d['gcr']:g})")
    p.add_argument("--ink-limit", type=float, default=d["ink_limit_percent"],
                   help=f"cmyk-*: {INK_LIMIT_HELP}; default {d['ink_limit_percent']:g}")
    add_max_memory(p)
    p.add_argument("--list", action="store_true", help="print every method, what it does and its other names, and exit")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    return p


CMYK_METHODS = ("cmyk-am", "cmyk-fm", "cmyk-fm-ed")
_CMYK_DESCRIPTIONS = ("four 1-bit CMYK plates, AM screens (--lpi, --angles, --spot)",
                      "four 1-bit CMYK plates, FM blue noise", "four 1-bit CMYK plates, FM error diffusion "
                      "(Ostromoukhov)")


def _method_list() -> str:
    """``--list``: one line per method, its description and aliases."""
    from . import method_catalog

    return catalog_lines(method_catalog() + [(m, d, ()) for m, d in zip(CMYK_METHODS, _CMYK_DESCRIPTIONS)])

#: The largest plate (device pixels) that the cmyk-* methods hold in memory.
MAX_PLATE_PIXELS = 400_000_000
#: Bytes the command holds at its peak per input pixel (dithering; the cmyk-* methods' page) and per
#: device pixel (the cmyk-* methods' upsampled coverages and plates): measured peak resident memory
#: at 1000^2 to 4000^2 input pixels, rounded up about 10 %.
BYTES_PER_PIXEL = 26
CMYK_BYTES_PER_PIXEL = 47
CMYK_BYTES_PER_DEVICE_PIXEL = 32


def _check_memory(args, what: str, estimate: float) -> None:
    from colorproc.memory import check_memory

    check_memory(estimate, max_memory(args), f"{args.input}: {what}", "lower the resolution")


def _run_cmyk(args, method: str) -> str:
    from pathlib import Path

    from .fm import screen_cmyk_fm
    from .press.pipeline import PLATE_NAMES, device_shape, load, separate, upsample
    from .press.plates import write_plate
    from .screens import screen_cmyk

    out = Path(args.output)
    if out.suffix.lower() not in (".tif", ".tiff"):
        raise _UsageError(f"{method}: the plates are 1-bit TIFF files; give OUT ending in .tif, got {args.output!r}")
    try:
        angles = [float(a) for a in str(args.angles).split(",")]
    except ValueError:
        raise _UsageError(f"--angles: expected 4 numbers like 15,75,0,45, got {args.angles!r}") from None
    if len(angles) != 4:
        raise _UsageError(f"--angles: expected 4 numbers (C, M, Y, K), got {args.angles!r}")
    if not 0 <= args.gcr <= 1:
        raise _UsageError(f"--gcr: must lie in [0, 1], got {args.gcr}")
    ink_limit = ink_limit_percent(args.ink_limit)
    from colorproc import read_image
    from colorproc.outputs import check_output, staged_outputs

    targets = [out.with_name(f"{out.stem}-{name}{out.suffix}") for name in PLATE_NAMES]
    for target in targets:  # every plate's name checked before anything is computed or written
        check_output(target, protect=[args.input])
    data = read_image(args.input, alpha="composite", max_memory=max_memory(args))
    ppi, _ = input_ppi(args.ppi, data.dpi)
    Hd, Wd = device_shape(data.pixels.shape, args.dpi, ppi)
    H, W = data.pixels.shape[:2]
    if Hd * Wd > MAX_PLATE_PIXELS:
        raise _UsageError(f"{Wd}x{Hd} device pixels per plate ({W}x{H} at "
                          f"{ppi:g} ppi to {args.dpi:g} dpi) is more than this command holds "
                          f"({MAX_PLATE_PIXELS:,}); print-preview screens in bands")
    _check_memory(args, f"{Wd} x {Hd} plates ({W} x {H} pixels at {ppi:g} ppi to {args.dpi:g} dpi)",
                  H * W * CMYK_BYTES_PER_PIXEL + Hd * Wd * CMYK_BYTES_PER_DEVICE_PIXEL)
    rgb = load(data)  # the file decoded once
    cmyk, _ = separate(rgb, gcr=args.gcr, ink_limit=ink_limit)
    device = upsample(cmyk, args.dpi, ppi)
    if method == "cmyk-am":
        plates = screen_cmyk(device, args.dpi, args.lpi, angles, args.spot, ink=True)
    else:
        plates = screen_cmyk_fm(device, "blue-noise" if method == "cmyk-fm" else "error-diffusion", ink=True)
    with staged_outputs(targets, protect=[args.input]) as tmp:  # the four plates or none
        for k, target in enumerate(targets):
            write_plate(tmp[str(target)], plates[..., k], float(args.dpi), "group4", PLATE_NAMES[k])
    return ", ".join(map(str, targets))


def _run(args) -> str:
    from colorproc import read_image, write_image

    from . import dither

    args.output = output_of(args)
    if not args.input or not args.output:
        raise _UsageError("give an input and an output file (or -o OUT; or --list)")
    method = str(args.method).strip().lower().replace("_", "-")
    if method in CMYK_METHODS:
        return _run_cmyk(args, method)
    from colorproc.io import check_image_job, encoded_srgb

    check_image_job(args.input, "halftoning", BYTES_PER_PIXEL, max_memory(args), "lower the resolution")
    data = read_image(args.input, alpha="composite", max_memory=max_memory(args))
    if data.encoding == "coverage":
        raise _UsageError(f"{args.input}: CMYK input is not supported; give a grey or RGB image")
    img = encoded_srgb(data)
    if args.palette is not None:
        return _run_palette(args, img, data.dpi)
    if args.space != "linear":
        raise _UsageError("--space is for --palette (grey error diffusion takes --linear)")
    if img.ndim == 3:
        img = (img[..., :3] @ _LUMA.astype(img.dtype)).astype(img.dtype)
    options = {}
    if args.serpentine:
        options["serpentine"] = True
    if args.linear:
        options["linear"] = True
    if args.levels != 2:
        options["levels"] = args.levels
    out = dither(np.clip(img, 0, 1), args.method, **options)
    if args.levels == 2:
        return write_image(args.output, out, mode="1bit", dpi=data.dpi, protect=[args.input])  # bool
    return write_image(args.output, out, bit_depth=8, dpi=data.dpi, protect=[args.input])


def _run_palette(args, img, dpi) -> str:
    """``--palette``: the colour image dithered to the palette, written in its colours (8-bit RGB)."""
    from colorproc import write_image

    from . import dither
    from .palette import read_palette

    if args.linear:
        raise _UsageError("--linear is not taken with --palette (--space linear, the default, is linear light)")
    if args.levels != 2:
        raise _UsageError("--levels is not taken with --palette (the palette's colours are the levels)")
    try:
        palette = read_palette(args.palette)
    except ValueError as exc:
        raise _UsageError(str(exc)) from None
    rgb = np.repeat(img[..., None], 3, axis=2) if img.ndim == 2 else img[..., :3]
    out = dither(np.clip(rgb, 0, 1), args.method, palette=palette, space=args.space,
                 serpentine=bool(args.serpentine))
    return write_image(args.output, out, bit_depth=8, dpi=dpi, protect=[args.input])


@with_small_pages
def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from colorproc import ColorprocError

    from . import METHODS

    def body(args):
        if args.list:
            print(_method_list())
            return 0
        output = output_of(args)
        if output == STDIO and str(args.method).strip().lower().replace("_", "-") in CMYK_METHODS:
            raise _UsageError("the cmyk-* methods write four plate files; give OUT, not - (standard output)")
        with standard_streams(args.input, output, ".png") as (args.input, args.output):
            args.output_option = None
            written = _run(args)
        if output != STDIO:
            print(f"wrote {written}")
        return 0

    return run("halftone", _parser(), body, argv, bad_input=(ColorprocError,))
