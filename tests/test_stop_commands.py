"""Every long-running command stops within 2 s of SIGTERM (and Ctrl-C): its kernels work in short
calls and the signal is seen between them, and a job inside one long call after the grace time is
ended for it (colorproc.commands). The command says so in one line, exits with status 143 (130) and
leaves no file; the same command then runs cleanly to the end."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.helpers import child_env



def _photo(path: Path, side: int) -> Path:
    # ramps and a wave, made in float32 a channel at a time (the 7000^2 page in float64 took 9 s)
    t = np.arange(side, dtype=np.float32) / np.float32(side)
    rgb = np.empty((side, side, 3), np.uint8)
    rgb[..., 0] = t[None, :] * 255
    rgb[..., 1] = t[:, None] * 255
    rgb[..., 2] = (0.5 + 0.5 * np.sin(6 * np.outer(t, t))) * 255
    Image.fromarray(rgb).save(path, compress_level=1)
    return path


#: name -> (module, prog, arguments of the long job given a folder, arguments of a short one, the
#: input's side in pixels or None). The short job runs first (compiling or loading the kernels, so
#: that the long one spends its time working) and again after the stop.
JOBS = {
    "radiosity of 8,000 patches": ("-c", "radiosity", ["8000"], ["100"], None),
    "render3d raytrace": ("render3d", "render3d", ["cornell-box", "--method", "raytrace", "--spp", "65536",
                                                   "--size", "64"],
                          ["cornell-box", "--method", "raytrace", "--spp", "2", "--size", "8"], None),
    "print-preview of a scene": ("halftone.press.cli", "print-preview",
                                 ["cornell-box", "--render-method", "two-pass", "--print-width", "60"],
                                 ["cornell-box", "--render-method", "zbuffer", "--print-width", "5"], None),
    "print-preview, FM screening": ("halftone.press.cli", "print-preview", ["--screening", "fm"],
                                    ["--screening", "fm"], 4000),
    "print-preview, error-diffusion FM": ("halftone.press.cli", "print-preview", ["--screening", "fm-ed"],
                                          ["--screening", "fm-ed"], 4000),
    "halftone dbs": ("halftone", "halftone", ["--method", "dbs"], ["--method", "dbs"], 3000),
    "colorproc convert": ("colorproc", "colorproc", ["convert", "--to", "cmyk"], ["convert", "--to", "cmyk"], 7000),
}


#: A command of radiosity alone (the command line's radiosity keeps to 2,000 patches, a few
#: seconds): the Cornell box solved with as many patches as its argument, the image written to the
#: second argument.
RADIOSITY = """
import sys
import numpy as np
import render3d
from colorproc import write_image
from colorproc.commands import Parser, run

def body(args):
    result = render3d.render(render3d.scenes.load("cornell-box"), 16, 16, method="radiosity",
                             max_patches=int(args.patches))
    write_image(args.output, np.clip(result.image, 0, 1))

