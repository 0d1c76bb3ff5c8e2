"""Slow plain-Python reference of the variable-coefficient methods (Ostromoukhov, Zhou-Fang) in the
fixed-point arithmetic that halftone.varcoeff documents, written straight from that description:
Python integers (exact), a full error array, neighbours right, down-left and down (mirrored on
right-to-left rows), each term ``floor(e * w / 2^28)`` (the down neighbour gets the rest)."""

from __future__ import annotations

import numpy as np

from colorproc import srgb_to_linear
from halftone.varcoeff import fixed_tables, threshold_noise

ONE = 1 << 28


def reference(img, table, strength=None, seed=None, serpentine=True, linear=False):
    """The halftone (0.0 / 1.0, float64) of ``img`` (2-D float32 or float64, clamped to [0, 1]).
    ``strength`` and ``seed`` given: Zhou-Fang's threshold ``1/2 + strength(k) u / 2``."""
    img = np.asarray(img)
    h, w = img.shape
    clamped = np.clip(img, img.dtype.type(0), img.dtype.type(1))
    clamped = np.where(np.isnan(img), img.dtype.type(0), clamped)
    levels = np.rint(clamped * img.dtype.type(255)).astype(np.int64)  # in the input's dtype
    work = np.asarray(srgb_to_linear(np.clip(img, 0, 1)), dtype=np.float64) if linear else clamped
    tab, amp = fixed_tables(table, np.zeros(256) if strength is None else strength)
    noise = threshold_noise((h, w), seed) if strength is not None else None
    err = [[0] * w for _ in range(h)]
    out = np.zeros((h, w))
    for y in range(h):
        d = -1 if serpentine and y % 2 == 1 else 1
        for x in (range(w - 1, -1, -1) if d < 0 else range(w)):
            k = int(levels[y, x])
            v = int(float(work[y, x]) * float(ONE) + 0.5) + err[y][x]
            t = ONE // 2 + ((int(amp[k]) * int(noise[y, x])) >> 24 if noise is not None else 0)
            white = v > t
            out[y, x] = 1.0 if white else 0.0
            e = v - (ONE if white else 0)
            c0 = (e * int(tab[k, 0])) >> 28
            c1 = (e * int(tab[k, 1])) >> 28
            for (dy, dx), c in zip(((0, d), (1, -d), (1, 0)), (c0, c1, e - c0 - c1)):
                if 0 <= y + dy < h and 0 <= x + dx < w:
                    err[y + dy][x + dx] += c
    return out
