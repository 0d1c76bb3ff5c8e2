"""Dithering to a palette (halftone.palette): the nearest colour against comparing every colour,
the mean light kept in the working space, the palette's colours only, and the checks."""

from __future__ import annotations

import numpy as np
import pytest

import colorproc
import halftone
from halftone.palette import _BOXES, PaletteLookup, _to_space, check_palette, dither_to_palette

BW = [[0, 0, 0], [255, 255, 255]]


def _naive_nearest(points, colours):
    """The slow reference: every colour compared, the lower index on a tie."""
    d = ((points[:, None, :] - colours[None, :, :]) ** 2).sum(axis=-1)
    return d.argmin(axis=1)


@pytest.mark.parametrize("space", ["linear", "lab"])
@pytest.mark.parametrize("colours", [2, 9, 256])
def test_the_grid_finds_the_nearest_colour_as_comparing_every_colour_does(space, colours):
    rng = np.random.default_rng(colours)
    pal = rng.random((colours, 3))
    pal[-1] = pal[0]  # a repeated colour: the lower index wins
    cols = _to_space(pal, space)
    lo, hi = _BOXES[space]
    lookup = PaletteLookup(cols, lo, hi)
    pts = lo + rng.random((30000, 3)) * (hi - lo)
    pts[:100] = cols[rng.integers(0, colours, 100)]  # on the colours themselves
    got, want = lookup.nearest(pts), _naive_nearest(pts, cols)
    np.testing.assert_array_equal(got, want)
    assert np.diff(lookup.starts).mean() < max(3, colours / 10)  # a cell lists a few colours


@pytest.mark.parametrize("method", ["floyd-steinberg", "jjn", "stucki", "sierra-lite", "bayer8", "clustered8"])
def test_black_and_white_keep_the_light_in_linear_space_and_the_lightness_in_lab(method):
    grey = np.float32(0.5)  # encoded: 21 % of the light, L* 53.4
    img = np.full((128, 128, 3), grey, np.float32)
    white_linear = dither_to_palette(img, BW, method).mean()
    white_lab = dither_to_palette(img, BW, method, space="lab").mean()
    light = float(colorproc.srgb_to_linear(np.float64(grey)))
    lightness = float(colorproc.rgb_to_lab(np.full((1, 1, 3), 0.5))[0, 0, 0]) / 100.0
    assert abs(white_linear - light) < 0.02
    assert abs(white_lab - lightness) < 0.02


def test_atkinson_loses_a_quarter_of_the_error_and_with_it_the_mid_tones_light():
    img = np.full((128, 128, 3), 0.5, np.float32)
    light = float(colorproc.srgb_to_linear(np.float64(0.5)))
    assert dither_to_palette(img, BW, "atkinson").mean() < light - 0.04  # its known darkening


def test_a_colour_inside_the_palette_keeps_its_mean_in_linear_light():
    pal = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], np.float64)
    colour = np.array([0.7, 0.45, 0.3])
    img = np.broadcast_to(colour, (160, 160, 3))
    for method in ("floyd-steinberg", "jjn"):
        idx = dither_to_palette(img, pal, method)
        assert set(np.unique(idx)) <= set(range(5))
        mean = colorproc.srgb_to_linear(pal)[idx].reshape(-1, 3).mean(axis=0)
        np.testing.assert_allclose(mean, colorproc.srgb_to_linear(colour), atol=0.01)


def test_dither_returns_the_image_in_the_palettes_colours_and_its_dtype():
    rng = np.random.default_rng(2)
    img = rng.random((40, 50, 3)).astype(np.float32)
    pal = np.array([[0, 0, 0], [255, 255, 255], [255, 0, 0], [0, 0, 255], [255, 255, 0]], np.uint8)
    for method in ("fs", "bayer4"):
        out = halftone.dither(img, method, palette=pal)
        assert out.shape == img.shape and out.dtype == np.float32
        colours = {tuple(c) for c in (pal / 255.0).astype(np.float32)}
        assert {tuple(c) for c in out.reshape(-1, 3)} <= colours
    as_bytes = halftone.dither((img * 255).astype(np.uint8), "fs", palette=pal)
    assert as_bytes.dtype == np.uint8 and {tuple(c) for c in as_bytes.reshape(-1, 3)} <= {tuple(c) for c in pal}
    once, again = (halftone.dither(img, "fs", palette=pal) for _ in range(2))
    np.testing.assert_array_equal(once, again)  # deterministic
    serpentine = halftone.dither(img, "fs", palette=pal, serpentine=True)
    assert not np.array_equal(serpentine, once)


def test_a_two_colour_palette_is_the_bi_level_ordered_dither():
    rng = np.random.default_rng(3)
    grey = rng.random((33, 47))
    img = np.repeat(grey[..., None], 3, axis=2)
    idx = dither_to_palette(img, BW, "bayer8")
    light = colorproc.srgb_to_linear(grey)
    np.testing.assert_array_equal(idx, halftone.dither(light, "bayer8").astype(np.uint16))


