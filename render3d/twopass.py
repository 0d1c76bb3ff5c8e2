"""The two-pass method: a view-independent radiosity pass, then a view-dependent ray-traced pass.

Pass 1 (:func:`render3d.radiosity.solve_radiosity`) gives every patch its radiosity ``B``; the light
a patch reflects, ``B - E``, holds everything that left the emitters and bounced at least once.

Pass 2, per pixel sample:

- the ray tracer (:func:`render3d.raytrace.raytrace`) gives emission, the direct light of the area
  lights (sampled: soft shadows at full resolution, which patches cannot hold) and the specular
  reflections and refractions;
- the indirect light of a diffuse surface point ``x`` is **gathered** (the "final gather" of the
  two-pass methods): ``L_ind(x) = rho(x) / pi * integral of L(y) cos(theta) d omega`` over the
  hemisphere, with ``L(y)`` the radiance that the surface point ``y`` a ray from ``x`` reaches
  reflects towards ``x``: by default its direct light computed exactly there (next-event estimation:
  one light sample and shadow ray per gather ray, the ray tracer's :func:`render3d.raytrace._direct`) plus
  ``B_indirect(y) / pi``, the patches' light that bounced more than once; with
  ``direct="patches"`` the patches' whole reflected radiosity ``(B - E)(y) / pi`` (cheaper, and
  biased where the patches cannot follow the direct light: next to the light, in concave corners).
  Patch values are corner-interpolated, as the radiosity display does; the back of a one-sided
  patch is black. The integral is estimated with ``gather`` cosine-distributed rays
  per sample, stratified on a square grid and jittered (seeded, counter-based: the same image for
  any thread count), cast through a BVH of the patches, all in one compiled kernel on numba's threads
  (:func:`render3d.raytrace.final_gather`). Gathering at the pixel instead of reading
  the patch under it removes the patches' discretisation where it shows most, at the receiving
  surface (edges, concave corners); the patch solution only has to be right as a source.

The gather is done at ``supersample`` x ``supersample`` sub-pixel positions (a regular grid, box
filtered; a render to an error jitters them in their cells, :func:`prepare_gather`) to match the
ray tracer's area-sampled pixels. Points on spheres (which radiosity does
not handle) and on non-diffuse materials get no gathered light. Limit: a diffuse surface seen in a
mirror shows its direct light only.
"""

from __future__ import annotations


import numpy as np

__all__ = ["MAX_GATHER", "gather_indirect", "prepare_gather", "two_pass"]


GATHER_DIRECT = ("exact", "patches")
#: The most gather rays a gather point takes.
MAX_GATHER = 1 << 14


def gather_indirect(solution, width: int, height: int, camera=None, *, gather: int = 64, supersample: int = 2,
                    seed: int = 0, direct: str = "exact") -> np.ndarray:
    """The gathered indirect radiance (H, W, 3) float32 of a radiosity ``solution`` seen through
    ``camera`` (see the module docstring); ``gather`` rays per sub-pixel sample (rounded up to a
    square number for the stratification). ``direct``: how the light a gathered point reflects is
    made up: ``"exact"`` its direct light by next-event estimation (one light sample per gather ray,
    shadow rays through the scene) plus the patches' indirect radiosity ``B - E - B_direct``;
    ``"patches"`` the patches' reflected radiosity ``B - E`` alone. :func:`prepare_gather` makes the
    same for many ``gather`` / ``seed`` pairs, the primary hits and the patches' arrays made once."""
    return prepare_gather(solution, width, height, camera, supersample=supersample, direct=direct)(gather, seed)


