"""Carpenter's A-buffer (1984): per-pixel fragment lists with sub-pixel coverage masks, resolved
front to back with area-weighted, transparency-composited colour.

Fragments
---------
Every primitive that covers at least one sample of a pixel leaves **one fragment** in that pixel's
list: its primitive id, a coverage mask over ``SAMPLES`` = 16 sub-samples, whether it covers the
pixel centre, its float32 NDC depth at each covered sample (and so ``zmin`` / ``zmax``), its opacity
and the point it is shaded at. (A clipped triangle drawn as a fan of several triangles still leaves
one fragment per pixel: the fan's pieces are merged, their masks OR-ed.)

- **Sub-samples**: a regular 4 x 4 grid, sample ``k = 4 * sy + sx`` at
  ``(column + (sx + 1/2) / 4, row + (sy + 1/2) / 4)`` in raster coordinates (pixels, y *down*, row 0
  the image top), so bit ``k`` of a mask is sub-row ``sy`` (from the pixel's top), sub-column ``sx``.
  These are exactly the pixel centres of the same view rendered at 4 x the width and height, which is
  how the tests check coverage against a 16-sample supersampled z-buffer.
- **Coverage** of every sample (the 16 and the centre) is the rasteriser's own
  (:mod:`render3d.raster`): the same clipping, 1/256-pixel snapping, integer edge functions and
  OpenGL top-left rule in y-up window coordinates (the sub-sample positions are whole multiples of
  1/256 px, so the edge functions stay exact integers). So two triangles sharing an edge cover
  each sample once, and the pixel-centre sample is exactly the z-buffer's.
- **Depth** at each covered sample: the z-buffer's float32 NDC depth, affine in screen space,
  computed in float64 and rounded once (fragments beyond the far plane are dropped per sample).
  Spheres are ray-cast exactly at every sample (the z-buffer's ray-sphere test), not tessellated.
  Keeping the depth per sample (rather than Carpenter's zmin/zmax pair alone, which misorders
  surfaces that intersect or touch inside a pixel) makes the resolve exact at every sample; zmin and
  zmax are kept for the front-to-back order of the list.
- **Opacity**: ``alpha = 1 - mean(flat.mat_transmittance[m])`` of the primitive's material ``m``
  (mean over R, G, B), clipped to [0, 1]; an opaque material has transmittance 0 and alpha 1.
- **Shading point**: the centroid of the covered sub-samples (in screen space); for a triangle its
  perspective-correct barycentrics there, for a sphere the view depth of the ray through it; each
  fragment is shaded once by :func:`render3d.shading.shade` (see :func:`shade_fragments`). A fragment covering all
  16 sub-samples and the centre is shaded at the pixel centre with the z-buffer's own barycentrics and
  view depth (bit for bit), so fully covered opaque pixels get the z-buffer's colour. A fragment
  covering only the centre is shaded there.

Resolve
-------
The list of each pixel is kept sorted front to back by (``zmin``, primitive id). Per sub-sample, the
fragments covering it are taken in order of their depth *at that sample* (float32; an exact tie
keeps the lower primitive id, as the z-buffer does) and composited front to back: fragment f gets
weight ``T alpha_f / 16`` where T is the transmittance of the fragments in front of it at that
sample (T starts at 1 and becomes ``T (1 - alpha_f)``); whatever T is left goes to the background.
So each fragment's weight is the coverage not yet hidden, times its opacity. The pixel's colour is
``sum_f weight_f colour_f + weight_bg background`` (linear RGB). ``visible`` is the mask of the
sub-samples where a fragment is the front-most one: for opaque scenes ``popcount(visible) / 16`` is
exactly the coverage fraction of its visible part.

Pixel centre: :func:`visibility` returns, per pixel, the fragment covering the centre with the
nearest float32 depth there (exact ties: lower id), its view depth and barycentrics: the z-buffer's
answer (:func:`render3d.visibility.zbuffer.visibility`), bit for bit.

Accuracy of coverage: per pixel, the 16-sample estimate of an edge's area is within **1/8** of the
analytic area for a half-plane at any angle (a regular 4 x 4 grid's worst case, reached for edges
nearly parallel to the grid; 0.1247 measured over 2e5 random lines), plus the snapping of the corners
to 1/256 px (at most about 0.006 of a pixel).

Limits: at most ``MAX_PIXELS`` pixels. Memory: about 170 bytes per fragment while building.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from colorproc.checks import choice_error
from colorproc.jit import njit

from ..camera import _depth_coefficients, frustum_half_extents, projection_matrix, view_matrix
from ..flatten import FlatScene, flatten
from ..raster import (
    camera_space,
    clip_planes,
    _fan_scratch,
    _fan_triangle,
    _is_top_left,
    _ONE,
    RasterBuffers,
    _setup_scratch,
    _setup_triangle,
    _sphere_box,
)
from ..scene import Camera, Scene

__all__ = ["SAMPLES", "MAX_PIXELS", "SAMPLE_OFFSETS", "Fragments", "fragments", "coverage", "visibility",
           "image", "opacity"]

#: Sub-samples per pixel (a 4 x 4 grid).
SAMPLES = 16
#: Largest image (width x height) accepted.
MAX_PIXELS = 1 << 24
_FULL = (1 << SAMPLES) - 1
_CENTRE = 1 << SAMPLES
#: (x, y) of sub-sample k inside its pixel, raster convention (pixels, y down): ((sx + 1/2) / 4, (sy + 1/2) / 4).
SAMPLE_OFFSETS = np.array([[(k % 4 + 0.5) / 4, (k // 4 + 0.5) / 4] for k in range(SAMPLES)])
# window (y up) fixed-point offsets inside the pixel, centre last
_OX = np.array([32 + 64 * (k % 4) for k in range(SAMPLES)] + [128], np.int64)
_OY = np.array([32 + 64 * (3 - k // 4) for k in range(SAMPLES)] + [128], np.int64)


# --------------------------------------------------------------------------- fragment kernels


@njit(cache=True, nogil=True)
def _new_fragment(j, cap, pix, pid, f_pix, f_prim, f_mask, f_depth, f_sum):
    if j < cap:
        f_pix[j] = pix
        f_prim[j] = pid
        f_mask[j] = 0
        for s in range(SAMPLES + 1):
            f_depth[j, s] = np.inf
        f_sum[j, 0] = 0
        f_sum[j, 1] = 0
        f_sum[j, 2] = 0


@njit(cache=True, nogil=True)
def _tri_fragments(verts, proj, planes, width, height, ortho, cull, reversed_z, far_ndc, OX, OY, cap, n,
                   last_prim, last_frag, f_pix, f_prim, f_mask, f_depth, f_cvd, f_cb, f_sum, f_sb, f_svd, f_pos):
    """Fragments of every triangle (camera space ``verts``; primitive id = index). Returns the
    fragment count, which may exceed ``cap`` (then nothing past ``cap`` was stored: call again)."""
    pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
    tX, tY, tZ, tIW, tVD, tB = _fan_scratch()
    sdep = np.empty(SAMPLES + 1, np.float32)
    sx_ = width * 0.5 * _ONE
    sy_ = height * 0.5 * _ONE
    for t in range(verts.shape[0]):
        nv = _setup_triangle(verts[t], cull, ortho, planes, proj, sx_, sy_, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
        for kf in range(1, nv - 1):
            _fan_triangle(kf, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB)
            # ---- the rasteriser's triangle setup (raster._draw), per sample below
            area = (tX[1] - tX[0]) * (tY[2] - tY[0]) - (tY[1] - tY[0]) * (tX[2] - tX[0])
            if area == 0:
                continue
            i0, i1, i2 = 0, 1, 2
            if area < 0:
                i1, i2 = 2, 1
                area = -area
            x0, y0, x1, y1, x2, y2 = tX[i0], tY[i0], tX[i1], tY[i1], tX[i2], tY[i2]
            tl0 = _is_top_left(x2 - x1, y2 - y1)
            tl1 = _is_top_left(x0 - x2, y0 - y2)
            tl2 = _is_top_left(x1 - x0, y1 - y0)
            xmin = min(x0, min(x1, x2))
            xmax = max(x0, max(x1, x2))
            ymin = min(y0, min(y1, y2))
            ymax = max(y0, max(y1, y2))
            # pixels with any sample (offsets 32 .. 224) inside the bounding box
            c0 = max(0, -((-(xmin - 224)) // _ONE))
            c1 = min(width - 1, (xmax - 32) // _ONE)
            r0 = max(0, -((-(ymin - 224)) // _ONE))
            r1 = min(height - 1, (ymax - 32) // _ONE)
            if c0 > c1 or r0 > r1:
                continue
            inv_area = 1.0 / area
            z0, z1, z2 = tZ[i0], tZ[i1], tZ[i2]
            w0, w1, w2 = tIW[i0], tIW[i1], tIW[i2]
            # edge functions are linear: e_k(px, py) = base + gx_k px + gy_k py (exact integers)
            g0x, g0y = -(y2 - y1), x2 - x1
            g1x, g1y = -(y0 - y2), x0 - x2
            g2x, g2y = -(y1 - y0), x1 - x0
            for r in range(r0, r1 + 1):
                row = height - 1 - r
                for c in range(c0, c1 + 1):
                    bx = c * _ONE
                    by = r * _ONE
                    b0 = (x2 - x1) * (by - y1) - (y2 - y1) * (bx - x1)
                    b1 = (x0 - x2) * (by - y2) - (y0 - y2) * (bx - x2)
                    b2 = (x1 - x0) * (by - y0) - (y1 - y0) * (bx - x0)
                    # the samples span offsets 32 .. 224 on both axes: skip pixels wholly outside an edge
                    if (b0 + max(g0x * 32, g0x * 224) + max(g0y * 32, g0y * 224) < 0
                            or b1 + max(g1x * 32, g1x * 224) + max(g1y * 32, g1y * 224) < 0
                            or b2 + max(g2x * 32, g2x * 224) + max(g2y * 32, g2y * 224) < 0):
                        continue
                    bits = 0
                    cnt = 0
                    smx = 0
                    smy = 0
                    cvd = np.float32(0.0)
                    cb1 = 0.0
                    cb2 = 0.0
                    for s in range(SAMPLES + 1):
                        ox = OX[s]
                        oy = OY[s]
                        e0 = b0 + g0x * ox + g0y * oy
                        if e0 < 0 or (e0 == 0 and not tl0):
                            continue
                        e1 = b1 + g1x * ox + g1y * oy
                        if e1 < 0 or (e1 == 0 and not tl1):
                            continue
                        e2 = b2 + g2x * ox + g2y * oy
                        if e2 < 0 or (e2 == 0 and not tl2):
                            continue
                        l0 = e0 * inv_area
                        l1 = e1 * inv_area
                        l2 = e2 * inv_area
                        z = l0 * z0 + l1 * z1 + l2 * z2
                        if reversed_z:
                            if not z >= far_ndc:
                                continue
                        elif not z <= far_ndc:
                            continue
                        sdep[s] = np.float32(z)
                        bits |= 1 << s
                        if s == SAMPLES:  # the pixel centre: the z-buffer's own interpolation
                            q0 = l0 * w0
                            q1 = l1 * w1
                            q2 = l2 * w2
                            sc = 1.0 / (q0 + q1 + q2)
                            cb1 = (q0 * tB[i0, 1] + q1 * tB[i1, 1] + q2 * tB[i2, 1]) * sc
                            cb2 = (q0 * tB[i0, 2] + q1 * tB[i1, 2] + q2 * tB[i2, 2]) * sc
                            cvd = np.float32((q0 * tVD[i0] + q1 * tVD[i1] + q2 * tVD[i2]) * sc)
                        else:
                            cnt += 1
                            smx += OX[s]
                            smy += OY[s]
                    if bits == 0:
                        continue
                    pix = row * width + c
                    if last_prim[pix] == t:
                        j = last_frag[pix]
                    else:
                        j = n
                        n += 1
                        last_prim[pix] = t
                        last_frag[pix] = j
                        _new_fragment(j, cap, pix, t, f_pix, f_prim, f_mask, f_depth, f_sum)
                    if j >= cap:
                        continue
                    f_mask[j] |= bits
                    for s in range(SAMPLES + 1):
                        if bits & (1 << s):
                            f_depth[j, s] = sdep[s]
                    if bits & _CENTRE:
                        f_cvd[j] = cvd
                        f_cb[j, 0] = cb1
                        f_cb[j, 1] = cb2
                    f_sum[j, 0] += smx
                    f_sum[j, 1] += smy
                    f_sum[j, 2] += cnt
                    m = f_mask[j]
                    k = f_sum[j, 2]
                    if (m & (_FULL | _CENTRE)) == (_FULL | _CENTRE) or k == 0:
                        f_sb[j, 0] = f_cb[j, 0]
                        f_sb[j, 1] = f_cb[j, 1]
                        f_svd[j] = f_cvd[j]
                        f_pos[j, 0] = c + 0.5
                        f_pos[j, 1] = row + 0.5
                    else:  # centroid of the covered sub-samples, through this (fan) triangle's plane
                        fx = f_sum[j, 0] / k
                        fy = f_sum[j, 1] / k
                        pxf = c * _ONE + fx
                        pyf = r * _ONE + fy
                        l0 = ((x2 - x1) * (pyf - y1) - (y2 - y1) * (pxf - x1)) * inv_area
                        l1 = ((x0 - x2) * (pyf - y2) - (y0 - y2) * (pxf - x2)) * inv_area
                        l2 = ((x1 - x0) * (pyf - y0) - (y1 - y0) * (pxf - x0)) * inv_area
                        q0 = l0 * w0
                        q1 = l1 * w1
                        q2 = l2 * w2
                        sc = 1.0 / (q0 + q1 + q2)
                        f_sb[j, 0] = (q0 * tB[i0, 1] + q1 * tB[i1, 1] + q2 * tB[i2, 1]) * sc
                        f_sb[j, 1] = (q0 * tB[i0, 2] + q1 * tB[i1, 2] + q2 * tB[i2, 2]) * sc
                        f_svd[j] = np.float32((q0 * tVD[i0] + q1 * tVD[i1] + q2 * tVD[i2]) * sc)
                        f_pos[j, 0] = c + fx / _ONE
                        f_pos[j, 1] = row + 1.0 - fy / _ONE
    return n


@njit(cache=True, nogil=True)
def _ray_sphere(u, v, ortho, cx, cy, cz, r, near):
    """View depth of the nearest hit at or beyond ``near`` of the pixel ray (u, v), or -1 (raster._raster_spheres)."""
    if ortho:
        ox, oy = u - cx, v - cy
        b = cz
        cc = ox * ox + oy * oy + cz * cz - r * r
        disc = b * b - cc
        if disc < 0.0:
            return -1.0
        sq = np.sqrt(disc)
        ta, tb = -b - sq, -b + sq
    else:
        dd = u * u + v * v + 1.0
        dc = u * cx + v * cy - cz
        cc = cx * cx + cy * cy + cz * cz - r * r
        disc = dc * dc - dd * cc
        if disc < 0.0:
            return -1.0
        sq = np.sqrt(disc)
        ta, tb = (dc - sq) / dd, (dc + sq) / dd
    t = ta if ta >= near else tb
    if t < near:
        return -1.0
    return t


@njit(cache=True, nogil=True)
def _sphere_fragments(centers, radii, first_id, sx, sy, ortho, width, height, near, far, da, db, OX, OY, cap, n,
                      f_pix, f_prim, f_mask, f_depth, f_cvd, f_cb, f_sum, f_sb, f_svd, f_pos):
    """Fragments of every sphere (camera-space centres), each sample ray-cast exactly as the z-buffer does."""
    for si in range(centers.shape[0]):
        cx, cy, cz = centers[si, 0], centers[si, 1], centers[si, 2]
        rad = radii[si]
        c0, c1, r0, r1 = _sphere_box(cx, cy, cz, rad, sx, sy, ortho, width, height, near)
        pid = first_id + si
        for j in range(r0, r1 + 1):
            for i in range(c0, c1 + 1):
                bits = 0
                cnt = 0
                fxs = 0.0
                fys = 0.0
                ct = 0.0
                for s in range(SAMPLES + 1):
                    fx = OX[s] / _ONE
                    fy = 1.0 - OY[s] / _ONE
                    v = (1.0 - 2.0 * (j + fy) / height) * sy
                    u = (2.0 * (i + fx) / width - 1.0) * sx
                    t = _ray_sphere(u, v, ortho, cx, cy, cz, rad, near)
                    if t < near or t > far:
                        continue
                    z = (-da * t + db) if ortho else (-da + db / t)
                    if s < SAMPLES:
                        cnt += 1
                        fxs += fx
                        fys += fy
                    else:
                        ct = t
                    bits |= 1 << s
                    if n < cap:
                        f_depth[n, s] = np.float32(z)
                if bits == 0:
                    continue
                if n < cap:
                    for s in range(SAMPLES + 1):
                        if not bits & (1 << s):
                            f_depth[n, s] = np.inf
                    f_pix[n] = j * width + i
                    f_prim[n] = pid
                    f_mask[n] = bits
                    f_cb[n, 0] = 0.0
                    f_cb[n, 1] = 0.0
                    f_sb[n, 0] = 0.0
                    f_sb[n, 1] = 0.0
                    f_sum[n, 2] = cnt
                    f_cvd[n] = np.float32(ct)
                    if (bits & (_FULL | _CENTRE)) == (_FULL | _CENTRE) or cnt == 0:
                        f_svd[n] = np.float32(ct)
                        f_pos[n, 0] = i + 0.5
                        f_pos[n, 1] = j + 0.5
                    else:
                        gx = fxs / cnt
                        gy = fys / cnt
                        v = (1.0 - 2.0 * (j + gy) / height) * sy
                        u = (2.0 * (i + gx) / width - 1.0) * sx
                        t = _ray_sphere(u, v, ortho, cx, cy, cz, rad, near)
                        if t < near:  # numerically grazing: fall back to the samples' nearest
                            t = 1e300
                            for s in range(SAMPLES):
                                if bits & (1 << s):
                                    fx = OX[s] / _ONE
                                    fy = 1.0 - OY[s] / _ONE
                                    vv = (1.0 - 2.0 * (j + fy) / height) * sy
                                    uu = (2.0 * (i + fx) / width - 1.0) * sx
                                    ts = _ray_sphere(uu, vv, ortho, cx, cy, cz, rad, near)
                                    if ts >= near:
                                        t = min(t, ts)
                        f_svd[n] = np.float32(t)
                        f_pos[n, 0] = i + gx
                        f_pos[n, 1] = j + gy
                n += 1
    return n


@njit(cache=True, nogil=True)
def _resolve(offsets, prim, mask, depth, alpha, weight, visible, background):
    """Front-to-back compositing per sub-sample (see the module docstring)."""
    npx = offsets.shape[0] - 1
    maxn = 0
    for p in range(npx):
        maxn = max(maxn, offsets[p + 1] - offsets[p])
    idx = np.empty(maxn, np.int64)
    key = np.empty(maxn, np.float32)
    for p in range(npx):
        a, b = offsets[p], offsets[p + 1]
        bg = 0.0
        for s in range(SAMPLES):
            bit = 1 << s
            m = 0
            for f in range(a, b):
                if mask[f] & bit:
                    d = depth[f, s]
                    pr = prim[f]
                    k = m
                    while k > 0 and (key[k - 1] > d or (key[k - 1] == d and prim[idx[k - 1]] > pr)):
                        key[k] = key[k - 1]
                        idx[k] = idx[k - 1]
                        k -= 1
                    key[k] = d
                    idx[k] = f
                    m += 1
            T = 1.0
            for k in range(m):
                f = idx[k]
                if k == 0:
                    visible[f] |= bit
                weight[f] += T * alpha[f] / SAMPLES
                T *= 1.0 - alpha[f]
                if T <= 0.0:
                    T = 0.0
                    break
            bg += T / SAMPLES
        background[p] = bg


@njit(cache=True, nogil=True)
def _lists(pix, prim, zmin, npx):
    """Per-pixel lists: (offsets, order) with ``order`` the fragments grouped by pixel (counting sort)
    and, within a pixel, sorted by (zmin, prim) (insertion sort: lists are short)."""
    n = pix.shape[0]
    offsets = np.zeros(npx + 1, np.int64)
    for f in range(n):
        offsets[pix[f] + 1] += 1
    for p in range(npx):
        offsets[p + 1] += offsets[p]
    fill = offsets[:-1].copy()
    order = np.empty(n, np.int64)
    for f in range(n):
        order[fill[pix[f]]] = f
        fill[pix[f]] += 1
    for p in range(npx):
        for i in range(offsets[p] + 1, offsets[p + 1]):
            f = order[i]
            z, q = zmin[f], prim[f]
            k = i
            while k > offsets[p] and (zmin[order[k - 1]] > z or (zmin[order[k - 1]] == z and prim[order[k - 1]] > q)):
                order[k] = order[k - 1]
                k -= 1
            order[k] = f
    return offsets, order


@njit(cache=True, nogil=True)
def _centre_winner(pix, prim, mask, depth, reversed_z, npx):
    """Per pixel the fragment covering the centre nearest there (float32; ties: lower id), or -1."""
    best = np.full(npx, -1, np.int64)
    for f in range(pix.shape[0]):
        if not mask[f] & _CENTRE:
            continue
        p = pix[f]
        b = best[p]
        if b < 0:
            best[p] = f
            continue
        z, zb = depth[f, SAMPLES], depth[b, SAMPLES]
        nearer = z > zb if reversed_z else z < zb
        if nearer or (z == zb and prim[f] < prim[b]):
            best[p] = f
    return best


# --------------------------------------------------------------------------- driver


def _check(flat, width, height, camera):
    if isinstance(flat, Scene):
        flat = flatten(flat)
    if not isinstance(flat, FlatScene):
        raise TypeError(f"expected a render3d FlatScene (or Scene), got {type(flat).__name__}")
    out = []
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            if isinstance(v, (float, np.floating)) and np.isfinite(v) and float(v).is_integer():
                v = int(v)
            else:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        v = int(v)
        if v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v}")
        out.append(v)
    width, height = out
    if width * height > MAX_PIXELS:
        raise ValueError(f"image of {width} x {height} pixels exceeds the A-buffer's limit of {MAX_PIXELS} pixels")
    cam = flat.scene.camera if camera is None else camera
    if not isinstance(cam, Camera):
        raise TypeError(f"camera must be a render3d Camera, got {type(cam).__name__}")
    return flat, width, height, cam


def opacity(flat) -> np.ndarray:
    """Opacity of every primitive (T + S,): ``1 - mean(flat.mat_transmittance[material])``, in [0, 1]."""
    t = np.asarray(flat.mat_transmittance, np.float64).mean(axis=1)
    return np.clip(1.0 - t, 0.0, 1.0)[flat.prim_material]


def _raw_fragments(flat, width, height, cam, backface, reversed_z):
    """Unsorted fragment arrays (truncated to the count)."""
    depth_range = "reversed" if reversed_z else "zero-one"
    view = view_matrix(cam)
    proj = projection_matrix(cam, width, height, depth_range)
    ortho = cam.projection != "perspective"
    far_ndc = 0.0 if reversed_z else 1.0
    tv = None
    if flat.n_triangles:
        tv = camera_space(flat.tri_vertices, view)
    sc = None
    if flat.n_spheres:
        sc = camera_space(flat.sphere_centers, view)
    sx, sy = frustum_half_extents(cam, width, height)
    a, b = _depth_coefficients(cam.near, cam.far, depth_range, not ortho)
    planes = clip_planes(cam, width, height)
    cap = 2 * width * height + 8 * flat.n_primitives + 64
    while True:
        f = dict(pix=np.empty(cap, np.int64), prim=np.empty(cap, np.int32), mask=np.empty(cap, np.int64),
                 depth=np.empty((cap, SAMPLES + 1), np.float32), cvd=np.full(cap, np.inf, np.float32),
                 cb=np.zeros((cap, 2)), sum=np.zeros((cap, 3), np.int64), sb=np.zeros((cap, 2)),
                 svd=np.full(cap, np.inf, np.float32), pos=np.zeros((cap, 2)))
        arrays = (f["pix"], f["prim"], f["mask"], f["depth"], f["cvd"], f["cb"], f["sum"], f["sb"], f["svd"], f["pos"])
        n = 0
        if tv is not None:
            last_prim = np.full(width * height, -1, np.int64)
            last_frag = np.zeros(width * height, np.int64)
            n = _tri_fragments(tv, proj, planes, width, height, ortho, bool(backface), bool(reversed_z), far_ndc,
                               _OX, _OY, cap, n, last_prim, last_frag, *arrays)
        if sc is not None:
            n = _sphere_fragments(sc, np.ascontiguousarray(flat.sphere_radii, dtype=np.float64), flat.n_triangles,
                                  sx, sy, ortho, width, height, cam.near, cam.far, a, b, _OX, _OY, cap, n, *arrays)
        if n <= cap:
            return {k: v[:n] for k, v in f.items()}
        cap = n


@dataclass(frozen=True, eq=False)
class Fragments:
    """The A-buffer of a ``width`` x ``height`` image: F fragments in per-pixel lists (CSR).

    The fragments of pixel ``p = row * width + column`` (row 0 the image top) are
    ``offsets[p]:offsets[p + 1]``, front to back by (``zmin``, primitive id).

    Per fragment: ``prim`` (F,) int32 primitive id; ``mask`` (F,) uint16 sub-sample coverage (bit
    ``k = 4 * sy + sx``, see the module docstring); ``center`` (F,) bool, covers the pixel centre;
    ``depth`` (F, 16) float32 NDC depth (0 at near, 1 at far) at the covered sub-samples (+inf
    elsewhere); ``center_depth`` (F,) float32 (+inf when the centre is not covered); ``zmin``,
    ``zmax`` (F,) float32 over the covered samples (the 16 and the centre); ``alpha`` (F,) opacity;
    ``position`` (F, 2) raster (x, y) of the shading point (pixels, y down); ``barycentrics`` (F, 2)
    (b1, b2) there (zeros for spheres); ``view_depth`` (F,) float32 view depth there.

    Resolve (:func:`coverage`): ``visible`` (F,) uint16, the sub-samples where the fragment is the
    front-most; ``weight`` (F,) its share of the pixel's colour (coverage not hidden, times
    opacity, through the transparent fragments in front); ``background`` (H, W) the share left to
    the background. Per pixel ``weight`` summed plus ``background`` is 1.
    """

    width: int
    height: int
    offsets: np.ndarray
    prim: np.ndarray
    mask: np.ndarray
    center: np.ndarray
    depth: np.ndarray
    center_depth: np.ndarray
    zmin: np.ndarray
    zmax: np.ndarray
    alpha: np.ndarray
    position: np.ndarray
    barycentrics: np.ndarray
    view_depth: np.ndarray
    visible: np.ndarray
    weight: np.ndarray
    background: np.ndarray

    @property
    def n_fragments(self) -> int:
        return len(self.prim)

    @property
    def pixel(self) -> np.ndarray:
        """Pixel index (row * width + column) of each fragment."""
        return np.repeat(np.arange(self.width * self.height), np.diff(self.offsets))

    def coverage_fraction(self) -> np.ndarray:
        """Fraction of the pixel each fragment covers (popcount of ``mask`` / 16)."""
        return _popcount16(self.mask) / SAMPLES

    def visible_fraction(self) -> np.ndarray:
        """Fraction of the pixel where each fragment is the front-most surface (popcount of ``visible`` / 16)."""
        return _popcount16(self.visible) / SAMPLES

    def visible_area(self, n_primitives: int) -> np.ndarray:
        """Visible area of every primitive in pixels (n_primitives,): its fragments' visible fractions summed."""
        return np.bincount(self.prim, weights=self.visible_fraction(), minlength=int(n_primitives))


