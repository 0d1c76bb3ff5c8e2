"""The compiled final gather of the two-pass method against a slow numpy version of the same estimator,
the ray queries split over threads, and the second reference scene."""

from __future__ import annotations

import numpy as np
import pytest

import render3d as r3
from render3d.accel import BVH
from render3d.radiosity import _patch_triangles, solve_radiosity, vertex_radiosity
from render3d.twopass import gather_indirect


def _naive_gather(solution, width, height, rays, seed):
    """The gather of :func:`render3d.twopass.gather_indirect` (``direct="exact"``, supersample 1)
    written with numpy and the Python ray queries: per pixel-centre hit, ``rays`` cosine-distributed
    directions through the patches, their corner-interpolated indirect radiance plus the direct
    light at the hit (``direct_radiance_at``)."""
    from render3d.camera import generate_rays
    from render3d.offset import offset_ray_origin
    from render3d.raytrace import direct_radiance_at

    flat = solution.flat
    cam = flat.scene.camera
    rng = np.random.default_rng(seed)
    o, d = generate_rays(cam, width, height)
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    scene_bvh = BVH.from_flat(flat)
    hits = scene_bvh.closest_hit(o, d, cam.near, cam.far * 2)
    ids = hits.primitive_id
    sel = np.flatnonzero((ids >= 0) & (ids < flat.n_triangles))
    rho = flat.mat_diffuse[flat.tri_material[ids[sel]]]
    N = flat.tri_face_normals[ids[sel]]
    N = np.where((np.einsum("ij,ij->i", N, d[sel]) > 0)[:, None], -N, N)
    P = offset_ray_origin(o[sel] + hits.t[sel, None] * d[sel], N)
    p = solution.patches
    ptv, owner, cidx = _patch_triangles(p)
    corner = vertex_radiosity(p, solution.B_indirect, "fit") / np.pi
    patch_bvh = BVH.from_flat(type("Soup", (), {"tri_vertices": ptv, "sphere_centers": np.zeros((0, 3)),
                                                "sphere_radii": np.zeros(0)})())
    u1, u2 = rng.random((len(sel), rays)), rng.random((len(sel), rays))
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1)], axis=-1)
    helper = np.where(np.abs(N[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    T = np.cross(N, helper)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    S = np.cross(N, T)
    dirs = (local[..., :1] * T[:, None] + local[..., 1:2] * S[:, None] + local[..., 2:] * N[:, None]).reshape(-1, 3)
    org = np.repeat(P, rays, axis=0)
    h = patch_bvh.closest_hit(org, dirs)
    val = np.zeros((len(dirs), 3))
    hit = np.flatnonzero(h.primitive_id >= 0)
    pp = owner[h.primitive_id[hit]]
    front = np.einsum("ij,ij->i", dirs[hit], p.normal[pp]) < 0
    hit, pp = hit[front], pp[front]
    b1, b2 = h.barycentrics[hit, 0], h.barycentrics[hit, 1]
    cv = corner[pp[:, None], cidx[h.primitive_id[hit]]]
    val[hit] = (1 - b1 - b2)[:, None] * cv[:, 0] + b1[:, None] * cv[:, 1] + b2[:, None] * cv[:, 2]
    y = org[hit] + h.t[hit, None] * dirs[hit]
    val[hit] += direct_radiance_at(flat, y, p.normal[pp], -dirs[hit], p.surf_material[p.surf[pp]], seed=seed + 1,
                                   bvh=scene_bvh)
    out = np.zeros((width * height, 3))
    out[sel] = rho * val.reshape(len(sel), rays, 3).mean(axis=1)
    return out.reshape(height, width, 3)


def test_the_compiled_gather_is_the_naive_estimator():
    """Both estimate the same integral: averaged over seeds, the images agree to within their noise,
    pixel by pixel and in the mean."""
    flat = r3.flatten(r3.scenes.load("cornell-box"))
    sol = solve_radiosity(flat, max_patches=150)
    fast = np.mean([gather_indirect(sol, 24, 24, gather=64, supersample=1, seed=s) for s in range(6)], axis=0)
    slow = np.mean([_naive_gather(sol, 24, 24, 64, s) for s in range(6)], axis=0)
    lit = slow.sum(axis=-1) > 0
    assert np.array_equal(lit, fast.sum(axis=-1) > 0)
    assert fast[lit].mean() == pytest.approx(slow[lit].mean(), rel=0.01)
    # per pixel: 384 rays each side; the difference is noise, a few per cent of the signal
    rel = np.abs(fast[lit] - slow[lit]).sum(axis=-1) / slow[lit].sum(axis=-1)
    assert np.median(rel) < 0.05


def test_a_gather_is_the_same_for_any_thread_count_and_seeded():
    flat = r3.flatten(r3.scenes.load("cornell-box"))
    sol = solve_radiosity(flat, max_patches=100)
    a = gather_indirect(sol, 20, 16, gather=9, seed=3)
    import numba

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        b = gather_indirect(sol, 20, 16, gather=9, seed=3)
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, gather_indirect(sol, 20, 16, gather=9, seed=4))
    with pytest.raises(ValueError, match="gather must be at most"):
        gather_indirect(sol, 8, 8, gather=1 << 15)


def test_ray_queries_split_over_threads_answer_as_one_call():
    """A batch large enough to be split over the threads gives what its parts give alone."""
    flat = r3.flatten(r3.scenes.load("cornell-box"))
    bvh = BVH.from_flat(flat)
    rng = np.random.default_rng(1)
    n = 50_000
    o = rng.uniform(-0.9, 0.9, (n, 3))
    d = rng.normal(size=(n, 3))
    whole = bvh.closest_hit(o, d)
    parts = [bvh.closest_hit(o[a:a + 10_000], d[a:a + 10_000]) for a in range(0, n, 10_000)]
    assert np.array_equal(whole.primitive_id, np.concatenate([p.primitive_id for p in parts]))
    assert np.array_equal(whole.t, np.concatenate([p.t for p in parts]))
    assert whole.tests == sum(p.tests for p in parts)


def test_the_second_reference_scene():
    """side-light: the light on a wall (not the ceiling), a sphere of triangles, a tilted box; all
    diffuse; radiosity meshes it."""
    flat = r3.flatten(r3.scenes.load("side-light"))
    light = flat.scene.lights[int(flat.area_lights[0])]
    normal = np.cross(light.to_world[:3, 0], light.to_world[:3, 1])
    normal /= np.linalg.norm(normal)
    assert normal[0] < -0.9 and normal[1] < -0.2  # towards the room, tilted down
    assert len(flat.sphere_radii) == 0 and flat.n_triangles > 300
    box = next(m for m in flat.scene.meshes if m.name == "tilted-box")
    up = box.to_world[:3, 1] / np.linalg.norm(box.to_world[:3, 1])
    assert np.degrees(np.arccos(up[1])) == pytest.approx(25.0, abs=0.01)
    assert r3.render(flat, 32, 32, method="radiosity", max_patches=600).image.max() > 0


def test_the_mitsuba_scene_of_the_cornell_box_is_mitsubas_own():
    """benchmarks.mitsuba_ref.mitsuba_scene builds Mitsuba's scene from render3d's triangles; on the
    Cornell box it renders what Mitsuba's own cornell_box() renders, to within the noise."""
    pytest.importorskip("mitsuba", reason="Mitsuba 3 is an optional reference peer (pip install mitsuba)")
    import mitsuba as mi

    from benchmarks.mitsuba_ref import (
        comparison_mask,
        mitsuba_cornell,
        mitsuba_scene,
        rel_rmse,
    )

    flat = r3.flatten(r3.scenes.load("cornell-box"))
    mask = comparison_mask(flat, r3.render(flat, 32, 32).primitive_id)
    own = mitsuba_cornell(32, 256, "direct", seed=1)
    other = mitsuba_cornell(32, 256, "direct", seed=2)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        ours = np.array(mi.render(mi.load_dict(mitsuba_scene(flat, 32, 256, "direct", tmp)), spp=256, seed=3))[..., :3]
    noise = rel_rmse(other, own, mask)
    assert rel_rmse(ours, own, mask) < 1.3 * noise
    assert ours[mask].mean() == pytest.approx(own[mask].mean(), rel=0.01)
