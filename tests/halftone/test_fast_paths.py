"""The bi-level fast paths (fixed kernels other than FS, variable coefficients) give exactly the bits of
the generic numba kernels, which test_diffusion checks against a slow plain reference; the
variable-coefficient kernel against the plain-Python fixed-point reference of test_varcoeff."""

import numpy as np
import pytest

from colorproc import ClippingWarning, ImageValueError, srgb_to_linear
from halftone import _kernels as K
from halftone import error_diffusion
from halftone.diffusion import DIFFUSION_KERNELS

from ._varcoeff_ref import reference

# widths and heights around the fast kernels' seams: 4-row raster bands, rows 4 columns apart (12 columns
# of start-up), 2 virtual steps at each end of a row
SHAPES = [(1, 1), (1, 9), (9, 1), (2, 3), (3, 5), (4, 6), (5, 13), (8, 12), (9, 15), (12, 16), (13, 17),
          (17, 30)]
NAMES = [n for n in DIFFUSION_KERNELS if n != "floyd-steinberg"]


def _inputs(h, w, rng):
    yy, xx = np.mgrid[:h, :w]
    return (rng.random((h, w)), np.full((h, w), 0.5), rng.choice([0.0, 0.5, 1.0], (h, w)),
            0.5 + 0.45 * np.sin(xx / 3.0 + yy / 5.0))


def _generic(img, dy, dx, fr, serpentine, linear=False):
    out = np.empty(img.shape, dtype=img.dtype)
    lv = np.array([0.0, 1.0])
    work = np.clip(img, 0, 1)
    if linear:
        lv = np.asarray(srgb_to_linear(lv), dtype=np.float64)
        work = srgb_to_linear(work)
    K.diffuse_float(np.ascontiguousarray(work), out, dy, dx, np.asarray(fr, dtype=np.float64),
                    (lv[:-1] + lv[1:]) / 2, lv, np.array([0.0, 1.0]), serpentine)
    return out


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("serpentine", [False, True])
def test_fixed_kernel_fast_path_same_bits_as_generic(name, serpentine):
    k = DIFFUSION_KERNELS[name]
    dy, dx = k.as_arrays()
    rng = np.random.default_rng(5)
    for h, w in SHAPES:
        for img in _inputs(h, w, rng):
            for dt in (np.float64, np.float32):
                a = img.astype(dt)
                for linear in (False, True):
                    got = error_diffusion(a, name, serpentine=serpentine, linear=linear)
                    assert got.dtype == np.bool_
                    assert np.array_equal(got, _generic(a, dy, dx, k.fractions, serpentine, linear)), (
                        h, w, dt, linear)


def test_fixed_kernel_fast_path_larger_image():
    rng = np.random.default_rng(8)
    img = np.clip(0.5 + 0.3 * rng.standard_normal((67, 133)), 0, 1)
    for name in NAMES:
        k = DIFFUSION_KERNELS[name]
        dy, dx = k.as_arrays()
        for serpentine in (False, True):
            assert np.array_equal(error_diffusion(img, name, serpentine=serpentine),
                                  _generic(img, dy, dx, k.fractions, serpentine)), name


@pytest.mark.parametrize("kernel", [
    np.array([[0, 0, 0.4], [0.3, 0.2, 0.1]]),                        # reach 1, two rows
    np.array([[0, 0, 0, 0.25, 0.125], [0.1, 0, 0.2, 0, 0.05]]),       # reach 2, two rows
    np.array([[0, 0, 0, 0.3, 0], [0, 0, 0.3, 0, 0], [0.1, 0, 0, 0, 0.2]]),  # three rows
    np.array([[0, 0, 0.5], [0, 0.25, 0], [0, 0.25, 0]]),              # three rows, reach 1
    np.array([[0, 0, 0, 0, 0.5, 0, 0.1], [0, 0, 0, 0.4, 0, 0, 0]]),   # reach 3: the generic kernel
    np.array([[0, 0, 0], [0, 0.5, 0], [0, 0, 0], [0, 0.5, 0]]),       # four rows: the generic kernel
])
def test_user_kernels_same_bits_as_generic(kernel):
    c = kernel.shape[1] // 2
    nz = np.argwhere(kernel)
    dy, dx = nz[:, 0].astype(np.int64), (nz[:, 1] - c).astype(np.int64)
    fr = kernel[nz[:, 0], nz[:, 1]]
    rng = np.random.default_rng(2)
    for h, w in SHAPES + [(31, 47)]:
        for img in _inputs(h, w, rng):
            for serpentine in (False, True):
                assert np.array_equal(error_diffusion(img, kernel=kernel, serpentine=serpentine),
                                      _generic(img, dy, dx, fr, serpentine)), (h, w)


