"""AM screens for CMYK plates: tone on flat patches, tiling invariance, measured angle and ruling,
rank linearisation, an independent plain-numpy reference and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

import halftone
from colorproc import ImageValueError
from halftone.screens import (
    SPOT_SHAPES,
    TABLE_SIZE,
    _table,
    _table_layout,
    am_screen,
    screen_cmyk,
    spot_function,
    spot_thresholds,
)

SPOTS = list(SPOT_SHAPES)
LEVELS = np.arange(17) / 16.0


def ink_am(*args, **kwargs):
    """The ink bits (True = ink) of :func:`am_screen`, whose result is the plate's light image."""
    return ~am_screen(*args, **kwargs)


def ink_cmyk(*args, **kwargs):
    return screen_cmyk(*args, ink=True, **kwargs)


def test_results_are_the_light_image_of_the_plate(tmp_path):
    """One polarity with the rest of the package: True = paper (white), False = ink; the ink bits of
    screen_cmyk(ink=True) are the complement; write_image writes the plate with the ink black."""
    from colorproc import read_image, write_image

    cov = np.full((32, 48), 0.3)
    cov[:, :8] = 0.0
    cov[:, -8:] = 1.0
    plate = am_screen(cov, 1200, 150, 15)
    assert plate.dtype == np.bool_
    assert plate[:, :8].all() and not plate[:, -8:].any()  # no ink: paper; solid: all ink
    cmyk = np.repeat(cov[..., None], 4, axis=2)
    assert np.array_equal(screen_cmyk(cmyk, 1200, 150, ink=True), ~screen_cmyk(cmyk, 1200, 150))
    path = tmp_path / "plate.png"
    write_image(path, plate)
    back = read_image(path).pixels
    assert back[0, 0] == 1.0 and back[0, -1] == 0.0  # paper white, ink black


def _cell_coords(shape, dpi, lpi, angle, origin=(0, 0)):
    """(u, v) in [-1, 1) of every pixel centre, plain numpy, from the module's formulas."""
    p = dpi / lpi
    a = math.radians(angle)
    y, x = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    Y, X = y + origin[0] + 0.5, x + origin[1] + 0.5
    s = X * (math.cos(a) / p) - Y * (math.sin(a) / p)
    t = X * (math.sin(a) / p) + Y * (math.cos(a) / p)
    return s - np.floor(s), t - np.floor(t)


def _reference(coverage, dpi, lpi, angle, spot, origin=(0, 0)):
    """Slow reference: table lookup written out in numpy."""
    n, edges = _table_layout(dpi / lpi, angle)
    table = _table(spot, n, edges)
    fs, ft = _cell_coords(coverage.shape, dpi, lpi, angle, origin)
    shift = 0.5 if edges else 0.0
    i = (fs * n + shift).astype(np.int64) % n
    j = (ft * n + shift).astype(np.int64) % n
    return coverage > table[j, i]


def test_exports():
    assert halftone.screen_cmyk is screen_cmyk and halftone.am_screen is am_screen
    assert set(halftone.SPOT_SHAPES) == {"round", "euclidean", "elliptical", "line", "diamond"}