parser = Parser(prog="radiosity")
parser.add_argument("patches")
parser.add_argument("output")
sys.exit(run("radiosity", parser, body))
"""


def _argv(name, args, folder: Path, src: Path | None, tag: str) -> tuple[list[str], Path]:
    """The command's arguments and the output it writes (a file, or print-preview's folder)."""
    module = JOBS[name][0]
    if module == "-c":
        target = folder / f"{tag}.png"
        return [RADIOSITY, *args, str(target)], target  # python -c CODE ARGS
    if module == "colorproc":
        target = folder / f"{tag}.tif"
        return [args[0], str(src), str(target), *args[1:], "--quiet"], target
    if module == "halftone":
        target = folder / f"{tag}.png"
        return [str(src), str(target), *args], target
    target = folder / (f"{tag}.png" if module == "render3d" else tag)
    return [*([str(src)] if src else []), *args, "-o", str(target), "--quiet"], target


def _command(module: str, argv) -> tuple[list[str], dict]:
    env = child_env()
    return [sys.executable, *(["-c"] if module == "-c" else ["-m", module]), *argv], env


def _finish(module: str, argv, cwd) -> subprocess.CompletedProcess:
    command, env = _command(module, argv)
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def _signal(module: str, argv, cwd, sig, working) -> tuple[int, str, float]:
    """Start the command, wait for ``working(child)``, send ``sig``: (status, stderr, seconds to exit)."""
    command, env = _command(module, argv)
    child = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        working(child)
        sent = time.perf_counter()
        child.send_signal(sig)
        _, err = child.communicate(timeout=60)
        return child.returncode, err, time.perf_counter() - sent
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


@pytest.mark.parametrize("name, sig", [(name, signal.SIGTERM) for name in sorted(JOBS)]
                         + [("render3d raytrace", signal.SIGINT)])
def test_a_long_job_exits_within_2_s_of_a_signal_and_runs_again_cleanly(name, sig, tmp_path):
    module, prog, long_args, short_args, side = JOBS[name]
    inputs, out = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    small = _photo(inputs / "small.png", 48) if side else None
    big = _photo(inputs / "big.png", side) if side else None
    warm = tmp_path / "warm"
    warm.mkdir()
    argv, _ = _argv(name, short_args, warm, small, "warm")
    done = _finish(module, argv, tmp_path)
    assert done.returncode == 0, done.stderr
    out.mkdir()
    before = {p.name: p.read_bytes() for p in inputs.iterdir()}

    argv, _ = _argv(name, long_args, out, big, "long")
    def working(child):
        time.sleep(7.0)  # start-up and the kernels loaded from the cache: working by now
        assert child.poll() is None, child.communicate()

    status, err, took = _signal(module, argv, tmp_path, sig, working)
    term = sig == signal.SIGTERM
    assert status == (143 if term else 130), err
    assert took < 2.0, f"exited {took:.2f} s after the signal"
    assert err.strip().splitlines()[-1] == f"{prog}: {'terminated' if term else 'interrupted'}", err
    assert os.listdir(out) == [] and sorted(os.listdir(tmp_path)) == ["in", "out", "warm"]
    assert {p.name: p.read_bytes() for p in inputs.iterdir()} == before

    argv, target = _argv(name, short_args, out, small, "again")
    done = _finish(module, argv, tmp_path)
    assert done.returncode == 0, done.stderr
    assert os.listdir(out) == [target.name]


#: A command whose job is one long call that Python cannot interrupt (a matrix product of 7000^2
#: matrices, several seconds), made while it stages an output file and a staging folder.
STUCK = """
import sys
import numpy as np
from colorproc.commands import Parser, run
from colorproc.outputs import staged_folder, staged_outputs

def body(args):
    with staged_outputs([args.file]) as tmp, staged_folder(args.folder, ["a.bin"]) as stage:
        open(tmp[args.file], "wb").write(b"partial")
        open(stage + "/a.bin", "wb").write(b"partial")
        a = np.random.default_rng(0).random((7000, 7000))
        print("working", flush=True)
        a @ a  # one BLAS call of 7 * 10^11 multiply-adds

parser = Parser(prog="stuck")
parser.add_argument("file")
parser.add_argument("folder")
sys.exit(run("stuck", parser, body))  # a command line: argv from sys.argv
"""


@pytest.mark.parametrize("sig, status, says", [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")])
def test_a_command_inside_one_long_call_is_ended_within_2_s_with_its_outputs_removed(sig, status, says, tmp_path):
    def working(child):
        assert child.stdout.readline().strip() == "working"
        time.sleep(0.5)  # inside the product
        assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == []

    code, err, took = _signal("-c", [STUCK, str(tmp_path / "out.bin"), str(tmp_path / "set")], tmp_path, sig, working)
    assert code == status, err
    assert took < 2.0, f"exited {took:.2f} s after the signal"
    assert took > 1.0, f"exited {took:.2f} s after the signal"  # the grace time, then ended
    assert err.strip().splitlines() == [f"stuck: {says}"], err
    assert os.listdir(tmp_path) == []  # the staged file and the staging folder removed
