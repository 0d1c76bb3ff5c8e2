"""Histogram equalisation of luminance: hue kept, tone spread, agreement with OpenCV, gamut report."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data
import skimage.exposure

import colorproc as cp
from colorproc.exposure import equalize, equalize_channel


@pytest.fixture(scope="module")
def coffee():
    # 8-bit; the precision tests divide by 255 to work in float64 (8-bit input returns float32)
    return skimage.data.coffee()


def _yiq_hue(rgb):
    yiq = cp.rgb_to_yiq(rgb)
    return np.arctan2(yiq[..., 2], yiq[..., 1]), np.hypot(yiq[..., 1], yiq[..., 2])


def _angle_diff(a, b):
    d = np.abs(a - b) % (2 * np.pi)
    return np.minimum(d, 2 * np.pi - d)


def test_yiq_equalisation_adds_the_same_amount_to_r_g_b(coffee):
    rgb = coffee / 255.0
    out, rep = equalize(coffee / 255.0, "yiq", gamut="none", return_report=True)
    d = out - rgb
    assert np.abs(d - d[..., :1]).max() < 1e-12
    # I and Q unchanged
    before, after = cp.rgb_to_yiq(rgb), cp.rgb_to_yiq(out)
    assert np.abs(after[..., 1:] - before[..., 1:]).max() < 1e-12
    # FACTS: on coffee 25 % of pixels leave the gamut
    assert rep.fraction_out_of_gamut == pytest.approx(0.25, abs=0.01)
    assert rep.pixels == 400 * 600


def test_hue_unchanged_on_unclipped_pixels_and_kept_by_scale(coffee):
    rgb = coffee / 255.0
    h0, c0 = _yiq_hue(rgb)
    chromatic = c0 > 1e-3
    for gamut in ("clip", "scale"):
        out = equalize(coffee / 255.0, "yiq", gamut=gamut)
        assert out.min() >= 0 and out.max() <= 1
        raw = equalize(coffee / 255.0, "yiq", gamut="none")
        inside = np.all((raw >= 0) & (raw <= 1), axis=-1)
        h1, _ = _yiq_hue(out)
        dh = _angle_diff(h1, h0)
        assert dh[inside & chromatic].max() < 1e-9
        if gamut == "scale":
            # scaling towards the grey of the same Y keeps hue and Y on the out-of-gamut pixels too
            assert dh[chromatic].max() < 1e-9
            assert np.abs(cp.rgb_to_yiq(out)[..., 0] - cp.rgb_to_yiq(raw)[..., 0]).max() < 1e-9
        else:
            assert dh[~inside & chromatic].max() > 1e-3  # clipping shifts hue


def test_per_channel_rgb_shifts_hue_but_yiq_does_not(coffee):
    h0, c0 = _yiq_hue(coffee / 255.0)
    sel = c0 > 0.02
    shift_rgb = _angle_diff(_yiq_hue(equalize(coffee / 255.0, "rgb"))[0], h0)[sel].mean()
    shift_yiq = _angle_diff(_yiq_hue(equalize(coffee / 255.0, "yiq"))[0], h0)[sel].mean()
    assert np.degrees(shift_rgb) > 20
    assert np.degrees(shift_yiq) < 1


def test_hsi_and_lab_keep_their_chromatic_channels(coffee):
    rgb = coffee / 255.0
    out = equalize(coffee / 255.0, "hsi", gamut="scale")
    h0, s0 = cp.rgb_to_hsi(rgb)[..., 0], cp.rgb_to_hsi(rgb)[..., 1]
    h1 = cp.rgb_to_hsi(out)[..., 0]
    sel = s0 > 0.05
    dh = np.abs(h1 - h0)
    dh = np.minimum(dh, 1 - dh)
    assert dh[sel].max() < 1e-9
    lab_out = equalize(coffee / 255.0, "lab", gamut="none")
    lab0, lab1 = cp.rgb_to_lab(rgb), cp.rgb_to_lab(lab_out)
    assert np.abs(lab1[..., 1:] - lab0[..., 1:]).max() < 1e-9
    # L* is now spread over the range
    assert lab1[..., 0].std() > lab0[..., 0].std()


def test_grey_matches_opencv_equalize_hist():
    g = skimage.data.camera()
    ours = equalize(g)
    ref = cv2.equalizeHist(g) / 255.0
    # same map before OpenCV rounds to 8 bits
    assert np.abs(ours - ref).max() <= 0.5 / 255 + 1e-12


def test_equalised_luminance_is_flat():
    rng = np.random.default_rng(4)
    # a dark, low-contrast image
    img = (0.1 + 0.2 * rng.random((256, 256, 3)) ** 2)
    out = equalize(img, "yiq", bins=256, gamut="none")
    y = cp.rgb_to_yiq(out)[..., 0]
    hist, _ = np.histogram(y, bins=16, range=(0, 1))
    expected = y.size / 16
    assert np.abs(hist - expected).max() < 0.1 * expected
    # the darkest level maps to 0, the brightest to 1 (values between level centres interpolate)
    assert y.min() == pytest.approx(0, abs=1e-12) and y.max() == pytest.approx(1, abs=1e-4)


def test_u8_fast_path_equals_float_path(coffee):
    a = equalize(coffee, dtype=np.float64)
    b = equalize(coffee / 255.0)
    # 8-bit Y = (299 R + 587 G + 114 B) / 255000 often falls exactly halfway between two levels, and
    # the last-bit difference of the two paths can put it in the other bin: the maps then differ by a
    # fraction of one pixel count out of 240,000 (5e-5), never more
    assert np.abs(a - b).max() < 1e-4
    c = equalize(coffee)
    assert c.dtype == np.float32 and np.abs(c - a).max() < 1e-6  # 8-bit input gives float32 by default
    assert equalize(coffee.astype(np.float32) / 255).dtype == np.float32


def test_clahe_on_luminance(coffee):
    out, rep = equalize(coffee / 255.0, "yiq", method="clahe", return_report=True)
    rgb = coffee / 255.0
    y0, y1 = cp.rgb_to_yiq(rgb)[..., 0], cp.rgb_to_yiq(out)[..., 0]
    assert y1.std() > y0.std()  # contrast raised
    h0, c0 = _yiq_hue(rgb)
    h1, c1 = _yiq_hue(out)
    # gamut="scale" keeps hue; pixels sent to Y' = 1 or 0 become white or black and lose it
    keep = (c0 > 1e-3) & (c1 > 1e-9)
    assert keep.mean() > 0.99
    assert _angle_diff(h1, h0)[keep].max() < 1e-9
    # the channel map is scikit-image's CLAHE with a kernel of the image size / tiles
    ch = equalize_channel(y0, method="clahe", clip_limit=0.02, tiles=(4, 6))
    sk = skimage.exposure.equalize_adapthist(y0, kernel_size=(100, 100), clip_limit=0.02)
    assert np.abs(ch - sk).max() < 1e-12
    # local contrast is raised inside each tile
    tiles0 = y0[:200, :300].std(), y0[200:, 300:].std()
    tiles1 = y1[:200, :300].std(), y1[200:, 300:].std()
    assert tiles1[0] > tiles0[0] and tiles1[1] > tiles0[1]


def test_flat_image_is_left_alone():
    img = np.full((8, 8, 3), 0.3)
    out = equalize(img)
    assert np.all(np.isfinite(out))
    assert np.abs(out - 0.3).max() < 0.01


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(space="hsv"), "expected one of yiq, hsi, lab, rgb"),
        (dict(method="fancy"), "expected one of global, clahe"),
        (dict(gamut="wrap"), "expected one of scale, clip, none"),
        (dict(bins=1), "bins"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        equalize(np.zeros((4, 4, 3)), **kwargs)


def test_bad_images():
    with pytest.raises(cp.ImageValueError, match="NaN"):
        equalize(np.full((4, 4, 3), np.nan))
    with pytest.raises(cp.ImageValueError, match="alpha"):
        equalize(np.zeros((4, 4, 4)))
    with pytest.raises(cp.ImageValueError, match="dimensions"):
        equalize(np.zeros((4, 4, 3, 1)))
    with pytest.raises(cp.ImageValueError, match="empty"):
        equalize(np.zeros((0, 4, 3)))


@pytest.mark.parametrize("space", ["yiq", "hsi", "lab"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("gamut", ["scale", "clip", "none"])
def test_equalisation_in_bands_equals_the_whole_image(coffee, space, dtype, gamut):
    img = (coffee[::3, ::3] / 255.0).astype(dtype)
    ref, rep = cp.equalize(img, space, gamut=gamut, return_report=True)
    eq = cp.Equalization(space, gamut=gamut)
    cuts = [0, 1, 17, 60, img.shape[0]]  # bands of any height, one of a single row
    for a, b in zip(cuts, cuts[1:]):
        eq.add(img[a:b])
    out = np.concatenate([eq.apply(img[a:b]) for a, b in zip(cuts, cuts[1:])])
    assert out.dtype == ref.dtype
    np.testing.assert_array_equal(out, ref)
    assert eq.report() == rep


def test_equalisation_in_bands_is_used_in_order():
    eq = cp.Equalization("yiq")
    with pytest.raises(cp.ImageValueError, match="no band was added"):
        eq.apply(np.zeros((2, 2, 3)))
    eq.add(np.zeros((2, 2, 3)))
    eq.apply(np.zeros((2, 2, 3)))
    with pytest.raises(cp.ImageValueError, match="add every band first"):
        eq.add(np.zeros((2, 2, 3)))
    with pytest.raises(cp.ImageValueError, match="space"):
        cp.Equalization("rgb")  # per channel has no lightness to equalise in bands
