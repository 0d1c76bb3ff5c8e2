"""halftone.dither: one entry point by name, the spellings users know, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

import halftone as H


@pytest.fixture(scope="module")
def img():
    return np.random.default_rng(9).random((16, 24))


def test_every_listed_method_runs_and_is_binary(img):
    for m in H.METHODS:
        out = H.dither(img, m)
        assert set(np.unique(out)) <= {0.0, 1.0}, m
        n = int(m[7:]) if m.startswith("pattern") else 1
        assert out.shape == (16 * n, 24 * n), m


@pytest.mark.parametrize("alias,target", [("fs", "floyd-steinberg"), ("Floyd-Steinberg", "floyd-steinberg"),
                                          ("jjn", "jarvis-judice-ninke"), ("sierra2", "sierra-2")])
def test_diffusion_aliases(img, alias, target):
    assert np.array_equal(H.dither(img, alias), H.error_diffusion(img, target))


@pytest.mark.parametrize("alias,target", [("bayer8", "o8x8"), ("BAYER4", "o4x4"), ("bayer16", "bayer16"),
                                          ("clustered8", "clustered8"), ("o3x3", "o3x3")])
def test_ordered_aliases(img, alias, target):
    assert np.array_equal(H.dither(img, alias), H.ordered_dither(img, target))


def test_options_pass_and_are_checked(img):
    assert np.array_equal(H.dither(img, "fs", serpentine=True, levels=3),
                          H.error_diffusion(img, "fs", serpentine=True, levels=3))
    assert np.array_equal(H.dither(img, "o8x8", levels=4), H.ordered_dither(img, "o8x8", levels=4))
    with pytest.raises(ValueError, match="serpentine"):
        H.dither(img, "o8x8", serpentine=True)
    with pytest.raises(ValueError, match="levels"):
        H.dither(img, "pattern3", levels=3)


def test_unknown_method_lists_valid(img):
    with pytest.raises(ValueError, match="expected one of floyd-steinberg.*o8x8.*pattern3"):
        H.dither(img, "riemersma")
