"""Warnock's area-subdivision visible-surface method (Warnock 1969): subdivide the screen into
quadrants until each window is simple enough to resolve.

Polygons are the z-buffer's screen triangles (culled, clipped against the near plane, snapped to 1/256
pixel, fanned: see :mod:`render3d.visibility._polyscreen`); a *window* is a rectangle of pixels
``[c0, c1] x [r0, r1]`` (window rows, y up), and what matters in it is its set of pixel centres. Every
window keeps its own candidate list; a child receives only the candidates of its parent that are not
outside it. The recursion is an explicit stack (depth first) in one numba kernel, the candidate lists
stack-allocated in one growing pool.

Classification of a triangle against a window (exact, on the integer edge functions at the four
corner pixel centres of the window; an edge function is linear, so its extremes over the window's
samples are at those corners):

* **outside** (disjoint): the triangle's bounding box of sample positions misses the window, or one
  edge fails the coverage test (``e < 0``, or ``e == 0`` off a top-left edge) at all four corners
  (tested at the one corner where that edge function is largest).
  (Bounding box plus edge normals is the separating-axis test of the two convex shapes.)
* **surrounding**: every edge passes the coverage test at all four corners (at the corner where it
  is smallest), so the triangle covers every pixel centre of the window.
* **intersecting or inside**: anything else (both are "relevant, not surrounding" here).

Tests, per window:

1. No candidate: background (nothing to write).
2. **Surrounding in front**: among the surrounding candidates take S with the smallest upper depth
   bound ``U`` (the largest of S's NDC depth at the four corners, where the affine depth is extreme,
   plus a rounding allowance). Every other candidate Q gets a lower bound ``L``: its smallest vertex
   depth, or when that does not decide, the larger of it and its plane's smallest depth at the window
   corners, minus the allowance.
   Q is hidden in the whole window (and removed from it and its children) when ``f32(U) < f32(L)``,
   or ``f32(U) == f32(L)`` with ``U <= L`` and S's index lower than Q's: then at every sample S's
   float32 depth is below Q's, or equal with the lower id (the z-buffer's tie rule), and S's float64
   depth is at most Q's, so wherever the far plane rejects S it rejects Q too. (Reversed-Z: the same
   with depths negated.) The allowance is
   ``1e-12`` times the size of the terms (about 4,000 times the float64 rounding error), so the test
   never prunes a candidate that the z-buffer would show.
3. **One candidate left** (the classic "only one polygon intersects or is inside", and "one
   surrounding polygon in front of all others" after step 2): draw it in the window with the
   z-buffer's coverage, depth and far-plane test.
4. **One-pixel window**: resolve the pixel centre as the z-buffer: coverage of each candidate by the
   same edge functions and fill rule, the same float64 depth rounded to float32, strict comparison,
   exact ties to the lower index.
5. Otherwise subdivide at the middle column and row (two children when the window is one pixel wide
   or high).

Spheres are not polygons: after the subdivision they are merged per pixel through the same depth test,
by the z-buffer's ray casting (see ``_polyscreen.sphere_row``). The result is the z-buffer's
:class:`render3d.raster.RasterBuffers` bit for bit.

Statistics (``stats=True``): ``windows`` (visited), ``max_depth`` (root 0), leaves by kind
``empty``, ``single`` (one candidate from the start), ``surround`` (one left after hiding others
behind a surrounding triangle), ``pixel`` (one-pixel windows with several candidates),
``subdivided``, ``hidden`` (candidates removed by step 2), ``screen_triangles``; and the
classifications made in windows with two or more candidates, ``surrounding``, ``inside`` (bounding
box within the window), ``intersecting``, plus ``outside`` (candidates a child did not inherit).
Sizes: see :func:`_polyscreen.check_size`.
"""

from __future__ import annotations

import numpy as np

from colorproc.jit import njit

from ._polyscreen import (
    EMPTY_KEY,
    beyond_far,
    buffers,
    depth_magnitude,
    edge_values,
    empty_buffers,
    inside,
    ndc_depth,
    nearer,
    prepare,
    sphere_row,
    write_sample,
)

__all__ = ["visibility", "SLACK"]

#: Relative rounding allowance of the surrounding-in-front test.
SLACK = 1e-12
_ONE = 256
_HALF = 128

_STAT_NAMES = ("windows", "max_depth", "empty", "single", "surround", "pixel", "subdivided", "hidden",
               "surrounding", "inside", "intersecting", "outside")


@njit(inline="always", cache=True, nogil=True)
def _fails(e, tl):
    return e < 0 or (e == 0 and not tl)


