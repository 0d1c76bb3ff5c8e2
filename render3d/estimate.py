"""The error of a sampled render, estimated from the render itself, and renders to an error or a time.

A sampled method averages independent random samples in every pixel. Rendered as two halves ``A``
and ``B`` with independent seeds and the same samples per pixel, the image ``(A + B) / 2`` has in
each pixel the variance ``var(A - B) / 4``, so::

    e = sqrt(mean_p ((Y_A - Y_B) / 2)^2) / mean_p ((Y_A + Y_B) / 2)

over the pixels ``p`` of :func:`comparison_mask` (those that see geometry, minus the lights and the
2 pixels around them, whose edges would dominate; ``Y``: Rec. 709 luminance of linear RGB) estimates
the relative RMSE of luminance of ``(A + B) / 2`` against the converged image: the figure the
benchmarks measure against Mitsuba 3 (``benchmarks.mitsuba_ref.rel_rmse``, over the same pixels). It
sees the noise only; a bias (too little recursion depth, a light path the method does not follow,
the patches of a radiosity solution) is not in it.

A render may add several independent estimators (:class:`Part`): the two-pass method's ray-traced
direct light (camera samples) and its final gather (gather rays). Their noises add in variance, so
each part's halves give its own share ``v_k = mean_p ((Y_A,k - Y_B,k) / 2)^2``, and the image's
estimate is ``sqrt(sum_k v_k) / mean_p Y``.

:func:`render_to_target` renders such pairs in rounds, keeping the sums of both halves of every
part, until the estimate is at most ``target_error`` or the next round would not end within
``time_budget`` seconds. A part's variance falls as one over its samples, ``v_k = s_k / n_k``; with
``c_k`` its measured seconds per sample, the least time that reaches the variance ``V`` takes
``N_k = sqrt(s_k / c_k) * sum_j sqrt(s_j c_j) / V`` samples of part ``k`` (a Lagrange multiplier on
``sum_k s_k / N_k = V``). After the first round, each round brings every part to its ``N_k`` (10 %
more, for the estimate's own noise; at most :data:`GROWTH` times the samples it has), no more than
the time left allows; with a time budget alone,
the parts share the whole budget in the same proportions, ``N_k`` proportional to ``sqrt(s_k / c_k)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from colorproc.cie import REC709_LUMA as LUMA

__all__ = [
    "DEFAULT_TARGET_ERROR",
    "LUMA",
    "Estimate",
    "Part",
    "comparison_mask",
    "relative_error",
    "render_to_target",
]

#: Samples per pixel of each half in the first round.
FIRST_SPP = 4
#: The seeds of part k of a render start at seed + k times this (a round takes two).
_PART_SEEDS = 1_000_003
#: The most a round multiplies a part's (or a tile's) samples by, towards a target: stratified
#: samples converge faster than one over their number at first (edges, soft shadows), so the
#: noise of the first few samples overstates what many more will need.
GROWTH = 4
#: Rounds at most.
MAX_ROUNDS = 10
#: The relative RMSE of luminance a sampled method aims at when no quality is asked for: 3 % of the
#: luminance is 0.65 Delta L* at a mid grey (L* = 116 Y^(1/3) - 16 changes by (116 / 3) Y^(1/3)
#: per unit of ln Y: 21.8 at Y = 0.18), below the just-noticeable difference of about 1 Delta E*ab
#: even for a pixel seen on its own, before the eye's blur over the neighbouring pixels of a print
#: at 150 ppi or more and before the halftone's own noise.
DEFAULT_TARGET_ERROR = 0.03


def comparison_mask(flat, ids: np.ndarray) -> np.ndarray:
    """The pixels whose error is measured: those that see geometry (``ids`` >= 0, the primary hits'
    ids of ``flat``), minus the lights and the 2 pixels around them (8-connected)."""
    from scipy import ndimage

    ids = np.asarray(ids)
    light = (ids >= 0) & (flat.prim_light[np.maximum(ids, 0)] >= 0)
    light = ndimage.binary_dilation(light, structure=np.ones((3, 3), bool), iterations=2)
    return (ids >= 0) & ~light


def _half_variance(a, b, mask) -> tuple[float, float]:
    """``(mean_p ((Y_a - Y_b) / 2)^2, mean_p (Y_a + Y_b) / 2)`` over ``mask``."""
    ya = np.asarray(a, np.float64)[mask] @ LUMA
    yb = np.asarray(b, np.float64)[mask] @ LUMA
    if ya.size == 0:
        return 0.0, 0.0
    return float(np.mean(((ya - yb) / 2) ** 2)), float(np.mean((ya + yb) / 2))


def relative_error(a, b, mask) -> float:
    """The estimated relative RMSE of luminance of ``(a + b) / 2``, from two independent renders
    ``a``, ``b`` ((H, W, 3) linear RGB, the same samples per pixel) over ``mask`` ((H, W) bool: the
    pixels that see geometry); 0 where the mean luminance there is 0."""
    var, mean = _half_variance(a, b, mask)
    return 0.0 if mean <= 0.0 else math.sqrt(var) / mean


@dataclass(frozen=True)
class Part:
    """One independent sampled estimator of a render's image, for :func:`render_to_target`.

    ``name`` names its samples in the reason (``"samples per pixel"``, ``"gather rays"``);
    ``render(n, seed)`` renders one half with ``n`` samples (the mean of them) and ``seed``, and
    returns ``(image, extra)``; ``first`` the samples of each half in the first round; ``most`` the
    most samples of each half in all; ``rounded(n)`` the samples a request of ``n`` really takes (a
    gather rounds up to a square number), at least ``n``; ``tile`` (> 0) the side of the tiles that
    take their own samples, ``render`` then given an (H, W) array of samples per pixel after the
    first round (0: the part takes one count for the whole image)."""

    name: str
    render: Callable
    first: int = FIRST_SPP
    most: int = 1 << 16
    rounded: Callable = field(default=lambda n: n)
    tile: int = 0


@dataclass(frozen=True)
class Estimate:
    """What :func:`render_to_target` did: ``error`` (the estimated relative RMSE of the image),
    ``spp`` (samples of the first part, both halves: samples per pixel of a ray tracer), ``rounds``,
    ``seconds``, ``stopped_by`` (``"target"``, ``"time"``, ``"samples"`` or ``"rounds"``) and
    ``parts``: per part ``(name, samples of both halves (a tiled part's mean over the pixels), its
    share of the estimated error)``, the shares adding in quadrature to ``error``; ``tiles``: per
    tiled part, the fewest and most samples of a tile (both halves)."""

    error: float
    spp: int
    rounds: int
    seconds: float
    stopped_by: str
    parts: tuple = ()
    tiles: tuple = ()

    def describe(self, target_error, time_budget) -> str:
        """One sentence on what was asked, what was done and why it stopped."""
        asked = " and ".join(p for p in (
            None if target_error is None else f"a relative error of {target_error:g}",
            None if time_budget is None else f"{time_budget:g} s") if p)
        why = {"target": "the estimate reached the target", "time": "the next round would pass the time budget",
               "samples": "the most samples were taken",
               "rounds": f"it stopped after {MAX_ROUNDS} rounds"}[self.stopped_by]
        parts = self.parts or (("samples per pixel", self.spp, self.error),)
        taken = ", ".join(f"{n:.0f} {name}" for name, n, _ in parts)
        if self.tiles:
            taken += " (" + "; ".join(f"{lo} to {hi} a tile" for lo, hi in self.tiles) + ")"
        noise = ("noise, from two independent halves" if len(parts) == 1 else
                 "noise, from two independent halves: " + ", ".join(f"{e:.4f} from the {name}" for name, _, e in parts))
        return (f"asked for {asked}: {taken} in {self.rounds} round(s), {self.seconds:.1f} s; "
                f"estimated relative RMSE {self.error:.4f} ({noise}); {why}")


def _plan(n, s, c, variance, time_left):
    """Samples to add to each part (lists over the parts: ``n`` taken, ``s`` variance times samples,
    ``c`` seconds per sample) towards the variance ``variance`` (None: the time alone) within
    ``time_left`` seconds (None: no limit)."""
    c = [max(ck, 1e-9) for ck in c]
    w = [math.sqrt(sk / ck) if sk > 0 else 0.0 for sk, ck in zip(s, c)]
    if variance is not None:
        scale = sum(math.sqrt(sk * ck) for sk, ck in zip(s, c)) / variance
        want = [min(max(0.0, 1.1 * wk * scale - nk), (GROWTH - 1) * nk) for wk, nk in zip(w, n)]
    else:
        # the whole time (spent and left) in the proportions that minimise the variance
        total = sum(ck * nk for ck, nk in zip(c, n)) + time_left
        norm = sum(ck * wk for ck, wk in zip(c, w))
        want = [max(0.0, total * wk / norm - nk) if norm > 0 else 0.0 for wk, nk in zip(w, n)]
    if time_left is not None:
        cost = sum(ck * wk for ck, wk in zip(c, want))
        if cost > time_left:
            want = [wk * time_left / cost for wk in want]
    return want


def _step(part, want, room) -> int:
    """The samples of each half ``part`` takes next: ``want`` rounded as the part requires, within
    the ``room`` it has left (0: none)."""
    if room <= 0 or want <= 0:
        return 0
    n = part.rounded(math.ceil(want))
    if n > room:
        n = room if part.rounded(room) == room else 0
    return n


def render_to_target(parts, mask_of, *, target_error=None, time_budget=None, seed: int = 0,
                     max_spp: int = 1 << 16, started: float | None = None, progress=None):
    """Render by rounds of two independent halves until ``target_error`` or ``time_budget``.

    ``parts``: a sequence of :class:`Part` (independent estimators whose images add up), or one
    function ``render_half(spp, seed)`` -> ``(image, extra)`` (one part of at most ``max_spp``
    samples per pixel); ``mask_of(extra)`` gives the pixels that see geometry, from the ``extra`` of
    the first part's first half. ``target_error``: the estimated relative RMSE to reach (> 0);
    ``time_budget``: seconds (> 0) no round may be started past (a round that would end after it is
    cut to what the time allows, or not run), counted from ``started`` (a :func:`time.perf_counter`
    value; default now: a caller that did other work first, such as a radiosity solve, passes when
    it began); at least one round is always run; ``progress(error)`` is called after each round
    with the estimate so far. Returns ``(image, extra, Estimate)``: the sum over
    the parts of the mean of their halves, and ``extra`` of the first part's first half.

    A part with ``tile`` > 0 is allocated by tiles of ``tile`` x ``tile`` pixels: its ``render``
    takes an (H, W) array of samples per pixel, and each tile's samples follow the noise measured in
    that tile (its share of the image's squared error), as the parts' samples follow theirs.
    """
    if target_error is None and time_budget is None:
        raise ValueError("render_to_target: give target_error, time_budget or both")
    for name, value in (("target_error", target_error), ("time_budget", time_budget)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not math.isfinite(value) or value <= 0):
            raise ValueError(f"{name}: expected a positive number, got {value!r}")
    if callable(parts):
        parts = [Part("samples per pixel", parts, most=max_spp)]
    parts = list(parts)
    start = time.perf_counter() if started is None else started
    K = len(parts)
    sum_a = [None] * K
    sum_b = [None] * K
    # samples of each half so far, per tile of each part (one tile, the whole image, for an untiled
    # part), and each pixel's tile with the pixels of each tile: known from the first render on
    n = [None] * K
    tiles = [None] * K
    c = [0.0] * K  # seconds per sample of every pixel (both halves) of the last round, per part
    extra = mask = None
    rounds = 0
    step = [np.array([p.rounded(p.first)], np.int64) for p in parts]
    error = math.inf
    shares = [math.inf] * K
    stopped_by = "rounds"
    while rounds < MAX_ROUNDS:
        for k, part in enumerate(parts):
            if not np.any(step[k] > 0):
                continue
            # a tiled part after the first round takes its samples per pixel; otherwise one count
            per_pixel = step[k][tiles[k][0]] if part.tile and tiles[k] is not None else None
            given = int(step[k][0]) if per_pixel is None else per_pixel
            t0 = time.perf_counter()
            a, extra_a = part.render(given, seed + 2 * rounds + _PART_SEEDS * k)
            b, _ = part.render(given, seed + 2 * rounds + 1 + _PART_SEEDS * k)
            seconds = time.perf_counter() - t0
            if extra is None:
                extra, mask = extra_a, mask_of(extra_a)
            if tiles[k] is None:
                tiles[k] = _tile_index(mask, part.tile)
                step[k] = np.full(len(tiles[k][1]), step[k][0], np.int64)
                n[k] = np.zeros(len(tiles[k][1]), np.int64)
            w = step[k][tiles[k][0]][..., None]
            c[k] = seconds / max(float(w.mean()), 1e-12)
            a = np.asarray(a, np.float64) * w
            b = np.asarray(b, np.float64) * w
            sum_a[k] = a if sum_a[k] is None else sum_a[k] + a
            sum_b[k] = b if sum_b[k] is None else sum_b[k] + b
            n[k] = n[k] + step[k]
        rounds += 1
        var, mean, units_s, units_c, units_n = _measure(tiles, n, c, sum_a, sum_b, mask)
        error = 0.0 if mean <= 0 else math.sqrt(sum(var)) / mean
        shares = [0.0 if mean <= 0 else math.sqrt(v) / mean for v in var]
        if progress is not None:
            progress(error)
        if target_error is not None and error <= target_error:
            stopped_by = "target"
            break
        left = None if time_budget is None else 0.9 * (time_budget - (time.perf_counter() - start))
        if left is not None and left <= 0:  # (a tenth of the time left kept for the rest of a round)
            stopped_by = "time"
            break
        want = _plan(units_n, units_s, units_c, None if target_error is None else (target_error * mean) ** 2, left)
        j = 0
        for k, part in enumerate(parts):
            size = len(n[k])
            step[k] = np.array([_step(part, w, part.most - nk) for w, nk in zip(want[j:j + size], units_n[j:j + size])],
                               np.int64)
            j += size
        if all(np.all(nk >= p.most) for p, nk in zip(parts, n)):
            stopped_by = "samples"
            break
        if not any(np.any(st > 0) for st in step):
            stopped_by = "time" if left is not None else "samples"
            break
    image = sum((sa + sb) / (2 * np.maximum(nk[t[0]], 1)[..., None]) for sa, sb, nk, t in zip(sum_a, sum_b, n, tiles))
    image = np.asarray(image, np.float32)
    samples = [float(np.mean(nk[t[0]])) for nk, t in zip(n, tiles)]
    return image, extra, Estimate(error=float(error), spp=round(2 * samples[0]), rounds=rounds,
                                  seconds=time.perf_counter() - start, stopped_by=stopped_by,
                                  parts=tuple((p.name, 2 * sk, float(e)) for p, sk, e in zip(parts, samples, shares)),
                                  tiles=tuple((int(2 * nk.min()), int(2 * nk.max())) for p, nk in zip(parts, n)
                                              if p.tile))


def _measure(tiles, n, c, sum_a, sum_b, mask):
    """What the halves so far say: per part the variance of the image's mean (over ``mask``), the
    image's mean luminance there, and per unit (each tile of each part) its variance times its
    samples (the variance one sample adds), its seconds per sample and its samples."""
    units_s, units_c, units_n, var, mean = [], [], [], [], 0.0
    m_all = max(int(mask.sum()), 1)
    for (index, pixels), nk, ck, sa, sb in zip(tiles, n, c, sum_a, sum_b):
        nn = np.maximum(nk[index], 1)[..., None]
        ya, yb = (sa / nn) @ LUMA, (sb / nn) @ LUMA
        d2 = np.where(mask, ((ya - yb) / 2) ** 2, 0.0)
        per_tile = np.bincount(index.ravel(), d2.ravel(), minlength=len(pixels)) / m_all
        var.append(float(per_tile.sum()))
        mean += float(np.sum(np.where(mask, (ya + yb) / 2, 0.0))) / m_all
        units_s += list(per_tile * nk)
        units_c += list(ck * pixels / pixels.sum())  # a tile's share of the image's time per sample
        units_n += list(nk)
    return var, mean, units_s, units_c, units_n


def _tile_index(mask, tile):
    """``(index, pixels)``: each pixel's tile (tiles of ``tile`` x ``tile`` pixels, row by row; one
    tile, the whole image, for ``tile`` 0) and the pixels of each tile."""
    h, w = mask.shape
    if not tile:
        return np.zeros((h, w), np.int64), np.array([float(h * w)])
    tw = -(-w // tile)
    yy, xx = np.mgrid[0:h, 0:w]
    index = (yy // tile) * tw + xx // tile
    return index, np.bincount(index.ravel(), minlength=tw * -(-h // tile)).astype(np.float64)