@pytest.mark.parametrize("spot", SPOTS)
def test_threshold_table_is_a_permutation_of_ranks(spot):
    t = spot_thresholds(spot)
    n = TABLE_SIZE
    assert t.shape == (n, n)
    assert np.array_equal(np.sort((t * n * n - 0.5).round().ravel()), np.arange(n * n))
    # the spot's centre is inked first for every dot-shaped spot
    if spot != "line":
        assert t[n // 2, n // 2] < 0.01


@pytest.mark.parametrize("spot", SPOTS)
@pytest.mark.parametrize("angle", [15, 45, 75])
def test_flat_patches_rotated(spot, angle):
    # 1200 dpi / 150 lpi: p = 8 px, 64 px per cell. Rotated cells are sampled at ever-changing phases,
    # so a large patch averages the cell's inked area (exact to 1/(2 * 64**2) by the ranking) over
    # many phases. Tolerance: one device pixel per cell, 1/p**2, plus half a table level (measured:
    # at most 0.27 % = 0.17/p**2, at 45 degrees; 0.01 % at 15 and 75).
    dpi, lpi = 1200, 150
    p = dpi / lpi
    tol = 1 / p**2 + 0.5 / TABLE_SIZE**2
    for c in LEVELS:
        plate = ink_am(np.full((512, 512), c), dpi, lpi, angle, spot)
        assert plate.dtype == np.bool_
        assert abs(plate.mean() - c) <= tol, (c, plate.mean())
    assert not ink_am(np.zeros((64, 64)), dpi, lpi, angle, spot).any()
    assert ink_am(np.ones((64, 64)), dpi, lpi, angle, spot).all()


@pytest.mark.parametrize("spot", SPOTS)
@pytest.mark.parametrize("dpi,lpi,angle", [(1200, 150, 0), (1000, 100, 90), (1200, 160, 0), (600, 70, 0)])
def test_flat_patches_unrotated(spot, dpi, lpi, angle):
    # Unrotated, p = n / k (8, 10, 7.5 = 15/2, 60/7): a supercell of n x n pixels samples each of the
    # n x n table entries once, so a patch of whole supercells is exact to half a level, 1/(2 n**2),
    # i.e. the p**2 + 1 (per supercell: n**2 + 1) levels of the pixel count.
    n, _ = _table_layout(dpi / lpi, angle)
    side = n * (240 // n) if n <= 240 else n
    for c in LEVELS:
        plate = ink_am(np.full((side, side), c), dpi, lpi, angle, spot)
        assert abs(plate.mean() - c) <= 0.5 / n**2 + 1e-12, (c, plate.mean())
    assert not ink_am(np.zeros((side, side)), dpi, lpi, angle, spot).any()
    assert ink_am(np.ones((side, side)), dpi, lpi, angle, spot).all()


def test_unrotated_integer_period_is_p_squared_levels():
    # p = 8: every level k/64 is reproduced exactly
    for k in range(65):
        plate = ink_am(np.full((64, 64), k / 64), 1200, 150, 0, "euclidean")
        assert plate.sum() == k * 64


@pytest.mark.parametrize("spot", SPOTS)
@pytest.mark.parametrize("dpi,lpi,angle", [(1200, 150, 15), (1000, 133, 75), (1200, 150, 45),
                                           (1200, 160, 0), (2400, 175, 22.5), (1200, 150, 90)])
def test_tiling_invariance(spot, dpi, lpi, angle):
    rng = np.random.default_rng(1)
    img = rng.random((150, 170))
    g0 = (37, -11)  # the whole image itself sits at a global offset
    whole = ink_am(img, dpi, lpi, angle, spot, origin=g0)
    for y0, x0, h, w in [(0, 0, 50, 60), (13, 29, 71, 97), (100, 111, 50, 59), (149, 0, 1, 170)]:
        tile = ink_am(img[y0:y0 + h, x0:x0 + w], dpi, lpi, angle, spot, origin=(g0[0] + y0, g0[1] + x0))
        assert np.array_equal(tile, whole[y0:y0 + h, x0:x0 + w])


def test_tiling_invariance_cmyk():
    rng = np.random.default_rng(2)
    img = rng.random((120, 130, 4))
    whole = ink_cmyk(img, 1200, 150, spot="euclidean")
    tile = ink_cmyk(img[40:90, 17:100], 1200, 150, spot="euclidean", origin=(40, 17))
    assert np.array_equal(tile, whole[40:90, 17:100])


@pytest.mark.parametrize("spot", SPOTS)
@pytest.mark.parametrize("dpi,lpi,angle", [(1200, 150, 15), (1000, 133, 75), (1200, 160, 0), (1200, 150, 45)])
def test_kernel_matches_plain_numpy_reference(spot, dpi, lpi, angle):
    rng = np.random.default_rng(3)
    img = rng.random((97, 131))
    ref = _reference(img, dpi, lpi, angle, spot, origin=(5, 9))
    out = ink_am(img, dpi, lpi, angle, spot, origin=(5, 9))
    assert np.array_equal(out, ref)


def _fft_peak(plate):
    """(angle mod 90 in degrees, radius in cycles/pixel) of the strongest non-DC peak, located to a
    fraction of a bin by the power-weighted centroid of its 3 x 3 neighbourhood."""
    n = plate.shape[0]
    f = np.abs(np.fft.fft2(plate - plate.mean())) ** 2
    f[0, 0] = 0
    iy, ix = np.unravel_index(np.argmax(f), f.shape)
    freq = np.fft.fftfreq(n)
    w = f[np.ix_([(iy + d) % n for d in (-1, 0, 1)], [(ix + d) % n for d in (-1, 0, 1)])]
    ky = freq[iy] + (w.sum(axis=1) @ np.array([-1.0, 0.0, 1.0])) / w.sum() / n
    kx = freq[ix] + (w.sum(axis=0) @ np.array([-1.0, 0.0, 1.0])) / w.sum() / n
    # rows grow downwards; the screen angle is counter-clockwise on the page
    return math.degrees(math.atan2(-ky, kx)) % 90.0, math.hypot(kx, ky)


@pytest.mark.parametrize("angle", [15, 45, 75, 0])
@pytest.mark.parametrize("dpi,lpi", [(1200, 120), (1200, 133)])
def test_measured_angle_and_ruling(angle, dpi, lpi):
    # 1024**2 plate at 50 %, p = 10 and 9.02 px: ~100 cells across (measured: angle within 0.11 deg,
    # ruling within 0.25 %)
    plate = ink_am(np.full((1024, 1024), 0.5), dpi, lpi, angle, "round").astype(np.float64)
    measured, radius = _fft_peak(plate)
    diff = (measured - angle % 90.0 + 45.0) % 90.0 - 45.0
    assert abs(diff) <= 0.5
    assert abs(radius / (lpi / dpi) - 1) <= 0.02


def test_rank_linearisation_matters():
    # The raw Euclidean spot (thresholding (S + 1) / 2 against 1 - coverage, no ranking) inks far more
    # than asked at 25 % (its level sets do not grow in proportion to the value); the ranked one is right.
    dpi, lpi, angle, c = 1200, 150, 15, 0.25
    fs, ft = _cell_coords((512, 512), dpi, lpi, angle)
    s = spot_function("euclidean", 2 * fs - 1, 2 * ft - 1)
    raw = float(((s + 1) / 2 > 1 - c).mean())
    ranked = float(ink_am(np.full((512, 512), c), dpi, lpi, angle, "euclidean").mean())
    assert abs(ranked - c) < 0.002
    assert raw - c > 0.1  # measured 0.393: 14 points too dark


def test_screen_cmyk_plates_and_angles():
    rng = np.random.default_rng(4)
    img = rng.random((64, 80, 4)).astype(np.float32)
    out = ink_cmyk(img, 1200, 150)
    assert out.shape == (64, 80, 4) and out.dtype == np.bool_
    for k, a in enumerate((15, 75, 0, 45)):
        assert np.array_equal(out[:, :, k], ink_am(img[:, :, k], 1200, 150, a, "round"))
    spots = ("round", "line", "diamond", "elliptical")
    out = ink_cmyk(img, 1200, 150, angles=(0, 30, 60, 45), spot=spots)
    for k, (a, sp) in enumerate(zip((0, 30, 60, 45), spots)):
        assert np.array_equal(out[:, :, k], ink_am(img[:, :, k], 1200, 150, a, sp))


def test_integer_coverage_is_scaled():
    plate = ink_am(np.full((64, 64), 64, dtype=np.uint8), 1200, 150, 0)
    assert plate.sum() == round(64 / 255 * 64) * 64


def test_empty_and_one_pixel():
    with pytest.raises(ImageValueError, match="empty"):  # as every colorproc/halftone input
        ink_am(np.zeros((0, 5)), 1200, 150)
    assert ink_am(np.ones((1, 1)), 1200, 150).all()


@pytest.mark.parametrize("bad", [np.nan, -0.01, 1.01, np.inf])
def test_coverage_out_of_range(bad):
    img = np.full((8, 8), 0.5)
    img[3, 4] = bad
    with pytest.raises(ImageValueError, match="coverage"):
        am_screen(img, 1200, 150)
    cmyk = np.full((8, 8, 4), 0.5)
    cmyk[1, 2, 3] = bad
    with pytest.raises(ImageValueError):
        screen_cmyk(cmyk, 1200, 150)


@pytest.mark.parametrize("dpi,lpi", [(150, 150), (100, 150), (1200, 0), (1200, -5), (0, 10),
                                     (1200, float("nan")), (True, 0.5)])
def test_bad_geometry(dpi, lpi):
    with pytest.raises(ValueError):
        am_screen(np.zeros((4, 4)), dpi, lpi)
    with pytest.raises(ValueError):
        screen_cmyk(np.zeros((4, 4, 4)), dpi, lpi)


def test_unknown_spot_lists_names():
    with pytest.raises(ValueError, match="round, euclidean, elliptical, line, diamond"):
        am_screen(np.zeros((4, 4)), 1200, 150, 0, "square")
    with pytest.raises(ValueError, match="expected one of"):
        screen_cmyk(np.zeros((4, 4, 4)), 1200, 150, spot="star")


@pytest.mark.parametrize("shape", [(4, 4), (4, 4, 3), (4, 4, 5), (2, 4, 4, 4)])
def test_cmyk_shape(shape):
    with pytest.raises(ValueError):
        screen_cmyk(np.zeros(shape), 1200, 150)


def test_bad_angles_and_origin():
    with pytest.raises(ValueError, match="angles"):
        screen_cmyk(np.zeros((4, 4, 4)), 1200, 150, angles=(15, 75, 0))
    with pytest.raises(ValueError):
        am_screen(np.zeros((4, 4)), 1200, 150, float("nan"))
    with pytest.raises(ValueError, match="origin"):
        am_screen(np.zeros((4, 4)), 1200, 150, origin=(0.5, 0))
    with pytest.raises(ValueError, match="origin"):
        am_screen(np.zeros((4, 4)), 1200, 150, origin=3)
    with pytest.raises(ValueError):
        am_screen(np.zeros((4, 4, 4)), 1200, 150)


@pytest.mark.parametrize("angle, lpi", [(15.0, 150.0), (0.0, 150.0), (45.0, 133.0), (90.0, 160.0), (75.0, 85.0)])
@pytest.mark.parametrize("spot", ["round", "elliptical"])
def test_cached_screen_equals_am_screen_bit_for_bit(angle, lpi, spot):
    from halftone.screens import CachedScreen, screen_thresholds

    rng = np.random.default_rng(2)
    cov = rng.uniform(0, 1, (97, 131)).astype(np.float32)
    ref = am_screen(cov, 1200, lpi, angle, spot, origin=(40, 17))
    cs = CachedScreen(1200, lpi, angle, spot)
    np.testing.assert_array_equal(cs(cov, origin=(40, 17)), ref)
    np.testing.assert_array_equal(cs(cov.astype(np.float64), origin=(40, 17)), ref)
    assert cs.thresholds((97, 131), (40, 17)) is cs.thresholds((97, 131), (40, 17))  # kept, not recomputed
    t = screen_thresholds((97, 131), 1200, lpi, angle, spot, origin=(40, 17))
    t64 = screen_thresholds((97, 131), 1200, lpi, angle, spot, origin=(40, 17), dtype=np.float64)
    assert t.dtype == np.float32 and 0 < t.min() and t.max() < 1
    # the hardest coverages: exactly on the thresholds and one float32 step either side
    for c in (t, np.nextafter(t, np.float32(2)), np.nextafter(t, np.float32(-1)).clip(0, 1)):
        np.testing.assert_array_equal(cs(c, origin=(40, 17)), am_screen(c, 1200, lpi, angle, spot, origin=(40, 17)))
    np.testing.assert_array_equal(cs(t64, origin=(40, 17)), am_screen(t64, 1200, lpi, angle, spot, origin=(40, 17)))


def test_cached_screen_rejects_bad_coverage_and_out():
    from halftone.screens import CachedScreen

    cs = CachedScreen(600, 100, 45)
    bad = np.full((8, 8), 0.5, np.float32)
    bad[2, 3] = np.nan
    with pytest.raises(ImageValueError, match="1 values are NaN"):
        cs(bad)
    with pytest.raises(ImageValueError, match="outside"):
        cs(np.full((8, 8), 1.5, np.float32))
    with pytest.raises(ValueError, match="C-contiguous bool"):
        cs(np.zeros((8, 8), np.float32), out=np.zeros((8, 16), bool)[:, ::2])
