"""The scan-line visible-surface method (Wylie, Romney, Evans and Erdahl 1967; Watkins 1970): one
scanline at a time, with an edge table, an active edge list updated incrementally, spans per polygon
and a depth buffer only one scanline long.

Polygons
--------
Every triangle is culled (``backface``), clipped against the near plane and the guard band, projected
and snapped to 1/256 pixel by the rasteriser's own setup (:func:`render3d.raster._setup_triangle`); a
clipped triangle is a convex polygon, taken as its fan of triangles, each wound counter-clockwise in
window coordinates (y up) exactly as the z-buffer draws it (see
:mod:`render3d.visibility._polyscreen`). Scanline ``r`` is window row r (image row ``H - 1 - r``),
its pixel centres at y = r + 1/2.

Edge table and active edge list
-------------------------------
Each edge (a -> b, counter-clockwise) of each screen triangle is entered in the edge table bucket of
its first scanline: the lowest row whose pixel centre lies in the edge's closed y-range [min(ya, yb),
max(ya, yb)] (all in 1/256 px integers), clamped to the image; it stays active up to the last such
row. On a scanline a triangle's active edges are exactly the edges its boundary meets there (both at a
vertex row); every other edge's half-plane holds strictly on the whole slice, so the active edges
alone decide coverage. An edge with dy > 0 bounds the span from the right, one with dy < 0 from the
left: with the edge function ``e(c) = A_r - 256 dy c`` at the centre of column c, a sample is covered
when ``e >= 0`` on a top-left edge and ``e > 0`` otherwise (OpenGL's top-left rule, as the z-buffer),
so the bound is ``floor(N_r / D)`` with ``D = 256 |dy|`` and an integer numerator ``N_r`` that grows by
a constant per scanline. The active edge list keeps each bound as an integer quotient and remainder
and steps it per scanline with one addition and a carry (an exact DDA: no division after the first
row, no floating point, so the span ends are the z-buffer's coverage exactly). A horizontal edge is
active only on a scanline through it, where it either admits its samples (a top edge: nothing to do,
so it is not entered) or removes them (a bottom edge: the span is empty on that row).

Spans and the scanline depth buffer
-----------------------------------
On each scanline the active edges give every active triangle one span ``[max(left bounds),
min(right bounds)]`` (clamped to its bounding box and the image). The spans are filled into a
one-scanline float32 NDC depth buffer with per-pixel depth comparison: the depth at each pixel centre
is the z-buffer's (edge values stepped by integer increments along the span, ``l_k = e_k / area``,
``z = l0 z0 + l1 z1 + l2 z2`` in float64, rounded once to float32), fragments beyond the far plane are
rejected, and a fragment wins when strictly nearer or at an exact float32 tie with the lower
screen-triangle index (the z-buffer's "lower primitive id", its drawing order). Spheres are merged per
scanline through the same test (exact per-pixel ray casting over the rectangle the z-buffer casts
them over; they follow every triangle in the tie order). At the end of the scanline the winners'
view depth and perspective-correct barycentrics are computed (only for the visible fragment) and the
row is written to the image.

So the per-pixel comparison handles cyclic overlap and interpenetrating polygons without splitting;
``mode="span"`` instead gives each span segment (between consecutive span ends on the scanline) to
the one polygon nearest at the segment's first pixel, the classic simplification that assumes no
penetration inside a segment, to show where that fails.

Result: bit for bit the z-buffer's ``primitive_id``, ``depth_buffer``, ``depth`` and
``barycentrics`` (same formulas, same operations). Sizes: see :func:`_polyscreen.check_size`
(``MAX_DIM``, ``MAX_PIXELS``). ``stats=True`` also returns a dict: ``edges`` (edge-table entries),
``max_active_edges``, ``spans``, ``fragments`` (span pixels depth-tested), ``screen_triangles``.
"""

from __future__ import annotations

import numpy as np

from colorproc.jit import njit

from ._polyscreen import (
    EMPTY_KEY,
    beyond_far,
    buffers,
    edge_values,
    empty_buffers,
    ndc_depth,
    nearer,
    prepare,
    sphere_row,
    write_sample,
)

