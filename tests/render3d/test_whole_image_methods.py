"""render(method="raytrace" | "radiosity" | "two-pass"): routing, options, primary buffers, energy."""

from __future__ import annotations

import numpy as np
import pytest

import render3d


@pytest.fixture(scope="module")
def cbox():
    return render3d.flatten(render3d.scenes.load("cornell-box"))


def test_raytrace_through_render(cbox):
    r = render3d.render(cbox, 40, 32, method="ray-tracing", spp=2, light_samples=2, seed=3)
    assert r.method == "raytrace" and r.image.shape == (32, 40, 3) and r.image.dtype == np.float32
    ref = render3d.render(cbox, 40, 32, method="raycast")
    np.testing.assert_array_equal(r.primitive_id, ref.primitive_id)
    assert np.isfinite(r.image).all() and r.image.min() >= 0
    with pytest.raises(ValueError, match="reversed_z"):
        render3d.render(cbox, 8, 8, method="raytrace", reversed_z=True)
    with pytest.raises(TypeError):
        render3d.render(cbox, 8, 8, method="raytrace", max_patches=10)


def test_radiosity_and_two_pass_through_render(cbox):
    rad = render3d.render(cbox, 40, 32, method="radiosity", max_patches=200)
    two = render3d.render(cbox, 40, 32, method="two-pass", max_patches=200, spp=4, light_samples=4)
    direct = render3d.render(cbox, 40, 32, method="raytrace", spp=4, light_samples=4, max_depth=0)
    ref = render3d.render(cbox, 40, 32)
    np.testing.assert_array_equal(rad.primitive_id, ref.primitive_id)
    np.testing.assert_array_equal(two.primitive_id, direct.primitive_id)
    lit = (ref.primitive_id >= 0) & (ref.primitive_id < 34)  # walls and boxes, not the lamp
    # indirect light adds energy: the two-pass image is brighter than direct light alone, and near the
    # radiosity image on average (both carry all bounces; at 200 patches the radiosity's own direct
    # light is coarse: measured 14 % darker; the accuracy against Mitsuba is tested elsewhere)
    y = lambda im: im[..., 0] * 0.2126 + im[..., 1] * 0.7152 + im[..., 2] * 0.0722  # noqa: E731
    assert y(two.image)[lit].mean() > 1.1 * y(direct.image)[lit].mean()
    assert y(two.image)[lit].mean() == pytest.approx(y(rad.image)[lit].mean(), rel=0.25)


def test_auto_ray_traces_mirrors_and_glass():
    scene = render3d.scenes.load("still-life", resolution=48)
    r = render3d.render(scene, 48, 36, method="auto", spp=1)
    assert r.method == "raytrace" and "reflective" in r.reason
    assert "raytrace" in render3d.render_methods() and "two-pass" in render3d.render_methods()


def test_two_pass_against_mitsuba_path_tracer(cbox):
    """The two-pass image against Mitsuba 3's ``path`` integrator (``max_depth=-1``, scene from
    ``mi.cornell_box()``, box pixel filter): relative RMSE of luminance over the pixels that see
    geometry (the light and 2 pixels around it excluded; ``benchmarks.raytrace_mitsuba``'s
    definition). Test size 64 x 64, Mitsuba 512 spp (its own noise about 4 % here), ours 600
    patches and 16 spp x 4 light samples: 6.0 % measured (mean ratio 1.003); held to 7 %. The issue's
    size is out of a test's time: at 256 x 256 against a 16,384-spp Mitsuba reference (18 minutes),
    2,000 patches, 256 gather rays and 64 spp x 4 light samples give 1.91 / 1.90 % for two seeds
    (mean ratio 0.9977; our own noise 1.41 % per render; ``python -m benchmarks.twopass_mitsuba``)."""
    pytest.importorskip("mitsuba", reason="Mitsuba 3 is an optional reference peer (pip install mitsuba)")
    from benchmarks.mitsuba_ref import comparison_mask, mitsuba_cornell, rel_rmse

    ref = mitsuba_cornell(64, 512, "path", seed=1)
    r = render3d.render(cbox, 64, 64, method="two-pass", max_patches=600, spp=16, light_samples=4, supersample=4)
    mask = comparison_mask(cbox, render3d.render(cbox, 64, 64).primitive_id)
    lum = np.array([0.2126, 0.7152, 0.0722])
    y, yr = r.image[mask] @ lum, ref[mask] @ lum
    err = rel_rmse(r.image, ref, mask)
    assert err < 0.07, err
    assert abs(y.mean() / yr.mean() - 1) < 0.02


