"""Shared test helpers: seeded inputs and comparisons with explicit tolerances."""

from __future__ import annotations

import numpy as np


def random_rgb(n: int = 1_000_000, seed: int = 0, dtype=np.float64) -> np.ndarray:
    """``n`` uniformly random in-gamut RGB triples, plus the cube's corners and edges' midpoints."""
    rng = np.random.default_rng(seed)
    corners = np.array([[i, j, k] for i in (0, 0.5, 1) for j in (0, 0.5, 1) for k in (0, 0.5, 1)])
    return np.concatenate([corners, rng.random((n, 3))]).astype(dtype)


def assert_max_abs(actual, expected, tol: float, what: str = "") -> float:
    """Assert ``max |actual - expected| <= tol`` (NaN in the same places) and return the maximum."""
    actual = np.asarray(actual, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    nan_a, nan_e = np.isnan(actual), np.isnan(expected)
    assert np.array_equal(nan_a, nan_e), f"{what}: NaN in different places"
    ok = ~nan_a
    err = float(np.max(np.abs(actual[ok] - expected[ok]))) if ok.any() else 0.0
    assert err <= tol, f"{what}: max abs error {err:.3g} > {tol:.3g}"
    return err


def _tool(names, flag: str, says) -> str | None:
    """The first of ``names`` on PATH whose ``flag`` output begins with one of ``says``, or None: a
    tool is taken for what its version output names, not for its name on PATH."""
    import shutil
    import subprocess

    for name in names:
        path = shutil.which(name)
        if path is None:
            continue
        try:
            out = subprocess.run([path, flag], capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.SubprocessError):
            continue
        if out.returncode == 0 and out.stdout.lstrip().startswith(says):
            return path
    return None


def imagemagick() -> list[str] | None:
    """The command that runs ImageMagick's converter here (``["magick"]`` for version 7, else the
    version-6 ``convert``), or None. A tool is taken only when its ``-version`` output names
    ImageMagick: a ``convert`` on PATH may be something else (a stand-in, or Windows' disk tool)."""
    path = _tool(("magick", "convert-im6.q16", "convert"), "-version", ("Version: ImageMagick",))
    return None if path is None else [path]


def chromium() -> str | None:
    """The path of a headless-capable Chromium here, or None. A browser is taken only when its
    ``--version`` output names Chromium or Google Chrome (a ``chromium`` on PATH may be a wrapper
    that is not)."""
    return _tool(("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"), "--version",
                 ("Chromium ", "Google Chrome "))


def child_env(**extra) -> dict:
    """The environment of a child interpreter that imports this checkout's packages (its root first
    on ``PYTHONPATH``), with ``extra`` variables."""
    import os
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra}
