"""Shadows (shadow maps), texture mapping with mipmaps, bump mapping and fog of the shading stage.

References are analytic: projections of occluders, similar triangles for penumbrae, perspective
division for texture coordinates, atan(slope) for bump normals, the fog formulas; the mipmap is
checked against plain means and the uv derivatives against finite differences of the rasteriser's
own barycentrics.
"""

import math

import numpy as np
import pytest

from render3d import AreaLight, Camera, DirectionalLight, Fog, Material, Mesh, PointLight, Scene, flatten, render
from render3d.camera import generate_rays
from render3d.shading import fog_factor, illuminate, shade
from render3d.shadows import (DEFAULT_SHADOW_BIAS, area_light_samples, cube_map, directional_map,
                              stratified_square)
from render3d.texture import MipMap, sample, uv_derivatives

SQUARE = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
UP = [[0, 1, 2], [2, 3, 0]]        # winding normal +z
DOWN = [[0, 2, 1], [2, 0, 3]]      # winding normal -z


def top_camera(extent, cx=0.0, cy=0.0, axis="y"):
    """Orthographic camera at z = 5 looking down -z (image right +x, image up +y)."""
    m = np.eye(4)
    m[:3, 3] = [cx, cy, 5.0]
    return Camera(to_world=m, projection="orthographic", ortho_extent=extent, fov_axis=axis, near=0.1, far=100.0)


def quad(half, z=0.0, faces=UP, uvs=None, offset=(0.0, 0.0)):
    v = SQUARE * [half, half, 0.0] + [offset[0], offset[1], z]
    return Mesh(vertices=v, faces=faces, uvs=uvs)


def plane_with_occluder(lights, occ_half=0.5, occ_height=1.0, ambient=0.1, extent=3.2):
    """A 6 x 6 lit plane at z = 0 and a square occluder facing down (culled from the top camera)."""
    return Scene(camera=top_camera(extent), meshes=[quad(3.0), quad(occ_half, occ_height, DOWN)],
                 materials=[Material(diffuse=0.8, ambient=1.0)], lights=lights, ambient=ambient)


def pixel_xy(cam, w, h):
    o, _ = generate_rays(cam, w, h)
    return o[..., 0], o[..., 1]


def square_distance(x, y, cx, cy, half):
    """Unsigned distance from (x, y) to the outline of the axis-aligned square."""
    dx, dy = np.abs(x - cx) - half, np.abs(y - cy) - half
    outside = np.hypot(np.maximum(dx, 0), np.maximum(dy, 0))
    inside = np.minimum(-dx, -dy)
    return np.where((dx <= 0) & (dy <= 0), inside, outside)


def shadow_classes(scene, res, w=256, **kw):
    r = render(scene, w, w, backface=True, shadows=True, shadow_resolution=res, **kw)  # occluder culled
    ambient = 0.1 * 1.0 * 1.0
    hit = r.primitive_id >= 0
    assert hit.all()
    assert np.all(r.primitive_id < 2)          # only the plane: the occluder is culled from the view
    shadowed = np.all(np.abs(r.image - ambient) < 1e-6, axis=2)
    return r, shadowed


# --------------------------------------------------------------------------- shadows


@pytest.mark.parametrize("mode, H, h, a, extent", [
    ("phong", 4.0, 1.0, 0.5, 3.2), ("gouraud", 4.0, 1.0, 0.5, 3.2), ("flat", 4.0, 1.0, 0.5, 3.2),
    ("phong", 1.2, 0.6, 0.9, 5.0)])            # the last one's occluder spans five cube faces
def test_point_light_shadow_outline_matches_the_analytic_projection(mode, H, h, a, extent):
    res, w = 256, 256
    L = np.array([0.1, -0.05, H])               # off-centre, so a mirrored map would show
    scene = plane_with_occluder([PointLight(L)], a, h, extent=extent)
    r, shadowed = shadow_classes(scene, res, w, shading=mode)      # shadows are per pixel in every mode
    x, y = pixel_xy(scene.camera, w, w)
    k = H / (H - h)                             # central projection from L onto z = 0
    cx, cy, half = L[0] * (1 - k), L[1] * (1 - k), a * k
    truth = (np.abs(x - cx) < half) & (np.abs(y - cy) < half)
    dist = square_distance(x, y, cx, cy, half)
    # a cube-map texel seen from the light at distance d covers at most d * (2 / res) / cos(incidence)
    d = np.sqrt((x - L[0]) ** 2 + (y - L[1]) ** 2 + H**2)
    texel = d * (2.0 / res) / (H / d)
    band = dist <= 2.0 * texel
    wrong = shadowed != truth
    assert truth.sum() > 5000 and band.sum() > 500
    assert wrong[~band].sum() == 0                       # nothing wrong away from the outline
    frac = wrong[band].mean()
    assert frac < 0.35, frac                             # the band is 4 texels wide; errors < 1 texel
    # shadowed points keep exactly the ambient term; lit ones are brighter
    assert np.all(r.image[~shadowed] > 0.1 + 1e-3)


