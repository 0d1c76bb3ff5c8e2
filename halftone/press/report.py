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
from .viewing import viewing_warnings

__all__ = ["PLATE_NAMES", "PLATE_TIFF_COMPRESSION", "MIN_CELL_LEVELS", "MIN_TONE_LEVELS", "MIN_ANGLE_APART_DEG",
           "MAX_OUT_OF_GAMUT_SHARE", "MAX_INK_LIMITED_SHARE", "GAMUT_DE", "build_report", "error_stats", "gamut_share", "percent_totals",
           "screen_warnings", "screening_info", "separation_warnings"]

PLATE_NAMES = ("C", "M", "Y", "K")

#: How each ``plate_compression`` is stored (TIFF Compression tag).
PLATE_TIFF_COMPRESSION = {"deflate": "Adobe Deflate (8)", "group4": "CCITT Group 4 (4)",
                          "packbits": "PackBits (32773)", "none": "uncompressed (1)"}

#: Below this many tone levels in one AM cell (``(dpi / lpi)**2 + 1``) the report warns that the
#: cell itself is too small, whatever its angle.
MIN_CELL_LEVELS = 33

#: A plate whose screen prints fewer tone levels than this (:func:`screening_info`'s
#: ``tone_levels``; an unrotated 8 x 8 device-pixel cell prints 65) steps its tints by more than 1/64
#: of full coverage, which a smooth vignette shows as bands.
MIN_TONE_LEVELS = 65

#: Two plates other than Y whose screen angles are closer than this (modulo 90 degrees: the cells are
#: a square lattice) beat into a moire the eye sees; the conventional angles keep C, M and K 30 degrees
#: apart and put Y, the least visible ink, 15 degrees from two of them.
MIN_ANGLE_APART_DEG = 15.0

#: A pixel whose separation alone (the printer model's contone colour, no screening) is more than this
#: CIEDE2000 from the original is visibly out of gamut.
GAMUT_DE = 5.0

#: The share of the compared pixels visibly out of gamut (:data:`GAMUT_DE`) above which the report
#: warns. Many sRGB photos have colours no CMYK press prints: at print-preview's defaults, the demo
#: has 7.7 % of its pixels beyond 5, scikit-image's chelsea 4.9 %, rocket 21 %, astronaut 30 %.
MAX_OUT_OF_GAMUT_SHARE = 0.10

#: The share of the page's pixels whose total ink the limit shaped above which the report warns.
MAX_INK_LIMITED_SHARE = 0.05


def _angle_apart(a: float, b: float) -> float:
    d = abs(float(a) - float(b)) % 90.0
    return min(d, 90.0 - d)


def screen_warnings(dpi: float, lpi: float, angles=DEFAULT_ANGLES, spot="round") -> list[str]:
    """The warnings AM screens of ``lpi`` at ``dpi`` and ``angles`` (C, M, Y, K) give: a cell with fewer
    than :data:`MIN_CELL_LEVELS` tone levels (smooth tones band), else each plate whose screen prints
    fewer than :data:`MIN_TONE_LEVELS`; and each pair of plates other than Y less than
    :data:`MIN_ANGLE_APART_DEG` apart (moire)."""
    p = dpi / lpi
    levels = int(p * p) + 1
    out = []
    if levels < MIN_CELL_LEVELS:
        need = int(np.ceil(lpi * np.sqrt(MIN_CELL_LEVELS - 1)))
        out.append(f"the screen cell is {p:.2g} device pixels ({dpi:g} dpi / {lpi:g} lpi): one cell shows only "
                   f"{levels} tone levels, so smooth tones band; raise the dpi (at least {need} for {lpi:g} lpi) "
                   "or lower the lpi")
    else:
        info = screening_info(dpi, lpi, angles, spot)["plates"]
        few = [n for n in PLATE_NAMES if info[n]["tone_levels"] < MIN_TONE_LEVELS]
        if few:
            names = " and ".join(f"the {n} plate ({info[n]['tone_levels']} levels)" for n in few)
            need = int(np.ceil(lpi * np.sqrt(MIN_TONE_LEVELS - 1)))
            verb = "prints" if len(few) == 1 else "print"
            out.append(f"{names} at {dpi:g} dpi / {lpi:g} lpi {verb} fewer than {MIN_TONE_LEVELS} tone levels, so "
                       f"smooth tints band; raise the dpi (at least {need} for {lpi:g} lpi) or lower the lpi")
    for i, a in enumerate(PLATE_NAMES):
        for j in range(i + 1, len(PLATE_NAMES)):
            b = PLATE_NAMES[j]
            if "Y" in (a, b):
                continue
            apart = _angle_apart(angles[i], angles[j])
            if apart < MIN_ANGLE_APART_DEG:
                out.append(f"the {a} and {b} screens are {apart:g} degrees apart ({float(angles[i]):g} and "
                           f"{float(angles[j]):g}): less than {MIN_ANGLE_APART_DEG:g} degrees beats into a visible "
                           "moire; keep C, M and K 30 degrees apart (the default angles 15, 75, 0, 45)")
    return out