@pytest.mark.parametrize("serpentine", [False, True])
def test_fixed_fast_path_checks_values_in_its_pass(serpentine):
    k = DIFFUSION_KERNELS["stucki"]
    dy, dx = k.as_arrays()
    img = np.random.default_rng(3).random((9, 12))
    img[2, 3], img[5, 7] = -0.25, 1.5
    with pytest.warns(ClippingWarning, match="2 of 108 values"):
        got = error_diffusion(img, "stucki", serpentine=serpentine)
    assert np.array_equal(got, _generic(np.clip(img, 0, 1), dy, dx, k.fractions, serpentine))
    img[4, 4] = np.nan
    with pytest.raises(ImageValueError, match="NaN"):
        error_diffusion(img, "stucki", serpentine=serpentine)


def _varcoeff_generic(img, method, serpentine, linear=False, seed=0):
    from halftone import varcoeff

    if method == "ostromoukhov":
        return reference(img, varcoeff.ostromoukhov_weights(), serpentine=serpentine, linear=linear)
    return reference(img, varcoeff.zhou_fang_weights(), varcoeff.zhou_fang_strength(), seed,
                     serpentine=serpentine, linear=linear)


@pytest.mark.parametrize("method", ["ostromoukhov", "zhou-fang"])
@pytest.mark.parametrize("serpentine", [False, True])
def test_varcoeff_fast_path_same_bits_as_generic(method, serpentine):
    rng = np.random.default_rng(11)
    for h, w in SHAPES + [(40, 77)]:
        for img in _inputs(h, w, rng):
            for dt in (np.float64, np.float32):
                a = img.astype(dt)
                for linear in (False, True):
                    got = error_diffusion(a, method, serpentine=serpentine, linear=linear, seed=4)
                    assert got.dtype == np.bool_
                    assert np.array_equal(got, _varcoeff_generic(a, method, serpentine, linear, 4)), (
                        h, w, dt, linear)


@pytest.mark.parametrize("method", ["ostromoukhov", "zhou-fang"])
def test_varcoeff_fast_path_levels_clamp_and_check(method):
    # every 8-bit level, values on and between rounding boundaries, float32 and float64; out-of-range
    # values are clamped in the kernel and reported, NaN raises
    lv = np.concatenate([np.arange(256) / 255.0, (np.arange(255) + 0.5) / 255.0])
    img = np.resize(lv, (23, 41))
    for dt in (np.float64, np.float32):
        a = img.astype(dt)
        assert np.array_equal(error_diffusion(a, method), _varcoeff_generic(a, method, True))
    img = img.copy()
    img[2, 3], img[5, 7] = -0.25, 1.5
    with pytest.warns(ClippingWarning, match="2 of 943 values"):
        got = error_diffusion(img, method)
    assert np.array_equal(got, _varcoeff_generic(img, method, True))
    img[4, 4] = np.nan
    with pytest.raises(ImageValueError, match="NaN"):
        error_diffusion(img, method)


@pytest.mark.parametrize("threads", [2, 3, 5])
@pytest.mark.parametrize("shape", [(8, 9), (23, 7), (41, 300), (130, 257)])
def test_threaded_floyd_steinberg_gives_the_serial_bits(threads, shape):
    # the wavefront (bands of four rows on several threads) reproduces the serial kernel exactly,
    # in float and in Pillow's integer arithmetic, whatever the thread count and the band remainder
    from PIL import Image

    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    img = rng.random(shape).astype(np.float32)
    img[::5, ::3] = 0.5
    serial = error_diffusion(img, "floyd-steinberg")
    np.testing.assert_array_equal(error_diffusion(img, "floyd-steinberg", threads=threads), serial)
    u8 = np.rint(img * 255).astype(np.uint8)
    pil = np.asarray(Image.fromarray(u8, "L").convert("1"), dtype=np.float32)
    np.testing.assert_array_equal(error_diffusion(img, "floyd-steinberg", integer=True, threads=threads), pil)
    # serpentine stays serial: the same result with any thread count
    np.testing.assert_array_equal(error_diffusion(img, "floyd-steinberg", serpentine=True, threads=threads),
                                  error_diffusion(img, "floyd-steinberg", serpentine=True))


