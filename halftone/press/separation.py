"""Separation through the printer model.

The printer model is :mod:`halftone.press.printer`'s: Neugebauer primaries (ISO 12647-2 coated stock)
weighted by Demichel's equations or by the screens' measured overlap (below), with Yule-Nielsen
exponent ``n`` (:func:`halftone.press.printer.contone_prediction`).
:func:`separate_model` inverts it: for every sRGB pixel it finds the C, M, Y, K coverages whose
predicted print has the pixel's colour, with black generation and a total ink limit.

Colour and rendering intent
---------------------------
Input pixels are gamma-encoded sRGB (IEC 61966-2-1, D65). They are decoded, converted to XYZ (D65) and
compared with the print in CIELAB D50 after the Bradford adaptation simulate.py uses
(:func:`halftone.press.printer.xyz_d65_to_lab_d50`); the print itself is absolute colorimetry (paper is
L* 95, b* -2).

``intent="relative"`` (the default; media-relative colorimetric, what users expect of a preview):
    the display white is mapped to the paper: the pixel's XYZ (D65-adapted) is scaled per component
    by ``paper / white`` (the ICC media-white scaling), so sRGB white prints as bare paper and every
    colour keeps its position relative to the paper. No black-point compensation: colours darker than
    the printable black are clipped (below).
``intent="absolute"``:
    the pixel's colour itself is the target; sRGB white (L* 100) is not printable on this paper and
    maps to the paper.

Black generation and the ink limit
----------------------------------
K is the printer-model analogue of colorproc's ``K = gcr * min(C, M, Y)``: there, ``min(C, M, Y)`` is
the most black that can replace the grey component (one chromatic ink reaches 0); here
``K_max`` is the most black with which the model can still print the colour (found by a search over
K with C, M, Y solved at each K; at ``K_max`` one chromatic ink has reached 0 or the colour cannot be
kept), and ``K = gcr * K_max``. ``gcr=0`` prints with C, M, Y only (K = 0 on every pixel, even where
the ink limit then clips a dark colour); ``gcr=1`` leaves at most two chromatic inks (K-only, within
the solver tolerance, for greys whose hue the K tints match). Where ``gcr * K_max`` is too little
black to print the colour within the ink limit (dark colours), K is raised to the least black that
does (``K_min``; colorproc's "extra grey-component replacement").

C, M, Y at the chosen K are solved by a damped Gauss-Newton (Levenberg-Marquardt) iteration on the
CIELAB residual, with box bounds ``[0, 1]`` (active-set: an ink at a bound whose gradient points out
is frozen) and the total ink limit ``C + M + Y + K <= ink_limit`` (each step is projected onto that
capped simplex). The limit therefore holds on every solved colour, and since the lookup table below
interpolates convex combinations of solved nodes, on every pixel.

Gamut mapping: a colour the model cannot print (residual above :data:`GAMUT_TOLERANCE`) gets the
printable colour of minimum CIELAB distance (minimum-Delta E*ab clipping): the solver's bounded
least-squares optimum, over K as well (on the K search grid) when ``gcr > 0``. This keeps lightness
and hue where the gamut surface allows and moves the least; it is not hue-preserving in general.

Speed: a 3-D lookup table
-------------------------
:func:`separation_lut` solves the model at the nodes of a ``grid**3`` lattice over encoded sRGB
(LM per node in numba, parallel over nodes), cached per ``(gcr, ink_limit, yn_n, intent, grid)`` in
the process and on disk (:func:`lut_cache_path`); :func:`apply_lut` interpolates images through it tetrahedrally (numba, parallel over rows).
Tetrahedral interpolation keeps the grey axis on its own nodes (greys are interpolated only from
grey nodes), and is a convex combination, so bounds and the ink limit hold exactly.

Ink overlap
-----------
Demichel's weights assume the inks' dots overlap at random; the rotated rosette (C 15, M 75,
K 45 degrees) correlates the THREE-way overlap of C, M and K (pairwise overlaps match the products
to 6e-4, but the C+M+K term is off by about 0.018 of the area for a 50/40/30/30 patch), which
linearisation cannot fix: up to 1.6 CIEDE2000 on four-ink patches. Every model function here takes
``overlap`` (:class:`halftone.press.overlap.InkOverlap`, e.g. :func:`halftone.press.overlap.screen_overlap` of
the screens that will print): the combination areas are then the ones the screens really give
(measured on them), the solver inverts that model (its Jacobian includes the overlap term) and the
lookup table is cached per overlap table. ``None`` is Demichel.
"""

from __future__ import annotations

import functools
import hashlib
import math
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from colorproc.checks import check_choice
from colorproc.jit import njit
from colorproc.parallel import run_in_batches, run_over
from colorproc.cie import D50_WHITE, XYZ_D50_FROM_D65, XYZ_FROM_LINEAR_RGB, xyz_d65_to_lab_d50
from colorproc.transfer import srgb_to_linear

from .overlap import DEMICHEL, InkOverlap, add_departure, check_overlap, overlap_args
from .printer import PRIMARIES_XYZ, _check_n

