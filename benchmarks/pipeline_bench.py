"""The pipeline area: ``print-preview`` against Ghostscript's ``tiffsep1`` on the same page, A4 to A0.

The pages: scikit-image's ``astronaut`` scaled (bicubic) to A4 (2480 x 3508), A2 (4961 x 7016) and
A0 (9933 x 14043) at 300 ppi (quick: A6 and A5), written as PNG and placed in a PDF by ``img2pdf`` at
300 dpi. Both sides make four 1-bit plates at 1200 dpi (an A0 plate is 39,732 x 56,172 device
pixels), compressed:

- **Ghostscript** ``gs -dSAFER -dBATCH -dNOPAUSE -sDEVICE=tiffsep1 -r1200`` on the PDF (one
  process; its own separation and screening: 45 degrees for every plate at 1200 dpi, as its
  documentation and our measurements say), plates as G4 TIFF.
- **printkit** ``print_preview`` on the PNG at ``ppi=300, dpi=1200, lpi=150`` and its defaults
  otherwise (printer-model separation, rotated AM screens, the simulated preview and loupe, the
  separation TIFF, the report), in a fresh process.

Each side runs in its own child process (``repeat`` times on A4, once on the larger pages, the best
kept); wall time and the child's peak resident memory (``ru_maxrss``) are recorded, with printkit's
per-step times from its ``report.json``. Without Ghostscript (Debian ``ghostscript``) or img2pdf the
peer is skipped with the reason. Writes ``benchmarks/results/pipeline.json`` and ``pipeline.png``.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TITLE = "print-preview against Ghostscript tiffsep1: a photo page, A4 to A0, to four 1-bit plates at 1200 dpi"
SCHEMA = "printkit-pipeline-bench/2"

#: The pages at 300 ppi (ISO 216 sizes, width x height in pixels).
PAGES = {"A4": (2480, 3508), "A2": (4961, 7016), "A0": (9933, 14043)}
QUICK_PAGES = {"A6": (1240, 1748), "A5": (1748, 2480)}


def _page(size, folder: Path) -> tuple[Path, Path | None, str]:
    import cv2
    import skimage.data

    from colorproc.io import write_image

    w, h = size
    img = cv2.resize(skimage.data.astronaut(), (w, h), interpolation=cv2.INTER_CUBIC)
    png = folder / "page.png"
    write_image(png, img, dpi=300)
    try:
        import img2pdf
    except ImportError as exc:
        return png, None, f"img2pdf is not installed ({exc})"
    import warnings

    from PIL import Image

    pdf = folder / "page.pdf"
    layout = img2pdf.get_fixed_dpi_layout_fun((300, 300))
    with warnings.catch_warnings():  # an A0 page is past Pillow's bomb warning; we made it ourselves
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        pdf.write_bytes(img2pdf.convert(str(png), layout_fun=layout))
    return png, pdf, ""


def _child(cmd, cwd, env=None) -> tuple[float, float, str]:
    """(wall seconds, peak RSS MiB of this child, stderr tail), in a wrapper process so that
    ``ru_maxrss`` is this command's alone."""
    wrapper = ("import resource, subprocess, sys, time, json\n"
               "t = time.perf_counter()\n"
               "p = subprocess.run(json.loads(sys.argv[1]), capture_output=True, text=True)\n"
               "dt = time.perf_counter() - t\n"
               "rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024\n"
               "print(json.dumps([p.returncode, dt, rss, p.stderr[-2000:]]))\n")
    out = subprocess.run([sys.executable, "-c", wrapper, json.dumps(cmd)], capture_output=True, text=True,
                         cwd=cwd, env=env, timeout=1800)
    rc, dt, rss, err = json.loads(out.stdout.strip().splitlines()[-1])
    if rc != 0:
        raise RuntimeError(f"{cmd[0]} failed ({rc}): {err.strip()[-500:]}")
    return dt, rss, err


def _gs_row(pdf, work, repeat, page) -> dict:
    gs = shutil.which("gs")
    best = None
    for k in range(repeat):
        d = work / f"gs-{page}-{k}"
        d.mkdir()
        dt, rss, _ = _child([gs, "-q", "-dSAFER", "-dBATCH", "-dNOPAUSE", "-sDEVICE=tiffsep1", "-r1200",
                             f"-sOutputFile={d / 'plate%d.tif'}", str(pdf)], work)
        best = (dt, rss) if best is None or dt < best[0] else best
        files = sorted(p.name for p in d.iterdir())
        size_mb = sum(p.stat().st_size for p in d.iterdir()) / 2**20
        shutil.rmtree(d)
    return {"page": page, "name": "Ghostscript tiffsep1", "role": "peer", "seconds": best[0],
            "peak_rss_mib": best[1], "files": files, "output_mib": size_mb,
            "version": subprocess.run([gs, "--version"], capture_output=True, text=True).stdout.strip()}


