"""Ray acceleration: a bounding-volume hierarchy (binned SAH) and robust ray-primitive intersection.

Primitives
----------
A :class:`BVH` holds triangles and spheres with the ids of :mod:`render3d.flatten`: triangles
``0 .. T - 1`` (``tri_vertices`` order), then spheres ``T .. T + S - 1``. Triangles or spheres with a
non-finite coordinate (NaN, inf) are left out of the tree and so are never hit; zero-area triangles
stay in it but never hit (their determinant is 0).

Build
-----
Top down, by the **surface-area heuristic over 16 bins** of primitive centroids (bounding-box
centres) on each of the three axes: the split plane (one of 15 bin boundaries on one axis) that
minimises ``A_left N_left + A_right N_right`` is taken. A node with at most :data:`LEAF_SIZE` (4)
primitives is a leaf; every larger node is split (a node whose centroids all coincide, or whose best
plane leaves one side empty, is split at the middle of its primitive list). The tree is flattened to
arrays for numba: ``node_lo`` / ``node_hi`` (N, 3) bounds; ``node_first`` (N,) the first child (the
second child is ``node_first + 1``) of an interior node, or the offset into ``prim_order`` of a leaf;
``node_count`` (N,) 0 for interior nodes, the number of primitives of a leaf; ``prim_order`` the
primitive ids in leaf order. Node 0 is the root.

Traversal reads a packed copy: ``node_pack`` holds one 32-byte record per node (float32 box rounded
outwards, so it can only grow; child or leaf range as int32), 64-byte aligned so that the two
children of a node, tested together, share one cache line; ``leaf_triangles`` holds the triangles
in ``prim_order``, so a leaf's corners are contiguous. Depth first, the nearer child first; the
farther child is stacked with its entry distance, and a stacked node that lies behind the best hit
found meanwhile is dropped unvisited; each axis's near face is picked once per ray from the sign
of the direction, so the slab test needs no swap. (Against the float64 node arrays, a plain node
stack and swapped slabs this took incoherent closest-hit rays on a 3 x 10^5 triangle mesh from
0.42x to 0.54x Embree's throughput, primary rays from 0.48x to 0.62x, same run, one thread; float64
records gave 0.53x / 0.67x for twice the memory.) While a node's two children are tested, what each
of them reads next (its children's records, or its leaf's first triangle) is prefetched
(``llvm.prefetch``): the walk down the tree is a chain of dependent loads that mostly miss the L2
cache, and this overlaps two of its links (incoherent rays 9 % faster, primary rays unchanged).

Ray-triangle: watertight
------------------------
The test of Woop, Benthin and Wald, "Watertight Ray/Triangle Intersection" (JCGT 2013): the ray
direction's largest axis becomes z (the other two permuted to keep the handedness), the triangle's
corners relative to the ray origin are sheared so that the ray is the +z axis, and the three 2D edge
functions ``U, V, W`` at the origin decide. Each corner's sheared coordinates depend only on the
corner and the ray, so two triangles sharing an edge compute the same edge function with opposite
signs: no ray slips between them. The paper accepts a sample with an edge function exactly 0 in
both triangles (a double hit on the edge); here **a tie rule** decides instead, as a rasteriser's
fill rule does: after orienting the triangle so that its determinant ``U + V + W`` is positive, an
edge whose function is 0 owns the ray only if its direction ``(dx, dy)`` in the sheared plane (in
the triangle's positive traversal order) has ``dy > 0`` or ``dy == 0 and dx > 0``. That is a
half-open half circle of directions, so of two triangles sharing the edge (which traverse it in
opposite directions) exactly one owns it, and a fan around a vertex owns a ray through the vertex
exactly once (the argument of the top-left rule). Barycentrics are ``U, V, W`` over the determinant:
``b1`` weights ``v1``, ``b2`` weights ``v2``. Everything is float64.

Ray-sphere: the discriminant is computed from the squared distance of the centre to the ray line
(Haines et al., Ray Tracing Gems 2019, ch. 7), which stays accurate for small spheres far away.

Queries
-------
:meth:`BVH.closest_hit` and :meth:`BVH.any_hit` take origins and directions (..., 3; directions need
not be unit) and per-ray or scalar ``tmin`` / ``tmax``; a hit is a ``t`` in ``[tmin, tmax]``. Of two
hits at exactly the same ``t`` the lower primitive id is kept (as the z-buffer keeps the lower id on
an exact depth tie). ``backface=True`` skips triangles whose winding normal faces along the ray
(``d . N >= 0``), the same culling as :mod:`render3d.raster`. Box tests use the slab method with
the far distance enlarged by ``1 + 2 gamma(3)`` (Ize, "Robust BVH ray traversal", JCGT 2013) so
that rounding never culls a box the ray touches; an axis-parallel ray (a zero direction component)
is handled by an explicit inside-the-slab test instead of 0 x inf. Kernels are numba
(``cache=True, nogil=True``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from colorproc.jit import njit
from colorproc.parallel import run_over

__all__ = ["BVH", "Hits", "RayQueries", "build_bvh", "LEAF_SIZE", "N_BINS", "intersect_triangle", "intersect_sphere",
           "brute_force_closest_hit"]

#: Nodes with at most this many primitives become leaves.
LEAF_SIZE = 4
#: Number of SAH bins per axis.
N_BINS = 16

_EPS = np.finfo(np.float64).eps * 0.5
_GAMMA3 = 3 * _EPS / (1 - 3 * _EPS)
_FAR_SCALE = 1.0 + 2.0 * _GAMMA3
# the far distance as (hi - o) * (inv * _FAR_INV_SCALE): one rounding more than (hi - o) * inv * _FAR_SCALE,
# so the enlargement is 2 gamma(5) (still at least the near end's gamma(3) error plus the far end's four)
_FAR_INV_SCALE = 1.0 + 2.0 * (5 * _EPS / (1 - 5 * _EPS))


# --------------------------------------------------------------------------- build


@njit(cache=True, nogil=True)
def _build(lo, hi, leaf_size, n_bins):
    n = lo.shape[0]
    cen = 0.5 * (lo + hi)
    order = np.arange(n).astype(np.int32)
    max_nodes = max(1, 2 * n - 1)
    nlo = np.empty((max_nodes, 3))
    nhi = np.empty((max_nodes, 3))
    first = np.zeros(max_nodes, np.int32)
    count = np.zeros(max_nodes, np.int32)
    st_node = np.empty(max_nodes + 1, np.int64)
    st_s = np.empty(max_nodes + 1, np.int64)
    st_e = np.empty(max_nodes + 1, np.int64)
    st_d = np.empty(max_nodes + 1, np.int64)
    blo = np.empty((n_bins, 3))
    bhi = np.empty((n_bins, 3))
    bcnt = np.empty(n_bins, np.int64)
    rcost = np.empty(n_bins)
    bins = np.empty(n, np.int64)
    sp = 0
    st_node[0], st_s[0], st_e[0], st_d[0] = 0, 0, n, 1
    sp = 1
    n_nodes = 1
    max_depth = 1
    while sp > 0:
        sp -= 1
        node, s, e, depth = st_node[sp], st_s[sp], st_e[sp], st_d[sp]
        max_depth = max(max_depth, depth)
        bl = np.full(3, np.inf)
        bh = np.full(3, -np.inf)
        cl = np.full(3, np.inf)
        ch = np.full(3, -np.inf)
        for i in range(s, e):
            p = order[i]
            for a in range(3):
                bl[a] = min(bl[a], lo[p, a])
                bh[a] = max(bh[a], hi[p, a])
                cl[a] = min(cl[a], cen[p, a])
                ch[a] = max(ch[a], cen[p, a])
        for a in range(3):  # element by element: a row assigned whole compiles numba's shape-mismatch message
            nlo[node, a] = bl[a]
            nhi[node, a] = bh[a]
        m = e - s
        if m <= leaf_size:
            first[node] = s
            count[node] = m
            continue
        best_cost = np.inf
        best_axis = -1
        best_split = -1
        for axis in range(3):
            ext = ch[axis] - cl[axis]
            if not ext > 0.0:
                continue
            scale = n_bins / ext
            for b in range(n_bins):
                bcnt[b] = 0
                for a in range(3):
                    blo[b, a] = np.inf
                    bhi[b, a] = -np.inf
            for i in range(s, e):
                p = order[i]
                b = min(int((cen[p, axis] - cl[axis]) * scale), n_bins - 1)
                bcnt[b] += 1
                for a in range(3):
                    blo[b, a] = min(blo[b, a], lo[p, a])
                    bhi[b, a] = max(bhi[b, a], hi[p, a])
            # right sweep: rcost[b] = cost of the bins b .. n_bins - 1
            ax0, ay0, az0, ax1, ay1, az1 = np.inf, np.inf, np.inf, -np.inf, -np.inf, -np.inf
            c = 0
            for b in range(n_bins - 1, 0, -1):
                if bcnt[b] > 0:
                    ax0, ay0, az0 = min(ax0, blo[b, 0]), min(ay0, blo[b, 1]), min(az0, blo[b, 2])
                    ax1, ay1, az1 = max(ax1, bhi[b, 0]), max(ay1, bhi[b, 1]), max(az1, bhi[b, 2])
                    c += bcnt[b]
                if c > 0:
                    dx, dy, dz = ax1 - ax0, ay1 - ay0, az1 - az0
                    rcost[b] = (dx * dy + dy * dz + dz * dx) * c
                else:
                    rcost[b] = -1.0
            ax0, ay0, az0, ax1, ay1, az1 = np.inf, np.inf, np.inf, -np.inf, -np.inf, -np.inf
            c = 0
            for b in range(n_bins - 1):
                if bcnt[b] > 0:
                    ax0, ay0, az0 = min(ax0, blo[b, 0]), min(ay0, blo[b, 1]), min(az0, blo[b, 2])
                    ax1, ay1, az1 = max(ax1, bhi[b, 0]), max(ay1, bhi[b, 1]), max(az1, bhi[b, 2])
                    c += bcnt[b]
                if c == 0 or rcost[b + 1] < 0.0:
                    continue
                dx, dy, dz = ax1 - ax0, ay1 - ay0, az1 - az0
                cost = (dx * dy + dy * dz + dz * dx) * c + rcost[b + 1]
                if cost < best_cost:
                    best_cost, best_axis, best_split = cost, axis, b
        mid = s + m // 2
        if best_axis >= 0:
            scale = n_bins / (ch[best_axis] - cl[best_axis])
            i, j = s, e - 1
            while i <= j:
                p = order[i]
                b = min(int((cen[p, best_axis] - cl[best_axis]) * scale), n_bins - 1)
                if b <= best_split:
                    i += 1
                else:
                    order[i], order[j] = order[j], order[i]
                    j -= 1
            if s < i < e:
                mid = i
            else:
                mid = s + m // 2
        left = n_nodes
        n_nodes += 2
        first[node] = left
        count[node] = 0
        st_node[sp], st_s[sp], st_e[sp], st_d[sp] = left, s, mid, depth + 1
        sp += 1
        st_node[sp], st_s[sp], st_e[sp], st_d[sp] = left + 1, mid, e, depth + 1
        sp += 1
    return nlo[:n_nodes].copy(), nhi[:n_nodes].copy(), first[:n_nodes].copy(), count[:n_nodes].copy(), order, max_depth


# --------------------------------------------------------------------------- intersection
#
# numba-level inlining (inline="always") copies the callee's IR into every call site of every
# compiled signature, and that copying was 36 % of the ray tracer's compile time. It is kept where it
# pays: the box test (_box_pack) and the triangle test (_tri_hit_k), inside the traversal; the other
# helpers, and the traversal itself (_closest, a function of its own that every caller shares), are
# left to LLVM. Measured against inlining everything: the first ray-traced render compiled in 38 s
# instead of 58 with the traversal inlined, and in 24 s instead of 40 once it was not (with the ray
# tracer's other compile-time changes); the render ran at the same speed within the machine's noise
# (single thread, 640 x 480, seven alternating runs: median 1.05 s against 1.00 s, best 0.92 against
# 0.87); leaving the box test out too made the render 15 % slower.


@njit(cache=True, nogil=True)
def _owns(dx, dy):
    return dy > 0.0 or (dy == 0.0 and dx > 0.0)


@njit(cache=True, nogil=True)
def _ray_setup(dx, dy, dz):
    """(kx, ky, kz, Sx, Sy, Sz) of the watertight test for direction d."""
    ax, ay, az = abs(dx), abs(dy), abs(dz)
    if ax >= ay and ax >= az:
        kz = 0
    elif ay >= az:
        kz = 1
    else:
        kz = 2
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    d = (dx, dy, dz)
    dkz = dx if kz == 0 else (dy if kz == 1 else dz)
    if dkz < 0.0:
        kx, ky = ky, kx
    dkx = dx if kx == 0 else (dy if kx == 1 else dz)
    dky = dx if ky == 0 else (dy if ky == 1 else dz)
    return kx, ky, kz, dkx / dkz, dky / dkz, 1.0 / dkz


@njit(cache=True, nogil=True, inline="always")
def _tri_hit_k(tv, t_idx, okx, oky, okz, kx, ky, kz, Sx, Sy, Sz):
    """Watertight test of triangle t_idx of tv (T, 3, 3) with the ray origin already permuted to
    (kx, ky, kz): (t, b1, b2); t = NaN on a miss."""
    Ax = tv[t_idx, 0, kx] - okx
    Ay = tv[t_idx, 0, ky] - oky
    Az = tv[t_idx, 0, kz] - okz
    Bx = tv[t_idx, 1, kx] - okx
    By = tv[t_idx, 1, ky] - oky
    Bz = tv[t_idx, 1, kz] - okz
    Cx = tv[t_idx, 2, kx] - okx
    Cy = tv[t_idx, 2, ky] - oky
    Cz = tv[t_idx, 2, kz] - okz
    Ax, Ay = Ax - Sx * Az, Ay - Sy * Az
    Bx, By = Bx - Sx * Bz, By - Sy * Bz
    Cx, Cy = Cx - Sx * Cz, Cy - Sy * Cz
    U = Cx * By - Cy * Bx
    V = Ax * Cy - Ay * Cx
    W = Bx * Ay - By * Ax
    miss = np.nan
    if (U < 0.0 or V < 0.0 or W < 0.0) and (U > 0.0 or V > 0.0 or W > 0.0):
        return miss, 0.0, 0.0
    det = U + V + W
    if not (det != 0.0 and abs(det) < np.inf):
        return miss, 0.0, 0.0
    sgn = 1.0
    if det < 0.0:
        sgn = -1.0
        U, V, W, det = -U, -V, -W, -det
    # tie rule on edges exactly through the ray (positive traversal A -> B -> C, reversed if sgn < 0)
    if U == 0.0 and not _owns(sgn * (Cx - Bx), sgn * (Cy - By)):
        return miss, 0.0, 0.0
    if V == 0.0 and not _owns(sgn * (Ax - Cx), sgn * (Ay - Cy)):
        return miss, 0.0, 0.0
    if W == 0.0 and not _owns(sgn * (Bx - Ax), sgn * (By - Ay)):
        return miss, 0.0, 0.0
    T = (U * Az + V * Bz + W * Cz) * Sz
    t = T / det
    if not abs(t) < np.inf:
        return miss, 0.0, 0.0
    return t, V / det, W / det


@njit(cache=True, nogil=True)
def _tri_hit(tv, t_idx, ox, oy, oz, kx, ky, kz, Sx, Sy, Sz):
    """Watertight test of triangle t_idx of tv (T, 3, 3): (t, b1, b2); t = NaN on a miss."""
    okx = ox if kx == 0 else (oy if kx == 1 else oz)
    oky = ox if ky == 0 else (oy if ky == 1 else oz)
    okz = ox if kz == 0 else (oy if kz == 1 else oz)
    return _tri_hit_k(tv, t_idx, okx, oky, okz, kx, ky, kz, Sx, Sy, Sz)


@njit(cache=True, nogil=True)
def _sphere_hit(cx, cy, cz, r, ox, oy, oz, dx, dy, dz, tmin):
    """Nearest t >= tmin of the ray with the sphere; NaN when none."""
    fx, fy, fz = ox - cx, oy - cy, oz - cz
    a = dx * dx + dy * dy + dz * dz
    b = fx * dx + fy * dy + fz * dz
    k = b / a
    lx, ly, lz = fx - k * dx, fy - k * dy, fz - k * dz
    disc = a * (r * r - (lx * lx + ly * ly + lz * lz))
    if not disc >= 0.0:
        return np.nan
    c = fx * fx + fy * fy + fz * fz - r * r
    sq = np.sqrt(disc)
    q = -b - sq if b >= 0.0 else -b + sq
    if q == 0.0:
        return np.nan if tmin > 0.0 else 0.0
    t0, t1 = c / q, q / a
    if t0 > t1:
        t0, t1 = t1, t0
    if t0 >= tmin:
        return t0
    if t1 >= tmin:
        return t1
    return np.nan


@njit(cache=True, nogil=True)
def _backfacing(tv, i, dx, dy, dz):
    ax, ay, az = tv[i, 1, 0] - tv[i, 0, 0], tv[i, 1, 1] - tv[i, 0, 1], tv[i, 1, 2] - tv[i, 0, 2]
    bx, by, bz = tv[i, 2, 0] - tv[i, 0, 0], tv[i, 2, 1] - tv[i, 0, 1], tv[i, 2, 2] - tv[i, 0, 2]
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    return not (dx * nx + dy * ny + dz * nz < 0.0)


@njit(cache=True, nogil=True)
def _slab(lo, hi, o, d, inv, t0, t1, far_scale):
    """One axis of the slab test: the narrowed (t0, t1); t0 > t1 (or NaN) when the ray misses."""
    if d == 0.0:
        if o < lo or o > hi:
            return np.inf, -np.inf
        return t0, t1
    ta = (lo - o) * inv
    tb = (hi - o) * inv
    if ta > tb:
        ta, tb = tb, ta
    tb *= far_scale
    if ta > t0:
        t0 = ta
    if tb < t1:
        t1 = tb
    return t0, t1


@intrinsic
def _prefetch_child(typingctx, P, PI, tl, c):
    """Start loading what visiting packed node ``c`` reads first: its children's record pair (interior)
    or its leaf's first triangle (a prefetch never faults; nothing is read here but ``c``'s record)."""
    sig = types.void(P, PI, tl, c)

    def codegen(context, builder, signature, args):
        tP, tPI, ttl, tc = signature.args
        i64 = ir.IntType(64)
        aP = context.make_array(tP)(context, builder, args[0])
        aPI = context.make_array(tPI)(context, builder, args[1])
        atl = context.make_array(ttl)(context, builder, args[2])
        c = context.cast(builder, args[3], tc, types.intp)
        zero = ir.Constant(i64, 0)

        def ptr(aty, ary, inds):
            return cgutils.get_item_pointer2(context, builder, data=ary.data, shape=cgutils.unpack_tuple(builder, ary.shape),
                                             strides=cgutils.unpack_tuple(builder, ary.strides), layout=aty.layout,
                                             inds=inds, wraparound=False, boundscheck=False)
        first = builder.sext(builder.load(ptr(tPI, aPI, [c, ir.Constant(i64, 6)])), i64)
        count = builder.load(ptr(tPI, aPI, [c, ir.Constant(i64, 7)]))
        i8p = ir.IntType(8).as_pointer()
        p_node = builder.bitcast(ptr(tP, aP, [first, zero]), i8p)
        p_leaf = builder.bitcast(ptr(ttl, atl, [first, zero, zero]), i8p)
        is_leaf = builder.icmp_signed(">", count, ir.Constant(count.type, 0))
        target = builder.select(is_leaf, p_leaf, p_node)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, ir.IntType(32), ir.IntType(32), ir.IntType(32)])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        builder.call(fn, [target, ir.Constant(ir.IntType(32), 0), ir.Constant(ir.IntType(32), 3),
                          ir.Constant(ir.IntType(32), 1)])
        return context.get_dummy_value()
    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def _box_pack(P, n, ox, oy, oz, dx, dy, dz, ix, iy, iz, fx, fy, fz, sx, sy, sz, tmin, tmax, par):
    """Entry distance of the ray into the box of packed node ``n`` within [tmin, tmax], or inf when it
    misses. ``par`` (some direction component is 0) takes :func:`_slab`'s explicit in-slab test
    on every axis; otherwise the three slabs run without branches, a NaN product (a denormal
    direction component at a box face) narrowing nothing, as in :func:`_slab`."""
    if par:
        t0, t1 = _slab(np.float64(P[n, 0]), np.float64(P[n, 3]), ox, dx, ix, tmin, tmax, _FAR_SCALE)
        t0, t1 = _slab(np.float64(P[n, 1]), np.float64(P[n, 4]), oy, dy, iy, t0, t1, _FAR_SCALE)
        t0, t1 = _slab(np.float64(P[n, 2]), np.float64(P[n, 5]), oz, dz, iz, t0, t1, _FAR_SCALE)
        return t0 if t0 <= t1 else np.inf
    # the near face of each axis is chosen per ray (sx = 0 for dx > 0, 3 for dx < 0): no swap
    near = (np.float64(P[n, sx]) - ox) * ix
    far = (np.float64(P[n, 3 - sx]) - ox) * fx
    t0 = near if near > tmin else tmin
    t1 = far if far < tmax else tmax
    near = (np.float64(P[n, sy]) - oy) * iy
    far = (np.float64(P[n, 5 - sy]) - oy) * fy
    t0 = near if near > t0 else t0
    t1 = far if far < t1 else t1
    near = (np.float64(P[n, sz]) - oz) * iz
    far = (np.float64(P[n, 7 - sz]) - oz) * fz
    t0 = near if near > t0 else t0
    t1 = far if far < t1 else t1
    return t0 if t0 <= t1 else np.inf


@njit(cache=True, nogil=True)
def new_stack(max_depth):
    """A traversal stack for :func:`_closest` and :func:`_traverse` (rows of node, entry distance) of a
    tree ``max_depth`` deep (one push per level suffices; callable from Python and compiled code)."""
    return np.empty((2 * max_depth + 4, 2))


@njit(cache=True, nogil=True)
def _closest(P, PI, order, tl, n_tri, sc, sr, ox, oy, oz, dx, dy, dz, t_lo, t_hi, cull, any_hit, ign_lo,
             ign_hi, stack):
    """Closest (or, with ``any_hit``, any) hit of one ray with t in [t_lo, t_hi] through the packed
    tree, skipping primitive ids in [ign_lo, ign_hi): (id, t, b1, b2, tests), id -1 on a miss.

    Depth first, the nearer child first; the farther child goes on ``stack`` (:func:`new_stack`)
    with its entry distance, and a popped node that the best hit so far lies in front of is dropped.
    Of two hits at exactly the same t the lower id is kept."""
    # a ray with a non-finite coordinate hits nothing (every box test would pass on NaN)
    if not (t_lo <= t_hi) or P.shape[0] <= 1 or not (abs(ox) + abs(oy) + abs(oz) + abs(dx) + abs(dy) + abs(dz) < np.inf):
        return -1, np.inf, 0.0, 0.0, 0
    par = dx == 0.0 or dy == 0.0 or dz == 0.0
    ix = 1.0 / dx if dx != 0.0 else 0.0
    iy = 1.0 / dy if dy != 0.0 else 0.0
    iz = 1.0 / dz if dz != 0.0 else 0.0
    sx, sy, sz = (0 if dx > 0.0 else 3), (1 if dy > 0.0 else 4), (2 if dz > 0.0 else 5)
    fx, fy, fz = ix * _FAR_INV_SCALE, iy * _FAR_INV_SCALE, iz * _FAR_INV_SCALE
    if _box_pack(P, 1, ox, oy, oz, dx, dy, dz, ix, iy, iz, fx, fy, fz, sx, sy, sz, t_lo, t_hi, par) == np.inf:
        return -1, np.inf, 0.0, 0.0, 0
    kx, ky, kz, Sx, Sy, Sz = _ray_setup(dx, dy, dz)
    okx = ox if kx == 0 else (oy if kx == 1 else oz)
    oky = ox if ky == 0 else (oy if ky == 1 else oz)
    okz = ox if kz == 0 else (oy if kz == 1 else oz)
    best_t = t_hi
    best = -1
    b1 = 0.0
    b2 = 0.0
    tests = 0
    sp = 0
    n = 1
    while True:
        cnt = PI[n, 7]
        if cnt > 0:
            f = PI[n, 6]
            for k in range(f, f + cnt):
                p = order[k]
                if p >= ign_lo and p < ign_hi:
                    continue
                tests += 1
                if p < n_tri:
                    if cull and _backfacing(tl, k, dx, dy, dz):
                        continue
                    t, u1, u2 = _tri_hit_k(tl, k, okx, oky, okz, kx, ky, kz, Sx, Sy, Sz)
                else:
                    s = p - n_tri
                    t = _sphere_hit(sc[s, 0], sc[s, 1], sc[s, 2], sr[s], ox, oy, oz, dx, dy, dz, t_lo)
                    u1, u2 = 0.0, 0.0
                if not (t >= t_lo and t <= best_t):
                    continue
                if t < best_t or best < 0 or p < best:
                    best_t, best, b1, b2 = t, p, u1, u2
                    if any_hit:
                        break
            if any_hit and best >= 0:
                break
        else:
            c0 = PI[n, 6]
            _prefetch_child(P, PI, tl, c0)
            _prefetch_child(P, PI, tl, c0 + 1)
            e0 = _box_pack(P, c0, ox, oy, oz, dx, dy, dz, ix, iy, iz, fx, fy, fz, sx, sy, sz, t_lo, best_t, par)
            e1 = _box_pack(P, c0 + 1, ox, oy, oz, dx, dy, dz, ix, iy, iz, fx, fy, fz, sx, sy, sz, t_lo, best_t, par)
            if e0 <= e1:
                if e0 < np.inf:
                    if e1 < np.inf:
                        stack[sp, 0] = c0 + 1
                        stack[sp, 1] = e1
                        sp += 1
                    n = c0
                    continue
            else:
                stack[sp, 0] = c0
                stack[sp, 1] = e0
                sp += 1
                n = c0 + 1
                continue
        # the next node on the stack that can still hold a nearer hit
        n = -1
        while sp > 0:
            sp -= 1
            if stack[sp, 1] <= best_t:
                n = int(stack[sp, 0])
                break
        if n < 0:
            break
    if best < 0:
        return -1, np.inf, 0.0, 0.0, tests
    return best, best_t, b1, b2, tests


@njit(cache=True, nogil=True)
def _traverse(P, PI, order, tl, n_tri, sc, sr, o, d, tmin, tmax, cull, any_hit, stack, out_id, out_t, out_b,
              n_tests):
    """:func:`_closest` for each ray of ``o``, ``d`` (N, 3), ``tmin``, ``tmax`` (N,), into ``out_*``;
    adds the primitive tests to ``n_tests[0]``. The same traversal written out in the loop over the
    rays: as a call per ray (inlined or not) the compiled loop ran 20-25 % slower."""
    tests = 0
    for r in range(o.shape[0]):
        ox, oy, oz = o[r, 0], o[r, 1], o[r, 2]
        dx, dy, dz = d[r, 0], d[r, 1], d[r, 2]
        t_lo, t_hi = tmin[r], tmax[r]
        out_id[r] = -1
        out_t[r] = np.inf
        out_b[r, 0] = 0.0
        out_b[r, 1] = 0.0
        # a ray with a non-finite coordinate hits nothing (every box test would pass on NaN)
        if not (t_lo <= t_hi) or P.shape[0] <= 1 or not (abs(ox) + abs(oy) + abs(oz) + abs(dx) + abs(dy) + abs(dz) < np.inf):
            continue
        par = dx == 0.0 or dy == 0.0 or dz == 0.0
        ix = 1.0 / dx if dx != 0.0 else 0.0
        iy = 1.0 / dy if dy != 0.0 else 0.0
        iz = 1.0 / dz if dz != 0.0 else 0.0
        sx, sy, sz = (0 if dx > 0.0 else 3), (1 if dy > 0.0 else 4), (2 if dz > 0.0 else 5)
        fx, fy, fz = ix * _FAR_INV_SCALE, iy * _FAR_INV_SCALE, iz * _FAR_INV_SCALE
        if _box_pack(P, 1, ox, oy, oz, dx, dy, dz, ix, iy, iz, fx, fy, fz, sx, sy, sz, t_lo, t_hi, par) == np.inf:
            continue
        kx, ky, kz, Sx, Sy, Sz = _ray_setup(dx, dy, dz)
        okx = ox if kx == 0 else (oy if kx == 1 else oz)
        oky = ox if ky == 0 else (oy if ky == 1 else oz)
        okz = ox if kz == 0 else (oy if kz == 1 else oz)
        best_t = t_hi
        best = -1
        b1 = 0.0
        b2 = 0.0
        sp = 0
        n = 1
        while True:
            cnt = PI[n, 7]
            if cnt > 0:
                f = PI[n, 6]
                for k in range(f, f + cnt):
                    p = order[k]
                    tests += 1
                    if p < n_tri:
                        if cull and _backfacing(tl, k, dx, dy, dz):
                            continue
                        t, u1, u2 = _tri_hit_k(tl, k, okx, oky, okz, kx, ky, kz, Sx, Sy, Sz)
                    else:
                        s = p - n_tri
                        t = _sphere_hit(sc[s, 0], sc[s, 1], sc[s, 2], sr[s], ox, oy, oz, dx, dy, dz, t_lo)
                        u1, u2 = 0.0, 0.0
                    if not (t >= t_lo and t <= best_t):
                        continue
                    if t < best_t or best < 0 or p < best:
                        best_t, best, b1, b2 = t, p, u1, u2
                        if any_hit:
                            break
                if any_hit and best >= 0:
                    break
            else:
                c0 = PI[n, 6]
                _prefetch_child(P, PI, tl, c0)  # both children's next reads, in flight during the box tests
                _prefetch_child(P, PI, tl, c0 + 1)
                e0 = _box_pack(P, c0, ox, oy, oz, dx, dy, dz, ix, iy, iz, fx, fy, fz, sx, sy, sz, t_lo, best_t, par)
                e1 = _box_pack(P, c0 + 1, ox, oy, oz, dx, dy, dz, ix, iy, iz, fx, fy, fz, sx, sy, sz, t_lo, best_t, par)
                if e0 <= e1:
                    if e0 < np.inf:
                        if e1 < np.inf:
                            stack[sp, 0] = c0 + 1
                            stack[sp, 1] = e1
                            sp += 1
                        n = c0
                        continue
                else:
                    stack[sp, 0] = c0
                    stack[sp, 1] = e0
                    sp += 1
                    n = c0 + 1
                    continue
            n = -1
            while sp > 0:
                sp -= 1
                if stack[sp, 1] <= best_t:
                    n = int(stack[sp, 0])
                    break
            if n < 0:
                break
        if best >= 0:
            out_id[r] = best
            out_t[r] = best_t
            out_b[r, 0] = b1
            out_b[r, 1] = b2
    n_tests[0] += tests


@njit(cache=True, nogil=True)
def _brute(tv, sc, sr, o, d, tmin, tmax, cull, out_id, out_t, out_b):
    n_tri = tv.shape[0]
    for r in range(o.shape[0]):
        ox, oy, oz = o[r, 0], o[r, 1], o[r, 2]
        dx, dy, dz = d[r, 0], d[r, 1], d[r, 2]
        kx, ky, kz, Sx, Sy, Sz = _ray_setup(dx, dy, dz)
        best_t = tmax[r]
        best = -1
        out_b[r, 0] = 0.0
        out_b[r, 1] = 0.0
        for p in range(n_tri + sr.shape[0]):
            if p < n_tri:
                if cull and _backfacing(tv, p, dx, dy, dz):
                    continue
                t, u1, u2 = _tri_hit(tv, p, ox, oy, oz, kx, ky, kz, Sx, Sy, Sz)
            else:
                s = p - n_tri
                t = _sphere_hit(sc[s, 0], sc[s, 1], sc[s, 2], sr[s], ox, oy, oz, dx, dy, dz, tmin[r])
                u1, u2 = 0.0, 0.0
            if t >= tmin[r] and t <= best_t and (t < best_t or best < 0):
                best_t, best = t, p
                out_b[r, 0] = u1
                out_b[r, 1] = u2
        out_id[r] = best
        out_t[r] = best_t if best >= 0 else np.inf


@njit(cache=True, nogil=True)
def _single_triangle(v, o, d):
    kx, ky, kz, Sx, Sy, Sz = _ray_setup(d[0], d[1], d[2])
    return _tri_hit(v.reshape(1, 3, 3), 0, o[0], o[1], o[2], kx, ky, kz, Sx, Sy, Sz)


# --------------------------------------------------------------------------- Python API


@dataclass(frozen=True, eq=False)
class Hits:
    """Closest hits: ``primitive_id`` (...,) int32 (-1 for a miss), ``t`` (...,) float64 ray
    parameter (inf for a miss; the distance when directions are unit), ``barycentrics`` (..., 2)
    (b1, b2) in the hit triangle (zeros for spheres and misses); ``tests`` the number of primitive
    intersection tests the query ran."""

    primitive_id: np.ndarray
    t: np.ndarray
    barycentrics: np.ndarray
    tests: int


def _rays(origins, directions, tmin, tmax):
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    o, d = np.broadcast_arrays(o, d)
    shape = o.shape[:-1]
    o2 = np.ascontiguousarray(o.reshape(-1, 3))
    d2 = np.ascontiguousarray(d.reshape(-1, 3))
    lo = np.ascontiguousarray(np.broadcast_to(np.asarray(tmin, np.float64), shape).reshape(-1))
    hi = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float64), shape).reshape(-1))
    return shape, o2, d2, lo, hi


def _prims(tri_vertices, sphere_centers, sphere_radii):
    tv = np.ascontiguousarray(np.asarray(tri_vertices, np.float64).reshape(-1, 3, 3))
    sc = np.ascontiguousarray(np.asarray(sphere_centers if sphere_centers is not None else np.zeros((0, 3)),
                                         np.float64).reshape(-1, 3))
    sr = np.ascontiguousarray(np.asarray(sphere_radii if sphere_radii is not None else np.zeros(0),
                                         np.float64).reshape(-1))
    if len(sc) != len(sr):
        raise ValueError(f"{len(sc)} sphere centres but {len(sr)} radii")
    return tv, sc, sr


class RayQueries:
    """The queries of a ray acceleration structure (:class:`BVH`, :class:`render3d.grid.UniformGrid`):
    a subclass provides ``_kernel(o, d, tmin, tmax, backface, any_hit, ids, t, b)``, which fills the
    per-ray outputs and returns the number of primitive tests it ran."""

    def _query(self, origins, directions, tmin, tmax, backface, any_hit) -> Hits:
        shape, o, d, lo, hi = _rays(origins, directions, tmin, tmax)
        n = len(o)
        ids = np.empty(n, np.int32)
        t = np.empty(n)
        b = np.empty((n, 2))
        tests = self._kernel(o, d, lo, hi, bool(backface), bool(any_hit), ids, t, b)
        return Hits(ids.reshape(shape), t.reshape(shape), b.reshape(shape + (2,)), int(tests))

    def closest_hit(self, origins, directions, tmin=0.0, tmax=np.inf, *, backface=False) -> Hits:
        """The nearest hit with t in [tmin, tmax] of each ray (exact t ties: lower id)."""
        return self._query(origins, directions, tmin, tmax, backface, False)

    def any_hit(self, origins, directions, tmin=0.0, tmax=np.inf, *, backface=False) -> np.ndarray:
        """Whether each ray hits anything with t in [tmin, tmax] (shadow rays)."""
        return self._query(origins, directions, tmin, tmax, backface, True).primitive_id >= 0


def _pack_nodes(nlo, nhi, first, count) -> np.ndarray:
    """The traversal's node records: (N + 1, 8) float32, 64-byte aligned; record ``i + 1`` is node
    ``i`` (record 0 unused, so that the two children of a node, consecutive records from an even one,
    share one cache line): the box rounded outwards to float32 (``lo`` down, ``hi`` up: it can only
    grow), then as int32 bits the first child's record (interior) or the offset into ``prim_order``
    (leaf), and the leaf's primitive count (0 for interior nodes)."""
    n = len(count)
    raw = np.zeros((n + 1) * 8 + 16, np.float32)
    off = (-raw.ctypes.data % 64) // 4
    rec = raw[off:off + (n + 1) * 8].reshape(n + 1, 8)
    for col, box, toward in ((0, nlo, -np.inf), (3, nhi, np.inf)):
        b32 = box.astype(np.float32)
        moved = (b32.astype(np.float64) > box) if toward < 0 else (b32.astype(np.float64) < box)
        rec[1:, col:col + 3] = np.where(moved, np.nextafter(b32, np.float32(toward)), b32)
    ints = rec.view(np.int32)
    ints[1:, 6] = np.where(count == 0, first + 1, first)
    ints[1:, 7] = count
    return rec


