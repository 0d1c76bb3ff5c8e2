"""Mesh files besides OBJ (render3d.loaders.load_mesh, through trimesh): PLY, STL, OFF and glTF give
the triangles OBJ gives, shaded flat without normals, placed and coloured as the file says; a
corrupt file is one line naming it; a glTF's buffers stay in the scene's folder."""

import json

import numpy as np
import pytest

import render3d
from render3d.errors import SceneError, SceneFileError
from render3d.loaders import MESH_SUFFIXES, load_mesh, load_obj, scene_from_dict

trimesh = pytest.importorskip("trimesh")


def _cube():
    return trimesh.creation.box(extents=(2.0, 2.0, 2.0))


def _triangles(mesh: dict) -> np.ndarray:
    """The mesh's triangles as sorted tuples of rounded corners (order and sharing left out)."""
    tri = np.round(mesh["vertices"][mesh["faces"]], 9)
    return np.array(sorted(tuple(map(tuple, t)) for t in tri))


@pytest.mark.parametrize("fmt", ["ply", "stl", "off", "glb"])
def test_each_format_gives_the_objs_triangles_flat_without_normals(tmp_path, fmt):
    cube = _cube()
    path = tmp_path / f"cube.{fmt}"
    data = trimesh.Scene(cube).export(file_type="glb", include_normals=False) if fmt == "glb" else \
        cube.export(file_type=fmt)
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    (tmp_path / "cube.obj").write_text(cube.export(file_type="obj", include_normals=False))
    mesh, obj = load_mesh(path), load_obj(tmp_path / "cube.obj")
    assert mesh["faces"].shape == (12, 3)
    np.testing.assert_allclose(_triangles(mesh), _triangles(obj))
    assert mesh["normals"] is None and mesh["vertices"].shape == (36, 3)  # flat: each face its corners
    corners = mesh["vertices"][mesh["faces"]]
    outward = np.einsum("ij,ij->i", np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                        corners.mean(axis=1))
    assert (outward > 0).all()  # counter-clockwise seen from outside, as the OBJ's
    scene = render3d.open_scene(path)
    res = render3d.render(scene, 32, 32, method="zbuffer")
    assert (res.primitive_id >= 0).mean() > 0.2


def test_normals_transforms_and_colours_come_from_the_file(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2)
    (tmp_path / "ball.ply").write_bytes(sphere.export(file_type="ply", vertex_normal=True))
    mesh = load_mesh(tmp_path / "ball.ply")
    assert mesh["normals"] is not None and len(mesh["vertices"]) == len(sphere.vertices)  # smooth: shared
    np.testing.assert_allclose(np.linalg.norm(mesh["normals"], axis=1), 1.0, atol=1e-6)
    box = _cube()
    box.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
        baseColorFactor=[255, 128, 0, 255]))
    scene = trimesh.Scene()
    scene.add_geometry(box, transform=trimesh.transformations.translation_matrix([5.0, 0.0, 0.0]), geom_name="box")
    (tmp_path / "placed.glb").write_bytes(scene.export(file_type="glb"))
    mesh = load_mesh(tmp_path / "placed.glb")
    np.testing.assert_allclose(mesh["vertices"].min(axis=0), [4.0, -1.0, -1.0], atol=1e-6)
    (name, a, b), = mesh["groups"]
    assert (a, b) == (0, 12)
    np.testing.assert_allclose(mesh["materials"][name]["diffuse"], [1.0, 128 / 255, 0.0], atol=1e-6)
    data = {"camera": {"eye": [5, 0, 8], "target": [5, 0, 0]}, "meshes": [{"mesh": "placed.glb"}]}
    built = scene_from_dict(data, tmp_path)
    assert len(built.meshes) == 1 and built.materials[built.meshes[0].material].diffuse[0] == pytest.approx(1.0)


def test_a_corrupt_mesh_file_is_one_line_naming_it(tmp_path, capsys):
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\n")
    with pytest.raises(SceneFileError, match=r"^broken.ply: not a readable PLY mesh \(\w+\)$"):
        load_mesh(bad)
    from render3d.cli import main

    assert main([str(bad), "-o", str(tmp_path / "out.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "broken.ply" in err[0] and err[0].startswith("render3d: error: ")
    assert not (tmp_path / "out.png").exists()
    with pytest.raises(SceneError, match="not a mesh file this reader knows"):
        load_mesh(tmp_path / "model.fbx")


def test_a_gltfs_buffer_outside_the_scenes_folder_is_refused(tmp_path):
    folder = tmp_path / "scene"
    folder.mkdir()
    files = trimesh.Scene(_cube()).export(file_type="gltf")  # {"model.gltf": the JSON, the buffers...}
    gltf = json.loads(files.pop("model.gltf"))
    for name, data in files.items():  # beside the scene's folder, not in it
        (tmp_path / name).write_bytes(data)
    outside = json.loads(json.dumps(gltf))
    for b in outside["buffers"]:
        b["uri"] = "../" + b["uri"]
    (folder / "model.gltf").write_text(json.dumps(outside))
    with pytest.raises(SceneFileError, match=r"\.\./gltf_buffer_\d+\.bin: .*outside"):
        load_mesh(folder / "model.gltf")
    for name, data in files.items():  # inside: read, and listed among the files read
        (folder / name).write_bytes(data)
    (folder / "model.gltf").write_text(json.dumps(gltf))
    read = []
    mesh = load_mesh(folder / "model.gltf", files=read)
    assert mesh["faces"].shape == (12, 3) and {p.rsplit("/", 1)[-1] for p in read} >= set(files)


def test_the_print_job_takes_what_render3d_reads():
    from halftone.press.scene_input import SCENE_SUFFIXES

    assert set(SCENE_SUFFIXES) == {".json", *MESH_SUFFIXES}
