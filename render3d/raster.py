"""Triangle rasterisation (and per-pixel sphere casting) into id / depth / barycentric buffers.

This is the z-buffer's machinery; other visible-surface methods may reuse its pieces. Everything
runs in numba kernels (``cache=True, nogil=True``) over the arrays of a
:class:`render3d.flatten.FlatScene`; one sample per pixel, at the pixel centre.

Pipeline, per triangle
----------------------
1. **Camera space** (numpy, float64): world corners times :func:`render3d.camera.view_matrix`.
2. **Back-face culling** (optional), in 3D before clipping: with V the vector from a corner to the eye
   (``-v0`` for perspective, camera +z for orthographic) and N the winding normal
   ``(v1 - v0) x (v2 - v0)``, a triangle is kept when ``V . N > 0`` and culled otherwise (edge-on
   ones included). :func:`render3d.flatten.flatten` re-winds mirrored meshes, so this stays right for
   them.
3. **Clipping** (Sutherland-Hodgman, float64, in camera space) against the near plane
   ``-z >= near`` and four guard-band planes (|x_ndc|, |y_ndc| <= ``GUARD_PIXELS`` pixels beyond the
   image, which keeps the fixed-point products below 2^62). A triangle wholly behind the near plane
   (or behind the camera) is dropped; one crossing it becomes a polygon of up to 8 corners, drawn as
   a fan of triangles that all keep the original primitive id. Each clipped corner carries its
   barycentric coordinates in the *original* triangle. An edge's intersection with a plane is always
   computed from its inside end, so two triangles sharing that edge get the identical point (no
   cracks between clipped neighbours). The far plane is applied per sample (fragments beyond ``far``
   are rejected), not geometrically.
4. **Viewport and snapping**: clip -> NDC -> window coordinates in OpenGL's convention, **y up**
   (x_w = (x_ndc + 1) / 2 W, y_w = (y_ndc + 1) / 2 H; image row j is window row H - 1 - j), then
   rounded to integers in units of 1/256 pixel (``SUBPIXEL_BITS = 8``). Pixel centres are at
   (i + 1/2, r + 1/2) in window pixels.
5. **Coverage**: integer (int64) edge functions on the snapped corners, each triangle wound
   counter-clockwise in window (y-up) coordinates, so a sample is inside when every edge function is
   > 0. **Fill rule: OpenGL's top-left rule in y-up window coordinates**: a sample exactly on an edge
   (edge function 0) belongs to the triangle only when that edge is a *left* edge (counter-clockwise it
   goes down, dy < 0) or a *top* edge (horizontal, dy == 0, with the interior below it, i.e. going
   left, dx < 0). Top means towards image row 0. Zero-area (after snapping) triangles cover nothing.
   So two triangles sharing an edge cover each sample on it exactly once, and a fan around a vertex
   covers the vertex's sample once. (FACTS: this rule in these coordinates matched Mesa llvmpipe with
   0 differing pixels.)
6. **Interpolation**: screen-space barycentrics l_k = e_k / area (float64); NDC depth is affine in
   screen space, interpolated with l_k; every other attribute is perspective-correct,
   ``sum(l_k a_k / w_k) / sum(l_k / w_k)`` (w = clip w; 1 for orthographic). The attributes are the
   original-triangle barycentrics (b0, b1, b2) of the clipped corners and the view depth.
7. **Depth test** on a **float32 depth buffer** of NDC depth: standard ``"zero-one"`` (0 at near,
   1 at far, cleared to +inf, a fragment passes when strictly less) or **reversed-Z** (1 at near,
   0 at far, cleared to -inf, passes when strictly greater). The fragment depth is computed in
   float64 and rounded to float32 once before the comparison. Triangles are drawn in primitive-id
   order and the test is strict, so **an exact depth tie keeps the lower primitive id**.

Spheres are not tessellated: each is ray-cast per pixel centre (the same rays as
:func:`render3d.camera.generate_rays`), after the triangles, and merged through the same float32
depth test (its NDC depth computed from its exact view depth with the projection's coefficients). A
sphere crossing the near plane shows its inside (the nearest hit at a view depth in [near, far]).

Outputs (:class:`RasterBuffers`): ``primitive_id`` (H, W) int32, -1 where empty; ``depth_buffer``
(H, W) float32 NDC depth as above (+inf / -inf where empty); ``depth`` (H, W) float32 **view depth**,
the distance along the viewing axis (-z in camera space, scene units; +inf where empty);
``barycentrics`` (H, W, 2) float64: (b1, b2) of the sample in the original triangle (b0 = 1 - b1 - b2;
zeros for spheres and empty pixels). Row 0 is the image top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from colorproc.jit import njit
from colorproc.parallel import run_in_batches, run_kernel

from .camera import _depth_coefficients, frustum_half_extents, projection_matrix, view_matrix

__all__ = ["RasterBuffers", "rasterize", "camera_space", "SUBPIXEL_BITS", "GUARD_PIXELS"]

#: Window coordinates are snapped to 1 / 2**SUBPIXEL_BITS pixel.
SUBPIXEL_BITS = 8
_ONE = 1 << SUBPIXEL_BITS
_HALF = _ONE >> 1
#: Guard band (pixels beyond the image) that clipping keeps geometry within.
GUARD_PIXELS = 1 << 20


@dataclass(frozen=True, eq=False)
class RasterBuffers:
    """Per-pixel visibility of a raster pass (see the module docstring)."""

    primitive_id: np.ndarray
    depth: np.ndarray
    depth_buffer: np.ndarray
    barycentrics: np.ndarray
    reversed_z: bool


# --------------------------------------------------------------------------- kernels


@njit(cache=True, nogil=True)
def _to_camera(p, out, m, i0, i1):  # pragma: no cover - compiled
    for i in range(i0, i1):
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        for r in range(3):
            out[i, r] = m[r, 0] * x + m[r, 1] * y + m[r, 2] * z + m[r, 3]


def camera_space(points, view) -> np.ndarray:
    """World points (..., 3) in camera space by the 4 x 4 ``view`` matrix (one pass on numba's
    threads, the same bits for any thread count). Every visible-surface method transforms its geometry with this,
    so their answers can be compared bit for bit."""
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float64))
    flat = p.reshape(-1, 3)
    out = np.empty(flat.shape)
    if len(flat):
        run_kernel(_to_camera, flat, out, np.ascontiguousarray(np.asarray(view, dtype=np.float64)))
    return out.reshape(p.shape)


@njit(cache=True, nogil=True)
def _clip(pos, bar, n, plane, opos, obar):
    """Clip the polygon pos[:n] (camera space, with barycentrics bar[:n]) to plane . [p, 1] >= 0."""
    m = 0
    for k in range(n):
        j = (k + 1) % n
        dk = plane[0] * pos[k, 0] + plane[1] * pos[k, 1] + plane[2] * pos[k, 2] + plane[3]
        dj = plane[0] * pos[j, 0] + plane[1] * pos[j, 1] + plane[2] * pos[j, 2] + plane[3]
        if dk >= 0.0:
            for c in range(3):
                opos[m, c] = pos[k, c]
                obar[m, c] = bar[k, c]
            m += 1
        if (dk >= 0.0) != (dj >= 0.0):
            # from the inside end, so neighbours sharing the edge get the same point
            if dk >= 0.0:
                a, b, da, db = k, j, dk, dj
            else:
                a, b, da, db = j, k, dj, dk
            t = da / (da - db)
            for c in range(3):
                opos[m, c] = pos[a, c] + t * (pos[b, c] - pos[a, c])
                obar[m, c] = bar[a, c] + t * (bar[b, c] - bar[a, c])
            m += 1
    return m


@njit(cache=True, nogil=True)
def _is_top_left(dx, dy):
    return dy < 0 or (dy == 0 and dx < 0)


#: The arguments of :func:`_draw` and :func:`_draw_rows` that are constants at each call site, so each
#: method's variant compiles with its own branches folded (the z-buffer's no constraints and depth
#: test, the painter's no depth test): one variant for all rasterised 7 to 14 % slower in A/B runs.
_DRAW_LITERALS = ("c_lo", "c_hi", "depth_test")


@njit(cache=True, nogil=True, literal=_DRAW_LITERALS)
def _draw(X, Y, Z, IW, VD, B, pid, cons, c_lo, c_hi, depth_test, width, height, reversed_z, far_ndc,
          ids, dbuf, vdepth, bary):
    """Rasterise one snapped triangle (window y up, 1/256 px integers) into the buffers.

    With ``depth_test`` a sample is written only when nearer than the buffer (the z-buffer); without,
    it overwrites (painter, BSP: drawn back to front). Samples are further restricted to those whose
    barycentrics ``b`` in the original triangle meet every row ``cons[c_lo:c_hi]`` = ``(s0, s1, s2,
    sign)``: ``s . b >= 0`` for sign > 0, ``< 0`` otherwise (the split planes of a BSP/painter piece;
    no rows for whole triangles). The far plane always applies."""
    _draw_rows(X, Y, Z, IW, VD, B, pid, cons, c_lo, c_hi, depth_test, width, height, reversed_z, far_ndc,
               ids, dbuf, vdepth, bary, 0, height - 1)


@njit(cache=True, nogil=True, literal=_DRAW_LITERALS)
def _draw_rows(X, Y, Z, IW, VD, B, pid, cons, c_lo, c_hi, depth_test, width, height, reversed_z, far_ndc,
               ids, dbuf, vdepth, bary, row_lo, row_hi):
    """:func:`_draw` restricted to the window rows (y up) ``row_lo .. row_hi``: the same samples, the
    same arithmetic, so drawing a triangle band by band writes exactly what drawing it whole does."""
    area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0])
    if area == 0:
        return
    i0, i1, i2 = 0, 1, 2
    if area < 0:
        i1, i2 = 2, 1
        area = -area
    x0, y0, x1, y1, x2, y2 = X[i0], Y[i0], X[i1], Y[i1], X[i2], Y[i2]
    # edge k is opposite corner k; e_k(p) > 0 inside for counter-clockwise corners
    tl0 = _is_top_left(x2 - x1, y2 - y1)
    tl1 = _is_top_left(x0 - x2, y0 - y2)
    tl2 = _is_top_left(x1 - x0, y1 - y0)
    xmin = min(x0, min(x1, x2))
    xmax = max(x0, max(x1, x2))
    ymin = min(y0, min(y1, y2))
    ymax = max(y0, max(y1, y2))
    c0 = max(0, -((-(xmin - _HALF)) // _ONE))
    c1 = min(width - 1, (xmax - _HALF) // _ONE)
    r0 = max(max(0, row_lo), -((-(ymin - _HALF)) // _ONE))
    r1 = min(min(height - 1, row_hi), (ymax - _HALF) // _ONE)
    if c0 > c1 or r0 > r1:
        return
    inv_area = 1.0 / area
    z0, z1, z2 = Z[i0], Z[i1], Z[i2]
    w0, w1, w2 = IW[i0], IW[i1], IW[i2]
    for r in range(r0, r1 + 1):
        py = r * _ONE + _HALF
        row = height - 1 - r
        for c in range(c0, c1 + 1):
            px = c * _ONE + _HALF
            e0 = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1)
            if e0 < 0 or (e0 == 0 and not tl0):
                continue
            e1 = (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2)
            if e1 < 0 or (e1 == 0 and not tl1):
                continue
            e2 = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)
            if e2 < 0 or (e2 == 0 and not tl2):
                continue
            l0 = e0 * inv_area
            l1 = e1 * inv_area
            l2 = e2 * inv_area
            z = l0 * z0 + l1 * z1 + l2 * z2
            z32 = np.float32(z)
            if reversed_z:
                if z < far_ndc or (depth_test and not (z32 > dbuf[row, c])):
                    continue
            else:
                if z > far_ndc or (depth_test and not (z32 < dbuf[row, c])):
                    continue
            q0 = l0 * w0
            q1 = l1 * w1
            q2 = l2 * w2
            s = 1.0 / (q0 + q1 + q2)
            b1 = (q0 * B[i0, 1] + q1 * B[i1, 1] + q2 * B[i2, 1]) * s
            b2 = (q0 * B[i0, 2] + q1 * B[i1, 2] + q2 * B[i2, 2]) * s
            if c_hi > c_lo:
                b0 = (q0 * B[i0, 0] + q1 * B[i1, 0] + q2 * B[i2, 0]) * s
                ok = True
                for k in range(c_lo, c_hi):
                    v = cons[k, 0] * b0 + cons[k, 1] * b1 + cons[k, 2] * b2
                    if cons[k, 3] > 0.0:
                        if not v >= 0.0:
                            ok = False
                            break
                    elif not v < 0.0:
                        ok = False
                        break
                if not ok:
                    continue
            dbuf[row, c] = z32
            ids[row, c] = pid
            vdepth[row, c] = np.float32((q0 * VD[i0] + q1 * VD[i1] + q2 * VD[i2]) * s)
            bary[row, c, 0] = b1
            bary[row, c, 1] = b2


@njit(inline="always", cache=True, nogil=True)
def _setup_triangle(v, cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD):
    """Cull (when asked), clip against ``planes`` and project one camera-space triangle ``v``.

    Fills ``X, Y`` (snapped fixed-point window coordinates), ``Z`` (NDC depth), ``IW`` (1 / w),
    ``VD`` (view depth) and ``bar`` (barycentrics in the original triangle) for the clipped polygon's
    vertices and returns their count (0 when culled or clipped away). Shared by every method that
    must cover exactly the z-buffer's samples (zbuffer, bsp, painter)."""
    if cull:
        ax, ay, az = v[1, 0] - v[0, 0], v[1, 1] - v[0, 1], v[1, 2] - v[0, 2]
        bx, by, bz = v[2, 0] - v[0, 0], v[2, 1] - v[0, 1], v[2, 2] - v[0, 2]
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        if ortho:
            vn = nz
        else:
            vn = -(v[0, 0] * nx + v[0, 1] * ny + v[0, 2] * nz)
        if not vn > 0.0:
            return 0
    for k in range(3):
        for c in range(3):
            pos[k, c] = v[k, c]
            bar[k, c] = 1.0 if c == k else 0.0
    n = 3
    for p in range(planes.shape[0]):
        inside = 0
        for k in range(n):
            d = planes[p, 0] * pos[k, 0] + planes[p, 1] * pos[k, 1] + planes[p, 2] * pos[k, 2] + planes[p, 3]
            if d >= 0.0:
                inside += 1
        if inside == n:
            continue
        if inside == 0:
            return 0
        n = _clip(pos, bar, n, planes[p], tpos, tbar)
        for k in range(n):
            for c in range(3):
                pos[k, c] = tpos[k, c]
                bar[k, c] = tbar[k, c]
    if n < 3:
        return 0
    for k in range(n):
        hx = proj[0, 0] * pos[k, 0] + proj[0, 1] * pos[k, 1] + proj[0, 2] * pos[k, 2] + proj[0, 3]
        hy = proj[1, 0] * pos[k, 0] + proj[1, 1] * pos[k, 1] + proj[1, 2] * pos[k, 2] + proj[1, 3]
        hz = proj[2, 0] * pos[k, 0] + proj[2, 1] * pos[k, 1] + proj[2, 2] * pos[k, 2] + proj[2, 3]
        hw = proj[3, 0] * pos[k, 0] + proj[3, 1] * pos[k, 1] + proj[3, 2] * pos[k, 2] + proj[3, 3]
        iw = 1.0 / hw
        X[k] = np.int64(np.floor((hx * iw + 1.0) * sx + 0.5))
        Y[k] = np.int64(np.floor((hy * iw + 1.0) * sy + 0.5))
        Z[k] = hz * iw
        IW[k] = iw
        VD[k] = -pos[k, 2]
    return n


