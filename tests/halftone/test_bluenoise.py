"""Blue-noise masks by void-and-cluster: permutation, determinism, on-disk cache, spectrum, tone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import halftone
from halftone import bluenoise as B
from halftone.metrics import power_spectrum


@pytest.fixture(scope="module")
def mask64(tmp_path_factory):
    return halftone.blue_noise_mask(64, cache_dir=tmp_path_factory.mktemp("bn"))


def _is_permutation(m, n):
    return m.shape == (n, n) and m.dtype.kind in "iu" and np.array_equal(np.sort(m, axis=None),
                                                                       np.arange(n * n))


@pytest.mark.parametrize("n", [2, 3, 5, 16, 33])
def test_mask_is_a_permutation(n):
    assert _is_permutation(halftone.blue_noise_mask(n, cache=False), n)


def test_mask64_is_a_permutation(mask64):
    assert _is_permutation(mask64, 64)


def test_deterministic_per_seed(mask64):
    assert np.array_equal(halftone.blue_noise_mask(64, cache=False), mask64)
    other = halftone.blue_noise_mask(64, seed=1, cache=False)
    assert _is_permutation(other, 64) and not np.array_equal(other, mask64)
    assert not np.array_equal(halftone.blue_noise_mask(64, sigma=2.0, cache=False), mask64)


def test_energy_by_fft_is_exact_and_incremental_updates_agree():
    n = 24
    k = B._kernel(n, 1.5)
    pattern = (np.random.default_rng(3).random(n * n) < 0.2).astype(np.uint8)
    direct = np.zeros(n * n, np.int64)
    for p in np.flatnonzero(pattern):
        B._splat(direct, k, p, 1)
    assert np.array_equal(B._energy(pattern.reshape(n, n), k).ravel(), direct)
    # and against a plain numpy toroidal sum at one pixel
    y, x = 5, 19
    ys, xs = np.divmod(np.flatnonzero(pattern), n)
    dy = np.minimum(abs(ys - y), n - abs(ys - y))
    dx = np.minimum(abs(xs - x), n - abs(xs - x))
    assert direct[y * n + x] == k[dy, dx].sum()


def test_phase3_on_the_inverted_pattern_equals_filling_voids():
    # with a linear energy filter the tightest cluster of zeros is the largest void: a consistency check
    n = 16
    k = B._kernel(n, 1.5)
    ones = round(0.1 * n * n)
    proto = np.zeros(n * n, np.uint8)
    proto[np.random.default_rng(0).permutation(n * n)[:ones]] = 1
    e = B._energy(proto.reshape(n, n), k).ravel()
    B._homogenize(proto, e, k, 4 * n * n)
    rank = B._rank_phases(proto, e, k, ones)
    assert np.array_equal(rank.reshape(n, n), B._generate(n, 1.5, 0))
    pat, en, ref = proto.copy(), e.copy(), rank.copy()
    for r in range(ones, n * n):
        v = B._largest_void(en, pat)
        pat[v] = 1
        B._splat(en, k, v, 1)
        ref[v] = r
    assert np.array_equal(rank, ref)


def test_cache_round_trip_and_corrupt_file_regenerated(tmp_path, monkeypatch):
    calls = []
    real = B._generate
    monkeypatch.setattr(B, "_generate", lambda *a: calls.append(a) or real(*a))
    path = B.cache_path(32, 1.5, 7, tmp_path)
    assert path.parent == tmp_path and "v1" in path.name and "n32" in path.name and "seed7" in path.name
    first = halftone.blue_noise_mask(32, seed=7, cache_dir=tmp_path)
    assert len(calls) == 1 and path.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary file left
    second = halftone.blue_noise_mask(32, seed=7, cache_dir=tmp_path)
    assert len(calls) == 1 and np.array_equal(first, second)  # loaded, not generated
    assert np.array_equal(np.load(path), first)
    bad = [b"not a numpy file", None, np.zeros((32, 32), np.int32), np.arange(32 * 31).reshape(32, 31),
           np.arange(1024.0).reshape(32, 32)]
    for i, content in enumerate(bad):
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is None:
            path.write_bytes(path.read_bytes()[:100])  # truncated
        else:
            np.save(path, content)
        again = halftone.blue_noise_mask(32, seed=7, cache_dir=tmp_path)
        assert len(calls) == 2 + i and np.array_equal(again, first)
        assert np.array_equal(np.load(path), first)  # rewritten
    halftone.blue_noise_mask(32, seed=7, cache=False, cache_dir=tmp_path / "unused")
    assert not (tmp_path / "unused").exists()


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("PRINTKIT_CACHE_DIR", str(tmp_path / "a"))
    assert B.default_cache_dir() == tmp_path / "a"
    monkeypatch.delenv("PRINTKIT_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert B.default_cache_dir() == tmp_path / "x" / "printkit"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert B.default_cache_dir() == Path.home() / ".cache" / "printkit"
    monkeypatch.setenv("PRINTKIT_CACHE_DIR", str(tmp_path / "a"))
    halftone.blue_noise_mask(8)
    assert B.cache_path(8).is_file() and B.cache_path(8).parent == tmp_path / "a"


def test_unwritable_cache_warns_and_still_returns(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.warns(B.CacheWarning):
        m = halftone.blue_noise_mask(8, cache_dir=blocker / "sub")
    assert _is_permutation(m, 8)


@pytest.mark.parametrize("kw", [dict(size=1), dict(size=8.0), dict(seed=-1), dict(sigma=0), dict(sigma="x"),
                                dict(sigma=float("nan"))])
def test_bad_parameters(kw):
    with pytest.raises(ValueError, match="blue_noise_mask"):
        halftone.blue_noise_mask(**{"size": 8, **kw}, cache=False)


LOW_RINGS = 4          # radial frequencies 1/64 .. 4/64 cycles per pixel
LOW_FRACTION = 0.2     # blue noise: their mean power below 20 % of the high rings' (measured 2-3 %)


def _low_to_high(pattern):
    f, p, _ = power_spectrum(pattern)
    return p[:LOW_RINGS].mean() / p[f >= 0.25].mean()


@pytest.mark.parametrize("level", [0.25, 0.5])
def test_spectrum_has_little_low_frequency_power(mask64, level):
    pattern = (mask64 < level * mask64.size).astype(float)
    assert pattern.mean() == level
    assert _low_to_high(pattern) < LOW_FRACTION
    white = (np.random.default_rng(11).random((64, 64)) < level).astype(float)
    assert _low_to_high(white) > 2 * LOW_FRACTION  # white noise is flat (ratio about 1)


def test_flat_patch_tone_and_binary_output(mask64):
    k = mask64.size
    for g in np.r_[np.linspace(0, 1, 67), np.arange(0, k + 1, 256) / k]:
        for dtype in (np.float64, np.float32):
            out = halftone.dither(np.full((128, 64), g, dtype), "blue-noise")
            assert out.dtype == np.bool_
            assert abs(out.mean() - float(dtype(g))) <= 1 / (2 * k) + 1e-9, g
    # exact levels light exactly the k lowest ranks
    assert np.array_equal(halftone.dither(np.full((64, 64), 0.25), "blue-noise"), (mask64 < k // 4) * 1.0)


def test_dither_registry_and_aliases(mask64):
    img = np.random.default_rng(2).random((40, 70))
    ref = halftone.ordered_dither(img, mask64)
    assert "blue-noise" in halftone.METHODS
    for name in ("blue-noise", "bluenoise", "Void-and-Cluster"):
        assert np.array_equal(halftone.dither(img, name), ref)
    m16 = halftone.blue_noise_mask(16, seed=3)
    assert np.array_equal(halftone.dither(img, "blue-noise", size=16, seed=3),
                          halftone.ordered_dither(img, m16))
    assert set(np.unique(halftone.dither(img, "blue-noise", levels=3))) <= {0.0, 0.5, 1.0}
    with pytest.raises(ValueError, match="no option serpentine"):
        halftone.dither(img, "blue-noise", serpentine=True)


def test_thresholds_memoised_read_only(mask64):
    t = halftone.blue_noise_thresholds()
    assert t is halftone.blue_noise_thresholds(64, 1.5, 0)
    assert not t.flags.writeable
    assert np.array_equal(t, (mask64 + 0.5) / mask64.size)
