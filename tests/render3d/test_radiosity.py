"""Radiosity: form factors against closed forms (both methods), closure and reciprocity, the two
solvers against each other and against the furnace's analytic answer, one-sided emitters, the element
hierarchy, display, bad input, and (optional) the Cornell box against Mitsuba 3's path tracer."""

import dataclasses
import math

import numpy as np
import pytest

from render3d import AreaLight, Camera, Material, Mesh, Scene, flatten, scenes
from render3d import radiosity as R
from render3d.errors import SceneError

SQUARE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
TWO_TRIS = np.array([[0, 1, 2], [0, 2, 3]])

# closed forms (FACTS.md; Howell's catalogue of configuration factors)
F_PARALLEL = 0.19982  # opposed unit squares at distance 1
F_PERPENDICULAR = 0.20004  # unit squares at a right angle sharing an edge


def disc_ff(R_, h):
    return R_ * R_ / (R_ * R_ + h * h)


def quad_mesh(corners, material=0):
    """A one-sided quad mesh (corners counter-clockwise seen from its front)."""
    return Mesh(vertices=np.asarray(corners, float), faces=TWO_TRIS, material=material)


def two_square_scene(kind):
    """Receiver: the unit square at z = 0 facing +z. Emitter: the opposed square at z = 1 facing -z,
    or the square in the x = 0 plane facing +x sharing the edge x = 0, z = 0 ... (perpendicular)."""
    rec = quad_mesh(SQUARE)
    if kind == "parallel":
        em = quad_mesh(SQUARE[::-1] + [0, 0, 1])
    else:
        em = quad_mesh([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]])  # x = 0 plane, normal +x
    cam = Camera.look_at([0.5, 0.5, 3.0], [0.5, 0.5, 0.0])
    return Scene(camera=cam, meshes=(rec, em), materials=(Material(diffuse=0.5),))


def surface_ff(p, F, a, b):
    """Form factor from surface a to surface b of the patch mesh (area-weighted over a's patches)."""
    ia = np.flatnonzero(p.surf == a)
    ib = np.flatnonzero(p.surf == b)
    return float((p.area[ia] * F[np.ix_(ia, ib)].sum(axis=1)).sum() / p.area[ia].sum())


def closed_box(size=1.0, emission=0.0, rho=0.5):
    """The cube [0, size]^3 with six inward-facing walls (one material)."""
    s = size
    P = lambda *c: np.array(c, float) * s  # noqa: E731
    walls = [
        [P(0, 0, 0), P(1, 0, 0), P(1, 1, 0), P(0, 1, 0)],  # z = 0, normal +z
        [P(0, 0, 1), P(0, 1, 1), P(1, 1, 1), P(1, 0, 1)],  # z = 1, normal -z
        [P(0, 0, 0), P(0, 1, 0), P(0, 1, 1), P(0, 0, 1)],  # x = 0, normal +x
        [P(1, 0, 0), P(1, 0, 1), P(1, 1, 1), P(1, 1, 0)],  # x = 1, normal -x
        [P(0, 0, 0), P(0, 0, 1), P(1, 0, 1), P(1, 0, 0)],  # y = 0, normal +y
        [P(0, 1, 0), P(1, 1, 0), P(1, 1, 1), P(0, 1, 1)],  # y = 1, normal -y
    ]
    cam = Camera.look_at(P(0.5, 0.5, 0.9), P(0.5, 0.5, 0.0), fov=100.0, near=1e-3)
    return Scene(camera=cam, meshes=tuple(quad_mesh(w) for w in walls),
                 materials=(Material(diffuse=rho, emission=emission),))


# --------------------------------------------------------------------------- form factors


