"""Every registered visible-surface method answers the z-buffer's question the same way.

Through :func:`render3d.render`, on the bundled scenes and random triangle scenes: the same
primitive-id image, 0 differing pixels, for every method but ``raycast``, which decides coverage on
the exact geometry instead of corners snapped to 1/256 pixel (its differences are exact ties on
shared edges, documented in :mod:`render3d.visibility.raycast` and bounded here).
"""

from __future__ import annotations

import numpy as np
import pytest

import render3d

EXACT = [m for m in render3d.visibility.names() if m != "raycast"]
SCENES = [("cornell-box", {}), ("random-triangles", {"n": 200, "seed": 4}), ("still-life", {"resolution": 64})]


#: The rasterisers draw the still-life's mirror and glass as plain surfaces and say so; these tests
#: compare what each method finds visible, so the warning is expected.
pytestmark = pytest.mark.filterwarnings("ignore:.*without reflection and refraction:render3d.errors.SceneWarning")


@pytest.fixture(scope="module", params=SCENES, ids=lambda p: p[0])
def case(request):
    name, kw = request.param
    flat = render3d.flatten(render3d.scenes.load(name, **kw))
    return flat, {size: render3d.render(flat, *size) for size in ((64, 48), (97, 61))}


@pytest.mark.parametrize("method", EXACT)
@pytest.mark.parametrize("size", [(64, 48), (97, 61)])
def test_same_ids_as_the_zbuffer(case, method, size):
    flat, refs = case
    r = render3d.render(flat, *size, method=method)
    assert r.method == method
    np.testing.assert_array_equal(r.primitive_id, refs[size].primitive_id)


def test_raycast_differs_only_on_a_few_edge_pixels(case):
    flat, refs = case
    r = render3d.render(flat, 97, 61, method="raycast")
    assert (r.primitive_id != refs[(97, 61)].primitive_id).mean() < 0.02


def test_every_method_is_listed_and_aliases_resolve():
    names = render3d.render_methods()
    for m in ("zbuffer", "abuffer", "scanline", "painter", "bsp", "warnock", "octree", "raycast"):
        assert m in names
    for alias, m in (("z-buffer", "zbuffer"), ("A-Buffer", "abuffer"), ("scan_line", "scanline"),
                     ("depth-sort", "painter"), ("area-subdivision", "warnock")):
        assert render3d.visibility.get(alias) is render3d.visibility.METHODS[m]