def _popcount16(m):
    m = np.asarray(m, np.uint16)
    return np.unpackbits(m.view(np.uint8).reshape(-1, 2), axis=1).sum(axis=1).astype(np.int64)


def fragments(flat, width: int, height: int, *, backface: bool = False, camera=None) -> Fragments:
    """The A-buffer of ``flat`` (every fragment with its mask, depths, opacity and shading point),
    resolved front to back (see the module docstring and :class:`Fragments`). Depth: NDC 0 at near,
    1 at far. ``backface``: cull triangles facing away, as the z-buffer does."""
    flat, width, height, cam = _check(flat, width, height, camera)
    f = _raw_fragments(flat, width, height, cam, backface, False)
    dep = f["depth"]  # +inf where a sample is not covered
    zmin = dep.min(axis=1) if len(dep) else np.zeros(0, np.float32)
    zmax = np.where(np.isinf(dep), np.float32(-np.inf), dep).max(axis=1) if len(dep) else zmin
    offsets, order = _lists(f["pix"], f["prim"], zmin, width * height)
    prim = np.ascontiguousarray(f["prim"][order])
    mask = f["mask"][order]
    depth16 = np.ascontiguousarray(dep[order, :SAMPLES])
    alpha = np.ascontiguousarray(opacity(flat)[prim]) if len(prim) else np.zeros(0)
    weight = np.zeros(len(prim))
    visible = np.zeros(len(prim), np.int64)
    background = np.ones(width * height)
    if len(prim):
        _resolve(offsets, prim, mask, depth16, alpha, weight, visible, background)
    return Fragments(
        width=width, height=height, offsets=offsets, prim=prim, mask=(mask & _FULL).astype(np.uint16),
        center=(mask & _CENTRE) != 0, depth=depth16, center_depth=dep[order, SAMPLES].copy(),
        zmin=zmin[order], zmax=zmax[order], alpha=alpha, position=f["pos"][order], barycentrics=f["sb"][order],
        view_depth=f["svd"][order], visible=visible.astype(np.uint16), weight=weight,
        background=background.reshape(height, width))


