"""Colour difference (colorproc.difference): CIEDE2000 against the published test data and
colour-science; S-CIELAB against its published filters and the eye's known behaviour."""

import numpy as np
import pytest

import colorproc as cp
from colorproc import delta_e_2000, scielab

#: Sharma, Wu and Dalal (2005), "The CIEDE2000 color-difference formula: implementation notes,
#: supplementary test data, and mathematical observations", Table 1: the 34 pairs (L1, a1, b1, L2,
#: a2, b2) and their CIEDE2000, given to 4 decimals. The pairs probe the hue-angle wrap-around, the
#: mean-hue rule at 180 degrees apart, achromatic colours and the rotation term.
SHARMA_2005 = np.array([
    (50.0000, 2.6772, -79.7751, 50.0000, 0.0000, -82.7485, 2.0425),
    (50.0000, 3.1571, -77.2803, 50.0000, 0.0000, -82.7485, 2.8615),
    (50.0000, 2.8361, -74.0200, 50.0000, 0.0000, -82.7485, 3.4412),
    (50.0000, -1.3802, -84.2814, 50.0000, 0.0000, -82.7485, 1.0000),
    (50.0000, -1.1848, -84.8006, 50.0000, 0.0000, -82.7485, 1.0000),
    (50.0000, -0.9009, -85.5211, 50.0000, 0.0000, -82.7485, 1.0000),
    (50.0000, 0.0000, 0.0000, 50.0000, -1.0000, 2.0000, 2.3669),
    (50.0000, -1.0000, 2.0000, 50.0000, 0.0000, 0.0000, 2.3669),
    (50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0009, 7.1792),
    (50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0010, 7.1792),
    (50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0011, 7.2195),
    (50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0012, 7.2195),
    (50.0000, -0.0010, 2.4900, 50.0000, 0.0009, -2.4900, 4.8045),
    (50.0000, -0.0010, 2.4900, 50.0000, 0.0010, -2.4900, 4.8045),
    (50.0000, -0.0010, 2.4900, 50.0000, 0.0011, -2.4900, 4.7461),
    (50.0000, 2.5000, 0.0000, 50.0000, 0.0000, -2.5000, 4.3065),
    (50.0000, 2.5000, 0.0000, 73.0000, 25.0000, -18.0000, 27.1492),
    (50.0000, 2.5000, 0.0000, 61.0000, -5.0000, 29.0000, 22.8977),
    (50.0000, 2.5000, 0.0000, 56.0000, -27.0000, -3.0000, 31.9030),
    (50.0000, 2.5000, 0.0000, 58.0000, 24.0000, 15.0000, 19.4535),
    (50.0000, 2.5000, 0.0000, 50.0000, 3.1736, 0.5854, 1.0000),
    (50.0000, 2.5000, 0.0000, 50.0000, 3.2972, 0.0000, 1.0000),
    (50.0000, 2.5000, 0.0000, 50.0000, 1.8634, 0.5757, 1.0000),
    (50.0000, 2.5000, 0.0000, 50.0000, 3.2592, 0.3350, 1.0000),
    (60.2574, -34.0099, 36.2677, 60.4626, -34.1751, 39.4387, 1.2644),
    (63.0109, -31.0961, -5.8663, 62.8187, -29.7946, -4.0864, 1.2630),
    (61.2901, 3.7196, -5.3901, 61.4292, 2.2480, -4.9620, 1.8731),
    (35.0831, -44.1164, 3.7933, 35.0232, -40.0716, 1.5901, 1.8645),
    (22.7233, 20.0904, -46.6940, 23.0331, 14.9730, -42.5619, 2.0373),
    (36.4612, 47.8580, 18.3852, 36.2715, 50.5065, 21.2231, 1.4146),
    (90.8027, -2.0831, 1.4410, 91.1528, -1.6435, 0.0447, 1.4441),
    (90.9257, -0.5406, -0.9208, 88.6381, -0.8985, -0.7239, 1.5381),
    (6.7747, -0.2908, -2.4247, 5.8714, -0.0985, -2.2286, 0.6377),
    (2.0776, 0.0795, -1.1350, 0.9033, -0.0636, -0.5514, 0.9082),
])


def test_sharma_2005_table():
    lab1, lab2, expected = SHARMA_2005[:, :3], SHARMA_2005[:, 3:6], SHARMA_2005[:, 6]
    np.testing.assert_allclose(delta_e_2000(lab1, lab2), expected, atol=5e-5, rtol=0)
    # symmetric in its arguments
    np.testing.assert_allclose(delta_e_2000(lab2, lab1), expected, atol=5e-5, rtol=0)