def test_threads_option_is_checked():
    img = np.full((16, 16), 0.5)
    np.testing.assert_array_equal(error_diffusion(img, threads=0), error_diffusion(img))
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            error_diffusion(img, threads=bad)


def test_threaded_floyd_steinberg_flags_nan():
    img = np.random.default_rng(0).random((64, 64))
    img[40, 7] = np.nan
    with pytest.raises(ImageValueError):
        error_diffusion(img, "floyd-steinberg", threads=2)


@pytest.mark.parametrize("method", ["jarvis-judice-ninke", "stucki", "burkes", "sierra", "sierra-2", "sierra-lite",
                                    "atkinson"])
@pytest.mark.parametrize("shape", [(8, 5), (23, 13), (41, 300)])
def test_threaded_fixed_kernels_give_the_serial_bits(method, shape):
    rng = np.random.default_rng(shape[1])
    img = rng.random(shape)
    img[::3, ::7] = 0.5
    serial = error_diffusion(img, method)
    for threads in (2, 3):
        np.testing.assert_array_equal(error_diffusion(img, method, threads=threads), serial)


@pytest.mark.parametrize("method", ["ostromoukhov", "zhou-fang"])
@pytest.mark.parametrize("shape", [(1, 7), (2, 1), (9, 5), (23, 40), (70, 33)])
def test_pipelined_varcoeff_gives_the_serial_bits(method, shape):
    # rows prepared on a second thread (a ring of VC_RING rows, fewer or more rows than the ring)
    # give the one-thread bits, raster and serpentine, float32 and float64, with the range check
    from halftone._wavefront import VC_RING

    assert VC_RING < 23
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    img = rng.random(shape)
    img[::4, ::3] = 0.5
    for a in (img, img.astype(np.float32)):
        for serp in (True, False):
            one = error_diffusion(a, method, serpentine=serp, seed=9, threads=1)
            assert np.array_equal(error_diffusion(a, method, serpentine=serp, seed=9, threads=2), one)
    bad = img.copy()
    bad[-1, -1] = 1.25
    with pytest.warns(ClippingWarning, match="1 of"):
        got = error_diffusion(bad, method, threads=2)
    assert np.array_equal(got, error_diffusion(np.clip(bad, 0, 1), method, threads=1))
    bad[0, 0] = np.nan
    with pytest.raises(ImageValueError, match="NaN"):
        error_diffusion(bad, method, threads=2)


@pytest.mark.parametrize("name", ["floyd-steinberg", "jarvis-judice-ninke"])
def test_uint8_input_read_as_it_is_gives_the_float64_bits(name):
    # Floyd-Steinberg reads 8-bit input directly (v / 255 in float64, no float64 copy of the image),
    # the other kernels convert it first:
    # the bits of the float64 image u / 255, raster and serpentine, one and two threads, grey and
    # colour (channel planes with strides)
    rng = np.random.default_rng(21)
    for shape in [(37, 29), (5, 3), (64, 40, 3)]:
        u8 = rng.integers(0, 256, shape, dtype=np.uint8)
        f64 = u8 / 255.0
        for serp in (False, True):
            for threads in (1, 2):
                got = error_diffusion(u8, name, serpentine=serp, threads=threads)
                assert got.dtype == np.bool_
                assert np.array_equal(got, error_diffusion(f64, name, serpentine=serp, threads=threads)), (
                    shape, serp, threads)


@pytest.mark.parametrize("method", ["ostromoukhov", "zhou-fang"])
def test_uint8_input_to_variable_coefficients_gives_the_float64_bits(method):
    rng = np.random.default_rng(22)
    for shape in [(37, 29), (1, 5), (30, 20, 2)]:
        u8 = rng.integers(0, 256, shape, dtype=np.uint8)
        for threads in (1, 2):
            got = error_diffusion(u8, method, seed=3, threads=threads)
            assert got.dtype == np.bool_
            assert np.array_equal(got, error_diffusion(u8 / 255.0, method, seed=3, threads=threads))
