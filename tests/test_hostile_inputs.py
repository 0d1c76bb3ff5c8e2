"""Hostile inputs through every command: files made here (never downloaded) that declare absurd sizes,
hold absurd numbers or nest absurdly, names that are not UTF-8, a full disk. Each ends in status 2 and
one line naming the file and the problem, with nothing written and every input byte-identical
afterwards; a file that is only odd (several pages) is read with a warning line."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
import tifffile
from PIL import Image

from tests.helpers import child_env

from colorproc.cli import main as colorproc_main
from halftone.cli import main as halftone_main
from halftone.press.cli import main as preview_main
from render3d.cli import main as render3d_main


#: The four commands as ``(main, prog, argv for INPUT and an output under OUT)``.
IMAGE_COMMANDS = {
    "colorproc convert": (colorproc_main, "colorproc", lambda i, o: ["convert", i, o / "c.tif", "--to", "lab"]),
    "colorproc equalize": (colorproc_main, "colorproc", lambda i, o: ["equalize", i, o / "e.png", "--quiet"]),
    "halftone": (halftone_main, "halftone", lambda i, o: [i, o / "h.png"]),
    "halftone cmyk-am": (halftone_main, "halftone", lambda i, o: [i, o / "p.tif", "--method", "cmyk-am", "--dpi", "300"]),
    "print-preview": (preview_main, "print-preview", lambda i, o: [i, "-o", o / "pv", "--quiet", "--dpi", "300",
                                                                   "--lpi", "60"]),
}
SCENE_COMMANDS = {
    "render3d": (render3d_main, "render3d", lambda i, o: [i, "-o", o / "r.png", "--size", "16", "--quiet"]),
    "print-preview": (preview_main, "print-preview", lambda i, o: [i, "-o", o / "pv", "--quiet", "--dpi", "300",
                                                                   "--lpi", "60", "--print-width", "10"]),
}


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _run(main, argv, capsys):
    rc = main([os.fsdecode(a) if isinstance(a, bytes) else str(a) for a in argv])
    err = capsys.readouterr().err
    return rc, [ln for ln in err.splitlines() if ln.strip()]


def _refused(main, prog, argv, folder, capsys, *, names: str, says: str):
    """Run; assert status 2, one line naming ``names`` and saying ``says``, and no file written or changed."""
    before = _snapshot(folder)
    rc, lines = _run(main, argv, capsys)
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith(f"{prog}: error: ") and names in lines[0], lines
    assert says in lines[0], lines
    assert _snapshot(folder) == before
    assert not any(p.name.startswith(".") for p in folder.rglob("*")), "a temporary was left behind"


# --- files that declare more than can be decoded ---------------------------------------------------


def _tiff_header(width: int, height: int, samples: int) -> bytes:
    """A little-endian TIFF of one uncompressed strip whose header declares ``samples`` 8-bit samples
    per pixel: about 120 bytes that ask for width x height x samples bytes."""
    entries = [(256, 4, width), (257, 4, height), (258, 3, 8), (259, 3, 1), (262, 3, 1), (273, 4, 8),
               (277, 3, samples), (278, 4, height), (279, 4, 100)]
    ifd = struct.pack("<H", len(entries))
    for tag, kind, value in entries:
        ifd += struct.pack("<HHI", tag, kind, 1) + (struct.pack("<I", value) if kind == 4 else struct.pack("<HH", value, 0))
    return b"II*\x00" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0)


def _flat_png(path: Path, width: int, height: int) -> None:
    """A grey-level RGB PNG of ``width`` x ``height`` written row by row (zlib-coded runs of one value:
    a few hundred kB for hundreds of megapixels), never held whole."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    z = zlib.compressobj(9)
    row = b"\x00" + b"\x80" * (3 * width)
    coded = b"".join(z.compress(row) for _ in range(height)) + z.flush()
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", coded) + chunk(b"IEND", b""))


# the high-water mark of this process's own memory (getrusage's maxrss would carry the forking
# parent's over exec)
_PEAK = ("import sys\n"
         "from {module} import main\n"
         "rc = main(sys.argv[1:])\n"
         "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')][0].split()[1]\n"
         "print(f'PEAK {{int(hwm) * 1024}}', file=sys.stderr)\n"
         "sys.exit(rc)\n")


def _run_measured(module: str, argv, cwd) -> tuple[int, list[str], int]:
    """Run ``module``'s ``main(argv)`` in a fresh interpreter: (status, stderr lines but the last, peak RSS bytes)."""
    env = child_env()
    out = subprocess.run([sys.executable, "-c", _PEAK.format(module=module), *map(str, argv)], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=300)
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("PEAK "), out.stderr
    return out.returncode, lines[:-1], int(lines[-1].split()[1])


