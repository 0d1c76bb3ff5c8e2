"""Separation and soft proofing through an ICC output profile, with LittleCMS.

When the user has a characterised press or printer, its ICC output profile replaces the built-in
printer model (:mod:`halftone.press.separation`) in the pipeline:

* :func:`separate_icc`: encoded sRGB -> the profile's CMYK by LittleCMS (the profile's own black
  generation and ink limit; ours is then enforced on top, see :func:`limit_ink`), with the rendering
  intent ``relative`` (media-relative colorimetric: display white -> paper, the default),
  ``absolute`` or ``perceptual``, and optionally black-point compensation.
* :func:`profile_primaries`: the 16 Neugebauer primaries of the profile's printer (paper, the solid
  inks and their overprints), read from its CMYK -> Lab table (absolute colorimetric, in float), so
  that the halftone simulation of the screened plates (:func:`halftone.press.printer.simulate_print`)
  prints with that printer's paper and inks.
* :func:`soft_proof`: CMYK -> sRGB through the profile (LittleCMS's prediction of the print as a
  whole, no screening), absolute colorimetric (the paper as paper) or relative.

The transforms run at 16 bits per channel (imagecodecs' binding of LittleCMS): a 4096-step ramp from
white to cyan separates into 4044 distinct levels of the C plate through Ghostscript's SWOP profile,
where LittleCMS at 8 bits (Pillow's ImageCms) gives 135; the Lab of the primaries is LittleCMS's float
transform, where 8-bit Lab knows them to about 0.2 L* and 0.5 a*/b*. Pillow's ImageCms opens, checks
and describes the profiles.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from colorproc.errors import ImageFileError

from colorproc.cie import lab_d50_to_xyz_d65

__all__ = ["ICC_INTENTS", "load_profile", "profile_info", "separate_icc", "profile_primaries", "soft_proof",
           "limit_ink"]

#: Rendering intents of the ICC path, with LittleCMS's numbers for them (lcms2.h).
ICC_INTENTS = {"relative": 1, "absolute": 3, "perceptual": 0}


def _cms():
    from PIL import Image, ImageCms

    return Image, ImageCms


def load_profile(profile):
    """Open an ICC output profile (a path, bytes, or an ImageCms profile) and check that it is a
    CMYK profile that converts to and from the PCS. Raises :class:`colorproc.ImageFileError` for a
    missing or unreadable file and :class:`ValueError` for a profile of the wrong kind."""
    Image, ImageCms = _cms()
    if isinstance(profile, ImageCms.ImageCmsProfile):
        prof, name = profile, "<profile>"
    elif isinstance(profile, (bytes, bytearray)):
        name = "<bytes>"
        try:
            prof = ImageCms.ImageCmsProfile(__import__("io").BytesIO(bytes(profile)))
        except (OSError, ImageCms.PyCMSError, TypeError, ValueError) as exc:
            raise ValueError(f"ICC profile: cannot read it ({exc})") from None
    else:
        name = os.fspath(profile)
        if not os.path.isfile(name):
            raise ImageFileError(name, "ICC profile not found")
        try:
            prof = ImageCms.getOpenProfile(name)
        except (OSError, ImageCms.PyCMSError) as exc:
            raise ImageFileError(name, f"not a readable ICC profile ({exc})") from None
    space = prof.profile.xcolor_space.strip()
    if space != "CMYK":
        raise ValueError(f"ICC profile {name}: a CMYK output profile is needed, this one is {space} "
                         f"({prof.profile.device_class.strip()} class)")
    for direction in (ImageCms.Direction.INPUT, ImageCms.Direction.OUTPUT):
        if not prof.profile.is_intent_supported(int(ImageCms.Intent.RELATIVE_COLORIMETRIC), int(direction)):
            raise ValueError(f"ICC profile {name}: it cannot convert both to and from CMYK (no colorimetric "
                             "tables)")
    return prof


def profile_info(profile) -> dict:
    """Description, class, version and media white point of a profile (for the report)."""
    Image, ImageCms = _cms()
    prof = load_profile(profile)
    p = prof.profile
    return {"description": ImageCms.getProfileDescription(prof).strip(), "class": p.device_class.strip(),
            "colour_space": p.xcolor_space.strip(), "version": float(p.version),
            "media_white_point_xyz": [float(v) for v in p.media_white_point[0]] if p.media_white_point else None}


def _intent(intent) -> int:
    """LittleCMS's number of the rendering intent ``intent`` (one of :data:`ICC_INTENTS`)."""
    if intent not in ICC_INTENTS:
        raise ValueError(f"intent: expected one of {', '.join(ICC_INTENTS)} with an ICC profile, got {intent!r}")
    return ICC_INTENTS[intent]


#: LittleCMS's black-point-compensation flag (lcms2.h).
_LCMS_BLACKPOINTCOMPENSATION = 0x2000


def _srgb16(rgb) -> np.ndarray:
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"separate_icc: expected (H, W, 3) encoded sRGB, got shape {arr.shape}")
    if arr.dtype == np.uint8:
        return arr.astype(np.uint16) * np.uint16(257)
    f = np.asarray(arr, dtype=np.float32)
    if f.size and not np.all(np.isfinite(f)):
        raise ValueError("separate_icc: the image has NaN or infinite values")
    return np.rint(np.clip(f, 0.0, 1.0) * 65535.0).astype(np.uint16)