def test_point_to_disc_closed_form_both_methods():
    """Differential area to a coaxial disc of radius R at height h: R^2 / (R^2 + h^2). The disc is an
    inscribed regular n-gon; it lies between the discs of radius R cos(pi / n) and R, so its own error
    is at most disc_ff(R) - disc_ff(R cos(pi / n)) (stated and checked below 1e-4)."""
    for R_, h, n in [(1.0, 1.0, 720), (0.3, 1.0, 720), (2.0, 0.5, 720)]:
        poly_err = disc_ff(R_, h) - disc_ff(R_ * math.cos(math.pi / n), h)
        assert poly_err < 1e-4
        a = 2 * np.pi * np.arange(n) / n
        poly = np.stack([R_ * np.cos(a), R_ * np.sin(a), np.full(n, h)], axis=1)
        # contour formula: polygon corners at most 10 per call, so sum a triangle fan (exact)
        ff = sum(R.point_polygon_form_factor([0, 0, 0], [0, 0, 1], [[0, 0, h], poly[k], poly[(k + 1) % n]])
                 for k in range(n))
        assert abs(ff - disc_ff(R_, h)) < 1e-3, (R_, h, ff)
        assert abs(ff - disc_ff(R_, h)) <= poly_err + 1e-12
        # hemicube (resolution 256): pixel sampling limits it (measured errors 2e-5 to 1e-4); held to
        # 2e-3. The fan faces -z (towards the point) so that it counts.
        tris = np.stack([np.broadcast_to([0, 0, h], (n, 3)), np.roll(poly, -1, axis=0), poly], axis=1)
        hc = R.hemicube_point_form_factors([0, 0, 0], [0, 0, 1], tris, owner=np.zeros(n, int), resolution=256)
        assert abs(hc[0] - disc_ff(R_, h)) < 2e-3, (R_, h, hc[0])


def test_point_form_factor_clips_to_the_horizon_and_ignores_winding():
    # a square straddling the point's tangent plane: only the half above counts
    full = R.point_polygon_form_factor([0, 0, 0], [0, 0, 1], [[-1, 2, 0], [1, 2, 0], [1, 2, 2], [-1, 2, 2]])
    upper = R.point_polygon_form_factor([0, 0, 0], [0, 0, 1], [[-1, 2, -2], [1, 2, -2], [1, 2, 2], [-1, 2, 2]])
    assert full == pytest.approx(upper, rel=1e-12)
    assert R.point_polygon_form_factor([0, 0, 0], [0, 0, 1], [[-1, 2, -2], [1, 2, -2], [1, 2, -1]]) == 0.0
    sq = np.array([[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)
    assert R.point_polygon_form_factor([0, 0, 0], [0, 0, 1], sq) == pytest.approx(
        R.point_polygon_form_factor([0, 0, 0], [0, 0, 1], sq[::-1]), rel=1e-14)
    with pytest.raises(ValueError, match="finite"):
        R.point_polygon_form_factor([0, 0, np.nan], [0, 0, 1], sq)


def test_area_form_factors_closed_forms_raycast():
    """Area-to-area by the receiver average of the exact point-to-polygon factor (32 x 32 points):
    within 1e-3 of the closed forms, also for the shared-edge case (log-peaked integrand)."""
    par = R.polygon_form_factor(SQUARE, SQUARE[::-1] + [0, 0, 1], samples=32)
    perp = R.polygon_form_factor(SQUARE, np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float), samples=32)
    assert abs(par - F_PARALLEL) < 1e-3, par
    assert abs(perp - F_PERPENDICULAR) < 1e-3, perp
    # the emitter's back: nothing
    assert R.polygon_form_factor(SQUARE, SQUARE + [0, 0, 1], samples=8) == 0.0


@pytest.mark.parametrize("kind,exact", [("parallel", F_PARALLEL), ("perpendicular", F_PERPENDICULAR)])
def test_form_factor_matrix_closed_forms_both_methods(kind, exact):
    """The solver's own matrices on two patched squares (8 x 8 patches each), summed to surface
    factors: ray casting (2 x 2 points, 6 x 6 for near pairs, BVH shadow rays) within 1e-3 (measured
    1.1e-4 and 1.2e-4); the hemicube (resolution 128, one hemicube per patch centre, a point estimate
    for each patch) within 3e-3 (measured 4.9e-4 and 3e-6)."""
    flat = flatten(two_square_scene(kind))
    p = R.build_patches(flat, 128)
    assert p.n_patches == 128 and p.n_surfaces == 2
    F = R.form_factor_matrix(p, flat, "raycast")
    assert abs(surface_ff(p, F, 0, 1) - exact) < 1e-3
    assert abs(surface_ff(p, F, 1, 0) - exact) < 1e-3
    H = R.form_factor_matrix(p, flat, "hemicube", hemicube_resolution=128)
    assert abs(surface_ff(p, H, 0, 1) - exact) < 3e-3
    assert abs(surface_ff(p, H, 1, 0) - exact) < 3e-3


def test_closure_and_reciprocity_in_a_closed_box():
    """Inside a closed box every row of F sums to 1. Ray casting with one receiver point set for all
    emitters (``samples == near_samples``): exactly (1e-9), since the point factors of the six clipped
    walls tile each point's hemisphere. With the default 2 x 2 points for far pairs and 6 x 6 for near
    ones the row mixes two quadratures: within 2e-3 (1.4e-3 measured). A 64-pixel hemicube: within
    1e-3 (1.3e-4 measured).
    Reciprocity A_i F_ij = A_j F_ji: the two sides are estimated independently (receiver sampling), so
    it holds to the sampling error: within 3 % for every pair with F > 1e-3 (1.9 % measured), and 1 %
    summed (0.3 %). The hemicube is one point estimate per patch centre, poor for neighbours (a
    neighbour's factor from a centre differs from its area average): 7 % summed, held to 10 %."""
    flat = flatten(closed_box())
    p = R.build_patches(flat, 150)
    F = R.form_factor_matrix(p, flat, "raycast", samples=3, near_samples=3)
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-9)
    F = R.form_factor_matrix(p, flat, "raycast")
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=2e-3)
    AF = p.area[:, None] * F
    big = F > 1e-3
    rel = np.abs(AF - AF.T)[big] / AF[big]
    assert rel.max() < 0.03, rel.max()
    assert np.abs(AF - AF.T).sum() / AF.sum() < 1e-2
    H = R.form_factor_matrix(p, flat, "hemicube", hemicube_resolution=64)
    np.testing.assert_allclose(H.sum(axis=1), 1.0, atol=1e-3)
    # rows on demand are the same numbers
    rows = [0, 7, 149]
    np.testing.assert_array_equal(R.form_factor_matrix(p, flat, "raycast", rows=rows), F[rows])
    np.testing.assert_array_equal(R.form_factor_matrix(p, flat, "hemicube", rows=rows, hemicube_resolution=64), H[rows])
    AH = p.area[:, None] * H
    assert np.abs(AH - AH.T).sum() / AH.sum() < 0.1