def test_directional_light_shadow_outline_matches_the_analytic_projection():
    direction = np.array([0.3, 0.2, -1.0])
    res, w, a, h = 256, 256, 0.5, 1.0
    scene = plane_with_occluder([DirectionalLight(direction)], a, h)
    r, shadowed = shadow_classes(scene, res, w)
    x, y = pixel_xy(scene.camera, w, w)
    sx, sy = -direction[0] / direction[2] * h, -direction[1] / direction[2] * h
    truth = (np.abs(x - sx) < a) & (np.abs(y - sy) < a)
    dist = square_distance(x, y, sx, sy, a)
    # the orthographic map spans at most the scene's bounding-sphere diameter (+ 2 texels)
    lo, hi = np.array([-3.0, -3.0, 0.0]), np.array([3.0, 3.0, h])
    texel = np.linalg.norm(hi - lo) * (1 + 2 / res) / res
    cos_i = -direction[2] / np.linalg.norm(direction)
    band = dist <= 2.0 * texel / cos_i
    wrong = shadowed != truth
    assert truth.sum() > 5000
    assert wrong[~band].sum() == 0
    assert wrong[band].mean() < 0.35


@pytest.mark.parametrize("light", [PointLight([2.5, 0.5, 1.5]), DirectionalLight([0.8, 0.3, -0.5])])
def test_no_acne_with_the_default_bias_and_acne_without_bias(light):
    scene = Scene(camera=top_camera(5.0), meshes=[quad(3.0)], materials=[Material(diffuse=0.8, ambient=1.0)],
                  lights=[light], ambient=0.1)
    lit = render(scene, 128, 128, shading="phong").image
    good = render(scene, 128, 128, shading="phong", shadows=True, shadow_resolution=128).image
    assert np.array_equal(good, lit)                      # 0 pixels wrongly shadowed
    acne = render(scene, 128, 128, shading="phong", shadows=True, shadow_resolution=128, shadow_bias=(0, 0)).image
    dark = np.all(np.abs(acne - 0.1) < 1e-6, axis=2)
    assert dark.mean() > 0.2, dark.mean()                 # shadow acne: a large share self-shadowed
    # the constant term alone (no slope term) does not cure a tilted plane at this resolution
    const = render(scene, 128, 128, shading="phong", shadows=True, shadow_resolution=128, shadow_bias=(0.05, 0)).image
    assert not np.array_equal(const, lit)


def test_sphere_occluder_casts_the_analytic_disc():
    H, c, rad = 4.0, 1.5, 0.5
    scene = Scene(camera=top_camera(3.0), meshes=[quad(3.0)], spheres=[], materials=[Material()],
                  lights=[PointLight([0, 0, H])])
    from render3d import Sphere

    scene = Scene(camera=scene.camera, meshes=scene.meshes, spheres=[Sphere([0, 0, c], rad)],
                  materials=scene.materials, lights=scene.lights)
    f = flatten(scene)
    sm = cube_map(f, [0, 0, H], 512)
    xs = np.linspace(-1.5, 1.5, 301)
    X, Y = np.meshgrid(xs, xs)
    P = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    v = sm.visibility(P, np.tile([0, 0, 1.0], (len(P), 1)))
    R = H * math.tan(math.asin(rad / (H - c)))           # tangent cone meets the plane
    rho = np.hypot(P[:, 0], P[:, 1])
    texel = np.hypot(rho, H) * (2 / 512) / (H / np.hypot(rho, H))
    far = np.abs(rho - R) > 2 * texel
    assert np.array_equal((v < 0.5)[far], (rho < R)[far])