def separation_warnings(separation: dict, contone_errors=None) -> list[str]:
    """The warnings a separation gives: more than :data:`MAX_INK_LIMITED_SHARE` of the pixels shaped
    by the ink limit (``separation``: the report of :func:`halftone.press.pipeline.separate`), more
    than :data:`MAX_OUT_OF_GAMUT_SHARE` of the compared pixels over :data:`GAMUT_DE` from the
    original in the separation alone (``contone_errors``: the comparison's ``contone`` differences)."""
    n = max(1, int(separation.get("pixels", 0)))
    out = []
    limited = int(separation.get("pixels_over_limit", 0))
    limit = separation.get("ink_limit")
    if limit is not None and limited / n > MAX_INK_LIMITED_SHARE:
        before = separation.get("max_total_before")
        upto = f" (they needed up to {100.0 * before:.0f} %)" if before is not None else ""
        out.append(f"{100.0 * limited / n:.1f} % of the pixels print at the total ink limit of "
                   f"{100.0 * limit:.0f} %{upto}: their colours were limited, dark tones lose detail")
    share = gamut_share(contone_errors)
    if share is not None and share > MAX_OUT_OF_GAMUT_SHARE:
        out.append(f"{100.0 * share:.1f} % of the pixels are out of the printer's gamut by more than "
                   f"{GAMUT_DE:g} CIEDE2000: they print visibly different (report.json gives the separation's "
                   "own difference)")
    return out


def gamut_share(contone_errors) -> float | None:
    """The share of ``contone_errors`` (CIEDE2000 of the separation alone) over :data:`GAMUT_DE`."""
    if contone_errors is None:
        return None
    de = np.asarray(contone_errors)
    return float(np.count_nonzero(de > GAMUT_DE)) / max(1, de.size)


#: Total-ink quantities (C + M + Y + K, 4.0 = 400 %) of the separation and ink reports, given in the
#: report in percent only, under these names.
_TOTALS_PERCENT = {"ink_limit": "ink_limit_percent", "max_total": "max_total_percent",
                   "mean_total": "mean_total_percent", "max_total_before": "max_total_before_percent",
                   "max_total_after": "max_total_after_percent"}


def percent_totals(report: dict) -> dict:
    """``report`` with its total-ink quantities (:data:`_TOTALS_PERCENT`) in percent, renamed so."""
    out = {}
    for key, value in report.items():
        if key in _TOTALS_PERCENT:
            out[_TOTALS_PERCENT[key]] = None if value is None else round(100.0 * float(value), 6)
        else:
            out[key] = value
    return out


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