__all__ = [
    "INTENTS",
    "GAMUT_TOLERANCE",
    "DEFAULT_GRID",
    "SeparationLUT",
    "ink_totals",
    "model_lab",
    "target_lab",
    "solve_separation",
    "separation_lut",
    "apply_lut",
    "separate_model",
    "lut_cache_path",
    "ALGORITHM_VERSION",
    "media_relative_xyz",
]

#: Rendering intents of :func:`separate_model`.
INTENTS = ("relative", "absolute")
#: CIELAB distance (Delta E*ab) below which the solver's residual counts as "printable".
GAMUT_TOLERANCE = 0.1
#: Nodes per axis of the default separation lookup table.
DEFAULT_GRID = 17

_K_GRID = np.linspace(0.0, 1.0, 9)
_BISECT = 6
_WHITE_XYZ = np.ones(3) @ XYZ_FROM_LINEAR_RGB.T  # XYZ of sRGB white (D65, Y = 1)
_M50 = np.ascontiguousarray(XYZ_D50_FROM_D65)
_W50 = np.ascontiguousarray(D50_WHITE, dtype=np.float64)


def _check_intent(intent) -> str:
    return check_choice(intent, INTENTS, "intent")


def _check_gcr(gcr) -> float:
    g = float(gcr)
    if not (0.0 <= g <= 1.0):
        raise ValueError(f"gcr: expected a value in [0, 1], got {gcr!r}")
    return g


def _check_limit(ink_limit) -> float:
    if ink_limit is None:
        return 4.0
    v = float(ink_limit)
    if not (0.0 < v <= 4.0):
        raise ValueError(f"ink_limit: expected a total ink in (0, 4] (3.0 = 300 %), got {ink_limit!r}")
    return v


# ---------------------------------------------------------------------------------------------------
# The model and its Jacobian
# ---------------------------------------------------------------------------------------------------

@njit(cache=True, nogil=True)
def _model_point(x, root, table, r, n, m50, white, jac, lab, J):  # pragma: no cover - compiled
    """Lab of coverages x (4,) into lab (3,), and d Lab / d x into J (3, 4) when ``jac``; ``table``,
    ``r``: the overlap departure (:func:`halftone.press.overlap.add_departure`; a 1-node table: Demichel)."""
    S = np.zeros(3)
    dS = np.zeros((3, 4))
    fac = np.empty(4)
    xyz = np.empty(3)
    d65 = np.empty((3, 4))
    f = np.empty(3)
    fp = np.empty(3)
    for i in range(16):
        for j in range(4):
            fac[j] = x[j] if (i >> (3 - j)) & 1 else 1.0 - x[j]
        w = fac[0] * fac[1] * fac[2] * fac[3]
        for e in range(3):
            S[e] += w * root[i, e]
        if jac:
            for j in range(4):
                o = 1.0
                for q in range(4):
                    if q != j:
                        o *= fac[q]
                if not ((i >> (3 - j)) & 1):
                    o = -o
                for e in range(3):
                    dS[e, j] += o * root[i, e]
    add_departure(x, table, r, S, dS, jac)
    for e in range(3):
        s = max(S[e], 1e-300)
        xyz[e] = s ** n
        g = n * s ** (n - 1.0)
        for j in range(4):
            d65[e, j] = g * dS[e, j]
    for e in range(3):
        t = (m50[e, 0] * xyz[0] + m50[e, 1] * xyz[1] + m50[e, 2] * xyz[2]) / white[e]
        if t > 216.0 / 24389.0:
            c = np.cbrt(t)
            f[e] = c
            fp[e] = 1.0 / (3.0 * c * c) / white[e]
        else:
            f[e] = (24389.0 / 27.0 * t + 16.0) / 116.0
            fp[e] = 24389.0 / 27.0 / 116.0 / white[e]
    lab[0] = 116.0 * f[1] - 16.0
    lab[1] = 500.0 * (f[0] - f[1])
    lab[2] = 200.0 * (f[1] - f[2])
    if jac:
        for j in range(4):
            g0 = fp[0] * (m50[0, 0] * d65[0, j] + m50[0, 1] * d65[1, j] + m50[0, 2] * d65[2, j])
            g1 = fp[1] * (m50[1, 0] * d65[0, j] + m50[1, 1] * d65[1, j] + m50[1, 2] * d65[2, j])
            g2 = fp[2] * (m50[2, 0] * d65[0, j] + m50[2, 1] * d65[1, j] + m50[2, 2] * d65[2, j])
            J[0, j] = 116.0 * g1
            J[1, j] = 500.0 * (g0 - g1)
            J[2, j] = 200.0 * (g1 - g2)


@njit(cache=True, nogil=True)
def _model_kernel(x, root, table, r, n, m50, white, jac, lab, J):  # pragma: no cover - compiled
    for p in range(x.shape[0]):
        _model_point(x[p], root, table, r, n, m50, white, jac, lab[p], J[p if jac else 0])