@njit(inline="always", cache=True, nogil=True)
def _edge_extreme(xa_, ya_, xb_, yb_, xa, xb, ya, yb, largest):
    """Largest (or smallest) value over the window's pixel centres ``[xa, xb] x [ya, yb]`` of the edge
    function of the edge (xa_, ya_) -> (xb_, yb_): ``dx (py - ya_) - dy (px - xa_)`` is linear, so it
    is extreme at the corner its gradient's signs pick."""
    dx = xb_ - xa_
    dy = yb_ - ya_
    if largest:
        px = xb if dy < 0 else xa
        py = yb if dx > 0 else ya
    else:
        px = xa if dy < 0 else xb
        py = ya if dx > 0 else yb
    return dx * (py - ya_) - dy * (px - xa_)


@njit(inline="always", cache=True, nogil=True)
def _outside(G, f, c0, c1, r0, r1):
    """Disjoint: the bounding boxes miss, or one edge fails at every pixel centre of the window (it
    fails at the corner where it is largest). ``G``: the packed table of :func:`_geometry_table`."""
    if G[f, 9] > c1 or G[f, 10] < c0 or G[f, 11] > r1 or G[f, 12] < r0:
        return True
    xa = c0 * _ONE + _HALF
    xb = c1 * _ONE + _HALF
    ya = r0 * _ONE + _HALF
    yb = r1 * _ONE + _HALF
    x0, x1, x2, y0, y1, y2 = G[f, 0], G[f, 1], G[f, 2], G[f, 3], G[f, 4], G[f, 5]
    # edge k runs from corner k + 1 to corner k + 2, as in _polyscreen.edge_values
    return (_fails(_edge_extreme(x1, y1, x2, y2, xa, xb, ya, yb, True), G[f, 6] != 0)
            or _fails(_edge_extreme(x2, y2, x0, y0, xa, xb, ya, yb, True), G[f, 7] != 0)
            or _fails(_edge_extreme(x0, y0, x1, y1, xa, xb, ya, yb, True), G[f, 8] != 0))


@njit(inline="always", cache=True, nogil=True)
def _surrounds(G, f, xa, xb, ya, yb):
    """Every edge passes at every pixel centre of the window (at the corner where it is smallest)."""
    x0, x1, x2, y0, y1, y2 = G[f, 0], G[f, 1], G[f, 2], G[f, 3], G[f, 4], G[f, 5]
    return not (_fails(_edge_extreme(x1, y1, x2, y2, xa, xb, ya, yb, False), G[f, 6] != 0)
                or _fails(_edge_extreme(x2, y2, x0, y0, xa, xb, ya, yb, False), G[f, 7] != 0)
                or _fails(_edge_extreme(x0, y0, x1, y1, xa, xb, ya, yb, False), G[f, 8] != 0))


@njit(cache=True, nogil=True)
def _geometry_table(FX, FY, FTL, FBOX):
    """(F, 13) int64: x0 x1 x2 y0 y1 y2, the three top-left flags, c0 c1 r0 r1: what classification
    reads, in one row per triangle."""
    G = np.empty((FX.shape[0], 13), np.int64)
    for f in range(FX.shape[0]):
        for k in range(3):
            G[f, k] = FX[f, k]
            G[f, 3 + k] = FY[f, k]
            G[f, 6 + k] = 1 if FTL[f, k] else 0
        for k in range(4):
            G[f, 9 + k] = FBOX[f, k]
    return G


@njit(cache=True, nogil=True)
def _corner_bound(FX, FY, FZ, FA, f, c0, c1, r0, r1, sg, upper):
    """Largest (``upper``) or smallest signed depth ``sg * z`` of f's plane at the window corners,
    and the largest error scale ``sum |l_k z_k|`` there."""
    best = -np.inf if upper else np.inf
    mag = 0.0
    for cc in (c0, c1):
        for rr in (r0, r1):
            e0, e1, e2 = edge_values(FX, FY, f, cc * _ONE + _HALF, rr * _ONE + _HALF)
            z = sg * ndc_depth(FZ, FA, f, e0, e1, e2)
            mag = max(mag, depth_magnitude(FZ, FA, f, e0, e1, e2))
            if upper:
                best = max(best, z)
            else:
                best = min(best, z)
    return best, mag


