"""The BVH and the robust intersection routines: agreement with brute force and with an independent
Moller-Trumbore reference, watertight shared edges and vertices (exactly one hit), degenerate and
NaN triangles, axis-parallel rays, spheres, any-hit."""

import numpy as np
import pytest

from render3d.accel import LEAF_SIZE, build_bvh, brute_force_closest_hit, intersect_sphere, intersect_triangle
from render3d.loaders import cube_mesh_arrays
from render3d.scenes.side_light import icosphere


def random_triangles(n, rng, spread=1.0, size=0.15):
    c = rng.uniform(-spread, spread, (n, 1, 3))
    return c + rng.normal(0.0, size, (n, 3, 3))


def moller_trumbore(tv, o, d):
    """Independent numpy reference: nearest hit (t > 0) of each ray, float64."""
    best = np.full(len(o), np.inf)
    pid = np.full(len(o), -1)
    for k, (v0, v1, v2) in enumerate(tv):
        e1, e2 = v1 - v0, v2 - v0
        p = np.cross(d, e2)
        det = p @ e1
        ok = np.abs(det) > 1e-300
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = o - v0
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = np.einsum("ij,ij->i", d, q) * inv
        t = (q @ e2) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t < best)
        best[hit], pid[hit] = t[hit], k
    return pid, best


def test_bvh_structure_is_a_valid_sah_tree():
    rng = np.random.default_rng(0)
    tv = random_triangles(3000, rng)
    bvh = build_bvh(tv)
    assert bvh.n_nodes <= 2 * len(tv) - 1
    leaves = bvh.node_count > 0
    assert bvh.node_count[leaves].max() <= LEAF_SIZE
    assert bvh.node_count.sum() == len(tv)
    assert sorted(bvh.prim_order.tolist()) == list(range(len(tv)))
    # every child lies inside its parent, every leaf primitive inside its leaf
    inner = np.flatnonzero(~leaves)
    for c in (bvh.node_first[inner], bvh.node_first[inner] + 1):
        assert np.all(bvh.node_lo[c] >= bvh.node_lo[inner]) and np.all(bvh.node_hi[c] <= bvh.node_hi[inner])
    for n in np.flatnonzero(leaves):
        p = bvh.prim_order[bvh.node_first[n]:bvh.node_first[n] + bvh.node_count[n]]
        assert np.all(tv[p].min(axis=1) >= bvh.node_lo[n]) and np.all(tv[p].max(axis=1) <= bvh.node_hi[n])
    assert bvh.max_depth < 40
    # the traversal's packed records: float32 boxes that contain the float64 ones (rounded outwards,
    # at most one float32 step), children in record pairs from an even record (one 64-byte line)
    rec = bvh.node_pack
    assert rec.dtype == np.float32 and rec.shape == (bvh.n_nodes + 1, 8) and rec.ctypes.data % 64 == 0
    box_lo, box_hi = rec[1:, :3].astype(np.float64), rec[1:, 3:6].astype(np.float64)
    assert np.all(box_lo <= bvh.node_lo) and np.all(box_hi >= bvh.node_hi)
    step = np.spacing(np.abs(bvh.node_lo).astype(np.float32)).astype(np.float64)
    assert np.all(bvh.node_lo - box_lo <= step)
    ints = rec.view(np.int32)[1:]
    assert np.array_equal(ints[:, 7], bvh.node_count)
    assert np.array_equal(ints[inner, 6], bvh.node_first[inner] + 1) and np.all(ints[inner, 6] % 2 == 0)
    assert np.array_equal(ints[leaves, 6], bvh.node_first[leaves])
    assert np.array_equal(bvh.leaf_triangles, tv[bvh.prim_order])


