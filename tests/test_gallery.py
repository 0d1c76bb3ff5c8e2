"""The documentation gallery's script (docs/make_gallery.py) shows every method of the toolkit."""

import importlib.util
from pathlib import Path

import halftone
import render3d

SCRIPT = Path(__file__).resolve().parent.parent / "docs" / "make_gallery.py"


def load_script():
    spec = importlib.util.spec_from_file_location("make_gallery", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_gallery_shows_every_halftone_and_render_method_once():
    gallery = load_script()
    assert gallery.HALFTONE_METHODS == halftone.METHODS
    # the contact sheets together hold every method exactly once, none left on no sheet
    on_sheets = [m for _, methods in gallery.halftone_groups() for m in methods]
    assert sorted(on_sheets) == sorted(halftone.METHODS) and len(on_sheets) == len(set(on_sheets))
    assert all(methods for _, methods in gallery.halftone_groups())
    assert gallery.RENDER_METHODS == render3d.render_methods()
    for method in gallery.RENDER_METHODS:
        assert isinstance(gallery.render_options(method), dict)
    anchors = [anchor for anchor, _ in gallery.FAILURE_CASES]
    titles = [title for _, title in gallery.FAILURE_CASES]
    assert len(set(anchors)) == len(anchors) and len(set(titles)) == len(titles) and len(anchors) >= 6
