"""Octree visible-surface method: front-to-back traversal of an octree, which needs no sorting of the
primitives (the octree's cells themselves give the visibility order), for polygon scenes and for
voxel scenes.

Polygon scenes (:func:`visibility`)
-----------------------------------
**Octree**: the root is the bounding cube of every triangle corner (enlarged by 1e-9 of its side);
each triangle is stored in the **smallest node that contains it** (its bounding box), down to
``max_depth`` levels (default ``ceil(log8(T / 8))`` clipped to [1, 8]). So triangles that straddle a
node's mid-planes stay in that node; the tree is built once per flat scene and reused for every
camera (:func:`octree_for`).

**Traversal**, for any eye: at each node its own triangles are drawn first, then its children front
to back. Child order: with ``e`` the child octant that contains the eye (bit k set when the eye's
coordinate k is at or above the node centre; for an orthographic camera the eye is at infinity
against the viewing direction, bit k set when ``-forward[k] >= 0``), children are taken by the
number of axes in which they differ from ``e`` (0, then 1, 2, 3). A child B can hide part of child A
only if B lies on the eye's side of every mid-plane separating them, i.e. B's differing axes are a
subset of A's, so B comes first. This holds for the eye in any octant and inside the root (it is
applied at every node, relative to that node's centre).

**Depth test**: each triangle is rasterised exactly as the z-buffer does (:mod:`render3d.raster`'s
clipping, snapping, top-left rule, float32 depth), with the test "nearer, or equally near with a
lower primitive id", so the result does not depend on the drawing order and equals the z-buffer's
(which draws in id order with a strict test) pixel for pixel.

**Skipping hidden nodes** (``occlusion=True``): before a node is entered, the eight corners of its
cube are projected. A node wholly behind the near plane, or whose projection holds no pixel centre
of the image, is skipped with its subtree. When every corner is in front of the near plane, the
node's nearest possible NDC depth ``z_node`` is that of its nearest corner (NDC depth is monotone in
view depth, and view depth is linear) and its screen footprint is the bounding rectangle of the
projected corners, widened by 1 pixel (for snapping). The node is skipped, with every triangle of its
subtree, when each pixel of that rectangle already holds a depth strictly nearer than ``z_node``
rounded away to float32 (so no fragment of the subtree could pass, not even as a tie). The test scans
the rectangle and stops at the first pixel that is not nearer. It is safe because every triangle
of the subtree lies inside the node's cube, and it pays because nodes are visited front to back.

Spheres are not binned: they are merged after the triangles through the z-buffer's own sphere pass.

Voxel scenes (:class:`VoxelGrid`, :func:`render_voxels`)
--------------------------------------------------------
A voxel grid is traversed front to back through an implicit octree over it (padded to a power of 2,
with an occupancy pyramid: a node is entered only if it holds an occupied voxel). Each occupied voxel
draws its **exposed faces** (those whose neighbour is empty or outside the grid), first those facing
the eye, then (unless ``backface``) those facing away, each face as the two triangles
:meth:`VoxelGrid.to_mesh` gives it, rasterised with the z-buffer's coverage rules **into pixels not
yet written**: the first face that covers a pixel centre wins, and no depth buffer decides anything.
A node is skipped when its footprint holds no unwritten pixel, and the traversal stops when every
pixel is written. In an exact front-to-back order this is the z-buffer's answer, except at exact
ties: a pixel centre on an edge shared by faces of two voxels, which the z-buffer gives to the lower
triangle id (float32 depths equal) and the octree to the voxel drawn first. Measured in the tests
(random blobs from the 8 octants and from inside, material grids, grid-aligned orthographic views
with pixel centres on voxel edges, with and without back-face culling): 0 such pixels.

Both traversals are explicit-stack loops in numba kernels; the polygon tree is built with numpy
(levels of Morton-style cell codes, no Python object per node).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from colorproc.jit import njit

from ..camera import _depth_coefficients, frustum_half_extents, projection_matrix, view_matrix
from ..errors import SceneError
from ..flatten import FlatScene, flatten
from ..raster import (
    _fan_scratch,
    _setup_scratch,
    camera_space,
    _HALF,
    _ONE,
    RasterBuffers,
    _fan_triangle,
    _is_top_left,
    _raster_spheres,
    _setup_triangle,
    clip_planes,
)
from ..scene import Camera, Scene

__all__ = ["PolygonOctree", "OctreeStats", "octree_for", "visibility", "visibility_with_stats", "VoxelGrid",
           "VoxelMesh", "VoxelRender", "render_voxels", "MAX_VOXELS_PER_AXIS", "FACE_CORNERS"]

#: Largest voxel grid side accepted by :class:`VoxelGrid`.
MAX_VOXELS_PER_AXIS = 256
#: Corner offsets (dx, dy, dz) of each face of a unit voxel, counter-clockwise seen from outside, in
#: the order -x, +x, -y, +y, -z, +z; triangles (0, 1, 2) and (2, 3, 0).
FACE_CORNERS = np.array([
    [[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 1, 0]],
    [[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1]],
    [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]],
    [[0, 1, 0], [0, 1, 1], [1, 1, 1], [1, 1, 0]],
    [[0, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]],
    [[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
], dtype=np.int64)
_FACE_TRIS = np.array([[0, 1, 2], [2, 3, 0]], dtype=np.int64)
_BOX_EPS = 1e-9
_NDC_EPS = 1e-12


# --------------------------------------------------------------------------- shared kernels


@njit(cache=True, nogil=True)
def _child_order(eo, out):
    """Children 0..7 ordered by the number of axes in which they differ from octant ``eo``."""
    m = 0
    for pc in range(4):
        for c in range(8):
            d = c ^ eo
            if ((d & 1) + ((d >> 1) & 1) + ((d >> 2) & 1)) == pc:
                out[m] = c
                m += 1


@njit(cache=True, nogil=True)
def _box_footprint(lo, hi, view, proj, near, width, height, reversed_z, out):
    """Classify a world box: returns 0 wholly behind the near plane, 1 crossing it (no footprint),
    2 in front with ``out = (c0, c1, r0, r1, z_node)`` (window pixel ranges widened by 1 pixel, the
    nearest NDC depth; c0 > c1 or r0 > r1 when it holds no pixel centre)."""
    nfront = 0
    xmin, xmax, ymin, ymax = 1e300, -1e300, 1e300, -1e300
    zn = 1e300 if not reversed_z else -1e300
    for k in range(8):
        px = hi[0] if k & 1 else lo[0]
        py = hi[1] if k & 2 else lo[1]
        pz = hi[2] if k & 4 else lo[2]
        cx = view[0, 0] * px + view[0, 1] * py + view[0, 2] * pz + view[0, 3]
        cy = view[1, 0] * px + view[1, 1] * py + view[1, 2] * pz + view[1, 3]
        cz = view[2, 0] * px + view[2, 1] * py + view[2, 2] * pz + view[2, 3]
        if -cz >= near:
            nfront += 1
        hx = proj[0, 0] * cx + proj[0, 1] * cy + proj[0, 2] * cz + proj[0, 3]
        hy = proj[1, 0] * cx + proj[1, 1] * cy + proj[1, 2] * cz + proj[1, 3]
        hz = proj[2, 0] * cx + proj[2, 1] * cy + proj[2, 2] * cz + proj[2, 3]
        hw = proj[3, 0] * cx + proj[3, 1] * cy + proj[3, 2] * cz + proj[3, 3]
        if hw > 0.0:
            x = (hx / hw + 1.0) * 0.5 * width
            y = (hy / hw + 1.0) * 0.5 * height
            z = hz / hw
            xmin, xmax = min(xmin, x), max(xmax, x)
            ymin, ymax = min(ymin, y), max(ymax, y)
            zn = max(zn, z) if reversed_z else min(zn, z)
    if nfront == 0:
        return 0
    if nfront < 8:
        return 1
    out[0] = max(0.0, np.ceil(xmin - 1.5))
    out[1] = min(width - 1.0, np.floor(xmax + 0.5))
    out[2] = max(0.0, np.ceil(ymin - 1.5))
    out[3] = min(height - 1.0, np.floor(ymax + 0.5))
    out[4] = zn
    return 2


@njit(cache=True, nogil=True)
def _draw_lex(X, Y, Z, IW, VD, B, pid, width, height, reversed_z, far_ndc, ids, dbuf, vdepth, bary):
    """raster._draw without split constraints and with an order-independent depth test: a sample is
    written when its float32 depth is nearer, or equal with a lower primitive id."""
    area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0])
    if area == 0:
        return
    i0, i1, i2 = 0, 1, 2
    if area < 0:
        i1, i2 = 2, 1
        area = -area
    x0, y0, x1, y1, x2, y2 = X[i0], Y[i0], X[i1], Y[i1], X[i2], Y[i2]
    tl0 = _is_top_left(x2 - x1, y2 - y1)
    tl1 = _is_top_left(x0 - x2, y0 - y2)
    tl2 = _is_top_left(x1 - x0, y1 - y0)
    xmin = min(x0, min(x1, x2))
    xmax = max(x0, max(x1, x2))
    ymin = min(y0, min(y1, y2))
    ymax = max(y0, max(y1, y2))
    c0 = max(0, -((-(xmin - _HALF)) // _ONE))
    c1 = min(width - 1, (xmax - _HALF) // _ONE)
    r0 = max(0, -((-(ymin - _HALF)) // _ONE))
    r1 = min(height - 1, (ymax - _HALF) // _ONE)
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
            d = dbuf[row, c]
            if reversed_z:
                if z < far_ndc or not (z32 > d or (z32 == d and pid < ids[row, c])):
                    continue
            else:
                if z > far_ndc or not (z32 < d or (z32 == d and pid < ids[row, c])):
                    continue
            q0 = l0 * w0
            q1 = l1 * w1
            q2 = l2 * w2
            s = 1.0 / (q0 + q1 + q2)
            dbuf[row, c] = z32
            ids[row, c] = pid
            vdepth[row, c] = np.float32((q0 * VD[i0] + q1 * VD[i1] + q2 * VD[i2]) * s)
            bary[row, c, 0] = (q0 * B[i0, 1] + q1 * B[i1, 1] + q2 * B[i2, 1]) * s
            bary[row, c, 1] = (q0 * B[i0, 2] + q1 * B[i1, 2] + q2 * B[i2, 2]) * s


# --------------------------------------------------------------------------- polygon octree kernel


@njit(cache=True, nogil=True)
def _traverse(verts, node_lo, node_hi, children, node_first, node_count, sub_count, tri_order, eye, eye_oct,
              ortho, view, proj, planes, near, cull, reversed_z, far_ndc, width, height, culling, occlusion,
              back_to_front, ids, dbuf, vdepth, bary, stats, visit):
    """Front-to-back traversal; stats = [visited, behind, outside, occluded, tris drawn, tris skipped,
    occlusion tests, pixels tested]; visit[:stats[0]] the visited nodes in order."""
    pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
    tX, tY, tZ, tIW, tVD, tB = _fan_scratch()
    fp = np.empty(5)
    order = np.empty(8, np.int64)
    sx = width * 0.5 * _ONE
    sy = height * 0.5 * _ONE
    stack = np.empty(8 * 64 + 8, np.int64)
    sp = 0
    stack[sp] = 0
    sp += 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if culling:
            kind = _box_footprint(node_lo[node], node_hi[node], view, proj, near, width, height, reversed_z, fp)
            if kind == 0:
                stats[1] += 1
                stats[5] += sub_count[node]
                continue
            if kind == 2:
                c0, c1, r0, r1 = int(fp[0]), int(fp[1]), int(fp[2]), int(fp[3])
                if c0 > c1 or r0 > r1:
                    stats[2] += 1
                    stats[5] += sub_count[node]
                    continue
                if occlusion:
                    stats[6] += 1
                    if reversed_z:
                        zt = np.float32(fp[4] + _NDC_EPS)
                        if np.float64(zt) < fp[4] + _NDC_EPS:
                            zt = np.nextafter(zt, np.float32(np.inf))
                    else:
                        zt = np.float32(fp[4] - _NDC_EPS)
                        if np.float64(zt) > fp[4] - _NDC_EPS:
                            zt = np.nextafter(zt, np.float32(-np.inf))
                    hidden = True
                    for r in range(r0, r1 + 1):
                        row = height - 1 - r
                        for c in range(c0, c1 + 1):
                            stats[7] += 1
                            d = dbuf[row, c]
                            if (reversed_z and not d > zt) or (not reversed_z and not d < zt):
                                hidden = False
                                break
                        if not hidden:
                            break
                    if hidden:
                        stats[3] += 1
                        stats[5] += sub_count[node]
                        continue
        visit[stats[0]] = node
        stats[0] += 1
        f = node_first[node]
        for q in range(f, f + node_count[node]):
            t = tri_order[q]
            stats[4] += 1
            n = _setup_triangle(verts[t], cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
            for k in range(1, n - 1):
                _fan_triangle(k, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB)
                _draw_lex(tX, tY, tZ, tIW, tVD, tB, t, width, height, reversed_z, far_ndc, ids, dbuf, vdepth, bary)
        if ortho:
            eo = eye_oct
        else:
            eo = 0
            for a in range(3):
                if eye[a] >= 0.5 * (node_lo[node, a] + node_hi[node, a]):
                    eo |= 1 << a
        if back_to_front:  # the reverse order (for comparison only): farthest octant first
            eo ^= 7
        _child_order(eo, order)
        for k in range(7, -1, -1):
            ch = children[node, order[k]]
            if ch >= 0:
                stack[sp] = ch
                sp += 1
    return stats


# --------------------------------------------------------------------------- polygon octree


@dataclass(frozen=True)
class OctreeStats:
    """What one traversal did: ``nodes`` in the tree, ``nodes_visited`` (entered), ``nodes_behind``
    (skipped: wholly behind the near plane), ``nodes_outside`` (skipped: no pixel centre of the image
    in their footprint), ``nodes_occluded`` (skipped: footprint already nearer everywhere),
    ``triangles`` in the tree, ``triangles_drawn``, ``triangles_skipped`` (in skipped subtrees),
    ``occlusion_tests`` and ``pixels_tested`` by them."""

    nodes: int
    nodes_visited: int
    nodes_behind: int
    nodes_outside: int
    nodes_occluded: int
    triangles: int
    triangles_drawn: int
    triangles_skipped: int
    occlusion_tests: int
    pixels_tested: int


class PolygonOctree:
    """An octree over a flat scene's triangles (see the module docstring).

    Arrays (N nodes): ``node_lo``, ``node_hi`` (N, 3) world boxes (cubes), ``node_level`` (N,),
    ``children`` (N, 8) node index or -1 (child c: bit 0 upper x half, bit 1 upper y, bit 2 upper
    z), ``node_first``, ``node_count`` (N,) the node's own triangles ``tri_order[first:first +
    count]``, ``sub_count`` (N,) triangles in its subtree; node 0 is the root. ``tri_node`` (T,): the
    node holding each triangle.
    """

    def __init__(self, tri_vertices, max_depth: int | None = None):
        tv = np.asarray(tri_vertices, dtype=np.float64)
        if tv.ndim != 3 or tv.shape[1:] != (3, 3):
            raise ValueError(f"tri_vertices must have shape (T, 3, 3), got {tv.shape}")
        if not np.isfinite(tv).all():
            raise ValueError("tri_vertices contain NaN or infinite coordinates")
        T = len(tv)
        if max_depth is None:
            max_depth = int(np.clip(math.ceil(math.log(max(T, 1) / 8.0, 8)) if T > 8 else 1, 1, 8))
        if isinstance(max_depth, bool) or not isinstance(max_depth, (int, np.integer)) or not 0 <= max_depth <= 16:
            raise ValueError(f"max_depth must be an integer in [0, 16], got {max_depth!r}")
        D = int(max_depth)
        self.max_depth = D
        self.n_triangles = T
        if T:
            lo = tv.reshape(-1, 3).min(0)
            hi = tv.reshape(-1, 3).max(0)
        else:
            lo, hi = np.zeros(3), np.ones(3)
        size = float(max(hi - lo)) or 1.0
        size *= 1.0 + 2e-9
        lo = lo - 1e-9 * size
        self.root_lo, self.root_size = lo, size
        res = 1 << D
        tmin = tv.min(axis=1)
        tmax = tv.max(axis=1)
        a = np.clip(np.floor((tmin - lo) / size * res), 0, res - 1).astype(np.int64)
        b = np.clip(np.floor((tmax - lo) / size * res), 0, res - 1).astype(np.int64)
        diff = np.bitwise_or.reduce(a ^ b, axis=1) if T else np.zeros(0, np.int64)
        shift = np.zeros(T, np.int64)
        for k in range(D + 1):
            shift[diff >= (1 << k)] = k + 1
        tlevel = D - shift
        tcell = a >> shift[:, None]
        # nodes level by level: cells of the triangles at that level or deeper, and their ancestors
        levels_codes, levels_cells = [], []
        for lev in range(D + 1):
            m = tlevel >= lev
            cells = a[m] >> (D - lev)
            if lev == 0:
                cells = np.zeros((1, 3), np.int64)
            code = (cells[:, 0] << (2 * lev)) | (cells[:, 1] << lev) | cells[:, 2]
            u, first = np.unique(code, return_index=True)
            levels_codes.append(u)
            levels_cells.append(cells[first])
        base = np.cumsum([0] + [len(c) for c in levels_codes])
        N = int(base[-1])
        node_level = np.concatenate([np.full(len(c), lev) for lev, c in enumerate(levels_codes)]).astype(np.int64)
        cells = np.concatenate(levels_cells).astype(np.int64)
        csize = size / (1 << node_level)
        self.node_lo = np.ascontiguousarray(lo + cells * csize[:, None])
        self.node_hi = np.ascontiguousarray(lo + (cells + 1) * csize[:, None])
        self.node_level = node_level
        children = np.full((N, 8), -1, np.int64)
        parent = np.full(N, -1, np.int64)
        for lev in range(1, D + 1):
            cl = levels_cells[lev]
            par = cl >> 1
            pcode = (par[:, 0] << (2 * (lev - 1))) | (par[:, 1] << (lev - 1)) | par[:, 2]
            pidx = base[lev - 1] + np.searchsorted(levels_codes[lev - 1], pcode)
            slot = (cl[:, 0] & 1) | ((cl[:, 1] & 1) << 1) | ((cl[:, 2] & 1) << 2)
            children[pidx, slot] = base[lev] + np.arange(len(cl))
            parent[base[lev]:base[lev + 1]] = pidx
        self.children = children
        self.parent = parent
        tri_node = np.zeros(T, np.int64)
        for lev in range(D + 1):
            m = tlevel == lev
            if m.any():
                c = tcell[m]
                code = (c[:, 0] << (2 * lev)) | (c[:, 1] << lev) | c[:, 2]
                tri_node[m] = base[lev] + np.searchsorted(levels_codes[lev], code)
        self.tri_node = tri_node
        self.tri_order = np.argsort(tri_node, kind="stable").astype(np.int64)
        counts = np.bincount(tri_node, minlength=N).astype(np.int64)
        self.node_count = counts
        self.node_first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        sub = counts.copy()
        for lev in range(D, 0, -1):  # children -> parents, deepest first
            idx = np.arange(base[lev], base[lev + 1])
            np.add.at(sub, parent[idx], sub[idx])
        self.sub_count = sub
        self.n_nodes = N
        # boxes widened for the culling tests (triangles are then strictly inside)
        pad = _BOX_EPS * size
        self._cull_lo = np.ascontiguousarray(self.node_lo - pad)
        self._cull_hi = np.ascontiguousarray(self.node_hi + pad)

    @classmethod
    def from_flat(cls, flat, **kw) -> "PolygonOctree":
        return cls(flat.tri_vertices, **kw)

    def run(self, flat, width, height, cam, *, backface=False, reversed_z=False, culling=True, occlusion=True,
            back_to_front=False):
        """Traverse and rasterise: (RasterBuffers, OctreeStats, visited node indices in order).
        ``culling``: skip nodes behind the near plane or off-screen; ``occlusion``: skip hidden nodes;
        ``back_to_front``: children in the reverse order (the same picture, to measure what the
        front-to-back order gains)."""
        depth_range = "reversed" if reversed_z else "zero-one"
        view = view_matrix(cam)
        proj = projection_matrix(cam, width, height, depth_range)
        ortho = cam.projection != "perspective"
        ids = np.full((height, width), -1, np.int32)
        dbuf = np.full((height, width), -np.inf if reversed_z else np.inf, np.float32)
        vdepth = np.full((height, width), np.inf, np.float32)
        bary = np.zeros((height, width, 2), np.float64)
        far_ndc = 0.0 if reversed_z else 1.0
        stats = np.zeros(8, np.int64)
        visit = np.zeros(max(self.n_nodes, 1), np.int64)
        if self.n_triangles:
            tv = camera_space(flat.tri_vertices, view)
            fwd = np.asarray(cam.forward, np.float64)
            eye_oct = int((-fwd[0] >= 0) | ((-fwd[1] >= 0) << 1) | ((-fwd[2] >= 0) << 2))
            _traverse(tv, self._cull_lo, self._cull_hi, self.children, self.node_first, self.node_count,
                      self.sub_count, self.tri_order, np.asarray(cam.eye, np.float64), eye_oct, ortho,
                      np.ascontiguousarray(view), proj, clip_planes(cam, width, height), float(cam.near),
                      bool(backface), bool(reversed_z), far_ndc, width, height, bool(culling), bool(occlusion),
                      bool(back_to_front), ids, dbuf, vdepth, bary, stats, visit)
        if flat.n_spheres:
            sc = camera_space(flat.sphere_centers, view)
            sx, sy = frustum_half_extents(cam, width, height)
            a, b = _depth_coefficients(cam.near, cam.far, depth_range, not ortho)
            sid = np.arange(flat.n_triangles, flat.n_primitives, dtype=np.int32)
            _raster_spheres(sc, np.ascontiguousarray(flat.sphere_radii), sid, sx, sy, ortho, width, height,
                            cam.near, cam.far, a, b, bool(reversed_z), ids, dbuf, vdepth, bary)
        st = OctreeStats(nodes=self.n_nodes, nodes_visited=int(stats[0]), nodes_behind=int(stats[1]),
                         nodes_outside=int(stats[2]), nodes_occluded=int(stats[3]), triangles=self.n_triangles,
                         triangles_drawn=int(stats[4]), triangles_skipped=int(stats[5]),
                         occlusion_tests=int(stats[6]), pixels_tested=int(stats[7]))
        rb = RasterBuffers(primitive_id=ids, depth=vdepth, depth_buffer=dbuf, barycentrics=bary,
                           reversed_z=bool(reversed_z))
        return rb, st, visit[:stats[0]].copy()


_TREES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def octree_for(flat) -> PolygonOctree:
    """The octree of ``flat``, built on first use and kept while ``flat`` lives."""
    t = _TREES.get(flat)
    if t is None:
        t = _TREES[flat] = PolygonOctree.from_flat(flat)
    return t


def _check_image(width, height):
    out = []
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if v < 1 or v > 1 << 16:
            raise ValueError(f"{name} must be an integer in [1, 65536], got {v}")
        out.append(int(v))
    if out[0] * out[1] > 1 << 26:
        raise ValueError(f"image of {out[0]} x {out[1]} pixels exceeds the limit of {1 << 26} pixels")
    return out


def _check_camera(cam):
    if not isinstance(cam, Camera):
        raise TypeError(f"camera must be a render3d Camera, got {type(cam).__name__}")
    return cam


def visibility_with_stats(flat, width: int, height: int, *, backface: bool = False, reversed_z: bool = False,
                          camera=None, tree: PolygonOctree | None = None, occlusion: bool = True):
    """:func:`visibility` and the traversal's :class:`OctreeStats`."""
    if isinstance(flat, Scene):
        flat = flatten(flat)
    if not isinstance(flat, FlatScene):
        raise TypeError(f"expected a render3d FlatScene (or Scene), got {type(flat).__name__}")
    width, height = _check_image(width, height)
    cam = _check_camera(flat.scene.camera if camera is None else camera)
    if tree is None:
        tree = octree_for(flat)
    elif tree.n_triangles != flat.n_triangles:
        raise ValueError(f"tree holds {tree.n_triangles} triangles, the scene {flat.n_triangles}")
    rb, st, _ = tree.run(flat, width, height, cam, backface=backface, reversed_z=reversed_z, occlusion=occlusion)
    return rb, st


