"""Ostromoukhov (2001) and Zhou-Fang (2003) variable-coefficient error diffusion: tables, a slow
plain-Python reference of the documented fixed-point arithmetic (bit exact), the threshold noise,
tone, determinism, quality and texture figures."""

from __future__ import annotations

import numpy as np
import pytest

import halftone
from colorproc import ImageValueError
from halftone import metrics as M
from halftone.diffusion import error_diffusion
from halftone.varcoeff import (
    OSTROMOUKHOV_COEFFICIENTS,
    noise_key,
    ostromoukhov_weights,
    threshold_noise,
    zhou_fang_strength,
    zhou_fang_weights,
)

from ._varcoeff_ref import reference


@pytest.fixture(scope="module")
def small():
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[:17, :23]
    return np.clip(0.5 + 0.45 * np.sin(xx / 3.0) * np.cos(yy / 5.0) + 0.05 * rng.standard_normal((17, 23)), 0, 1)


def test_ostromoukhov_table_sums_and_symmetry():
    # row sums as printed in the author's table (its fourth column), spot-checked
    sums = {0: 18, 10: 13, 11: 936, 21: 936, 23: 980, 25: 2940, 31: 2940, 45: 4704, 64: 21, 73: 390,
            86: 100, 95: 10, 108: 600, 114: 600, 126: 600, 127: 6}
    c = OSTROMOUKHOV_COEFFICIENTS
    # rows where a circulating variant of the table differs, as the author's varcoeffED and libpipi give them
    assert c[23].tolist() == [481, 314, 185] and c[25].tolist() == [1389, 866, 685]
    assert c[64].tolist() == [11, 10, 0] and c[71].tolist() == [878, 1159, 147]
    assert c.shape == (128, 3) and (c >= 0).all()
    for k, s in sums.items():
        assert c[k].sum() == s, k
    w = ostromoukhov_weights()
    assert w.shape == (256, 3) and np.allclose(w.sum(axis=1), 1.0)
    assert np.array_equal(w[255 - np.arange(128)], w[:128])


def test_zhou_fang_tables_match_authors_interpolated_values():
    # the authors' program lists interpolated normalised weights and whole-percent strengths per level
    w = zhou_fang_weights()
    expect = {5: (0.606570, 0.037983, 0.355447), 11: (0.533317, 0.235508, 0.231175),
              36: (0.467212, 0.273534, 0.259255), 66: (0.369280, 0.458756, 0.171964),
              80: (0.387644, 0.450085, 0.162272), 113: (0.334876, 0.378285, 0.286838)}
    for k, v in expect.items():
        assert np.allclose(w[k], v, atol=2e-6), k
        assert np.allclose(w[255 - k], v, atol=2e-6), k
    s = zhou_fang_strength()
    pct = {2: 1, 5: 3, 43: 33, 65: 53, 72: 75, 86: 91, 90: 58, 96: 21, 103: 54, 108: 71, 113: 80, 126: 98}
    for k, p in pct.items():
        assert int(np.floor(s[k] * 100 + 1e-9)) == p, k
    assert s.min() == 0.0 and s.max() == 1.0


@pytest.mark.parametrize("serpentine", [True, False])
def test_ostromoukhov_matches_plain_reference(small, serpentine):
    got = error_diffusion(small, "ostromoukhov", serpentine=serpentine)
    np.testing.assert_array_equal(got, reference(small, ostromoukhov_weights(), serpentine=serpentine))


@pytest.mark.parametrize("seed", [0, 5, -3, 2**70])
def test_zhou_fang_matches_plain_reference(small, seed):
    want = reference(small, zhou_fang_weights(), zhou_fang_strength(), seed)
    np.testing.assert_array_equal(halftone.dither(small, "zhou-fang", seed=seed), want)


