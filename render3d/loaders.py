"""Read and write scenes: a documented JSON format, with meshes inline or in Wavefront OBJ/MTL files.

JSON scene format (version 1)
-----------------------------
Its JSON Schema is ``render3d/scenes/scene.schema.json`` (:data:`SCHEMA`; the page docs/scenes.md and
the examples in ``render3d/scenes/examples/``). One object. Unknown keys are errors (the message suggests the nearest known key); every key but
``camera`` and one source of geometry is optional. Numbers are JSON numbers, ``rgb`` is a list of 3
non-negative numbers or one number (grey), linear RGB. Angles in degrees; lengths in the scene's
unit. File names are relative to the JSON file's folder and must stay inside it (subfolders allowed;
``..`` that climbs out, absolute paths and links pointing out are refused unless the caller allows
the folder: ``allow_paths=``, ``--allow-path DIR``); only regular files are read, each with a size
limit (:data:`MAX_SCENE_BYTES`, :data:`MAX_OBJ_BYTES`, :data:`MAX_MTL_BYTES`; images through
:func:`colorproc.read_image`), and no message shows a file's content.

``format``
    ``"render3d-scene"`` (optional).

``version``
    ``1`` (optional; others are refused).

``name``
    A string.

``camera``
    An object: ``projection`` ``"perspective"`` (default) or ``"orthographic"``; placement either ``eye``,
    ``target`` (3-vectors) and ``up`` (default ``[0, 1, 0]``), or ``to_world`` (a transform, see
    below; a rotation and translation, camera looking down its -z); ``fov`` full angle, default 45;
    ``fov_axis`` ``"y"`` (default), ``"x"``, ``"smaller"``, ``"larger"``; ``ortho_extent`` full
    view extent for orthographic, default 2; ``near`` default 0.01, ``far`` default 1000;
    ``resolution`` ``[width, height]``, default ``[256, 256]`` (a preference only).

``materials``
    A list of objects (default: one default material), each with ``name``; ``diffuse`` rgb k_d (0.8); ``ambient`` rgb k_a (same as diffuse); ``specular`` rgb k_s
    (0); ``shininess`` n (1); ``reflectance`` rgb (0); ``transmittance`` rgb (0); ``ior`` (1);
    ``emission`` rgb radiance (0); ``texture``, ``bump_map`` image files (none); ``bump_scale`` (1).

``meshes``
    A list of objects, each with geometry from exactly one of

    - ``vertices`` ``[[x, y, z], ...]`` and ``faces`` ``[[i, j, k], ...]`` (0-based, counter-clockwise
      from the front), optional ``normals`` ``[[x, y, z], ...]`` and ``uvs`` ``[[u, v], ...]``
      per vertex;
    - ``obj``: a Wavefront OBJ file (``v``, ``vt``, ``vn``, ``f`` with 1-based or negative indices,
      polygons fanned into triangles, ``usemtl``/``mtllib`` honoured; without ``vn``, shaded flat
      except within smoothing groups ``s``);
    - ``mesh``: a mesh file of any of :data:`MESH_SUFFIXES` (OBJ as ``obj``; PLY, STL, OFF, glTF
      through trimesh, :func:`load_mesh`);
    - ``shape``: ``"rectangle"`` (the unit square [-1, 1]^2 at z = 0 facing +z, Mitsuba's) or
      ``"cube"`` ([-1, 1]^3, faces outward);

    and ``material`` (index or material name; default 0; for an OBJ file without it, its MTL
    materials are appended to the scene's and the file becomes one mesh per ``usemtl`` run),
    ``to_world`` (a transform, default identity), ``name``.

``spheres``
    A list of ``{"center": [x, y, z], "radius": r, "material": ..., "name": ...}``.

``lights``
    A list of objects with ``type``

    - ``"point"``: ``position``, ``color`` rgb (1), ``intensity`` (1), ``k`` (1, the K of 1 / (d + K));
    - ``"directional"``: ``direction`` (travel direction), ``color``, ``intensity``;
    - ``"area"``: ``shape`` ``"rectangle"`` (default; ``to_world`` of the unit square, or
      ``corner``, ``edge1``, ``edge2``; emits towards ``edge1 x edge2`` / the winding normal) or
      ``"sphere"`` (``center``, ``radius``); ``radiance`` rgb (1), ``intensity`` (1), ``one_sided``
      (true), ``material`` (the surface's reflection; default none, black); ``name``.

``ambient``
    rgb ambient intensity I_a (0).

``background``
    rgb (0).

``fog``
    ``{"mode": "linear" | "exponential" | "exponential2", "color": rgb, "start": 0, "end": 100, "density": 0.1}``
    (default none).

A *transform* is a 4 x 4 or 3 x 4 matrix (rows), or a list of steps composed left to right as matrix
products, so the last step acts on points first (Mitsuba's ``T().translate(..).rotate(..)``):
``["translate", [x, y, z]]``, ``["rotate", [ax, ay, az], degrees]`` (right-handed about the axis),
``["scale", s or [sx, sy, sz]]``, ``["matrix", rows]``.

Errors: :class:`render3d.errors.SceneFileError` for files (JSON syntax errors give line and column),
:class:`render3d.errors.SceneError` for content; both name the file and the entry
(``scene.json: meshes[2].faces[17]: ...``).
"""

from __future__ import annotations

import difflib
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from colorproc.errors import ImageFileError
from colorproc.inputs import UNREADABLE, check_regular, read_regular, resolve_inside

