"""Printer model, print-preview pipeline and its command line."""

import json
import os

import colour
import numpy as np
import pytest
import tifffile

from halftone import screen_cmyk
from halftone.press.pipeline import OUTPUT_FILES, print_preview
from halftone.press.cli import main
from colorproc.cie import D50_XY, lab_d50_to_xyz_d65, xyz_d65_to_lab_d50
from halftone.press.printer import STANDARD_PRIMARIES_LAB, contone_prediction, simulate_print


def _lab_of_linear(lin):
    from colorproc.cie import XYZ_FROM_LINEAR_RGB

    return xyz_d65_to_lab_d50(np.asarray(lin, np.float64) @ XYZ_FROM_LINEAR_RGB.T)


def test_bradford_matches_colour_science():
    for lab in STANDARD_PRIMARIES_LAB.values():
        xyz50 = colour.Lab_to_XYZ(np.array(lab), illuminant=np.array(D50_XY))
        ref = colour.adaptation.chromatic_adaptation_VonKries(
            xyz50, colour.xy_to_XYZ(D50_XY), colour.xy_to_XYZ((0.3127, 0.3290)), transform="Bradford")
        np.testing.assert_allclose(lab_d50_to_xyz_d65(lab), ref, atol=1e-9)


@pytest.mark.parametrize("inks", list(STANDARD_PRIMARIES_LAB))
def test_flat_solids_come_out_as_the_standard(inks):
    plates = np.zeros((24, 24, 4), bool)
    for ch in inks:
        plates[..., "CMYK".index(ch)] = True
    sim = simulate_print(plates, 600, view_ppi=150)
    assert sim.linear_rgb.shape == (6, 6, 3) and sim.linear_rgb.dtype == np.float32
    lab = _lab_of_linear(sim.linear_rgb.reshape(-1, 3))
    de = colour.delta_E(lab, np.array(STANDARD_PRIMARIES_LAB[inks]), method="CIE 2000")
    assert de.max() < 0.5


@pytest.mark.parametrize("cmyk", [(0.2, 0.0, 0.0, 0.0), (0.0, 0.5, 0.0, 0.0), (0.0, 0.0, 0.7, 0.0),
                                  (0.0, 0.0, 0.0, 0.4), (0.3, 0.5, 0.2, 0.0), (0.6, 0.1, 0.4, 0.2),
                                  (0.5, 0.4, 0.3, 0.3)])
def test_screened_patch_averages_to_contone_prediction(cmyk):
    # 1200 dpi, 150 lpi: 8-pixel cells; a 512-pixel patch is 64 cells across, screened far from the
    # patch the overlap is measured on. The four-ink patch is 1.23 dE2000 from Demichel's prediction
    # even at the plates' own coverages (the rosette's C+M+K overlap); the measured overlap fixes it
    from halftone.press.overlap import screen_overlap
    from halftone.press.tone import linearize, tone_curves

    patch = np.full((512, 512, 4), cmyk, np.float32)
    lin = linearize(patch, tone_curves(1200, 150)).astype(np.float32)
    plates = screen_cmyk(lin, 1200, 150, origin=(7001, 3003), ink=True)
    sim = simulate_print(plates, 1200, view_ppi=1200 / 512)  # one output pixel: the whole patch
    assert sim.xyz.shape == (1, 1, 3)
    pred = contone_prediction(np.array(cmyk), overlap=screen_overlap(1200, 150))
    de = colour.delta_E(xyz_d65_to_lab_d50(sim.xyz[0, 0].astype(float)),
                        xyz_d65_to_lab_d50(pred.xyz.astype(float)), method="CIE 2000")
    assert de < 1.0


