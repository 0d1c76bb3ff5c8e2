"""print-preview: from a photo, a RAW file or a 3D scene to CMYK plates and a simulated print.

``print-preview INPUT [-o OUTDIR] [options]`` runs :func:`halftone.press.pipeline.print_preview` on one
input; ``print-preview A B DIR/ --out-dir D [--jobs N]`` runs many (:mod:`halftone.press.batch`). Bad input
prints one line, ``print-preview: error: ...``, and exits with status 2, leaving nothing behind.
"""

from __future__ import annotations

import argparse
import os
import sys

from colorproc.commands import (INK_LIMIT_HELP, MIN_PRINT_PPI, PRINT_DEFAULTS, Parser, UsageError as _Usage, add_max_memory, ink_limit_percent,
                                on_forced_stop, run, stderr_is_terminal)

_EPILOG = """\
examples:
  print-preview demo -o demo-preview
      the bundled still-life scene (render3d), rendered and sent through the whole pipeline
  print-preview photo.jpg -o out --dpi 1200 --lpi 150 --ppi 300 --ink-limit 300 --gcr 0.8
  print-preview photo.png --angles 15,75,0,45 --spot euclidean --yn-n 2 --equalize lab
  print-preview shot.dng -o raw-preview                camera RAW, demosaiced by LibRaw
  print-preview scene.json --render-method zbuffer --print-width 120
  print-preview photo.png --separation naive        colorproc's GCR separation, ignoring the printer
  print-preview photo.png --intent absolute         keep absolute colours (paper not mapped to white)
  print-preview photo.png --profile press.icc --intent perceptual
      separate through an ICC output profile (LittleCMS) and simulate that printer's paper and inks;
      soft-proof.png shows the profile's own prediction
  print-preview photo.png --screening fm            stochastic (blue-noise FM) plates instead of AM
  print-preview poster.tif --ppi 100 --viewing-distance 1500     a poster, judged from 1.5 m
  print-preview a.jpg b.png photos/ --out-dir previews --jobs 2 --no-overwrite
  print-preview photos/ --out-dir previews --scheduler local      the batch on a local Dask cluster

Separation (default --separation model) inverts the printer model (ISO 12647-2 coated stock,
Yule-Nielsen --yn-n) with --gcr black generation and the --ink-limit on every pixel; --intent
relative (default) maps the display white to the paper. Each plate's screen is measured and
tone-linearised before screening (--no-linearize to skip), and the model weights the ink overprints
by how the screens' dots really overlap (--overlap demichel: by Demichel's random-overlap products);
report.json shows every tone curve, the ruling, angles and tone levels used, and the colour error:
S-CIELAB, the image and the simulated print as the eye sees them at --viewing-distance (the
separation alone and the per-pixel difference beside it). preview.png is the print as seen from
there (a flat tint looks flat); loupe.png shows the dots.

INPUT is an image (PNG, JPEG, TIFF, BMP, WebP), a camera RAW file, a scene (a JSON file, a mesh
file: OBJ, PLY, STL, OFF, glTF; a bundled scene name) or 'demo' (always the bundled demo: a folder
named demo is given as demo/). An image is taken to be at --ppi (default: its file's resolution
tag when that is 100 ppi or more, else 150): the preview has its size, the plates are dpi/ppi times
larger; a scene is rendered at --print-width millimetres (default: its camera's resolution) at
--ppi. Outputs in OUTDIR: report.html (the page to read), preview.png, loupe.png, the maps,
plate-C/M/Y/K.tif (1-bit, at --dpi), separation.tif (CMYK contone), report.json (and soft-proof.png
with --profile). Nothing is left in OUTDIR when a step fails.
With several inputs (or --out-dir) each gets OUTDIR/<name>-preview, a manifest records what is
done, an interrupted run resumes, and a failing input is reported without stopping the others.
"""


