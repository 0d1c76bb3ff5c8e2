"""Texture mapping with mipmaps, and Blinn bump mapping, for the rasterising shading stage.

Conventions
-----------
- **Texture coordinates** (u, v): u to the right across the image, **v up** (OBJ's and OpenGL's
  convention): (0, 0) is the bottom-left corner of the image, (1, 1) its top-right corner. Texel
  (row i, column j) of an H x W image covers u in [j / W, (j + 1) / W] and v in
  [1 - (i + 1) / H, 1 - i / H]; its centre is at ((j + 1/2) / W, 1 - (i + 1/2) / H).
- **Wrap mode: repeat** in both directions (u and v are taken modulo 1, so 1.25 reads 0.25 and -0.25
  reads 0.75); filters wrap around the edges too, so a tiling texture has no seam.
- **Colour**: texture files are read with :func:`colorproc.io.read_image` and, when the file is
  gamma-encoded (``encoding == "srgb"``, as PNG/JPEG/8- and 16-bit TIFF are), decoded to linear light
  with :func:`colorproc.srgb_to_linear`; linear files (float TIFF, RAW) are used as they are. Grey
  files give grey RGB; alpha is dropped. The texture colour multiplies the material's k_d and k_a
  (:mod:`render3d.shading`).
- **Height maps** (bump maps) are data, not colour: their values are used as stored (no sRGB
  decoding), RGB files by the mean of their channels, and scaled by ``Material.bump_scale`` (world
  units per unit of map value).

Filtering
---------
``"trilinear"`` (default): a mipmap pyramid (level 0 the image; each next level half the size,
rounded down, at least 1, every texel the **box-filter** average of the area it covers in the
level below, odd sizes with fractional weights: OpenCV's INTER_AREA, within 1e-7 of the exact
weights); a lookup takes bilinear samples of
the two levels around the level of detail ``lambda = log2(rho)`` and blends them linearly.
``rho`` is the larger of the two screen-space derivative lengths, in texels of level 0::

    rho = max( |(du/dx W, dv/dx H)|, |(du/dy W, dv/dy H)| )

(OpenGL's isotropic scale factor). ``lambda <= 0`` (magnification) reads level 0 bilinearly;
``lambda`` beyond the last level reads the last (1 x 1 mean) level. The derivatives are computed per
pixel **analytically** from the triangle's projection (:func:`uv_derivatives`: the perspective-correct
barycentrics are a ratio of functions linear in the pixel position, differentiated exactly), so
they are exact for the pixel centre, also at silhouettes and for triangles crossing the near plane.
``"bilinear"``: level 0 bilinearly (no mipmaps). ``"nearest"``: the texel of level 0 containing the
point (point sampling, aliases at minification; for comparison).

Bump mapping
------------
Blinn (1978): with the surface P(u, v), its derivatives P_u, P_v (per triangle, from the uv-to-world
map of its corners, :func:`uv_tangents`) and N = P_u x P_v, a height field B(u, v) =
``bump_scale * h(u, v)`` perturbs the normal to::

    N' = N + (B_u (N x P_v) + B_v (P_u x N)) / |N|,   then normalised,

the normal of the displaced surface ``P + B N / |N|`` to first order (exact for a planar surface). It is
evaluated as ``(P_u + B_u n) x (P_v + B_v n)`` with n the unit base normal, oriented to n's side, so
heights always displace along the shading normal (also where the uvs are mirrored); a flat height
field returns n unchanged (bitwise). B_u,
B_v are central differences of the bilinearly interpolated height map one texel of level 0 either
side (``(h(u + 1/W) - h(u - 1/W)) / (2 / W)``), wrapping like the texture. The base normal may be
the interpolated vertex normal (Phong); its tangent frame is made orthogonal to it first. Triangles
whose uvs are degenerate (zero uv area) are left unbumped. Bump maps are not mipmapped (level 0).
"""