def _patch_de(cmyk, curves, dpi=600, lpi=100, size=384, overlap=None):
    """dE2000 between a screened + simulated flat patch (pipeline.screen, optionally linearised) and
    the model's contone prediction (``overlap``: None = Demichel); and the plates' mean coverages."""
    from halftone.press.pipeline import screen

    patch = np.broadcast_to(np.array(cmyk, np.float32), (size, size, 4))
    plates = screen(patch, dpi, lpi, curves=curves)
    sim = simulate_print(plates, dpi, view_ppi=dpi / size)
    pred = contone_prediction(np.array(cmyk, np.float64), overlap=overlap)
    de = colour.delta_E(xyz_d65_to_lab_d50(sim.xyz[0, 0].astype(float)),
                        xyz_d65_to_lab_d50(pred.xyz.astype(float)), method="CIE 2000")
    return float(de), plates.reshape(-1, 4).mean(axis=0)


_LEVELS = (0.03, 0.11, 0.2, 0.37, 0.45, 0.5, 0.63, 0.77, 0.9, 0.97)


@pytest.mark.parametrize("plate", range(4))
def test_linearised_single_ink_patches_match_the_prediction(plate):
    # 600 dpi, 100 lpi: 6-pixel cells. Measured max dE2000 before / after
    # linearisation (30 random levels): C 0.007 / 0.005, M 0.014 / 0.007, Y 0.71 / 0.71, K 0.17 / 0.012.
    # The Y plate at
    # 0 degrees is an exact 6 x 6 supercell with 37 levels: half a level (1/72) is its floor.
    from halftone.press.tone import tone_curves

    curves = tone_curves(600, 100)
    before, after = [], []
    for v in _LEVELS:
        cmyk = [0.0] * 4
        cmyk[plate] = v
        before.append(_patch_de(cmyk, None)[0])
        de, cov = _patch_de(cmyk, curves)
        after.append(de)
        if plate == 2:  # printed coverage: the nearest of the 37 levels
            assert cov[2] * 36 == pytest.approx(round(cov[2] * 36), abs=1e-9)
            assert abs(cov[2] - v) <= 0.5 / 36 + 1e-9
        else:
            assert abs(cov[plate] - v) < 2e-3
    assert max(after) < (1.0 if plate == 2 else 0.05)
    if plate == 3:
        assert max(after) < 0.3 * max(before)


def test_linearised_cmy_overprints_match_the_prediction():
    # without K the Demichel model holds for the C 15 / M 75 / Y 0 screens: measured over 30 random
    # CMY patches mean 0.31, max 0.79 dE2000 after linearisation (the Y plate's quantisation)
    from halftone.press.tone import tone_curves

    curves = tone_curves(600, 100)
    rng = np.random.default_rng(4)
    errs = []
    for _ in range(12):
        v = rng.random(4)
        v[3] = 0.0
        errs.append(_patch_de(v, curves)[0])
    assert max(errs) < 1.0


def test_linearised_four_ink_overprints_match_the_prediction():
    # the pipeline's screens and model (pipeline.screen, overlap measured on the same screens):
    # Demichel's products are up to 1.5 dE2000 off the rosette's four-ink patches (measured over 30
    # random patches: mean 0.63, max 1.49, 20 % above 1); out-of-sample patches: tests/halftone/test_overlap.py
    from halftone.press.overlap import screen_overlap
    from halftone.press.tone import tone_curves

    curves = tone_curves(600, 100)
    ov = screen_overlap(600, 100)
    rng = np.random.default_rng(4)
    cmyk = [rng.random(4) for _ in range(12)]
    errs = [_patch_de(v, curves, overlap=ov)[0] for v in cmyk]
    demichel = [_patch_de(v, curves)[0] for v in cmyk]
    assert max(errs) < 1.0 and max(demichel) > 1.0


