"""Scenes as print-pipeline input: render a 3D scene to the sRGB picture the pipeline separates.

:func:`render_scene` takes a bundled scene name, a JSON or OBJ scene file, or a
:class:`render3d.Scene`, sizes the render from the print size and resolution (``print_width_mm``
and ``ppi``, the height following the scene camera's aspect; or an explicit ``size``; default the
camera's preferred resolution), renders it with ``method`` (``"auto"`` by default: the cheapest
method that draws the scene right, with its reason, see :mod:`render3d.auto`), exposes it
(:func:`render3d.tonemap.auto_exposure` over the pixels that see geometry, unless ``exposure`` is a
number) and encodes it to sRGB; a ray-traced scene gets :data:`RAYTRACE_SPP` samples per pixel
and :data:`RAYTRACE_LIGHT_SAMPLES` per area light unless ``options`` say otherwise. It returns the float32 (H, W, 3) picture and a dict for the
pipeline's report (method, reason, size, exposure, seconds).

:func:`is_scene_input` tells a scene from an image file by name (``.json``, ``.obj``, a bundled
scene name, or ``demo``: the bundled ``still-life``).
"""

from __future__ import annotations

import math
import os
import re
import time
import warnings
from pathlib import Path

import numpy as np

__all__ = ["render_scene", "encode_render", "is_scene_input", "MAX_RENDER_PIXELS", "SCENE_SUFFIXES"]

SCENE_SUFFIXES = (".json", ".obj", ".ply", ".stl", ".off", ".glb", ".gltf")  # render3d.loaders.MESH_SUFFIXES too
#: The largest render the pipeline asks for (width x height).
MAX_RENDER_PIXELS = 16 * 1024 * 1024
#: Samples per pixel and per area light when the scene is ray-traced (unless given).
RAYTRACE_SPP = 4
RAYTRACE_LIGHT_SAMPLES = 2


def is_scene_input(spec) -> bool:
    """True for a :class:`render3d.Scene`, a ``.json``/``.obj`` path, ``demo`` or a bundled scene name
    that is not an existing file. The renderer is imported only when the answer needs it (a photo
    path never pays for it)."""
    import sys

    if not isinstance(spec, (str, os.PathLike)):
        r3d = sys.modules.get("render3d")  # a Scene exists only once render3d is imported
        return r3d is not None and isinstance(spec, r3d.Scene)
    text = os.fspath(spec)
    if text == "demo":  # always the bundled demo; a file or folder of that name is ./demo or demo/
        return True
    if Path(text).suffix.lower() in SCENE_SUFFIXES:
        return True
    if Path(text).exists():
        return False
    key = text.strip().lower().replace("_", "-")
    if key == "demo":
        return True
    import render3d

    return key in render3d.scenes.names()


def _size(scene, size, print_width_mm, ppi):
    cw, ch = scene.camera.resolution
    aspect = cw / ch
    if size is not None:
        try:
            w, h = (int(v) for v in size)
        except (TypeError, ValueError):
            raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    elif print_width_mm is not None:
        if not (isinstance(print_width_mm, (int, float)) and math.isfinite(print_width_mm) and print_width_mm > 0):
            raise ValueError(f"print width must be a positive number of millimetres, got {print_width_mm!r}")
        if not (isinstance(ppi, (int, float)) and math.isfinite(ppi) and ppi > 0):
            raise ValueError(f"ppi must be a positive number, got {ppi!r}")
        w = max(1, round(print_width_mm / 25.4 * ppi))
        h = max(1, round(w / aspect))
    else:
        w, h = cw, ch
    if w < 1 or h < 1:
        raise ValueError(f"render size must be positive, got {w} x {h}")
    if w * h > MAX_RENDER_PIXELS:
        raise ValueError(f"render size {w} x {h} is over the limit of {MAX_RENDER_PIXELS // 2**20} megapixels")
    return int(w), int(h)


