"""The pipeline area: ``print-preview`` against Ghostscript's ``tiffsep1`` on the same A4 page.

The page: scikit-image's ``astronaut`` scaled (bicubic) to A4 at 300 ppi, 2480 x 3508 pixels
(quick: A6, 1240 x 1748), written as PNG and placed in a PDF by ``img2pdf`` at 300 dpi. Both sides
make four 1-bit plates at 1200 dpi (about 9,900 x 14,000 device pixels each on A4), compressed:

- **Ghostscript** ``gs -dSAFER -dBATCH -dNOPAUSE -sDEVICE=tiffsep1 -r1200`` on the PDF (one
  process; its own separation and screening: 45 degrees for every plate at 1200 dpi, as its
  documentation and our measurements say), plates as G4 TIFF.
- **printkit** ``print_preview`` on the PNG at ``ppi=300, dpi=1200`` and its defaults otherwise
  (printer-model separation, rotated AM screens, the simulated preview and loupe, the report), in a
  fresh process.

Each side runs in its own child process (``repeat`` times, the best kept); wall time and the
child's peak resident memory (``ru_maxrss``) are recorded, with printkit's per-step times from its
``report.json``. Without Ghostscript (Debian ``ghostscript``) or img2pdf the peer is skipped with the
reason. Writes ``benchmarks/results/pipeline.json`` and ``pipeline.png``.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TITLE = "print-preview against Ghostscript tiffsep1: an A4 photo page to four 1-bit plates at 1200 dpi"
SCHEMA = "printkit-pipeline-bench/1"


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
    pdf = folder / "page.pdf"
    layout = img2pdf.get_fixed_dpi_layout_fun((300, 300))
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


def run(config, out_dir, *, chart=True, stream=None, log=None) -> dict:
    from .harness import machine_info, write_json_atomic

    stream = sys.stdout if stream is None else stream
    out_dir = Path(out_dir)
    started = time.perf_counter()
    size = (1240, 1748) if config.quick else (2480, 3508)
    repeat = 1 if config.quick else max(1, min(config.repeat, 2))
    work = Path(tempfile.mkdtemp(prefix="printkit-pipeline-"))
    root = Path(__file__).resolve().parent.parent
    result = {"schema": SCHEMA, "area": "pipeline", "title": TITLE, "mode": "quick" if config.quick else "full",
              "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "machine": machine_info(),
              "page": {"pixels": list(size), "ppi": 300, "dpi": 1200, "source": "skimage astronaut, bicubic"},
              "rows": [], "chart": None}
    try:
        png, pdf, why = _page(size, work)
        gs = shutil.which("gs")
        if gs is None:
            why = why or "Ghostscript (gs) is not installed (Debian package ghostscript)"
        if not why:
            best = None
            for k in range(repeat):
                d = work / f"gs{k}"
                d.mkdir()
                dt, rss, _ = _child([gs, "-q", "-dSAFER", "-dBATCH", "-dNOPAUSE", "-sDEVICE=tiffsep1", "-r1200",
                                     f"-sOutputFile={d / 'plate%d.tif'}", str(pdf)], work)
                best = (dt, rss) if best is None or dt < best[0] else best
                files = sorted(p.name for p in d.iterdir())
                size_mb = sum(p.stat().st_size for p in d.iterdir()) / 2**20
                if k < repeat - 1:
                    shutil.rmtree(d)
            result["rows"].append({"name": "Ghostscript tiffsep1", "role": "peer", "seconds": best[0],
                                   "peak_rss_mib": best[1], "files": files, "output_mib": size_mb,
                                   "version": subprocess.run([gs, "--version"], capture_output=True,
                                                             text=True).stdout.strip()})
            if log:
                log.write(f"  gs: {best[0]:.2f} s, {best[1]:.0f} MiB\n")
        else:
            result["peer_skipped"] = why
        code = ("import sys, json\nfrom halftone.press.pipeline import print_preview\n"
                "r = print_preview(sys.argv[1], sys.argv[2], dpi=1200, ppi=300)\n"
                "print(json.dumps(r.get('time_s', {})))\n")
        best = None
        for k in range(repeat):
            d = work / f"ours{k}"
            env = {**os.environ, "PYTHONPATH": str(root) + os.pathsep + os.environ.get("PYTHONPATH", "")}
            dt, rss, _ = _child([sys.executable, "-c", code, str(png), str(d)], work, env=env)
            report = json.loads((d / "report.json").read_text())
            best = (dt, rss, report) if best is None or dt < best[0] else best
            if k < repeat - 1:
                shutil.rmtree(d)
        dt, rss, report = best
        d = work / f"ours{repeat - 1}"
        result["rows"].append({"name": "printkit print_preview", "role": "ours", "seconds": dt, "peak_rss_mib": rss,
                               "steps_s": report.get("time_s"), "output_mib": sum(
                                   p.stat().st_size for p in d.iterdir() if p.name.startswith("plate-")) / 2**20,
                               "all_outputs_mib": sum(p.stat().st_size for p in d.iterdir()) / 2**20,
                               "colour_error": report.get("color_error")})
        if log:
            log.write(f"  ours: {dt:.2f} s, {rss:.0f} MiB\n")
        peer = next((r for r in result["rows"] if r["role"] == "peer"), None)
        if peer:
            result["ratio_time_ours_over_gs"] = dt / peer["seconds"]
            result["ratio_memory_ours_over_gs"] = rss / peer["peak_rss_mib"]
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if chart:
        try:
            _chart(result, out_dir / "pipeline.png")
            result["chart"] = "pipeline.png"
        except ImportError as exc:
            result["chart_skipped"] = f"matplotlib is not installed (the 'bench' extra): {exc}"
    result["duration_s"] = time.perf_counter() - started
    write_json_atomic(out_dir / "pipeline.json", result)
    stream.write(_table(result))
    return result


def _table(result) -> str:
    lines = [f"## {result['title']}", "", "| contestant | seconds | peak memory MiB | plates MiB |", "|---|---|---|---|"]
    for r in result["rows"]:
        lines.append(f"| {r['name']} | {r['seconds']:.2f} | {r['peak_rss_mib']:.0f} | {r.get('output_mib', 0):.1f} |")
    if "peer_skipped" in result:
        lines.append(f"\nGhostscript skipped: {result['peer_skipped']}")
    if "ratio_time_ours_over_gs" in result:
        lines.append(f"\ntime ours / Ghostscript {result['ratio_time_ours_over_gs']:.2f}, memory "
                     f"{result['ratio_memory_ours_over_gs']:.2f}")
    ours = next(r for r in result["rows"] if r["role"] == "ours")
    if ours.get("steps_s"):
        lines.append("\nprintkit steps (s): " + ", ".join(f"{k} {v:.2f}" for k, v in ours["steps_s"].items()
                                                         if isinstance(v, (int, float))))
    return "\n".join(lines) + "\n"


def _chart(result, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    names = [r["name"] for r in result["rows"]]
    a.barh(names, [r["seconds"] for r in result["rows"]], color=["C1" if r["role"] == "peer" else "C0"
                                                                  for r in result["rows"]])
    a.set_xlabel("seconds, A4 page to four 1-bit plates at 1200 dpi")
    ours = next(r for r in result["rows"] if r["role"] == "ours")
    steps = {k: v for k, v in (ours.get("steps_s") or {}).items() if isinstance(v, (int, float)) and k != "total"}
    b.bar(list(steps), list(steps.values()))
    b.set_ylabel("seconds per step (printkit)")
    b.tick_params(axis="x", rotation=30)
    fig.suptitle(result["title"], fontsize=9)
    fig.tight_layout()
    from .harness import _atomic_write

    _atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), "wb")
    plt.close(fig)