@njit(cache=True, nogil=True)
def _project_point(x, cap):  # pragma: no cover - compiled
    """Euclidean projection of x (3,) onto {0 <= x <= 1, sum x <= cap}, in place."""
    s = 0.0
    for e in range(3):
        x[e] = min(max(x[e], 0.0), 1.0)
        s += x[e]
    if s <= cap:
        return
    if cap <= 0.0:
        x[:] = 0.0
        return
    lo = 0.0
    hi = 1.0
    y = np.empty(3)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        t = 0.0
        for e in range(3):
            t += min(max(x[e] - mid, 0.0), 1.0)
        if t > cap:
            lo = mid
        else:
            hi = mid
    for e in range(3):
        y[e] = min(max(x[e] - hi, 0.0), 1.0)
    x[:] = y


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _solve_kernel(target, k, cap, x0, root, table, rt, n, m50, white, iters, x_out, res_out, i0, i1):  # pragma: no cover
    """Points ``i0 .. i1 - 1``."""
    for p in range(i0, i1):
        x = np.empty(4)
        xn = np.empty(4)
        lab = np.empty(3)
        J = np.empty((3, 4))
        labn = np.empty(3)
        Jn = np.empty((3, 4))
        H = np.empty((3, 3))
        g = np.empty(3)
        st = np.empty(3)
        fr = np.empty(3, dtype=np.bool_)
        for e in range(3):
            x[e] = x0[p, e]
        x[3] = k[p]
        _project_point(x[:3], cap[p])
        _model_point(x, root, table, rt, n, m50, white, True, lab, J)
        cost = 0.0
        for e in range(3):
            cost += (lab[e] - target[p, e]) ** 2
        lam = 1e-3
        for _ in range(iters):
            if cost < 1e-16:
                break
            for a in range(3):
                acc = 0.0
                for e in range(3):
                    acc += J[e, a] * (lab[e] - target[p, e])
                g[a] = acc
                fr[a] = (x[a] <= 0.0 and acc > 0.0) or (x[a] >= 1.0 and acc < 0.0)
            for a in range(3):
                for b in range(3):
                    if fr[a] or fr[b]:
                        H[a, b] = 0.0
                    else:
                        acc = 0.0
                        for e in range(3):
                            acc += J[e, a] * J[e, b]
                        H[a, b] = acc
            for a in range(3):
                if fr[a]:
                    H[a, a] = 1.0
                    g[a] = 0.0
                else:
                    H[a, a] += lam * (H[a, a] + 1e-6)
            # Gaussian elimination (H is symmetric positive definite)
            M = H.copy()
            r = -g
            for c in range(3):
                piv = M[c, c]
                for rr in range(c + 1, 3):
                    fct = M[rr, c] / piv
                    for cc in range(c, 3):
                        M[rr, cc] -= fct * M[c, cc]
                    r[rr] -= fct * r[c]
            for c in range(2, -1, -1):
                acc = r[c]
                for cc in range(c + 1, 3):
                    acc -= M[c, cc] * st[cc]
                st[c] = acc / M[c, c]
            for e in range(3):
                xn[e] = x[e] + st[e]
            xn[3] = x[3]
            _project_point(xn[:3], cap[p])
            _model_point(xn, root, table, rt, n, m50, white, True, labn, Jn)
            cn = 0.0
            for e in range(3):
                cn += (labn[e] - target[p, e]) ** 2
            if cn < cost:
                moved = 0.0
                for e in range(3):
                    moved = max(moved, abs(xn[e] - x[e]))
                gain = cost - cn
                x[:] = xn
                lab[:] = labn
                J[:, :] = Jn
                cost = cn
                lam = max(lam * 0.3, 1e-9)
                if moved < 1e-12 or gain < 1e-10 * cost:
                    break
            else:
                lam *= 10.0
                if lam > 1e6:
                    break
        for e in range(3):
            x_out[p, e] = x[e]
        res_out[p] = np.sqrt(cost)


@functools.lru_cache(maxsize=8)
def _root(n):
    return np.ascontiguousarray(PRIMARIES_XYZ ** (1.0 / n))


@functools.lru_cache(maxsize=32)
def _overlap_args(n, overlap):
    return overlap_args(overlap, _root(n))


