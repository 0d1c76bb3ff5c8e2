"""Colour difference: CIEDE2000 over arrays of CIELAB pairs.

:func:`delta_e_2000` is the CIE 2000 colour-difference formula (Sharma, Wu and Dalal, "The CIEDE2000
color-difference formula: implementation notes, supplementary test data, and mathematical
observations", Color Research and Application 30(1), 2005), with the parametric factors
``k_L = k_C = k_H = 1``, in one parallel pass over the pixels (numba): the print pipeline takes it over
millions of pixels. Tested against the paper's published table and against colour-science.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["delta_e_2000"]


@njit(cache=True, nogil=True, parallel=True)
def _de2000(lab1, lab2, out):  # pragma: no cover - compiled
    n = lab1.shape[0]
    deg = math.pi / 180.0
    for i in prange(n):
        L1, a1, b1 = lab1[i, 0], lab1[i, 1], lab1[i, 2]
        L2, a2, b2 = lab2[i, 0], lab2[i, 1], lab2[i, 2]
        C1 = math.sqrt(a1 * a1 + b1 * b1)
        C2 = math.sqrt(a2 * a2 + b2 * b2)
        Cm = 0.5 * (C1 + C2)
        Cm7 = Cm ** 7
        G = 0.5 * (1.0 - math.sqrt(Cm7 / (Cm7 + 25.0 ** 7)))
        a1p = (1.0 + G) * a1
        a2p = (1.0 + G) * a2
        C1p = math.sqrt(a1p * a1p + b1 * b1)
        C2p = math.sqrt(a2p * a2p + b2 * b2)
        h1p = 0.0 if (a1p == 0.0 and b1 == 0.0) else math.atan2(b1, a1p) % (2 * math.pi)
        h2p = 0.0 if (a2p == 0.0 and b2 == 0.0) else math.atan2(b2, a2p) % (2 * math.pi)
        dLp = L2 - L1
        dCp = C2p - C1p
        if C1p * C2p == 0.0:
            dhp = 0.0
        else:
            dhp = h2p - h1p
            if dhp > math.pi:
                dhp -= 2 * math.pi
            elif dhp < -math.pi:
                dhp += 2 * math.pi
        dHp = 2.0 * math.sqrt(C1p * C2p) * math.sin(dhp / 2.0)
        Lmp = 0.5 * (L1 + L2)
        Cmp = 0.5 * (C1p + C2p)
        if C1p * C2p == 0.0:
            hmp = h1p + h2p
        elif abs(h1p - h2p) <= math.pi:
            hmp = 0.5 * (h1p + h2p)
        elif h1p + h2p < 2 * math.pi:
            hmp = 0.5 * (h1p + h2p + 2 * math.pi)
        else:
            hmp = 0.5 * (h1p + h2p - 2 * math.pi)
        T = (1.0 - 0.17 * math.cos(hmp - 30 * deg) + 0.24 * math.cos(2 * hmp) + 0.32 * math.cos(3 * hmp + 6 * deg)
             - 0.20 * math.cos(4 * hmp - 63 * deg))
        dtheta = 30 * deg * math.exp(-(((hmp / deg) - 275.0) / 25.0) ** 2)
        Cmp7 = Cmp ** 7
        RC = 2.0 * math.sqrt(Cmp7 / (Cmp7 + 25.0 ** 7))
        SL = 1.0 + 0.015 * (Lmp - 50.0) ** 2 / math.sqrt(20.0 + (Lmp - 50.0) ** 2)
        SC = 1.0 + 0.045 * Cmp
        SH = 1.0 + 0.015 * Cmp * T
        RT = -math.sin(2.0 * dtheta) * RC
        tl, tc, th = dLp / SL, dCp / SC, dHp / SH
        out[i] = math.sqrt(tl * tl + tc * tc + th * th + RT * tc * th)


def delta_e_2000(lab1, lab2) -> np.ndarray:
    """CIEDE2000 colour difference of two CIELAB arrays.

    Parameters
    ----------
    lab1, lab2 : array_like
        ``(..., 3)`` L*, a*, b* (broadcast against each other), any white point, both the same.

    Returns
    -------
    numpy.ndarray
        float64 of the broadcast shape without the last axis.

    Examples
    --------
    >>> round(float(delta_e_2000([50.0, 2.6772, -79.7751], [50.0, 0.0, -82.7485])), 4)
    2.0425
    """
    a = np.asarray(lab1, dtype=np.float64)
    b = np.asarray(lab2, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    if a.shape[-1] != 3:
        raise ValueError(f"delta_e_2000: expected Lab arrays (..., 3), got shape {a.shape}")
    shape = a.shape[:-1]
    out = np.empty(int(np.prod(shape)), dtype=np.float64)
    _de2000(np.ascontiguousarray(a.reshape(-1, 3)), np.ascontiguousarray(b.reshape(-1, 3)), out)
    return out.reshape(shape)