def visibility(flat, width: int, height: int, *, backface: bool = False, reversed_z: bool = False,
               camera=None) -> RasterBuffers:
    """Primitive id, view depth, NDC depth and barycentrics per pixel centre by front-to-back octree
    traversal with the depth test and hidden-node skipping (see the module docstring); the same as
    :func:`render3d.visibility.zbuffer.visibility`."""
    return visibility_with_stats(flat, width, height, backface=backface, reversed_z=reversed_z, camera=camera)[0]


# --------------------------------------------------------------------------- voxels


@dataclass(frozen=True)
class VoxelMesh:
    """The exposed faces of a voxel grid as triangles: ``vertices`` (4F, 3), ``faces`` (2F, 3)
    (face k's triangles are rows 2k, 2k + 1, wound outwards), ``voxel`` (2F,) the linear voxel index
    of each triangle, ``direction`` (2F,) its face direction (0..5: -x, +x, -y, +y, -z, +z),
    ``material`` (2F,) its voxel's material."""

    vertices: np.ndarray
    faces: np.ndarray
    voxel: np.ndarray
    direction: np.ndarray
    material: np.ndarray


@dataclass(frozen=True)
class VoxelRender:
    """A voxel render: ``voxel`` (H, W) int64 linear voxel index (C order: ``ix * ny * nz + iy * nz
    + iz``), -1 where nothing is seen; ``direction`` (H, W) int8 face direction (0..5), -1 where
    empty; ``depth`` (H, W) float32 view depth (+inf where empty); ``depth_buffer`` (H, W) float32
    NDC depth of the written face (0 near, 1 far; diagnostics only: the method never reads it);
    ``stats``: dict of ``nodes_visited``, ``nodes_empty`` (skipped: no occupied voxel),
    ``nodes_behind``, ``nodes_outside``, ``nodes_covered`` (skipped: every pixel already written),
    ``voxels_drawn``, ``faces_drawn``, ``pixels_written``."""

    voxel: np.ndarray
    direction: np.ndarray
    depth: np.ndarray
    depth_buffer: np.ndarray
    stats: dict


