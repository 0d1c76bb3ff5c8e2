"""Variable-coefficient error diffusion: Ostromoukhov (2001) and Zhou-Fang threshold modulation (2003).

Both diffuse a pixel's error to three neighbours, right, down-left and down (mirrored on right-to-left
rows; serpentine order is part of both methods), with weights that depend on the pixel's *input* level
``k = round(255 I)``. The published tables cover levels 0 .. 127; level ``k > 127`` uses the entry of
``255 - k`` (the tables are symmetric about the middle grey). The weights are normalised by their sum.

* Ostromoukhov: a fixed threshold of 1/2 (white where ``v > 1/2``, ties dark).
* Zhou-Fang: coefficients optimised at key levels and linearly interpolated between them (on the
  normalised weights), and a threshold modulated per pixel by a uniform random value,
  ``t = 1/2 + strength(k) * u / 2`` with ``u`` uniform in [0, 1) (the authors' program:
  ``128 + (rand() % 128) * strength`` on the 0 .. 255 scale). ``strength`` is interpolated linearly
  between key levels as well. ``u`` is :func:`threshold_noise`: 24 bits from a counter-based hash of
  the seed and the pixel's position (SplitMix64's finaliser), computed inside the kernel, so a seed
  gives the same halftone and no noise image is drawn or stored.

Arithmetic: 28-bit fixed point in 64-bit integers (:func:`fixed_tables`; the kernel is
:func:`halftone._kernels.varcoeff_fixed`). Integer sums are exact, so the order of the additions does
not matter and the loop can keep its multiplications off the chain from one pixel to the next
(in floating point every operation waits for the previous pixel's). Each term is ``floor(e * w)``
on the 2^-28 grid and the down neighbour gets the rest of the error, so the error is conserved
exactly. The fixed point moves no decision on the test images against float64 (tested). Measured on
the 2048 x 2048 benchmark photograph (2-core VM): Ostromoukhov 25 ms in float64, 15 ms in fixed
point on one thread, 12 ms with the rows prepared on a second thread (Pillow's Floyd-Steinberg:
18 ms).

The numbers below are the authors' published data, entered by hand as facts (no program code was
taken); sources are named on each table. Their provenance is noted in the project's closing report.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "OSTROMOUKHOV_COEFFICIENTS",
    "ZHOU_FANG_KEY_COEFFICIENTS",
    "ZHOU_FANG_KEY_STRENGTHS",
    "ostromoukhov_weights",
    "zhou_fang_weights",
    "zhou_fang_strength",
    "fixed_tables",
    "noise_key",
    "threshold_noise",
]

#: V. Ostromoukhov, "A Simple and Efficient Error-Diffusion Algorithm", SIGGRAPH 2001 (pp. 567-572):
#: the author's coefficient table (right, down-left, down) for input levels 0 .. 127 (of 0 .. 255),
#: as distributed with the paper (varcoeffED) and reproduced identically by the implementations in
#: wide use (libpipi among them); one circulating variant differs in rows 23-71 and was not used.
#: Integers; each row is divided by its sum. Levels 128 .. 255 use row ``255 - k``.
OSTROMOUKHOV_COEFFICIENTS = np.array([
    [13, 0, 5], [13, 0, 5], [21, 0, 10], [7, 0, 4],                         # 0
    [8, 0, 5], [47, 3, 28], [23, 3, 13], [15, 3, 8],                        # 4
    [22, 6, 11], [43, 15, 20], [7, 3, 3], [501, 224, 211],                  # 8
    [249, 116, 103], [165, 80, 67], [123, 62, 49], [489, 256, 191],         # 12
    [81, 44, 31], [483, 272, 181], [60, 35, 22], [53, 32, 19],              # 16
    [237, 148, 83], [471, 304, 161], [3, 2, 1], [481, 314, 185],            # 20
    [354, 226, 155], [1389, 866, 685], [227, 138, 125], [267, 158, 163],    # 24
    [327, 188, 220], [61, 34, 45], [627, 338, 505], [1227, 638, 1075],      # 28
    [20, 10, 19], [1937, 1000, 1767], [977, 520, 855], [657, 360, 551],     # 32
    [71, 40, 57], [2005, 1160, 1539], [337, 200, 247], [2039, 1240, 1425],  # 36
    [257, 160, 171], [691, 440, 437], [1045, 680, 627], [301, 200, 171],    # 40
    [177, 120, 95], [2141, 1480, 1083], [1079, 760, 513], [725, 520, 323],  # 44
    [137, 100, 57], [2209, 1640, 855], [53, 40, 19], [2243, 1720, 741],     # 48
    [565, 440, 171], [759, 600, 209], [1147, 920, 285], [2311, 1880, 513],  # 52
    [97, 80, 19], [335, 280, 57], [1181, 1000, 171], [793, 680, 95],        # 56
    [599, 520, 57], [2413, 2120, 171], [405, 360, 19], [2447, 2200, 57],    # 60
    [11, 10, 0], [158, 151, 3], [178, 179, 7], [1030, 1091, 63],            # 64
    [248, 277, 21], [318, 375, 35], [458, 571, 63], [878, 1159, 147],       # 68
    [5, 7, 1], [172, 181, 37], [97, 76, 22], [72, 41, 17],                  # 72
    [119, 47, 29], [4, 1, 1], [4, 1, 1], [4, 1, 1],                         # 76
    [4, 1, 1], [4, 1, 1], [4, 1, 1], [4, 1, 1],                             # 80
    [4, 1, 1], [4, 1, 1], [65, 18, 17], [95, 29, 26],                       # 84
    [185, 62, 53], [30, 11, 9], [35, 14, 11], [85, 37, 28],                 # 88
    [55, 26, 19], [80, 41, 29], [155, 86, 59], [5, 3, 2],                   # 92
    [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2],                             # 96
    [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2],                             # 100
    [5, 3, 2], [5, 3, 2], [5, 3, 2], [5, 3, 2],                             # 104
    [305, 176, 119], [155, 86, 59], [105, 56, 39], [80, 41, 29],            # 108
    [65, 32, 23], [55, 26, 19], [335, 152, 113], [85, 37, 28],              # 112
    [115, 48, 37], [35, 14, 11], [355, 136, 109], [30, 11, 9],              # 116
    [365, 128, 107], [185, 62, 53], [25, 8, 7], [95, 29, 26],               # 120
    [385, 112, 103], [65, 18, 17], [395, 104, 101], [4, 1, 1],              # 124
], dtype=np.int64)

#: B. Zhou and X. Fang, "Improving Mid-tone Quality of Variable-Coefficient Error Diffusion Using
#: Threshold Modulation", SIGGRAPH 2003: the authors' optimised coefficients at their key levels,
#: rows ``(level, right, down-left, down)`` (0 .. 127 of 0 .. 255), as in the authors' program (TMED,
#: 2003-04-25). Between key levels the normalised weights are interpolated linearly.
ZHOU_FANG_KEY_COEFFICIENTS = np.array([
    [0, 13, 0, 5],
    [1, 1300249, 0, 499250],
    [2, 214114, 287, 99357],
    [3, 351854, 0, 199965],
    [4, 801100, 0, 490999],
    [10, 704075, 297466, 303694],
    [22, 46613, 31917, 21469],
    [32, 47482, 30617, 21900],
    [40, 45959, 24089, 29950],
    [44, 43024, 42131, 14826],
    [64, 36411, 43219, 20369],
    [72, 38477, 53843, 7678],
    [77, 40503, 51547, 7948],
    [85, 35865, 34108, 30026],
    [95, 34117, 36899, 28983],
    [102, 35132, 36059, 28807],
    [107, 16477, 18810, 14712],
    [112, 33360, 37954, 28685],
    [127, 35269, 36066, 28664],
], dtype=np.int64)

#: Zhou and Fang (SIGGRAPH 2003): threshold-modulation strength (fraction of the full modulation) at
#: key levels ``(level, strength)``, linearly interpolated between them; these break points reproduce
#: the authors' interpolated per-level table (TMED), which truncates to whole percent.
ZHOU_FANG_KEY_STRENGTHS = np.array([
    [0, 0.00], [44, 0.34], [64, 0.50], [80, 1.00], [85, 1.00], [95, 0.17],
    [102, 0.50], [107, 0.70], [112, 0.79], [127, 1.00],
])


def _mirror(half: np.ndarray) -> np.ndarray:
    """Levels 0 .. 127 to 0 .. 255: level ``k > 127`` takes entry ``255 - k``."""
    return np.concatenate([half, half[::-1]], axis=0)


def ostromoukhov_weights() -> np.ndarray:
    """(256, 3) float64 fractions (right, down-left, down) per input level, each row summing to 1."""
    c = OSTROMOUKHOV_COEFFICIENTS.astype(np.float64)
    return np.ascontiguousarray(_mirror(c / c.sum(axis=1, keepdims=True)))


def zhou_fang_weights() -> np.ndarray:
    """(256, 3) float64 fractions per input level: the key levels' normalised weights, interpolated."""
    keys = ZHOU_FANG_KEY_COEFFICIENTS
    lv = keys[:, 0].astype(np.float64)
    c = keys[:, 1:].astype(np.float64)
    c = c / c.sum(axis=1, keepdims=True)
    x = np.arange(128, dtype=np.float64)
    half = np.stack([np.interp(x, lv, c[:, j]) for j in range(3)], axis=1)
    half /= half.sum(axis=1, keepdims=True)
    return np.ascontiguousarray(_mirror(half))