# --------------------------------------------------------------------------- solvers


def test_furnace_gives_E_over_one_minus_rho_and_needs_no_refinement():
    """A closed box of uniform exitance E = pi L_e and reflectance rho: B = E / (1 - rho) on every
    patch, both solvers (ray casting with one point set, so rows sum to 1 exactly; see the closure
    test); the uniform answer triggers no adaptive split (the mesh stays initial)."""
    L_e, rho = 0.7, 0.6
    scene = closed_box(emission=L_e, rho=rho)
    exact = np.pi * L_e / (1 - rho)
    for solver in ("gauss-seidel", "progressive"):
        sol = R.solve_radiosity(scene, max_patches=400, initial_patches=96, solver=solver, tol=1e-12,
                                 samples=3, near_samples=3)
        np.testing.assert_allclose(sol.B, exact, rtol=1e-8)
        assert sol.patch_counts == (96,) and sol.rounds == 0
    sol = R.solve_radiosity(scene, max_patches=96, form_factors="hemicube", hemicube_resolution=64, tol=1e-10)
    np.testing.assert_allclose(sol.B, exact, rtol=2e-2)  # the hemicube's closure error, amplified by 1/(1-rho)
    img, _ = R.render_radiosity(R.solve_radiosity(scene, max_patches=96, tol=1e-12, samples=2, near_samples=2), 16, 16)
    np.testing.assert_allclose(img, exact / np.pi, rtol=1e-6)  # radiance B / pi everywhere


