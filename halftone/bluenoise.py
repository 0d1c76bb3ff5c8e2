"""Blue-noise threshold masks by void-and-cluster (R. Ulichney, "The void-and-cluster method for dither
array generation", Proc. SPIE 1913, 1993), seeded, deterministic and cached on disk once generated.

The algorithm, on an ``n x n`` torus:

* **Energy.** The "clusters" and "voids" of a binary pattern are found with its energy: the pattern
  filtered by a toroidal Gaussian, ``E(p) = sum_q P(q) exp(-d(p, q)^2 / (2 sigma^2))`` with ``d`` the
  wrap-around distance. The kernel is quantised once to integers (scaled so that its sum is about
  ``2**40``; the quantisation is far below any difference that matters), so the energy is exact integer
  arithmetic: it is computed once by FFT (then rounded; exact, the float error is below 0.1) and after
  that updated incrementally, adding or subtracting the precomputed kernel shifted to the pixel that
  changes (no FFT per step). Exact integers make ties genuine and the result independent of the
  platform's floating point.
* **Ties** between equal energies are broken by the lowest flat (row-major) index.
* **Initial pattern.** ``round(n^2 / 10)`` ones (at least 1) at distinct positions drawn by
  ``numpy.random.default_rng(seed).permutation``; made homogeneous by repeatedly moving the '1' of the
  tightest cluster (highest energy among the ones) to the largest void (lowest energy among the zeros),
  until the void found is where the '1' was taken from.
* **Phase 1**: from the homogeneous pattern, the tightest cluster's '1' is removed repeatedly; the
  removed pixels get the ranks ``m-1, m-2, ..., 0``.
* **Phase 2**: from the homogeneous pattern again, the largest void is filled repeatedly, ranks
  ``m, m+1, ...`` up to half the pixels (``n^2 // 2``).
* **Phase 3**: the pattern is inverted (its zeros become the minority pixels, with the energy of the
  inverted pattern, ``S - E`` by linearity, ``S`` the kernel's sum) and the tightest cluster of the
  remaining zeros is ranked next, up to ``n^2 - 1``.

The result holds each of ``0 .. n^2 - 1`` once; with :func:`halftone.ordered_dither` the pixels of
ranks below ``k`` are lit at level ``k / n^2``, and every such set is a blue-noise pattern.

Cost: each step updates and scans the ``n^2`` energies (numba), ``O(n^4)`` in all.

Cache: a generated mask is stored as ``.npy`` under ``cache_dir``, by default ``$PRINTKIT_CACHE_DIR``
if set, else ``$XDG_CACHE_HOME/printkit``, else ``~/.cache/printkit``. The file name holds the
parameters and :data:`ALGORITHM_VERSION`; it is written atomically (temporary file in the same folder,
then ``os.replace``). A file read back is checked (an integer ``(n, n)`` array holding each rank once);
one that fails is regenerated and rewritten. A cache folder that cannot be written is skipped with a
:class:`CacheWarning`.
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from colorproc.jit import njit

__all__ = ["ALGORITHM_VERSION", "CacheWarning", "blue_noise_mask", "blue_noise_thresholds", "cache_path",
           "default_cache_dir"]

#: Bumped whenever the generated masks change; part of the cache file name.
ALGORITHM_VERSION = 1

_INITIAL_FRACTION = 0.1
_KERNEL_SUM_SCALE = 2.0**40


class CacheWarning(UserWarning):
    """The blue-noise cache could not be written (the mask is still returned)."""


def default_cache_dir() -> Path:
    """``$PRINTKIT_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/printkit``, else ``~/.cache/printkit``."""
    env = os.environ.get("PRINTKIT_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        return Path(xdg) / "printkit"
    return Path.home() / ".cache" / "printkit"


#: The largest mask :func:`blue_noise_mask` makes: void-and-cluster's time grows with the square of
#: the pixel count (here 0.04 s at 64, 0.7 s at 128, about 11 s at 256, 3 minutes at 512).
MAX_SIZE = 512


def _check_params(size, sigma, seed):
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
        raise ValueError(f"blue_noise_mask: size must be an integer >= 2, got {size!r}")
    if size > MAX_SIZE:
        raise ValueError(f"blue_noise_mask: size {size} is over the limit of {MAX_SIZE} (the mask tiles, and "
                         "256 x 256 already holds every 16-bit level)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"blue_noise_mask: seed must be a non-negative integer, got {seed!r}")
    try:
        s = float(sigma)
    except (TypeError, ValueError):
        s = math.nan
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"blue_noise_mask: sigma must be a positive number, got {sigma!r}")
    return int(size), s, int(seed)


def cache_path(size: int = 64, sigma: float = 1.5, seed: int = 0, cache_dir=None) -> Path:
    """Where :func:`blue_noise_mask` stores the mask of these parameters."""
    size, sigma, seed = _check_params(size, sigma, seed)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return folder / f"bluenoise-v{ALGORITHM_VERSION}-n{size}-sigma{sigma!r}-seed{seed}.npy"


# ---------------------------------------------------------------------------------------------- kernels


def _kernel(n: int, sigma: float) -> np.ndarray:
    """Integer toroidal Gaussian, ``K[dy, dx]`` for the wrap-around offset ``(dy, dx)``."""
    d = np.arange(n)
    d = np.minimum(d, n - d).astype(np.float64)
    g = np.exp(-(d[:, None] ** 2 + d[None, :] ** 2) / (2.0 * sigma * sigma))
    scale = 2.0 ** math.floor(math.log2(_KERNEL_SUM_SCALE / g.sum()))
    return np.rint(g * scale).astype(np.int64)


def _energy(pattern: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Exact integer toroidal convolution of a 0/1 pattern with the integer kernel (FFT, rounded)."""
    e = np.fft.irfft2(np.fft.rfft2(pattern.astype(np.float64)) * np.fft.rfft2(kernel.astype(np.float64)),
                      s=pattern.shape)
    return np.rint(e).astype(np.int64)