def _transform(arr, src, dst, colorspace, outcolorspace, intent, flags=0, outdtype=None):
    """LittleCMS (imagecodecs.cms_transform) of ``arr`` (H, W, C) from profile ``src`` to ``dst``
    (ICC bytes or imagecodecs' built-in names)."""
    import imagecodecs

    return imagecodecs.cms_transform(np.ascontiguousarray(arr), src, dst, colorspace=colorspace,
                                     outcolorspace=outcolorspace, intent=_intent(intent), flags=flags,
                                     outdtype=outdtype)


@functools.lru_cache(maxsize=4)
def _builtin(name: str) -> bytes:
    """LittleCMS's own profile ``name`` (``"srgb"``, ``"lab4"``: Lab D50, ICC v4) as ICC bytes."""
    import imagecodecs

    return imagecodecs.cms_profile(name)


def limit_ink(cmyk, ink_limit):
    """Enforce a total-ink limit on a CMYK separation: where C+M+Y+K exceeds it, C, M and Y are
    scaled down together (black kept, as it carries the shadow detail; black alone is cut to the
    limit). Returns ``(cmyk, report)`` with the pixels over the limit and the totals before/after."""
    c = np.asarray(cmyk, dtype=np.float32)
    total = c.sum(axis=-1, dtype=np.float64)
    rep = {"ink_limit": None if ink_limit is None else float(ink_limit), "pixels": int(total.size),
           "max_total_before": float(total.max(initial=0.0))}
    if ink_limit is None:
        return c, {**rep, "pixels_over_limit": 0, "max_total_after": rep["max_total_before"]}
    limit = float(ink_limit)
    if not np.isfinite(limit) or not 0.0 < limit <= 4.0:
        raise ValueError(f"ink_limit: expected a total coverage in (0, 4], got {ink_limit!r}")
    over = total > limit
    out = c.copy()
    if over.any():
        k = np.minimum(out[..., 3][over], limit)
        cmy = out[..., :3][over].astype(np.float64)
        room = limit - k
        s = cmy.sum(axis=-1)
        scale = np.where(s > 0, np.minimum(1.0, room / np.where(s > 0, s, 1.0)), 0.0)
        # rounding down so that the float32 total never exceeds the limit
        new = np.nextafter((cmy * scale[:, None]).astype(np.float32), np.float32(0))
        out[..., :3][over] = np.maximum(new, 0)
        out[..., 3][over] = k
    after = out.sum(axis=-1, dtype=np.float64)
    return out, {**rep, "pixels_over_limit": int(over.sum()), "max_total_after": float(after.max(initial=0.0))}


def separate_icc(rgb, profile, *, intent: str = "relative", ink_limit: float | None = 3.0,
                 black_point_compensation: bool = False):
    """Separate encoded sRGB ``rgb`` (H, W, 3; float in [0, 1] or uint8) through an ICC output profile.

    Returns ``(cmyk, report)``: float32 coverages (H, W, 4) in [0, 1] (multiples of 1/65535) and a
    dict: ``method`` ``"icc"``, the profile's description, intent, the ink-limit report of
    :func:`limit_ink`."""
    Image, ImageCms = _cms()
    _intent(intent)
    prof = load_profile(profile)
    flags = _LCMS_BLACKPOINTCOMPENSATION if black_point_compensation else 0
    cmyk16 = _transform(_srgb16(rgb), _builtin("srgb"), prof.tobytes(), "rgb", "cmyk", intent, flags)
    cmyk = cmyk16.astype(np.float32) / np.float32(65535.0)
    cmyk, rep = limit_ink(cmyk, ink_limit)
    return cmyk, {"method": "icc", "profile": ImageCms.getProfileDescription(prof).strip(), "intent": intent,
                  "black_point_compensation": bool(black_point_compensation), "precision_bits": 16, **rep}


def profile_primaries(profile) -> np.ndarray:
    """The profile printer's 16 Neugebauer primaries as XYZ (D65-adapted, rows in
    :func:`halftone.press.printer.combination_index` order): each ink combination (solid or none, per
    plate) converted to Lab by the profile (absolute colorimetric, D50), then to XYZ as the built-in
    primaries are (Bradford to D65)."""
    prof = load_profile(profile)
    combos = np.array([[100.0 * ((i >> 3) & 1), 100.0 * ((i >> 2) & 1), 100.0 * ((i >> 1) & 1), 100.0 * (i & 1)]
                       for i in range(16)], np.float32).reshape(1, 16, 4)  # float CMYK: percent
    lab = _transform(combos, prof.tobytes(), _builtin("lab4"), "cmyk", "lab", "absolute",
                     outdtype=np.float32).reshape(16, 3).astype(np.float64)
    xyz = lab_d50_to_xyz_d65(lab)
    return np.maximum(xyz, 1e-6)


def soft_proof(cmyk, profile, *, intent: str = "absolute") -> np.ndarray:
    """The profile's prediction of a separation's print as encoded sRGB float32 (H, W, 3):
    CMYK -> sRGB by LittleCMS, ``absolute`` (paper as paper, like the preview) or ``relative``."""
    _intent(intent)
    prof = load_profile(profile)
    c = np.asarray(cmyk, dtype=np.float32)
    if c.ndim != 3 or c.shape[2] != 4:
        raise ValueError(f"soft_proof: expected (H, W, 4) coverages, got shape {c.shape}")
    c16 = np.rint(np.clip(c, 0.0, 1.0) * 65535.0).astype(np.uint16)
    rgb16 = _transform(c16, prof.tobytes(), _builtin("srgb"), "cmyk", "rgb", intent)
    return rgb16.astype(np.float32) / np.float32(65535.0)
