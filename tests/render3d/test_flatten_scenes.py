"""Flattening (counts, id order, transforms, normals) and the bundled scenes."""

import numpy as np
import pytest

from render3d import AreaLight, Mesh, Scene, Sphere, flatten, scenes
from render3d.loaders import cube_mesh_arrays

SMALL = [[0.286891, 0, -0.0877115, 0.335], [0, 0.3, 0, -0.7], [0.0877115, 0, 0.286891, 0.38]]
LARGE = [[0.28491, 0, 0.0939491, -0.33], [0, 0.61, 0, -0.4], [-0.0939491, 0, 0.28491, -0.28]]
LIGHT = [[0.23, 0, 0, 0], [0, 0, -0.19, 0.99], [0, 0.19, 0, 0.01]]


def test_cornell_box_matches_the_issue_numbers():
    s = scenes.load("cornell-box")
    names = [m.name for m in s.meshes]
    assert names == ["floor", "ceiling", "back", "green-wall", "red-wall", "small-box", "large-box"]
    assert np.allclose(s.meshes[5].to_world[:3], SMALL, atol=1e-6)
    assert np.allclose(s.meshes[6].to_world[:3], LARGE, atol=1e-6)
    assert np.allclose(s.lights[0].to_world[:3], LIGHT, atol=1e-12)
    assert s.lights[0].one_sided and np.allclose(s.lights[0].normal, [0, -1, 0])
    assert s.lights[0].rgb.tolist() == [18.387, 13.9873, 6.75357]
    mats = {m.name: m.diffuse.tolist() for m in s.materials}
    assert mats == {"white": [0.885809, 0.698859, 0.666422], "red": [0.570068, 0.0430135, 0.0443706],
                    "green": [0.105421, 0.37798, 0.076425]}
    assert s.materials[s.meshes[4].material].name == "red" and s.materials[s.meshes[3].material].name == "green"
    assert s.ambient.tolist() == [0, 0, 0] and not s.spheres


def test_cornell_box_flattens_to_36_triangles_facing_inwards():
    f = flatten(scenes.load("cornell-box"))
    # 5 walls x 2 + 2 cubes x 12 + the light's 2 = 36
    assert (f.n_triangles, f.n_spheres) == (36, 0)
    assert f.tri_source.tolist() == [0] * 2 + [1] * 2 + [2] * 2 + [3] * 2 + [4] * 2 + [5] * 12 + [6] * 12 + [-1] * 2
    assert f.tri_light.tolist() == [-1] * 34 + [0, 0] and f.area_first.tolist() == [34]
    inward = {0: [0, 1, 0], 1: [0, -1, 0], 2: [0, 0, 1], 3: [-1, 0, 0], 4: [1, 0, 0]}
    for mesh, n in inward.items():
        assert np.allclose(f.tri_face_normals[2 * mesh: 2 * mesh + 2], n, atol=1e-12)
        plane = f.tri_vertices[2 * mesh: 2 * mesh + 2] @ np.abs(n)
        assert np.allclose(np.abs(plane), 1)            # every wall corner on its face of [-1, 1]^3
    assert np.allclose(f.tri_face_normals[34:], [0, -1, 0])
    assert np.allclose(f.tri_vertices[34:, :, 1], 0.99)
    assert f.tri_areas[:10].sum() == pytest.approx(20) and f.tri_areas[34:].sum() == pytest.approx(4 * 0.23 * 0.19)
    assert f.describe(35) == "lights[0].triangles[1]" and f.describe(12) == "meshes[5].faces[2]"


