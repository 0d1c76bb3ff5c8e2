"""``method="auto"``: choose the cheapest visible-surface method that gives the right picture.

The rule, in order (each choice comes with the reason, :class:`Choice`):

1. Materials that need rays: if a primitive has ``reflectance`` or ``transmittance`` above zero,
   only a ray tracer draws it right (mirror images, refraction): ``raytrace`` when it is
   available, otherwise the cheapest rasteriser with the reason saying what will be missing.
2. Many analytic spheres (more than :data:`SPHERE_RAYCAST_MIN`): the rasterisers ray-cast every
   sphere over its screen bounding box, a cost of spheres x their footprint; ``raycast`` through
   the BVH costs about log(n) per pixel, so it wins.
3. Otherwise ``zbuffer``: linear in the number of triangles plus the covered pixels, no sorting, and
   exact on the bundled and procedural scenes (the other methods agree with it pixel for pixel, see
   the tests), so there is no picture to gain by paying more. The syllabus' remark that depth
   sorting suits few surfaces spread in depth holds for its cost, not its answer; the benchmark
   ``python -m benchmarks render`` measures where that crossover lies on this machine.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Choice", "choose", "missing", "SPHERE_RAYCAST_MIN", "RAY_METHODS"]

#: The methods that draw reflection and refraction (the ray tracer, and the two-pass method's ray
#: pass).
RAY_METHODS = ("raytrace", "two-pass")

#: Above this many spheres, ray casting through the BVH beats rasterising sphere footprints.
SPHERE_RAYCAST_MIN = 64


class Choice(NamedTuple):
    method: str
    reason: str


def _ray_materials(flat) -> str:
    """The materials of ``flat`` that need rays, in words ("2 reflective and 1 transparent
    materials"), or "" when there are none."""
    used = np.unique(flat.prim_material) if len(flat.prim_material) else np.zeros(0, dtype=np.int64)
    refl = flat.mat_reflectance[used].max(axis=1) > 0 if len(used) else np.zeros(0, bool)
    trans = flat.mat_transmittance[used].max(axis=1) > 0 if len(used) else np.zeros(0, bool)
    if not (refl.any() or trans.any()):
        return ""
    what = []
    if refl.any():
        what.append(f"{int(refl.sum())} reflective")
    if trans.any():
        what.append(f"{int(trans.sum())} transparent")
    return " and ".join(what) + " material" + ("s" if int(refl.sum() + trans.sum()) != 1 else "")


def missing(flat, method: str) -> str:
    """What ``method`` (a canonical name) cannot show of the flattened scene ``flat``: a sentence
    naming the materials drawn without reflection and refraction, or "" when it shows them all."""
    kinds = _ray_materials(flat)
    if not kinds or method in RAY_METHODS:
        return ""
    return (f"{method} draws the scene's {kinds} without reflection and refraction (mirrors come out as plain "
            "surfaces, glass without refraction); method auto or raytrace shows them")


def choose(flat, width: int, height: int, available) -> Choice:
    """The method ``auto`` picks for the flattened scene ``flat`` among ``available`` names."""
    available = set(available)
    kinds = _ray_materials(flat)
    if kinds:
        if "raytrace" in available:
            return Choice("raytrace", f"{kinds} need rays (reflection, refraction)")
        return Choice("zbuffer", f"{kinds} need rays but no ray tracer is available: drawn without "
                                 "reflection and refraction")
    if flat.n_spheres > SPHERE_RAYCAST_MIN and "raycast" in available:
        return Choice("raycast", f"{flat.n_spheres} spheres (> {SPHERE_RAYCAST_MIN}): ray casting through "
                                 "the BVH costs log(n) per pixel, rasterising costs every sphere's footprint")
    return Choice("zbuffer", f"{flat.n_triangles} triangles and {flat.n_spheres} spheres, opaque materials: the "
                             "z-buffer is the cheapest exact method")
