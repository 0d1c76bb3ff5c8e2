"""Sizes the halftone functions refuse at once (a clear ValueError, not an allocation or an hour's
work), and what print_preview takes besides paths and arrays."""

from __future__ import annotations

import numpy as np
import pytest

import halftone as ht
from colorproc import ImageTypeError, ImageValueError
from halftone.press.pipeline import print_preview

G = np.full((8, 8), 0.5)


@pytest.mark.parametrize("call, match", [
    (lambda: ht.dither(G, "clustered100000"), "over the limit of 256"),
    (lambda: ht.clustered_matrix(257), "over the limit of 256"),
    (lambda: ht.bayer_matrix(8192), "over the limit of 4096"),
    (lambda: ht.dither(G, "fs", levels=2**40), "over the limit of 65536"),
    (lambda: ht.ordered_dither(G, "o8x8", levels=65537), "over the limit of 65536"),
    (lambda: ht.dither(G, "blue-noise", size=10**6), "over the limit of 512"),
    (lambda: ht.dither(G, "pattern4096"), "over the limit of 16"),
    (lambda: ht.pattern_table(256), "over the limit of 16"),
    (lambda: ht.dither(G, "dbs", sigma=1e6), "over the limit of 32"),
])
def test_absurd_sizes_are_refused_at_once(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_largest_allowed_sizes_still_work():
    assert ht.clustered_matrix(256).shape == (256, 256)
    out = ht.dither(G, "fs", levels=65536)
    assert np.allclose(out, 0.5, atol=1 / 65535)


def test_pattern_nan_error_counts_the_input_pixels():
    img = np.full((4, 4), 0.5)
    img[1, 2] = np.nan
    with pytest.raises(ImageValueError, match=r"image: 1 values are NaN.*shape \(4, 4\)"):
        ht.dither(img, "pattern3")


def test_print_preview_takes_a_render_result(tmp_path):
    import render3d as r3

    res = r3.render(r3.scenes.load("cornell-box"), 16, 16, method="zbuffer")
    report = print_preview(res, tmp_path / "out", dpi=300, ppi=150, lpi=60, linearize_tone=False)
    assert report["input"] == "<render>" and report["sizes"]["image"] == [16, 16]
    from halftone.press.scene_input import encode_render

    rgb, k = encode_render(res)
    assert rgb.min() >= 0 and rgb.max() <= 1 and k > 0
    with pytest.raises(ValueError, match="exposure"):
        encode_render(res, exposure=-1)


@pytest.mark.parametrize("kwargs, cls, match", [
    (dict(image=object()), ImageTypeError, "render3d Scene or RenderResult, got object"),
    (dict(loupe_size=0), ValueError, "loupe_size: expected an integer from 1"),
    (dict(loupe_zoom=0), ValueError, "loupe_zoom: expected an integer from 1"),
    (dict(loupe_zoom=2.5), ValueError, "loupe_zoom"),
    (dict(outdir=None), TypeError, "outdir: expected a folder path"),
])
def test_print_preview_names_the_bad_argument(kwargs, cls, match, tmp_path):
    args = dict(image=np.full((8, 8, 3), 0.5), outdir=tmp_path / "o")
    args.update(kwargs)
    with pytest.raises(cls, match=match):
        print_preview(args.pop("image"), args.pop("outdir"), dpi=300, ppi=150, **args)
    assert list(tmp_path.iterdir()) == []