def _subsample_words(k: int) -> str:
    return f"one pixel at a seeded random place in each {k} x {k} block" if k > 1 else "every pixel"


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
    viewing = dict(errors["viewing"])
    viewing_k = viewing.pop("subsample_block")
    return {
        "warnings": ([source.render["warning"]] if (source.render or {}).get("warning") else [])
                    + (screen_warnings(opts.dpi, opts.lpi, opts.angles, opts.spot) if am else [])
                    + separation_warnings(ink, errors["contone"])
                    + viewing_warnings(opts.ppi, opts.viewing_distance_mm),
        "input": _input_label(image, source.scene, source.render_result),
        "sizes": {"image": list(page[:2]), "print_mm": [round(25.4 * page[0] / opts.ppi, 2),
                                                         round(25.4 * page[1] / opts.ppi, 2)],
                  "device": [Hd, Wd], "preview": list(screened.preview_shape),
                  "loupe": list(loupe_shape[:2]), "loupe_origin_device": list(screened.loupe_origin),
                  "loupe_crop_device": screened.loupe_crop, "loupe_zoom": int(opts.loupe_zoom)},
        "parameters": {"dpi": opts.dpi, "lpi": opts.lpi if am else None, "ppi": opts.ppi,
                       "device_pixels_per_image_pixel": opts.factor,
                       "gcr": opts.gcr,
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
                           "primaries from the ICC profile (absolute colorimetric, float Lab through "
                           "LittleCMS)"),
                       "ink_overlap": separation.overlap.describe()},
        "profile": profile,
        "separation": percent_totals(ink),
        "screening": screening_info(opts.dpi, opts.lpi, opts.angles, opts.spot) if am else {"method": opts.screening},
        "tone_curves": None if curves is None else {c.plate: c.as_dict() for c in curves},
        "ink": {
            "definitions": {"area_touched": "fraction of device pixels inked on the plate (Ghostscript's "
                                            "inkcov)",
                            "mean_ink": "mean contone coverage of the separation, a fraction (ink_cov)",
                            "max_total_percent, mean_total_percent": "total C+M+Y+K of the separation "
                                                                     "per pixel, in percent (400 = every ink "
                                                                     "solid)"},
            "area_touched": screened.area,
            "mean_ink": {n: float(mean_ink[i]) for i, n in enumerate(PLATE_NAMES)},
            **percent_totals({"max_total": max_total, "mean_total": mean_total}),
            "limit_report": percent_totals({key: ink[key] for key in ("ink_limit", "pixels", "pixels_over_limit",
                                                                      "max_total_after") if key in ink}),
        },
        "color_error": {
            "metric": f"S-CIELAB (Zhang and Wandell 1997) at {viewing['viewing_distance_mm']:g} mm: CIEDE2000 of the "
                      "separated image (after equalisation) and the simulated print, both filtered as the eye "
                      f"sees them at that distance; the print {viewing['print']}",
            **viewing,
            "subsample": _subsample_words(viewing_k),
            **error_stats(errors["scielab"])},
        "color_error_per_pixel": {
            "metric": "CIEDE2000 pixel by pixel, original vs the unfiltered simulated print at preview resolution "
                      "(sRGB, D65): the halftone's texture at that resolution counts as error, which no viewer "
                      "sees at a normal distance",
            "subsample": _subsample_words(k),
            **error_stats(errors["preview"])},
        "color_error_contone": {
            "metric": "CIEDE2000, separated image (after equalisation) vs the printer model's contone "
                      "colour of its separation (no screening), media-relative for the relative intent: "
                      "the separation and gamut-mapping error without the halftone's texture",
            **error_stats(errors["contone"]),
            f"share_over_{GAMUT_DE:g}": gamut_share(errors["contone"])},
        "color_error_soft_proof": None if errors["soft_proof"] is None else {
            "metric": "CIEDE2000, original vs the ICC profile's own rendering of the separation "
                      "(soft-proof.png: LittleCMS, absolute colorimetric, no screening)",
            **error_stats(errors["soft_proof"])},
        "render": source.render,
        "memory": memory,
        "files": list(files),
        "time_s": times,
    }