from .errors import SceneError, SceneFileError
from .flatten import UNIT_SQUARE_FACES, UNIT_SQUARE_UVS, UNIT_SQUARE_VERTICES
from .scene import (MAX_MAGNITUDE, AreaLight, Camera, DirectionalLight, Fog, Material, Mesh, PointLight, Scene, Sphere,
                    _too_big)

__all__ = ["load_scene", "save_scene", "scene_from_dict", "scene_to_dict", "scene_from_obj", "scene_from_mesh_file",
           "load_obj", "load_mesh", "MESH_SUFFIXES", "transform_matrix",
           "cube_mesh_arrays", "FORMAT", "VERSION", "SCHEMA", "SCHEMA_FILE"]

FORMAT = "render3d-scene"
VERSION = 1

def _load_schema() -> dict:
    from importlib.resources import files

    return json.loads((files("render3d.scenes") / SCHEMA_FILE).read_text(encoding="utf-8"))


#: The JSON Schema of the format (``render3d/scenes/scene.schema.json``, Draft 2020-12): the keys the
#: reader takes come from it; the tests validate the example and bundled scenes with it.
SCHEMA_FILE = "scene.schema.json"
SCHEMA = _load_schema()
_DEFS = SCHEMA["$defs"]
_TOP = tuple(SCHEMA["properties"])
_CAMERA = tuple(_DEFS["camera"]["properties"])
_MATERIAL = tuple(_DEFS["material"]["properties"])
_MESH = tuple(_DEFS["mesh"]["properties"])
_SPHERE = tuple(_DEFS["sphere"]["properties"])
_LIGHTS = {light["properties"]["type"]["const"]: tuple(light["properties"])
           for light in (_DEFS[ref["$ref"].rsplit("/", 1)[1]] for ref in _DEFS["light"]["oneOf"])}
_FOG = tuple(_DEFS["fog"]["properties"])


def _check_keys(d, where: str, allowed, required=()) -> dict:
    if not isinstance(d, dict):
        raise SceneError(where, f"expected an object, got {_json_type(d)}")
    for k in d:
        if k not in allowed:
            near = difflib.get_close_matches(k, allowed, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else f" (known: {', '.join(allowed)})"
            name = k if isinstance(k, str) and k.isprintable() and k else repr(k)
            raise SceneError(f"{where}.{name}" if where else name, f"unknown key{hint}")
    for k in required:
        if k not in d:
            raise SceneError(where, f"missing key {k!r}")
    return d


def _json_type(v) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(v), "a number" if isinstance(v, (int, float)) else type(v).__name__)


def _list(v, where: str) -> list:
    if not isinstance(v, list):
        raise SceneError(where, f"expected a list, got {_json_type(v)}")
    return v


def _build(cls, where: str, **kwargs):
    try:
        return cls(**kwargs)
    except SceneError as e:
        raise e.within(where) from None


# --------------------------------------------------------------------------- transforms


def _rotation(axis, degrees) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    t = math.radians(degrees)
    c, s = math.cos(t), math.sin(t)
    x, y, z = a
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    m = np.eye(4)
    m[:3, :3] = c * np.eye(3) + s * k + (1 - c) * np.outer(a, a)
    return m


def transform_matrix(value, where: str = "to_world") -> np.ndarray:
    """A 4 x 4 matrix from a transform of the JSON format (a matrix or a list of steps)."""
    if isinstance(value, np.ndarray):
        return value
    if isinstance(value, list) and value and all(isinstance(s, list) and s and isinstance(s[0], str) for s in value):
        m = np.eye(4)
        for i, step in enumerate(value):
            w = f"{where}[{i}]"
            op, args = step[0], step[1:]
            try:
                if op == "translate" and len(args) == 1:
                    t = np.eye(4)
                    t[:3, 3] = _vec(args[0], w)
                elif op == "scale" and len(args) == 1:
                    sc = args[0]
                    sv = [sc] * 3 if isinstance(sc, (int, float)) and not isinstance(sc, bool) else sc
                    t = np.diag(list(_vec(sv, w)) + [1.0])
                elif op == "rotate" and len(args) == 2:
                    ax = _vec(args[0], w)
                    if not np.any(ax):
                        raise SceneError(w, "rotation axis is zero")
                    if isinstance(args[1], bool) or not isinstance(args[1], (int, float)):
                        raise SceneError(w, "rotation angle must be a number (degrees)")
                    t = _rotation(ax, args[1])
                elif op == "matrix" and len(args) == 1:
                    t = _matrix_rows(args[0], w)
                else:
                    raise SceneError(w, "expected ['translate', v], ['rotate', axis, degrees], "
                                        "['scale', s], or ['matrix', rows]")
            except (TypeError, ValueError) as e:
                if isinstance(e, SceneError):
                    raise
                raise SceneError(w, str(e)) from None
            with np.errstate(over="ignore", invalid="ignore"):  # the matrix's numbers are checked where it is used
                m = m @ t
        return m
    return _matrix_rows(value, where)


def _matrix_rows(value, where):
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(where, "expected a 4x4 or 3x4 matrix (list of rows) or a list of transform steps") from None
    if a.shape == (3, 4):
        a = np.vstack([a, [0, 0, 0, 1]])
    if a.shape != (4, 4):
        raise SceneError(where, f"expected a 4x4 or 3x4 matrix, got shape {a.shape}")
    return a