def _model(x, n, jac=True, overlap=None):
    """Lab (D50) of the model at coverages ``x`` (N, 4) and d Lab / d x (N, 3, 4) (or None)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    N = x.shape[0]
    lab = np.empty((N, 3))
    J = np.empty((N, 3, 4) if jac else (1, 3, 4))
    _model_kernel(x, _root(n), *_overlap_args(n, overlap), float(n), _M50, _W50, jac, lab, J)
    return lab, (J if jac else None)


def model_lab(cmyk, yn_n: float = 1.7, overlap=None) -> np.ndarray:
    """CIELAB (D50) of the printer model for contone coverages ``cmyk`` (..., 4) in [0, 1]
    (``overlap``: the screens' :class:`halftone.press.overlap.InkOverlap`; None: Demichel).

    The same colour as ``xyz_d65_to_lab_d50(contone_prediction(cmyk, yn_n, overlap=overlap).xyz)``,
    in float64.
    """
    c = np.asarray(cmyk, dtype=np.float64)
    if c.shape[-1:] != (4,):
        raise ValueError(f"model_lab: cmyk must have 4 channels last, got shape {c.shape}")
    if not np.all(np.isfinite(c)) or c.min(initial=0) < 0 or c.max(initial=0) > 1:
        raise ValueError("model_lab: coverages must be finite and in [0, 1]")
    lab, _ = _model(c.reshape(-1, 4), _check_n(yn_n), jac=False, overlap=overlap)
    return lab.reshape(c.shape[:-1] + (3,))


def target_lab(srgb, intent: str = "relative") -> np.ndarray:
    """The CIELAB (D50) colour the print should have for encoded sRGB pixels ``srgb`` (..., 3).

    ``relative``: the pixel's XYZ (D65) scaled per component by ``paper / white`` (display white ->
    paper); ``absolute``: the pixel's own colour. Both adapted D65 -> D50 by Bradford as in
    :mod:`halftone.press.printer`.
    """
    intent = _check_intent(intent)
    rgb = np.asarray(srgb, dtype=np.float64)
    if rgb.shape[-1:] != (3,):
        raise ValueError(f"target_lab: srgb must have 3 channels last, got shape {rgb.shape}")
    xyz = np.asarray(srgb_to_linear(rgb), dtype=np.float64) @ XYZ_FROM_LINEAR_RGB.T
    if intent == "relative":
        xyz = xyz * (PRIMARIES_XYZ[0] / _WHITE_XYZ)
    return xyz_d65_to_lab_d50(xyz)


def media_relative_xyz(xyz_print, paper=None) -> np.ndarray:
    """Inverse of the relative intent's white mapping: print XYZ (D65-adapted) scaled by white/paper
    (``paper``: the paper's XYZ, default the standard primaries' paper); float32 stays float32, anything
    else is float64."""
    paper = PRIMARIES_XYZ[0] if paper is None else np.asarray(paper, dtype=np.float64)
    arr = np.asarray(xyz_print)
    dtype = np.float32 if arr.dtype == np.float32 else np.float64
    return np.asarray(arr, dtype) * (_WHITE_XYZ / paper).astype(dtype)


# ---------------------------------------------------------------------------------------------------
# The solver
# ---------------------------------------------------------------------------------------------------

def _solve_cmy(target, k, cap, x0, n, overlap=None, iters=100):
    """Bounded, ink-limited least squares of Lab(c, m, y, k) - target over (c, m, y), per point.

    Returns ``(cmy (N, 3), residual (N,) Delta E*ab)``.
    """
    N = len(target)
    x = np.empty((N, 3))
    res = np.empty(N)
    if N:
        args = (np.ascontiguousarray(target, dtype=np.float64), np.ascontiguousarray(k, dtype=np.float64),
                np.ascontiguousarray(cap, dtype=np.float64), np.ascontiguousarray(x0, dtype=np.float64),
                _root(n), *_overlap_args(n, overlap), float(n), _M50, _W50, int(iters), x, res)
        run_over(N, lambda a, b: _solve_kernel(*args, a, b), smallest=256)
    return x, res


def _initial_cmy(rgb, k):
    cmy = 1.0 - np.asarray(rgb, dtype=np.float64)
    return np.clip((cmy - k[:, None]) / np.maximum(1.0 - k[:, None], 1e-6), 0.0, 1.0)


def solve_separation(srgb, gcr: float = 0.8, ink_limit: float | None = 3.0, yn_n: float = 1.7,
                     intent: str = "relative", overlap=None):
    """Dense separation: solve the model for every pixel (no lookup table; the reference for it).

    Parameters
    ----------
    srgb : array_like, shape (..., 3)
        Encoded sRGB in [0, 1].
    gcr, ink_limit, yn_n, intent, overlap
        As :func:`separate_model`.

    Returns
    -------
    cmyk : numpy.ndarray, shape (..., 4), float64
        Coverages in [0, 1] with ``sum <= ink_limit``.
    residual : numpy.ndarray, shape (...)
        Delta E*ab between the model's colour of ``cmyk`` and :func:`target_lab`; below
        :data:`GAMUT_TOLERANCE` the colour is printable (in gamut), above it was gamut-clipped.
    """
    gcr = _check_gcr(gcr)
    limit = _check_limit(ink_limit)
    n = _check_n(yn_n)
    rgb = np.asarray(srgb, dtype=np.float64)
    if rgb.shape[-1:] != (3,):
        raise ValueError(f"solve_separation: srgb must have 3 channels last, got shape {rgb.shape}")
    if not np.all(np.isfinite(rgb)) or rgb.min(initial=0) < 0 or rgb.max(initial=0) > 1:
        raise ValueError("solve_separation: srgb must be finite and in [0, 1]")
    shape = rgb.shape[:-1]
    rgb = rgb.reshape(-1, 3)
    T = target_lab(rgb, intent)
    N = len(T)
    tol = GAMUT_TOLERANCE

    def at(T_, kv, x0):
        kv = np.minimum(kv, limit)
        return _solve_cmy(T_, kv, limit - kv, x0, n, overlap)

    if gcr == 0.0 or N == 0:
        k = np.zeros(N)
        cmy, res = at(T, k, _initial_cmy(rgb, k))
        return np.concatenate([cmy, k[:, None]], 1).reshape(shape + (4,)), res.reshape(shape)

    # residual on the K grid (warm-started along K)
    nk = len(_K_GRID)
    R = np.empty((nk, N))
    X = np.empty((nk, N, 3))
    x0 = _initial_cmy(rgb, np.zeros(N))
    for j, kv in enumerate(_K_GRID):
        kk = np.full(N, kv)
        X[j], R[j] = at(T, kk, x0 if j == 0 else X[j - 1])
        if j == 0:
            continue
        # a fresh start too, where the warm start did worse
        xf, rf = at(T, kk, _initial_cmy(rgb, kk))
        better = rf < R[j]
        X[j][better], R[j][better] = xf[better], rf[better]
    Kg = np.minimum(_K_GRID, limit)
    feas = (R < tol) & (_K_GRID[:, None] <= limit)
    anyf = feas.any(axis=0)
    jmax = nk - 1 - np.argmax(feas[::-1], axis=0)
    jmin = np.argmax(feas, axis=0)

    k = np.empty(N)
    x_init = np.empty((N, 3))
    # out of gamut: the grid K of least residual (minimum-Delta E clip over K)
    oog = ~anyf
    if np.any(oog):
        io = np.nonzero(oog)[0]
        jb = np.argmin(R[:, io], axis=0)
        k[io] = Kg[jb]
        x_init[io] = X[jb, io]
        # refine around the best grid K by golden-section search on [K_{j-1}, K_{j+1}]
        a = _K_GRID[np.maximum(jb - 1, 0)]
        b = np.minimum(_K_GRID[np.minimum(jb + 1, nk - 1)], limit)
        best_r = R[jb, io]
        To, xo = T[io], X[jb, io]
        phi = 0.5 * (math.sqrt(5.0) - 1.0)
        for _ in range(_BISECT):
            c1 = b - phi * (b - a)
            c2 = a + phi * (b - a)
            x1, r1 = at(To, c1, xo)
            x2, r2 = at(To, c2, xo)
            left = r1 <= r2
            b = np.where(left, c2, b)
            a = np.where(left, a, c1)
            rc = np.where(left, r1, r2)
            kc = np.where(left, c1, c2)
            xc = np.where(left[:, None], x1, x2)
            imp = rc < best_r
            best_r = np.where(imp, rc, best_r)
            k[io[imp]] = kc[imp]
            x_init[io[imp]] = xc[imp]
    ig = np.nonzero(anyf)[0]
    if ig.size:
        Ti = T[ig]
        # K_max: bisect between the last feasible grid K and the next one
        lo = _K_GRID[jmax[ig]].copy()
        hi = np.where(jmax[ig] < nk - 1, _K_GRID[np.minimum(jmax[ig] + 1, nk - 1)], lo)
        xlo = X[jmax[ig], ig]
        for _ in range(_BISECT):
            mid = 0.5 * (lo + hi)
            xm, rm = at(Ti, mid, xlo)
            ok = (rm < tol) & (mid <= limit)
            lo = np.where(ok, mid, lo)
            hi = np.where(ok, hi, mid)
            xlo = np.where(ok[:, None], xm, xlo)
        kmax = lo
        # K_min: bisect between the first feasible grid K and the one before
        hi2 = _K_GRID[jmin[ig]].copy()
        lo2 = np.where(jmin[ig] > 0, _K_GRID[np.maximum(jmin[ig] - 1, 0)], hi2)
        xhi = X[jmin[ig], ig]
        need = hi2 > lo2
        if np.any(need):
            for _ in range(_BISECT):
                mid = 0.5 * (lo2 + hi2)
                xm, rm = at(Ti, mid, xhi)
                ok = (rm < tol) | ~need
                hi2 = np.where(ok, mid, hi2)
                lo2 = np.where(ok, lo2, mid)
                xhi = np.where(ok[:, None], xm, xhi)
        kmin = np.minimum(hi2, kmax)
        kk = np.clip(gcr * kmax, kmin, kmax)
        k[ig] = kk
        # start from the grid solution nearest in K
        jn = np.clip(np.rint(kk * (nk - 1)).astype(int), 0, nk - 1)
        x_init[ig] = X[jn, ig]
    cmy, res = at(T, k, x_init)
    # the fresh naive start as a second chance (rarely better)
    cmy2, res2 = at(T, k, _initial_cmy(rgb, k))
    better = res2 < res - 1e-9
    cmy[better], res[better] = cmy2[better], res2[better]
    k = np.minimum(k, limit)
    cmy[k >= 1.0] = 0.0  # under solid (opaque) black C, M, Y change nothing: print none
    return np.concatenate([cmy, k[:, None]], 1).reshape(shape + (4,)), res.reshape(shape)


# ---------------------------------------------------------------------------------------------------
# Lookup table
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SeparationLUT:
    """A solved separation table over encoded sRGB: ``table[r, g, b]`` = C, M, Y, K at the node
    ``(r, g, b) / (grid - 1)``; ``residual`` the model's Delta E*ab there (gamut-clipped nodes above
    :data:`GAMUT_TOLERANCE`); ``build_s`` the seconds the solve (or the disk read) took; ``source``
    ``"solved"`` or ``"disk cache"``; ``overlap`` the model's :class:`halftone.press.overlap.InkOverlap`."""

    gcr: float
    ink_limit: float
    yn_n: float
    intent: str
    grid: int
    table: np.ndarray = field(repr=False)
    residual: np.ndarray = field(repr=False)
    build_s: float
    source: str = "solved"
    overlap: InkOverlap = DEMICHEL

    @property
    def out_of_gamut(self) -> np.ndarray:
        """1.0 at gamut-clipped nodes, else 0.0 (float64, interpolated to flag pixels)."""
        return np.ascontiguousarray((self.residual >= GAMUT_TOLERANCE).astype(np.float64))

    def describe(self) -> dict:
        return {"algorithm": "printer-model inverse (Levenberg-Marquardt on CIELAB), tetrahedral LUT",
                "intent": self.intent, "gcr": self.gcr, "ink_limit": self.ink_limit, "yn_n": self.yn_n,
                "grid": self.grid, "lut_build_s": self.build_s, "lut_source": self.source,
                "nodes_out_of_gamut": int(np.count_nonzero(self.residual >= GAMUT_TOLERANCE)),
                "ink_overlap": self.overlap.describe()}


