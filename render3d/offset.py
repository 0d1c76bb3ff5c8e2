"""Origins of spawned rays: Wächter and Binder's integer-ULP offset along the geometric normal.

A ray spawned at a surface point (a shadow, reflection or refraction ray) must not hit the surface it
leaves. A fixed epsilon fails at some coordinate scale (too small far from the origin, too large for
small detail); starting at ``t = 0`` from the computed hit point self-intersects about half the time
(the point lies on either side of the surface by rounding). Wächter and Binder, "A Fast and Robust
Method for Avoiding Self-Intersection" (Ray Tracing Gems, 2019, chapter 6) move the point along the
geometric normal by a number of **units in the last place** of each coordinate, so the offset grows
with the coordinate's magnitude, which is what the rounding error of the hit point does; for
coordinates near zero, where ULPs become tiny while the error stays set by the other coordinates, a
small fixed float offset is used instead::

    of_i    = int(INT_SCALE * n_i)                      # per coordinate, signed
    p_ulp_i = bits_to_float(float_to_bits(p_i) + (of_i if p_i >= 0 else -of_i))
    p'_i    = p_i + FLOAT_SCALE * n_i  if |p_i| < ORIGIN  else  p_ulp_i

Adding to the integer bit pattern moves the float by that many representable numbers, across binade
boundaries; for a negative coordinate the pattern is that of ``|p_i|`` with the sign bit set, so the
increment is negated to move along ``n_i`` in both cases.

The chapter's constants are for float32 (``INT_SCALE = 256``, ``FLOAT_SCALE = 1 / 65536``,
``ORIGIN = 1 / 32``). render3d's geometry and intersection tests are float64, whose ULP is 2^29
times smaller, so the constants here are for float64: ``INT_SCALE = 2^12`` ULPs (an offset of
about 9.1e-13 times the coordinate's magnitude), ``FLOAT_SCALE = 2^-36`` (1.5e-11) below
``ORIGIN = 1 / 32``. The hit point itself must have an error proportional to the surface's own
coordinates, not to the ray's length: triangles give it as ``b0 v0 + b1 v1 + b2 v2`` from the
barycentrics (a point of the triangle's plane to rounding whatever the error of the barycentrics),
spheres as ``o + t d`` re-projected onto the sphere (``c + r (p - c) / |p - c|``); see
:mod:`render3d.raytrace`.

``n`` must be the unit geometric normal on the side the new ray leaves to (flip it for a
transmitted ray or a shadow ray on the back side). The spawned ray then starts at ``t = 0``.
"""

from __future__ import annotations

import numpy as np

from colorproc.jit import njit

__all__ = ["offset_ray_origin", "INT_SCALE", "FLOAT_SCALE", "ORIGIN"]

#: ULPs per unit of normal component (float64 counterpart of the chapter's 256 for float32).
INT_SCALE = 4096.0
#: Fixed offset per unit of normal component for coordinates with |p| < ORIGIN.
FLOAT_SCALE = 2.0 ** -36
#: Below this magnitude a coordinate gets the fixed float offset.
ORIGIN = 1.0 / 32.0


@njit(cache=True, nogil=True, inline="always")
def _offset_coord(p, n, fbuf, ibuf):
    """One coordinate of the offset point (fbuf / ibuf: a float64 (1,) buffer and its int64 view)."""
    if abs(p) < ORIGIN:
        return p + FLOAT_SCALE * n
    of = np.int64(INT_SCALE * n)  # truncation towards zero, as the chapter's int cast
    fbuf[0] = p
    if p < 0.0:
        ibuf[0] -= of
    else:
        ibuf[0] += of
    return fbuf[0]


@njit(cache=True, nogil=True)
def offset_point(px, py, pz, nx, ny, nz, fbuf, ibuf):
    """The offset origin (x, y, z) of a ray leaving point p on the side of the unit normal n."""
    return (_offset_coord(px, nx, fbuf, ibuf), _offset_coord(py, ny, fbuf, ibuf),
            _offset_coord(pz, nz, fbuf, ibuf))


@njit(cache=True, nogil=True)
def _offset_many(p, n, out):
    fbuf = np.empty(1, np.float64)
    ibuf = fbuf.view(np.int64)
    for i in range(p.shape[0]):
        x, y, z = offset_point(p[i, 0], p[i, 1], p[i, 2], n[i, 0], n[i, 1], n[i, 2], fbuf, ibuf)
        out[i, 0], out[i, 1], out[i, 2] = x, y, z


def offset_ray_origin(points, normals) -> np.ndarray:
    """Wächter-Binder offset origins (..., 3) float64 of rays leaving ``points`` (..., 3) on the side of
    the unit geometric ``normals`` (..., 3; broadcast against the points).

    >>> p = offset_ray_origin([1e5, 0.0, -2.0], [0.0, 1.0, 0.0])
    >>> bool(p[1] > 0.0), bool(p[0] == 1e5), bool(p[2] == -2.0)
    (True, True, True)
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    if p.shape[-1:] != (3,) or n.shape[-1:] != (3,):
        raise ValueError(f"points and normals must have a last axis of 3, got {p.shape} and {n.shape}")
    p, n = np.broadcast_arrays(p, n)
    shape = p.shape
    if not (np.isfinite(p).all() and np.isfinite(n).all()):
        raise ValueError("points and normals must be finite")
    out = np.empty((int(np.prod(shape[:-1], dtype=np.int64)), 3))
    _offset_many(np.ascontiguousarray(p.reshape(-1, 3)), np.ascontiguousarray(n.reshape(-1, 3)), out)
    return out.reshape(shape)
