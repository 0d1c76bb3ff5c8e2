"""The ``render3d`` command (also ``python -m render3d``): render a scene to an image file.

``render3d SCENE -o out.png --method zbuffer --shading phong --size 1024x1024``

SCENE is a bundled scene name (``--list`` names them), a JSON scene file or a Wavefront OBJ file
(framed by a default camera and lights). ``--size WxH`` (or one number, the width, the height
following the scene camera's aspect); default the camera's preferred resolution. The image is the
render's linear RGB times ``--exposure`` (a number, default 1, or ``auto``: the 99th percentile of
the lit pixels' largest channel maps to 1), encoded to sRGB; ``.png`` 8-bit (or ``--bit-depth
16``), ``.tif`` 8/16-bit, or 32-bit float linear RGB with ``--bit-depth 32`` (no exposure, no
encoding: for comparisons with other renderers). ``--buffers out.npz`` also saves the primitive ids
and depths. Whole-image methods take ``--spp``, ``--max-depth`` and ``--seed``; the sampled ones (the ray
tracer and the two-pass method) also ``--target-error`` and ``--time-budget``
(:mod:`render3d.estimate`).

Bad input (unknown scene, method or option value, malformed scene file, impossible size, an
output that cannot be written) prints one line, ``render3d: error: ...``, and exits with status 2;
the output is written atomically and never over the scene file.
"""

from __future__ import annotations

import argparse
import re
import time

import numpy as np

from colorproc.commands import (Parser, UsageError as _UsageError, add_max_memory, catalog_lines, max_memory, run,
                                stderr_is_terminal)
from colorproc.memory import with_small_pages

from .render import MAX_PIXELS  # the largest image the command renders (width x height), 64 megapixels

__all__ = ["main", "parse_size", "MAX_PIXELS"]



def parse_size(text: str, aspect: float) -> tuple[int, int]:
    """``"WxH"`` or ``"W"`` (height = round(W / aspect)) as positive integers within
    :data:`MAX_PIXELS`.

    >>> parse_size("640x480", 1.0), parse_size("400", 4 / 3)
    ((640, 480), (400, 300))
    """
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX*]\s*(\d+))?\s*", str(text))
    if not m:
        raise _UsageError(f"--size: expected WIDTHxHEIGHT or WIDTH, got {text!r}")
    w = int(m.group(1))
    if w < 1 or (m.group(2) and int(m.group(2)) < 1):
        raise _UsageError(f"--size: width and height must be positive, got {text.strip()!r}")
    h = int(m.group(2)) if m.group(2) else max(1, round(w / aspect))
    if w * h > MAX_PIXELS:
        raise _UsageError(f"--size: {w}x{h} is {w * h / 2**20:.0f} megapixels, over the limit of "
                          f"{MAX_PIXELS // 2**20}")
    return w, h


def _parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="render3d", description="Render a scene to an image file.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  render3d cornell-box -o cbox.png --method raycast --size 512\n"
               "  render3d still-life -o still.png --method auto --exposure auto --shadows\n"
               "  render3d model.obj -o model.png --shading gouraud --backface\n"
               "  render3d scan.ply -o scan.png        a mesh file: OBJ, PLY, STL, OFF, glTF (.glb, .gltf)\n"
               "  render3d --list")
    p.add_argument("scene", nargs="?", help="bundled scene name, JSON scene file or mesh file (OBJ, PLY, STL, OFF, "
                   "glTF)")
    p.add_argument("-o", "--output", help="image file to write (.png, .tif)")
    p.add_argument("--method", "-m", default="auto", help="visible-surface or rendering method (see --list), "
                   "or auto (default): the method the scene's materials need")
    p.add_argument("--shading", default="phong", help="flat, gouraud or phong (default phong)")
    p.add_argument("--size", help="WIDTHxHEIGHT or WIDTH (default: the scene camera's resolution)")
    p.add_argument("--backface", action="store_true", help="cull back faces")
    p.add_argument("--shadows", action="store_true", help="shadow maps (visible-surface methods)")
    p.add_argument("--shadow-samples", type=int, default=16, help="points per area light (default 16)")
    p.add_argument("--reversed-z", action="store_true", help="reversed float32 depth")
    p.add_argument("--exposure", default="1", help="multiplier of the linear image, or auto (default 1)")
    p.add_argument("--bit-depth", type=int, choices=(8, 16, 32), default=8, help="bits per sample (32: float TIFF)")
    p.add_argument("--buffers", help="also write primitive ids and depths to this .npz file")
    p.add_argument("--spp", type=int, help="samples per pixel (whole-image methods; ray tracing: at most 65,536)")
    p.add_argument("--max-depth", type=int, help="ray depth (ray tracing)")
    p.add_argument("--target-error", type=float, metavar="E",
                   help="ray tracing, two-pass: sample until the render's estimated relative RMSE is at most E (e.g. 0.02)")
    p.add_argument("--time-budget", type=float, metavar="SECONDS",
                   help="ray tracing, two-pass: sample for at most about this long (with --target-error: whichever "
                        "comes first)")
    p.add_argument("--seed", type=int, help="random seed (sampling methods)")
    p.add_argument("--allow-path", action="append", default=[], metavar="DIR",
                   help="a folder outside the scene's own that the files it names may be in (repeatable)")
    add_max_memory(p)
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar or summary")
    p.add_argument("--list", action="store_true", help="name the methods and bundled scenes and exit")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    return p


