"""Exception and warning classes of :mod:`render3d`.

Every error raised on purpose by the package derives from :class:`Render3dError`, so that scripts can
catch one class; each also derives from the built-in class a Python user would expect (``ValueError``
for a bad scene, ``OSError`` for a file problem). Scene errors name the entry at fault in the path
notation of the JSON format, e.g. ``meshes[2].faces[17]: degenerate triangle``, prefixed by the file
name when they come from a file.
"""

from __future__ import annotations


class Render3dError(Exception):
    """Base class of all errors raised on purpose by render3d."""


def _join(prefix: str, where: str) -> str:
    if not prefix:
        return where
    if not where:
        return prefix
    return prefix + where if where.startswith("[") else f"{prefix}.{where}"


class SceneError(Render3dError, ValueError):
    """A scene (or one of its entries) is malformed: wrong shape or type, NaN or infinite values, an
    index out of range, an empty scene, an unknown key...

    ``where`` names the entry (``"meshes[2].faces[17]"``; empty for the scene as a whole), ``problem``
    says what is wrong, ``path`` is the scene file when the scene came from one.
    """

    def __init__(self, where: str, problem: str, path: str | None = None):
        self.where = where
        self.problem = problem
        self.path = None if path is None else str(path)
        parts = [p for p in (self.path, where) if p]
        super().__init__(": ".join(parts + [problem]))

    def within(self, prefix: str) -> "SceneError":
        """The same error with ``where`` nested inside the entry ``prefix`` (``"meshes[2]"``)."""
        return type(self)(_join(prefix, self.where), self.problem, self.path)

    def in_file(self, path) -> "SceneError":
        """The same error attributed to the scene file ``path``."""
        return type(self)(self.where, self.problem, str(path))

    def __reduce__(self):  # keep picklable for process pools
        return (type(self), (self.where, self.problem, self.path))


class SceneFileError(SceneError, OSError):
    """A scene file or a file it refers to cannot be read or parsed: missing, unreadable, not JSON
    (the message gives line and column), or a malformed OBJ/MTL file (the message gives the line)."""


class SceneWarning(UserWarning):
    """Something in a scene was repaired rather than refused; the message says what and how often.

    Emitted when degenerate (zero-area) triangles are dropped, the documented default, and when the
    method asked for cannot show the scene's materials (mirrors and glass by a rasteriser:
    :func:`render3d.auto.missing`)."""
