"""The measured ink-overlap model (halftone.press.overlap) against screened pixels, analytic copulas and the
kernels that use it."""

import colour
import numpy as np
import pytest

from halftone import screen_cmyk
from halftone.press.overlap import (
    DEMICHEL,
    InkOverlap,
    fm_overlap,
    measure_overlap,
    moebius,
    overlap_model,
    screen_overlap,
)
from halftone.press.separation import lut_cache_path, model_lab, separate_model, target_lab
from halftone.press.tone import linearize, tone_curves
from colorproc.cie import xyz_d65_to_lab_d50
from halftone.press.printer import PRIMARIES_XYZ, contone_xyz, simulate_print

DPI, LPI = 600, 100
FAR = (3001, 5003)  # a patch far from the one the overlap is measured on (global origin)


def _lab(xyz):
    return xyz_d65_to_lab_d50(np.asarray(xyz, np.float64))


def _screened_lab(v, dpi=DPI, lpi=LPI, angles=(15.0, 75.0, 0.0, 45.0), size=384, origin=FAR):
    """Lab of a flat, tone-linearised, screened and simulated patch (one output pixel)."""
    curves = tone_curves(dpi, lpi, angles)
    patch = np.full((size, size, 4), v, np.float32)
    plates = screen_cmyk(linearize(patch, curves).astype(np.float32), dpi, lpi, angles, origin=origin, ink=True)
    return _lab(simulate_print(plates, dpi, view_ppi=dpi / size).xyz[0, 0])


def _de(a, b):
    return float(colour.delta_E(a, b, method="CIE 2000"))


def test_departure_is_the_screened_pixels_departure_at_the_nodes():
    # the table at node coverages k/16 equals what the linearised screens print on the measured patch:
    # joint coverage minus the product of the plates' printed coverages, for every set of inks
    ov = screen_overlap(DPI, LPI)
    curves = tone_curves(DPI, LPI)
    rng = np.random.default_rng(0)
    n = 384 * 384
    for _ in range(12):
        v = rng.integers(0, 17, 4) / 16
        # the Y plate's 37 levels put plateau centres on nodes k = 2 mod 4: ties, skipped
        v[2] = rng.choice([k for k in range(17) if k % 4 != 2]) / 16
        plates = screen_cmyk(linearize(np.full((384, 384, 4), v, np.float32), curves).astype(np.float32),
                             DPI, LPI, ink=True)
        printed = plates.reshape(-1, 4).mean(axis=0)
        joint = ov.joint(v)
        for T in range(1, 16):
            inks = [j for j in range(4) if (T >> (3 - j)) & 1]
            on = np.logical_and.reduce([plates[..., j] for j in inks])
            want = on.mean() - np.prod(printed[inks])
            assert joint[T] - np.prod(v[inks]) == pytest.approx(want, abs=2.0 / n)  # a tie or two at a node


def test_independent_plates_give_no_departure():
    rng = np.random.default_rng(3)
    ov = measure_overlap([rng.random((256, 256)) for _ in range(4)])
    # sampling noise of a fraction over 65,536 pixels: sd <= 0.002
    assert np.abs(ov.table).max() < 0.01
    assert ov.describe()["max_departure"] < 0.01


def test_identical_plates_give_the_comonotone_copula():
    # dot-on-dot: one threshold array for all four plates; the joint coverage is min(v), the
    # departure min(a, b) - a b for two inks (exact at the nodes: 4096 distinct thresholds, 16 | 4096)
    t = np.random.default_rng(5).permutation(4096).reshape(64, 64)
    ov = measure_overlap([t] * 4)
    g = np.linspace(0, 1, 17)
    a, b = np.meshgrid(g, g, indexing="ij")
    np.testing.assert_allclose(ov.table[:, :, -1, -1], np.minimum(a, b) - a * b, atol=1e-12)
    v = np.array([0.3, 0.55, 0.8, 0.1])
    np.testing.assert_allclose(ov.joint(v)[15], 0.1, atol=1e-12)  # four inks: the smallest coverage
    fr = ov.fractions(v)
    assert fr.sum() == pytest.approx(1.0, abs=1e-12)
    assert fr[0] == pytest.approx(1 - 0.8, abs=1e-12)  # paper: 1 - the largest coverage
    assert fr[0b0010] == pytest.approx(0.8 - 0.55, abs=1e-12)  # Y alone: beyond M, the next largest