def tetrahedron(emission=(1.0, 1.0, 1.0, 1.0), rho=0.5):
    """The closed tetrahedron (0,0,0), (1,0,0), (0,1,0), (0,0,1) with inward faces, face k emitting
    ``emission[k]``: triangle surfaces (no parallelograms)."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    faces = [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]]
    mats = tuple(Material(diffuse=rho, emission=e) for e in emission)
    meshes = tuple(Mesh(vertices=V, faces=[f], material=k) for k, f in enumerate(faces))
    c = V.mean(axis=0)
    return Scene(camera=Camera.look_at(c + 0.01, [0, 0, 0], near=1e-4), meshes=meshes, materials=mats)


def test_triangle_surfaces_furnace_closure_and_splits():
    """Triangle surfaces (4-split elements, k^2 sub-triangle sample points): in a closed tetrahedron
    rows sum to 1 (exactly with one point set; 1e-3 with the default mixed sets and the hemicube),
    the furnace gives E / (1 - rho); with one emitting face the adaptive splits are 4-splits that
    tile their parents, and the two solvers agree."""
    scene = tetrahedron()
    flat = flatten(scene)
    p = R.build_patches(flat, 64)
    assert p.n_surfaces == 4 and (p.surf_kind == 0).all() and p.n_patches == 64
    F = R.form_factor_matrix(p, flat, "raycast", samples=3, near_samples=3)
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(R.form_factor_matrix(p, flat, "raycast").sum(axis=1), 1.0, atol=1e-3)
    np.testing.assert_allclose(R.form_factor_matrix(p, flat, "hemicube").sum(axis=1), 1.0, atol=1e-3)
    sol = R.solve_radiosity(scene, max_patches=256, initial_patches=64, samples=3, near_samples=3, tol=1e-12)
    assert sol.patch_counts == (64,)
    np.testing.assert_allclose(sol.B, np.pi / (1 - 0.5), rtol=1e-9)
    one = tetrahedron(emission=(1.0, 0.0, 0.0, 0.0))
    gs = R.solve_radiosity(one, max_patches=400, initial_patches=16, solver="gauss-seidel", tol=1e-12)
    q = gs.patches
    assert gs.rounds >= 1 and 16 < gs.n_patches <= 400
    split = np.flatnonzero(q.elem_child >= 0)
    kids = q.elem_child[split][:, None] + np.arange(4)
    assert (q.elem_parent[kids] == split[:, None]).all()
    st = q.elem_st
    def area(e):
        (a, b), (c, d) = np.moveaxis(st[e, 1] - st[e, 0], -1, 0), np.moveaxis(st[e, 2] - st[e, 0], -1, 0)
        return 0.5 * np.abs(a * d - b * c)

    np.testing.assert_allclose(area(kids).sum(axis=1), area(split), rtol=1e-12)
    # (solve_radiosity with each solver may refine differently where symmetric patches tie; compare
    # the solvers on the same matrix)
    B = R.progressive_refinement(gs.F, q.rho, q.E, q.area, tol=1e-13)[0]
    np.testing.assert_allclose(B, gs.B, rtol=1e-8, atol=1e-10)


def test_furnace_with_a_block_on_the_floor_exposed_points():
    """Furnace (uniform E and rho) with a closed block standing on the floor: every exposed point still
    sees uniform radiosity, so B = E / (1 - rho) on every patch that is not wholly buried. Floor
    patches straddling the block's outline average their rows over exposed points only
    (``exposed_only``, default): within 3 % (one binary shadow ray per point and patch; 0.5 %
    measured). Without it they count their buried points as receiving nothing and come out darker
    (by 10 % or more: about their buried fraction times rho / (1 - rho))."""
    L_e, rho = 0.5, 0.5
    box = closed_box(emission=L_e, rho=rho)
    # a block [0.3, 0.7] x [0, 0.4] x [0.3, 0.7] standing on the floor y = 0 (outward faces)
    lo, hi = np.array([0.3, 0.0, 0.3]), np.array([0.7, 0.4, 0.7])
    V = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1],
                   lo[2] if i & 4 == 0 else hi[2]] for i in range(8)])
    faces = [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5],
             [0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3]]
    block = Mesh(vertices=V, faces=faces)
    cen = V.mean(axis=0)
    tri = V[np.array(faces)]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", nrm, tri.mean(axis=1) - cen) > 0).all()  # outward
    scene = dataclasses.replace(box, meshes=box.meshes + (block,))
    exact = np.pi * L_e / (1 - rho)
    sol = R.solve_radiosity(scene, max_patches=150, max_rounds=0, initial_patches=150, tol=1e-12)
    buried = ~(sol.F.sum(axis=1) > 0)
    p = sol.patches
    floor = p.surf == 4  # the y = 0 wall
    straddle = floor & ~buried & (np.abs(p.centre[:, [0, 2]] - 0.5).max(axis=1) < 0.2 + p.radius)
    assert buried.any() and straddle.sum() >= 4
    np.testing.assert_allclose(sol.B[~buried], exact, rtol=0.03)
    old = R.solve_radiosity(scene, max_patches=150, max_rounds=0, initial_patches=150, tol=1e-12, exposed_only=False)
    assert (old.B[straddle] < 0.9 * exact).any()


def test_progressive_equals_gauss_seidel_at_convergence_and_the_ambient_term():
    flat = flatten(scenes.load("cornell-box"))
    gs = R.solve_radiosity(flat, max_patches=300, max_rounds=0, initial_patches=300, solver="gauss-seidel", tol=1e-12)
    pr = R.solve_radiosity(flat, max_patches=300, max_rounds=0, initial_patches=300, solver="progressive", tol=1e-12)
    ja = R.solve_radiosity(flat, max_patches=300, max_rounds=0, initial_patches=300, solver="jacobi", tol=1e-12)
    assert gs.n_patches == pr.n_patches
    np.testing.assert_allclose(pr.B, gs.B, rtol=1e-8, atol=1e-9 * gs.B.max())
    np.testing.assert_allclose(ja.B, gs.B, rtol=1e-8, atol=1e-9 * gs.B.max())
    assert 1 < gs.iterations < ja.iterations  # Gauss-Seidel converges in fewer sweeps than Jacobi
    assert pr.iterations > gs.n_patches  # shots
    # the ambient term: after a few shots, B + rho * ambient holds the converged energy better than B
    # (the Cornell box is open at the front, so the ambient estimate overshoots; in a closed box
    # with one emitting wall it is far closer)
    total = lambda X, p: float((X * p.area[:, None]).sum())  # noqa: E731
    p = pr.patches
    B, dB, shots, rem, amb = R.progressive_refinement(pr.F, p.rho, p.E, p.area, tol=0.0, max_shots=20)
    assert shots == 20 and 0 < rem < 1 and (amb > 0).all()
    assert abs(total(B + p.rho * amb, p) - total(gs.B, p)) < abs(total(B, p) - total(gs.B, p))
    # ... and a partly converged solve displays with it (render_radiosity(ambient=True), the default)
    part = R.solve_radiosity(flat, max_patches=300, max_rounds=0, initial_patches=300, solver="progressive", tol=0.3)
    assert part.residual <= 0.3 and (part.ambient > 0).all() and part.iterations < pr.iterations
    conv = R.render_radiosity(gs, 32, 32)[0].mean()
    with_amb = R.render_radiosity(part, 32, 32)[0].mean()
    without = R.render_radiosity(part, 32, 32, ambient=False)[0].mean()
    assert without < conv and abs(with_amb - conv) < abs(without - conv)
    box = closed_box(rho=0.6)
    lit = Material(diffuse=0.6, emission=1.0)
    box = dataclasses.replace(box, materials=box.materials + (lit,),
                              meshes=(dataclasses.replace(box.meshes[0], material=1),) + box.meshes[1:])
    conv = R.solve_radiosity(box, max_patches=54, solver="gauss-seidel", tol=1e-12)
    q = conv.patches
    B, dB, shots, rem, amb = R.progressive_refinement(conv.F, q.rho, q.E, q.area, tol=0.0, max_shots=20)
    assert abs(total(B + q.rho * amb, q) - total(conv.B, q)) < 0.1 * abs(total(B, q) - total(conv.B, q))
    # parts: B = E + B_direct + B_indirect, B_direct = rho F E
    np.testing.assert_allclose(gs.E + gs.B_direct + gs.B_indirect, gs.B)
    np.testing.assert_allclose(gs.B_direct, p.rho * (gs.F @ p.E))
    assert (gs.B_indirect >= -1e-9 * gs.B.max()).all()


def test_one_sided_emitter_lights_nothing_behind_it():
    """A one-sided light at z = 0 facing +z; a square in front (z = 1, facing it) is lit, a square
    behind (z = -1, facing the light's back) gets exactly nothing, with either form-factor method."""
    light = AreaLight.rectangle([-0.5, -0.5, 0.0], [1, 0, 0], [0, 1, 0], radiance=5.0, one_sided=True)
    front = quad_mesh(np.array([[-1, -1, 1], [-1, 1, 1], [1, 1, 1], [1, -1, 1]], float))  # normal -z
    behind = quad_mesh(np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1]], float))  # normal +z
    scene = Scene(camera=Camera.look_at([0, -3, 0.2], [0, 0, 0], up=[0, 0, 1]), meshes=(front, behind),
                  lights=(light,), materials=(Material(diffuse=0.5),))
    assert abs(light.normal @ [0, 0, 1] - 1) < 1e-12
    for method in ("raycast", "hemicube"):
        sol = R.solve_radiosity(scene, max_patches=60, form_factors=method, max_rounds=1)
        p = sol.patches
        src = flatten(scene).tri_source[p.surf_tris[p.surf, 0]]
        em = p.surf_light[p.surf] >= 0
        assert (sol.F[np.ix_(src == 0, em)].sum(axis=1) > 0.1).all()
        assert (sol.F[np.ix_(src == 1, em)] == 0).all()  # its back is black: no form factor at all
        assert (sol.B_direct[src == 0] > 0).all()
        assert (sol.B_direct[src == 1] == 0).all()  # (it does get light the front square reflects)
    # two-sided: now the square behind is lit too
    two = dataclasses.replace(light, one_sided=False)
    sol = R.solve_radiosity(dataclasses.replace(scene, lights=(two,)), max_patches=60)
    src = flatten(scene).tri_source[sol.patches.surf_tris[sol.patches.surf, 0]]
    assert (sol.B_direct[src == 1] > 0).all()