def test_area_light_penumbra_grows_with_the_light_size_as_similar_triangles_predict():
    H, h = 4.0, 1.0
    widths = []
    for size in (0.6, 1.2, 2.4):
        light = AreaLight.rectangle([-size / 2, -size / 2, H], [0, size, 0], [size, 0, 0], radiance=5.0)  # faces -z
        occ = Mesh(vertices=[[-4.0, -3, h], [0.0, -3, h], [0.0, 3, h], [-4.0, 3, h]], faces=DOWN)
        scene = Scene(camera=top_camera(2.0, axis="x"), meshes=[quad(4.0), occ],
                      materials=[Material(diffuse=1.0, ambient=0.0)], lights=[light])
        kw = dict(backface=True, shadow_samples=64, shadow_resolution=256)
        on = render(scene, 200, 20, shadows=True, **kw)
        off = render(scene, 200, 20, shadows=False, **kw)
        ok = (on.primitive_id == 0) | (on.primitive_id == 1)
        assert ok.all()
        ratio = (on.image[..., 0] / off.image[..., 0]).mean(axis=0)        # across x
        x, _ = pixel_xy(scene.camera, 200, 20)
        dx = x[0, 1] - x[0, 0]
        assert ratio[0] < 0.01 and ratio[-1] > 0.99                       # umbra on the left, lit right
        assert np.all(np.diff(ratio) > -0.02)                             # rising across the penumbra
        # a linear ramp of width w has  integral 4 r (1 - r) dx = 2 w / 3
        widths.append(1.5 * np.sum(4 * ratio * (1 - ratio)) * dx)
        expected = size * h / (H - h)
        assert widths[-1] == pytest.approx(expected, rel=0.1), (size, widths[-1], expected)   # measured within 4 %
    assert widths[0] < widths[1] < widths[2]


def test_shadows_on_the_cornell_box_darken_only_and_keep_the_emitter():
    from render3d import scenes

    sc = scenes.load("cornell-box")
    a = render(sc, 48, 48, shading="gouraud").image
    b = render(sc, 48, 48, shading="gouraud", shadows=True).image
    assert np.all(np.isfinite(b)) and np.all(b <= a + 1e-6)
    assert (b < a - 1e-3).any(axis=2).mean() > 0.05          # box shadows on floor and walls
    light = np.isin(render(sc, 48, 48).primitive_id, [34, 35])
    assert np.array_equal(a[light], b[light])


def test_area_light_sampling_converges_to_the_centre_far_away_and_is_stratified():
    light = AreaLight.rectangle([-0.5, -0.5, 2.0], [0, 1.0, 0], [1.0, 0, 0], radiance=3.0)
    scene = Scene(camera=top_camera(3.0), meshes=[quad(1.0)], materials=[Material(diffuse=1.0, ambient=0.0)],
                  lights=[light])
    f = flatten(scene)
    far = [[0.0, 0.0, -200.0]]
    c = illuminate(f, far, [[0, 0, 1.0]], [[0, 0, 1.0]], [0])
    s = illuminate(f, far, [[0, 0, 1.0]], [[0, 0, 1.0]], [0], samples=64)
    assert s[0, 0] == pytest.approx(c[0, 0], rel=1e-3)
    pts, nrm = area_light_samples(light, 16, seed=3)
    assert np.allclose(pts[:, 2], 2.0) and np.allclose(nrm, [0, 0, -1])
    cells = np.floor((pts[:, :2] + 0.5) * 4).astype(int)          # 16 = 4 x 4 equal strata
    assert len({tuple(k) for k in cells}) == 16
    # a sphere light: samples on its surface with the cosine average 1/4 of L_e 4 pi r^2 = L_e pi r^2
    sph = Scene(meshes=[quad(1.0)], lights=[AreaLight(shape="sphere", center=[0, 0, 0], radius=0.5, radiance=2.0)])
    fs = flatten(sph)
    P, N = [[0, 0, 100.0], [30, 40, -20.0]], [[0, 0, -1.0], [-0.6, -0.8, 0.0]]
    centre = illuminate(fs, P, N, N, [0, 0])
    assert np.allclose(illuminate(fs, P, N, N, [0, 0], samples=256), centre, rtol=0.03)   # measured 1.3 %
    st = stratified_square(7, np.random.default_rng(0))           # not a square number: still 7 strata
    assert st.shape == (7, 2) and np.all((st >= 0) & (st < 1))


def test_shadow_option_validation():
    scene = plane_with_occluder([PointLight([0, 0, 4.0])])
    for kw in (dict(shadow_samples=0), dict(shadow_samples=2.5), dict(shadow_bias=(np.nan, 1)),
               dict(shadow_bias=(-1, 0)), dict(shadow_pcf=2), dict(shadow_resolution=0),
               dict(shadow_resolution=10**6), dict(textures="anisotropic")):
        with pytest.raises(ValueError):
            render(scene, 8, 8, shadows=True, **kw)
    assert DEFAULT_SHADOW_BIAS == (0.5, 1.5)