def prepare_gather(solution, width: int, height: int, camera=None, *, supersample: int = 2, direct: str = "exact",
                   jitter: bool = False):
    """A function ``gather(rays, seed)`` -> :func:`gather_indirect`'s image for those ``rays`` per
    sub-pixel sample and ``seed``, with what does not depend on them (the patch triangles, their
    corner values and trees; the primary hits at the sub-pixel positions) made here, once. With
    ``jitter`` each call places its sub-pixel points anew at random in their cells (seeded), so
    that a pixel is an area mean, as the ray tracer's is: two calls with two seeds then differ by
    the aliasing of edges too, which a fixed grid would leave in every call alike (a bias no
    comparison of calls can see)."""
    from .accel import build_bvh
    from .camera import generate_rays
    from .offset import offset_ray_origin
    from .radiosity import RadiositySolution, _patch_triangles, vertex_radiosity
    from .raytrace import final_gather

    if not isinstance(solution, RadiositySolution):
        raise TypeError(f"gather_indirect expects a RadiositySolution, got {type(solution).__name__}")
    for name, v in (("width", width), ("height", height), ("supersample", supersample)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if direct not in GATHER_DIRECT:
        raise ValueError(f"direct must be one of {', '.join(GATHER_DIRECT)}, got {direct!r}")
    exact = direct == "exact"
    flat = solution.flat
    cam = flat.scene.camera if camera is None else camera
    ss = int(supersample)
    bvh_scene = build_bvh(flat.tri_vertices, flat.sphere_centers, flat.sphere_radii)
    yy, xx = np.mgrid[0:height * ss, 0:width * ss].astype(np.float64)
    shape = yy.shape

    def points(seed):
        """The diffuse points the sub-pixel positions see: their sample index, reflectance, normal
        (towards the eye) and ray origin off the surface."""
        if jitter:
            u = np.random.default_rng([int(seed), 0x6A17]).random((2,) + shape)
            sx, sy = (xx + u[0]) / ss, (yy + u[1]) / ss
        else:
            sx, sy = (xx + 0.5) / ss, (yy + 0.5) / ss
        o, d = generate_rays(cam, width, height, sx, sy)
        cos = d @ cam.forward
        hits = bvh_scene.closest_hit(o, d, cam.near / cos, cam.far / cos)
        ids = hits.primitive_id
        sel = np.flatnonzero(((ids >= 0) & (ids < flat.n_triangles)).ravel())
        t_id = ids.ravel()[sel]
        rho = flat.mat_diffuse[flat.tri_material[t_id]]
        keep = rho.max(axis=1) > 0
        sel, t_id, rho = sel[keep], t_id[keep], rho[keep]
        P = o.reshape(-1, 3)[sel] + hits.t.ravel()[sel, None] * d.reshape(-1, 3)[sel]
        N = flat.tri_face_normals[t_id]
        N = np.where((np.einsum("ij,ij->i", N, d.reshape(-1, 3)[sel]) > 0)[:, None], -N, N)
        return sel, rho, N, offset_ray_origin(P, N)

    fixed = None if jitter else points(0)
    # the patches as the gather's targets
    p = solution.patches
    ptv, owner, cidx = _patch_triangles(p)
    patch_bvh = build_bvh(ptv)
    corner = vertex_radiosity(p, solution.B_indirect if exact else solution.B - solution.E, "fit") / np.pi
    patch_material = p.surf_material[p.surf]

    def gather_at(gather: int, seed: int = 0) -> np.ndarray:
        if isinstance(gather, bool) or not isinstance(gather, (int, np.integer)) or gather < 1:
            raise ValueError(f"gather must be a positive integer, got {gather!r}")
        if gather > MAX_GATHER:
            raise ValueError(f"gather must be at most {MAX_GATHER:,}, got {gather:,}")
        sel, rho, N, origins = fixed if fixed is not None else points(seed)
        out = np.zeros(shape + (3,))
        if len(sel):
            acc = final_gather(flat, origins, N, sel, patch_bvh, owner, cidx, corner, p.normal, patch_material,
                               rays=int(gather), seed=seed, exact=exact, bvh=bvh_scene)
            out.reshape(-1, 3)[sel] = rho * acc
        return out.reshape(height, ss, width, ss, 3).mean(axis=(1, 3)).astype(np.float32)

    return gather_at


def two_pass(flat, width: int, height: int, *, camera=None, backface: bool = False, progress: bool = False,
             gather: int = 64, supersample: int = 2, seed: int = 0, trace_options=None, radiosity_options=None,
             gather_direct: str = "exact"):
    """Render ``flat`` by the two-pass method (see the module docstring): returns ``(image, buffers,
    solution)`` with ``image`` = ray-traced emission, direct and specular light + the gathered indirect
    light, ``buffers`` the ray tracer's primary hits."""
    from .radiosity import solve_radiosity
    from .raytrace import raytrace

    solution = solve_radiosity(flat, **(radiosity_options or {}))
    indirect = gather_indirect(solution, width, height, camera, gather=gather, supersample=supersample, seed=seed,
                               direct=gather_direct)
    res = raytrace(flat, width, height, camera=camera, backface=backface, progress=progress, seed=seed,
                   **(trace_options or {}))
    return (res.image + indirect).astype(np.float32), res.buffers, solution
