"""The scene model of :mod:`render3d`: plain, immutable data, validated on construction.

A :class:`Scene` holds a :class:`Camera`, triangle :class:`Mesh` es, analytic :class:`Sphere` s,
:class:`Material` s (referred to by index) and lights (:class:`PointLight`, :class:`DirectionalLight`,
:class:`AreaLight`), an ambient intensity, a background colour and optional :class:`Fog`. Before
rendering it is flattened into arrays by :func:`render3d.flatten.flatten`.

Conventions
-----------
- Right-handed world coordinates, no fixed unit (the bundled scenes use metres). Angles in degrees.
- Colours are linear RGB triples (a scalar means grey). Renders are linear RGB float32.
- A ``to_world`` matrix is a 4 x 4 affine matrix (the last row ``0 0 0 1``; a 3 x 4 matrix is
  completed) applied to column vectors: ``p_world = M @ [x, y, z, 1]``. It must be invertible.
- Arrays are stored as read-only float64 (coordinates) and int64 (indices) copies.
- Errors raise :class:`render3d.errors.SceneError` naming the entry (``faces[17]: ...``); the
  loader nests the names into the file's path notation (``meshes[2].faces[17]: ...``).

Degenerate triangles
--------------------
A triangle is degenerate when it repeats a vertex index or when its area is zero up to rounding: the
sine of its angle at the first vertex is below ``1e-10`` (``|e1 x e2| <= 1e-10 |e1| |e2|``, which also
covers zero-length edges). By default (``Mesh(..., degenerate="drop")``) such faces are dropped: the
mesh keeps the others in their order, ``Mesh.dropped_faces`` lists the original indices of the dropped
ones and :class:`Scene` emits one :class:`render3d.errors.SceneWarning` counting them per mesh.
``degenerate="error"`` raises instead, naming the first such face. Face indices (and hence primitive
ids) refer to the kept faces.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from colorproc.checks import choice_error

from .errors import SceneError, SceneWarning

__all__ = [
    "Camera",
    "Material",
    "Mesh",
    "Sphere",
    "PointLight",
    "DirectionalLight",
    "AreaLight",
    "Fog",
    "Scene",
    "Light",
    "DEGENERATE_SINE",
]

#: Faces with ``|e1 x e2| <= DEGENERATE_SINE * |e1| * |e2|`` count as zero-area.
DEGENERATE_SINE = 1e-10
#: The largest magnitude of any number of a scene, and of any world-space coordinate: beyond it the
#: renderers' squared distances and ray offsets lose all precision (and overflow near 1e154).
MAX_MAGNITUDE = 1e12

PROJECTIONS = ("perspective", "orthographic")
FOV_AXES = ("y", "x", "smaller", "larger")
FOG_MODES = ("linear", "exponential", "exponential2")


# --------------------------------------------------------------------------- validation helpers


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _float_array(value, where: str, shape: tuple) -> np.ndarray:
    """A finite float64 copy of ``value`` with ``shape`` (``None`` entries match any length)."""
    if isinstance(value, (str, bytes)) or value is None:
        raise SceneError(where, f"expected numbers of shape {_shape_text(shape)}, got {type(value).__name__}")
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(where, f"expected numbers of shape {_shape_text(shape)}, got {_describe(value)}") from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        raise SceneError(where, f"expected shape {_shape_text(shape)}, got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        sub = "".join(f"[{i}]" for i in idx[: max(len(shape) - 1, 0)]) if len(shape) > 1 else f"[{idx[0]}]" if idx else ""
        raise SceneError(where + sub, f"not finite ({a[idx]})")
    big = np.abs(a) > MAX_MAGNITUDE
    if big.any():
        idx = tuple(int(i) for i in np.argwhere(big)[0])
        sub = "".join(f"[{i}]" for i in idx[: max(len(shape) - 1, 0)]) if len(shape) > 1 else f"[{idx[0]}]" if idx else ""
        raise SceneError(where + sub, _too_big(a[idx]))
    return _frozen(a)


def _too_big(value) -> str:
    return (f"{float(value):.3g} is beyond +-{MAX_MAGNITUDE:.0e}, where floating point loses the scene's "
            "detail; rescale the scene")


def _shape_text(shape) -> str:
    return "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _describe(value) -> str:
    return type(value).__name__ if not hasattr(value, "shape") else f"array of shape {value.shape}"


def _number(value, where: str, *, minimum=None, exclusive=False, integer=False) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (Real, np.number)):
        raise SceneError(where, f"expected {'an integer' if integer else 'a number'}, got {type(value).__name__}")
    if integer:
        if int(value) != value:
            raise SceneError(where, f"expected an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(where, f"not finite ({value})")
    if abs(value) > MAX_MAGNITUDE:
        raise SceneError(where, _too_big(value))
    if minimum is not None and (value <= minimum if exclusive else value < minimum):
        raise SceneError(where, f"must be {'>' if exclusive else '>='} {minimum}, got {value}")
    return value


def _rgb(value, where: str, *, nonnegative=True) -> np.ndarray:
    if isinstance(value, (Real, np.number)) and not isinstance(value, bool):
        value = [value] * 3
    a = _float_array(value, where, (3,))
    if nonnegative and (a < 0).any():
        raise SceneError(where, f"colour components must be >= 0, got {a.tolist()}")
    return a


def _vec3(value, where: str) -> np.ndarray:
    return _float_array(value, where, (3,))


def _choice(value, where: str, options) -> str:
    if value not in options:  # a scene file spells them exactly; the message is the one checker's
        raise SceneError(where, str(choice_error(where, value, options)).removeprefix(f"{where}: "))
    return value


def _matrix(value, where: str) -> np.ndarray:
    """An invertible affine 4 x 4 matrix from a 4 x 4 or 3 x 4 array."""
    if value is None:
        return _frozen(np.eye(4))
    a = np.asarray(value, dtype=object) if not isinstance(value, np.ndarray) else value
    shape = np.shape(a)
    if shape == (3, 4):
        m = _float_array(value, where, (3, 4))
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    else:
        m = np.array(_float_array(value, where, (4, 4)))
        if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
            raise SceneError(where, f"last row must be [0, 0, 0, 1] (affine), got {m[3].tolist()}")
    det = float(np.linalg.det(m[:3, :3]))
    scale = float(np.prod(np.linalg.norm(m[:3, :3], axis=0)))
    if scale == 0.0 or abs(det) <= 1e-12 * scale:
        raise SceneError(where, "matrix is singular (not invertible)")
    return _frozen(m)


def _index(value, where: str) -> int:
    return _number(value, where, minimum=0, integer=True)


def _name(value, where: str) -> str:
    if not isinstance(value, str):
        raise SceneError(where, f"expected a string, got {type(value).__name__}")
    return value


def _optional_path(value, where: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise SceneError(where, f"expected a file name, got {value!r}")
    return value


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole (``"perspective"``) or ``"orthographic"`` camera.

    ``to_world`` is the camera-to-world matrix: its columns are the camera's right, up and backward
    axes (it looks down its own -z, OpenGL's convention) and its position; its 3 x 3 part must be a
    rotation (orthonormal, determinant +1). :meth:`look_at` builds one. Image right is camera +x,
    image up is camera +y.

    ``fov`` is the *full* angle in degrees across the axis ``fov_axis`` of the image: ``"y"``
    (vertical), ``"x"`` (horizontal), ``"smaller"`` or ``"larger"`` (whichever image side is smaller /
    larger, Mitsuba's ``fov_axis``). For an orthographic camera ``ortho_extent`` is the full extent
    of the view (world units) across that same axis, and ``fov`` is unused. ``near`` and ``far`` are
    the clipping distances along the view axis (``0 < near < far``). ``resolution`` (width, height)
    is only the scene's preferred image size; renders take their own size.
    """

    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    projection: str = "perspective"
    fov: float = 45.0
    fov_axis: str = "y"
    ortho_extent: float = 2.0
    near: float = 0.01
    far: float = 1000.0
    resolution: tuple = (256, 256)

    def __post_init__(self):
        m = _matrix(self.to_world, "to_world")
        r = m[:3, :3]
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise SceneError("to_world", "the 3x3 part must be a rotation (orthonormal, determinant +1)")
        _set(self, "to_world", m)
        _set(self, "projection", _choice(self.projection, "projection", PROJECTIONS))
        _set(self, "fov_axis", _choice(self.fov_axis, "fov_axis", FOV_AXES))
        fov = _number(self.fov, "fov", minimum=0, exclusive=True)
        if fov >= 180:
            raise SceneError("fov", f"must be < 180 degrees, got {fov}")
        _set(self, "fov", fov)
        _set(self, "ortho_extent", _number(self.ortho_extent, "ortho_extent", minimum=0, exclusive=True))
        near = _number(self.near, "near", minimum=0, exclusive=True)
        far = _number(self.far, "far", minimum=0, exclusive=True)
        if far <= near:
            raise SceneError("far", f"must exceed near ({near}), got {far}")
        _set(self, "near", near)
        _set(self, "far", far)
        res = self.resolution
        if not isinstance(res, (tuple, list)) or len(res) != 2:
            raise SceneError("resolution", f"expected [width, height], got {res!r}")
        _set(self, "resolution", (_number(res[0], "resolution[0]", minimum=1, integer=True),
                                  _number(res[1], "resolution[1]", minimum=1, integer=True)))

    @classmethod
    def look_at(cls, eye, target, up=(0.0, 1.0, 0.0), **kwargs) -> "Camera":
        """A camera at ``eye`` looking at ``target`` with ``up`` towards image up."""
        from .camera import look_at

        return cls(to_world=look_at(eye, target, up), **kwargs)

    @property
    def eye(self) -> np.ndarray:
        """The camera position in world space."""
        return self.to_world[:3, 3]

    @property
    def forward(self) -> np.ndarray:
        """The unit viewing direction in world space (camera -z)."""
        return -self.to_world[:3, 2]


