"""Recursive (Whitted) ray tracing over a flattened scene and its BVH, with soft shadows from area lights.

``raytrace(flat, width, height, ...)`` traces, for every pixel sample, a camera ray through the
:class:`render3d.accel.BVH` of the scene's triangles and analytic spheres; at each hit it adds the
emission seen, the direct light of every light (one shadow ray per point / directional light,
``light_samples`` per area light) and, while the depth and weight allow, spawns a mirror ray and a
refracted ray (and, with ``indirect=True``, one diffuse bounce). Everything is one numba kernel
over a batch of 16 x 16 pixel tiles (smaller ones when a pixel takes many samples), the batches
handed to numba's thread count of threads (:func:`colorproc.parallel.run_in_batches`), so a render
stops within one batch of a signal; each pixel is computed by one thread alone from counter-based
random numbers, so the image is bit-identical for any thread count and any batching.

Units: radiometric
------------------
The image is linear RGB **radiance** (float32).

- **Emission**: an area light's surface has radiance ``AreaLight.rgb`` on its emitting side(s); a
  camera (or mirror) ray reaching it sees that radiance. A ray reaching the *back* of a one-sided
  light sees no emission (only whatever its material reflects). A material's ``emission`` is
  radiance leaving both sides of the surface; it is seen by rays but not sampled as a light.
- **BRDF**: diffuse ``k_d / pi`` (a surface reflects k_d / pi of its irradiance per steradian) plus
  the Phong lobe ``k_s (n + 2) / (2 pi) cos^n(alpha)``, alpha between the mirror direction of the light
  direction about the normal and the direction to the viewer (0 where cos alpha < 0). The factor
  ``(n + 2) / (2 pi)`` normalises the lobe so that at normal incidence it reflects k_s of the
  irradiance (Lafortune and Willems' "modified Phong"); so ``k_d + k_s <= 1`` conserves energy. The
  lobe is evaluated for every light (point, directional, area samples); it is not sampled by rays.
- **Point lights**: radiant intensity ``I = PointLight.rgb`` (W/sr); irradiance ``I cos(theta) /
  d^2`` (``point_falloff="inverse-square"``, default), or the syllabus' empirical ``I cos(theta) /
  (d + K)`` with the light's K (``point_falloff="syllabus"``; the denominator at least 1e-9), the
  BRDF unchanged.
- **Directional lights**: ``DirectionalLight.rgb`` is the irradiance of a surface facing the light;
  a surface at angle theta receives ``rgb cos(theta)``.
- **Area lights** (soft shadows): ``light_samples`` stratified samples per light per shading point
  (a ``gx x gy`` jittered grid with ``gx gy = light_samples``, gx the largest divisor <= sqrt).
  *Rectangles* are sampled uniformly by **area** (estimator ``L_e f cos(theta) cos(theta_e) A /
  (N d^2)``), a one-sided rectangle lighting only points on its emitting side. *Spheres* seen from
  outside are sampled uniformly in the **solid angle** of the cone they subtend (estimator ``L_e f
  cos(theta) 2 pi (1 - cos theta_max) / N``, the hit point on the near side): only the receiver's
  cosine varies over the cone, so a small sphere gives almost no noise; from inside a two-sided
  sphere by area; the inside of a one-sided sphere is dark.
- **Ambient**: ``Scene.ambient * k_a`` (times the texture colour) at every hit, when the scene's
  ambient is non-zero (the bundled cornell-box has none).
- Surfaces are lit on both sides (the normals are turned towards the arriving ray); a light
  contributes only where it lies above both the shading normal and the geometric normal.
- Shadow rays see every surface as opaque (a transparent object casts a full shadow, as in Whitted's
  tracer); a shadow ray towards an area-light sample ignores that light's own primitives.
- Rays that leave the scene see ``Scene.background`` (radiance).

Textures and bump maps
----------------------
The conventions of :mod:`render3d.texture` and :mod:`render3d.shading` (the rasterising methods):
on a triangle with uvs (``FlatScene.tri_has_uv``) whose material has a ``texture``, the uv of the hit
(``b0 uv0 + b1 uv1 + b2 uv2`` from the ray's barycentrics, v up, **repeat** wrap) reads the
texture's linear RGB (sRGB files decoded, :func:`render3d.texture.load_texture_image`), which
multiplies ``k_d`` and ``k_a`` (not ``k_s``, ``reflectance``, ``transmittance`` or ``emission``) at
that shading point: in the direct light of every light, the ambient term and the weight of a
diffuse bounce (``indirect=True``). So a mirror or glass ray that reaches a textured surface sees
its texture too. ``textures=False`` ignores colour textures (bump maps stay, as in
:func:`render3d.shading.shade`).

**Filtering** (``textures``), with :func:`render3d.texture.sample`'s arithmetic:

- ``True`` / ``"trilinear"`` (default, as the rasteriser's): the box-filtered mipmap of
  :class:`render3d.texture.MipMap`, at the level of detail ``lambda = log2(rho)`` from a **ray
  cone** (Akenine-Möller et al., "Texture level of detail strategies for real-time ray tracing",
  2019): every camera ray carries a cone of the pixel's width (perspective: spread = pixel size at
  unit view depth times the ray's cosine to the viewing axis, so the width at the hit is view depth x
  pixel size, as a rasteriser's footprint; orthographic: constant width = pixel size), and ``rho =
  width / |cos theta_g| x sqrt(uv area / world area of the triangle) x sqrt(W H)`` texels of level 0
  (theta_g between the ray and the geometric normal). Mirror, refracted and diffuse children continue
  the cone from the hit's width with the same spread (surfaces treated as planar: a curved mirror's
  reflection gets too fine a level, i.e. it tends to bilinear). One footprint per pixel whatever
  ``spp`` (jittered samples each filter over the whole pixel). Face-on under an orthographic camera
  this is exactly the rasteriser's rho (isotropic maps); obliquely the rasteriser takes the longer of
  the two screen axes' footprints, the cone their isotropic estimate ``width / |cos|``.
- ``"bilinear"``: level 0 (the image itself) bilinearly, no mipmap (minified textures alias, noise
  that averages out with ``spp``).
- ``"nearest"``: the level-0 texel containing the point.

**Bump maps** (``bump_maps=True``): where the material has a ``bump_map`` (height map read with
:func:`render3d.texture.load_height_image`, values as stored, scaled by ``bump_scale``), the shading
normal (the interpolated vertex normal, already turned towards the arriving ray) is perturbed per
hit by Blinn's formula with the tangent frame of :func:`render3d.texture.uv_tangents` /
:func:`render3d.texture.bump_normals`: central differences of the bilinear height one texel of
level 0 either side, ``N' = (P_u + B_u n) x (P_v + B_v n)`` with P_u, P_v made orthogonal to n,
kept on n's side. A flat height field returns n bitwise (the image is unchanged); triangles with a
degenerate uv map are not bumped. The **geometric** normal still decides the side of the surface
(front / back, entering / leaving glass), the offset of spawned rays and which lights can reach the
point; a perturbed normal below the geometric hemisphere is replaced by the geometric normal (as an
interpolated one is). Spheres have no uvs: neither textured nor bumped (as in the rasteriser).

Storage: every image used is packed once per render into one float32 buffer with per-image
offsets, heights, widths (per mip level: colour textures with ``"trilinear"`` get their whole
pyramid, height maps and the other filters level 0 only) and channel count
(``settings["texture_slots"]`` images, ``settings["texels"]`` level-0 texels in all); a file used as
both a texture and a bump map is two images (decoded RGB and raw heights). Untextured materials
cost one branch per hit, and their images are bit-identical to a tracer without texturing (the
texture factor is exactly 1.0); the Cornell box at 128 x 128, 4 spp, one thread, took 0.068 s
against 0.063 s before texturing (best of 9, the machine shared; noise of a few per cent).

Recursion
---------
``max_depth`` counts secondary bounces: 0 computes emission and direct light at the first hit only
(what Mitsuba's ``direct`` integrator computes for diffuse scenes), 1 adds one reflection /
refraction, and so on. A spawned ray carries the product of the weights along its path (RGB); it is
not traced when its largest channel is below ``min_contribution`` (0 traces to ``max_depth``).

- **Reflection**: the mirror direction about the shading normal (the geometric normal where that
  would send the ray below the surface), weight ``reflectance``.
- **Refraction** (materials with ``transmittance > 0``: dielectrics): the ray *enters* when it
  arrives on the side of the geometric (winding / outward) normal, from index 1 into ``ior``, and
  *leaves* otherwise, from ``ior`` into 1 (no nested media: the outside of every object is vacuum).
  Snell's law with the shading normal; beyond the critical angle (``sin theta_t > 1``) there is total
  internal reflection. The exact unpolarised Fresnel equations (:func:`fresnel_dielectric`) give
  the reflectance ``F`` and transmittance ``T = 1 - F`` of the interface, and the weights are
  ``reflectance + transmittance F`` for the mirror ray and ``transmittance T`` for the refracted ray:
  ``transmittance`` is the part of the light that meets a dielectric interface (split by Fresnel),
  ``reflectance`` an extra mirror coating. Under total internal reflection F = 1. (A clear glass is
  ``Material(diffuse=0, transmittance=1, ior=1.5)``: the default ``diffuse`` of 0.8 would also light
  it as a matte surface.) Radiance is not
  scaled by ``(eta_t / eta_i)^2`` (it cancels for a ray entering and leaving a closed object).
- ``indirect=True`` (not part of the syllabus' tracer): at a surface with ``k_d > 0`` one extra ray in
  a cosine-distributed direction with weight ``k_d`` (the Lambertian BRDF sampled exactly), whose hit
  does not count an area light's emission (direct light already did); this turns the tracer into a
  path tracer with next-event estimation, for comparison with global illumination references.

Robust spawning: every secondary and shadow ray starts at the hit point moved by
:mod:`render3d.offset` (Wächter and Binder's integer-ULP offset along the geometric normal, on the
side the new ray leaves to) with ``tmin = 0``. The hit point is rebuilt from the barycentrics
(``b0 v0 + b1 v1 + b2 v2``) for triangles and re-projected onto the sphere for spheres, so its error
depends on the surface's coordinates only. ``offset="none"`` (for demonstration) starts the rays at
the rebuilt point itself.

Sampling
--------
- ``spp == 1``: one ray through the pixel centre (the classic tracer; the same ray as
  :func:`render3d.camera.generate_rays`). ``spp > 1``: a jittered ``gx x gy`` grid over the pixel
  (gx gy = spp, gx the largest divisor <= sqrt(spp)); the pixel is the mean (box filter).
- ``adaptive=True`` (needs ``spp >= 2``): after the ``spp`` samples of a pixel, if their luminance
  (Rec. 709 weights of linear RGB) has a contrast ``(Y_max - Y_min) / (Y_max + Y_min)`` above
  ``adaptive_threshold`` (default 0.1, Mitchell's criterion) and ``Y_max > 1e-6``, ``adaptive_spp``
  more samples (default ``3 spp``, on their own jittered grid) are taken and the pixel is the mean of
  all of them.
- ``spp`` may also be an (H, W) array of samples per pixel (each 0 to :data:`MAX_SPP`; a pixel of 0
  is skipped and left black, with no buffer values): every pixel's samples on its own jittered grid
  as above (one sample included: jittered, not the centre). :func:`render3d.render` renders to an
  error this way, more samples to the tiles whose noise costs most (:mod:`render3d.estimate`).
- Random numbers are a counter-based hash (SplitMix64's finaliser) of ``(seed, pixel, sample index,
  the path's branch sequence, dimension)``: a sample's numbers do not depend on the thread, the
  tile or the order of work.

Buffers
-------
``RaytraceResult.buffers`` is a :class:`render3d.raster.RasterBuffers` of the rays through the pixel
centres, with the conventions of :func:`render3d.visibility.raycast.visibility` (view depth in
``[near, far]``, zero-one NDC depth, lower id on exact ties; ``backface=True`` culls camera rays
only). Where ``spp == 1`` those are the rays traced; otherwise one extra ray per pixel
(``stats["buffer_rays"]``).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from colorproc.checks import check_choice
from colorproc.jit import njit
from colorproc.parallel import run_in_batches, run_over, thread_count

from .accel import BVH, _closest, _sphere_hit, new_stack
from .camera import _depth_coefficients, frustum_half_extents, generate_rays
from .flatten import FlatScene, flatten
from .offset import offset_point
from .raster import RasterBuffers
from .scene import Camera, Scene
from .texture import _bilinear_cell, _bilinear_channel

__all__ = ["raytrace", "direct_radiance_at", "RaytraceResult", "fresnel_dielectric", "refract_direction", "POINT_FALLOFFS",
           "OFFSETS", "TEXTURE_MODES", "TILE", "STATS", "MAX_SPP", "MAX_LIGHT_SAMPLES"]

POINT_FALLOFFS = ("inverse-square", "syllabus")
OFFSETS = ("ulp", "none")
#: Tile edge in pixels (the unit of parallel work and of the progress bar).
TILE = 16
#: Most samples per pixel (``spp``): the noise of a pixel's mean falls as 1 / sqrt(spp), so at 65,536
#: samples it is 1/256 of one sample's, under one step of the 8-bit output for any pixel whose samples
#: stay within its range; more only costs time (about 0.1 s a pixel at this count).
MAX_SPP = 1 << 16
#: Most shadow rays per area light and shading point, for the same reason.
MAX_LIGHT_SAMPLES = 1 << 12
#: Counters in ``RaytraceResult.stats`` (besides the derived totals).
STATS = ("primary_rays", "shadow_rays", "reflection_rays", "refraction_rays", "diffuse_rays",
         "buffer_rays", "intersection_tests", "shadow_rays_blocked", "adaptive_pixels", "samples")
_S_PRIM, _S_SHADOW, _S_REFL, _S_REFR, _S_DIFF, _S_BUF, _S_TESTS, _S_BLOCK, _S_ADAPT, _S_SAMP = range(10)
# Constant arguments of compiled calls as numpy scalars: numba types a Python constant as a literal
# and compiles the callee once more for each literal value it is given; these keep one signature
_NO, _YES, _NONE = np.bool_(False), np.bool_(True), np.int64(-1)

_GOLD = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_INV_2_53 = 1.0 / 9007199254740992.0
_MIN_DEN = 1e-9


# --------------------------------------------------------------------------- random numbers


@njit(cache=True, nogil=True)
def _mix64(x):
    """SplitMix64's finaliser (a bijection of uint64 with good avalanche)."""
    x = (x ^ (x >> np.uint64(30))) * _M1
    x = (x ^ (x >> np.uint64(27))) * _M2
    return x ^ (x >> np.uint64(31))


