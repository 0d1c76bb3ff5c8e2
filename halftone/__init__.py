"""halftone: halftone patterns, ordered dithering and error diffusion for the print pipeline.

Images are LIGHT intensities in [0, 1] (0 = black, 1 = white paper), grey ``(H, W)`` or channels last
``(H, W, C)``. Bi-level results, of every method and of the screens, are ``bool`` arrays with one
polarity: ``True`` = white (paper, no ink), ``False`` = black (a dot), so a result is its own light
image (``out.astype(np.float32)``) and :func:`colorproc.write_image` writes it as a 1-bit file as it is.
Results of more levels hold exactly the levels ``k / (levels - 1)`` in floats.
"""

import colorproc as _colorproc  # first: it settles numba's cache folder before any kernel is defined
from colorproc import __version__  # the toolkit's one version
import re as _re

from ._validate import unknown_name as _unknown_name
from .bluenoise import blue_noise_mask, blue_noise_thresholds
from .diffusion import (
    DIFFUSION_ALIASES,
    DIFFUSION_KERNELS,
    VARIABLE_METHODS,
    DiffusionKernel,
    diffusion_kernel,
    error_diffusion,
)
from .matrices import (
    BAYER_D2,
    SYLLABUS_CLUSTERED_3,
    SYLLABUS_D2,
    SYLLABUS_D3,
    THRESHOLD_MAPS,
    bayer_matrix,
    clustered_matrix,
    is_threshold_map_name,
    map_levels,
    threshold_map,
    thresholds,
)
from .noise import random_dither
from .ordered import ordered_dither
from .patterns import ENLARGE_METHODS, enlarge, pattern_halftone, pattern_table
from .dbs import direct_binary_search
from .fm import FM_METHODS, screen_cmyk_fm
from .screens import SPOT_SHAPES, am_screen, screen_cmyk

__all__ = [
    "DIFFUSION_ALIASES",
    "DIFFUSION_KERNELS",
    "DiffusionKernel",
    "FM_METHODS",
    "METHODS",
    "VARIABLE_METHODS",
    "diffusion_kernel",
    "dither",
    "method_catalog",
    "direct_binary_search",
    "error_diffusion",
    "BAYER_D2",
    "ENLARGE_METHODS",
    "SYLLABUS_CLUSTERED_3",
    "SYLLABUS_D2",
    "SYLLABUS_D3",
    "SPOT_SHAPES",
    "THRESHOLD_MAPS",
    "am_screen",
    "screen_cmyk_fm",
    "bayer_matrix",
    "blue_noise_mask",
    "blue_noise_thresholds",
    "clustered_matrix",
    "enlarge",
    "map_levels",
    "ordered_dither",
    "random_dither",
    "pattern_halftone",
    "screen_cmyk",
    "pattern_table",
    "threshold_map",
    "thresholds",
]


#: Every name :func:`dither` accepts as ``method``, canonical names first (aliases are also accepted:
#: ``fs``, ``jjn``, ``sierra2``, ``bayer8`` = ``o8x8``, ``bayer<N>``, ``clustered<N>``, ``pattern2``,
#: ``bluenoise`` and ``void-and-cluster`` = ``blue-noise``).
METHODS: list[str] = (
    list(DIFFUSION_KERNELS) + list(VARIABLE_METHODS) + list(THRESHOLD_MAPS) + ["clustered3", "clustered8", "clustered10"]
    + ["pattern2", "pattern3", "random", "blue-noise", "dbs"]
)

_ORDERED_ALIASES = {"bayer2": "o2x2", "bayer4": "o4x4", "bayer8": "o8x8", "ordered": "o8x8",
                    "bayer": "o8x8", "clustered": "clustered3", "d3": "o3x3"}
_OTHER_ALIASES = {"bluenoise": "blue-noise", "void-and-cluster": "blue-noise", "white-noise": "random",
                  "direct-binary-search": "dbs"}