#: The interpreter with numpy, numba and the imaging libraries loaded, and some slack: a refusal
#: made before decoding stays under it.
STARTUP_BYTES = 400 << 20

MEASURED = {
    "colorproc convert": ("colorproc.cli", "colorproc", lambda i, o: ["convert", i, o / "c.tif", "--to", "lab"]),
    "colorproc equalize": ("colorproc.cli", "colorproc", lambda i, o: ["equalize", i, o / "e.png"]),
    "halftone": ("halftone.cli", "halftone", lambda i, o: [i, o / "h.png"]),
    "print-preview": ("halftone.press.cli", "print-preview", lambda i, o: [i, "-o", o / "pv", "--quiet", "--dpi", "600",
                                                                        "--lpi", "100"]),
}


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="measures the peak from Linux's /proc")
@pytest.mark.parametrize("command", sorted(MEASURED))
def test_a_header_that_declares_terabytes_is_refused_before_decoding(command, tmp_path):
    module, prog, argv = MEASURED[command]
    src = tmp_path / "bomb.tif"
    src.write_bytes(_tiff_header(10000, 10000, 60000))  # 6e12 bytes of samples, 10^8 pixels
    before = _snapshot(tmp_path)
    rc, lines, peak = _run_measured(module, argv(src, tmp_path), tmp_path)
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith(f"{prog}: error: {src}: decoding its 10000 x 10000 pixels of 60000 samples"), lines
    assert "5.5 TiB of memory, more than the limit of" in lines[0]
    assert peak < STARTUP_BYTES, f"peak {peak / 2**20:.0f} MiB"
    assert _snapshot(tmp_path) == before


#: Jobs over ``--max-memory 1G``: (module, prog, argv, the input's side in pixels, what the line says).
OVER_LIMIT = {
    "colorproc convert": ("colorproc.cli", "colorproc", lambda i, o: ["convert", i, o / "c.tif", "--to", "lab"],
                          8000, "converting its 8000 x 8000 pixels needs about 1.9 GiB of memory"),
    "colorproc equalize": ("colorproc.cli", "colorproc", lambda i, o: ["equalize", i, o / "e.png"],
                           8000, "equalising its 8000 x 8000 pixels needs about 6.6 GiB of memory"),
    "halftone": ("halftone.cli", "halftone", lambda i, o: [i, o / "h.png"],
                 12000, "halftoning its 12000 x 12000 pixels needs about 3.5 GiB of memory"),
    "halftone cmyk-am": ("halftone.cli", "halftone", lambda i, o: [i, o / "p.tif", "--method", "cmyk-am"],
                         2000, "16000 x 16000 plates (2000 x 2000 pixels at 150 ppi to 1200 dpi) needs about 7.8 GiB"),
    "print-preview": ("halftone.press.cli", "print-preview", lambda i, o: [i, "-o", o / "pv", "--quiet",
                                                                        "--screening", "floyd-steinberg",
                                                                        "--dpi", "600", "--lpi", "100"],
                      4000, "a 4000 x 4000 page at 150 ppi printed at 600 dpi (held whole) needs about 9.4 GiB"),
    "render3d": ("render3d.cli", "render3d", lambda i, o: ["cornell-box", "-o", o / "r.png", "--size", "6000x4000"],
                 None, "a 6000 x 4000 render by zbuffer needs about 15.4 GiB of memory"),
}


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="measures the peak from Linux's /proc")
@pytest.mark.parametrize("command", sorted(OVER_LIMIT))
def test_a_job_over_its_memory_limit_is_refused_before_it_allocates(command, tmp_path):
    module, prog, argv, side, says = OVER_LIMIT[command]
    src = tmp_path / "page.png"
    if side:
        _flat_png(src, side, side)
    before = _snapshot(tmp_path)
    rc, lines, peak = _run_measured(module, [*argv(src, tmp_path), "--max-memory", "1G"], tmp_path)
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith(f"{prog}: error: ") and says in lines[0], lines
    assert "more than the limit of 1.0 GiB" in lines[0], lines
    assert peak < STARTUP_BYTES + (side or 0) ** 2 * 30, f"peak {peak / 2**20:.0f} MiB"  # at most the decoded input
    assert _snapshot(tmp_path) == before


def test_render_refuses_over_its_memory_limit_in_the_api():
    import render3d
    from colorproc.memory import MemoryLimitError

    scene = render3d.scenes.load("cornell-box")
    with pytest.raises(MemoryLimitError, match=r"a 10000 x 6000 render by zbuffer needs about 38.6 GiB"):
        render3d.render(scene, 10000, 6000, max_memory="16G")
    with pytest.raises(MemoryLimitError, match=r"radiosity with max_patches=100,000 needs about 223.5 GiB"):
        render3d.render(scene, 16, 16, method="radiosity", max_patches=100_000, max_memory="16G")