#: Version of the separation solver; part of the disk-cache key (bump when results change).
ALGORITHM_VERSION = 1


def lut_cache_path(gcr, ink_limit, yn_n, intent, grid, cache_dir=None, overlap=None) -> Path:
    """Where :func:`separation_lut` stores the table for these (validated) parameters: under
    ``cache_dir`` (default :func:`halftone.bluenoise.default_cache_dir`), named by the intent, the
    grid and a hash of the parameters, :data:`ALGORITHM_VERSION`, :data:`GAMUT_TOLERANCE`, the
    printer model's primaries and the overlap table (so a change of any of them solves afresh)."""
    from ..bluenoise import default_cache_dir

    key = repr((float(gcr), float(ink_limit), float(yn_n), str(intent), int(grid), ALGORITHM_VERSION,
                GAMUT_TOLERANCE)).encode() + PRIMARIES_XYZ.tobytes()
    if overlap is not None and not overlap.is_demichel:
        key += overlap.table.tobytes()
    digest = hashlib.sha256(key).hexdigest()[:20]
    base = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return base / f"separation-lut-{intent}-{int(grid)}-{digest}.npz"


def _load_lut(path: Path, grid: int, limit: float):
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            table, res = data["table"], data["residual"]
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        return None
    ok = (table.dtype == np.float32 and table.shape == (grid, grid, grid, 4) and res.shape == (grid,) * 3
          and np.all(np.isfinite(table)) and np.all(np.isfinite(res)) and table.min() >= 0.0
          and table.max() <= 1.0 and table.astype(np.float64).sum(-1).max() <= limit and res.min() >= 0.0)
    return (np.ascontiguousarray(table), np.asarray(res, np.float64)) if ok else None