def _ours_row(png, work, repeat, page, root) -> dict:
    code = ("import sys, json\nfrom halftone.press.pipeline import print_preview\n"
            "r = print_preview(sys.argv[1], sys.argv[2], dpi=1200, ppi=300, lpi=150)\n"
            "print(json.dumps(r.get('time_s', {})))\n")
    best = None
    env = {**os.environ, "PYTHONPATH": str(root) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    for k in range(repeat):
        d = work / f"ours-{page}-{k}"
        dt, rss, _ = _child([sys.executable, "-c", code, str(png), str(d)], work, env=env)
        report = json.loads((d / "report.json").read_text())
        sizes = {p.name: p.stat().st_size for p in d.iterdir()}
        best = (dt, rss, report, sizes) if best is None or dt < best[0] else best
        shutil.rmtree(d)
    dt, rss, report, sizes = best
    return {"page": page, "name": "printkit print_preview", "role": "ours", "seconds": dt, "peak_rss_mib": rss,
            "steps_s": report.get("time_s"),
            "output_mib": sum(v for n, v in sizes.items() if n.startswith("plate-")) / 2**20,
            "all_outputs_mib": sum(sizes.values()) / 2**20, "colour_error": report.get("color_error")}


def run(config, out_dir, *, chart=True, stream=None, log=None) -> dict:
    from .harness import finish_run, machine_info

    stream = sys.stdout if stream is None else stream
    out_dir = Path(out_dir)
    started = time.perf_counter()
    pages = QUICK_PAGES if config.quick else PAGES
    repeat = 1 if config.quick else max(1, min(config.repeat, 2))
    work = Path(tempfile.mkdtemp(prefix="printkit-pipeline-"))
    root = Path(__file__).resolve().parent.parent
    result = {"schema": SCHEMA, "area": "pipeline", "title": TITLE, "mode": "quick" if config.quick else "full",
              "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "machine": machine_info(),
              "pages": {name: {"pixels": list(size), "ppi": 300, "dpi": 1200, "lpi": 150,
                               "source": "skimage astronaut, bicubic"} for name, size in pages.items()},
              "rows": [], "ratios": {}, "chart": None}
    try:
        for i, (name, size) in enumerate(pages.items()):
            png, pdf, why = _page(size, work)
            if shutil.which("gs") is None:
                why = why or "Ghostscript (gs) is not installed (Debian package ghostscript)"
            n = repeat if i == 0 else 1
            if not why:
                result["rows"].append(_gs_row(pdf, work, n, name))
            else:
                result["peer_skipped"] = why
            result["rows"].append(_ours_row(png, work, n, name, root))
            rows = {r["role"]: r for r in result["rows"] if r["page"] == name}
            if log:
                log.write("  " + ", ".join(f"{name} {r['name']}: {r['seconds']:.2f} s, {r['peak_rss_mib']:.0f} MiB"
                                           for r in rows.values()) + "\n")
            if "peer" in rows:
                result["ratios"][name] = {"time_ours_over_gs": rows["ours"]["seconds"] / rows["peer"]["seconds"],
                                          "memory_ours_over_gs": rows["ours"]["peak_rss_mib"] / rows["peer"]["peak_rss_mib"]}
            for f in (png, pdf):
                if f is not None:
                    f.unlink(missing_ok=True)
        ours = [r for r in result["rows"] if r["role"] == "ours"]
        first, last = ours[0], ours[-1]
        area = np.prod(pages[last["page"]]) / np.prod(pages[first["page"]])
        result["growth"] = {"pages": [first["page"], last["page"]], "area": float(area),
                            "time": last["seconds"] / first["seconds"],
                            "memory": last["peak_rss_mib"] / first["peak_rss_mib"]}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    finish_run("pipeline", result, out_dir, chart=chart, draw=_chart, table=_table, stream=stream, started=started)
    return result


def _table(result) -> str:
    lines = [f"## {result['title']}", "", "| page | contestant | seconds | peak memory MiB | plates MiB |",
             "|---|---|---:|---:|---:|"]
    for r in result["rows"]:
        lines.append(f"| {r['page']} | {r['name']} | {r['seconds']:.2f} | {r['peak_rss_mib']:.0f} | "
                     f"{r.get('output_mib', 0):.1f} |")
    if "peer_skipped" in result:
        lines.append(f"\nGhostscript skipped: {result['peer_skipped']}")
    for page, ratio in result.get("ratios", {}).items():
        lines.append(f"\n{page}: time ours / Ghostscript {ratio['time_ours_over_gs']:.2f}, memory "
                     f"{ratio['memory_ours_over_gs']:.2f}")
    g = result.get("growth")
    if g:
        lines.append(f"\n{g['pages'][1]} against {g['pages'][0]}: {g['area']:.1f}x the area, {g['time']:.2f}x the time, "
                     f"{g['memory']:.2f}x the peak memory")
    ours = next(r for r in result["rows"] if r["role"] == "ours")
    if ours.get("steps_s"):
        lines.append(f"\nprintkit steps on {ours['page']} (s): " + ", ".join(
            f"{k} {v:.2f}" for k, v in ours["steps_s"].items() if isinstance(v, (int, float))))
    return "\n".join(lines) + "\n"


def _chart(result, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for role, colour, label in (("peer", "C1", "Ghostscript tiffsep1"), ("ours", "C0", "printkit print_preview")):
        rows = [r for r in result["rows"] if r["role"] == role]
        if not rows:
            continue
        area = [np.prod(result["pages"][r["page"]]["pixels"]) / 1e6 for r in rows]
        a.plot(area, [r["seconds"] for r in rows], "o-", color=colour, label=label)
        b.plot(area, [r["peak_rss_mib"] for r in rows], "o-", color=colour, label=label)
        for x, r in zip(area, rows):
            a.annotate(r["page"], (x, r["seconds"]), fontsize=7, textcoords="offset points", xytext=(3, 3))
    a.set_xlabel("input megapixels at 300 ppi")
    a.set_ylabel("seconds to four 1-bit plates at 1200 dpi")
    b.set_xlabel("input megapixels at 300 ppi")
    b.set_ylabel("peak resident memory, MiB")
    a.legend(fontsize=8)
    b.set_ylim(bottom=0)
    fig.suptitle(result["title"], fontsize=9)
    fig.tight_layout()
    from .harness import _atomic_write

    _atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), "wb")
    plt.close(fig)
