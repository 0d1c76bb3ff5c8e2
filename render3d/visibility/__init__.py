"""Visible-surface methods, one module each, all answering the same question: which primitive
(id, view depth, barycentrics) covers each pixel centre. So they are interchangeable and can be
compared pixel by pixel; shading (:mod:`render3d.shading`) runs afterwards on their answer.

Each method is a function ``method(flat, width, height, *, backface=False, reversed_z=False)``
returning a :class:`render3d.raster.RasterBuffers`. :func:`get` looks one up by name (case,
``_`` and ``-`` do not matter; ``z-buffer`` means ``zbuffer``); an unknown name raises ``ValueError``
listing the valid ones.
"""

from __future__ import annotations

from colorproc.checks import choice_error

from . import abuffer, bsp, octree, painter, raycast, scanline, warnock, zbuffer

__all__ = ["METHODS", "names", "get"]

METHODS = {
    "zbuffer": zbuffer.visibility,
    "abuffer": abuffer.visibility,
    "scanline": scanline.visibility,
    "painter": painter.visibility,
    "bsp": bsp.visibility,
    "warnock": warnock.visibility,
    "octree": octree.visibility,
    "raycast": raycast.visibility,
}
_ALIASES = {"z-buffer": "zbuffer", "zbuf": "zbuffer", "depth-buffer": "zbuffer", "ray-cast": "raycast",
            "raycasting": "raycast", "ray-casting": "raycast",
            "bsp-tree": "bsp",
            "depth-sort": "painter", "painters": "painter",
            "a-buffer": "abuffer", "scan-line": "scanline", "watkins": "scanline",
            "area-subdivision": "warnock", "subdivision": "warnock"}


def names() -> list[str]:
    """Names of the available visible-surface methods."""
    return list(METHODS)


def get(name: str):
    """The visibility function registered as ``name``."""
    key = str(name).strip().lower().replace("_", "-")
    key = _ALIASES.get(key, key)
    if key not in METHODS:
        raise choice_error("visible-surface method", name, list(METHODS))
    return METHODS[key]
