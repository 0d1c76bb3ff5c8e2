"""One dispatcher over every colour space of colorproc: ``convert(image, source, target)``.

The spaces form a graph whose edges are the conversion functions; ``convert`` takes the shortest path
(fused one-pass kernels, such as sRGB to Lab, are edges of their own) and passes keyword arguments to
the steps that accept them (``gcr`` and ``ink_limit`` to the CMYK separation, ``white`` to the CIE
steps).
"""

from __future__ import annotations

import inspect
from collections import deque

import numpy as np

from . import cie, models, transfer
from .checks import as_float_image, choice_error
from .errors import ImageTypeError, ImageValueError

__all__ = ["convert", "SPACES", "CHANNELS", "conversion_path"]

#: Channel names of each space, in order.
CHANNELS: dict[str, tuple[str, ...]] = {
    "rgb": ("R'", "G'", "B'"),
    "linear_rgb": ("R", "G", "B"),
    "cmy": ("C", "M", "Y"),
    "cmyk": ("C", "M", "Y", "K"),
    "hsi": ("H", "S", "I"),
    "yiq": ("Y", "I", "Q"),
    "xyz": ("X", "Y", "Z"),
    "xyy": ("x", "y", "Y"),
    "lab": ("L*", "a*", "b*"),
}
SPACES = tuple(CHANNELS)

_ALIASES = {
    "srgb": "rgb",
    "linear": "linear_rgb",
    "linear-rgb": "linear_rgb",
    "linrgb": "linear_rgb",
    "lrgb": "linear_rgb",
    "cielab": "lab",
    "l*a*b*": "lab",
    "ciexyz": "xyz",
    "xyY": "xyy",
}

_EDGES = {
    ("rgb", "linear_rgb"): transfer.srgb_to_linear,
    ("linear_rgb", "rgb"): transfer.linear_to_srgb,
    ("linear_rgb", "xyz"): cie.linear_rgb_to_xyz,
    ("xyz", "linear_rgb"): cie.xyz_to_linear_rgb,
    ("rgb", "xyz"): cie.rgb_to_xyz,
    ("xyz", "rgb"): cie.xyz_to_rgb,
    ("rgb", "lab"): cie.rgb_to_lab,
    ("lab", "rgb"): cie.lab_to_rgb,
    ("xyz", "xyy"): cie.xyz_to_xyy,
    ("xyy", "xyz"): cie.xyy_to_xyz,
    ("xyz", "lab"): cie.xyz_to_lab,
    ("lab", "xyz"): cie.lab_to_xyz,
    ("rgb", "cmy"): models.rgb_to_cmy,
    ("cmy", "rgb"): models.cmy_to_rgb,
    ("rgb", "cmyk"): models.rgb_to_cmyk,
    ("cmyk", "rgb"): models.cmyk_to_rgb,
    ("rgb", "hsi"): models.rgb_to_hsi,
    ("hsi", "rgb"): models.hsi_to_rgb,
    ("rgb", "yiq"): models.rgb_to_yiq,
    ("yiq", "rgb"): models.yiq_to_rgb,
}

_FUSED_LAB = {("rgb", "lab"), ("lab", "rgb")}


def _space(name, what: str) -> str:
    if not isinstance(name, str):
        raise ImageValueError(f"{what}: expected a colour space name, got {name!r}")
    key = name.strip()
    key = _ALIASES.get(key, _ALIASES.get(key.lower(), key.lower()))
    if key not in CHANNELS:
        raise choice_error(f"{what}: colour space", name, SPACES, ImageValueError)
    return key


def conversion_path(source: str, target: str, *, options=()) -> list[str]:
    """The spaces visited from ``source`` to ``target`` (both included), fewest steps first.

    With ``options`` (names of keyword options), edges whose function cannot take one of them are
    avoided when another path can (a custom Lab ``white`` goes through XYZ instead of the fused
    sRGB-to-Lab kernel).
    """
    src, dst = _space(source, "source"), _space(target, "target")
    avoid = {e for e, f in _EDGES.items() if "white" in options and e in _FUSED_LAB}
    prev = {src: None}
    queue = deque([src])
    while queue:
        node = queue.popleft()
        if node == dst:
            break
        for a, b in _EDGES:
            if a == node and b not in prev and (a, b) not in avoid:
                prev[b] = node
                queue.append(b)
    path = [dst]
    while prev[path[-1]] is not None:
        path.append(prev[path[-1]])
    return path[::-1]


def _accepted(func) -> set[str]:
    return {
        p.name
        for p in inspect.signature(func).parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name not in ("return_report", "return_undefined")
    }


def convert(image, source: str, target: str, **options) -> np.ndarray:
    """Convert an image between any two colour spaces.

    Spaces (aliases in brackets): ``rgb`` (gamma-encoded sRGB; ``srgb``), ``linear_rgb`` (linear-light
    sRGB primaries; ``linear``), ``cmy``, ``cmyk``, ``hsi``, ``yiq``, ``xyz`` (D65, Y of white = 1),
    ``xyy``, ``lab`` (CIE 1976, D65; ``cielab``). Multi-step paths are found automatically, for
    example ``hsi`` to ``lab`` goes through ``rgb``.

    Parameters
    ----------
    image : array_like, shape (..., C)
        Pixels in ``source`` space (C = 4 for ``cmyk``, 3 otherwise).
    source, target : str
        Space names (case-insensitive).
    **options
        Passed to the steps that take them: ``gcr``, ``ink_limit`` (CMYK separation), ``white``
        (xyY and Lab). An option that no step on the path accepts raises ``TypeError``.

    Returns
    -------
    numpy.ndarray, shape (..., C')
        Pixels in ``target`` space, same float dtype (integer input is scaled to float64).

    Examples
    --------
    >>> convert([1.0, 0.0, 0.0], "rgb", "hsi").round(6).tolist()
    [0.0, 1.0, 0.333333]
    >>> conversion_path("hsi", "xyy")
    ['hsi', 'rgb', 'xyz', 'xyy']
    """
    path = conversion_path(source, target, options=tuple(options))
    arr = as_float_image(image, "image", channels=len(CHANNELS[path[0]]))
    steps = [_EDGES[(a, b)] for a, b in zip(path, path[1:])]
    used: set[str] = set()
    for func in steps:
        kw = {k: v for k, v in options.items() if k in _accepted(func)}
        used.update(kw)
        arr = func(arr, **kw)
    unused = set(options) - used
    if unused:
        raise ImageTypeError(
            f"convert: option(s) {', '.join(sorted(unused))} not accepted by any step of "
            f"{' -> '.join(path)}"
        )
    if len(path) == 1:
        arr = arr.copy()
    return arr
