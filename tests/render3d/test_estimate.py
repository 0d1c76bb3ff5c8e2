"""A sampled render's own error estimate (two independent halves) and renders to an error or a time."""

from __future__ import annotations

import numpy as np
import pytest

import render3d as r3
from render3d.estimate import LUMA, comparison_mask, relative_error, render_to_target


def test_the_half_difference_estimates_the_noise_of_the_mean():
    """Two renders = truth + independent noise of deviation s: their mean has noise s / sqrt(2),
    which is what the estimate gives (relative to the mean luminance)."""
    rng = np.random.default_rng(3)
    truth = rng.uniform(0.2, 0.8, (200, 300, 3))
    s = 0.05
    a = truth + rng.normal(0, s, truth.shape)
    b = truth + rng.normal(0, s, truth.shape)
    mask = np.ones(truth.shape[:2], bool)
    expected = (s / np.sqrt(2)) * np.sqrt(LUMA @ LUMA) / float(np.mean(truth @ LUMA))
    assert relative_error(a, b, mask) == pytest.approx(expected, rel=0.02)
    assert relative_error(a, a, mask) == 0.0
    assert relative_error(a, b, np.zeros_like(mask)) == 0.0


@pytest.fixture(scope="module")
def cornell():
    flat = r3.flatten(r3.scenes.load("cornell-box"))
    ref = r3.render(flat, 24, 24, method="raytrace", spp=2048, seed=1234)
    return flat, ref


def test_the_estimate_is_within_35_percent_of_the_error_measured_against_a_converged_render(cornell):
    flat, ref = cornell
    mask = comparison_mask(flat, ref.primitive_id)
    yr = ref.image[mask] @ LUMA
    for target in (0.1, 0.05):
        res = r3.render(flat, 24, 24, method="raytrace", target_error=target, seed=5)
        assert res.error_estimate <= target
        measured = float(np.sqrt(np.mean((res.image[mask] @ LUMA - yr) ** 2)) / yr.mean())
        spp = int(res.reason.split(" samples per pixel")[0].rsplit(" ", 1)[1])
        ref_noise = res.error_estimate * np.sqrt(spp / 2048)  # the reference's own noise, by the same rule
        true = np.sqrt(max(measured ** 2 - ref_noise ** 2, 0.0))
        assert 0.65 <= res.error_estimate / true <= 1.35, (target, res.error_estimate, true)
        assert "the estimate reached the target" in res.reason


def test_a_time_budget_alone_stops_on_time_and_says_so(cornell):
    flat, _ = cornell
    res = r3.render(flat, 24, 24, method="raytrace", time_budget=0.3)
    assert np.isfinite(res.error_estimate) and res.error_estimate > 0
    assert "0.3 s" in res.reason and ("time budget" in res.reason or "target" in res.reason)
    plain = r3.render(flat, 24, 24, method="raytrace", spp=4)
    assert plain.error_estimate is None and plain.reason == ""


def test_bad_requests_are_refused(cornell):
    flat, _ = cornell
    with pytest.raises(ValueError, match="ray tracer"):
        r3.render(flat, 16, 16, method="zbuffer", target_error=0.05)
    with pytest.raises(ValueError, match="spp: chosen by target_error"):
        r3.render(flat, 16, 16, method="raytrace", target_error=0.05, spp=16)
    for bad in (0, -0.1, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match="target_error: expected a positive number"):
            r3.render(flat, 16, 16, method="raytrace", target_error=bad)
    with pytest.raises(ValueError, match="give target_error, time_budget or both"):
        render_to_target(lambda spp, seed: None, lambda extra: None)
