"""Screen-space triangles, per-sample formulas and the sphere row pass shared by the scan-line
(:mod:`render3d.visibility.scanline`) and area-subdivision (:mod:`render3d.visibility.warnock`)
methods.

Both methods must decide every pixel centre exactly as the z-buffer (:mod:`render3d.raster`) does, so
the per-triangle work is the rasteriser's own: :func:`render3d.raster._setup_triangle` (back-face
culling, Sutherland-Hodgman clipping against the near plane and the guard band, projection, snapping to
1/256 pixel) and :func:`render3d.raster._fan_triangle` (the fan of a clipped polygon). Each fan triangle
then becomes one *screen triangle*: its snapped corners wound counter-clockwise in window coordinates
(y up), exactly as ``raster._draw`` reorders them (corners 1 and 2 swapped when the signed area is
negative), so that the integer edge functions, the top-left flags, the barycentrics ``l_k = e_k /
area``, the NDC depth ``l0 z0 + l1 z1 + l2 z2`` (float64, rounded once to float32) and the
perspective-correct attributes are computed here with the same operations in the same order as in
``raster._draw``: the same bits. Zero-area triangles (after snapping) and triangles whose bounding box
of covered sample positions misses the image are dropped, as ``_draw`` drops them.

Screen-triangle index order is primitive-id order, then fan order, which is the z-buffer's drawing
order; both methods break an exact float32 depth tie by the lower index (the z-buffer's strict test
keeps the first drawn), and spheres come after every triangle (keys ``n_fans + s``).

Spheres are never tessellated: :func:`_sphere_row` casts the z-buffer's rays (the pixel-centre rays of
:func:`render3d.camera.generate_rays`) through one image row with the formulas of
``raster._raster_spheres`` (same bounding rectangle, same quadratic, same NDC depth), merging each hit
into a one-row depth buffer with the same tie rule.

Size limit: ``width`` and ``height`` are integers in ``[1, MAX_DIM]`` with ``width * height <=
MAX_PIXELS`` (a ``ValueError`` otherwise); the fixed-point edge functions stay far inside int64 for
any such image (guard band of ``raster.GUARD_PIXELS`` pixels).
"""

from __future__ import annotations

import operator

import numpy as np

from colorproc.jit import njit

from ..camera import _depth_coefficients, frustum_half_extents, projection_matrix, view_matrix
from ..errors import SceneError
from ..raster import (
    camera_space,
    clip_planes,
    _fan_scratch,
    _fan_triangle,
    _HALF,
    _ONE,
    RasterBuffers,
    _setup_scratch,
    _setup_triangle,
    _sphere_box,
)

__all__ = ["MAX_DIM", "MAX_PIXELS", "check_size", "Prepared", "prepare", "empty_buffers"]

#: Largest image side accepted by scanline and warnock.
MAX_DIM = 16384
#: Largest pixel count accepted by scanline and warnock (the buffers take 28 bytes per pixel).
MAX_PIXELS = 1 << 26
#: Empty key of a one-row depth buffer (larger than any screen-triangle or sphere key).
EMPTY_KEY = np.iinfo(np.int64).max


def check_size(width, height) -> tuple[int, int]:
    """``(width, height)`` as ints, or ``ValueError`` naming the problem (non-integers, bools, sizes
    outside ``[1, MAX_DIM]`` or more than ``MAX_PIXELS`` pixels)."""
    out = []
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{name} must be an integer, got {v!r}")
        try:
            iv = operator.index(v)
        except TypeError:
            if isinstance(v, (float, np.floating)) and float(v).is_integer():
                iv = int(v)
            else:
                raise ValueError(f"{name} must be an integer, got {v!r}") from None
        if not 1 <= iv <= MAX_DIM:
            raise ValueError(f"{name} must be in [1, {MAX_DIM}], got {iv}")
        out.append(int(iv))
    if out[0] * out[1] > MAX_PIXELS:
        raise ValueError(f"image of {out[0]} x {out[1]} pixels exceeds the limit of {MAX_PIXELS} pixels")
    return out[0], out[1]


# --------------------------------------------------------------------------- screen triangles


