"""The banded screen-and-simulate pass equals the step-by-step functions."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from halftone.press.plates import unpack_plates, write_packed_plate
from halftone.press.screening import screen_and_simulate
from halftone.press.pipeline import upsample
from halftone.screens import screen_cmyk
from halftone.press.printer import simulate_print


@pytest.mark.parametrize("dpi, ppi, lpi, angles", [
    (1200, 300, 150, (15, 75, 0, 45)),
    (600, 150, 100, (0, 0, 0, 0)),       # unrotated: supercell tables
    (600, 200, 85, (22.5, 52.5, 7.5, 82.5)),
])
def test_plates_and_simulation_equal_the_step_by_step_pipeline(dpi, ppi, lpi, angles):
    rng = np.random.default_rng(5)
    cmyk = rng.uniform(0, 1, (23, 37, 4)).astype(np.float32)
    cmyk[3:9, 5:20] = [0.2, 0.5, 0.0, 1.0]  # flat and solid areas too
    packed, sim = screen_and_simulate(cmyk, dpi, ppi, lpi, angles)
    dev = upsample(cmyk, dpi, ppi)
    ref = screen_cmyk(dev, dpi, lpi, angles, ink=True)
    f = dpi // ppi
    got = unpack_plates(packed, 37 * f)
    np.testing.assert_array_equal(got, ref)
    sref = simulate_print(ref, dpi, view_ppi=ppi)
    np.testing.assert_allclose(sim.xyz, sref.xyz, rtol=2e-6, atol=1e-7)
    np.testing.assert_allclose(sim.srgb, sref.srgb, atol=2e-6)


def test_bands_give_the_whole_page():
    rng = np.random.default_rng(6)
    cmyk = rng.uniform(0, 1, (40, 30, 4)).astype(np.float32)
    whole, _ = screen_and_simulate(cmyk, 1200, 300, 150)
    top, _ = screen_and_simulate(cmyk[:17], 1200, 300, 150)
    bottom, _ = screen_and_simulate(cmyk[17:], 1200, 300, 150, row0=17 * 4)
    np.testing.assert_array_equal(np.concatenate([top, bottom], axis=1), whole)


def test_written_plate_reads_back(tmp_path):
    cmyk = np.random.default_rng(1).uniform(0, 1, (10, 13, 4)).astype(np.float32)
    packed, _ = screen_and_simulate(cmyk, 600, 150, 100)
    ink = unpack_plates(packed, 13 * 4)
    for comp in ("deflate", "group4", "packbits", "none"):
        p = write_packed_plate(tmp_path / f"k-{comp}.tif", packed[3], 52, 600, comp)
        with Image.open(p) as im:
            assert im.mode == "1" and im.size == (52, 40) and round(im.info["dpi"][0]) == 600
            np.testing.assert_array_equal(~np.asarray(im, dtype=bool), ink[..., 3])
    with pytest.raises(ValueError, match="compression"):
        write_packed_plate(tmp_path / "x.tif", packed[0], 52, 600, "jpeg")


def test_bad_input():
    c = np.zeros((4, 4, 4), np.float32)
    with pytest.raises(ValueError, match="whole number"):
        screen_and_simulate(c, 1000, 300, 100)
    with pytest.raises(ValueError, match=r"\(H, W, 4\)"):
        screen_and_simulate(np.zeros((4, 4, 3)), 600, 150, 100)
    bad = c.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        screen_and_simulate(bad, 600, 150, 100)


@pytest.mark.parametrize("band_rows", [1, 7, 64])
def test_banded_pass_equals_the_whole_page(band_rows):
    # Bands of any height give the whole page's bits (through the sinks, in order), simulation,
    # ink counts and kept rows; with tone curves the bands equal linearize-then-screen.
    from halftone.press.screening import screen_simulate_bands
    from halftone.press.tone import linearize, tone_curves

    rng = np.random.default_rng(8)
    cmyk = rng.uniform(0, 1, (29, 21, 4)).astype(np.float32)
    curves = tone_curves(1200, 150)
    whole, sim = screen_and_simulate(linearize(cmyk, curves).astype(np.float32), 1200, 300, 150)
    got = [[] for _ in range(4)]
    bsim, inked, kept = screen_simulate_bands(cmyk, 1200, 300, 150, curves=curves, band_rows=band_rows,
                                              sinks=[lambda rows, g=g: g.append(rows.copy()) for g in got],
                                              keep_rows=(30, 70))
    for k in range(4):
        np.testing.assert_array_equal(np.concatenate(got[k]), whole[k])
    np.testing.assert_array_equal(kept, whole[:, 30:70])
    np.testing.assert_array_equal(bsim.xyz, sim.xyz)
    np.testing.assert_array_equal(bsim.srgb, sim.srgb)
    assert bsim.linear_rgb is None
    ink = unpack_plates(whole, 21 * 4)
    np.testing.assert_array_equal(inked, ink.sum(axis=(0, 1)))
    with pytest.raises(ValueError, match="keep_rows"):
        screen_simulate_bands(cmyk, 1200, 300, 150, keep_rows=(0, 10_000))
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        screen_simulate_bands(cmyk * 2, 1200, 300, 150)


@pytest.mark.parametrize("compression", ["deflate", "none"])
def test_streamed_plate_tiff_reads_back(tmp_path, compression):
    # Rows arrive in bands that do not align with the strips; Pillow and tifffile read the same
    # pixels, the resolution and the 1-bit layout back.
    from concurrent.futures import ThreadPoolExecutor

    import tifffile

    from halftone.press.plates import BilevelTiffWriter

    rng = np.random.default_rng(3)
    W, H = 75, 101  # width not a multiple of 8
    ink = rng.random((H, W)) < 0.4
    packed = np.packbits(~ink, axis=1)
    path = tmp_path / "plate.tif"
    with ThreadPoolExecutor(2) as pool, BilevelTiffWriter(path, W, H, 1200, compression=compression,
                                                         rows_per_strip=16, pool=pool, ink="Cyan") as w:
        for a in range(0, H, 23):
            w.write_rows(packed[a:a + 23])
    assert [p.name for p in tmp_path.iterdir()] == ["plate.tif"]
    with Image.open(path) as im:
        assert im.mode == "1" and im.size == (W, H) and round(im.info["dpi"][0]) == 1200
        np.testing.assert_array_equal(~np.asarray(im, dtype=bool), ink)
    with tifffile.TiffFile(path) as tf:
        page = tf.pages[0]
        assert page.bitspersample == 1 and page.compression == (8 if compression == "deflate" else 1)
        assert len(page.dataoffsets) == -(-H // 16)
        # WhiteIsZero, bit 1 = ink, as every plate of the package is stored
        assert page.photometric == 0 and page.tags["PageName"].value == "Cyan"
        np.testing.assert_array_equal(page.asarray().astype(bool), ink)


def test_streamed_plate_tiff_errors_leave_nothing(tmp_path):
    from halftone.press.plates import BilevelTiffWriter

    rows = np.zeros((4, 2), np.uint8)
    with pytest.raises(ValueError, match="3 of 8 rows"):
        with BilevelTiffWriter(tmp_path / "a.tif", 16, 8, 600) as w:
            w.write_rows(rows[:3])
    with pytest.raises(ValueError, match="packed rows"):
        with BilevelTiffWriter(tmp_path / "b.tif", 17, 8, 600) as w:
            w.write_rows(rows)  # 17 pixels need 3 bytes a row
    with pytest.raises(ValueError, match="12 rows for an image of 8"):
        with BilevelTiffWriter(tmp_path / "c.tif", 16, 8, 600) as w:
            w.write_rows(rows)
            w.write_rows(rows)
            w.write_rows(rows)
    with pytest.raises(ValueError, match="compression"):
        BilevelTiffWriter(tmp_path / "d.tif", 16, 8, 600, compression="group4")
    assert list(tmp_path.iterdir()) == []


def test_separation_tiff_reads_back(tmp_path):
    # the 16-bit CMYK separation written in bands: tifffile and colorproc read the same values back,
    # as a separated (InkSet CMYK) TIFF at its resolution
    import tifffile

    from colorproc import read_image
    from halftone.press.pipeline import write_separation

    rng = np.random.default_rng(9)
    cmyk = rng.random((101, 67, 4)).astype(np.float32)
    cmyk[0, 0] = [0, 0, 0, 0]
    cmyk[1, 1] = [1, 1, 1, 1]
    path = write_separation(tmp_path / "sep.tif", cmyk, 150.0, rows=16)
    want = np.rint(cmyk * np.float32(65535)).astype(np.uint16)
    with tifffile.TiffFile(path) as tf:
        page = tf.pages[0]
        assert page.photometric == 5 and page.bitspersample == 16 and page.samplesperpixel == 4
        assert page.tags["InkSet"].value == 1 and page.compression == 8
        assert len(page.dataoffsets) == -(-101 // 16)
        np.testing.assert_array_equal(page.asarray(), want)
    img = read_image(path)
    assert img.dpi == pytest.approx((150.0, 150.0))
    with pytest.raises(ValueError, match="coverages"):
        write_separation(tmp_path / "bad.tif", cmyk[..., :3], 150.0)


@pytest.mark.parametrize("piece", [None, 700])  # bands screened whole, or in pieces of 2-3 rows
@pytest.mark.parametrize("dpi", [1200, 900])  # 4 and 3 device pixels a pixel: bands start on odd rows too
@pytest.mark.parametrize("screening", ["fm", "fm-ed"])
def test_fm_bands_equal_the_whole_page(screening, dpi, piece, monkeypatch):
    # FM in bands: the plates of halftone.screen_cmyk_fm on the upsampled page, packed as the AM
    # bands are, and simulate_print's simulation of them
    from halftone.fm import screen_cmyk_fm
    from halftone.press.screening import screen_simulate_bands

    rng = np.random.default_rng(9)
    cmyk = rng.uniform(0, 1, (23, 19, 4)).astype(np.float32)
    if piece is not None:
        monkeypatch.setattr("halftone.press.screening.FM_PIECE_DEVICE_PIXELS", piece)
    f = dpi // 300
    plates = screen_cmyk_fm(upsample(cmyk, dpi, 300), "blue-noise" if screening == "fm" else "error-diffusion",
                            ink=True)
    sim = simulate_print(plates, dpi, view_ppi=300)
    got = [[] for _ in range(4)]
    bsim, inked, kept = screen_simulate_bands(cmyk, dpi, 300, 150, band_rows=5, screening=screening,
                                              sinks=[lambda rows, g=g: g.append(rows.copy()) for g in got],
                                              keep_rows=(10, 50))
    for k in range(4):
        np.testing.assert_array_equal(unpack_plates(np.concatenate(got[k])[None], 19 * f)[..., 0], plates[..., k])
    np.testing.assert_array_equal(unpack_plates(kept, 19 * f), plates[10:50])
    np.testing.assert_array_equal(inked, plates.sum(axis=(0, 1)))
    np.testing.assert_allclose(bsim.xyz, sim.xyz, rtol=2e-6, atol=1e-7)  # float32 powers, as the AM pass
    np.testing.assert_allclose(bsim.srgb, sim.srgb, atol=2e-6)
    with pytest.raises(ValueError, match="tone curves"):
        screen_simulate_bands(cmyk, 1200, 300, 150, screening=screening, curves=[None] * 4)
    with pytest.raises(ValueError, match="screening"):
        screen_simulate_bands(cmyk, 1200, 300, 150, screening="fm-sparkle")


@pytest.mark.parametrize("dpi, ppi, screening", [
    (1200, 300, "am"),   # f = 4: blocks of 2 x 2 device pixels, 2 a pixel
    (900, 300, "am"),    # f = 3: single device pixels, 3 a pixel
    (1500, 300, "am"),   # f = 5: the pixel itself
    (1200, 300, "fm"),
])
def test_the_fine_simulation_is_the_plates_blocks_filtered_along_the_rows(dpi, ppi, screening):
    from halftone.press.pipeline import screen, screen_plates
    from halftone.press.printer import yule_nielsen_means
    from halftone.press.screening import PageScreener, anti_alias_kernel
    from halftone.press.viewing import along_rows

    rng = np.random.default_rng(9)
    H, W = 29, 41
    cmyk = rng.uniform(0, 1, (H, W, 4)).astype(np.float32)
    page = PageScreener(W, H, dpi, ppi, 150, screening=screening)
    s = page.blocks
    fine = []
    for a in range(0, H, 8):
        page.push(cmyk[a:a + 8])
        fine.append(page.fine)
    fine = np.concatenate(fine)
    plates = screen(cmyk, dpi, 150, ppi=ppi) if screening == "am" else screen_plates(upsample(cmyk, dpi, ppi), "fm")
    blocks = yule_nielsen_means(plates, (H * s, W * s))
    assert fine.shape == (H * s, W, 3)
    np.testing.assert_allclose(fine, along_rows(blocks, s), atol=2e-6)
    # the filter by hand at one pixel inside the row: the quadratic B-spline of s blocks, its taps
    # centred on the pixel's middle (1, 3, 3, 1 / 8 over blocks 2x - 1 .. 2x + 2 for s = 2)
    k = {1: np.array([1.0]), 2: np.array([1, 3, 3, 1]) / 8, 3: np.array([1, 3, 6, 7, 6, 3, 1]) / 27}[s]
    np.testing.assert_allclose(anti_alias_kernel(s), k, rtol=1e-15)
    x = W // 2
    taps = s * x + {1: 0, 2: -1, 3: -2}[s] + np.arange(len(k))
    np.testing.assert_allclose(fine[7, x], (k[:, None] * blocks[7, taps]).sum(axis=0), atol=2e-6)


@pytest.mark.parametrize("corrected", [False, True])
def test_the_level_tables_give_each_coverage_the_level_the_table_values_give_it(corrected):
    from halftone.press.screening import _BandScreens, _level, _table_level, level_tables
    from halftone.press.tone import linearize, tone_curves

    job = _BandScreens(1200, 300, 150, (15, 75, 0, 45), "round", 1.7, "test")
    curves = tone_curves(1200, 150) if corrected else None
    starts, thresholds = level_tables(job.tn, curves)
    rng = np.random.default_rng(4)
    v = rng.random(3000, dtype=np.float32)
    edges = thresholds[thresholds <= 1.0]  # each threshold and the float32 just below it
    v = np.concatenate([v, np.float32([0.0, 1.0, 1e-38]), edges, np.nextafter(edges, np.float32(0.0))])
    screened = linearize(np.repeat(v[:, None], 4, axis=1), curves) if corrected else np.repeat(v[:, None], 4, 1)
    for k in range(4):
        N = int(job.tn[k]) ** 2
        for x, w in zip(v, screened[:, k]):  # the kernel's lookup against the values' own count
            assert _table_level(x, starts, thresholds, k) == _level(np.float32(w), N)


@pytest.mark.parametrize("screening", ["am", "fm"])
def test_a_pass_that_leaves_the_means_finishes_them_to_the_same_bits(screening):
    from halftone.press.screening import PageScreener, finish_means

    rng = np.random.default_rng(12)
    cmyk = rng.uniform(0, 1, (24, 33, 4)).astype(np.float32)
    cmyk[:4] = 0.0  # paper, and solids
    cmyk[4:8] = 1.0
    whole = PageScreener(33, 24, 1200, 300, 150, screening=screening)
    lean = PageScreener(33, 24, 1200, 300, 150, screening=screening, finish=False)
    for a in range(0, 24, 8):
        srgb, xyz = whole.push(cmyk[a:a + 8])
        assert lean.push(cmyk[a:a + 8]) == (None, None)
        assert lean.means.shape == (8, 33, 3) and lean.means.dtype == np.float32
        got_srgb, got_xyz = finish_means(lean.means, 1.7)
        np.testing.assert_array_equal(got_xyz, xyz)
        np.testing.assert_array_equal(got_srgb, srgb)
        np.testing.assert_array_equal(lean.fine, whole.fine)
