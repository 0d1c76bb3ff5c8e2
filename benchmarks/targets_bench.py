"""The targets area: renders to a requested error, against Mitsuba 3, on two scenes.

Every point is one render at 256 x 256 (quick: 64 x 64) by ``render3d.render`` with
``target_error`` (or with no quality argument: the defaults; or fixed settings), its wall time, the
render's own error estimate (``RenderResult.error_estimate``) and the relative RMSE of luminance
measured against Mitsuba 3 (``benchmarks.mitsuba_ref.rel_rmse``, over the pixels of
``render3d.estimate.comparison_mask``). The scenes (:data:`SCENES`): the bundled ``cornell-box``,
rendered by Mitsuba from its own ``cornell_box()``, and ``side-light`` (an area light on a wall, a
sphere, a tilted box), rendered by Mitsuba from render3d's triangles
(``benchmarks.mitsuba_ref.mitsuba_scene``, which on the Cornell box agrees with Mitsuba's own
within the noise). References: Mitsuba's ``direct`` integrator for the ray tracer's direct light
(``max_depth=0``, and the default ray tracer, whose mirror and glass rays find none in these
all-diffuse scenes), its ``path`` integrator with ``max_depth=-1`` for everything else; cached under
the printkit cache folder (``PRINTKIT_CACHE_DIR``, else ``~/.cache/printkit``).

A reference has noise of its own, which adds in quadrature to what is measured. It is measured: a
second Mitsuba render of a quarter of the samples (another seed) differs from the reference by
``sqrt(1 + 4)`` times the reference's noise. Each row gives the measured error and the error of the
render itself, ``sqrt(measured^2 - reference noise^2)``, which is what the estimate estimates.

Series, on both scenes: the ray tracer's direct light and the two-pass method at targets 0.05, 0.02
and 0.01, the path tracer (``indirect=True``) at 0.05, and every sampled and meshed method with no
quality argument (the defaults); on the Cornell box also the two-pass method at the hand-picked fixed
settings (:data:`HAND_PICKED`: 1.9 % in about 80 s) and Mitsuba's own path tracer at
:data:`PEER_SPP` (both cores), the peers of a render to 0.02. Without Mitsuba (``pip install
mitsuba``) the area stops with the reason. Writes ``benchmarks/results/targets.json`` and
``targets.png``.
"""

from __future__ import annotations

import datetime as _dt
import math
import sys
import time
from pathlib import Path

import numpy as np

from .mitsuba_ref import cached_render, comparison_mask, mitsuba_cornell, rel_rmse

TITLE = "renders to a requested error: the render's own estimate and its error against Mitsuba 3, against time"
SCHEMA = "printkit-targets-bench/1"
#: The scenes, and the samples per pixel of their ``direct`` and ``path`` references (quick runs: a
#: sixteenth): the Cornell box's path reference is the issue's (about 18 minutes on two cores).
SCENES = {"cornell-box": (4096, 16384), "side-light": (4096, 4096)}
#: Samples per pixel of the Mitsuba path tracer timed as the peer.
PEER_SPP = 1024
#: The hand-picked fixed two-pass settings (``benchmarks/twopass_mitsuba.py``'s): 1.9 % in about 80 s.
HAND_PICKED = {"max_patches": 2000, "gather": 256, "spp": 64, "light_samples": 4}


