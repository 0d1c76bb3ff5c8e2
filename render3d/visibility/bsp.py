"""Binary space partitioning (Fuchs, Kedem and Naylor): a tree over the scene's triangles, built once
in world space, traversed back to front for any eye and rasterised in that order with overwrite
(painter-style: no depth test decides between triangles).

Tree
----
Every node holds a splitting plane (the plane of one of its triangles) and the pieces coplanar with
it; the others go to the front (``n . p + d > 0``) or back subtree, and a triangle that crosses the
plane is split into a front and a back piece. **Plane choice**: among up to ``SAMPLE`` candidates
(the node's pieces at evenly spaced positions of its list) the one whose plane splits the fewest
of the node's pieces, ties broken by the better front/back balance, then by list position (so the
tree is deterministic). **Coplanar epsilon**: a corner counts as on the plane when its distance is
at most ``EPS_REL`` (1e-9) times the diagonal of the scene's triangle bounding box; a piece with
every corner on the plane is coplanar, one with no corner behind (in front) is wholly in front
(behind), anything else is split.

Pieces keep the primitive id and the barycentric frame of their original triangle. A piece is not
rasterised as a new triangle (its split corners would be snapped to new positions and change which
samples are covered); it is the *original* triangle, rasterised exactly as :mod:`render3d.raster`
does (same clipping, 1/256 px snapping, integer edge functions, top-left rule, perspective-correct
barycentrics), restricted to the samples on its side of each plane that split it on the way down:
a plane's signed distance is linear in the original barycentrics, ``s . b`` with ``s`` the signed
distances of the original corners, so each split adds the constraint ``s . b >= 0`` (front piece) or
``s . b < 0`` (back piece), evaluated on the sample's perspective-correct barycentrics. The two pieces
of a split evaluate the same number, so every sample the z-buffer covers belongs to exactly one piece:
the covered samples are exactly the z-buffer's, only the visibility decision differs.

Traversal: at each node, the subtree on the far side of the plane from the eye is drawn first, then
the coplanar pieces, then the near subtree (eye on the plane: back subtree first). For an
orthographic camera the eye is at infinity against the viewing direction, so "the eye's side" is the
sign of ``-n . forward``. Coplanar pieces are drawn in decreasing primitive id, so where coplanar
triangles overlap the lower id is drawn last and wins, as the z-buffer's "exact tie keeps the lower
id". Fragments beyond the far plane are rejected, as in the z-buffer; the depth buffer written is the
last-drawn (visible) fragment's float32 NDC depth. Spheres are not polygons: they are merged after
the triangles through the z-buffer's own sphere pass (per-pixel ray cast + depth test).

Where it can differ from the z-buffer: the z-buffer compares float32 NDC depths (an exact float32 tie
keeps the lower id), the BSP orders by exact geometry; so two surfaces whose depths round to the same
float32 at a sample, or differ by less than the coplanar epsilon, may resolve differently. Samples
on (or within the snapping error of) a crossing line of two triangles are decided by the float64
sign of ``s . b`` against the exact plane, the z-buffer compares depths interpolated from the
snapped corners: there the two may pick different triangles whose NDC depths agree to within the
snapping error (at most 1e-6 in the tests: 1 pixel of 4096 on one random 80-triangle scene).
"""

from __future__ import annotations

import weakref

import numpy as np

from colorproc.jit import njit

from ..camera import _depth_coefficients, frustum_half_extents, projection_matrix, view_matrix
from ..raster import (
    _fan_scratch,
    _setup_scratch,
    camera_space,
    RasterBuffers,
    _ONE,
    _draw,
    _fan_triangle,
    _raster_spheres,
    _setup_triangle,
    clip_planes,
)

__all__ = ["BSPTree", "visibility", "raster_pieces", "SAMPLE", "EPS_REL"]

#: Candidate splitting planes examined per node.
SAMPLE = 8
#: Coplanar tolerance, relative to the scene's bounding-box diagonal.
EPS_REL = 1e-9


# --------------------------------------------------------------------------- raster kernel


