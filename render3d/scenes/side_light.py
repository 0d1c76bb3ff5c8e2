"""``side-light``: the benchmarks' second reference scene, beside the Cornell box.

The Cornell box's room ([-1, 1]^3, open towards the camera, the same camera) with what the box does
not have: the area light on the right-hand wall instead of the ceiling, tilted 20 degrees towards
the floor; a sphere (an icosphere of 320 triangles with smooth vertex normals, so that radiosity
meshes it and every renderer sees the same surface); and a box tilted 25 degrees off the vertical,
leaning into the floor. Walls white except the left one (blue); the sphere orange, the box white.
All diffuse, black background, no ambient term: a scene of diffuse interreflection only, which the
benchmarks render by render3d and, from the same triangles (:func:`benchmarks.mitsuba_ref`), by
Mitsuba 3.
"""

from __future__ import annotations

import numpy as np

from .cornell_box import CORNELL_BOX, WHITE

BLUE = [0.1, 0.18, 0.55]
ORANGE = [0.75, 0.35, 0.08]
RADIANCE = [14.0, 12.5, 10.0]


def icosphere(subdivisions: int = 2):
    """``(vertices, faces)`` of a unit icosphere: the icosahedron with every face cut into four
    ``subdivisions`` times, the new vertices pushed onto the sphere; faces wound outwards."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    verts = [np.asarray(p, float) / np.linalg.norm(p) for p in v]
    faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
             [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
             [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    def mid(a, b, cache):
        key = (min(a, b), max(a, b))
        if key not in cache:
            p = verts[a] + verts[b]
            verts.append(p / np.linalg.norm(p))
            cache[key] = len(verts) - 1
        return cache[key]

    for _ in range(subdivisions):
        cache: dict = {}
        out = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b, cache), mid(b, c, cache), mid(c, a, cache)
            out += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        faces = out
    return np.array(verts), np.array(faces, np.int64)


def _sphere_mesh(center, radius):
    v, f = icosphere(2)
    return {"name": "sphere", "material": "orange", "vertices": (v * radius + center).tolist(),
            "normals": v.tolist(), "faces": f.tolist()}


# the Cornell box's walls, its green wall white and its red one blue
_RECOLOUR = {"green-wall": ("right-wall", "white"), "red-wall": ("blue-wall", "blue")}
_ROOM = [{**m, "name": _RECOLOUR[m["name"]][0], "material": _RECOLOUR[m["name"]][1]} if m["name"] in _RECOLOUR
         else dict(m) for m in CORNELL_BOX["meshes"] if m["shape"] == "rectangle"]

SIDE_LIGHT = {
    "format": "render3d-scene",
    "version": 1,
    "name": "side-light",
    "camera": CORNELL_BOX["camera"],
    "materials": [
        {"name": "white", "diffuse": WHITE},
        {"name": "blue", "diffuse": BLUE},
        {"name": "orange", "diffuse": ORANGE},
    ],
    "meshes": [
        *_ROOM,
        {"name": "tilted-box", "shape": "cube", "material": "white",
         "to_world": [["translate", [0.35, -0.62, -0.15]], ["rotate", [0, 1, 0], 30], ["rotate", [0, 0, 1], 25],
                      ["scale", [0.22, 0.4, 0.22]]]},
        _sphere_mesh(np.array([-0.45, -0.62, 0.2]), 0.38),
    ],
    "lights": [
        # the unit square turned to face -x (towards the room), then tilted 20 degrees towards the floor,
        # wholly inside the room
        {"type": "area", "name": "light", "shape": "rectangle", "radiance": RADIANCE, "one_sided": True,
         "material": "white",
         "to_world": [["translate", [0.9, 0.45, -0.1]], ["rotate", [0, 0, 1], 20], ["rotate", [0, 1, 0], -90],
                      ["scale", [0.3, 0.22, 1.0]]]},
    ],
    "ambient": 0.0,
    "background": 0.0,
}


def side_light():
    """The bundled ``side-light`` :class:`render3d.scene.Scene`."""
    from ..loaders import scene_from_dict

    return scene_from_dict(SIDE_LIGHT)