def test_hierarchy_adaptive_subdivision_and_budget():
    flat = flatten(scenes.load("cornell-box"))
    sol = R.solve_radiosity(flat, max_patches=400, solver="gauss-seidel")
    p = sol.patches
    assert p.n_surfaces == 18  # 5 walls, 2 x 6 box faces, the light
    assert sol.n_patches <= 400 and sol.rounds >= 1 and sol.patch_counts[0] <= 100 < sol.n_patches
    # leaves tile every surface; children tile their parent
    surf_area = np.linalg.norm(np.cross(p.surf_e1, p.surf_e2), axis=1) * np.where(p.surf_kind == 1, 1.0, 0.5)
    np.testing.assert_allclose(np.bincount(p.surf, weights=p.area, minlength=p.n_surfaces), surf_area, rtol=1e-12)
    split = np.flatnonzero(p.elem_child >= 0)
    assert len(split) > 0
    assert (p.elem_parent[p.elem_child[split]] == split).all()
    assert (p.elem_level[p.elem_child[split]] == p.elem_level[split] + 1).all()
    # splits went where radiosity changes fast: the floor (shadows) gets more patches than the ceiling
    names = [flat.describe(int(t)) for t in p.surf_tris[:, 0]]
    floor, ceiling = names.index("meshes[0].faces[0]"), names.index("meshes[1].faces[0]")
    assert (p.surf == floor).sum() > (p.surf == ceiling).sum()


