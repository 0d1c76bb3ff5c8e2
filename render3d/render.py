"""``render(scene, width, height, method=..., shading=...)``: visibility, then shading.

Visibility (:mod:`render3d.visibility`) resolves which primitive covers each pixel centre; shading
(:mod:`render3d.shading`) applies the illumination model to that answer. Primitive ids follow
:mod:`render3d.flatten` (triangles in mesh order, then rectangle area lights, spheres, spherical
area lights; -1 for nothing).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from colorproc.checks import choice_error
from colorproc.memory import check_memory, parse_bytes

from . import auto as _auto
from . import visibility as _visibility
from .flatten import FlatScene, flatten
from .scene import Camera, Scene
from .shading import SHADING_MODES, shade

__all__ = ["RenderResult", "render", "methods", "estimate_memory", "RENDERERS", "SAMPLED_METHODS"]


@dataclass(frozen=True, eq=False)
class RenderResult:
    """A render: ``image`` (H, W, 3) linear RGB float32; ``primitive_id`` (H, W) int32 (-1 where
    nothing is hit); ``depth`` (H, W) float32 view depth (distance along the viewing axis, scene
    units; +inf where nothing is hit); ``barycentrics`` (H, W, 2) (b1, b2) in the hit triangle;
    ``depth_buffer`` the float32 NDC depth the test used; ``method``, ``shading``, ``reversed_z``,
    ``backface`` as rendered; ``flat`` the flattened scene (``flat.describe(id)`` names an id);
    ``reason`` why ``method="auto"`` chose ``method`` and, for a render to a ``target_error`` or a
    ``time_budget``, what it did (empty otherwise); ``error_estimate`` the estimated relative RMSE of
    the image's luminance for such a render (:mod:`render3d.estimate`; None otherwise)."""

    image: np.ndarray
    primitive_id: np.ndarray
    depth: np.ndarray
    barycentrics: np.ndarray
    depth_buffer: np.ndarray
    method: str
    shading: str
    reversed_z: bool
    backface: bool
    flat: FlatScene
    reason: str = ""
    error_estimate: float | None = None


def _no_reversed_z(name, reversed_z):
    if reversed_z:
        raise ValueError(f"method {name!r} gives zero-one NDC depth only; reversed_z is for the rasterising methods")


def _raytrace(flat, width, height, *, shading, backface, reversed_z, camera, progress, **options):
    """:func:`render3d.raytrace.raytrace` (options: max_depth, min_contribution, spp, adaptive, seed,
    light_samples, point_falloff, indirect, ...)."""
    from .raytrace import raytrace

    _no_reversed_z("raytrace", reversed_z)
    res = raytrace(flat, width, height, camera=camera, backface=backface, progress=progress, **options)
    return res.image, res.buffers


_DISPLAY = ("supersample", "ambient", "part", "vertex_mode")
#: The radiosity display's samples per pixel side when none is given: a pixel across a patch edge
#: or a silhouette is the mean of 16 samples, as a path tracer's pixel is an area mean, instead of
#: one patch's value (on the Cornell box at 256 x 256 the error against Mitsuba is mostly those
#: pixels at 1 sample a pixel).
RADIOSITY_SUPERSAMPLE = 4


def _radiosity(flat, width, height, *, shading, backface, reversed_z, camera, progress, **options):
    """:func:`render3d.radiosity.solve_radiosity` (options: max_patches, form_factors, solver, tol, ...)
    then :func:`render3d.radiosity.render_radiosity` (supersample, ambient, part, vertex_mode)."""
    from .radiosity import render_radiosity, solve_radiosity

    _no_reversed_z("radiosity", reversed_z)
    display = {"supersample": RADIOSITY_SUPERSAMPLE, **{k: options.pop(k) for k in _DISPLAY if k in options}}
    solution = solve_radiosity(flat, **options)
    return render_radiosity(solution, width, height, camera=camera, **display)


_TRACE = ("max_depth", "min_contribution", "spp", "adaptive", "adaptive_threshold", "adaptive_spp", "seed",
          "light_samples", "point_falloff", "offset")


def _two_pass_options(options) -> tuple[dict, dict, dict]:
    """The two-pass method's options split into the ray tracer's, the gather's (``gather``,
    ``supersample``, ``seed``, ``gather_direct``) and the radiosity solver's (the rest)."""
    options = dict(options)
    trace = {k: options.pop(k) for k in _TRACE if k in options and k != "seed"}
    gather = {k: options.pop(k) for k in ("gather", "supersample", "seed", "gather_direct") if k in options}
    return trace, gather, options


