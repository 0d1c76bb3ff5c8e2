"""The print job's options are checked once, when made, and the stages compose into print_preview."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from halftone.press.options import MAX_BANDED_PIXELS, MAX_WHOLE_PIXELS, PressOptions
from halftone.press.pipeline import (check_page, compare, equalise, load_source, loupe, print_preview,
                                     separate_page, screen_page, tone_stage, view_page)


@pytest.mark.parametrize("field, value, message", [
    ("dpi", 0, "dpi and ppi must be positive"),
    ("ppi", 2400, r"ppi \(2400.0\) must not exceed the device dpi"),
    ("lpi", 1200, r"lpi must be in \(0, dpi\)"),
    ("gcr", 1.5, r"gcr: expected a value in \[0, 1\]"),
    ("gcr", "much", "gcr: expected a number"),
    ("ink_limit", 300, r"ink_limit: expected a total ink in \(0, 4\]"),
    ("yn_n", 0.5, "yn_n: expected a Yule-Nielsen exponent >= 1"),
    ("equalize", "rgb", "equalize: expected one of yiq, hsi, lab"),
    ("loupe_size", 0, "loupe_size: expected an integer from 1 to 4096"),
    ("loupe_zoom", 2.5, "loupe_zoom: expected an integer from 1 to 64"),
    ("separation", "magic", "separation: expected one of model, naive"),
    ("intent", "perceptual", "intent: expected one of relative, absolute"),
    ("overlap", "random", "overlap: expected one of screen, demichel"),
    ("screening", "nonsense", "screening: expected am, fm, fm-ed or a halftone method"),
    ("plate_compression", "lzw", "plate_compression: expected one of deflate"),
    ("max_device_pixels", 0, "max_device_pixels: expected a positive integer or None"),
    ("print_width_mm", -5, "print width must be a positive number of millimetres"),
    ("max_memory", "lots", "max_memory: expected a positive number of bytes"),
    ("spot", "bogus", "spot: expected one of round"),
    ("spot", ("round",) * 3, "spot: expected a spot shape or 4 of them"),
    ("angles", (15, 75), "angles: expected 4 finite screen angles"),
    ("angles", "abc", "angles: expected 4 finite screen angles"),
    ("linearize_tone", "no", "linearize_tone: expected True or False"),
    ("black_point_compensation", True, "black-point compensation applies to an ICC separation"),
])
def test_each_bad_option_is_refused_when_the_options_are_made(field, value, message):
    with pytest.raises((ValueError, TypeError), match=message):
        PressOptions(**{field: value})


def test_options_are_canonical_and_derived_values_follow():
    opts = PressOptions(dpi=1200, lpi=150, ppi=300, screening="Stochastic", intent=" Relative ", overlap="SCREEN")
    assert (opts.dpi, opts.ppi, opts.lpi) == (1200.0, 300.0, 150.0)
    assert (opts.screening, opts.intent, opts.overlap) == ("fm", "relative", "screen")
    assert opts.banded and opts.device_limit() == MAX_BANDED_PIXELS  # FM runs in bands, as AM does
    named = opts.replace(screening="floyd-steinberg")
    assert not named.banded and named.device_limit() == MAX_WHOLE_PIXELS
    am = opts.replace(screening="am")
    assert am.banded and am.factor == 4.0 and am.device_limit() == MAX_BANDED_PIXELS
    assert PressOptions(dpi=1000, ppi=300).banded is False  # a fractional dpi / ppi is screened whole
    with pytest.raises(ValueError, match="gcr"):
        am.replace(gcr=2)  # a copy is checked like a new one
    assert "dpi" in PressOptions.names() and len(PressOptions.names()) == 27


def test_print_preview_checks_the_options_before_it_renders(tmp_path, monkeypatch):
    import halftone.press.scene_input as scene_input

    def render_scene(*args, **kwargs):
        raise AssertionError("rendered before the options were checked")

    monkeypatch.setattr(scene_input, "render_scene", render_scene)
    with pytest.raises(ValueError, match="gcr"):
        print_preview("demo", tmp_path / "out", gcr=7)
    with pytest.raises(TypeError, match="not both"):
        print_preview("demo", tmp_path / "out", PressOptions(), dpi=300)
    with pytest.raises(TypeError, match="unexpected keyword"):
        print_preview("demo", tmp_path / "out", dots_per_inch=300)
    assert list(tmp_path.iterdir()) == []


def test_a_batch_refuses_a_bad_option_before_reading_any_input(tmp_path):
    from halftone.press.batch import run_batch

    with pytest.raises(ValueError, match="lpi"):
        run_batch([tmp_path / "absent.png"], tmp_path / "out", lpi=-1)
    assert list(tmp_path.iterdir()) == []


def _photo():
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:24, 0:32] / 32.0
    img = np.stack([x, y, 0.5 * (x + y)], axis=-1) + 0.05 * rng.random((24, 32, 3))
    return np.clip(img, 0, 1).astype(np.float32)


@pytest.mark.parametrize("screening, equalize", [("am", None), ("am", "yiq"), ("fm", None), ("fm-ed", None),
                                                  ("floyd-steinberg", None)])
def test_stages_composed_by_hand_give_print_previews_outputs(tmp_path, screening, equalize):
    # a script composing the whole-page stages gets the same plates, preview and colour error as
    # print_preview, which runs AM and FM jobs over bands of rows (the equalisation in two passes)
    from colorproc import read_image

    opts = PressOptions(dpi=600, lpi=100, ppi=150, screening=screening, equalize=equalize)
    report = print_preview(_photo(), tmp_path / "pp", opts)
    source = load_source(_photo(), opts)
    check_page(source.original.shape, opts)
    rgb = equalise(source.original, opts)
    separated = separate_page(rgb, opts)
    folder = tmp_path / "by-hand"
    folder.mkdir()
    with ThreadPoolExecutor(2) as pool:
        screened = screen_page(separated.cmyk, opts, tone_stage(opts), separated.primaries, folder, pool)
    preview = read_image(tmp_path / "pp" / "preview.png").pixels  # 8 bits of the same print, as seen
    by_hand, viewing = view_page(rgb, screened, opts, separated.primaries)
    np.testing.assert_allclose(by_hand, preview, atol=0.51 / 255)
    errors = compare(source.original, rgb, screened, separated, opts, viewing=viewing)
    for key, name in (("scielab", "color_error"), ("preview", "color_error_per_pixel"),
                      ("contone", "color_error_contone")):
        assert float(errors[key].mean()) == pytest.approx(report[name]["mean"], abs=1e-12)
        assert float(errors[key].max()) == report[name]["max"]
    from colorproc import read_image as _read
    np.testing.assert_array_equal(
        _read(tmp_path / "pp" / "separation.tif").pixels.shape[:2], separated.cmyk.shape[:2])
    loupe_image = loupe(screened, opts, separated.primaries)
    assert list(loupe_image.shape[:2]) == report["sizes"]["loupe"]
    if opts.banded:  # the banded stage wrote its plates into the folder as it screened
        for n in "CMYK":
            ours = read_image(folder / f"plate-{n}.tif").pixels
            theirs = read_image(tmp_path / "pp" / f"plate-{n}.tif").pixels
            np.testing.assert_array_equal(ours, theirs)
    else:
        assert screened.plates is not None and screened.plates.shape[:2] == tuple(report["sizes"]["device"])
    saved = json.loads((tmp_path / "pp" / "report.json").read_text())
    assert saved["parameters"]["screening_pass"] == ("banded (halftone.press.screening)" if opts.banded
                                                     else "step by step")
    assert opts.banded == (screening != "floyd-steinberg")


def test_a_job_over_its_memory_limit_is_refused_before_it_starts(tmp_path, monkeypatch):
    from colorproc.memory import MemoryLimitError
    from halftone.press.pipeline import estimate_memory

    opts = PressOptions(dpi=600, lpi=100, ppi=150)
    # the estimate of a banded job follows the band's width, not the page's height
    assert estimate_memory((100_000, 2480), opts, held=False) == estimate_memory((1000, 2480), opts, held=False)
    assert estimate_memory((1000, 4960), opts, held=False) > estimate_memory((1000, 2480), opts, held=False)
    g4 = opts.replace(plate_compression="group4")  # its plates are coded whole
    assert estimate_memory((10_000, 2480), g4, held=False) > estimate_memory((10_000, 2480), opts, held=False) + 10**8
    named = opts.replace(screening="floyd-steinberg")  # held whole
    assert estimate_memory((1000, 1000), named, held=True) > 16 * 1000 * 1000 * 30  # 16 device pixels a pixel
    fm = opts.replace(screening="fm")  # in bands: more than AM's bands, far less than the page
    assert estimate_memory((10_000, 2480), opts, held=False) < estimate_memory((10_000, 2480), fm, held=False) \
        < estimate_memory((10_000, 2480), named, held=False) / 20

    import halftone.press.pipeline as pipeline

    def never(*args, **kwargs):
        raise AssertionError("a stage ran")

    monkeypatch.setattr(pipeline, "separate_page", never)
    monkeypatch.setattr(pipeline, "stream_page", never)
    with pytest.raises(MemoryLimitError, match=r"needs about .* MiB of memory, more than the limit of 1 MiB"):
        print_preview(_photo(), tmp_path / "out", max_memory="1M")
    with pytest.raises(MemoryLimitError, match="held whole.*run in bands"):
        print_preview(_photo(), tmp_path / "out", screening="floyd-steinberg", max_memory="2M")
    assert list(tmp_path.iterdir()) == []


def test_the_command_refuses_it_in_one_line_without_taking_the_memory(tmp_path):
    import subprocess
    import sys

    from colorproc import write_image

    src = tmp_path / "big.png"
    write_image(src, np.zeros((1500, 2000, 3), np.uint8))  # held whole at 8 device pixels a pixel: about 6 GB
    code = ("import resource, subprocess, sys\n"
            "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
            "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
            "sys.stderr.write(p.stderr)\n")
    out = subprocess.run([sys.executable, "-c", code, sys.executable, "-m", "halftone.press.cli", str(src),
                          "-o", str(tmp_path / "out"), "--screening", "floyd-steinberg", "--dpi", "1200", "--ppi", "150",
                          "--max-memory", "1G", "--quiet"], capture_output=True, text=True, timeout=300)
    rc, peak_kib = (int(v) for v in out.stdout.split())
    assert rc == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("print-preview: error: ") and "more than the limit of 1.0 GiB" in lines[0]
    assert peak_kib < 600 * 1024  # refused from the estimate: the 6 GB were never taken
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.png"]


@pytest.mark.parametrize("screening", ["fm", "am"])
def test_a_page_decoded_whole_is_checked_from_its_header_first(tmp_path, monkeypatch, screening):
    import halftone.press.pipeline as pipeline
    from colorproc import write_image
    from colorproc.memory import MemoryLimitError

    src = tmp_path / "page.bmp"  # BMP: decoded whole in every screening
    write_image(src, np.zeros((300, 400, 3), np.uint8))

    def never(*args, **kwargs):
        raise AssertionError("the page was decoded before its memory was checked")

    monkeypatch.setattr(pipeline, "load", never)
    with pytest.raises(MemoryLimitError, match="a 400 x 300 page"):
        print_preview(str(src), tmp_path / "out", screening=screening, max_memory="1M")


def test_the_input_resolution_comes_from_the_file_when_it_is_a_prints(tmp_path, capsys):
    # print-preview and the halftone command agree: a file tagged 300 dpi prints at 300 ppi, one
    # tagged 72 (a screen's) at the default 150, and --ppi decides over both
    import tifffile

    from colorproc import write_image
    from halftone.cli import main as halftone_main
    from halftone.press.cli import main as preview_main

    img = _photo()  # 24 x 32
    write_image(tmp_path / "print.png", img, bit_depth=8, dpi=300)
    write_image(tmp_path / "screen.jpg", img, dpi=72)
    for name, ppi, says in (("print.png", 300.0, "the file's resolution"),
                            ("screen.jpg", 150.0, "the file says 72 dpi, a screen's resolution")):
        out = tmp_path / f"pp-{name}"
        assert preview_main([str(tmp_path / name), "-o", str(out), "--dpi", "600", "--lpi", "100", "--quiet"]) == 0
        rep = json.loads((out / "report.json").read_text())
        assert rep["parameters"]["ppi"] == ppi and says in rep["parameters"]["ppi_source"]
        assert rep["sizes"]["print_mm"] == [round(25.4 * 24 / ppi, 2), round(25.4 * 32 / ppi, 2)]
        assert halftone_main([str(tmp_path / name), "-o", str(tmp_path / f"h-{name}.tif"), "--method", "cmyk-am",
                              "--dpi", "600", "--lpi", "100"]) == 0
        plate = tifffile.imread(tmp_path / f"h-{name}-C.tif")
        assert list(plate.shape[:2]) == rep["sizes"]["device"]
    out = tmp_path / "given"
    assert preview_main([str(tmp_path / "print.png"), "-o", str(out), "--ppi", "200", "--dpi", "600", "--lpi", "100",
                         "--quiet"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["parameters"]["ppi"] == 200.0 and rep["parameters"]["ppi_source"] == "given"
    capsys.readouterr()
    write_image(tmp_path / "fine.png", img, bit_depth=8, dpi=2400)
    assert preview_main([str(tmp_path / "fine.png"), "-o", str(tmp_path / "fine"), "--dpi", "600", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the file's resolution is 2400, more than the device's 600 dpi" in err[0]
    assert not (tmp_path / "fine").exists()


def test_input_ppi_and_the_resolution_tag(tmp_path):
    from colorproc import write_image
    from colorproc.commands import MIN_PRINT_PPI, input_ppi
    from colorproc.io import image_resolution

    assert input_ppi(220, (300, 300)) == (220.0, "given")
    assert input_ppi(None, (299.9994, 299.9994))[0] == 300.0  # PNG's pixels per metre
    assert input_ppi(None, (96, 96))[0] == 150.0 and input_ppi(None, None)[0] == 150.0
    assert input_ppi(None, (MIN_PRINT_PPI, 50))[0] == MIN_PRINT_PPI
    img = _photo()
    write_image(tmp_path / "a.png", img, bit_depth=8, dpi=300)
    write_image(tmp_path / "b.tif", img, bit_depth=16, dpi=(240, 240))
    write_image(tmp_path / "c.png", img, bit_depth=8)
    (tmp_path / "d.png").write_bytes(b"\\x89PNG\\r\\n\\x1a\\n" + b"junk" * 8)
    assert image_resolution(tmp_path / "a.png") == (300.0, 300.0)
    assert image_resolution(tmp_path / "b.tif") == (240.0, 240.0)
    assert image_resolution(tmp_path / "c.png") is None
    assert image_resolution(tmp_path / "d.png") is None and image_resolution(tmp_path / "absent.png") is None