# --- scenes with absurd numbers and nesting --------------------------------------------------------


CAMERA = {"eye": [0, 0, 3], "target": [0, 0, 0]}
TRIANGLE = {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 2]]}
SCENES = {
    "a 5000-digit integer": ('{"camera": {"eye": [0, 0, 3], "target": [0, 0, 0]}, "meshes": [{"vertices": '
                             '[[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 2]], "material": '
                             + "9" * 5000 + "}]}", "an integer of more than 4300 digits"),
    "nesting 100,000 deep": ("[" * 100_000 + "]" * 100_000, "nested too deep"),
    "a coordinate of 1e308": (json.dumps({"camera": CAMERA, "meshes": [{**TRIANGLE, "vertices": [
        [0, 0, 0], [1e308, 0, 0], [0, 1, 0]]}]}), "meshes[0].vertices[1]: 1e+308 is beyond +-1e+12"),
    "a transform beyond the range": (json.dumps({"camera": CAMERA, "meshes": [{**TRIANGLE, "vertices": [
        [0, 0, 0], [1e6, 0, 0], [0, 1, 0]], "to_world": [["scale", 1e7]]}]}),
        "meshes[0]: a world coordinate (vertices under to_world) of 1e+13 is beyond +-1e+12"),
    "a sphere beyond the range": (json.dumps({"camera": CAMERA, "spheres": [
        {"center": [9e11, 0, 0], "radius": 2e11}]}), "spheres[0]: a world coordinate (center +- radius) of 1.1e+12"),
}


@pytest.mark.parametrize("command", sorted(SCENE_COMMANDS))
@pytest.mark.parametrize("case", sorted(SCENES))
def test_a_scene_with_absurd_numbers_or_nesting_is_one_line(case, command, tmp_path, capsys):
    main, prog, argv = SCENE_COMMANDS[command]
    text, says = SCENES[case]
    src = tmp_path / "scene.json"
    src.write_text(text)
    _refused(main, prog, argv(src, tmp_path), tmp_path, capsys, names="scene.json: ", says=says)


# --- odd but readable: several pages --------------------------------------------------------------


@pytest.mark.parametrize("command", sorted(IMAGE_COMMANDS))
def test_a_multi_page_tiff_is_read_with_a_warning(command, tmp_path, capsys):
    main, prog, argv = IMAGE_COMMANDS[command]
    src = tmp_path / "pages.tif"
    with tifffile.TiffWriter(src) as tif:
        for level in (64, 128, 192):
            tif.write(np.full((24, 32, 3), level, np.uint8), photometric="rgb")
    out = tmp_path / "out"
    out.mkdir()
    rc, lines = _run(main, argv(src, out), capsys)
    assert rc == 0, lines
    pages = [ln for ln in lines if "images; only the first" in ln]
    assert pages == [f"{prog}: warning: {src}: the TIFF holds 3 images; only the first was read"], lines


def test_a_float_tiff_of_huge_finite_samples_names_the_overflow(tmp_path, capsys):
    src = tmp_path / "huge.tif"
    tifffile.imwrite(src, np.full((8, 8, 3), 1e30, np.float32), photometric="rgb")
    _refused(colorproc_main, "colorproc", ["convert", src, tmp_path / "o.tif", "--to", "lab"], tmp_path, capsys,
             names=f"{src}: ", says="samples up to 1e+30 overflow in the conversion to lab")


# --- names that are not UTF-8 ---------------------------------------------------------------------


def _run_child(module: str, argv) -> subprocess.CompletedProcess:
    """``python -m module argv`` with stdout and stderr in strict UTF-8 (as under a UTF-8 locale other
    than C), and output as bytes."""
    env = child_env(PYTHONIOENCODING="utf-8:strict")
    return subprocess.run([sys.executable, "-m", module, *argv], env=env, capture_output=True, timeout=300)


NAME_COMMANDS = {
    "colorproc convert": ("colorproc", lambda i, o: ["convert", i, o + b"/c.tif", "--to", "lab"]),
    "colorproc equalize": ("colorproc", lambda i, o: ["equalize", i, o + b"/e.png"]),
    "halftone": ("halftone", lambda i, o: [i, o + b"/h.png"]),
    "halftone cmyk-am": ("halftone", lambda i, o: [i, o + b"/p.tif", "--method", "cmyk-am", "--dpi", "300"]),
    "print-preview": ("halftone.press.cli", lambda i, o: [i, "-o", o + b"/pv", "--dpi", "300", "--lpi", "60"]),
    "render3d": ("render3d", lambda i, o: ["cornell-box", "-o", o + b"/r.tif", "--size", "16"]),
}