__all__ = ["visibility", "MODES"]

MODES = ("depth", "span")
_ONE = 256
_HALF = 128


@njit(cache=True, nogil=True)
def _scan(FX, FY, FZ, FIW, FVD, FB, FA, FBOX, FTL, FP, SC, SR, SBOX, SP, sx, sy, ortho, width, height, near, far,
          da, db, reversed_z, span_mode, ids, dbuf, vdepth, bary, stats):
    nf = FX.shape[0]
    ns = SR.shape[0]
    # ---- edge table: entries, bucketed by first scanline (counting sort)
    ne = 0
    E_f = np.empty(3 * nf, np.int64)
    E_kind = np.empty(3 * nf, np.int8)  # 0 left bound, 1 right bound, 2 bottom edge (empties the row)
    E_r1 = np.empty(3 * nf, np.int64)
    E_r0 = np.empty(3 * nf, np.int64)
    E_q = np.empty(3 * nf, np.int64)
    E_rem = np.empty(3 * nf, np.int64)
    E_D = np.empty(3 * nf, np.int64)
    E_iq = np.empty(3 * nf, np.int64)
    E_ir = np.empty(3 * nf, np.int64)
    for f in range(nf):
        for k in range(3):
            a = (k + 1) % 3
            b = (k + 2) % 3
            xa, ya, xb, yb = FX[f, a], FY[f, a], FX[f, b], FY[f, b]
            dx = xb - xa
            dy = yb - ya
            if dy == 0 and FTL[f, k]:
                continue  # a top edge admits its samples: no constraint
            ylo = min(ya, yb)
            yhi = max(ya, yb)
            rs = max(-((-(ylo - _HALF)) // _ONE), FBOX[f, 2])
            re = min((yhi - _HALF) // _ONE, FBOX[f, 3])
            if rs > re:
                continue
            s0 = 0 if FTL[f, k] else 1
            E_f[ne] = f
            E_r0[ne] = rs
            E_r1[ne] = re
            if dy == 0:
                E_kind[ne] = 2
                E_q[ne] = 0
                E_rem[ne] = 0
                E_D[ne] = 1
                E_iq[ne] = 0
                E_ir[ne] = 0
                ne += 1
                continue
            py = rs * _ONE + _HALF
            A = dx * (py - ya) - dy * (_HALF - xa)  # e(c) = A - 256 dy c on row rs
            if dy > 0:  # e decreasing in c: covered for c <= floor((A - s0) / D)
                E_kind[ne] = 1
                D = _ONE * dy
                N = A - s0
                inc = _ONE * dx
            else:  # e increasing: covered for c >= ceil((s0 - A) / D) = floor((s0 - A + D - 1) / D)
                E_kind[ne] = 0
                D = -_ONE * dy
                N = s0 - A + D - 1
                inc = -_ONE * dx
            q = N // D
            E_q[ne] = q
            E_rem[ne] = N - q * D
            E_D[ne] = D
            iq = inc // D
            E_iq[ne] = iq
            E_ir[ne] = inc - iq * D
            ne += 1
    bucket = np.zeros(height + 1, np.int64)
    for e in range(ne):
        bucket[E_r0[e] + 1] += 1
    for r in range(height):
        bucket[r + 1] += bucket[r]
    order = np.empty(ne, np.int64)
    fill = bucket[:height].copy()
    for e in range(ne):
        order[fill[E_r0[e]]] = e
        fill[E_r0[e]] += 1
    # ---- spheres: table by first scanline (window row of their last image row)
    sbucket = np.zeros(height + 1, np.int64)
    for s in range(ns):
        sbucket[height - 1 - SBOX[s, 3] + 1] += 1
    for r in range(height):
        sbucket[r + 1] += sbucket[r]
    sorder = np.empty(ns, np.int64)
    sfill = sbucket[:height].copy()
    for s in range(ns):
        r0 = height - 1 - SBOX[s, 3]
        sorder[sfill[r0]] = s
        sfill[r0] += 1
    # ---- scanline state
    ael = np.empty(max(ne, 1), np.int64)
    nael = 0
    sael = np.empty(max(ns, 1), np.int64)
    nsael = 0
    stamp = np.full(nf, -1, np.int64)
    lo = np.empty(nf, np.int64)
    hi = np.empty(nf, np.int64)
    rowtris = np.empty(max(nf, 1), np.int64)
    zrow = np.empty(width, np.float32)
    krow = np.empty(width, np.int64)
    trow = np.empty(width)
    ends = np.empty(2 * max(nf, 1) + 2, np.int64)
    empty_z = np.float32(-np.inf) if reversed_z else np.float32(np.inf)
    max_active = 0
    n_spans = 0
    n_frag = 0
    for r in range(height):
        for p in range(bucket[r], bucket[r + 1]):
            ael[nael] = order[p]
            nael += 1
        for p in range(sbucket[r], sbucket[r + 1]):
            sael[nsael] = sorder[p]
            nsael += 1
        max_active = max(max_active, nael)
        # spans of the triangles met by this scanline
        nt = 0
        for p in range(nael):
            e = ael[p]
            f = E_f[e]
            if stamp[f] != r:
                stamp[f] = r
                lo[f] = FBOX[f, 0]
                hi[f] = FBOX[f, 1]
                rowtris[nt] = f
                nt += 1
            kind = E_kind[e]
            if kind == 0:
                if E_q[e] > lo[f]:
                    lo[f] = E_q[e]
            elif kind == 1:
                if E_q[e] < hi[f]:
                    hi[f] = E_q[e]
            else:
                hi[f] = lo[f] - 1
        for c in range(width):
            zrow[c] = empty_z
            krow[c] = EMPTY_KEY
        py = r * _ONE + _HALF
        if not span_mode:
            for p in range(nt):
                f = rowtris[p]
                c0, c1 = lo[f], hi[f]
                if c0 > c1:
                    continue
                n_spans += 1
                n_frag += c1 - c0 + 1
                e0, e1, e2 = edge_values(FX, FY, f, c0 * _ONE + _HALF, py)
                s0 = -(FY[f, 2] - FY[f, 1]) * _ONE
                s1 = -(FY[f, 0] - FY[f, 2]) * _ONE
                s2 = -(FY[f, 1] - FY[f, 0]) * _ONE
                inv_area = 1.0 / FA[f]  # as ndc_depth, with the constants in locals
                z0, z1, z2 = FZ[f, 0], FZ[f, 1], FZ[f, 2]
                for c in range(c0, c1 + 1):
                    z = (e0 * inv_area) * z0 + (e1 * inv_area) * z1 + (e2 * inv_area) * z2
                    if not beyond_far(z, reversed_z):
                        z32 = np.float32(z)
                        if nearer(z32, f, zrow[c], krow[c], reversed_z):
                            zrow[c] = z32
                            krow[c] = f
                    e0 += s0
                    e1 += s1
                    e2 += s2
        else:
            # classic span simplification: cut the scanline at every span end, give each segment to the
            # polygon nearest at its first pixel (no per-pixel comparison inside a segment)
            m = 0
            for p in range(nt):
                f = rowtris[p]
                if lo[f] <= hi[f]:
                    n_spans += 1
                    ends[m] = lo[f]
                    ends[m + 1] = hi[f] + 1
                    m += 2
            if m > 0:
                cuts = np.sort(ends[:m])
                for g in range(m - 1):
                    a0, a1 = cuts[g], cuts[g + 1]
                    if a0 >= a1:
                        continue
                    best = -1
                    bz = empty_z
                    for p in range(nt):
                        f = rowtris[p]
                        if lo[f] <= a0 and a1 - 1 <= hi[f]:
                            e0, e1, e2 = edge_values(FX, FY, f, a0 * _ONE + _HALF, py)
                            z = ndc_depth(FZ, FA, f, e0, e1, e2)
                            if nearer(np.float32(z), f, bz, best if best >= 0 else EMPTY_KEY, reversed_z):
                                bz = np.float32(z)
                                best = f
                    if best < 0:
                        continue
                    for c in range(a0, a1):
                        n_frag += 1
                        e0, e1, e2 = edge_values(FX, FY, best, c * _ONE + _HALF, py)
                        z = ndc_depth(FZ, FA, best, e0, e1, e2)
                        if not beyond_far(z, reversed_z):
                            zrow[c] = np.float32(z)
                            krow[c] = best
        # spheres through the same scanline depth buffer
        j = height - 1 - r
        for p in range(nsael):
            s = sael[p]
            sphere_row(s, j, SC, SR, SBOX, nf + s, sx, sy, ortho, width, height, near, far, da, db, reversed_z,
                       zrow, krow, trow)
        # resolve: attributes of the visible fragment only
        for c in range(width):
            k = krow[c]
            if k == EMPTY_KEY:
                continue
            if k < nf:
                e0, e1, e2 = edge_values(FX, FY, k, c * _ONE + _HALF, py)
                write_sample(FIW, FVD, FB, FA, FP, k, e0, e1, e2, zrow[c], j, c, ids, dbuf, vdepth, bary)
            else:
                ids[j, c] = SP[k - nf]
                dbuf[j, c] = zrow[c]
                vdepth[j, c] = np.float32(trow[c])
                bary[j, c, 0] = 0.0
                bary[j, c, 1] = 0.0
        # step the active edges to the next scanline; drop those that end here
        m = 0
        for p in range(nael):
            e = ael[p]
            if E_r1[e] == r:
                continue
            if E_kind[e] != 2:
                E_q[e] += E_iq[e]
                E_rem[e] += E_ir[e]
                if E_rem[e] >= E_D[e]:
                    E_rem[e] -= E_D[e]
                    E_q[e] += 1
            ael[m] = e
            m += 1
        nael = m
        m = 0
        for p in range(nsael):
            s = sael[p]
            if height - 1 - SBOX[s, 2] > r:
                sael[m] = s
                m += 1
        nsael = m
    stats[0] = ne
    stats[1] = max_active
    stats[2] = n_spans
    stats[3] = n_frag


def visibility(flat, width: int, height: int, *, backface: bool = False, reversed_z: bool = False,
               camera=None, mode: str = "depth", stats: bool = False):
    """Primitive id, view depth, NDC depth and barycentrics per pixel centre by the scan-line method
    (see the module docstring): the z-buffer's :class:`render3d.raster.RasterBuffers`, bit for bit.

    ``mode="depth"`` (default) compares depths per pixel in the scanline buffer; ``mode="span"`` is
    the classic per-segment simplification (wrong where polygons penetrate or cross inside a segment).
    With ``stats=True`` returns ``(buffers, stats_dict)``. Raises ``ValueError`` for sizes outside
    ``[1, MAX_DIM]`` / ``MAX_PIXELS`` or an unknown mode."""
    if mode not in MODES:
        raise ValueError(f"unknown scanline mode {mode!r}; valid modes: {', '.join(MODES)}")
    P = prepare(flat, width, height, backface=backface, reversed_z=reversed_z, camera=camera)
    ids, dbuf, vdepth, bary = empty_buffers(P.width, P.height, P.reversed_z)
    st = np.zeros(4, np.int64)
    _scan(P.FX, P.FY, P.FZ, P.FIW, P.FVD, P.FB, P.FA, P.FBOX, P.FTL, P.FP, P.SC, P.SR, P.SBOX, P.SP, P.sx, P.sy,
          P.ortho, P.width, P.height, P.near, P.far, P.da, P.db, P.reversed_z, mode == "span", ids, dbuf, vdepth,
          bary, st)
    out = buffers(ids, dbuf, vdepth, bary, P.reversed_z)
    if stats:
        return out, {"screen_triangles": P.n_fans, "edges": int(st[0]), "max_active_edges": int(st[1]),
                     "spans": int(st[2]), "fragments": int(st[3])}
    return out
