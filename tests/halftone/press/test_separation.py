"""Printer-model separation (halftone.press.separation): model, solver, lookup table, gamut, ink limit, GCR."""

import colour
import numpy as np
import pytest

from colorproc.cie import LINEAR_RGB_FROM_XYZ, XYZ_FROM_LINEAR_RGB
from colorproc.transfer import linear_to_srgb
from halftone.press.separation import (
    GAMUT_TOLERANCE,
    INTENTS,
    apply_lut,
    model_lab,
    separate_model,
    separation_lut,
    solve_separation,
    target_lab,
)
from colorproc.cie import D50_XY, lab_d50_to_xyz_d65, xyz_d65_to_lab_d50
from halftone.press.printer import PRIMARIES_XYZ, STANDARD_PRIMARIES_LAB, contone_prediction


def _de00(a, b):
    return np.asarray(colour.delta_E(np.asarray(a, float), np.asarray(b, float), method="CIE 2000"))


def test_model_lab_is_contone_prediction():
    rng = np.random.default_rng(0)
    x = rng.random((500, 4))
    ref = xyz_d65_to_lab_d50(contone_prediction(x).xyz.astype(np.float64))
    np.testing.assert_allclose(model_lab(x), ref, atol=2e-4)  # contone_prediction's xyz is float32
    for n in (1.0, 2.3):
        ref = xyz_d65_to_lab_d50(contone_prediction(x, yn_n=n).xyz.astype(np.float64))
        np.testing.assert_allclose(model_lab(x, n), ref, atol=2e-4)


def test_model_jacobian_matches_finite_differences():
    from halftone.press.separation import _model

    rng = np.random.default_rng(1)
    x = rng.uniform(0.05, 0.95, (200, 4))
    _, J = _model(x, 1.7)
    h = 1e-6
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        num = (_model(x + e, 1.7, jac=False)[0] - _model(x - e, 1.7, jac=False)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, :, j], num, atol=1e-5 * np.abs(J).max())


@pytest.mark.parametrize("inks", list(STANDARD_PRIMARIES_LAB))
def test_model_solids_are_the_standard(inks):
    x = np.zeros(4)
    for ch in inks:
        x["CMYK".index(ch)] = 1.0
    np.testing.assert_allclose(model_lab(x), STANDARD_PRIMARIES_LAB[inks], atol=1e-9)


def test_target_lab_intents_against_colour_science():
    rgb = np.array([[1.0, 1.0, 1.0], [0.2, 0.5, 0.8], [0.9, 0.1, 0.3], [0.0, 0.0, 0.0]])
    # absolute: sRGB -> XYZ (D65) -> Bradford to D50 -> Lab (D50), all by colour-science
    xyz = colour.sRGB_to_XYZ(rgb)
    xyz50 = colour.adaptation.chromatic_adaptation_VonKries(
        xyz, colour.xy_to_XYZ((0.3127, 0.3290)), colour.xy_to_XYZ(D50_XY), transform="Bradford")
    ref = colour.XYZ_to_Lab(xyz50, illuminant=np.array(D50_XY))
    np.testing.assert_allclose(target_lab(rgb, "absolute"), ref, atol=0.02)  # sRGB matrices differ ~3e-4
    # relative: display white is the paper, exactly
    np.testing.assert_allclose(target_lab([1.0, 1.0, 1.0], "relative"), STANDARD_PRIMARIES_LAB[""], atol=1e-9)
    assert target_lab([0.0, 0.0, 0.0], "relative")[0] == pytest.approx(0.0, abs=1e-9)


def test_paper_white_separates_to_no_ink():
    for gcr in (0.0, 0.8, 1.0):
        cmyk, _ = separate_model(np.ones((2, 2, 3), np.float32), gcr=gcr, intent="relative", grid=9)
        np.testing.assert_allclose(cmyk, 0.0, atol=1e-6)
        dense, res = solve_separation(np.ones(3), gcr, 3.0)
        assert res < 1e-6 and np.all(dense == 0.0)
    # absolute: white (L* 100) is not printable: the nearest printable colour is the paper with a
    # trace of yellow against its blue cast (measured Y 0.022), closer to white than bare paper
    cmyk, res = solve_separation(np.ones(3), 0.8, 3.0, intent="absolute")
    white = target_lab(np.ones(3), "absolute")
    assert res > GAMUT_TOLERANCE
    assert res <= np.linalg.norm(np.subtract(STANDARD_PRIMARIES_LAB[""], white))
    assert cmyk[[0, 1, 3]].max() < 1e-6 and 0.0 < cmyk[2] < 0.05