def _two_pass(flat, width, height, *, shading, backface, reversed_z, camera, progress, **options):
    """:func:`render3d.twopass.two_pass`: the radiosity solution (``max_patches``, ``form_factors``,
    ``solver``, ...), gathered at every pixel sample (``gather`` rays, ``supersample``, ``gather_direct``
    "exact" or "patches": see :func:`render3d.twopass.gather_indirect`), plus the ray
    tracer's emission, direct and specular light (``spp``, ``light_samples``, ``max_depth``, ...)."""
    from .twopass import two_pass

    _no_reversed_z("two-pass", reversed_z)
    trace, gather, options = _two_pass_options(options)
    image, buffers, _ = two_pass(flat, width, height, camera=camera, backface=backface, progress=progress,
                                 trace_options=trace, radiosity_options=options, **gather)
    return image, buffers


#: The light samples per area light of a render to an error or a time when none are given: a shadow
#: ray costs less than a camera sample, and four stratified ones take the direct light's noise
#: down further than four camera samples do (on the Cornell box a sample with four costs 1.4 times
#: one with one, and about a ninth of the samples reach the same error: a sixth of the time).
TARGET_LIGHT_SAMPLES = 4

#: The side of the tiles whose samples follow their own noise in a render to an error or a time
#: (:func:`render3d.estimate.render_to_target`): 256 pixels a tile measure its noise to about 10 %
#: after the first round.
TARGET_TILE = 16

#: The methods that render to a ``target_error`` or ``time_budget``, with the options that are then chosen.
_SAMPLED = {"raytrace": ("spp",), "two-pass": ("spp", "gather")}
#: The methods that render to a ``target_error`` or ``time_budget`` (sampled: their noise is measured).
SAMPLED_METHODS = tuple(_SAMPLED)


def _noisy(name, flat, options) -> bool:
    """Whether a render by ``name`` of ``flat`` with ``options`` has sampling noise: the two-pass
    method's gather always; the ray tracer's with area lights (sampled) or diffuse bounces
    (``indirect``). A ray tracer of point and directional lights alone traces one exact ray a pixel."""
    return name == "two-pass" or bool(options.get("indirect")) or len(flat.area_lights) > 0


def _parts(name, flat, width, height, call, options):
    """The independent sampled parts (:class:`render3d.estimate.Part`) of a render by ``name`` to an
    error or a time: the ray tracer's camera samples; for the two-pass method also its final gather,
    over one radiosity solution made here."""
    from .estimate import Part
    from .raytrace import MAX_SPP

    options = {"light_samples": TARGET_LIGHT_SAMPLES, **options}
    if name == "raytrace":
        return [Part("samples per pixel", lambda n, seed: _raytrace(flat, width, height, **call, spp=n, seed=seed,
                                                                    **options), most=MAX_SPP, tile=TARGET_TILE)]
    from .radiosity import solve_radiosity
    from .twopass import MAX_GATHER, prepare_gather

    _no_reversed_z("two-pass", call["reversed_z"])
    trace, gather, options = _two_pass_options(options)  # (seed and gather: taken out by render)
    solution = solve_radiosity(flat, **options)
    ss = gather.get("supersample", 2)
    trace_call = {k: call[k] for k in ("backface", "camera", "progress")}

    def traced(n, seed):
        from .raytrace import raytrace

        res = raytrace(flat, width, height, spp=n, seed=seed, **trace_call, **trace)
        return res.image, res.buffers

    gather_at = prepare_gather(solution, width, height, call["camera"], supersample=ss,
                               direct=gather.get("gather_direct", "exact"), jitter=True)

    def gathered(n, seed):
        return gather_at(n, seed), None

    return [Part("samples per pixel", traced, most=MAX_SPP, tile=TARGET_TILE),
            Part(f"gather rays at each of {ss} x {ss} points a pixel", gathered, most=MAX_GATHER,
                 rounded=lambda n: math.ceil(math.sqrt(n)) ** 2)]