# --------------------------------------------------------------------------- materials


@dataclass(frozen=True, eq=False)
class Material:
    """Surface properties, for the syllabus' illumination model and the ray tracer / radiosity.

    ``ambient`` (k_a), ``diffuse`` (k_d), ``specular`` (k_s): RGB coefficients in [0, inf) (a scalar
    means grey; ``ambient=None`` means the same as ``diffuse``). ``shininess``: the Phong exponent n.
    ``reflectance`` and ``transmittance``: RGB weights of the mirror and refracted rays (ray tracer);
    ``ior``: index of refraction of the inside. ``emission``: emitted radiance (linear RGB, per
    steradian and unit area, radiosity and ray tracer). ``texture``: an image file whose colour
    multiplies ``diffuse`` (addressed by the mesh's uv); ``bump_map``: a grey height map, heights
    scaled by ``bump_scale`` (world units per unit of map value). File names are relative to the
    scene file when loaded from one (the loader stores them resolved).
    """

    diffuse: object = 0.8
    ambient: object = None
    specular: object = 0.0
    shininess: float = 1.0
    reflectance: object = 0.0
    transmittance: object = 0.0
    ior: float = 1.0
    emission: object = 0.0
    texture: str | None = None
    bump_map: str | None = None
    bump_scale: float = 1.0
    name: str = ""

    def __post_init__(self):
        _set(self, "diffuse", _rgb(self.diffuse, "diffuse"))
        _set(self, "ambient", self.diffuse if self.ambient is None else _rgb(self.ambient, "ambient"))
        _set(self, "specular", _rgb(self.specular, "specular"))
        _set(self, "shininess", _number(self.shininess, "shininess", minimum=0))
        _set(self, "reflectance", _rgb(self.reflectance, "reflectance"))
        _set(self, "transmittance", _rgb(self.transmittance, "transmittance"))
        _set(self, "ior", _number(self.ior, "ior", minimum=0, exclusive=True))
        _set(self, "emission", _rgb(self.emission, "emission"))
        _set(self, "texture", _optional_path(self.texture, "texture"))
        _set(self, "bump_map", _optional_path(self.bump_map, "bump_map"))
        _set(self, "bump_scale", _number(self.bump_scale, "bump_scale"))
        _set(self, "name", _name(self.name, "name"))


