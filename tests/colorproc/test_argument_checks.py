"""Arguments the colour functions refuse or warn about, with the library's own error classes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import colorproc as cp
from colorproc import ColorprocError, ImageTypeError, ImageValueError, IntegerScaleWarning


def test_wide_integer_images_holding_8_bit_values_warn():
    img = np.full((2, 2, 3), 255, np.int64)
    with pytest.warns(IntegerScaleWarning, match="int64 image .* largest value is 255"):
        y = cp.convert(img, "rgb", "yiq")
    assert y[..., 0].max() < 1e-7  # scaled from the full range, as documented: black
    with pytest.warns(IntegerScaleWarning):
        cp.rgb_to_hsi(np.ones((2, 2, 3), np.uint32))


@pytest.mark.parametrize("img", [
    np.full((2, 2, 3), 2**31 - 1, np.int32),     # uses its range: white
    np.zeros((2, 2, 3), np.uint64),             # black whatever the scale
    np.full((2, 2, 3), 65535, np.uint16),       # 16 bits: the documented scaling
    np.full((2, 2, 3), 255, np.uint8),
])
def test_integer_images_that_use_their_range_do_not_warn(img):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cp.convert(img, "rgb", "yiq")


def test_float32_of_the_other_byte_order_stays_float32():
    rng = np.random.default_rng(1)
    native = rng.random((4, 5, 3), dtype=np.float32)
    swapped = native.astype(native.dtype.newbyteorder())
    got = cp.convert(swapped, "rgb", "lab")
    assert got.dtype == np.float32
    assert np.array_equal(got, cp.convert(native, "rgb", "lab"))
    assert cp.convert(native.astype(">f8"), "rgb", "lab").dtype == np.float64


def test_ragged_lists_are_a_value_error_of_ours():
    with pytest.raises(ImageValueError, match="not a rectangular array"):
        cp.convert([[1, 0], [1]], "rgb", "lab")


@pytest.mark.parametrize("call, cls, match", [
    (lambda img: cp.convert(img, "rgb", "foo"), ImageValueError, "colour space: expected one of .*got 'foo'"),
    (lambda img: cp.convert(img, "rgb", "lab", gcr=0.5), ImageTypeError, "gcr"),
    (lambda img: cp.equalize(img, "xyz"), ImageValueError, "xyz"),
    (lambda img: cp.equalize(img, bins=2.5), ImageTypeError, "bins: expected an integer"),
    (lambda img: cp.equalize(img, bins=1), ImageValueError, "bins: expected an integer from 2"),
    (lambda img: cp.equalize(img, method="clahe", clip_limit="0.1"), ImageTypeError, "clip_limit"),
    (lambda img: cp.equalize(img, method="clahe", tiles=(2, 2, 2)), ImageValueError, "tiles"),
    (lambda img: cp.equalize(img, dtype=np.float16), ImageValueError, "dtype: expected float32 or float64"),
    (lambda img: cp.equalize((img * 255).astype(np.uint8), dtype=np.float16), ImageValueError, "dtype"),
    (lambda img: cp.rgb_to_cmyk(img, gcr="0.5"), ImageTypeError, "gcr: expected a number"),
    (lambda img: cp.rgb_to_cmyk(img, gcr=np.array([0.5, 0.5])), ImageTypeError, "gcr: expected a number"),
    (lambda img: cp.rgb_to_cmyk(img, ink_limit=float("nan")), ImageValueError, "ink_limit"),
    (lambda img: cp.read_image(None), ImageTypeError, "path: expected a file path"),
    (lambda img: cp.write_image(3, img), ImageTypeError, "path: expected a file path"),
])
def test_bad_arguments_raise_the_library_errors(call, cls, match):
    img = np.full((4, 4, 3), 0.5)
    with pytest.raises(cls, match=match) as info:
        call(img)
    assert isinstance(info.value, ColorprocError)


def test_whole_floats_and_fractions_are_taken_where_numbers_are_expected():
    from fractions import Fraction

    img = np.random.default_rng(3).random((6, 6, 3))
    assert np.array_equal(cp.equalize(img, bins=256.0), cp.equalize(img, bins=256))
    assert np.array_equal(cp.rgb_to_cmyk(img, gcr=Fraction(1, 2)), cp.rgb_to_cmyk(img, gcr=0.5))


@pytest.mark.parametrize("shape", [(1, 1, 3), (4, 4, 3), (3, 20, 3)])
def test_clahe_default_tiles_work_on_images_smaller_than_the_tile_count(shape):
    img = np.random.default_rng(2).random(shape)
    out = cp.equalize(img, "yiq", method="clahe")
    assert out.shape == shape and np.all(np.isfinite(out))
