"""Exception classes of :mod:`colorproc`.

Every error raised on purpose by the package derives from :class:`ColorprocError`, so that scripts can
catch one class; each also derives from the built-in class a Python user would expect (``ValueError``
for a bad value, ``TypeError`` for a bad type, ``OSError`` for a file problem).
"""

from __future__ import annotations


class IntegerScaleWarning(UserWarning):
    """A 32- or 64-bit integer image holds values that fit 16 bits: scaled from its type's full range,
    as integer images are, it comes out (nearly) black."""


class PageWarning(UserWarning):
    """A file holds more than one image (a multi-page TIFF): only the first was read."""


class ColorprocError(Exception):
    """Base class of all errors raised on purpose by colorproc."""


class ImageValueError(ColorprocError, ValueError):
    """An image or parameter has an unusable value or shape (empty, wrong channel count, NaN...)."""


class ImageTypeError(ColorprocError, TypeError):
    """An image has an unusable type or dtype (object, complex, string...)."""


class ImageFileError(ColorprocError, OSError):
    """A file cannot be read or written: missing, unreadable, truncated, misnamed, too large, or an
    unsupported mode. The message names the file and the problem."""

    def __init__(self, path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self):  # keep picklable for process pools
        return (type(self), (self.path, self.problem))
