"""render3d: a bundled renderer of the classic visible-surface, shading and global-illumination methods.

- Scenes: the model and its validation (:mod:`render3d.scene`), the JSON/OBJ loader and writer
  (:mod:`render3d.loaders`: :func:`load_scene`, :func:`scene_from_obj`), bundled scenes
  (:mod:`render3d.scenes`: ``cornell-box``, ``still-life``, procedural scaling scenes;
  :func:`open_scene` takes a bundled name or a scene file), the
  structure-of-arrays flattening kernels read (:mod:`render3d.flatten`), cameras (:mod:`render3d.camera`).
- Visible-surface methods (:mod:`render3d.visibility`), all answering which primitive covers each
  pixel centre: ``zbuffer`` (:mod:`render3d.raster`), ``abuffer``, ``scanline``, ``painter``, ``bsp``,
  ``warnock``, ``octree``, ``raycast`` (BVH :mod:`render3d.accel` or uniform grid
  :mod:`render3d.grid`), and ``auto`` (:mod:`render3d.auto`).
- Shading (:mod:`render3d.shading`): the syllabus' illumination model, flat/Gouraud/Phong, shadow
  maps (:mod:`render3d.shadows`), mipmapped textures and bump maps (:mod:`render3d.texture`), fog.
- Global illumination: the recursive ray tracer (:mod:`render3d.raytrace`, offsets
  :mod:`render3d.offset`), radiosity (:mod:`render3d.radiosity`) and the two-pass method
  (:mod:`render3d.twopass`).
- :func:`render` runs any of them by name; ``python -m render3d`` from the command line
  (:mod:`render3d.cli`); :mod:`render3d.tonemap` exposes and encodes renders.

>>> import render3d
>>> render3d.flatten(render3d.scenes.load("cornell-box")).n_triangles
36
"""

import colorproc as _colorproc  # first: it settles numba's cache folder before any kernel is defined
from colorproc import __version__  # the toolkit's one version
from . import camera, scenes, shading, tonemap, visibility
from .errors import Render3dError, SceneError, SceneFileError, SceneWarning
from .flatten import FlatScene, flatten
from .render import SAMPLED_METHODS, RenderResult, render
from .render import method_catalog
from .render import methods as render_methods
from .loaders import load_scene, save_scene, scene_from_dict, scene_from_mesh_file, scene_from_obj, scene_to_dict
from .scenes import open_scene
from .scene import AreaLight, Camera, DirectionalLight, Fog, Material, Mesh, PointLight, Scene, Sphere

__all__ = [
    "Scene", "Camera", "Material", "Mesh", "Sphere", "PointLight", "DirectionalLight", "AreaLight", "Fog",
    "load_scene", "open_scene", "save_scene", "scene_from_dict", "scene_from_mesh_file", "scene_from_obj", "scene_to_dict",
    "flatten", "FlatScene", "scenes", "camera",
    "render", "render_methods", "method_catalog", "SAMPLED_METHODS", "RenderResult", "visibility", "shading", "tonemap",
    "Render3dError", "SceneError", "SceneFileError", "SceneWarning",
]
