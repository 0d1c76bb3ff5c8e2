"""A uniform grid for ray queries, traversed by a 3D DDA (Amanatides and Woo 1987).

The same queries and answers as :class:`render3d.accel.BVH` (``closest_hit``, ``any_hit``; the same
watertight triangle test and tie rules, the same primitive ids, the number of intersection tests
reported), so the two structures and brute force can be compared ray for ray.

Build
-----
The grid covers the bounding box of all finite primitives. **Resolution rule**: about
:data:`CELLS_PER_PRIMITIVE` (2) cells per primitive, cells as close to cubes as the box allows: with
the box extents ``e_a`` (each at least 1e-3 of the largest, so a flat scene still gets a volume) and
``V = e_x e_y e_z``, the cell side is ``s = (V / (2 N))^(1/3)`` and axis ``a`` gets
``n_a = clamp(round(e_a / s), 1, MAX_CELLS_PER_AXIS)`` cells. Each primitive is listed in every cell
its bounding box overlaps (conservative; a long thin triangle is listed in cells it does not cross,
which costs tests, never hits). Cell lists are stored compressed (``cell_start`` offsets into
``cell_items``). Primitives with non-finite coordinates are left out, as in the BVH.

Traversal
---------
A ray is clipped to the grid box (slab test, the far distance enlarged by ``1 + 2 gamma(3)`` as in
the BVH), then steps from cell to cell in the order it crosses them. In each cell it tests every
listed primitive (a primitive listed in several cells may be tested again: no mailboxes, so the
counts are honest); the nearest hit with t in ``[tmin, tmax]`` (exact ties: the lower id) becomes
final once it lies before the exit of the current cell by more than a relative 1e-9 (a primitive of
a later cell cannot be hit before that exit, up to rounding). Rays run in parallel in blocks
(:func:`colorproc.parallel.run_over`); each ray's answer does not depend on the thread count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from colorproc.jit import njit
from colorproc.parallel import run_over

from .accel import _FAR_SCALE, RayQueries, _backfacing, _prims, _ray_setup, _sphere_hit, _tri_hit

__all__ = ["UniformGrid", "build_grid", "CELLS_PER_PRIMITIVE", "MAX_CELLS_PER_AXIS"]

#: Target number of cells per primitive.
CELLS_PER_PRIMITIVE = 2.0
#: Upper bound of cells along one axis.
MAX_CELLS_PER_AXIS = 256
_BLOCK = 256


@njit(cache=True, nogil=True)
def _bin(lo, hi, glo, cell, n, counts_only, start, items):
    """Count (``counts_only``) or fill the cell lists of primitives with boxes lo/hi (P, 3)."""
    nx, ny, nz = n[0], n[1], n[2]
    fill = start.copy() if not counts_only else start
    for p in range(lo.shape[0]):
        i0 = np.empty(3, np.int64)
        i1 = np.empty(3, np.int64)
        for a in range(3):
            a0 = int(np.floor((lo[p, a] - glo[a]) / cell[a]))
            a1 = int(np.floor((hi[p, a] - glo[a]) / cell[a]))
            i0[a] = min(max(a0, 0), n[a] - 1)
            i1[a] = min(max(a1, 0), n[a] - 1)
        for z in range(i0[2], i1[2] + 1):
            for y in range(i0[1], i1[1] + 1):
                for x in range(i0[0], i1[0] + 1):
                    c = (z * ny + y) * nx + x
                    if counts_only:
                        start[c + 1] += 1
                    else:
                        items[fill[c]] = p
                        fill[c] += 1


@njit(cache=True, nogil=True)
def _cell_axis(o, d, glo, cell, n, t):
    """Cell index along one axis of the point o + t d (clamped into the grid)."""
    i = int(np.floor((o + t * d - glo) / cell))
    return min(max(i, 0), n - 1)


@njit(cache=True, nogil=True)
def _ray(glo, ghi, cell, n, start, items, prim_ids, tv, n_tri, sc, sr, ox, oy, oz, dx, dy, dz, t_lo, t_hi,
         cull, any_hit, far_scale):
    """(id, t, b1, b2, tests) of one ray."""
    o = (ox, oy, oz)
    d = (dx, dy, dz)
    t0, t1 = t_lo, t_hi
    for a in range(3):
        if d[a] == 0.0:
            if o[a] < glo[a] or o[a] > ghi[a]:
                return -1, np.inf, 0.0, 0.0, 0
            continue
        ta = (glo[a] - o[a]) / d[a]
        tb = (ghi[a] - o[a]) / d[a]
        if ta > tb:
            ta, tb = tb, ta
        tb *= far_scale
        t0 = max(t0, ta)
        t1 = min(t1, tb)
        if not t0 <= t1:
            return -1, np.inf, 0.0, 0.0, 0
    kx, ky, kz, Sx, Sy, Sz = _ray_setup(dx, dy, dz)
    idx = np.empty(3, np.int64)
    step = np.empty(3, np.int64)
    tmax = np.empty(3)
    tdel = np.empty(3)
    for a in range(3):
        idx[a] = _cell_axis(o[a], d[a], glo[a], cell[a], n[a], t0)
        if d[a] > 0.0:
            step[a] = 1
            tmax[a] = (glo[a] + (idx[a] + 1) * cell[a] - o[a]) / d[a]
            tdel[a] = cell[a] / d[a]
        elif d[a] < 0.0:
            step[a] = -1
            tmax[a] = (glo[a] + idx[a] * cell[a] - o[a]) / d[a]
            tdel[a] = -cell[a] / d[a]
        else:
            step[a] = 0
            tmax[a] = np.inf
            tdel[a] = np.inf
    best = -1
    best_t = t_hi
    b1 = 0.0
    b2 = 0.0
    tests = 0
    nx, ny = n[0], n[1]
    while True:
        c = (idx[2] * ny + idx[1]) * nx + idx[0]
        for k in range(start[c], start[c + 1]):
            p = prim_ids[items[k]]
            tests += 1
            if p < n_tri:
                if cull and _backfacing(tv, p, dx, dy, dz):
                    continue
                t, u1, u2 = _tri_hit(tv, p, ox, oy, oz, kx, ky, kz, Sx, Sy, Sz)
            else:
                s = p - n_tri
                t = _sphere_hit(sc[s, 0], sc[s, 1], sc[s, 2], sr[s], ox, oy, oz, dx, dy, dz, t_lo)
                u1, u2 = 0.0, 0.0
            if not (t >= t_lo and t <= best_t):
                continue
            if t < best_t or best < 0 or p < best:
                best_t, best, b1, b2 = t, p, u1, u2
                if any_hit:
                    return best, best_t, b1, b2, tests
        # the next cell: along the axis whose boundary comes first
        a = 0
        if tmax[1] < tmax[a]:
            a = 1
        if tmax[2] < tmax[a]:
            a = 2
        t_exit = tmax[a]
        if best >= 0 and best_t < t_exit - 1e-9 * abs(t_exit):
            break
        if t_exit > t1:
            break
        idx[a] += step[a]
        if idx[a] < 0 or idx[a] >= n[a]:
            break
        tmax[a] += tdel[a]
    return best, best_t, b1, b2, tests


@njit(cache=True, nogil=True)
def _query(glo, ghi, cell, n, start, items, prim_ids, tv, n_tri, sc, sr, o, d, tmin, tmax, cull, any_hit,
           far_scale, out_id, out_t, out_b, tests_per_block, blk0, blk1):
    """Blocks ``blk0 .. blk1 - 1`` of ``_BLOCK`` rays."""
    n_rays = o.shape[0]
    for blk in range(blk0, blk1):
        tests = 0
        for r in range(blk * _BLOCK, min(n_rays, (blk + 1) * _BLOCK)):
            out_id[r] = -1
            out_t[r] = np.inf
            out_b[r, 0] = 0.0
            out_b[r, 1] = 0.0
            if not (tmin[r] <= tmax[r]) or items.shape[0] == 0:
                continue
            p, t, b1, b2, k = _ray(glo, ghi, cell, n, start, items, prim_ids, tv, n_tri, sc, sr, o[r, 0],
                                   o[r, 1], o[r, 2], d[r, 0], d[r, 1], d[r, 2], tmin[r], tmax[r], cull, any_hit,
                                   far_scale)
            tests += k
            if p >= 0:
                out_id[r] = p
                out_t[r] = t
                out_b[r, 0] = b1
                out_b[r, 1] = b2
        tests_per_block[blk] = tests


@dataclass(frozen=True, eq=False)
class UniformGrid(RayQueries):
    """A uniform grid over triangles and spheres (see the module docstring)."""

    lo: np.ndarray
    hi: np.ndarray
    cell: np.ndarray
    shape: np.ndarray
    cell_start: np.ndarray
    cell_items: np.ndarray
    prim_ids: np.ndarray
    tri_vertices: np.ndarray
    sphere_centers: np.ndarray
    sphere_radii: np.ndarray

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    @property
    def n_triangles(self) -> int:
        return len(self.tri_vertices)

    @classmethod
    def from_flat(cls, flat) -> "UniformGrid":
        """The grid of a :class:`render3d.flatten.FlatScene`'s triangles and spheres (world space)."""
        return build_grid(flat.tri_vertices, flat.sphere_centers, flat.sphere_radii)

    def _kernel(self, o, d, lo, hi, backface, any_hit, ids, t, b) -> int:
        n_blocks = (len(o) + _BLOCK - 1) // _BLOCK
        tests = np.zeros(max(1, n_blocks), np.int64)
        run_over(n_blocks, lambda b0, b1: _query(
            self.lo, self.hi, self.cell, self.shape, self.cell_start, self.cell_items, self.prim_ids, self.tri_vertices,
            self.n_triangles, self.sphere_centers, self.sphere_radii, o, d, lo, hi, backface, any_hit, _FAR_SCALE,
            ids, t, b, tests, b0, b1), smallest=1, per_thread=16)
        return int(tests.sum())