@njit(inline="always", cache=True, nogil=True)
def _setup_scratch():
    """The scratch arrays :func:`_setup_triangle` works in: pos, bar, tpos, tbar (8, 3); X, Y (8,)
    int64; Z, IW, VD (8,) (a clipped triangle has at most 8 corners)."""
    return (np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3)), np.empty(8, np.int64),
            np.empty(8, np.int64), np.empty(8), np.empty(8), np.empty(8))


@njit(inline="always", cache=True, nogil=True)
def _fan_scratch(zero=False):
    """The arrays one fan triangle is copied into (:func:`_fan_triangle`): tX, tY (3,) int64; tZ, tIW,
    tVD (3,); tB (3, 3) (zeroed when ``zero``)."""
    tB = np.zeros((3, 3)) if zero else np.empty((3, 3))
    return np.empty(3, np.int64), np.empty(3, np.int64), np.empty(3), np.empty(3), np.empty(3), tB


@njit(inline="always", cache=True, nogil=True)
def _misses_rows(X, Y, width, height, row_lo, row_hi):
    """True when the snapped triangle covers no sample centre of the image rows row_lo..row_hi (its
    bounding box of sample centres is empty): the early-out of :func:`_draw_rows`, inlined into the
    loops so that sub-pixel and off-screen triangles cost no call."""
    xmin = min(X[0], min(X[1], X[2]))
    xmax = max(X[0], max(X[1], X[2]))
    ymin = min(Y[0], min(Y[1], Y[2]))
    ymax = max(Y[0], max(Y[1], Y[2]))
    c0 = max(0, -((-(xmin - _HALF)) // _ONE))
    c1 = min(width - 1, (xmax - _HALF) // _ONE)
    r0 = max(max(0, row_lo), -((-(ymin - _HALF)) // _ONE))
    r1 = min(min(height - 1, row_hi), (ymax - _HALF) // _ONE)
    return c0 > c1 or r0 > r1


@njit(inline="always", cache=True, nogil=True)
def _fan_triangle(k, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB):
    """Copy triangle ``k`` of the fan (vertices 0, k, k + 1) of a clipped polygon into ``t*``."""
    for q in range(3):
        s = 0 if q == 0 else k + q - 1
        tX[q] = X[s]
        tY[q] = Y[s]
        tZ[q] = Z[s]
        tIW[q] = IW[s]
        tVD[q] = VD[s]
        for c in range(3):
            tB[q, c] = bar[s, c]


@njit(cache=True, nogil=True)
def _raster_triangles(verts, prim_ids, proj, planes, width, height, ortho, cull, reversed_z, far_ndc,
                      ids, dbuf, vdepth, bary):
    pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
    tX, tY, tZ, tIW, tVD, tB = _fan_scratch()
    sx = width * 0.5 * _ONE
    sy = height * 0.5 * _ONE
    no_cons = np.empty((0, 4))
    for t in range(verts.shape[0]):
        n = _setup_triangle(verts[t], cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
        for k in range(1, n - 1):
            _fan_triangle(k, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB)
            if _misses_rows(tX, tY, width, height, 0, height - 1):
                continue
            _draw(tX, tY, tZ, tIW, tVD, tB, prim_ids[t], no_cons, 0, 0, True, width, height, reversed_z,
                  far_ndc, ids, dbuf, vdepth, bary)


#: Rows per stripe of the parallel rasteriser; stripes are dealt to the threads in turn.
STRIPE_ROWS = 8
#: Below this many triangles the rasteriser stays on one thread.
PARALLEL_MIN_TRIANGLES = 4096


@njit(cache=True, nogil=True)
def _setup_all(verts, proj, planes, width, height, ortho, cull, kind, X3, Y3, Z3, IW3, VD3, c0, c1):  # pragma: no cover
    """Phase 1 of the parallel rasteriser, chunks ``c0 .. c1 - 1`` of 1024 triangles: :func:`_setup_triangle`
    of every triangle; ``kind[t]`` 0 = nothing to draw (culled, clipped away, degenerate or off-image),
    1 = one unclipped triangle whose snapped corners are stored in ``X3 .. VD3[t]`` (its corner k has
    barycentrics e_k), 2 = clipped into a polygon (set up again in phase 2, in order)."""
    n_tri = verts.shape[0]
    sx = width * 0.5 * _ONE
    sy = height * 0.5 * _ONE
    for ch in range(c0, c1):
        pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
        for t in range(ch * 1024, min(n_tri, (ch + 1) * 1024)):
            n = _setup_triangle(verts[t], cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
            if n < 3:
                kind[t] = 0
            elif n > 3:
                kind[t] = 2
            elif _misses_rows(X, Y, width, height, 0, height - 1):
                kind[t] = 0
            else:
                kind[t] = 1
                for k in range(3):
                    X3[t, k] = X[k]
                    Y3[t, k] = Y[k]
                    Z3[t, k] = Z[k]
                    IW3[t, k] = IW[k]
                    VD3[t, k] = VD[k]


@njit(cache=True, nogil=True)
def _draw_striped(verts, prim_ids, proj, planes, width, height, ortho, cull, reversed_z, far_ndc, kind, X3, Y3,
                  Z3, IW3, VD3, ids, dbuf, vdepth, bary, n_bands, b0, b1):  # pragma: no cover - compiled
    """Phase 2, bands ``b0 .. b1 - 1``: window rows cut into stripes of ``STRIPE_ROWS``; band b owns the
    stripes s with s mod n_bands == b and draws into them (one band a thread), in primitive-id order, every triangle of phase 1 that
    reaches them (clipped ones set up again here). Each pixel is written by one thread, in the
    one-thread order, so the buffers equal :func:`_raster_triangles`' for any thread count."""
    n_tri = verts.shape[0]
    n_stripes = (height + STRIPE_ROWS - 1) // STRIPE_ROWS
    for b in range(b0, b1):
        pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
        tX, tY, tZ, tIW, tVD, tB = _fan_scratch(zero=True)
        eye3 = np.eye(3)
        no_cons = np.empty((0, 4))
        sx = width * 0.5 * _ONE
        sy = height * 0.5 * _ONE
        for t in range(n_tri):
            kt = kind[t]
            if kt == 0:
                continue
            if kt == 1:
                ymin = min(Y3[t, 0], min(Y3[t, 1], Y3[t, 2]))
                ymax = max(Y3[t, 0], max(Y3[t, 1], Y3[t, 2]))
                r_lo = max(0, -((-(ymin - _HALF)) // _ONE))
                r_hi = min(height - 1, (ymax - _HALF) // _ONE)
                s_lo = r_lo // STRIPE_ROWS
                s_hi = r_hi // STRIPE_ROWS
                first = s_lo + ((b - s_lo) % n_bands)
                if first > s_hi:
                    continue
                for k in range(3):
                    tX[k] = X3[t, k]
                    tY[k] = Y3[t, k]
                    tZ[k] = Z3[t, k]
                    tIW[k] = IW3[t, k]
                    tVD[k] = VD3[t, k]
                for s in range(first, s_hi + 1, n_bands):
                    _draw_rows(tX, tY, tZ, tIW, tVD, eye3, prim_ids[t], no_cons, 0, 0, True, width, height,
                                      reversed_z, far_ndc, ids, dbuf, vdepth, bary, s * STRIPE_ROWS,
                                      s * STRIPE_ROWS + STRIPE_ROWS - 1)
                continue
            n = _setup_triangle(verts[t], cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
            for k in range(1, n - 1):
                _fan_triangle(k, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB)
                for s in range(b, n_stripes, n_bands):
                    if _misses_rows(tX, tY, width, height, s * STRIPE_ROWS, s * STRIPE_ROWS + STRIPE_ROWS - 1):
                        continue
                    _draw_rows(tX, tY, tZ, tIW, tVD, tB, prim_ids[t], no_cons, 0, 0, True, width, height,
                               reversed_z, far_ndc, ids, dbuf, vdepth, bary, s * STRIPE_ROWS,
                               s * STRIPE_ROWS + STRIPE_ROWS - 1)


@njit(cache=True, nogil=True, inline="always")
def _sphere_box(cx, cy, cz, r, sx, sy, ortho, width, height, near):
    """Pixel rectangle (c0, c1, r0, r1) that holds the image of the camera-space sphere: its bounding
    cube's corners projected, one pixel of margin; the whole image when the sphere reaches the near
    plane. Every method that ray-casts spheres per pixel (z-buffer, scan-line, Warnock, A-buffer)
    visits these pixels."""
    c0, c1, r0, r1 = 0, width - 1, 0, height - 1
    if -cz - r > near:
        umin, umax, vmin, vmax = 1e300, -1e300, 1e300, -1e300
        for ix in (-1.0, 1.0):
            for iy in (-1.0, 1.0):
                for iz in (-1.0, 1.0):
                    w = 1.0 if ortho else -(cz + iz * r)
                    u = (cx + ix * r) / w / sx
                    v = (cy + iy * r) / w / sy
                    umin, umax = min(umin, u), max(umax, u)
                    vmin, vmax = min(vmin, v), max(vmax, v)
        c0 = max(0, int(np.floor((umin + 1.0) * 0.5 * width)) - 1)
        c1 = min(width - 1, int(np.floor((umax + 1.0) * 0.5 * width)) + 1)
        r0 = max(0, int(np.floor((1.0 - vmax) * 0.5 * height)) - 1)
        r1 = min(height - 1, int(np.floor((1.0 - vmin) * 0.5 * height)) + 1)
    return c0, c1, r0, r1


@njit(cache=True, nogil=True)
def _raster_spheres(centers, radii, prim_ids, sx, sy, ortho, width, height, near, far, da, db,
                    reversed_z, ids, dbuf, vdepth, bary):
    """Ray-cast spheres (camera space) per pixel centre and merge them through the depth test."""
    for s in range(centers.shape[0]):
        cx, cy, cz = centers[s, 0], centers[s, 1], centers[s, 2]
        r = radii[s]
        c0, c1, r0, r1 = _sphere_box(cx, cy, cz, r, sx, sy, ortho, width, height, near)
        for j in range(r0, r1 + 1):
            v = (1.0 - 2.0 * (j + 0.5) / height) * sy
            for i in range(c0, c1 + 1):
                u = (2.0 * (i + 0.5) / width - 1.0) * sx
                if ortho:  # origin (u, v, 0), direction (0, 0, -1): t is the view depth
                    ox, oy = u - cx, v - cy
                    b = cz  # (o - c) . d with d = (0, 0, -1), o_z = 0
                    cc = ox * ox + oy * oy + cz * cz - r * r
                    disc = b * b - cc
                    if disc < 0.0:
                        continue
                    sq = np.sqrt(disc)
                    ta, tb = -b - sq, -b + sq
                else:  # origin 0, direction (u, v, -1): t is the view depth
                    dd = u * u + v * v + 1.0
                    dc = u * cx + v * cy - cz
                    cc = cx * cx + cy * cy + cz * cz - r * r
                    disc = dc * dc - dd * cc
                    if disc < 0.0:
                        continue
                    sq = np.sqrt(disc)
                    ta, tb = (dc - sq) / dd, (dc + sq) / dd
                t = ta if ta >= near else tb
                if t < near or t > far:
                    continue
                z = (-da * t + db) if ortho else (-da + db / t)
                z32 = np.float32(z)
                if reversed_z:
                    if not (z32 > dbuf[j, i]):
                        continue
                elif not (z32 < dbuf[j, i]):
                    continue
                dbuf[j, i] = z32
                ids[j, i] = prim_ids[s]
                vdepth[j, i] = np.float32(t)
                bary[j, i, 0] = 0.0
                bary[j, i, 1] = 0.0


# --------------------------------------------------------------------------- driver


def clip_planes(camera, width: int, height: int) -> np.ndarray:
    """Camera-space planes (rows a: a . [x, y, z, 1] >= 0 inside): near, then the guard band."""
    sx, sy = frustum_half_extents(camera, width, height)
    gx = 1.0 + 2.0 * GUARD_PIXELS / width
    gy = 1.0 + 2.0 * GUARD_PIXELS / height
    if camera.projection == "perspective":  # |x / sx| <= g w with w = -z
        side = [[-1 / sx, 0, -gx, 0], [1 / sx, 0, -gx, 0], [0, -1 / sy, -gy, 0], [0, 1 / sy, -gy, 0]]
    else:
        side = [[-1 / sx, 0, 0, gx], [1 / sx, 0, 0, gx], [0, -1 / sy, 0, gy], [0, 1 / sy, 0, gy]]
    return np.array([[0.0, 0.0, -1.0, -camera.near]] + side, dtype=np.float64)


def rasterize(flat, width: int, height: int, *, backface: bool = False, reversed_z: bool = False,
              camera=None, threads: int | None = None) -> RasterBuffers:
    """Visibility of every pixel centre of a ``width`` x ``height`` image of ``flat`` (a
    :class:`render3d.flatten.FlatScene`) through ``camera`` (default the scene's): triangles
    rasterised, spheres ray-cast, one float32 depth test (see the module docstring).

    ``threads`` (default numba's thread count): scenes of at least ``PARALLEL_MIN_TRIANGLES``
    triangles are set up in parallel (every triangle once) and then drawn on that many threads in
    interleaved stripes of rows; the buffers are the same bits for every thread count."""
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise ValueError(f"width and height must be positive, got {width} x {height}")
    cam = flat.scene.camera if camera is None else camera
    depth_range = "reversed" if reversed_z else "zero-one"
    view = view_matrix(cam)
    proj = projection_matrix(cam, width, height, depth_range)
    ortho = cam.projection != "perspective"
    ids = np.full((height, width), -1, np.int32)
    dbuf = np.full((height, width), -np.inf if reversed_z else np.inf, np.float32)
    vdepth = np.full((height, width), np.inf, np.float32)
    bary = np.zeros((height, width, 2), np.float64)
    far_ndc = 0.0 if reversed_z else 1.0
    if flat.n_triangles:
        tv = camera_space(flat.tri_vertices, view)
        pids = np.arange(flat.n_triangles, dtype=np.int32)
        planes = clip_planes(cam, width, height)
        threads = numba.get_num_threads() if threads is None else int(threads)
        if threads > 1 and flat.n_triangles >= PARALLEL_MIN_TRIANGLES and height >= 2 * STRIPE_ROWS:
            T = flat.n_triangles
            kind = np.empty(T, np.int8)
            X3 = np.empty((T, 3), np.int32)  # snapped corners fit: guard band 2^20 px x 2^8
            Y3 = np.empty((T, 3), np.int32)
            Z3 = np.empty((T, 3))
            IW3 = np.empty((T, 3))
            VD3 = np.empty((T, 3))
            cull = bool(backface)
            run_in_batches((T + 1023) // 1024, lambda c0, c1: _setup_all(
                tv, proj, planes, width, height, ortho, cull, kind, X3, Y3, Z3, IW3, VD3, c0, c1), 1, threads=threads)
            run_in_batches(threads, lambda b0, b1: _draw_striped(
                tv, pids, proj, planes, width, height, ortho, cull, bool(reversed_z), far_ndc, kind, X3, Y3, Z3, IW3,
                VD3, ids, dbuf, vdepth, bary, threads, b0, b1), 1, threads=threads)
        else:
            _raster_triangles(tv, pids, proj, planes, width, height, ortho, bool(backface), bool(reversed_z),
                              far_ndc, ids, dbuf, vdepth, bary)
    if flat.n_spheres:
        sc = camera_space(flat.sphere_centers, view)
        sx, sy = frustum_half_extents(cam, width, height)
        a, b = _depth_coefficients(cam.near, cam.far, depth_range, not ortho)
        sid = np.arange(flat.n_triangles, flat.n_primitives, dtype=np.int32)
        _raster_spheres(sc, np.ascontiguousarray(flat.sphere_radii), sid, sx, sy, ortho, width, height,
                        cam.near, cam.far, a, b, bool(reversed_z), ids, dbuf, vdepth, bary)
    return RasterBuffers(primitive_id=ids, depth=vdepth, depth_buffer=dbuf, barycentrics=bary,
                         reversed_z=bool(reversed_z))