def _srgb_of_primary(inks, intent):
    xyz = lab_d50_to_xyz_d65(STANDARD_PRIMARIES_LAB[inks])
    if intent == "relative":
        xyz = xyz * ((np.ones(3) @ XYZ_FROM_LINEAR_RGB.T) / PRIMARIES_XYZ[0])
    lin = xyz @ LINEAR_RGB_FROM_XYZ.T
    return None if lin.min() < 0 or lin.max() > 1 else np.asarray(linear_to_srgb(lin), float)


# C, Y and C+Y lie outside sRGB (their linear RGB has a negative component), so only these round-trip
@pytest.mark.parametrize("inks", ["M", "K", "MY", "CM"])
@pytest.mark.parametrize("intent", INTENTS)
def test_solid_primaries_separate_to_their_solids(inks, intent):
    rgb = _srgb_of_primary(inks, intent)
    assert rgb is not None
    want = np.array([float(ch in inks) for ch in "CMYK"])
    gcr = 1.0 if inks == "K" else 0.0
    cmyk, res = solve_separation(rgb, gcr, 3.0, intent=intent)
    assert res < GAMUT_TOLERANCE
    np.testing.assert_allclose(cmyk, want, atol=2e-3)
    assert _de00(model_lab(cmyk), STANDARD_PRIMARIES_LAB[inks]) < 0.1


def test_out_of_srgb_primaries_are_recorded():
    assert all(_srgb_of_primary(p, "relative") is None for p in ("C", "Y", "CY"))


def _in_gamut_sample(gcr, intent, n=4000, seed=5):
    rng = np.random.default_rng(seed)
    rgb = rng.random((n, 3))
    dense, res = solve_separation(rgb, gcr, 3.0, intent=intent)
    ok = res < GAMUT_TOLERANCE
    return rgb[ok], dense[ok], ok.mean()


@pytest.mark.parametrize("gcr,intent", [(0.8, "relative"), (0.0, "relative"), (0.8, "absolute")])
def test_lut_separation_then_model_reproduces_in_gamut_colours(gcr, intent):
    # in gamut = the dense solve reaches the colour within GAMUT_TOLERANCE (Delta E*ab) inside the ink
    # limit; measured with 17^3 nodes (relative, gcr 0.8): mean 0.19, p95 0.66, max 3.1 (near the gamut
    # surface, where a cell mixes printable and clipped nodes)
    rgb, dense, frac = _in_gamut_sample(gcr, intent)
    assert len(rgb) > 1000 and 0.2 < frac < 0.5
    target = target_lab(rgb, intent)
    assert _de00(model_lab(dense), target).max() < 0.15  # the dense solve itself
    cmyk, _ = separate_model(rgb.astype(np.float32), gcr=gcr, intent=intent)
    de = _de00(model_lab(cmyk.astype(np.float64)), target)
    assert de.mean() < 0.5 and np.percentile(de, 95) < 1.5 and de.max() < 6.0
    assert de.mean() < 2.0  # the requirement


def test_finer_lut_is_more_accurate():
    rgb, _, _ = _in_gamut_sample(0.8, "relative", n=1500, seed=6)
    target = target_lab(rgb, "relative")
    errs = []
    for grid in (9, 17):
        cmyk, rep = separate_model(rgb.astype(np.float32), grid=grid)
        assert rep["grid"] == grid
        errs.append(_de00(model_lab(cmyk.astype(np.float64)), target).mean())
    assert errs[1] < 0.6 * errs[0]


def test_lut_nodes_and_linear_tables_are_exact():
    lut = separation_lut(0.8, 3.0)
    g = lut.grid
    idx = np.array([[0, 0, 0], [g - 1, g - 1, g - 1], [3, 7, 11], [16 % g, 2, 9]])
    got = apply_lut((idx / (g - 1)).astype(np.float32), lut)
    np.testing.assert_allclose(got, lut.table[idx[:, 0], idx[:, 1], idx[:, 2]], atol=1e-6)
    # tetrahedral interpolation reproduces any affine table exactly (an independent reference)
    from dataclasses import replace

    ax = np.linspace(0, 1, g)
    r, gg, b = np.meshgrid(ax, ax, ax, indexing="ij")
    aff = np.stack([0.2 * r + 0.1 * gg, 0.3 * b, 0.1 + 0.2 * r - 0.1 * b + 0.1, 0.25 * gg], -1)
    fake = replace(lut, table=np.ascontiguousarray(aff.astype(np.float32)))
    x = np.random.default_rng(2).random((1000, 3)).astype(np.float32)
    want = np.stack([0.2 * x[:, 0] + 0.1 * x[:, 1], 0.3 * x[:, 2], 0.2 + 0.2 * x[:, 0] - 0.1 * x[:, 2],
                     0.25 * x[:, 1]], -1)
    np.testing.assert_allclose(apply_lut(x, fake), want, atol=2e-6)