def test_render_radiosity_outputs():
    flat = flatten(scenes.load("cornell-box"))
    sol = R.solve_radiosity(flat, max_patches=200)
    img, buf = R.render_radiosity(sol, 32, 24)
    assert img.shape == (24, 32, 3) and img.dtype == np.float32
    assert buf.primitive_id.shape == (24, 32) and (buf.primitive_id >= 0).any()
    assert np.isfinite(img).all() and (img >= 0).all()
    assert (img[buf.primitive_id < 0] == 0).all()
    # the light shows its emitted radiance (plus a little reflected light)
    light = flat.prim_light[np.maximum(buf.primitive_id, 0)] >= 0
    light &= buf.primitive_id >= 0
    assert light.any()
    np.testing.assert_allclose(img[light].max(axis=0), flat.area_rgb[0], rtol=0.05)
    # the parts add up (with the linear "average" corners; "fit" clamps, which is not additive)
    d, _ = R.render_radiosity(sol, 32, 24, part="direct", vertex_mode="average")
    i, _ = R.render_radiosity(sol, 32, 24, part="indirect", vertex_mode="average")
    a, _ = R.render_radiosity(sol, 32, 24, vertex_mode="average")
    np.testing.assert_allclose(d + i, a, rtol=1e-5, atol=1e-6)
    # constant patches: each pixel shows its patch's B / pi exactly
    f, _ = R.render_radiosity(sol, 32, 24, vertex_mode="flat", ambient=False)
    vals = np.unique(f[buf.primitive_id >= 0].round(5), axis=0)
    assert len(vals) <= sol.n_patches
    with pytest.raises(ValueError, match="vertex mode: expected one of average, fit, flat, got 'smooth'"):
        R.render_radiosity(sol, 8, 8, vertex_mode="smooth")
    assert np.abs(a - img).max() > 0