def _vec(v, where):
    try:
        a = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(where, f"expected 3 numbers, got {_json_type(v)}") from None
    if a.shape != (3,) or not np.isfinite(a).all():
        raise SceneError(where, f"expected 3 finite numbers, got {v!r}")
    if (np.abs(a) > MAX_MAGNITUDE).any():
        raise SceneError(where, _too_big(float(np.abs(a).max())))
    return a


# --------------------------------------------------------------------------- shapes


def cube_mesh_arrays():
    """Vertices (24, 3), faces (12, 3) and uvs (24, 2) of the cube [-1, 1]^3, faces outward, 4 own
    vertices per side (flat normals)."""
    verts, uvs, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            v = np.cross(n, u)
            base = len(verts)
            for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                verts.append(n + su * u + sv * v)
                uvs.append([(su + 1) / 2, (sv + 1) / 2])
            faces += [[base, base + 1, base + 2], [base + 2, base + 3, base]]
    return np.array(verts), np.array(faces), np.array(uvs)


# --------------------------------------------------------------------------- OBJ / MTL


def _obj_index(tok: str, n: int, where: str) -> int:
    try:
        i = int(tok)
    except ValueError:
        raise SceneError(where, f"bad index {tok!r}") from None
    if i == 0 or i > n or i < -n:
        raise SceneError(where, f"index {i} out of range ({n} defined so far)")
    return i - 1 if i > 0 else n + i


#: The largest files the loaders read (bytes): a JSON scene, an MTL file, an OBJ mesh.
MAX_SCENE_BYTES = 64 << 20
MAX_MTL_BYTES = 16 << 20
MAX_OBJ_BYTES = 2 << 30


