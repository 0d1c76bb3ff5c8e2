"""The ``colorproc`` command: convert images between colour spaces and equalise their luminance.

Bad input (unreadable file, bad option, a space that cannot be written to the chosen format) prints one
line, ``colorproc: error: ...``, and exits with status 2. The input file is never overwritten and every
output is written atomically.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

from ._memory import with_small_pages

__all__ = ["main", "ENCODED_RANGES", "encode_channels", "decode_channels"]

#: How each space's channels are mapped to [0, 1] for integer files: value -> (value - lo) / (hi - lo).
#: Written to 16-bit PNG or TIFF these keep 1.5e-5 of the range; ``--float`` TIFF keeps the values.
ENCODED_RANGES: dict[str, tuple[tuple[float, float], ...]] = {
    "rgb": ((0, 1), (0, 1), (0, 1)),
    "linear_rgb": ((0, 1), (0, 1), (0, 1)),
    "cmy": ((0, 1), (0, 1), (0, 1)),
    "cmyk": ((0, 1), (0, 1), (0, 1), (0, 1)),
    "hsi": ((0, 1), (0, 1), (0, 1)),
    "yiq": ((0, 1), (-0.596, 0.596), (-0.523, 0.523)),
    "xyz": ((0, 0.95046), (0, 1), (0, 1.08906)),
    "xyy": ((0, 1), (0, 1), (0, 1)),
    "lab": ((0, 100), (-128, 127), (-128, 127)),
}

_EPILOG = """\
examples:
  colorproc convert photo.jpg photo-hsi.png --to hsi
      H, S, I as the R, G, B of a 16-bit PNG (each in [0, 1])
  colorproc convert photo.jpg photo-lab.tif --to lab --float
      L*, a*, b* as stored values in a 32-bit float TIFF
  colorproc convert photo.jpg sep.tif --to cmyk --gcr 0.8 --ink-limit 3.0
      a CMYK TIFF with 80 %% grey-component replacement and 300 %% total ink
  colorproc convert photo.png planes.png --to yiq --planes
      one grey file per channel: planes-Y.png, planes-I.png, planes-Q.png
  colorproc equalize dark.jpg bright.jpg --space yiq
      histogram equalisation of Y only (hue kept)
  colorproc equalize --demo demo-equalized.png
      equalise the bundled demo photograph (scikit-image's coffee, CC0)

channel encoding for integer files (value -> file, 0..1 of the file's range):
  rgb, linear_rgb, cmy, cmyk, hsi, xyy : as they are (H is a fraction of a turn)
  yiq : Y; (I + 0.596) / 1.192; (Q + 0.523) / 1.046
  xyz : X / 0.95046; Y; Z / 1.08906
  lab : L* / 100; (a* + 128) / 255; (b* + 128) / 255
  cmyk is written as a separated (CMYK) TIFF or JPEG; use --float to keep exact, unscaled values.
exit status: 0 success, 2 bad input or options (one line on stderr), 1 internal error.
"""


class _UsageError(Exception):
    pass


def encode_channels(values: np.ndarray, space: str) -> np.ndarray:
    """Map a space's values to [0, 1] by :data:`ENCODED_RANGES` (for writing integer files)."""
    ranges = np.asarray(ENCODED_RANGES[space], dtype=np.float64)
    return (values - ranges[:, 0]) / (ranges[:, 1] - ranges[:, 0])


def decode_channels(encoded: np.ndarray, space: str) -> np.ndarray:
    """Inverse of :func:`encode_channels`."""
    ranges = np.asarray(ENCODED_RANGES[space], dtype=np.float64)
    return encoded * (ranges[:, 1] - ranges[:, 0]) + ranges[:, 0]


def _parser() -> argparse.ArgumentParser:
    from .convert import SPACES
    from .exposure import EQUALIZE_SPACES

    p = argparse.ArgumentParser(
        prog="colorproc",
        description="Convert images between colour models and equalise their luminance.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def common(sp):
        sp.add_argument("input", nargs="?", metavar="IN", help="input image (PNG, JPEG, TIFF, BMP, WebP, camera RAW)")
        sp.add_argument("output", nargs="?", metavar="OUT", help="output image; its extension chooses the format")
        sp.add_argument("--demo", action="store_true", help="use the bundled demo photograph as input (then give only OUT)")
        sp.add_argument("--bit-depth", type=int, choices=(8, 16), help="bits per sample of the output (default: 16 for PNG/TIFF, 8 for JPEG/BMP/WebP)")
        sp.add_argument("--no-overwrite", action="store_true", help="refuse to replace an existing output file")
        sp.add_argument("--raw-demosaic", default="AHD", help="demosaic algorithm for camera RAW input (default AHD)")
        sp.add_argument("--max-pixels", type=int, default=None, help="decompression-bomb limit in pixels (default 178956970; 0 = none)")
        sp.add_argument("--quiet", action="store_true", help="print nothing on success")

    c = sub.add_parser("convert", help="convert to another colour space", epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    common(c)
    c.add_argument("--to", required=True, metavar="SPACE", help=f"target space: {', '.join(SPACES)}")
    c.add_argument("--from", dest="source", metavar="SPACE", default=None,
                   help="space of the input's values (default: rgb, or linear_rgb for camera RAW)")
    c.add_argument("--gcr", type=float, default=None, help="CMYK: grey-component replacement 0..1 (default 1)")
    c.add_argument("--ink-limit", type=float, default=None, help="CMYK: total ink limit, e.g. 3.0 for 300%%")
    c.add_argument("--float", dest="float_out", action="store_true", help="write exact values as a 32-bit float TIFF")
    c.add_argument("--planes", action="store_true", help="write one grey file per channel (OUT-<channel>.ext)")

    e = sub.add_parser("equalize", aliases=["equalise"], help="histogram-equalise the luminance",
                       epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    common(e)
    e.add_argument("--space", default="yiq", help=f"channel to equalise: {', '.join(EQUALIZE_SPACES)} (default yiq)")
    e.add_argument("--method", default="global", help="global or clahe (default global)")
    e.add_argument("--gamut", default="scale", help="scale, clip or none (default scale)")
    e.add_argument("--bins", type=int, default=256, help="histogram levels (default 256)")
    e.add_argument("--clip-limit", type=float, default=0.01, help="CLAHE contrast limit (default 0.01)")
    e.add_argument("--tiles", type=int, default=8, help="CLAHE tiles per axis (default 8)")
    return p


def _paths(args):
    if args.demo:
        if args.output is not None:
            raise _UsageError("with --demo give only OUT (the demo photograph is the input)")
        if args.input is None:
            raise _UsageError("missing OUT")
        return None, args.input
    if args.input is None or args.output is None:
        raise _UsageError("expected IN and OUT (or --demo OUT)")
    return args.input, args.output


def _read(args, src):
    from . import io

    if src is None:
        import skimage.data

        return io.ImageData(
            pixels=skimage.data.coffee().astype(np.float32) / np.float32(255), path="<demo: coffee>",
            format="PNG", bit_depth=8, layout="rgb", encoding="srgb",
        )
    max_pixels = args.max_pixels
    if max_pixels == 0:
        max_pixels = None
    elif max_pixels is None:
        max_pixels = io.DEFAULT_MAX_PIXELS
    return io.read_image(src, raw_demosaic=args.raw_demosaic, max_pixels=max_pixels)


def _as_rgb(data) -> np.ndarray:
    px = data.pixels
    if data.layout == "grey":
        return np.repeat(px[..., None], 3, axis=-1)
    if data.layout == "rgb":
        return px
    raise _UsageError(f"{data.path}: a {data.layout.upper()} image cannot be used as RGB input here")


def _write(args, out, image, *, mode=None, bit_depth=None, protect=(), dpi=None, icc=None):
    from . import io

    ext = os.path.splitext(out)[1].lower()
    if bit_depth is None:
        bit_depth = 16 if ext in (".png", ".tif", ".tiff") else 8
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", io.ClippingWarning)
        io.write_image(out, image, bit_depth=bit_depth, mode=mode, protect=protect,
                       overwrite=not args.no_overwrite, dpi=dpi, icc_profile=icc)
    for w in caught:
        if issubclass(w.category, io.ClippingWarning):
            print(f"colorproc: warning: {out}: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _cmd_convert(args) -> list[str]:
    from .convert import CHANNELS, _space, convert

    src, out = _paths(args)
    data = _read(args, src)
    source = _space(args.source, "--from") if args.source else ("linear_rgb" if data.encoding == "linear" else "rgb")
    target = _space(args.to, "--to")
    if data.layout == "cmyk" and args.source is None:
        source = "cmyk"
    px = data.pixels if source == "cmyk" else _as_rgb(data) if source in ("rgb", "linear_rgb") else data.pixels
    options = {}
    if args.gcr is not None:
        options["gcr"] = args.gcr
    if args.ink_limit is not None:
        options["ink_limit"] = args.ink_limit
    if options and target != "cmyk":
        raise _UsageError("--gcr and --ink-limit apply only to --to cmyk")
    values = convert(px, source, target, **options)
    protect = [src] if src else []
    written = []
    if args.float_out:
        ext = os.path.splitext(out)[1].lower()
        if ext not in (".tif", ".tiff"):
            raise _UsageError(f"{out}: --float writes a 32-bit float TIFF; name the output .tif or .tiff")
        if args.planes:
            raise _UsageError("--float and --planes cannot be combined")
        _write(args, out, values.astype(np.float32), bit_depth=32, protect=protect,
               mode="cmyk" if target == "cmyk" else None, dpi=data.dpi)
        return [out]
    encoded = encode_channels(values, target)
    if args.planes:
        base, ext = os.path.splitext(out)
        for i, name in enumerate(CHANNELS[target]):
            tag = name.replace("*", "").replace("'", "")
            if target in ("xyy",) and name in ("y", "Y"):
                tag = {"y": "y", "Y": "Ylum"}[name]
            path = f"{base}-{tag}{ext}"
            _write(args, path, encoded[..., i], bit_depth=args.bit_depth, protect=protect, dpi=data.dpi)
            written.append(path)
        return written
    if target == "cmyk":
        _write(args, out, encoded, mode="cmyk", bit_depth=args.bit_depth, protect=protect, dpi=data.dpi)
    else:
        icc = data.icc_profile if target == "rgb" and source == "rgb" else None
        _write(args, out, encoded, mode="rgb", bit_depth=args.bit_depth, protect=protect, dpi=data.dpi, icc=icc)
    return [out]


def _cmd_equalize(args) -> list[str]:
    from .exposure import equalize

    src, out = _paths(args)
    data = _read(args, src)
    if data.encoding == "linear":
        from .transfer import linear_to_srgb

        px = linear_to_srgb(data.pixels)  # equalisation works on the encoded signal
    elif data.layout in ("grey", "rgb"):
        px = data.pixels
    else:
        raise _UsageError(f"{data.path}: cannot equalise a {data.layout.upper()} image; convert it to RGB first")
    result, report = equalize(px, args.space, method=args.method, gamut=args.gamut, bins=args.bins,
                              clip_limit=args.clip_limit, tiles=args.tiles, return_report=True)
    _write(args, out, result, bit_depth=args.bit_depth, protect=[src] if src else [], dpi=data.dpi,
           icc=data.icc_profile if data.encoding == "srgb" else None)
    if not args.quiet:
        print(f"{out}: equalised {report.space.upper()} ({report.method}); "
              f"{100 * report.fraction_out_of_gamut:.1f} % of pixels left the gamut ({report.gamut})")
    return [out]


@with_small_pages
def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from .errors import ColorprocError

    parser = _parser()
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    try:
        if args.command == "convert":
            written = _cmd_convert(args)
        else:
            written = _cmd_equalize(args)
    except (_UsageError, ColorprocError, ValueError, TypeError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"colorproc: error: {msg}", file=sys.stderr)
        if args.debug:
            raise
        return 2
    except KeyboardInterrupt:
        print("colorproc: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug of ours: one line unless --debug
        if args.debug:
            raise
        print(f"colorproc: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)",
              file=sys.stderr)
        return 1
    if not args.quiet and args.command == "convert":
        print(f"wrote {', '.join(written)} ({time.perf_counter() - t0:.2f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