@njit(cache=True, nogil=True)
def _splat(energy, kernel, p, sign):
    """``energy += sign * kernel`` shifted to flat position ``p`` (toroidal)."""
    n = kernel.shape[0]
    y = p // n
    x = p - y * n
    for i in range(n):
        ki = i - y
        if ki < 0:
            ki += n
        row = i * n
        for j in range(x):
            energy[row + j] += sign * kernel[ki, j - x + n]
        for j in range(x, n):
            energy[row + j] += sign * kernel[ki, j - x]


@njit(cache=True, nogil=True)
def _tightest_cluster(energy, pattern, value):
    """Flat index of the highest energy among pixels equal to ``value`` (lowest index on ties)."""
    best = -1
    bv = 0
    for k in range(energy.size):
        if pattern[k] == value and (best < 0 or energy[k] > bv):
            best = k
            bv = energy[k]
    return best


@njit(cache=True, nogil=True)
def _largest_void(energy, pattern):
    """Flat index of the lowest energy among the zeros (lowest index on ties)."""
    best = -1
    bv = 0
    for k in range(energy.size):
        if pattern[k] == 0 and (best < 0 or energy[k] < bv):
            best = k
            bv = energy[k]
    return best


@njit(cache=True, nogil=True)
def _homogenize(pattern, energy, kernel, max_moves):
    """Move the tightest cluster's '1' to the largest void until it would go back; returns the moves."""
    for moves in range(max_moves):
        c = _tightest_cluster(energy, pattern, 1)
        pattern[c] = 0
        _splat(energy, kernel, c, -1)
        v = _largest_void(energy, pattern)
        pattern[v] = 1
        _splat(energy, kernel, v, 1)
        if v == c:
            return moves
    return max_moves


@njit(cache=True, nogil=True)
def _rank_phases(proto, energy0, kernel, ones):
    size = proto.size
    rank = np.empty(size, np.int32)
    # phase 1: remove the tightest clusters of the prototype, ranks ones-1 .. 0
    pattern = proto.copy()
    energy = energy0.copy()
    for r in range(ones - 1, -1, -1):
        c = _tightest_cluster(energy, pattern, 1)
        pattern[c] = 0
        _splat(energy, kernel, c, -1)
        rank[c] = r
    # phase 2: fill the largest voids of the prototype, ranks ones .. half-1
    pattern = proto.copy()
    energy = energy0.copy()
    half = size // 2
    r = ones
    while r < half:
        v = _largest_void(energy, pattern)
        pattern[v] = 1
        _splat(energy, kernel, v, 1)
        rank[v] = r
        r += 1
    # phase 3: invert; the zeros are now the minority '1's of the inverted pattern, whose energy is
    # S - E (linearity); rank the tightest cluster of them and remove it from the inverted pattern
    total = kernel.sum()
    for k in range(size):
        energy[k] = total - energy[k]
        pattern[k] = 1 - pattern[k]
    while r < size:
        c = _tightest_cluster(energy, pattern, 1)
        pattern[c] = 0
        _splat(energy, kernel, c, -1)
        rank[c] = r
        r += 1
    return rank