def test_pcf_softens_the_edge_only():
    scene = plane_with_occluder([PointLight([0.0, 0.0, 4.0])])
    hard = render(scene, 128, 128, backface=True, shadows=True, shadow_resolution=64).image
    soft = render(scene, 128, 128, backface=True, shadows=True, shadow_resolution=64, shadow_pcf=3).image
    mid = (soft[..., 0] > 0.1 + 1e-6) & (soft[..., 0] < hard[..., 0].max() - 1e-6) & (np.abs(soft - hard) > 1e-6)[..., 0]
    assert mid.sum() > 20                                     # intermediate values along the outline
    assert np.array_equal(soft[:5], hard[:5])                 # far from the outline: unchanged


# --------------------------------------------------------------------------- textures


def write_png(path, pixels, bit_depth=8):
    from colorproc.io import write_image

    write_image(str(path), pixels, bit_depth=bit_depth)
    return str(path)


def test_mipmap_levels_are_box_means_also_for_odd_sizes():
    rng = np.random.default_rng(1)
    img = rng.random((5, 7, 3))
    mip = MipMap(img)
    assert [l.shape[:2] for l in mip.levels] == [(5, 7), (2, 3), (1, 1)]
    for l in mip.levels:
        assert np.allclose(l.reshape(-1, 3).mean(axis=0), img.reshape(-1, 3).mean(axis=0))
    even = rng.random((8, 4, 1))
    m2 = MipMap(even)
    assert np.allclose(m2.levels[1][0, 0, 0], even[:2, :2, 0].mean())
    with pytest.raises(ValueError):
        MipMap(np.full((2, 2), np.nan))
    with pytest.raises(ValueError):
        MipMap(np.zeros((2, 2, 2)))