@njit(cache=True, nogil=True)
def _draw_window(FX, FY, FZ, FIW, FVD, FB, FA, FBOX, FTL, FP, f, c0, c1, r0, r1, height, reversed_z, ids, dbuf,
                 vdepth, bary):
    """The only candidate of a window: its samples there with the z-buffer's coverage, depth, far test."""
    ra = max(r0, FBOX[f, 2])
    rb = min(r1, FBOX[f, 3])
    ca = max(c0, FBOX[f, 0])
    cb = min(c1, FBOX[f, 1])
    # the per-triangle constants in locals, the edge values stepped by their exact integer increments
    # along the row; the arithmetic per sample is raster._draw's, operation for operation
    x0, x1, x2 = FX[f, 0], FX[f, 1], FX[f, 2]
    y0, y1, y2 = FY[f, 0], FY[f, 1], FY[f, 2]
    t0, t1, t2 = FTL[f, 0], FTL[f, 1], FTL[f, 2]
    z0, z1, z2 = FZ[f, 0], FZ[f, 1], FZ[f, 2]
    w0, w1, w2 = FIW[f, 0], FIW[f, 1], FIW[f, 2]
    v0, v1, v2 = FVD[f, 0], FVD[f, 1], FVD[f, 2]
    p1, p2, p3 = FB[f, 0, 0], FB[f, 1, 0], FB[f, 2, 0]
    q1_, q2_, q3_ = FB[f, 0, 1], FB[f, 1, 1], FB[f, 2, 1]
    pid = FP[f]
    inv_area = 1.0 / FA[f]
    s0 = -(y2 - y1) * _ONE
    s1 = -(y0 - y2) * _ONE
    s2 = -(y1 - y0) * _ONE
    for r in range(ra, rb + 1):
        py = r * _ONE + _HALF
        row = height - 1 - r
        px = ca * _ONE + _HALF
        e0 = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1)
        e1 = (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2)
        e2 = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)
        for c in range(ca, cb + 1):
            if not (e0 < 0 or (e0 == 0 and not t0) or e1 < 0 or (e1 == 0 and not t1) or e2 < 0
                    or (e2 == 0 and not t2)):
                l0 = e0 * inv_area
                l1 = e1 * inv_area
                l2 = e2 * inv_area
                z = l0 * z0 + l1 * z1 + l2 * z2
                if not beyond_far(z, reversed_z):
                    q0 = l0 * w0
                    q1 = l1 * w1
                    q2 = l2 * w2
                    sc = 1.0 / (q0 + q1 + q2)
                    dbuf[row, c] = np.float32(z)
                    ids[row, c] = pid
                    vdepth[row, c] = np.float32((q0 * v0 + q1 * v1 + q2 * v2) * sc)
                    bary[row, c, 0] = (q0 * p1 + q1 * p2 + q2 * p3) * sc
                    bary[row, c, 1] = (q0 * q1_ + q1 * q2_ + q2 * q3_) * sc
            e0 += s0
            e1 += s1
            e2 += s2


