"""The options of a print job, checked once, when they are made.

:class:`PressOptions` holds every choice of :func:`halftone.press.pipeline.print_preview` (and of
the stages scripts compose). Making one checks every field and puts names in their canonical
spelling, so a bad option stops the job before anything is loaded, rendered or written; each
message names the option and what it expected (``ValueError``). The ICC profile is opened then
too (:func:`halftone.press.icc.load_profile`: a missing or unreadable file is a
:class:`colorproc.ImageFileError`).

Fields
------
dpi, ppi : float
    Device resolution of the plates and resolution of the input (and of the preview); ``ppi`` at
    most ``dpi``. Each input pixel prints as ``dpi / ppi`` device pixels a side. ``ppi=None``: the
    input file's resolution tag when it is a print's, else the default
    (:func:`colorproc.commands.input_ppi`; :meth:`PressOptions.for_input`, which print_preview calls
    first); an array or a scene has none.
lpi : float
    AM screen ruling, in (0, dpi).
gcr : float
    Grey-component replacement, [0, 1] (the printer model's ``K = gcr * K_max``).
ink_limit : float or None
    Total ink, (0, 4] (3.0 = 300 %); None for no limit.
angles : four floats
    Screen angles of C, M, Y, K in degrees.
spot : str or four str
    AM spot shape (:data:`halftone.SPOT_SHAPES`), one for all plates or one per plate.
yn_n : float
    Yule-Nielsen exponent of the printer model, >= 1.
equalize : None or ``"yiq"``, ``"hsi"``, ``"lab"``
    Luminance equalisation before the separation.
loupe_size, loupe_zoom : int
    The loupe's crop (device pixels, 1..4096) and its magnification (1..64).
separation : ``"model"`` or ``"naive"``
    Printer-model inverse, or colorproc's GCR model; with a ``profile`` the profile separates.
intent : ``"relative"``, ``"absolute"`` (or ``"perceptual"`` with a profile)
    Rendering intent.
linearize_tone : bool
    Measure each AM plate's tone response and correct it before screening.
plate_compression : ``"deflate"``, ``"group4"``, ``"packbits"``, ``"none"``
    Compression of the 1-bit plate TIFFs.
render_method : str
    render3d method for scene inputs (``"auto"``: the cheapest that draws the scene right).
print_width_mm : float or None
    Print width of a rendered scene (None: the scene camera's resolution at ``ppi``).
render_target_error, render_time_budget : float or None
    Scene inputs: the relative RMSE the render aims at and the seconds it may take
    (:func:`render3d.render`'s ``target_error`` and ``time_budget``; a sampled method: with
    ``render_method="auto"`` the ray tracer where the scene needs no other).
screening : str
    ``"am"``, ``"fm"``, ``"fm-ed"`` or a :func:`halftone.dither` method (:func:`screening_method`).
profile : path, bytes or None
    An ICC CMYK output profile that replaces the printer model.
black_point_compensation : bool
    With a profile: LittleCMS's black-point compensation.
overlap : ``"screen"`` or ``"demichel"``
    How the printer model weights the ink combinations (:func:`halftone.press.overlap.overlap_model`).
max_device_pixels : int or None
    The largest plate (device pixels) to make; None: :data:`MAX_BANDED_PIXELS` when the plates are
    screened in bands, :data:`MAX_WHOLE_PIXELS` when they are held whole.
allow_paths : sequence of folders
    Scene inputs: folders besides the scene file's own that the files it names may be in.
viewing_distance_mm : float
    The distance the print is seen from, in millimetres (default 300: a print held in the hand;
    from 50 to 100,000): the headline colour error (S-CIELAB) and the preview are the print as the
    eye sees it there (:mod:`halftone.press.viewing`).
max_memory : int, str or None
    The most memory the job may take, in bytes (or ``"8G"``, ``"512M"``:
    :func:`colorproc.memory.parse_bytes`); None: :func:`colorproc.memory.memory_limit`. The job's
    estimate (:func:`halftone.press.pipeline.estimate_memory`) is checked before any of its large
    arrays is made.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields, replace

import numpy as np

from colorproc.checks import check_choice, check_real
from colorproc.commands import PRINT_DEFAULTS
from colorproc.memory import memory_limit, parse_bytes

from ..screens import DEFAULT_ANGLES, SPOT_SHAPES
from .overlap import check_overlap_name
from .plates import PLATE_COMPRESSIONS

__all__ = ["PressOptions", "SEPARATIONS", "SCREENINGS", "EQUALIZE_SPACES", "MAX_BANDED_PIXELS",
           "MAX_WHOLE_PIXELS", "device_factor", "screening_method"]

#: Separation methods (without a profile).
SEPARATIONS = ("model", "naive")
#: Luminance equalisations before the separation.
EQUALIZE_SPACES = ("yiq", "hsi", "lab")
#: Screenings besides any :func:`halftone.dither` method name.
SCREENINGS = {"am": "AM (halftone.screen_cmyk)", "fm": "FM blue noise (halftone.screen_cmyk_fm)",
              "fm-ed": "FM error diffusion, Ostromoukhov (halftone.screen_cmyk_fm)"}
#: The screenings that run in one pass over bands of rows (:class:`halftone.press.screening.PageScreener`):
#: all of :data:`SCREENINGS`; the named dither methods are held whole.
BANDED_SCREENINGS = tuple(SCREENINGS)

#: The largest plate a job makes (device pixels per plate) when it screens in bands (AM or FM with a
#: whole-number dpi / ppi): 4.3 G, an A0 page at 1200 dpi is 2.2 G. Override with
#: ``max_device_pixels``.
MAX_BANDED_PIXELS = 1 << 32
#: ... and when it holds the plates whole (named methods, a fractional dpi / ppi): 268 M, about
#: 30 bytes each while screening and simulating (an A4 page at 1200 dpi is 140 M).
MAX_WHOLE_PIXELS = 1 << 28

#: The viewing distances a job takes, in millimetres: from closer than the eye focuses comfortably
#: (about 250 mm) to a billboard's.
MIN_VIEWING_MM, MAX_VIEWING_MM = 50.0, 100_000.0


def device_factor(dpi, ppi) -> float:
    """Device pixels per input pixel, ``dpi / ppi`` (a ``ValueError`` unless both are positive and
    ``ppi <= dpi``)."""
    dpi, ppi = float(dpi), float(ppi)
    if not (np.isfinite(dpi) and np.isfinite(ppi)) or dpi <= 0 or ppi <= 0:
        raise ValueError(f"dpi and ppi must be positive, got dpi={dpi}, ppi={ppi}")
    if ppi > dpi:
        raise ValueError(f"ppi ({ppi}) must not exceed the device dpi ({dpi})")
    return dpi / ppi


def screening_method(name) -> str:
    """The canonical screening name: ``am``, ``fm``, ``fm-ed`` or a :func:`halftone.dither` method
    (``ValueError`` listing them for anything else)."""
    from .. import METHODS, dither

    key = str(name).strip().lower().replace("_", "-")
    key = {"blue-noise-fm": "fm", "stochastic": "fm", "fm-error-diffusion": "fm-ed"}.get(key, key)
    if key in SCREENINGS:
        return key
    try:
        dither(np.full((2, 2), 0.5), key)
    except ValueError:
        raise ValueError(f"screening: expected am, fm, fm-ed or a halftone method ({', '.join(METHODS)}), "
                         f"got {name!r}") from None
    return key


def _positive_int(name, v, top):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= top:
        raise ValueError(f"{name}: expected an integer from 1 to {top}, got {v!r}")
    return int(v)


@dataclass(frozen=True, eq=False)
class PressOptions:
    """Every option of a print job (the fields are documented in :mod:`halftone.press.options`),
    checked and canonicalised when the object is made; ``replace(**changes)`` makes a checked copy."""

    dpi: float = PRINT_DEFAULTS["dpi"]
    lpi: float = PRINT_DEFAULTS["lpi"]
    ppi: float | None = PRINT_DEFAULTS["ppi"]
    gcr: float = PRINT_DEFAULTS["gcr"]
    ink_limit: float | None = PRINT_DEFAULTS["ink_limit_percent"] / 100.0
    angles: tuple = DEFAULT_ANGLES
    spot: object = "round"
    yn_n: float = 1.7
    equalize: str | None = None
    loupe_size: int = 128
    loupe_zoom: int = 4
    separation: str = "model"
    intent: str = "relative"
    linearize_tone: bool = True
    plate_compression: str = "deflate"
    render_method: str = "auto"
    print_width_mm: float | None = None
    render_target_error: float | None = None
    render_time_budget: float | None = None
    screening: str = "am"
    profile: object = None
    black_point_compensation: bool = False
    overlap: str = "screen"
    max_device_pixels: int | None = None
    max_memory: int | str | None = None
    allow_paths: tuple = ()
    viewing_distance_mm: float = PRINT_DEFAULTS["viewing_distance_mm"]

    def __post_init__(self):
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 - frozen
        put("loupe_size", _positive_int("loupe_size", self.loupe_size, 4096))
        put("loupe_zoom", _positive_int("loupe_zoom", self.loupe_zoom, 64))
        device_factor(self.dpi, self.dpi if self.ppi is None else self.ppi)
        if self.ppi is not None:
            put("ppi", float(self.ppi))
        put("dpi", float(self.dpi))
        lpi = float(self.lpi)
        if not 0 < lpi < self.dpi:
            raise ValueError(f"lpi must be in (0, dpi), got {lpi}")
        put("lpi", lpi)
        if self.equalize is not None:
            put("equalize", check_choice(self.equalize, EQUALIZE_SPACES, "equalize"))
        put("separation", check_choice(self.separation, SEPARATIONS, "separation"))
        put("overlap", check_overlap_name(self.overlap))
        if not isinstance(self.linearize_tone, (bool, np.bool_)):
            raise ValueError(f"linearize_tone: expected True or False, got {self.linearize_tone!r}")
        angles = self.angles
        if isinstance(angles, (str, bytes)) or not hasattr(angles, "__len__") or len(angles) != 4 or not all(
                isinstance(a, (int, float, np.integer, np.floating)) and not isinstance(a, bool) and math.isfinite(a)
                for a in angles):
            raise ValueError(f"angles: expected 4 finite screen angles in degrees (C, M, Y, K), got {angles!r}")
        put("angles", tuple(float(a) for a in angles))
        spots = (self.spot,) if isinstance(self.spot, str) else tuple(self.spot) if hasattr(self.spot, "__len__") else ()
        if len(spots) not in (1, 4):
            raise ValueError(f"spot: expected a spot shape or 4 of them (C, M, Y, K), got {self.spot!r}")
        spots = tuple(check_choice(v, tuple(SPOT_SHAPES), "spot") for v in spots)
        put("spot", spots[0] if isinstance(self.spot, str) else spots)
        put("screening", screening_method(self.screening))
        if self.profile is None and self.black_point_compensation:
            raise ValueError("black-point compensation applies to an ICC separation: give a profile")
        if self.profile is not None:
            from . import icc

            if self.separation != "model":
                raise ValueError(f"separation {self.separation!r} and an ICC profile exclude each other: the "
                                 "profile separates")
            put("intent", check_choice(self.intent, tuple(icc.ICC_INTENTS), "intent"))
            put("_icc", icc.load_profile(self.profile))
        else:
            from .separation import INTENTS

            put("intent", check_choice(self.intent, INTENTS, "intent"))
            put("_icc", None)
        put("plate_compression", check_choice(self.plate_compression, tuple(PLATE_COMPRESSIONS), "plate_compression"))
        limit = self.max_device_pixels
        if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit < 1):
            raise ValueError(f"max_device_pixels: expected a positive integer or None, got {limit!r}")
        if isinstance(self.allow_paths, (str, bytes)) or not all(isinstance(a, (str, os.PathLike))
                                                                  for a in self.allow_paths):
            raise ValueError(f"allow_paths: expected a list of folders, got {self.allow_paths!r}")
        put("allow_paths", tuple(os.fspath(a) for a in self.allow_paths))
        if self.max_memory is not None:
            put("max_memory", parse_bytes(self.max_memory, "max_memory"))
        w = self.print_width_mm
        if w is not None and not (isinstance(w, (int, float)) and not isinstance(w, bool) and math.isfinite(w)
                                  and w > 0):
            raise ValueError(f"print width must be a positive number of millimetres, got {w!r}")
        for name in ("render_target_error", "render_time_budget"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                                  or v <= 0):
                raise ValueError(f"{name}: expected a positive number or None, got {v!r}")
        gcr = check_real(self.gcr, "gcr")
        if not 0.0 <= gcr <= 1.0:
            raise ValueError(f"gcr: expected a value in [0, 1], got {self.gcr!r}")
        put("gcr", gcr)
        if self.ink_limit is not None:
            v = check_real(self.ink_limit, "ink_limit")
            if not 0.0 < v <= 4.0:
                raise ValueError(f"ink_limit: expected a total ink in (0, 4] (3.0 = 300 %), got {self.ink_limit!r}")
            put("ink_limit", v)
        d = check_real(self.viewing_distance_mm, "viewing_distance_mm")
        if not (math.isfinite(d) and MIN_VIEWING_MM <= d <= MAX_VIEWING_MM):
            raise ValueError(f"viewing_distance_mm: expected a distance in millimetres from {MIN_VIEWING_MM:g} to "
                             f"{MAX_VIEWING_MM:g}, got {self.viewing_distance_mm!r}")
        put("viewing_distance_mm", d)
        n = check_real(self.yn_n, "yn_n")
        if not (math.isfinite(n) and n >= 1.0):
            raise ValueError(f"yn_n: expected a Yule-Nielsen exponent >= 1, got {self.yn_n!r}")
        put("yn_n", n)

    def for_input(self, image) -> tuple["PressOptions", str]:
        """These options for ``image``, with ``ppi`` resolved when it is None (the file's resolution
        tag when it is a print's, else the default: :func:`colorproc.commands.input_ppi`), and how
        ``ppi`` was chosen, in words."""
        if self.ppi is not None:
            return self, "given"
        from colorproc.commands import input_ppi
        from colorproc.io import image_resolution

        dpi = image_resolution(image) if isinstance(image, (str, os.PathLike)) else None
        ppi, why = input_ppi(None, dpi)
        if ppi > self.dpi:
            raise ValueError(f"ppi: {why} is {ppi:g}, more than the device's {self.dpi:g} dpi; give a ppi "
                             f"(--ppi) of at most {self.dpi:g}")
        return self.replace(ppi=ppi), why

    def replace(self, **changes) -> "PressOptions":
        """A copy with ``changes``, checked like a new one."""
        return replace(self, **changes)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, in order."""
        return tuple(f.name for f in fields(cls))

    @property
    def factor(self) -> float:
        """Device pixels per input pixel, ``dpi / ppi`` (``ppi`` resolved: :meth:`for_input`)."""
        if self.ppi is None:
            raise ValueError("ppi: not resolved for an input yet (PressOptions.for_input)")
        return self.dpi / self.ppi

    @property
    def am(self) -> bool:
        return self.screening == "am"

    @property
    def banded(self) -> bool:
        """True when the page is screened and simulated in one pass over bands (AM or FM screens,
        :data:`BANDED_SCREENINGS`, with a whole number of device pixels per input pixel); else step
        by step, the plates held whole."""
        return self.screening in BANDED_SCREENINGS and float(self.factor).is_integer()

    @property
    def separation_method(self) -> str:
        """``"icc"`` with a profile, else :attr:`separation`."""
        return "icc" if self.profile is not None else self.separation

    @property
    def icc_profile(self):
        """The opened ICC profile (an ImageCms profile), or None."""
        return self._icc

    def memory_limit(self) -> int:
        """The most memory the job may take, in bytes."""
        return memory_limit() if self.max_memory is None else int(self.max_memory)

    def device_limit(self) -> int:
        """The largest plate this job makes, in device pixels."""
        if self.max_device_pixels is not None:
            return int(self.max_device_pixels)
        return MAX_BANDED_PIXELS if self.banded else MAX_WHOLE_PIXELS