from __future__ import annotations

import math

import numpy as np

from colorproc.checks import choice_error
from colorproc.jit import njit

__all__ = ["TEXTURE_FILTERS", "FILTER_ALIASES", "filter_name", "MipMap", "TextureCache", "load_texture_image", "load_height_image",
           "build_mipmap", "sample", "uv_derivatives", "uv_tangents", "bump_normals"]

TEXTURE_FILTERS = ("trilinear", "bilinear", "nearest")
#: Other spellings accepted for :data:`TEXTURE_FILTERS`.
FILTER_ALIASES = {"mipmap": "trilinear", "mip": "trilinear", "linear": "bilinear", "point": "nearest"}
#: The largest texture side accepted (texels).
MAX_TEXTURE_SIDE = 1 << 15


def _check_image(image, name: str) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype.kind not in "fiub":
        raise ValueError(f"{name}: expected a numeric image, got dtype {a.dtype}")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 3) or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{name}: expected shape (H, W), (H, W, 1) or (H, W, 3), got {np.asarray(image).shape}")
    if max(a.shape[:2]) > MAX_TEXTURE_SIDE:
        raise ValueError(f"{name}: {a.shape[1]} x {a.shape[0]} texels exceeds the limit of {MAX_TEXTURE_SIDE} a side")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return np.ascontiguousarray(a)


