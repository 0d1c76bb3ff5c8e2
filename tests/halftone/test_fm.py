"""FM (stochastic) screening of CMYK plates."""

from __future__ import annotations

import numpy as np
import pytest

from colorproc import ImageValueError
from halftone import screen_cmyk
from halftone import screen_cmyk_fm as light_plates_fm
from halftone.fm import plate_thresholds
from halftone.metrics import power_spectrum


def screen_cmyk_fm(*args, **kwargs):
    """The ink bits (True = ink) of :func:`halftone.screen_cmyk_fm`: the tests below count ink."""
    return light_plates_fm(*args, ink=True, **kwargs)


@pytest.mark.parametrize("method", ["blue-noise", "error-diffusion", "zhou-fang", "floyd-steinberg"])
def test_plates_are_light_images_by_default(method):
    """The package's one polarity: True = paper; ink=True gives exactly the complement."""
    from halftone.fm import FMBands

    img = np.random.default_rng(3).uniform(0, 1, (40, 50, 4)).astype(np.float32)
    img[:, :5] = 0.0
    light = light_plates_fm(img, method)
    assert light.dtype == np.bool_ and light[:, :5].all()
    np.testing.assert_array_equal(screen_cmyk_fm(img, method), ~light)
    if method != "floyd-steinberg":
        np.testing.assert_array_equal(FMBands(50, method).push(img), light)


def _flat(c, m, y, k, n=128):
    return np.broadcast_to(np.array([c, m, y, k], dtype=np.float32), (n, n, 4)).copy()


@pytest.mark.parametrize("cov", [0.0, 0.03, 0.25, 0.5, 0.77, 1.0])
def test_blue_noise_tone_is_exact_per_tile(cov):
    plates = screen_cmyk_fm(_flat(cov, cov, cov, cov, 128))
    assert plates.dtype == np.bool_
    for k in range(4):
        assert abs(plates[..., k].mean() - cov) <= 1 / (2 * 64**2) + 1e-12


def test_tiles_give_the_whole_plate():
    rng = np.random.default_rng(1)
    img = rng.uniform(0, 1, (150, 170, 4)).astype(np.float32)
    whole = screen_cmyk_fm(img)
    tile = screen_cmyk_fm(img[37:121, 50:163], origin=(37, 50))
    np.testing.assert_array_equal(tile, whole[37:121, 50:163])


def test_plates_overlap_at_random_not_dot_on_dot():
    plates = screen_cmyk_fm(_flat(0.5, 0.5, 0.5, 0.5, 256))
    for a in range(4):
        for b in range(a + 1, 4):
            both = (plates[..., a] & plates[..., b]).mean()
            assert abs(both - 0.25) < 0.03, (a, b, both)
    # the same mask for two plates would print dot on dot
    t = plate_thresholds(0)
    assert ((0.5 > t) & (0.5 > t)).mean() == pytest.approx(0.5, abs=1e-3)


def test_blue_noise_has_little_low_frequency_energy():
    rng = np.random.default_rng(2)
    cov = 0.3
    fm = screen_cmyk_fm(_flat(cov, cov, cov, cov, 256))[..., 0].astype(float)
    white = (rng.uniform(size=(256, 256)) < cov).astype(float)
    f, p_fm, _ = power_spectrum(fm)
    _, p_white, _ = power_spectrum(white)
    low = (f > 0) & (f < 0.1)
    assert p_fm[low].mean() < 0.2 * p_white[low].mean()


@pytest.mark.parametrize("method", ["error-diffusion", "floyd-steinberg"])
def test_error_diffusion_plates_keep_the_tone(method):
    img = _flat(0.1, 0.35, 0.6, 0.9, 128)
    plates = screen_cmyk_fm(img, method)
    for k, cov in enumerate([0.1, 0.35, 0.6, 0.9]):
        assert abs(plates[..., k].mean() - cov) < 0.01


def test_fm_versus_am_flat_tone_error():
    # both are tone-linear on a flat patch; FM is exact per tile, AM within its cell sampling
    img = _flat(0.4, 0.4, 0.4, 0.4, 256)
    fm = screen_cmyk_fm(img).mean(axis=(0, 1))
    am = screen_cmyk(img, dpi=600, lpi=100, ink=True).mean(axis=(0, 1))
    assert np.abs(fm - 0.4).max() <= np.abs(am - 0.4).max() + 1e-3


def test_bad_input():
    with pytest.raises(ValueError, match="expected one of"):
        screen_cmyk_fm(_flat(0.5, 0.5, 0.5, 0.5, 8), "sparkle")
    with pytest.raises(ValueError, match="cannot be tiled"):
        screen_cmyk_fm(_flat(0.5, 0.5, 0.5, 0.5, 8), "error-diffusion", origin=(8, 0))
    with pytest.raises(ValueError, match=r"\(H, W, 4\)"):
        screen_cmyk_fm(np.zeros((8, 8, 3)))
    bad = _flat(0.5, 0.5, 0.5, 0.5, 8)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ImageValueError):
        screen_cmyk_fm(bad)
    with pytest.raises(ImageValueError):
        screen_cmyk_fm(_flat(1.5, 0, 0, 0, 8))


@pytest.mark.parametrize("method", ["blue-noise", "error-diffusion", "zhou-fang"])
def test_bands_give_the_whole_page(method):
    # any split into bands (odd heights: serpentine rows and the blue-noise tile follow the page row)
    from halftone.fm import FMBands

    from halftone.diffusion import error_diffusion

    rng = np.random.default_rng(4)
    img = rng.uniform(0, 1, (91, 77, 4)).astype(np.float32)
    whole = screen_cmyk_fm(img, method)
    if method != "blue-noise":  # anchored on the whole-plate diffusion, which does not go through FMBands
        name = "ostromoukhov" if method == "error-diffusion" else method
        for k in range(4):
            np.testing.assert_array_equal(whole[..., k], error_diffusion(1.0 - img[..., k], name, threads=1) < 0.5)
    for rows in (1, 13, 64, 91):
        bands = FMBands(77, method, threads=2, ink=True)
        got = np.concatenate([bands.push(img[a:a + rows]) for a in range(0, 91, rows)])
        np.testing.assert_array_equal(got, whole)


def test_bands_bad_input():
    from halftone.fm import FMBands

    with pytest.raises(ValueError, match="whole plates"):
        FMBands(8, "floyd-steinberg")
    bands = FMBands(8)
    with pytest.raises(ValueError, match=r"\(rows, 8, 4\)"):
        bands.push(_flat(0.5, 0.5, 0.5, 0.5, 6))
    with pytest.raises(ImageValueError):
        bands.push(_flat(1.5, 0, 0, 0, 8))