def coverage(flat, width: int, height: int, *, backface: bool = False, camera=None) -> Fragments:
    """Per pixel the fragment list (CSR, see :class:`Fragments`) with each fragment's coverage mask
    and the coverage of its visible part (``visible``, ``visible_fraction()``, ``weight``)."""
    return fragments(flat, width, height, backface=backface, camera=camera)


def visibility(flat, width: int, height: int, *, backface: bool = False, reversed_z: bool = False,
               camera=None) -> RasterBuffers:
    """Primitive id, view depth, NDC depth and barycentrics per pixel centre from the A-buffer's
    fragments: the centre-covering fragment nearest at the centre (float32; exact ties keep the lower
    id). The same answer as :func:`render3d.visibility.zbuffer.visibility`."""
    flat, width, height, cam = _check(flat, width, height, camera)
    f = _raw_fragments(flat, width, height, cam, backface, reversed_z)
    ids = np.full(height * width, -1, np.int32)
    dbuf = np.full(height * width, -np.inf if reversed_z else np.inf, np.float32)
    vdepth = np.full(height * width, np.inf, np.float32)
    bary = np.zeros((height * width, 2), np.float64)
    best = _centre_winner(f["pix"], f["prim"], f["mask"], f["depth"], bool(reversed_z), width * height)
    p = np.flatnonzero(best >= 0)
    w = best[p]
    ids[p] = f["prim"][w]
    dbuf[p] = f["depth"][w, SAMPLES]
    vdepth[p] = f["cvd"][w]
    bary[p] = f["cb"][w]
    return RasterBuffers(primitive_id=ids.reshape(height, width), depth=vdepth.reshape(height, width),
                         depth_buffer=dbuf.reshape(height, width), barycentrics=bary.reshape(height, width, 2),
                         reversed_z=bool(reversed_z))


