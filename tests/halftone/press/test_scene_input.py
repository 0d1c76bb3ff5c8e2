"""Scenes as print-pipeline input."""

from __future__ import annotations

import numpy as np
import pytest

import render3d
from halftone.press.scene_input import MAX_RENDER_PIXELS, is_scene_input, render_scene
from render3d.tonemap import auto_exposure, encode


def test_recognises_scene_inputs(tmp_path):
    img = tmp_path / "photo.png"
    img.write_bytes(b"")
    assert is_scene_input("demo") and is_scene_input("cornell-box") and is_scene_input("scene.json")
    assert is_scene_input(tmp_path / "model.OBJ") and is_scene_input(render3d.scenes.load("cornell-box"))
    assert not is_scene_input(img) and not is_scene_input("holiday.jpg") and not is_scene_input(3)


def test_renders_at_the_print_size():
    rgb, info = render_scene("cornell-box", print_width_mm=25.4 * 40 / 150, ppi=150, method="zbuffer")
    assert rgb.shape == (40, 40, 3) and rgb.dtype == np.float32
    assert info["width"] == 40 and info["method"] == "zbuffer"
    ref = render3d.render(render3d.scenes.load("cornell-box"), 40, 40, shadows=True)
    k = auto_exposure(ref.image, ref.primitive_id >= 0)
    np.testing.assert_allclose(rgb, encode(ref.image, k), atol=1e-6)
    assert info["exposure"] == pytest.approx(k)


def test_demo_is_the_still_life_tessellated_for_its_size():
    rgb, info = render_scene("demo", size=(64, 48), method="zbuffer")  # the report's warning, not render3d's
    assert rgb.shape == (48, 64, 3) and info["scene"] == "still-life"
    assert "zbuffer draws the scene's" in info["warning"]
    assert render_scene("cornell-box", size=(16, 16), method="zbuffer")[1]["warning"] == ""
    assert 0.0 <= rgb.min() and rgb.max() <= 1.0
    # auto exposure: about 1 % of the lit pixels clip
    assert 0.001 < np.mean(rgb.max(axis=-1) >= 1.0) < 0.05


def test_auto_method_reports_its_reason():
    _, info = render_scene("cornell-box", size=(16, 16))
    assert info["method"] == "zbuffer" and info["reason"]


def test_bad_sizes():
    with pytest.raises(ValueError, match="megapixels"):
        render_scene("cornell-box", size=(8192, 8192))
    with pytest.raises(ValueError, match="print width"):
        render_scene("cornell-box", print_width_mm=-5)
    with pytest.raises(ValueError, match="positive"):
        render_scene("cornell-box", size=(0, 10))
    assert MAX_RENDER_PIXELS >= 4096 * 4096


def test_the_report_says_what_the_render_method_misses(tmp_path):
    from halftone.press.pipeline import print_preview

    report = print_preview("demo", tmp_path / "z", render_method="zbuffer", print_width_mm=8, dpi=300, lpi=60,
                           ppi=75)
    said = [w for w in report["warnings"] if "without reflection" in w]
    assert said == [report["render"]["warning"]] and said[0].startswith("zbuffer draws the scene's ")


def test_the_demos_headline_error_is_what_the_eye_sees(tmp_path):
    # print-preview demo at its defaults: the bundled still-life ray-traced, 1200 dpi / 150 lpi at
    # 150 ppi, seen at 300 mm. Pixel by pixel the screen's texture made the error 6.9 (13.99 at 600 /
    # 100); as the eye sees it, the print is within 3 of its separation alone
    from halftone.press.pipeline import print_preview

    report = print_preview("demo", tmp_path / "demo")
    scielab, alone = report["color_error"]["mean"], report["color_error_contone"]["mean"]
    assert report["color_error"]["metric"].startswith("S-CIELAB (Zhang and Wandell 1997) at 300 mm")
    assert scielab <= alone + 3.0, (scielab, alone)
    assert report["color_error_per_pixel"]["mean"] > scielab + 2.0


def test_a_scene_renders_to_an_error_for_print():
    """A requested error goes to the render: auto's rasteriser (no sampling noise) gives way to the
    ray tracer, which says what it chose; a method that does not sample is refused."""
    rgb, info = render_scene("cornell-box", size=(20, 20), target_error=0.15)
    assert rgb.shape == (20, 20, 3) and info["method"] == "raytrace"
    assert "ray tracing instead, for the requested error or time" in info["reason"]
    assert "estimated relative RMSE" in info["reason"]
    with pytest.raises(ValueError, match="takes a sampled method"):
        render_scene("cornell-box", size=(20, 20), method="zbuffer", time_budget=1.0)


def test_press_options_check_the_render_targets():
    from halftone.press.options import PressOptions

    assert PressOptions(render_target_error=0.02, render_time_budget=30).render_target_error == 0.02
    for bad in (0, -1.0, float("inf"), True, "0.1"):
        with pytest.raises(ValueError, match="render_target_error: expected a positive number"):
            PressOptions(render_target_error=bad)