class VoxelGrid:
    """A voxel scene: ``data`` a 3-D array over the axis-aligned box [``lo``, ``hi``] (world units),
    axis 0 along x, 1 along y, 2 along z. Boolean data: True is occupied. Integer data: a material
    index per voxel, negative for empty. Voxel (i, j, k) spans ``corner(i, j, k)`` to
    ``corner(i + 1, j + 1, k + 1)`` with the corner coordinates ``lo + (hi - lo) * (index / n)``
    computed once (so neighbours share exact coordinates). At most :data:`MAX_VOXELS_PER_AXIS` per
    axis."""

    def __init__(self, data, lo=(-1.0, -1.0, -1.0), hi=(1.0, 1.0, 1.0)):
        d = np.asarray(data)
        if d.ndim != 3:
            raise SceneError("voxels.data", f"expected a 3-D array, got shape {d.shape}")
        if min(d.shape) < 1 or max(d.shape) > MAX_VOXELS_PER_AXIS:
            raise SceneError("voxels.data", f"each side must be in [1, {MAX_VOXELS_PER_AXIS}], got shape {d.shape}")
        if d.dtype == np.bool_:
            occ, mat = d.copy(), np.zeros(d.shape, np.int32)
        elif np.issubdtype(d.dtype, np.integer):
            occ, mat = d >= 0, np.where(d >= 0, d, -1).astype(np.int32)
        else:
            raise SceneError("voxels.data", f"expected bool or integer (material index) data, got {d.dtype}")
        lo_ = np.asarray(lo, np.float64)
        hi_ = np.asarray(hi, np.float64)
        if lo_.shape != (3,) or hi_.shape != (3,):
            raise SceneError("voxels.lo/hi", f"expected 3 coordinates each, got {lo_.shape} and {hi_.shape}")
        if not (np.isfinite(lo_).all() and np.isfinite(hi_).all()):
            raise SceneError("voxels.lo/hi", "NaN or infinite box coordinates")
        if not (hi_ > lo_).all():
            raise SceneError("voxels.hi", f"must exceed lo on every axis, got lo {lo_.tolist()}, hi {hi_.tolist()}")
        self.occupied = occ
        self.material = mat
        self.shape = d.shape
        self.lo, self.hi = lo_, hi_
        self.coords = tuple(lo_[a] + (hi_[a] - lo_[a]) * (np.arange(d.shape[a] + 1) / d.shape[a]) for a in range(3))
        self.exposed = self._exposed()

    def _exposed(self):
        """(nx, ny, nz) uint8 bitmask of exposed faces (bit f: direction f)."""
        occ = self.occupied
        pad = np.pad(occ, 1, constant_values=False)
        out = np.zeros(occ.shape, np.uint8)
        c = pad[1:-1, 1:-1, 1:-1]
        nb = [pad[:-2, 1:-1, 1:-1], pad[2:, 1:-1, 1:-1], pad[1:-1, :-2, 1:-1], pad[1:-1, 2:, 1:-1],
              pad[1:-1, 1:-1, :-2], pad[1:-1, 1:-1, 2:]]
        for f in range(6):
            out |= ((c & ~nb[f]).astype(np.uint8) << f)
        return out

    @property
    def n_occupied(self) -> int:
        return int(self.occupied.sum())

    def to_mesh(self) -> VoxelMesh:
        """The exposed faces (see :class:`VoxelMesh`), voxels in linear order, directions in order."""
        ex = self.exposed.reshape(-1)
        vox = np.flatnonzero(ex)
        ijk = np.stack(np.unravel_index(vox, self.shape), axis=1)
        rows = []
        for v, (i, j, k) in zip(vox, ijk):
            for f in range(6):
                if ex[v] >> f & 1:
                    rows.append((v, i, j, k, f))
        if not rows:
            z = np.zeros((0, 3))
            return VoxelMesh(z, np.zeros((0, 3), np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64),
                             np.zeros(0, np.int32))
        r = np.array(rows, np.int64)
        F = len(r)
        corner = r[:, None, 1:4] + FACE_CORNERS[r[:, 4]]  # (F, 4, 3) lattice indices
        verts = np.stack([self.coords[a][corner[..., a]] for a in range(3)], axis=-1).reshape(-1, 3)
        faces = (np.arange(F)[:, None, None] * 4 + _FACE_TRIS[None]).reshape(-1, 3)
        return VoxelMesh(vertices=verts, faces=faces, voxel=np.repeat(r[:, 0], 2), direction=np.repeat(r[:, 4], 2),
                         material=np.repeat(self.material.reshape(-1)[r[:, 0]], 2))

    def pyramid(self):
        """Occupancy octree levels: list of bool arrays, level l of side 2**l (level L = the padded grid)."""
        L = max(0, int(math.ceil(math.log2(max(self.shape)))))
        side = 1 << L
        top = np.zeros((side, side, side), bool)
        top[:self.shape[0], :self.shape[1], :self.shape[2]] = self.occupied
        levels = [top]
        for _ in range(L):
            p = levels[-1]
            s = p.shape[0] // 2
            levels.append(p.reshape(s, 2, s, 2, s, 2).any(axis=(1, 3, 5)))
        return levels[::-1]