def _parser():
    p = Parser(prog="print-preview", description="Separate, screen and simulate the print of an image or scene.",
                epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("inputs", metavar="INPUT", nargs="+",
                   help="image, camera RAW, scene (JSON, OBJ, bundled name), 'demo', or a folder (batch)")
    p.add_argument("-o", "--outdir", metavar="OUTDIR", help="the output folder: one input's outputs (default: its "
                   "name + '-preview'), or with several inputs one sub-folder per input (default: previews)")
    p.add_argument("--out-dir", metavar="DIR", help="a batch into DIR, one sub-folder per input, even of one input")
    p.add_argument("--jobs", type=int, default=1, help="batch: parallel worker processes (default 1)")
    p.add_argument("--no-overwrite", action="store_true", help="skip an input whose output folder already holds its report.json (one input or a batch)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="batch on Dask: 'local' or a scheduler address")
    d = PRINT_DEFAULTS
    p.add_argument("--dpi", type=float, default=d["dpi"], help=f"device resolution (default {d['dpi']:g})")
    p.add_argument("--lpi", type=float, default=d["lpi"], help=f"screen ruling (default {d['lpi']:g})")
    p.add_argument("--ppi", type=float, default=None,
                   help="resolution of the input and the preview (default: the file's resolution tag when it is "
                        f"{MIN_PRINT_PPI:g} or more, else {d['ppi']:g})")
    p.add_argument("--gcr", type=float, default=d["gcr"], help=f"grey-component replacement 0..1 (default {d['gcr']:g})")
    p.add_argument("--ink-limit", type=float, default=d["ink_limit_percent"],
                   help=f"{INK_LIMIT_HELP}; default {d['ink_limit_percent']:g}")
    p.add_argument("--angles", default="15,75,0,45", help="screen angles C,M,Y,K in degrees (default 15,75,0,45)")
    p.add_argument("--spot", default="round", help="spot shape: round, euclidean, elliptical, line, diamond")
    p.add_argument("--yn-n", type=float, default=1.7, help="Yule-Nielsen exponent (default 1.7)")
    p.add_argument("--equalize", choices=("yiq", "hsi", "lab"), help="luminance equalisation before separation")
    p.add_argument("--viewing-distance", type=float, metavar="MM", default=d["viewing_distance_mm"],
                   help="distance the print is seen from, in millimetres, for the S-CIELAB colour error and the "
                        f"preview (default {d['viewing_distance_mm']:g}: a print held in the hand; a poster: 1000 "
                        "or more)")
    p.add_argument("--separation", choices=("model", "naive"), default="model",
                   help="model: invert the printer model (default); naive: colorproc's GCR model")
    p.add_argument("--intent", choices=("relative", "absolute", "perceptual"), default="relative",
                   help="rendering intent of the separation (default relative: white -> paper; perceptual "
                        "with --profile only)")
    p.add_argument("--profile", metavar="FILE.icc", help="separate through this CMYK ICC output profile "
                   "(LittleCMS) instead of the printer model, and soft-proof with it")
    p.add_argument("--bpc", action="store_true", help="with --profile: black-point compensation")
    p.add_argument("--no-linearize", action="store_true", help="do not tone-linearise the screens")
    p.add_argument("--overlap", choices=("screen", "demichel"), default="screen",
                   help="ink-overlap model: measured on the screens (default) or Demichel's random overlap")
    p.add_argument("--screening", default="am", help="am (default), fm (blue noise), fm-ed (error diffusion) "
                                                      "or any halftone method (halftone --list)")
    p.add_argument("--plate-compression", choices=("deflate", "group4", "packbits", "none"), default="deflate",
                   help="compression of the 1-bit plate TIFFs (default deflate)")
    p.add_argument("--render-method", default="auto", help="scenes: render3d method (default auto)")
    p.add_argument("--print-width", type=float, metavar="MM", help="scenes: print width in millimetres")
    p.add_argument("--render-target-error", type=float, metavar="E",
                   help="scenes: sample the render until its estimated relative RMSE is at most E (e.g. 0.02)")
    p.add_argument("--render-time-budget", type=float, metavar="SECONDS",
                   help="scenes: sample the render for at most about this long")
    p.add_argument("--max-device-pixels", type=int, metavar="N", help="largest plate in device pixels (default "
                   "4294967296 when screened in bands, 268435456 when held whole)")
    p.add_argument("--allow-path", action="append", default=[], metavar="DIR",
                   help="scenes: a folder outside the scene's own that the files it names may be in (repeatable)")
    add_max_memory(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--debug", action="store_true", help="show tracebacks (bad input still exits with status 2)")
    return p


def _angles(text):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise _Usage(f"--angles: expected 4 comma-separated numbers (C,M,Y,K), got {text!r}") from None
    if len(vals) != 4 or not all(v == v and abs(v) != float("inf") for v in vals):
        raise _Usage(f"--angles: expected 4 comma-separated numbers (C,M,Y,K), got {text!r}")
    return vals


def _options(args, angles) -> dict:
    if args.intent == "perceptual" and not args.profile:
        raise _Usage("--intent perceptual needs --profile FILE.icc (the profile's perceptual table); the printer "
                     "model separates relative or absolute")
    if args.max_device_pixels is not None and args.max_device_pixels < 1:
        raise _Usage(f"--max-device-pixels: must be a positive number of pixels, got {args.max_device_pixels}")
    return dict(dpi=args.dpi, lpi=args.lpi, ppi=args.ppi, gcr=args.gcr, ink_limit=ink_limit_percent(args.ink_limit),
                angles=angles, spot=args.spot, yn_n=args.yn_n, equalize=args.equalize,
                separation=args.separation, intent=args.intent, linearize_tone=not args.no_linearize,
                plate_compression=args.plate_compression, render_method=args.render_method,
                print_width_mm=args.print_width, render_target_error=args.render_target_error,
                render_time_budget=args.render_time_budget, screening=args.screening, profile=args.profile,
                black_point_compensation=args.bpc, overlap=args.overlap, max_device_pixels=args.max_device_pixels,
                max_memory=args.max_memory, allow_paths=tuple(args.allow_path),
                viewing_distance_mm=args.viewing_distance)


def _step_bar(quiet: bool, steps):
    """A progress bar over the pipeline's ``steps`` (stderr): the step running, its number of the
    total, the time so far; or nothing (``quiet``, or stderr is not a terminal: a log file gets no
    redrawn lines)."""
    if quiet or not stderr_is_terminal():
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=len(steps), desc="print-preview: starting", unit=" step", file=sys.stderr, leave=False,
               bar_format="{desc} [{elapsed}]")

    def progress(step):
        bar.set_description_str(f"print-preview: step {bar.n + 1}/{bar.total}, {step}", refresh=False)
        bar.update(1)

    return bar, progress


def _scene_options_unused(args, name) -> None:
    given = [flag for flag, v in (("--render-method", args.render_method != "auto"),
                                  ("--print-width", args.print_width is not None),
                                  ("--render-target-error", args.render_target_error is not None),
                                  ("--render-time-budget", args.render_time_budget is not None),
                                  ("--allow-path", bool(args.allow_path))) if v]
    if given:
        verb = "applies" if len(given) == 1 else "apply"
        print(f"print-preview: warning: {' and '.join(given)} {verb} to scenes only; ignored for {name}",
              file=sys.stderr)


def _single(args, angles) -> int:
    from colorproc.errors import ColorprocError
    from render3d.errors import Render3dError

    from . import warm
    from .options import PressOptions
    from .pipeline import planned_steps, print_preview
    from .scene_input import is_scene_input

    src = args.inputs[0]
    if not is_scene_input(src) and not os.path.exists(src):
        raise _Usage(f"{src}: no such file, and not a scene (bundled scenes and 'demo' are rendered)")
    if not is_scene_input(src):
        _scene_options_unused(args, src)
    stem = "demo" if src == "demo" else os.path.splitext(os.path.basename(os.path.normpath(src)))[0]
    outdir = args.outdir or f"{stem}-preview"
    try:
        options = PressOptions(**_options(args, angles))
        resolved, _ = options.for_input(src)  # print_preview resolves it again, and says how
    except (ValueError, TypeError) as exc:
        raise _Usage(str(exc)) from None
    if args.no_overwrite and os.path.isfile(os.path.join(outdir, "report.json")):
        if not args.quiet:
            print(f"print-preview: skipped {src}: {outdir} already holds its outputs (--no-overwrite)")
        return 0
    plan = planned_steps(src, resolved)
    bar, progress = _step_bar(args.quiet, plan)
    helper = warm.start(resolved) if plan[0] == "render" else None  # compiles the print kernels meanwhile
    forget = on_forced_stop(helper.kill) if helper is not None else (lambda: None)

    def step(name):
        if name != plan[0]:  # the render is done: the helper's kernels are wanted now
            warm.finish(helper)
        if progress is not None:
            progress(name)

    try:
        report = print_preview(src, outdir, options, progress=step)
    except (ColorprocError, Render3dError, ValueError, OSError, TypeError) as exc:
        raise _Usage(str(exc)) from None
    finally:
        warm.finish(helper, timeout=0)
        forget()
        if bar is not None:
            bar.close()
    for w in report.get("warnings", ()):
        print(f"print-preview: warning: {w}", file=sys.stderr)
    if not args.quiet:
        ce = report["color_error"]
        rendered = f"rendered by {report['render']['method']}; " if report.get("render") else ""
        print(f"print-preview: wrote {outdir} ({rendered}{report['sizes']['device'][1]}x{report['sizes']['device'][0]} "
              f"device pixels per plate; S-CIELAB at {ce['viewing_distance_mm']:g} mm mean {ce['mean']:.2f}, "
              f"95th percentile {ce['p95']:.2f}, "
              f"separation alone {report['color_error_contone']['mean']:.2f} / "
              f"{report['color_error_contone']['p95']:.2f}; {report['time_s']['total']:.2f} s)")
    return 0


def _batch(args, angles) -> int:
    from .batch import run_batch

    if args.outdir and args.out_dir and os.path.abspath(args.outdir) != os.path.abspath(args.out_dir):
        raise _Usage(f"give the batch's folder once, as -o {args.outdir} or as --out-dir {args.out_dir}, not both")
    out = args.out_dir or args.outdir or "previews"
    bar = None
    if not args.quiet and stderr_is_terminal():
        from tqdm import tqdm

        bar = tqdm(desc="print-preview", unit=" file", file=sys.stderr, leave=False)

    def progress(done, total, name, status):
        if bar is not None:
            bar.total = total
            bar.set_postfix_str(f"{os.path.basename(name)} {status}")
            bar.update(1)

    try:
        res = run_batch(args.inputs, out, jobs=args.jobs, overwrite=not args.no_overwrite, scheduler=args.scheduler,
                        progress=progress, **_options(args, angles))
    except (ValueError, OSError, RuntimeError) as exc:
        raise _Usage(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    for name, message in res["failed"]:
        text = " ".join(str(message).split())
        print(f"print-preview: error: {text if text.startswith(str(name)) else f'{name}: {text}'}", file=sys.stderr)
    if not args.quiet:
        print(f"print-preview: {len(res['done'])} done, {len(res['skipped'])} skipped, {len(res['failed'])} failed "
              f"in {out} (manifest {os.path.basename(res['manifest'])})")
    return 2 if res["failed"] else 0


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""

    def body(args):
        angles = _angles(args.angles)
        if args.jobs < 1:
            raise _Usage(f"--jobs: must be at least 1, got {args.jobs}")
        many = len(args.inputs) > 1 or args.out_dir is not None or (
            args.inputs[0] != "demo" and os.path.isdir(args.inputs[0]))
        return _batch(args, angles) if many else _single(args, angles)

    return run("print-preview", _parser(), body, argv, compile_estimate=_compile_estimate)


#: Seconds a first run takes on a 2-core machine with an empty numba cache, from ``python -m
#: benchmarks compile`` (``benchmarks/results/compile.json``): ``print-preview demo`` (a scene,
#: ray-traced first) and a 600 x 400 photo.
COLD_START_S = {"scene": 30.0, "image": 9.0}


def _compile_estimate(args) -> float:
    from .scene_input import is_scene_input

    return COLD_START_S["scene" if any(is_scene_input(i) for i in args.inputs) else "image"]


if __name__ == "__main__":
    sys.exit(main())