@njit(cache=True, nogil=True)
def _child(key, code):
    return _mix64(key ^ (np.uint64(code) * _GOLD))


@njit(cache=True, nogil=True)
def _rand(key, dim):
    """A uniform float64 in [0, 1) from a key and a dimension."""
    return float(_mix64(key + np.uint64(dim + 1) * _GOLD) >> np.uint64(11)) * _INV_2_53


@njit(cache=True, nogil=True)
def _grid(n):
    """(gx, gy) with gx gy = n and gx the largest divisor of n not above sqrt(n)."""
    gx = int(math.sqrt(n))
    while gx > 1 and n % gx != 0:
        gx -= 1
    return gx, n // gx


# --------------------------------------------------------------------------- optics


@njit(cache=True, nogil=True)
def _fresnel(cos_i, eta_i, eta_t):
    """(R, T, cos_t) of an unpolarised wave at a dielectric interface; total internal reflection gives
    (1, 0, 0). cos_i in [0, 1] (clamped). T comes from the transmission amplitudes, not 1 - R."""
    ci = min(max(cos_i, 0.0), 1.0)
    eta = eta_i / eta_t
    s2t = eta * eta * (1.0 - ci * ci)
    if s2t >= 1.0:
        return 1.0, 0.0, 0.0
    ct = math.sqrt(1.0 - s2t)
    a = eta_i * ci
    b = eta_t * ct
    c = eta_i * ct
    e = eta_t * ci
    if a + b == 0.0:  # grazing from outside: everything reflects
        return 1.0, 0.0, ct
    rs = (a - b) / (a + b)
    rp = (c - e) / (c + e)
    R = 0.5 * (rs * rs + rp * rp)
    if ci == 0.0:
        return 1.0, 0.0, ct
    ts = 2.0 * a / (a + b)
    tp = 2.0 * a / (c + e)
    k = b / a  # eta_t cos_t / (eta_i cos_i): the beam-width and impedance factor
    T = 0.5 * (ts * ts + tp * tp) * k
    return R, T, ct