def test_fixed_point_follows_the_float_arithmetic():
    # the 28-bit fixed point only moves decisions that the float recursion takes within rounding of
    # a tie: on a 64 x 64 photograph-like patch, the float64 version (same visiting order, weights
    # and threshold) differs in no pixel
    rng = np.random.default_rng(8)
    yy, xx = np.mgrid[:64, :64]
    img = np.clip(0.5 + 0.4 * np.sin(xx / 7.0) * np.cos(yy / 4.0) + 0.05 * rng.standard_normal((64, 64)), 0, 1)
    wt = ostromoukhov_weights()
    err = np.zeros((65, 66))
    want = np.zeros((64, 64))
    for y in range(64):
        d = -1 if y % 2 else 1
        for x in (range(63, -1, -1) if d < 0 else range(64)):
            k = int(np.rint(img[y, x] * 255))
            v = img[y, x] + err[y, x + 1]
            want[y, x] = v > 0.5
            e = v - want[y, x]
            err[y, x + 1 + d] += e * wt[k, 0]
            err[y + 1, x + 1 - d] += e * wt[k, 1]
            err[y + 1, x + 1] += e * wt[k, 2]
    assert np.array_equal(error_diffusion(img, "ostromoukhov"), want)


def test_threshold_noise_uniform_independent_and_positional():
    u = threshold_noise((256, 256), seed=0) / 2.0**24
    assert u.min() >= 0 and u.max() < 1
    # uniform: mean 1/2, variance 1/12, deciles within 4 standard errors of 0.1 each
    assert abs(u.mean() - 0.5) < 4 * np.sqrt(1 / 12 / u.size)
    assert abs(u.var() - 1 / 12) < 2e-3
    counts = np.histogram(u, bins=10, range=(0, 1))[0] / u.size
    assert np.abs(counts - 0.1).max() < 4 * np.sqrt(0.09 / u.size)
    # neighbours uncorrelated (|r| below 4 / sqrt(n)) and the seeds independent
    c = u - 0.5
    for a, b in ((c[:, 1:], c[:, :-1]), (c[1:], c[:-1])):
        assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 4 / np.sqrt(a.size)
    v = threshold_noise((256, 256), seed=1) / 2.0**24
    assert abs(np.corrcoef(u.ravel(), v.ravel())[0, 1]) < 4 / np.sqrt(u.size)
    # positional: a pixel's value does not depend on the image size
    assert np.array_equal(threshold_noise((40, 70), seed=3)[:17, :23], threshold_noise((17, 23), seed=3))
    assert noise_key(5) != noise_key(6)
    with pytest.raises(ValueError, match="seed"):
        noise_key(1.5)


def test_zhou_fang_seeded_and_deterministic():
    img = np.full((48, 48), 0.4)
    a = halftone.dither(img, "zhou-fang", seed=1)
    assert np.array_equal(a, halftone.dither(img, "zhou-fang", seed=1))
    assert not np.array_equal(a, halftone.dither(img, "zhou-fang", seed=2))


@pytest.mark.parametrize("method", ["ostromoukhov", "zhou-fang"])
def test_flat_patch_tone_within_half_a_level(method):
    levels = list(range(0, 256, 5)) + [1, 2, 3, 127, 128, 252, 253, 254]  # worst measured: 0.38 (Ostromoukhov at 85)
    err = M.tone_error(lambda a: halftone.dither(a, method), levels=levels)  # 256^2 patches, 16 px margin
    assert np.abs(err).max() < 0.5, (method, float(np.abs(err).max()))


@pytest.mark.parametrize("method", ["ostromoukhov", "zhou-fang"])
def test_output_exactly_binary_dtypes_and_edges(method, small):
    for img in (small, small.astype(np.float32), (small * 255).astype(np.uint8)):
        out = halftone.dither(img, method)
        assert set(np.unique(out)) <= {0.0, 1.0}
    assert halftone.dither(small.astype(np.float32), method).dtype == np.bool_
    assert (halftone.dither(np.zeros((5, 7)), method) == 0).all()
    assert (halftone.dither(np.ones((5, 7)), method) == 1).all()
    assert halftone.dither(np.full((1, 1), 0.7), method).shape == (1, 1)
    assert halftone.dither(np.full((1, 9), 0.5), method).shape == (1, 9)
    rgb = np.stack([small, 1 - small, small * 0.5], axis=-1)
    out = halftone.dither(rgb, method)
    assert out.shape == rgb.shape and np.array_equal(out[..., 0], halftone.dither(small, method))