def shade_fragments(flat, frags: Fragments, mode: str = "phong", camera=None, index=None, **shade_options) -> np.ndarray:
    """Linear RGB (n, 3) float64 of fragments ``index`` (default all), each shaded once by
    :func:`render3d.shading.shade` (``shade_options``: its keyword options, e.g. ``shadows``).

    The fragments are shaded in layers: layer k holds the k-th listed fragment of every pixel, put in
    a full-size :class:`~render3d.raster.RasterBuffers` at its pixel with its shading point's
    barycentrics (triangles) or view depth (spheres), so the shading stage (texture footprints
    included) sees the pixel it belongs to. A sphere fragment is shaded at the point of its pixel's
    centre ray at the view depth of its shading point (exactly the z-buffer's point where the pixel
    is fully covered)."""
    from .. import shading

    key = str(mode).strip().lower()
    if key not in shading.SHADING_MODES:
        raise choice_error("shading", mode, shading.SHADING_MODES)
    cam = flat.scene.camera if camera is None else camera
    W, H = frags.width, frags.height
    idx = np.arange(frags.n_fragments) if index is None else np.asarray(index, np.int64)
    out = np.zeros((len(idx), 3))
    if not len(idx):
        return out
    pix = frags.pixel[idx]
    order = np.argsort(pix, kind="stable")
    ps = pix[order]
    start = np.flatnonzero(np.r_[True, ps[1:] != ps[:-1]])
    rank = np.empty(len(idx), np.int64)
    rank[order] = np.arange(len(idx)) - np.repeat(start, np.diff(np.r_[start, len(idx)]))
    for k in range(int(rank.max()) + 1):
        sel = np.flatnonzero(rank == k)
        f = idx[sel]
        p = pix[sel]
        ids = np.full(H * W, -1, np.int32)
        depth = np.full(H * W, np.inf, np.float32)
        bary = np.zeros((H * W, 2))
        ids[p] = frags.prim[f]
        depth[p] = frags.view_depth[f]
        bary[p] = frags.barycentrics[f]
        rb = RasterBuffers(primitive_id=ids.reshape(H, W), depth=depth.reshape(H, W),
                           depth_buffer=np.zeros((H, W), np.float32), barycentrics=bary.reshape(H, W, 2),
                           reversed_z=False)
        img = shading.shade(flat, rb, W, H, key, camera=cam, **shade_options)
        out[sel] = img.reshape(-1, 3)[p]
    return out