def _store_lut(path: Path, table, res) -> None:
    from ..bluenoise import store_cache_file

    store_cache_file(path, lambda f: np.savez(f, table=table, residual=res), "separation_lut", stacklevel=4)


def _solve_lut(gcr, limit, n, intent, grid, overlap=None):
    ax = np.linspace(0.0, 1.0, grid)
    r, g, b = np.meshgrid(ax, ax, ax, indexing="ij")
    nodes = np.stack([r, g, b], -1).reshape(-1, 3)
    cmyk, res = solve_separation(nodes, gcr, limit, n, intent, overlap)
    table = np.ascontiguousarray(cmyk.reshape(grid, grid, grid, 4).astype(np.float32))
    # float32 rounding must not lift a node over the limit
    tot = table.astype(np.float64).sum(-1)
    over = tot > limit
    if np.any(over):
        table[over] = (table[over].astype(np.float64) * (limit / tot[over])[:, None]
                       * (1 - 1e-7)).astype(np.float32)
    return table, res.reshape(grid, grid, grid)


@functools.lru_cache(maxsize=16)
def _cached_lut(gcr, limit, n, intent, grid, disk, overlap):
    t = time.perf_counter()
    path = lut_cache_path(gcr, limit, n, intent, grid, overlap=overlap) if disk else None
    got = _load_lut(path, grid, limit) if disk and path.is_file() else None
    source = "disk cache"
    if got is None:
        got = _solve_lut(gcr, limit, n, intent, grid, overlap)
        source = "solved"
        if disk:
            _store_lut(path, *got)
    table, res = got
    table.setflags(write=False)
    res.setflags(write=False)
    return SeparationLUT(gcr, limit, n, intent, grid, table, res, time.perf_counter() - t, source, overlap)


