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

from .commands import (INK_LIMIT_HELP, PRINT_DEFAULTS, STDIO, Parser, UsageError as _UsageError, add_max_memory, add_output_option,
                       ink_limit_percent, max_memory, output_of, run, standard_streams)
from .memory import with_small_pages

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
      L*, a*, b* as stored values in a 32-bit float CIELab TIFF (read back as Lab without --from)
  colorproc convert photo.jpg sep.tif --to cmyk --gcr 0.8 --ink-limit 300
      a CMYK TIFF with 80 % grey-component replacement and 300 % total ink
  colorproc convert photo-lab.png back.png --from lab --to rgb
      read a 16-bit file written by --to lab back (its channel encoding is undone)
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
  --from SPACE reads an 8/16-bit file by the same encoding (a float TIFF as stored values).
exit status: 0 success, 2 bad input or options (one line on stderr), 1 internal error, 130 Ctrl-C,
  143 SIGTERM (what was half written is removed first).
"""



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

    p = Parser(
        prog="colorproc",
        description="Convert images between colour models and equalise their luminance.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks (bad input still exits with status 2)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def common(sp):
        sp.add_argument("input", nargs="?", metavar="IN",
                        help="input image (PNG, JPEG, TIFF, BMP, WebP, camera RAW; - reads standard input, any of them but RAW)")
        sp.add_argument("output", nargs="?", metavar="OUT", help="output image; its extension chooses the format "
                        "(- writes standard output: PNG, or TIFF for CMYK and --float)")
        add_output_option(sp, "output image, instead of OUT")
        sp.add_argument("--demo", action="store_true", help="use the bundled demo photograph as input (then give only OUT)")
        sp.add_argument("--bit-depth", type=int, choices=(8, 16), help="bits per sample of the output (default: 16 for PNG/TIFF, 8 for JPEG/BMP/WebP)")
        sp.add_argument("--no-overwrite", action="store_true", help="refuse to replace an existing output file")
        sp.add_argument("--raw-demosaic", default="AHD", help="demosaic algorithm for camera RAW input (default AHD)")
        sp.add_argument("--max-pixels", type=int, default=None, help="decompression-bomb limit in pixels (default 178956970; 0 = none)")
        add_max_memory(sp)
        sp.add_argument("--quiet", action="store_true", help="print nothing on success")

    c = sub.add_parser("convert", help="convert to another colour space", epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    common(c)
    c.add_argument("--to", required=True, metavar="SPACE", help=f"target space: {', '.join(SPACES)}")
    c.add_argument("--from", dest="source", metavar="SPACE", default=None,
                   help="space of the input's values (default: rgb, or linear_rgb for camera RAW)")
    c.add_argument("--gcr", type=float, default=None,
                   help=f"CMYK: grey-component replacement 0..1 (default {PRINT_DEFAULTS['gcr']:g}; 1: K = min(C, M, Y))")
    c.add_argument("--ink-limit", type=float, default=None,
                   help=f"CMYK: {INK_LIMIT_HELP}; default {PRINT_DEFAULTS['ink_limit_percent']:g} (400: none)")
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
    output = output_of(args)
    if args.demo:  # the one positional argument is OUT
        if args.input is not None and output is not None:
            raise _UsageError("with --demo give only OUT (the demo photograph is the input)")
        if args.input is None and output is None:
            raise _UsageError("missing OUT")
        return None, output if output is not None else args.input
    if args.input is None or output is None:
        raise _UsageError("expected IN and OUT (or -o OUT; or --demo OUT)")
    return args.input, output


#: Bytes a command holds at its peak per pixel (the decoded image and its float pixels, the output
#: codes; a conversion's temporaries are a band's): measured peak resident memory at 4000^2 pixels
#: (convert to CIELAB 26, to CMYK 28) and at 1000^2 to 4000^2 for every equalisation (the largest,
#: in CIELAB or by CLAHE, 98), rounded up.
CONVERT_BYTES_PER_PIXEL = 32
EQUALIZE_BYTES_PER_PIXEL = 110


def _check_job(args, src, doing: str, per_pixel: int) -> None:
    from .io import check_image_job

    check_image_job(src, doing, per_pixel, max_memory(args), "split the image")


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
    try:
        return io.read_image(src, raw_demosaic=args.raw_demosaic, max_pixels=max_pixels, max_memory=max_memory(args))
    except io.ImageFileError as exc:
        msg = str(exc)
        if "pass max_pixels=None" not in msg:
            raise
        raise _UsageError(msg.replace("pass max_pixels=None", "give --max-pixels 0")) from None


def _as_rgb(data) -> np.ndarray:
    px = data.pixels
    if data.layout == "grey":
        return np.repeat(px[..., None], 3, axis=-1)
    if data.layout == "rgb":
        return px
    raise _UsageError(f"{data.path}: a {data.layout.upper()} image cannot be used as RGB input here")


def _write(args, out, image, *, mode=None, bit_depth=None, protect=(), dpi=None, icc=None, label=None):
    """Write ``out``; warnings name ``label`` (the final name when ``out`` is a staged temporary)."""
    from . import io

    if label is None:
        label = "<stdout>" if getattr(args, "piped", False) else out

    ext = os.path.splitext(out)[1].lower()
    if bit_depth is None:
        bit_depth = 16 if ext in (".png", ".tif", ".tiff") else 8
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", io.ClippingWarning)
        try:
            io.write_image(out, image, bit_depth=bit_depth, mode=mode, protect=protect,
                           overwrite=not args.no_overwrite or out != label, dpi=dpi, icc_profile=icc)
        except io.ImageFileError as exc:
            if out == label:
                raise
            raise io.ImageFileError(label, exc.problem) from None
    for w in caught:
        if issubclass(w.category, io.ClippingWarning):
            msg = str(w.message).replace(str(out), str(label))
            print(f"colorproc: warning: {msg if msg.startswith(str(label)) else f'{label}: {msg}'}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _source_pixels(data, source: str) -> np.ndarray:
    """The input's values in the ``--from`` space: channels checked, an integer file's encoding undone."""
    from .convert import CHANNELS

    if source in ("rgb", "linear_rgb"):
        return _as_rgb(data)
    need = len(CHANNELS[source])
    px = data.pixels
    if px.ndim != 3 or px.shape[2] != need:
        raise _UsageError(f"{data.path}: --from {source} needs {need} channels, the file has a "
                          f"{data.layout.upper()} image")
    if not data.float_samples:  # an integer file: written by encode_channels
        px = decode_channels(px, source).astype(px.dtype, copy=False)
    return px


def _cmd_convert(args, src, out) -> list[str]:
    from .convert import CHANNELS, _space, convert
    from .io import WRITE_FORMATS
    from .outputs import check_output, staged_outputs

    _check_job(args, src, "converting", CONVERT_BYTES_PER_PIXEL)
    data = _read(args, src)
    source = _space(args.source, "--from") if args.source else ("linear_rgb" if data.encoding == "linear" else "rgb")
    target = _space(args.to, "--to")
    if args.source is None and data.layout in ("cmyk", "lab"):
        source = data.layout  # a CMYK file, or a float CIELab TIFF (as --to lab --float writes)
    px = _source_pixels(data, source)
    options = {}
    if args.gcr is not None:
        options["gcr"] = args.gcr
    if args.ink_limit is not None:
        options["ink_limit"] = ink_limit_percent(args.ink_limit)
    if options and target != "cmyk":
        raise _UsageError("--gcr and --ink-limit apply only to --to cmyk")
    if target == "cmyk":  # the print defaults of every command
        options.setdefault("gcr", PRINT_DEFAULTS["gcr"])
        options.setdefault("ink_limit", PRINT_DEFAULTS["ink_limit_percent"] / 100.0)
    ext = os.path.splitext(out)[1].lower()
    if args.float_out:
        if ext not in (".tif", ".tiff"):
            raise _UsageError(f"{out}: --float writes a 32-bit float TIFF; name the output .tif or .tiff")
        if args.planes:
            raise _UsageError("--float and --planes cannot be combined")
    elif target == "cmyk" and not args.planes and WRITE_FORMATS.get(ext) not in ("TIFF", "JPEG"):
        raise _UsageError(f"{out}: a CMYK image is written as TIFF or JPEG; name the output .tif or .jpg")
    protect = [src] if src else []
    if args.planes:
        base = os.path.splitext(out)[0]
        paths = []
        for name in CHANNELS[target]:
            tag = name.replace("*", "").replace("'", "")
            if target in ("xyy",) and name in ("y", "Y"):
                tag = {"y": "y", "Y": "Ylum"}[name]
            paths.append(f"{base}-{tag}{ext}")
    else:
        paths = [out]
    for path in paths:  # every name checked before anything is computed or written
        check_output(path, protect=protect, overwrite=not args.no_overwrite)
    bits = 32 if args.float_out else args.bit_depth or (16 if ext in (".png", ".tif", ".tiff") else 8)
    if bits == 16 and WRITE_FORMATS.get(ext) not in ("PNG", "TIFF"):
        raise _UsageError(f"{out}: --bit-depth 16 needs a PNG or TIFF output")
    label = f"{os.path.splitext(out)[0]}-*{ext}" if args.planes else out
    encoded = _convert_bands(data, px, source, target, options, bits, label)
    if args.float_out:
        _write(args, out, encoded, bit_depth=32, protect=protect,
               mode={"cmyk": "cmyk", "lab": "lab"}.get(target), dpi=data.dpi)
        return [out]
    if args.planes:  # all the planes or none, and no existing file touched unless all are written
        with staged_outputs(paths, protect=protect, overwrite=not args.no_overwrite) as tmp:
            for i, path in enumerate(paths):
                _write(args, tmp[path], encoded[..., i], bit_depth=bits, protect=protect, dpi=data.dpi,
                       label=path)
        return paths
    if target == "cmyk":
        _write(args, out, encoded, mode="cmyk", bit_depth=bits, protect=protect, dpi=data.dpi)
    else:
        icc = data.icc_profile if target == "rgb" and source == "rgb" else None
        _write(args, out, encoded, mode="rgb", bit_depth=bits, protect=protect, dpi=data.dpi, icc=icc)
    return [out]


#: Pixels converted at a time: the conversion's float temporaries are a band's, not the image's.
BAND_PIXELS = 1 << 20


def _convert_bands(data, px, source: str, target: str, options: dict, bits: int, out: str) -> np.ndarray:
    """``px`` converted from ``source`` to ``target`` in bands of rows (:data:`BAND_PIXELS`), each
    band encoded (:func:`encode_channels`) and quantised to ``bits`` as :func:`colorproc.write_image`
    would quantise the whole (32: float32 values as they are): the same codes, with a band's
    temporaries instead of the image's. One warning for the values clipped, naming ``out``."""
    from .convert import convert
    from .io import ClippingWarning, _quantise

    H = px.shape[0]
    rows = max(1, BAND_PIXELS // max(1, px.shape[1]))
    result, clipped = None, 0
    for a in range(0, H, rows):
        band = px[a:a + rows]
        values = convert(band, source, target, **options)
        if not np.isfinite(values).all():  # finite samples, but too large for the conversion's arithmetic
            big = float(np.nanmax(np.abs(np.where(np.isfinite(band), band, 0))))
            raise _UsageError(f"{data.path}: samples up to {big:.3g} overflow in the conversion to {target}; "
                              f"expected {source} values of the usual range")
        if bits == 32:
            q = values.astype(np.float32, copy=False)
        else:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ClippingWarning)
                q = _quantise(encode_channels(values, target), bits, out, stacklevel=2)
            clipped += sum(w.message.count for w in caught if issubclass(w.category, ClippingWarning))
        if result is None:
            result = np.empty((H,) + q.shape[1:], q.dtype)
        result[a:a + rows] = q
    if clipped:
        print(f"colorproc: warning: {out}: {clipped} of {result.size} values were more than half a step outside "
              f"[0, 1] and were clipped to write {bits}-bit data", file=sys.stderr)
    return result


