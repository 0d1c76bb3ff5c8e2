"""What every command-line tool promises: one line and status 2 for bad input (argparse's errors
included), nothing written when one of several outputs cannot be, the ink limit in percent everywhere,
sizes checked before memory is taken, and SIGTERM cleaned up like Ctrl-C (status 143)."""

from __future__ import annotations

import os
import signal
import stat

import numpy as np
import pytest
from PIL import Image

from colorproc import commands as _cli
from colorproc.cli import main as colorproc_main
from colorproc.io import read_image, write_image
from colorproc.outputs import check_output
from colorproc.errors import ImageFileError
from halftone.cli import main as halftone_main
from halftone.press.cli import main as preview_main
from render3d.cli import main as render3d_main


def _photo(tmp_path, h=24, w=32):
    rng = np.random.default_rng(7)
    rgb = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    path = tmp_path / "photo.png"
    Image.fromarray(rgb).save(path)
    return path, rgb.astype(np.float64) / 255.0


def _call(main, argv, capsys):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _one_line_error(err: str, prog: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: "), err
    return lines[0]


# --- argparse errors: one line, status 2, no usage block --------------------------------------------


@pytest.mark.parametrize("main, prog, argv", [
    (colorproc_main, "colorproc", ["convert", "a.png", "b.png"]),            # --to missing
    (colorproc_main, "colorproc", ["convert", "a.png", "b.png", "--to", "lab", "--bogus"]),
    (colorproc_main, "colorproc", ["frobnicate"]),
    (halftone_main, "halftone", ["a.png", "b.png", "--levels", "two"]),
    (render3d_main, "render3d", ["cornell-box", "-o", "x.png", "--spp", "many"]),
    (preview_main, "print-preview", ["photo.png", "--dpi", "lots"]),
])
def test_option_errors_are_one_line_with_status_2(main, prog, argv, capsys):
    rc, _, err = _call(main, argv, capsys)
    assert rc == 2
    line = _one_line_error(err, prog)
    assert "usage:" not in err and "--help" in line


def test_debug_shows_the_traceback_and_keeps_status_2(tmp_path, capsys):
    rc, _, err = _call(colorproc_main, ["--debug", "convert", tmp_path / "nope.png", tmp_path / "o.png",
                                        "--to", "lab"], capsys)
    assert rc == 2
    assert "Traceback" in err and err.rstrip().splitlines()[-1].startswith("colorproc: error: ")


def test_epilog_has_no_doubled_percent_signs(capsys):
    with pytest.raises(SystemExit):
        colorproc_main(["--help"])
    out = capsys.readouterr().out
    assert "300 % total ink" in out and "%%" not in out


# --- colorproc convert --from undoes the encoding that --to wrote ------------------------------------


@pytest.mark.parametrize("space", ["lab", "yiq", "xyz", "hsi"])
def test_from_space_reads_back_what_to_space_wrote(space, tmp_path, capsys):
    src, rgb = _photo(tmp_path)
    mid, back = tmp_path / f"mid-{space}.png", tmp_path / "back.png"
    assert _call(colorproc_main, ["convert", src, mid, "--to", space, "--quiet"], capsys)[0] == 0
    rc, _, err = _call(colorproc_main, ["convert", mid, back, "--from", space, "--to", "rgb", "--quiet"], capsys)
    assert rc == 0, err
    got = read_image(back).pixels.astype(np.float64)
    # two 16-bit quantisations (of the space's encoded range, then of RGB): well under one 8-bit step.
    # Reading the encoded values as if they were the space's own gives errors near 1 instead.
    assert np.abs(got - rgb).max() < 2e-3


def test_from_space_needs_its_channel_count(tmp_path, capsys):
    grey = tmp_path / "grey.png"
    Image.fromarray(np.full((8, 8), 128, np.uint8)).save(grey)
    rc, _, err = _call(colorproc_main, ["convert", grey, tmp_path / "o.png", "--from", "lab", "--to", "rgb"],
                       capsys)
    assert rc == 2
    assert "needs 3 channels" in _one_line_error(err, "colorproc")


def test_cmyk_to_a_png_names_the_file_and_the_formats(tmp_path, capsys):
    src, _ = _photo(tmp_path)
    rc, _, err = _call(colorproc_main, ["convert", src, tmp_path / "o.png", "--to", "cmyk"], capsys)
    assert rc == 2
    line = _one_line_error(err, "colorproc")
    assert "o.png" in line and ".tif" in line and "mode:" not in line


def test_clipping_warning_names_the_file_once(tmp_path, capsys):
    f = tmp_path / "hot.tif"
    write_image(f, np.full((4, 4, 3), 1.5, np.float32), bit_depth=32)
    rc, _, err = _call(colorproc_main, ["convert", f, tmp_path / "o.png", "--to", "rgb", "--quiet"], capsys)
    assert rc == 0 and "clipped" in err
    assert err.count("o.png") == 1, err


# --- the ink limit is in percent in every command -----------------------------------------------------


def test_ink_limit_percent_helper():
    assert _cli.ink_limit_percent(300) == 3.0
    assert _cli.ink_limit_percent("100") == 1.0
    assert _cli.ink_limit_percent(80) == 0.8
    for bad in (3, "4", 400.5, float("nan"), float("inf"), -300):
        with pytest.raises(_cli.UsageError, match="in percent"):
            _cli.ink_limit_percent(bad)
    with pytest.raises(_cli.UsageError, match="did you mean 300"):
        _cli.ink_limit_percent("3")
    with pytest.raises(_cli.UsageError, match="expected a percentage"):
        _cli.ink_limit_percent("lots")


@pytest.mark.parametrize("main, prog, argv", [
    (colorproc_main, "colorproc", ["convert", "{src}", "{tmp}/o.tif", "--to", "cmyk", "--ink-limit", "3"]),
    (halftone_main, "halftone", ["{src}", "{tmp}/p.tif", "--method", "cmyk-am", "--ink-limit", "3"]),
    (preview_main, "print-preview", ["{src}", "-o", "{tmp}/pv", "--ink-limit", "3", "--quiet"]),
])
def test_a_fraction_given_as_ink_limit_is_refused_in_every_command(main, prog, argv, tmp_path, capsys):
    src, _ = _photo(tmp_path)
    argv = [a.format(src=src, tmp=tmp_path) for a in argv]
    rc, _, err = _call(main, argv, capsys)
    assert rc == 2
    assert "did you mean 300" in _one_line_error(err, prog)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photo.png"]


@pytest.mark.parametrize("main, argv", [(colorproc_main, ["convert", "--help"]), (halftone_main, ["--help"]),
                                        (preview_main, ["--help"])])
def test_every_command_states_the_ink_limit_it_takes(main, argv, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert " ".join(capsys.readouterr().out.split()).count(" ".join(_cli.INK_LIMIT_HELP.split())) == 1
    assert _cli.ink_limit_percent(50) == 0.5  # what the help says is taken: above 4, up to 400
    with pytest.raises(_cli.UsageError):
        _cli.ink_limit_percent(_cli.INK_LIMIT_FLOOR)


def test_no_overwrite_on_one_input_skips_it_and_says_so(tmp_path, capsys):
    src, _ = _photo(tmp_path)
    out = tmp_path / "pv"
    argv = [str(src), "-o", str(out), "--dpi", "300", "--lpi", "60", "--ppi", "75"]
    rc, _, _ = _call(preview_main, argv + ["--quiet"], capsys)
    assert rc == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    rc, said, _ = _call(preview_main, argv + ["--no-overwrite"], capsys)
    assert rc == 0 and said.strip() == f"print-preview: skipped {src}: {out} already holds its outputs (--no-overwrite)"
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    rc, _, err = _call(preview_main, argv + ["--no-overwrite", "--lpi", "0"], capsys)  # options still checked
    assert rc == 2 and "lpi" in err


# --- several outputs: all of them or none --------------------------------------------------------------


def test_check_output_refuses_what_write_image_refuses(tmp_path):
    src, _ = _photo(tmp_path)
    (tmp_path / "d.png").mkdir()
    assert check_output(tmp_path / "new.png") == str(tmp_path / "new.png")
    for path, kw, msg in [(src, {"protect": [src]}, "protected"), (tmp_path / "d.png", {}, "directory"),
                          (src, {"overwrite": False}, "already exists"),
                          (tmp_path / "no" / "x.png", {}, "does not exist")]:
        with pytest.raises(ImageFileError, match=msg):
            check_output(path, **kw)


def test_planes_are_written_all_or_none(tmp_path, capsys):
    src, _ = _photo(tmp_path)
    (tmp_path / "q-b.png").mkdir()
    rc, _, err = _call(colorproc_main, ["convert", src, tmp_path / "q.png", "--to", "lab", "--planes"], capsys)
    assert rc == 2 and "q-b.png" in _one_line_error(err, "colorproc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photo.png", "q-b.png"]


def test_cmyk_plates_are_written_all_or_none(tmp_path, capsys):
    src, _ = _photo(tmp_path)
    (tmp_path / "p-K.tif").mkdir()
    rc, _, err = _call(halftone_main, [src, tmp_path / "p.tif", "--method", "cmyk-am", "--dpi", "300",
                                       "--ppi", "150"], capsys)
    assert rc == 2 and "p-K.tif" in _one_line_error(err, "halftone")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p-K.tif", "photo.png"]


def test_render_buffers_are_checked_before_the_image_is_written(tmp_path, capsys):
    (tmp_path / "b.npz").mkdir()
    rc, _, err = _call(render3d_main, ["cornell-box", "-o", tmp_path / "o.png", "--size", "16",
                                       "--buffers", tmp_path / "b.npz", "--quiet"], capsys)
    line = _one_line_error(err, "render3d")
    assert rc == 2 and "b.npz" in line and ".tmp" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.npz"]


def test_render_buffers_get_the_permissions_of_a_new_file(tmp_path, capsys):
    old = os.umask(0o022)
    try:
        rc, _, err = _call(render3d_main, ["cornell-box", "-o", tmp_path / "o.png", "--size", "16",
                                           "--buffers", tmp_path / "b.npz", "--quiet"], capsys)
    finally:
        os.umask(old)
    assert rc == 0, err
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}
    assert modes == {"o.png": 0o644, "b.npz": 0o644}
    with np.load(tmp_path / "b.npz") as z:
        assert z["primitive_id"].shape == (16, 16)


def test_render_size_error_names_what_was_given(capsys):
    rc, _, err = _call(render3d_main, ["cornell-box", "-o", "x.png", "--size", "0"], capsys)
    line = _one_line_error(err, "render3d")
    assert rc == 2 and "'0'" in line and "0x1" not in line


# --- sizes checked before any memory is taken ----------------------------------------------------------


@pytest.mark.parametrize("argv, limit", [
    (["--dpi", "100000"], "268,435,456"),   # a fractional dpi / ppi: plates held whole
    (["--ppi", "0.5"], "4,294,967,296"),    # screened in bands, but 8.8 G device pixels a plate
])
def test_print_preview_refuses_absurd_plates_at_once(argv, limit, tmp_path, capsys):
    src, _ = _photo(tmp_path, 64, 96)
    rc, _, err = _call(preview_main, [src, "-o", tmp_path / "pv", "--quiet", *argv], capsys)
    line = _one_line_error(err, "print-preview")
    assert rc == 2 and "device pixels per plate" in line and limit in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photo.png"]


def test_print_preview_device_pixel_limit_can_be_raised(tmp_path):
    src, _ = _photo(tmp_path, 8, 8)
    with pytest.raises(ValueError, match="16 x 16 device pixels per plate.*limit of 255"):
        cp_preview(src, tmp_path / "a", max_device_pixels=255)
    report = cp_preview(src, tmp_path / "b", max_device_pixels=256)
    assert report["sizes"]["device"] == [16, 16]
    with pytest.raises(ValueError, match="max_device_pixels"):
        cp_preview(src, tmp_path / "c", max_device_pixels=0)


def cp_preview(src, outdir, **kw):
    from halftone.press.pipeline import print_preview

    return print_preview(src, outdir, dpi=300, ppi=150, lpi=60, linearize_tone=False, **kw)


@pytest.mark.parametrize("dpi", ["1000000", "1e30"])
def test_halftone_cmyk_refuses_absurd_plates_before_upsampling(dpi, tmp_path, capsys):
    src, _ = _photo(tmp_path)
    rc, _, err = _call(halftone_main, [src, tmp_path / "p.tif", "--method", "cmyk-am", "--dpi", dpi], capsys)
    assert rc == 2 and "device pixels per plate" in _one_line_error(err, "halftone")


def test_print_preview_says_what_perceptual_needs(tmp_path, capsys):
    src, _ = _photo(tmp_path)
    rc, _, err = _call(preview_main, [src, "-o", tmp_path / "pv", "--intent", "perceptual", "--quiet"], capsys)
    assert rc == 2 and "needs --profile" in _one_line_error(err, "print-preview")


def test_print_preview_nan_image_names_the_file(tmp_path, capsys):
    f = tmp_path / "nan.tif"
    img = np.full((8, 8, 3), 0.5, np.float32)
    img[2, 3, 1] = np.nan
    import tifffile

    tifffile.imwrite(f, img, photometric="rgb")
    rc, _, err = _call(preview_main, [f, "-o", tmp_path / "pv", "--quiet"], capsys)
    line = _one_line_error(err, "print-preview")
    assert rc == 2 and "nan.tif" in line and "NaN" in line


def test_scene_options_on_a_photo_are_reported_as_ignored(tmp_path, capsys):
    src, _ = _photo(tmp_path, 8, 8)
    rc, _, err = _call(preview_main, [src, "-o", tmp_path / "pv", "--quiet", "--dpi", "300", "--ppi", "150",
                                      "--render-method", "zbuffer"], capsys)
    assert rc == 0, err
    assert "print-preview: warning: --render-method applies to scenes only" in err


# --- SIGTERM is cleaned up as Ctrl-C is ------------------------------------------------------------------


def test_sigterm_runs_the_clean_up_and_exits_143(capsys):
    cleaned = []

    def body(args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler raises at the next bytecode boundary
                pass
            return 0
        finally:
            cleaned.append(True)

    before = signal.getsignal(signal.SIGTERM)
    rc = _cli.run("tool", _cli.Parser(prog="tool"), body, [])
    assert rc == 143 and cleaned == [True]
    assert capsys.readouterr().err.strip() == "tool: terminated"
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_during_print_preview_leaves_nothing_behind(tmp_path, capsys, monkeypatch):
    import halftone.press.pipeline as pipeline

    src, _ = _photo(tmp_path, 8, 8)
    class TerminatedMidway(pipeline.PageScreener):
        def push(self, *args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)
            return super().push(*args, **kwargs)

    monkeypatch.setattr(pipeline, "PageScreener", TerminatedMidway)
    rc, _, err = _call(preview_main, [src, "-o", tmp_path / "pv", "--quiet", "--dpi", "300", "--ppi", "150"],
                       capsys)
    assert rc == 143 and err.strip() == "print-preview: terminated"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photo.png"]


def test_ctrl_c_is_one_line_with_status_130(capsys):
    def body(args):
        raise KeyboardInterrupt

    assert _cli.run("tool", _cli.Parser(prog="tool"), body, []) == 130
    assert capsys.readouterr().err.strip() == "tool: interrupted"


def test_internal_errors_say_so_with_status_1(capsys):
    def body(args):
        raise ZeroDivisionError("boom")

    assert _cli.run("tool", _cli.Parser(prog="tool"), body, []) == 1
    assert capsys.readouterr().err == "tool: internal error: ZeroDivisionError: boom\n"
    parser = _cli.Parser(prog="tool")
    parser.add_argument("--debug", action="store_true")
    assert _cli.run("tool", parser, body, []) == 1
    assert "boom (run with --debug for the traceback)" in capsys.readouterr().err
    assert _cli.run("tool", parser, body, ["--debug"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: boom" in err


# --- staged outputs: a failure part-way leaves the earlier files as they were ------------------------


def test_staged_outputs_commit_all_or_leave_everything_as_it_was(tmp_path):
    from colorproc.outputs import staged_outputs

    names = [tmp_path / f"p-{c}.png" for c in "CMY"]
    for n in names:  # a previous run's files
        write_image(n, np.zeros((2, 2)))
    old = {n: n.read_bytes() for n in names}
    with pytest.raises(OSError, match="disk full"):
        with staged_outputs(names) as tmp:
            write_image(tmp[str(names[0])], np.ones((2, 2)))
            write_image(tmp[str(names[1])], np.ones((2, 2)))
            raise OSError("disk full")
    assert {n: n.read_bytes() for n in names} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p-C.png", "p-M.png", "p-Y.png"]
    with staged_outputs(names) as tmp:
        for n in names:
            write_image(tmp[str(n)], np.ones((2, 2)))
    assert all(read_image(n).pixels.min() == 1 for n in names)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p-C.png", "p-M.png", "p-Y.png"]
    with pytest.raises(ImageFileError, match="the same file"):
        with staged_outputs([names[0], tmp_path / "." / "p-C.png"]):
            pass


def test_planes_failing_part_way_keep_the_previous_planes(tmp_path, capsys, monkeypatch):
    import colorproc.io as cio

    src, _ = _photo(tmp_path)
    for c in "Lab":
        write_image(tmp_path / f"q-{c}.png", np.zeros((2, 2)))
    old = {p.name: p.read_bytes() for p in tmp_path.glob("q-*.png")}
    real, calls = cio.write_image, []

    def fail_third(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 3:
            raise ImageFileError(path, "could not be written (No space left on device)")
        return real(path, *args, **kwargs)

    monkeypatch.setattr(cio, "write_image", fail_third)
    rc, _, err = _call(colorproc_main, ["convert", src, tmp_path / "q.png", "--to", "lab", "--planes"], capsys)
    line = _one_line_error(err, "colorproc")
    assert rc == 2 and "q-b.png" in line and ".tmp" not in line
    assert {p.name: p.read_bytes() for p in tmp_path.glob("q-*.png")} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photo.png", "q-L.png", "q-a.png", "q-b.png"]


def test_from_space_takes_float_tiffs_as_stored_values(tmp_path, capsys):
    import tifffile

    lab = np.array([[[50.0, 10.0, -10.0]]] * 2)
    want = cp_convert(lab, "lab", "rgb")
    for dtype in (np.float16, np.float32):
        f = tmp_path / f"lab-{np.dtype(dtype).name}.tif"
        tifffile.imwrite(f, lab.astype(dtype), photometric="rgb")
        out = tmp_path / f"rgb-{np.dtype(dtype).name}.tif"
        rc, _, err = _call(colorproc_main, ["convert", f, out, "--from", "lab", "--to", "rgb", "--float",
                                            "--quiet"], capsys)
        assert rc == 0, err
        assert np.abs(tifffile.imread(out) - want).max() < 2e-3  # float16 storage of L*, a*, b*


def cp_convert(*args):
    import colorproc

    return colorproc.convert(*args)


# --- stopping: the batch's pool, and a second SIGTERM -----------------------------------------------------


def _nap(seconds):
    import time

    time.sleep(seconds)
    return seconds


def test_stop_pool_cancels_the_queue_instead_of_running_it():
    import multiprocessing as mp
    import time
    from concurrent.futures import ProcessPoolExecutor

    from halftone.press.batch import _stop_pool

    pool = ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("fork"))
    futures = [pool.submit(_nap, 1.0) for _ in range(8)]
    futures[0].result()  # the workers are up and busy
    t0 = time.monotonic()
    _stop_pool(pool, grace_s=5.0)
    assert time.monotonic() - t0 < 4.0  # the queue held 6 more seconds of work on 2 workers
    ran = [f for f in futures if f.done() and not f.cancelled() and f.exception() is None]
    assert len(ran) <= 3  # the first, and at most the two running when the pool was stopped


def test_a_second_sigterm_ends_the_process_at_once(tmp_path):
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent("""
        import os, signal, time
        from colorproc import commands as _cli

        def body(args):
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(1000):
                    pass
            finally:
                os.kill(os.getpid(), signal.SIGTERM)  # during the clean-up
                time.sleep(5)
                print("clean-up finished")

        raise SystemExit(_cli.run("tool", _cli.Parser(prog="tool"), body, []))
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert res.returncode == -signal.SIGTERM, (res.returncode, res.stdout, res.stderr)
    assert "clean-up finished" not in res.stdout


def test_float_lab_is_a_cielab_tiff_and_reads_back_as_lab(tmp_path, capsys):
    import tifffile

    src, rgb = _photo(tmp_path)
    lab = tmp_path / "lab.tif"
    assert _call(colorproc_main, ["convert", src, lab, "--to", "lab", "--float", "--quiet"], capsys)[0] == 0
    with tifffile.TiffFile(lab) as tf:
        assert tf.pages[0].photometric == 8 and tf.pages[0].sampleformat == 3  # CIELab, float
    data = read_image(lab)
    assert data.layout == "lab" and data.encoding == "cielab" and data.float_samples
    back = tmp_path / "back.tif"
    rc, _, err = _call(colorproc_main, ["convert", lab, back, "--to", "rgb", "--float", "--quiet"], capsys)
    assert rc == 0, err
    assert np.abs(tifffile.imread(back) - rgb).max() < 1e-5  # float32 storage
    rc, _, err = _call(colorproc_main, ["equalize", lab, tmp_path / "eq.png"], capsys)
    assert rc == 2 and "LAB" in _one_line_error(err, "colorproc")


def test_staged_outputs_put_back_what_a_failed_rename_part_way_replaced(tmp_path, monkeypatch):
    from colorproc.outputs import staged_outputs

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    b.write_text("old b")
    real, renames = os.replace, []

    def failing_second(src, dst):
        if str(src).endswith(".tmp.txt"):
            renames.append(dst)
            if len(renames) == 2:
                raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", failing_second)
    with pytest.raises(ImageFileError, match="b.txt: could not be written"):
        with staged_outputs([a, b]) as tmp:
            for name in (a, b):
                with open(tmp[str(name)], "w") as f:
                    f.write("new")
    assert len(renames) == 2  # a was replaced, then b failed
    assert a.read_text() == "old a" and b.read_text() == "old b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]  # no .tmp, no .bak left
    # a target that turned into a folder meanwhile: refused before anything is replaced
    monkeypatch.setattr(os, "replace", real)
    with pytest.raises(ImageFileError, match="b.txt"):
        with staged_outputs([a, b]) as tmp:
            b.unlink()
            b.mkdir()
    assert a.read_text() == "old a"


def test_staged_outputs_give_new_files_the_umask_mode(tmp_path):
    from colorproc.outputs import staged_outputs

    old = os.umask(0o027)
    try:
        with staged_outputs([tmp_path / "n.txt"]) as tmp:
            with open(tmp[str(tmp_path / "n.txt")], "w") as f:
                f.write("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "n.txt").stat().st_mode) == 0o640


# --- one version, four console scripts ---------------------------------------------------------------


@pytest.mark.parametrize("main, prog", [(colorproc_main, "colorproc"), (halftone_main, "halftone"),
                                        (render3d_main, "render3d"), (preview_main, "print-preview")])
def test_every_command_says_its_version(main, prog, capsys):
    import colorproc

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"{prog} (printkit) {colorproc.__version__}"


def test_the_version_is_written_once_and_every_command_is_a_console_script():
    import tomllib
    from importlib.metadata import version
    from pathlib import Path

    import colorproc
    import halftone
    import render3d

    meta = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    assert "version" in meta["dynamic"] and "version" not in meta
    assert colorproc.__version__ == halftone.__version__ == render3d.__version__ == version("printkit")
    assert sorted(meta["scripts"]) == ["colorproc", "halftone", "print-preview", "render3d"]


@pytest.mark.parametrize("main, argv", [(colorproc_main, []), (colorproc_main, ["convert"]),
                                        (colorproc_main, ["equalize"]), (halftone_main, []),
                                        (render3d_main, []), (preview_main, [])])
def test_every_help_has_examples_and_no_markup(main, argv, capsys):
    with pytest.raises(SystemExit) as done:
        main([*argv, "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text or "example:" in text, text[-400:]
    for markup in ("``", ":func:", ":class:", ":data:", ":mod:"):
        assert markup not in text, markup


@pytest.mark.parametrize("main, argv", [(colorproc_main, ["convert", "{src}", "-o", "{out}.tif", "--to", "lab"]),
                                        (colorproc_main, ["equalize", "-o", "{out}.png", "{src}"]),
                                        (colorproc_main, ["equalize", "--demo", "-o", "{out}.png"]),
                                        (halftone_main, ["{src}", "-o", "{out}.png", "--method", "bayer4"])])
def test_every_command_names_its_output_with_o(main, argv, tmp_path, capsys):
    # -o OUT wherever a positional OUT is taken; both at once is one line and status 2
    src, _ = _photo(tmp_path)
    args = [a.format(src=src, out=tmp_path / "written") for a in argv]
    quiet = ["--quiet"] if main is colorproc_main else []
    assert main([*args, *quiet]) == 0, capsys.readouterr().err
    assert [p.name for p in tmp_path.glob("written*")] == [os.path.basename(args[args.index("-o") + 1])]
    capsys.readouterr()
    if "--demo" in args:
        return
    at = args.index(str(src)) + 1  # IN OUT -o OUT
    assert main([*args[:at], str(tmp_path / "other.png"), *args[at:], *quiet]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give the output once" in err, err
    assert not (tmp_path / "other.png").exists()


def test_one_set_of_print_defaults(tmp_path, capsys):
    # print-preview, halftone's cmyk-* methods, the print options and colorproc's CMYK take theirs
    # from colorproc.commands.PRINT_DEFAULTS
    from colorproc.commands import PRINT_DEFAULTS
    from halftone.cli import _parser as halftone_parser
    from halftone.press.cli import _parser as preview_parser
    from halftone.press.options import PressOptions

    d = PRINT_DEFAULTS
    pp = preview_parser().parse_args(["x.png"])
    ht = halftone_parser().parse_args(["x.png", "y.tif"])
    opts = PressOptions()
    for args in (pp, ht):
        assert (args.dpi, args.lpi, args.gcr, args.ink_limit) == (d["dpi"], d["lpi"], d["gcr"], d["ink_limit_percent"])
    assert (opts.dpi, opts.lpi, opts.ppi, opts.gcr) == (d["dpi"], d["lpi"], d["ppi"], d["gcr"])
    assert opts.ink_limit * 100 == d["ink_limit_percent"]
    assert pp.ppi is None and ht.ppi is None  # both: the file's resolution tag, else d["ppi"] (input_ppi)
    src, _ = _photo(tmp_path)
    a, b = tmp_path / "a.tif", tmp_path / "b.tif"
    assert colorproc_main(["convert", str(src), str(a), "--to", "cmyk", "--quiet"]) == 0
    assert colorproc_main(["convert", str(src), str(b), "--to", "cmyk", "--gcr", "0.8", "--ink-limit", "300",
                           "--quiet"]) == 0
    np.testing.assert_array_equal(read_image(a).pixels, read_image(b).pixels)


def test_minus_reads_standard_input_and_writes_standard_output(tmp_path):
    # IN and OUT '-' are the standard streams: the same bytes as through files, piped from one
    # command into the next; empty input and a many-file output through '-' are one line, status 2
    import subprocess
    import sys

    from tests.helpers import child_env

    src, _ = _photo(tmp_path)
    data = src.read_bytes()

    def command(module, *argv, stdin=b""):
        return subprocess.run([sys.executable, "-m", module, *argv], input=stdin, capture_output=True,
                              env=child_env(), cwd=tmp_path, timeout=300)

    piped = command("colorproc", "convert", "-", "-o", "-", "--to", "hsi", stdin=data)
    assert piped.returncode == 0 and piped.stderr == b"", piped.stderr
    assert command("colorproc", "convert", str(src), str(tmp_path / "f.png"), "--to", "hsi").returncode == 0
    (tmp_path / "p.png").write_bytes(piped.stdout)
    np.testing.assert_array_equal(read_image(tmp_path / "p.png").pixels, read_image(tmp_path / "f.png").pixels)
    dots = command("halftone", "-", "-", "--method", "bayer4", stdin=command("colorproc", "equalize", "-", "-",
                                                                           stdin=data).stdout)
    assert dots.returncode == 0 and dots.stdout.startswith(b"\x89PNG")
    for argv, says in ((("colorproc", "convert", "-", "x.png", "--to", "hsi"), b"<stdin>: no image data"),
                       (("halftone", str(src), "-", "--method", "cmyk-am"), b"four plate files")):
        bad = command(*argv)
        assert bad.returncode == 2 and bad.stdout == b"" and bad.stderr.count(b"\n") == 1 and says in bad.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "p.png", "photo.png"]


def test_both_packages_give_their_method_catalog_at_the_top():
    """``halftone.method_catalog()`` and ``render3d.method_catalog()``: the same kind of rows, every
    method once; ``render3d.tonemap`` is reachable from ``import render3d`` as its docstring says."""
    import halftone
    import render3d

    names = [name for name, _, _ in render3d.method_catalog()]
    assert names == ["auto", *render3d.render_methods()]
    assert [name for name, _, _ in halftone.method_catalog()] == halftone.METHODS
    for rows in (render3d.method_catalog(), halftone.method_catalog()):
        assert all(isinstance(text, str) and text and "--" not in text for _, text, _ in rows)
    assert callable(render3d.tonemap.auto_exposure)
