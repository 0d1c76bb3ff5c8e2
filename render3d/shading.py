"""The syllabus' illumination model, flat / Gouraud / Phong shading of a visibility result, shadows,
texture and bump mapping, and fog.

Illumination model (linear RGB, every product per channel)::

    I = I_a k_a t + sum over lights l of  v_l I_l / (d + K) * (k_d t cos(theta) + k_s cos(alpha)^n)

- ``I_a``: ``Scene.ambient``; ``k_a``, ``k_d``, ``k_s``, ``n``: the material's ``ambient``,
  ``diffuse``, ``specular`` and ``shininess``; ``t``: the texture colour (1 without a texture).
- theta: the angle between the unit normal N and the unit direction L to the light;
  ``cos(theta) = max(0, N . L)``. alpha: the angle between the mirror direction
  ``R = 2 (N . L) N - L`` and the unit direction V to the eye; ``cos(alpha) = max(0, R . V)``, and the
  specular term is 0 where ``N . L <= 0`` (no highlight from a light behind the surface).
- ``v_l``: the light's visibility, 1 without shadows; with ``shadows=True`` the fraction of the
  light reaching the point by :mod:`render3d.shadows` (0 or 1 without percentage-closer filtering),
  so a shadowed point keeps its ambient term (and emission) only, as the syllabus says.
- **Point lights**: ``I_l`` = intensity x colour, d the distance to the light (not squared: the
  syllabus' linear attenuation), **K = the light's** ``k`` (``PointLight.k``, default 1.0). The
  denominator is clamped to at least ``MIN_DENOMINATOR`` so it stays finite at d = 0 even for K = 0;
  at d = 0 the direction L is taken as N.
- **Directional (parallel) lights**: L = -direction, no attenuation (the factor ``1 / (d + K)`` is 1:
  the light is at infinity and ``I_l`` is the irradiance of a surface facing it).
- **Area lights**, with **K = AREA_LIGHT_K = 1.0**. With ``samples`` = 1 (:func:`illuminate`'s
  default) a light acts from its centre: a rectangle as a point light with
  ``I_l = L_e A max(0, n_e . (P - c) / d)`` (the radiant intensity of a Lambertian emitter of
  radiance ``L_e`` and area A towards P; ``|...|`` when two-sided), a sphere as one with
  ``I_l = L_e pi r^2``. With ``samples`` = N > 1 (what :func:`shade` does with its default
  ``shadow_samples=16``, with or without shadows) the light is N stratified, seeded points on its
  surface (:func:`render3d.shadows.area_light_samples`), each a point light with
  ``I_l = L_e (A / N) max(0, n_s . (P - s) / d)`` (``|...|`` when two-sided), n_s the light's normal
  at the sample: so nearby surfaces see the light's extent (and, with shadows, soft shadows). A
  sphere sampled this way radiates outwards only, from each sample's tangent plane.

Shading (``mode``):

- ``"flat"``: the model evaluated once per triangle, at its centroid with its face normal (and the
  eye direction from the centroid): one colour per triangle (times the texture per pixel).
- ``"gouraud"``: evaluated at the three corners with the vertex normals from
  :func:`render3d.flatten.flatten`, the diffuse, specular parts of each light interpolated with the
  (perspective-correct) barycentrics of each pixel.
- ``"phong"``: the vertex normals interpolated with the barycentrics and **renormalised**, the model
  evaluated per pixel at the interpolated world position.

Per pixel in every mode: shadows (each light's visibility is looked up at the pixel's own surface
point, with its geometric normal, and multiplies that light's interpolated or per-triangle term),
textures (the colour at the pixel's uv multiplies k_d and k_a; :mod:`render3d.texture`) and bump
mapping. **Bump mapping needs a normal per pixel**: ``"phong"`` perturbs the interpolated normal;
``"flat"`` perturbs the face normal per pixel and lights it with the centroid's position and eye
direction (so a constant height field gives exactly the flat colour); ``"gouraud"`` cannot carry a
per-pixel normal through interpolated colours, so **bump-mapped materials are shaded per pixel
(as in Phong) in Gouraud mode**, other materials as Gouraud. Textures and bump maps apply to
triangles with uvs (``tri_has_uv``); spheres and triangles without uvs are untextured.

Surfaces are lit two-sided: a triangle seen from the back of its winding normal has its normals
flipped towards the viewer, and so does the inside of a sphere. Spheres are always shaded per pixel
with their exact normal (all three modes). Emission: the material's ``emission``, plus an area light's
radiance where its surface is seen from an emitting side. Pixels that see nothing get
``Scene.background``.

Fog (``Scene.fog``, with ``fog=True``) is applied last: ``C = f C_surface + (1 - f) C_fog`` with
:func:`fog_factor` of the distance from the eye (perspective: the Euclidean distance to the eye;
orthographic: the view depth, the distance from the eye plane). Pixels that see nothing are at
infinite distance, so they get the fog colour (f = 0), except exponential fog of density 0 (no fog,
f = 1 everywhere). Output: (H, W, 3) linear RGB float32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from colorproc.jit import njit

from .camera import generate_rays, projection_matrix, view_matrix
from .scene import AreaLight, DirectionalLight, PointLight

__all__ = ["SHADING_MODES", "illuminate", "shade", "fog_factor", "light_terms", "LightTerm", "AREA_LIGHT_K",
           "MIN_DENOMINATOR", "DEFAULT_SHADOW_SAMPLES", "MAX_SHADOW_SAMPLES"]

SHADING_MODES = ("flat", "gouraud", "phong")
#: The constant K of area lights (centre and samples).
AREA_LIGHT_K = 1.0
#: Lower bound of ``d + K``.
MIN_DENOMINATOR = 1e-9
#: Points per area light in :func:`shade` (lighting and soft shadows).
DEFAULT_SHADOW_SAMPLES = 16
#: Largest ``shadow_samples`` accepted.
MAX_SHADOW_SAMPLES = 4096


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


@dataclass(frozen=True, eq=False)
class LightTerm:
    """One term of the sum over lights: ``kind`` ``"point"`` (``position``), ``"directional"``
    (``position`` holds the unit direction *to* the light) or ``"emitter"`` (a point of an area
    light at ``position`` radiating with the cosine about ``normal``, ``|cos|`` unless
    ``one_sided``); ``rgb`` its I_l (for an emitter the radiance times its share of the area),
    ``K`` its constant, ``light`` its index in ``scene.lights``, ``area`` whether it belongs to an
    area light (whose own surface its shadow map leaves out)."""

    kind: str
    position: np.ndarray
    rgb: np.ndarray
    K: float
    light: int
    area: bool = False
    normal: np.ndarray | None = None
    one_sided: bool = True


def light_terms(flat, samples: int = 1, seed: int = 0) -> list:
    """The :class:`LightTerm` s of ``flat``'s lights: point lights, directional lights, then area
    lights (each one term at its centre for ``samples`` = 1, else ``samples`` stratified points
    seeded by ``(seed, light index)``), in ``scene.lights`` order within each group."""
    from .shadows import area_light_samples

    lights = flat.scene.lights
    out = []
    pts = [i for i, l in enumerate(lights) if isinstance(l, PointLight)]
    for k, i in enumerate(pts):
        out.append(LightTerm("point", flat.point_positions[k], flat.point_rgb[k], float(flat.point_k[k]), i))
    dirs = [i for i, l in enumerate(lights) if isinstance(l, DirectionalLight)]
    for k, i in enumerate(dirs):
        out.append(LightTerm("directional", -flat.directional_directions[k], flat.directional_rgb[k], 0.0, i))
    for a, li in enumerate(flat.area_lights):
        li = int(li)
        light: AreaLight = lights[li]
        if samples <= 1:
            if light.shape == "rectangle":
                out.append(LightTerm("emitter", light.to_world[:3, 3].copy(), flat.area_rgb[a] * light.area,
                                     AREA_LIGHT_K, li, True, light.normal, light.one_sided))
            else:
                out.append(LightTerm("point", light.center, flat.area_rgb[a] * np.pi * light.radius**2,
                                     AREA_LIGHT_K, li, True))
        else:
            P, N = area_light_samples(light, samples, seed, li)
            rgb = flat.area_rgb[a] * (light.area / samples)
            for s in range(samples):
                out.append(LightTerm("emitter", P[s], rgb, AREA_LIGHT_K, li, True, N[s], light.one_sided))
    return out


@njit(cache=True, nogil=True)
def _term_kernel(kind, pos, rgb, K, ne, one_sided, P, N, V, ks, shin, diff, spec):
    """One light term at every point (kind 0 point, 1 directional, 2 emitter); see :func:`_term`."""
    for i in range(P.shape[0]):
        nx, ny, nz = N[i, 0], N[i, 1], N[i, 2]
        if kind == 1:
            lx, ly, lz = pos[0], pos[1], pos[2]
            scale = 1.0
        else:
            dx, dy, dz = pos[0] - P[i, 0], pos[1] - P[i, 1], pos[2] - P[i, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > 0.0:
                lx, ly, lz = dx / d, dy / d, dz / d
            else:
                lx, ly, lz = nx, ny, nz
            scale = 1.0 / max(d + K, MIN_DENOMINATOR)
            if kind == 2:
                ce = -(lx * ne[0] + ly * ne[1] + lz * ne[2])
                scale *= max(ce, 0.0) if one_sided else abs(ce)
        nl = nx * lx + ny * ly + nz * lz
        cos_t = max(nl, 0.0)
        has_spec = ks[i, 0] != 0.0 or ks[i, 1] != 0.0 or ks[i, 2] != 0.0
        ca = 0.0
        if has_spec and nl > 0.0:
            rx, ry, rz = 2.0 * nl * nx - lx, 2.0 * nl * ny - ly, 2.0 * nl * nz - lz
            ca = max(rx * V[i, 0] + ry * V[i, 1] + rz * V[i, 2], 0.0)
        for c in range(3):
            w = rgb[c] * scale
            diff[i, c] = w * cos_t
            spec[i, c] = w * ks[i, c] * ca ** shin[i] if has_spec else 0.0


_KINDS = {"point": 0, "directional": 1, "emitter": 2}


def _term(t: LightTerm, P, N, V, ks, n):
    """(diffuse irradiance ``I_l / (d + K) cos(theta)``, specular ``I_l / (d + K) k_s cos(alpha)^n``),
    each (k, 3), of one light term at points P (k, 3) with unit normals N and eye directions V."""
    P = np.ascontiguousarray(P, np.float64)
    k = len(P)
    diff = np.empty((k, 3))
    spec = np.empty((k, 3))
    ne = np.zeros(3) if t.normal is None else np.asarray(t.normal, np.float64)
    _term_kernel(_KINDS[t.kind], np.asarray(t.position, np.float64), np.asarray(t.rgb, np.float64), float(t.K), ne,
                 bool(t.one_sided), P, np.ascontiguousarray(N, np.float64),
                 np.ascontiguousarray(np.broadcast_to(V, P.shape), np.float64), np.ascontiguousarray(ks, np.float64),
                 np.ascontiguousarray(np.reshape(n, -1), np.float64), diff, spec)
    return diff, spec


def illuminate(flat, points, normals, to_eye, materials, *, samples: int = 1, seed: int = 0) -> np.ndarray:
    """The illumination model at world ``points`` (N, 3) with unit ``normals`` and unit ``to_eye``
    directions (N, 3) for material indices ``materials`` (N,); (N, 3) float64 linear RGB. No shadows
    and no texture; area lights at their centre (``samples`` = 1) or by ``samples`` points."""
    P = np.asarray(points, np.float64).reshape(-1, 3)
    N = np.asarray(normals, np.float64).reshape(-1, 3)
    V = np.asarray(to_eye, np.float64).reshape(-1, 3)
    m = np.asarray(materials).reshape(-1)
    kd, ks, n = flat.mat_diffuse[m], flat.mat_specular[m], flat.mat_shininess[m][:, None]
    diff = np.zeros_like(P)
    spec = np.zeros_like(P)
    for t in light_terms(flat, _check_samples(samples), seed):
        d, s = _term(t, P, N, V, ks, n)
        diff += d
        spec += s
    return flat.scene.ambient * flat.mat_ambient[m] + kd * diff + spec


def fog_factor(fog, distance) -> np.ndarray:
    """The fraction f of the surface colour kept by :class:`render3d.scene.Fog` ``fog`` at eye
    ``distance`` (array, scene units, >= 0; +inf allowed): ``"linear"``
    ``clip((end - d) / (end - start), 0, 1)`` (1 up to ``start``, 0 from ``end``),
    ``"exponential"`` ``exp(-density d)``, ``"exponential2"`` ``exp(-(density d)^2)``; density 0
    gives 1 everywhere (also at infinity)."""
    d = np.asarray(distance, np.float64)
    if np.isnan(d).any():
        raise ValueError("fog distance contains NaN")
    if fog.mode == "linear":
        with np.errstate(invalid="ignore"):
            return np.clip((fog.end - d) / (fog.end - fog.start), 0.0, 1.0)
    if fog.density == 0:
        return np.ones_like(d)
    x = fog.density * d
    return np.exp(-x) if fog.mode == "exponential" else np.exp(-(x * x))


def _to_eye(camera, points):
    if camera.projection == "perspective":
        return _unit(camera.eye - points)
    return np.broadcast_to(-camera.forward, points.shape)


def _emission(flat, prim, front):
    """Emitted radiance of primitives ``prim`` seen from their front (``front`` bool) or back."""
    e = flat.mat_emission[flat.prim_material[prim]].copy()
    li = flat.prim_light[prim]
    if (li >= 0).any():
        lut = {int(s): a for a, s in enumerate(flat.area_lights)}
        for k in np.flatnonzero(li >= 0):
            a = lut[int(li[k])]
            if front[k] or not flat.area_one_sided[a]:
                e[k] += flat.area_rgb[a]
    return e


def _check_samples(samples) -> int:
    try:
        n = int(samples)
    except (TypeError, ValueError):
        raise ValueError(f"shadow_samples must be an integer, got {samples!r}") from None
    if n != samples or not 1 <= n <= MAX_SHADOW_SAMPLES:
        raise ValueError(f"shadow_samples must be an integer in [1, {MAX_SHADOW_SAMPLES}], got {samples!r}")
    return n


def _texture_filter(textures):
    from .texture import TEXTURE_FILTERS, filter_name

    if textures is True:
        return "trilinear"
    if textures is False or textures is None:
        return None
    try:
        return filter_name(textures)
    except ValueError:
        raise ValueError(f"textures must be True, False or a filter ({', '.join(TEXTURE_FILTERS)}), "
                         f"got {textures!r}") from None


class _Group:
    """Pixels whose light terms are evaluated the same way: ``pix`` their indices among the hit
    pixels; evaluation points ``P``, normals ``N``, eye directions ``V``, materials ``m``; ``expand``
    maps (k, 3) evaluation values to (len(pix), 3) pixel values."""

    def __init__(self, pix, P, N, V, m, expand):
        self.pix, self.P, self.N, self.V, self.expand = pix, P, N, V, expand
        self.m = m


def shade(flat, visibility, width: int, height: int, mode: str = "phong", camera=None, *, shadows: bool = False,
          shadow_samples: int = DEFAULT_SHADOW_SAMPLES, shadow_bias=None, shadow_resolution=None,
          shadow_pcf: int = 1, textures=True, fog: bool = True, seed: int = 0) -> np.ndarray:
    """Shade a visibility result (:class:`render3d.raster.RasterBuffers`) of ``flat``; see the module
    docstring. ``mode``: ``"flat"``, ``"gouraud"`` or ``"phong"``.

    ``shadows``: shadow maps per light (:mod:`render3d.shadows`); ``shadow_samples``: points per area
    light (lighting and soft shadows; 1: the centre); ``shadow_bias``: (constant in texels, slope
    scale), default :data:`render3d.shadows.DEFAULT_SHADOW_BIAS`; ``shadow_resolution``: texels per
    map side, default ``max(64, width, height)``; ``shadow_pcf``: odd k, k x k percentage-closer
    filtering (1: off); ``textures``: ``True`` (trilinear mipmapping), ``False``, or a filter of
    :data:`render3d.texture.TEXTURE_FILTERS`; ``fog``: apply ``Scene.fog``; ``seed``: of the area
    light samples."""
    from .shadows import _check_resolution, check_bias, cube_map, directional_map

    key = str(mode).strip().lower()
    if key not in SHADING_MODES:
        raise ValueError(f"unknown shading {mode!r}; valid shadings: {', '.join(SHADING_MODES)}")
    samples = _check_samples(shadow_samples)
    bias = check_bias(shadow_bias)
    filt = _texture_filter(textures)
    res = max(64, int(width), int(height)) if shadow_resolution is None else _check_resolution(shadow_resolution)
    pcf = int(shadow_pcf)
    if pcf != shadow_pcf or pcf < 1 or pcf % 2 == 0 or pcf > 15:
        raise ValueError(f"shadow_pcf must be an odd integer in [1, 15], got {shadow_pcf!r}")
    cam = flat.scene.camera if camera is None else camera
    ids = visibility.primitive_id
    if ids.shape != (height, width):
        raise ValueError(f"visibility buffers are {ids.shape[1]} x {ids.shape[0]}, expected {width} x {height}")
    img = np.empty((height, width, 3), np.float64)
    img[...] = flat.scene.background
    T = flat.n_triangles
    rows, cols = np.nonzero(ids >= 0)
    pid = ids[rows, cols]
    n_hit = len(pid)
    P = np.zeros((n_hit, 3))        # the pixel's surface point
    Ng = np.zeros((n_hit, 3))       # its geometric normal, towards the viewer
    mat = flat.prim_material[pid] if n_hit else np.zeros(0, np.int32)
    tex = np.ones((n_hit, 3))
    emis = np.zeros((n_hit, 3))
    groups = []
    tri_pix = np.flatnonzero(pid < T)
    if len(tri_pix):
        from . import texture as _tx

        tid = pid[tri_pix]
        b = visibility.barycentrics[rows[tri_pix], cols[tri_pix]]
        bary = np.stack([1.0 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], axis=1)  # (n, 3)
        used, inv = np.unique(tid, return_inverse=True)
        corners = flat.tri_vertices[used]                                    # (u, 3, 3)
        centroid = corners.mean(axis=1)
        fn = flat.tri_face_normals[used]
        sign = np.where(_dot(fn, _to_eye(cam, centroid)) < 0, -1.0, 1.0)    # two-sided lighting
        tmat = flat.tri_material[used]
        Pt = np.einsum("nk,nkc->nc", bary, corners[inv])
        P[tri_pix] = Pt
        Ng[tri_pix] = fn[inv] * sign[inv][:, None]
        emis[tri_pix] = _emission(flat, used, sign > 0)[inv]
        mt = tmat[inv]
        has_uv = flat.tri_has_uv[used][inv]
        tex_idx = flat.mat_texture[mt] if filt is not None else np.full(len(mt), -1)
        bump_idx = flat.mat_bump_map[mt]
        textured = has_uv & (tex_idx >= 0)
        bumped = has_uv & (bump_idx >= 0)
        uv = duvx = duvy = None
        cache = _tx.TextureCache()
        if textured.any() or bumped.any():
            uv = np.einsum("nk,nkc->nc", bary, flat.tri_uvs[used][inv])
        if textured.any():
            view = view_matrix(cam)
            proj = projection_matrix(cam, width, height)[[0, 1, 3]]
            k = np.flatnonzero(textured)
            cw = corners[inv[k]] @ view[:3, :3].T + view[:3, 3]
            clip = cw @ proj[:, :3].T + proj[:, 3]                           # (n, 3 corners, xyw)
            nx = 2.0 * (cols[tri_pix[k]] + 0.5) / width - 1.0
            ny = 1.0 - 2.0 * (rows[tri_pix[k]] + 0.5) / height
            duvx, duvy = _tx.uv_derivatives(clip, flat.tri_uvs[used][inv[k]], nx, ny, width, height)
            for ti in np.unique(tex_idx[k]):
                sel = tex_idx[k] == ti
                mip = cache.texture(flat.image_paths[int(ti)])
                tex[tri_pix[k[sel]]] = _tx.sample(mip, uv[k[sel]], duvx[sel], duvy[sel], filt)[:, :3]
        Vt = _to_eye(cam, Pt)
        if key == "phong" or bumped.any():
            if key == "flat":
                base_N = fn[inv] * sign[inv][:, None]
            else:
                base_N = _unit(np.einsum("nk,nkc->nc", bary, flat.tri_normals[used][inv])) * sign[inv][:, None]
            Ns = base_N.copy()
            if bumped.any():
                Pu, Pv, ok = _tx.uv_tangents(corners, flat.tri_uvs[used])
                k = np.flatnonzero(bumped)
                for bi in np.unique(bump_idx[k]):
                    sel = k[bump_idx[k] == bi]
                    mip = cache.height(flat.image_paths[int(bi)])
                    Ns[sel] = _tx.bump_normals(mip, uv[sel], base_N[sel], Pu[inv[sel]], Pv[inv[sel]],
                                               flat.mat_bump_scale[mt[sel]])
            per_pixel = np.ones(len(tid), bool) if key == "phong" else bumped
            q = np.flatnonzero(per_pixel)
            if key == "flat":   # bumped flat: the centroid's position and eye direction
                Pe = centroid[inv[q]]
                Ve = _to_eye(cam, Pe)
            else:
                Pe, Ve = Pt[q], Vt[q]
            groups.append(_Group(tri_pix[q], Pe, Ns[q], Ve, mt[q], lambda v: v))
        else:
            per_pixel = np.zeros(len(tid), bool)
        rest = np.flatnonzero(~per_pixel)
        if len(rest):
            u2, inv2 = np.unique(inv[rest], return_inverse=True)            # triangles of these pixels
            if key == "flat":
                c = centroid[u2]
                groups.append(_Group(tri_pix[rest], c, fn[u2] * sign[u2][:, None], _to_eye(cam, c), tmat[u2],
                                     lambda v, i=inv2: v[i]))
            else:   # gouraud
                cp = corners[u2].reshape(-1, 3)
                cn = (flat.tri_normals[used][u2] * sign[u2][:, None, None]).reshape(-1, 3)
                br = bary[rest]
                groups.append(_Group(tri_pix[rest], cp, cn, _to_eye(cam, cp), np.repeat(tmat[u2], 3),
                                     lambda v, i=inv2, w=br: np.einsum("nk,nkc->nc", w, v.reshape(-1, 3, 3)[i])))
    sph_pix = np.flatnonzero(pid >= T)
    if len(sph_pix):
        r, c = rows[sph_pix], cols[sph_pix]
        o, d = generate_rays(cam, width, height, c + 0.5, r + 0.5)
        vd = visibility.depth[r, c].astype(np.float64)
        t = vd / _dot(d, cam.forward)
        Ps = o + t[:, None] * d
        s = pid[sph_pix] - T
        Ns = _unit(Ps - flat.sphere_centers[s])
        Vs = _to_eye(cam, Ps)
        outside = _dot(Ns, Vs) >= 0
        Ns = np.where(outside[:, None], Ns, -Ns)
        P[sph_pix] = Ps
        Ng[sph_pix] = Ns
        emis[sph_pix] = _emission(flat, pid[sph_pix], outside)
        groups.append(_Group(sph_pix, Ps, Ns, Vs, mat[sph_pix], lambda v: v))

    diff = np.zeros((n_hit, 3))
    spec = np.zeros((n_hit, 3))
    if n_hit:
        for term in light_terms(flat, samples, seed):
            dt = np.empty((n_hit, 3))
            st = np.empty((n_hit, 3))
            for g in groups:
                ks, sh = flat.mat_specular[g.m], flat.mat_shininess[g.m][:, None]
                d_, s_ = _term(term, g.P, g.N, g.V, ks, sh)
                dt[g.pix] = g.expand(d_)
                st[g.pix] = g.expand(s_)
            if shadows:
                if term.kind == "directional":
                    sm = directional_map(flat, -term.position, res)
                elif term.kind == "point":
                    sm = cube_map(flat, term.position, res, exclude_light=term.light if term.area else None)
                else:
                    sm = cube_map(flat, term.position, res, axis=term.normal, hemisphere=term.one_sided,
                                  exclude_light=term.light)
                vis = sm.visibility(P, Ng, bias, pcf)[:, None]
                dt *= vis
                st *= vis
            diff += dt
            spec += st
        col = flat.scene.ambient * flat.mat_ambient[mat] * tex + flat.mat_diffuse[mat] * tex * diff + spec + emis
        img[rows, cols] = col
    fg = flat.scene.fog
    if fog and fg is not None:
        dist = np.full((height, width), np.inf)
        if n_hit:
            if cam.projection == "perspective":
                dist[rows, cols] = np.linalg.norm(P - cam.eye, axis=1)
            else:
                dist[rows, cols] = visibility.depth[rows, cols]
        f = fog_factor(fg, dist)[:, :, None]
        img = f * img + (1.0 - f) * fg.color
    return img.astype(np.float32)
