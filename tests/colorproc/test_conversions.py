"""Colour conversions: round trips, neutrals, known values, peers, dtypes and bad input."""

from __future__ import annotations

import colour
import numpy as np
import pytest
import skimage.color

import colorproc as cp
from colorproc import _kernels as K

from ..helpers import assert_max_abs, random_rgb

PAIRS = [
    (cp.rgb_to_cmy, cp.cmy_to_rgb),
    (cp.rgb_to_cmyk, cp.cmyk_to_rgb),
    (lambda x: cp.rgb_to_cmyk(x, gcr=0.0), cp.cmyk_to_rgb),
    (lambda x: cp.rgb_to_cmyk(x, gcr=0.37), cp.cmyk_to_rgb),
    (cp.rgb_to_hsi, cp.hsi_to_rgb),
    (cp.rgb_to_yiq, cp.yiq_to_rgb),
    (cp.rgb_to_xyz, cp.xyz_to_rgb),
    (cp.linear_rgb_to_xyz, cp.xyz_to_linear_rgb),
    (cp.rgb_to_lab, cp.lab_to_rgb),
    (cp.srgb_to_linear, cp.linear_to_srgb),
]
PAIR_IDS = ["cmy", "cmyk", "cmyk-gcr0", "cmyk-gcr.37", "hsi", "yiq", "xyz", "linear-xyz", "lab", "srgb"]


@pytest.fixture(scope="module")
def rgb64():
    return random_rgb(1_000_000, seed=1)


@pytest.fixture(scope="module")
def xyz64(rgb64):
    return cp.rgb_to_xyz(rgb64)


# ----------------------------------------------------------------------------------------------------
# round trips: 10^6 random in-gamut float64 pixels, max error <= 1e-12


@pytest.mark.parametrize("forward, inverse", PAIRS, ids=PAIR_IDS)
def test_round_trip_from_rgb(rgb64, forward, inverse):
    assert_max_abs(inverse(forward(rgb64)), rgb64, 1e-12, "round trip")


@pytest.mark.parametrize(
    "forward, inverse",
    [(cp.xyz_to_xyy, cp.xyy_to_xyz), (cp.xyz_to_lab, cp.lab_to_xyz)],
    ids=["xyy", "lab"],
)
def test_round_trip_from_xyz(xyz64, forward, inverse):
    assert_max_abs(inverse(forward(xyz64)), xyz64, 1e-12, "round trip")


def test_round_trip_through_dispatcher_every_pair(rgb64):
    small = rgb64[:20_000]
    for space in cp.SPACES:
        there = cp.convert(small, "rgb", space)
        back = cp.convert(there, space, "rgb")
        assert_max_abs(back, small, 1e-12, f"rgb -> {space} -> rgb")


def test_srgb_round_trip_on_the_threshold_sliver():
    # values whose decoding lands between the standard's 0.0031308 and 0.04045 / 12.92
    v = np.linspace(0.0404499, 0.0404501, 20001)
    assert_max_abs(cp.linear_to_srgb(cp.srgb_to_linear(v)), v, 1e-15, "sliver")


# ----------------------------------------------------------------------------------------------------
# neutrals


def test_greys_are_exactly_neutral():
    g = np.linspace(0, 1, 1001)
    grey = np.stack([g, g, g], axis=-1)
    yiq = cp.rgb_to_yiq(grey)
    assert_max_abs(yiq[:, 1:], np.zeros_like(yiq[:, 1:]), 1e-12, "YIQ I, Q of greys")
    assert_max_abs(yiq[:, 0], g, 1e-12, "Y of greys")
    hsi, undefined = cp.rgb_to_hsi(grey, return_undefined=True)
    assert np.all(hsi[:, :2] == 0.0)
    assert undefined.hue.all()
    assert undefined.saturation.tolist() == [True] + [False] * 1000
    lab = cp.rgb_to_lab(grey)
    assert_max_abs(lab[:, 1:], np.zeros_like(lab[:, 1:]), 1e-12, "a, b of greys")
    lab2 = cp.xyz_to_lab(cp.rgb_to_xyz(grey))
    assert_max_abs(lab2[:, 1:], np.zeros_like(lab2[:, 1:]), 1e-12, "a, b of greys via XYZ")
    assert cp.rgb_to_lab([1.0, 1.0, 1.0]).tolist() == [100.0, 0.0, 0.0]
    assert cp.xyz_to_lab(cp.rgb_to_xyz([1.0, 1.0, 1.0])).tolist() == [100.0, 0.0, 0.0]
    cmyk = cp.rgb_to_cmyk(grey)
    assert np.all(cmyk[:, :3] == 0.0)
    assert_max_abs(cmyk[:, 3], 1 - g, 1e-15, "K of greys")