# --------------------------------------------------------------------------- bad input


def test_bad_input_names_the_problem():
    scene = scenes.load("cornell-box")
    with pytest.raises(ValueError, match=r"max_patches \(10\) must be at least the number of surfaces \(at least 18 for the scene's 36 tri"):
        R.solve_radiosity(scene, max_patches=10)
    with pytest.raises(ValueError, match="tol"):
        R.solve_radiosity(scene, tol=float("nan"))
    with pytest.raises(ValueError, match="refine_threshold"):
        R.solve_radiosity(scene, refine_threshold=float("nan"))
    with pytest.raises(ValueError, match="solver: expected one of progressive, gauss-seidel, jacobi, got 'newton'"):
        R.solve_radiosity(scene, solver="newton")
    with pytest.raises(ValueError, match="form_factors: expected one of raycast, hemicube, got 'monte-carlo'"):
        R.solve_radiosity(scene, form_factors="monte-carlo")
    with pytest.raises(ValueError, match="hemicube_resolution"):
        R.solve_radiosity(scene, form_factors="hemicube", hemicube_resolution=33)
    with pytest.raises(ValueError, match="max_patches"):
        R.solve_radiosity(scene, max_patches=10**9)
    flat = flatten(scene)
    tv = flat.tri_vertices.copy()
    tv[3, 1, 2] = np.nan
    with pytest.raises(SceneError, match=r"meshes\[1\].faces\[1\].*non-finite"):
        R.solve_radiosity(dataclasses.replace(flat, tri_vertices=tv))
    with pytest.raises(SceneError, match="sphere"):
        R.solve_radiosity(scenes.load("random-spheres", n=3))
    with pytest.raises(TypeError):
        R.solve_radiosity("cornell-box")
    from render3d import PointLight
    from render3d.errors import SceneWarning
    with pytest.warns(SceneWarning, match="ignores 1 point/directional light"):
        R.solve_radiosity(dataclasses.replace(scene, lights=scene.lights + (PointLight(position=[0, 0.5, 0]),)),
                          max_patches=50, max_rounds=0)
    sol = R.solve_radiosity(scene, max_patches=100, max_rounds=0)
    with pytest.raises(ValueError, match="supersample"):
        R.render_radiosity(sol, 8, 8, supersample=0)
    with pytest.raises(ValueError, match="part"):
        R.render_radiosity(sol, 8, 8, part="specular")


# --------------------------------------------------------------------------- Mitsuba 3


def test_cornell_box_against_mitsuba_path_tracer():
    """Relative RMSE of luminance, ``sqrt(mean((Y - Y_ref)^2)) / mean(Y_ref)`` over the pixels that see
    geometry (the light and 2 pixels around it excluded; the definition of
    ``benchmarks.raytrace_mitsuba``), against Mitsuba 3's ``path`` integrator with ``max_depth=-1`` on
    the scene built from ``mi.cornell_box()`` (box pixel filter, like our 3 x 3 supersampled box
    average). Test size: 64 x 64 at 512 spp (Mitsuba's own noise about 4 % here) and 2,000 patches:
    6.5 % measured (5.3 % against 4096 spp); held to 8 %. At 256 x 256 against 4096 spp: 4.5 % (see
    ``benchmarks/radiosity_mitsuba.py``)."""
    pytest.importorskip("mitsuba", reason="Mitsuba 3 is an optional reference peer (pip install mitsuba)")
    from benchmarks.mitsuba_ref import LUMA, comparison_mask, mitsuba_cornell, rel_rmse

    ref = mitsuba_cornell(64, 512, "path", seed=1)
    flat = flatten(scenes.load("cornell-box"))
    sol = R.solve_radiosity(flat, max_patches=2000)
    assert sol.n_patches <= 2000
    img, buf = R.render_radiosity(sol, 64, 64, supersample=3)
    mask = comparison_mask(flat, buf.primitive_id)
    y, yr = img[mask] @ LUMA, ref[mask] @ LUMA
    err = rel_rmse(img, ref, mask)
    assert err < 0.08, err
    assert abs(y.mean() / yr.mean() - 1) < 0.02  # no bias in the mean (1.004 measured)