def zhou_fang_strength() -> np.ndarray:
    """(256,) float64 threshold-modulation strength per input level, in [0, 1]."""
    k = ZHOU_FANG_KEY_STRENGTHS
    half = np.interp(np.arange(128, dtype=np.float64), k[:, 0], k[:, 1])
    return np.ascontiguousarray(_mirror(half))


_MASK64 = (1 << 64) - 1


def fixed_tables(wtab: np.ndarray, strength: np.ndarray):
    """Per-level integer tables of the fixed-point kernel (:func:`halftone._kernels.varcoeff_fixed`):
    ``tab`` (256, 2): the right and down-left weights times 2^28, rounded;
    ``amp`` (256,): ``round(strength * 2^27)``, the threshold modulation's amplitude. ``wtab``'s rows
    must sum to 1 (the down neighbour takes the rest)."""
    from ._kernels import FIX_BITS

    wtab = np.asarray(wtab, dtype=np.float64)
    if wtab.shape != (256, 3) or not np.allclose(wtab.sum(axis=1), 1.0, rtol=0, atol=1e-9):
        raise ValueError("variable-coefficient weights: expected (256, 3) rows summing to 1")
    one = 1 << FIX_BITS
    w0 = np.rint(wtab[:, 0] * one).astype(np.int64)
    w1 = np.rint(wtab[:, 1] * one).astype(np.int64)
    amp = np.rint(np.asarray(strength, dtype=np.float64) * (one // 2)).astype(np.int64)
    return np.ascontiguousarray(np.stack([w0, w1], axis=1)), amp


def noise_key(seed) -> np.uint64:
    """The 64-bit key of a seed (any Python integer): SplitMix64's first output for it."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed: expected an integer, got {seed!r}")
    from ._kernels import noise_key as key_of

    return np.uint64(key_of(np.uint64(int(seed) & _MASK64)))


def threshold_noise(shape, seed=0) -> np.ndarray:
    """Zhou-Fang's modulation values ``u * 2^24`` (int64 in [0, 2^24)) of an image of ``shape``: what
    the kernel computes at each pixel (:func:`halftone._kernels.noise24`); ``u = threshold_noise / 2^24``
    is uniform in [0, 1) and independent between pixels to the hash's quality."""
    from ._kernels import noise_plane

    out = np.empty(tuple(int(n) for n in shape), dtype=np.int64)
    noise_plane(noise_key(seed), out)
    return out
