"""random_dither: seeded white-noise thresholds."""

import numpy as np
import pytest

import halftone


def test_random_dither_seeded_binary_and_tone():
    img = np.full((256, 256), 0.3)
    a = halftone.random_dither(img, seed=4)
    assert set(np.unique(a)) <= {0.0, 1.0}
    assert np.array_equal(a, halftone.random_dither(img, seed=4))
    assert not np.array_equal(a, halftone.random_dither(img, seed=5))
    # binomial: sd of the mean = sqrt(0.21 / 65536) = 0.0018; 5 sd
    assert abs(a.mean() - 0.3) < 0.009
    assert np.array_equal(halftone.dither(img, "random", seed=4), a)


def test_random_dither_amplitude_and_errors():
    ramp = np.linspace(0, 1, 101)[None, :].repeat(4, 0)
    assert np.array_equal(halftone.random_dither(ramp, amplitude=0.0), (ramp > 0.5).astype(float))
    assert (halftone.random_dither(np.zeros((3, 3))) == 0).all()
    assert halftone.random_dither(np.ones((3, 3), np.float32)).dtype == np.bool_
    with pytest.raises(ValueError, match="amplitude"):
        halftone.random_dither(ramp, amplitude=2)
    with pytest.raises(ValueError, match="no option"):
        halftone.dither(ramp, "random", levels=2)


def test_random_dither_thresholds_are_the_documented_noise_and_positional():
    from halftone.varcoeff import threshold_noise

    rng = np.random.default_rng(2)
    img = rng.random((40, 50))
    u = threshold_noise(img.shape, seed=7) / 2.0**24
    for amp in (1.0, 0.4):
        want = (img > 0.5 + amp * (u - 0.5)).astype(float)
        assert np.array_equal(halftone.random_dither(img, seed=7, amplitude=amp), want)
    # a tile at the origin gets the bits of the whole image; colour uses column x * C + c
    assert np.array_equal(halftone.random_dither(img[:17, :23], seed=7), halftone.random_dither(img, seed=7)[:17, :23])
    rgb = rng.random((10, 12, 3)).astype(np.float32)
    got = halftone.random_dither(rgb, seed=1)
    assert got.dtype == np.bool_ and got.shape == rgb.shape
    assert np.array_equal(got.reshape(10, 36), halftone.random_dither(rgb.reshape(10, 36), seed=1))
