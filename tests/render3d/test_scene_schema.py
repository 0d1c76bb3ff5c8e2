"""The scene format's JSON Schema (render3d/scenes/scene.schema.json): the shipped examples and the
bundled scenes are valid by it and load, what it refuses the loader refuses too, and OBJ meshes
without normals are shaded flat outside smoothing groups."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

import render3d
from render3d.errors import SceneError
from render3d.loaders import SCHEMA, load_obj, load_scene, scene_from_dict, scene_to_dict

jsonschema = pytest.importorskip("jsonschema", reason="jsonschema (the test extra) validates the scene schema")

EXAMPLES = sorted((Path(render3d.__file__).parent / "scenes" / "examples").glob("*.json"))


def _validator():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    return jsonschema.Draft202012Validator(SCHEMA)


def test_the_schema_is_valid_and_examples_ship():
    _validator()
    assert len(EXAMPLES) >= 3
    assert {p.name for p in EXAMPLES} >= {"spheres-in-fog.json", "lamp-room.json", "obj-and-inline.json"}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_is_valid_loads_and_renders(path):
    _validator().validate(json.loads(path.read_text(encoding="utf-8")))
    scene = load_scene(path)
    res = render3d.render(scene, 40, 30, method="auto")
    assert res.image.shape == (30, 40, 3) and float(res.image.max()) > 0.05
    assert (res.primitive_id >= 0).mean() > 0.2  # it shows something


@pytest.mark.parametrize("name", ["cornell-box", "still-life"])
def test_the_bundled_scenes_written_as_json_are_valid(name, tmp_path):
    data = json.loads(json.dumps(scene_to_dict(render3d.scenes.load(name), tmp_path)))
    _validator().validate(data)
    again = scene_from_dict(data, tmp_path, allow_paths=[Path(render3d.__file__).parent / "scenes" / "data"])
    assert len(again.meshes) == len(render3d.scenes.load(name).meshes)


BASE = {"camera": {"eye": [0, 0, 3], "target": [0, 0, 0]},
        "meshes": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 2]]}]}


def _with(path, value):
    d = copy.deepcopy(BASE)
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


_DELETE = object()
BAD = {
    "an unknown key": (("colour",), 1, "unknown key"),
    "no camera": (("camera",), _DELETE, "missing key 'camera'"),
    "a camera key misspelt": (("camera", "targte"), [0, 0, 0], "did you mean 'target'"),
    "two sources of geometry": (("meshes", 0, "shape"), "cube", "exactly one of"),
    "an unknown shape": (("meshes", 0, "shape"), "torus", None),
    "a light without type": (("lights",), [{"position": [0, 1, 0]}], "type"),
    "an unknown fog mode": (("fog",), {"mode": "thick"}, None),
    "a sphere without radius": (("spheres",), [{"center": [0, 0, 0]}], "missing key 'radius'"),
    "another version": (("version",), 2, "knows version 1"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_what_the_schema_refuses_the_loader_refuses(case):
    path, value, says = BAD[case]
    if case == "an unknown shape":
        data = copy.deepcopy(BASE)
        data["meshes"] = [{"shape": "torus"}]
    else:
        data = _with(path, value)
    assert not _validator().is_valid(data)
    with pytest.raises(SceneError) as err:
        scene_from_dict(data)
    if says:
        assert says in str(err.value)
    assert _validator().is_valid(BASE)


CUBE = """v -1 -1 -1
v 1 -1 -1
v 1 1 -1
v -1 1 -1
v -1 -1 1
v 1 -1 1
v 1 1 1
v -1 1 1
{s}f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 2 3 7 6
f 3 4 8 7
f 4 1 5 8
"""


@pytest.mark.parametrize("smooth, vertices", [("", 24), ("s off\n", 24), ("s 1\n", 8)])
def test_an_obj_cube_without_normals_is_flat_unless_its_faces_are_smoothed(tmp_path, smooth, vertices):
    path = tmp_path / "cube.obj"
    path.write_text(CUBE.format(s=smooth))
    obj = load_obj(path)
    assert obj["normals"] is None and obj["vertices"].shape == (vertices, 3) and obj["faces"].shape == (12, 3)
    from render3d.flatten import _mesh_arrays

    _, corner_normals, _, _ = _mesh_arrays(obj["vertices"], obj["faces"], None, None, np.eye(4))
    on_axis = np.isclose(np.abs(corner_normals).max(axis=-1), 1.0)  # a face's own normal is an axis
    assert on_axis.all() if vertices == 24 else not on_axis.any()  # smoothed: the corners' diagonals


def test_the_format_pages_example_is_valid_and_loads():
    page = (Path(__file__).resolve().parents[2] / "docs" / "scenes.md").read_text(encoding="utf-8")
    block = page.split("```json", 1)[1].split("```", 1)[0]
    data = json.loads(block)
    _validator().validate(data)
    scene = scene_from_dict(data)
    assert len(scene.spheres) == 1 and scene.camera.resolution == (640, 480)
