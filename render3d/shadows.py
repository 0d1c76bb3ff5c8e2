"""Shadow maps: visibility from each light by our own z-buffer, and stratified area-light samples.

The syllabus: "by applying hidden-surface methods with pretending that the position of a light
source is the viewing position, we can find which surface sections cannot be seen from the light
source"; shadowed points are lit by ambient light only. :func:`render3d.shading.shade` (``shadows=True``)
multiplies each light's term by the visibility this module returns (ambient and emission stay).

Maps
----
Every map is rendered with :func:`render3d.raster.rasterize` (triangles rasterised with the top-left
rule, spheres ray-cast) through a *light camera*, with **reversed-Z** float32 depth (so the depth
order stays exact however small ``near`` is); the map keeps the float32 **view depth** (distance
along the light camera's axis, scene units; +inf where nothing is seen) of the nearest surface at
each texel centre.

- **Point lights**: a cube map, six 90-degree perspective faces along +-x, +-y, +-z of the world,
  ``resolution`` x ``resolution`` each.
- **Directional lights**: one orthographic ``resolution`` x ``resolution`` map looking along the
  light, fitted to the scene's bounding box (its square covers the projection of the whole box,
  with a texel of margin).
- **Area lights**: with ``samples`` = 1 the light acts from its centre (a rectangle with its
  Lambertian cosine, a sphere as a point light); otherwise ``samples`` stratified, seeded points on
  the light (:func:`area_light_samples`), each a point light of 1/N of the light's power radiating
  with the cosine about the light's normal there. Each sample gets its own map: the **hemisphere**
  along the emitting normal (five faces of a cube whose +z face looks along the normal; a two-sided
  rectangle gets all six), so the light's contribution averaged over the samples gives soft
  shadows. An area light's own surface is left out of its maps (it would otherwise occlude itself).

Near and far of the light cameras are fitted to the scene's bounding box (near = 1e-6 x far).

Lookup and bias
---------------
A point P is projected into the map (for a cube: the face whose axis has the largest component of
P - light, the major axis; ties go to the first of +x, -x, +y, -y, +z, -z), giving its view depth
z_P and map position (u, v) in NDC. The texel containing (u, v) is compared: P is **lit** when::

    z_P <= z_map + bias,   bias = c * texel + s * ( |dz/du| |u_t - u| + |dz/dv| |v_t - v| )

with ``texel`` the world size of one texel at P (``2 z_P tan(45 deg) / resolution`` for a cube
face, ``extent / resolution`` for the orthographic map), (u_t, v_t) the texel's centre, and dz/du,
dz/dv the slope of the plane through P with P's **geometric** normal, seen from the light (so the
second term is the depth change of that plane between P and the texel centre where the map sampled
it: ``s = 1`` removes a plane's self-shadowing exactly, up to rounding; the slope is capped at
``SLOPE_CAP``). ``bias=(c, s)``; default :data:`DEFAULT_SHADOW_BIAS` = (0.5, 1.5): half a texel
constant and 50 % margin on the slope. ``bias=(0, 0)`` shows shadow acne (about half of a lit
plane tilted to the light is wrongly shadowed). Larger biases detach shadows from their casters
("peter panning") by about the bias.

``pcf`` (odd k >= 1): percentage-closer filtering, the fraction of lit tests over the k x k texels
around P's texel (each with the bias of its own offset); 1 (default) is the plain binary test.
Taps beyond a face's edge are clamped to the edge texel. Points outside the orthographic map or in
the missing back face of a hemisphere count as lit (they receive nothing from that light anyway).

Resolution: the caller's; :func:`render3d.shading.shade` uses ``max(width, height)`` of the image
(at least 64) unless given ``shadow_resolution``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from colorproc.jit import njit

from .camera import look_at, view_matrix
from .raster import rasterize
from .scene import Camera

__all__ = ["DEFAULT_SHADOW_BIAS", "SLOPE_CAP", "ShadowMap", "cube_map", "directional_map", "scene_bounds",
           "area_light_samples", "stratified_square", "check_bias"]

#: (constant in texels, slope scale).
DEFAULT_SHADOW_BIAS = (0.5, 1.5)
#: Largest depth slope ``|dz/dx|`` the slope-scaled bias uses (grazing angles).
SLOPE_CAP = 20.0
#: Largest shadow-map side accepted.
MAX_RESOLUTION = 8192


def check_bias(bias):
    """``bias`` as a (constant, slope) float pair (``None``: the default); ValueError if bad."""
    if bias is None:
        return DEFAULT_SHADOW_BIAS
    try:
        arr = np.asarray(bias, np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"shadow_bias must be a (constant, slope) pair of numbers, got {bias!r}") from None
    if arr.size == 1:
        arr = np.array([arr[0], DEFAULT_SHADOW_BIAS[1]])
    if arr.size != 2 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"shadow_bias must be a (constant, slope) pair of finite numbers >= 0, got {bias!r}")
    return float(arr[0]), float(arr[1])


def _check_resolution(resolution) -> int:
    try:
        r = int(resolution)
    except (TypeError, ValueError):
        raise ValueError(f"shadow resolution must be an integer, got {resolution!r}") from None
    if r != resolution or not 1 <= r <= MAX_RESOLUTION:
        raise ValueError(f"shadow resolution must be an integer in [1, {MAX_RESOLUTION}], got {resolution!r}")
    return r


def scene_bounds(flat):
    """(lo, hi) world bounding box of every triangle and sphere of ``flat``."""
    pts = [flat.tri_vertices.reshape(-1, 3)]
    if flat.n_spheres:
        r = flat.sphere_radii[:, None]
        pts += [flat.sphere_centers - r, flat.sphere_centers + r]
    p = np.concatenate(pts)
    return p.min(axis=0), p.max(axis=0)


def _without_light(flat, light):
    """``flat`` without the primitives of scene light ``light`` (None: unchanged); depth-only use."""
    if light is None:
        return flat
    t = flat.tri_light != light
    s = flat.sphere_light != light
    if t.all() and s.all():
        return flat
    return dataclasses.replace(flat, tri_vertices=np.ascontiguousarray(flat.tri_vertices[t]),
                               sphere_centers=np.ascontiguousarray(flat.sphere_centers[s]),
                               sphere_radii=np.ascontiguousarray(flat.sphere_radii[s]))


@dataclasses.dataclass(frozen=True, eq=False)
class ShadowMap:
    """Depth maps of one light position or direction: ``views`` (F, 4, 4) world-to-light-camera
    matrices, ``depth`` (F, R, R) float32 view depth (+inf empty), ``ortho`` (orthographic map),
    ``sx`` (tan of the half angle, 1 for cube faces; the half extent for orthographic)."""

    views: np.ndarray
    depth: np.ndarray
    ortho: bool
    sx: float

    @property
    def resolution(self) -> int:
        return int(self.depth.shape[1])

    def visibility(self, points, normals, bias=None, pcf: int = 1) -> np.ndarray:
        """Fraction (N,) float64 in [0, 1] of the light reaching world ``points`` (N, 3) with
        geometric ``normals`` (N, 3; either orientation); see the module docstring."""
        c, s = check_bias(bias)
        k = int(pcf)
        if k != pcf or k < 1 or k % 2 == 0 or k > 15:
            raise ValueError(f"pcf must be an odd integer in [1, 15], got {pcf!r}")
        P = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 3))
        N = np.ascontiguousarray(np.asarray(normals, np.float64).reshape(-1, 3))
        if len(P) != len(N):
            raise ValueError(f"points and normals differ in length: {len(P)} and {len(N)}")
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(N))):
            raise ValueError("points and normals must be finite (got NaN or infinity)")
        out = np.empty(len(P))
        _lookup(P, N, self.views, self.ortho, self.sx, self.depth, c, s, k, SLOPE_CAP, out)
        return out


def _face_frames(axis=None):
    """Six (forward, up) pairs of a cube: +x, -x, +y, -y, +z, -z of the frame whose z is ``axis``."""
    if axis is None:
        e = np.eye(3)
    else:
        z = np.asarray(axis, np.float64)
        z = z / np.linalg.norm(z)
        a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(a, z)
        x /= np.linalg.norm(x)
        e = np.stack([x, np.cross(z, x), z])
    ex, ey, ez = e
    return [(ex, ey), (-ex, ey), (ey, ez), (-ey, -ez), (ez, ey), (-ez, ey)]


def _distance_range(flat, position):
    lo, hi = scene_bounds(flat)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    far = float(np.linalg.norm(corners - position, axis=1).max())
    far = far * 1.01 + 1e-9 * max(1.0, float(np.abs(corners).max()))
    return far * 1e-6, far


def cube_map(flat, position, resolution: int, *, axis=None, hemisphere: bool = False, exclude_light=None) -> ShadowMap:
    """Cube (or, with ``hemisphere``, the five faces around ``axis``) shadow map from ``position``.
    ``exclude_light``: a ``scene.lights`` index whose own primitives are left out."""
    res = _check_resolution(resolution)
    pos = np.asarray(position, np.float64).reshape(3)
    if not np.all(np.isfinite(pos)):
        raise ValueError(f"light position must be finite, got {pos.tolist()}")
    src = _without_light(flat, exclude_light)
    frames = _face_frames(axis)
    if hemisphere:
        frames = frames[:5]          # drop the face looking against the axis
    near, far = _distance_range(flat, pos)
    views, depth = [], []
    for fwd, up in frames:
        cam = Camera(to_world=look_at(pos, pos + fwd, up), fov=90.0, fov_axis="y", near=near, far=far)
        views.append(view_matrix(cam))
        if src.n_primitives:
            depth.append(rasterize(src, res, res, reversed_z=True, camera=cam).depth)
        else:
            depth.append(np.full((res, res), np.inf, np.float32))
    return ShadowMap(views=np.ascontiguousarray(np.array(views)), depth=np.ascontiguousarray(np.array(depth)),
                     ortho=False, sx=1.0)


def directional_map(flat, direction, resolution: int) -> ShadowMap:
    """Orthographic shadow map looking along the unit travel ``direction``, fitted to the scene."""
    res = _check_resolution(resolution)
    d = np.asarray(direction, np.float64).reshape(3)
    nd = float(np.linalg.norm(d))
    if not np.isfinite(nd) or nd == 0.0:
        raise ValueError(f"light direction must be finite and non-zero, got {d.tolist()}")
    d = d / nd
    lo, hi = scene_bounds(flat)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-9 * max(1.0, float(np.abs(centre).max())))
    margin = 0.01 * radius
    up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    eye = centre - d * (radius + margin)
    m = look_at(eye, centre, up)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    q = (corners - eye) @ m[:3, :2]
    half = float(np.abs(q).max()) * (1.0 + 2.0 / res) + 1e-12 * radius
    cam = Camera(to_world=m, projection="orthographic", ortho_extent=2.0 * half, fov_axis="y",
                 near=0.5 * margin, far=2.0 * radius + 1.5 * margin)
    depth = rasterize(flat, res, res, reversed_z=True, camera=cam).depth
    return ShadowMap(views=view_matrix(cam)[None].copy(), depth=depth[None].copy(), ortho=True, sx=half)


@njit(cache=True, nogil=True)
def _lookup(P, Ng, views, ortho, sx, depth, c_bias, s_bias, pcf, cap, out):
    F = views.shape[0]
    R = depth.shape[1]
    half = pcf // 2
    inv_cap = 1.0 / cap
    for i in range(P.shape[0]):
        px, py, pz = P[i, 0], P[i, 1], P[i, 2]
        best = 0
        bz = -1e300
        if F > 1:
            for f in range(F):
                z = -(views[f, 2, 0] * px + views[f, 2, 1] * py + views[f, 2, 2] * pz + views[f, 2, 3])
                if z > bz:
                    bz = z
                    best = f
        V = views[best]
        x = V[0, 0] * px + V[0, 1] * py + V[0, 2] * pz + V[0, 3]
        y = V[1, 0] * px + V[1, 1] * py + V[1, 2] * pz + V[1, 3]
        qz = V[2, 0] * px + V[2, 1] * py + V[2, 2] * pz + V[2, 3]
        z = -qz
        nx = V[0, 0] * Ng[i, 0] + V[0, 1] * Ng[i, 1] + V[0, 2] * Ng[i, 2]
        ny = V[1, 0] * Ng[i, 0] + V[1, 1] * Ng[i, 1] + V[1, 2] * Ng[i, 2]
        nz = V[2, 0] * Ng[i, 0] + V[2, 1] * Ng[i, 1] + V[2, 2] * Ng[i, 2]
        if ortho:
            un = x / sx
            vn = y / sx
            if not (abs(un) <= 1.0 and abs(vn) <= 1.0) or not z > 0.0:
                out[i] = 1.0
                continue
            den = max(abs(nz), inv_cap)
            gu = sx * abs(nx) / den
            gv = sx * abs(ny) / den
            texel = 2.0 * sx / R
        else:
            if not z > 0.0:
                out[i] = 1.0
                continue
            un = x / (z * sx)
            vn = y / (z * sx)
            if not (abs(un) <= 1.0 + 1e-9 and abs(vn) <= 1.0 + 1e-9):
                out[i] = 1.0
                continue
            nq = abs(nx * x + ny * y + nz * qz)
            qn = math.sqrt(x * x + y * y + qz * qz)
            den = max(nq, qn * inv_cap)
            gu = sx * z * z * abs(nx) / den
            gv = sx * z * z * abs(ny) / den
            texel = 2.0 * sx * z / R
        col = (un + 1.0) * 0.5 * R
        row = (1.0 - vn) * 0.5 * R
        c0 = min(max(int(math.floor(col)), 0), R - 1)
        r0 = min(max(int(math.floor(row)), 0), R - 1)
        lit = 0
        for dr in range(-half, half + 1):
            r = min(max(r0 + dr, 0), R - 1)
            vt = 1.0 - 2.0 * (r + 0.5) / R
            for dc in range(-half, half + 1):
                c = min(max(c0 + dc, 0), R - 1)
                ut = 2.0 * (c + 0.5) / R - 1.0
                b = c_bias * texel + s_bias * (gu * abs(ut - un) + gv * abs(vt - vn))
                if z <= depth[best, r, c] + b:
                    lit += 1
        out[i] = lit / (pcf * pcf)


def stratified_square(n: int, rng) -> np.ndarray:
    """``n`` stratified points (n, 2) in [0, 1)^2: floor(sqrt(n)) columns whose widths are
    proportional to how many of the ``n`` equal-area cells they hold (so every cell has area 1/n),
    one uniformly jittered point (``rng``) per cell."""
    n = int(n)
    if n < 1:
        raise ValueError(f"the number of samples must be >= 1, got {n}")
    nx = max(1, int(math.isqrt(n)))
    counts = [n // nx + (1 if c < n % nx else 0) for c in range(nx)]
    out = np.empty((n, 2))
    k, x0 = 0, 0.0
    for m in counts:
        w = m / n
        for j in range(m):
            a, b = rng.random(2)
            out[k] = (x0 + a * w, (j + b) / m)
            k += 1
        x0 += w
    return out


def area_light_samples(light, n: int, seed: int = 0, light_index: int = 0):
    """``n`` stratified points on an :class:`render3d.scene.AreaLight` and the unit emitting normals
    there, each (n, 3). Rectangle: the square's (s, t) in [-1, 1]^2 under ``to_world``; sphere: the
    equal-area map z = 1 - 2 s, phi = 2 pi t. Seeded by ``(seed, light_index)``."""
    rng = np.random.default_rng([int(seed), int(light_index)])
    st = stratified_square(n, rng)
    if light.shape == "rectangle":
        loc = np.column_stack([2.0 * st - 1.0, np.zeros(len(st)), np.ones(len(st))])
        pts = loc @ light.to_world[:3].T
        nrm = np.broadcast_to(light.normal, pts.shape).copy()
    else:
        z = 1.0 - 2.0 * st[:, 0]
        r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        phi = 2.0 * np.pi * st[:, 1]
        nrm = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
        pts = light.center + light.radius * nrm
    return pts, nrm
