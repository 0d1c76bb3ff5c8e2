"""A sampled render's own error estimate (two independent halves) and renders to an error or a time."""

from __future__ import annotations

import numpy as np
import pytest

import render3d as r3
from render3d.estimate import (
    LUMA,
    Part,
    comparison_mask,
    relative_error,
    render_to_target,
)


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
    with pytest.raises(ValueError, match=r"taken by the sampled methods \(raytrace, two-pass\), not by 'zbuffer'"):
        r3.render(flat, 16, 16, method="zbuffer", target_error=0.05)
    with pytest.raises(ValueError, match="gather: chosen by target_error"):
        r3.render(flat, 16, 16, method="two-pass", target_error=0.05, gather=16)
    with pytest.raises(ValueError, match="spp: chosen by target_error"):
        r3.render(flat, 16, 16, method="raytrace", target_error=0.05, spp=16)
    for bad in (0, -0.1, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match="target_error: expected a positive number"):
            r3.render(flat, 16, 16, method="raytrace", target_error=bad)
    with pytest.raises(ValueError, match="give target_error, time_budget or both"):
        render_to_target(lambda spp, seed: None, lambda extra: None)


def _noisy(truth, sigma, cost=0.0):
    """A synthetic sampled part: ``truth`` plus Gaussian noise of deviation ``sigma`` ((H, W) or a
    number) per sample, the mean of ``n`` samples (a number or an (H, W) array) seeded by ``seed``;
    ``cost`` seconds of busy work per sample of every pixel."""
    import time

    def render(n, seed):
        n = np.broadcast_to(np.asarray(n, np.float64), truth.shape[:2])
        took = cost * float(n.mean())
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < took:
            pass
        noise = np.random.default_rng(seed).normal(0.0, 1.0, truth.shape)
        s = np.broadcast_to(np.asarray(sigma, np.float64), truth.shape[:2])[..., None]
        return truth + noise * s / np.sqrt(np.maximum(n, 1))[..., None], None
    return render


def test_tiles_take_samples_in_proportion_to_their_noise_and_the_estimate_holds():
    """Noise 4 times as strong on the right half: the right's tiles take about 4 times the samples
    (the least squared error for the samples, n ~ sigma), and the estimate matches the truth."""
    truth = np.full((64, 64, 3), 0.5)
    sigma = np.where(np.arange(64)[None, :] < 32, 0.05, 0.2) * np.ones((64, 1))
    mask = np.ones((64, 64), bool)
    part = Part("samples per pixel", _noisy(truth, sigma), first=8, tile=16)
    image, _, est = render_to_target([part], lambda extra: mask, target_error=0.01)
    assert est.stopped_by == "target" and est.error <= 0.01
    lo, hi = est.tiles[0]
    assert 3.0 <= hi / lo <= 5.5, est.tiles
    measured = float(np.sqrt(np.mean((image @ LUMA - 0.5) ** 2)) / 0.5)
    assert 0.8 <= est.error / measured <= 1.25, (est.error, measured)
    # the least samples for that error: uniform sampling would need (mean sigma^2) / (mean sigma)^2 more
    uniform = np.mean(sigma ** 2) / np.mean(sigma) ** 2
    assert uniform > 1.3
    assert est.spp / 2 <= 1.25 * (np.mean(sigma) / (0.01 * 0.5)) ** 2 * np.sum(LUMA ** 2)


def test_parts_share_the_time_by_their_noise_and_cost():
    """Two parts, one 4 times as noisy and one 4 times as costly per sample: the least time for an
    error takes N_k ~ sqrt(s_k / c_k) samples, here 4 / sqrt(1/4) : 1 / sqrt(1) = 8 : 1... as
    measured, and the shares add in quadrature to the estimate."""
    truth = np.full((32, 32, 3), 0.25)
    mask = np.ones((32, 32), bool)
    a = Part("noisy", _noisy(truth, 0.2, cost=2e-4), first=8)
    b = Part("costly", _noisy(truth * 0, 0.05, cost=8e-4), first=8)
    _, _, est = render_to_target([a, b], lambda extra: mask, target_error=0.02)
    (_, na, ea), (_, nb, eb) = est.parts
    assert est.stopped_by == "target"
    assert 4.0 <= na / nb <= 16.0, est.parts
    assert est.error == pytest.approx(np.hypot(ea, eb), rel=1e-9)