def _cmd_equalize(args, src, out) -> list[str]:
    from .exposure import equalize

    _check_job(args, src, "equalising", EQUALIZE_BYTES_PER_PIXEL)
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
    if not args.quiet:  # on stderr when the image goes to standard output
        piped = getattr(args, "piped", False)
        print(f"{'<stdout>' if piped else out}: equalised {report.space.upper()} ({report.method}); "
              f"{100 * report.fraction_out_of_gamut:.1f} % of pixels left the gamut ({report.gamut})",
              file=sys.stderr if piped else sys.stdout)
    return [out]


@with_small_pages
def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from .errors import ColorprocError

    def body(args):
        t0 = time.perf_counter()
        given, output = _paths(args)
        if output == STDIO and getattr(args, "planes", False):
            raise _UsageError("--planes writes one file per channel; give OUT, not - (standard output)")
        suffix = ".tif" if getattr(args, "float_out", False) or getattr(args, "to", None) == "cmyk" else ".png"
        args.piped = output == STDIO
        with standard_streams(given, output, suffix) as (src, out):
            written = (_cmd_convert if args.command == "convert" else _cmd_equalize)(args, src, out)
        if not args.quiet and args.command == "convert" and output != STDIO:
            print(f"wrote {', '.join(written)} ({time.perf_counter() - t0:.2f} s)")
        return 0

    return run("colorproc", _parser(), body, argv, bad_input=(ColorprocError,))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