def _read_text(path: Path, what: str, where: str, limit: int, label: str | None = None) -> str:
    """A regular file's text (UTF-8), at most ``limit`` bytes (:func:`colorproc.inputs.read_regular`);
    messages name it as ``label`` (default its file name) and never show its content."""
    label = path.name if label is None else label
    try:
        data = read_regular(path, limit, what)
    except ImageFileError as e:
        raise SceneFileError(where, f"{label}: {e.problem}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SceneFileError(where, f"{label}: {what} is not UTF-8 text (byte {e.start})") from None


def _inside(value, base: Path, roots, where: str, what: str) -> Path:
    """A file name a scene file gave, resolved inside the scene's folders (``roots``, default the
    folder ``base``), as a :class:`SceneFileError` naming ``where`` otherwise."""
    try:
        return resolve_inside(value, base, roots, what)
    except ImageFileError as e:
        raise SceneFileError(where, f"{value}: {e.problem}") from None


def load_mtl(path, where: str = "mtllib", *, roots=None, files: list | None = None) -> dict[str, dict]:
    """Material keyword arguments by name from an MTL file (Ka, Kd, Ks, Ns, Ni, Ke, d/Tr, map_Kd,
    bump/map_Bump; paths made absolute). The texture files it names must lie in ``roots`` (default:
    the MTL file's folder); ``files`` collects every file read."""
    path = Path(path)
    text = _read_text(path, "MTL file", where, MAX_MTL_BYTES)
    if files is not None:
        files.append(str(path.resolve()))
    out: dict[str, dict] = {}
    cur = None
    keys = {"ka": "ambient", "kd": "diffuse", "ks": "specular", "ke": "emission"}
    for lineno, line in enumerate(text.splitlines(), 1):
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        w = f"{path.name} line {lineno}"
        key = parts[0].lower()
        try:
            if key == "newmtl":
                cur = out.setdefault(" ".join(parts[1:]), {"name": " ".join(parts[1:])})
            elif cur is None:
                continue
            elif key in keys:
                vals = [float(x) for x in parts[1:4]]
                cur[keys[key]] = vals if len(vals) == 3 else vals[0]
            elif key == "ns":
                cur["shininess"] = float(parts[1])
            elif key == "ni":
                cur["ior"] = float(parts[1])
            elif key in ("d", "tr"):
                opacity = float(parts[1]) if key == "d" else 1.0 - float(parts[1])
                if opacity < 1.0:
                    cur["transmittance"] = 1.0 - opacity
            elif key in ("map_kd", "bump", "map_bump"):
                target = _inside(parts[-1], path.parent, roots, w, "texture")
                cur["texture" if key == "map_kd" else "bump_map"] = str(target)
        except SceneError:
            raise
        except (ValueError, IndexError):
            raise SceneFileError(w, f"malformed {parts[0]!r} statement") from None
    return out


def load_obj(path, where: str = "", *, roots=None, files: list | None = None) -> dict:
    """Parse a Wavefront OBJ file into unique (position, uv, normal) vertices.

    Returns ``{"vertices", "faces", "normals" or None, "uvs" or None, "groups": [(material name or
    None, first face, end face), ...], "materials": {name: Material kwargs}}``. Polygons are fanned
    from their first vertex. Without ``vn`` normals, faces share a vertex only within a smoothing
    group (``s 1``; ``s off`` or none: every face its own corners), so a mesh is shaded smooth where
    its file says so and flat elsewhere (a cube stays a cube). Unsupported statements (``o``, ``g``,
    lines, ...) are ignored.
    The MTL files and textures it names must lie in ``roots`` (default: the OBJ file's folder);
    ``files`` collects every file read.
    """
    path = Path(path)
    text = _read_text(path, "OBJ file", where, MAX_OBJ_BYTES)
    roots = [path.parent] if roots is None else roots
    if files is not None:
        files.append(str(path.resolve()))
    pos, tex, nor = [], [], []
    key_index: dict[tuple, int] = {}
    out_v, out_t, out_n, faces = [], [], [], []
    groups: list[list] = []
    materials: dict[str, dict] = {}
    cur_mtl = None
    smooth = 0  # the smoothing group ("s N"; 0 or "off": none)
    any_t = any_n = False
    for lineno, line in enumerate(text.splitlines(), 1):
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        w = f"{path.name} line {lineno}"
        key = parts[0]
        try:
            if key == "v":
                pos.append([float(x) for x in parts[1:4]])
                if len(pos[-1]) != 3:
                    raise ValueError
            elif key == "vt":
                tex.append([float(x) for x in parts[1:3]] + [0.0] * (2 - len(parts[1:3])))
            elif key == "vn":
                nor.append([float(x) for x in parts[1:4]])
                if len(nor[-1]) != 3:
                    raise ValueError
            elif key == "f":
                if len(parts) < 4:
                    raise SceneFileError(w, "a face needs at least 3 vertices")
                idx = []
                for tok in parts[1:]:
                    sub = tok.split("/")
                    vi = _obj_index(sub[0], len(pos), w)
                    ti = _obj_index(sub[1], len(tex), w) if len(sub) > 1 and sub[1] else -1
                    ni = _obj_index(sub[2], len(nor), w) if len(sub) > 2 and sub[2] else -1
                    any_t |= ti >= 0
                    any_n |= ni >= 0
                    # without normals, a face shares its corners only within a smoothing group, so
                    # that faces outside any group are shaded flat
                    k = (vi, ti, ni) if ni >= 0 else (vi, ti, ni, smooth if smooth else ("face", len(faces)))
                    if k not in key_index:
                        key_index[k] = len(out_v)
                        out_v.append(pos[vi])
                        out_t.append(tex[ti] if ti >= 0 else None)
                        out_n.append(nor[ni] if ni >= 0 else None)
                    idx.append(key_index[k])
                if not groups or groups[-1][0] != cur_mtl:
                    groups.append([cur_mtl, len(faces), len(faces)])
                for j in range(1, len(idx) - 1):
                    faces.append([idx[0], idx[j], idx[j + 1]])
                groups[-1][2] = len(faces)
            elif key == "s":
                smooth = 0 if len(parts) < 2 or parts[1].lower() in ("off", "0") else parts[1]
            elif key == "usemtl":
                cur_mtl = " ".join(parts[1:])
            elif key == "mtllib":
                for name in parts[1:]:
                    mtl = _inside(name, path.parent, roots, w, "MTL file")
                    materials.update(load_mtl(mtl, w, roots=roots, files=files))
        except SceneError as e:
            raise SceneFileError(e.where, e.problem) from None
        except (ValueError, IndexError):
            raise SceneFileError(w, f"malformed {key!r} statement") from None
    if not faces:
        raise SceneFileError(path.name, "no faces")
    if any_t and any(t is None for t in out_t):
        raise SceneFileError(path.name, "some face vertices have texture coordinates and some do not")
    if any_n and any(n is None for n in out_n):
        raise SceneFileError(path.name, "some face vertices have normals and some do not")
    return {
        "vertices": np.array(out_v, dtype=np.float64),
        "faces": np.array(faces, dtype=np.int64),
        "uvs": np.array(out_t, dtype=np.float64) if any_t else None,
        "normals": np.array(out_n, dtype=np.float64) if any_n else None,
        "groups": [tuple(g) for g in groups],
        "materials": materials,
    }


#: Mesh files a scene can name (``mesh``) or be (:func:`scene_from_mesh_file`): Wavefront OBJ by
#: the own parser (line-numbered messages, its MTL materials, the files it names kept in the scene's
#: folder), the others through trimesh (:func:`load_mesh`).
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def load_mesh(path, where: str = "", *, roots=None, files: list | None = None) -> dict:
    """A mesh file (:data:`MESH_SUFFIXES`, by its suffix) as :func:`load_obj` gives it.

    OBJ goes to :func:`load_obj`. PLY, STL, OFF and glTF (``.glb``, or ``.gltf`` with its buffers
    in ``roots``) are read by trimesh from the bytes of a regular file of at most
    :data:`MAX_OBJ_BYTES` (``process=False``: the file's vertices and faces as they are): every
    triangle mesh of the file, placed by its node transform, one group per mesh with its glTF base
    colour as the diffuse colour; point clouds and lines are left out. A mesh whose file gives no
    vertex normals is shaded flat (each face its own corners), as an OBJ file without ``vn``. Texture
    images and vertex colours of these formats are not read."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".obj":
        return load_obj(path, where, roots=roots, files=files)
    if suffix not in MESH_SUFFIXES:
        raise SceneFileError(where or path.name, f"{path.name}: not a mesh file this reader knows "
                             f"({', '.join(MESH_SUFFIXES)})")
    roots = [path.parent] if roots is None else roots
    label = path.name
    named = f"{label}: " if where and where != label else ""  # the file, unless it is the entry itself
    try:
        data = read_regular(path, MAX_OBJ_BYTES, "mesh file")
    except ImageFileError as e:
        raise SceneFileError(where or label, f"{named}{e.problem}") from None
    if files is not None:
        files.append(str(path.resolve()))
    import io

    import trimesh

    resolver = _InsideResolver(path.parent, roots, where or label, files) if suffix == ".gltf" else None
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=suffix[1:], resolver=resolver, process=False,
                              force="scene")
    except SceneError:
        raise
    except Exception as e:  # noqa: BLE001 - a parser's failure on a hostile file, whatever its type
        raise SceneFileError(where or label, f"{named}not a readable {suffix[1:].upper()} mesh "
                             f"({type(e).__name__})") from None
    verts, faces, normals, groups, materials = [], [], [], [], {}
    n = count = 0
    for node in loaded.graph.nodes_geometry:
        transform, name = loaded.graph[node]
        geom = loaded.geometry[name]
        if not isinstance(geom, trimesh.Trimesh) or not len(geom.faces):
            continue
        v = np.asarray(geom.vertices, np.float64) @ transform[:3, :3].T + transform[:3, 3]
        f = np.asarray(geom.faces, np.int64)
        if "vertex_normals" in geom._cache:  # given by the file (trimesh computes them only when asked)
            nv = np.asarray(geom.vertex_normals, np.float64) @ np.linalg.inv(transform[:3, :3])
        else:  # flat: each face its own three corners (their normal its face's where one is needed)
            v, f = v[f.reshape(-1)], np.arange(3 * len(f)).reshape(-1, 3)
            nv = None
        mtl = None
        colour = getattr(getattr(geom.visual, "material", None), "baseColorFactor", None)
        if colour is not None:  # glTF's base colour, linear RGBA, as trimesh keeps it: uint8
            mtl = str(name)
            materials[mtl] = {"name": mtl, "diffuse": (np.asarray(colour, np.float64).reshape(-1)[:3] / 255.0).tolist()}
        groups.append((mtl, count, count + len(f)))
        verts.append(v)
        faces.append(f + n)
        normals.append(nv)
        n, count = n + len(v), count + len(f)
    if not faces:
        raise SceneFileError(where or label, f"{named}no triangles")
    if all(x is None for x in normals):
        normals = None
    else:  # some meshes smooth, some flat: the flat ones' corners take their faces' normals
        normals = np.concatenate([x if x is not None else _face_normals(v, f - f.min())
                                  for x, v, f in zip(normals, verts, faces)])
    return {"vertices": np.concatenate(verts), "faces": np.concatenate(faces), "uvs": None,
            "normals": normals, "groups": groups, "materials": materials}


def _face_normals(vertices, faces) -> np.ndarray:
    """Per-vertex normals of a mesh whose faces do not share corners: each corner its face's."""
    c = vertices[faces]
    cross = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    length = np.linalg.norm(cross, axis=1, keepdims=True)
    unit = np.divide(cross, length, out=np.tile([0.0, 0.0, 1.0], (len(cross), 1)), where=length > 0)
    out = np.zeros_like(vertices)
    out[faces.reshape(-1)] = np.repeat(unit, 3, axis=0)
    return out


class _InsideResolver:
    """The files a glTF file names (its buffers and images), served only from inside the scene's
    folders, as regular files of bounded size (what trimesh's resolvers do, with this project's
    containment)."""

    def __init__(self, base: Path, roots, where: str, files):
        self.base, self.roots, self.where, self.files = base, roots, where, files

    def get(self, name):
        p = _inside(name, self.base, self.roots, self.where, "mesh buffer")
        try:
            data = read_regular(p, MAX_OBJ_BYTES, "mesh buffer")
        except ImageFileError as e:
            raise SceneFileError(self.where, f"{name}: {e.problem}") from None
        if self.files is not None:
            self.files.append(str(Path(p).resolve()))
        return data

    __getitem__ = get

    def get_base(self):
        return str(self.base)

    def keys(self):
        return []

    def write(self, name, data):
        raise SceneFileError(self.where, "a mesh file's reader may not write files")

    def namespaced(self, namespace):
        return _InsideResolver(self.base / namespace, self.roots, self.where, self.files)


# --------------------------------------------------------------------------- dict -> scene


def _material_ref(value, where, names: dict[str, int]):
    if isinstance(value, str):
        if value not in names:
            raise SceneError(where, f"no material named {value!r} (known: {', '.join(names) or 'none'})")
        return names[value]
    if isinstance(value, bool) or not isinstance(value, int):
        raise SceneError(where, f"expected a material index or name, got {_json_type(value)}")
    return value


def _resolve_file(value, where: str, base: Path, roots, what: str) -> str:
    """A file a scene names: inside its folders (:func:`_inside`), a regular readable file."""
    if not isinstance(value, str) or not value:
        raise SceneError(where, f"expected a file name, got {_json_type(value)}")
    p = _inside(value, base, roots, where, what)
    try:
        check_regular(p)
    except ImageFileError:
        raise SceneFileError(where, f"{value}: {what} {UNREADABLE}") from None
    return str(p)


def scene_from_dict(data: dict, base_dir=None, *, degenerate: str = "drop", allow_paths=(),
                    _files: list | None = None) -> Scene:
    """Build a :class:`Scene` from the JSON format (already parsed). File names are resolved against
    ``base_dir`` (default: the working directory) and must lie inside it (subfolders allowed) or in
    one of the folders ``allow_paths``: a scene is data from elsewhere, and what it names stays in its
    folder. ``degenerate``: ``"drop"`` or ``"error"``. The scene's :attr:`Scene.files` lists every file
    read."""
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    roots = [base, *allow_paths]
    files = [] if _files is None else _files
    _check_keys(data, "", _TOP, required=("camera",))
    if "format" in data and data["format"] != FORMAT:
        raise SceneError("format", f"expected {FORMAT!r}, got {data['format']!r}")
    if "version" in data and data["version"] != VERSION:
        raise SceneError("version", f"this reader knows version {VERSION}, got {data['version']!r}")

    cam = _check_keys(data["camera"], "camera", _CAMERA)
    ckw = {k: cam[k] for k in ("projection", "fov", "fov_axis", "ortho_extent", "near", "far") if k in cam}
    if "resolution" in cam:
        ckw["resolution"] = _list(cam["resolution"], "camera.resolution")
    if "to_world" in cam:
        if any(k in cam for k in ("eye", "target", "up")):
            raise SceneError("camera", "give either to_world or eye/target/up, not both")
        ckw["to_world"] = transform_matrix(cam["to_world"], "camera.to_world")
    elif "eye" in cam and "target" in cam:
        from .camera import look_at

        ckw["to_world"] = look_at(_vec(cam["eye"], "camera.eye"), _vec(cam["target"], "camera.target"),
                                  _vec(cam.get("up", [0, 1, 0]), "camera.up"))
    else:
        raise SceneError("camera", "missing placement: give eye and target (and up), or to_world")
    camera = _build(Camera, "camera", **ckw)

    materials, names = [], {}
    for i, m in enumerate(_list(data.get("materials", []), "materials")):
        w = f"materials[{i}]"
        _check_keys(m, w, _MATERIAL)
        kw = dict(m)
        for k in ("texture", "bump_map"):
            if kw.get(k) is not None:
                kw[k] = _resolve_file(kw[k], f"{w}.{k}", base, roots, "image file")
                files.append(kw[k])
        materials.append(_build(Material, w, **kw))
        if materials[-1].name:
            names.setdefault(materials[-1].name, i)
    if not materials:
        materials.append(Material())

    meshes = []
    for i, m in enumerate(_list(data.get("meshes", []), "meshes")):
        w = f"meshes[{i}]"
        _check_keys(m, w, _MESH)
        sources = [k for k in ("vertices", "obj", "mesh", "shape") if k in m]
        if len(sources) != 1:
            raise SceneError(w, "give exactly one of vertices/faces, obj, mesh or shape"
                             + (f" (got {', '.join(sources)})" if sources else ""))
        if "faces" in m and "vertices" not in m:
            raise SceneError(w, "faces given without vertices")
        to_world = transform_matrix(m["to_world"], f"{w}.to_world") if "to_world" in m else None
        name = m.get("name", "")
        mat = _material_ref(m["material"], f"{w}.material", names) if "material" in m else None
        if "vertices" in m:
            if "faces" not in m:
                raise SceneError(w, "missing key 'faces'")
            meshes.append(_build(Mesh, w, vertices=m["vertices"], faces=m["faces"], normals=m.get("normals"),
                                 uvs=m.get("uvs"), material=0 if mat is None else mat, to_world=to_world,
                                 name=name, degenerate=degenerate))
            continue
        for k in ("normals", "uvs", "faces"):
            if k in m:
                raise SceneError(f"{w}.{k}", f"only with inline vertices, not with {sources[0]}")
        if "shape" in m:
            if m["shape"] == "rectangle":
                v, f, uv = UNIT_SQUARE_VERTICES, UNIT_SQUARE_FACES, UNIT_SQUARE_UVS
            elif m["shape"] == "cube":
                v, f, uv = cube_mesh_arrays()
            else:
                raise SceneError(f"{w}.shape", f"expected 'rectangle' or 'cube', got {m['shape']!r}")
            meshes.append(_build(Mesh, w, vertices=v, faces=f, uvs=uv, material=0 if mat is None else mat,
                                 to_world=to_world, name=name or m["shape"], degenerate=degenerate))
            continue
        key = sources[0]
        obj_path = _resolve_file(m[key], f"{w}.{key}", base, roots, "mesh file")
        try:
            read = load_obj if key == "obj" else load_mesh
            obj = read(obj_path, roots=roots, files=files)
        except SceneError as e:
            raise type(e)(f"{w}.{key} ({e.where})" if e.where else f"{w}.{key}", e.problem) from None
        label = name or Path(obj_path).name
        runs = [(None, 0, len(obj["faces"]))] if mat is not None else obj["groups"]
        for mname, a, b in runs:
            if mat is not None:
                k = mat
            elif mname is None:
                k = 0
            elif mname in obj["materials"]:
                key = f"{Path(obj_path).name}:{mname}"
                if key not in names:
                    materials.append(_build(Material, f"{w}.obj material {mname!r}",
                                            **{**obj["materials"][mname], "name": key}))
                    names[key] = len(materials) - 1
                k = names[key]
            elif mname in names:
                k = names[mname]
            else:
                raise SceneError(f"{w}.obj", f"usemtl {mname!r}: no such material in its MTL files or the scene")
            used = np.unique(obj["faces"][a:b])
            remap = np.full(len(obj["vertices"]), -1)
            remap[used] = np.arange(len(used))
            meshes.append(_build(
                Mesh, w, vertices=obj["vertices"][used], faces=remap[obj["faces"][a:b]],
                normals=None if obj["normals"] is None else obj["normals"][used],
                uvs=None if obj["uvs"] is None else obj["uvs"][used], material=k, to_world=to_world,
                name=label if len(runs) == 1 else f"{label}:{mname}", degenerate=degenerate))

    spheres = []
    for i, s in enumerate(_list(data.get("spheres", []), "spheres")):
        w = f"spheres[{i}]"
        _check_keys(s, w, _SPHERE, required=("center", "radius"))
        kw = dict(s)
        if "material" in kw:
            kw["material"] = _material_ref(kw["material"], f"{w}.material", names)
        spheres.append(_build(Sphere, w, **kw))

    lights = []
    for i, l in enumerate(_list(data.get("lights", []), "lights")):
        w = f"lights[{i}]"
        if not isinstance(l, dict):
            raise SceneError(w, f"expected an object, got {_json_type(l)}")
        kind = l.get("type")
        if not isinstance(kind, str) or kind not in _LIGHTS:
            raise SceneError(f"{w}.type", f"expected one of {', '.join(map(repr, _LIGHTS))}, got {kind!r}")
        _check_keys(l, w, _LIGHTS[kind])
        kw = {k: v for k, v in l.items() if k != "type"}
        if kind == "point":
            if "position" not in kw:
                raise SceneError(w, "missing key 'position'")
            lights.append(_build(PointLight, w, **kw))
        elif kind == "directional":
            if "direction" not in kw:
                raise SceneError(w, "missing key 'direction'")
            lights.append(_build(DirectionalLight, w, **kw))
        else:
            if "material" in kw:
                kw["material"] = _material_ref(kw["material"], f"{w}.material", names)
            edges = [k for k in ("corner", "edge1", "edge2") if k in kw]
            if edges:
                if len(edges) != 3 or "to_world" in kw:
                    raise SceneError(w, "give to_world, or all of corner, edge1 and edge2")
                c, e1, e2 = (_vec(kw.pop(k), f"{w}.{k}") for k in ("corner", "edge1", "edge2"))
                if kw.get("shape", "rectangle") != "rectangle":
                    raise SceneError(w, "corner/edge1/edge2 only for shape 'rectangle'")
                if np.linalg.norm(np.cross(e1, e2)) == 0:
                    raise SceneError(f"{w}.edge2", "edges are parallel (zero area)")
                try:
                    lights.append(AreaLight.rectangle(c, e1, e2, **kw))
                except SceneError as e:
                    raise e.within(w) from None
                continue
            if "to_world" in kw:
                kw["to_world"] = transform_matrix(kw["to_world"], f"{w}.to_world")
            lights.append(_build(AreaLight, w, **kw))

    fog = None
    if data.get("fog") is not None:
        _check_keys(data["fog"], "fog", _FOG)
        fog = _build(Fog, "fog", **data["fog"])
    return _build(Scene, "", camera=camera, meshes=meshes, spheres=spheres, materials=materials,
                  lights=lights, ambient=data.get("ambient", 0.0), background=data.get("background", 0.0),
                  fog=fog, name=data.get("name", ""), files=tuple(files))


def _parse_json(text: str, path: str):
    """JSON ``text`` of the file ``path``, with a :class:`SceneFileError` naming it for what the JSON
    parser refuses: syntax (line and column), a number with too many digits, nesting too deep."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneFileError("", f"JSON syntax error at line {e.lineno} column {e.colno}: {e.msg}", path) from None
    except ValueError:  # Python's limit on the digits of an integer
        raise SceneFileError("", f"an integer of more than {sys.get_int_max_str_digits()} digits "
                             "(a scene's numbers need a few)", path) from None
    except RecursionError:
        raise SceneFileError("", "lists or objects nested too deep (a scene needs a few levels)", path) from None


def load_scene(path, *, degenerate: str = "drop", allow_paths=()) -> Scene:
    """Read a JSON scene file (format in the module docstring; a regular file of at most
    :data:`MAX_SCENE_BYTES`). The files it names are relative to it and must lie in its folder or a
    subfolder, or in one of the folders ``allow_paths``."""
    path = Path(path)
    if not os.path.lexists(path):  # the file the caller named (what it names gets one message for all)
        raise SceneFileError("", "scene file not found", str(path))
    try:
        text = read_regular(path, MAX_SCENE_BYTES, "scene file").decode("utf-8")
    except ImageFileError as e:
        raise SceneFileError("", e.problem, str(path)) from None
    except UnicodeDecodeError as e:
        raise SceneFileError("", f"scene file is not UTF-8 text (byte {e.start})", str(path)) from None
    data = _parse_json(text, str(path))
    try:
        return scene_from_dict(data, path.parent, degenerate=degenerate, allow_paths=allow_paths,
                               _files=[str(path.resolve())])
    except SceneError as e:
        raise e.in_file(path.name) from None


# --------------------------------------------------------------------------- scene -> dict


def _rgb_out(a):
    a = [float(x) for x in a]
    return a[0] if a[0] == a[1] == a[2] else a


def _matrix_out(m):
    return [[float(x) for x in row] for row in np.asarray(m)[:3]]


def _path_out(p, base):
    if p is None or base is None:
        return p
    try:
        return os.path.relpath(p, base)
    except ValueError:
        return p


def scene_to_dict(scene: Scene, base_dir=None) -> dict:
    """The JSON format of ``scene`` (inline meshes, matrices as 3 x 4 rows, floats exact); file
    names made relative to ``base_dir`` when given. ``scene_from_dict`` of it rebuilds the scene."""
    c = scene.camera
    out = {"format": FORMAT, "version": VERSION}
    if scene.name:
        out["name"] = scene.name
    out["camera"] = {"projection": c.projection, "to_world": _matrix_out(c.to_world), "fov": c.fov,
                     "fov_axis": c.fov_axis, "ortho_extent": c.ortho_extent, "near": c.near, "far": c.far,
                     "resolution": list(c.resolution)}
    mats = []
    for m in scene.materials:
        d = {"name": m.name} if m.name else {}
        for k in ("diffuse", "ambient", "specular", "reflectance", "transmittance", "emission"):
            d[k] = _rgb_out(getattr(m, k))
        d.update(shininess=m.shininess, ior=m.ior, bump_scale=m.bump_scale)
        for k in ("texture", "bump_map"):
            if getattr(m, k) is not None:
                d[k] = _path_out(getattr(m, k), base_dir)
        mats.append(d)
    out["materials"] = mats
    meshes = []
    for m in scene.meshes:
        d = {"name": m.name} if m.name else {}
        d["vertices"] = m.vertices.tolist()
        d["faces"] = m.faces.tolist()
        if m.normals is not None:
            d["normals"] = m.normals.tolist()
        if m.uvs is not None:
            d["uvs"] = m.uvs.tolist()
        d["material"] = m.material
        d["to_world"] = _matrix_out(m.to_world)
        meshes.append(d)
    out["meshes"] = meshes
    out["spheres"] = [{**({"name": s.name} if s.name else {}), "center": s.center.tolist(), "radius": s.radius,
                       "material": s.material} for s in scene.spheres]
    lights = []
    for l in scene.lights:
        d = {"name": l.name} if l.name else {}
        if isinstance(l, PointLight):
            d.update(type="point", position=l.position.tolist(), color=_rgb_out(l.color), intensity=l.intensity, k=l.k)
        elif isinstance(l, DirectionalLight):
            d.update(type="directional", direction=l.direction.tolist(), color=_rgb_out(l.color),
                     intensity=l.intensity)
        else:
            d.update(type="area", shape=l.shape)
            if l.shape == "rectangle":
                d["to_world"] = _matrix_out(l.to_world)
            else:
                d.update(center=l.center.tolist(), radius=l.radius)
            d.update(radiance=_rgb_out(l.radiance), intensity=l.intensity, one_sided=l.one_sided)
            if l.material is not None:
                d["material"] = l.material
        lights.append(d)
    out["lights"] = lights
    out["ambient"] = _rgb_out(scene.ambient)
    out["background"] = _rgb_out(scene.background)
    if scene.fog is not None:
        f = scene.fog
        out["fog"] = {"mode": f.mode, "color": _rgb_out(f.color), "start": f.start, "end": f.end, "density": f.density}
    return out


def save_scene(scene: Scene, path) -> None:
    """Write ``scene`` as a JSON scene file (meshes inline; image paths relative to the file)."""
    path = Path(path)
    data = scene_to_dict(scene, base_dir=path.parent.resolve())
    try:
        path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    except OSError as e:
        raise SceneFileError("", f"cannot write: {e}", str(path)) from None


# --------------------------------------------------------------------------- any scene input


def scene_from_mesh_file(path, *, degenerate: str = "drop", allow_paths=()) -> Scene:
    """A scene around one mesh file (:data:`MESH_SUFFIXES`: :func:`load_mesh`): its meshes (and
    materials), a perspective camera framing their bounding sphere from the front-right-above (+x,
    +y, +z side; 40 degrees across the smaller image side, the sphere filling 90 % of it), a point
    light at the camera's upper left, a weak directional fill and ambient 0.1 (the syllabus'
    model), dark background."""
    path = Path(path)
    key = "obj" if path.suffix.lower() == ".obj" else "mesh"
    mesh = load_mesh(path, path.name, roots=[path.parent, *allow_paths])
    v = mesh["vertices"]
    if not np.all(np.isfinite(v)):
        raise SceneFileError(path.name, "vertex coordinates contain NaN or infinity")
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-12)
    fov = 40.0
    dist = radius / math.sin(math.radians(fov) / 2) / 0.9
    view = np.array([0.45, 0.35, 1.0]) / np.linalg.norm([0.45, 0.35, 1.0])
    eye = centre + dist * view
    data = {
        "camera": {"eye": eye.tolist(), "target": centre.tolist(), "fov": fov, "fov_axis": "smaller",
                   "near": max(dist - 1.5 * radius, dist * 1e-3), "far": dist + 1.5 * radius},
        "meshes": [{key: path.name, "name": path.stem}],
        "lights": [
            {"type": "point", "position": (eye + dist * np.array([-0.5, 0.6, 0.0])).tolist(),
             "intensity": dist + 1.0, "k": 1.0, "name": "key"},
            {"type": "directional", "direction": (-view).tolist(), "intensity": 0.25, "name": "fill"},
        ],
        "ambient": 0.1,
        "background": 0.02,
        "name": path.stem,
    }
    try:
        return scene_from_dict(data, path.parent, degenerate=degenerate, allow_paths=allow_paths)
    except SceneError as e:
        raise e.in_file(path.name) from None


#: A scene around one Wavefront OBJ file (:func:`scene_from_mesh_file`, which takes every mesh format).
scene_from_obj = scene_from_mesh_file
