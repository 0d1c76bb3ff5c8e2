"""Separation and soft proofing through an ICC output profile (LittleCMS at 16 bits and in float).

The CMYK profile is Ghostscript's SWOP profile (Debian's ``ghostscript`` package, which ``.ci/run``
installs); without it these tests skip and say so. The references are LittleCMS at 8 bits, driven
through Pillow's ImageCms (a second binding, whose results the 16-bit ones must round to), and the
profile's own colorimetry."""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageCms

from colorproc.errors import ImageFileError
from halftone.press import icc
from colorproc.cie import xyz_d65_to_lab_d50
from halftone.press.printer import PRIMARIES_XYZ, combination_index


def _find_profile():
    for pattern in ("/usr/share/color/icc/ghostscript/default_cmyk.icc", "/usr/share/ghostscript/*/iccprofiles/default_cmyk.icc"):
        hits = sorted(glob.glob(pattern))
        if hits:
            return hits[0]
    return None


PROFILE = _find_profile()
needs_profile = pytest.mark.skipif(PROFILE is None, reason="no CMYK ICC profile here (Debian's ghostscript "
                                                          "package ships default_cmyk.icc)")


def _image():
    rng = np.random.default_rng(11)
    img = rng.uniform(0.05, 0.95, (24, 32, 3)).astype(np.float32)
    img[:6, :8] = [1.0, 1.0, 1.0]
    img[6:12, :8] = [0.5, 0.5, 0.5]
    return img


@needs_profile
def test_separation_is_littlecms():
    # on 8-bit input the 16-bit separation rounds to LittleCMS's own 8-bit one (through Pillow)
    img = np.rint(_image() * 255) / np.float32(255)
    cmyk, rep = icc.separate_icc(img, PROFILE, intent="relative", ink_limit=None)
    src = Image.fromarray(np.rint(img * 255).astype(np.uint8), "RGB")
    ref = ImageCms.profileToProfile(src, ImageCms.createProfile("sRGB"), PROFILE,
                                    renderingIntent=ImageCms.Intent.RELATIVE_COLORIMETRIC, outputMode="CMYK")
    np.testing.assert_allclose(cmyk, np.asarray(ref) / 255.0, atol=0.75 / 255)
    assert cmyk.dtype == np.float32 and rep["method"] == "icc" and "SWOP" in rep["profile"]
    assert rep["precision_bits"] == 16
    assert np.all(cmyk[:6, :8] == 0)  # display white -> paper: no ink (relative intent)


@needs_profile
def test_a_ramp_separates_into_thousands_of_levels():
    # 4096 steps from white to cyan: 8-bit LittleCMS gives at most 256 levels of the C plate (135 here)
    t = np.linspace(0.0, 1.0, 4096, dtype=np.float32)
    ramp = np.stack([1.0 - t, np.ones_like(t), np.ones_like(t)], axis=-1)[None]
    cmyk, _ = icc.separate_icc(ramp, PROFILE, ink_limit=None)
    assert len(np.unique(cmyk[..., 0])) >= 4000
    assert np.all(np.diff(cmyk[0, :, 0]) >= 0)  # and in order


@needs_profile
def test_black_point_compensation_reaches_littlecms():
    black = np.zeros((1, 1, 3), np.float32)
    plain, _ = icc.separate_icc(black, PROFILE, ink_limit=None)
    bpc, rep = icc.separate_icc(black, PROFILE, ink_limit=None, black_point_compensation=True)
    assert rep["black_point_compensation"] and not np.allclose(plain, bpc)


@needs_profile
def test_ink_limit_is_honoured_on_every_pixel():
    img = np.zeros((8, 8, 3), np.float32)  # black: the profile's maximum ink
    free, rep0 = icc.separate_icc(img, PROFILE, ink_limit=None)
    assert rep0["max_total_before"] > 2.5
    cmyk, rep = icc.separate_icc(img, PROFILE, ink_limit=2.4)
    total = cmyk.sum(axis=-1, dtype=np.float64)
    assert total.max() <= 2.4 and rep["pixels_over_limit"] == 64 and rep["max_total_after"] <= 2.4
    np.testing.assert_array_equal(cmyk[..., 3], free[..., 3])  # black kept, C, M, Y scaled down
    assert total.min() > 2.39


@needs_profile
def test_primaries_are_the_profiles_solids():
    prim = icc.profile_primaries(PROFILE)
    lab = xyz_d65_to_lab_d50(prim)
    # LittleCMS's absolute Lab of each solid combination at 8 bits, read through Pillow: L* in steps
    # of 100/255, a* and b* in steps of 1, so the float values are within half a step
    tr = ImageCms.buildTransform(PROFILE, ImageCms.createProfile("LAB", 5000), "CMYK", "LAB",
                                 renderingIntent=ImageCms.Intent.ABSOLUTE_COLORIMETRIC)
    for i in range(16):
        inks = ((i >> 3) & 1, (i >> 2) & 1, (i >> 1) & 1, i & 1)
        im = Image.frombytes("CMYK", (1, 1), bytes(255 * v for v in inks))
        raw = np.frombuffer(ImageCms.applyTransform(im, tr).tobytes(), np.uint8)
        ref = [float(raw[0]) * 100 / 255, float(raw[1:2].view(np.int8)[0]), float(raw[2:3].view(np.int8)[0])]
        assert np.all(np.abs(lab[combination_index(*inks)] - ref) <= [50 / 255 + 1e-3, 0.5 + 1e-3, 0.5 + 1e-3])
    # within 0.05 CIEDE2000 of LittleCMS's float transform of the solids (16-bit CMYK in)
    import imagecodecs
    from colorproc import delta_e_2000

    combos = np.array([[65535 * ((i >> s) & 1) for s in (3, 2, 1, 0)] for i in range(16)], np.uint16)[None]
    ref16 = imagecodecs.cms_transform(combos, Path(PROFILE).read_bytes(), imagecodecs.cms_profile("lab4"),
                                      colorspace="cmyk", outcolorspace="lab", intent=3, outdtype=np.float32)[0]
    assert delta_e_2000(lab, ref16).max() < 0.05
    # a SWOP press: dull paper, and no overprint lighter than its inks
    assert 80 < lab[0, 0] < 95 and lab[15, 0] < lab[1, 0] < lab[0, 0]
    assert not np.allclose(prim, PRIMARIES_XYZ)