def _leaf_triangles(tv, order) -> np.ndarray:
    """The triangles' corners in leaf order (``prim_order``; zeros where a sphere sits), so that a
    leaf's triangles are read from consecutive memory."""
    out = np.zeros((len(order), 3, 3))
    tri = order < len(tv)
    out[tri] = tv[order[tri]]
    return out


@dataclass(frozen=True, eq=False)
class BVH(RayQueries):
    """A flattened bounding-volume hierarchy (see the module docstring for the arrays).

    The traversal reads ``node_pack`` (:func:`_pack_nodes`: each node's float32 box, rounded
    outwards, with its child or leaf range in one 32-byte record) and ``leaf_triangles`` (the
    triangles in ``prim_order``), both derived from the other arrays."""

    node_lo: np.ndarray
    node_hi: np.ndarray
    node_first: np.ndarray
    node_count: np.ndarray
    prim_order: np.ndarray
    max_depth: int
    tri_vertices: np.ndarray
    sphere_centers: np.ndarray
    sphere_radii: np.ndarray
    node_pack: np.ndarray
    leaf_triangles: np.ndarray

    @property
    def n_triangles(self) -> int:
        return len(self.tri_vertices)

    @property
    def n_primitives(self) -> int:
        return len(self.tri_vertices) + len(self.sphere_radii)

    @property
    def n_nodes(self) -> int:
        return len(self.node_count)

    @property
    def traversal_arrays(self) -> tuple:
        """``(node_pack, its int32 view, prim_order, leaf_triangles, n_triangles, sphere_centers,
        sphere_radii)``: the arguments of the compiled traversal :func:`_closest`."""
        return (self.node_pack, self.node_pack.view(np.int32), self.prim_order, self.leaf_triangles,
                self.n_triangles, self.sphere_centers, self.sphere_radii)

    @classmethod
    def from_flat(cls, flat) -> "BVH":
        """The BVH of a :class:`render3d.flatten.FlatScene`'s triangles and spheres (world space)."""
        return build_bvh(flat.tri_vertices, flat.sphere_centers, flat.sphere_radii)

    def _kernel(self, o, d, lo, hi, backface, any_hit, ids, t, b) -> int:
        # ranges of rays on numba's threads (the traversal holds no lock); each its own stack and count
        arrays = self.traversal_arrays
        counts = []

        def run(a, z):
            tests = np.zeros(1, np.int64)
            _traverse(*arrays, o[a:z], d[a:z], lo[a:z], hi[a:z], backface, any_hit, new_stack(int(self.max_depth)),
                      ids[a:z], t[a:z], b[a:z], tests)
            counts.append(int(tests[0]))

        run_over(len(o), run, smallest=1 << 14)
        return sum(counts)