@njit(cache=True, nogil=True)
def _screen_triangles(verts, proj, planes, width, height, ortho, cull):
    """Clip, snap and fan every camera-space triangle; returns the screen-triangle arrays (see
    :class:`Prepared`), in primitive-id then fan order."""
    pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
    tX, tY, tZ, tIW, tVD, tB = _fan_scratch()
    sx = width * 0.5 * _ONE
    sy = height * 0.5 * _ONE
    nt = verts.shape[0]
    total = 0
    for t in range(nt):
        n = _setup_triangle(verts[t], cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
        if n >= 3:
            total += n - 2
    FX = np.empty((total, 3), np.int64)
    FY = np.empty((total, 3), np.int64)
    FZ = np.empty((total, 3))
    FIW = np.empty((total, 3))
    FVD = np.empty((total, 3))
    FB = np.empty((total, 3, 2))
    FA = np.empty(total, np.int64)
    FBOX = np.empty((total, 4), np.int64)
    FTL = np.empty((total, 3), np.bool_)
    FP = np.empty(total, np.int32)
    m = 0
    for t in range(nt):
        n = _setup_triangle(verts[t], cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
        for k in range(1, n - 1):
            _fan_triangle(k, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB)
            area = (tX[1] - tX[0]) * (tY[2] - tY[0]) - (tY[1] - tY[0]) * (tX[2] - tX[0])
            if area == 0:
                continue
            i1, i2 = 1, 2
            if area < 0:
                i1, i2 = 2, 1
                area = -area
            xmin = min(tX[0], min(tX[1], tX[2]))
            xmax = max(tX[0], max(tX[1], tX[2]))
            ymin = min(tY[0], min(tY[1], tY[2]))
            ymax = max(tY[0], max(tY[1], tY[2]))
            c0 = max(0, -((-(xmin - _HALF)) // _ONE))
            c1 = min(width - 1, (xmax - _HALF) // _ONE)
            r0 = max(0, -((-(ymin - _HALF)) // _ONE))
            r1 = min(height - 1, (ymax - _HALF) // _ONE)
            if c0 > c1 or r0 > r1:
                continue
            q = 0
            for s in (0, i1, i2):
                FX[m, q] = tX[s]
                FY[m, q] = tY[s]
                FZ[m, q] = tZ[s]
                FIW[m, q] = tIW[s]
                FVD[m, q] = tVD[s]
                FB[m, q, 0] = tB[s, 1]
                FB[m, q, 1] = tB[s, 2]
                q += 1
            for e in range(3):  # edge e runs from corner e + 1 to corner e + 2 (opposite corner e)
                a = (e + 1) % 3
                b = (e + 2) % 3
                dx = FX[m, b] - FX[m, a]
                dy = FY[m, b] - FY[m, a]
                FTL[m, e] = dy < 0 or (dy == 0 and dx < 0)
            FA[m] = area
            FBOX[m, 0], FBOX[m, 1], FBOX[m, 2], FBOX[m, 3] = c0, c1, r0, r1
            FP[m] = t
            m += 1
    return FX[:m], FY[:m], FZ[:m], FIW[:m], FVD[:m], FB[:m], FA[:m], FBOX[:m], FTL[:m], FP[:m]


@njit(inline="always", cache=True, nogil=True)
def edge_values(FX, FY, f, px, py):
    """The three integer edge functions of screen triangle ``f`` at (px, py) (1/256 px units), as
    ``raster._draw`` computes them."""
    x0, x1, x2 = FX[f, 0], FX[f, 1], FX[f, 2]
    y0, y1, y2 = FY[f, 0], FY[f, 1], FY[f, 2]
    e0 = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1)
    e1 = (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2)
    e2 = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)
    return e0, e1, e2


@njit(inline="always", cache=True, nogil=True)
def inside(FTL, f, e0, e1, e2):
    """Coverage with the top-left rule (an edge value 0 counts only on a top or left edge)."""
    if e0 < 0 or (e0 == 0 and not FTL[f, 0]):
        return False
    if e1 < 0 or (e1 == 0 and not FTL[f, 1]):
        return False
    if e2 < 0 or (e2 == 0 and not FTL[f, 2]):
        return False
    return True


@njit(inline="always", cache=True, nogil=True)
def ndc_depth(FZ, FA, f, e0, e1, e2):
    """float64 NDC depth from the edge values (affine in screen space), as ``raster._draw``."""
    inv_area = 1.0 / FA[f]
    l0 = e0 * inv_area
    l1 = e1 * inv_area
    l2 = e2 * inv_area
    return l0 * FZ[f, 0] + l1 * FZ[f, 1] + l2 * FZ[f, 2]


@njit(inline="always", cache=True, nogil=True)
def depth_magnitude(FZ, FA, f, e0, e1, e2):
    """``sum |l_k z_k|``: the scale of the rounding error of :func:`ndc_depth` at that point."""
    inv_area = 1.0 / FA[f]
    return (abs(e0 * inv_area * FZ[f, 0]) + abs(e1 * inv_area * FZ[f, 1]) + abs(e2 * inv_area * FZ[f, 2]))


@njit(inline="always", cache=True, nogil=True)
def beyond_far(z, reversed_z):
    """The far-plane rejection of ``raster._draw`` (float64 NDC depth)."""
    if reversed_z:
        return z < 0.0
    return z > 1.0


@njit(inline="always", cache=True, nogil=True)
def nearer(z32, key, best32, best_key, reversed_z):
    """Does a fragment (float32 NDC depth, key) beat the stored one? Strictly nearer, or an exact tie
    with a lower key (lower primitive id / earlier fan triangle: the z-buffer's drawing order)."""
    if reversed_z:
        if z32 > best32:
            return True
    elif z32 < best32:
        return True
    return z32 == best32 and key < best_key


@njit(inline="always", cache=True, nogil=True)
def write_sample(FIW, FVD, FB, FA, FP, f, e0, e1, e2, z32, row, c, ids, dbuf, vdepth, bary):
    """Write screen triangle ``f``'s sample (edge values e_k) into image row ``row``, column ``c``:
    id, float32 NDC depth, float32 view depth and perspective-correct (b1, b2), as ``raster._draw``."""
    inv_area = 1.0 / FA[f]
    l0 = e0 * inv_area
    l1 = e1 * inv_area
    l2 = e2 * inv_area
    q0 = l0 * FIW[f, 0]
    q1 = l1 * FIW[f, 1]
    q2 = l2 * FIW[f, 2]
    s = 1.0 / (q0 + q1 + q2)
    b1 = (q0 * FB[f, 0, 0] + q1 * FB[f, 1, 0] + q2 * FB[f, 2, 0]) * s
    b2 = (q0 * FB[f, 0, 1] + q1 * FB[f, 1, 1] + q2 * FB[f, 2, 1]) * s
    dbuf[row, c] = z32
    ids[row, c] = FP[f]
    vdepth[row, c] = np.float32((q0 * FVD[f, 0] + q1 * FVD[f, 1] + q2 * FVD[f, 2]) * s)
    bary[row, c, 0] = b1
    bary[row, c, 1] = b2


# --------------------------------------------------------------------------- spheres


@njit(cache=True, nogil=True)
def _sphere_boxes(centers, radii, sx, sy, ortho, width, height, near):
    """(S, 4) columns c0, c1 and image rows j0, j1 each sphere is cast over: the rectangle
    ``raster._raster_spheres`` uses (its bounding cube's image when wholly beyond the near plane,
    else the whole image)."""
    S = centers.shape[0]
    box = np.empty((S, 4), np.int64)
    for s in range(S):
        cx, cy, cz = centers[s, 0], centers[s, 1], centers[s, 2]
        r = radii[s]
        c0, c1, r0, r1 = _sphere_box(cx, cy, cz, r, sx, sy, ortho, width, height, near)
        box[s, 0], box[s, 1], box[s, 2], box[s, 3] = c0, c1, r0, r1
    return box


@njit(cache=True, nogil=True)
def sphere_row(s, j, centers, radii, box, key, sx, sy, ortho, width, height, near, far, da, db, reversed_z,
               zrow, krow, trow):
    """Cast sphere ``s`` through image row ``j`` (pixel-centre rays, nearest hit with view depth in
    [near, far]) and merge each hit into the one-row buffers (float32 NDC depth ``zrow``, key ``krow``,
    view depth ``trow``) with :func:`nearer`; the formulas are ``raster._raster_spheres``'s."""
    cx, cy, cz = centers[s, 0], centers[s, 1], centers[s, 2]
    r = radii[s]
    v = (1.0 - 2.0 * (j + 0.5) / height) * sy
    for i in range(box[s, 0], box[s, 1] + 1):
        u = (2.0 * (i + 0.5) / width - 1.0) * sx
        if ortho:
            ox, oy = u - cx, v - cy
            b = cz
            cc = ox * ox + oy * oy + cz * cz - r * r
            disc = b * b - cc
            if disc < 0.0:
                continue
            sq = np.sqrt(disc)
            ta, tb = -b - sq, -b + sq
        else:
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
        if nearer(z32, key, zrow[i], krow[i], reversed_z):
            zrow[i] = z32
            krow[i] = key
            trow[i] = t


# --------------------------------------------------------------------------- driver side


class Prepared:
    """Everything both methods need for one (scene, size, camera, options).

    Screen triangles (F of them), all in window coordinates (y up, 1/256 px integers): ``FX``, ``FY``
    (F, 3) int64 snapped corners, counter-clockwise; ``FZ`` (F, 3) NDC depth, ``FIW`` 1 / w, ``FVD``
    view depth, ``FB`` (F, 3, 2) barycentrics (b1, b2) in the original triangle; ``FA`` (F,) twice the
    area (> 0); ``FBOX`` (F, 4) c0, c1, r0, r1: the columns and window rows of sample positions inside
    the corners' bounding box, clamped to the image (non-empty); ``FTL`` (F, 3) top-left flag of the
    edge opposite each corner; ``FP`` (F,) primitive id. Spheres (S): camera-space ``SC``, ``SR``,
    ``SBOX`` (S, 4) c0, c1, j0, j1 (image rows), ``SP`` ids. Constants: ``sx, sy`` frustum half
    extents, ``ortho``, ``near``, ``far``, ``da, db`` NDC depth coefficients, ``reversed_z``."""

    def __init__(self, **kw):
        self.__dict__.update(kw)

    @property
    def n_fans(self) -> int:
        return int(self.FX.shape[0])


def prepare(flat, width, height, *, backface=False, reversed_z=False, camera=None) -> Prepared:
    """Validate the arguments and build the screen triangles and sphere rectangles of ``flat``."""
    width, height = check_size(width, height)
    cam = flat.scene.camera if camera is None else camera
    depth_range = "reversed" if reversed_z else "zero-one"
    view = view_matrix(cam)
    proj = projection_matrix(cam, width, height, depth_range)
    ortho = cam.projection != "perspective"
    tri = np.asarray(flat.tri_vertices, dtype=np.float64).reshape(-1, 3, 3)
    if not np.all(np.isfinite(tri)):
        bad = int(np.argwhere(~np.isfinite(tri).all(axis=(1, 2)))[0, 0])
        raise SceneError(f"triangles[{bad}]", "non-finite vertex coordinates")
    tv = camera_space(np.asarray(tri, dtype=np.float64).reshape(-1, 3, 3), view)
    arrs = _screen_triangles(tv, proj, clip_planes(cam, width, height), width, height, ortho, bool(backface))
    FX, FY, FZ, FIW, FVD, FB, FA, FBOX, FTL, FP = arrs
    sxf, syf = frustum_half_extents(cam, width, height)
    a, b = _depth_coefficients(cam.near, cam.far, depth_range, not ortho)
    sc = camera_space(np.asarray(flat.sphere_centers, dtype=np.float64).reshape(-1, 3), view)
    sr = np.ascontiguousarray(np.asarray(flat.sphere_radii, dtype=np.float64).reshape(-1))
    if not (np.all(np.isfinite(sc)) and np.all(np.isfinite(sr))):
        raise SceneError("spheres", "non-finite centre or radius")
    sbox = _sphere_boxes(sc, sr, sxf, syf, ortho, width, height, cam.near)
    sp = np.arange(flat.n_triangles, flat.n_triangles + len(sr), dtype=np.int32)
    return Prepared(width=width, height=height, FX=FX, FY=FY, FZ=FZ, FIW=FIW, FVD=FVD, FB=FB, FA=FA, FBOX=FBOX,
                    FTL=FTL, FP=FP, SC=sc, SR=sr, SBOX=sbox, SP=sp, sx=float(sxf), sy=float(syf), ortho=bool(ortho),
                    near=float(cam.near), far=float(cam.far), da=float(a), db=float(b),
                    reversed_z=bool(reversed_z))


def empty_buffers(width, height, reversed_z):
    """Cleared (ids, depth_buffer, view depth, barycentrics), as ``raster.rasterize`` clears them."""
    ids = np.full((height, width), -1, np.int32)
    dbuf = np.full((height, width), -np.inf if reversed_z else np.inf, np.float32)
    vdepth = np.full((height, width), np.inf, np.float32)
    bary = np.zeros((height, width, 2), np.float64)
    return ids, dbuf, vdepth, bary


def buffers(ids, dbuf, vdepth, bary, reversed_z) -> RasterBuffers:
    return RasterBuffers(primitive_id=ids, depth=vdepth, depth_buffer=dbuf, barycentrics=bary,
                         reversed_z=bool(reversed_z))