@njit(cache=True, nogil=True)
def _subdivide(FX, FY, FZ, FIW, FVD, FB, FA, FBOX, FTL, FP, width, height, reversed_z, slack, ids, dbuf, vdepth,
               bary, stats):
    nf = FX.shape[0]
    sg = -1.0 if reversed_z else 1.0
    G = _geometry_table(FX, FY, FTL, FBOX)
    pool = np.empty(max(64, 8 * nf), np.int64)
    for f in range(nf):
        pool[f] = f
    levels = 2
    s = 1
    while s < max(width, height):
        s *= 2
        levels += 1
    cap = 4 * levels + 8
    W_c0 = np.empty(cap, np.int64)
    W_c1 = np.empty(cap, np.int64)
    W_r0 = np.empty(cap, np.int64)
    W_r1 = np.empty(cap, np.int64)
    W_st = np.empty(cap, np.int64)
    W_n = np.empty(cap, np.int64)
    W_d = np.empty(cap, np.int64)
    sp = 0
    W_c0[0], W_c1[0], W_r0[0], W_r1[0], W_st[0], W_n[0], W_d[0] = 0, width - 1, 0, height - 1, 0, nf, 0
    sp = 1
    ch = np.empty((4, 4), np.int64)
    n_win = 0
    max_d = 0
    n_empty = 0
    n_single = 0
    n_sur = 0
    n_pix = 0
    n_sub = 0
    n_hidden = 0
    k_sur = 0
    k_in = 0
    k_int = 0
    k_out = 0
    empty_z = np.float32(-np.inf) if reversed_z else np.float32(np.inf)
    while sp > 0:
        sp -= 1
        c0, c1, r0, r1 = W_c0[sp], W_c1[sp], W_r0[sp], W_r1[sp]
        start, cnt, d = W_st[sp], W_n[sp], W_d[sp]
        top = start + cnt  # everything above belongs to finished windows
        n_win += 1
        if d > max_d:
            max_d = d
        if cnt == 0:
            n_empty += 1
            continue
        if cnt == 1:
            n_single += 1
            _draw_window(FX, FY, FZ, FIW, FVD, FB, FA, FBOX, FTL, FP, pool[start], c0, c1, r0, r1, height,
                         reversed_z, ids, dbuf, vdepth, bary)
            continue
        xa = c0 * _ONE + _HALF
        xb = c1 * _ONE + _HALF
        ya = r0 * _ONE + _HALF
        yb = r1 * _ONE + _HALF
        # surrounding triangle with the nearest far corner
        S = -1
        U = np.inf
        for p in range(start, start + cnt):
            f = pool[p]
            if not _surrounds(G, f, xa, xb, ya, yb):
                if FBOX[f, 0] >= c0 and FBOX[f, 1] <= c1 and FBOX[f, 2] >= r0 and FBOX[f, 3] <= r1:
                    k_in += 1
                else:
                    k_int += 1
                continue
            k_sur += 1
            u, mag = _corner_bound(FX, FY, FZ, FA, f, c0, c1, r0, r1, sg, True)
            zmax = max(abs(FZ[f, 0]), max(abs(FZ[f, 1]), abs(FZ[f, 2])))
            u += slack * (mag + zmax)
            if u < U:
                U = u
                S = f
        if S >= 0:
            u32 = np.float32(U)
            m = start
            for p in range(start, start + cnt):
                f = pool[p]
                if f != S:
                    zmax = max(abs(FZ[f, 0]), max(abs(FZ[f, 1]), abs(FZ[f, 2])))
                    lv = min(sg * FZ[f, 0], min(sg * FZ[f, 1], sg * FZ[f, 2]))
                    L = lv - slack * zmax  # the vertex bound first; the plane at the corners if needed
                    l32 = np.float32(L)
                    if u32 < l32 or (u32 == l32 and U <= L and S < f):
                        n_hidden += 1
                        continue
                    lc, mag = _corner_bound(FX, FY, FZ, FA, f, c0, c1, r0, r1, sg, False)
                    if lc > lv:
                        L = lc - slack * (mag + zmax)
                        l32 = np.float32(L)
                        if u32 < l32 or (u32 == l32 and U <= L and S < f):
                            n_hidden += 1
                            continue
                pool[m] = f
                m += 1
            cnt = m - start
            top = start + cnt
            if cnt == 1:
                n_sur += 1
                _draw_window(FX, FY, FZ, FIW, FVD, FB, FA, FBOX, FTL, FP, S, c0, c1, r0, r1, height, reversed_z,
                             ids, dbuf, vdepth, bary)
                continue
        if c0 == c1 and r0 == r1:
            n_pix += 1
            best = -1
            bz = empty_z
            bk = EMPTY_KEY
            be0 = be1 = be2 = 0
            for p in range(start, start + cnt):
                f = pool[p]
                e0, e1, e2 = edge_values(FX, FY, f, xa, ya)
                if not inside(FTL, f, e0, e1, e2):
                    continue
                z = ndc_depth(FZ, FA, f, e0, e1, e2)
                if beyond_far(z, reversed_z):
                    continue
                z32 = np.float32(z)
                if nearer(z32, f, bz, bk, reversed_z):
                    best, bz, bk = f, z32, f
                    be0, be1, be2 = e0, e1, e2
            if best >= 0:
                write_sample(FIW, FVD, FB, FA, FP, best, be0, be1, be2, bz, height - 1 - r0, c0, ids, dbuf, vdepth,
                             bary)
            continue
        n_sub += 1
        cm = (c0 + c1) // 2
        rm = (r0 + r1) // 2
        nch = 0
        if c0 < c1 and r0 < r1:
            ch[0, 0], ch[0, 1], ch[0, 2], ch[0, 3] = c0, cm, r0, rm
            ch[1, 0], ch[1, 1], ch[1, 2], ch[1, 3] = cm + 1, c1, r0, rm
            ch[2, 0], ch[2, 1], ch[2, 2], ch[2, 3] = c0, cm, rm + 1, r1
            ch[3, 0], ch[3, 1], ch[3, 2], ch[3, 3] = cm + 1, c1, rm + 1, r1
            nch = 4
        elif c0 < c1:
            ch[0, 0], ch[0, 1], ch[0, 2], ch[0, 3] = c0, cm, r0, r1
            ch[1, 0], ch[1, 1], ch[1, 2], ch[1, 3] = cm + 1, c1, r0, r1
            nch = 2
        else:
            ch[0, 0], ch[0, 1], ch[0, 2], ch[0, 3] = c0, c1, r0, rm
            ch[1, 0], ch[1, 1], ch[1, 2], ch[1, 3] = c0, c1, rm + 1, r1
            nch = 2
        if top + nch * cnt > pool.shape[0]:
            grown = np.empty(max(2 * pool.shape[0], top + nch * cnt), np.int64)
            grown[:top] = pool[:top]
            pool = grown
        for q in range(nch):
            k0, k1, k2, k3 = ch[q, 0], ch[q, 1], ch[q, 2], ch[q, 3]
            cs = top
            for p in range(start, start + cnt):
                f = pool[p]
                if not _outside(G, f, k0, k1, k2, k3):
                    pool[top] = f
                    top += 1
                else:
                    k_out += 1
            W_c0[sp], W_c1[sp], W_r0[sp], W_r1[sp] = k0, k1, k2, k3
            W_st[sp], W_n[sp], W_d[sp] = cs, top - cs, d + 1
            sp += 1
    stats[0] = n_win
    stats[1] = max_d
    stats[2] = n_empty
    stats[3] = n_single
    stats[4] = n_sur
    stats[5] = n_pix
    stats[6] = n_sub
    stats[7] = n_hidden
    stats[8] = k_sur
    stats[9] = k_in
    stats[10] = k_int
    stats[11] = k_out


