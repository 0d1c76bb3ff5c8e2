"""The colorproc command line: conversions written as documented, one-line errors, exit status 2."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import tifffile

import colorproc as cp
from colorproc.cli import ENCODED_RANGES, decode_channels, encode_channels, main
from colorproc.io import read_image, write_image


@pytest.fixture()
def photo(tmp_path):
    rng = np.random.default_rng(0)
    img = rng.random((24, 32, 3))
    path = tmp_path / "photo.png"
    write_image(path, img, bit_depth=16)
    return path, read_image(path).pixels.astype(np.float64)


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_convert_to_hsi_png16_round_trips_within_quantisation(photo, tmp_path, capsys):
    src, rgb = photo
    out = tmp_path / "hsi.png"
    code, stdout, _ = run(["convert", src, out, "--to", "hsi"], capsys)
    assert code == 0 and "wrote" in stdout
    hsi = read_image(out).pixels.astype(np.float64)
    assert np.abs(hsi - cp.rgb_to_hsi(rgb)).max() <= 0.5 / 65535 + 1e-7


@pytest.mark.parametrize("space", ["yiq", "lab", "xyz", "xyy", "cmy", "linear_rgb"])
def test_convert_encodings_are_the_documented_ones(photo, tmp_path, capsys, space):
    src, rgb = photo
    out = tmp_path / f"{space}.png"
    assert run(["convert", src, out, "--to", space], capsys)[0] == 0
    values = decode_channels(read_image(out).pixels.astype(np.float64), space)
    expected = cp.convert(rgb, "rgb", space)
    span = np.array([hi - lo for lo, hi in ENCODED_RANGES[space]])
    # 16-bit quantisation of the encoded range, plus float32 arithmetic (Lab: 1.2e-4, see test_conversions)
    assert np.all(np.abs(values - expected).max(axis=(0, 1)) <= span * (0.5 / 65535) + 1.2e-4)


def test_convert_float_tiff_is_exact(photo, tmp_path, capsys):
    src, rgb = photo
    out = tmp_path / "lab.tif"
    assert run(["convert", src, out, "--to", "lab", "--float"], capsys)[0] == 0
    stored = tifffile.imread(out)
    assert stored.dtype == np.float32
    assert np.abs(stored - cp.rgb_to_lab(rgb)).max() < 1e-4  # float32 storage of values up to 100


def test_convert_cmyk_with_ink_limit(photo, tmp_path, capsys):
    src, rgb = photo
    out = tmp_path / "sep.tif"
    assert run(["convert", src, out, "--to", "cmyk", "--gcr", "0", "--ink-limit", "220"], capsys)[0] == 0
    data = read_image(out)
    assert data.layout == "cmyk" and data.pixels.shape == (24, 32, 4)
    assert data.pixels.astype(np.float64).sum(axis=-1).max() <= 2.2 + 4 * 0.5 / 65535


def test_planes(photo, tmp_path, capsys):
    src, rgb = photo
    out = tmp_path / "p.png"
    assert run(["convert", src, out, "--to", "yiq", "--planes"], capsys)[0] == 0
    y = read_image(tmp_path / "p-Y.png").pixels
    assert y.shape == (24, 32)
    assert np.abs(y - cp.rgb_to_yiq(rgb)[..., 0]).max() < 1e-4


def test_equalize_command_and_demo(photo, tmp_path, capsys):
    src, rgb = photo
    out = tmp_path / "eq.png"
    code, stdout, _ = run(["equalize", src, out, "--space", "yiq", "--gamut", "clip"], capsys)
    assert code == 0 and "left the gamut" in stdout
    ref = cp.equalize(rgb, "yiq", gamut="clip")
    assert np.abs(read_image(out).pixels - ref).max() < 1e-4
    demo = tmp_path / "demo.png"
    assert run(["equalize", "--demo", demo, "--quiet"], capsys)[:2] == (0, "")
    assert read_image(demo).pixels.shape == (400, 600, 3)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["convert", "{missing}", "{out}", "--to", "lab"], "no such file"),
        (["convert", "{src}", "{out}", "--to", "hsv"], "colour space: expected one of"),
        (["convert", "{src}", "{src}", "--to", "lab"], "refusing to overwrite"),
        (["convert", "{garbage}", "{out}", "--to", "lab"], "not a supported image format"),
        (["convert", "{src}", "{out}", "--to", "lab", "--gcr", "0.5"], "--gcr"),
        (["convert", "{src}", "{outjpg}", "--to", "lab", "--float"], "float TIFF"),
        (["equalize", "{src}", "{out}", "--space", "hsv"], "expected one of yiq, hsi, lab, rgb"),
        (["equalize", "{src}"], "expected IN and OUT"),
    ],
)
def test_bad_input_exits_2_with_one_line(photo, tmp_path, capsys, argv, fragment):
    src, _ = photo
    garbage = tmp_path / "garbage.png"
    garbage.write_bytes(b"not an image at all")
    names = dict(missing=tmp_path / "missing.png", out=tmp_path / "o.png", src=src, garbage=garbage,
                 outjpg=tmp_path / "o.jpg")
    before = src.read_bytes()
    code, stdout, stderr = run([a.format(**names) for a in argv], capsys)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("colorproc: error: ") and fragment in lines[0]
    assert "Traceback" not in stderr
    assert src.read_bytes() == before
    assert not (tmp_path / "o.png").exists()


def test_no_overwrite(photo, tmp_path, capsys):
    src, _ = photo
    out = tmp_path / "o.png"
    out.write_bytes(b"keep me")
    code, _, err = run(["convert", src, out, "--to", "hsi", "--no-overwrite"], capsys)
    assert code == 2 and out.read_bytes() == b"keep me"


def test_python_dash_m_and_help():
    res = subprocess.run([sys.executable, "-m", "colorproc", "convert", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "examples:" in res.stdout and "--ink-limit" in res.stdout
    res = subprocess.run([sys.executable, "-m", "colorproc", "bogus"], capture_output=True, text=True)
    assert res.returncode == 2


def test_encode_decode_inverse():
    rng = np.random.default_rng(1)
    for space in cp.SPACES:
        n = len(cp.CHANNELS[space])
        v = rng.random((10, n))
        assert np.abs(decode_channels(encode_channels(v, space), space) - v).max() < 1e-12
