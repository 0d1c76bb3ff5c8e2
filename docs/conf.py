"""Sphinx configuration of printkit's documentation site.

Build it from the repository root with ``python -m sphinx -W -b html docs docs/_build/html`` (the
``docs`` extra brings Sphinx, numpydoc and MyST). The gallery's pictures are made from the library by
``docs/make_gallery.py`` each time the site is built, into ``docs/_generated`` (not committed).
"""

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import colorproc  # noqa: E402  (after the path: the checkout's packages, not an installed copy)

project = "printkit"
author = "printkit developers"
copyright = "printkit developers"  # noqa: A001 - Sphinx's name
version = release = colorproc.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
root_doc = "index"

autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

html_theme = "alabaster"
html_title = f"printkit {release}"
html_static_path = []
html_theme_options = {"description": "Colour models, halftoning and a classic 3D renderer for print",
                      "page_width": "1100px", "sidebar_width": "230px"}


def _make_gallery(app):
    """The gallery's pictures and page, made by the library (``docs/make_gallery.py``)."""
    out = HERE / "_generated"
    if os.environ.get("PRINTKIT_DOCS_GALLERY") == "keep" and (out / "gallery.rst").exists():
        return
    # the script puts the checkout first on its own path (the packages the tests compiled)
    subprocess.run([sys.executable, str(HERE / "make_gallery.py"), str(out)], check=True, cwd=ROOT)


def setup(app):
    app.connect("builder-inited", _make_gallery)
