"""The print kernels compiled beside a scene's render (halftone.press.warm)."""

from __future__ import annotations

import json

import pytest

from halftone.press import warm
from halftone.press.options import PressOptions


def test_no_helper_when_not_worth_it(monkeypatch):
    opts = PressOptions()
    monkeypatch.setattr(warm, "kernels_cached", lambda screening="am": True)
    assert warm.start(opts) is None  # cached already
    monkeypatch.setattr(warm, "kernels_cached", lambda screening="am": False)
    monkeypatch.setattr(warm.os, "cpu_count", lambda: 1)
    assert warm.start(opts) is None  # nothing runs beside the render on one core
    warm.finish(None)


def test_the_helper_runs_the_job_on_a_small_image_and_writes_nothing(monkeypatch, tmp_path):
    monkeypatch.setattr(warm, "kernels_cached", lambda screening="am": False)
    monkeypatch.setattr(warm.os, "cpu_count", lambda: 2)
    monkeypatch.chdir(tmp_path)
    proc = warm.start(PressOptions(dpi=300, lpi=60, ppi=75, equalize="yiq"))
    assert proc is not None
    warm.finish(proc, timeout=300)
    assert proc.returncode == 0
    assert list(tmp_path.iterdir()) == []


def test_the_helper_takes_the_options_that_pick_the_kernels():
    opts = PressOptions(dpi=300, lpi=60, ppi=75, spot="euclidean", screening="am", angles=(15, 75, 0, 45))
    fields = json.loads(json.dumps({k: getattr(opts, k) for k in warm._FIELDS}))
    assert warm._main([json.dumps(fields)]) == 0


def test_a_helper_still_running_is_stopped(monkeypatch):
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    warm.finish(proc, timeout=0)
    assert proc.returncode is not None and proc.returncode != 0