@njit(cache=True, nogil=True)
def _raster_pieces(verts, order, piece_tri, cons_start, cons, proj, planes, width, height, ortho, cull,
                   reversed_z, far_ndc, ids, dbuf, vdepth, bary):
    """Rasterise pieces (original triangle verts[piece_tri[p]] in camera space, restricted by
    cons[cons_start[p]:cons_start[p + 1]]) in the given order, each overwriting the last; clipping,
    culling and snapping exactly as raster._raster_triangles."""
    pos, bar, tpos, tbar, X, Y, Z, IW, VD = _setup_scratch()
    tX, tY, tZ, tIW, tVD, tB = _fan_scratch()
    sx = width * 0.5 * _ONE
    sy = height * 0.5 * _ONE
    for oi in range(order.shape[0]):
        p_ = order[oi]
        t = piece_tri[p_]
        n = _setup_triangle(verts[t], cull, ortho, planes, proj, sx, sy, pos, bar, tpos, tbar, X, Y, Z, IW, VD)
        for k in range(1, n - 1):
            _fan_triangle(k, X, Y, Z, IW, VD, bar, tX, tY, tZ, tIW, tVD, tB)
            _draw(tX, tY, tZ, tIW, tVD, tB, t, cons, cons_start[p_], cons_start[p_ + 1], False, width, height,
                  reversed_z, far_ndc, ids, dbuf, vdepth, bary)


def raster_pieces(flat, width, height, order, piece_tri, cons_start, cons, *, backface=False,
                  reversed_z=False, camera=None) -> RasterBuffers:
    """Rasterise pieces of ``flat``'s triangles back to front with overwrite (``order``: piece
    indices, first drawn first; piece p is triangle ``piece_tri[p]`` restricted by the rows
    ``cons[cons_start[p]:cons_start[p + 1]]``, each ``(s0, s1, s2, sign)``: keep samples with
    ``s . b >= 0`` for sign +1, ``< 0`` for sign -1), then merge the spheres as the z-buffer does."""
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
    if flat.n_triangles and len(order):
        tv = camera_space(flat.tri_vertices, view)
        _raster_pieces(tv, np.ascontiguousarray(order, dtype=np.int64),
                       np.ascontiguousarray(piece_tri, dtype=np.int64),
                       np.ascontiguousarray(cons_start, dtype=np.int64),
                       np.ascontiguousarray(np.asarray(cons, dtype=np.float64).reshape(-1, 4)),
                       proj, clip_planes(cam, width, height), width, height, ortho, bool(backface),
                       bool(reversed_z), far_ndc, ids, dbuf, vdepth, bary)
    if flat.n_spheres:
        sc = camera_space(flat.sphere_centers, view)
        sx, sy = frustum_half_extents(cam, width, height)
        a, b = _depth_coefficients(cam.near, cam.far, depth_range, not ortho)
        sid = np.arange(flat.n_triangles, flat.n_primitives, dtype=np.int32)
        _raster_spheres(sc, np.ascontiguousarray(flat.sphere_radii), sid, sx, sy, ortho, width, height,
                        cam.near, cam.far, a, b, bool(reversed_z), ids, dbuf, vdepth, bary)
    return RasterBuffers(primitive_id=ids, depth=vdepth, depth_buffer=dbuf, barycentrics=bary,
                         reversed_z=bool(reversed_z))


# --------------------------------------------------------------------------- polygon splitting


def split_polygon(poly, dist, eps):
    """Split a convex polygon (k, 3) by signed corner distances ``dist`` (corners within ``eps``
    count as on the plane and go to both sides): (front, back) polygons, either may have < 3 corners."""
    front, back = [], []
    k = len(poly)
    for i in range(k):
        j = (i + 1) % k
        a, b = poly[i], poly[j]
        da, db = dist[i], dist[j]
        if da >= -eps:
            front.append(a)
        if da <= eps:
            back.append(a)
        if (da > eps and db < -eps) or (da < -eps and db > eps):
            t = da / (da - db)
            m = a + t * (b - a)
            front.append(m)
            back.append(m)
    return np.array(front).reshape(-1, 3), np.array(back).reshape(-1, 3)