def test_white_point_is_the_matrix_image_of_white():
    assert cp.rgb_to_xyz(np.ones(3)).tolist() == cp.D65_WHITE.tolist()
    assert cp.D65_WHITE[1] == pytest.approx(1.0, abs=1e-15)
    x, y, _ = cp.xyz_to_xyy(cp.D65_WHITE)
    assert (x, y) == pytest.approx((0.3127, 0.3290), abs=1e-12)


# ----------------------------------------------------------------------------------------------------
# known values and independent peers


def test_hsi_known_values():
    rgb = np.array(
        [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1], [0.5, 0.25, 0.25]], float
    )
    expected = np.array(
        [
            [0, 1, 1 / 3],
            [1 / 3, 1, 1 / 3],
            [2 / 3, 1, 1 / 3],
            [1 / 6, 1, 2 / 3],
            [1 / 2, 1, 2 / 3],
            [5 / 6, 1, 2 / 3],
            [0, 1 - 0.25 / (1 / 3), 1 / 3],
        ]
    )
    assert_max_abs(cp.rgb_to_hsi(rgb), expected, 1e-15, "HSI of primaries")


def _gonzalez_woods_hsi(rgb):
    """The textbook formulas, written independently: arccos hue, in degrees then turned to a fraction."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    num = 0.5 * ((r - g) + (r - b))
    den = np.sqrt((r - g) ** 2 + (r - b) * (g - b))
    with np.errstate(invalid="ignore", divide="ignore"):
        theta = np.degrees(np.arccos(np.clip(num / den, -1, 1)))
    h = np.where(b <= g, theta, 360 - theta) / 360
    i = (r + g + b) / 3
    s = 1 - np.minimum(np.minimum(r, g), b) / i
    return h % 1.0, s, i


def test_hsi_matches_independent_gonzalez_woods(rgb64):
    rgb = rgb64[27:200_027]  # corners excluded: greys have no hue
    h, s, i = _gonzalez_woods_hsi(rgb)
    ours = cp.rgb_to_hsi(rgb)
    dh = np.abs(ours[:, 0] - h)
    dh = np.minimum(dh, 1 - dh)  # circular
    # the arccos form itself is only accurate to about 1e-8 turn near hue 0
    assert dh.max() < 1e-7
    assert_max_abs(ours[:, 1], s, 1e-12, "S")
    assert_max_abs(ours[:, 2], i, 1e-15, "I")


def test_hsi_inverse_matches_gonzalez_woods_sectors():
    # the textbook's degree formulas on three sectors
    h_deg = np.array([30.0, 150.0, 270.0])
    s, i = 0.5, 0.4
    out = cp.hsi_to_rgb(np.stack([h_deg / 360, np.full(3, s), np.full(3, i)], -1))
    ratio = np.cos(np.radians(30.0)) / np.cos(np.radians(30.0))
    lo, hi = i * (1 - s), i * (1 + s * ratio)
    rest = 3 * i - lo - hi
    expected = np.array([[hi, rest, lo], [lo, hi, rest], [rest, lo, hi]])
    assert_max_abs(out, expected, 1e-15, "sector formulas")


def test_hsi_precision_near_hue_zero():
    # reds with a tiny green or blue excess: the arccos form loses ~1e-8 here, atan2 keeps 1e-15
    eps = np.logspace(-12, -3, 50)
    rgb = np.concatenate(
        [np.stack([np.full(50, 0.8), 0.2 + eps, np.full(50, 0.2)], -1),
         np.stack([np.full(50, 0.8), np.full(50, 0.2), 0.2 + eps], -1)]
    )
    assert_max_abs(cp.hsi_to_rgb(cp.rgb_to_hsi(rgb)), rgb, 1e-15, "near hue 0")


def test_yiq_matrix():
    m = cp.YIQ_FROM_RGB
    assert m[0].tolist() == [0.299, 0.587, 0.114]
    assert abs(m[1].sum()) < 1e-16 and abs(m[2].sum()) < 1e-16
    assert_max_abs(cp.RGB_FROM_YIQ[:, 0], np.ones(3), 1e-15, "inverse first column")
    assert_max_abs(cp.RGB_FROM_YIQ @ m, np.eye(3), 1e-15, "exact inverse")


def test_yiq_versus_scikit_image_documented_difference(rgb64):
    ours = cp.rgb_to_yiq(rgb64[:100_000])
    theirs = skimage.color.rgb2yiq(rgb64[:100_000])
    diff = np.abs(ours - theirs).max(axis=0)
    assert diff[0] < 1e-15  # same luminance weights
    assert 1e-4 < diff[1:].max() < 1.2e-3  # the documented rounding difference of the I, Q rows


def test_srgb_transfer_matches_colour_science(rgb64):
    v = rgb64.ravel()[:1_000_000]
    assert_max_abs(cp.srgb_to_linear(v), colour.models.eotf_sRGB(v), 1e-12, "decode")
    lin = cp.srgb_to_linear(v)
    # colour-science encodes with the rounded threshold 0.0031308; away from the 5e-9 sliver they agree
    sliver = (lin > 0.0031308) & (lin <= K.SRGB_ENCODE_T)
    assert_max_abs(cp.linear_to_srgb(lin)[~sliver], colour.models.eotf_inverse_sRGB(lin)[~sliver], 1e-12,
                   "encode")


def test_xyy_and_lab_match_colour_science(xyz64):
    xyz = xyz64[:200_000]
    white_xy = cp.xyz_to_xyy(cp.D65_WHITE)[:2]
    # black has no chromaticity: colour-science 0.4.7 returns (0, 0), we return the white point's
    nonblack = xyz.sum(axis=-1) > 0
    assert_max_abs(cp.xyz_to_xyy(xyz)[nonblack], colour.XYZ_to_xyY(xyz[nonblack]), 1e-12, "xyY")
    assert_max_abs(cp.xyz_to_xyy(np.zeros(3)), [*white_xy, 0.0], 0.0, "black")
    ref = colour.XYZ_to_Lab(xyz, illuminant=white_xy)
    assert_max_abs(cp.xyz_to_lab(xyz), ref, 1e-12, "Lab")
    lab = cp.xyz_to_lab(xyz)
    assert_max_abs(cp.lab_to_xyz(lab), colour.Lab_to_XYZ(lab, illuminant=white_xy), 1e-12, "Lab inverse")


def test_xyz_matrix_versus_peers_documented():
    ours = cp.XYZ_FROM_LINEAR_RGB
    iec = colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ
    assert np.abs(ours - iec).max() < 1e-4  # IEC's four-decimal table
    rgb = random_rgb(100_000, seed=5)
    # scikit-image's six-decimal table; same transfer function
    d = np.abs(cp.rgb_to_xyz(rgb) - skimage.color.rgb2xyz(rgb)).max()
    assert 1e-7 < d < 3.2e-4


@pytest.mark.filterwarnings("ignore:invalid value encountered in divide:RuntimeWarning")  # colour's K=1
def test_cmyk_matches_colour_science_full_gcr(rgb64):
    rgb = rgb64[:100_000]
    ref = colour.CMY_to_CMYK(colour.RGB_to_CMY(rgb))
    assert_max_abs(cp.rgb_to_cmyk(rgb, gcr=1.0), ref, 1e-12, "CMYK")
    assert_max_abs(cp.rgb_to_cmy(rgb), colour.RGB_to_CMY(rgb), 0.0, "CMY")


def test_cmyk_known_values():
    assert cp.rgb_to_cmyk([0, 0, 0]).tolist() == [0, 0, 0, 1]
    assert cp.rgb_to_cmyk([1, 1, 1]).tolist() == [0, 0, 0, 0]
    assert cp.rgb_to_cmyk([0, 0, 0], gcr=0).tolist() == [1, 1, 1, 0]
    assert_max_abs(cp.rgb_to_cmyk([0.5, 0.25, 0.25], gcr=0.5), [1 / 3, 2 / 3, 2 / 3, 0.25], 1e-15, "gcr .5")


# ----------------------------------------------------------------------------------------------------
# ink limit


@pytest.mark.parametrize("gcr", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("limit", [1.5, 2.2, 2.8, 3.2])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_ink_limit_honoured_on_every_pixel(gcr, limit, dtype):
    rgb = random_rgb(50_000, seed=7, dtype=dtype)
    unlimited = cp.rgb_to_cmyk(rgb, gcr=gcr)
    cmyk, rep = cp.rgb_to_cmyk(rgb, gcr=gcr, ink_limit=limit, return_report=True)
    assert cmyk.dtype == dtype
    # the exact sum of the stored inks (a float32 running sum may round up by an ulp)
    assert cmyk.astype(np.float64).sum(axis=-1).max() <= limit
    over = unlimited.sum(axis=-1) > limit
    assert rep.pixels_over_limit == int(over.sum())
    assert rep.pixels_more_black + rep.pixels_reduced == rep.pixels_over_limit
    assert rep.max_total_after <= limit
    assert rep.max_total_before == pytest.approx(float(unlimited.sum(axis=-1).max()))
    # pixels under the limit are untouched
    assert np.array_equal(cmyk[~over], unlimited[~over])
    # inks stay within [0, 1]
    assert cmyk.min() >= 0 and cmyk.max() <= 1
    # pixels fixed by more black keep their colour exactly (to rounding)
    back = cp.cmyk_to_rgb(cmyk)
    if rep.pixels_reduced == 0:
        tol = 1e-12 if dtype == np.float64 else 2e-6
        assert_max_abs(back, rgb, tol, "colour kept")


def test_ink_limit_report_counts_reduced_pixels():
    rgb = np.array([[0.1, 0.0, 0.0], [0.5, 0.5, 0.5], [0.0, 0.0, 0.0]])
    cmyk, rep = cp.rgb_to_cmyk(rgb, gcr=1.0, ink_limit=2.5, return_report=True)
    # (0.1, 0, 0) needs C'+M'+Y'+K = 0 + 1 + 1 + 0.9 = 2.9 even with full replacement
    assert rep.pixels_over_limit == 1 and rep.pixels_reduced == 1
    assert cmyk[0].sum() <= 2.5 and cmyk[0, 3] == pytest.approx(0.9)
    assert rep.max_total_before == pytest.approx(2.9)


def test_ink_limit_and_gcr_validation():
    with pytest.raises(ValueError, match="gcr"):
        cp.rgb_to_cmyk([0.1, 0.2, 0.3], gcr=1.5)
    with pytest.raises(ValueError, match="ink_limit"):
        cp.rgb_to_cmyk([0.1, 0.2, 0.3], ink_limit=0)


# ----------------------------------------------------------------------------------------------------
# dtypes, shapes, edge values


FORWARD = [
    cp.rgb_to_cmy, cp.rgb_to_cmyk, cp.rgb_to_hsi, cp.rgb_to_yiq, cp.rgb_to_xyz, cp.rgb_to_lab,
    cp.srgb_to_linear, cp.linear_to_srgb, cp.xyz_to_xyy, cp.xyy_to_xyz, cp.xyz_to_lab, cp.lab_to_xyz,
    cp.hsi_to_rgb, cp.yiq_to_rgb, cp.xyz_to_rgb, cp.lab_to_rgb, cp.cmy_to_rgb,
]


@pytest.mark.parametrize("func", FORWARD, ids=lambda f: f.__name__)
def test_float32_stays_float32_and_agrees_with_float64(func):
    rgb = random_rgb(20_000, seed=3)
    x64 = rgb if func.__name__ not in ("lab_to_xyz", "lab_to_rgb") else cp.rgb_to_lab(rgb)
    x32 = x64.astype(np.float32)
    r64 = func(x32.astype(np.float64))  # the same input values, computed in float64
    r32 = func(x32)
    assert r32.dtype == np.float32 and r64.dtype == np.float64
    scale = max(1.0, float(np.abs(r64).max()))
    # float32 arithmetic: a few roundings of 6e-8 relative plus the decoding table's 1.4e-7; Lab's
    # a* = 500 (f(X) - f(Y)) magnifies the rounding of two numbers near 1 to about 1e-4 (a Delta E of
    # 1e-4, where OpenCV's float Lab is off by up to 0.69)
    # 1e-4 (a Delta E of 1e-4, where OpenCV's float Lab is off by up to 0.69); back to sRGB, a matrix
    # with cancelling terms leaves 2e-7 in a dark linear value, which the encoding's slope of 12.92
    # makes 3e-6 (a thousandth of an 8-bit level)
    tol = {"rgb_to_lab": 1.2e-4, "xyz_to_lab": 1.2e-4, "lab_to_rgb": 1e-5, "xyz_to_rgb": 1e-5}.get(
        func.__name__, 3e-7 * scale)
    assert_max_abs(r32, r64, tol, "float32 vs float64")


def test_float32_decode_table_error():
    v = np.linspace(-0.1, 1.2, 2_000_001).astype(np.float32)
    exact = cp.srgb_to_linear(v.astype(np.float64))
    assert_max_abs(cp.srgb_to_linear(v), exact, 1.5e-7, "table")
    assert_max_abs(cp.srgb_to_linear(v, exact=True), exact, 6e-8, "exact float32")


@pytest.mark.parametrize("shape", [(3,), (5, 3), (4, 6, 3), (2, 3, 4, 3)])
def test_any_leading_shape(shape):
    rng = np.random.default_rng(0)
    x = rng.random(shape)
    for func in (cp.rgb_to_hsi, cp.rgb_to_lab, cp.rgb_to_yiq):
        out = func(x)
        assert out.shape == shape
        assert_max_abs(out.reshape(-1, 3), func(x.reshape(-1, 3)), 0.0, "shape independence")
    assert cp.rgb_to_cmyk(x).shape == shape[:-1] + (4,)


def test_non_contiguous_input():
    rng = np.random.default_rng(0)
    x = rng.random((40, 50, 3))[::2, ::3]
    assert_max_abs(cp.rgb_to_lab(x), cp.rgb_to_lab(np.ascontiguousarray(x)), 0.0, "strided")


def test_integer_input_is_scaled_from_full_range():
    u8 = np.array([[255, 0, 0], [128, 128, 128]], np.uint8)
    assert_max_abs(cp.rgb_to_hsi(u8), cp.rgb_to_hsi(u8 / 255.0), 0.0, "uint8")
    u16 = np.array([[65535, 0, 0]], np.uint16)
    assert cp.rgb_to_hsi(u16).dtype == np.float64
    assert_max_abs(cp.rgb_to_hsi(u16), [[0, 1, 1 / 3]], 1e-15, "uint16")
    assert cp.rgb_to_cmy(np.array([True, False, True])).tolist() == [0.0, 1.0, 0.0]


def test_nan_propagates():
    x = np.array([[np.nan, 0.5, 0.5], [0.2, 0.3, 0.4]])
    for func in FORWARD:
        inp = x if func is not cp.cmy_to_rgb else x
        out = func(inp)
        assert np.isnan(out[0]).any(), func.__name__
        assert np.isfinite(out[1]).all(), func.__name__


def test_hue_wraps_on_inverse():
    base = np.array([0.25, 0.6, 0.4])
    for h in (1.25, -0.75, 5.25):
        assert_max_abs(cp.hsi_to_rgb([h, 0.6, 0.4]), cp.hsi_to_rgb(base), 1e-14, f"hue {h}")
    assert_max_abs(cp.hsi_to_rgb([1.0, 0.5, 0.5]), cp.hsi_to_rgb([0.0, 0.5, 0.5]), 1e-15, "hue 1")


def test_out_of_gamut_passes_through():
    x = np.array([1.5, -0.25, 0.5])
    assert cp.rgb_to_cmy(x).tolist() == [-0.5, 1.25, 0.5]
    assert_max_abs(cp.yiq_to_rgb(cp.rgb_to_yiq(x)), x, 1e-15, "YIQ")
    assert_max_abs(cp.xyz_to_rgb(cp.rgb_to_xyz(x)), x, 1e-14, "XYZ")
    assert_max_abs(cp.lab_to_rgb(cp.rgb_to_lab(x)), x, 1e-13, "Lab")
    # an HSI triple outside the cube gives RGB outside [0, 1] and comes back
    rgb = cp.hsi_to_rgb([0.1, 1.0, 0.9])
    assert rgb.max() > 1.0
    assert_max_abs(cp.rgb_to_hsi(rgb), [0.1, 1.0, 0.9], 1e-14, "HSI outside the cube")


def test_hsi_box_fraction_inside_the_cube():
    # FACTS: only 68.9 % of the (H, S, I) box lies inside the RGB cube
    rng = np.random.default_rng(11)
    rgb = cp.hsi_to_rgb(rng.random((400_000, 3)))
    inside = np.all((rgb >= 0) & (rgb <= 1), axis=-1).mean()
    assert inside == pytest.approx(0.689, abs=0.005)


# ----------------------------------------------------------------------------------------------------
# the dispatcher and bad input


def test_convert_paths_and_aliases():
    assert cp.conversion_path("hsi", "lab") == ["hsi", "rgb", "lab"]
    assert cp.conversion_path("cmyk", "xyy") == ["cmyk", "rgb", "xyz", "xyy"]
    assert cp.conversion_path("linear", "sRGB") == ["linear_rgb", "rgb"]
    assert cp.conversion_path("rgb", "lab", options=("white",)) == ["rgb", "xyz", "lab"]
    x = random_rgb(1000, seed=2)
    assert_max_abs(cp.convert(x, "rgb", "lab"), cp.xyz_to_lab(cp.rgb_to_xyz(x)), 1e-13, "fused Lab")
    out = cp.convert(x, "rgb", "cmyk", gcr=0.0, ink_limit=2.0)
    assert out.sum(axis=-1).max() <= 2.0
    w = [0.9642, 1.0, 0.8251]
    assert_max_abs(cp.convert(x, "rgb", "lab", white=w), cp.xyz_to_lab(cp.rgb_to_xyz(x), white=w), 0, "D50")
    same = cp.convert(x, "rgb", "rgb")
    assert same is not x and np.array_equal(same, x)


def test_convert_errors():
    with pytest.raises(ValueError, match="colour space: expected one of rgb, linear_rgb, cmy, cmyk, hsi, yiq, xyz, xyy, lab"):
        cp.convert([0.1, 0.2, 0.3], "rgb", "hsv")
    with pytest.raises(TypeError, match="gcr"):
        cp.convert([0.1, 0.2, 0.3], "rgb", "lab", gcr=0.5)
    with pytest.raises(ValueError, match="4 channels"):
        cp.convert([0.1, 0.2, 0.3], "cmyk", "rgb")


@pytest.mark.parametrize(
    "bad, error, match",
    [
        (np.zeros((4, 4)), cp.ImageValueError, r"expected 3 channels on the last axis, got shape \(4, 4\)"),
        (np.zeros((0, 3)), cp.ImageValueError, "empty"),
        (np.array([["a", "b", "c"]]), cp.ImageTypeError, "dtype <U1"),
        (np.zeros((2, 3), complex), cp.ImageTypeError, "complex"),
        (None, cp.ImageTypeError, "None"),
    ],
)
def test_bad_input_messages(bad, error, match):
    with pytest.raises(error, match=match):
        cp.rgb_to_hsi(bad)


def test_white_validation():
    with pytest.raises(ValueError, match="white"):
        cp.xyz_to_lab([0.2, 0.3, 0.4], white=[1.0, 0.0, 1.0])
