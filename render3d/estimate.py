"""The error of a sampled render, estimated from the render itself, and renders to an error or a time.

A sampled method (the ray tracer) averages independent random samples in every pixel. Rendered as
two halves ``A`` and ``B`` with independent seeds and the same samples per pixel, the image
``(A + B) / 2`` has in each pixel the variance ``var(A - B) / 4``, so::

    e = sqrt(mean_p ((Y_A - Y_B) / 2)^2) / mean_p ((Y_A + Y_B) / 2)

over the pixels ``p`` of :func:`comparison_mask` (those that see geometry, minus the lights and the
2 pixels around them, whose edges would dominate; ``Y``: Rec. 709 luminance of linear RGB) estimates
the relative RMSE of luminance of ``(A + B) / 2`` against the converged image: the figure the
benchmarks measure against Mitsuba 3 (``benchmarks.mitsuba_ref.rel_rmse``, over the same pixels). It sees the noise only; a bias (too
little recursion depth, a light path the method does not follow) is not in it.

:func:`render_to_target` renders such pairs in rounds, keeping the sums of both halves, until the
estimate is at most ``target_error`` or the next round would not end within ``time_budget`` seconds.
The noise falls as one over the square root of the samples, so after the first round the next one
takes the samples the estimate says are still missing (10 % more), no more than the time left allows
at the measured time per sample; with a time budget alone, it takes what the time allows.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from colorproc.cie import REC709_LUMA as LUMA

__all__ = ["LUMA", "Estimate", "comparison_mask", "relative_error", "render_to_target"]

#: Samples per pixel of each half in the first round.
FIRST_SPP = 4
#: Rounds at most (each takes the samples the estimate asks for, so two or three suffice).
MAX_ROUNDS = 8


def comparison_mask(flat, ids: np.ndarray) -> np.ndarray:
    """The pixels whose error is measured: those that see geometry (``ids`` >= 0, the primary hits'
    ids of ``flat``), minus the lights and the 2 pixels around them (8-connected)."""
    from scipy import ndimage

    ids = np.asarray(ids)
    light = (ids >= 0) & (flat.prim_light[np.maximum(ids, 0)] >= 0)
    light = ndimage.binary_dilation(light, structure=np.ones((3, 3), bool), iterations=2)
    return (ids >= 0) & ~light


def relative_error(a, b, mask) -> float:
    """The estimated relative RMSE of luminance of ``(a + b) / 2``, from two independent renders
    ``a``, ``b`` ((H, W, 3) linear RGB, the same samples per pixel) over ``mask`` ((H, W) bool: the
    pixels that see geometry); 0 where the mean luminance there is 0."""
    ya = np.asarray(a, np.float64)[mask] @ LUMA
    yb = np.asarray(b, np.float64)[mask] @ LUMA
    if ya.size == 0:
        return 0.0
    mean = float(np.mean((ya + yb) / 2))
    if mean <= 0.0:
        return 0.0
    return float(np.sqrt(np.mean(((ya - yb) / 2) ** 2)) / mean)


@dataclass(frozen=True)
class Estimate:
    """What :func:`render_to_target` did: ``error`` (the estimated relative RMSE of the image),
    ``spp`` (samples per pixel of the image, both halves), ``rounds``, ``seconds``, and ``stopped_by``
    (``"target"``, ``"time"``, ``"samples"`` or ``"rounds"``)."""

    error: float
    spp: int
    rounds: int
    seconds: float
    stopped_by: str

    def describe(self, target_error, time_budget) -> str:
        """One sentence on what was asked, what was done and why it stopped."""
        asked = " and ".join(p for p in (
            None if target_error is None else f"a relative error of {target_error:g}",
            None if time_budget is None else f"{time_budget:g} s") if p)
        why = {"target": "the estimate reached the target", "time": "the next round would pass the time budget",
               "samples": "the most samples per pixel were taken",
               "rounds": f"it stopped after {MAX_ROUNDS} rounds"}[self.stopped_by]
        return (f"asked for {asked}: {self.spp} samples per pixel in {self.rounds} round(s), {self.seconds:.1f} s; "
                f"estimated relative RMSE {self.error:.4f} (noise, from two independent halves); {why}")


def render_to_target(render_half, mask_of, *, target_error=None, time_budget=None, seed: int = 0,
                     max_spp: int = 1 << 16):
    """Render by rounds of two independent halves until ``target_error`` or ``time_budget``.

    ``render_half(spp, seed)`` renders one half (``spp`` samples per pixel, ``seed``) and returns
    ``(image, extra)``; ``mask_of(extra)`` gives the pixels that see geometry. ``target_error``: the
    estimated relative RMSE to reach (> 0); ``time_budget``: seconds (> 0) no round may be started
    past (a round that would end after it is cut to what the time allows, or not run); at least one
    round is always run. ``max_spp``: the most samples per pixel of each half. Returns ``(image,
    extra, Estimate)``, ``extra`` that of the first round (the primary hits do not depend on the
    samples).
    """
    if target_error is None and time_budget is None:
        raise ValueError("render_to_target: give target_error, time_budget or both")
    for name, value in (("target_error", target_error), ("time_budget", time_budget)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not math.isfinite(value) or value <= 0):
            raise ValueError(f"{name}: expected a positive number, got {value!r}")
    start = time.perf_counter()
    sum_a = sum_b = None
    extra = None
    n = 0  # samples per pixel of each half so far
    rounds = 0
    spp = FIRST_SPP
    error = math.inf
    stopped_by = "rounds"
    while rounds < MAX_ROUNDS:
        t0 = time.perf_counter()
        a, extra_a = render_half(spp, seed + 2 * rounds)
        b, _ = render_half(spp, seed + 2 * rounds + 1)
        took = time.perf_counter() - t0
        if extra is None:
            extra, mask = extra_a, mask_of(extra_a)
        a = np.asarray(a, np.float64) * spp
        b = np.asarray(b, np.float64) * spp
        sum_a = a if sum_a is None else sum_a + a
        sum_b = b if sum_b is None else sum_b + b
        n += spp
        rounds += 1
        error = relative_error(sum_a / n, sum_b / n, mask)
        if target_error is not None and error <= target_error:
            stopped_by = "target"
            break
        # the samples still missing: the noise falls as 1 / sqrt(samples)
        want = n if target_error is None else math.ceil(n * ((error / target_error) ** 2 * 1.1 - 1.0))
        want = max(1, min(int(want), max_spp - n))
        if time_budget is not None:
            left = time_budget - (time.perf_counter() - start)
            # at the last round's time per sample, with a tenth kept for the rest of the round
            affordable = int(0.9 * left / (took / spp)) if took > 0 else want
            if affordable < 1:
                stopped_by = "time"
                break
            want = affordable if target_error is None else min(want, affordable)
        if n >= max_spp:
            stopped_by = "samples"
            break
        spp = want
    image = ((sum_a + sum_b) / (2 * n)).astype(np.float32)
    return image, extra, Estimate(error=float(error), spp=2 * n, rounds=rounds,
                                  seconds=time.perf_counter() - start, stopped_by=stopped_by)