def test_closest_hit_matches_brute_force_and_moller_trumbore_on_20000_random_rays():
    rng = np.random.default_rng(42)
    tv = random_triangles(400, rng)
    n = 20_000
    o = rng.uniform(-2.0, 2.0, (n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    h = build_bvh(tv).closest_hit(o, d)
    bf = brute_force_closest_hit(tv, None, None, o, d)
    # same routines, same tie rule (equal t: lower id): identical answers
    assert np.array_equal(h.primitive_id, bf.primitive_id)
    assert np.array_equal(h.t, bf.t)
    hit_rate = (h.primitive_id >= 0).mean()
    assert 0.1 < hit_rate < 0.9
    # far fewer tests than brute force's n x T
    assert h.tests < 0.1 * n * len(tv)
    ref_id, ref_t = moller_trumbore(tv, o, d)
    same = h.primitive_id == ref_id
    assert same.mean() >= 0.9999, f"{(~same).sum()} of {n} rays differ"
    both = same & (ref_id >= 0)
    np.testing.assert_allclose(h.t[both], ref_t[both], rtol=1e-5)
    # ties: rays whose two nearest hits coincide in t would be decided by id; none occur here
    assert (~same).sum() <= 2


def cube_grid(k=4):
    """The cube [-1, 1]^3 with each face split into k x k quads (2 triangles each), outward winding."""
    tris = []
    g = np.linspace(-1.0, 1.0, k + 1)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            a, b = (axis + 1) % 3, (axis + 2) % 3
            for i in range(k):
                for j in range(k):
                    q = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[axis], p[a], p[b] = sign, g[i + di], g[j + dj]
                        q.append(p)
                    q = np.array(q)
                    t1, t2 = q[[0, 1, 2]], q[[0, 2, 3]]
                    for t in (t1, t2):
                        nrm = np.cross(t[1] - t[0], t[2] - t[0])
                        if nrm[axis] * sign < 0:
                            t = t[[0, 2, 1]]
                        tris.append(t)
    return np.array(tris)


def front_hits(tv, o, d):
    """Number of front-facing triangles (d . N < 0) the ray hits (t > 0), by the single-triangle test."""
    n = 0
    for v in tv:
        if np.dot(np.cross(v[1] - v[0], v[2] - v[0]), d) >= 0:
            continue
        t, _, _ = intersect_triangle(v, o, d)
        if t > 0:
            n += 1
    return n


def test_rays_exactly_through_shared_edges_and_vertices_hit_exactly_one_triangle():
    """Axis-parallel rays onto a tessellated cube whose corners are dyadic: ray origins on a 1/8 grid
    pass exactly through vertices, grid edges and the quads' diagonals, so edge functions are exactly
    0 and only the tie rule decides. Every ray hits exactly one front-facing triangle."""
    tv = cube_grid(4)
    bvh = build_bvh(tv)
    g = np.arange(-7, 8) / 8.0  # open interval (-1, 1): no grazing of the silhouette
    x, y = np.meshgrid(g, g)
    ties = 0
    for axis in range(3):
        for sign in (-1.0, 1.0):
            a, b = (axis + 1) % 3, (axis + 2) % 3
            o = np.zeros((x.size, 3))
            o[:, axis], o[:, a], o[:, b] = 5.0 * sign, x.ravel(), y.ravel()
            d = np.zeros(3)
            d[axis] = -sign
            nrm = np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
            facing = tv[nrm @ d < 0]  # the others are back-facing or edge-on to these rays
            for r in range(len(o)):
                assert front_hits(facing, o[r], d) == 1, (o[r], d)
            h = bvh.closest_hit(o, d)
            assert np.all(h.primitive_id >= 0)
            np.testing.assert_array_equal(h.t, 4.0)
            on_edge = (np.abs(x.ravel() * 2) % 1 == 0) | (np.abs(y.ravel() * 2) % 1 == 0) | \
                      (((x.ravel() - y.ravel()) * 2) % 1 == 0)
            ties += on_edge.sum()
    assert ties > 300  # many of these rays really are exact ties


def test_rays_at_vertices_and_edges_of_a_tessellated_sphere_never_leak():
    """Perspective rays from random eyes aimed at every vertex and at points on every edge of a closed
    icosphere: each hits exactly one front-facing triangle (no leak, no double hit), and the BVH's
    closest hit is at the aimed point."""
    rng = np.random.default_rng(3)
    vtx, faces = icosphere(2)
    tv = vtx[faces]
    bvh = build_bvh(tv)
    edges = {tuple(sorted((f[i], f[(i + 1) % 3]))) for f in faces for i in range(3)}
    targets = [vtx[i] for i in range(len(vtx))]
    targets += [vtx[i] + s * (vtx[j] - vtx[i]) for i, j in sorted(edges) for s in (0.5, 0.3)]
    targets = np.array(targets)
    normals = np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    checked = 0
    for p in targets:
        eye = p / np.linalg.norm(p) * 4.0 + rng.normal(0, 0.8, 3)
        d = p - eye
        d /= np.linalg.norm(d)
        # only where every face touching the point faces the eye (not a silhouette)
        near = np.abs(np.linalg.norm(tv - p, axis=2)).min(axis=1) < 0.5
        if np.any(normals[near] @ d > -0.05 * np.linalg.norm(normals[near], axis=1)):
            continue
        assert front_hits(tv[near], eye, d) == 1
        h = bvh.closest_hit(eye, d)
        assert h.primitive_id >= 0
        np.testing.assert_allclose(eye + h.t * d, p, atol=1e-9)
        checked += 1
    assert checked > 200


def test_degenerate_and_nan_triangles_never_hit():
    o, d = np.array([0.2, 0.2, 5.0]), np.array([0.0, 0.0, -1.0])
    good = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    collinear = np.array([[0, 0, 1], [1, 1, 1], [2, 2, 1]], float)
    repeated = np.array([[0, 0, 2], [0, 0, 2], [1, 1, 2]], float)
    point = np.array([[0.2, 0.2, 3]] * 3, float)
    nan = np.array([[np.nan, 0, 3], [1, 0, 3], [0, 1, 3]], float)
    nan_z = np.array([[0, 0, np.nan], [1, 0, 3], [0, 1, 3]], float)
    inf = np.array([[-np.inf, -1, 3], [1, -1, 3], [0, 1, 3]], float)
    for v in (collinear, repeated, point, nan, nan_z, inf):
        assert np.isnan(intersect_triangle(v, o, d)[0])
    tv = np.array([collinear, repeated, point, nan, nan_z, inf, good])
    bvh = build_bvh(tv)
    rng = np.random.default_rng(5)
    oo = np.column_stack([rng.uniform(-1, 2, 2000), rng.uniform(-1, 2, 2000), np.full(2000, 5.0)])
    dd = np.column_stack([rng.normal(0, 0.05, 2000), rng.normal(0, 0.05, 2000), -np.ones(2000)])
    h = bvh.closest_hit(oo, dd)
    assert set(np.unique(h.primitive_id)) <= {-1, 6}
    assert bvh.closest_hit(o, d).primitive_id == 6
    # rays with a non-finite origin or direction coordinate hit nothing, as in brute force
    bad_o = np.array([[np.nan, 0.2, 5.0], [0.2, 0.2, np.inf], [0.2, 0.2, 5.0], [0.2, 0.2, 5.0]])
    bad_d = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [np.nan, 0.0, -1.0], [0.0, -np.inf, -1.0]])
    h = bvh.closest_hit(bad_o, bad_d)
    assert np.all(h.primitive_id == -1) and np.all(np.isinf(h.t))
    assert np.array_equal(brute_force_closest_hit(tv, None, None, bad_o, bad_d).primitive_id, h.primitive_id)
    assert not bvh.any_hit(bad_o, bad_d).any()


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_axis_parallel_rays(axis, sign):
    """Rays along each axis (two zero direction components) onto the closed unit cube: the hit is on
    the face they enter, at the exact distance; rays beside the cube, or whose origin lies exactly on a
    box plane, miss or hit as they should."""
    v, f, _ = cube_mesh_arrays()
    tv = np.asarray(v, float)[np.asarray(f)]
    lo, hi = tv.min(axis=(0, 1)), tv.max(axis=(0, 1))
    bvh = build_bvh(tv)
    rng = np.random.default_rng(axis * 2 + int(sign > 0))
    a, b = (axis + 1) % 3, (axis + 2) % 3
    n = 500
    o = np.zeros((n, 3))
    o[:, axis] = -sign * 3.0
    o[:, a] = rng.uniform(-1.5, 1.5, n)
    o[:, b] = rng.uniform(-1.5, 1.5, n)
    o[:4, a] = [lo[a], hi[a], 0.3, 0.3]  # origins exactly on the box's planes
    o[:4, b] = [0.3, 0.3, lo[b], hi[b]]
    d = np.zeros(3)
    d[axis] = sign
    h = bvh.closest_hit(o, d)
    bf = brute_force_closest_hit(tv, None, None, o, d)
    assert np.array_equal(h.primitive_id, bf.primitive_id)
    inside = (o[:, a] > lo[a]) & (o[:, a] < hi[a]) & (o[:, b] > lo[b]) & (o[:, b] < hi[b])
    assert np.all(h.primitive_id[inside] >= 0)
    outside = (o[:, a] < lo[a]) | (o[:, a] > hi[a]) | (o[:, b] < lo[b]) | (o[:, b] > hi[b])
    assert np.all(h.primitive_id[outside] == -1)
    entry = lo[axis] if sign > 0 else hi[axis]
    np.testing.assert_allclose(h.t[inside], np.abs(entry - o[inside, axis]), rtol=1e-12)
    # and the BVH agrees with brute force on the rays exactly on the box planes
    assert np.array_equal(h.primitive_id[:4], bf.primitive_id[:4])


