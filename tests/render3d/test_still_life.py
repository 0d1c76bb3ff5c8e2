"""The bundled still-life scene: every feature present, its maps reproducible, its tessellation rule."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import render3d
from colorproc.io import read_image
from render3d.scenes.still_life import segments_for, still_life, torus_mesh_arrays
from render3d.scenes import textures


@pytest.fixture(scope="module")
def scene():
    return render3d.scenes.load("still-life")


def test_every_feature_is_present(scene):
    mats = scene.materials
    assert any(m.texture for m in mats) and any(m.bump_map for m in mats)
    assert any(float(np.max(m.reflectance)) > 0.5 for m in mats), "a mirror"
    assert any(float(np.max(m.transmittance)) > 0.5 and m.ior > 1 for m in mats), "a glass object"
    assert len(scene.spheres) >= 2
    names = [m.name for m in scene.meshes]
    assert "cube" in names and "octahedron" in names and any(n.startswith("torus") for n in names)
    kinds = {type(light).__name__ for light in scene.lights}
    assert {"AreaLight", "PointLight"} <= kinds
    assert scene.fog is None
    assert render3d.scenes.load("still-life", fog=True).fog is not None
    for m in mats:
        for path in (m.texture, m.bump_map):
            if path:
                assert read_image(path).pixels.size > 0


def test_bundled_maps_equal_their_generators():
    wood = read_image(textures.WOOD_FILE)
    assert wood.bit_depth == 8 and wood.shape == (256, 256, 3)
    np.testing.assert_array_equal(np.round(wood.pixels * 255.0), textures.wood())
    bricks = read_image(textures.BRICKS_FILE)
    assert bricks.bit_depth == 16 and bricks.shape == (256, 256)
    np.testing.assert_array_equal(np.round(bricks.pixels.astype(np.float64) * 65535.0), textures.bricks_height())


def test_maps_tile_seamlessly():
    # the jump across the wrap-around seam is no larger than the largest jump inside the map
    for img in (textures.wood().astype(float), textures.bricks_height().astype(float)):
        for axis in (0, 1):
            inner = np.abs(np.diff(img, axis=axis)).max()
            seam = np.abs(np.take(img, 0, axis=axis) - np.take(img, -1, axis=axis)).max()
            assert seam <= inner


@pytest.mark.parametrize("res", [16, 64, 256, 1024, 4096])
def test_tessellation_rule_is_the_fewest_segments_within_tolerance(res):
    r, dist, fov, tol = 0.41, 4.3, 40.0, 0.5
    n = segments_for(r, dist, fov, res, tol)
    px = r * res / (2 * dist * math.tan(math.radians(fov) / 2))
    sag = lambda k: px * (1 - math.cos(math.pi / k))  # noqa: E731
    assert 8 <= n <= 512
    if 8 < n < 512:
        assert sag(n) <= tol < sag(n - 1)
    elif n == 8:
        assert sag(8) <= tol or px <= tol
    # the finer the image, the more segments (never fewer)
    assert segments_for(r, dist, fov, 2 * res, tol) >= n


def test_torus_tessellation_follows_the_image_size():
    coarse = render3d.scenes.load("still-life", resolution=128)
    fine = render3d.scenes.load("still-life", resolution=2048)
    n_coarse = next(m for m in coarse.meshes if m.name.startswith("torus")).n_triangles
    n_fine = next(m for m in fine.meshes if m.name.startswith("torus")).n_triangles
    assert n_fine > 4 * n_coarse


def test_torus_is_closed_and_outward():
    v, f, nrm, _ = torus_mesh_arrays(1.0, 0.25, 24, 10)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2), "every edge shared by exactly two triangles"
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(np.einsum("ij,ij->i", face_n, nrm[f].mean(axis=1)) > 0)
    # divergence theorem: the volume of the closed mesh is near 2 pi^2 R r^2 (polygonal: a little less)
    vol = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6
    exact = 2 * math.pi**2 * 1.0 * 0.25**2
    assert 0.9 * exact < vol < exact


def test_lamp_faces_the_table_and_objects_rest_on_it(scene):
    lamp = next(light for light in scene.lights if type(light).__name__ == "AreaLight")
    np.testing.assert_allclose(lamp.normal, [0, -1, 0], atol=1e-12)
    for s in scene.spheres:
        assert s.center[1] == pytest.approx(s.radius)
    flat = render3d.flatten(scene)
    for i, m in enumerate(scene.meshes[2:], start=2):
        lo = flat.tri_vertices[flat.tri_source == i][..., 1].min()
        assert lo == pytest.approx(0.0, abs=1e-9), m.name


def test_round_trips_through_the_json_format(scene, tmp_path):
    path = tmp_path / "still-life.json"
    render3d.save_scene(scene, path)
    # the saved scene names the package's texture files: outside its folder, so they are allowed here
    with pytest.raises(render3d.SceneFileError, match="outside the folder"):
        render3d.load_scene(path)
    back = render3d.load_scene(path, allow_paths=[Path(render3d.scenes.__file__).parent / "data"])
    a, b = render3d.flatten(scene), render3d.flatten(back)
    np.testing.assert_allclose(a.tri_vertices, b.tri_vertices, atol=1e-12)
    assert [m.texture for m in back.materials] == [m.texture for m in scene.materials]


def test_renders_with_every_object_visible(scene):
    # the z-buffer shows every object, and says that it draws the mirror and the glass plainly
    with pytest.warns(render3d.errors.SceneWarning, match=r"zbuffer draws the scene's \d+ reflective and \d+ "
                      r"transparent materials without reflection and refraction"):
        r = render3d.render(scene, 160, 120, method="zbuffer", shading="phong")
    flat = r.flat
    seen = set(np.unique(r.primitive_id[r.primitive_id >= 0]).tolist())
    tri_sources = {int(flat.tri_source[i]) for i in seen if i < flat.n_triangles}
    assert set(range(len(scene.meshes))) <= tri_sources
    spheres = {i - flat.n_triangles for i in seen if i >= flat.n_triangles}
    assert spheres == set(range(len(scene.spheres)))
    assert np.isfinite(r.image).all() and r.image.min() >= 0


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "512"])
def test_bad_resolution(bad):
    with pytest.raises(ValueError, match="resolution"):
        still_life(resolution=bad)
