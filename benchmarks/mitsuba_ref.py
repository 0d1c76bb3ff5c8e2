"""Mitsuba 3 as the reference renderer of the bundled Cornell box, and the comparison metric.

:func:`mitsuba_cornell` renders Mitsuba's own ``mi.cornell_box()`` (so that our scene code is not
trusted) with its ``scalar_rgb`` variant and a box pixel filter instead of its Gaussian (FACTS), by
the ``direct`` integrator or the ``path`` integrator (``max_depth=-1`` by default: its depth 8 loses
0.7 % of the luminance). :func:`comparison_mask` keeps the pixels that see geometry, the light and the
2 pixels around it (8-connected) excluded; :func:`rel_rmse` is the relative RMSE of luminance (Rec.
709 weights of linear RGB), ``sqrt(mean((Y - Y_ref)^2)) / mean(Y_ref)``. The benchmarks
(``raytrace_mitsuba``, ``radiosity_mitsuba``, the ``gi`` area) and the tests use these.
"""

from __future__ import annotations

import numpy as np

from colorproc.cie import REC709_LUMA as LUMA
from render3d.estimate import comparison_mask  # the pixels the render's own estimate uses too

__all__ = ["LUMA", "cache_dir", "cached_render", "mitsuba_cornell", "mitsuba_render", "mitsuba_scene",
           "comparison_mask", "rel_rmse"]


def mitsuba_cornell(size: int, spp: int, integrator: str = "path", *, seed: int = 1, max_depth: int = -1) -> np.ndarray:
    """Mitsuba's Cornell box, ``size`` x ``size`` at ``spp``, linear RGB float64 (H, W, 3)."""
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    d = mi.cornell_box()
    d["integrator"] = {"type": "direct"} if integrator == "direct" else {"type": "path", "max_depth": max_depth}
    d["sensor"]["film"].update(width=size, height=size, rfilter={"type": "box"})
    d["sensor"]["sampler"] = {"type": "independent", "sample_count": spp}
    return np.array(mi.render(mi.load_dict(d), spp=spp, seed=seed), dtype=np.float64)[..., :3]