def _reference(scene, size, kind, spp, mask, log):
    """``(reference, its own relative noise)``: the noise from a second render of a quarter of the
    samples, whose difference from the reference has ``sqrt(1 + 4)`` times the reference's noise."""
    ref = cached_render(scene, size, kind, spp, log=log)
    check = cached_render(scene, size, kind, spp // 4, seed=2, log=log)
    return ref, rel_rmse(check, ref, mask) / math.sqrt(5.0)


def run(config, out_dir, *, chart=True, stream=None, log=None) -> dict:
    from .harness import finish_run, machine_info, write_json_atomic

    stream = sys.stdout if stream is None else stream
    out_dir = Path(out_dir)
    started = time.perf_counter()
    size = 64 if config.quick else 256
    div = 16 if config.quick else 1
    result = {"schema": SCHEMA, "area": "targets", "title": TITLE, "mode": "quick" if config.quick else "full",
              "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), "machine": machine_info(),
              "size": size, "scenes": list(SCENES), "rows": [], "chart": None}
    try:
        import mitsuba  # noqa: F401
    except ImportError as exc:
        result["skipped"] = f"Mitsuba 3 is not installed (pip install mitsuba): {exc}"
        write_json_atomic(out_dir / "targets.json", result)
        stream.write(f"targets: skipped: {result['skipped']}\n")
        return result
    result["references"] = {}
    for scene in SCENES:
        _scene_rows(scene, size, div, result, log)
    finish_run("targets", result, out_dir, chart=chart, draw=_chart, table=_table, stream=stream, started=started)
    return result


def _scene_rows(scene, size, div, result, log) -> None:
    """The rows of one scene: renders to targets, the defaults, and on the Cornell box the peers."""
    import render3d

    flat = render3d.flatten(render3d.scenes.load(scene))
    mask = comparison_mask(flat, render3d.render(flat, size, size).primitive_id)
    direct_spp, path_spp = SCENES[scene]
    refs = {"direct": _reference(scene, size, "direct", direct_spp // div, mask, log),
            "path": _reference(scene, size, "path", path_spp // div, mask, log)}
    result["references"][scene] = {k: {"spp": (direct_spp if k == "direct" else path_spp) // div, "own_noise": noise}
                                   for k, (_, noise) in refs.items()}
    render3d.render(flat, 16, 16, method="two-pass", max_patches=400, target_error=0.2)  # compile outside the timings
    render3d.render(flat, 16, 16, method="raytrace", indirect=True, target_error=0.2)

    def point(series, label, target, ref_kind, fn):
        t0 = time.perf_counter()
        res = fn()
        dt = time.perf_counter() - t0
        img = res if isinstance(res, np.ndarray) else res.image
        ref, noise = refs[ref_kind]
        measured = rel_rmse(img, ref, mask)
        own = math.sqrt(max(measured ** 2 - noise ** 2, 0.0))
        est = None if isinstance(res, np.ndarray) else res.error_estimate
        row = {"scene": scene, "series": series, "label": label, "target": target, "reference": ref_kind,
               "seconds": dt, "measured": measured, "own_error": own, "estimate": est,
               "estimate_over_own": None if est is None or own == 0 else est / own,
               "reason": "" if isinstance(res, np.ndarray) else res.reason}
        result["rows"].append(row)
        if log:
            log.write(f"  {scene} {series} {label}: {dt:.1f} s, measured {100 * measured:.2f} % (own {100 * own:.2f} %)"
                      + ("" if est is None else f", estimate {100 * est:.2f} %") + "\n")
            log.flush()

    args = (flat, size, size)
    for target in (0.05, 0.02, 0.01):
        point("ray tracer, direct light", f"target {target:g}", target, "direct",
              lambda t=target: render3d.render(*args, method="raytrace", max_depth=0, target_error=t))
    for target in (0.05, 0.02, 0.01):
        point("two-pass", f"target {target:g}", target, "path",
              lambda t=target: render3d.render(*args, method="two-pass", target_error=t))
    point("path tracer", "target 0.05", 0.05, "path",
          lambda: render3d.render(*args, method="raytrace", indirect=True, target_error=0.05))
    point("defaults", "raytrace", None, "direct", lambda: render3d.render(*args, method="raytrace"))
    point("defaults", "path tracer (indirect=True)", None, "path",
          lambda: render3d.render(*args, method="raytrace", indirect=True))
    point("defaults", "radiosity", None, "path", lambda: render3d.render(*args, method="radiosity"))
    point("defaults", "two-pass", None, "path", lambda: render3d.render(*args, method="two-pass"))
    if scene == "cornell-box":
        point("fixed settings", "two-pass, hand-picked", None, "path",
              lambda: render3d.render(*args, method="two-pass", **HAND_PICKED))
        point("Mitsuba 3", f"path tracer, {PEER_SPP // div} spp", None, "path",
              lambda: mitsuba_cornell(size, PEER_SPP // div, "path", seed=3))


def _pct(v) -> str:
    return "" if v is None else f"{100 * v:.2f} %"


def _table(result) -> str:
    lines = [f"## {result['title']}", ""]
    for scene, refs in result.get("references", {}).items():
        lines += [f"{scene} {result['size']}^2; references Mitsuba 3 "
                  + ", ".join(f"{k} {v['spp']} spp (own noise {_pct(v['own_noise'])})" for k, v in refs.items()), "",
                  "| series | render | reference | seconds | estimate | measured | own error | estimate / own |",
                  "|---|---|---|---:|---:|---:|---:|---:|"]
        for r in result["rows"]:
            if r["scene"] != scene:
                continue
            ratio = "" if r["estimate_over_own"] is None else f"{r['estimate_over_own']:.2f}"
            lines.append(f"| {r['series']} | {r['label']} | {r['reference']} | {r['seconds']:.1f} "
                         f"| {_pct(r['estimate'])} | {_pct(r['measured'])} | {_pct(r['own_error'])} | {ratio} |")
        lines.append("")
    return "\n".join(lines)


def _chart(result, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = list(result.get("references", {}))
    fig, axes = plt.subplots(1, len(scenes), figsize=(7 * len(scenes), 5.5), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        rows = [r for r in result["rows"] if r["scene"] == scene]
        for s in dict.fromkeys(r["series"] for r in rows):
            pts = [r for r in rows if r["series"] == s]
            own = [100 * max(r["own_error"], 1e-3) for r in pts]
            line, = ax.plot([r["seconds"] for r in pts], own, marker="o",
                            linestyle="-" if pts[0]["target"] else "none", label=s)
            est = [(r["seconds"], 100 * r["estimate"]) for r in pts if r["estimate"] is not None]
            if est:
                ax.scatter([e[0] for e in est], [e[1] for e in est], marker="x", color=line.get_color())
            for r, o in zip(pts, own):
                ax.annotate(r["label"], (r["seconds"], o), fontsize=6, xytext=(4, 3), textcoords="offset points")
        for t in sorted({r["target"] for r in rows if r["target"]}):
            ax.axhline(100 * t, color="grey", linestyle=":", linewidth=0.8)
        ax.scatter([], [], marker="x", color="black", label="x: the render's own estimate")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("seconds per render")
        ax.set_ylabel("relative RMSE of luminance against Mitsuba 3 (its noise taken out), %")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title(f"{scene} {result['size']}^2 (dotted: the targets asked for)", fontsize=8)
    fig.suptitle(result["title"], fontsize=9)
    fig.tight_layout()
    from .harness import _atomic_write

    _atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), "wb")
    plt.close(fig)
