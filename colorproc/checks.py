"""Argument and image checks, done once, here, for all three packages (one message format: the
argument's name, what was received, what was expected).

The data contract (see the project's DESIGN): images are numpy arrays with channels last; floats are
kept as they are (float32 stays float32, float64 stays float64, float16 is widened to float32);
integers and booleans are scaled from their full range as :func:`skimage.util.img_as_float` does
(unsigned to [0, 1], signed to [-1, 1]) and become float64. Values are never clipped here. A 32- or
64-bit integer image whose values fit 16 bits gives an :class:`~colorproc.errors.IntegerScaleWarning`.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np

from .errors import ImageTypeError, ImageValueError, IntegerScaleWarning

__all__ = ["as_float_image", "check_int", "check_real", "warn_if_narrow", "check_choice", "choice_error"]


def check_int(value, name: str, lo: int, hi: int) -> int:
    """``value`` as an int in ``[lo, hi]``: an integer, or a float with an integer value (256.0);
    not a bool, a fraction (2.5) or a string. Else :class:`ImageTypeError` / :class:`ImageValueError`
    naming ``name``."""
    if isinstance(value, (float, np.floating)) and np.isfinite(value) and float(value).is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ImageTypeError(f"{name}: expected an integer, got {value!r}")
    if not lo <= value <= hi:
        raise ImageValueError(f"{name}: expected an integer from {lo} to {hi:,}, got {value}")
    return int(value)


def check_real(value, name: str) -> float:
    """``value`` as a finite float: a real number (int, float, Fraction, numpy scalar; not a bool, a
    string or an array), else :class:`ImageTypeError` / :class:`ImageValueError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise ImageTypeError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise ImageValueError(f"{name}: expected a finite number, got {value!r}")
    return v


def _describe(arr: np.ndarray) -> str:
    return f"shape {arr.shape} and dtype {arr.dtype}"


def warn_if_narrow(arr: np.ndarray, name: str) -> None:
    """Warn when a 32- or 64-bit integer image uses no more than 16 bits of its range: scaled from
    its full range, as documented, it comes out black (the common cause: ``astype(int)`` of 8-bit
    data)."""
    top = int(arr.max())
    if arr.dtype.kind == "i":
        top = max(top, -int(arr.min()))
    if 0 < top <= 65535:
        info = np.iinfo(arr.dtype)
        warnings.warn(IntegerScaleWarning(
            f"{name}: a {arr.dtype} image is scaled from its full range (1 = {info.max:,}), but its largest "
            f"value is {top}: it comes out black; give 8- or 16-bit data as uint8 or uint16, or floats "
            "in [0, 1]"), stacklevel=4)


def as_float_image(
    image,
    name: str = "image",
    *,
    channels: int | None = None,
    allow_nan: bool = True,
    ndim: tuple[int, ...] | None = None,
) -> np.ndarray:
    """Validate ``image`` and return it as a floating-point array.

    Parameters
    ----------
    image : array_like
        The input. Integer and boolean numpy arrays are scaled from their full range; float arrays
        pass through without a copy. Python numbers and (nested) lists are taken as values, so
        ``[1, 0, 0]`` is pure red, not 1/2**63.
    name : str
        Name of the argument, used in error messages.
    channels : int, optional
        Required size of the last axis (for example 3 for RGB, 4 for CMYK). Leading axes are free.
    allow_nan : bool
        If false, NaN or infinite values raise :class:`ImageValueError`.
    ndim : tuple of int, optional
        Allowed numbers of dimensions.

    Returns
    -------
    numpy.ndarray
        float32 or float64 array (never a copy of a float input unless needed).

    Raises
    ------
    ImageTypeError
        For object, string, complex or other non-numeric dtypes.
    ImageValueError
        For empty input, a wrong channel count, a wrong number of dimensions or, when forbidden,
        non-finite values.
    """
    if image is None:
        raise ImageTypeError(f"{name}: expected an array, got None")
    from_array = isinstance(image, np.ndarray)
    try:
        arr = np.asarray(image)
    except (TypeError, ValueError) as exc:  # ragged nested lists and the like
        raise ImageValueError(f"{name}: not a rectangular array of numbers ({' '.join(str(exc).split())})") from None
    kind = arr.dtype.kind
    if not from_array and kind in "iub":
        # Python numbers and lists ([1, 0, 0]) are values, not integer-coded pixels: no scaling
        arr = arr.astype(np.float64)
        kind = "f"
    if kind in "ui" and arr.dtype.itemsize > 2 and arr.size:
        warn_if_narrow(arr, name)
    if kind == "f":
        if arr.dtype.itemsize <= 4:
            if arr.dtype != np.float32:
                arr = arr.astype(np.float32)  # float16, and float32 of the other byte order
        elif arr.dtype != np.float64:
            arr = arr.astype(np.float64)  # longdouble, or the other byte order
    elif kind == "b":
        arr = arr.astype(np.float64)
    elif kind == "u":
        # one pass and one new array (the values of astype(float64) / max, the same IEEE divisions)
        arr = np.divide(arr, float(np.iinfo(arr.dtype).max), dtype=np.float64)
    elif kind == "i":
        info = np.iinfo(arr.dtype)
        # as skimage.img_as_float: signed integers map to [-1, 1] (the minimum maps just below -1 / max)
        arr = np.divide(arr, float(info.max), dtype=np.float64)
    else:
        raise ImageTypeError(
            f"{name}: expected a numeric image (float, integer or bool), got dtype {arr.dtype}"
        )
    if arr.size == 0:
        raise ImageValueError(f"{name}: the image is empty ({_describe(arr)})")
    if ndim is not None and arr.ndim not in ndim:
        allowed = " or ".join(str(d) for d in ndim)
        raise ImageValueError(f"{name}: expected {allowed} dimensions, got {_describe(arr)}")
    if channels is not None:
        if arr.ndim == 0 or arr.shape[-1] != channels:
            raise ImageValueError(
                f"{name}: expected {channels} channels on the last axis, got {_describe(arr)}"
            )
    if not allow_nan and not np.isfinite(arr).all():
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ImageValueError(f"{name}: {bad} values are NaN or infinite; expected finite values")
    return arr


def _canonical(text: str) -> str:
    return text.strip().lower().replace("_", "-")


def choice_error(name: str, value, valid, error=ValueError) -> Exception:
    """The one error for a name that is not among ``valid``: ``NAME: expected one of A, B, got 'X'``
    (of class ``error``), for the checks that look names up themselves."""
    return error(f"{name}: expected one of {', '.join(map(str, valid))}, got {value!r}")


def check_choice(value, valid, name: str, *, aliases=None, error=ValueError) -> str:
    """``value`` as the entry of ``valid`` it names, else :func:`choice_error` (class ``error``).

    The one checker of method and option names in the three packages. A name matches whatever its
    case, surrounding spaces, and ``_`` for ``-`` (``"Floyd_Steinberg"`` is ``"floyd-steinberg"``);
    ``aliases`` maps other spellings users know to entries of ``valid`` (matched the same way).
    Anything but a string is refused.

    >>> check_choice(" Relative", ("relative", "absolute"), "intent")
    'relative'
    >>> check_choice("jpg", ("PNG", "JPEG"), "format", aliases={"jpg": "JPEG"})
    'JPEG'
    """
    if isinstance(value, str):
        key = _canonical(value)
        for v in valid:
            if _canonical(str(v)) == key:
                return v
        for k, v in (aliases or {}).items():
            if _canonical(str(k)) == key:
                return v
    raise choice_error(name, value, valid, error)