@pytest.mark.skipif(sys.platform == "darwin", reason="macOS file systems refuse names that are not UTF-8")
@pytest.mark.parametrize("command", sorted(NAME_COMMANDS))
def test_file_names_that_are_not_utf8_go_in_and_out(command, tmp_path):
    module, argv = NAME_COMMANDS[command]
    folder = os.fsencode(str(tmp_path)) + b"/\xff\xfe"  # Latin-1 bytes, not UTF-8
    os.mkdir(folder)
    src = folder + b"/in-\xe9.png"
    Image.fromarray(np.random.default_rng(1).integers(0, 256, (24, 32, 3), dtype=np.uint8)).save(os.fsdecode(src))
    done = _run_child(module, argv(src, folder))
    assert done.returncode == 0, done.stderr
    written = set(os.listdir(folder)) - {b"in-\xe9.png"}
    assert written and b"error" not in done.stderr, done.stderr
    assert folder in done.stdout  # the names print as their own bytes


# --- a full disk ----------------------------------------------------------------------------------


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs (root only), or the test is skipped."""
    mount = tmp_path / "small"
    mount.mkdir()
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                              capture_output=True, text=True, timeout=30)
    except OSError as exc:
        pytest.skip(f"cannot run mount ({exc})")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({done.stderr.strip() or done.returncode})")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True, timeout=30)


DISK_COMMANDS = {
    "colorproc convert": (colorproc_main, "colorproc", lambda i, o: ["convert", i, o / "c.tif", "--to", "lab"],
                          "c.tif: could not be written (No space left on device)"),
    "halftone": (halftone_main, "halftone", lambda i, o: [i, o / "h.tif"],
                 "h.tif: could not be written (No space left on device)"),
    "halftone cmyk-am": (halftone_main, "halftone", lambda i, o: [i, o / "p.tif", "--method", "cmyk-am"],
                         ": the outputs could not be written there (No space left on device)"),
    "render3d": (render3d_main, "render3d", lambda i, o: ["cornell-box", "-o", o / "r.png", "--size", "512",
                                                          "--quiet"],
                 "r.png: could not be written (No space left on device)"),
    "print-preview": (preview_main, "print-preview", lambda i, o: [i, "-o", o / "pv", "--quiet"],
                      "pv: the outputs could not be written there (No space left on device)"),
}


@pytest.mark.parametrize("command", sorted(DISK_COMMANDS))
def test_a_full_disk_names_the_output(command, full_disk, tmp_path, capsys):
    main, prog, argv, says = DISK_COMMANDS[command]
    src = tmp_path / "photo.png"
    Image.fromarray(np.random.default_rng(2).integers(0, 256, (1000, 1200, 3), dtype=np.uint8)).save(src)
    before = src.read_bytes()
    rc, lines = _run(main, argv(src, full_disk), capsys)
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith(f"{prog}: error: {full_disk}") and lines[0].endswith(says), lines
    assert os.listdir(full_disk) == [] and src.read_bytes() == before


# --- any JSON value anywhere in a scene: a scene error naming the entry, nothing else ----------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-10**30, max_value=10**30)
    | st.floats(allow_nan=False, width=64) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12)
_BASE = {"camera": {"eye": [0, 0, 3], "target": [0, 0, 0]},
         "materials": [{"diffuse": [0.5, 0.5, 0.5]}],
         "meshes": [{**TRIANGLE, "material": 0, "to_world": [["translate", [0, 0, 0]]]}],
         "spheres": [{"center": [0, 0, -1], "radius": 0.5}],
         "lights": [{"type": "point", "position": [0, 2, 2]}]}


def _places(value, path=()):
    """Every path to a value in ``value`` (dict keys and list indices)."""
    yield path
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _places(v, path + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _places(v, path + (i,))


_PLACES = [p for p in _places(_BASE) if p]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(place=st.sampled_from(_PLACES), value=_JSON)
def test_any_json_value_anywhere_in_a_scene_is_a_scene_error_or_a_scene(place, value):
    import copy

    from render3d.errors import SceneError
    from render3d.loaders import scene_from_dict

    data = copy.deepcopy(_BASE)
    target = data
    for key in place[:-1]:
        target = target[key]
    target[place[-1]] = value
    try:
        scene_from_dict(data)
    except SceneError as exc:
        assert str(exc).strip() and "\n" not in str(exc)
