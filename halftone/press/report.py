"""What a print job tells its user: ``report.json`` (built by :func:`build_report`), the prepress
warnings, and what the AM screens actually use (:func:`screening_info`).

Every colour-error statistic is CIEDE2000 (:func:`colorproc.delta_e_2000`) summarised by
:func:`error_stats` (mean, 95th percentile, maximum); what each compares is stated beside it in the
report under ``metric``.
"""

from __future__ import annotations

import os

import numpy as np

from colorproc.cie import xyz_d65_to_lab_d50

from ..screens import DEFAULT_ANGLES, TABLE_SIZE, _table_layout
from .options import SCREENINGS
from .printer import PRIMARY_SOURCE

__all__ = ["PLATE_NAMES", "PLATE_TIFF_COMPRESSION", "MIN_CELL_LEVELS", "build_report", "error_stats",
           "screen_warnings", "screening_info"]

PLATE_NAMES = ("C", "M", "Y", "K")

#: How each ``plate_compression`` is stored (TIFF Compression tag).
PLATE_TIFF_COMPRESSION = {"deflate": "Adobe Deflate (8)", "group4": "CCITT Group 4 (4)",
                          "packbits": "PackBits (32773)", "none": "uncompressed (1)"}

#: Below this many tone levels in one AM cell (``(dpi / lpi)**2 + 1``) the report warns.
MIN_CELL_LEVELS = 33


def screen_warnings(dpi: float, lpi: float) -> list[str]:
    """The warnings an AM screen of ``lpi`` at ``dpi`` gives: a cell with fewer than
    :data:`MIN_CELL_LEVELS` tone levels bands smooth tones."""
    p = dpi / lpi
    levels = int(p * p) + 1
    if levels >= MIN_CELL_LEVELS:
        return []
    need = int(np.ceil(lpi * np.sqrt(MIN_CELL_LEVELS - 1)))
    return [f"the screen cell is {p:.2g} device pixels ({dpi:g} dpi / {lpi:g} lpi): one cell shows only "
            f"{levels} tone levels, so smooth tones band; raise the dpi (at least {need} for {lpi:g} lpi) "
            "or lower the lpi"]


def screening_info(dpi, lpi, angles=DEFAULT_ANGLES, spot="round") -> dict:
    """What the AM screens actually use: ruling, cell period, angle and number of tone levels per plate.

    Rulings and angles are used exactly as asked (no snapping). ``tone_levels``: distinct coverages
    of the threshold table, ``n**2 + 1`` for its ``n x n`` entries: for unrotated screens with a
    rational period the table ranks the device pixels of an ``n x n`` supercell (``kind``
    ``"supercell"``), so a flat patch prints exactly one of these levels; rotated screens use the
    ``64 x 64`` sub-cell table (``kind`` ``"rotated"``), sampled by ``period**2`` device pixels per cell.
    """
    p = float(dpi) / float(lpi)
    spots = [spot] * 4 if isinstance(spot, str) else list(spot)
    plates = {}
    for i, name in enumerate(PLATE_NAMES):
        a = float(angles[i])
        n, _ = _table_layout(p, a)
        exact = a % 90.0 == 0.0 and abs(n / p - round(n / p)) < 1e-9 and round(n / p) <= 8
        plates[name] = {"angle_deg": a, "spot": spots[i], "kind": "supercell" if exact else "rotated",
                        "table": [n, n], "tone_levels": n * n + 1,
                        "supercell_device_px": n if exact else None}
    return {"ruling_lpi": float(lpi), "dpi": float(dpi), "cell_period_device_px": p,
            "device_pixels_per_cell": p * p, "rotated_table_size": TABLE_SIZE, "plates": plates}


def error_stats(de) -> dict:
    """``mean``, ``p95`` and ``max`` of colour differences."""
    return {"mean": float(de.mean()), "p95": float(np.percentile(de, 95)), "max": float(de.max())}


def _input_label(image, scene: bool, render_result: bool) -> str:
    if isinstance(image, (str, os.PathLike)):
        return str(image)
    return "<scene>" if scene else "<render>" if render_result else "<array>"