def test_spheres_any_hit_and_t_range():
    rng = np.random.default_rng(8)
    sc = rng.uniform(-3, 3, (60, 3))
    sr = rng.uniform(0.05, 0.5, 60)
    tv = random_triangles(100, rng, spread=3.0, size=0.3)
    bvh = build_bvh(tv, sc, sr)
    n = 5000
    o = rng.uniform(-5, 5, (n, 3))
    d = rng.normal(size=(n, 3))
    h = bvh.closest_hit(o, d)
    bf = brute_force_closest_hit(tv, sc, sr, o, d)
    assert np.array_equal(h.primitive_id, bf.primitive_id)
    assert np.any(h.primitive_id >= len(tv))
    s = h.primitive_id >= len(tv)
    c = sc[h.primitive_id[s] - len(tv)]
    p = o[s] + h.t[s, None] * d[s]
    np.testing.assert_allclose(np.linalg.norm(p - c, axis=1), sr[h.primitive_id[s] - len(tv)], rtol=1e-9)
    # any-hit agrees with closest-hit on whether something lies within tmax
    tmax = rng.uniform(0.1, 3.0, n)
    anyh = bvh.any_hit(o, d, 0.0, tmax)
    assert np.array_equal(anyh, h.t <= tmax)
    # tmin skips the nearest hit: the next one is farther
    h2 = bvh.closest_hit(o[s], d[s], h.t[s] * (1 + 1e-9))
    assert np.all(h2.t > h.t[s])
    # a ray starting inside a sphere hits its far side
    t = intersect_sphere([0, 0, 0], 2.0, [0.5, 0, 0], [1.0, 0, 0])
    assert t == pytest.approx(1.5)
    # a tiny sphere far away is still hit accurately
    t = intersect_sphere([1e4, 0, 0], 1e-3, [0, 0, 0], [1.0, 0, 0])
    assert t == pytest.approx(1e4 - 1e-3, rel=1e-12)


def test_empty_bvh_and_backface_culling():
    empty = build_bvh(np.zeros((0, 3, 3)))
    assert empty.closest_hit([0, 0, 0], [0, 0, 1]).primitive_id == -1
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)  # normal +z
    bvh = build_bvh(tri)
    assert bvh.closest_hit([0.2, 0.2, 1], [0, 0, -1], backface=True).primitive_id == 0
    assert bvh.closest_hit([0.2, 0.2, -1], [0, 0, 1], backface=True).primitive_id == -1
    assert bvh.closest_hit([0.2, 0.2, -1], [0, 0, 1]).primitive_id == 0