def _box_reduce(level):
    """The exact area-weighted reduction to half the size (rounded down), one output texel at a time:
    the slow reference of the mipmap's OpenCV reduction."""
    h, w = level.shape[:2]
    mh, mw = max(1, h // 2), max(1, w // 2)
    out = np.zeros((mh, mw, level.shape[2]))
    for i in range(mh):
        y0, y1 = i * h / mh, (i + 1) * h / mh
        wy = np.clip(np.minimum(np.arange(h) + 1, y1) - np.maximum(np.arange(h), y0), 0, None)
        for j in range(mw):
            x0, x1 = j * w / mw, (j + 1) * w / mw
            wx = np.clip(np.minimum(np.arange(w) + 1, x1) - np.maximum(np.arange(w), x0), 0, None)
            out[i, j] = np.einsum("h,w,hwc->c", wy, wx, level) / (wy.sum() * wx.sum())
    return out


@pytest.mark.parametrize("shape", [(37, 23, 3), (64, 64, 1), (3, 50, 3), (1, 9, 1)])
def test_mipmap_levels_equal_the_exact_box_reduction(shape):
    img = np.random.default_rng(7).random(shape)
    mip = MipMap(img)
    for lower, upper in zip(mip.levels, mip.levels[1:]):
        np.testing.assert_allclose(upper, _box_reduce(lower), atol=1e-7)


def test_uv_wraps_with_repeat():
    rng = np.random.default_rng(2)
    mip = MipMap(rng.random((4, 4, 3)))
    base = np.array([[0.25, 0.25], [0.6, 0.9], [0.1, 0.05]])
    for shift in ([1.0, 0.0], [-1.0, 3.0], [-2.0, -5.0]):
        for filt in ("nearest", "bilinear"):
            assert np.allclose(sample(mip, base + shift, filter=filt), sample(mip, base, filter=filt), atol=1e-12)
    # texel (row 0, column 0) is the top-left: u in [0, 1/4], v in [3/4, 1]
    assert np.array_equal(sample(mip, [[0.1, 0.9]], filter="nearest")[0], mip.levels[0][0, 0])


def test_uv_outside_the_unit_square_wraps_in_a_render(tmp_path):
    rng = np.random.default_rng(3)
    path = write_png(tmp_path / "t.png", (rng.random((8, 8, 3)) * 255).astype(np.uint8))
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    imgs = []
    for shift in ([0.0, 0.0], [2.0, -1.0]):
        sc = Scene(camera=top_camera(2.5), meshes=[Mesh(vertices=SQUARE, faces=UP, uvs=uv + shift)],
                   materials=[Material(diffuse=1.0, texture=path)], ambient=1.0)
        imgs.append(render(sc, 64, 64).image)
    assert np.allclose(imgs[0], imgs[1], atol=1e-6)
    assert imgs[0].std() > 0.05


def test_constant_1x1_texture_equals_an_untextured_material_of_its_colour(tmp_path):
    from colorproc import srgb_to_linear

    path = write_png(tmp_path / "c.png", np.array([[[200, 100, 50]]], np.uint8))
    colour = srgb_to_linear(np.array([200, 100, 50]) / 255.0)
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cam = Camera.look_at([0.4, -1.5, 3.0], [0, 0, 0], fov=50.0)
    lights = [PointLight([0.5, 0.5, 1.5]), DirectionalLight([0.2, 0.1, -1.0], intensity=0.5)]
    out = {}
    for name, mat in (("tex", Material(diffuse=1.0, specular=0.3, shininess=20, texture=path)),
                      ("plain", Material(diffuse=colour, specular=0.3, shininess=20))):
        sc = Scene(camera=cam, meshes=[Mesh(vertices=SQUARE, faces=UP, uvs=uv)], materials=[mat], lights=lights,
                   ambient=0.2)
        for mode in ("flat", "gouraud", "phong"):
            out[name, mode] = render(sc, 48, 48, shading=mode).image
    for mode in ("flat", "gouraud", "phong"):
        assert out["tex", mode].max() > 0.1
        assert np.allclose(out["tex", mode], out["plain", mode], atol=1e-6, rtol=0)


def test_receding_quad_samples_the_texture_perspective_correctly(tmp_path):
    from colorproc import linear_to_srgb

    # a 1 x 256 ramp whose texel centre value is its v
    v = 1.0 - (np.arange(256) + 0.5) / 256
    path = write_png(tmp_path / "ramp.png", np.repeat(linear_to_srgb(v)[:, None], 4, axis=1), bit_depth=16)
    # floor y = -1 from z = -1 (v = 0) to z = -9 (v = 1); camera at the origin looking down -z, fov 90
    floor = Mesh(vertices=[[-1, -1, -1.0], [1, -1, -1.0], [1, -1, -9.0], [-1, -1, -9.0]], faces=UP,
                 uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])
    cam = Camera.look_at([0, 0, 0], [0, 0, -1], fov=90.0, near=0.5)
    sc = Scene(camera=cam, meshes=[floor], materials=[Material(diffuse=1.0, texture=path)], ambient=1.0)
    W = H = 99
    for filt in ("bilinear", "trilinear"):
        r = render(sc, W, H, textures=filt)
        col = W // 2
        rows = np.flatnonzero(r.primitive_id[:, col] >= 0)
        y_ndc = 1.0 - 2.0 * (rows + 0.5) / H
        z = 1.0 / -y_ndc                                   # y / (-z) = y_ndc on the plane y = -1
        expected = (z - 1.0) / 8.0
        got = r.image[rows, col, 0]
        inner = (expected > 0.02) & (expected < 0.9)
        tol = 2e-3 if filt == "bilinear" else 1e-2
        assert np.max(np.abs(got[inner] - expected[inner])) < tol, filt
    # the middle of the quad on screen (y_ndc = -5/9): perspective-correct v = 0.1, affine would be 0.5
    mid = np.argmin(np.abs(y_ndc + 5.0 / 9.0))
    assert abs(expected[mid] - 0.1) < 0.01 and abs(got[mid] - 0.1) < 0.02


def checkerboard_scene(path):
    n, wx = 200.0, 100.0
    floor = Mesh(vertices=[[-wx, 0, 0], [wx, 0, 0], [wx, n, 0], [-wx, n, 0]], faces=UP,
                 uvs=[[0, 0], [2 * wx, 0], [2 * wx, n], [0, n]])          # one checker period per unit
    cam = Camera.look_at([0, -1.0, 1.0], [0, 12.0, 0.0], up=[0, 0, 1], fov=40.0)
    return Scene(camera=cam, meshes=[floor], materials=[Material(diffuse=1.0, texture=path)], ambient=1.0)