def test_demichel_table_is_the_products():
    v = np.random.default_rng(1).random((50, 4))
    fr = DEMICHEL.fractions(v)
    for S in (0, 5, 10, 15):
        want = np.prod([v[:, j] if (S >> (3 - j)) & 1 else 1 - v[:, j] for j in range(4)], axis=0)
        np.testing.assert_allclose(fr[:, S], want, atol=1e-12)


def test_fractions_are_areas():
    ov = screen_overlap(DPI, LPI)
    v = np.random.default_rng(2).random((200, 4))
    fr = ov.fractions(v)
    np.testing.assert_allclose(fr.sum(-1), 1.0, atol=1e-12)
    assert fr.min() > -2e-3  # the ideal marginals against the Y plate's staircase: a hair below 0 at most


def test_kernels_agree_with_the_numpy_model():
    ov = screen_overlap(DPI, LPI)
    v = np.random.default_rng(4).random((300, 4))
    root = PRIMARIES_XYZ ** (1 / 1.7)
    ref = (ov.fractions(v) @ root) ** 1.7
    np.testing.assert_allclose(contone_xyz(v, overlap=ov), ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(model_lab(v, overlap=ov), _lab(ref), atol=1e-9)
    # the Moebius form of the roots gives the same sum from the joint coverages
    np.testing.assert_allclose((ov.joint(v) @ moebius(root)) ** 1.7, ref, rtol=1e-12)


def test_solver_jacobian_with_overlap_matches_finite_differences():
    from halftone.press.separation import _model

    ov = screen_overlap(DPI, LPI)
    rng = np.random.default_rng(6)
    x = rng.uniform(0.05, 0.95, (40, 4))
    _, J = _model(x, 1.7, jac=True, overlap=ov)
    h = 1e-7
    for j in range(4):
        d = np.zeros(4)
        d[j] = h
        num = (_model(x + d, 1.7, False, ov)[0] - _model(x - d, 1.7, False, ov)[0]) / (2 * h)
        # multilinear cells: the derivative jumps at nodes, so points within h of one may differ
        ok = np.abs((x[:, j] * 16) - np.rint(x[:, j] * 16)) > 1e-5
        np.testing.assert_allclose(J[ok, :, j], num[ok], atol=2e-5, rtol=1e-5)


def test_four_ink_patches_match_the_overlap_model_not_demichel():
    # Demichel's known failure on the C 15 / M 75 / Y 0 / K 45 rosette at 600 dpi, 100 lpi: measured
    # over these 12 random patches max 1.58 (mean 0.6) dE2000; the measured overlap: max 0.76, the
    # rest the Y plate's 37-level quantisation
    ov = screen_overlap(DPI, LPI)
    rng = np.random.default_rng(7)
    dem, mod = [], []
    for _ in range(12):
        v = rng.random(4)
        lab = _screened_lab(v)
        dem.append(_de(lab, _lab(contone_xyz(v))))
        mod.append(_de(lab, _lab(contone_xyz(v, overlap=ov))))
    assert max(mod) < 1.0 and np.mean(mod) < 0.35
    assert max(dem) > 1.2 and np.mean(mod) < 0.5 * np.mean(dem)


def test_dot_on_dot_screens():
    # all four plates at 45 degrees: C and M at 50 % overlap on half the area; Demichel is 6-8 dE off
    angles = (45.0,) * 4
    ov = screen_overlap(DPI, LPI, angles)
    for v in ([0.5, 0.5, 0.0, 0.0], [0.3, 0.6, 0.2, 0.1], [0.7, 0.4, 0.5, 0.0]):
        lab = _screened_lab(np.array(v), angles=angles)
        assert _de(lab, _lab(contone_xyz(v))) > 5.0
        assert _de(lab, _lab(contone_xyz(v, overlap=ov))) < 0.5


def test_fm_plates_overlap():
    from halftone.fm import screen_cmyk_fm

    ov = fm_overlap()
    rng = np.random.default_rng(7)
    dem, mod = [], []
    for _ in range(12):
        v = rng.random(4)
        plates = screen_cmyk_fm(np.full((256, 256, 4), v, np.float32), origin=(77, 1031), ink=True)
        lab = _lab(simulate_print(plates, DPI, view_ppi=DPI / 256).xyz[0, 0])
        dem.append(_de(lab, _lab(contone_xyz(v))))
        mod.append(_de(lab, _lab(contone_xyz(v, overlap=ov))))
    assert max(mod) < 0.6 and np.mean(mod) < 0.6 * np.mean(dem)


def test_separation_inverts_the_overlap_model():
    ov = screen_overlap(DPI, LPI)
    lut = separate_model(np.zeros((1, 1, 3), np.float32), overlap=ov)[1]
    assert lut["ink_overlap"]["grid"] == 17 and lut["ink_overlap"]["angles"] == [15.0, 75.0, 0.0, 45.0]
    # printable colours (the model's own prints at moderate coverages) come back within 2 dE on average
    rng = np.random.default_rng(8)
    cmyk = rng.uniform(0.0, 0.6, (400, 4))
    cmyk[:, 3] *= 0.3
    xyz = contone_xyz(cmyk, overlap=ov)
    from colorproc.cie import LINEAR_RGB_FROM_XYZ
    from colorproc.transfer import linear_to_srgb

    from halftone.press.separation import media_relative_xyz

    lin = media_relative_xyz(xyz) @ LINEAR_RGB_FROM_XYZ.T
    inside = np.all((lin > 0.002) & (lin < 0.998), axis=1)
    srgb = np.asarray(linear_to_srgb(lin[inside]), np.float32)
    sep, _ = separate_model(srgb[None], overlap=ov)
    got = model_lab(sep[0].astype(np.float64), overlap=ov)
    de = colour.delta_E(got, target_lab(srgb, "relative"), method="CIE 2000")
    assert inside.sum() > 100 and de.mean() < 2.0


def test_cache_keys_and_choices():
    ov = screen_overlap(DPI, LPI)
    assert screen_overlap(DPI, LPI) is ov  # memoised
    args = (0.8, 3.0, 1.7, "relative", 17)
    assert lut_cache_path(*args, overlap=ov) != lut_cache_path(*args)
    assert lut_cache_path(*args, overlap=DEMICHEL) == lut_cache_path(*args)
    assert overlap_model("screen", "am", DPI, LPI) is ov
    assert overlap_model("demichel", "am", DPI, LPI) is DEMICHEL
    assert overlap_model("screen", "fm") is fm_overlap()
    assert overlap_model("screen", "floyd-steinberg") is DEMICHEL
    assert DEMICHEL.describe()["model"].startswith("Demichel")


def test_bad_input():
    rng = np.random.default_rng(0)
    t = rng.random((8, 8))
    with pytest.raises(ValueError, match="4 threshold arrays"):
        measure_overlap([t] * 3)
    with pytest.raises(ValueError, match="one shape"):
        measure_overlap([t, t, t, t[:4]])
    with pytest.raises(ValueError, match="non-empty"):
        measure_overlap([np.empty((0, 0))] * 4)
    bad = t.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        measure_overlap([t, t, bad, t])
    with pytest.raises(ValueError, match="grid"):
        measure_overlap([t] * 4, grid=1)
    with pytest.raises(ValueError, match="overlap: expected one of screen, demichel"):
        overlap_model("random", "am")
    with pytest.raises(ValueError, match="angles"):
        screen_overlap(DPI, LPI, (15.0, 75.0))
    with pytest.raises(ValueError, match="coverages"):
        DEMICHEL.joint([0.2, 0.3, 1.5, 0.0])
    with pytest.raises(TypeError, match="InkOverlap"):
        contone_xyz([0.1, 0.2, 0.3, 0.4], overlap="screen")
    with pytest.raises(TypeError, match="InkOverlap"):
        separate_model(np.zeros((1, 1, 3), np.float32), overlap=np.zeros((17,) * 4))
    assert isinstance(screen_overlap(DPI, LPI), InkOverlap)