def test_bad_palettes_images_and_methods_are_refused_with_what_is_wrong():
    img = np.zeros((4, 4, 3))
    with pytest.raises(ValueError, match=r"palette: expected \(colours, 3\)"):
        dither_to_palette(img, [[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="palette: expected 2 to"):
        dither_to_palette(img, [[0, 0, 0]])
    with pytest.raises(ValueError, match=r"palette: colours must be finite sRGB values in \[0, 1\]"):
        dither_to_palette(img, [[0, 0, 0], [1.5, 0, 0]])
    with pytest.raises(ValueError, match="integer colours must be 8-bit"):
        check_palette([[0, 0, 0], [256, 0, 0]])
    with pytest.raises(ValueError, match=r"expected an \(H, W, 3\) sRGB image"):
        dither_to_palette(np.zeros((4, 4)), BW)
    with pytest.raises(ValueError, match="NaN"):
        dither_to_palette(np.full((4, 4, 3), np.nan), BW)
    with pytest.raises(ValueError, match="chooses its weights by the grey level"):
        dither_to_palette(img, BW, "ostromoukhov")
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        dither_to_palette(img, BW, "nope")
    with pytest.raises(ValueError, match="space"):
        dither_to_palette(img, BW, space="hsv")
    with pytest.raises(ValueError, match="spread"):
        dither_to_palette(img, BW, "bayer4", spread=-1.0)
    with pytest.raises(ValueError, match="takes no option levels"):
        halftone.dither(img, "fs", palette=BW, levels=3)
    with pytest.raises(ValueError, match="image: expected uint8, uint16 or float sRGB values, got int64"):
        dither_to_palette(np.zeros((4, 4, 3), np.int64), BW)
    with pytest.raises(ValueError, match="spread: expected a non-negative number, got 'wide'"):
        dither_to_palette(img, BW, "bayer4", spread="wide")


def test_sixteen_bit_images_are_taken_from_their_full_range_and_no_palette_is_plain_dithering():
    ramp = np.linspace(0.0, 1.0, 64)
    img = np.repeat(np.tile(ramp, (16, 1))[..., None], 3, axis=2)
    as16 = np.rint(img * 65535).astype(np.uint16)
    np.testing.assert_array_equal(dither_to_palette(as16, BW, "bayer4"), dither_to_palette(img, BW, "bayer4"))
    out = halftone.dither(as16, "bayer4", palette=BW)
    assert out.dtype == np.uint16 and set(np.unique(out)) == {0, 65535}
    grey = img[..., 0]
    np.testing.assert_array_equal(halftone.dither(grey, "fs", palette=None), halftone.dither(grey, "fs"))


def test_against_imagemagick_remap_the_same_palette_at_least_as_close_as_the_eye_sees_it(tmp_path):
    """ImageMagick's -remap with Floyd-Steinberg (in encoded sRGB) against ours in linear light,
    both judged by S-CIELAB at 30 samples a degree."""
    import subprocess

    from PIL import Image

    from tests.helpers import imagemagick

    tool = imagemagick()
    if tool is None:
        pytest.skip("ImageMagick is not installed (its -version output is checked)")
    import skimage.data

    img = skimage.data.astronaut()[::2, ::2]
    pal = np.array([[0, 0, 0], [255, 255, 255], [200, 30, 30], [30, 160, 60], [40, 60, 200], [240, 210, 60],
                    [120, 80, 60], [160, 160, 160]], np.uint8)
    Image.fromarray(img).save(tmp_path / "in.png")
    Image.fromarray(pal[None]).save(tmp_path / "pal.png")
    subprocess.run([*tool, str(tmp_path / "in.png"), "-dither", "FloydSteinberg", "-remap", str(tmp_path / "pal.png"),
                    str(tmp_path / "im.png")], check=True, capture_output=True, timeout=120)
    theirs = np.asarray(Image.open(tmp_path / "im.png").convert("RGB"))
    ours = halftone.dither(img, "fs", palette=pal)
    assert {tuple(c) for c in theirs.reshape(-1, 3)} <= {tuple(c) for c in pal}  # the same palette
    original = img / 255.0
    err_ours = float(colorproc.scielab(original, ours / 255.0, 30.0).mean())
    err_theirs = float(colorproc.scielab(original, theirs / 255.0, 30.0).mean())
    assert err_ours <= err_theirs * 1.05, (err_ours, err_theirs)


def test_every_srgb_colour_lies_inside_the_working_spaces_boxes():
    grid = np.stack(np.meshgrid(*[np.linspace(0, 1, 33)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    for space in ("linear", "lab"):
        lo, hi = _BOXES[space]
        v = _to_space(grid, space)
        assert (v >= lo - 1e-9).all() and (v <= hi + 1e-9).all(), space