def encode_render(result, exposure="auto"):
    """A :class:`render3d.RenderResult`'s linear image as encoded sRGB for print, and the exposure
    used: ``"auto"`` maps the 99th percentile of the lit pixels' largest channel to 1
    (:func:`render3d.tonemap.auto_exposure`), or a positive number multiplies the image."""
    from render3d.tonemap import auto_exposure, encode

    if isinstance(exposure, str) and exposure.strip().lower() == "auto":
        k = auto_exposure(result.image, result.primitive_id >= 0)
    else:
        k = float(exposure)
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"exposure: expected 'auto' or a positive number, got {exposure!r}")
    return encode(result.image, k), k


def render_scene(spec, *, size=None, print_width_mm=None, ppi: float = 150.0, method: str = "auto",
                 exposure="auto", progress: bool = False, shadows: bool = True, allow_paths=(), **options):
    """Render a scene for print (see the module docstring). ``shadows``: shadow maps for the
    visible-surface methods (on by default: a print shows where objects stand). ``allow_paths``:
    folders besides the scene file's own that the files it names may be in
    (:func:`render3d.scenes.open_scene`). ``options`` go to :func:`render3d.render` (``spp``,
    ``max_depth``, ``shading``...). The report's ``files`` lists every file the scene was read from."""
    import render3d

    key = os.fspath(spec).strip().lower() if isinstance(spec, (str, os.PathLike)) else None
    if key == "demo":
        spec = "still-life"
    scene0 = render3d.open_scene(spec, allow_paths=allow_paths)
    files = list(scene0.files)
    w, h = _size(scene0, size, print_width_mm, ppi)
    if isinstance(spec, str) and spec.strip().lower().replace("_", "-") in ("still-life", "stilllife"):
        # tessellate the demo's curved surfaces for the size it is rendered at
        scene0 = render3d.scenes.load("still-life", resolution=max(w, h))
    flat = render3d.flatten(scene0)
    from render3d.render import canonical_method

    reason, warning = "", ""
    if str(method).strip().lower() == "auto":
        method, reason = render3d.auto.choose(flat, w, h, render3d.render_methods())
    else:  # what the method cannot show of the scene: in the report instead of a warning of render3d's
        warning = render3d.auto.missing(flat, canonical_method(method))
    targeted = options.get("target_error") is not None or options.get("time_budget") is not None
    if targeted and canonical_method(method) not in render3d.SAMPLED_METHODS:
        if not reason:
            raise ValueError(f"a render to an error or a time takes a sampled method ({', '.join(render3d.SAMPLED_METHODS)}), "
                             f"not {method!r}")
        # auto chose a method without sampling noise: the ray tracer draws what it draws, and more
        reason = f"{reason}; ray tracing instead, for the requested error or time"
        method = "raytrace"
    if canonical_method(method) in render3d.auto.RAY_METHODS and not targeted:
        # a print wants clean soft shadows and edges: a few samples per pixel and per light
        options.setdefault("spp", RAYTRACE_SPP)
        options.setdefault("light_samples", RAYTRACE_LIGHT_SAMPLES)
    t0 = time.perf_counter()
    with warnings.catch_warnings():  # what the method misses goes to the report (its warnings), once
        if warning:
            warnings.filterwarnings("ignore", message=re.escape(warning), category=render3d.SceneWarning)
        result = render3d.render(flat, w, h, method=method, progress=progress, shadows=shadows, **options)
    seconds = time.perf_counter() - t0
    rgb, k = encode_render(result, exposure)
    info = {
        "scene": scene0.name or str(spec), "width": w, "height": h, "method": result.method,
        "reason": "; ".join(p for p in (reason, result.reason) if p), "shading": result.shading, "exposure": k, "seconds": seconds,
        "options": {k_: v for k_, v in options.items() if isinstance(v, (int, float, str, bool))},
        "covered_fraction": float(np.mean(result.primitive_id >= 0)), "warning": warning,
        "files": files,
    }
    return rgb, info