def test_grazing_checkerboard_mipmaps_converge_to_grey_point_sampling_aliases(tmp_path):
    checks = np.kron(np.array([[0, 255], [255, 0]], np.uint8), np.ones((8, 8), np.uint8))  # linear 0 and 1
    path = write_png(tmp_path / "check.png", checks)
    sc = checkerboard_scene(path)
    W, H = 128, 96
    res = {f: render(sc, W, H, textures=f) for f in ("trilinear", "nearest")}
    r = res["trilinear"]
    _, d = generate_rays(sc.camera, W, H)
    dist = r.depth / (d @ sc.camera.forward)
    far = (r.primitive_id >= 0) & (dist > 10.0)               # beyond 10 checker periods, grazing
    assert far.sum() > 1000
    tri, point = res["trilinear"].image[..., 0][far], res["nearest"].image[..., 0][far]
    assert abs(tri.mean() - 0.5) < 0.01 and tri.var() < 1e-3, (tri.mean(), tri.var())   # measured 2e-4
    assert point.var() > 0.2, point.var()                     # measured 0.25: binary values, aliasing
    # close to the camera both show the checks
    close = (r.primitive_id >= 0) & (dist < 3.0)
    assert close.sum() > 100 and res["trilinear"].image[..., 0][close].var() > 0.1


def test_analytic_uv_derivatives_match_finite_differences_of_the_rasteriser():
    from render3d.camera import projection_matrix, view_matrix
    from render3d.raster import rasterize

    tri = Mesh(vertices=[[-2, -1, -2.0], [2, -1, -6.0], [0, 2, -9.0]], faces=[[0, 1, 2]],
               uvs=[[0, 0], [3, 0.5], [1, 4]])
    cam = Camera.look_at([0, 0, 0], [0, 0, -1], fov=70.0)
    sc = Scene(camera=cam, meshes=[tri], materials=[Material()])
    f = flatten(sc)
    W, H = 80, 60
    rb = rasterize(f, W, H)
    b = rb.barycentrics
    bb = np.stack([1 - b[..., 0] - b[..., 1], b[..., 0], b[..., 1]], axis=-1)
    uv = bb @ f.tri_uvs[0]
    inside = rb.primitive_id == 0
    ok = inside[1:-1, 1:-1] & inside[1:-1, 2:] & inside[1:-1, :-2] & inside[2:, 1:-1] & inside[:-2, 1:-1]
    rr, cc = np.nonzero(ok)
    rr, cc = rr + 1, cc + 1
    fd_x = (uv[rr, cc + 1] - uv[rr, cc - 1]) / 2
    fd_y = (uv[rr + 1, cc] - uv[rr - 1, cc]) / 2
    view, proj = view_matrix(cam), projection_matrix(cam, W, H)[[0, 1, 3]]
    cw = f.tri_vertices[0] @ view[:3, :3].T + view[:3, 3]
    clip = np.broadcast_to(cw @ proj[:, :3].T + proj[:, 3], (len(rr), 3, 3))
    ax, ay = uv_derivatives(clip, np.broadcast_to(f.tri_uvs[0], (len(rr), 3, 2)), 2 * (cc + 0.5) / W - 1,
                            1 - 2 * (rr + 0.5) / H, W, H)
    assert len(rr) > 300
    scale = np.abs(fd_x).max()
    assert np.max(np.abs(ax - fd_x)) < 0.02 * scale and np.max(np.abs(ay - fd_y)) < 0.02 * scale


def test_a_texture_file_is_read_once_per_render(tmp_path, monkeypatch):
    import render3d.texture as tx

    path = write_png(tmp_path / "t.png", np.full((4, 4, 3), 128, np.uint8))
    calls = []
    real = tx.load_texture_image
    monkeypatch.setattr(tx, "load_texture_image", lambda p: calls.append(p) or real(p))
    uv = SQUARE[:, :2]
    meshes = [Mesh(vertices=SQUARE * 0.4 + [dx, 0, 0], faces=UP, uvs=uv, material=k % 2)
              for k, dx in enumerate((-0.6, 0.0, 0.6))]
    sc = Scene(camera=top_camera(2.5), meshes=meshes, ambient=1.0,
               materials=[Material(texture=path), Material(diffuse=0.5, texture=path)])
    render(sc, 16, 16)
    assert calls == [path]
    render(sc, 16, 16)
    assert calls == [path, path]            # cached per render, not across renders


def test_texture_file_problems_are_clear_errors(tmp_path):
    sc = Scene(camera=top_camera(2.5), meshes=[Mesh(vertices=SQUARE, faces=UP, uvs=SQUARE[:, :2])],
               materials=[Material(texture=str(tmp_path / "missing.png"))], ambient=1.0)
    with pytest.raises(Exception) as info:
        render(sc, 8, 8)
    assert "missing.png" in str(info.value)
    assert render(sc, 8, 8, textures=False).image.max() > 0     # textures off: the file is not read