#: Who published each error-diffusion kernel, for :func:`method_catalog`.
_DIFFUSION_CREDITS = {
    "floyd-steinberg": "Floyd and Steinberg 1976", "jarvis-judice-ninke": "Jarvis, Judice and Ninke 1976",
    "stucki": "Stucki 1981", "burkes": "Burkes 1988", "sierra": "Sierra 1989, three rows",
    "sierra-2": "Sierra, two rows", "sierra-lite": "Sierra Lite", "atkinson": "Atkinson, 3/4 of the error",
}
_OTHER_DESCRIPTIONS = {
    "ostromoukhov": "error diffusion with coefficients by tone, serpentine (Ostromoukhov 2001)",
    "zhou-fang": "Ostromoukhov's method with threshold modulation, serpentine (Zhou and Fang 2003)",
    "pattern2": "pixel-grid patterns 2x2, output twice as large", "pattern3": "pixel-grid patterns 3x3, output "
    "three times as large", "random": "white-noise thresholds", "blue-noise": "ordered dither with a 64x64 "
    "void-and-cluster blue-noise mask", "dbs": "direct binary search (grey only; slow)",
}


def method_catalog() -> list[tuple[str, str, tuple[str, ...]]]:
    """``(name, one-line description, aliases)`` of every method of :data:`METHODS`, in its order."""
    from .diffusion import _VARIABLE_ALIASES

    aliases: dict[str, list[str]] = {}
    for table in (DIFFUSION_ALIASES, _VARIABLE_ALIASES, _ORDERED_ALIASES, _OTHER_ALIASES):
        for alias, name in table.items():
            if alias != name and "_" not in alias:
                aliases.setdefault(name, []).append(alias)
    rows = []
    for name in METHODS:
        if name in DIFFUSION_KERNELS:
            n = len(DIFFUSION_KERNELS[name].weights)
            text = f"error diffusion to {n} neighbours ({_DIFFUSION_CREDITS.get(name, name)})"
        elif name in THRESHOLD_MAPS:
            text = THRESHOLD_MAPS[name]
        elif name.startswith("clustered"):
            k = name[len("clustered"):]
            text = f"ordered {k}x{k}, clustered dot"
        else:
            text = _OTHER_DESCRIPTIONS[name]
        rows.append((name, text, tuple(aliases.get(name, ()))))
    return rows