class _Piece:
    __slots__ = ("tri", "poly", "cons")

    def __init__(self, tri, poly, cons):
        self.tri = tri        # original triangle (primitive id)
        self.poly = poly      # (k, 3) world-space convex polygon
        self.cons = cons      # tuple of (s0, s1, s2, sign)


def piece_arrays(pieces):
    """(piece_tri, cons_start, cons) arrays of a list of pieces for :func:`raster_pieces`."""
    piece_tri = np.array([p.tri for p in pieces], dtype=np.int64)
    counts = np.array([len(p.cons) for p in pieces], dtype=np.int64)
    cons_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    rows = [c for p in pieces for c in p.cons]
    cons = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return piece_tri, cons_start, cons


# --------------------------------------------------------------------------- tree


class BSPTree:
    """A BSP tree over a flat scene's triangles (see the module docstring).

    Attributes: ``n_triangles`` (input), ``n_pieces`` (stored pieces, >= the non-degenerate input
    triangles), ``n_splits`` (pieces split in two while building), ``n_nodes``, ``depth`` (levels),
    ``eps`` (the absolute coplanar tolerance).
    """

    def __init__(self, tri_vertices, eps_rel: float = EPS_REL, sample: int = SAMPLE):
        tv = np.asarray(tri_vertices, dtype=np.float64).reshape(-1, 3, 3)
        self.n_triangles = len(tv)
        lo, hi = (tv.reshape(-1, 3).min(0), tv.reshape(-1, 3).max(0)) if len(tv) else (np.zeros(3), np.zeros(3))
        self.eps = float(eps_rel * max(np.linalg.norm(hi - lo), 1e-300))
        self.n_splits = 0
        pieces: list[_Piece] = []
        # node arrays: plane (4,), first/count of coplanar pieces in self._node_pieces, front, back
        planes, node_pieces, fronts, backs = [], [], [], []
        work = [_Piece(t, tv[t].copy(), ()) for t in range(len(tv))
                if np.linalg.norm(np.cross(tv[t, 1] - tv[t, 0], tv[t, 2] - tv[t, 0])) > 0]
        tv_ = tv
        depth = 0
        # explicit stack: (node index to fill, list of pieces, level)
        root = -1
        stack = []
        if work:
            root = 0
            planes.append(None); node_pieces.append(None); fronts.append(-1); backs.append(-1)
            stack.append((0, work, 1))
        while stack:
            node, plist, level = stack.pop()
            depth = max(depth, level)
            nrm, d = self._choose(plist, sample)
            planes[node] = np.array([nrm[0], nrm[1], nrm[2], d])
            on, fr, bk = [], [], []
            for pc in plist:
                dist = pc.poly @ nrm + d
                has_f = bool(np.any(dist > self.eps))
                has_b = bool(np.any(dist < -self.eps))
                if not has_f and not has_b:
                    on.append(pc)
                elif not has_b:
                    fr.append(pc)
                elif not has_f:
                    bk.append(pc)
                else:
                    self.n_splits += 1
                    s = tv_[pc.tri] @ nrm + d
                    f_poly, b_poly = split_polygon(pc.poly, dist, self.eps)
                    fr.append(_Piece(pc.tri, f_poly, pc.cons + ((s[0], s[1], s[2], 1.0),)))
                    bk.append(_Piece(pc.tri, b_poly, pc.cons + ((s[0], s[1], s[2], -1.0),)))
            on.sort(key=lambda p: -p.tri)  # decreasing id: the lower id is drawn last and wins ties
            first = len(pieces)
            pieces.extend(on)
            node_pieces[node] = (first, len(on))
            for side, lst, arr in ((0, fr, fronts), (1, bk, backs)):
                if lst:
                    child = len(planes)
                    planes.append(None); node_pieces.append(None); fronts.append(-1); backs.append(-1)
                    arr[node] = child
                    stack.append((child, lst, level + 1))
        self.root = root
        self.planes = np.array(planes, dtype=np.float64).reshape(-1, 4)
        self.node_first = np.array([p[0] for p in node_pieces], dtype=np.int64)
        self.node_count = np.array([p[1] for p in node_pieces], dtype=np.int64)
        self.front = np.array(fronts, dtype=np.int64)
        self.back = np.array(backs, dtype=np.int64)
        self.pieces = pieces
        self.piece_tri, self.cons_start, self.cons = piece_arrays(pieces)
        self.n_pieces = len(pieces)
        self.n_nodes = len(planes)
        self.depth = depth

    @classmethod
    def from_flat(cls, flat, **kw) -> "BSPTree":
        return cls(flat.tri_vertices, **kw)

    def _choose(self, plist, sample):
        """Plane of the sampled candidate with the fewest splits (then best balance, then position)."""
        m = len(plist)
        if m == 1:
            cand = [0]
        else:
            k = min(sample, m)
            cand = sorted({int(round(i * (m - 1) / max(k - 1, 1))) for i in range(k)})
        best, best_key = None, None
        polys = [p.poly for p in plist]
        allv = np.concatenate(polys)
        owner = np.repeat(np.arange(m), [len(p) for p in polys])
        for ci in cand:
            nrm, d = self._plane(plist[ci])
            dist = allv @ nrm + d
            f = np.zeros(m, bool); b = np.zeros(m, bool)
            np.logical_or.at(f, owner, dist > self.eps)
            np.logical_or.at(b, owner, dist < -self.eps)
            splits = int(np.sum(f & b))
            key = (splits, abs(int(np.sum(f & ~b)) - int(np.sum(b & ~f))), ci)
            if best_key is None or key < best_key:
                best, best_key = (nrm, d), key
        return best

    def _plane(self, pc):
        """Unit plane of a piece's original triangle (the piece lies in it)."""
        poly = pc.poly
        n = np.zeros(3)
        for i in range(len(poly)):  # Newell's normal: robust for any planar polygon
            a, b = poly[i], poly[(i + 1) % len(poly)]
            n += np.array([(a[1] - b[1]) * (a[2] + b[2]), (a[2] - b[2]) * (a[0] + b[0]), (a[0] - b[0]) * (a[1] + b[1])])
        n /= np.linalg.norm(n)
        return n, -float(n @ poly.mean(0))

    def order(self, camera) -> np.ndarray:
        """Piece indices back to front for ``camera``'s eye (first drawn first)."""
        out = []
        if self.root < 0:
            return np.zeros(0, np.int64)
        ortho = camera.projection != "perspective"
        if ortho:
            fwd = np.asarray(camera.forward, dtype=np.float64)
        else:
            eye = np.linalg.inv(view_matrix(camera))[:3, 3]
        # explicit stack of (node, expanded?)
        stack = [(self.root, False)]
        while stack:
            node, expanded = stack.pop()
            if node < 0:
                continue
            if expanded:
                f = self.node_first[node]
                out.extend(range(f, f + self.node_count[node]))
                continue
            pl = self.planes[node]
            side = (-(pl[:3] @ fwd)) if ortho else (pl[:3] @ eye + pl[3])
            if side > 0:  # eye in front: back subtree, coplanar, front subtree
                far, near = self.back[node], self.front[node]
            else:
                far, near = self.front[node], self.back[node]
            stack.append((near, False))
            stack.append((node, True))
            stack.append((far, False))
        return np.array(out, dtype=np.int64)


_TREES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def tree_for(flat) -> BSPTree:
    """The BSP tree of ``flat``, built on first use and kept while ``flat`` lives."""
    t = _TREES.get(flat)
    if t is None:
        t = _TREES[flat] = BSPTree.from_flat(flat)
    return t


def visibility(flat, width: int, height: int, *, backface: bool = False, reversed_z: bool = False,
               camera=None, tree: BSPTree | None = None) -> RasterBuffers:
    """Primitive id, view depth, NDC depth and barycentrics per pixel centre by BSP back-to-front
    traversal (``tree``: a prebuilt :class:`BSPTree` of ``flat``; by default one built once per flat
    scene and reused for every camera)."""
    cam = flat.scene.camera if camera is None else camera
    if tree is None:
        tree = tree_for(flat)
    return raster_pieces(flat, width, height, tree.order(cam), tree.piece_tri, tree.cons_start, tree.cons,
                         backface=backface, reversed_z=reversed_z, camera=cam)