@pytest.mark.parametrize("limit,gcr", [(2.0, 0.0), (2.0, 1.0), (2.6, 0.5), (3.0, 0.0)])
def test_ink_limit_holds_on_every_pixel(limit, gcr):
    rng = np.random.default_rng(7)
    img = (rng.random((64, 64, 3)) ** 3).astype(np.float32)  # mostly dark: rich blacks
    img[:8] = 0.0
    cmyk, rep = separate_model(img, gcr=gcr, ink_limit=limit, grid=9)  # any table: convex combinations
    total = cmyk.astype(np.float64).sum(-1)
    assert total.max() <= limit
    assert cmyk.min() >= 0.0 and cmyk.max() <= 1.0
    assert rep["max_total"] <= limit
    if limit < 3.0:  # (without black, C + M + Y cannot exceed 300 %)
        assert rep["pixels_at_limit"] > 0
    dense, _ = solve_separation(img[::4, ::4].reshape(-1, 3), gcr, limit)
    assert dense.sum(-1).max() <= limit + 1e-12


def test_gcr_zero_prints_no_black():
    rng = np.random.default_rng(8)
    img = rng.random((48, 48, 3)).astype(np.float32)
    img[0] = 0.0
    cmyk, _ = separate_model(img, gcr=0.0)
    assert np.all(cmyk[..., 3] == 0.0)
    dense, _ = solve_separation(img[::3, ::3].reshape(-1, 3), 0.0, 3.0)
    assert np.all(dense[:, 3] == 0.0)


def test_more_gcr_more_black():
    rng = np.random.default_rng(9)
    rgb = rng.random((600, 3))
    ks = [solve_separation(rgb, g, 3.0)[0][:, 3].mean() for g in (0.0, 0.5, 1.0)]
    assert ks[0] == 0.0 and ks[0] < ks[1] < ks[2]


def test_gcr_one_greys_are_k_only():
    # relative intent: display greys are paper-relative greys; measured: C, M, Y at most 0.042 (dark
    # greys near L* 30, where K tints are a little warmer than the paper-relative grey; 0.18 at sRGB
    # 0.2, next to the printable black), and printing the K alone is within 0.55 dE2000 of the
    # target; greys below the printable black (L* 16, the K solid) are clipped to it
    v = np.linspace(0.3, 1.0, 15)
    rgb = np.repeat(v[:, None], 3, 1)
    cmyk, res = solve_separation(rgb, 1.0, 3.0)
    assert np.all(res < GAMUT_TOLERANCE)
    assert cmyk[:, :3].max() < 0.06
    k_only = cmyk.copy()
    k_only[:, :3] = 0.0
    assert _de00(model_lab(k_only), target_lab(rgb)).max() < 0.7
    # the table keeps the grey axis (tetrahedral interpolation from grey nodes only)
    lut_cmyk, _ = separate_model(rgb.astype(np.float32), gcr=1.0)
    assert lut_cmyk[:, :3].max() < 0.06


def test_gcr_one_near_neutrals_use_at_most_two_chromatic_inks():
    # near-neutral printable colours: one chromatic ink is replaced by black entirely, to the K search's
    # resolution (1/512; measured min(C, M, Y) <= 0.004). Dark saturated colours at the gamut surface
    # need all three inks even at gcr=1 (K would dull them), and pale tints next to the paper are often
    # outside the gamut (any ink darkens them), hence the range.
    rng = np.random.default_rng(10)
    base = rng.uniform(0.3, 0.8, (300, 1))
    rgb = np.clip(base + rng.uniform(-0.06, 0.06, (300, 3)), 0, 1)
    cmyk, res = solve_separation(rgb, 1.0, 3.0)
    ok = res < GAMUT_TOLERANCE
    assert ok.mean() > 0.9
    assert np.all(cmyk[ok, :3].min(axis=1) < 0.01)


def test_out_of_gamut_colours_are_clipped_to_the_nearest_printable():
    # saturated sRGB blue and green are outside coated offset: the clip is no farther than any solid or
    # overprint of the gamut, and the result prints within the limit
    rgb = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    cmyk, res = solve_separation(rgb, 0.8, 3.0)
    assert np.all(res > 1.0)
    corners = np.array([[c, m, y, k] for c in (0, 1) for m in (0, 1) for y in (0, 1) for k in (0, 1)
                        if c + m + y + k <= 3], float)
    T = target_lab(rgb)
    for i in range(3):
        d_corner = np.linalg.norm(model_lab(corners) - T[i], axis=1).min()
        assert res[i] <= d_corner + 1e-9
        assert np.linalg.norm(model_lab(cmyk[i]) - T[i]) == pytest.approx(res[i], abs=1e-9)
    # black: the darkest printable colour (the K solid: every overprint with K prints as K)
    assert model_lab(cmyk[2])[0] == pytest.approx(STANDARD_PRIMARIES_LAB["K"][0], abs=0.05)