def fresnel_dielectric(cos_i, eta_i, eta_t):
    """Unpolarised Fresnel reflectance and transmittance ``(R, T)`` (arrays of the broadcast shape)
    of light arriving at ``cos_i`` (cosine of the angle of incidence, in [0, 1]) from the medium of
    index ``eta_i`` onto one of index ``eta_t``: ``R = (R_s + R_p) / 2`` with ``r_s = (eta_i cos_i -
    eta_t cos_t) / (eta_i cos_i + eta_t cos_t)``, ``r_p = (eta_i cos_t - eta_t cos_i) / (eta_i cos_t +
    eta_t cos_i)``, and ``T`` from the transmission amplitudes ``t = 2 eta_i cos_i / (...)`` times
    ``eta_t cos_t / (eta_i cos_i)``. Beyond the critical angle ``asin(eta_t / eta_i)`` R = 1, T = 0.

    >>> [round(float(x), 6) for x in fresnel_dielectric(1.0, 1.0, 1.5)]
    [0.04, 0.96]
    """
    c, a, b = np.broadcast_arrays(np.asarray(cos_i, np.float64), np.asarray(eta_i, np.float64),
                                  np.asarray(eta_t, np.float64))
    if not (np.all(np.isfinite(c)) and np.all((c >= 0) & (c <= 1))):
        raise ValueError("cos_i must be finite and in [0, 1]")
    if not (np.all(a > 0) and np.all(b > 0) and np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("eta_i and eta_t must be positive and finite")
    R = np.empty(c.shape)
    T = np.empty(c.shape)
    for i in np.ndindex(c.shape):
        R[i], T[i], _ = _fresnel(float(c[i]), float(a[i]), float(b[i]))
    return (R, T) if c.ndim else (float(R), float(T))


@njit(cache=True, nogil=True)
def _refract(dx, dy, dz, nx, ny, nz, eta, cos_t):
    """Refracted unit direction of unit d at unit normal n (facing against d), eta = eta_i / eta_t."""
    ci = -(dx * nx + dy * ny + dz * nz)
    k = eta * ci - cos_t
    return eta * dx + k * nx, eta * dy + k * ny, eta * dz + k * nz


def refract_direction(direction, normal, eta_i, eta_t):
    """Snell's law: the refracted unit direction of ``direction`` at a surface of unit ``normal``
    (either orientation; it is turned against the ray) from index ``eta_i`` into ``eta_t``, or ``None``
    under total internal reflection. Returns ``(direction or None, R, T)`` with the Fresnel terms."""
    d = np.asarray(direction, np.float64)
    n = np.asarray(normal, np.float64)
    if d.shape != (3,) or n.shape != (3,) or not (np.isfinite(d).all() and np.isfinite(n).all()):
        raise ValueError("direction and normal must be finite 3-vectors")
    d = d / np.linalg.norm(d)
    n = n / np.linalg.norm(n)
    if d @ n > 0:
        n = -n
    R, T, ct = _fresnel(float(-(d @ n)), float(eta_i), float(eta_t))
    if T == 0.0 and R == 1.0:
        return None, R, T
    t = np.array(_refract(d[0], d[1], d[2], n[0], n[1], n[2], float(eta_i) / float(eta_t), ct))
    return t / np.linalg.norm(t), R, T


# --------------------------------------------------------------------------- single-ray traversal


@njit(cache=True, nogil=True)
def _intersect(geo, ox, oy, oz, dx, dy, dz, t_lo, t_hi, cull, any_hit, ign_lo, ign_hi, stack, st):
    """Closest (or any) hit of one ray in [t_lo, t_hi], skipping primitive ids in [ign_lo, ign_hi):
    (id, t, b1, b2), id -1 on a miss, by accel._closest (counts its primitive tests)."""
    tv = geo[5]
    hit, t, b1, b2, tests = _closest(geo[0], geo[1], geo[2], geo[3], tv.shape[0], geo[6], geo[7], ox, oy, oz, dx,
                                     dy, dz, t_lo, t_hi, cull, any_hit, ign_lo, ign_hi, stack)
    st[_S_TESTS] += tests
    return hit, t, b1, b2


@njit(cache=True, nogil=True)
def _occluded(geo, ox, oy, oz, tx, ty, tz, far, ign_lo, ign_hi, stack, st):
    """Whether the segment from o towards target (tx, ty, tz) (or to infinity along (tx, ty, tz) when
    far) is blocked. Counts a shadow ray."""
    st[_S_SHADOW] += 1
    if far:
        dx, dy, dz = tx, ty, tz
        tmax = np.inf
    else:
        dx, dy, dz = tx - ox, ty - oy, tz - oz
        tmax = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not tmax > 0.0:
            return False
        dx, dy, dz = dx / tmax, dy / tmax, dz / tmax
    hit, _, _, _ = _intersect(geo, ox, oy, oz, dx, dy, dz, 0.0, tmax, _NO, _YES, ign_lo, ign_hi, stack, st)
    if hit >= 0:
        st[_S_BLOCK] += 1
        return True
    return False


# --------------------------------------------------------------------------- textures


@njit(cache=True, nogil=True)
def _tex_value(data, off, h, w, C, u, v, c, nearest):
    """Channel c of the image at ``off`` (h x w texels, C channels) at (u, v), wrapped (repeat):
    bilinear between the four texel centres around the point (texture.sample's "bilinear": the same
    arithmetic in the same order, in float64), or the texel containing it (``nearest``)."""
    u = u - math.floor(u)
    v = v - math.floor(v)
    if nearest:
        j = min(int(u * w), w - 1)
        i = min(int((1.0 - v) * h), h - 1)
        return float(data[off + (i * w + j) * C + c])
    i0, j0, fx, fy = _bilinear_cell(h, w, u, v)
    return float(_bilinear_channel(data, off, h, w, C, i0, j0, fx, fy, c))


@njit(cache=True, nogil=True)
def _tex_mip(data, loff, lh, lw, nlev, k, C, u, v, c, lam):
    """Channel c of texture slot k at (u, v), trilinear at level of detail ``lam`` (texture.sample's
    "trilinear" with lambda given): level 0 bilinear for lam <= 0, the last level beyond it, else
    the two levels around lam blended linearly."""
    L = nlev[k]
    if not lam > 0.0:
        return _tex_value(data, loff[k, 0], lh[k, 0], lw[k, 0], C, u, v, c, _NO)
    if lam >= L - 1:
        return _tex_value(data, loff[k, L - 1], lh[k, L - 1], lw[k, L - 1], C, u, v, c, _NO)
    l0 = int(math.floor(lam))
    f = lam - l0
    a = _tex_value(data, loff[k, l0], lh[k, l0], lw[k, l0], C, u, v, c, _NO)
    b = _tex_value(data, loff[k, l0 + 1], lh[k, l0 + 1], lw[k, l0 + 1], C, u, v, c, _NO)
    return (1.0 - f) * a + f * b


@njit(cache=True, nogil=True)
def _bump_normal(data, off, h, w, scale, u, v, nx, ny, nz, pux, puy, puz, pvx, pvy, pvz):
    """Blinn's perturbed unit normal (texture.bump_normals' formula and tangent frame) of unit base
    normal n at (u, v) of the height map at ``off`` (h x w, one channel), heights ``scale * map``,
    surface derivatives P_u, P_v. Returns n itself (bitwise) for a flat height field or a degenerate
    frame."""
    du = 1.0 / w
    dv = 1.0 / h
    hp = _tex_value(data, off, h, w, 1, u + du, v, np.int64(0), _NO)
    hm = _tex_value(data, off, h, w, 1, u - du, v, np.int64(0), _NO)
    vp = _tex_value(data, off, h, w, 1, u, v + dv, np.int64(0), _NO)
    vm = _tex_value(data, off, h, w, 1, u, v - dv, np.int64(0), _NO)
    bu = scale * (hp - hm) / (2.0 * du)
    bv = scale * (vp - vm) / (2.0 * dv)
    if bu == 0.0 and bv == 0.0:
        return nx, ny, nz
    # tangent frame orthogonal to the base normal
    k = pux * nx + puy * ny + puz * nz
    pux, puy, puz = pux - k * nx, puy - k * ny, puz - k * nz
    k = pvx * nx + pvy * ny + pvz * nz
    pvx, pvy, pvz = pvx - k * nx, pvy - k * ny, pvz - k * nz
    area = (puy * pvz - puz * pvy) * nx + (puz * pvx - pux * pvz) * ny + (pux * pvy - puy * pvx) * nz
    if area == 0.0:
        return nx, ny, nz
    # area n + B_u (n x P_v) + B_v (P_u x n), turned to n's side when the uvs are mirrored
    mx = area * nx + bu * (ny * pvz - nz * pvy) + bv * (puy * nz - puz * ny)
    my = area * ny + bu * (nz * pvx - nx * pvz) + bv * (puz * nx - pux * nz)
    mz = area * nz + bu * (nx * pvy - ny * pvx) + bv * (pux * ny - puy * nx)
    if area < 0.0:
        mx, my, mz = -mx, -my, -mz
    ln = math.sqrt(mx * mx + my * my + mz * mz)
    if not ln > 0.0:
        return nx, ny, nz
    return mx / ln, my / ln, mz / ln


@njit(cache=True, nogil=True)
def _surface_maps(tex, tex_mode, hid, m, uu, vv, cos_g, width, sx, sy, sz, gx, gy, gz):
    """Texture colour (tc0, tc1, tc2) and bump-mapped shading normal at (uu, vv) of triangle hid
    (material m): the shading normal s and geometric normal g both face the arriving ray; ``cos_g``
    |cos| between the ray and g, ``width`` the ray cone's width at the hit (trilinear)."""
    m_tex, m_bump, m_bscale = tex[2], tex[3], tex[4]
    x_data, x_off, x_h, x_w, x_ch = tex[5], tex[6], tex[7], tex[8], tex[9]
    tc0, tc1, tc2 = 1.0, 1.0, 1.0
    ti = m_tex[m]
    if ti >= 0:
        c_ = x_ch[ti]
        if tex_mode == 2:
            # ray-cone footprint in texels of level 0: width / |cos| x texel density x sqrt(W H)
            rho = width / max(cos_g, 1e-6) * tex[13][hid] * math.sqrt(float(x_h[ti] * x_w[ti]))
            lam = math.log2(rho) if rho > 0.0 else -1.0
            l_off, l_h, l_w, l_n = tex[14], tex[15], tex[16], tex[17]
            tc0 = _tex_mip(x_data, l_off, l_h, l_w, l_n, ti, c_, uu, vv, np.int64(0), lam)
            tc1 = _tex_mip(x_data, l_off, l_h, l_w, l_n, ti, c_, uu, vv, min(1, c_ - 1), lam)
            tc2 = _tex_mip(x_data, l_off, l_h, l_w, l_n, ti, c_, uu, vv, min(2, c_ - 1), lam)
        else:
            o_, h_, w_ = x_off[ti], x_h[ti], x_w[ti]
            nearest = tex_mode == 1
            tc0 = _tex_value(x_data, o_, h_, w_, c_, uu, vv, np.int64(0), nearest)
            tc1 = _tex_value(x_data, o_, h_, w_, c_, uu, vv, min(1, c_ - 1), nearest)
            tc2 = _tex_value(x_data, o_, h_, w_, c_, uu, vv, min(2, c_ - 1), nearest)
    bi = m_bump[m]
    if bi >= 0 and tex[12][hid]:
        t_pu, t_pv = tex[10], tex[11]
        sx, sy, sz = _bump_normal(x_data, x_off[bi], x_h[bi], x_w[bi], m_bscale[m], uu, vv, sx, sy, sz,
                                  t_pu[hid, 0], t_pu[hid, 1], t_pu[hid, 2], t_pv[hid, 0], t_pv[hid, 1], t_pv[hid, 2])
        if sx * gx + sy * gy + sz * gz <= 0.0:
            sx, sy, sz = gx, gy, gz
    return tc0, tc1, tc2, sx, sy, sz


# --------------------------------------------------------------------------- shading


@njit(cache=True, nogil=True)
def _brdf(kd, ks, shin, m, c, tc, nx, ny, nz, lx, ly, lz, vx, vy, vz, nl):
    """The BRDF of material m in channel c, its k_d multiplied by the texture colour tc (1.0 without a
    texture: the product is then exact, so untextured images keep their bits)."""
    f = kd[m, c] * tc * (1.0 / math.pi)
    if ks[m, c] > 0.0:
        rx, ry, rz = 2.0 * nl * nx - lx, 2.0 * nl * ny - ly, 2.0 * nl * nz - lz
        ca = rx * vx + ry * vy + rz * vz
        if ca > 0.0:
            n = shin[m]
            f += ks[m, c] * (n + 2.0) / (2.0 * math.pi) * ca ** n
    return f


@njit(cache=True, nogil=True)
def _onb(nx, ny, nz):
    """Two unit tangents completing n to an orthonormal basis (Duff et al. 2017)."""
    s = 1.0 if nz >= 0.0 else -1.0
    a = -1.0 / (s + nz)
    b = nx * ny * a
    return (1.0 + s * nx * nx * a, s * b, -s * nx), (b, s + ny * ny * a, -ny)


@njit(cache=True, nogil=True)
def _direct(geo, mats, lights, px, py, pz, ngx, ngy, ngz, nx, ny, nz, vx, vy, vz, m, tcol, key, light_samples,
            falloff, use_offset, stack, st, fbuf, ibuf, out):
    """Direct light reflected towards v at p (shading normal n, geometric ng, both facing v's side)
    into out[0:3]; ``tcol`` the texture colour (3-tuple) multiplying k_d."""
    kd, ks, shin = mats[0], mats[2], mats[7]
    pp, prgb, pk, dd, drgb = lights[0], lights[1], lights[2], lights[3], lights[4]
    a_kind, a_p0, a_e1, a_e2, a_n, a_r, a_area, a_rgb, a_one, a_lo, a_hi = (
        lights[5], lights[6], lights[7], lights[8], lights[9], lights[10], lights[11], lights[12], lights[13],
        lights[14], lights[15])
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    if use_offset:
        ox, oy, oz = offset_point(px, py, pz, ngx, ngy, ngz, fbuf, ibuf)
    else:
        ox, oy, oz = px, py, pz
    # point lights
    for i in range(pp.shape[0]):
        lx, ly, lz = pp[i, 0] - px, pp[i, 1] - py, pp[i, 2] - pz
        d2 = lx * lx + ly * ly + lz * lz
        d = math.sqrt(d2)
        if not d > 0.0:
            continue
        lx, ly, lz = lx / d, ly / d, lz / d
        nl = nx * lx + ny * ly + nz * lz
        if nl <= 0.0 or ngx * lx + ngy * ly + ngz * lz <= 0.0:
            continue
        if _occluded(geo, ox, oy, oz, pp[i, 0], pp[i, 1], pp[i, 2], _NO, _NONE, _NONE, stack, st):
            continue
        fall = 1.0 / d2 if falloff == 0 else 1.0 / max(d + pk[i], _MIN_DEN)
        for c in range(3):
            out[c] += prgb[i, c] * fall * nl * _brdf(kd, ks, shin, m, c, tcol[c], nx, ny, nz, lx, ly, lz, vx, vy, vz,
                                                     nl)
    # directional lights
    for i in range(dd.shape[0]):
        lx, ly, lz = -dd[i, 0], -dd[i, 1], -dd[i, 2]
        nl = nx * lx + ny * ly + nz * lz
        if nl <= 0.0 or ngx * lx + ngy * ly + ngz * lz <= 0.0:
            continue
        if _occluded(geo, ox, oy, oz, lx, ly, lz, _YES, _NONE, _NONE, stack, st):
            continue
        for c in range(3):
            out[c] += drgb[i, c] * nl * _brdf(kd, ks, shin, m, c, tcol[c], nx, ny, nz, lx, ly, lz, vx, vy, vz, nl)
    # area lights
    gx, gy = _grid(light_samples)
    inv_n = 1.0 / light_samples
    for a in range(a_kind.shape[0]):
        lkey = _child(key, 1000 + a)
        for s in range(light_samples):
            u1 = ((s % gx) + _rand(lkey, 2 * s)) / gx
            u2 = ((s // gx) + _rand(lkey, 2 * s + 1)) / gy
            if a_kind[a] == 0:  # rectangle, area measure
                qx = a_p0[a, 0] + u1 * a_e1[a, 0] + u2 * a_e2[a, 0]
                qy = a_p0[a, 1] + u1 * a_e1[a, 1] + u2 * a_e2[a, 1]
                qz = a_p0[a, 2] + u1 * a_e1[a, 2] + u2 * a_e2[a, 2]
                lx, ly, lz = qx - px, qy - py, qz - pz
                d2 = lx * lx + ly * ly + lz * lz
                d = math.sqrt(d2)
                if not d > 0.0:
                    continue
                lx, ly, lz = lx / d, ly / d, lz / d
                ce = -(a_n[a, 0] * lx + a_n[a, 1] * ly + a_n[a, 2] * lz)
                if a_one[a] and ce <= 0.0:
                    continue
                weight = abs(ce) * a_area[a] / d2
            else:  # sphere
                cx, cy, cz, r = a_p0[a, 0], a_p0[a, 1], a_p0[a, 2], a_r[a]
                wx, wy, wz = cx - px, cy - py, cz - pz
                dc2 = wx * wx + wy * wy + wz * wz
                if dc2 > r * r:  # outside: uniform in the cone's solid angle
                    dc = math.sqrt(dc2)
                    wx, wy, wz = wx / dc, wy / dc, wz / dc
                    s2max = r * r / dc2
                    cmax = math.sqrt(max(0.0, 1.0 - s2max))
                    ct = 1.0 - u1 * (1.0 - cmax)
                    stt = math.sqrt(max(0.0, 1.0 - ct * ct))
                    phi = 2.0 * math.pi * u2
                    (t1x, t1y, t1z), (t2x, t2y, t2z) = _onb(wx, wy, wz)
                    cp, spp_ = math.cos(phi) * stt, math.sin(phi) * stt
                    lx = cp * t1x + spp_ * t2x + ct * wx
                    ly = cp * t1y + spp_ * t2y + ct * wy
                    lz = cp * t1z + spp_ * t2z + ct * wz
                    tq = _sphere_hit(cx, cy, cz, r, px, py, pz, lx, ly, lz, 0.0)
                    if not tq >= 0.0:  # rounding at the silhouette: the tangent point's distance
                        tq = math.sqrt(max(0.0, dc2 - r * r))
                    qx, qy, qz = px + tq * lx, py + tq * ly, pz + tq * lz
                    weight = 2.0 * math.pi * (1.0 - cmax)
                else:  # inside: uniform by area over the whole sphere
                    if a_one[a]:
                        continue
                    z = 1.0 - 2.0 * u1
                    rr = math.sqrt(max(0.0, 1.0 - z * z))
                    phi = 2.0 * math.pi * u2
                    sx_, sy_, sz_ = rr * math.cos(phi), rr * math.sin(phi), z
                    qx, qy, qz = cx + r * sx_, cy + r * sy_, cz + r * sz_
                    lx, ly, lz = qx - px, qy - py, qz - pz
                    d2 = lx * lx + ly * ly + lz * lz
                    d = math.sqrt(d2)
                    if not d > 0.0:
                        continue
                    lx, ly, lz = lx / d, ly / d, lz / d
                    ce = sx_ * lx + sy_ * ly + sz_ * lz  # inward normal -s seen from p: -(-s) . l
                    if ce <= 0.0:
                        continue
                    weight = ce * a_area[a] / d2
            nl = nx * lx + ny * ly + nz * lz
            if nl <= 0.0 or ngx * lx + ngy * ly + ngz * lz <= 0.0:
                continue
            if _occluded(geo, ox, oy, oz, qx, qy, qz, _NO, a_lo[a], a_hi[a], stack, st):
                continue
            for c in range(3):
                out[c] += (a_rgb[a, c] * weight * inv_n * nl
                           * _brdf(kd, ks, shin, m, c, tcol[c], nx, ny, nz, lx, ly, lz, vx, vy, vz, nl))


# --------------------------------------------------------------------------- one camera sample


@njit(cache=True, nogil=True)
def _radiance(geo, mats, lights, env, tex, tex_mode, ox, oy, oz, dx, dy, dz, t_lo, t_hi, key, max_depth,
              min_contribution, light_samples, falloff, use_offset, cull, indirect, rs, tstack, st, fbuf, ibuf, tmp,
              res):
    """Radiance along one camera ray into res[0:3] (see the module docstring); returns the primary hit
    (id, t, b1, b2). The ray stack's ``srange`` rows are (tmin, tmax, cone width, cone spread); the
    camera ray's cone is read from ``rs[6][0, 2:4]``, set by the caller (two more arguments here cost
    30-40 % of the speed of untextured scenes, measured)."""
    tn, fn, pmat, parea = geo[8], geo[9], geo[10], geo[11]
    t_uv, t_has_uv, m_tex, m_bump = tex[0], tex[1], tex[2], tex[3]
    tv, sc, sr = geo[5], geo[6], geo[7]
    n_tri = tv.shape[0]
    kd, ka, refl, trans, ior, emis = mats[0], mats[1], mats[3], mats[4], mats[5], mats[6]
    a_rgb, a_one = lights[12], lights[13]
    amb, bg = env[0], env[1]
    so, sd, sw, sdep, skey, sflag, srange = rs[0], rs[1], rs[2], rs[3], rs[4], rs[5], rs[6]
    res[0] = 0.0
    res[1] = 0.0
    res[2] = 0.0
    prim_hit = (-1, np.inf, 0.0, 0.0)
    sp = 0
    so[0, 0], so[0, 1], so[0, 2] = ox, oy, oz
    sd[0, 0], sd[0, 1], sd[0, 2] = dx, dy, dz
    sw[0, 0], sw[0, 1], sw[0, 2] = 1.0, 1.0, 1.0
    sdep[0] = 0
    skey[0] = key
    sflag[0] = 0  # 0 camera, 1 specular child, 2 diffuse child
    srange[0, 0], srange[0, 1] = t_lo, t_hi
    sp = 1
    st[_S_PRIM] += 1
    while sp > 0:
        sp -= 1
        rox, roy, roz = so[sp, 0], so[sp, 1], so[sp, 2]
        rdx, rdy, rdz = sd[sp, 0], sd[sp, 1], sd[sp, 2]
        w0, w1, w2 = sw[sp, 0], sw[sp, 1], sw[sp, 2]
        depth, rkey, flag = sdep[sp], skey[sp], sflag[sp]
        cw, cspread = srange[sp, 2], srange[sp, 3]
        hid, ht, hb1, hb2 = _intersect(geo, rox, roy, roz, rdx, rdy, rdz, srange[sp, 0], srange[sp, 1],
                                       cull and flag == 0, _NO, _NONE, _NONE, tstack, st)
        if flag == 0:
            prim_hit = (hid, ht, hb1, hb2)
        if hid < 0:
            res[0] += w0 * bg[0]
            res[1] += w1 * bg[1]
            res[2] += w2 * bg[2]
            continue
        # hit point and normals
        m = pmat[hid]
        mapped = False
        uu, vv = 0.0, 0.0
        if hid < n_tri:
            b0 = 1.0 - hb1 - hb2
            if t_has_uv[hid] and (m_tex[m] >= 0 or m_bump[m] >= 0):
                mapped = True
                uu = b0 * t_uv[hid, 0, 0] + hb1 * t_uv[hid, 1, 0] + hb2 * t_uv[hid, 2, 0]
                vv = b0 * t_uv[hid, 0, 1] + hb1 * t_uv[hid, 1, 1] + hb2 * t_uv[hid, 2, 1]
            px = b0 * tv[hid, 0, 0] + hb1 * tv[hid, 1, 0] + hb2 * tv[hid, 2, 0]
            py = b0 * tv[hid, 0, 1] + hb1 * tv[hid, 1, 1] + hb2 * tv[hid, 2, 1]
            pz = b0 * tv[hid, 0, 2] + hb1 * tv[hid, 1, 2] + hb2 * tv[hid, 2, 2]
            gx_, gy_, gz_ = fn[hid, 0], fn[hid, 1], fn[hid, 2]
            sx_ = b0 * tn[hid, 0, 0] + hb1 * tn[hid, 1, 0] + hb2 * tn[hid, 2, 0]
            sy_ = b0 * tn[hid, 0, 1] + hb1 * tn[hid, 1, 1] + hb2 * tn[hid, 2, 1]
            sz_ = b0 * tn[hid, 0, 2] + hb1 * tn[hid, 1, 2] + hb2 * tn[hid, 2, 2]
            ln = math.sqrt(sx_ * sx_ + sy_ * sy_ + sz_ * sz_)
            if ln > 0.0:
                sx_, sy_, sz_ = sx_ / ln, sy_ / ln, sz_ / ln
            else:
                sx_, sy_, sz_ = gx_, gy_, gz_
        else:
            s = hid - n_tri
            cx, cy, cz, r = sc[s, 0], sc[s, 1], sc[s, 2], sr[s]
            qx, qy, qz = rox + ht * rdx - cx, roy + ht * rdy - cy, roz + ht * rdz - cz
            ln = math.sqrt(qx * qx + qy * qy + qz * qz)
            if ln > 0.0:
                gx_, gy_, gz_ = qx / ln, qy / ln, qz / ln
            else:
                gx_, gy_, gz_ = -rdx, -rdy, -rdz
            px, py, pz = cx + r * gx_, cy + r * gy_, cz + r * gz_
            sx_, sy_, sz_ = gx_, gy_, gz_
        front = rdx * gx_ + rdy * gy_ + rdz * gz_ < 0.0
        if not front:
            gx_, gy_, gz_ = -gx_, -gy_, -gz_
            sx_, sy_, sz_ = -sx_, -sy_, -sz_
        if sx_ * gx_ + sy_ * gy_ + sz_ * gz_ <= 0.0:
            sx_, sy_, sz_ = gx_, gy_, gz_
        # texture colour, bump-mapped shading normal (triangles with uvs)
        tc0, tc1, tc2 = 1.0, 1.0, 1.0
        if mapped:
            tc0, tc1, tc2, sx_, sy_, sz_ = _surface_maps(tex, tex_mode, hid, m, uu, vv,
                                                         abs(rdx * gx_ + rdy * gy_ + rdz * gz_), cw + ht * cspread,
                                                         sx_, sy_, sz_, gx_, gy_, gz_)
        # emission, ambient
        a = parea[hid]
        e0, e1, e2 = emis[m, 0], emis[m, 1], emis[m, 2]
        if a >= 0 and flag != 2 and (front or not a_one[a]):
            e0 += a_rgb[a, 0]
            e1 += a_rgb[a, 1]
            e2 += a_rgb[a, 2]
        res[0] += w0 * (e0 + amb[0] * ka[m, 0] * tc0)
        res[1] += w1 * (e1 + amb[1] * ka[m, 1] * tc1)
        res[2] += w2 * (e2 + amb[2] * ka[m, 2] * tc2)
        # direct light
        vx, vy, vz = -rdx, -rdy, -rdz
        if mats[8][m]:
            _direct(geo, mats, lights, px, py, pz, gx_, gy_, gz_, sx_, sy_, sz_, vx, vy, vz, m, (tc0, tc1, tc2),
                    rkey, light_samples, falloff, use_offset, tstack, st, fbuf, ibuf, tmp)
            res[0] += w0 * tmp[0]
            res[1] += w1 * tmp[1]
            res[2] += w2 * tmp[2]
        if depth >= max_depth:
            continue
        # secondary rays
        wr0, wr1, wr2 = refl[m, 0], refl[m, 1], refl[m, 2]
        wt0, wt1, wt2 = 0.0, 0.0, 0.0
        tir = False
        ct = 0.0
        eta = 1.0
        if trans[m, 0] > 0.0 or trans[m, 1] > 0.0 or trans[m, 2] > 0.0:
            eta_i, eta_t = (1.0, ior[m]) if front else (ior[m], 1.0)
            eta = eta_i / eta_t
            ci = vx * sx_ + vy * sy_ + vz * sz_
            F, T, ct = _fresnel(ci, eta_i, eta_t)
            tir = T == 0.0
            wr0 += trans[m, 0] * F
            wr1 += trans[m, 1] * F
            wr2 += trans[m, 2] * F
            wt0, wt1, wt2 = trans[m, 0] * T, trans[m, 1] * T, trans[m, 2] * T
        # reflection
        c0, c1, c2 = w0 * wr0, w1 * wr1, w2 * wr2
        cmax = max(c0, max(c1, c2))
        if cmax > 0.0 and cmax >= min_contribution:
            dn = rdx * sx_ + rdy * sy_ + rdz * sz_
            nx_, ny_, nz_ = rdx - 2.0 * dn * sx_, rdy - 2.0 * dn * sy_, rdz - 2.0 * dn * sz_
            if nx_ * gx_ + ny_ * gy_ + nz_ * gz_ <= 0.0:
                dn = rdx * gx_ + rdy * gy_ + rdz * gz_
                nx_, ny_, nz_ = rdx - 2.0 * dn * gx_, rdy - 2.0 * dn * gy_, rdz - 2.0 * dn * gz_
            ln = math.sqrt(nx_ * nx_ + ny_ * ny_ + nz_ * nz_)
            if use_offset:
                qx, qy, qz = offset_point(px, py, pz, gx_, gy_, gz_, fbuf, ibuf)
            else:
                qx, qy, qz = px, py, pz
            so[sp, 0], so[sp, 1], so[sp, 2] = qx, qy, qz
            sd[sp, 0], sd[sp, 1], sd[sp, 2] = nx_ / ln, ny_ / ln, nz_ / ln
            sw[sp, 0], sw[sp, 1], sw[sp, 2] = c0, c1, c2
            sdep[sp] = depth + 1
            skey[sp] = _child(rkey, 1)
            sflag[sp] = 1
            srange[sp, 0], srange[sp, 1] = 0.0, np.inf
            srange[sp, 2], srange[sp, 3] = cw + ht * cspread, cspread
            sp += 1
            st[_S_REFL] += 1
        # refraction
        c0, c1, c2 = w0 * wt0, w1 * wt1, w2 * wt2
        cmax = max(c0, max(c1, c2))
        if not tir and cmax > 0.0 and cmax >= min_contribution:
            nx_, ny_, nz_ = _refract(rdx, rdy, rdz, sx_, sy_, sz_, eta, ct)
            if nx_ * gx_ + ny_ * gy_ + nz_ * gz_ >= 0.0:  # shading normal sent it back: use the geometric
                ci = vx * gx_ + vy * gy_ + vz * gz_
                s2 = eta * eta * (1.0 - ci * ci)
                ct = math.sqrt(max(0.0, 1.0 - s2))
                nx_, ny_, nz_ = _refract(rdx, rdy, rdz, gx_, gy_, gz_, eta, ct)
            ln = math.sqrt(nx_ * nx_ + ny_ * ny_ + nz_ * nz_)
            if ln > 0.0 and nx_ * gx_ + ny_ * gy_ + nz_ * gz_ < 0.0:
                if use_offset:
                    qx, qy, qz = offset_point(px, py, pz, -gx_, -gy_, -gz_, fbuf, ibuf)
                else:
                    qx, qy, qz = px, py, pz
                so[sp, 0], so[sp, 1], so[sp, 2] = qx, qy, qz
                sd[sp, 0], sd[sp, 1], sd[sp, 2] = nx_ / ln, ny_ / ln, nz_ / ln
                sw[sp, 0], sw[sp, 1], sw[sp, 2] = c0, c1, c2
                sdep[sp] = depth + 1
                skey[sp] = _child(rkey, 2)
                sflag[sp] = 1
                srange[sp, 0], srange[sp, 1] = 0.0, np.inf
                srange[sp, 2], srange[sp, 3] = cw + ht * cspread, cspread
                sp += 1
                st[_S_REFR] += 1
        # diffuse bounce (indirect=True)
        if indirect:
            c0, c1, c2 = w0 * kd[m, 0] * tc0, w1 * kd[m, 1] * tc1, w2 * kd[m, 2] * tc2
            cmax = max(c0, max(c1, c2))
            if cmax > 0.0 and cmax >= min_contribution:
                ckey = _child(rkey, 3)
                u1, u2 = _rand(ckey, 0), _rand(ckey, 1)
                rr = math.sqrt(u1)
                phi = 2.0 * math.pi * u2
                lz = math.sqrt(max(0.0, 1.0 - u1))
                (t1x, t1y, t1z), (t2x, t2y, t2z) = _onb(sx_, sy_, sz_)
                a1, a2 = rr * math.cos(phi), rr * math.sin(phi)
                nx_ = a1 * t1x + a2 * t2x + lz * sx_
                ny_ = a1 * t1y + a2 * t2y + lz * sy_
                nz_ = a1 * t1z + a2 * t2z + lz * sz_
                if nx_ * gx_ + ny_ * gy_ + nz_ * gz_ > 0.0:
                    if use_offset:
                        qx, qy, qz = offset_point(px, py, pz, gx_, gy_, gz_, fbuf, ibuf)
                    else:
                        qx, qy, qz = px, py, pz
                    ln = math.sqrt(nx_ * nx_ + ny_ * ny_ + nz_ * nz_)
                    so[sp, 0], so[sp, 1], so[sp, 2] = qx, qy, qz
                    sd[sp, 0], sd[sp, 1], sd[sp, 2] = nx_ / ln, ny_ / ln, nz_ / ln
                    sw[sp, 0], sw[sp, 1], sw[sp, 2] = c0, c1, c2
                    sdep[sp] = depth + 1
                    skey[sp] = ckey
                    sflag[sp] = 2
                    srange[sp, 0], srange[sp, 1] = 0.0, np.inf
                    srange[sp, 2], srange[sp, 3] = cw + ht * cspread, cspread
                    sp += 1
                    st[_S_DIFF] += 1
    return prim_hit


# --------------------------------------------------------------------------- tiles


@njit(cache=True, nogil=True)
def _camera_ray(cam, x, y, width, height):
    """Origin, unit direction and [tmin, tmax] of the camera ray through raster (x, y) (the formulas of
    camera.generate_rays; view depth limited to [near, far])."""
    sx, sy, persp, near, far = cam[4, 0], cam[4, 1], cam[4, 2], cam[5, 0], cam[5, 1]
    u = (2.0 * x / width - 1.0) * sx
    v = (1.0 - 2.0 * y / height) * sy
    if persp > 0.0:
        dx = u * cam[0, 0] + v * cam[1, 0] - cam[2, 0]
        dy = u * cam[0, 1] + v * cam[1, 1] - cam[2, 1]
        dz = u * cam[0, 2] + v * cam[1, 2] - cam[2, 2]
        ln = math.sqrt(dx * dx + dy * dy + dz * dz)
        dx, dy, dz = dx / ln, dy / ln, dz / ln
        ox, oy, oz = cam[3, 0], cam[3, 1], cam[3, 2]
    else:
        dx, dy, dz = -cam[2, 0], -cam[2, 1], -cam[2, 2]
        ox = cam[3, 0] + u * cam[0, 0] + v * cam[1, 0]
        oy = cam[3, 1] + u * cam[0, 1] + v * cam[1, 1]
        oz = cam[3, 2] + u * cam[0, 2] + v * cam[1, 2]
    cs = -(dx * cam[2, 0] + dy * cam[2, 1] + dz * cam[2, 2])
    return ox, oy, oz, dx, dy, dz, near / cs, far / cs


@njit(cache=True, nogil=True)
def _camera_cone(cam, dx, dy, dz, height):
    """(width at the origin, spread per unit distance) of the ray cone of one pixel (square pixels):
    perspective 0 and the pixel's size at unit view depth times the cosine to the viewing axis (so
    width = view depth x pixel size); orthographic the pixel's size and 0."""
    pix = 2.0 * cam[4, 1] / height
    if cam[4, 2] > 0.0:
        return 0.0, pix * -(dx * cam[2, 0] + dy * cam[2, 1] + dz * cam[2, 2])
    return pix, 0.0


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _render_tiles(tiles, geo, mats, lights, env, tex, tex_mode, cam, co, cd, crange, width, height, spp_map,
                  centre, adaptive, adaptive_spp, adaptive_threshold, max_depth, min_contribution, light_samples, seed,
                  falloff, use_offset, cull, indirect, bvh_depth, image, buf_id, buf_t, buf_b, stats, fbuf, ibuf):
    """The pixels of ``tiles`` (x0, y0, x1, y1) into ``image`` and the buffers: ``spp_map`` (H, W) the
    samples of each pixel (0: the pixel is skipped), ``centre`` whether a pixel of one sample takes
    the ray through its centre (else a jittered one); the other arguments are :func:`raytrace`'s."""
    n_tiles = tiles.shape[0]
    k_stack = 3 * max_depth + 4
    base = _mix64(np.uint64(seed) ^ _GOLD)
    ax, ay = _grid(max(adaptive_spp, 1))
    sj = 1 if spp_map.shape[0] > 1 else 0  # a (1, 1) map holds one count for every pixel
    si = 1 if spp_map.shape[1] > 1 else 0
    for k in range(n_tiles):
        st = stats[k]
        tstack = new_stack(bvh_depth)
        rs = (np.empty((k_stack, 3)), np.empty((k_stack, 3)), np.empty((k_stack, 3)), np.empty(k_stack, np.int64),
              np.empty(k_stack, np.uint64), np.empty(k_stack, np.int64), np.empty((k_stack, 4)))
        tmp = np.empty(3)
        res = np.empty(3)
        x0, y0, x1, y1 = tiles[k, 0], tiles[k, 1], tiles[k, 2], tiles[k, 3]
        for j in range(y0, y1):
            for i in range(x0, x1):
                spp = spp_map[j * sj, i * si]
                if spp == 0:
                    continue
                one = centre and spp == 1
                gx, gy = _grid(spp)
                pkey = _mix64(base + np.uint64(j * width + i + 1) * _GOLD)
                acc0, acc1, acc2 = 0.0, 0.0, 0.0
                ymin, ymax = np.inf, -np.inf
                n_taken = 0
                for s in range(spp):
                    skey = _child(pkey, s + 1)
                    if one:
                        ox, oy, oz = co[j, i, 0], co[j, i, 1], co[j, i, 2]
                        dx, dy, dz = cd[j, i, 0], cd[j, i, 1], cd[j, i, 2]
                        tl, th = crange[j, i, 0], crange[j, i, 1]
                    else:
                        x = i + ((s % gx) + _rand(skey, 0)) / gx
                        y = j + ((s // gx) + _rand(skey, 1)) / gy
                        ox, oy, oz, dx, dy, dz, tl, th = _camera_ray(cam, x, y, width, height)
                    rs[6][0, 2], rs[6][0, 3] = _camera_cone(cam, dx, dy, dz, height)
                    h = _radiance(geo, mats, lights, env, tex, tex_mode, ox, oy, oz, dx, dy, dz, tl, th, skey,
                                  max_depth, min_contribution, light_samples, falloff, use_offset, cull, indirect, rs,
                                  tstack, st, fbuf, ibuf, tmp, res)
                    if one:
                        buf_id[j, i], buf_t[j, i], buf_b[j, i, 0], buf_b[j, i, 1] = h
                    acc0 += res[0]
                    acc1 += res[1]
                    acc2 += res[2]
                    yl = 0.2126 * res[0] + 0.7152 * res[1] + 0.0722 * res[2]
                    ymin = min(ymin, yl)
                    ymax = max(ymax, yl)
                    n_taken += 1
                if adaptive and ymax > 1e-6 and (ymax - ymin) / (ymax + ymin) > adaptive_threshold:
                    st[_S_ADAPT] += 1
                    for s in range(adaptive_spp):
                        skey = _child(pkey, spp + s + 1)
                        x = i + ((s % ax) + _rand(skey, 0)) / ax
                        y = j + ((s // ax) + _rand(skey, 1)) / ay
                        ox, oy, oz, dx, dy, dz, tl, th = _camera_ray(cam, x, y, width, height)
                        rs[6][0, 2], rs[6][0, 3] = _camera_cone(cam, dx, dy, dz, height)
                        _radiance(geo, mats, lights, env, tex, tex_mode, ox, oy, oz, dx, dy, dz, tl, th, skey,
                                  max_depth, min_contribution, light_samples, falloff, use_offset, cull, indirect, rs,
                                  tstack, st, fbuf, ibuf, tmp, res)
                        acc0 += res[0]
                        acc1 += res[1]
                        acc2 += res[2]
                        n_taken += 1
                st[_S_SAMP] += n_taken
                image[j, i, 0] = acc0 / n_taken
                image[j, i, 1] = acc1 / n_taken
                image[j, i, 2] = acc2 / n_taken
                if not one:
                    st[_S_BUF] += 1
                    h2 = _intersect(geo, co[j, i, 0], co[j, i, 1], co[j, i, 2], cd[j, i, 0], cd[j, i, 1],
                                    cd[j, i, 2], crange[j, i, 0], crange[j, i, 1], cull, _NO, _NONE, _NONE, tstack, st)
                    buf_id[j, i], buf_t[j, i], buf_b[j, i, 0], buf_b[j, i, 1] = h2



def _spp_arg(spp, width: int, height: int):
    """``(map, most, uniform)``: the samples per pixel as an int64 array the kernel reads at ``[j, i]``
    ((1, 1) for one count, broadcast; (H, W) for an array ``spp``), the largest of them, and whether
    ``spp`` was one count."""
    if isinstance(spp, (np.ndarray, list, tuple)):
        a = np.asarray(spp)
        if a.shape != (height, width):
            raise ValueError(f"spp: an array of samples per pixel must be {height} x {width} (height x width), "
                             f"got shape {a.shape}")
        if a.dtype.kind not in "iu" and not (a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a))):
            raise ValueError(f"spp: an array of samples per pixel must hold whole numbers, got {a.dtype}")
        a = np.ascontiguousarray(a, np.int64)
        if a.size and (a.min() < 0 or a.max() > MAX_SPP):
            raise ValueError(f"spp: samples per pixel must be 0 to {MAX_SPP:,}, got {int(a.min())} to {int(a.max())}")
        return a, int(a.max()) if a.size else 0, False
    n = _limited(_int_arg(spp, "spp", 1), "spp", MAX_SPP)
    return np.full((1, 1), n, np.int64), n, True


def _limited(value: int, name: str, most: int) -> int:
    if value > most:
        raise ValueError(f"{name} must be at most {most:,}, got {value:,}: beyond that the noise is already "
                         f"below one 8-bit step and more samples only cost time")
    return value


def _tiles(width: int, height: int, samples: int) -> np.ndarray:
    """The image cut into tiles ``(x0, y0, x1, y1)``, row by row: :data:`TILE` x :data:`TILE` pixels,
    or, when a pixel takes many samples (``samples`` per pixel at most), fewer pixels (whole rows of
    a tile, then runs along a row, down to one pixel), about ``TILE**2`` samples a tile, so that one
    kernel call ends soon after a stop request whatever ``spp`` is."""
    px = max(1, TILE * TILE // max(1, samples))
    tw, th = (TILE, max(1, px // TILE)) if px >= TILE else (px, 1)
    ys, xs = np.meshgrid(np.arange(0, height, th, dtype=np.int64), np.arange(0, width, tw, dtype=np.int64),
                         indexing="ij")
    x0, y0 = xs.ravel(), ys.ravel()
    return np.ascontiguousarray(np.stack([x0, y0, np.minimum(x0 + tw, width), np.minimum(y0 + th, height)], axis=1))


def _tile_batch(tiles: np.ndarray, samples: int, max_depth: int) -> int:
    """Tiles per kernel call of the render: enough to make a call's overhead (about 20 us) negligible,
    few enough for the threads to share the image evenly (8 calls a thread at least) and for a call
    to end soon after a stop request: at most 16 full tiles' worth of samples (``samples`` per pixel),
    fewer the deeper the paths go."""
    even = max(1, len(tiles) // (8 * thread_count()))
    x0, y0, x1, y1 = (int(v) for v in tiles[0]) if len(tiles) else (0, 0, 1, 1)
    per_tile = max(1, (x1 - x0) * (y1 - y0) * max(1, samples))
    return max(1, min(even, 16 * TILE * TILE // per_tile, 64 // max(1, max_depth)))

# --------------------------------------------------------------------------- Python API


@dataclass(frozen=True, eq=False)
class RaytraceResult:
    """A ray-traced image: ``image`` (H, W, 3) linear RGB radiance float32; ``buffers`` the
    :class:`render3d.raster.RasterBuffers` of the pixel-centre camera rays; ``stats`` counters (rays
    per kind, ``rays`` their total, ``intersection_tests`` primitive tests, ``shadow_rays_blocked``,
    ``adaptive_pixels``, ``samples``, ``seconds`` wall time of the tracing, ``rays_per_second``);
    ``settings`` the arguments as used; ``flat`` the flattened scene."""

    image: np.ndarray
    buffers: RasterBuffers
    stats: dict
    settings: dict = field(default_factory=dict)
    flat: FlatScene | None = None


def _int_arg(value, name, minimum):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _float_arg(value, name, minimum, exclusive=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < minimum or (exclusive and v == minimum):
        rel = ">" if exclusive else ">="
        raise ValueError(f"{name} must be finite and {rel} {minimum}, got {value!r}")
    return v


def _choice_arg(value, name, options):
    return check_choice(value, options, name)


def _light_arrays(flat):
    """The light tuple the kernels read (see _direct)."""
    A = len(flat.area_lights)
    kind = np.zeros(A, np.int64)
    p0 = np.zeros((A, 3))
    e1 = np.zeros((A, 3))
    e2 = np.zeros((A, 3))
    nrm = np.zeros((A, 3))
    rad = np.zeros(A)
    area = np.zeros(A)
    lo = np.zeros(A, np.int64)
    hi = np.zeros(A, np.int64)
    T = flat.n_triangles
    for a in range(A):
        first, cnt = int(flat.area_first[a]), int(flat.area_count[a])
        lo[a], hi[a] = first, first + cnt
        if flat.area_is_sphere[a]:
            kind[a] = 1
            s = first - T
            p0[a] = flat.sphere_centers[s]
            rad[a] = flat.sphere_radii[s]
            area[a] = 4.0 * math.pi * rad[a] ** 2
        else:
            v = flat.tri_vertices[first]  # corners (-1,-1), (1,-1), (1,1) of the unit square
            p0[a], e1[a], e2[a] = v[0], v[1] - v[0], v[2] - v[1]
            c = np.cross(e1[a], e2[a])
            area[a] = float(np.linalg.norm(c))
            nrm[a] = c / area[a] if area[a] > 0 else 0.0
    c = np.ascontiguousarray
    return (c(flat.point_positions, np.float64), c(flat.point_rgb, np.float64), c(flat.point_k, np.float64),
            c(flat.directional_directions, np.float64), c(flat.directional_rgb, np.float64), kind, p0, e1, e2,
            nrm, rad, area, c(flat.area_rgb, np.float64), c(flat.area_one_sided, np.bool_), lo, hi)


TEXTURE_MODES = ("bilinear", "nearest", "trilinear")


def _texture_mode(textures):
    """None (colour textures off) or the ray tracer's texture filter."""
    if textures is True:
        return "trilinear"
    if textures is False or textures is None:
        return None
    key = str(textures).strip().lower()
    key = {"linear": "bilinear", "point": "nearest", "mipmap": "trilinear", "mip": "trilinear"}.get(key, key)
    if key in TEXTURE_MODES:
        return key
    raise ValueError(f"textures must be True, False or one of {', '.join(TEXTURE_MODES)}, got {textures!r}")


def _texture_arrays(flat, textures: bool, bump: bool, mipmaps: bool = False):
    """The texture tuple the kernels read (see _radiance): per-triangle uvs, has_uv, per-material
    texture slot and bump slot (-1: none) and bump scale; every image used (a *slot*) in one float32
    buffer with per-slot level-0 offset / height / width / channels; per-triangle P_u, P_v and the
    uv-ok mask (empty unless a bump map is used); per-triangle texel density sqrt(uv area / world
    area) (empty unless ``mipmaps``); per-slot level tables (offset, height, width: (S, L)) and level
    counts (colour textures get their whole mipmap pyramid with ``mipmaps``, otherwise one level).
    Each file is read once per use (a colour texture and a height map of the same file are two slots:
    one is sRGB-decoded RGB, the other raw heights)."""
    from .errors import SceneError
    from .texture import MipMap, _check_image, load_height_image, load_texture_image, uv_tangents

    M = len(flat.mat_texture)
    m_tex = np.full(M, -1, np.int64)
    m_bump = np.full(M, -1, np.int64)
    pyramids, slots = [], {}
    used = np.zeros(M, bool)
    used[np.unique(flat.tri_material[flat.tri_has_uv])] = True

    def slot(kind, idx, m):
        if (kind, idx) not in slots:
            path = flat.image_paths[idx]
            what = "texture" if kind == 0 else "bump_map"
            try:
                img = load_texture_image(path) if kind == 0 else load_height_image(path)
            except (OSError, ValueError) as exc:
                raise SceneError(f"materials[{m}].{what}", f"cannot read {path!r}: {exc}") from exc
            name = f"materials[{m}].{what} {path!r}"
            levels = MipMap(img, name).levels if (kind == 0 and mipmaps) else [_check_image(img, name)]
            slots[(kind, idx)] = len(pyramids)
            pyramids.append(levels)
        return slots[(kind, idx)]

    for m in range(M):
        if not used[m]:
            continue
        if textures and flat.mat_texture[m] >= 0:
            m_tex[m] = slot(0, int(flat.mat_texture[m]), m)
        if bump and flat.mat_bump_map[m] >= 0:
            m_bump[m] = slot(1, int(flat.mat_bump_map[m]), m)
    S = len(pyramids)
    L = max([len(p) for p in pyramids], default=1)
    l_off = np.zeros((S, L), np.int64)
    l_h = np.ones((S, L), np.int64)
    l_w = np.ones((S, L), np.int64)
    n_lev = np.array([len(p) for p in pyramids], np.int64)
    chs = np.array([p[0].shape[2] for p in pyramids], np.int64)
    chunks, pos = [], 0
    for k, levels in enumerate(pyramids):
        for j, im in enumerate(levels):
            l_off[k, j], l_h[k, j], l_w[k, j] = pos, im.shape[0], im.shape[1]
            chunks.append(im.reshape(-1))
            pos += im.size
    data = np.concatenate(chunks).astype(np.float32) if chunks else np.zeros(0, np.float32)
    if (m_bump >= 0).any():
        pu, pv, ok = uv_tangents(flat.tri_vertices, flat.tri_uvs)
    else:
        pu, pv, ok = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool)
    if mipmaps and (m_tex >= 0).any():
        d1 = flat.tri_uvs[:, 1] - flat.tri_uvs[:, 0]
        d2 = flat.tri_uvs[:, 2] - flat.tri_uvs[:, 0]
        uv_area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            dens = np.sqrt(uv_area / flat.tri_areas)
        dens = np.where(np.isfinite(dens), dens, 0.0)
    else:
        dens = np.zeros(0)
    c = np.ascontiguousarray
    return (c(flat.tri_uvs, np.float64), c(flat.tri_has_uv, np.bool_), m_tex, m_bump,
            c(flat.mat_bump_scale, np.float64), data, c(l_off[:, 0]), c(l_h[:, 0]), c(l_w[:, 0]), chs,
            c(pu, np.float64), c(pv, np.float64), c(ok, np.bool_), c(dens, np.float64), l_off, l_h, l_w, n_lev)


def _scene_arrays(flat, bvh):
    """The geometry, material and light tuples of the compiled tracer for ``flat`` and its ``bvh``."""
    c = np.ascontiguousarray
    prim_area = np.full(flat.n_primitives, -1, np.int64)
    for a in range(len(flat.area_lights)):
        prim_area[int(flat.area_first[a]):int(flat.area_first[a]) + int(flat.area_count[a])] = a
    # geo: the BVH's traversal arrays (node records, their int32 view, prim_order, leaf-ordered triangles;
    # accel._closest), the tree depth, the primitives, then normals, materials and area-light ids
    pack, pack_i, order, leaf_tris = bvh.traversal_arrays[:4]
    geo = (pack, pack_i, order, leaf_tris, np.int64(bvh.max_depth), bvh.tri_vertices, bvh.sphere_centers, bvh.sphere_radii, c(flat.tri_normals, np.float64), c(flat.tri_face_normals, np.float64),
           c(flat.prim_material, np.int64), prim_area)
    lit = (np.any(flat.mat_diffuse > 0, axis=1) | np.any(flat.mat_specular > 0, axis=1))
    mats = (c(flat.mat_diffuse, np.float64), c(flat.mat_ambient, np.float64), c(flat.mat_specular, np.float64),
            c(flat.mat_reflectance, np.float64), c(flat.mat_transmittance, np.float64), c(flat.mat_ior, np.float64),
            c(flat.mat_emission, np.float64), c(flat.mat_shininess, np.float64), c(lit))
    return geo, mats, _light_arrays(flat)


_POINT_CHUNK = 256


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _direct_points(geo, mats, lights, P, NG, V, M, seed, light_samples, falloff, use_offset, bvh_depth, out,
                   stats, fbuf, ibuf, k0, k1):  # pragma: no cover - compiled
    """:func:`_direct` at each point ``P[i]`` (geometric = shading normal ``NG[i]``, towards ``V[i]``,
    material ``M[i]``, untextured), chunks ``k0 .. k1 - 1`` of ``_POINT_CHUNK`` points (the chunks run
    on numba's threads); the key of point ``i`` depends on ``seed`` and ``i`` only (the same values for
    any thread count)."""
    n = P.shape[0]
    base = _mix64(np.uint64(seed) ^ _GOLD)
    one = (1.0, 1.0, 1.0)
    for k in range(k0, k1):
        st = stats[k]
        tstack = new_stack(bvh_depth)
        res = np.empty(3)
        for i in range(k * _POINT_CHUNK, min(n, (k + 1) * _POINT_CHUNK)):
            key = _mix64(base + np.uint64(i + 1) * _GOLD)
            _direct(geo, mats, lights, P[i, 0], P[i, 1], P[i, 2], NG[i, 0], NG[i, 1], NG[i, 2], NG[i, 0], NG[i, 1],
                    NG[i, 2], V[i, 0], V[i, 1], V[i, 2], M[i], one, key, light_samples, falloff, use_offset, tstack,
                    st, fbuf, ibuf, res)
            out[i, 0] = res[0]
            out[i, 1] = res[1]
            out[i, 2] = res[2]


def direct_radiance_at(flat, points, normals, towards, materials, *, seed: int = 0, light_samples: int = 1,
                       bvh: BVH | None = None, point_falloff: str = "inverse-square") -> np.ndarray:
    """The direct light (N, 3) that surface points reflect towards unit directions ``towards``: the
    ray tracer's next-event estimate (point, directional and sampled area lights with shadow rays,
    Wächter-Binder offsets; textures not applied), ``normals`` the geometric normals on the side the
    light is reflected to, ``materials`` the flat material indices. Deterministic for its ``seed``."""
    if isinstance(flat, Scene):
        flat = flatten(flat)
    P = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    NG = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    V = np.ascontiguousarray(towards, dtype=np.float64).reshape(-1, 3)
    M = np.ascontiguousarray(materials, dtype=np.int64).reshape(-1)
    if not (len(P) == len(NG) == len(V) == len(M)):
        raise ValueError("direct_radiance_at: points, normals, towards and materials differ in length")
    light_samples = _int_arg(light_samples, "light_samples", 1)
    falloff = POINT_FALLOFFS.index(_choice_arg(point_falloff, "point_falloff", POINT_FALLOFFS))
    if bvh is None:
        bvh = BVH.from_flat(flat)
    geo, mats, lights = _scene_arrays(flat, bvh)
    out = np.zeros((len(P), 3))
    if len(P):
        stats = np.zeros(((len(P) + _POINT_CHUNK - 1) // _POINT_CHUNK, len(STATS)), np.int64)
        key = np.uint64(_int_arg(seed, "seed", 0))

        def run(k0, k1):
            fbuf = np.empty(1, np.float64)
            _direct_points(geo, mats, lights, P, NG, V, M, key, light_samples, falloff, True, int(bvh.max_depth), out,
                           stats, fbuf, fbuf.view(np.int64), k0, k1)

        run_over(len(stats), run, smallest=1, per_thread=8)
    return out


@njit(cache=True, nogil=True, error_model="numpy")  # x / 0: inf or NaN, untested
def _gather_points(geo, mats, lights, bvh_depth, patch_bvh, patch_depth, owner, cidx, corner, patch_normal,
                   patch_mat, origins, normals, tangents, bitangents, ids, salt, k, exact, light_samples, falloff,
                   use_offset, out, stats, fbuf, ibuf, k0, k1):  # pragma: no cover - compiled
    """The final gather (:func:`final_gather`) of the points of chunks ``k0 .. k1 - 1`` of
    :data:`_POINT_CHUNK` points: ``origins`` (offset from the surface), unit ``normals`` and their
    frame ``tangents`` / ``bitangents`` (N, 3); ``ids`` (N,) each point's counter (its random numbers
    depend on ``salt``, the counter and the ray only: the same for any chunking or thread count);
    ``k`` x ``k`` jittered strata of cosine-distributed rays through ``patch_bvh`` (the traversal
    arrays of the patch triangles, ``owner``: each triangle's patch, ``cidx``: its corners' indices
    into ``corner`` (patches, 4, 3) radiance); a front-facing hit reads the corner-interpolated
    radiance and, with ``exact``, adds the direct light reflected there (:func:`_direct`, ``light_samples``
    samples, material ``patch_mat`` of the patch, its ``patch_normal``). Writes the mean into ``out``."""
    P, PI, order, tl, n_tri, sc, sr = patch_bvh
    n = origins.shape[0]
    n_rays = k * k
    one = (1.0, 1.0, 1.0)
    for c in range(k0, k1):
        st = stats[c]
        pstack = new_stack(patch_depth)
        tstack = new_stack(bvh_depth)
        res = np.empty(3)
        for i in range(c * _POINT_CHUNK, min(n, (c + 1) * _POINT_CHUNK)):
            pkey = _mix64(salt + np.uint64(ids[i] + 1) * _GOLD)
            ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
            a0, a1, a2 = 0.0, 0.0, 0.0
            for r in range(n_rays):
                rk = _child(pkey, r + 1)
                u1 = (r // k + _rand(rk, 0)) / k
                u2 = (r % k + _rand(rk, 1)) / k
                rr = math.sqrt(u1)
                phi = 2.0 * math.pi * u2
                lx, ly, lz = rr * math.cos(phi), rr * math.sin(phi), math.sqrt(max(0.0, 1.0 - u1))
                dx = lx * tangents[i, 0] + ly * bitangents[i, 0] + lz * normals[i, 0]
                dy = lx * tangents[i, 1] + ly * bitangents[i, 1] + lz * normals[i, 1]
                dz = lx * tangents[i, 2] + ly * bitangents[i, 2] + lz * normals[i, 2]
                st[_S_DIFF] += 1
                t_id, t, b1, b2, tests = _closest(P, PI, order, tl, n_tri, sc, sr, ox, oy, oz, dx, dy, dz, 0.0,
                                                  np.inf, _NO, _NO, _NONE, _NONE, pstack)
                st[_S_TESTS] += tests
                if t_id < 0:
                    continue
                pp = owner[t_id]
                nx, ny, nz = patch_normal[pp, 0], patch_normal[pp, 1], patch_normal[pp, 2]
                if dx * nx + dy * ny + dz * nz >= 0.0:
                    continue  # the back of a patch is black
                b0 = 1.0 - b1 - b2
                c0, c1, c2 = cidx[t_id, 0], cidx[t_id, 1], cidx[t_id, 2]
                v0 = b0 * corner[pp, c0, 0] + b1 * corner[pp, c1, 0] + b2 * corner[pp, c2, 0]
                v1 = b0 * corner[pp, c0, 1] + b1 * corner[pp, c1, 1] + b2 * corner[pp, c2, 1]
                v2 = b0 * corner[pp, c0, 2] + b1 * corner[pp, c1, 2] + b2 * corner[pp, c2, 2]
                if exact:
                    _direct(geo, mats, lights, ox + t * dx, oy + t * dy, oz + t * dz, nx, ny, nz, nx, ny, nz, -dx,
                            -dy, -dz, patch_mat[pp], one, _child(rk, n_rays + 1), light_samples, falloff, use_offset,
                            tstack, st, fbuf, ibuf, res)
                    v0 += res[0]
                    v1 += res[1]
                    v2 += res[2]
                a0 += v0
                a1 += v1
                a2 += v2
            out[i, 0] = a0 / n_rays
            out[i, 1] = a1 / n_rays
            out[i, 2] = a2 / n_rays


def final_gather(flat, origins, normals, ids, patch_bvh, owner, cidx, corner, patch_normal, patch_material, *,
                 rays: int, seed: int = 0, exact: bool = True, bvh: BVH | None = None) -> np.ndarray:
    """The radiance (N, 3) gathered over the hemisphere of each surface point: the mean over ``rays``
    (rounded up to a square number, stratified and jittered) cosine-distributed rays from
    ``origins`` (points already offset off their surface) about unit ``normals`` of the radiance
    that the patches they reach send back: the corner-interpolated ``corner`` values (patches, 4, 3)
    of the triangles of ``patch_bvh`` (a :class:`render3d.accel.BVH` of the patch triangles;
    ``owner`` the patch of each, ``cidx`` its corners), black on a
    patch's back (``patch_normal``), plus with ``exact`` the direct light reflected there
    (next-event estimation, one light sample and shadow ray through ``flat``'s ``bvh``, material
    ``patch_material``). ``ids`` (N,) the points' counters: the random numbers of a point depend on
    ``seed``, its counter and the ray only. The kernel of :func:`render3d.twopass.gather_indirect`."""
    k = max(1, int(math.ceil(math.sqrt(rays))))
    O = np.ascontiguousarray(origins, np.float64).reshape(-1, 3)
    N = np.ascontiguousarray(normals, np.float64).reshape(-1, 3)
    sign = np.where(N[:, 2] >= 0.0, 1.0, -1.0)  # Duff et al.'s branchless frame
    a = -1.0 / (sign + N[:, 2])
    b = N[:, 0] * N[:, 1] * a
    T = np.ascontiguousarray(np.stack([1.0 + sign * N[:, 0] ** 2 * a, sign * b, -sign * N[:, 0]], axis=-1))
    S = np.ascontiguousarray(np.stack([b, sign + N[:, 1] ** 2 * a, -N[:, 1]], axis=-1))
    if bvh is None:
        bvh = BVH.from_flat(flat)
    geo, mats, lights = _scene_arrays(flat, bvh)
    out = np.zeros((len(O), 3))
    if len(O):
        stats = np.zeros(((len(O) + _POINT_CHUNK - 1) // _POINT_CHUNK, len(STATS)), np.int64)
        salt = np.uint64(_mix64(np.uint64((int(seed) * 0x100000001B3 + 0x5851F42D4C957F2D) % (1 << 64))))
        c = np.ascontiguousarray

        def run(k0, k1):
            fbuf = np.empty(1, np.float64)
            _gather_points(geo, mats, lights, int(bvh.max_depth), patch_bvh.traversal_arrays, int(patch_bvh.max_depth),
                           c(owner, np.int64), c(cidx, np.int64), c(corner, np.float64), c(patch_normal, np.float64),
                           c(patch_material, np.int64), O, N, T, S, c(ids, np.int64), salt, k, bool(exact), 1,
                           POINT_FALLOFFS.index("inverse-square"), True, out, stats, fbuf, fbuf.view(np.int64), k0, k1)

        run_over(len(stats), run, smallest=1, per_thread=8)
    return out


def raytrace(flat, width: int, height: int, *, camera=None, max_depth: int = 5, min_contribution: float = 1e-3,
             spp: int = 1, adaptive: bool = False, adaptive_threshold: float = 0.1, adaptive_spp: int | None = None,
             seed: int = 0, light_samples: int = 1, backface: bool = False, progress: bool = False,
             point_falloff: str = "inverse-square", offset: str = "ulp", indirect: bool = False,
             bvh: BVH | None = None, textures=True, bump_maps: bool = True) -> RaytraceResult:
    """Ray-trace ``flat`` (a :class:`render3d.flatten.FlatScene`, or a :class:`render3d.scene.Scene`,
    flattened here) at ``width`` x ``height`` through ``camera`` (default the scene's).

    ``max_depth`` (>= 0) secondary bounces; ``min_contribution`` (>= 0) the smallest path weight
    traced; ``spp`` (>= 1) samples per pixel (1: the pixel centre; more: jittered strata), or an
    (H, W) array of them (``settings["spp"]`` is then their mean);
    ``adaptive`` extra ``adaptive_spp`` samples where the first ones' luminance contrast exceeds
    ``adaptive_threshold``; ``seed`` of the counter-based random numbers; ``light_samples`` (>= 1)
    stratified samples per area light per shading point; ``backface`` culls back-facing triangles for
    camera rays; ``progress`` shows a tqdm bar over tiles; ``point_falloff`` ``"inverse-square"`` or
    ``"syllabus"``; ``offset`` ``"ulp"`` (Wächter-Binder) or ``"none"``; ``indirect`` adds diffuse
    bounces (path tracing); ``bvh`` a prebuilt :class:`render3d.accel.BVH` of ``flat``; ``textures``
    ``True`` (= ``"trilinear"``, ray-cone mip level), ``"bilinear"`` or ``"nearest"`` (level 0), or
    ``False`` (colour textures off); ``bump_maps`` whether
    bump maps perturb the shading normal. See the module docstring for units and conventions. Bad
    arguments raise ``ValueError`` naming them; an unreadable texture file a
    :class:`render3d.errors.SceneError` naming the material.
    """
    if isinstance(flat, Scene):
        flat = flatten(flat)
    elif not isinstance(flat, FlatScene):
        raise TypeError(f"raytrace expects a render3d Scene or FlatScene, got {type(flat).__name__}")
    width = _int_arg(width, "width", 1)
    height = _int_arg(height, "height", 1)
    if width * height > 1 << 28:
        raise ValueError(f"width x height too large ({width} x {height}); at most 2**28 pixels")
    max_depth = _int_arg(max_depth, "max_depth", 0)
    if max_depth > 10_000:
        raise ValueError(f"max_depth must be <= 10000, got {max_depth}")
    min_contribution = _float_arg(min_contribution, "min_contribution", 0.0)
    spp_map, spp, uniform = _spp_arg(spp, width, height)
    light_samples = _limited(_int_arg(light_samples, "light_samples", 1), "light_samples", MAX_LIGHT_SAMPLES)
    seed = _int_arg(seed, "seed", 0)
    if seed >= 2**63:
        raise ValueError(f"seed must be < 2**63, got {seed}")
    adaptive = bool(adaptive)
    adaptive_threshold = _float_arg(adaptive_threshold, "adaptive_threshold", 0.0, exclusive=True)
    if adaptive and not uniform:
        raise ValueError("adaptive sampling takes one spp for every pixel, not an array")
    if adaptive and spp < 2:
        raise ValueError(f"adaptive sampling needs spp >= 2 (the contrast of one sample is 0), got spp={spp}")
    adaptive_spp = _limited(3 * spp if adaptive_spp is None else _int_arg(adaptive_spp, "adaptive_spp", 1),
                            "adaptive_spp", 3 * MAX_SPP)
    falloff = POINT_FALLOFFS.index(_choice_arg(point_falloff, "point_falloff", POINT_FALLOFFS))
    use_offset = _choice_arg(offset, "offset", OFFSETS) == "ulp"
    tex_mode = _texture_mode(textures)
    bump_maps = bool(bump_maps)
    cam = flat.scene.camera if camera is None else camera
    if not isinstance(cam, Camera):
        raise TypeError(f"camera must be a render3d Camera, got {type(cam).__name__}")
    if bvh is None:
        bvh = BVH.from_flat(flat)

    # camera rays through the pixel centres (exactly generate_rays'), their [tmin, tmax]
    co, cd = generate_rays(cam, width, height)
    cos = cd @ cam.forward
    crange = np.stack([cam.near / cos, cam.far / cos], axis=-1)
    sx, sy = frustum_half_extents(cam, width, height)
    m = cam.to_world
    cam_arr = np.zeros((6, 3))
    cam_arr[0], cam_arr[1], cam_arr[2], cam_arr[3] = m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3]
    cam_arr[4] = (sx, sy, 1.0 if cam.projection == "perspective" else 0.0)
    cam_arr[5] = (cam.near, cam.far, 0.0)

    c = np.ascontiguousarray
    geo, mats, lights = _scene_arrays(flat, bvh)
    env = (c(flat.scene.ambient, np.float64).reshape(3), c(flat.scene.background, np.float64).reshape(3))
    tex = _texture_arrays(flat, tex_mode is not None, bump_maps, tex_mode == "trilinear")
    tex_mode_i = 0 if tex_mode is None else TEXTURE_MODES.index(tex_mode)

    centre = uniform and spp == 1  # the classic tracer's ray through the pixel centre
    samples = spp + (adaptive_spp if adaptive else 0)
    tiles = _tiles(width, height, samples)
    image = np.zeros((height, width, 3))
    buf_id = np.full((height, width), -1, np.int64)
    buf_t = np.full((height, width), np.inf)
    buf_b = np.zeros((height, width, 2))
    total = np.zeros(len(STATS), np.int64)
    lock = threading.Lock()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tiles), unit="tile", desc="raytrace")

    def run(a, b):
        st = np.zeros((b - a, len(STATS)), np.int64)
        fbuf = np.empty(1, np.float64)  # the ray offsets' bit view (render3d.offset), made here: a view
        ibuf = fbuf.view(np.int64)  # made in compiled code costs its error-message formatting to compile
        _render_tiles(tiles[a:b], geo, mats, lights, env, tex, tex_mode_i, cam_arr, co, cd, crange, width, height,
                      spp_map, centre, adaptive, adaptive_spp, adaptive_threshold, max_depth, min_contribution, light_samples,
                      seed, falloff, use_offset, bool(backface), bool(indirect), int(bvh.max_depth), image, buf_id,
                      buf_t, buf_b, st, fbuf, ibuf)
        with lock:
            total[:] += st.sum(axis=0)

    t0 = time.perf_counter()
    try:
        run_in_batches(len(tiles), run, _tile_batch(tiles, samples, max_depth),
                       progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - t0

    tot = total
    out = {name: int(v) for name, v in zip(STATS, tot)}
    out["rays"] = sum(out[k] for k in ("primary_rays", "shadow_rays", "reflection_rays", "refraction_rays",
                                       "diffuse_rays", "buffer_rays"))
    out["seconds"] = seconds
    out["rays_per_second"] = out["rays"] / seconds if seconds > 0 else float("inf")

    # buffers: raycast.visibility's conventions
    hit = buf_id >= 0
    vd = np.where(hit, buf_t * cos, np.inf)
    perspective = cam.projection == "perspective"
    a_, b_ = _depth_coefficients(cam.near, cam.far, "zero-one", perspective)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (-a_ + b_ / vd) if perspective else (-a_ * vd + b_)
    buffers = RasterBuffers(primitive_id=buf_id.astype(np.int32), depth=vd.astype(np.float32),
                            depth_buffer=np.where(hit, z, np.inf).astype(np.float32),
                            barycentrics=np.where(hit[..., None], buf_b, 0.0), reversed_z=False)
    settings = dict(width=width, height=height, max_depth=max_depth, min_contribution=min_contribution,
                    spp=spp if uniform else float(spp_map.mean()),
                    adaptive=adaptive, adaptive_threshold=adaptive_threshold, adaptive_spp=adaptive_spp, seed=seed,
                    light_samples=light_samples, backface=bool(backface), point_falloff=POINT_FALLOFFS[falloff],
                    offset="ulp" if use_offset else "none", indirect=bool(indirect),
                    textures=tex_mode if tex_mode is not None else False, bump_maps=bump_maps,
                    texture_slots=len(tex[6]), texels=int(sum(im_h * im_w for im_h, im_w in zip(tex[7], tex[8]))))
    return RaytraceResult(image=image.astype(np.float32), buffers=buffers, stats=out, settings=settings, flat=flat)