def build_bvh(tri_vertices, sphere_centers=None, sphere_radii=None, *, leaf_size: int = LEAF_SIZE,
              n_bins: int = N_BINS) -> BVH:
    """Build a :class:`BVH` over triangles (T, 3, 3) and spheres (S, 3) / (S,) by the binned SAH."""
    tv, sc, sr = _prims(tri_vertices, sphere_centers, sphere_radii)
    if np.any(sr < 0):
        raise ValueError("sphere radii must be non-negative")
    lo = np.concatenate([tv.min(axis=1), sc - sr[:, None]]) if len(tv) or len(sc) else np.zeros((0, 3))
    hi = np.concatenate([tv.max(axis=1), sc + sr[:, None]]) if len(tv) or len(sc) else np.zeros((0, 3))
    ok = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1)
    if len(tv):  # NaN corners may hide behind min/max; check the corners themselves
        ok[:len(tv)] &= np.isfinite(tv).all(axis=(1, 2))
    keep = np.flatnonzero(ok).astype(np.int32)
    if len(keep) == 0:
        z = np.zeros((0, 3))
        none = np.zeros(0, np.int32)
        return BVH(z, z.copy(), none, none.copy(), none.copy(), 0, tv, sc, sr, _pack_nodes(z, z, none, none),
                   np.zeros((0, 3, 3)))
    nlo, nhi, first, count, order, depth = _build(np.ascontiguousarray(lo[keep]), np.ascontiguousarray(hi[keep]),
                                                  int(leaf_size), int(n_bins))
    prim_order = np.ascontiguousarray(keep[order])
    return BVH(nlo, nhi, first, count, prim_order, int(depth), tv, sc, sr, _pack_nodes(nlo, nhi, first, count),
               _leaf_triangles(tv, prim_order))