#: Whole-image methods: name -> ``function(flat, width, height, *, shading, backface, reversed_z,
#: camera, progress, **options)`` returning (image, RasterBuffers of the primary hits).
RENDERERS: dict = {"raytrace": _raytrace, "radiosity": _radiosity, "two-pass": _two_pass}
_RENDERER_ALIASES = {"ray-trace": "raytrace", "raytracing": "raytrace", "ray-tracing": "raytrace",
                     "whitted": "raytrace", "twopass": "two-pass", "2-pass": "two-pass"}


def methods() -> list[str]:
    """Every method name :func:`render` accepts besides ``"auto"``: the visible-surface methods of
    :mod:`render3d.visibility`, then the whole-image methods of :data:`RENDERERS`."""
    return _visibility.names() + [k for k in RENDERERS if k not in _visibility.METHODS]


_DESCRIPTIONS = {
    "auto": "the method the scene's materials need (render3d.auto)",
    "zbuffer": "z-buffer (Catmull 1974): a depth test at every pixel",
    "abuffer": "A-buffer (Carpenter 1984): coverage masks, antialiased edges and transparency",
    "scanline": "scan line (Watkins 1970): spans of the active edges, row by row",
    "painter": "painter's algorithm (Newell, Newell and Sancha 1972): polygons sorted by depth",
    "bsp": "BSP tree (Fuchs, Kedem and Naylor 1980): back to front from the eye",
    "warnock": "area subdivision (Warnock 1969)",
    "octree": "octree: cells of space front to back",
    "raycast": "ray casting (Appel 1968): the first hit of a ray per pixel",
    "raytrace": "recursive ray tracing (Whitted 1980): mirrors, glass and shadows, to a set depth and samples per pixel",
    "radiosity": "radiosity (Goral et al. 1984): diffuse light between patches",
    "two-pass": "radiosity for the diffuse light, ray tracing for the rest (Wallace, Cohen and Greenberg 1987)",
}


def method_catalog() -> list[tuple[str, str, tuple[str, ...]]]:
    """``(name, one-line description, aliases)`` of ``"auto"`` and every method of :func:`methods`."""
    aliases: dict[str, list[str]] = {}
    for alias, name in {**_visibility._ALIASES, **_RENDERER_ALIASES}.items():
        aliases.setdefault(name, []).append(alias)
    return [(name, _DESCRIPTIONS[name], tuple(aliases.get(name, ()))) for name in ["auto", *methods()]]


def canonical_method(method) -> str:
    """The canonical name of ``method`` (an alias, any case), or ``auto``; a ``ValueError``
    listing the valid names otherwise."""
    if str(method).strip().lower() == "auto":
        return "auto"
    return _canonical(method)


def _canonical(method) -> str:
    key = str(method).strip().lower().replace("_", "-")
    key = _RENDERER_ALIASES.get(key, key)
    if key in RENDERERS:
        return key
    try:
        fn = _visibility.get(method)
    except ValueError:
        raise choice_error("method", method, ["auto", *methods()]) from None
    return next(k for k, v in _visibility.METHODS.items() if v is fn)


#: The largest image :func:`render` makes (width x height): 64 megapixels.
MAX_PIXELS = 64 * 1024 * 1024

#: Bytes a render holds per pixel at its peak, by method, beyond the interpreter and the scene:
#: measured peak resident memory of ``python -m render3d cornell-box`` at 256^2 to 2048^2 (the
#: slope of a line through the sizes, rounded up about 10 %). The visible-surface methods share
#: their buffers and the shading (Phong's, the largest); the A-buffer keeps its fragments.
RENDER_BYTES_PER_PIXEL = {"abuffer": 1000, "raytrace": 205, "radiosity": 265, "two-pass": 1500}
#: ... and for every other (visible-surface) method.
SURFACE_BYTES_PER_PIXEL = 690


def estimate_memory(method: str, width: int, height: int) -> int:
    """The bytes a render of ``width`` x ``height`` by ``method`` (a canonical name) holds at its
    peak (:data:`RENDER_BYTES_PER_PIXEL`); radiosity's patch matrices are checked by the solver."""
    return int(width) * int(height) * RENDER_BYTES_PER_PIXEL.get(method, SURFACE_BYTES_PER_PIXEL)


def _image_size(width, height) -> tuple[int, int]:
    size = []
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, (float, np.floating)) and np.isfinite(v) and float(v).is_integer():
            v = int(v)  # 512.0 is 512 pixels; 32.5 is not a pixel count
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"render: {name} must be a whole number of pixels, got {v!r}")
        if v < 1:
            raise ValueError(f"render: {name} must be a positive number of pixels, got {v!r}")
        size.append(int(v))
    w, h = size
    if w * h > MAX_PIXELS:
        raise ValueError(f"render: {w} x {h} is {w * h / 2**20:.0f} megapixels, over the limit of "
                         f"{MAX_PIXELS // 2**20}")
    return w, h


