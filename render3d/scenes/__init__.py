"""Bundled scenes, by name: ``load("cornell-box")``; ``names()`` lists them; ``open_scene`` takes a name
or a scene file.

- ``cornell-box``: Mitsuba 3's ``cornell_box()`` (see :mod:`render3d.scenes.cornell_box`);
- ``side-light``: the benchmarks' second reference scene, an area light on a wall, a sphere and a
  tilted box in the Cornell box's room (:mod:`render3d.scenes.side_light`);
- ``still-life``: the table-top demo showing every feature (:mod:`render3d.scenes.still_life`;
  ``load("still-life", resolution=1024, fog=True)``);
- ``random-triangles``, ``random-spheres``, ``dense-mesh``: procedural scaling scenes
  (:mod:`render3d.scenes.procedural`); ``load`` passes keyword arguments on
  (``load("dense-mesh", n_triangles=100_000, seed=1)``); defaults n = 1000, seed 0.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import SceneFileError
from ..loaders import MESH_SUFFIXES, load_scene, scene_from_mesh_file
from ..scene import Scene
from .cornell_box import CORNELL_BOX, cornell_box
from .procedural import dense_mesh, random_spheres, random_triangles
from .side_light import side_light
from .still_life import still_life

__all__ = ["load", "names", "open_scene", "cornell_box", "side_light", "still_life", "random_triangles", "random_spheres", "dense_mesh", "CORNELL_BOX"]

_REGISTRY = {
    "cornell-box": (cornell_box, {}),
    "side-light": (side_light, {}),
    "still-life": (still_life, {"resolution": 512, "fog": False, "tolerance_px": 0.5}),
    "random-triangles": (random_triangles, {"n": 1000, "seed": 0}),
    "random-spheres": (random_spheres, {"n": 1000, "seed": 0}),
    "dense-mesh": (dense_mesh, {"n_triangles": 1000, "seed": 0}),
}
_ALIASES = {"cornell": "cornell-box", "cbox": "cornell-box", "stilllife": "still-life", "demo": "still-life"}


def names() -> list[str]:
    """Names of the bundled scenes.

    >>> names()
    ['cornell-box', 'side-light', 'still-life', 'random-triangles', 'random-spheres', 'dense-mesh']
    """
    return list(_REGISTRY)


def load(name: str, **kwargs) -> Scene:
    """The bundled scene ``name`` (underscores and case do not matter; ``cornell`` and ``cbox`` mean
    ``cornell-box``). Unknown names raise ``ValueError`` listing the valid ones."""
    key = str(name).strip().lower().replace("_", "-")
    key = _ALIASES.get(key, key)
    if key not in _REGISTRY:
        raise ValueError(f"unknown scene {name!r}; bundled scenes: {', '.join(_REGISTRY)}")
    fn, defaults = _REGISTRY[key]
    unknown = set(kwargs) - set(defaults)
    if unknown:
        allowed = ", ".join(defaults) or "none"
        raise TypeError(f"scene {key!r} takes no argument {', '.join(sorted(unknown))} (takes: {allowed})")
    return fn(**{**defaults, **kwargs})


def open_scene(spec, *, allow_paths=(), **kwargs) -> Scene:
    """Any scene input: a :class:`Scene` (returned as is), a bundled scene name
    (:func:`load`, keyword arguments passed on), a JSON scene file (``.json``) or a mesh file
    (:data:`render3d.loaders.MESH_SUFFIXES`: OBJ, PLY, STL, OFF, glTF; framed by
    :func:`render3d.loaders.scene_from_mesh_file`); the files a scene file names
    must lie in its folder or in one of the folders ``allow_paths``. An unknown name that is not a
    file raises :class:`render3d.errors.SceneFileError` listing the bundled scenes."""
    if isinstance(spec, Scene):
        return spec
    text = os.fspath(spec)
    path = Path(text)
    if path.suffix.lower() in MESH_SUFFIXES:
        return scene_from_mesh_file(path, allow_paths=allow_paths, **kwargs)
    if path.suffix.lower() == ".json" or path.exists():
        return load_scene(path, allow_paths=allow_paths, **kwargs)
    key = text.strip().lower().replace("_", "-")
    try:
        return load(key, **kwargs)
    except ValueError:
        raise SceneFileError("", f"no such scene file, and not a bundled scene (bundled: {', '.join(names())})",
                             text) from None