def test_report_counts():
    img = np.zeros((10, 10, 3), np.float32)
    img[:5] = [0.0, 0.0, 1.0]  # out of gamut
    img[5:] = 0.6
    _, rep = separate_model(img)
    assert rep["pixels"] == 100 and rep["pixels_out_of_gamut"] == 50
    assert rep["intent"] == "relative" and rep["lut_build_s"] >= 0 and rep["nodes_out_of_gamut"] > 0


@pytest.mark.parametrize("kw,match", [
    ({"gcr": 1.5}, "gcr"), ({"gcr": float("nan")}, "gcr"), ({"ink_limit": 0.0}, "ink_limit"),
    ({"ink_limit": 5.0}, "ink_limit"), ({"intent": "perceptual"}, "intent"), ({"yn_n": 0.5}, "yn_n"),
    ({"grid": 1}, "grid"), ({"grid": 17.5}, "grid"),
])
def test_bad_parameters(kw, match):
    with pytest.raises(ValueError, match=match):
        separate_model(np.zeros((2, 2, 3), np.float32), **kw)


def test_bad_images():
    with pytest.raises(ValueError, match="3 channels"):
        separate_model(np.zeros((2, 2, 4), np.float32))
    bad = np.zeros((2, 2, 3), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        separate_model(bad)
    with pytest.raises(ValueError, match="finite"):
        solve_separation(np.full(3, 1.5))
    with pytest.raises(ValueError, match="coverages"):
        model_lab([0.0, 0.0, 1.2, 0.0])


def test_lut_disk_cache_round_trip(tmp_path, monkeypatch):
    from halftone.press import separation as S

    monkeypatch.setenv("PRINTKIT_CACHE_DIR", str(tmp_path))
    S._cached_lut.cache_clear()
    try:
        a = separation_lut(0.8, 3.0, grid=5)
        path = S.lut_cache_path(0.8, 3.0, 1.7, "relative", 5)
        assert a.source == "solved" and path.is_file() and path.parent == tmp_path
        S._cached_lut.cache_clear()
        b = separation_lut(0.8, 3.0, grid=5)
        assert b.source == "disk cache" and b.describe()["lut_source"] == "disk cache"
        np.testing.assert_array_equal(a.table, b.table)
        np.testing.assert_array_equal(a.residual, b.residual)
        path.write_bytes(b"PK\x03\x04 not a table")  # corrupt: solved again and rewritten
        S._cached_lut.cache_clear()
        c = separation_lut(0.8, 3.0, grid=5)
        assert c.source == "solved"
        np.testing.assert_array_equal(c.table, a.table)
        # a table over the limit is refused too
        bad = np.ones((5, 5, 5, 4), np.float32)
        np.savez(path, table=bad, residual=np.zeros((5, 5, 5)))
        assert S._load_lut(path, 5, 3.0) is None
        # any other parameter is another file; no disk use with cache=False
        assert S.lut_cache_path(0.8, 2.9, 1.7, "relative", 5) != path
        assert S.lut_cache_path(0.8, 3.0, 1.7, "absolute", 5) != path
        S._cached_lut.cache_clear()
        path.unlink()
        d = separation_lut(0.8, 3.0, grid=5, cache=False)
        assert d.source == "solved" and not path.exists()
    finally:
        S._cached_lut.cache_clear()


def test_linearize_equals_each_curve_bit_for_bit():
    from halftone.press.tone import linearize, tone_curves

    curves = tone_curves(600, 100)
    rng = np.random.default_rng(3)
    cmyk = rng.uniform(0, 1, (257, 33, 4)).astype(np.float32)
    cmyk[0, :5] = [[0, 0, 0, 0], [1, 1, 1, 1], [0.5, 0.25, 0.75, 1e-6], [1 - 1e-7, 0, 0, 0], [0, 0, 0, 0]]
    for dtype in (np.float32, np.float64):
        arr = cmyk.astype(dtype)
        got = linearize(arr, curves)
        assert got.dtype == dtype
        for i in range(4):
            np.testing.assert_array_equal(got[..., i], curves[i].correct(arr[..., i]))


@pytest.mark.parametrize("angle", [0.0, 15.0, 45.0])
def test_pixel_thresholds_are_the_smallest_inking_coverages(angle):
    # Each pixel inks at its threshold and not at the float32 just below it (screened directly).
    from halftone.screens import am_screen
    from halftone.press.tone import pixel_thresholds

    t = pixel_thresholds(1200, 150, angle, "round", size=96)
    assert t.dtype == np.float32 and t.shape == (96, 96)
    assert not am_screen(t, 1200, 150, angle).any()  # True = paper: every pixel inked
    below = np.nextafter(t, np.float32(-np.inf))
    assert am_screen(below, 1200, 150, angle).all()