def test_small_box_corners_are_the_analytic_ones():
    f = flatten(scenes.load("cornell-box"))
    got = np.unique(f.tri_vertices[10:22].reshape(-1, 3).round(6), axis=0)
    m = np.vstack([np.array(SMALL, float), [0, 0, 0, 1]])
    cube = np.array([[x, y, z, 1] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    want = np.unique((cube @ m.T)[:, :3].round(6), axis=0)
    assert np.allclose(got, want, atol=2e-6)
    assert got[:, 1].min() == pytest.approx(-1.0) and got[:, 1].max() == pytest.approx(-0.4)


def test_cube_faces_point_outwards():
    v, faces, _ = cube_mesh_arrays()
    p = v[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, p.mean(axis=1)) > 0)


def test_id_order_meshes_light_triangles_then_spheres():
    tri = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    s = Scene(meshes=[Mesh(tri, [[0, 1, 2]]), Mesh(tri, [[0, 2, 1]])],
              spheres=[Sphere([0, 0, -3], 1), Sphere([2, 0, -3], 1)],
              lights=[AreaLight(shape="sphere", center=[0, 5, 0], radius=0.5), AreaLight(to_world=np.eye(4))])
    f = flatten(s)
    assert (f.n_triangles, f.n_spheres, f.n_primitives) == (4, 3, 7)
    assert [f.describe(i) for i in range(7)] == [
        "meshes[0].faces[0]", "meshes[1].faces[0]", "lights[1].triangles[0]", "lights[1].triangles[1]",
        "spheres[0]", "spheres[1]", "lights[0]"]
    assert f.prim_light.tolist() == [-1, -1, 1, 1, -1, -1, 0]
    assert f.area_lights.tolist() == [0, 1] and f.area_first.tolist() == [6, 2] and f.area_count.tolist() == [1, 2]
    # area lights without a material get an appended black one
    assert f.mat_diffuse.shape == (2, 3) and f.prim_material[2] == 1 and f.mat_diffuse[1].tolist() == [0, 0, 0]


def test_flat_mesh_vertex_normals_equal_face_normal_and_transform_applied():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-1, 1, (30, 2))
    from scipy.spatial import Delaunay  # noqa: F401  (scikit-image depends on scipy)
    faces = Delaunay(xy).simplices
    v = np.column_stack([xy, np.zeros(30)])
    m = np.eye(4)
    m[:3, :3] = [[0, 0, 2], [0, 3, 0], [-1, 0, 0]]        # rotate and scale (det > 0)
    m[:3, 3] = [5, 6, 7]
    f = flatten(Scene(meshes=[Mesh(v, faces, to_world=m)]))
    assert np.allclose(f.tri_vertices, (v @ m[:3, :3].T + m[:3, 3])[faces])
    face_n = f.tri_face_normals
    assert np.allclose(np.abs(face_n[:, 0]), 1)           # the z = 0 plane maps to x = const
    assert np.allclose(f.tri_normals, face_n[:, None, :])


def test_vertex_normals_are_area_weighted():
    # a vertex shared by a big triangle in z = 0 and a small one in x = 0
    v = [[0, 0, 0], [4, 0, 0], [0, 4, 0], [0, 0, -1], [0, 1, 0]]
    f = flatten(Scene(meshes=[Mesh(v, [[0, 1, 2], [0, 3, 4]])]))
    n0 = f.tri_normals[0, 0]
    want = np.array([0, 0, 8.0]) + np.array([0.5, 0, 0])   # 2 x area 8 along z, area 0.5 along +x
    assert np.allclose(n0, want / np.linalg.norm(want))


def test_mirror_transform_keeps_outward_winding():
    v, faces, _ = cube_mesh_arrays()
    f = flatten(Scene(meshes=[Mesh(v, faces, to_world=np.diag([-1.0, 1, 1, 1]))]))
    c = f.tri_vertices.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", f.tri_face_normals, c) > 0)


def test_given_normals_use_the_inverse_transpose():
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    n = [[1, 1, 0]] * 3
    f = flatten(Scene(meshes=[Mesh(v, [[0, 1, 2]], normals=n, to_world=np.diag([2.0, 1, 1, 1]))]))
    assert np.allclose(f.tri_normals[0], np.array([0.5, 1, 0]) / np.linalg.norm([0.5, 1, 0]))


def test_names_and_load_errors():
    assert scenes.names() == ["cornell-box", "side-light", "still-life", "random-triangles", "random-spheres",
                              "dense-mesh"]
    with pytest.raises(ValueError, match="unknown scene .teapot.; bundled scenes: cornell-box, side-light, still-life"):
        scenes.load("teapot")
    with pytest.raises(TypeError, match="takes no argument"):
        scenes.load("cornell-box", n=3)
    assert scenes.load("Cornell_Box").n_triangles == 36


@pytest.mark.parametrize("name, kw, tris, sph", [
    ("random-triangles", dict(n=37, seed=3), 37, 0),
    ("random-spheres", dict(n=25, seed=3), 0, 25),
    ("dense-mesh", dict(n_triangles=101, seed=3), 101, 0),
])
def test_procedural_counts_and_determinism(name, kw, tris, sph):
    a, b = flatten(scenes.load(name, **kw)), flatten(scenes.load(name, **kw))
    assert (a.n_triangles, a.n_spheres) == (tris, sph)
    assert np.array_equal(a.tri_vertices, b.tri_vertices) and np.array_equal(a.sphere_centers, b.sphere_centers)
    c = flatten(scenes.load(name, **{**kw, "seed": 4}))
    assert not (np.array_equal(a.tri_vertices, c.tri_vertices) and np.array_equal(a.sphere_centers, c.sphere_centers))


def test_dense_mesh_is_connected_and_exact_count():
    s = scenes.dense_mesh(1000, seed=0)
    m = s.meshes[0]
    assert m.n_triangles == 1000 and len(m.dropped_faces) == 0
    assert len(m.vertices) < 1000                         # vertices are shared
    edges = np.sort(m.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert counts.max() == 2                              # a manifold sheet


def test_random_triangles_are_in_front_of_the_camera():
    from render3d.camera import project

    s = scenes.random_triangles(200, seed=1)
    f = flatten(s)
    p = project(s.camera, f.tri_vertices.reshape(-1, 3), 64, 64)
    assert np.isfinite(p).all() and (np.abs(p[:, 2]) < 1).all()
