"""Ordered dithering: the syllabus rule, tone on flat patches, levels, dtypes and edge inputs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from colorproc import ClippingWarning, ImageValueError
from halftone import matrices as M
from halftone.ordered import ordered_dither


def _as_light_thresholds(name, shape):
    """The thresholds of map ``name`` repeated over ``shape`` (plain numpy)."""
    t = M.thresholds(M.threshold_map(name))
    reps = (-(-shape[0] // t.shape[0]), -(-shape[1] // t.shape[1]))
    return np.tile(t, reps)[:shape[0], :shape[1]]


@pytest.mark.parametrize("name", ["o2x2", "o3x3", "o4x4", "o8x8", "h6x6a", "c5x5w", "clustered10"])
def test_flat_patch_mean_within_half_level_all_256(name):
    d = M.threshold_map(name)
    k = M.map_levels(d) - 1
    h, w = d.shape
    grey = np.arange(256) / 255.0
    # one flat patch of exactly one tile (repeated 2x2) per grey level, side by side
    img = np.repeat(grey, 2 * w)[None, :].repeat(2 * h, axis=0)
    out = ordered_dither(img, name)
    means = out.reshape(2 * h, 256, 2 * w).mean(axis=(0, 2))
    assert np.max(np.abs(means - grey)) <= 0.5 / k + 1e-12


def test_syllabus_rule_on_exact_levels():
    d = M.bayer_matrix(4)
    for k in range(17):
        out = ordered_dither(np.full((8, 8), k / 16), d)
        assert np.array_equal(out[:4, :4] == 1, d < k), k  # lit exactly where D < scaled intensity
        assert np.array_equal(out, np.tile(out[:4, :4], (2, 2)))


def test_position_uses_row_and_column_modulo():
    d = np.array([[0, 1, 2]])  # 1 x 3: columns only
    out = ordered_dither(np.full((2, 7), 0.6), d)
    assert np.array_equal(out, [[1, 1, 0, 1, 1, 0, 1]] * 2)


@pytest.mark.parametrize("levels", [3, 4, 8])
def test_multilevel_values_and_tone(levels):
    grey = np.arange(256) / 255.0
    img = np.repeat(grey, 8)[None, :].repeat(8, axis=0)
    out = ordered_dither(img, "o8x8", levels=levels)
    allowed = np.arange(levels) / (levels - 1)
    assert np.all(np.isin(out, allowed))
    means = out.reshape(8, 256, 8).mean(axis=(0, 2))
    assert np.max(np.abs(means - grey)) <= 0.5 / (64 * (levels - 1)) + 1e-12
    # exact output levels reproduce themselves
    assert np.array_equal(ordered_dither(np.tile(allowed, (8, 1)), "o8x8", levels=levels),
                          np.tile(allowed, (8, 1)))


def test_dtypes_and_binary_output():
    rng = np.random.default_rng(1)
    f64 = rng.random((37, 53))
    out64 = ordered_dither(f64, "o8x8")
    assert out64.dtype == np.bool_  # bi-level: bool, True = white
    np.testing.assert_array_equal(out64, f64 > _as_light_thresholds("o8x8", f64.shape))
    out32 = ordered_dither(f64.astype(np.float32), "o8x8")
    assert out32.dtype == np.bool_
    assert ordered_dither(f64, "o8x8", levels=3).dtype == np.float64
    assert ordered_dither(f64.astype(np.float32), "o8x8", levels=3).dtype == np.float32
    assert np.mean(out32 != out64) < 1e-3  # only float32 rounding at thresholds can differ
    u8 = (f64 * 255).round().astype(np.uint8)
    assert np.array_equal(ordered_dither(u8, "o8x8"), ordered_dither(u8 / 255.0, "o8x8"))


def test_colour_channels_share_the_matrix():
    rng = np.random.default_rng(2)
    rgb = rng.random((19, 23, 3))
    out = ordered_dither(rgb, "h4x4o", levels=3)
    for c in range(3):
        assert np.array_equal(out[..., c], ordered_dither(rgb[..., c], "h4x4o", levels=3))
    out2 = ordered_dither(rgb, "o4x4")
    for c in range(3):
        assert np.array_equal(out2[..., c], ordered_dither(rgb[..., c], "o4x4"))


@pytest.mark.parametrize("shape", [(1, 1), (1, 17), (17, 1), (5, 9)])
def test_edge_shapes_black_white(shape):
    assert np.all(ordered_dither(np.zeros(shape), "o8x8") == 0)
    assert np.all(ordered_dither(np.ones(shape), "o8x8") == 1)
    assert np.all(ordered_dither(np.ones(shape), "o8x8", levels=5) == 1)
    assert np.all(ordered_dither(np.zeros(shape), "o8x8", levels=5) == 0)


def test_nan_is_a_clear_error():
    img = np.full((4, 4), 0.5)
    img[1, 2] = np.nan
    with pytest.raises(ImageValueError, match="1 values are NaN"):
        ordered_dither(img, "o4x4")
    with pytest.raises(ImageValueError, match="NaN"):
        ordered_dither(img, "o4x4", levels=3)


def test_out_of_range_clipped_with_count():
    img = np.array([[-0.5, 0.5, 1.5, 2.0]])
    with pytest.warns(ClippingWarning, match="3 of 4"):
        out = ordered_dither(img, "o2x2")
    assert out[0, 0] == 0 and out[0, 2] == 1 and out[0, 3] == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ordered_dither(np.array([[0.0, 1.0]]), "o2x2")


def test_bad_arguments():
    with pytest.raises(ValueError, match="expected one of"):
        ordered_dither(np.zeros((2, 2)), "o5x5")
    with pytest.raises(ValueError, match="levels"):
        ordered_dither(np.zeros((2, 2)), "o2x2", levels=1)
    with pytest.raises(ValueError):
        ordered_dither(np.zeros((2, 2)), np.array([[0.5, 1.5]]))
    # float thresholds are accepted as such
    out = ordered_dither(np.full((2, 2), 0.5), np.array([[0.25, 0.75]]))
    assert np.array_equal(out, [[1, 0], [1, 0]])