@njit(cache=True, nogil=True)
def _merge_spheres(SC, SR, SBOX, SP, key0, sx, sy, ortho, width, height, near, far, da, db, reversed_z, ids, dbuf,
                   vdepth, bary):
    """Spheres after the triangles, per image row through the z-buffer's depth test."""
    krow = np.empty(width, np.int64)
    trow = np.empty(width)
    for j in range(height):
        active = False
        for s in range(SR.shape[0]):
            if SBOX[s, 2] <= j <= SBOX[s, 3]:
                active = True
                break
        if not active:
            continue
        zrow = dbuf[j].copy()
        for c in range(width):
            krow[c] = 0 if ids[j, c] >= 0 else EMPTY_KEY  # any triangle precedes every sphere
        for s in range(SR.shape[0]):
            if SBOX[s, 2] <= j <= SBOX[s, 3]:
                sphere_row(s, j, SC, SR, SBOX, key0 + s, sx, sy, ortho, width, height, near, far, da, db,
                           reversed_z, zrow, krow, trow)
        for c in range(width):
            k = krow[c]
            if k >= key0 and k != EMPTY_KEY:
                ids[j, c] = SP[k - key0]
                dbuf[j, c] = zrow[c]
                vdepth[j, c] = np.float32(trow[c])
                bary[j, c, 0] = 0.0
                bary[j, c, 1] = 0.0


def visibility(flat, width: int, height: int, *, backface: bool = False, reversed_z: bool = False,
               camera=None, stats: bool = False):
    """Primitive id, view depth, NDC depth and barycentrics per pixel centre by Warnock's area
    subdivision (see the module docstring): the z-buffer's :class:`render3d.raster.RasterBuffers`,
    bit for bit. With ``stats=True`` returns ``(buffers, stats_dict)``. Raises ``ValueError`` for
    sizes outside ``[1, MAX_DIM]`` / ``MAX_PIXELS``."""
    P = prepare(flat, width, height, backface=backface, reversed_z=reversed_z, camera=camera)
    ids, dbuf, vdepth, bary = empty_buffers(P.width, P.height, P.reversed_z)
    st = np.zeros(len(_STAT_NAMES), np.int64)
    if P.n_fans:
        _subdivide(P.FX, P.FY, P.FZ, P.FIW, P.FVD, P.FB, P.FA, P.FBOX, P.FTL, P.FP, P.width, P.height,
                   P.reversed_z, SLACK, ids, dbuf, vdepth, bary, st)
    else:
        st[0] = 1
        st[2] = 1
    if len(P.SR):
        _merge_spheres(P.SC, P.SR, P.SBOX, P.SP, P.n_fans, P.sx, P.sy, P.ortho, P.width, P.height, P.near, P.far,
                       P.da, P.db, P.reversed_z, ids, dbuf, vdepth, bary)
    out = buffers(ids, dbuf, vdepth, bary, P.reversed_z)
    if stats:
        d = {k: int(v) for k, v in zip(_STAT_NAMES, st)}
        d["screen_triangles"] = P.n_fans
        return out, d
    return out
