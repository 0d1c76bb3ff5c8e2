"""The float32 kernels' approximations, each bounded against the exact float64 formula."""

from __future__ import annotations

import numpy as np

import colorproc as cp
from colorproc import _fast32 as F


def _rel(a, b):
    return np.abs(a.astype(np.float64) - b) / np.abs(b)


def test_encode_table_relative_error():
    v = np.geomspace(0.0031309, 1.0, 2_000_000).astype(np.float32)  # the power segment
    exact = 1.055 * v.astype(np.float64) ** (1 / 2.4) - 0.055
    ours = cp.linear_to_srgb(v)
    # table error below 3e-8 relative; the float32 result adds half an ulp (3e-8)
    assert _rel(ours, exact).max() < 2e-7  # about two float32 ulps


def test_cube_root_table():
    t = np.geomspace(0.009, 1.99, 1_000_000).astype(np.float32)
    xyz = np.stack([t * cp.D65_WHITE[0], t * cp.D65_WHITE[1], t * cp.D65_WHITE[2]], -1).astype(np.float32)
    lab32 = cp.xyz_to_lab(xyz)
    lab64 = cp.xyz_to_lab(xyz.astype(np.float64))
    # L* of a grey, 116 f(t) - 16, from 8 to 130: a few float32 ulps of the result
    assert (np.abs(lab32[:, 0] - lab64[:, 0]) / lab64[:, 0]).max() < 5e-7  # 116 f - 16 cancels near L 8


def test_atan_polynomial_is_within_2e8_turn():
    rng = np.random.default_rng(0)
    rgb = rng.random((1_000_000, 3)).astype(np.float32)
    h32 = cp.rgb_to_hsi(rgb)[:, 0].astype(np.float64)
    h64 = cp.rgb_to_hsi(rgb.astype(np.float64))[:, 0]
    d = np.abs(h32 - h64)
    d = np.minimum(d, 1 - d)
    # polynomial 1.2e-8 rad = 2e-9 turn, plus float32 rounding of the atan2 arguments
    sat = cp.rgb_to_hsi(rgb.astype(np.float64))[:, 1]
    assert d[sat > 0.05].max() < 2e-6
    assert np.median(d) < 1e-7


def test_tangent_polynomials():
    v = np.linspace(-np.pi / 3, np.pi / 3, 100_001)
    s = v * np.polynomial.polynomial.polyval(v * v, F.SIN_C.astype(np.float64))
    c = np.polynomial.polynomial.polyval(v * v, F.COS_C.astype(np.float64))
    # coefficients stored as float32: 1e-7 absolute at worst
    assert np.abs(s - np.sin(v)).max() < 2e-7
    assert np.abs(c - np.cos(v)).max() < 2e-7


def test_out_of_table_values_use_the_formula():
    v = np.array([1.5, 2.0, 10.0, -0.5], np.float32)
    exact = cp.linear_to_srgb(v.astype(np.float64))
    assert np.abs(cp.linear_to_srgb(v) - exact).max() < 1e-6
    lab32 = cp.xyz_to_lab(np.array([[3.0, 2.5, 4.0]], np.float32))
    lab64 = cp.xyz_to_lab(np.array([[3.0, 2.5, 4.0]]))
    assert np.abs(lab32 - lab64).max() < 1e-4


def test_nan_in_float32_kernels():
    x = np.array([[np.nan, 0.5, 0.5]], np.float32)
    for f in (cp.rgb_to_hsi, cp.hsi_to_rgb, cp.rgb_to_xyz, cp.xyz_to_rgb, cp.rgb_to_lab, cp.lab_to_rgb,
              cp.linear_to_srgb, cp.srgb_to_linear, cp.rgb_to_yiq):
        assert np.isnan(f(x)).any(), f.__name__


# the fused sRGB <-> XYZ kernels (POW_DECODE_XYZ, POW_ENCODE_XYZ): with the identity matrix they return
# the decoded / encoded values themselves


def _ulps(ours, exact):
    exact32 = exact.astype(np.float32)
    return np.abs(ours.astype(np.float64) - exact) / np.spacing(np.abs(exact32)).astype(np.float64)


def _fused(kernel, v):
    x = np.ascontiguousarray(np.repeat(v.astype(np.float32)[:, None], 3, axis=1))
    out = np.empty_like(x)
    kernel(x, out, np.eye(3), 0, x.shape[0])
    assert out.dtype == np.float32
    return out