def _reduce(level: np.ndarray) -> np.ndarray:
    """The next mipmap level: half the size, rounded down, at least 1, each texel the area mean of
    what it covers (:func:`colorproc.areas.area_mean`: within 1e-7 of the exact weights)."""
    from colorproc.areas import area_mean

    h, w = level.shape[:2]
    return np.ascontiguousarray(area_mean(level, max(1, h // 2), max(1, w // 2)))


class MipMap:
    """A box-filtered mipmap pyramid of an (H, W, C) float64 image (see the module docstring).

    ``levels``: the images, level 0 first; ``data``: all levels flattened into one float64 array,
    ``offsets`` / ``heights`` / ``widths`` (L,) int64 locating them (what the numba kernels read)."""

    def __init__(self, image, name: str = "texture"):
        base = _check_image(image, name)
        levels = [base]
        while levels[-1].shape[0] > 1 or levels[-1].shape[1] > 1:
            levels.append(_reduce(levels[-1]))
        self.levels = levels
        self.channels = base.shape[2]
        self.heights = np.array([l.shape[0] for l in levels], np.int64)
        self.widths = np.array([l.shape[1] for l in levels], np.int64)
        sizes = self.heights * self.widths * self.channels
        self.offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self.data = np.ascontiguousarray(np.concatenate([l.reshape(-1) for l in levels]))

    @property
    def shape(self):
        return self.levels[0].shape


def build_mipmap(image, name: str = "texture") -> MipMap:
    """:class:`MipMap` of ``image`` ((H, W) or (H, W, C), C in {1, 3}; finite values)."""
    return MipMap(image, name)


# --------------------------------------------------------------------------- kernels


@njit(cache=True, nogil=True, inline="always")
def _texel(data, off, h, w, C, i, j, c):
    i = i % h
    j = j % w
    return data[off + (i * w + j) * C + c]


@njit(cache=True, nogil=True, inline="always")
def _bilinear_cell(h, w, u, v):
    """The texel ``(i0, j0)`` at the top left of the four centres around (u, v) and the weights
    ``(fx, fy)`` towards the next column and row."""
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    j0 = int(math.floor(x))
    i0 = int(math.floor(y))
    return i0, j0, x - j0, y - i0


@njit(cache=True, nogil=True, inline="always")
def _bilinear_channel(data, off, h, w, C, i0, j0, fx, fy, c):
    """Channel c blended between the four texels from ``(i0, j0)`` (float64 arithmetic)."""
    a = _texel(data, off, h, w, C, i0, j0, c)
    b = _texel(data, off, h, w, C, i0, j0 + 1, c)
    d = _texel(data, off, h, w, C, i0 + 1, j0, c)
    e = _texel(data, off, h, w, C, i0 + 1, j0 + 1, c)
    return (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (d * (1.0 - fx) + e * fx) * fy


@njit(cache=True, nogil=True)
def _bilinear(data, off, h, w, C, u, v, out, weight):
    """Add ``weight`` x the bilinear sample at (u, v) of one level to ``out[:C]`` (repeat wrap)."""
    i0, j0, fx, fy = _bilinear_cell(h, w, u, v)
    for c in range(C):
        out[c] += weight * _bilinear_channel(data, off, h, w, C, i0, j0, fx, fy, c)


@njit(cache=True, nogil=True)
def _sample_kernel(data, offsets, heights, widths, C, uv, rho, mode, out):
    """mode 0 trilinear (rho: texels of level 0 per pixel), 1 bilinear, 2 nearest."""
    L = offsets.shape[0]
    tmp = np.zeros(C)
    for k in range(uv.shape[0]):
        u = uv[k, 0] - math.floor(uv[k, 0])
        v = uv[k, 1] - math.floor(uv[k, 1])
        for c in range(C):
            tmp[c] = 0.0
        if mode == 2:
            h, w = heights[0], widths[0]
            j = min(int(u * w), w - 1)
            i = min(int((1.0 - v) * h), h - 1)
            for c in range(C):
                tmp[c] = data[offsets[0] + (i * w + j) * C + c]
        elif mode == 1:
            _bilinear(data, offsets[0], heights[0], widths[0], C, u, v, tmp, 1.0)
        else:
            r = rho[k]
            lam = math.log2(r) if r > 0.0 else -1.0
            if not lam > 0.0:  # magnification (or NaN-free zero footprint)
                _bilinear(data, offsets[0], heights[0], widths[0], C, u, v, tmp, 1.0)
            elif lam >= L - 1:
                _bilinear(data, offsets[L - 1], heights[L - 1], widths[L - 1], C, u, v, tmp, 1.0)
            else:
                l0 = int(math.floor(lam))
                f = lam - l0
                _bilinear(data, offsets[l0], heights[l0], widths[l0], C, u, v, tmp, 1.0 - f)
                _bilinear(data, offsets[l0 + 1], heights[l0 + 1], widths[l0 + 1], C, u, v, tmp, f)
        for c in range(C):
            out[k, c] = tmp[c]


def filter_name(filter) -> str:
    """The canonical name of a texture filter (case-insensitive; :data:`FILTER_ALIASES` accepted);
    ValueError listing the valid ones otherwise."""
    key = str(filter).strip().lower()
    key = FILTER_ALIASES.get(key, key)
    if key not in TEXTURE_FILTERS:
        raise choice_error("texture filter", filter, TEXTURE_FILTERS)
    return key


def sample(mip: MipMap, uv, duv_dx=None, duv_dy=None, filter: str = "trilinear") -> np.ndarray:
    """Filtered texture values at ``uv`` (N, 2): (N, C) float64.

    ``duv_dx``, ``duv_dy`` (N, 2): the derivatives of (u, v) per pixel step in x and y (required for
    ``"trilinear"``). ``filter``: one of :data:`TEXTURE_FILTERS` (see the module docstring)."""
    key = filter_name(filter)
    uv = np.ascontiguousarray(np.asarray(uv, np.float64).reshape(-1, 2))
    if not np.all(np.isfinite(uv)):
        raise ValueError("uv: contains NaN or infinite values")
    mode = TEXTURE_FILTERS.index(key)
    if mode == 0:
        if duv_dx is None or duv_dy is None:
            raise ValueError("trilinear filtering needs duv_dx and duv_dy")
        h, w = mip.shape[:2]
        dx = np.asarray(duv_dx, np.float64).reshape(-1, 2) * (w, h)
        dy = np.asarray(duv_dy, np.float64).reshape(-1, 2) * (w, h)
        rho = np.maximum(np.hypot(dx[:, 0], dx[:, 1]), np.hypot(dy[:, 0], dy[:, 1]))
        rho = np.where(np.isfinite(rho), rho, 0.0)
    else:
        rho = np.zeros(len(uv))
    out = np.empty((len(uv), mip.channels))
    _sample_kernel(mip.data, mip.offsets, mip.heights, mip.widths, mip.channels, uv, np.ascontiguousarray(rho),
                   mode, out)
    return out


# --------------------------------------------------------------------------- files and cache


def _read(path):
    from colorproc.io import read_image

    img = read_image(path, alpha="drop")
    if img.layout == "cmyk" or img.encoding == "coverage":
        raise ValueError(f"texture {path!r}: CMYK files cannot be used as textures")
    if img.layout == "lab" or img.encoding == "cielab":
        raise ValueError(f"texture {path!r}: a CIELab file cannot be used as a texture; convert it to RGB")
    return img


def load_texture_image(path) -> np.ndarray:
    """The linear-light RGB (H, W, 3) float64 image of a texture file (sRGB files decoded)."""
    from colorproc import srgb_to_linear

    img = _read(path)
    px = np.asarray(img.pixels, np.float64)
    if img.encoding == "srgb":
        px = srgb_to_linear(px)
    if px.ndim == 2:
        px = np.repeat(px[:, :, None], 3, axis=2)
    return np.ascontiguousarray(px[:, :, :3])


def load_height_image(path) -> np.ndarray:
    """The (H, W) float64 height map of a bump-map file, values as stored (RGB: channel mean)."""
    img = _read(path)
    px = np.asarray(img.pixels, np.float64)
    if px.ndim == 3:
        px = px[:, :, :3].mean(axis=2)
    return np.ascontiguousarray(px)


class TextureCache:
    """Loads each texture / height-map file once (per cache; :func:`render3d.shading.shade` makes one
    per render) and keeps its :class:`MipMap`."""

    def __init__(self):
        self._tex = {}
        self._height = {}

    def texture(self, path) -> MipMap:
        if path not in self._tex:
            self._tex[path] = MipMap(load_texture_image(path), f"texture {path!r}")
        return self._tex[path]

    def height(self, path) -> MipMap:
        if path not in self._height:
            self._height[path] = MipMap(load_height_image(path), f"bump map {path!r}")
        return self._height[path]

    def __len__(self):
        return len(self._tex) + len(self._height)


# --------------------------------------------------------------------------- geometry


def uv_derivatives(clip_corners, uvs, ndc_x, ndc_y, width: int, height: int):
    """Analytic screen-space derivatives of perspective-correct (u, v) inside triangles.

    ``clip_corners`` (N, 3, 3): per sample, the (x, y, w) clip coordinates of its triangle's three
    corners; ``uvs`` (N, 3, 2) their texture coordinates; ``ndc_x``, ``ndc_y`` (N,) the sample's NDC
    position. The perspective-correct barycentrics are b = e / sum(e) with e = M^-1 (x, y, 1), M the
    3 x 3 matrix of the corners' (x, y, w) columns (homogeneous rasterisation: valid also for corners
    behind the eye); differentiating the ratio gives db/dx exactly. Returns (duv/dx, duv/dy), each
    (N, 2), per pixel step (x right, y *down* the image). Degenerate (edge-on) triangles give 0."""
    M = np.asarray(clip_corners, np.float64).transpose(0, 2, 1)        # rows x, y, w; columns corners
    det = np.linalg.det(M)
    ok = np.abs(det) > 1e-300
    Minv = np.zeros_like(M)
    Minv[ok] = np.linalg.inv(M[ok])
    p = np.stack([ndc_x, ndc_y, np.ones_like(ndc_x)], axis=1)
    e = np.einsum("nij,nj->ni", Minv, p)
    s = e.sum(axis=1)
    s = np.where(np.abs(s) > 0, s, 1.0)
    b = e / s[:, None]
    ex, ey = Minv[:, :, 0], Minv[:, :, 1]
    dbx = (ex - b * ex.sum(axis=1, keepdims=True)) / s[:, None] * (2.0 / width)
    dby = (ey - b * ey.sum(axis=1, keepdims=True)) / s[:, None] * (-2.0 / height)
    uvs = np.asarray(uvs, np.float64)
    return np.einsum("nk,nkc->nc", dbx, uvs), np.einsum("nk,nkc->nc", dby, uvs)


def uv_tangents(corners, uvs):
    """Per triangle, the world derivatives (P_u, P_v), each (T, 3), of the affine map from (u, v) to
    the triangle's plane, and a (T,) bool mask of triangles whose uv area is not degenerate."""
    P = np.asarray(corners, np.float64)
    T = np.asarray(uvs, np.float64)
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    d1, d2 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    scale = np.maximum(np.abs(d1).max(axis=1), np.abs(d2).max(axis=1)) ** 2
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
    # [e1 e2] = [Pu Pv] [[d1u d2u], [d1v d2v]]
    Pu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv
    Pv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv
    return Pu, Pv, ok


def bump_normals(mip: MipMap, uv, normals, Pu, Pv, bump_scale) -> np.ndarray:
    """Blinn-perturbed unit normals (N, 3) at ``uv`` (N, 2) of unit base ``normals`` (N, 3) with the
    surface derivatives ``Pu``, ``Pv`` (N, 3) and heights ``bump_scale * h`` (``bump_scale`` (N,) or
    a scalar); see the module docstring."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    N0 = np.asarray(normals, np.float64).reshape(-1, 3)
    h, w = mip.shape[:2]
    du, dv = 1.0 / w, 1.0 / h
    offs = np.array([[du, 0.0], [-du, 0.0], [0.0, dv], [0.0, -dv]])
    vals = sample(mip, (uv[:, None, :] + offs[None]).reshape(-1, 2), filter="bilinear")[:, 0].reshape(-1, 4)
    scale = np.broadcast_to(np.asarray(bump_scale, np.float64), (len(uv),))
    Bu = scale * (vals[:, 0] - vals[:, 1]) / (2.0 * du)
    Bv = scale * (vals[:, 2] - vals[:, 3]) / (2.0 * dv)
    # tangent frame orthogonal to the (possibly interpolated) base normal, keeping |P_u x P_v|
    Pu = np.asarray(Pu, np.float64) - np.einsum("ni,ni->n", Pu, N0)[:, None] * N0
    Pv = np.asarray(Pv, np.float64) - np.einsum("ni,ni->n", Pv, N0)[:, None] * N0
    cross = np.cross(Pu, Pv)
    area = np.einsum("ni,ni->n", cross, N0)               # signed |N|: P_u x P_v along +-N0
    ok = np.abs(area) > 0
    # displaced surface P + B N0: normal (P_u + B_u N0) x (P_v + B_v N0) to first order, which is
    # Blinn's N + (B_u (N x P_v) + B_v (P_u x N)) / |N| for N = P_u x P_v = area N0 (area > 0);
    # multiplied by sign(area) so that it stays on N0's side when the uvs are mirrored
    Np = area[:, None] * N0 + Bu[:, None] * np.cross(N0, Pv) + Bv[:, None] * np.cross(Pu, N0)
    Np = Np * np.sign(np.where(ok, area, 1.0))[:, None]
    n = np.linalg.norm(Np, axis=1, keepdims=True)
    keep = ~ok | (n[:, 0] == 0) | ((Bu == 0) & (Bv == 0))      # flat height field: N0 unchanged (bitwise)
    return np.where(keep[:, None], N0, Np / np.where(n > 0, n, 1.0))
