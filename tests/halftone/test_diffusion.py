"""Error diffusion: against Pillow and a slow plain-Python reference, tone, checkerboard, edges."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from colorproc import ImageValueError, srgb_to_linear
from halftone.diffusion import DIFFUSION_KERNELS, diffusion_kernel, error_diffusion


def reference(img, kernel, serpentine=False, levels=2, work_levels=None):
    """Slow, plain Python error diffusion: a full-size error array, float64, same visiting order."""
    h, w = img.shape
    out_levels = [k / (levels - 1) for k in range(levels)]
    lv = out_levels if work_levels is None else [float(v) for v in work_levels]
    mids = [(lv[k] + lv[k + 1]) / 2 for k in range(levels - 1)]
    err = [[0.0] * w for _ in range(h)]
    out = np.zeros((h, w))
    frac = [wt / kernel.divisor for wt in kernel.weights]
    for y in range(h):
        rev = serpentine and y % 2 == 1
        for x in (range(w - 1, -1, -1) if rev else range(w)):
            v = float(img[y, x]) + err[y][x]
            k = sum(1 for m in mids if v > m)
            out[y, x] = out_levels[k]
            e = v - lv[k]
            for (dy, dx), f in zip(kernel.offsets, frac):
                yy, xx = y + dy, (x - dx if rev else x + dx)
                if 0 <= yy < h and 0 <= xx < w:
                    err[yy][xx] += e * f
    return out


@pytest.fixture(scope="module")
def small():
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[:13, :19]
    return np.clip(0.5 + 0.4 * np.sin(xx / 3.0) * np.cos(yy / 4.0) + 0.05 * rng.standard_normal((13, 19)), 0, 1)


@pytest.mark.parametrize("name", list(DIFFUSION_KERNELS))
@pytest.mark.parametrize("serpentine", [False, True])
def test_kernel_matches_plain_reference(small, name, serpentine):
    k = diffusion_kernel(name)
    got = error_diffusion(small, name, serpentine=serpentine)
    assert np.array_equal(got, reference(small, k, serpentine))


@pytest.mark.parametrize("name", ["floyd-steinberg", "stucki"])
def test_multilevel_and_linear_match_reference(small, name):
    k = diffusion_kernel(name)
    got = error_diffusion(small, name, levels=4)
    assert np.array_equal(got, reference(small, k, levels=4))
    assert set(np.unique(got)) <= {0, 1 / 3, 2 / 3, 1}
    lv = srgb_to_linear(np.arange(3) / 2.0)
    got = error_diffusion(small, name, linear=True, levels=3)
    assert np.array_equal(got, reference(srgb_to_linear(small), k, levels=3, work_levels=lv))


def test_user_kernel_equals_named(small):
    fs = np.array([[0, 0, 7], [3, 5, 1]]) / 16
    assert np.array_equal(error_diffusion(small, kernel=fs), error_diffusion(small, "fs"))
    assert np.array_equal(error_diffusion(small, kernel=fs, integer=True),
                          error_diffusion(small, "fs", integer=True))
    with pytest.raises(ValueError, match="left of the current pixel"):
        error_diffusion(small, kernel=[[0, 1, 1], [1, 1, 1]])
    with pytest.raises(ValueError, match="odd number of columns"):
        error_diffusion(small, kernel=[[0, 1], [1, 1]])


def _pillow(u8):
    return np.asarray(Image.fromarray(u8).convert("1"), dtype=np.float64)


def test_integer_mode_matches_pillow_bit_for_bit():
    rng = np.random.default_rng(11)
    yy, xx = np.mgrid[:96, :131]
    cases = [rng.integers(0, 256, (61, 77)), (xx + yy) % 256, np.full((20, 20), 128),
             rng.integers(0, 256, (1, 40)), rng.integers(0, 256, (40, 1)), np.array([[200]])]
    for case in cases:
        u8 = np.asarray(case, dtype=np.uint8)
        assert np.array_equal(error_diffusion(u8, "floyd-steinberg", integer=True), _pillow(u8))


def test_float_mode_against_pillow_differs_by_design_same_tone():
    # float FS thresholds at 127.5 (nearest level), keeps full-precision, unclamped errors; Pillow
    # thresholds at > 128 and truncates errors to 1/16 level and clamps. Once one pixel differs the
    # patterns decorrelate, so many pixels differ, but the local mean tone agrees.
    yy, xx = np.mgrid[:128, :128]
    u8 = ((xx + yy) // 2 % 256).astype(np.uint8)
    ours, pil = error_diffusion(u8), _pillow(u8)
    frac = float(np.mean(ours != pil))
    assert 0.05 < frac < 0.6  # measured about 0.4 on this ramp

    def blur(a):  # 8x8 block means
        return a.reshape(16, 8, 16, 8).mean(axis=(1, 3))

    assert np.max(np.abs(blur(ours) - blur(pil))) < 0.2
    assert abs(ours.mean() - pil.mean()) < 0.01


def test_fs_flat_patch_mean_all_256_levels():
    # one 256 x 256 flat patch per 8-bit level, each halftoned on its own; the mean is taken over rows
    # and columns 16 .. 239, away from the borders where error is dropped and the pattern starts up
    # (64 x 64 patches measure the window's sampling noise at the sparse extremes: up to 1 level)
    worst = 0.0
    for level in range(256):
        v = level / 255.0
        out = error_diffusion(np.full((256, 256), v), "floyd-steinberg")
        if level in (0, 1, 128, 254, 255):
            assert set(np.unique(out)) <= {0.0, 1.0}
        worst = max(worst, abs(float(out[16:240, 16:240].mean()) - v) * 255)
    assert worst <= 0.5, worst  # measured 0.26


def test_fs_half_grey_is_a_checkerboard():
    out = error_diffusion(np.full((32, 32), 0.5), "floyd-steinberg")
    yy, xx = np.mgrid[:32, :32]
    # raster FS on exactly 0.5 (ties go dark): black at (0, 0), then exact alternation everywhere
    assert np.array_equal(out, ((yy + xx) % 2).astype(float))
    out = error_diffusion(np.full((32, 32), 0.5, dtype=np.float32), "floyd-steinberg", serpentine=True)
    interior = out[2:-2, 2:-2]
    assert np.all(interior[:, 1:] != interior[:, :-1]) and np.all(interior[1:] != interior[:-1])


def test_linear_keeps_mean_light():
    img = np.full((64, 64), 0.5)  # encoded 0.5 is about 0.214 linear light
    out = error_diffusion(img, linear=True)
    assert abs(out[8:56, 8:56].mean() - float(srgb_to_linear(0.5))) < 0.01
    assert abs(error_diffusion(img).mean() - 0.5) < 0.01


def test_atkinson_diffuses_three_quarters():
    # Atkinson drops 2/8 of the error: a light grey loses its sparse black dots
    out = error_diffusion(np.full((64, 64), 0.9), "atkinson")
    assert out[8:56, 8:56].mean() > 0.92


@pytest.mark.parametrize("shape", [(1, 1), (1, 23), (23, 1), (3, 4, 3)])
@pytest.mark.parametrize("name", ["fs", "jjn", "atkinson"])
def test_edges_black_white(shape, name):
    for value in (0.0, 1.0):
        img = np.full(shape, value)
        assert np.all(error_diffusion(img, name) == value)
        assert np.all(error_diffusion(img, name, serpentine=True, levels=3) == value)
        assert np.all(error_diffusion(img, name, integer=True) == value)


def test_dtypes_colour_and_errors():
    rng = np.random.default_rng(5)
    f = rng.random((9, 11, 3))
    out = error_diffusion(f.astype(np.float32))
    assert out.dtype == np.bool_ and out.shape == f.shape  # bi-level: bool, True = white
    assert error_diffusion(f.astype(np.float32), levels=3).dtype == np.float32
    assert error_diffusion(f, levels=3).dtype == np.float64
    for c in range(3):
        assert np.array_equal(error_diffusion(f[..., c]), error_diffusion(f)[..., c])
    u8 = (f[..., 0] * 255).astype(np.uint8)
    assert np.array_equal(error_diffusion(u8), error_diffusion(u8 / 255.0))
    bad = f[..., 0].copy()
    bad[3, 3] = np.nan
    with pytest.raises(ImageValueError, match="NaN"):
        error_diffusion(bad)
    with pytest.raises(ValueError, match="floyd-steinberg.*atkinson.*ostromoukhov"):
        error_diffusion(f, "riemersma")
    with pytest.raises(ValueError, match="levels"):
        error_diffusion(f, levels=1)
    with pytest.raises(ValueError, match="integer=True"):
        error_diffusion(f, levels=3, integer=True)


def test_aliases():
    for alias, name in [("FS", "floyd-steinberg"), ("Floyd_Steinberg", "floyd-steinberg"),
                        ("jjn", "jarvis-judice-ninke"), ("sierra2", "sierra-2"), ("Sierra Lite", "sierra-lite")]:
        assert diffusion_kernel(alias).name == name


def _generic(img, serpentine, integer=False, linear=False):
    """The generic (any-kernel) numba kernels with the FS weights: what the FS fast path replaces."""
    from halftone import _kernels as K

    k = diffusion_kernel("floyd-steinberg")
    dy, dx = k.as_arrays()
    out = np.empty(img.shape)
    if integer:
        u8 = np.rint(np.clip(img, 0, 1) * 255.0).astype(np.uint8)
        K.diffuse_int8(u8, out, dy, dx, np.array(k.weights, dtype=np.int64), np.int64(16), serpentine)
        return out
    lv = np.array([0.0, 1.0])
    work = np.clip(img, 0, 1)
    if linear:
        lv = np.asarray(srgb_to_linear(lv), dtype=np.float64)
        work = srgb_to_linear(work)
    K.diffuse_float(np.ascontiguousarray(work), out, dy, dx, k.fractions, (lv[:-1] + lv[1:]) / 2, lv,
                    np.array([0.0, 1.0]), serpentine)
    return out


@pytest.mark.parametrize("serpentine", [False, True])
def test_fs_fast_path_same_bits_as_generic_kernel(serpentine):
    # shapes around the fast kernel's seams: widths below and around its 7-column start-up, heights
    # that are not a multiple of its 4-row bands; smooth, random, flat and 0/0.5/1-valued inputs
    rng = np.random.default_rng(23)
    shapes = [(1, 1), (1, 9), (9, 1), (3, 5), (4, 6), (5, 7), (7, 8), (8, 13), (13, 19), (37, 64)]
    for h, w in shapes:
        yy, xx = np.mgrid[:h, :w]
        for img in (rng.random((h, w)), np.full((h, w), 0.5), rng.choice([0.0, 0.5, 1.0], (h, w)),
                    0.5 + 0.45 * np.sin(xx / 3.0 + yy / 5.0)):
            for integer, linear in ((False, False), (True, False), (False, True)):
                got = error_diffusion(img, "fs", serpentine=serpentine, integer=integer, linear=linear)
                assert np.array_equal(got, _generic(img, serpentine, integer, linear)), (h, w)
            f32 = img.astype(np.float32)
            assert np.array_equal(error_diffusion(f32, "fs", serpentine=serpentine),
                                  _generic(f32, serpentine).astype(np.float32))


def test_fs_fast_path_checks_values_in_its_pass():
    from colorproc import ClippingWarning

    img = np.random.default_rng(3).random((9, 12))
    img[2, 3], img[5, 7] = -0.25, 1.5
    with pytest.warns(ClippingWarning, match="2 of 108 values"):
        got = error_diffusion(img, "fs")
    assert np.array_equal(got, _generic(np.clip(img, 0, 1), False))
    img[4, 4] = np.nan
    with pytest.raises(ImageValueError, match="1 values are NaN"):
        error_diffusion(img, "fs")
    with pytest.raises(ImageValueError, match="NaN"):
        error_diffusion(img, "fs", serpentine=True)


def test_integer_mode_matches_pillow_on_a_photograph():
    from skimage import data

    u8 = data.camera()[::2, ::2][:203]  # 203 rows: not a multiple of the fast kernel's 4-row bands
    assert np.array_equal(error_diffusion(u8, "floyd-steinberg", integer=True), _pillow(u8))