def render(scene, width: int, height: int, method: str = "zbuffer", shading: str = "phong", *,
           backface: bool = False, reversed_z: bool = False, camera=None, progress: bool = False,
           shadows: bool = False, shadow_samples: int = 16, shadow_bias=None, shadow_resolution=None,
           shadow_pcf: int = 1, textures=True, fog: bool = True, max_memory=None, target_error=None,
           time_budget=None, **options) -> RenderResult:
    """Render ``scene`` (a :class:`render3d.scene.Scene` or an already flattened
    :class:`render3d.flatten.FlatScene`) at ``width`` x ``height`` through ``camera`` (default the
    scene's). ``method``: a visible-surface method (:func:`render3d.visibility.names`); ``shading``:
    ``"flat"``, ``"gouraud"`` or ``"phong"``; ``backface``: cull triangles facing away (V . N <= 0);
    ``reversed_z``: reversed float32 depth; ``progress``: a progress bar on long renders (whole-image
    methods). ``method="auto"`` chooses by the scene (:mod:`render3d.auto`; the result's ``reason``
    says why). Other keyword ``options`` go to the method (``spp``, ``max_depth`` of the ray tracer,
    ``accel`` of ``raycast``, ...); one the method does not take raises ``TypeError``. Unknown names raise ``ValueError``
    listing the valid ones. ``"abuffer"``'s image is its antialiased, transparency-composited
    resolve (:func:`render3d.visibility.abuffer.image`); the other visible-surface methods shade
    their pixel-centre answer. ``shadows``, ``shadow_samples``, ``shadow_bias``, ``shadow_resolution``,
    ``shadow_pcf``, ``textures``, ``fog``: passed to :func:`render3d.shading.shade` (visible-surface
    methods; see there: shadow maps, area-light samples, texture filtering, ``Scene.fog``).
    ``max_memory`` (bytes, or a text such as ``"8G"``; default
    :func:`colorproc.memory.memory_limit`): a render estimated above it (:func:`estimate_memory`,
    and radiosity's matrices) raises :class:`colorproc.memory.MemoryLimitError` before it starts.
    ``target_error`` (a relative RMSE of luminance, e.g. 0.02) and ``time_budget`` (seconds), for the
    sampled methods (:data:`SAMPLED_METHODS`: the ray tracer, also as a path tracer with
    ``indirect=True``, and the two-pass method): two independent halves are rendered in rounds until
    their estimated error is at most ``target_error`` or the next round would pass ``time_budget``
    (:func:`render3d.estimate.render_to_target`). The samples are then chosen, not given: the ray
    tracer's ``spp`` per tile of :data:`TARGET_TILE` pixels by the noise measured there, and the
    two-pass method's ``spp`` and ``gather`` rays by what each adds to the error and costs (its
    radiosity solution made once, first, within the time); ``light_samples`` defaults to
    :data:`TARGET_LIGHT_SAMPLES`. The result carries the estimate (noise only: not the bias of too
    shallow paths or of the patches) in ``error_estimate`` and what was done in ``reason``. With
    none of ``spp``, ``gather``, ``target_error`` and ``time_budget`` given, a sampled render that
    has noise (the two-pass method; the ray tracer with area lights or ``indirect=True``) is made to
    :data:`render3d.estimate.DEFAULT_TARGET_ERROR` (0.03; see there why a print does not show it);
    a ray tracer of point and directional lights alone traces one ray through each pixel centre.
    """
    width, height = _image_size(width, height)
    if camera is not None and not isinstance(camera, Camera):
        raise TypeError(f"camera: expected a render3d Camera or None (the scene's), got {type(camera).__name__}")
    mode = str(shading).strip().lower()
    if mode not in SHADING_MODES:
        raise choice_error("shading", shading, SHADING_MODES)
    if isinstance(scene, Scene):
        flat = flatten(scene)
    elif isinstance(scene, FlatScene):
        flat = scene
    else:
        raise TypeError(f"render expects a render3d Scene or FlatScene, got {type(scene).__name__}")
    reason = ""
    if str(method).strip().lower() == "auto":
        name, reason = _auto.choose(flat, width, height, methods())
    else:
        name = _canonical(method)
        note = _auto.missing(flat, name)
        if note:
            import warnings

            from .errors import SceneWarning

            warnings.warn(SceneWarning(note), stacklevel=2)
    limit = None if max_memory is None else parse_bytes(max_memory)
    check_memory(estimate_memory(name, width, height), limit, f"a {width} x {height} render by {name}",
                 "render fewer pixels")
    if name in ("radiosity", "two-pass"):
        options = {**options, "max_memory": limit}
    if name == "raytrace":
        options = {"textures": textures, **options}
    if (target_error is not None or time_budget is not None) and name not in _SAMPLED:
        raise ValueError(f"target_error / time_budget: taken by the sampled methods ({', '.join(_SAMPLED)}), "
                         f"not by {name!r}")
    if name in RENDERERS:
        call = dict(shading=mode, backface=backface, reversed_z=reversed_z, camera=camera, progress=progress)
        estimate = None
        default = (target_error is None and time_budget is None and name in _SAMPLED
                   and not any(k in options for k in _SAMPLED[name]) and _noisy(name, flat, options))
        if default:
            from .estimate import DEFAULT_TARGET_ERROR

            target_error = DEFAULT_TARGET_ERROR
        if target_error is not None or time_budget is not None:
            from .estimate import comparison_mask, render_to_target

            started = time.perf_counter()
            for chosen in _SAMPLED[name]:
                if chosen in options:
                    raise ValueError(f"{chosen}: chosen by target_error / time_budget; give one or the other")
            base_seed = options.pop("seed", 0)
            parts = _parts(name, flat, width, height, {**call, "progress": False}, options)
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(unit="round", desc=f"{name} to {'an error' if target_error else 'a time'}")
            try:
                image, vis, estimate = render_to_target(
                    parts, lambda v: comparison_mask(flat, v.primitive_id), target_error=target_error,
                    time_budget=time_budget, seed=base_seed, started=started,
                    progress=None if bar is None else lambda e: (bar.set_postfix_str(f"error {e:.4f}"), bar.update()))
            finally:
                if bar is not None:
                    bar.close()
            said = estimate.describe(target_error, time_budget)
            if default:
                said = (f"no samples, error or time given: rendered to the default error {target_error:g} "
                        f"(render3d.estimate.DEFAULT_TARGET_ERROR, below what a print shows); {said}")
            reason = "; ".join(p for p in (reason, said) if p)
        else:
            image, vis = RENDERERS[name](flat, width, height, **call, **options)
        return RenderResult(image=image, primitive_id=vis.primitive_id, depth=vis.depth,
                            barycentrics=vis.barycentrics, depth_buffer=vis.depth_buffer, method=name,
                            shading="radiometric", reversed_z=False, backface=bool(backface), flat=flat,
                            reason=reason, error_estimate=None if estimate is None else estimate.error)
    fn = _visibility.get(name)
    if options:
        import inspect

        accepted = set(inspect.signature(fn).parameters) - {"flat", "width", "height", "backface", "reversed_z",
                                                            "camera", "stats"}
        unknown = sorted(set(options) - accepted)
        if unknown:
            raise TypeError(f"method {name!r} takes no option {', '.join(unknown)}"
                            + (f" (it takes: {', '.join(sorted(accepted))})" if accepted else ""))
    vis = fn(flat, width, height, backface=backface, reversed_z=reversed_z, camera=camera, **options)
    shade_options = dict(shadows=shadows, shadow_samples=shadow_samples, shadow_bias=shadow_bias,
                         shadow_resolution=shadow_resolution, shadow_pcf=shadow_pcf, textures=textures, fog=fog)
    if name == "abuffer":
        # the A-buffer's picture: every fragment shaded, weighted by its coverage, composited
        from .visibility import abuffer

        image = abuffer.image(flat, width, height, mode, backface=backface, camera=camera, **shade_options)
    else:
        image = shade(flat, vis, width, height, mode, camera=camera, **shade_options)
    return RenderResult(image=image, primitive_id=vis.primitive_id, depth=vis.depth,
                        barycentrics=vis.barycentrics, depth_buffer=vis.depth_buffer, method=name,
                        shading=mode, reversed_z=bool(reversed_z), backface=bool(backface), flat=flat,
                        reason=reason)