# --------------------------------------------------------------------------- geometry


def degenerate_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Boolean mask of the zero-area faces (see the module docstring for the rule)."""
    if len(faces) == 0:
        return np.zeros(0, dtype=bool)
    p = vertices[faces]
    e1 = p[:, 1] - p[:, 0]
    e2 = p[:, 2] - p[:, 0]
    cross = np.linalg.norm(np.cross(e1, e2), axis=1)
    bound = DEGENERATE_SINE * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    return repeated | (cross <= bound)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: ``vertices`` (V, 3), ``faces`` (F, 3) vertex indices, counter-clockwise seen
    from the front (the winding normal ``(v1 - v0) x (v2 - v0)`` points out of a closed mesh).

    Optional per-vertex ``normals`` (V, 3) (need not be unit; renormalised when flattened) and
    ``uvs`` (V, 2). ``material`` indexes ``Scene.materials``. ``to_world``: object-to-world matrix.
    ``degenerate``: ``"drop"`` (default) or ``"error"``, see the module docstring.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    material: int = 0
    to_world: np.ndarray | None = None
    name: str = ""
    degenerate: str = "drop"
    dropped_faces: np.ndarray = field(default=None, repr=False)

    def __post_init__(self):
        v = _float_array(self.vertices, "vertices", (None, 3))
        if len(v) < 3:
            raise SceneError("vertices", f"a mesh needs at least 3 vertices, got {len(v)}")
        f = self.faces
        if isinstance(f, (str, bytes)) or f is None:
            raise SceneError("faces", f"expected integers of shape (n, 3), got {type(f).__name__}")
        try:
            fa = np.array(f)
        except (TypeError, ValueError):
            raise SceneError("faces", "expected integers of shape (n, 3)") from None
        if fa.size == 0:
            raise SceneError("faces", "a mesh needs at least one face")
        if fa.ndim != 2 or fa.shape[1] != 3:
            raise SceneError("faces", f"expected shape (n, 3), got {fa.shape}")
        if fa.dtype.kind == "f":
            bad = ~np.isfinite(fa) | (fa != np.round(fa))
            if bad.any():
                raise SceneError(f"faces[{int(np.argwhere(bad)[0][0])}]", "vertex indices must be integers")
        elif fa.dtype.kind not in "iu":
            raise SceneError("faces", f"expected integers, got dtype {fa.dtype}")
        if fa.dtype.kind == "f" or fa.dtype == np.uint64:  # beyond int64 (9.2e18) only as an index out of range
            huge = np.abs(fa.astype(np.float64)) >= len(v)
            if huge.any():
                i, j = (int(k) for k in np.argwhere(huge)[0])
                raise SceneError(f"faces[{i}]", f"vertex index {fa[i, j]:.0f} out of range (mesh has {len(v)} vertices)")
        fa = fa.astype(np.int64)
        out = (fa < 0) | (fa >= len(v))
        if out.any():
            i, j = (int(k) for k in np.argwhere(out)[0])
            raise SceneError(f"faces[{i}]", f"vertex index {fa[i, j]} out of range (mesh has {len(v)} vertices)")
        normals = None if self.normals is None else _float_array(self.normals, "normals", (len(v), 3))
        if normals is not None:
            zero = np.linalg.norm(normals, axis=1) == 0
            if zero.any():
                raise SceneError(f"normals[{int(np.argmax(zero))}]", "zero-length normal")
        uvs = None if self.uvs is None else _float_array(self.uvs, "uvs", (len(v), 2))
        mode = _choice(self.degenerate, "degenerate", ("drop", "error"))
        bad = degenerate_faces(v, fa)
        if bad.any():
            first = int(np.argmax(bad))
            if mode == "error":
                raise SceneError(f"faces[{first}]", f"degenerate triangle {fa[first].tolist()} (zero area)")
            if bad.all():
                raise SceneError("faces", f"all {len(fa)} triangles are degenerate (zero area)")
        _set(self, "vertices", v)
        _set(self, "faces", _frozen(fa[~bad].copy()))
        _set(self, "dropped_faces", _frozen(np.flatnonzero(bad)))
        _set(self, "normals", normals)
        _set(self, "uvs", uvs)
        _set(self, "material", _index(self.material, "material"))
        _set(self, "to_world", _matrix(self.to_world, "to_world"))
        _set(self, "name", _name(self.name, "name"))

    @property
    def n_triangles(self) -> int:
        return len(self.faces)


@dataclass(frozen=True, eq=False)
class Sphere:
    """An analytic sphere of ``radius`` > 0 around ``center`` (world space)."""

    center: np.ndarray
    radius: float
    material: int = 0
    name: str = ""

    def __post_init__(self):
        _set(self, "center", _vec3(self.center, "center"))
        _set(self, "radius", _number(self.radius, "radius", minimum=0, exclusive=True))
        _set(self, "material", _index(self.material, "material"))
        _set(self, "name", _name(self.name, "name"))


# --------------------------------------------------------------------------- lights


@dataclass(frozen=True, eq=False)
class PointLight:
    """A point light at ``position`` emitting ``intensity * color`` (the syllabus' I_l; a radiant
    intensity per steradian in the radiometric integrators). ``k``: the syllabus' constant K in the
    attenuation ``1 / (d + K)`` of the empirical model (so that it stays finite at d = 0)."""

    position: np.ndarray
    color: object = 1.0
    intensity: float = 1.0
    k: float = 1.0
    name: str = ""

    def __post_init__(self):
        _set(self, "position", _vec3(self.position, "position"))
        _set(self, "color", _rgb(self.color, "color"))
        _set(self, "intensity", _number(self.intensity, "intensity", minimum=0))
        _set(self, "k", _number(self.k, "k", minimum=0))
        _set(self, "name", _name(self.name, "name"))

    @property
    def rgb(self) -> np.ndarray:
        return self.color * self.intensity


@dataclass(frozen=True, eq=False)
class DirectionalLight:
    """A parallel light travelling along ``direction`` (from the light towards the scene; need not be
    unit, stored normalised) with ``intensity * color`` (irradiance on a surface facing it)."""

    direction: np.ndarray
    color: object = 1.0
    intensity: float = 1.0
    name: str = ""

    def __post_init__(self):
        d = _vec3(self.direction, "direction")
        n = float(np.linalg.norm(d))
        if n == 0.0:
            raise SceneError("direction", "zero-length direction")
        _set(self, "direction", _frozen(d / n))
        _set(self, "color", _rgb(self.color, "color"))
        _set(self, "intensity", _number(self.intensity, "intensity", minimum=0))
        _set(self, "name", _name(self.name, "name"))

    @property
    def rgb(self) -> np.ndarray:
        return self.color * self.intensity


@dataclass(frozen=True, eq=False)
class AreaLight:
    """A distributed light: a ``"rectangle"`` or a ``"sphere"`` emitting radiance
    ``radiance * intensity`` (linear RGB) from every point of its surface.

    Rectangle: the unit square [-1, 1]^2 of the z = 0 plane under ``to_world`` (Mitsuba's
    ``rectangle``); :meth:`rectangle` builds it from a corner and two edges. It emits on the side of
    its winding normal ``M[:, 0] x M[:, 1]`` (local +z when ``to_world`` does not mirror), and from
    both sides unless ``one_sided``. Sphere: ``center``, ``radius``, emitting outwards (``one_sided``
    means only outwards; the inside is dark). The light is also geometry: its surface takes part in
    visibility with ``material`` (an index into ``Scene.materials``, or ``None`` for a black
    non-reflecting surface), so a camera sees it.
    """

    shape: str = "rectangle"
    to_world: np.ndarray | None = None
    center: np.ndarray | None = None
    radius: float | None = None
    radiance: object = 1.0
    intensity: float = 1.0
    one_sided: bool = True
    material: int | None = None
    name: str = ""

    def __post_init__(self):
        shape = _choice(self.shape, "shape", ("rectangle", "sphere"))
        if shape == "rectangle":
            if self.center is not None or self.radius is not None:
                raise SceneError("center" if self.center is not None else "radius", "only for shape 'sphere'")
            _set(self, "to_world", _matrix(self.to_world, "to_world"))
        else:
            if self.to_world is not None:
                raise SceneError("to_world", "only for shape 'rectangle'")
            if self.center is None or self.radius is None:
                raise SceneError("center" if self.center is None else "radius", "required for shape 'sphere'")
            _set(self, "center", _vec3(self.center, "center"))
            _set(self, "radius", _number(self.radius, "radius", minimum=0, exclusive=True))
        _set(self, "radiance", _rgb(self.radiance, "radiance"))
        _set(self, "intensity", _number(self.intensity, "intensity", minimum=0))
        if not isinstance(self.one_sided, (bool, np.bool_)):
            raise SceneError("one_sided", f"expected true or false, got {self.one_sided!r}")
        _set(self, "one_sided", bool(self.one_sided))
        if self.material is not None:
            _set(self, "material", _index(self.material, "material"))
        _set(self, "name", _name(self.name, "name"))

    @classmethod
    def rectangle(cls, corner, edge1, edge2, **kwargs) -> "AreaLight":
        """The parallelogram ``corner + s edge1 + t edge2`` (s, t in [0, 1]), emitting towards
        ``edge1 x edge2``."""
        c, e1, e2 = (np.asarray(x, dtype=np.float64) for x in (corner, edge1, edge2))
        n = np.cross(e1, e2)
        norm = float(np.linalg.norm(n))
        m = np.eye(4)
        m[:3, 0] = e1 / 2
        m[:3, 1] = e2 / 2
        m[:3, 2] = n / norm if norm > 0 else 0.0
        m[:3, 3] = c + (e1 + e2) / 2
        return cls(shape="rectangle", to_world=m, **kwargs)

    @property
    def rgb(self) -> np.ndarray:
        """Emitted radiance, ``radiance * intensity``."""
        return self.radiance * self.intensity

    @property
    def area(self) -> float:
        if self.shape == "sphere":
            return 4.0 * math.pi * self.radius**2
        return 4.0 * float(np.linalg.norm(np.cross(self.to_world[:3, 0], self.to_world[:3, 1])))

    @property
    def normal(self) -> np.ndarray:
        """Unit emitting normal of a rectangle (world space)."""
        n = np.cross(self.to_world[:3, 0], self.to_world[:3, 1])
        return n / np.linalg.norm(n)


Light = PointLight | DirectionalLight | AreaLight


@dataclass(frozen=True, eq=False)
class Fog:
    """Depth cueing towards ``color``: ``"linear"`` from ``start`` (no fog) to ``end`` (all fog),
    ``"exponential"`` ``f = exp(-density d)`` or ``"exponential2"`` ``f = exp(-(density d)^2)``, with
    d the distance from the eye and f the fraction of the surface colour kept."""

    mode: str = "linear"
    color: object = 0.5
    start: float = 0.0
    end: float = 100.0
    density: float = 0.1

    def __post_init__(self):
        _set(self, "mode", _choice(self.mode, "mode", FOG_MODES))
        _set(self, "color", _rgb(self.color, "color"))
        start = _number(self.start, "start", minimum=0)
        end = _number(self.end, "end", minimum=0)
        if self.mode == "linear" and end <= start:
            raise SceneError("end", f"must exceed start ({start}), got {end}")
        _set(self, "start", start)
        _set(self, "end", end)
        _set(self, "density", _number(self.density, "density", minimum=0))


# --------------------------------------------------------------------------- scene


def _entries(value, where: str, cls) -> tuple:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise SceneError(where, f"expected a list, got {type(value).__name__}")
    items = tuple(value)
    for i, item in enumerate(items):
        if not isinstance(item, cls):
            names = getattr(cls, "__name__", None) or " or ".join(c.__name__ for c in cls.__args__)
            raise SceneError(f"{where}[{i}]", f"expected {names}, got {type(item).__name__}")
    return items


def _check_extent(meshes, spheres, lights) -> None:
    """Every world-space coordinate within :data:`MAX_MAGNITUDE` (each number is, but a transform
    can carry a vertex beyond it)."""
    corners = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    parts = [(f"meshes[{i}]", m.vertices, m.to_world) for i, m in enumerate(meshes)]
    parts += [(f"lights[{i}]", corners, l.to_world) for i, l in enumerate(lights)
              if isinstance(l, AreaLight) and l.shape == "rectangle"]
    with np.errstate(over="ignore", invalid="ignore"):
        for where, v, m in parts:
            worst = float(np.abs(v @ m[:3, :3].T + m[:3, 3]).max())
            if not worst <= MAX_MAGNITUDE:
                raise SceneError(where, "a world coordinate (vertices under to_world) of " + _too_big(worst))
    balls = [(f"spheres[{i}]", s) for i, s in enumerate(spheres)]
    balls += [(f"lights[{i}]", l) for i, l in enumerate(lights) if isinstance(l, AreaLight) and l.shape == "sphere"]
    for where, b in balls:
        worst = float(np.abs(b.center).max()) + b.radius
        if worst > MAX_MAGNITUDE:
            raise SceneError(where, "a world coordinate (center +- radius) of " + _too_big(worst))


@dataclass(frozen=True, eq=False)
class Scene:
    """A complete scene. ``materials`` defaults to one default :class:`Material` when empty.
    ``ambient``: the ambient intensity I_a (RGB); ``background``: the colour of pixels that see
    nothing (RGB radiance); ``fog``: a :class:`Fog` or ``None``.

    ``files``: the files the scene was read from (the scene file, its meshes, MTL files and
    textures), which a job that renders it must never overwrite; the loaders fill it in.

    Validation: every material index in range, at least one mesh, sphere or area light, and one
    :class:`render3d.errors.SceneWarning` counting the degenerate faces meshes dropped.
    """

    camera: Camera = field(default_factory=Camera)
    meshes: tuple = ()
    spheres: tuple = ()
    materials: tuple = ()
    lights: tuple = ()
    ambient: object = 0.0
    background: object = 0.0
    fog: Fog | None = None
    name: str = ""
    files: tuple = field(default=(), compare=False)

    def __post_init__(self):
        if not isinstance(self.camera, Camera):
            raise SceneError("camera", f"expected Camera, got {type(self.camera).__name__}")
        meshes = _entries(self.meshes, "meshes", Mesh)
        spheres = _entries(self.spheres, "spheres", Sphere)
        materials = _entries(self.materials, "materials", Material) or (Material(),)
        lights = _entries(self.lights, "lights", (PointLight | DirectionalLight | AreaLight))
        n = len(materials)
        refs = [(f"meshes[{i}].material", m.material) for i, m in enumerate(meshes)]
        refs += [(f"spheres[{i}].material", s.material) for i, s in enumerate(spheres)]
        refs += [(f"lights[{i}].material", l.material) for i, l in enumerate(lights)
                 if isinstance(l, AreaLight) and l.material is not None]
        for where, k in refs:
            if k >= n:
                raise SceneError(where, f"index {k} out of range (scene has {n} material{'s' * (n != 1)})")
        if not meshes and not spheres and not any(isinstance(l, AreaLight) for l in lights):
            raise SceneError("", "empty scene: no meshes, spheres or area lights")
        _check_extent(meshes, spheres, lights)
        if self.fog is not None and not isinstance(self.fog, Fog):
            raise SceneError("fog", f"expected Fog or None, got {type(self.fog).__name__}")
        _set(self, "meshes", meshes)
        _set(self, "spheres", spheres)
        _set(self, "materials", materials)
        _set(self, "lights", lights)
        _set(self, "ambient", _rgb(self.ambient, "ambient"))
        _set(self, "background", _rgb(self.background, "background"))
        _set(self, "name", _name(self.name, "name"))
        _set(self, "files", tuple(dict.fromkeys(str(f) for f in self.files)))
        dropped = [(i, m) for i, m in enumerate(meshes) if len(m.dropped_faces)]
        if dropped:
            total = sum(len(m.dropped_faces) for _, m in dropped)
            parts = []
            for i, m in dropped:
                first = ", ".join(f"faces[{k}]" for k in m.dropped_faces[:3])
                more = f" and {len(m.dropped_faces) - 3} more" if len(m.dropped_faces) > 3 else ""
                label = f" ({m.name})" if m.name else ""
                parts.append(f"meshes[{i}]{label}: {len(m.dropped_faces)} ({first}{more})")
            warnings.warn(
                f"dropped {total} degenerate (zero-area) triangle{'s' * (total != 1)}: " + "; ".join(parts),
                SceneWarning,
                stacklevel=3,
            )

    def validate(self) -> "Scene":
        """Validation happens on construction; this returns the scene (for chaining)."""
        return self

    @property
    def n_triangles(self) -> int:
        """Triangles the scene flattens to (meshes and rectangle area lights, 2 each)."""
        return sum(m.n_triangles for m in self.meshes) + 2 * sum(
            1 for l in self.lights if isinstance(l, AreaLight) and l.shape == "rectangle")

    @property
    def n_spheres(self) -> int:
        """Spheres the scene flattens to (spheres and spherical area lights)."""
        return len(self.spheres) + sum(1 for l in self.lights if isinstance(l, AreaLight) and l.shape == "sphere")
