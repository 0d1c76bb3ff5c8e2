"""The files a print workflow receives: every plate stored one way (WhiteIsZero, bit 1 = ink, PageName
the ink) whatever the path that made it, PackBits when asked, bounded strips, the separation's codes
within the ink limit, and a report that says what was done."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tifffile
from PIL import Image

from colorproc import write_image
from halftone.cli import main as halftone_main
from halftone.press.pipeline import _cap_total, print_preview, srgb_icc
from halftone.press.report import (
    MAX_OUT_OF_GAMUT_SHARE,
    MIN_TONE_LEVELS,
    gamut_share,
    screen_warnings,
    screening_info,
    separation_warnings,
)
from halftone.press.scene_input import is_scene_input
from tests.helpers import imagemagick

NAMES = {"C": "Cyan", "M": "Magenta", "Y": "Yellow", "K": "Black"}


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    d = tmp_path_factory.mktemp("photo")
    yy, xx = np.mgrid[:24, :32]
    rgb = np.stack([xx / 31, yy / 23, 1 - xx / 31], axis=-1) * 0.9
    rgb[:6, :8] = (0.05, 0.02, 0.08)  # dark, saturated: the ink limit bites
    path = d / "photo.png"
    write_image(path, rgb, bit_depth=8)
    return path


def _ink(path):
    """The ink bits of a 1-bit plate as Pillow decodes it (white = paper), and its TIFF tags."""
    with Image.open(path) as im:
        assert im.mode == "1"
        ink = ~np.asarray(im, dtype=bool)
    with tifffile.TiffFile(path) as tf:
        page = tf.pages[0]
        tags = {t.name: t.value for t in page.tags}
        raw = page.asarray().astype(bool) if page.compression in (1, 8, 32773) else None
    return ink, tags, raw


def _run(photo, outdir, **kw):
    args = dict(dpi=300, ppi=150, lpi=60, linearize_tone=False)
    args.update(kw)
    return print_preview(photo, outdir, **args)


@pytest.mark.parametrize("kw", [
    dict(plate_compression="deflate"), dict(plate_compression="none"), dict(plate_compression="group4"),
    dict(plate_compression="packbits"), dict(screening="fm", plate_compression="packbits"),
    dict(screening="fm"), dict(ppi=127, plate_compression="none"),
], ids=lambda kw: "-".join(str(v) for v in kw.values()))
def test_every_plate_is_white_is_zero_with_bit_1_for_ink(photo, tmp_path, kw):
    args = dict(ppi=150)
    args.update(kw)
    ppi = args.pop("ppi")
    report = print_preview(photo, tmp_path / "o", dpi=300, ppi=ppi, lpi=60, linearize_tone=False, **args)
    comp = {"deflate": 8, "none": 1, "group4": 4, "packbits": 32773}[args.get("plate_compression", "deflate")]
    for n in "CMYK":
        ink, tags, raw = _ink(tmp_path / "o" / f"plate-{n}.tif")
        assert tags["PhotometricInterpretation"] == 0 and tags["Compression"] == comp
        assert tags["PageName"] == NAMES[n]
        assert tags["XResolution"] == tags["YResolution"] and tags["ResolutionUnit"] == 2
        if raw is not None:  # the stored bits themselves: 1 = ink
            np.testing.assert_array_equal(raw, ink)
        if comp == 1:  # uncompressed: strips of at most 64 KiB, not one strip of the plate
            assert max(tags["StripByteCounts"]) <= 64 << 10
        assert ink.mean() == pytest.approx(report["ink"]["area_touched"][n], abs=1e-12)


def test_the_same_bits_whatever_the_compression(photo, tmp_path):
    plates = {}
    for comp in ("deflate", "none", "group4", "packbits"):
        _run(photo, tmp_path / comp, plate_compression=comp)
        plates[comp] = [_ink(tmp_path / comp / f"plate-{n}.tif")[0] for n in "CMYK"]
    for comp in ("none", "group4", "packbits"):
        for a, b in zip(plates["deflate"], plates[comp]):
            np.testing.assert_array_equal(a, b)


def test_halftone_command_plates_follow_the_same_convention(photo, tmp_path, capsys):
    assert halftone_main([str(photo), str(tmp_path / "p.tif"), "--method", "cmyk-am", "--dpi", "300",
                          "--ppi", "150"]) == 0
    for n in "CMYK":
        _, tags, _ = _ink(tmp_path / f"p-{n}.tif")
        assert tags["PhotometricInterpretation"] == 0 and tags["PageName"] == NAMES[n]


def test_separation_codes_never_sum_above_the_ink_limit(photo, tmp_path):
    report = _run(photo, tmp_path / "o", ink_limit=1.8, separation="naive")  # naive: no 180 % lookup table to build
    codes = tifffile.imread(tmp_path / "o" / "separation.tif").astype(np.int64)
    limit = int(np.floor(1.8 * 65535))
    assert report["parameters"]["ink_limit_percent"] == 180.0
    assert limit - 8 <= codes.sum(axis=-1).max() <= limit  # reached on some pixels, never passed


def test_cap_total_takes_the_rounding_excess_off_the_largest_channel():
    codes = np.array([[[49152, 49152, 49152, 49152], [65535, 65535, 0, 0], [1, 2, 3, 4]]], np.uint16)
    before = codes.copy()
    _cap_total(codes, 196605)  # 3.0 * 65535
    assert codes[0, 0].sum() == 196605 and (before[0, 0] - codes[0, 0]).max() == 3
    np.testing.assert_array_equal(codes[0, 1:], before[0, 1:])  # already within the limit


def test_report_says_what_fm_used_and_what_it_did_not(photo, tmp_path):
    rep = _run(photo, tmp_path / "fm", screening="fm", linearize_tone=True)  # asked for, but AM only
    p = rep["parameters"]
    assert p["lpi"] is None and p["angles"] is None and p["spot"] is None
    assert p["tone_linearisation"] is False and rep["tone_curves"] is None  # AM only
    assert p["ink_limit_percent"] == 300.0 and "WhiteIsZero" in p["plate_format"]
    assert rep["sizes"]["loupe_crop_device"] == 48 and rep["sizes"]["loupe_zoom"] == 4
    assert json.loads((tmp_path / "fm" / "report.json").read_text())["parameters"]["lpi"] is None


def test_report_warns_when_a_screen_cell_holds_few_levels(photo, tmp_path):
    low = _run(photo, tmp_path / "low", lpi=100)   # 3 device pixels a cell: 10 levels
    cell = [w for w in low["warnings"] if "tone levels" in w]
    assert len(cell) == 1 and "only 10 tone levels" in cell[0]
    assert "at least 566" in cell[0]
    assert not [w for w in _run(photo, tmp_path / "ok", dpi=600, lpi=50)["warnings"] if "tone levels" in w]


def test_a_plate_with_few_tone_levels_is_named():
    # 600 dpi / 100 lpi: the unrotated Y plate is a 6 x 6 supercell, 37 levels; the rotated plates
    # sample the 64 x 64 table
    (warning,) = screen_warnings(600, 100)
    assert warning.startswith("the Y plate (37 levels) at 600 dpi / 100 lpi prints fewer than 65 tone levels")
    assert "at least 800 for 100 lpi" in warning
    assert screen_warnings(1200, 150) == []  # the defaults: Y prints 65
    assert screening_info(1200, 150)["plates"]["Y"]["tone_levels"] == MIN_TONE_LEVELS


@pytest.mark.parametrize("angles, pairs", [
    ((15, 75, 0, 45), []),
    ((0, 0, 0, 0), ["C and M", "C and K", "M and K"]),
    ((15, 80, 0, 45), []),             # M-K 35, C-M 65 = 25 modulo 90
    ((15, 20, 0, 45), ["C and M"]),    # 5 apart
    ((15, 100, 0, 45), ["C and M"]),   # 85 apart is 5 modulo 90 (a square lattice)
    ((15, 75, 45, 45), []),            # Y beside K: Y is left out
], ids=str)
def test_screens_within_15_degrees_of_each_other_warn_of_moire(angles, pairs):
    said = [w for w in screen_warnings(1200, 150, angles) if "moire" in w]
    assert [w.split(" screens are")[0].removeprefix("the ") for w in said] == pairs


def test_separation_warnings_name_the_share_of_limited_and_out_of_gamut_pixels():
    quiet = {"pixels": 1000, "ink_limit": 3.0, "pixels_over_limit": 50}
    contone = np.full(100, 1.0)
    contone[:10] = 5.5  # 10 % visibly out of gamut
    assert separation_warnings(quiet, contone) == []  # at the thresholds: 5 % and 10 %
    contone[:30] = 5.5
    (ink, gamut) = separation_warnings({**quiet, "pixels_over_limit": 120, "max_total_before": 3.4}, contone)
    assert ink.startswith("12.0 % of the pixels print at the total ink limit of 300 % (they needed up to 340 %)")
    assert gamut.startswith("30.0 % of the pixels are out of the printer's gamut by more than 5 CIEDE2000")
    assert separation_warnings({**quiet, "ink_limit": None, "pixels_over_limit": 900}) == []
    assert gamut_share(contone) == 0.3 and gamut_share(None) is None


def test_the_report_gives_the_out_of_gamut_share_it_warns_on(photo, tmp_path):
    rep = _run(photo, tmp_path / "r")
    share = rep["color_error_contone"]["share_over_5"]
    assert 0.0 <= share <= 1.0
    assert any("out of the printer's gamut" in w for w in rep["warnings"]) == (share > MAX_OUT_OF_GAMUT_SHARE)


def test_angles_too_close_are_printed_and_in_the_report(photo, tmp_path, capsys):
    from halftone.press.cli import main

    assert main([str(photo), "-o", str(tmp_path / "out"), "--dpi", "300", "--lpi", "50", "--ppi", "150",
                 "--angles", "0,0,0,0", "--quiet"]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    err = capsys.readouterr().err.splitlines()
    moire = [w for w in report["warnings"] if "moire" in w]
    assert len(moire) == 3 and [f"print-preview: warning: {w}" for w in moire] == [e for e in err if "moire" in e]


def test_the_report_gives_total_ink_in_percent_only_and_the_print_size_in_mm(photo, tmp_path):
    rep = _run(photo, tmp_path / "r", ink_limit=2.6)
    assert rep["parameters"]["ink_limit_percent"] == 260.0 and "ink_limit" not in rep["parameters"]
    assert rep["separation"]["ink_limit_percent"] == 260.0 and "ink_limit" not in rep["separation"]
    assert 0 < rep["ink"]["max_total_percent"] <= 260.0 + 1e-6 and "max_total" not in rep["ink"]
    assert rep["ink"]["limit_report"]["ink_limit_percent"] == 260.0
    h, w = rep["sizes"]["image"]
    assert rep["sizes"]["print_mm"] == [round(25.4 * h / 150, 2), round(25.4 * w / 150, 2)]


def test_previews_carry_a_fixed_srgb_profile(photo, tmp_path):
    _run(photo, tmp_path / "a")
    _run(photo, tmp_path / "b")
    for name in ("preview.png", "loupe.png"):
        with Image.open(tmp_path / "a" / name) as im:
            assert im.info["icc_profile"] == srgb_icc()
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    from PIL import ImageCms
    import io

    assert "sRGB" in ImageCms.getProfileDescription(ImageCms.ImageCmsProfile(io.BytesIO(srgb_icc())))


def test_demo_is_the_bundled_demo_even_beside_a_folder_named_demo(tmp_path, monkeypatch):
    (tmp_path / "demo").mkdir()
    monkeypatch.chdir(tmp_path)
    assert is_scene_input("demo")
    assert not is_scene_input("demo/") and not is_scene_input("./demo")


@pytest.mark.parametrize("comp", ["none", "packbits", "deflate", "group4"])
def test_wide_plates_keep_strips_small_and_padding_zero(comp, tmp_path):
    from halftone.press.plates import write_packed_plate

    rng = np.random.default_rng(5)
    W, H = 8003, 300  # 1001 bytes a row, 3 padding bits in the last byte
    ink = rng.random((H, W)) < 0.2
    ink[:, :4000] = False  # long runs for PackBits
    path = tmp_path / "p.tif"
    write_packed_plate(path, np.packbits(~ink, axis=1), W, 1200, comp, "C")
    got, tags, raw = _ink(path)
    np.testing.assert_array_equal(got, ink)
    assert tags["PageName"] == "Cyan" and tags["PhotometricInterpretation"] == 0
    if comp == "none":
        assert max(tags["StripByteCounts"]) <= 64 << 10 and len(tags["StripByteCounts"]) > 1
        with open(path, "rb") as f:  # the stored bytes: padding bits 0 (not ink)
            f.seek(tags["StripOffsets"][0])
            first = np.frombuffer(f.read(1001), np.uint8)
        assert first[-1] & 0b111 == 0
    if comp == "packbits":
        assert sum(tags["StripByteCounts"]) < 0.55 * H * 1001  # the white half codes as runs


def test_group4_plates_read_the_same_in_imagemagick(tmp_path):
    import subprocess

    from halftone.press.plates import write_packed_plate

    tool = imagemagick()
    if tool is None:
        pytest.skip("ImageMagick is not installed, or no 'convert'/'magick' here says it is ImageMagick "
                    "(an independent Group 4 decoder for this check)")
    rng = np.random.default_rng(9)
    ink = rng.random((120, 203)) < 0.3
    ink[:, :50] = True
    path = tmp_path / "g4.tif"
    write_packed_plate(path, np.packbits(~ink, axis=1), 203, 600, "group4", "K")
    subprocess.run([*tool, str(path), str(tmp_path / "g4.pgm")], check=True, capture_output=True, timeout=60)
    with Image.open(tmp_path / "g4.pgm") as im:
        np.testing.assert_array_equal(np.asarray(im) < 128, ink)  # dark = ink
    assert _ink(path)[1]["PhotometricInterpretation"] == 0


@pytest.mark.parametrize("compression", ["deflate", "packbits", "none"])
def test_a_plate_that_could_pass_4_gib_is_a_bigtiff_with_the_same_bits(tmp_path, monkeypatch, compression):
    """Past the 32-bit offsets of a classic TIFF the writer makes a BigTIFF (the limit lowered here so
    that a small plate takes that path); tifffile and ImageMagick (libtiff) read the same bits."""
    import subprocess

    from halftone.press import plates

    rng = np.random.default_rng(12)
    ink = rng.random((301, 517)) < 0.4
    ink[:, :40] = True
    small = tmp_path / "classic.tif"
    plates.write_packed_plate(small, np.packbits(~ink, axis=1), 517, 1200, compression, "M")
    monkeypatch.setattr(plates, "BIGTIFF_BYTES", 1)
    big = tmp_path / "big.tif"
    plates.write_packed_plate(big, np.packbits(~ink, axis=1), 517, 1200, compression, "M")
    for path, is_big in ((small, False), (big, True)):
        with tifffile.TiffFile(path) as tf:
            assert tf.is_bigtiff is is_big
            page = tf.pages[0]
            assert page.tags["PageName"].value == "Magenta" and page.photometric == 0
            np.testing.assert_array_equal(page.asarray(), ink)  # WhiteIsZero: bit 1 = ink
    tool = imagemagick()
    if tool is None:
        pytest.skip("ImageMagick is not installed, or no 'convert'/'magick' here says it is ImageMagick "
                    "(an independent BigTIFF reader for this check)")
    subprocess.run([*tool, str(big), str(tmp_path / "big.pgm")], check=True, capture_output=True, timeout=60)
    with Image.open(tmp_path / "big.pgm") as im:
        np.testing.assert_array_equal(np.asarray(im) < 128, ink)  # dark = ink


def test_a_failing_container_leaves_no_file_and_says_why(tmp_path, monkeypatch):
    from halftone.press import plates

    def broken(*args, **kwargs):
        raise OSError("No space left on device")

    monkeypatch.setattr(plates, "_tifffile", lambda: type("T", (), {"TiffWriter": broken}))
    with pytest.raises(OSError, match="No space left"):
        with plates.BilevelTiffWriter(tmp_path / "p.tif", 64, 600, 600, rows_per_strip=8) as w:
            for a in range(0, 600, 8):
                w.write_rows(np.zeros((8, 8), np.uint8))
    assert list(tmp_path.iterdir()) == []