def test_short_polynomials_relative_error():
    assert F.poly_rel_error(2.4, F.POW_DECODE_XYZ[0]) < 3e-9
    assert F.poly_rel_error(1 / 2.4, F.POW_ENCODE_XYZ[0]) < 3e-8  # degree 7: below float32's 6e-8


def _random_floats(hi, n=2_000_000, seed=0):
    """Random float32 bit patterns in [0, hi): every binade equally likely (small values included)."""
    top = np.float32(hi).view(np.int32)
    return np.random.default_rng(seed).integers(0, top, n, dtype=np.int32).view(np.float32)


def test_fused_decode_within_five_ulps():
    # float32 evaluation (twice the SIMD lanes of float64): measured over 2e7 random float32 in
    # [0, 1.9): max 4.44 ulps, mean 0.28, 1.6 % above one ulp (float64 evaluation was <= 1 ulp)
    v = np.concatenate([np.linspace(-0.5, 2.5, 1_000_001), _random_floats(1.9),
                        [0.04045, 1.0, 1.8999999, 1.9, 1.9999999, 2.0, 7.0, 5000.0]])
    out = _fused(F.srgb_to_xyz, v)
    exact = cp.srgb_to_linear(v.astype(np.float32).astype(np.float64))
    for k in range(3):
        u = _ulps(out[:, k], exact)
        assert u.max() <= 5.0 and u.mean() < 0.5  # this mix: max 4.38, mean 0.42
    big = v > 2.0  # beyond the five octaves: the exact formula, out-of-gamut passed through
    assert np.abs(out[big, 0] - exact[big]).max() <= np.spacing(np.float32(exact[big].max()))


def test_fused_encode_within_five_ulps():
    # float32 evaluation, degree 7: measured over 2e7 random float32 in [0, 127): max 4.76 ulps,
    # mean 0.34 (relative error below 3.5e-7)
    v = np.concatenate([np.linspace(-0.5, 2.5, 1_000_001), np.geomspace(0.0031309, 1.0, 300_001),
                        _random_floats(127.0), [200.0]])
    out = _fused(F.xyz_to_srgb, v)
    exact = cp.linear_to_srgb(v.astype(np.float32).astype(np.float64))
    for k in range(3):
        u = _ulps(out[:, k], exact)
        assert u.max() <= 5.0 and u.mean() < 0.7  # this mix: max 4.82, mean 0.58


def test_fused_kernels_nan_and_gamut():
    x = np.array([[np.nan, 0.5, 0.5], [0.5, np.inf, 0.2], [2.5, -0.2, 1.0]], np.float32)
    for f in (cp.rgb_to_xyz, cp.xyz_to_rgb, cp.hsi_to_rgb):
        r32, r64 = f(x), f(x.astype(np.float64))
        assert r32.dtype == np.float32
        assert np.isnan(r32[0]).any(), f.__name__
        assert np.allclose(r32[2], r64[2], rtol=1e-6, atol=1e-6), f.__name__


def test_fused_xyz_agrees_with_float64_beyond_the_cube():
    rng = np.random.default_rng(5)
    rgb = rng.uniform(-0.2, 2.2, (200_000, 3)).astype(np.float32)
    r64 = cp.rgb_to_xyz(rgb.astype(np.float64))
    assert np.abs(cp.rgb_to_xyz(rgb) - r64).max() < 3e-7 * np.abs(r64).max()
    xyz = r64.astype(np.float32)
    s64 = cp.xyz_to_rgb(xyz.astype(np.float64))
    assert np.abs(cp.xyz_to_rgb(xyz) - s64).max() < 1e-5 * max(1.0, np.abs(s64).max())


def test_fused_srgb_to_lab_in_float32():
    # decode and cube root in float32 (POW_DECODE_XYZ, POW_CBRT_LAB): measured over 4e6 random pixels
    # dE76 to the float64 kernel max 1.2e-4, mean 1.9e-5 (float64 polynomials: 6.3e-5, 1.2e-5)
    rng = np.random.default_rng(3)
    rgb = np.concatenate([rng.random((1_000_000, 3)), rng.uniform(-0.1, 1.95, (20_000, 3)),
                          [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.04045, 0.5, 1.9]]]).astype(np.float32)
    l32 = cp.rgb_to_lab(rgb)
    assert l32.dtype == np.float32
    de = np.sqrt(((l32.astype(np.float64) - cp.rgb_to_lab(rgb.astype(np.float64))) ** 2).sum(-1))
    assert de.max() < 3e-4 and de.mean() < 4e-5
    assert F.poly_rel_error(1 / 3, F.POW_CBRT_LAB[0]) < 3e-8
