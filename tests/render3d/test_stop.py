"""A long render stops at once: the ray tracer works in short kernel calls (tiles that shrink as the
samples grow) and looks for a stop request between them; the signal test of the command is in
tests/test_stop_commands.py."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import render3d
from render3d import raytrace as rt

ROOT = Path(__file__).resolve().parents[2]


def test_samples_per_pixel_have_an_upper_limit_that_says_why():
    scene = render3d.scenes.load("cornell-box")
    with pytest.raises(ValueError, match=r"spp must be at most 65,536, got 100,000,000: beyond that the noise"):
        rt.raytrace(scene, 4, 4, spp=100_000_000)
    with pytest.raises(ValueError, match=r"light_samples must be at most 4,096"):
        rt.raytrace(scene, 4, 4, light_samples=5000)


def test_tiles_cover_the_image_once_whatever_the_samples():
    import numpy as np

    for w, h, samples in ((37, 21, 1), (37, 21, 4), (37, 21, 300), (5, 3, 1 << 16), (16, 16, 17)):
        tiles = rt._tiles(w, h, samples)
        cover = np.zeros((h, w), int)
        for x0, y0, x1, y1 in tiles:
            assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h
            cover[y0:y1, x0:x1] += 1
        assert (cover == 1).all()
        per_tile = max((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in tiles)
        assert per_tile * samples <= max(rt.TILE ** 2, samples)


def test_a_kernel_call_takes_at_most_16_full_tiles_of_samples():
    for w, h, samples, depth in ((640, 480, 1, 5), (64, 64, 1 << 16, 5), (200, 100, 300, 3), (4, 4, 1, 1)):
        tiles = rt._tiles(w, h, samples)
        batch = rt._tile_batch(tiles, samples, depth)
        x0, y0, x1, y1 = tiles[0]
        assert 1 <= batch and (batch == 1 or batch * (x1 - x0) * (y1 - y0) * samples <= 16 * rt.TILE ** 2)