def _generate(n: int, sigma: float, seed: int) -> np.ndarray:
    kernel = _kernel(n, sigma)
    size = n * n
    ones = min(max(1, round(_INITIAL_FRACTION * size)), size // 2)
    proto = np.zeros(size, np.uint8)
    proto[np.random.default_rng(seed).permutation(size)[:ones]] = 1
    energy = _energy(proto.reshape(n, n), kernel).ravel()
    _homogenize(proto, energy, kernel, 4 * size)
    rank = _rank_phases(proto, energy, kernel, ones)
    return rank.reshape(n, n)


# ------------------------------------------------------------------------------------------------ cache


def _valid(mask, n: int) -> bool:
    return (isinstance(mask, np.ndarray) and mask.dtype.kind in "iu" and mask.shape == (n, n)
            and np.array_equal(np.sort(mask, axis=None), np.arange(n * n)))


def _load(path: Path, n: int):
    try:
        mask = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    return mask.astype(np.int32) if _valid(mask, n) else None


def store_cache_file(path: Path, write, who: str, stacklevel: int = 3) -> None:
    """Write a cache file atomically (``write(f)`` into a temporary file beside it, fsync, rename);
    when the folder cannot be written, warn with a :class:`CacheWarning` naming ``who`` and go on
    (a cache is never needed for the result)."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        warnings.warn(f"{who}: could not write the cache file {path}: {exc}", CacheWarning,
                      stacklevel=stacklevel + 1)
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def _store(path: Path, mask: np.ndarray) -> None:
    store_cache_file(path, lambda f: np.save(f, mask), "blue_noise_mask", stacklevel=3)


def blue_noise_mask(size: int = 64, sigma: float = 1.5, seed: int = 0, *, cache: bool = True,
                    cache_dir=None) -> np.ndarray:
    """A blue-noise rank matrix by Ulichney's void-and-cluster method (see the module's notes).

    Parameters
    ----------
    size : int
        The mask is ``size x size`` (tiles seamlessly: the energy filter wraps around), ``size >= 2``.
    sigma : float
        Standard deviation in pixels of the Gaussian energy filter (Ulichney: 1.5).
    seed : int
        Seed of the initial random pattern (``numpy.random.default_rng``); same parameters, same mask.
    cache : bool
        Load the mask from the on-disk cache if a valid file is there, and store it there once
        generated. ``False`` generates it and touches no file.
    cache_dir : str or os.PathLike, optional
        Cache folder; default :func:`default_cache_dir`.

    Returns
    -------
    numpy.ndarray
        ``(size, size)`` int32, each of ``0 .. size**2 - 1`` once (row ``y``, column ``x``). Use it with
        :func:`halftone.ordered_dither`.

    Examples
    --------
    >>> m = blue_noise_mask(8, cache=False)
    >>> sorted(m.ravel().tolist()) == list(range(64))
    True
    """
    size, sigma, seed = _check_params(size, sigma, seed)
    path = cache_path(size, sigma, seed, cache_dir) if cache else None
    if path is not None and path.is_file():
        mask = _load(path, size)
        if mask is not None:
            return mask
    mask = _generate(size, sigma, seed)
    if path is not None:
        _store(path, mask)
    return mask


def blue_noise_thresholds(size: int = 64, sigma: float = 1.5, seed: int = 0) -> np.ndarray:
    """The thresholds ``(rank + 1/2) / size**2`` of :func:`blue_noise_mask` (default cache), read-only.

    Memoised in the process (the mask depends only on its parameters and :data:`ALGORITHM_VERSION`), so
    repeated dithering reads neither the cache file nor regenerates: :func:`halftone.dither` uses it.
    """
    return _memo_thresholds(*_check_params(size, sigma, seed))


@functools.lru_cache(maxsize=16)
def _memo_thresholds(size: int, sigma: float, seed: int) -> np.ndarray:
    from .matrices import thresholds

    t = thresholds(blue_noise_mask(size, sigma, seed))
    t.flags.writeable = False
    return t