def dither(image, method: str = "floyd-steinberg", **options):
    """Halftone ``image`` by any method of the package, by name.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` or ``(H, W, C)`` light intensities (0 = black, 1 = white), domain [0, 1].
    method : str
        An error-diffusion kernel (``"floyd-steinberg"``/``"fs"``, ``"jarvis-judice-ninke"``/``"jjn"``,
        ``"stucki"``, ``"burkes"``, ``"sierra"``, ``"sierra-2"``, ``"sierra-lite"``, ``"atkinson"``),
        a variable-coefficient method (``"ostromoukhov"``, ``"zhou-fang"``, seeded by ``seed``), a
        threshold map for ordered dithering (``"o8x8"``/``"bayer8"``, ``"h6x6a"``, ``"c7x7w"``,
        ``"bayer16"``, ``"clustered8"``...) or pixel-grid patterns (``"pattern3"``, ``"pattern2"``,
        output ``n`` times larger), ``"random"`` (white-noise thresholds) or ``"blue-noise"``
        (``"bluenoise"``, ``"void-and-cluster"``: ordered dithering with
        :func:`~halftone.bluenoise.blue_noise_mask`, cached on disk and memoised in the process),
        ``"dbs"`` (direct binary search, grey only: :func:`~halftone.dbs.direct_binary_search`).
        See :data:`METHODS`.
    **options
        Passed on: ``serpentine``, ``linear``, ``levels``, ``kernel``, ``integer``, ``threads`` for error diffusion;
        ``levels`` for ordered dithering; ``size`` (64), ``sigma`` (1.5), ``seed`` (0), ``levels`` for
        ``"blue-noise"``; ``seed``, ``amplitude`` for ``"random"``; ``sigma``, ``initial``,
        ``max_passes`` for ``"dbs"``. With ``palette=`` (``(P, 3)`` sRGB colours in [0, 1] or 8-bit
        integers), a colour image ``(H, W, 3)`` is dithered to those colours by an error-diffusion
        kernel or a threshold map (:mod:`halftone.palette`); ``space`` (``"linear"`` or ``"lab"``),
        ``serpentine``, ``spread`` and ``kernel`` go with it.

    Returns
    -------
    numpy.ndarray
        The halftone: bool, ``True`` = white, ``False`` = black (a dot); floats ``k / (levels - 1)``
        where more ``levels`` are asked for. With a
        ``palette``: the image in the palette's colours, ``(H, W, 3)`` (uint8 or uint16 for such input,
        float32 for float32, else float64).

    Raises
    ------
    ValueError
        For an unknown method (the message lists the valid names) or an option the method lacks.

    Examples
    --------
    >>> import numpy as np
    >>> dither(np.full((2, 4), 0.5), "bayer2").astype(int)
    array([[1, 0, 1, 0],
           [0, 1, 0, 1]])
    """
    key = str(method).strip().lower()
    key = _ORDERED_ALIASES.get(key, key)
    if options.get("palette") is not None:
        _only(options, ("palette", "space", "serpentine", "spread", "kernel"), method)
        return _palette_dither(image, key, **options)
    options.pop("palette", None)
    pattern = _re.fullmatch(r"pattern(\d+)", key)
    if pattern:
        _only(options, (), method)
        return pattern_halftone(image, n=int(pattern.group(1)))
    from .diffusion import variable_method

    if key in ("dbs", "direct-binary-search"):
        _only(options, ("sigma", "initial", "max_passes"), method)
        from .dbs import direct_binary_search

        return direct_binary_search(image, **options)

    if key in ("random", "white-noise"):
        _only(options, ("seed", "amplitude"), method)
        return random_dither(image, **options)

    if key in ("blue-noise", "bluenoise", "void-and-cluster"):  # names of _OTHER_ALIASES
        _only(options, ("size", "sigma", "seed", "levels"), method)
        mask_opts = {k: options.pop(k) for k in ("size", "sigma", "seed") if k in options}
        return ordered_dither(image, blue_noise_thresholds(**mask_opts), **options)

    if variable_method(key) is not None:
        _only(options, ("serpentine", "linear", "seed"), method)
        return error_diffusion(image, variable_method(key), **options)
    try:
        diffusion_kernel(key)
    except ValueError:
        pass
    else:
        _only(options, ("serpentine", "linear", "levels", "kernel", "integer", "threads"), method)
        return error_diffusion(image, key, **options)
    if not is_threshold_map_name(key):
        raise _unknown_name("halftone method", method, METHODS + ["bayer<N>", "clustered<N>"])
    _only(options, ("levels",), method)
    return ordered_dither(image, key, **options)


def _palette_dither(image, method, palette, **options):
    """:func:`dither` with a ``palette``: the image in the palette's colours (uint8 or uint16 for such
    input, float32 for float32, else float64)."""
    import numpy as np

    from .palette import check_palette, dither_to_palette

    colours = check_palette(palette)
    index = dither_to_palette(image, colours, method, **options)
    dtype = np.asarray(image).dtype
    if dtype in (np.uint8, np.uint16):
        return np.rint(colours * float(np.iinfo(dtype).max)).astype(dtype)[index]
    return colours.astype(np.float32 if dtype == np.float32 else np.float64)[index]


def _only(options, allowed, method):
    extra = sorted(set(options) - set(allowed))
    if extra:
        raise ValueError(
            f"dither: method {method!r} takes no option {', '.join(extra)}"
            + (f" (it takes {', '.join(allowed)})" if allowed else "")
        )