def brute_force_closest_hit(tri_vertices, sphere_centers, sphere_radii, origins, directions, tmin=0.0,
                            tmax=np.inf, *, backface=False) -> Hits:
    """Closest hits by testing every primitive (the same intersection routines; a reference)."""
    tv, sc, sr = _prims(tri_vertices, sphere_centers, sphere_radii)
    shape, o, d, lo, hi = _rays(origins, directions, tmin, tmax)
    n = len(o)
    ids = np.empty(n, np.int32)
    t = np.empty(n)
    b = np.empty((n, 2))
    _brute(tv, sc, sr, o, d, lo, hi, bool(backface), ids, t, b)
    return Hits(ids.reshape(shape), t.reshape(shape), b.reshape(shape + (2,)), n * (len(tv) + len(sr)))


def intersect_triangle(v, origin, direction):
    """Watertight test of one triangle ``v`` (3, 3): ``(t, b1, b2)`` with t NaN on a miss (t may be
    negative: the line's parameter)."""
    t, b1, b2 = _single_triangle(np.ascontiguousarray(v, np.float64), np.asarray(origin, np.float64),
                                 np.asarray(direction, np.float64))
    return float(t), float(b1), float(b2)


def intersect_sphere(center, radius, origin, direction, tmin=0.0) -> float:
    """Nearest t >= tmin of a ray with a sphere, NaN when none."""
    c, o, d = (np.asarray(x, np.float64) for x in (center, origin, direction))
    return float(_sphere_hit(c[0], c[1], c[2], float(radius), o[0], o[1], o[2], d[0], d[1], d[2], float(tmin)))
