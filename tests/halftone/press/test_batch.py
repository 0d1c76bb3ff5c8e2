"""Batch previews: same results as one-by-one, skip finished, resume after a kill, failures isolated."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image

from halftone.press.batch import MANIFEST, expand_inputs, output_names, run_batch
from halftone.press.pipeline import print_preview

OPTS = dict(dpi=300, lpi=60, ppi=75, loupe_size=32)


def _images(folder, n=3, size=(20, 24)):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    paths = []
    for i in range(n):
        p = folder / f"img{i}.png"
        Image.fromarray((rng.uniform(0, 1, (*size, 3)) * 255).astype(np.uint8)).save(p)
        paths.append(p)
    return paths


def _plates(folder):
    return {n: np.asarray(Image.open(folder / f"plate-{n}.tif")) for n in "CMYK"}


def test_expand_and_names(tmp_path):
    a = _images(tmp_path / "a", 2)
    b = _images(tmp_path / "b", 1)
    (tmp_path / "a" / "notes.txt").write_text("not an image")
    files = expand_inputs([tmp_path / "a", b[0], a[0]])
    assert [f.name for f in files] == ["img0.png", "img1.png", "img0.png"]
    assert output_names(files) == ["img0-preview", "img1-preview", "img0-preview-2"]
    with pytest.raises(FileNotFoundError, match="absent"):
        expand_inputs([tmp_path / "absent"])


def test_batch_equals_one_by_one_and_skips_finished(tmp_path):
    imgs = _images(tmp_path / "in", 3)
    out = tmp_path / "out"
    # one by one first: this process compiles (or loads) the kernels and leaves numba's cache on disk,
    # so the two worker processes load it instead of both compiling it again
    for p in imgs:
        print_preview(str(p), tmp_path / f"single-{p.stem}", **OPTS)
    res = run_batch([tmp_path / "in"], out, jobs=2, **OPTS)
    assert sorted(res["done"]) == sorted(map(str, imgs)) and not res["failed"], res["failed"]
    for p in imgs:
        single = tmp_path / f"single-{p.stem}"
        got, ref = _plates(out / f"{p.stem}-preview"), _plates(single)
        for n in "CMYK":
            np.testing.assert_array_equal(got[n], ref[n])
        assert (out / f"{p.stem}-preview" / "preview.png").read_bytes() == (single / "preview.png").read_bytes()
    manifest = json.loads((out / MANIFEST).read_text())
    assert all(e["status"] == "done" for e in manifest["entries"].values())
    stamp = (out / "img0-preview" / "report.json").stat().st_mtime_ns
    again = run_batch([tmp_path / "in"], out, jobs=1, **OPTS)
    assert len(again["skipped"]) == 3 and not again["done"]
    assert (out / "img0-preview" / "report.json").stat().st_mtime_ns == stamp
    # other options: redone (except with overwrite=False, which keeps whatever is there)
    assert len(run_batch([tmp_path / "in"], out, overwrite=False, **{**OPTS, "gcr": 0.2})["skipped"]) == 3
    assert len(run_batch([imgs[0]], out, **{**OPTS, "gcr": 0.2})["done"]) == 1


def test_failures_are_reported_per_file(tmp_path):
    imgs = _images(tmp_path / "in", 2)
    bad = tmp_path / "in" / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    res = run_batch([tmp_path / "in"], tmp_path / "out", **OPTS)
    assert sorted(res["done"]) == sorted(map(str, imgs))
    assert len(res["failed"]) == 1 and res["failed"][0][0] == str(bad) and res["failed"][0][1]
    assert not (tmp_path / "out" / "broken-preview").exists()
    entry = json.loads((tmp_path / "out" / MANIFEST).read_text())["entries"][os.path.realpath(bad)]
    assert entry["status"] == "failed" and entry["error"]


def test_bad_arguments(tmp_path):
    _images(tmp_path / "in", 1)
    with pytest.raises(ValueError, match="jobs"):
        run_batch([tmp_path / "in"], tmp_path / "out", jobs=0)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no input files"):
        run_batch([tmp_path / "empty"], tmp_path / "out")


@pytest.mark.slow
def test_killed_run_resumes_without_redoing_finished_files(tmp_path):
    imgs = _images(tmp_path / "in", 6, size=(40, 48))
    out = tmp_path / "out"
    code = ("import sys; from halftone.press.batch import run_batch; "
            f"run_batch([sys.argv[1]], sys.argv[2], jobs=1, **{OPTS!r})")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "in"), str(out)])
    deadline = time.time() + 240
    done = 0
    while time.time() < deadline and proc.poll() is None:
        try:
            entries = json.loads((out / MANIFEST).read_text())["entries"]
            done = sum(e["status"] == "done" for e in entries.values())
        except (OSError, ValueError, KeyError):
            done = 0
        if done >= 2:
            break
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.skip("the batch finished before it could be killed (machine too fast for this test)")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    entries = json.loads((out / MANIFEST).read_text())["entries"]
    finished = [k for k, e in entries.items() if e["status"] == "done"]
    assert 2 <= len(finished) < 6
    stamps = {k: (out / entries[k]["outdir"] / "report.json").stat().st_mtime_ns for k in finished}
    res = run_batch([tmp_path / "in"], out, **OPTS)
    assert len(res["skipped"]) == len(finished)
    assert len(res["done"]) == 6 - len(finished)
    for k, t in stamps.items():
        assert (out / entries[k]["outdir"] / "report.json").stat().st_mtime_ns == t
    assert len(imgs) == 6


def test_dask_local_cluster_gives_the_same_plates(tmp_path):
    pytest.importorskip("dask.distributed", reason="the optional 'distributed' extra (Dask) is not installed")
    imgs = _images(tmp_path / "in", 2)
    res = run_batch([tmp_path / "in"], tmp_path / "dask", jobs=2, scheduler="local", **OPTS)
    assert sorted(res["done"]) == sorted(map(str, imgs))
    ref = run_batch([tmp_path / "in"], tmp_path / "local", **OPTS)
    assert len(ref["done"]) == 2
    for p in imgs:
        a, b = _plates(tmp_path / "dask" / f"{p.stem}-preview"), _plates(tmp_path / "local" / f"{p.stem}-preview")
        for n in "CMYK":
            np.testing.assert_array_equal(a[n], b[n])
