"""A scene is data from elsewhere: what it names stays in its folder, only regular files are read, with
size limits, no message shows a file's content, and every file it read is protected as an input.
The hostile files are made here."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from colorproc import write_image
from render3d.errors import SceneError, SceneFileError
from render3d.loaders import load_obj, load_scene

CAM = {"eye": [0, 0, 3], "target": [0, 0, 0]}
TRI = {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 2]]}
SECRET = "TOPSECRET-do-not-print"


def _scene(folder, data, name="scene.json"):
    path = folder / name
    path.write_text(json.dumps(data))
    return path


def _textured(texture):
    return {"camera": CAM, "materials": [{"texture": texture}],
            "meshes": [{**TRI, "uvs": [[0, 0], [1, 0], [0, 1]], "material": 0}]}


@pytest.fixture
def layout(tmp_path):
    scene = tmp_path / "scene"
    (scene / "sub").mkdir(parents=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    write_image(scene / "sub" / "ok.png", np.full((4, 4, 3), 0.5))
    write_image(outside / "private.png", np.full((4, 4, 3), 0.25))
    (outside / "secret.txt").write_text(SECRET)
    return scene, outside


@pytest.mark.parametrize("name", ["../outside/private.png", "sub/../../outside/private.png", "ABSOLUTE"])
def test_a_texture_outside_the_scene_folder_is_refused(layout, name):
    scene, outside = layout
    name = str(outside / "private.png") if name == "ABSOLUTE" else name
    with pytest.raises(SceneFileError, match=r"materials\[0\]\.texture: .*image file is outside the folder") as e:
        load_scene(_scene(scene, _textured(name)))
    assert SECRET not in str(e.value)
    # the caller may allow the folder explicitly
    s = load_scene(_scene(scene, _textured(name)), allow_paths=[outside])
    assert s.materials[0].texture == str((outside / "private.png").resolve())


def test_a_link_inside_pointing_out_is_refused_and_a_subfolder_is_fine(layout):
    scene, outside = layout
    (scene / "link.png").symlink_to(outside / "private.png")
    with pytest.raises(SceneFileError, match="outside the folder"):
        load_scene(_scene(scene, _textured("link.png")))
    s = load_scene(_scene(scene, _textured("sub/ok.png")))
    assert s.materials[0].texture == str((scene / "sub" / "ok.png").resolve())
    assert set(s.files) == {str((scene / "scene.json").resolve()), str((scene / "sub" / "ok.png").resolve())}


def test_missing_and_unreadable_files_get_one_message_that_shows_no_content(layout):
    scene, _ = layout
    (scene / "afolder.png").mkdir()
    os.mkfifo(scene / "pipe.png")
    messages = set()
    for name in ("missing.png", "afolder.png", "pipe.png"):
        with pytest.raises(SceneFileError) as e:
            load_scene(_scene(scene, _textured(name)))
        messages.add(str(e.value).replace(name, "NAME"))
    assert len(messages) == 1 and "cannot be read (missing, not a regular file, or not readable)" in messages.pop()


def test_obj_and_mtl_references_stay_inside_and_devices_are_never_read(layout, tmp_path):
    scene, outside = layout
    obj = scene / "m.obj"
    for mtllib in ("/dev/zero", "../outside/x.mtl"):
        obj.write_text(f"mtllib {mtllib}\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        with pytest.raises(SceneFileError, match="MTL file is outside the folder"):
            load_obj(obj)
    os.mkfifo(scene / "fifo.mtl")  # inside the folder: refused at once, not waited on
    obj.write_text("mtllib fifo.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(SceneFileError, match="fifo.mtl: MTL file cannot be read"):
        load_obj(obj)
    (scene / "bad.mtl").write_text("newmtl a\nmap_Kd ../outside/secret.txt\n")
    obj.write_text("mtllib bad.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(SceneFileError, match="texture is outside the folder") as e:
        load_scene(_scene(scene, {"camera": CAM, "meshes": [{"obj": "m.obj"}]}))
    assert SECRET not in str(e.value)


def test_a_scene_file_that_is_a_device_or_a_pipe_is_refused_at_once(tmp_path):
    os.mkfifo(tmp_path / "scene.json")
    for path in ("/dev/zero", tmp_path / "scene.json"):
        with pytest.raises(SceneFileError, match="not a regular file"):
            load_scene(path)


def test_a_file_over_its_size_limit_is_refused_before_it_is_read(tmp_path, monkeypatch):
    import render3d.loaders as loaders

    monkeypatch.setattr(loaders, "MAX_SCENE_BYTES", 100)
    with pytest.raises(SceneFileError, match="larger than the limit of 100"):
        load_scene(_scene(tmp_path, {**_textured("x.png"), "name": "x" * 200}))


def test_a_texture_of_text_is_not_shown_in_the_message(layout):
    scene, _ = layout
    (scene / "fake.png").write_text(SECRET)
    from render3d import render

    s = load_scene(_scene(scene, _textured("fake.png")))
    with pytest.raises(Exception) as e:
        render(s, 8, 8)
    assert "fake.png" in str(e.value) and SECRET[:8] not in str(e.value)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "render3d", *map(str, args), "--quiet"], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_the_command_never_overwrites_a_file_the_scene_read(layout):
    scene, outside = layout
    path = _scene(scene, _textured("sub/ok.png"))
    before = (scene / "sub" / "ok.png").read_bytes()
    out = _cli(path, "-o", scene / "sub" / "ok.png", cwd=scene)
    assert out.returncode == 2 and "protected" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert (scene / "sub" / "ok.png").read_bytes() == before
    out = _cli(_scene(scene, _textured("../outside/private.png")), "-o", scene / "a.png", cwd=scene)
    assert out.returncode == 2 and "outside the folder" in out.stderr and not (scene / "a.png").exists()
    out = _cli(scene / "scene.json", "-o", scene / "a.png", "--allow-path", outside, cwd=scene)
    assert out.returncode == 0, out.stderr


def test_print_preview_protects_the_scenes_files(layout):
    from halftone.press.pipeline import print_preview

    scene, _ = layout
    write_image(scene / "preview.png", np.full((4, 4, 3), 0.5))
    path = _scene(scene, {**_textured("preview.png"), "camera": {**CAM, "resolution": [16, 12]}})
    before = (scene / "preview.png").read_bytes()
    with pytest.raises(Exception, match="protected"):
        print_preview(str(path), scene, dpi=300, lpi=60, ppi=100)
    assert (scene / "preview.png").read_bytes() == before


_names = st.text(alphabet="ab./\\:~*", min_size=1, max_size=12)


@settings(max_examples=60, deadline=None)
@given(name=_names)
def test_any_texture_name_resolves_inside_or_is_refused(tmp_path_factory, name):
    folder = tmp_path_factory.mktemp("scene")
    try:
        s = load_scene(_scene(folder, _textured(name)))
    except SceneError as e:
        assert "outside the folder" in str(e) or "cannot be read" in str(e) or "expected a file name" in str(e)
    else:  # pragma: no cover - no file of such a name exists in the new folder
        assert str(folder.resolve()) in s.materials[0].texture