def build_report(*, opts, image, source, page, separation, curves, screened, loupe_shape, errors,
                 files, times, memory=None) -> dict:
    """The report of a job: its inputs, parameters, separation, screens, ink and colour errors.

    ``opts`` the :class:`halftone.press.options.PressOptions`; ``source`` the loaded
    :class:`halftone.press.pipeline.Source`; ``page`` the original's shape; ``separation`` the
    :class:`halftone.press.pipeline.Separated`; ``screened`` the
    :class:`halftone.press.pipeline.Screened`; ``errors`` the comparison
    (:func:`halftone.press.pipeline.compare`); ``files`` the names written; ``times`` the steps'
    seconds (the dict is kept, so times added later show); ``memory`` the job's memory estimate and
    limit."""
    am = opts.am
    ink = separation.report
    primaries = separation.primaries
    mean_ink, max_total, mean_total = separation.ink_stats
    Hd, Wd = screened.device
    icc_profile = opts.icc_profile
    if icc_profile is not None:
        from . import icc

        profile = {
            **icc.profile_info(icc_profile), "black_point_compensation": bool(opts.black_point_compensation),
            "primaries_lab_d50": {n: [round(float(v), 2) for v in lab] for n, lab in zip(
                ("paper", "C", "M", "Y", "K", "CM", "CY", "MY", "CMY"),
                xyz_d65_to_lab_d50(primaries[[0, 8, 4, 2, 1, 12, 10, 6, 14]]))}}
    else:
        profile = None
    k = errors["k"]
    return {
        "warnings": screen_warnings(opts.dpi, opts.lpi) if am else [],
        "input": _input_label(image, source.scene, source.render_result),
        "sizes": {"image": list(page[:2]), "device": [Hd, Wd], "preview": list(screened.preview_shape),
                  "loupe": list(loupe_shape[:2]), "loupe_origin_device": list(screened.loupe_origin),
                  "loupe_crop_device": screened.loupe_crop, "loupe_zoom": int(opts.loupe_zoom)},
        "parameters": {"dpi": opts.dpi, "lpi": opts.lpi if am else None, "ppi": opts.ppi,
                       "device_pixels_per_image_pixel": opts.factor,
                       "gcr": opts.gcr, "ink_limit": opts.ink_limit,
                       "ink_limit_percent": None if opts.ink_limit is None else round(100.0 * opts.ink_limit, 6),
                       "angles": [float(a) for a in opts.angles] if am else None,
                       "spot": (opts.spot if isinstance(opts.spot, str) else list(opts.spot)) if am else None,
                       "yn_n": opts.yn_n,
                       "equalize": opts.equalize,
                       "screening": SCREENINGS.get(opts.screening, f"halftone.dither({opts.screening!r}) per plate"),
                       "screening_pass": "banded (halftone.press.screening)" if opts.banded else "step by step",
                       "plate_compression": opts.plate_compression,
                       "plate_format": "1-bit TIFF, WhiteIsZero (bit 1 = ink), PageName = the ink, "
                                       f"{PLATE_TIFF_COMPRESSION[opts.plate_compression]}",
                       "upsampling": "nearest",
                       "separation": opts.separation_method,
                       "intent": opts.intent if opts.separation_method in ("model", "icc") else None,
                       "tone_linearisation": curves is not None,
                       "printer_model": "Neugebauer + Yule-Nielsen, " + (
                           PRIMARY_SOURCE if icc_profile is None else
                           "primaries from the ICC profile (absolute colorimetric, 8-bit Lab through "
                           "LittleCMS)"),
                       "ink_overlap": separation.overlap.describe()},
        "profile": profile,
        "separation": ink,
        "screening": screening_info(opts.dpi, opts.lpi, opts.angles, opts.spot) if am else {"method": opts.screening},
        "tone_curves": None if curves is None else {c.plate: c.as_dict() for c in curves},
        "ink": {
            "definitions": {"area_touched": "fraction of device pixels inked on the plate (Ghostscript's "
                                            "inkcov)",
                            "mean_ink": "mean contone coverage of the separation (ink_cov)",
                            "max_total, mean_total": "total C+M+Y+K of the separation per pixel"},
            "area_touched": screened.area,
            "mean_ink": {n: float(mean_ink[i]) for i, n in enumerate(PLATE_NAMES)},
            "max_total": max_total,
            "mean_total": mean_total,
            "limit_report": {key: ink[key] for key in ("ink_limit", "pixels", "pixels_over_limit",
                                                       "max_total_after") if key in ink},
        },
        "color_error": {"metric": "CIEDE2000, original vs preview, at preview resolution (sRGB, D65)",
                        "subsample": (f"one pixel at a seeded random place in each {k} x {k} block"
                                      if k > 1 else "every pixel"),
                        **error_stats(errors["preview"])},
        "color_error_media_relative": {
            "metric": "CIEDE2000, original vs preview with the paper mapped back to display white "
                      "(XYZ scaled by white / paper), the relative intent's yardstick",
            **error_stats(errors["media_relative"])},
        "color_error_contone": {
            "metric": "CIEDE2000, separated image (after equalisation) vs the printer model's contone "
                      "colour of its separation (no screening), media-relative for the relative intent: "
                      "the separation and gamut-mapping error without the halftone's texture",
            **error_stats(errors["contone"])},
        "color_error_soft_proof": None if errors["soft_proof"] is None else {
            "metric": "CIEDE2000, original vs the ICC profile's own rendering of the separation "
                      "(soft-proof.png: LittleCMS, absolute colorimetric, no screening)",
            **error_stats(errors["soft_proof"])},
        "render": source.render,
        "memory": memory,
        "files": list(files),
        "time_s": times,
    }