# --------------------------------------------------------------------------- bump mapping


def bump_scene(path, scale, mode_light, tilt=0.0):
    uv = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    mat = Material(diffuse=1.0, ambient=0.0, bump_map=path, bump_scale=scale)
    light = DirectionalLight([math.sin(tilt), 0.0, -math.cos(tilt)]) if mode_light == "dir" else PointLight([0.3, 0.2, 2.0])
    return Scene(camera=top_camera(2.2), meshes=[Mesh(vertices=SQUARE, faces=UP, uvs=uv)], materials=[mat],
                 lights=[light])


def test_constant_height_field_leaves_the_shading_unchanged(tmp_path):
    path = write_png(tmp_path / "flat.png", np.full((16, 16), 0.5), bit_depth=16)
    bumped = bump_scene(path, 3.0, "point")
    plain = Scene(camera=bumped.camera, meshes=bumped.meshes, materials=[Material(diffuse=1.0, ambient=0.0)],
                  lights=bumped.lights)
    for mode in ("flat", "phong"):
        assert np.array_equal(render(bumped, 40, 40, shading=mode).image, render(plain, 40, 40, shading=mode).image)
    # Gouraud shades bump-mapped materials per pixel (documented): equal to Phong
    assert np.allclose(render(bumped, 40, 40, shading="gouraud").image, render(plain, 40, 40, shading="phong").image,
                       atol=1e-6)


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_linear_ramp_height_field_tilts_the_normal_by_atan_of_its_slope(tmp_path, mode):
    W = 256
    ramp = np.repeat(((np.arange(W) + 0.5) / W)[None, :], 8, axis=0)     # h = u
    path = write_png(tmp_path / "ramp.png", ramp, bit_depth=16)
    bump_scale = 1.2                # B = 1.2 u over the quad's 2 world units of u: slope 0.6
    slope = bump_scale / 2.0
    tilt = math.atan(slope)
    # light straight down: I = cos(tilt); light along the tilted normal (leaning to -x): I = 1
    down = render(bump_scene(path, bump_scale, "dir"), 32, 32, shading=mode).image[8:24, 8:24, 0]
    along = render(bump_scene(path, bump_scale, "dir", tilt=tilt), 32, 32, shading=mode).image[8:24, 8:24, 0]
    measured = np.arccos(np.clip(down, -1, 1))
    assert np.max(np.abs(measured - tilt)) < 1e-3          # stated tolerance: 1 mrad (16-bit heights)
    assert np.max(np.abs(along - 1.0)) < 1e-6
    flipped = render(bump_scene(path, -bump_scale, "dir", tilt=tilt), 32, 32, shading=mode).image[8:24, 8:24, 0]
    assert np.allclose(flipped, math.cos(2 * tilt), atol=1e-5)   # negative scale leans the other way


# --------------------------------------------------------------------------- fog


def test_fog_factor_formulas():
    lin = Fog(mode="linear", start=2.0, end=10.0)
    d = np.array([0.0, 2.0, 6.0, 10.0, 50.0, np.inf])
    assert np.allclose(fog_factor(lin, d), [1.0, 1.0, 0.5, 0.0, 0.0, 0.0])
    for mode, g in (("exponential", lambda x: np.exp(-x)), ("exponential2", lambda x: np.exp(-x * x))):
        fg = Fog(mode=mode, density=0.3)
        d = np.array([0.0, 1.0, 2.5, 7.0, np.inf])
        assert np.allclose(fog_factor(fg, d), g(0.3 * d), rtol=1e-12, atol=0)
        assert fog_factor(fg, [0.0])[0] == 1.0 and fog_factor(fg, [np.inf])[0] == 0.0
    assert np.all(fog_factor(Fog(mode="exponential", density=0.0), [0.0, 5.0, np.inf]) == 1.0)
    with pytest.raises(ValueError):
        fog_factor(lin, [np.nan])


