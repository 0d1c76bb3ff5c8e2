"""The gi area: error against time on the bundled Cornell box for the global-illumination methods.

Every point is one measured render of ``cornell-box`` at 128 x 128 (quick: 64 x 64): its wall time and
its relative RMSE of luminance against Mitsuba 3 (``scalar_rgb``, the scene from Mitsuba's own
``mi.cornell_box()``, box pixel filter), over the pixels that see geometry with the light and the 2
pixels around it excluded, ``sqrt(mean((Y - Y_ref)^2)) / mean(Y_ref)`` (the definition of
``benchmarks.raytrace_mitsuba``). References: Mitsuba's ``direct`` integrator for our direct lighting,
its ``path`` integrator with ``max_depth=-1`` for everything else, at :data:`REFERENCE_SPP` samples per
pixel (their own noise is in the result); rendered once and cached under the printkit cache folder
(``PRINTKIT_CACHE_DIR``, else ``~/.cache/printkit``).

Series: the ray tracer's direct light against spp; the path tracer (``indirect=True``) against spp;
radiosity against the patch count (Gauss-Seidel, adaptive) and against progressive-refinement shots
on a uniform mesh of 1,000 patches (the ambient term shown during progress); the two-pass method against patches and gather rays; and the primary visibility of the ray
caster through the BVH, the uniform grid and no acceleration (the same picture; time only). Without
Mitsuba (``pip install mitsuba``) the area stops with the reason. Writes ``benchmarks/results/gi.json``
and ``gi.png``.
"""

from __future__ import annotations

import datetime as _dt
import sys
import time
from pathlib import Path

import numpy as np

from .mitsuba_ref import cached_render, comparison_mask, rel_rmse

TITLE = "global illumination: error against time on the Cornell box, against Mitsuba 3"
SCHEMA = "printkit-gi-bench/1"
REFERENCE_SPP = 4096


def _reference(size: int, kind: str, spp: int, log) -> np.ndarray:
    return cached_render("cornell-box", size, kind, spp, log=log)


def run(config, out_dir, *, chart=True, stream=None, log=None) -> dict:
    import render3d
    from render3d.visibility import raycast

    from .harness import finish_run, machine_info, write_json_atomic

    stream = sys.stdout if stream is None else stream
    out_dir = Path(out_dir)
    started = time.perf_counter()
    size = 64 if config.quick else 128
    result = {"schema": SCHEMA, "area": "gi", "title": TITLE, "mode": "quick" if config.quick else "full",
              "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "machine": machine_info(),
              "size": size, "reference_spp": REFERENCE_SPP, "rows": [], "chart": None}
    try:
        import mitsuba  # noqa: F401
    except ImportError as exc:
        result["skipped"] = f"Mitsuba 3 is not installed (pip install mitsuba): {exc}"
        write_json_atomic(out_dir / "gi.json", result)
        stream.write(f"gi: skipped: {result['skipped']}\n")
        return result
    ref_direct = _reference(size, "direct", REFERENCE_SPP, log)
    ref_path = _reference(size, "path", REFERENCE_SPP, log)
    flat = render3d.flatten(render3d.scenes.load("cornell-box"))
    mask = comparison_mask(flat, render3d.render(flat, size, size).primitive_id)
    render3d.render(flat, 16, 16, method="raytrace", spp=1)  # compile outside the timings
    render3d.render(flat, 16, 16, method="radiosity", max_patches=50)

    def point(series, x, fn, ref):
        t0 = time.perf_counter()
        img = fn()
        dt = time.perf_counter() - t0
        row = {"series": series, "x": x, "seconds": dt, "rel_rmse": rel_rmse(img, ref, mask)}
        result["rows"].append(row)
        if log:
            log.write(f"  {series} {x}: {dt:.2f} s, {100 * row['rel_rmse']:.2f} %\n")
            log.flush()

    spps = [1, 4, 16] if config.quick else [1, 4, 16, 64]
    for spp in spps:
        point("ray tracer, direct (spp, 4 light samples)", spp,
              lambda: render3d.render(flat, size, size, method="raytrace", spp=spp, light_samples=4,
                                      max_depth=0).image, ref_direct)
    for spp in spps[1:]:
        point("path tracer (spp)", spp,
              lambda: render3d.render(flat, size, size, method="raytrace", spp=spp, indirect=True).image, ref_path)
    patches = [200, 500, 1000] if config.quick else [200, 500, 1000, 2000]
    for n in patches:
        point("radiosity, Gauss-Seidel (patches)", n,
              lambda: render3d.render(flat, size, size, method="radiosity", max_patches=n, solver="gauss-seidel",
                                      supersample=3).image, ref_path)
    for shots in ([100, 1000] if config.quick else [30, 100, 300, 1000, 3000, 10000]):
        point("radiosity, progressive at 1,000 patches (shots)", shots,
              lambda: render3d.render(flat, size, size, method="radiosity", max_patches=1000, initial_patches=1000,
                                      max_rounds=0, solver="progressive", max_iterations=shots, tol=1e-12,
                                      supersample=3).image, ref_path)
    for n, g in ([(500, 16), (1000, 64)] if config.quick else [(500, 16), (1000, 64), (2000, 64), (2000, 256)]):
        point("two-pass (patches x gather rays)", f"{n} x {g}",
              lambda: render3d.render(flat, size, size, method="two-pass", max_patches=n, gather=g, spp=16,
                                      light_samples=4).image, ref_path)
    big = 512 if not config.quick else 256
    for accel in ("bvh", "grid", "none"):
        raycast.visibility(flat, 16, 16, accel=accel)
        t0 = time.perf_counter()
        _, tests = raycast.visibility(flat, big, big, accel=accel, stats=True)
        result["rows"].append({"series": f"primary visibility {big}^2 (acceleration)", "x": accel,
                               "seconds": time.perf_counter() - t0, "tests": tests})
    finish_run("gi", result, out_dir, chart=chart, draw=_chart, table=_table, stream=stream, started=started)
    return result


def _table(result) -> str:
    lines = [f"## {result['title']}", "", f"cornell-box {result['size']}^2; reference Mitsuba at "
             f"{result['reference_spp']} spp", "", "| series | x | seconds | relative RMSE / tests |", "|---|---|---|---|"]
    for r in result["rows"]:
        extra = f"{100 * r['rel_rmse']:.2f} %" if "rel_rmse" in r else f"{r['tests']:.3g} tests"
        lines.append(f"| {r['series']} | {r['x']} | {r['seconds']:.2f} | {extra} |")
    return "\n".join(lines) + "\n"


def _chart(result, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 1]})
    rows = [r for r in result["rows"] if "rel_rmse" in r]
    for s in dict.fromkeys(r["series"] for r in rows):
        pts = [(r["seconds"], 100 * r["rel_rmse"], r["x"]) for r in rows if r["series"] == s]
        a.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=s)
        for p in pts:
            a.annotate(str(p[2]), (p[0], p[1]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("seconds per render")
    a.set_ylabel("relative RMSE of luminance vs Mitsuba 3, %")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7)
    acc = [r for r in result["rows"] if "tests" in r]
    b.bar([r["x"] for r in acc], [r["seconds"] for r in acc])
    b.set_yscale("log")
    b.set_ylabel("seconds (same picture)")
    b.set_title(acc[0]["series"] if acc else "", fontsize=8)
    fig.suptitle(f"{result['title']} ({result['size']}^2)", fontsize=9)
    fig.tight_layout()
    from .harness import _atomic_write

    _atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), "wb")
    plt.close(fig)
