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
  one light sample and shadow ray per gather ray, :func:`render3d.raytrace.direct_radiance_at`) plus
  ``B_indirect(y) / pi``, the patches' light that bounced more than once; with
  ``direct="patches"`` the patches' whole reflected radiosity ``(B - E)(y) / pi`` (cheaper, and
  biased where the patches cannot follow the direct light: next to the light, in concave corners).
  Patch values are corner-interpolated, as the radiosity display does; the back of a one-sided
  patch is black. The integral is estimated with ``gather`` cosine-distributed rays
  per sample, stratified on a square grid and jittered (seeded, counter-based: the same image for
  any thread count), cast through a BVH of the patches. Gathering at the pixel instead of reading
  the patch under it removes the patches' discretisation where it shows most, at the receiving
  surface (edges, concave corners); the patch solution only has to be right as a source.

The gather is done at ``supersample`` x ``supersample`` sub-pixel positions (a regular grid, box
filtered) to match the ray tracer's area-sampled pixels. Points on spheres (which radiosity does
not handle) and on non-diffuse materials get no gathered light. Limit: a diffuse surface seen in a
mirror shows its direct light only.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["gather_indirect", "two_pass"]


def _frames(n):
    """Two unit tangents (..., 3) orthogonal to unit normals n (Duff et al. 2017's branchless basis)."""
    sign = np.where(n[..., 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[..., 2])
    b = n[..., 0] * n[..., 1] * a
    t = np.stack([1.0 + sign * n[..., 0] ** 2 * a, sign * b, -sign * n[..., 0]], axis=-1)
    s = np.stack([b, sign + n[..., 1] ** 2 * a, -n[..., 1]], axis=-1)
    return t, s


def _hash01(keys: np.ndarray) -> np.ndarray:
    """Uniform [0, 1) numbers from uint64 counters (SplitMix64 finaliser)."""
    z = keys.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


GATHER_DIRECT = ("exact", "patches")


def gather_indirect(solution, width: int, height: int, camera=None, *, gather: int = 64, supersample: int = 2,
                    seed: int = 0, batch: int = 1 << 20, direct: str = "exact") -> np.ndarray:
    """The gathered indirect radiance (H, W, 3) float32 of a radiosity ``solution`` seen through
    ``camera`` (see the module docstring); ``gather`` rays per sub-pixel sample (rounded up to a
    square number for the stratification). ``direct``: how the light a gathered point reflects is
    made up: ``"exact"`` its direct light by next-event estimation (one light sample per gather ray,
    shadow rays through the scene) plus the patches' indirect radiosity ``B - E - B_direct``;
    ``"patches"`` the patches' reflected radiosity ``B - E`` alone."""
    from .accel import build_bvh
    from .camera import generate_rays
    from .offset import offset_ray_origin
    from .radiosity import RadiositySolution, _patch_triangles, vertex_radiosity
    from .visibility import raycast

    if not isinstance(solution, RadiositySolution):
        raise TypeError(f"gather_indirect expects a RadiositySolution, got {type(solution).__name__}")
    for name, v in (("width", width), ("height", height), ("gather", gather), ("supersample", supersample)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if direct not in GATHER_DIRECT:
        raise ValueError(f"direct must be one of {', '.join(GATHER_DIRECT)}, got {direct!r}")
    exact = direct == "exact"
    flat = solution.flat
    cam = flat.scene.camera if camera is None else camera
    ss = int(supersample)
    k = int(math.ceil(math.sqrt(gather)))
    n_rays = k * k
    # primary hits at the sub-pixel sample positions
    yy, xx = np.mgrid[0:height * ss, 0:width * ss].astype(np.float64)
    sx, sy = (xx + 0.5) / ss, (yy + 0.5) / ss
    o, d = generate_rays(cam, width, height, sx, sy)
    bvh_scene = build_bvh(flat.tri_vertices, flat.sphere_centers, flat.sphere_radii)
    cos = d @ cam.forward
    hits = bvh_scene.closest_hit(o, d, cam.near / cos, cam.far / cos)
    ids = hits.primitive_id
    tri = (ids >= 0) & (ids < flat.n_triangles)
    out = np.zeros(ids.shape + (3,))
    if not tri.any():
        return out.reshape(height, ss, width, ss, 3).mean(axis=(1, 3)).astype(np.float32)
    sel = np.flatnonzero(tri.ravel())
    t_id = ids.ravel()[sel]
    rho = flat.mat_diffuse[flat.tri_material[t_id]]
    keep = rho.max(axis=1) > 0
    sel, t_id, rho = sel[keep], t_id[keep], rho[keep]
    P = o.reshape(-1, 3)[sel] + hits.t.ravel()[sel, None] * d.reshape(-1, 3)[sel]
    N = flat.tri_face_normals[t_id]
    N = np.where((np.einsum("ij,ij->i", N, d.reshape(-1, 3)[sel]) > 0)[:, None], -N, N)
    origins = offset_ray_origin(P, N)
    T, S = _frames(N)
    # the patches as the gather's targets
    p = solution.patches
    ptv, owner, cidx = _patch_triangles(p)
    corner = vertex_radiosity(p, solution.B_indirect if exact else solution.B - solution.E, "fit") / np.pi
    bvh_patch = build_bvh(ptv)
    if exact:
        from .accel import BVH
        from .raytrace import direct_radiance_at

        bvh_full = BVH.from_flat(flat)
        patch_mat = p.surf_material[p.surf]
    acc = np.zeros((len(sel), 3))
    i_str, j_str = np.divmod(np.arange(n_rays), k)
    per = max(1, batch // n_rays)
    for a in range(0, len(sel), per):
        b = min(len(sel), a + per)
        m = b - a
        key = (np.uint64(seed) * np.uint64(0x100000001B3)
               + (sel[a:b, None].astype(np.uint64) * np.uint64(n_rays) + np.arange(n_rays, dtype=np.uint64)[None, :])
               * np.uint64(2))
        u1 = (i_str[None, :] + _hash01(key)) / k
        u2 = (j_str[None, :] + _hash01(key + np.uint64(1))) / k
        r = np.sqrt(u1)
        phi = 2.0 * np.pi * u2
        lx, ly, lz = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u1))
        dirs = (lx[..., None] * T[a:b, None, :] + ly[..., None] * S[a:b, None, :] + lz[..., None] * N[a:b, None, :])
        org = np.broadcast_to(origins[a:b, None, :], dirs.shape).reshape(-1, 3)  # one copy a batch
        dirs = dirs.reshape(-1, 3)
        h = bvh_patch.closest_hit(org, dirs)
        hit = h.primitive_id >= 0
        val = np.zeros((m * n_rays, 3))
        if hit.any():
            t = h.primitive_id[hit]
            pp = owner[t]
            front = np.einsum("ij,ij->i", dirs[hit], p.normal[pp]) < 0
            b1, b2 = h.barycentrics[hit, 0], h.barycentrics[hit, 1]
            cv = corner[pp[:, None], cidx[t]]
            v = (1.0 - b1 - b2)[:, None] * cv[:, 0] + b1[:, None] * cv[:, 1] + b2[:, None] * cv[:, 2]
            if exact and front.any():
                dh = dirs[hit][front]
                y = org[hit][front] + h.t[hit][front, None] * dh
                v[front] += direct_radiance_at(flat, y, p.normal[pp[front]], -dh, patch_mat[pp[front]],
                                               seed=(seed * 1_000_003 + a) % (1 << 62), bvh=bvh_full)
            val[hit] = np.where(front[:, None], v, 0.0)
        acc[a:b] = val.reshape(m, n_rays, 3).mean(axis=1)
    out.reshape(-1, 3)[sel] = rho * acc
    return out.reshape(height, ss, width, ss, 3).mean(axis=(1, 3)).astype(np.float32)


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