@needs_profile
def test_soft_proof_round_trip_of_in_gamut_colours():
    # mid-gamut colours through the profile and back (relative) come back within a few CIEDE2000
    from colorproc import delta_e_2000
    import colorproc

    rng = np.random.default_rng(2)
    img = (0.35 + 0.3 * rng.random((16, 16, 3))).astype(np.float32)
    cmyk, _ = icc.separate_icc(img, PROFILE, intent="relative", ink_limit=None)
    back = icc.soft_proof(cmyk, PROFILE, intent="relative")
    de = delta_e_2000(colorproc.rgb_to_lab(img.astype(np.float64)), colorproc.rgb_to_lab(back.astype(np.float64)))
    assert de.mean() < 2.0, de.mean()
    # absolute: paper white is the profile's paper, darker than display white
    paper = icc.soft_proof(np.zeros((1, 1, 4), np.float32), PROFILE, intent="absolute")
    assert 0.75 < paper.mean() < 0.97


@needs_profile
def test_print_preview_with_a_profile(tmp_path):
    from halftone.press.pipeline import print_preview

    img = _image()
    rep = print_preview(img, tmp_path / "p", dpi=300, lpi=60, ppi=75, profile=PROFILE)
    files = sorted(p.name for p in (tmp_path / "p").iterdir())
    from halftone.press.pipeline import OUTPUT_FILES

    assert files == sorted(OUTPUT_FILES + ("soft-proof.png",))
    assert '<img src="soft-proof.png"' in (tmp_path / "p" / "report.html").read_text(encoding="utf-8")
    assert rep["parameters"]["separation"] == "icc" and "ICC profile" in rep["parameters"]["printer_model"]
    assert rep["profile"]["description"] == rep["separation"]["profile"]
    assert rep["color_error_soft_proof"]["mean"] > 0
    saved = json.loads((tmp_path / "p" / "report.json").read_text())
    assert saved["files"] == rep["files"]
    # the white patch prints as the profile's paper in the preview
    from colorproc import read_image

    preview = read_image(tmp_path / "p" / "preview.png").pixels
    paper = xyz_d65_to_lab_d50(icc.profile_primaries(PROFILE)[0])
    got = xyz_d65_to_lab_d50(colorproc_xyz(preview[1:5, 1:7].reshape(-1, 3))).mean(axis=0)
    np.testing.assert_allclose(got, paper, atol=1.0)


def colorproc_xyz(rgb):
    import colorproc

    return colorproc.rgb_to_xyz(np.asarray(rgb, np.float64))


def test_bad_profiles(tmp_path):
    with pytest.raises(ImageFileError, match="not found"):
        icc.load_profile(tmp_path / "missing.icc")
    junk = tmp_path / "junk.icc"
    junk.write_bytes(b"not a profile at all" * 10)
    with pytest.raises(ImageFileError, match="not a readable ICC profile"):
        icc.load_profile(junk)
    srgb = tmp_path / "srgb.icc"
    srgb.write_bytes(ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes())
    with pytest.raises(ValueError, match="CMYK output profile is needed, this one is RGB"):
        icc.load_profile(srgb)


@needs_profile
def test_profile_options_are_checked(tmp_path):
    from halftone.press.pipeline import print_preview

    with pytest.raises(ValueError, match="intent"):
        print_preview(_image(), tmp_path / "a", profile=PROFILE, intent="saturation")
    with pytest.raises(ValueError, match="exclude each other"):
        print_preview(_image(), tmp_path / "b", profile=PROFILE, separation="naive")
    with pytest.raises(ValueError, match="black-point compensation"):
        print_preview(_image(), tmp_path / "c", black_point_compensation=True)
    with pytest.raises(ValueError, match="intent"):
        print_preview(_image(), tmp_path / "d", intent="perceptual")  # the model has no perceptual intent
    assert list(tmp_path.iterdir()) == []


@needs_profile
def test_command_line_profile(tmp_path, capsys):
    from halftone.press.cli import main

    src = tmp_path / "in.png"
    from colorproc.io import write_image

    write_image(src, _image())
    assert main([str(src), "-o", str(tmp_path / "o"), "--dpi", "300", "--lpi", "60", "--ppi", "75",
                 "--profile", PROFILE, "--intent", "perceptual", "--bpc", "--quiet"]) == 0
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert rep["separation"]["intent"] == "perceptual" and rep["separation"]["black_point_compensation"]
    capsys.readouterr()
    assert main([str(src), "-o", str(tmp_path / "x"), "--profile", str(tmp_path / "none.icc"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ICC profile not found" in err[0]
    assert not (tmp_path / "x").exists()