def separation_lut(gcr: float = 0.8, ink_limit: float | None = 3.0, yn_n: float = 1.7,
                   intent: str = "relative", grid: int = DEFAULT_GRID, *, cache: bool = True,
                   overlap=None) -> SeparationLUT:
    """The :class:`SeparationLUT` for these parameters (see the module notes), memoised in the
    process and, with ``cache``, stored on disk (:func:`lut_cache_path`; written atomically, checked
    when read back, solved again when bad; a failed write warns with
    :class:`halftone.bluenoise.CacheWarning`)."""
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or not 2 <= grid <= 129:
        raise ValueError(f"grid: expected an integer number of nodes per axis in [2, 129], got {grid!r}")
    return _cached_lut(_check_gcr(gcr), _check_limit(ink_limit), _check_n(yn_n), _check_intent(intent),
                       int(grid), bool(cache), check_overlap(overlap))


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _tetra_kernel(rgb, table, flag, limit, out, flag_out, lo, hi):  # pragma: no cover - compiled
    """Pixels ``lo .. hi - 1`` of :func:`_interpolate`."""
    G = table.shape[0]
    C = table.shape[3]
    s = G - 1
    for p in range(lo, hi):
        fr = min(max(np.float64(rgb[p, 0]), 0.0), 1.0) * s
        fg = min(max(np.float64(rgb[p, 1]), 0.0), 1.0) * s
        fb = min(max(np.float64(rgb[p, 2]), 0.0), 1.0) * s
        i = min(int(fr), s - 1)
        j = min(int(fg), s - 1)
        k = min(int(fb), s - 1)
        x = fr - i
        y = fg - j
        z = fb - k
        # the tetrahedron of the unit cube holding (x, y, z): its corners 000, A, B, 111, by the order
        # of x, y, z; weights w0 (000), w1 (A), w2 (B), w3 (111)
        if x >= y:
            if y >= z:
                ai, aj, ak, bi, bj, bk, w1, w2, w3 = 1, 0, 0, 1, 1, 0, x - y, y - z, z
            elif x >= z:
                ai, aj, ak, bi, bj, bk, w1, w2, w3 = 1, 0, 0, 1, 0, 1, x - z, z - y, y
            else:
                ai, aj, ak, bi, bj, bk, w1, w2, w3 = 0, 0, 1, 1, 0, 1, z - x, x - y, y
        else:
            if z >= y:
                ai, aj, ak, bi, bj, bk, w1, w2, w3 = 0, 0, 1, 0, 1, 1, z - y, y - x, x
            elif z >= x:
                ai, aj, ak, bi, bj, bk, w1, w2, w3 = 0, 1, 0, 0, 1, 1, y - z, z - x, x
            else:
                ai, aj, ak, bi, bj, bk, w1, w2, w3 = 0, 1, 0, 1, 1, 0, y - x, x - z, z
        w0 = 1.0 - w1 - w2 - w3
        tot = 0.0
        for ch in range(C):
            v = (w0 * table[i, j, k, ch] + w1 * table[i + ai, j + aj, k + ak, ch]
                 + w2 * table[i + bi, j + bj, k + bk, ch] + w3 * table[i + 1, j + 1, k + 1, ch])
            out[p, ch] = np.float32(min(max(v, 0.0), 1.0))
            tot += np.float64(out[p, ch])
        if tot > limit:  # float32 rounding only: scale back onto the limit
            sc = limit / tot * (1.0 - 1e-6)
            for ch in range(C):
                out[p, ch] = np.float32(out[p, ch] * sc)
        flag_out[p] = (w0 * flag[i, j, k] + w1 * flag[i + ai, j + aj, k + ak]
                       + w2 * flag[i + bi, j + bj, k + bk] + w3 * flag[i + 1, j + 1, k + 1]) > 0.5


def _interpolate(arr, lut):
    flat = np.ascontiguousarray(arr.reshape(-1, 3), dtype=np.float32)
    out = np.empty((flat.shape[0], 4), dtype=np.float32)
    oog = np.empty(flat.shape[0], dtype=np.bool_)
    if flat.shape[0]:
        limit = float(lut.ink_limit)
        run_over(flat.shape[0], lambda a, b: _tetra_kernel(flat, lut.table, lut.out_of_gamut, limit, out, oog, a, b))
    return out.reshape(arr.shape[:-1] + (4,)), oog.reshape(arr.shape[:-1])


def apply_lut(srgb, lut: SeparationLUT) -> np.ndarray:
    """Tetrahedral interpolation of encoded sRGB ``srgb`` (..., 3) through ``lut``: float32 (..., 4).

    Values are clamped to [0, 1] per channel before the lookup.
    """
    arr = np.asarray(srgb, dtype=np.float32)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"apply_lut: srgb must have 3 channels last, got shape {arr.shape}")
    return _interpolate(arr, lut)[0]


