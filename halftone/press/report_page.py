"""``report.html``: one page a person reads to judge a print job, beside the files it shows.

The page is self-contained: its style is inline, it loads nothing from a network, and every
picture it shows is a file of the same folder (the preview, the loupe, the soft proof when there is
one, the pictures of :mod:`halftone.press.maps`), linked by its name. It says in plain words what
the colour error means, lists the warnings, and gives the job's parameters. A short inline script
marks any picture that fails to load, so a page copied without its pictures says so.
"""

from __future__ import annotations

import html
from pathlib import Path

from .maps import SCIELAB_STOPS

__all__ = ["REPORT_PAGE", "verdict", "write_report_page"]

REPORT_PAGE = "report.html"

_W = 380  # the pictures' width on the page, in CSS pixels: three to a row

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1240px;
       padding: 0 1em; color: #1d1d1f; background: #fafafa; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; margin-top: 1.8em; }
.summary { font-size: 1.1em; background: #fff; border-left: 4px solid #4a6fa5; padding: 0.6em 1em; }
.warnings li { background: #fff4d6; border-left: 4px solid #d9a400; padding: 0.3em 0.8em; margin: 0.3em 0;
               list-style: none; }
figure { display: inline-block; margin: 0 1.2em 1.2em 0; vertical-align: top; }
figure img { display: block; border: 1px solid #ccc; background: #fff; width: 100%; box-sizing: border-box; }
figure:not([style]) img { width: auto; max-width: 100%; }
figcaption { font-size: 0.9em; color: #555; }
img.map { image-rendering: pixelated; }
img.broken { min-width: 12em; min-height: 4em; border: 2px dashed #c00; }
.legend { height: 12px; width: 360px; border: 1px solid #ccc; }
.ticks { width: 360px; display: flex; justify-content: space-between; font-size: 0.8em; color: #555; }
table { border-collapse: collapse; background: #fff; }
td, th { padding: 0.25em 0.8em; border-bottom: 1px solid #e5e5e5; text-align: left; vertical-align: top; }
th { font-weight: 600; white-space: nowrap; }
"""

_SCRIPT = """
document.querySelectorAll("img").forEach(function (img) {
  function mark() {
    var ok = img.complete && img.naturalWidth > 0;
    img.setAttribute("data-loaded", ok ? "yes" : "no");
    if (!ok) { img.classList.add("broken"); img.alt = "missing: " + img.getAttribute("src"); }
  }
  if (img.complete) { mark(); } else { img.addEventListener("load", mark); img.addEventListener("error", mark); }
});
"""


def verdict(de_mean: float) -> str:
    """What a mean S-CIELAB difference means to a viewer, in words."""
    if de_mean < 1.0:
        return "too small to see"
    if de_mean < 3.0:
        return "visible only side by side with the original"
    if de_mean < 6.0:
        return "visible at a glance in places"
    return "obvious"


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _figure(src: str, caption: str, width: int | None = None, css: str = "") -> str:
    w = f' style="width: {int(width)}px"' if width else ""
    cls = f' class="{css}"' if css else ""
    alt = html.escape(html.unescape(caption.split("<")[0]), quote=True)
    return (f'<figure{w}><a href="{_e(src)}"><img src="{_e(src)}"{cls} alt="{alt}"></a>'
            f"<figcaption>{caption}</figcaption></figure>")


def _legend() -> str:
    stops = ", ".join(f"rgb({round(255 * r)}, {round(255 * g)}, {round(255 * b)}) {100 * v / SCIELAB_STOPS[-1][0]:.0f}%"
                      for v, (r, g, b) in SCIELAB_STOPS)
    ticks = "".join(f"<span>{v:g}{'+' if v == SCIELAB_STOPS[-1][0] else ''}</span>" for v, _ in SCIELAB_STOPS)
    return (f'<div class="legend" style="background: linear-gradient(to right, {stops})"></div>'
            f'<div class="ticks">{ticks}</div>')


def _parameters(report: dict) -> list[tuple[str, str]]:
    p, sizes, ce = report["parameters"], report["sizes"], report["color_error"]
    h, w = sizes["image"]
    mm_h, mm_w = sizes["print_mm"]
    rows = [("Input", _e(report["input"])),
            ("Print size", f"{mm_w:g} × {mm_h:g} mm ({w} × {h} pixels at {p['ppi']:g} ppi"
                           + ("" if p.get("ppi_source", "given") == "given" else f": {_e(p['ppi_source'])}") + ")"),
            ("Device", f"{p['dpi']:g} dpi, {sizes['device'][1]} × {sizes['device'][0]} pixels per plate")]
    if p.get("lpi") is not None:
        angles = ", ".join(f"{n} {a:g}°" for n, a in zip("CMYK", p["angles"]))
        spot = p["spot"] if isinstance(p["spot"], str) else ", ".join(p["spot"])
        rows.append(("Screen", f"AM, {p['lpi']:g} lines per inch, angles {angles}, {_e(spot)} dots"))
    else:
        rows.append(("Screen", _e(p["screening"])))
    sep = _e(p["separation"]) + (f", {_e(p['intent'])} intent" if p.get("intent") else "")
    limit = p.get("ink_limit_percent")
    rows += [("Separation", f"{sep}; grey-component replacement {p['gcr']:g}; total ink limit "
                            f"{'none' if limit is None else f'{limit:g} %'}"),
             ("Printer model", _e(p["printer_model"])),
             ("Viewed from", f"{ce['viewing_distance_mm']:g} mm ({ce['samples_per_degree']:g} preview pixels a "
                             "degree of visual angle)")]
    if report.get("render"):
        rows.append(("Rendered by", _e(report["render"].get("method"))))
    return rows


def page_html(report: dict, files) -> str:
    """The page's HTML for ``report`` (:func:`halftone.press.report.build_report`) and the names of
    the files written beside it."""
    files = list(files)
    ce, alone, px = report["color_error"], report["color_error_contone"], report["color_error_per_pixel"]
    d = ce["viewing_distance_mm"]
    summary = (f"Seen from {d:g} mm, the simulated print differs from the image by <b>{ce['mean']:.2f}</b> on "
               f"average (S-CIELAB, CIEDE2000 of what the eye sees; 95 % of the print within "
               f"{ce['p95']:.2f}): {verdict(ce['mean'])}. The separation alone, before any screen, "
               f"accounts for {alone['mean']:.2f} (the colours this printer cannot make and how they "
               f"were brought in); pixel by pixel, counting the dots themselves, the difference would be "
               f"{px['mean']:.2f}.")
    warnings = report.get("warnings") or []
    warn = ("<ul class=\"warnings\">" + "".join(f"<li>{_e(w)}</li>" for w in warnings) + "</ul>") if warnings \
        else "<p>No warnings.</p>"
    pictures = [_figure("thumb-original.png", "The original (reduced)", _W)]
    pictures.append(_figure("preview.png", f"The simulated print as seen from {d:g} mm "
                            "(<a href=\"preview.png\">preview.png</a>, full size)", _W))
    if "soft-proof.png" in files:
        pictures.append(_figure("soft-proof.png", "The ICC profile's own prediction of the separation "
                                "(soft proof, no screen)", _W))
    loupe = report["sizes"]["loupe_zoom"]
    pictures.append(_figure("loupe.png", f"The loupe: the centre at device resolution, {loupe}× magnified", _W,
                            "map"))
    maps = [_figure("map-scielab.png", f"Where the eye sees a difference from {d:g} mm (S-CIELAB):"
                    + _legend(), _W, "map"),
            _figure("map-ink.png", "Total ink: white none, black 400 %; red where the ink limit holds it back",
                    _W, "map"),
            _figure("map-gamut.png", "Green: colours this printer cannot make (the separation alone more "
                    "than 5 CIEDE2000 from the original)", _W, "map")]
    plates = _figure("thumb-plates.png", "The plates' coverage: C, M, Y, K", 800, "map")
    params = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in _parameters(report))
    listing = "".join(f'<li><a href="{_e(n)}">{_e(n)}</a></li>' for n in files)
    title = f"Print preview of {_e(Path(str(report['input'])).name)}"
    return (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n"
            f"<style>{_STYLE}</style>\n</head>\n<body>\n<h1>{title}</h1>\n<p class=\"summary\">{summary}</p>\n"
            f"<h2>Warnings</h2>\n{warn}\n<h2>The image and its print</h2>\n{''.join(pictures)}\n"
            f"<h2>What differs, and where</h2>\n{''.join(maps)}\n<h2>Plates</h2>\n{plates}\n"
            f"<h2>Parameters</h2>\n<table>{params}</table>\n<h2>Files</h2>\n<ul>{listing}</ul>\n"
            f"<script>{_SCRIPT}</script>\n</body>\n</html>\n")


def write_report_page(folder, report: dict, files) -> str:
    """Write ``report.html`` into ``folder``; returns its name."""
    # a file name that is not UTF-8 (its undecodable bytes kept as surrogates) shows as U+FFFD
    (Path(folder) / REPORT_PAGE).write_text(page_html(report, files), encoding="utf-8", errors="replace")
    return REPORT_PAGE