@njit(cache=True, nogil=True)
def _voxel_traverse(pyr, pyr_off, L, nx, ny, nz, xs, ys, zs, exposed, faces, view, proj, planes, near,
                    eye, eye_oct, ortho, cull_back, reversed_z, far_ndc, width, height, vox, dirn, vdepth, dbuf, stats):
    """stats = [visited, empty, behind, outside, covered, voxels drawn, faces drawn, pixels written]."""
    pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
    tX, tY, tZ, tIW, tVD, tB = _fan_scratch()
    v = np.empty((3, 3))
    fp = np.empty(5)
    lo = np.empty(3)
    hi = np.empty(3)
    order = np.empty(8, np.int64)
    sx = width * 0.5 * _ONE
    sy = height * 0.5 * _ONE
    total = width * height
    written = 0
    stack = np.empty((8 * (L + 2) + 8, 4), np.int64)
    sp = 0
    stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3] = 0, 0, 0, 0
    sp = 1
    dims = (nx, ny, nz)
    while sp > 0 and written < total:
        sp -= 1
        lev, ix, iy, iz = stack[sp, 0], stack[sp, 1], stack[sp, 2], stack[sp, 3]
        side = 1 << lev
        if not pyr[pyr_off[lev] + (ix * side + iy) * side + iz]:
            stats[1] += 1
            continue
        span = 1 << (L - lev)
        cell = (ix, iy, iz)
        for a in range(3):
            i0 = min(cell[a] * span, dims[a])
            i1 = min((cell[a] + 1) * span, dims[a])
            if a == 0:
                lo[a], hi[a] = xs[i0], xs[i1]
            elif a == 1:
                lo[a], hi[a] = ys[i0], ys[i1]
            else:
                lo[a], hi[a] = zs[i0], zs[i1]
        kind = _box_footprint(lo, hi, view, proj, near, width, height, reversed_z, fp)
        if kind == 0:
            stats[2] += 1
            continue
        if kind == 2:
            c0, c1, r0, r1 = int(fp[0]), int(fp[1]), int(fp[2]), int(fp[3])
            if c0 > c1 or r0 > r1:
                stats[3] += 1
                continue
            free = False
            for r in range(r0, r1 + 1):
                row = height - 1 - r
                for c in range(c0, c1 + 1):
                    if vox[row, c] < 0:
                        free = True
                        break
                if free:
                    break
            if not free:
                stats[4] += 1
                continue
        stats[0] += 1
        if lev == L:  # a voxel: its exposed faces, facing the eye first, then (unless culled) the others
            ex = exposed[ix, iy, iz]
            lin = (ix * ny + iy) * nz + iz
            stats[5] += 1
            for pas in range(2):
                if pas == 1 and cull_back:
                    break
                for f in range(6):
                    if not (ex >> f) & 1:
                        continue
                    for tr in range(2):
                        for q in range(3):
                            cn = faces[f, tr, q]
                            px = xs[ix + cn[0]]
                            py = ys[iy + cn[1]]
                            pz = zs[iz + cn[2]]
                            v[q, 0] = px
                            v[q, 1] = py
                            v[q, 2] = pz
                        for q in range(3):
                            px, py, pz = v[q, 0], v[q, 1], v[q, 2]
                            v[q, 0] = view[0, 0] * px + view[0, 1] * py + view[0, 2] * pz + view[0, 3]
                            v[q, 1] = view[1, 0] * px + view[1, 1] * py + view[1, 2] * pz + view[1, 3]
                            v[q, 2] = view[2, 0] * px + view[2, 1] * py + view[2, 2] * pz + view[2, 3]
                        # the rasteriser's facing test (raster._setup_triangle)
                        ax, ay, az = v[1, 0] - v[0, 0], v[1, 1] - v[0, 1], v[1, 2] - v[0, 2]
                        bx, by, bz = v[2, 0] - v[0, 0], v[2, 1] - v[0, 1], v[2, 2] - v[0, 2]
                        nxx, nyy, nzz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
                        vn = nzz if ortho else -(v[0, 0] * nxx + v[0, 1] * nyy + v[0, 2] * nzz)
                        front = vn > 0.0
                        if front != (pas == 0):
                            continue
                        stats[6] += 1
                        n = _setup_triangle(v, False, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z,
                                            IW, VD)
                        for k in range(1, n - 1):
                            _fan_triangle(k, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB)
                            written += _draw_first(tX, tY, tZ, tIW, tVD, lin, f, width, height, reversed_z,
                                                   far_ndc, vox, dirn, vdepth, dbuf)
            continue
        if ortho:
            eo = eye_oct
        else:
            eo = 0
            for a in range(3):
                mid = min(cell[a] * span + span // 2, dims[a])
                cm = xs[mid] if a == 0 else (ys[mid] if a == 1 else zs[mid])
                if eye[a] >= cm:
                    eo |= 1 << a
        _child_order(eo, order)
        for k in range(7, -1, -1):
            c = order[k]
            stack[sp, 0] = lev + 1
            stack[sp, 1] = 2 * ix + (c & 1)
            stack[sp, 2] = 2 * iy + ((c >> 1) & 1)
            stack[sp, 3] = 2 * iz + ((c >> 2) & 1)
            sp += 1
    stats[7] = written
    return stats


@njit(cache=True, nogil=True)
def _draw_first(X, Y, Z, IW, VD, lin, f, width, height, reversed_z, far_ndc, vox, dirn, vdepth, dbuf):
    """raster._draw's coverage, writing only pixels not yet written; returns how many it wrote."""
    area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0])
    if area == 0:
        return 0
    i0, i1, i2 = 0, 1, 2
    if area < 0:
        i1, i2 = 2, 1
        area = -area
    x0, y0, x1, y1, x2, y2 = X[i0], Y[i0], X[i1], Y[i1], X[i2], Y[i2]
    tl0 = _is_top_left(x2 - x1, y2 - y1)
    tl1 = _is_top_left(x0 - x2, y0 - y2)
    tl2 = _is_top_left(x1 - x0, y1 - y0)
    xmin = min(x0, min(x1, x2))
    xmax = max(x0, max(x1, x2))
    ymin = min(y0, min(y1, y2))
    ymax = max(y0, max(y1, y2))
    c0 = max(0, -((-(xmin - _HALF)) // _ONE))
    c1 = min(width - 1, (xmax - _HALF) // _ONE)
    r0 = max(0, -((-(ymin - _HALF)) // _ONE))
    r1 = min(height - 1, (ymax - _HALF) // _ONE)
    if c0 > c1 or r0 > r1:
        return 0
    inv_area = 1.0 / area
    z0, z1, z2 = Z[i0], Z[i1], Z[i2]
    w0, w1, w2 = IW[i0], IW[i1], IW[i2]
    wrote = 0
    for r in range(r0, r1 + 1):
        py = r * _ONE + _HALF
        row = height - 1 - r
        for c in range(c0, c1 + 1):
            if vox[row, c] >= 0:
                continue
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
            if reversed_z:
                if z < far_ndc:
                    continue
            elif z > far_ndc:
                continue
            q0 = l0 * w0
            q1 = l1 * w1
            q2 = l2 * w2
            s = 1.0 / (q0 + q1 + q2)
            vox[row, c] = lin
            dirn[row, c] = f
            vdepth[row, c] = np.float32((q0 * VD[i0] + q1 * VD[i1] + q2 * VD[i2]) * s)
            dbuf[row, c] = np.float32(z)
            wrote += 1
    return wrote


def render_voxels(grid: VoxelGrid, camera, width: int, height: int, *, backface: bool = False,
                  reversed_z: bool = False) -> VoxelRender:
    """Render a :class:`VoxelGrid` through ``camera`` by front-to-back octree traversal, each pixel
    written once by the first exposed voxel face covering its centre (see the module docstring).
    ``backface``: draw only faces facing the eye (as the z-buffer's culling); ``reversed_z`` only
    changes the diagnostic ``depth_buffer``."""
    if not isinstance(grid, VoxelGrid):
        raise TypeError(f"expected a VoxelGrid, got {type(grid).__name__}")
    cam = _check_camera(camera)
    width, height = _check_image(width, height)
    depth_range = "reversed" if reversed_z else "zero-one"
    view = np.ascontiguousarray(view_matrix(cam))
    proj = projection_matrix(cam, width, height, depth_range)
    ortho = cam.projection != "perspective"
    levels = grid.pyramid()
    L = len(levels) - 1
    pyr = np.concatenate([lv.reshape(-1) for lv in levels]).astype(np.bool_)
    pyr_off = np.concatenate([[0], np.cumsum([lv.size for lv in levels])[:-1]]).astype(np.int64)
    vox = np.full((height, width), -1, np.int64)
    dirn = np.full((height, width), -1, np.int8)
    vdepth = np.full((height, width), np.inf, np.float32)
    dbuf = np.full((height, width), -np.inf if reversed_z else np.inf, np.float32)
    stats = np.zeros(8, np.int64)
    fwd = np.asarray(cam.forward, np.float64)
    eye_oct = int((-fwd[0] >= 0) | ((-fwd[1] >= 0) << 1) | ((-fwd[2] >= 0) << 2))
    faces = np.ascontiguousarray(FACE_CORNERS[:, _FACE_TRIS])  # (6, 2, 3, 3)
    _voxel_traverse(pyr, pyr_off, L, grid.shape[0], grid.shape[1], grid.shape[2], *grid.coords, grid.exposed, faces,
                    view, proj, clip_planes(cam, width, height), float(cam.near), np.asarray(cam.eye, np.float64),
                    eye_oct, ortho, bool(backface), bool(reversed_z), 0.0 if reversed_z else 1.0, width, height,
                    vox, dirn, vdepth, dbuf, stats)
    names = ["nodes_visited", "nodes_empty", "nodes_behind", "nodes_outside", "nodes_covered", "voxels_drawn",
             "faces_drawn", "pixels_written"]
    return VoxelRender(voxel=vox, direction=dirn, depth=vdepth, depth_buffer=dbuf,
                       stats={k: int(s) for k, s in zip(names, stats)})