def test_tone_curves_invert_the_measured_response():
    from halftone.press.tone import tone_curves, tone_response

    curves = tone_curves(600, 100)
    for c in curves:
        assert c.requested[0] == 0.0 and c.requested[-1] == 1.0
        assert c.measured[0] == 0.0 and c.measured[-1] == 1.0
        assert np.all(np.diff(c.measured) >= 0)
        corr = c.correct(np.linspace(0, 1, 101))
        assert corr[0] == 0.0 and corr[-1] == 1.0 and np.all(np.diff(corr) >= 0)
    # the staircase from the pixels' thresholds is what screening each level gives
    levels = np.linspace(0, 1, 33)
    for c in curves:
        np.testing.assert_array_equal(c.response(levels), tone_response(600, 100, c.angle, levels=levels))
    assert len(curves[2].steps) == 36 and all(len(c.steps) == 4096 for c in curves[::3])
    # an independent measurement of the Y plate at the corrected inputs gives the nearest level
    y = curves[2]
    want = np.array([0.1, 0.3, 0.52, 0.71])
    got = tone_response(600, 100, 0.0, levels=y.correct(want))
    np.testing.assert_allclose(got, np.round(want * 36) / 36, atol=1e-12)
    d = curves[3].as_dict()  # K at 45 degrees: measured 0.0026 before, 0.00017 after
    assert d["max_error_after"] < 0.2 * d["max_error_before"] and d["printable_levels"] == 4097


def test_box_filter_non_integer_ratio_keeps_flat_colour():
    plates = np.zeros((30, 30, 4), bool)
    plates[..., 1] = True
    sim = simulate_print(plates, 600, view_ppi=140)
    assert sim.xyz.shape == (7, 7, 3)
    np.testing.assert_allclose(sim.xyz, sim.xyz[0, 0] + 0 * sim.xyz, rtol=1e-5)


def _image(h=24, w=32):
    rng = np.random.default_rng(1)
    img = rng.random((h, w, 3)).astype(np.float32)
    img[:4] = 0.0  # rich black: over the ink limit without GCR
    return img


def test_pipeline_writes_everything(tmp_path):
    out = tmp_path / "out"
    rep = print_preview(_image(), out, dpi=300, lpi=60, ppi=75, gcr=0.2, ink_limit=2.6)
    assert sorted(os.listdir(out)) == sorted(OUTPUT_FILES)
    for n in "CMYK":
        with tifffile.TiffFile(out / f"plate-{n}.tif") as tf:
            page = tf.pages[0]
            assert page.bitspersample == 1 and page.shape == (96, 128)
            assert page.tags["XResolution"].value == (300, 1) and page.tags["YResolution"].value == (300, 1)
        from colorproc import read_image

        data = read_image(out / f"plate-{n}.tif")
        assert data.bit_depth == 1 and data.dpi == (300.0, 300.0)
        assert set(np.unique(data.pixels).tolist()) <= {0.0, 1.0}
    on_disk = json.loads((out / "report.json").read_text())
    for key in ("sizes", "parameters", "ink", "color_error", "time_s"):
        assert key in on_disk and key in rep
    assert rep["ink"]["max_total_percent"] <= 260.0 + 1e-4
    assert rep["ink"]["limit_report"]["pixels_over_limit"] > 0
    assert set(rep["ink"]["area_touched"]) == set("CMYK")
    assert rep["color_error"]["p95"] >= rep["color_error"]["mean"] > 0
    assert rep["sizes"]["preview"] == [24, 32]
    assert rep["parameters"]["separation"] == "model" and rep["parameters"]["intent"] == "relative"
    assert rep["separation"]["method"] == "model" and rep["separation"]["ink_limit_percent"] == 260.0
    assert set(rep["tone_curves"]) == set("CMYK")
    for n, curve in rep["tone_curves"].items():
        assert len(curve["requested"]) == len(curve["measured"]) == len(curve["correction"]) == 257
        assert curve["angle"] == rep["screening"]["plates"][n]["angle_deg"]
    scr = rep["screening"]
    assert scr["ruling_lpi"] == 60.0 and scr["cell_period_device_px"] == 5.0
    assert scr["plates"]["Y"]["kind"] == "supercell" and scr["plates"]["Y"]["tone_levels"] == 26
    assert scr["plates"]["C"]["kind"] == "rotated" and scr["plates"]["C"]["tone_levels"] == 64 * 64 + 1
    for key in ("color_error_per_pixel", "color_error_contone"):
        assert rep[key]["p95"] >= rep[key]["mean"] > 0
    sep = tifffile.imread(out / "separation.tif")
    assert sep.shape == (24, 32, 4)
    assert not [p for p in os.listdir(tmp_path) if p != "out"]