def test_final_gather_agrees_with_the_patch_solution_away_from_edges(cbox):
    from scipy import ndimage

    from render3d.radiosity import render_radiosity, solve_radiosity
    from render3d.twopass import gather_indirect

    sol = solve_radiosity(cbox, max_patches=400)
    g = gather_indirect(sol, 48, 48, gather=64, supersample=1, seed=1)
    patch, buf = render_radiosity(sol, 48, 48, part="indirect")
    ids = buf.primitive_id
    # interiors of the walls: 3 pixels from any change of surface (a wall is two triangles)
    src = np.where(ids >= 0, cbox.tri_source[np.maximum(ids, 0)], -99)
    edge = np.zeros(ids.shape, bool)
    edge[1:] |= src[1:] != src[:-1]
    edge[:, 1:] |= src[:, 1:] != src[:, :-1]
    inner = (ids >= 0) & (ids < 10) & ~ndimage.binary_dilation(edge, iterations=3)
    y = lambda im: im @ np.array([0.2126, 0.7152, 0.0722])  # noqa: E731
    assert inner.sum() > 200
    assert y(g)[inner].mean() == pytest.approx(y(patch)[inner].mean(), rel=0.05)
    # deterministic for its seed, noisy across seeds
    np.testing.assert_array_equal(g, gather_indirect(sol, 48, 48, gather=64, supersample=1, seed=1))
    assert not np.array_equal(g, gather_indirect(sol, 48, 48, gather=64, supersample=1, seed=2))
    with pytest.raises(ValueError, match="gather"):
        gather_indirect(sol, 8, 8, gather=0)
    with pytest.raises(TypeError):
        gather_indirect("not a solution", 8, 8)


def test_direct_radiance_at_points_equals_the_ray_tracers_direct_light(cbox):
    # the direct light at the primary hits, computed point by point, against the ray tracer's own
    # max_depth=0 image at the pixel centres (both sample the area light; 64 samples each)
    from render3d.raytrace import direct_radiance_at

    w = h = 24
    rt = render3d.render(cbox, w, h, method="raytrace", spp=1, light_samples=64, max_depth=0, seed=5)
    from render3d.camera import generate_rays

    from render3d.accel import BVH

    cam = cbox.scene.camera
    o, d = generate_rays(cam, w, h)
    cos = d @ cam.forward
    hit = BVH.from_flat(cbox).closest_hit(o, d, cam.near / cos, cam.far / cos)
    ids = hit.primitive_id
    np.testing.assert_array_equal(ids, rt.primitive_id)
    # walls and boxes, not the lamp, and not pixels on an edge between surfaces, where a point an ulp
    # off (each computes its own) can put the shadow ray's origin behind the neighbouring wall
    src = np.where(ids >= 0, cbox.tri_source[np.maximum(ids, 0)], -99)
    edge = np.zeros(ids.shape, bool)
    edge[1:] |= src[1:] != src[:-1]
    edge[:-1] |= src[1:] != src[:-1]
    edge[:, 1:] |= src[:, 1:] != src[:, :-1]
    edge[:, :-1] |= src[:, 1:] != src[:, :-1]
    sel = (ids >= 0) & (ids < 34) & ~edge
    P = o[sel] + hit.t[sel, None] * d[sel]
    N = cbox.tri_face_normals[ids[sel]]
    N = np.where((np.einsum("ij,ij->i", N, d[sel]) > 0)[:, None], -N, N)
    got = direct_radiance_at(cbox, P, N, -d[sel], cbox.tri_material[ids[sel]], light_samples=64, seed=1)
    y = lambda im: im @ np.array([0.2126, 0.7152, 0.0722])  # noqa: E731
    want = y(rt.image[sel])
    assert sel.sum() > 250 and np.isfinite(got).all() and (got >= 0).all()
    assert y(got).mean() == pytest.approx(want.mean(), rel=0.01)
    # pixel by pixel within the two estimates' noise (64 stratified samples each: a few per cent)
    lit = want > 0.05 * want.max()
    assert np.median(np.abs(y(got)[lit] / want[lit] - 1)) < 0.03
    with pytest.raises(ValueError, match="length"):
        direct_radiance_at(cbox, P[:3], N[:2], -d[sel][:3], cbox.tri_material[ids[sel]][:3])


def test_gather_with_exact_direct_light_agrees_with_the_patch_gather(cbox):
    from render3d.radiosity import solve_radiosity
    from render3d.twopass import gather_indirect

    sol = solve_radiosity(cbox, max_patches=400)
    a = gather_indirect(sol, 32, 32, gather=64, supersample=1, seed=1, direct="exact")
    b = gather_indirect(sol, 32, 32, gather=64, supersample=1, seed=1, direct="patches")
    y = lambda im: im @ np.array([0.2126, 0.7152, 0.0722])  # noqa: E731
    ids = render3d.render(cbox, 32, 32).primitive_id
    walls = (ids >= 0) & (ids < 34)
    # the same light on average (the patches' direct light is right on average, wrong in detail)
    assert y(a)[walls].mean() == pytest.approx(y(b)[walls].mean(), rel=0.04)
    np.testing.assert_array_equal(a, gather_indirect(sol, 32, 32, gather=64, supersample=1, seed=1))
    with pytest.raises(ValueError, match="direct"):
        gather_indirect(sol, 8, 8, direct="sometimes")