def test_a_per_pixel_sample_map_renders_what_the_same_count_renders(cornell):
    flat, _ = cornell
    from render3d.raytrace import raytrace

    one = raytrace(flat, 20, 16, spp=4, seed=2, light_samples=2)
    mapped = raytrace(flat, 20, 16, spp=np.full((16, 20), 4), seed=2, light_samples=2)
    assert np.array_equal(one.image, mapped.image)
    assert np.array_equal(one.buffers.primitive_id, mapped.buffers.primitive_id)
    holes = np.full((16, 20), 4)
    holes[3:5, 7:9] = 0
    part = raytrace(flat, 20, 16, spp=holes, seed=2, light_samples=2)
    assert np.all(part.image[3:5, 7:9] == 0) and np.all(part.buffers.primitive_id[3:5, 7:9] == -1)
    keep = holes > 0
    assert np.array_equal(part.image[keep], one.image[keep])
    for bad, message in ((np.full((16, 19), 4), "must be 16 x 20"), (np.full((16, 20), -1), "0 to"),
                         (np.full((16, 20), 1.5), "whole numbers")):
        with pytest.raises(ValueError, match=message):
            raytrace(flat, 20, 16, spp=bad)
    # an array is per-pixel samples even for one pixel of one sample: jittered, not the pixel centre
    mapped_one, centre = raytrace(flat, 1, 1, spp=[[1]]), raytrace(flat, 1, 1, spp=1)
    assert isinstance(mapped_one.settings["spp"], float) and isinstance(centre.settings["spp"], int)
    assert mapped_one.stats["buffer_rays"] == 1 and centre.stats["buffer_rays"] == 0
    with pytest.raises(ValueError, match="adaptive sampling takes one spp"):
        raytrace(flat, 20, 16, spp=np.full((16, 20), 4), adaptive=True)


def test_the_two_pass_estimate_holds_against_a_converged_two_pass_render(cornell):
    """Against a many-sample render of the same radiosity solution (its bias shared), the two-pass
    render to an error has that error within 35 %, its parts named in the reason."""
    flat, _ = cornell
    ref = r3.render(flat, 24, 24, method="two-pass", max_patches=200, spp=128, gather=576, light_samples=4,
                    seed=99).image
    res = r3.render(flat, 24, 24, method="two-pass", max_patches=200, target_error=0.04, seed=7)
    mask = comparison_mask(flat, res.primitive_id)
    yr = ref[mask] @ LUMA
    measured = float(np.sqrt(np.mean((res.image[mask] @ LUMA - yr) ** 2)) / yr.mean())
    assert res.error_estimate <= 0.04
    assert 0.65 <= res.error_estimate / measured <= 1.35, (res.error_estimate, measured)
    assert "gather rays" in res.reason and "from the samples per pixel" in res.reason


def test_with_no_quality_given_a_noisy_render_aims_at_the_default_error(cornell):
    """No spp, gather, error or time: the ray tracer of an area light and the two-pass method render
    to DEFAULT_TARGET_ERROR and say so; a ray tracer of point lights alone traces one exact ray."""
    from render3d.estimate import DEFAULT_TARGET_ERROR

    flat, _ = cornell
    for method, extra in (("raytrace", {}), ("two-pass", {"max_patches": 100})):
        res = r3.render(flat, 32, 32, method=method, **extra)
        assert res.error_estimate is not None and res.error_estimate <= DEFAULT_TARGET_ERROR
        assert "rendered to the default error 0.03" in res.reason
    lit = r3.Scene(meshes=flat.scene.meshes, materials=flat.scene.materials,
                   lights=[r3.PointLight(position=(0.0, 1.5, 0.5), intensity=2.0)],
                   camera=flat.scene.camera)
    plain = r3.render(lit, 20, 20, method="raytrace")
    assert plain.error_estimate is None and plain.reason == ""
