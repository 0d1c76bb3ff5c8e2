"""JSON scene files and OBJ/MTL meshes: round trips and errors that name the entry."""

import json

import numpy as np
import pytest

from render3d import (SceneError, SceneFileError, SceneWarning, load_scene, save_scene, scene_from_dict,
                      scene_to_dict, scenes)
from render3d.scenes import CORNELL_BOX

CAM = {"eye": [0, 0, 5], "target": [0, 0, 0]}
TRI = {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 2]]}


def write(tmp_path, data, name="scene.json"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


def assert_same_scene(a, b):
    assert scene_to_dict(a) == scene_to_dict(b)


def test_cornell_round_trip_through_a_file(tmp_path):
    s = scenes.load("cornell-box")
    save_scene(s, tmp_path / "cbox.json")
    t = load_scene(tmp_path / "cbox.json")
    assert_same_scene(s, t)
    assert np.array_equal(s.meshes[5].to_world, t.meshes[5].to_world)   # floats exact
    assert t.camera.fov_axis == "smaller" and t.lights[0].one_sided


def test_full_feature_round_trip(tmp_path):
    (tmp_path / "wood.png").write_bytes(b"not read at load")
    data = {
        "camera": {"projection": "orthographic", "to_world": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 5]],
                   "ortho_extent": 4, "near": 0.5, "far": 20, "resolution": [320, 200]},
        "materials": [{"name": "wood", "diffuse": [0.5, 0.3, 0.1], "texture": "wood.png", "specular": 0.2,
                       "shininess": 30},
                      {"name": "glass", "transmittance": 0.9, "reflectance": 0.1, "ior": 1.5}],
        "meshes": [{**TRI, "uvs": [[0, 0], [1, 0], [0, 1]], "normals": [[0, 0, 1]] * 3, "material": "wood"}],
        "spheres": [{"center": [0, 0, -1], "radius": 0.5, "material": "glass"}],
        "lights": [{"type": "point", "position": [0, 3, 3], "intensity": 2, "k": 0.5},
                   {"type": "directional", "direction": [0, -1, 0], "color": [1, 0.9, 0.8]},
                   {"type": "area", "corner": [-1, 2, -1], "edge1": [2, 0, 0], "edge2": [0, 0, 2],
                    "radiance": 5, "one_sided": False},
                   {"type": "area", "shape": "sphere", "center": [3, 3, 3], "radius": 0.2}],
        "ambient": 0.1, "background": [0.2, 0.3, 0.4],
        "fog": {"mode": "exponential", "color": 0.5, "density": 0.2},
    }
    s = load_scene(write(tmp_path, data))
    assert s.materials[0].texture == str((tmp_path / "wood.png").resolve())
    assert s.meshes[0].material == 0 and s.spheres[0].material == 1
    assert np.allclose(s.lights[2].normal, [0, -1, 0]) and not s.lights[2].one_sided
    sub = tmp_path / "out"
    sub.mkdir()
    save_scene(s, sub / "again.json")
    saved = json.loads((sub / "again.json").read_text())
    assert saved["materials"][0]["texture"] == "../wood.png"      # relative to the new file
    with pytest.raises(SceneFileError, match=r"\.\./wood\.png: image file is outside the folder"):
        load_scene(sub / "again.json")  # what a scene names stays in its folder ...
    assert_same_scene(s, load_scene(sub / "again.json", allow_paths=[tmp_path]))  # ... unless allowed


def test_obj_with_mtl_next_to_the_json(tmp_path):
    (tmp_path / "quad.mtl").write_text("newmtl red\nKd 0.8 0.1 0.1\nKs 0.5 0.5 0.5\nNs 20\n"
                                       "newmtl blue\nKd 0.1 0.1 0.8\nd 0.25\n")
    (tmp_path / "quad.obj").write_text(
        "# a quad and a triangle\nmtllib quad.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n"
        "usemtl red\nf 1/1 2/2 3/3 4/4\nusemtl blue\nf -5/-5 -4/-4 -1/-1\n")
    s = load_scene(write(tmp_path, {"camera": CAM, "meshes": [{"obj": "quad.obj", "name": "q"}]}))
    assert [m.name for m in s.meshes] == ["q:red", "q:blue"]
    assert [m.n_triangles for m in s.meshes] == [2, 1]
    assert s.meshes[0].faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    red, blue = (s.materials[m.material] for m in s.meshes)
    assert red.diffuse.tolist() == [0.8, 0.1, 0.1] and red.shininess == 20
    assert blue.transmittance.tolist() == [0.75] * 3
    assert s.meshes[1].uvs.tolist() == [[0, 0], [1, 0], [0.5, 0.5]]
    # an explicit material overrides usemtl and keeps one mesh
    s2 = load_scene(write(tmp_path, {"camera": CAM, "materials": [{}], "meshes": [{"obj": "quad.obj", "material": 0}]}))
    assert len(s2.meshes) == 1 and s2.meshes[0].n_triangles == 3 and len(s2.materials) == 1