def _smooth_image():
    import skimage.data
    import skimage.transform

    img = skimage.data.astronaut()[::8, ::8].astype(np.float32) / 255
    return skimage.transform.rescale(img, 0.5, channel_axis=2, anti_aliasing=True).astype(np.float32)


def test_model_separation_beats_naive_on_a_photo(tmp_path):
    img = _smooth_image()
    reps = {}
    for sep in ("model", "naive"):
        reps[sep] = print_preview(img, tmp_path / sep, dpi=300, lpi=60, ppi=75, separation=sep)
        assert reps[sep]["parameters"]["separation"] == sep
    for key in ("color_error", "color_error_contone"):
        assert reps["model"][key]["mean"] < 0.8 * reps["naive"][key]["mean"]
    assert reps["naive"]["separation"]["method"] == "naive"


def test_intent_and_linearisation_options(tmp_path):
    img = _smooth_image()[:16, :16]
    a = print_preview(img, tmp_path / "a", dpi=300, lpi=60, ppi=75, intent="absolute", linearize_tone=False)
    assert a["parameters"]["intent"] == "absolute" and a["tone_curves"] is None
    assert a["parameters"]["tone_linearisation"] is False
    r = print_preview(img, tmp_path / "r", dpi=300, lpi=60, ppi=75)
    # absolute keeps the colours themselves; relative maps white to paper
    assert a["color_error"]["mean"] <= r["color_error"]["mean"] + 0.5
    for bad, match in (({"separation": "icc"}, "separation"), ({"intent": "perceptual"}, "intent")):
        with pytest.raises(ValueError, match=match):
            print_preview(img, tmp_path / "x", **bad)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("options", [
    {},  # banded AM
    {"equalize": "yiq"},  # banded, with the first pass
    {"screening": "fm"},  # the whole page, step by step
    {"screening": "fm", "equalize": "lab"},
    {"linearize_tone": False},
])
def test_the_announced_steps_are_the_planned_ones(tmp_path, options):
    """The progress bar's total and labels (planned_steps) are the steps print_preview announces."""
    from halftone.press.options import PressOptions
    from halftone.press.pipeline import planned_steps

    img = _smooth_image()[:16, :16]
    opts = PressOptions(dpi=300, lpi=60, ppi=75, **options)
    seen = []
    print_preview(img, tmp_path / "o", opts, progress=seen.append)
    assert tuple(seen) == planned_steps(img, opts)
    assert seen[0] == "load" and seen[-1] == "write"
    assert planned_steps("demo", opts)[0] == "render"


def test_pipeline_never_overwrites_input(tmp_path):
    from colorproc import write_image
    from colorproc.errors import ImageFileError

    out = tmp_path / "out"
    out.mkdir()
    src = out / "preview.png"
    write_image(src, _image())
    before = src.read_bytes()
    with pytest.raises(ImageFileError):
        print_preview(str(src), out, dpi=300, lpi=60, ppi=75)
    assert src.read_bytes() == before and os.listdir(out) == ["preview.png"]
    assert os.listdir(tmp_path) == ["out"]


def _run(argv, capsys):
    rc = main(argv)
    return rc, capsys.readouterr().err


def test_cli_demo(tmp_path, capsys):
    rc, err = _run(["demo", "-o", str(tmp_path / "d"), "--quiet", "--dpi", "300"], capsys)
    assert rc == 0, err
    assert sorted(os.listdir(tmp_path / "d")) == sorted(OUTPUT_FILES)


