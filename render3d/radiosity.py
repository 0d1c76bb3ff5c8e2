"""Radiosity: diffuse global illumination over patches of the flattened scene.

Conventions and units
---------------------
Radiometric throughout. A patch's **radiosity** B (W/m^2, linear RGB) is the light leaving its front
side per unit area; its **exitance** E = pi L_e (L_e the emitted radiance of an area light or of a
material's ``emission``); its **reflectance** rho is the material's ``diffuse`` (k_d, RGB). The
radiosity equation is ``B_i = E_i + rho_i sum_j F_ij B_j`` with F_ij the form factor *from* patch i
*to* patch j (the fraction of the light leaving i, uniformly diffuse, that arrives at j; so
``A_i F_ij = A_j F_ji``). The displayed radiance of a diffuse patch is B / pi (an emitter's includes
its emitted radiance L_e = E / pi).

Every surface is **one-sided**: it receives and emits only on the side of its winding normal
(``(v1 - v0) x (v2 - v0)``, the side Mitsuba's one-sided ``diffuse`` BSDF reflects on); its back is
black and opaque. So a patch behind a one-sided emitter gets nothing from it, and a hemicube pixel or
a ray that sees an emitter's back sees black. A rectangle area light with ``one_sided=False`` gets a
second, reversed copy of its surface that emits (and reflects) on the back. Spheres are not meshed
(a :class:`render3d.errors.SceneError` says so); point and directional lights carry no area and are
left out (a :class:`render3d.errors.SceneWarning` says how many).

Surfaces, patches and the element hierarchy
-------------------------------------------
A **surface** is one triangle of the flat scene, or two triangles of the same source that share an
edge and together form a planar parallelogram (the walls, box faces and lights of the Cornell box).
Each has a parametrisation ``p(s, t) = o + s e1 + t e2`` with ``e1 x e2`` along its normal: a
parallelogram over ``[0, 1]^2``, a triangle over ``s, t >= 0, s + t <= 1``. **Elements** live in that
parameter domain: parallelograms are cut into an initial ``nu x nv`` grid (cells of about a target
edge length ``h``), triangles into ``4^d`` triangles by midpoint splits; afterwards any element is
split into four (a parallelogram at its centre, a triangle at its edge midpoints). The element table
(``elem_*`` arrays: surface, parameter corners, parent, level, first child) keeps the whole
hierarchy; the **patches** are its leaves. ``h`` is chosen so that the initial mesh has about
``initial_patches`` patches (default ``max_patches // 4``, at least one per surface).

**Adaptive subdivision**: after a solve, each patch's luminance is compared with that of the patches
of the same surface that touch it (parameter boxes overlapping by 1e-9); a patch is split when the
largest difference exceeds ``refine_threshold`` times the area-weighted mean luminance of the
non-emitting patches. Candidates are taken in order of difference times sqrt(area) (their share of an
image's squared error) while the total stays within ``max_patches`` (a split adds 3), and the system
is solved again; at most ``max_rounds`` rounds, and no element below ``min_edge`` (1e-3 of the scene's
diagonal). **Enclosed** patches (a zero form-factor row: the floor under a box, a box's bottom face
lying on the floor) are never split and do not make their neighbours split. A uniform scene (the
furnace) gets no splits at all. Ray-cast rows and columns of patches kept from the previous round are
reused (same sample points), so a round computes only the new patches' rows and columns.

Form factors
------------
``"raycast"`` (default): for receiver i and emitter j, ``F_ij = (1/n) sum_k V_k F(x_k -> A_j)``
over n sample points x_k on i (the centroids of a k x k stratification, equal weights), with
``F(x -> A_j)`` the **exact point-to-polygon form factor** of Lambert's contour formula (Nishita and
Nakamae's form of it), ``(1 / 2 pi) sum_edges theta_e n_x . g_e`` with theta_e the angle the edge
subtends at x and g_e the unit normal of the plane through x and the edge. Care taken where points are
close: (1) the polygon is first **clipped to the receiver point's upper hemisphere** (the plane
``n_x . (p - x) >= 0``), so a perpendicular or slanted neighbour that dips below the horizon
contributes only its visible part (without clipping the contour formula subtracts the part below);
(2) the result is exact for any distance, so the adjacent-patch 1/r^2 blow-up of point-to-point
estimates never arises (the integrand of the receiver average stays bounded, only logarithmically
peaked at a shared edge); (3) pairs closer than ``2 (r_i + r_j)`` (r the patch circumradius) use
``near_samples^2`` receiver points instead of ``samples^2``, which handles that peak; (4) a point
behind the emitter's plane gets 0 (one-sided emitters), and coplanar pairs give 0 by construction.
**Visibility** is one shadow ray per receiver point through the scene's BVH
(:meth:`render3d.accel.BVH.any_hit` machinery): from ``x + delta n_i`` to ``y + delta n_j``, with y
one of the emitter's jittered (seeded) stratified points (the clipped polygon's centroid when that
point lies below x's horizon) and ``delta`` 1e-7 of the scene diagonal; the segment ``t in [0, 1]``.
So partial occlusion between two patches is resolved at the ``samples^2`` level and below that by
subdividing. **Buried points**: a receiver point none of whose rays gets through (under a box standing
on the floor) is not part of the exposed surface; with ``exposed_only`` (default) each row averages
over the receiver's exposed points only (a partly buried receiver is redone with its near point set
for every emitter, so that one set of exposed points serves the whole row), so a patch straddling a contact line carries
the radiosity of its exposed part instead of being darkened by the buried part (on the Cornell box at
2,000 patches this took the relative RMSE against Mitsuba from 4.95 % to 4.5 %). Such rows then
describe the exposed part, so reciprocity holds with the exposed area there; the matrix is otherwise
unchanged (a fully exposed patch gets the same row).

``"hemicube"``: Cohen and Greenberg's hemicube at each patch centre (lifted by ``delta``): five
``render3d.raster.rasterize`` passes through 90-degree cameras (full top face, upper halves of the four
side faces; ``hemicube_resolution`` pixels across, even), reversed float32 depth, no back-face culling
(only triangles wholly outside a face's frustum are skipped, which changes no pixel); each
pixel's id maps to a patch, whose delta form factor ``dA / (pi (x^2 + y^2 + 1)^2)`` (top, face at
unit distance) or ``z dA / (pi (x^2 + z^2 + 1)^2)`` (sides, z the height) is added when that patch
faces the eye (the back of a patch, emitters included, is black). It is a point-to-area estimate from
the centre, so for near patches it is coarser than the ray-cast one (and reciprocity holds only to
about 7 % summed over a 150-patch box); tests hold its closed-form factors to 2e-3 and 3e-3.

Solvers
-------
``"gauss-seidel"`` (and ``"jacobi"``): sweeps of the full equation until the largest change is at
most ``tol`` times the largest radiosity; iterations (sweeps) are reported. ``"progressive"``:
progressive refinement (Cohen, Chen, Wallace and Greenberg 1988): the patch with the most unshot
power ``A_i sum_c dB_i`` shoots ``dB_j += rho_j F_ji dB_i`` to every j, until the unshot power is at
most ``tol`` of the emitted power; shots are reported, and the **ambient term**
``amb = sum_i A_i dB_i / sum A / (1 - rho_avg)`` (rho_avg area-weighted) gives the display estimate
``B + rho amb`` during progress. Both solve the same linear system with the same F, so they agree at
convergence. The solution keeps the parts apart: ``E`` (emission), ``B_direct = rho F E`` (light from
the emitters after one bounce) and ``B_indirect = B - E - B_direct``, so a two-pass method can add a
ray-traced direct pass to the indirect radiosity.

Display
-------
:func:`render_radiosity`: each patch corner gets the area-weighted average radiosity of all patches
of the same surface whose closure contains it (T-vertices of adaptive splits included; different
surfaces never share values, so creases and material boundaries stay sharp); the patch triangles are
rasterised with :func:`render3d.raster.rasterize` (``supersample^2`` samples per pixel, box
averaged) and the corner values interpolated with the pixel's barycentrics; radiance = B / pi; a pixel
that sees a patch's back is black (the back of a two-sided light shows its emitted radiance). The
returned :class:`render3d.raster.RasterBuffers` are the ordinary z-buffer pass of the *scene's*
triangles at the output size (primitive ids of :mod:`render3d.flatten`).

Measured (``tests/render3d/test_radiosity.py``, ``benchmarks/radiosity_mitsuba.py``; 2 shared cores)
-----------------------------------------------------------------------------------------------------
Point to coaxial disc (720-gon): ray casting within 3e-6 (the polygon's own error bound 5e-6),
hemicube 256 px within 1e-4. Unit squares through the solver's matrices (128 patches): parallel
+1.2e-4 / perpendicular +1.1e-4 (ray casting), +4.9e-4 / +3e-6 (hemicube 128 px). Closed box: rows
sum to 1 within 2e-16 (one point set), 1.4e-3 (default mixed sets), 1.3e-4 (hemicube 64 px). Cornell
box at 256 x 256 against Mitsuba 3 ``path`` (``max_depth=-1``, 4096 spp, whose own noise is 1.4 %),
relative RMSE of luminance: 18 %, 11.7 %, 7.5 %, 4.5 % at 200, 500, 1,000, 2,000 patches (ray
casting, ``supersample=6``), 21 %, 15 %, 8.7 %, 7.4 % with the hemicube; a 2,000-patch solve takes
about 10-15 s, nearly all of it form factors.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from colorproc.checks import check_choice
from colorproc.cie import REC709_LUMA as _LUM
from colorproc.jit import njit
from colorproc.memory import check_memory, parse_bytes
from colorproc.parallel import run_over

from .accel import BVH, _traverse, new_stack
from .errors import SceneError, SceneWarning
from .flatten import FlatScene, flatten
from .raster import RasterBuffers, rasterize
from .scene import Camera, Scene

__all__ = [
    "FORM_FACTOR_METHODS", "SOLVERS", "RadiositySolution", "solve_radiosity", "render_radiosity",
    "point_polygon_form_factor", "polygon_form_factor", "hemicube_point_form_factors",
    "progressive_refinement", "gauss_seidel", "ambient_term", "form_factor_matrix", "Patches", "build_patches",
    "vertex_radiosity", "VERTEX_MODES",
]

FORM_FACTOR_METHODS = ("raycast", "hemicube")
SOLVERS = ("progressive", "gauss-seidel", "jacobi")
_FF_ALIASES = {"ray-cast": "raycast", "ray": "raycast", "rays": "raycast", "ray-casting": "raycast",
               "hemi-cube": "hemicube"}
_SOLVER_ALIASES = {"gauss_seidel": "gauss-seidel", "gaussseidel": "gauss-seidel", "gs": "gauss-seidel",
                   "progressive-refinement": "progressive", "shooting": "progressive"}


def _choice(value, where, valid, aliases):
    return check_choice(value.replace(" ", "-") if isinstance(value, str) else value, valid, where, aliases=aliases)


def _positive(value, where, *, integer=False, allow_zero=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{where} must be finite, got {value!r}")
    if v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{where} must be {'non-negative' if allow_zero else 'positive'}, got {value!r}")
    if integer:
        if v != int(v):
            raise ValueError(f"{where} must be an integer, got {value!r}")
        return int(v)
    return v


# =========================================================================== surfaces and patches


@dataclass(frozen=True, eq=False)
class Patches:
    """Surfaces, the element hierarchy and its leaves (the patches); see the module docstring.

    Surfaces (S): ``surf_kind`` (0 triangle, 1 parallelogram), ``surf_origin``, ``surf_e1``,
    ``surf_e2`` (S, 3), ``surf_normal`` (S, 3) unit, ``surf_material``, ``surf_light`` (index in
    ``scene.lights`` or -1), ``surf_back`` (True for the reversed copy of a two-sided light),
    ``surf_tris`` (S, 2) flat triangle ids (-1 when only one).
    Elements (M): ``elem_surf``, ``elem_nv`` (3 or 4), ``elem_st`` (M, 4, 2) parameter corners
    (counter-clockwise about the normal), ``elem_parent`` (-1 for initial elements), ``elem_level``,
    ``elem_child`` (first of four children, -1 for a leaf).
    Leaves (N): ``leaf`` element ids; ``corners`` (N, 4, 3) world corners (the 4th repeats the 3rd
    for triangles), ``nv``, ``surf``, ``normal`` (N, 3), ``area`` (N,), ``centre`` (N, 3),
    ``radius`` (N,) circumradius about the centre, ``rho`` and ``E`` (N, 3).
    """

    surf_kind: np.ndarray
    surf_origin: np.ndarray
    surf_e1: np.ndarray
    surf_e2: np.ndarray
    surf_normal: np.ndarray
    surf_material: np.ndarray
    surf_light: np.ndarray
    surf_back: np.ndarray
    surf_tris: np.ndarray
    surf_E: np.ndarray
    surf_rho: np.ndarray
    elem_surf: np.ndarray
    elem_nv: np.ndarray
    elem_st: np.ndarray
    elem_parent: np.ndarray
    elem_level: np.ndarray
    elem_child: np.ndarray
    leaf: np.ndarray
    corners: np.ndarray
    nv: np.ndarray
    surf: np.ndarray
    normal: np.ndarray
    area: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    rho: np.ndarray
    E: np.ndarray

    @property
    def n_patches(self) -> int:
        return len(self.leaf)

    @property
    def n_surfaces(self) -> int:
        return len(self.surf_kind)

    def world(self, surf, st):
        """World points of parameter points ``st`` (..., 2) on surfaces ``surf`` (...,)."""
        s = st[..., 0:1]
        t = st[..., 1:2]
        return self.surf_origin[surf] + s * self.surf_e1[surf] + t * self.surf_e2[surf]


def _surfaces(flat: FlatScene):
    """Group the flat triangles into parallelogram / triangle surfaces (see :class:`Patches`)."""
    tv = flat.tri_vertices
    T = len(tv)
    used = np.zeros(T, bool)
    kinds, origins, e1s, e2s, mats, lights, tris = [], [], [], [], [], [], []
    by_source: dict[int, list[int]] = {}
    for t in range(T):
        by_source.setdefault(int(flat.tri_source[t]), []).append(t)
    scale = float(np.ptp(tv.reshape(-1, 3), axis=0).max()) if T else 1.0
    tol = 1e-9 * max(scale, 1e-300)
    for src, ids in by_source.items():
        # candidate partners through shared edges (flatten gives shared corners identical floats)
        edges: dict = {}
        for t in ids:
            for a, b in ((0, 1), (1, 2), (2, 0)):
                key = tuple(sorted((tuple(tv[t, a]), tuple(tv[t, b]))))
                edges.setdefault(key, []).append(t)
        for t in ids:
            if used[t]:
                continue
            used[t] = True
            v = tv[t]
            n_t = flat.tri_face_normals[t]
            partner = None
            cands = []
            for a, b in ((0, 1), (1, 2), (2, 0)):
                cands += edges[tuple(sorted((tuple(v[a]), tuple(v[b]))))]
            for u in cands:
                if u == t or used[u] or flat.tri_material[u] != flat.tri_material[t]:
                    continue
                if abs(float(n_t @ flat.tri_face_normals[u]) - 1.0) > 1e-9:
                    continue
                w = tv[u]
                shared = [(p, q) for p in range(3) for q in range(3) if np.abs(v[p] - w[q]).max() <= tol]
                if len(shared) != 2:
                    continue
                pa, pb = shared[0][0], shared[1][0]
                c = v[3 - pa - pb]
                d = w[3 - shared[0][1] - shared[1][1]]
                if np.abs(c + d - v[pa] - v[pb]).max() > 1e-7 * scale:
                    continue
                partner = (u, c, v[pa], v[pb])
                break
            if partner is None:
                kinds.append(0); origins.append(v[0]); e1s.append(v[1] - v[0]); e2s.append(v[2] - v[0])
                tris.append((t, -1))
            else:
                u, c, a, b = partner
                used[u] = True
                e1, e2 = a - c, b - c
                if np.cross(e1, e2) @ n_t < 0:
                    e1, e2 = e2, e1
                kinds.append(1); origins.append(c); e1s.append(e1); e2s.append(e2); tris.append((t, u))
            mats.append(int(flat.tri_material[t])); lights.append(int(flat.tri_light[t]))
    kind = np.array(kinds, np.int64)
    origin = np.array(origins, np.float64).reshape(-1, 3)
    e1 = np.array(e1s, np.float64).reshape(-1, 3)
    e2 = np.array(e2s, np.float64).reshape(-1, 3)
    mat = np.array(mats, np.int64)
    light = np.array(lights, np.int64)
    tri = np.array(tris, np.int64).reshape(-1, 2)
    back = np.zeros(len(kind), bool)
    # two-sided rectangle lights: a reversed copy emitting on the back
    pos = {int(li): k for k, li in enumerate(flat.area_lights)}
    extra = [k for k in range(len(kind)) if light[k] >= 0 and not flat.area_one_sided[pos[int(light[k])]]]
    if extra:
        ex = np.array(extra)
        kind = np.concatenate([kind, kind[ex]]); origin = np.concatenate([origin, origin[ex]])
        e1, e2 = np.concatenate([e1, e2[ex]]), np.concatenate([e2, e1[ex]])
        mat = np.concatenate([mat, mat[ex]]); light = np.concatenate([light, light[ex]])
        tri = np.concatenate([tri, tri[ex]]); back = np.concatenate([back, np.ones(len(ex), bool)])
    normal = np.cross(e1, e2)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    E = np.pi * flat.mat_emission[mat]
    for k in range(len(kind)):
        if light[k] >= 0:
            E[k] = E[k] + np.pi * flat.area_rgb[pos[int(light[k])]]
    rho = flat.mat_diffuse[mat].copy()
    return dict(surf_kind=kind, surf_origin=origin, surf_e1=e1, surf_e2=e2, surf_normal=normal,
                surf_material=mat, surf_light=light, surf_back=back, surf_tris=tri, surf_E=E, surf_rho=rho)


def _initial_elements(surf, h):
    """Initial elements for target edge length h: (surf, nv, st) lists plus (parent, level) chains."""
    S = len(surf["surf_kind"])
    rows = []  # (surf, nv, st(4,2), parent, level)
    for k in range(S):
        if surf["surf_kind"][k] == 1:
            nu = max(1, int(math.ceil(np.linalg.norm(surf["surf_e1"][k]) / h - 1e-9)))
            nv = max(1, int(math.ceil(np.linalg.norm(surf["surf_e2"][k]) / h - 1e-9)))
            for a in range(nu):
                for b in range(nv):
                    s0, s1, t0, t1 = a / nu, (a + 1) / nu, b / nv, (b + 1) / nv
                    rows.append((k, 4, [[s0, t0], [s1, t0], [s1, t1], [s0, t1]], -1, 0))
        else:
            area = 0.5 * np.linalg.norm(np.cross(surf["surf_e1"][k], surf["surf_e2"][k]))
            d = 0
            while area / 4 ** d > 0.5 * h * h * 1.0000001 and d < 12:
                d += 1
            rows.append((k, 3, [[0, 0], [1, 0], [0, 1], [0, 1]], -1, 0))
            frontier = [len(rows) - 1]
            for _ in range(d):
                nxt = []
                for e in frontier:
                    nxt += _split_rows(rows, e)
                frontier = nxt
    return rows


def _split_rows(rows, e):
    """Append the four children of element row e; returns their row indices."""
    k, nv, st, _, level = rows[e]
    st = np.asarray(st, np.float64)
    out = []
    if nv == 4:
        (s0, t0), (s1, t1) = st[0], st[2]
        sm, tm = 0.5 * (s0 + s1), 0.5 * (t0 + t1)
        for (a0, a1, b0, b1) in ((s0, sm, t0, tm), (sm, s1, t0, tm), (sm, s1, tm, t1), (s0, sm, tm, t1)):
            rows.append((k, 4, [[a0, b0], [a1, b0], [a1, b1], [a0, b1]], e, level + 1))
            out.append(len(rows) - 1)
    else:
        A, B, C = st[0], st[1], st[2]
        ab, bc, ca = 0.5 * (A + B), 0.5 * (B + C), 0.5 * (C + A)
        for tri in ((A, ab, ca), (ab, B, bc), (ca, bc, C), (ab, bc, ca)):
            rows.append((k, 3, [list(tri[0]), list(tri[1]), list(tri[2]), list(tri[2])], e, level + 1))
            out.append(len(rows) - 1)
    return out


def _count_initial(surf, h):
    n = 0
    for k in range(len(surf["surf_kind"])):
        if surf["surf_kind"][k] == 1:
            nu = max(1, int(math.ceil(np.linalg.norm(surf["surf_e1"][k]) / h - 1e-9)))
            nv = max(1, int(math.ceil(np.linalg.norm(surf["surf_e2"][k]) / h - 1e-9)))
            n += nu * nv
        else:
            area = 0.5 * np.linalg.norm(np.cross(surf["surf_e1"][k], surf["surf_e2"][k]))
            d = 0
            while area / 4 ** d > 0.5 * h * h * 1.0000001 and d < 12:
                d += 1
            n += 4 ** d
    return n


def _assemble(surf, rows) -> Patches:
    M = len(rows)
    elem_surf = np.array([r[0] for r in rows], np.int64)
    elem_nv = np.array([r[1] for r in rows], np.int64)
    elem_st = np.array([r[2] for r in rows], np.float64).reshape(M, 4, 2)
    elem_parent = np.array([r[3] for r in rows], np.int64)
    elem_level = np.array([r[4] for r in rows], np.int64)
    elem_child = np.full(M, -1, np.int64)
    for e in range(M - 1, -1, -1):
        p = elem_parent[e]
        if p >= 0:
            elem_child[p] = e if elem_child[p] < 0 else min(elem_child[p], e)
    leaf = np.flatnonzero(elem_child < 0)
    s = elem_surf[leaf]
    st = elem_st[leaf]
    corners = (surf["surf_origin"][s][:, None, :] + st[..., 0:1] * surf["surf_e1"][s][:, None, :]
               + st[..., 1:2] * surf["surf_e2"][s][:, None, :])
    nv = elem_nv[leaf]
    normal = surf["surf_normal"][s]
    c0, c1, c2, c3 = corners[:, 0], corners[:, 1], corners[:, 2], corners[:, 3]
    a1 = 0.5 * np.linalg.norm(np.cross(c1 - c0, c2 - c0), axis=1)
    a2 = 0.5 * np.linalg.norm(np.cross(c2 - c0, c3 - c0), axis=1)
    area = np.where(nv == 4, a1 + a2, a1)
    centre = np.where((nv == 4)[:, None], 0.25 * (c0 + c1 + c2 + c3), (c0 + c1 + c2) / 3.0)
    radius = np.linalg.norm(corners - centre[:, None, :], axis=2).max(axis=1)
    return Patches(**surf, elem_surf=elem_surf, elem_nv=elem_nv, elem_st=elem_st, elem_parent=elem_parent,
                   elem_level=elem_level, elem_child=elem_child, leaf=leaf,
                   corners=np.ascontiguousarray(corners), nv=nv, surf=s, normal=np.ascontiguousarray(normal),
                   area=area, centre=np.ascontiguousarray(centre), radius=radius,
                   rho=np.ascontiguousarray(surf["surf_rho"][s]), E=np.ascontiguousarray(surf["surf_E"][s]))


def _rows_of(p: Patches):
    return [(int(p.elem_surf[e]), int(p.elem_nv[e]), p.elem_st[e].tolist(), int(p.elem_parent[e]),
             int(p.elem_level[e])) for e in range(len(p.elem_surf))]


def _check_flat(scene_or_flat) -> FlatScene:
    if isinstance(scene_or_flat, Scene):
        flat = flatten(scene_or_flat)
    elif isinstance(scene_or_flat, FlatScene):
        flat = scene_or_flat
    else:
        raise TypeError(f"radiosity expects a render3d Scene or FlatScene, got {type(scene_or_flat).__name__}")
    if flat.n_spheres:
        raise SceneError("spheres", f"radiosity meshes triangles and rectangle area lights only; the scene has "
                         f"{flat.n_spheres} sphere(s) (tessellate them into meshes first)")
    if flat.n_triangles == 0:
        raise SceneError("", "radiosity needs at least one triangle")
    bad = ~np.isfinite(flat.tri_vertices).all(axis=(1, 2))
    if bad.any():
        i = int(np.argmax(bad))
        raise SceneError(flat.describe(i), "non-finite (NaN or infinite) vertex coordinate")
    if (flat.tri_areas <= 0).any() or not np.isfinite(flat.tri_areas).all():
        i = int(np.argmax(~(flat.tri_areas > 0)))
        raise SceneError(flat.describe(i), "degenerate (zero-area) triangle")
    for name in ("mat_diffuse", "mat_emission", "area_rgb"):
        a = getattr(flat, name)
        if a.size and not np.isfinite(a).all():
            raise SceneError(name, "non-finite value")
    if (flat.mat_diffuse[flat.tri_material] >= 1.0).any():
        warnings.warn("a reflectance >= 1 makes the radiosity system singular or divergent", SceneWarning,
                      stacklevel=3)
    n_point = len(flat.point_positions) + len(flat.directional_directions)
    if n_point:
        warnings.warn(f"radiosity ignores {n_point} point/directional light(s) (no area)", SceneWarning,
                      stacklevel=3)
    return flat


def build_patches(scene_or_flat, n_patches: int) -> Patches:
    """The initial uniform patch mesh with at most ``n_patches`` patches (about that many; at least
    one per surface: fewer raises ``ValueError``)."""
    flat = _check_flat(scene_or_flat)
    surf = _surfaces(flat)
    return _initial(surf, n_patches)


def _initial(surf, n_patches):
    S = len(surf["surf_kind"])
    if n_patches < S:
        raise ValueError(f"max_patches ({n_patches}) must be at least the number of surfaces ({S})")
    sizes = np.concatenate([np.linalg.norm(surf["surf_e1"], axis=1), np.linalg.norm(surf["surf_e2"], axis=1)])
    hi = float(sizes.max()) * 2.0
    if _count_initial(surf, hi) > n_patches:  # triangles force splits: grow h
        while _count_initial(surf, hi) > n_patches:
            hi *= 2
    lo = hi
    while _count_initial(surf, lo) <= n_patches and lo > hi * 1e-6:
        lo *= 0.5
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if _count_initial(surf, mid) <= n_patches:
            hi = mid
        else:
            lo = mid
    return _assemble(surf, _initial_elements(surf, hi))


# =========================================================================== sample points


def _sample_params(p: Patches, k: int, rng):
    """(N, k*k, 2) stratum centroids and (N, k*k, 2) jittered points (one per stratum) in parameters."""
    N = p.n_patches
    st = p.elem_st[p.leaf]
    g = (np.arange(k) + 0.5) / k
    # quads: k x k grid
    uu, vv = np.meshgrid(g, g, indexing="ij")
    qa, qb = uu.ravel(), vv.ravel()
    ja = qa[None, :] + (rng.random((N, k * k)) - 0.5) / k
    jb = qb[None, :] + (rng.random((N, k * k)) - 0.5) / k
    s0, t0 = st[:, 0, 0:1], st[:, 0, 1:2]
    ds, dt = st[:, 2, 0:1] - s0, st[:, 2, 1:2] - t0
    q_cen = np.stack([s0 + qa * ds, t0 + qb * dt], axis=-1)
    q_jit = np.stack([s0 + ja * ds, t0 + jb * dt], axis=-1)
    # triangles: k^2 sub-triangles (upright and inverted) of a k-subdivision; lambda1, lambda2
    lam, tri = [], []
    for i in range(k):
        for j in range(k - i):
            lam.append(((3 * i + 1) / (3 * k), (3 * j + 1) / (3 * k)))
            tri.append(((i, j), (i + 1, j), (i, j + 1)))
            if i + j <= k - 2:
                lam.append(((3 * i + 2) / (3 * k), (3 * j + 2) / (3 * k)))
                tri.append(((i + 1, j), (i + 1, j + 1), (i, j + 1)))
    lam = np.array(lam)
    tri = np.array(tri, np.float64) / k  # (k^2, 3, 2)
    r1 = rng.random((N, k * k))
    r2 = rng.random((N, k * k))
    flip = r1 + r2 > 1
    r1, r2 = np.where(flip, 1 - r1, r1), np.where(flip, 1 - r2, r2)
    jl = tri[None, :, 0, :] + r1[..., None] * (tri[None, :, 1, :] - tri[None, :, 0, :]) \
        + r2[..., None] * (tri[None, :, 2, :] - tri[None, :, 0, :])
    A, B, C = st[:, 0:1, :], st[:, 1:2, :], st[:, 2:3, :]
    t_cen = A + lam[None, :, 0:1] * (B - A) + lam[None, :, 1:2] * (C - A)
    t_jit = A + jl[..., 0:1] * (B - A) + jl[..., 1:2] * (C - A)
    isq = (p.nv == 4)[:, None, None]
    return np.where(isq, q_cen, t_cen), np.where(isq, q_jit, t_jit)


def _sample_points(p: Patches, k: int, rng):
    cen, jit = _sample_params(p, k, rng)
    s = p.surf[:, None]
    return np.ascontiguousarray(p.world(s, cen)), np.ascontiguousarray(p.world(s, jit))


# =========================================================================== point-to-polygon form factor


@njit(cache=True, nogil=True)
def _ff_point_polygon(x, n, poly, m, buf, cen):
    """Form factor from a differential area at x (unit normal n) to the convex planar polygon
    poly[:m], clipped to n . (p - x) >= 0 (Lambert's contour formula). Writes the clipped polygon's
    vertex centroid into cen; returns 0 when nothing is above the horizon."""
    k = 0
    for a in range(m):
        b = a + 1 if a + 1 < m else 0
        da = n[0] * (poly[a, 0] - x[0]) + n[1] * (poly[a, 1] - x[1]) + n[2] * (poly[a, 2] - x[2])
        db = n[0] * (poly[b, 0] - x[0]) + n[1] * (poly[b, 1] - x[1]) + n[2] * (poly[b, 2] - x[2])
        if da >= 0.0:
            for c in range(3):
                buf[k, c] = poly[a, c]
            k += 1
        if (da >= 0.0) != (db >= 0.0):
            t = da / (da - db)
            for c in range(3):
                buf[k, c] = poly[a, c] + t * (poly[b, c] - poly[a, c])
            k += 1
    if k < 3:
        return 0.0
    cen[0] = 0.0
    cen[1] = 0.0
    cen[2] = 0.0
    for a in range(k):
        for c in range(3):
            cen[c] += buf[a, c] / k
    s = 0.0
    for a in range(k):
        b = a + 1 if a + 1 < k else 0
        ax, ay, az = buf[a, 0] - x[0], buf[a, 1] - x[1], buf[a, 2] - x[2]
        bx, by, bz = buf[b, 0] - x[0], buf[b, 1] - x[1], buf[b, 2] - x[2]
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        cl = math.sqrt(cx * cx + cy * cy + cz * cz)
        if cl > 0.0:
            theta = math.atan2(cl, ax * bx + ay * by + az * bz)
            s += theta * (n[0] * cx + n[1] * cy + n[2] * cz) / cl
    return abs(s) / (2.0 * math.pi)


@njit(cache=True, nogil=True)
def _ff_points_polygons(X, Nx, P, M, out):
    buf = np.empty((12, 3))
    cen = np.empty(3)
    for i in range(X.shape[0]):
        for j in range(P.shape[0]):
            out[i, j] = _ff_point_polygon(X[i], Nx[i], P[j], M[j], buf, cen)


def point_polygon_form_factor(point, normal, polygon) -> float:
    """Exact form factor from a differential area at ``point`` (unit ``normal`` is normalised here)
    to the planar convex ``polygon`` (K, 3), either winding, clipped to the point's upper hemisphere;
    no occlusion and no one-sidedness test (the caller's business)."""
    x = np.asarray(point, np.float64).reshape(1, 3)
    n = np.asarray(normal, np.float64).reshape(1, 3)
    poly = np.ascontiguousarray(np.asarray(polygon, np.float64).reshape(1, -1, 3))
    if not (np.isfinite(x).all() and np.isfinite(n).all() and np.isfinite(poly).all()):
        raise ValueError("point, normal and polygon must be finite")
    nn = np.linalg.norm(n)
    if nn == 0:
        raise ValueError("normal must be non-zero")
    if poly.shape[1] < 3 or poly.shape[1] > 10:
        raise ValueError(f"polygon must have 3 to 10 corners, got {poly.shape[1]}")
    out = np.zeros((1, 1))
    _ff_points_polygons(x, n / nn, poly, np.array([poly.shape[1]], np.int64), out)
    return float(out[0, 0])


def polygon_form_factor(receiver, emitter, samples: int = 32) -> float:
    """Form factor from the planar convex ``receiver`` polygon (3 or 4 corners, a parallelogram when
    4) to ``emitter`` (3-10 corners): the exact point-to-polygon form factor averaged over the
    centroids of a ``samples x samples`` stratification of the receiver (no occlusion; the emitter
    counts only where the point is on its front, winding-normal side)."""
    r = np.asarray(receiver, np.float64)
    e = np.ascontiguousarray(np.asarray(emitter, np.float64))
    if r.shape not in ((3, 3), (4, 3)) or e.ndim != 2 or e.shape[1] != 3 or not 3 <= len(e) <= 10:
        raise ValueError(f"receiver must be (3|4, 3) and emitter (3..10, 3); got {r.shape} and {e.shape}")
    k = _positive(samples, "samples", integer=True)
    g = (np.arange(k) + 0.5) / k
    if len(r) == 4:
        a, b = np.meshgrid(g, g, indexing="ij")
        X = r[0] + a.reshape(-1, 1) * (r[1] - r[0]) + b.reshape(-1, 1) * (r[3] - r[0])
    else:
        lam = [((3 * i + 1) / (3 * k), (3 * j + 1) / (3 * k)) for i in range(k) for j in range(k - i)]
        lam += [((3 * i + 2) / (3 * k), (3 * j + 2) / (3 * k)) for i in range(k) for j in range(k - i) if i + j <= k - 2]
        lam = np.array(lam)
        X = r[0] + lam[:, 0:1] * (r[1] - r[0]) + lam[:, 1:2] * (r[2] - r[0])
    nr = np.cross(r[1] - r[0], r[2] - r[0])
    nr /= np.linalg.norm(nr)
    ne = np.cross(e[1] - e[0], e[2] - e[0])
    front = (X - e[0]) @ ne > 0
    out = np.zeros((len(X), 1))
    _ff_points_polygons(np.ascontiguousarray(X), np.ascontiguousarray(np.broadcast_to(nr, X.shape)),
                        e.reshape(1, -1, 3), np.array([len(e)], np.int64), out)
    return float(np.where(front, out[:, 0], 0.0).mean())


# =========================================================================== ray-cast form factors


@njit(cache=True, nogil=True)
def _raycast_row_pass(i, cols, C, NV, NRM, CEN, RAD, SURF, PF, TF, PN, TN, near_factor, delta, exposed_only,
                      all_near, P, PI, order, tl, n_tri, sc, sr, max_depth, out):
    """One pass of a ray-cast row; returns True when the receiver is partly buried (some point of a
    point set without any unblocked ray) so that the caller redoes the row with one point set."""
    nf = PF.shape[1]
    nn = PN.shape[1]
    ncol = cols.shape[0]
    cap = 0
    for jj in range(ncol):
        j = cols[jj]
        dx = CEN[i, 0] - CEN[j, 0]
        dy = CEN[i, 1] - CEN[j, 1]
        dz = CEN[i, 2] - CEN[j, 2]
        near = all_near or math.sqrt(dx * dx + dy * dy + dz * dz) < near_factor * (RAD[i] + RAD[j])
        cap += nn if near else nf
    ff = np.empty(cap)
    col = np.empty(cap, np.int64)
    kk = np.empty(cap, np.int64)
    isnear = np.empty(cap, np.bool_)
    o = np.empty((cap, 3))
    d = np.empty((cap, 3))
    buf = np.empty((12, 3))
    cen = np.empty(3)
    ni = NRM[i]
    m = 0
    for jj in range(ncol):
        j = cols[jj]
        out[jj] = 0.0
        if j == i or SURF[j] == SURF[i]:
            continue
        nj = NRM[j]
        # emitter wholly below the receiver's plane, or receiver wholly behind the emitter's
        above = False
        for q in range(NV[j]):
            if ni[0] * (C[j, q, 0] - CEN[i, 0]) + ni[1] * (C[j, q, 1] - CEN[i, 1]) + ni[2] * (C[j, q, 2] - CEN[i, 2]) > 0.0:
                above = True
        front = False
        for q in range(NV[i]):
            if nj[0] * (C[i, q, 0] - CEN[j, 0]) + nj[1] * (C[i, q, 1] - CEN[j, 1]) + nj[2] * (C[i, q, 2] - CEN[j, 2]) > 0.0:
                front = True
        if not (above and front):
            continue
        dx = CEN[i, 0] - CEN[j, 0]
        dy = CEN[i, 1] - CEN[j, 1]
        dz = CEN[i, 2] - CEN[j, 2]
        near = all_near or math.sqrt(dx * dx + dy * dy + dz * dz) < near_factor * (RAD[i] + RAD[j])
        if near:
            X = PN[i]
            Y = TN[j]
            ns = nn
        else:
            X = PF[i]
            Y = TF[j]
            ns = nf
        for k in range(ns):
            x = X[k]
            if nj[0] * (x[0] - CEN[j, 0]) + nj[1] * (x[1] - CEN[j, 1]) + nj[2] * (x[2] - CEN[j, 2]) <= 0.0:
                continue
            f = _ff_point_polygon(x, ni, C[j], NV[j], buf, cen)
            if not f > 0.0:
                continue
            y = Y[(k + 7 * i) % ns]
            if ni[0] * (y[0] - x[0]) + ni[1] * (y[1] - x[1]) + ni[2] * (y[2] - x[2]) <= 0.0:
                y = cen
            for c in range(3):
                o[m, c] = x[c] + delta * ni[c]
                d[m, c] = y[c] + delta * nj[c] - o[m, c]
            ff[m] = f
            col[m] = jj
            kk[m] = k
            isnear[m] = near
            m += 1
    if m == 0:
        return False
    tmin = np.zeros(m)
    tmax = np.ones(m)
    ids = np.empty(m, np.int32)
    tt = np.empty(m)
    bb = np.empty((m, 2))
    tests = np.zeros(1, np.int64)
    _traverse(P, PI, order, tl, n_tri, sc, sr, o[:m], d[:m], tmin, tmax, False, True,
              new_stack(max_depth), ids, tt, bb, tests)
    # a receiver point with no unblocked ray at all is buried (inside a box standing on the floor):
    # the row averages over the exposed points only, so that a patch straddling a contact line gets
    # the radiosity of its exposed part
    open_f = np.zeros(nf, np.bool_)
    open_n = np.zeros(nn, np.bool_)
    for r in range(m):
        if ids[r] < 0:
            if isnear[r]:
                open_n[kk[r]] = True
            else:
                open_f[kk[r]] = True
    n_f = 0
    for k in range(nf):
        if open_f[k]:
            n_f += 1
    n_n = 0
    for k in range(nn):
        if open_n[k]:
            n_n += 1
    used_f = False
    used_n = False
    for r in range(m):
        if isnear[r]:
            used_n = True
        else:
            used_f = True
    partial = exposed_only and ((used_f and n_f < nf) or (used_n and n_n < nn))
    if partial and not all_near:
        return True
    if not exposed_only:
        n_f = nf
        n_n = nn
    for r in range(m):
        if ids[r] < 0:
            out[col[r]] += ff[r] / (n_n if isnear[r] else n_f)
    return False


@njit(cache=True, nogil=True)
def _raycast_row(i, cols, C, NV, NRM, CEN, RAD, SURF, PF, TF, PN, TN, near_factor, delta, exposed_only,
                 P, PI, order, tl, n_tri, sc, sr, max_depth, out):
    """Row i of F over the emitters ``cols``; a partly buried receiver is redone with the near point
    set for every emitter, so that its exposed points are the same for the whole row."""
    if _raycast_row_pass(i, cols, C, NV, NRM, CEN, RAD, SURF, PF, TF, PN, TN, near_factor, delta, exposed_only,
                         False, P, PI, order, tl, n_tri, sc, sr, max_depth, out):
        _raycast_row_pass(i, cols, C, NV, NRM, CEN, RAD, SURF, PF, TF, PN, TN, near_factor, delta, exposed_only,
                          True, P, PI, order, tl, n_tri, sc, sr, max_depth, out)


@njit(cache=True, nogil=True)
def _raycast_block(rows, cols, C, NV, NRM, CEN, RAD, SURF, PF, TF, PN, TN, near_factor, delta, exposed_only,
                   P, PI, order, tl, n_tri, sc, sr, max_depth, out, r0, r1):
    """Rows ``r0 .. r1 - 1`` of the block (:func:`_raycast_row` each)."""
    for r in range(r0, r1):
        _raycast_row(rows[r], cols, C, NV, NRM, CEN, RAD, SURF, PF, TF, PN, TN, near_factor, delta, exposed_only,
                     P, PI, order, tl, n_tri, sc, sr, max_depth, out[r])


class _RaycastContext:
    """Sample points and BVH of one patch mesh for ray-cast form factor blocks."""

    def __init__(self, p: Patches, bvh: BVH, samples, near_samples, seed, delta, near_factor=2.0,
                 exposed_only=True):
        rng = np.random.default_rng(seed)
        self.exposed_only = bool(exposed_only)
        self.p = p
        self.bvh = bvh
        self.PF, self.TF = _sample_points(p, samples, rng)
        self.PN, self.TN = _sample_points(p, near_samples, rng)
        self.delta = float(delta)
        self.near_factor = float(near_factor)

    def block(self, rows, cols):
        p, b = self.p, self.bvh
        rows = np.ascontiguousarray(rows, np.int64)
        cols = np.ascontiguousarray(cols, np.int64)
        out = np.zeros((len(rows), len(cols)))
        if len(rows) and len(cols):
            args = (rows, cols, p.corners, p.nv, p.normal, p.centre, p.radius, p.surf, self.PF, self.TF, self.PN,
                    self.TN, self.near_factor, self.delta, self.exposed_only, *b.traversal_arrays, int(b.max_depth),
                    out)
            run_over(len(rows), lambda r0, r1: _raycast_block(*args, r0, r1), smallest=1, per_thread=8)
        return out


# =========================================================================== hemicube


class _TriangleSoup:
    """The few FlatScene attributes :func:`render3d.raster.rasterize` reads, for patch triangles."""

    def __init__(self, tri_vertices):
        self.tri_vertices = np.ascontiguousarray(tri_vertices, np.float64)
        self.n_triangles = len(self.tri_vertices)
        self.n_spheres = 0
        self.n_primitives = self.n_triangles
        self.scene = None


_HC_WEIGHTS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _hemicube_weights(res):
    if res not in _HC_WEIGHTS:
        c = (np.arange(res) + 0.5) / res * 2.0 - 1.0
        x = c[None, :]
        y = -c[:, None]  # row 0 is the image top
        dA = (2.0 / res) ** 2
        top = dA / (np.pi * (x * x + y * y + 1.0) ** 2)
        side = np.where(y > 0, y * dA / (np.pi * (x * x + y * y + 1.0) ** 2), 0.0)
        _HC_WEIGHTS[res] = (top, side)
    return _HC_WEIGHTS[res]


def _frame(n):
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = np.cross(n, a)
    t /= np.linalg.norm(t)
    return t, np.cross(n, t)


def _camera(eye, d, u, near, far):
    m = np.eye(4)
    m[:3, 0] = np.cross(d, u)
    m[:3, 1] = u
    m[:3, 2] = -d
    m[:3, 3] = eye
    return Camera(to_world=m, fov=90.0, fov_axis="y", near=near, far=far)


def _hemicube_accumulate(soup, tri_owner, owner_normal, owner_point, eye, n, res, near, far, n_owner):
    top, side = _hemicube_weights(res)
    t, b = _frame(n)
    row = np.zeros(n_owner)
    rel = soup.tri_vertices - eye  # (T, 3, 3)
    faces = [(n, t, top)] + [(d, n, side) for d in (t, -t, b, -b)]
    for d, u, w in faces:
        # conservative culling of triangles wholly outside this face's 90-degree frustum (all corners
        # behind it or beyond one side plane); the rest is rasterised as usual
        z = rel @ d
        x = rel @ np.cross(d, u)
        y = rel @ u
        out = ((z <= 0).all(axis=1) | (x > z).all(axis=1) | (x < -z).all(axis=1) | (y > z).all(axis=1)
               | (y < -z).all(axis=1))
        if w is side:
            out |= (y < 0).all(axis=1)  # below the horizon: the lower half is never used
        keep = np.flatnonzero(~out)
        if len(keep) == 0:
            continue
        buf = rasterize(_TriangleSoup(soup.tri_vertices[keep]), res, res, reversed_z=True,
                        camera=_camera(eye, d, u, near, far))
        ids = buf.primitive_id
        if w is side:
            ids = ids[: res // 2]
            w = w[: res // 2]
        hit = ids >= 0
        own = tri_owner[keep[ids[hit]]]
        facing = np.einsum("ij,ij->i", owner_normal[own], eye - owner_point[own]) > 0
        row += np.bincount(own[facing], weights=w[hit][facing], minlength=n_owner)
    return row


def hemicube_point_form_factors(point, normal, triangles, owner=None, resolution: int = 128):
    """Hemicube form factors from a differential area at ``point`` (``normal``) to the owners of
    ``triangles`` (T, 3, 3) (``owner`` (T,) ids, default one per triangle): five z-buffer passes with
    90-degree cameras; a triangle counts only where it faces the point (winding normal). Returns an
    array over owners (``owner.max() + 1``)."""
    tri = np.ascontiguousarray(np.asarray(triangles, np.float64).reshape(-1, 3, 3))
    owner = np.arange(len(tri)) if owner is None else np.asarray(owner, np.int64)
    res = _positive(resolution, "resolution", integer=True)
    if res % 2:
        raise ValueError(f"resolution must be even, got {res}")
    x = np.asarray(point, np.float64)
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    no = int(owner.max()) + 1
    on = np.zeros((no, 3))
    op = np.zeros((no, 3))
    on[owner] = nrm
    op[owner] = tri[:, 0]
    diag = float(np.ptp(np.concatenate([tri.reshape(-1, 3), x[None]]), axis=0).max())
    return _hemicube_accumulate(_TriangleSoup(tri), owner, on, op, x, n, res, 1e-6 * diag, 10 * diag, no)


def _patch_triangles(p: Patches):
    """Patch triangles (T', 3, 3), their patch and their corner indices (quads as (0,1,2), (0,2,3))."""
    quad = p.nv == 4
    idx = np.arange(p.n_patches)
    t1 = p.corners[:, [0, 1, 2]]
    t2 = p.corners[quad][:, [0, 2, 3]]
    tv = np.concatenate([t1, t2])
    owner = np.concatenate([idx, idx[quad]])
    cidx = np.concatenate([np.tile([0, 1, 2], (len(idx), 1)), np.tile([0, 2, 3], (int(quad.sum()), 1))])
    order = np.argsort(owner, kind="stable")  # patch order, so exact depth ties keep the lower patch
    return np.ascontiguousarray(tv[order]), owner[order], cidx[order]


def _hemicube_rows(p: Patches, rows, res, delta, diag):
    tv, owner, _ = _patch_triangles(p)
    soup = _TriangleSoup(tv)
    out = np.zeros((len(rows), p.n_patches))
    for r, i in enumerate(rows):
        near = max(1e-4 * p.radius[i], 1e-9 * diag)
        eye = p.centre[i] + delta * p.normal[i]
        out[r] = _hemicube_accumulate(soup, owner, p.normal, p.centre, eye, p.normal[i], res, near, 10 * diag,
                                      p.n_patches)
        out[r, i] = 0.0
    return out


def form_factor_matrix(p: Patches, flat: FlatScene, method: str = "raycast", *, rows=None, samples: int = 2,
                       near_samples: int = 6, hemicube_resolution: int = 64, seed: int = 0,
                       exposed_only: bool = True) -> np.ndarray:
    """The form factors F[i, j] (from patch i to patch j) of the patch mesh ``p`` of ``flat`` by
    ``"raycast"`` or ``"hemicube"`` (see the module docstring): the whole (N, N) matrix, or only the
    rows ``rows`` (indices; (len(rows), N)), which are the same numbers as those rows of the matrix.
    ``exposed_only`` (ray casting): average each row over the receiver's exposed points only."""
    method = _choice(method, "form_factors", FORM_FACTOR_METHODS, _FF_ALIASES)
    samples = _positive(samples, "samples", integer=True)
    near_samples = _positive(near_samples, "near_samples", integer=True)
    res = _positive(hemicube_resolution, "hemicube_resolution", integer=True)
    if res % 2:
        raise ValueError(f"hemicube_resolution must be even, got {res}")
    idx = np.arange(p.n_patches)
    if rows is None:
        rows = idx
    else:
        rows = np.asarray(rows, np.int64).reshape(-1)
        if len(rows) and (rows.min() < 0 or rows.max() >= p.n_patches):
            raise ValueError(f"rows must index the {p.n_patches} patches")
    diag = float(np.linalg.norm(np.ptp(flat.tri_vertices.reshape(-1, 3), axis=0)))
    delta = 1e-7 * diag
    if method == "hemicube":
        return _hemicube_rows(p, rows, res, delta, diag)
    ctx = _RaycastContext(p, BVH.from_flat(flat), samples, near_samples, seed, delta, exposed_only=exposed_only)
    return ctx.block(rows, idx)


# =========================================================================== solvers


#: Bytes of form-factor matrix per patch pair at the solver's peak: the matrix, its transpose for
#: shooting (or the previous round's matrix while refining), and one more while a round is assembled.
MATRIX_BYTES_PER_PAIR = 24

#: The work (multiply-adds) of one call of a solver kernel: about 50 ms, so a stop request waits no
#: longer than that.
CALL_WORK = 1 << 26


@njit(cache=True, nogil=True)
def _iterate(F, rho, E, B, tol, max_iter, jacobi):
    N = F.shape[0]
    res = np.inf
    src = B.copy()
    for it in range(max_iter):
        if jacobi:
            for i in range(N):
                for c in range(3):
                    src[i, c] = B[i, c]
        else:
            src = B
        maxd = 0.0
        maxb = 0.0
        for i in range(N):
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for j in range(N):
                f = F[i, j]
                if f != 0.0:
                    s0 += f * src[j, 0]
                    s1 += f * src[j, 1]
                    s2 += f * src[j, 2]
            n0 = E[i, 0] + rho[i, 0] * s0
            n1 = E[i, 1] + rho[i, 1] * s1
            n2 = E[i, 2] + rho[i, 2] * s2
            maxd = max(maxd, abs(n0 - B[i, 0]), abs(n1 - B[i, 1]), abs(n2 - B[i, 2]))
            B[i, 0] = n0
            B[i, 1] = n1
            B[i, 2] = n2
            maxb = max(maxb, abs(n0), abs(n1), abs(n2))
        res = maxd / maxb if maxb > 0 else 0.0
        if res <= tol:
            return it + 1, res
    return max_iter, res


def gauss_seidel(F, rho, E, *, tol=1e-6, max_iterations=10_000, B0=None, jacobi=False):
    """Solve ``B = E + rho * (F @ B)`` (per channel) by Gauss-Seidel (or Jacobi) sweeps until the
    largest change of a sweep is at most ``tol`` times the largest ``|B|``. Returns (B, sweeps, change)."""
    F = np.ascontiguousarray(F, np.float64)
    B = np.array(E if B0 is None else B0, np.float64, copy=True)
    rho, E = np.ascontiguousarray(rho, np.float64), np.ascontiguousarray(E, np.float64)
    # short kernel calls (a stop request is seen between them); a sweep depends on B alone, so the
    # calls give the same bits as one
    chunk = max(1, CALL_WORK // max(len(F) ** 2, 1))
    done, res = 0, np.inf
    while done < max_iterations:
        n = min(chunk, int(max_iterations) - done)
        it, res = _iterate(F, rho, E, B, float(tol), n, bool(jacobi))
        done += int(it)
        if it < n or res <= tol:
            break
    return B, done, float(res)


@njit(cache=True, nogil=True)
def _shoot(FT, rho, area, B, dB, tol, max_shots, emitted):
    """Up to ``max_shots`` shots of the patch with the most unshot power (``area * sum(dB)``),
    stopping when the unshot power is at most ``tol * emitted``; returns (shots, unshot / emitted)."""
    N = FT.shape[0]
    unshot = np.empty(N)
    total = 0.0
    for i in range(N):
        unshot[i] = area[i] * (dB[i, 0] + dB[i, 1] + dB[i, 2])
        total += unshot[i]
    shots = 0
    if emitted <= 0.0:
        return 0, 0.0
    while shots < max_shots:
        if shots % 256 == 0:  # refresh the running sum (rounding drift)
            total = 0.0
            for i in range(N):
                total += unshot[i]
        if total <= tol * emitted:
            break
        i = 0
        best = -1.0
        for j in range(N):
            if unshot[j] > best:
                best = unshot[j]
                i = j
        d0, d1, d2 = dB[i, 0], dB[i, 1], dB[i, 2]
        dB[i, 0] = 0.0
        dB[i, 1] = 0.0
        dB[i, 2] = 0.0
        total -= unshot[i]
        unshot[i] = 0.0
        fi = FT[i]  # FT[i, j] = F[j, i]: what j gathers from i
        for j in range(N):
            f = fi[j]
            if f != 0.0:
                a0 = rho[j, 0] * f * d0
                a1 = rho[j, 1] * f * d1
                a2 = rho[j, 2] * f * d2
                B[j, 0] += a0
                B[j, 1] += a1
                B[j, 2] += a2
                dB[j, 0] += a0
                dB[j, 1] += a1
                dB[j, 2] += a2
                u = area[j] * (a0 + a1 + a2)
                unshot[j] += u
                total += u
        shots += 1
    total = 0.0
    for i in range(N):
        total += unshot[i]
    return shots, total / emitted


def progressive_refinement(F, rho, E, area, *, tol=1e-6, max_shots=None, B0=None, dB0=None):
    """Progressive refinement (shooting) for ``B = E + rho * (F @ B)``: returns
    ``(B, unshot dB, shots, remaining unshot fraction, ambient)`` with the Cohen et al. (1988) ambient
    term (RGB; display ``B + rho * ambient`` while unconverged). ``max_shots`` defaults to 200 N."""
    F = np.asarray(F, np.float64)
    N = len(F)
    rho = np.ascontiguousarray(rho, np.float64)
    area = np.ascontiguousarray(area, np.float64)
    B = np.array(E if B0 is None else B0, np.float64, copy=True)
    dB = np.array(E if dB0 is None else dB0, np.float64, copy=True)
    FT = np.ascontiguousarray(F.T)
    limit = int(200 * N if max_shots is None else max_shots)
    # short kernel calls (a stop request is seen between them), each a multiple of the kernel's
    # 256-shot refresh of its running sum
    chunk = max(256, CALL_WORK // max(N, 1) // 256 * 256)
    emitted = float((area * dB.sum(axis=1)).sum())
    shots, rem = 0, 0.0
    while True:
        n = min(chunk, limit - shots)
        done, rem = _shoot(FT, rho, area, B, dB, float(tol), n, emitted)
        shots += int(done)
        if done < n or shots >= limit:
            break
    return B, dB, int(shots), float(rem), ambient_term(rho, area, dB)


def ambient_term(rho, area, dB):
    """Cohen et al.'s ambient radiosity: area-weighted unshot radiosity times 1 / (1 - rho_avg)."""
    at = float(np.sum(area))
    rho_avg = (rho * area[:, None]).sum(axis=0) / at
    return (dB * area[:, None]).sum(axis=0) / at / np.maximum(1.0 - rho_avg, 1e-12)


# =========================================================================== driver


@dataclass(frozen=True, eq=False)
class RadiositySolution:
    """A solved radiosity system (see the module docstring for conventions and units).

    ``patches`` the :class:`Patches` (hierarchy and leaves); ``F`` (N, N) form factors; ``B``
    (N, 3) radiosity (W/m^2), ``E`` emission, ``B_direct = rho F E`` the first bounce from the
    emitters, ``B_indirect = B - E - B_direct``; ``ambient`` (3,) the progressive solver's remaining
    ambient term (zeros for Gauss-Seidel); ``iterations`` of the last solve (sweeps or shots) and
    ``iterations_per_round``; ``residual`` (relative change or unshot fraction); ``rounds`` of
    adaptive subdivision; ``patch_counts`` per round; ``timings`` (seconds: form factors, solve);
    ``form_factors``, ``solver`` as used; ``flat`` the flattened scene."""

    patches: Patches
    F: np.ndarray
    B: np.ndarray
    E: np.ndarray
    B_direct: np.ndarray
    ambient: np.ndarray
    iterations: int
    iterations_per_round: tuple
    residual: float
    rounds: int
    patch_counts: tuple
    timings: dict
    form_factors: str
    solver: str
    flat: FlatScene

    @property
    def B_indirect(self) -> np.ndarray:
        return self.B - self.E - self.B_direct

    @property
    def n_patches(self) -> int:
        return self.patches.n_patches

    @property
    def radiance(self) -> np.ndarray:
        """Patch radiance B / pi (W / (m^2 sr))."""
        return self.B / np.pi


def _neighbour_diff(p: Patches, Y, skip):
    """Per patch, the largest |Y_p - Y_q| over patches q of the same surface touching it, ignoring
    the patches flagged in ``skip`` (enclosed ones)."""
    out = np.zeros(p.n_patches)
    st = p.elem_st[p.leaf]
    lo = np.where((p.nv == 4)[:, None], st[:, 0], st[:, :3].min(axis=1)) - 1e-9
    hi = np.where((p.nv == 4)[:, None], st[:, 2], st[:, :3].max(axis=1)) + 1e-9
    order = np.argsort(p.surf, kind="stable")
    bounds = np.flatnonzero(np.diff(p.surf[order])) + 1
    for grp in np.split(order, bounds):
        if len(grp) < 2:
            continue
        l, h = lo[grp], hi[grp]
        touch = ((l[:, None, 0] <= h[None, :, 0]) & (l[None, :, 0] <= h[:, None, 0])
                 & (l[:, None, 1] <= h[None, :, 1]) & (l[None, :, 1] <= h[:, None, 1]))
        touch &= ~skip[grp][None, :] & ~skip[grp][:, None]
        np.fill_diagonal(touch, False)
        d = np.abs(Y[grp][:, None] - Y[grp][None, :])
        out[grp] = np.where(touch, d, 0.0).max(axis=1)
    return out


def solve_radiosity(scene_or_flat, *, max_patches: int = 2000, initial_patches: int | None = None,
                    form_factors: str = "raycast", solver: str = "progressive", tol: float = 1e-6,
                    max_iterations: int | None = None, refine_threshold: float = 0.2, max_rounds: int = 4,
                    samples: int = 2, near_samples: int = 6, hemicube_resolution: int = 64,
                    seed: int = 0, exposed_only: bool = True, max_memory=None) -> RadiositySolution:
    """Solve the radiosity of ``scene_or_flat`` (a :class:`render3d.scene.Scene` or
    :class:`render3d.flatten.FlatScene`) with at most ``max_patches`` patches.

    ``initial_patches`` (default ``max_patches // 4``, at least the number of surfaces) sets the
    uniform starting mesh; ``refine_threshold`` and ``max_rounds`` the adaptive subdivision
    (``max_rounds=0``: uniform mesh only); ``form_factors`` ``"raycast"`` (``samples^2`` receiver
    points per pair, ``near_samples^2`` for near pairs, one shadow ray each) or ``"hemicube"``
    (``hemicube_resolution`` pixels across, even); ``solver`` ``"progressive"``, ``"gauss-seidel"``
    or ``"jacobi"`` to ``tol`` (relative change, or unshot fraction), ``max_iterations`` sweeps
    (default 10,000) or shots (default 200 N); ``seed`` for the jittered visibility targets;
    ``exposed_only`` (ray casting) averages rows over exposed receiver points (see the module docstring).
    ``max_memory`` (bytes, or a text such as ``"8G"``; default :func:`colorproc.memory.memory_limit`)
    bounds the form-factor matrices (:data:`MATRIX_BYTES_PER_PAIR` per patch pair), checked before
    any is made. Unknown names and bad numbers raise ``ValueError`` naming them; see the module
    docstring."""
    form_factors = _choice(form_factors, "form_factors", FORM_FACTOR_METHODS, _FF_ALIASES)
    solver = _choice(solver, "solver", SOLVERS, _SOLVER_ALIASES)
    max_patches = _positive(max_patches, "max_patches", integer=True)
    tol = _positive(tol, "tol")
    refine_threshold = _positive(refine_threshold, "refine_threshold")
    max_rounds = _positive(max_rounds, "max_rounds", integer=True, allow_zero=True)
    samples = _positive(samples, "samples", integer=True)
    near_samples = _positive(near_samples, "near_samples", integer=True)
    hemicube_resolution = _positive(hemicube_resolution, "hemicube_resolution", integer=True)
    if hemicube_resolution % 2:
        raise ValueError(f"hemicube_resolution must be even, got {hemicube_resolution}")
    if max_iterations is not None:
        max_iterations = _positive(max_iterations, "max_iterations", integer=True)
    if max_patches > 1_000_000:
        raise ValueError(f"max_patches {max_patches} is absurd for a dense form-factor matrix (limit 1,000,000)")
    check_memory(MATRIX_BYTES_PER_PAIR * float(max_patches) ** 2,
                 None if max_memory is None else parse_bytes(max_memory),
                 f"radiosity with max_patches={max_patches:,}", "lower max_patches")
    flat = _check_flat(scene_or_flat)
    least = (len(flat.tri_vertices) + 1) // 2  # a surface is one triangle or a parallelogram of two
    if max_patches < least:
        raise ValueError(f"max_patches ({max_patches}) must be at least the number of surfaces (at least "
                         f"{least:,} for the scene's {len(flat.tri_vertices):,} triangles); radiosity keeps a "
                         "dense matrix of patch pairs: simplify the scene or use a sampling method")
    surf = _surfaces(flat)
    S = len(surf["surf_kind"])
    if max_patches < S:
        raise ValueError(f"max_patches ({max_patches}) must be at least the number of surfaces ({S})")
    if initial_patches is None:
        initial_patches = max(S, max_patches // 4)
    initial_patches = _positive(initial_patches, "initial_patches", integer=True)
    if not S <= initial_patches <= max_patches:
        raise ValueError(f"initial_patches ({initial_patches}) must lie between the number of surfaces ({S}) "
                         f"and max_patches ({max_patches})")
    p = _initial(surf, initial_patches)
    diag = float(np.linalg.norm(np.ptp(flat.tri_vertices.reshape(-1, 3), axis=0)))
    delta = 1e-7 * diag
    min_edge = 1e-3 * diag
    bvh = BVH.from_flat(flat) if form_factors == "raycast" else None
    timings = {"form_factors": 0.0, "solve": 0.0}
    counts, its = [], []
    F_prev, leaf_prev, B_prev, rows_prev = None, None, None, None
    rounds = 0
    while True:
        t0 = time.perf_counter()
        N = p.n_patches
        if form_factors == "raycast":
            ctx = _RaycastContext(p, bvh, samples, near_samples, seed, delta, exposed_only=exposed_only)
            if F_prev is None:
                idx = np.arange(N)
                F = ctx.block(idx, idx)
            else:
                # patches kept from the previous round keep their rows/columns (same sample points)
                pos_prev = {int(e): k for k, e in enumerate(leaf_prev)}
                kept = np.array([k for k, e in enumerate(p.leaf) if int(e) in pos_prev], np.int64)
                new = np.array([k for k, e in enumerate(p.leaf) if int(e) not in pos_prev], np.int64)
                old = np.array([pos_prev[int(p.leaf[k])] for k in kept], np.int64)
                F = np.zeros((N, N))
                F[np.ix_(kept, kept)] = F_prev[np.ix_(old, old)]
                F[new] = ctx.block(new, np.arange(N))
                F[np.ix_(kept, new)] = ctx.block(kept, new)
        else:
            F = _hemicube_rows(p, np.arange(N), hemicube_resolution, delta, diag)
        t1 = time.perf_counter()
        timings["form_factors"] += t1 - t0
        B0 = None
        if B_prev is not None:  # start from the parents' values
            B0 = p.E.copy()
            pos_prev = {int(e): k for k, e in enumerate(leaf_prev)}
            for k, e in enumerate(p.leaf):
                a = int(e)
                while a not in pos_prev and a >= 0:
                    a = int(p.elem_parent[a])
                if a >= 0:
                    B0[k] = B_prev[pos_prev[a]]
        if solver == "progressive":  # shooting restarts from E (a warm start leaves negative residuals)
            B, dB, it, res, amb = progressive_refinement(F, p.rho, p.E, p.area, tol=tol, max_shots=max_iterations)
        else:
            B, it, res = gauss_seidel(F, p.rho, p.E, tol=tol, max_iterations=max_iterations or 10_000, B0=B0,
                                      jacobi=solver == "jacobi")
            amb = np.zeros(3)
        timings["solve"] += time.perf_counter() - t1
        counts.append(N)
        its.append(it)
        if rounds >= max_rounds or N + 3 > max_patches:
            break
        Y = (B / np.pi) @ _LUM
        emit = (p.E > 0).any(axis=1)
        ref = float((Y * p.area)[~emit].sum() / max(p.area[~emit].sum(), 1e-300)) if (~emit).any() else 0.0
        # enclosed patches (no form factor to anything: under a box, face down on the floor) are
        # never split and do not make their neighbours split
        enclosed = ~(F.sum(axis=1) > 1e-12)
        diff = _neighbour_diff(p, Y, enclosed)
        edge = 2.0 * p.radius / math.sqrt(2.0)
        cand = np.flatnonzero((diff > refine_threshold * ref) & (edge > 2 * min_edge) & (ref > 0))
        budget = (max_patches - N) // 3
        if len(cand) == 0 or budget == 0:
            break
        cand = cand[np.argsort(-(diff[cand] * np.sqrt(p.area[cand])), kind="stable")][:budget]
        rows = _rows_of(p)
        for k in cand:
            _split_rows(rows, int(p.leaf[k]))
        F_prev, leaf_prev, B_prev = F, p.leaf, B
        p = _assemble(surf, rows)
        rounds += 1
    B_direct = p.rho * (F @ p.E)
    return RadiositySolution(patches=p, F=F, B=B, E=p.E.copy(), B_direct=B_direct, ambient=np.asarray(amb),
                             iterations=int(its[-1]), iterations_per_round=tuple(its), residual=float(res),
                             rounds=rounds, patch_counts=tuple(counts), timings=timings,
                             form_factors=form_factors, solver=solver, flat=flat)


# =========================================================================== display


VERTEX_MODES = ("average", "fit", "flat")


def vertex_radiosity(p: Patches, B, mode: str = "average") -> np.ndarray:
    """(N, 4, C) corner values of the per-patch values ``B`` (N, C), surface by surface (different
    surfaces never share values).

    ``"average"``: at each corner the area-weighted mean of B over the patches of the same surface
    whose closure contains it (1e-9 in parameters; T-vertices of adaptive splits see the larger
    neighbour too). ``"fit"``: a weighted least-squares plane ``B ~ a + b x + c y`` through the
    centres of the patches within twice the largest circumradius of those incident patches (weights
    area times ``1 - (d / R)^2``), evaluated at the corner and clamped to the range of the values
    used; it removes the averaging's bias at surface borders (a border vertex otherwise gets the
    centre value of its patches) and at peaks. It falls back to the average where the fit is
    ill-conditioned (fewer than three non-collinear centres). ``"flat"``: every corner of a patch
    gets its own value (constant patches, no interpolation; for inspection)."""
    mode = _choice(mode, "vertex mode", VERTEX_MODES, {})
    C = B.shape[1]
    if mode == "flat":
        return np.repeat(np.asarray(B, np.float64)[:, None, :], 4, axis=1)
    out = np.zeros((p.n_patches, 4, C))
    st = p.elem_st[p.leaf]
    order = np.argsort(p.surf, kind="stable")
    bounds = np.flatnonzero(np.diff(p.surf[order])) + 1
    eps = 1e-9
    for grp in np.split(order, bounds):
        q = st[grp]
        allpts = q.reshape(-1, 2)
        pts, inv = np.unique(np.round(allpts, 12), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        if p.surf_kind[p.surf[grp[0]]] == 1:
            inside = ((pts[:, None, 0] >= q[None, :, 0, 0] - eps) & (pts[:, None, 0] <= q[None, :, 2, 0] + eps)
                      & (pts[:, None, 1] >= q[None, :, 0, 1] - eps) & (pts[:, None, 1] <= q[None, :, 2, 1] + eps))
        else:
            A, Bc, Cc = q[None, :, 0], q[None, :, 1], q[None, :, 2]
            v0, v1, v2 = Bc - A, Cc - A, pts[:, None, :] - A
            den = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
            l1 = (v2[..., 0] * v1[..., 1] - v2[..., 1] * v1[..., 0]) / den
            l2 = (v0[..., 0] * v2[..., 1] - v0[..., 1] * v2[..., 0]) / den
            inside = (l1 >= -eps) & (l2 >= -eps) & (l1 + l2 <= 1 + eps)
        area = p.area[grp]
        w = inside * area[None, :]
        val = (w @ B[grp]) / w.sum(axis=1, keepdims=True)
        if mode == "fit" and len(grp) >= 3:
            k = p.surf[grp[0]]
            ax = p.surf_e1[k] / np.linalg.norm(p.surf_e1[k])
            ay = np.cross(p.surf_normal[k], ax)
            cen = p.centre[grp]
            vw = p.world(np.full(len(pts), k), pts)
            c2 = np.stack([cen @ ax, cen @ ay], axis=1)
            v2d = np.stack([vw @ ax, vw @ ay], axis=1)
            R = 2.0 * np.where(inside, p.radius[grp][None, :], 0.0).max(axis=1)
            dx = c2[None, :, 0] - v2d[:, None, 0]
            dy = c2[None, :, 1] - v2d[:, None, 1]
            d2 = dx * dx + dy * dy
            ww = area[None, :] * np.clip(1.0 - d2 / (R[:, None] ** 2), 0.0, None)
            X = np.stack([np.ones_like(dx), dx / R[:, None], dy / R[:, None]], axis=-1)  # (V, P, 3)
            G = np.einsum("vp,vpi,vpj->vij", ww, X, X)
            r = np.einsum("vp,vpi,pc->vic", ww, X, B[grp])
            det = np.linalg.det(G)
            scale = G[:, 0, 0] ** 3
            ok = det > 1e-6 * np.maximum(scale, 1e-300)
            if ok.any():
                sol = np.linalg.solve(G[ok], r[ok])[:, 0, :]
                used = ww[ok] > 0
                big = np.where(used[..., None], B[grp][None, :, :], -np.inf).max(axis=1)
                small = np.where(used[..., None], B[grp][None, :, :], np.inf).min(axis=1)
                val[ok] = np.clip(sol, small, big)
        out[grp] = val[inv].reshape(len(grp), 4, C)
    return out


def render_radiosity(solution: RadiositySolution, width: int, height: int, camera=None, *,
                     supersample: int = 1, ambient: bool = True, part: str = "total",
                     vertex_mode: str = "fit") -> tuple[np.ndarray, RasterBuffers]:
    """Display a :class:`RadiositySolution`: ``(image, buffers)`` with ``image`` (H, W, 3) float32
    linear RGB radiance (W / (m^2 sr)) and ``buffers`` the scene's z-buffer
    :class:`render3d.raster.RasterBuffers` at that size (see the module docstring). ``supersample``
    s renders s x s samples per pixel and box-averages them; ``ambient`` adds the progressive
    solver's ambient term (``rho * ambient``, zero at convergence); ``part``: ``"total"`` (B),
    ``"direct"`` (E + B_direct), ``"indirect"`` (B_indirect); ``vertex_mode`` how patch values
    become corner values (:func:`vertex_radiosity`: ``"fit"`` or ``"average"``)."""
    if not isinstance(solution, RadiositySolution):
        raise TypeError(f"render_radiosity expects a RadiositySolution, got {type(solution).__name__}")
    width = _positive(width, "width", integer=True)
    height = _positive(height, "height", integer=True)
    ss = _positive(supersample, "supersample", integer=True)
    if width * height * ss * ss > 1 << 28:
        raise ValueError(f"{width} x {height} with supersample {ss} is too large")
    part = _choice(part, "part", ("total", "direct", "indirect"), {})
    p = solution.patches
    B = {"total": solution.B, "direct": solution.E + solution.B_direct, "indirect": solution.B_indirect}[part]
    if ambient and part == "total":
        B = B + p.rho * solution.ambient
    cam = solution.flat.scene.camera if camera is None else camera
    corner = vertex_radiosity(p, B, vertex_mode) / np.pi
    tv, owner, cidx = _patch_triangles(p)
    buf = rasterize(_TriangleSoup(tv), width * ss, height * ss, camera=cam)
    ids = buf.primitive_id
    hit = ids >= 0
    t = ids[hit]
    pp = owner[t]
    b1 = buf.barycentrics[..., 0][hit]
    b2 = buf.barycentrics[..., 1][hit]
    b0 = 1.0 - b1 - b2
    cv = corner[pp[:, None], cidx[t]]  # (n, 3 corners, 3)
    val = b0[:, None] * cv[:, 0] + b1[:, None] * cv[:, 1] + b2[:, None] * cv[:, 2]
    # a patch seen from behind is black (the back copy of a two-sided light shows its emission)
    if cam.projection == "perspective":
        view = cam.eye[None, :] - p.centre[pp]
    else:
        view = np.broadcast_to(-cam.forward, (len(pp), 3))
    back = np.einsum("ij,ij->i", view, p.normal[pp]) <= 0
    if back.any():
        twin = p.surf_back.any()
        val[back] = 0.0
        if twin:
            lt = p.surf_light[p.surf[pp[back]]]
            em = np.zeros((int(back.sum()), 3))
            for k, li in enumerate(lt):
                if li >= 0:
                    em[k] = p.surf_E[np.flatnonzero(p.surf_light == li)[0]] / np.pi
            val[back] = em
    img = np.zeros((height * ss, width * ss, 3))
    img[hit] = val
    if ss > 1:
        img = img.reshape(height, ss, width, ss, 3).mean(axis=(1, 3))
    return img.astype(np.float32), rasterize(solution.flat, width, height, camera=cam)