def test_errors_and_options(small):
    from colorproc import ImageValueError

    bad = small.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ImageValueError):
        halftone.dither(bad, "ostromoukhov")
    with pytest.raises(ValueError, match="bi-level"):
        error_diffusion(small, "ostromoukhov", levels=3)
    with pytest.raises(ValueError, match="no option"):
        halftone.dither(small, "ostromoukhov", levels=2)
    assert np.array_equal(halftone.dither(small, "ostro"), halftone.dither(small, "ostromoukhov"))
    assert np.array_equal(halftone.dither(small, "zhou_fang"), halftone.dither(small, "zhou-fang"))
    lin = halftone.dither(np.full((64, 64), 0.5), "ostromoukhov", linear=True)
    assert abs(lin[8:-8, 8:-8].mean() - 0.214) < 0.02  # linear light of sRGB 0.5


@pytest.fixture(scope="module")
def camera1024():
    from skimage import data, transform

    cam = data.camera().astype(np.float64) / 255.0
    return np.clip(transform.resize(cam, (1024, 1024), order=1), 0, 1)


def test_ostromoukhov_beats_raster_fs_in_hvs_psnr(camera1024):
    # measured at 1024^2: Ostromoukhov 39.33 dB, raster FS 38.59 dB (+0.74); the issue asks +0.5 at 2048^2
    ostro = M.hvs_psnr(halftone.dither(camera1024, "ostromoukhov"), camera1024, 1.5)
    fs = M.hvs_psnr(halftone.dither(camera1024, "fs"), camera1024, 1.5)
    assert ostro >= fs + 0.5, (ostro, fs)


@pytest.mark.parametrize("level", [0.25, 0.375])
def test_zhou_fang_anisotropy_far_below_raster_fs(level):
    # 16 periodograms of 64^2: measured raster FS +9.3 / +12.0 dB, Zhou-Fang -10.1 / -10.0 dB at
    # 0.25 / 0.375 (white noise would be -12 dB). (At exactly 0.5 raster FS is a checkerboard whose
    # power lies beyond the Nyquist annuli, so the figure is undefined there.)
    def zf(a):
        return halftone.dither(a, "zhou-fang")

    def fs(a):
        return error_diffusion(a, "fs")

    a_zf = M.anisotropy_db(M.flat_patches(zf, level, size=64, count=16))
    a_fs = M.anisotropy_db(M.flat_patches(fs, level, size=64, count=16))
    assert a_zf <= a_fs - 15.0, (a_zf, a_fs)


@pytest.mark.parametrize("method, seed", [("ostromoukhov", 0), ("zhou-fang", 7)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_bands_carry_the_error_to_the_plain_reference(small, method, seed, dtype):
    # bands of odd heights (the direction of the rows and the threshold noise follow the page row)
    from halftone.diffusion import VariableRows

    img = small.astype(dtype)
    table, strength = ((ostromoukhov_weights(), None) if method == "ostromoukhov"
                       else (zhou_fang_weights(), zhou_fang_strength()))
    want = reference(img, table, strength, seed if strength is not None else None)
    for rows in (1, 3, 5, 17):
        bands = VariableRows(img.shape[1], method, seed=seed)
        got = np.concatenate([bands.push(img[a:a + rows]) for a in range(0, img.shape[0], rows)])
        assert got.dtype == np.bool_ and bands.rows_done == img.shape[0]
        np.testing.assert_array_equal(got, want)


def test_bands_bad_input(small):
    from halftone.diffusion import VariableRows

    with pytest.raises(ValueError, match="variable-coefficient method"):
        VariableRows(23, "floyd-steinberg")
    bands = VariableRows(23)
    with pytest.raises(ValueError, match=r"\(rows, 23\)"):
        bands.push(small[:, :20])
    with pytest.raises(TypeError, match="float32 or float64"):
        bands.push((small * 255).astype(np.uint8))
    bad = small[:4].copy()
    bad[1, 1] = np.nan
    with pytest.raises(ImageValueError, match="NaN"):
        bands.push(bad)
