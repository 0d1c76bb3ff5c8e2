"""python -m halftone: 1-bit output equal to the library's, --list, one-line errors with status 2."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from PIL import Image

from colorproc import read_image
from halftone import METHODS, error_diffusion, ordered_dither
from halftone.cli import main


def _grey(tmp_path):
    yy, xx = np.mgrid[:40, :56]
    u8 = ((xx * 4 + yy * 2) % 256).astype(np.uint8)
    path = tmp_path / "in.png"
    Image.fromarray(u8).save(path)
    return path, u8


def test_bilevel_png_and_tiff_match_library(tmp_path, capsys):
    src, u8 = _grey(tmp_path)
    img = read_image(src).pixels
    out = tmp_path / "fs.png"
    assert main([str(src), str(out), "--method", "fs", "--serpentine"]) == 0
    with Image.open(out) as im:
        assert im.mode == "1"
        got = np.asarray(im, dtype=np.float64)
    assert np.array_equal(got, error_diffusion(img, "fs", serpentine=True))
    tif = tmp_path / "o8.tif"
    assert main([str(src), str(tif), "-m", "o8x8"]) == 0
    with Image.open(tif) as im:
        assert im.mode == "1"
        assert np.array_equal(np.asarray(im, dtype=np.float64), ordered_dither(img, "o8x8"))
    assert "wrote" in capsys.readouterr().out


def test_levels_and_rgb(tmp_path):
    rgb = np.random.default_rng(4).integers(0, 256, (20, 30, 3)).astype(np.uint8)
    src = tmp_path / "rgb.png"
    Image.fromarray(rgb).save(src)
    out = tmp_path / "l3.png"
    assert main([str(src), str(out), "--levels", "3", "--linear"]) == 0
    with Image.open(out) as im:
        assert im.mode == "L" and im.size == (30, 20)
        assert set(np.unique(np.asarray(im))) <= {0, 128, 255}


def test_list(capsys):
    # one line per method: its name, what it does, its other names; every other name is the method
    from halftone import dither, method_catalog

    assert main(["--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == METHODS + ["cmyk-am", "cmyk-fm", "cmyk-fm-ed"]
    assert all(len(line.split()) > 3 for line in lines)
    img = np.linspace(0, 1, 64).reshape(8, 8)
    catalog = method_catalog()
    assert [name for name, _, _ in catalog] == METHODS
    for name, text, aliases in catalog:
        assert text and (not aliases or f"(also {', '.join(aliases)})" in lines[METHODS.index(name)])
        for alias in aliases:
            np.testing.assert_array_equal(dither(img, alias), dither(img, name), err_msg=alias)


def test_errors_one_line_exit_2(tmp_path, capsys):
    src, _ = _grey(tmp_path)
    before = src.read_bytes()
    cases = [[str(src), str(src)], [str(tmp_path / "missing.png"), str(tmp_path / "o.png")],
             [str(src), str(tmp_path / "o.png"), "--method", "nope"],
             [str(src), str(tmp_path / "o.png"), "--levels", "1"], [str(src)]]
    for argv in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("halftone: error: ") and err.count("\n") == 1, err
    assert src.read_bytes() == before


def test_module_entry_point(tmp_path):
    r = subprocess.run([sys.executable, "-m", "halftone", "--list"], capture_output=True, text=True,
                       check=False)
    assert r.returncode == 0 and r.stdout.split()[0] == "floyd-steinberg"


def _colour(tmp_path):
    rng = np.random.default_rng(4)
    rgb = (rng.uniform(0, 1, (12, 16, 3)) * 255).astype(np.uint8)
    path = tmp_path / "rgb.png"
    Image.fromarray(rgb).save(path)
    return path


def test_cmyk_am_writes_four_plates_equal_to_the_library(tmp_path, capsys):
    from halftone.press.pipeline import load, separate, upsample
    from halftone.screens import screen_cmyk

    src = _colour(tmp_path)
    out = tmp_path / "plates.tif"
    assert main([str(src), str(out), "--method", "cmyk-am", "--lpi", "150", "--dpi", "1200", "--ppi", "150"]) == 0
    cmyk, _ = separate(load(src), gcr=0.8, ink_limit=3.0)
    expected = screen_cmyk(upsample(cmyk, 1200, 150), 1200, 150, ink=True)
    for k, name in enumerate("CMYK"):
        with Image.open(tmp_path / f"plates-{name}.tif") as im:
            assert im.mode == "1" and im.size == (16 * 8, 12 * 8)
            assert round(float(im.info["dpi"][0])) == 1200
            ink = ~np.asarray(im, dtype=bool)
        np.testing.assert_array_equal(ink, expected[..., k])
    assert "plates-K.tif" in capsys.readouterr().out


def test_cmyk_fm_plates(tmp_path):
    src = _colour(tmp_path)
    assert main([str(src), str(tmp_path / "fm.tif"), "--method", "cmyk-fm", "--dpi", "600", "--ppi", "150"]) == 0
    with Image.open(tmp_path / "fm-Y.tif") as im:
        assert im.mode == "1" and im.size == (64, 48)


def test_cmyk_bad_options_exit_2(tmp_path, capsys):
    src = _colour(tmp_path)
    for extra in (["--angles", "15,75"], ["--gcr", "2"], ["--ink-limit", "0"], ["--lpi", "2000"],
                  ["--spot", "star"]):
        assert main([str(src), str(tmp_path / "p.tif"), "--method", "cmyk-am", *extra]) == 2, extra
    assert main([str(src), str(tmp_path / "p.png"), "--method", "cmyk-am"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 6 and all(line.startswith("halftone: error: ") for line in err)
    assert not list(tmp_path.glob("p-*.tif"))
    assert main(["--list"]) == 0
    assert "cmyk-am" in capsys.readouterr().out


def test_palette_output_is_the_librarys_in_the_palettes_colours(tmp_path, capsys):
    import halftone

    rng = np.random.default_rng(7)
    rgb = (rng.random((30, 40, 3)) * 255).astype(np.uint8)
    src = tmp_path / "in.png"
    Image.fromarray(rgb).save(src)
    pal_img = tmp_path / "pal.png"
    pal = np.array([[0, 0, 0], [255, 255, 255], [200, 30, 30]], np.uint8)
    Image.fromarray(np.repeat(pal[None], 2, axis=0)).save(pal_img)  # each colour twice: taken once, in order
    for spec in ("#000000,#FFFFFF,c81e1e", str(pal_img)):
        out = tmp_path / "eink.png"
        assert main([str(src), str(out), "--palette", spec, "--method", "jjn", "--space", "lab"]) == 0
        got = np.asarray(Image.open(out).convert("RGB"))
        want = halftone.dither(rgb, "jjn", palette=pal, space="lab")
        np.testing.assert_array_equal(got, want)
    capsys.readouterr()
    before = sorted(p.name for p in tmp_path.iterdir())
    for extra, says in ((["--palette", "#000000"], "--palette #000000: palette: expected 2 to"),
                        (["--palette", "nothing.png"], "--palette nothing.png: no such file"),
                        (["--palette", "#000000,#ffffff", "--levels", "3"], "--levels is not taken with --palette"),
                        (["--palette", "#000000,#ffffff", "-m", "zhou-fang"], "chooses its weights by the grey level"),
                        (["--space", "lab"], "--space is for --palette")):
        assert main([str(src), str(tmp_path / "bad.png"), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("halftone: error: ") and says in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