def test_broadcasting_shape_and_identity():
    lab = np.array([[50.0, 10.0, -20.0], [80.0, 0.0, 0.0]])
    assert delta_e_2000(lab, lab).shape == (2,)
    assert np.all(delta_e_2000(lab, lab) == 0.0)
    out = delta_e_2000(np.zeros((3, 4, 3)), [50.0, 0.0, 0.0])
    assert out.shape == (3, 4)
    np.testing.assert_allclose(out, delta_e_2000([0.0, 0.0, 0.0], [50.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        delta_e_2000(np.zeros((2, 4)), np.zeros((2, 4)))


def test_delta_e_2000_matches_colour_science():
    import colour

    rng = np.random.default_rng(0)
    a = np.c_[rng.uniform(0, 100, 20000), rng.uniform(-128, 128, (20000, 2))]
    b = a + rng.normal(scale=rng.choice([0.5, 5.0, 40.0], (20000, 1)), size=(20000, 3))
    b[:, 0] = np.clip(b[:, 0], 0, 100)
    # greys and hue-angle edge cases (Sharma et al. 2005 discuss them)
    a[:100, 1:] = 0.0
    b[100:200, 1:] = [[-1e-3, 0.0]]
    ref = colour.delta_E(a, b, method="CIE 2000")
    np.testing.assert_allclose(delta_e_2000(a, b), ref, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------------------------------
# S-CIELAB


def test_scielab_constants_are_the_published_ones():
    from colorproc.difference import SCIELAB_FILTERS, SCIELAB_OPPONENT

    # Zhang and Wandell (1997), the opponent transform and the filters' (weight, spread in degrees)
    np.testing.assert_array_equal(SCIELAB_OPPONENT, [[0.279, 0.72, -0.107], [-0.449, 0.29, -0.077],
                                                     [0.086, -0.59, 0.501]])
    assert SCIELAB_FILTERS == {
        "luminance": ((1.00327, 0.05), (0.114416, 0.225), (-0.117686, 7.0)),
        "red-green": ((0.616725, 0.0685), (0.383275, 0.826)),
        "blue-yellow": ((0.567885, 0.092), (0.432115, 0.6451)),
    }
    for parts in SCIELAB_FILTERS.values():  # each channel passes a flat field unchanged
        assert sum(w for w, _ in parts) == pytest.approx(1.0, abs=1e-12)


def test_scielab_gaussian_spreads_are_the_published_ones():
    # an impulse filtered at 100 samples per degree: the red-green channel alone is the weighted sum
    # of two Gaussians exp(-r**2 / s**2) with s = spread * 100 samples
    from colorproc.difference import SCIELAB_OPPONENT, scielab_filter

    n = 512
    opp = np.zeros((n, n, 3))
    opp[0, 0, 1] = 1.0  # a red-green impulse at the corner of a periodic image
    xyz = opp @ np.linalg.inv(SCIELAB_OPPONENT).T
    out = scielab_filter(xyz, 100.0, boundary="wrap") @ SCIELAB_OPPONENT.T
    r = np.minimum(np.arange(n), n - np.arange(n)).astype(float)
    expected = 0.0
    for w, spread in ((0.616725, 0.0685), (0.383275, 0.826)):
        g = np.exp(-(r / (spread * 100)) ** 2)
        expected = expected + w * np.outer(g, g) / np.outer(g, g).sum()
    np.testing.assert_allclose(out[..., 1], expected, atol=1e-12)
    np.testing.assert_allclose(out[..., [0, 2]], 0.0, atol=1e-12)


def test_scielab_of_flat_fields_is_the_plain_difference():
    a = np.full((40, 50, 3), [0.2, 0.5, 0.7])
    b = np.full((40, 50, 3), [0.25, 0.45, 0.7])
    de = scielab(a, b, 50.0)
    plain = delta_e_2000(cp.rgb_to_lab(a[:1, :1]), cp.rgb_to_lab(b[:1, :1]))[0, 0]
    np.testing.assert_allclose(de, plain, rtol=1e-9)
    assert np.all(scielab(a, a, 50.0) == 0.0)


@pytest.mark.parametrize("period, seen", [(4, False), (80, True)])
def test_a_grating_beyond_the_eyes_cutoff_makes_no_difference_one_at_its_peak_does(period, seen):
    spd = 200.0  # 50 and 2.5 cycles per degree
    x = np.arange(400)
    y = 0.3 + 0.15 * np.sin(2 * np.pi * x / period)
    img = np.repeat(np.repeat(cp.linear_to_srgb(y)[None, :, None], 64, 0), 3, 2)
    grey = np.full_like(img, float(cp.linear_to_srgb(np.array(0.3))))
    de = float(scielab(grey, img, spd, boundary="wrap").mean())
    assert (de > 5.0) if seen else (de < 0.01), de


@pytest.mark.parametrize("lpi, limit", [(150, 1.0), (25, 3.0)])
def test_a_screened_tint_at_300_mm_is_invisible_at_150_lpi_and_visible_at_25(lpi, limit):
    import halftone

    spd = cp.samples_per_degree(1200, 300)  # a 1200-dpi print held at 300 mm: 247 samples a degree
    plate = halftone.am_screen(np.full((384, 384), 0.5, np.float32), 1200, lpi, 45.0)
    reflectance = plate.astype(np.float64)  # True = paper
    screened = np.repeat(cp.linear_to_srgb(reflectance)[..., None], 3, axis=2)
    contone = np.full_like(screened, float(cp.linear_to_srgb(np.array(reflectance.mean()))))
    de = float(scielab(contone, screened, spd).mean())
    assert (de <= limit) if lpi == 150 else (de >= limit), de
    # pixel by pixel, both differ by about 40: the texture, not what the eye sees
    assert float(delta_e_2000(cp.rgb_to_lab(contone), cp.rgb_to_lab(screened)).mean()) > 30


def test_scielab_arguments_are_checked():
    img = np.zeros((4, 4, 3))
    with pytest.raises(ValueError, match="boundary: expected one of reflect, wrap"):
        scielab(img, img, 10.0, boundary="zero")
    with pytest.raises(ValueError, match="samples_per_degree"):
        scielab(img, img, -1.0)
    with pytest.raises(ValueError, match="one shape"):
        scielab(img, np.zeros((4, 5, 3)), 10.0)
    assert cp.samples_per_degree(300, 300) == pytest.approx(300 / 25.4 * 600 * np.tan(np.radians(0.5)))


# --------------------------------------------------------------------------------------------------
# S-CIELAB over bands


def _photo_pair():
    import skimage.data

    img = skimage.data.astronaut().astype(np.float64) / 255.0
    rng = np.random.default_rng(1)
    noisy = img + rng.normal(0.0, 0.08, img.shape) * (rng.random(img.shape[:2])[..., None] > 0.5)
    test = np.clip(noisy, 0.0, 1.0)
    test[100:200, 50:300] *= 0.8  # a patch darker by a fifth: a difference the eye sees at any distance
    return img, test


@pytest.mark.parametrize("spd", [12.0, 30.9])
def test_scielab_over_bands_equals_the_whole_image_filter(spd):
    from colorproc.difference import SCIELABBands, scielab_filter

    img, test = _photo_pair()
    xa, xb = cp.rgb_to_xyz(img), cp.rgb_to_xyz(test)
    whole = scielab(img, test, spd)  # by FFT on the mirrored image
    results = []
    for band in (37, 64, 512):
        bands = SCIELABBands(512, 512, spd)
        for a in range(0, 512, band):
            bands.push(xa[a:a + band], xb[a:a + band])
        ref, tst = bands.filtered()
        np.testing.assert_allclose(ref.reshape(512, 512, 3), scielab_filter(xa, spd), atol=1e-3)
        np.testing.assert_allclose(tst.reshape(512, 512, 3), scielab_filter(xb, spd), atol=1e-3)
        results.append((tst, bands.difference()))
    for tst, de in results[1:]:  # how the rows come in bands changes nothing but float32 rounding
        np.testing.assert_allclose(tst, results[0][0], atol=1e-6)
        np.testing.assert_allclose(de, results[0][1], rtol=1e-4, atol=2e-3)
    de = results[0][1]
    assert de.shape == (512, 512)
    assert abs(float(de.mean()) - float(whole.mean())) < 0.01
    assert float(np.percentile(np.abs(de - whole), 99)) < 0.05


def test_scielab_bands_at_points_and_their_checks():
    from colorproc.difference import SCIELABBands

    img, test = _photo_pair()
    xa, xb = cp.rgb_to_xyz(img[:200, :300]), cp.rgb_to_xyz(test[:200, :300])
    every = SCIELABBands(300, 200, 20.0)
    every.push(xa, xb)
    ys, xs = np.array([[0, 5, 199], [17, 100, 150]]), np.array([[0, 299, 3], [250, 40, 77]])
    some = SCIELABBands(300, 200, 20.0, points=(ys, xs), metric="cie76")
    some.push(xa[:120], xb[:120])
    with pytest.raises(ValueError, match="80 of the page's 200 rows|120 of the page's 200 rows"):
        some.difference()
    some.push(xa[120:], xb[120:])
    de = some.difference()
    assert de.shape == (2, 3)
    lab_ref, lab_test = (cp.xyz_to_lab(v) for v in every.filtered())
    full = np.sqrt(((lab_ref - lab_test) ** 2).sum(axis=-1)).reshape(200, 300)
    np.testing.assert_allclose(de, full[ys, xs], rtol=1e-9)
    with pytest.raises(ValueError, match="more than the page's 200 rows"):
        some.push(xa[:1], xb[:1])
    with pytest.raises(ValueError, match=r"points: outside the page of 300 x 200"):
        SCIELABBands(300, 200, 20.0, points=(np.array([200]), np.array([0])))
    with pytest.raises(ValueError, match=r"expected rows of shape \(n, 300, 3\)"):
        SCIELABBands(300, 200, 20.0).push(xa[:, :10], xb[:, :10])
    with pytest.raises(ValueError, match="samples_per_degree"):
        SCIELABBands(300, 200, 0.0)


def test_eye_resolution_bands_blur_only_what_the_eye_cannot_resolve():
    import cv2

    from colorproc.difference import SCIELAB_FILTERS, EyeResolutionBands

    spd = 30.0
    x = np.arange(240)
    fine = 0.5 + 0.4 * np.sin(2 * np.pi * x / 2.0)  # 15 cycles a degree: beyond the narrow term
    coarse = 0.5 + 0.4 * np.sin(2 * np.pi * x / 60.0)  # half a cycle a degree: well within it
    img = np.stack([np.tile(fine, (100, 1)), np.tile(coarse, (100, 1)), np.full((100, 240), 0.25)], axis=-1)
    eye = EyeResolutionBands(240, 100, spd)
    out = np.empty_like(img, dtype=np.float32)
    for a in range(0, 100, 30):
        row, rows = eye.push(img[a:a + 30])
        out[row:row + rows.shape[0]] = rows
    s = SCIELAB_FILTERS["luminance"][0][1] * spd  # the kernel: exp(-x**2 / s**2), normalised
    r = len(eye.kernel) // 2
    g = np.exp(-(np.arange(-r, r + 1) / s) ** 2)
    g /= g.sum()
    whole = cv2.sepFilter2D(img.astype(np.float32), cv2.CV_32F, g, g, borderType=cv2.BORDER_REFLECT)
    np.testing.assert_allclose(out, whole, atol=1e-6)  # bands change nothing
    mid = slice(20, 80)
    assert np.ptp(out[mid, 20:-20, 0]) < 0.02 * 0.8  # the fine grating is gone
    assert np.ptp(out[mid, 20:-20, 1]) > 0.95 * 0.8  # the coarse one stays
    np.testing.assert_allclose(out[..., 2], 0.25, atol=1e-6)  # a flat field is unchanged


@pytest.mark.parametrize("margin, chunk, align", [(0, 1, 1), (3, 8, 1), (5, 16, 4)])
def test_held_rows_give_each_block_with_its_margin_and_hold_no_more(margin, chunk, align):
    from colorproc.difference import HeldRows

    H = 97
    page = np.arange(H * 5 * 2, dtype=np.float32).reshape(H, 5, 2)
    rng = np.random.default_rng(3)
    held, done, sizes = HeldRows(H, margin, chunk, align), 0, []
    a = 0
    while a < H:
        n = int(rng.integers(1, 12))
        ready = held.add(page[a:a + n])
        a += n
        if ready is None:
            continue
        y0, block, inner = ready
        assert y0 == done
        y1 = y0 + inner.stop - inner.start
        assert y1 == H or (y1 % align == 0 and y1 - y0 >= chunk)
        np.testing.assert_array_equal(block, page[max(0, y0 - margin):min(a, y1 + margin)])
        np.testing.assert_array_equal(block[inner], page[y0:y1])
        done = y1
        sizes.append(held._buf.shape[0])
    assert done == H
    assert max(sizes) <= chunk + 2 * margin + 11 + align  # one buffer, never the page
    with pytest.raises(ValueError, match="more than the page's 97 rows"):
        held.add(page[:1])


@pytest.mark.parametrize("spd", [30.9, 61.8])  # grids of 1 and 4 samples; of 1, 2 and 8
def test_scielab_bands_of_any_size_on_a_page_no_grid_divides(spd):
    from colorproc.difference import SCIELABBands

    img, test = _photo_pair()
    xa, xb = cp.rgb_to_xyz(img[:203, :157]), cp.rgb_to_xyz(test[:203, :157])
    whole = SCIELABBands(157, 203, spd)
    assert sorted({g.d for g in whole._grids})[-1] in (4, 8)
    whole.push(xa, xb)
    want = whole.filtered()
    for band in (1, 7, 64):
        bands = SCIELABBands(157, 203, spd)
        for a in range(0, 203, band):
            bands.push(xa[a:a + band], xb[a:a + band])
        for got, ref in zip(bands.filtered(), want):
            np.testing.assert_allclose(got, ref, atol=1e-6)