def separate_model(rgb, gcr: float = 0.8, ink_limit: float | None = 3.0, yn_n: float = 1.7,
                   intent: str = "relative", grid: int = DEFAULT_GRID, overlap=None):
    """CMYK separation of encoded sRGB through the printer model (see the module notes).

    Parameters
    ----------
    rgb : array_like, shape (..., 3)
        Gamma-encoded sRGB in [0, 1] (NaN or values outside raise :class:`ValueError`).
    gcr : float
        Black generation in [0, 1]: ``K = gcr * K_max`` (0: no black at all).
    ink_limit : float or None
        Total ink limit in (0, 4] (3.0 = 300 %); None = 4.
    yn_n : float
        Yule-Nielsen exponent of the model (the same as the simulation's).
    intent : {"relative", "absolute"}
        Rendering intent (media-relative colorimetric by default).
    grid : int
        Lookup-table nodes per axis.
    overlap : halftone.press.overlap.InkOverlap, optional
        The screens' measured dot overlap (:func:`halftone.press.overlap.screen_overlap`), so that the
        separation inverts the model the print follows; None: Demichel's random overlap.

    Returns
    -------
    cmyk : numpy.ndarray, float32, shape (..., 4)
        Coverages in [0, 1], ``C + M + Y + K <= ink_limit`` on every pixel.
    report : dict
        ``ink_limit``, ``pixels``, ``pixels_at_limit`` (total ink within 0.001 of the limit: the limit
        shaped their separation), ``pixels_out_of_gamut`` (pixels interpolated mostly from
        gamut-clipped nodes), ``max_total``, and the table's :meth:`SeparationLUT.describe`.
    """
    arr = np.asarray(rgb, dtype=np.float32)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"separate_model: rgb must have 3 channels last, got shape {arr.shape}")
    lo, hi = (float(arr.min()), float(arr.max())) if arr.size else (0.0, 1.0)
    if not (lo >= 0.0 and hi <= 1.0):
        raise ValueError("separate_model: rgb must be finite and in [0, 1]")
    lut = separation_lut(gcr, ink_limit, yn_n, intent, grid, overlap=overlap)
    t = time.perf_counter()
    cmyk, oog = _interpolate(arr, lut)
    t_apply = time.perf_counter() - t
    totals = ink_totals(cmyk, lut.ink_limit - 1e-3)
    report = {"ink_limit": lut.ink_limit, "pixels": totals["pixels"],
              "pixels_at_limit": totals["pixels_at_or_above"],
              "pixels_out_of_gamut": int(np.count_nonzero(oog)),
              "max_total": totals["max_total"],
              "interpolation_s": t_apply, **lut.describe()}
    return cmyk, report


def ink_totals(cmyk, threshold: float = np.inf) -> dict:
    """Ink statistics of a separation (..., 4) in one pass on numba's threads: ``pixels``, ``mean`` coverage
    per plate (4,), ``max_total`` and ``mean_total`` of C+M+Y+K, and ``pixels_at_or_above`` a total
    of ``threshold`` (summed in float64)."""
    flat = np.ascontiguousarray(cmyk).reshape(-1, 4)
    n = flat.shape[0]
    if n == 0:
        return {"pixels": 0, "mean": np.zeros(4), "max_total": 0.0, "mean_total": 0.0, "pixels_at_or_above": 0}
    part = np.zeros((_TOTAL_CHUNKS, 7))  # per chunk: the four sums, the total's sum, max and count
    run_in_batches(_TOTAL_CHUNKS, lambda c0, c1: _totals_chunks(flat, float(threshold), c0, c1, _TOTAL_CHUNKS, part), 1)
    sums, tmax, count = part[:, :5].sum(axis=0), part[:, 5].max(), part[:, 6].sum()
    return {"pixels": int(n), "mean": sums[:4] / n, "max_total": float(tmax), "mean_total": float(sums[4] / n),
            "pixels_at_or_above": int(count)}


#: The pixels of :func:`ink_totals` are summed in this many chunks (fixed, so the sums do not depend
#: on the thread count), one kernel call each on numba's threads (:func:`colorproc.parallel.run_in_batches`).
_TOTAL_CHUNKS = 64


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _totals_chunks(flat, threshold, c0, c1, chunks, part):  # pragma: no cover - compiled
    """Chunks ``c0 .. c1 - 1`` of ``chunks`` over the rows of ``flat`` (N, 4): ``part[ch]`` gets the
    four coverage sums, the sum of the totals C+M+Y+K, their maximum and how many reach ``threshold``."""
    n = flat.shape[0]
    for ch in range(c0, c1):
        a = n * ch // chunks
        b = n * (ch + 1) // chunks
        s0 = s1 = s2 = s3 = st = 0.0
        mx = 0.0
        cnt = 0
        for i in range(a, b):
            c0_ = np.float64(flat[i, 0])
            c1_ = np.float64(flat[i, 1])
            c2_ = np.float64(flat[i, 2])
            c3_ = np.float64(flat[i, 3])
            t = c0_ + c1_ + c2_ + c3_
            s0 += c0_
            s1 += c1_
            s2 += c2_
            s3 += c3_
            st += t
            mx = max(mx, t)
            cnt += t >= threshold
        part[ch, 0], part[ch, 1], part[ch, 2], part[ch, 3], part[ch, 4] = s0, s1, s2, s3, st
        part[ch, 5] = mx
        part[ch, 6] = cnt