def test_cli_separation_options(tmp_path, capsys):
    from colorproc import write_image

    good = tmp_path / "in.png"
    write_image(good, _image())
    rc, err = _run([str(good), "-o", str(tmp_path / "n"), "--quiet", "--dpi", "300", "--lpi", "60",
                    "--ppi", "75", "--separation", "naive", "--intent", "absolute", "--no-linearize"], capsys)
    assert rc == 0, err
    rep = json.loads((tmp_path / "n" / "report.json").read_text())
    assert rep["parameters"]["separation"] == "naive" and rep["tone_curves"] is None


def test_cli_help_mentions_demo(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "still-life" in capsys.readouterr().out


def _bad_cases(tmp_path):
    from colorproc import write_image

    good = tmp_path / "in.png"
    write_image(good, _image())
    corrupt = tmp_path / "bad.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 10)
    afile = tmp_path / "afile"
    afile.write_text("x")
    return {
        "missing": [str(tmp_path / "nope.png")],
        "corrupt": [str(corrupt)],
        "angles": [str(good), "--angles", "15,75,x,45"],
        "angles3": [str(good), "--angles", "15,75,0"],
        "option": [str(good), "--equalize", "foo"],
        "sizes": [str(good), "--dpi", "100", "--ppi", "300"],
        "lpi": [str(good), "--lpi", "1500"],
        "under-file": [str(good), "-o", str(afile / "sub")],
        "no-parent": [str(good), "-o", str(tmp_path / "a" / "b" / "c")],
        "separation": [str(good), "--separation", "icc"],
        "intent": [str(good), "--intent", "perceptual"],
        "gcr": [str(good), "--gcr", "1.5"],
        "ink-limit": [str(good), "--ink-limit", "0"],
        "viewing-distance": [str(good), "--viewing-distance", "10"],
    }


@pytest.mark.parametrize("case", ["missing", "corrupt", "angles", "angles3", "option", "sizes", "lpi",
                                  "under-file", "no-parent", "separation", "intent", "gcr", "ink-limit",
                                  "viewing-distance"])
def test_cli_bad_input_exit_2_nothing_left(tmp_path, capsys, case):
    argv = _bad_cases(tmp_path)[case]
    out = tmp_path / "out"
    if "-o" not in argv:
        argv = argv + ["-o", str(out)]
    before = sorted(os.listdir(tmp_path))
    rc, err = _run(argv + ["--quiet"], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("print-preview: error: ")
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only directories")
def test_cli_unwritable_outdir(tmp_path, capsys):
    from colorproc import write_image

    good = tmp_path / "in.png"
    write_image(good, _image())
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, err = _run([str(good), "-o", str(ro / "out"), "--quiet"], capsys)
        assert rc == 2 and os.listdir(ro) == []
    finally:
        ro.chmod(0o700)


def test_cli_failure_midway_leaves_nothing(tmp_path, capsys, monkeypatch):
    import halftone.press.pipeline as pl
    from colorproc import write_image

    good = tmp_path / "in.png"
    write_image(good, _image())
    calls = []
    real = pl.write_image

    def failing(path, *a, **k):
        calls.append(path)
        if len(calls) == 1:  # the loupe (the banded job streams the other files)
            raise OSError("disk full (simulated)")
        return real(path, *a, **k)

    monkeypatch.setattr(pl, "write_image", failing)
    rc, err = _run([str(good), "-o", str(tmp_path / "out"), "--quiet"], capsys)
    assert rc == 2 and "disk full" in err
    assert sorted(os.listdir(tmp_path)) == ["in.png"]
    monkeypatch.undo()

    def separation_fails(*a, **k):
        raise OSError("no space for the separation (simulated)")

    # the separation written in bands (the banded job) and whole (step by step, a fractional dpi / ppi)
    monkeypatch.setattr(pl, "separation_codes", separation_fails)
    monkeypatch.setattr(pl, "write_separation", separation_fails)
    for extra in ([], ["--dpi", "500"]):
        rc, err = _run([str(good), "-o", str(tmp_path / "out"), "--quiet", *extra], capsys)
        assert rc == 2 and "no space for the separation" in err
        assert sorted(os.listdir(tmp_path)) == ["in.png"]


# ------------------------------------------------------------------------------------------------
# the fused pass, scenes, RAW, compression and batches through the command


def test_fused_plates_equal_the_step_by_step_functions(tmp_path):
    from PIL import Image

    from halftone.press.overlap import screen_overlap
    from halftone.press.pipeline import load, screen, separate
    from halftone.press.tone import tone_curves

    img = _image()
    rep = print_preview(img, tmp_path / "o", dpi=300, lpi=60, ppi=75)
    assert rep["parameters"]["screening_pass"].startswith("banded")
    cmyk, _ = separate(load(img), overlap=screen_overlap(300, 60))
    ref = screen(cmyk, 300, 60, ppi=75, curves=tone_curves(300, 60))
    for i, n in enumerate("CMYK"):
        with Image.open(tmp_path / "o" / f"plate-{n}.tif") as im:
            np.testing.assert_array_equal(~np.asarray(im, dtype=bool), ref[..., i])
        assert rep["ink"]["area_touched"][n] == pytest.approx(float(ref[..., i].mean()), abs=1e-12)
    # a non-integer dpi/ppi runs step by step and says so
    rep2 = print_preview(img, tmp_path / "s", dpi=300, lpi=60, ppi=80)
    assert rep2["parameters"]["screening_pass"] == "step by step"


@pytest.mark.parametrize("compression", ["group4", "packbits", "none"])
def test_plate_compressions_read_back(tmp_path, compression):
    from colorproc import read_image

    print_preview(_image(), tmp_path / compression, dpi=300, lpi=60, ppi=75, plate_compression=compression)
    ref = read_image(tmp_path / compression / "plate-K.tif").pixels
    print_preview(_image(), tmp_path / "d", dpi=300, lpi=60, ppi=75)
    np.testing.assert_array_equal(read_image(tmp_path / "d" / "plate-K.tif").pixels, ref)
    with pytest.raises(ValueError, match="plate_compression"):
        print_preview(_image(), tmp_path / "x", plate_compression="lzw")


def test_scene_inputs(tmp_path, capsys):
    import render3d

    rep = print_preview("cornell-box", tmp_path / "cb", dpi=300, lpi=60, ppi=75, print_width_mm=16.0,
                        render_method="zbuffer")
    assert rep["render"]["method"] == "zbuffer" and rep["sizes"]["image"] == [47, 47]
    assert rep["input"] == "cornell-box"
    scene_file = tmp_path / "cbox.json"
    render3d.save_scene(render3d.scenes.load("cornell-box"), scene_file)
    obj = tmp_path / "tet.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    for src in (scene_file, obj):
        before = src.read_bytes()
        rc, err = _run([str(src), "-o", str(tmp_path / f"{src.stem}-out"), "--quiet", "--dpi", "300", "--lpi",
                        "60", "--ppi", "75", "--print-width", "12"], capsys)
        assert rc == 0, err
        assert src.read_bytes() == before
        assert json.loads((tmp_path / f"{src.stem}-out" / "report.json").read_text())["render"]["width"] == 35
    rc, err = _run(["no-such-scene", "-o", str(tmp_path / "x"), "--quiet"], capsys)
    assert rc == 2 and "not a scene" in err


def test_raw_input(tmp_path, capsys):
    from tests.colorproc.test_io import BLACK, WHITE, _write_dng

    rng = np.random.default_rng(2)
    _write_dng(tmp_path / "shot.dng", rng.integers(BLACK, WHITE + 1, (32, 48), dtype=np.uint16))
    rc, err = _run([str(tmp_path / "shot.dng"), "-o", str(tmp_path / "raw"), "--quiet", "--dpi", "300",
                    "--lpi", "60", "--ppi", "75"], capsys)
    assert rc == 0, err
    assert json.loads((tmp_path / "raw" / "report.json").read_text())["sizes"]["image"][1] > 0


def test_cli_batch(tmp_path, capsys):
    from colorproc import write_image

    folder = tmp_path / "in"
    folder.mkdir()
    for k in range(2):
        write_image(folder / f"p{k}.png", _image())
    (folder / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\nnope")
    args = [str(folder), "--out-dir", str(tmp_path / "out"), "--dpi", "300", "--lpi", "60", "--ppi", "75"]
    rc, err = _run(args + ["--quiet"], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "broken.png" in lines[0] and lines[0].startswith("print-preview: error: ")
    assert (tmp_path / "out" / "p0-preview" / "report.json").exists()
    assert (tmp_path / "out" / "p1-preview" / "plate-K.tif").exists()
    (folder / "broken.png").unlink()
    rc = main(args + ["--no-overwrite"])
    out = capsys.readouterr()
    assert rc == 0 and "2 skipped" in out.out
    rc, err = _run(args + ["-o", str(tmp_path / "x")], capsys)
    assert rc == 2 and "give the batch's folder once" in err and not (tmp_path / "x").exists()
    # -o names a batch's folder as it names one input's
    rc = main([str(folder), "-o", str(tmp_path / "o"), "--dpi", "300", "--lpi", "60", "--ppi", "75", "--quiet"])
    assert rc == 0 and sorted(p.name for p in (tmp_path / "o").glob("*-preview")) == ["p0-preview", "p1-preview"]
    rc, err = _run(args + ["--jobs", "0"], capsys)
    assert rc == 2 and "--jobs" in err


@pytest.mark.parametrize("screening", ["fm", "fm-ed", "o8x8", "floyd-steinberg"])
def test_fm_and_named_screenings(tmp_path, screening, capsys):
    from PIL import Image

    from colorproc import write_image
    from halftone.fm import screen_cmyk_fm
    from halftone.press.overlap import DEMICHEL, fm_overlap
    from halftone.press.pipeline import load, screen_plates, separate, upsample

    img = _image()
    rep = print_preview(img, tmp_path / "o", dpi=300, ppi=75, screening=screening)
    assert rep["tone_curves"] is None and rep["screening"] == {"method": screening}
    # blue-noise FM has thresholds to measure the overlap on; the others are modelled by Demichel
    ov = fm_overlap() if screening == "fm" else DEMICHEL
    assert rep["parameters"]["ink_overlap"] == ov.describe()
    cmyk, _ = separate(load(img), overlap=ov)
    plates = screen_plates(upsample(cmyk, 300, 75), screening)
    if screening == "fm":
        np.testing.assert_array_equal(plates, screen_cmyk_fm(upsample(cmyk, 300, 75), ink=True))
    # FM runs in bands: the plate files hold the whole page's bits
    fm = screening in ("fm", "fm-ed")
    assert rep["parameters"]["screening_pass"] == ("banded (halftone.press.screening)" if fm else "step by step")
    for i, n in enumerate("CMYK"):
        with Image.open(tmp_path / "o" / f"plate-{n}.tif") as im:
            np.testing.assert_array_equal(~np.asarray(im, dtype=bool), plates[..., i])
        assert rep["ink"]["area_touched"][n] == pytest.approx(float(plates[..., i].mean()))
        # the screen keeps each plate's mean ink within a little of the contone's
        assert abs(plates[..., i].mean() - cmyk[..., i].mean()) < 0.03
    good = tmp_path / "in.png"
    write_image(good, img)
    rc, err = _run([str(good), "-o", str(tmp_path / "c"), "--quiet", "--dpi", "300", "--ppi", "75",
                    "--screening", screening], capsys)
    assert rc == 0, err


def test_bad_screening(tmp_path, capsys):
    with pytest.raises(ValueError, match="screening"):
        print_preview(_image(), tmp_path / "x", screening="mezzotint")
    assert not (tmp_path / "x").exists()


def test_ink_statistics_equal_numpy():
    from halftone.press.separation import ink_totals

    def _ink_stats(c):
        st = ink_totals(c)
        return st["mean"], st["max_total"], st["mean_total"]

    cmyk = np.random.default_rng(4).uniform(0, 1, (37, 53, 4)).astype(np.float32)
    means, tmax, tmean = _ink_stats(cmyk)
    total = cmyk.astype(np.float64).sum(axis=-1)
    np.testing.assert_allclose(means, cmyk.astype(np.float64).mean(axis=(0, 1)), rtol=1e-12)
    assert tmax == total.max() and tmean == pytest.approx(total.mean(), rel=1e-12)
    assert _ink_stats(np.zeros((0, 5, 4), np.float32))[1:] == (0.0, 0.0)


def test_colour_error_subsample_is_jittered_not_aliased():
    # a texture of period 3 (as a halftone preview has): every 3rd pixel would see one phase only
    from halftone.press.pipeline import _subsample

    H, W = 600, 900
    tex = np.tile(np.array([0.0, 0.0, 3.0]), (H, W // 3))
    (ys, xs), k = _subsample((H, W), limit=H * W // 9)
    assert k == 3 and ys.shape == (H // 3, W // 3)
    assert np.all(ys // 3 == np.arange(H // 3)[:, None]) and np.all(xs // 3 == np.arange(W // 3)[None, :])
    assert tex[::3, ::3].mean() == 0.0  # the regular grid misses the texture entirely
    assert tex[ys, xs].mean() == pytest.approx(tex.mean(), abs=0.05)
    again, _ = _subsample((H, W), limit=H * W // 9)
    np.testing.assert_array_equal(again[0], ys)  # seeded: the same pixels every run
    assert _subsample((10, 10), limit=1000)[1] == 1


def test_preview_of_flat_colours_keeps_the_colour_with_the_measured_overlap(tmp_path):
    # the whole pipeline on flat in-gamut four-ink colours (600 dpi, 100 lpi, relative intent): the
    # preview, Yule-Nielsen-averaged over the page and mapped back to display white, against the
    # original. Measured with the screens' overlap 0.30, 0.19, 0.22 dE2000; with Demichel's products
    # (whose separation the rosette then prints wrong) 1.53, 0.39, 0.96
    from colorproc.cie import XYZ_FROM_LINEAR_RGB
    from colorproc.io import read_image
    from colorproc.transfer import srgb_to_linear

    from halftone.press.separation import media_relative_xyz

    def lab_of_srgb(rgb):
        return xyz_d65_to_lab_d50(np.asarray(srgb_to_linear(np.asarray(rgb, np.float64))) @ XYZ_FROM_LINEAR_RGB.T)

    got = {"screen": [], "demichel": []}
    for col in [(0.45, 0.35, 0.4), (0.25, 0.2, 0.3), (0.5, 0.45, 0.3)]:
        for ov in got:
            out = tmp_path / f"{ov}-{col[0]}"
            rep = print_preview(np.full((96, 96, 3), col, np.float32), out, overlap=ov, dpi=600, lpi=100)
            assert rep["parameters"]["ink_overlap"]["model"].startswith("measured" if ov == "screen" else "Demichel")
            lin = np.asarray(srgb_to_linear(read_image(out / "preview.png").pixels.astype(np.float64)))
            xyz = np.maximum(lin @ XYZ_FROM_LINEAR_RGB.T, 0.0).reshape(-1, 3)
            page = np.mean(xyz ** (1 / 1.7), axis=0) ** 1.7  # each preview pixel is a YN average of 4 x 4
            got[ov].append(float(colour.delta_E(xyz_d65_to_lab_d50(media_relative_xyz(page)), lab_of_srgb(col),
                                                method="CIE 2000")))
    assert max(got["screen"]) < 0.5
    assert max(got["demichel"]) > 0.9 and np.mean(got["screen"]) < 0.5 * np.mean(got["demichel"])