@pytest.mark.parametrize("mode", ["linear", "exponential", "exponential2"])
def test_fog_in_a_render_uses_the_eye_distance_and_fills_the_background(mode):
    floor = Mesh(vertices=[[-3, -1, 0.0], [3, -1, 0.0], [3, -1, -40.0], [-3, -1, -40.0]], faces=[[0, 2, 1], [2, 0, 3]])
    cam = Camera.look_at([0, 0, 2], [0, -0.5, -10], fov=60.0)
    fog = Fog(mode=mode, color=[0.2, 0.4, 0.9], start=3.0, end=20.0, density=0.15)
    kw = dict(camera=cam, meshes=[floor], materials=[Material(diffuse=0.7)], lights=[DirectionalLight([0, -1, 0])],
              ambient=0.1, background=[1.0, 0.0, 0.0])
    foggy = render(Scene(fog=fog, **kw), 64, 48)
    clear = render(Scene(**kw), 64, 48)
    assert np.array_equal(render(Scene(fog=fog, **kw), 64, 48, fog=False).image, clear.image)
    hit = foggy.primitive_id >= 0
    assert 0.2 < hit.mean() < 0.9
    assert np.allclose(foggy.image[~hit], fog.color)              # infinite distance: fog colour
    o, d = generate_rays(cam, 64, 48)
    dist = foggy.depth / (d @ cam.forward)                        # view depth -> eye distance
    if mode == "linear":
        f = np.clip((fog.end - dist) / (fog.end - fog.start), 0, 1)
    elif mode == "exponential":
        f = np.exp(-fog.density * dist)
    else:
        f = np.exp(-(fog.density * dist) ** 2)
    expected = f[..., None] * clear.image + (1 - f[..., None]) * fog.color
    assert np.allclose(foggy.image[hit], expected[hit], atol=2e-5)
    assert dist[hit].min() < 3.5 and dist[hit].max() > 20.0       # both ends of the range are seen


def test_shadow_map_api_validation():
    f = flatten(plane_with_occluder([PointLight([0, 0, 4.0])]))
    sm = cube_map(f, [0, 0, 4.0], 16)
    assert sm.depth.shape == (6, 16, 16) and sm.depth.dtype == np.float32
    # faces +x, -x, +y, -y, +z, -z: only -z sees the 6 x 6 plane 4 below, over |NDC| < 3/4: 12 x 12 texels
    assert [int(np.isfinite(d).sum()) for d in sm.depth] == [0, 0, 0, 0, 0, 144]
    with pytest.raises(ValueError):
        sm.visibility([[np.nan, 0, 0]], [[0, 0, 1.0]])
    with pytest.raises(ValueError):
        sm.visibility([[0, 0, 0.0]], [[0, 0, 1.0], [0, 0, 1.0]])
    with pytest.raises(ValueError):
        cube_map(f, [np.inf, 0, 0], 16)
    with pytest.raises(ValueError):
        directional_map(f, [0, 0, 0], 16)
    with pytest.raises(ValueError):
        cube_map(f, [0, 0, 4.0], 0)
    half = cube_map(f, [0, 0, 4.0], 16, axis=[0, 0, -1.0], hemisphere=True)
    assert half.depth.shape == (5, 16, 16)


@pytest.mark.parametrize("light", [PointLight([2.0, 3.0, 3.0]), DirectionalLight([-0.5, -1.0, -0.7])])
def test_no_self_shadowing_on_a_curved_surface_with_the_default_bias(light):
    from render3d import Sphere

    sc = Scene(camera=Camera.look_at([0, 0, 5], [0, 0, 0], fov=40.0), spheres=[Sphere([0, 0, 0], 1.0)],
               materials=[Material(diffuse=0.8, specular=0.5, shininess=20)], lights=[light])
    lit = render(sc, 120, 120).image
    shadowed = render(sc, 120, 120, shadows=True, shadow_resolution=120).image
    assert (lit > 1e-3).any(axis=2).sum() > 2000
    assert np.array_equal(shadowed, lit)        # a convex sphere never shadows its lit side


def test_orthographic_fog_uses_the_view_depth():
    floor = Mesh(vertices=[[-3, -3, 0.0], [3, -3, 0.0], [3, 3, -6.0], [-3, 3, -6.0]], faces=UP)
    fog = Fog(mode="exponential", color=0.5, density=0.2)
    kw = dict(camera=top_camera(5.0), meshes=[floor], materials=[Material(diffuse=0.7)], ambient=1.0)
    foggy, clear = render(Scene(fog=fog, **kw), 32, 32), render(Scene(**kw), 32, 32)
    hit = foggy.primitive_id >= 0
    f = np.exp(-0.2 * foggy.depth[hit])[:, None]
    assert np.allclose(foggy.image[hit], f * clear.image[hit] + (1 - f) * 0.5, atol=1e-6)
    assert foggy.depth[hit].max() - foggy.depth[hit].min() > 4.0