def mitsuba_scene(flat, size: int, spp: int, integrator: str, folder, *, max_depth: int = -1) -> dict:
    """A Mitsuba 3 scene dict of render3d's flattened scene ``flat``, from its own world-space
    triangles: each mesh and each rectangle light one OBJ file in ``folder`` (vertex normals as
    render3d interpolates them, the winding kept, so the front faces agree), diffuse BSDFs of the
    materials' ``diffuse``, the lights as one-sided ``area`` emitters of their radiance, the camera
    by ``look_at`` with the same field of view; box pixel filter, ``independent`` sampler. Only the
    diffuse, untextured scenes the benchmarks use: anything else raises ``ValueError``."""
    from pathlib import Path

    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if len(flat.sphere_radii) or flat.area_is_sphere.any() or len(flat.point_rgb) or len(flat.directional_rgb):
        raise ValueError("mitsuba_scene: triangles and rectangle area lights only")
    if (flat.mat_specular > 0).any() or (flat.mat_reflectance > 0).any() or (flat.mat_transmittance > 0).any():
        raise ValueError("mitsuba_scene: diffuse materials only")
    cam = flat.scene.camera
    eye = cam.eye
    d = {"type": "scene",
         "integrator": {"type": "direct"} if integrator == "direct" else {"type": "path", "max_depth": max_depth},
         "sensor": {"type": "perspective", "fov": float(cam.fov), "fov_axis": cam.fov_axis,
                    "near_clip": float(cam.near), "far_clip": float(cam.far),
                    "to_world": mi.ScalarTransform4f().look_at(origin=eye.tolist(), target=(eye + cam.forward).tolist(),
                                                              up=cam.to_world[:3, 1].tolist()),
                    "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
                    "sampler": {"type": "independent", "sample_count": spp}}}
    groups = {}
    for t in range(flat.n_triangles):
        key = ("light", int(flat.tri_light[t])) if flat.tri_light[t] >= 0 else ("mesh", int(flat.tri_source[t]))
        groups.setdefault(key, []).append(t)
    for (kind, index), tris in groups.items():
        path = folder / f"{kind}-{index}.obj"
        lines = []
        for k, t in enumerate(tris):
            for v in flat.tri_vertices[t]:
                lines.append("v %.17g %.17g %.17g" % tuple(v))
            for n in flat.tri_normals[t]:
                lines.append("vn %.17g %.17g %.17g" % tuple(n))
            a = 3 * k + 1
            lines.append(f"f {a}//{a} {a + 1}//{a + 1} {a + 2}//{a + 2}")
        path.write_text("\n".join(lines) + "\n")
        mat = int(flat.tri_material[tris[0]])
        rho = [0.0, 0.0, 0.0] if mat < 0 else flat.mat_diffuse[mat].tolist()
        shape = {"type": "obj", "filename": str(path), "face_normals": False,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": rho}}}
        if kind == "light":
            if not flat.area_one_sided[index]:
                raise ValueError("mitsuba_scene: one-sided area lights only")
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": flat.area_rgb[index].tolist()}}
        d[f"{kind}-{index}"] = shape
    return d


def mitsuba_render(name: str, size: int, spp: int, integrator: str = "path", *, seed: int = 1, folder=None,
                   max_depth: int = -1) -> np.ndarray:
    """The bundled scene ``name`` rendered by Mitsuba 3, linear RGB float64 (H, W, 3): the Cornell
    box from Mitsuba's own ``cornell_box()`` (:func:`mitsuba_cornell`), any other from render3d's
    triangles (:func:`mitsuba_scene`, its OBJ files in ``folder``)."""
    if name == "cornell-box":
        return mitsuba_cornell(size, spp, integrator, seed=seed, max_depth=max_depth)
    import tempfile

    import mitsuba as mi

    import render3d

    flat = render3d.flatten(render3d.scenes.load(name))
    with tempfile.TemporaryDirectory() as tmp:
        scene = mi.load_dict(mitsuba_scene(flat, size, spp, integrator, folder or tmp, max_depth=max_depth))
        return np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float64)[..., :3]


def cache_dir():
    """The folder of the cached Mitsuba references: ``bench`` in the printkit cache folder
    (``PRINTKIT_CACHE_DIR``, else ``~/.cache/printkit``), made if missing."""
    import os
    from pathlib import Path

    root = os.environ.get("PRINTKIT_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "printkit")
    p = Path(root) / "bench"
    p.mkdir(parents=True, exist_ok=True)
    return p


def cached_render(scene: str, size: int, integrator: str, spp: int, *, seed: int = 1, log=None) -> np.ndarray:
    """:func:`mitsuba_render` of the bundled ``scene``, rendered once and kept in :func:`cache_dir`
    (written atomically); ``log`` (a file) is told when a render is made."""
    import os

    prefix = "cbox" if scene == "cornell-box" else scene
    path = cache_dir() / (f"mitsuba-{prefix}-{integrator}-{size}-{spp}.npy" if seed == 1 else
                          f"mitsuba-{prefix}-{integrator}-{size}-{spp}-seed{seed}.npy")
    if path.is_file():
        return np.load(path)
    if log:
        log.write(f"  rendering the Mitsuba {integrator} reference of {scene}, {size}^2 x {spp} spp, seed {seed} "
                  "(cached afterwards)\n")
        log.flush()
    img = mitsuba_render(scene, size, spp, integrator, seed=seed)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npy")
    np.save(tmp, img)
    os.replace(tmp, path)
    return img


def rel_rmse(img, ref, mask) -> float:
    """``sqrt(mean((Y - Y_ref)^2)) / mean(Y_ref)`` over ``mask``."""
    y = np.asarray(img, np.float64)[mask] @ LUMA
    yr = np.asarray(ref, np.float64)[mask] @ LUMA
    return float(np.sqrt(np.mean((y - yr) ** 2)) / yr.mean())