@pytest.mark.parametrize("data, message", [
    ('{"camera": {"eye": [0, 0, 5], "target": [0, 0, 0]},\n "meshes": [}', "line 2 column"),
    ({"camera": CAM, "meshes": [{"obj": "missing.obj"}]}, "meshes[0].obj: missing.obj: mesh file cannot be read (missing, not a regular file, or not readable)"),
    ({"camera": CAM, "meshes": [TRI], "spheres": [{"centre": [0, 0, 0], "radius": 1}]},
     "spheres[0].centre: unknown key (did you mean 'center'?)"),
    ({"camera": CAM, "meshes": [{**TRI, "vertices": [[0, 0, 0], [1, 0, "x"], [0, 1, 0]]}]},
     "meshes[0].vertices: expected numbers"),
    ({"camera": CAM, "meshes": [{**TRI, "vertices": [[0, 0, 0], [1, 0, 1e999], [0, 1, 0]]}]},
     "meshes[0].vertices[1]: not finite"),
    ({"camera": CAM, "meshes": [{**TRI, "faces": [[0, 1, 7]]}]}, "meshes[0].faces[0]: vertex index 7 out of range"),
    ({"camera": CAM, "meshes": [TRI], "spheres": [{"center": [0, 0, 0], "radius": -2}]},
     "spheres[0].radius: must be > 0"),
    ({"camera": {**CAM, "fov": "wide"}, "meshes": [TRI]}, "camera.fov: expected a number, got str"),
    ({"camera": CAM}, "empty scene"),
    ({"meshes": [TRI]}, "missing key 'camera'"),
    ({"camera": CAM, "meshes": [{**TRI, "material": "steel"}]}, "meshes[0].material: no material named 'steel'"),
    ({"camera": CAM, "meshes": [TRI], "lights": [{"type": "spot"}]}, "lights[0].type: expected one of"),
    ({"camera": CAM, "meshes": [TRI], "lights": [{"type": "point"}]}, "lights[0]: missing key 'position'"),
    ({"camera": CAM, "meshes": [{**TRI, "to_world": [["spin", 3]]}]}, "meshes[0].to_world[0]: expected"),
    ({"camera": CAM, "meshes": [{"shape": "cone"}]}, "meshes[0].shape: expected 'rectangle' or 'cube'"),
    ({"camera": CAM, "meshes": "abc"}, "meshes: expected a list, got a string"),
    ({"camera": CAM, "version": 2, "meshes": [TRI]}, "version: this reader knows version 1"),
])
def test_errors_name_the_file_and_entry(tmp_path, data, message):
    p = write(tmp_path, data)
    with pytest.raises(SceneError) as e:
        load_scene(p)
    assert str(e.value).startswith("scene.json") or str(p) in str(e.value)
    assert message in str(e.value)


def test_file_errors_are_oserrors(tmp_path):
    with pytest.raises(SceneFileError) as e:
        load_scene(tmp_path / "nope.json")
    assert isinstance(e.value, OSError) and isinstance(e.value, ValueError) and "scene file not found" in str(e.value)
    with pytest.raises(SceneFileError, match="JSON syntax error at line 1 column"):
        load_scene(write(tmp_path, "{,}"))


def test_bad_obj_line_is_named(tmp_path):
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(SceneFileError, match=r"meshes\[0\].obj \(bad.obj line 4\): index 9 out of range"):
        load_scene(write(tmp_path, {"camera": CAM, "meshes": [{"obj": "bad.obj"}]}))
    (tmp_path / "bad2.obj").write_text("v 0 0 zero\n")
    with pytest.raises(SceneFileError, match=r"bad2.obj line 1\): malformed 'v' statement"):
        load_scene(write(tmp_path, {"camera": CAM, "meshes": [{"obj": "bad2.obj"}]}))


def test_degenerate_triangles_in_a_file(tmp_path):
    data = {"camera": CAM, "meshes": [TRI, {"vertices": [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]],
                                            "faces": [[0, 1, 3], [0, 1, 2]]}]}
    p = write(tmp_path, data)
    with pytest.warns(SceneWarning, match=r"meshes\[1\]: 1 \(faces\[1\]\)"):
        s = load_scene(p)
    assert s.meshes[1].n_triangles == 1
    with pytest.raises(SceneError, match=r"scene.json: meshes\[1\].faces\[1\]: degenerate triangle"):
        load_scene(p, degenerate="error")


def test_transform_steps_compose_like_mitsuba():
    d = {"camera": CAM, "meshes": [{**TRI, "to_world": [["translate", [1, 2, 3]], ["rotate", [0, 0, 1], 90],
                                                       ["scale", 2]]}]}
    m = scene_from_dict(d).meshes[0].to_world
    # scale first, then rotate (x -> y), then translate
    assert np.allclose(m @ [1, 0, 0, 1], [1, 4, 3, 1])


def test_cornell_dict_is_json():
    assert json.loads(json.dumps(CORNELL_BOX)) == CORNELL_BOX