def image(flat, width: int, height: int, mode: str = "phong", *, backface: bool = False, camera=None,
          **shade_options) -> np.ndarray:
    """The antialiased, transparency-composited image (H, W, 3) linear RGB float32: every fragment
    with a non-zero weight shaded once (``mode``: ``"flat"``, ``"gouraud"`` or ``"phong"``;
    ``shade_options``: keyword options of :func:`render3d.shading.shade`; see
    :func:`shade_fragments`) and weighted by its resolve weight, plus the background times what is
    left. Fog, when the scene has it and ``shade`` applies it, acts per fragment."""
    from ..shading import SHADING_MODES

    if str(mode).strip().lower() not in SHADING_MODES:
        raise choice_error("shading", mode, SHADING_MODES)
    flat, width, height, cam = _check(flat, width, height, camera)
    fr = fragments(flat, width, height, backface=backface, camera=cam)
    used = np.flatnonzero(fr.weight > 0)
    col = shade_fragments(flat, fr, mode, camera=cam, index=used, **shade_options)
    pix = fr.pixel[used]
    img = np.zeros((width * height, 3))
    for ch in range(3):
        img[:, ch] = np.bincount(pix, weights=fr.weight[used] * col[:, ch], minlength=width * height)
    bg = fr.background.reshape(-1)
    img += bg[:, None] * np.asarray(flat.scene.background, np.float64)
    return img.reshape(height, width, 3).astype(np.float32)
