"""``python -m render3d``, scene inputs of every kind, and ``method="auto"``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import render3d
from colorproc import linear_to_srgb
from colorproc.io import read_image
from render3d import auto
from render3d.cli import main, parse_size
from render3d.errors import SceneFileError
from render3d.loaders import scene_from_obj
from render3d.scenes import open_scene

OBJ = """# a unit tetrahedron
v 0 0 0
v 1 0 0
v 0 1 0
v 0 0 1
f 1 3 2
f 1 2 4
f 1 4 3
f 2 3 4
"""


@pytest.fixture()
def obj_file(tmp_path):
    p = tmp_path / "tet.obj"
    p.write_text(OBJ)
    return p


def test_list(capsys):
    # a line per method with what it does and its other names, each of which names that method
    from render3d.render import _canonical, method_catalog, methods

    assert main(["--list"]) == 0
    out = capsys.readouterr().out
    assert "cornell-box" in out and "still-life" in out
    catalog = method_catalog()
    assert [name for name, _, _ in catalog] == ["auto", *methods()]
    for name, text, aliases in catalog:
        assert f"  {name} " in out and text in out
        assert all(_canonical(alias) == name for alias in aliases), name


def test_renders_a_bundled_scene_like_the_library(tmp_path):
    out = tmp_path / "cbox.png"
    assert main(["cornell-box", "-o", str(out), "--size", "48x40", "--quiet", "--buffers",
                 str(tmp_path / "b.npz")]) == 0
    img = read_image(out)
    assert img.shape == (40, 48, 3) and img.bit_depth == 8
    ref = render3d.render(render3d.scenes.load("cornell-box"), 48, 40)
    b = np.load(tmp_path / "b.npz")
    np.testing.assert_array_equal(b["primitive_id"], ref.primitive_id)
    np.testing.assert_array_equal(b["depth"], ref.depth)
    # the encoded image is the linear render, clipped and sRGB-encoded (exposure 1)
    enc = np.round(linear_to_srgb(np.clip(ref.image, 0, 1)) * 255)
    assert np.abs(img.pixels * 255 - enc).max() <= 1.0


def test_float_tiff_is_the_linear_render(tmp_path):
    out = tmp_path / "cbox.tif"
    assert main(["cornell-box", "-o", str(out), "--size", "32", "--bit-depth", "32", "--quiet"]) == 0
    ref = render3d.render(render3d.scenes.load("cornell-box"), 32, 32)
    np.testing.assert_array_equal(read_image(out).pixels, ref.image)


def test_obj_input_is_framed(obj_file, tmp_path):
    scene = scene_from_obj(obj_file)
    r = render3d.render(scene, 64, 64)
    covered = r.primitive_id >= 0
    assert 0.05 < covered.mean() < 0.9, "the object is in view and fills a fair part of it"
    ys, xs = np.nonzero(covered)
    assert ys.min() > 0 and xs.min() > 0 and ys.max() < 63 and xs.max() < 63, "not cut by the border"
    assert main([str(obj_file), "-o", str(tmp_path / "t.png"), "--quiet"]) == 0


def test_json_input(tmp_path):
    data = render3d.scene_to_dict(render3d.scenes.load("cornell-box"))
    p = tmp_path / "s.json"
    p.write_text(json.dumps(data))
    assert isinstance(open_scene(p), render3d.Scene)
    assert main([str(p), "-o", str(tmp_path / "s.png"), "--size", "16", "--quiet"]) == 0


@pytest.mark.parametrize("argv, message", [
    (["nope", "-o", "{d}/a.png"], "not a bundled scene"),
    (["cornell-box", "-o", "{d}/a.png", "--size", "0x5"], "--size"),
    (["cornell-box", "-o", "{d}/a.png", "--size", "9x9x9"], "--size"),
    (["cornell-box", "-o", "{d}/a.png", "--size", "100000x100000"], "megapixels"),
    (["cornell-box", "-o", "{d}/a.png", "--method", "magic"], "method: expected one of auto, zbuffer"),
    (["cornell-box", "-o", "{d}/a.png", "--shading", "toon"], "shading: expected one of"),
    (["cornell-box", "-o", "{d}/a.png", "--exposure", "-1"], "--exposure"),
    (["cornell-box", "-o", "{d}/a.png", "--exposure", "bright"], "--exposure"),
    (["cornell-box", "-o", "{d}/a.jpg2"], ".png or .tif"),
    (["cornell-box", "-o", "{d}/a.png", "--bit-depth", "32"], "needs a .tif"),
    (["cornell-box", "-o", "{d}/missing-dir/a.png"], ""),
    (["cornell-box", "-o", "{d}/a.png", "--spp", "4"], "takes no option spp"),
    (["{d}/bad.json", "-o", "{d}/a.png"], "JSON syntax error"),
    (["cornell-box"], "give a scene and an output"),
])
def test_bad_input_exits_2_with_one_line(argv, message, tmp_path, capsys):
    (tmp_path / "bad.json").write_text('{"camera": {"eye": [0, 0, 1],,}}')
    argv = [a.format(d=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("render3d: error: ") and "\n" not in err
    assert message in err
    assert not (tmp_path / "a.png").exists()


def test_never_overwrites_the_scene_file(obj_file, tmp_path, capsys):
    before = obj_file.read_bytes()
    assert main([str(obj_file), "-o", str(tmp_path / "x.png"), "--buffers", str(obj_file), "--quiet"]) == 2
    assert obj_file.read_bytes() == before


def test_module_entry_point(tmp_path):
    out = tmp_path / "m.png"
    proc = subprocess.run([sys.executable, "-m", "render3d", "cornell-box", "-o", str(out), "--size", "16"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and "zbuffer" in proc.stdout


def test_parse_size():
    assert parse_size("640x480", 2.0) == (640, 480)
    assert parse_size(" 300 ", 1.5) == (300, 200)
    with pytest.raises(ValueError):
        parse_size("x480", 1.0)


def test_open_scene_errors(tmp_path):
    with pytest.raises(SceneFileError, match="bundled"):
        open_scene(tmp_path / "absent")
    with pytest.raises(SceneFileError, match="not found"):
        open_scene(tmp_path / "absent.json")
    bad = tmp_path / "nan.obj"
    bad.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(SceneFileError):
        open_scene(bad)


# --------------------------------------------------------------------------- auto


def test_auto_picks_the_zbuffer_for_opaque_triangles():
    r = render3d.render(render3d.scenes.load("cornell-box"), 32, 32, method="auto")
    assert r.method == "zbuffer" and "opaque" in r.reason
    ref = render3d.render(render3d.scenes.load("cornell-box"), 32, 32)
    np.testing.assert_array_equal(r.primitive_id, ref.primitive_id)


def test_auto_picks_ray_casting_for_many_spheres():
    flat = render3d.flatten(render3d.scenes.load("random-spheres", n=auto.SPHERE_RAYCAST_MIN + 1))
    c = auto.choose(flat, 64, 64, render3d.render_methods())
    assert c.method == "raycast" and "spheres" in c.reason
    flat = render3d.flatten(render3d.scenes.load("random-spheres", n=auto.SPHERE_RAYCAST_MIN))
    assert auto.choose(flat, 64, 64, render3d.render_methods()).method == "zbuffer"


def test_auto_wants_rays_for_mirrors_and_glass():
    flat = render3d.flatten(render3d.scenes.load("still-life", resolution=64))
    c = auto.choose(flat, 64, 48, ["zbuffer", "raytrace"])
    assert c.method == "raytrace" and "reflective" in c.reason and "transparent" in c.reason
    c = auto.choose(flat, 64, 48, ["zbuffer"])
    assert c.method == "zbuffer" and "no ray tracer" in c.reason


@pytest.mark.parametrize("size, cls, match", [
    ((32.5, 32), TypeError, "width must be a whole number of pixels"),
    (("32", 32), TypeError, "width must be a whole number of pixels"),
    ((32, True), TypeError, "height must be a whole number of pixels"),
    ((0, 32), ValueError, "width must be a positive number"),
    ((10**6, 10**6), ValueError, "over the limit of 64"),
])
def test_render_refuses_sizes_that_are_not_pixel_counts(size, cls, match):
    scene = render3d.scenes.load("cornell-box")
    with pytest.raises(cls, match=match):
        render3d.render(scene, *size)


def test_render_takes_whole_floats_as_pixel_counts():
    res = render3d.render(render3d.scenes.load("cornell-box"), 8.0, np.float64(6))
    assert res.image.shape[:2] == (6, 8)


def test_render_refuses_a_camera_that_is_not_one():
    scene = render3d.scenes.load("cornell-box")
    with pytest.raises(TypeError, match="camera: expected a render3d Camera or None"):
        render3d.render(scene, 8, 8, camera="x")


def test_the_default_method_is_the_one_the_scene_needs_and_a_plain_one_says_what_it_misses(tmp_path, capsys):
    # still-life has a mirror and a glass ball: auto (the default) ray-traces it; the z-buffer draws
    # them as plain surfaces and says so in one warning line; the Cornell box needs no rays
    assert main(["still-life", "-o", str(tmp_path / "a.png"), "--size", "24x18", "--spp", "1"]) == 0
    out = capsys.readouterr()
    assert ", raytrace (" in out.out and "warning" not in out.err, out
    assert main(["still-life", "-o", str(tmp_path / "z.png"), "--size", "24x18", "--method", "zbuffer"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("render3d: warning: zbuffer draws the scene's ") \
        and "without reflection and refraction" in err[0], err
    assert main(["cornell-box", "-o", str(tmp_path / "c.png"), "--size", "16", "--method", "zbuffer"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_target_error_on_the_command_line(tmp_path, capsys):
    """--target-error renders the ray tracer to an estimated error and says what it did; a method
    that does not sample is refused in one line with status 2 and nothing written."""
    out = tmp_path / "box.png"
    assert main(["cornell-box", "-o", str(out), "--method", "raytrace", "--size", "20x20", "--target-error", "0.15"]) == 0
    said = capsys.readouterr().out
    assert out.exists() and "estimated relative RMSE" in said and "the estimate reached the target" in said
    bad = tmp_path / "bad.png"
    assert main(["cornell-box", "-o", str(bad), "--method", "zbuffer", "--size", "20x20", "--target-error", "0.1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "sampled methods" in err and not bad.exists()