def _exposure(text: str, image: np.ndarray, ids: np.ndarray) -> float:
    if str(text).strip().lower() == "auto":
        from .tonemap import auto_exposure

        return auto_exposure(image, ids >= 0)
    try:
        value = float(text)
    except ValueError:
        raise _UsageError(f"--exposure: expected a number or auto, got {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise _UsageError(f"--exposure: must be a positive number, got {text!r}")
    return value


def _run(args) -> tuple[str, str]:
    from pathlib import Path

    from colorproc import write_image
    from colorproc.outputs import check_output, staged_outputs

    from . import render
    from .scenes import open_scene
    from .tonemap import encode

    if not args.scene or not args.output:
        raise _UsageError("give a scene and an output file (-o), or --list")
    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".tif", ".tiff"):
        raise _UsageError(f"--output: expected a .png or .tif file, got {args.output!r}")
    if args.bit_depth == 32 and out.suffix.lower() == ".png":
        raise _UsageError("--bit-depth 32 needs a .tif output")
    protect = [args.scene] if Path(args.scene).exists() else []
    check_output(out, protect=protect)
    if args.buffers:
        _check_npz(args.buffers, protect + [out])
    scene = open_scene(args.scene, allow_paths=args.allow_path)
    protect += list(scene.files)  # every file the scene read is an input too
    check_output(out, protect=protect)
    if args.buffers:
        _check_npz(args.buffers, protect + [out])
    cw, ch = scene.camera.resolution
    w, h = parse_size(args.size, cw / ch) if args.size else (cw, ch)
    options = {k: v for k, v in (("spp", args.spp), ("max_depth", args.max_depth), ("seed", args.seed),
                                 ("target_error", args.target_error), ("time_budget", args.time_budget))
               if v is not None}
    t0 = time.perf_counter()
    result = render(scene, w, h, method=args.method, shading=args.shading, backface=args.backface,
                    reversed_z=args.reversed_z, progress=not args.quiet and stderr_is_terminal(), shadows=args.shadows,
                    shadow_samples=args.shadow_samples, max_memory=max_memory(args), **options)
    seconds = time.perf_counter() - t0
    if args.bit_depth == 32:
        image, depth = result.image.astype(np.float32), 32
    else:
        image, depth = encode(result.image, _exposure(args.exposure, result.image, result.primitive_id)), args.bit_depth
    outputs = [str(out)] + ([str(args.buffers)] if args.buffers else [])
    with staged_outputs(outputs, protect=protect) as tmp:  # the image and its buffers, or neither
        write_image(tmp[str(out)], image, bit_depth=depth)
        if args.buffers:
            with open(tmp[str(args.buffers)], "wb") as f:
                np.savez_compressed(f, primitive_id=result.primitive_id, depth=result.depth)
    written = str(out)
    why = f" ({result.reason})" if result.reason else ""
    summary = f"wrote {written}: {w}x{h}, {result.method}{why}, {result.shading} shading, {seconds:.2f} s"
    return written, summary


def _check_npz(path, protect):
    """Check ``--buffers`` before anything is rendered or written."""
    from pathlib import Path

    from colorproc.outputs import check_output

    if Path(path).suffix.lower() != ".npz":
        raise _UsageError(f"--buffers: expected a .npz file, got {str(path)!r}")
    check_output(path, protect=protect)


@with_small_pages
def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from colorproc import ColorprocError

    from . import scenes
    from .errors import Render3dError
    from .render import method_catalog

    def body(args):
        if args.list:
            print("methods:")
            print(catalog_lines(method_catalog(), indent="  "))
            print("shadings: flat, gouraud, phong")
            print("scenes: " + ", ".join(scenes.names()))
            return 0
        _, summary = _run(args)
        if not args.quiet:
            print(summary)
        return 0

    return run("render3d", _parser(), body, argv, bad_input=(Render3dError, ColorprocError),
               compile_estimate=lambda args: COLD_START_S["raytrace" if "ray" in str(args.method) else "other"])


#: Seconds a first render takes on a 2-core machine with an empty numba cache (``python -m benchmarks
#: compile``): the ray tracer (still-life), and the z-buffer (Cornell box) for the other methods.
COLD_START_S = {"raytrace": 25.0, "other": 5.0}