def build_grid(tri_vertices, sphere_centers=None, sphere_radii=None, *,
               cells_per_primitive: float = CELLS_PER_PRIMITIVE) -> UniformGrid:
    """Build a :class:`UniformGrid` over triangles (T, 3, 3) and spheres (S, 3) / (S,)."""
    tv, sc, sr = _prims(tri_vertices, sphere_centers, sphere_radii)
    if np.any(sr < 0):
        raise ValueError("sphere radii must be non-negative")
    if not (cells_per_primitive > 0 and np.isfinite(cells_per_primitive)):
        raise ValueError(f"cells_per_primitive must be a positive number, got {cells_per_primitive!r}")
    lo = np.concatenate([tv.min(axis=1), sc - sr[:, None]]) if len(tv) or len(sc) else np.zeros((0, 3))
    hi = np.concatenate([tv.max(axis=1), sc + sr[:, None]]) if len(tv) or len(sc) else np.zeros((0, 3))
    ok = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1)
    if len(tv):
        ok[:len(tv)] &= np.isfinite(tv).all(axis=(1, 2))
    keep = np.flatnonzero(ok).astype(np.int32)
    if len(keep) == 0:
        z = np.zeros(3)
        return UniformGrid(z, z.copy(), np.ones(3), np.ones(3, np.int64), np.zeros(2, np.int64),
                           np.zeros(0, np.int32), keep, tv, sc, sr)
    plo, phi = np.ascontiguousarray(lo[keep]), np.ascontiguousarray(hi[keep])
    glo, ghi = plo.min(axis=0), phi.max(axis=0)
    ext = ghi - glo
    big = float(ext.max())
    ext = np.maximum(ext, 1e-3 * big if big > 0 else 1.0)
    ghi = glo + ext
    side = (float(np.prod(ext)) / (cells_per_primitive * len(keep))) ** (1.0 / 3.0)
    shape = np.clip(np.round(ext / side), 1, MAX_CELLS_PER_AXIS).astype(np.int64)
    cell = ext / shape
    start = np.zeros(int(np.prod(shape)) + 1, np.int64)
    items = np.zeros(0, np.int32)
    _bin(plo, phi, glo, cell, shape, True, start, items)
    np.cumsum(start, out=start)
    items = np.empty(int(start[-1]), np.int32)
    _bin(plo, phi, glo, cell, shape, False, start, items)
    return UniformGrid(glo, ghi, cell, shape, start, items, keep, tv, sc, sr)
