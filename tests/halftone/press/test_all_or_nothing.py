"""print-preview into a folder holding an earlier run: the old set or the new set, never a mix, when a
step fails and when the process is killed at any moment; the next run cleans up after a killed one."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from colorproc import write_image
from colorproc.outputs import STAGING_MARK
from halftone.press.pipeline import OUTPUT_FILES, print_preview

OPTS = dict(dpi=600, lpi=100, ppi=150)


def _image(seed, h=48, w=64):
    rng = np.random.default_rng(seed)
    return rng.random((h, w, 3)).astype(np.float32)


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_a_failing_step_leaves_the_earlier_run_whole(tmp_path, monkeypatch):
    import halftone.press.pipeline as pipeline

    out = tmp_path / "out"
    print_preview(_image(0), out, **OPTS)
    before = _snapshot(out)
    real = pipeline.separation_codes

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pipeline, "separation_codes", disk_full)  # the banded job's separation writer
    with pytest.raises(OSError, match="No space"):
        print_preview(_image(1), out, **OPTS)
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    monkeypatch.setattr(pipeline, "separation_codes", real)
    report = print_preview(_image(1), out, **OPTS)  # and a new run replaces it whole
    after = _snapshot(out)
    assert sorted(after) == sorted(OUTPUT_FILES) and after != before
    assert json.loads(after["report.json"])["sizes"] == report["sizes"]


def _killed_run(tmp_path, src, out, delay):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen([sys.executable, "-m", "halftone.press.cli", str(src), "-o", str(out), "--quiet",
                             "--dpi", "1200", "--ppi", "300", "--lpi", "150"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if any(p.name.startswith(".out" + STAGING_MARK) for p in tmp_path.iterdir()):
                break
            time.sleep(0.01)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        return proc.wait(timeout=60)
    finally:
        proc.kill()


@pytest.mark.parametrize("delay", [0.0, 0.5])
def test_sigkill_at_any_moment_leaves_the_old_set_or_the_new_one(tmp_path, delay):
    src = tmp_path / "photo.png"
    write_image(src, _image(2, 240, 320))
    out = tmp_path / "out"
    print_preview(_image(3, 240, 320), out, dpi=1200, ppi=300, lpi=150)
    before = _snapshot(out)
    rc = _killed_run(tmp_path, src, out, delay)
    now = _snapshot(out)
    if now != before:  # the kill came after the swap (or the run had finished): the whole new set
        assert sorted(now) == sorted(OUTPUT_FILES)
        assert json.loads(now["report.json"])["input"] == str(src)
    else:
        assert rc == -signal.SIGKILL
    # the next run into the folder removes what a killed run left once it is stale
    import colorproc.outputs as outputs

    for p in tmp_path.iterdir():
        if p.name.startswith(".out"):
            os.utime(p, (time.time() - 2 * outputs.STALE_AFTER_S,) * 2)
    print_preview(str(src), out, dpi=1200, ppi=300, lpi=150)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "photo.png"]
    assert sorted(os.listdir(out)) == sorted(OUTPUT_FILES)
