"""Pixel-grid patterns and the syllabus' enlargement."""

from __future__ import annotations

import numpy as np
import pytest

from colorproc import ImageValueError
from halftone.patterns import enlarge, pattern_halftone, pattern_table


@pytest.mark.parametrize("n", [2, 3])
def test_pattern_tables_distinct_nested(n):
    t = pattern_table(n)
    assert t.shape == (n * n + 1, n, n)
    assert len({p.tobytes() for p in t}) == n * n + 1  # exactly ten (3x3) or five (2x2) levels
    assert [int(p.sum()) for p in t] == list(range(n * n + 1))
    for a, b in zip(t, t[1:]):
        assert np.all(b[a == 1] == 1)


def test_pattern_order_is_the_syllabus_mask():
    t = pattern_table(3)
    assert np.array_equal(t[1], [[0, 0, 0], [0, 1, 0], [0, 0, 0]])  # D_3's 0 is the centre
    assert np.array_equal(t[2], [[0, 0, 0], [0, 1, 1], [0, 0, 0]])


@pytest.mark.parametrize("n", [2, 3])
def test_pattern_halftone_blocks_and_tone(n):
    levels = np.arange(n * n + 1) / (n * n)
    img = np.stack([levels, levels[::-1]])
    out = pattern_halftone(img, n=n)
    assert out.shape == (2 * n, len(levels) * n)
    t = pattern_table(n)
    for j, k in enumerate(range(n * n + 1)):
        assert np.array_equal(out[:n, j * n:(j + 1) * n], t[k])
    # tone: every 8-bit level lands on the nearest pattern
    grey = np.arange(256) / 255.0
    out = pattern_halftone(grey[None, :], n=n)
    means = out.reshape(n, 256, n).mean(axis=(0, 2))
    assert np.max(np.abs(means - grey)) <= 0.5 / (n * n) + 1e-12


def test_pattern_halftone_edges():
    assert pattern_halftone(np.zeros((1, 1))).sum() == 0
    assert pattern_halftone(np.ones((1, 4), dtype=np.float32)).dtype == np.bool_
    assert pattern_halftone(np.full((2, 3, 3), 255, dtype=np.uint8)).shape == (6, 9, 3)
    with pytest.raises(ImageValueError):
        pattern_halftone(np.array([[np.nan]]))
    with pytest.raises(ValueError):
        pattern_halftone(np.zeros((2, 2)), n=5)


def test_enlarge_formula_and_edges():
    rng = np.random.default_rng(3)
    a = rng.random((4, 5))
    e = enlarge(a)
    assert e.shape == (8, 10)
    for i in range(4):
        for j in range(5):
            i1, j1 = min(i + 1, 3), min(j + 1, 4)  # replicated last row / column
            assert e[2 * i, 2 * j] == a[i, j]
            assert np.isclose(e[2 * i, 2 * j + 1], (a[i, j] + a[i, j1]) / 2)
            assert np.isclose(e[2 * i + 1, 2 * j], (a[i, j] + a[i1, j]) / 2)
            assert np.isclose(e[2 * i + 1, 2 * j + 1], (a[i, j] + a[i, j1] + a[i1, j] + a[i1, j1]) / 4)
    assert np.array_equal(enlarge(a, "replicate"), np.kron(a, np.ones((2, 2))))
    assert enlarge(a.astype(np.float32)).dtype == np.float32
    assert enlarge(np.ones((1, 1))).shape == (2, 2)
    rgb = rng.random((3, 2, 3))
    for c in range(3):
        assert np.allclose(enlarge(rgb)[..., c], enlarge(rgb[..., c]))
    with pytest.raises(ValueError, match="interpolate, replicate"):
        enlarge(a, "bicubic")
