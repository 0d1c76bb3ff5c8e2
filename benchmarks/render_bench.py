"""The render area: render3d's visible-surface methods against the number of surfaces and the image
size, and the z-buffer's triangle rate against Mesa's llvmpipe on one thread.

Unlike the image areas this one sweeps scenes, so it has its own runner (:func:`run`), writing the
same kind of files: ``benchmarks/results/render.json`` and ``render.png``.

Sweeps (each point: median of ``repeat`` timed renders after one warm-up render, visibility only,
no shading; wall time, the machine's default thread count):

1. **Surfaces**: ``random-triangles`` with n = 10, 100, 1,000, 10,000 (quick: up to 1,000) at 256 x 256,
   every visible-surface method. A method whose point takes longer than :data:`POINT_BUDGET_S`
   seconds skips the larger n (recorded, with the time that stopped it).
2. **Image size**: the ``cornell-box`` (36 triangles) at 64, 128, 256, 512 (quick: to 256) pixels
   square, every method.
3. **Depth spread**: ``random-triangles`` n = 100 squeezed into a slab of depth 0.02 (surfaces close
   in depth, heavily overlapping in z) against the default unit cube (spread in z), 256 x 256: the
   syllabus' claim that depth sorting suits few surfaces spread in depth.
4. **Triangle rate**: ``dense-mesh`` with 10^5 triangles (full runs also 10^6) at 1024 x 1024:
   render3d's z-buffer against llvmpipe with ``LP_NUM_THREADS=1`` (a fresh process, see
   :mod:`benchmarks.gl_peer`), millions of triangles per second; skipped with the reason when the
   OpenGL peer is unavailable.
5. **Ray throughput**: closest-hit rays per second on one thread, our BVH and uniform grid against
   Embree (``embreex``) on a ``dense-mesh`` of 3 x 10^5 triangles (quick: 3 x 10^4), primary and
   incoherent rays, with the hits compared.
6. **Intersection tests**: the syllabus' count without acceleration (pixels x objects) against the
   BVH's and the grid's, primary rays at 1024 x 1024.

Each method's primitive-id image is compared with the z-buffer's at every point (``differing_px``):
a speed counts only for the right picture. Memory: the peak resident memory each method adds while it
renders the points of sweeps 1 and 2, in a fresh process per point (peak resident size, ``VmHWM``, after the render
minus before it, with the scene loaded and the method warmed up on another scene first), charted below
the times.
"""

from __future__ import annotations

import datetime as _dt
import os
import sys
import time
from pathlib import Path

import numpy as np

TITLE = "render3d: visible-surface methods against surfaces, image size and depth spread; z-buffer vs llvmpipe"

#: A method that takes longer than this on a point skips the larger points of that sweep.
POINT_BUDGET_S = 20.0
SCHEMA = "printkit-render-bench/1"


def _time(fn, repeat: int) -> tuple[float, object]:
    out = fn()  # warm-up (numba compilation, caches)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def _squeezed(scene, depth: float):
    """The scene with every vertex slid along its ray from the eye so that all view depths fit in a
    slab ``depth`` thick around their mean: the same picture (every vertex projects where it did),
    with the surfaces crowded in depth."""
    from render3d.scene import Mesh, Scene

    eye, fwd = scene.camera.eye, scene.camera.forward
    all_d = np.concatenate([(m.vertices - eye) @ fwd for m in scene.meshes])
    lo, hi = all_d.min(), all_d.max()
    mid = all_d.mean()
    meshes = []
    for m in scene.meshes:
        rel = m.vertices - eye
        d = rel @ fwd
        target = mid + (d - (lo + hi) / 2) * (depth / max(hi - lo, 1e-300))
        meshes.append(Mesh(eye + rel * (target / d)[:, None], m.faces, material=m.material, name=m.name))
    return Scene(camera=scene.camera, meshes=meshes, materials=scene.materials, lights=scene.lights,
                 ambient=scene.ambient, name=scene.name + f" squeezed to depth {depth}")


def _sweep(label, points, methods, repeat, log):
    """points: [(x value, flat scene, width, height)]; returns rows."""
    from render3d import visibility

    rows, stopped = [], {}
    for x, flat, w, h in points:
        ref = None
        for name in methods:
            row = {"sweep": label, "x": x, "method": name, "width": w, "height": h,
                   "n_triangles": int(flat.n_triangles)}
            if name in stopped:
                row["skipped"] = stopped[name]
                rows.append(row)
                continue
            fn = visibility.get(name)
            t, buf = _time(lambda: fn(flat, w, h), repeat)
            row["seconds"] = t
            row["ms_per_megapixel"] = 1e3 * t / (w * h / 1e6)
            if name == "zbuffer":
                ref = buf.primitive_id
            if ref is not None:
                row["differing_px"] = int((buf.primitive_id != ref).sum())
            if t > POINT_BUDGET_S:
                stopped[name] = f"skipped: {t:.1f} s at {label} = {x} (over the {POINT_BUDGET_S:.0f} s budget)"
            rows.append(row)
            if log:
                log.write(f"  {label}={x} {name}: {t * 1e3:.1f} ms, differing {row.get('differing_px')}\n")
                log.flush()
    return rows


_MEMORY_WORKER = """
import json, resource, sys
import render3d
from render3d import visibility


def peak_kib():
    # VmHWM: this process's own peak. ru_maxrss is not: Linux carries the forking parent's resident
    # size into it across exec, so under a large parent every worker read the same number twice
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


a = json.loads(sys.argv[1])
flat = render3d.flatten(render3d.scenes.load(a["scene"], **a["kw"]))
fn = visibility.get(a["method"])
fn(render3d.flatten(render3d.scenes.load("cornell-box")), 16, 16)  # imports and numba warm, not this scene's trees
before = peak_kib()
out = fn(flat, a["w"], a["h"])
after = peak_kib()
print(json.dumps({"before_kib": before, "after_kib": after}))
"""


def _memory(points, methods, log):
    """Peak memory (MiB) each method adds to a process that has loaded the scene (and run the method
    once on another, tiny scene, so that imports and compiled code are in): the peak resident size (``VmHWM``) after the
    render minus before, in a fresh process per point (buffers, fragment lists, BSP tree or octree
    built for this scene, everything the method allocates while it runs)."""
    import json
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rows = []
    for label, x, scene, kw, w, h in points:
        for m in methods:
            arg = json.dumps({"scene": scene, "kw": kw, "method": m, "w": w, "h": h})
            try:
                out = subprocess.run([sys.executable, "-c", _MEMORY_WORKER, arg], capture_output=True, text=True,
                                     cwd=root, timeout=600, check=True)
                r = json.loads(out.stdout.strip().splitlines()[-1])
                mib = max(0.0, (r["after_kib"] - r["before_kib"]) / 1024.0)
            except (subprocess.SubprocessError, ValueError, IndexError) as exc:
                mib = None
                if log:
                    log.write(f"  memory {label}={x} {m}: failed ({exc})\n")
            rows.append({"sweep": label, "x": x, "method": m, "peak_mib_added": mib})
            if log and mib is not None:
                log.write(f"  memory {label}={x} {m}: {mib:.1f} MiB\n")
                log.flush()
    return rows


def run(config, out_dir, *, chart=True, stream=None, log=None) -> dict:
    import render3d
    from render3d import visibility

    from .harness import finish_run, machine_info

    stream = sys.stdout if stream is None else stream
    out_dir = Path(out_dir)
    started = time.perf_counter()
    repeat = max(1, min(config.repeat, 3))
    methods = ["zbuffer"] + [m for m in visibility.names() if m != "zbuffer"]
    rows = []
    ns = [10, 100, 1000] if config.quick else [10, 100, 1000, 10000]
    pts = [(n, render3d.flatten(render3d.scenes.load("random-triangles", n=n, seed=1)), 256, 256) for n in ns]
    if log:
        log.write("render: surfaces sweep\n")
    rows += _sweep("surfaces", pts, methods, repeat, log)
    sizes = [64, 128, 256] if config.quick else [64, 128, 256, 512]
    cbox = render3d.flatten(render3d.scenes.load("cornell-box"))
    if log:
        log.write("render: image size sweep\n")
    rows += _sweep("image_side", [(s, cbox, s, s) for s in sizes], methods, repeat, log)
    base = render3d.scenes.load("random-triangles", n=100, seed=2)
    spread = [("unit cube", render3d.flatten(base)), ("slab 0.02", render3d.flatten(_squeezed(base, 0.02)))]
    if log:
        log.write("render: depth spread\n")
    rows += _sweep("depth_spread", [(k, f, 256, 256) for k, f in spread], methods, repeat, log)
    if log:
        log.write("render: memory\n")
    mem_points = [("surfaces", n, "random-triangles", {"n": n, "seed": 1}, 256, 256) for n in ns]
    mem_points += [("image_side", side, "cornell-box", {}, side, side) for side in sizes]
    memory = _memory(mem_points, methods, log)
    rate = _triangle_rate([100_000] if config.quick else [100_000, 1_000_000], repeat, log)
    rays = _ray_throughput(30_000 if config.quick else 300_000, repeat, log)
    tests = _intersection_tests(log)
    result = {
        "schema": SCHEMA, "area": "render", "title": TITLE, "mode": "quick" if config.quick else "full",
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine_info(), "settings": {"repeat": repeat, "point_budget_s": POINT_BUDGET_S,
                                                "statistic": "median of repeat renders after one warm-up"},
        "rows": rows, "memory": memory, "triangle_rate": rate, "ray_throughput": rays, "intersection_tests": tests,
        "chart": None,
    }
    finish_run("render", result, out_dir, chart=chart, draw=_chart, table=_table, stream=stream, started=started)
    stream.write(f"\nwrote {out_dir.name}/render.json" + (f" and {out_dir.name}/render.png\n" if result["chart"] else "\n"))
    return result


def _triangle_rate(sizes, repeat, log):
    import render3d
    from render3d import visibility

    from .gl_peer import available, time_in_subprocess

    ok, why = available()
    out = []
    for n in sizes:
        scene = render3d.scenes.load("dense-mesh", n_triangles=n, seed=0)
        flat = render3d.flatten(scene)
        t, _ = _time(lambda: visibility.get("zbuffer")(flat, 1024, 1024), repeat)
        row = {"n_triangles": n, "width": 1024, "height": 1024, "ours_s": t, "ours_mtri_s": n / t / 1e6}
        if ok:
            g = time_in_subprocess("dense-mesh", {"n_triangles": n, "seed": 0}, 1024, 1024, repeat=repeat, threads=1)
            row.update(llvmpipe_s=g, llvmpipe_mtri_s=n / g / 1e6, ratio_time_ours_over_llvmpipe=t / g,
                       llvmpipe=why)
        else:
            row["llvmpipe_skipped"] = why
        out.append(row)
        if log:
            log.write(f"  triangle rate n={n}: {row}\n")
    return out


def _ray_throughput(n_triangles, repeat, log):
    """Closest-hit rays per second on one thread: our BVH and grid against Embree (embreex), primary
    rays (512 x 512 from the scene camera) and incoherent rays (262,144 random origins in the mesh's
    box, random directions), rounds interleaved, best of ``repeat``."""
    import numba

    import render3d
    from render3d.accel import build_bvh
    from render3d.grid import build_grid

    scene = render3d.scenes.load("dense-mesh", n_triangles=n_triangles, seed=0)
    tv = render3d.flatten(scene).tri_vertices.astype(np.float32).astype(np.float64)
    try:
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh

        emb = rtcs.EmbreeScene()
        TriangleMesh(emb, tv.astype(np.float32))
        why = ""
    except ImportError as exc:
        emb, why = None, f"embreex is not installed ({exc})"
    t0 = time.perf_counter()
    bvh = build_bvh(tv)
    bvh_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    grid = build_grid(tv)
    grid_build = time.perf_counter() - t0
    o, d = render3d.camera.generate_rays(scene.camera, 512, 512)
    rng = np.random.default_rng(0)
    oi = rng.uniform(-1, 1, (262144, 3))
    di = rng.normal(size=(262144, 3))
    sets = {"primary": (o.reshape(-1, 3), d.reshape(-1, 3)), "incoherent": (oi, di)}
    out = {"n_triangles": n_triangles, "bvh_build_s": bvh_build, "grid_build_s": grid_build,
           "grid_cells": grid.n_cells, "embree": why or "embreex", "threads": "one (numba set to 1 thread)"}
    saved = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        for kind, (O, D) in sets.items():
            O = O.astype(np.float32).astype(np.float64)
            D = D.astype(np.float32).astype(np.float64)
            O32, D32 = O.astype(np.float32), D.astype(np.float32)
            best = {"bvh": np.inf, "grid": np.inf, "embree": np.inf}
            bvh.closest_hit(O[:64], D[:64])
            grid.closest_hit(O[:64], D[:64])
            for _ in range(repeat):
                for name in best:
                    if name == "embree" and emb is None:
                        continue
                    t0 = time.perf_counter()
                    if name == "bvh":
                        h = bvh.closest_hit(O, D)
                    elif name == "grid":
                        g = grid.closest_hit(O, D)
                    else:
                        e = emb.run(O32, D32, output=1)
                    best[name] = min(best[name], time.perf_counter() - t0)
            row = {f"{k}_mrays_s": len(O) / v / 1e6 for k, v in best.items() if np.isfinite(v)}
            row["bvh_tests_per_ray"] = h.tests / len(O)
            row["grid_tests_per_ray"] = g.tests / len(O)
            row["bvh_equals_grid"] = float(np.mean(h.primitive_id == g.primitive_id))
            if emb is not None:
                row["ratio_bvh_over_embree_throughput"] = best["embree"] / best["bvh"]
                row["same_primitive_as_embree"] = float(np.mean(h.primitive_id == e["primID"]))
            out[kind] = row
            if log:
                log.write(f"  rays {kind}: {row}\n")
    finally:
        numba.set_num_threads(saved)
    return out


def _intersection_tests(log):
    """The syllabus' count (every ray against every object: 1024 x 1024 pixels and 100 objects is
    about 10^8 tests) against what the BVH and the grid run, for primary rays at 1024 x 1024."""
    import render3d
    from render3d.visibility import raycast

    out = []
    for name, kw in (("random-spheres", {"n": 100}), ("cornell-box", {}), ("random-triangles", {"n": 10000})):
        flat = render3d.flatten(render3d.scenes.load(name, **kw))
        row = {"scene": name, "primitives": flat.n_primitives, "no_acceleration": 1024 * 1024 * flat.n_primitives}
        for accel in ("bvh", "grid"):
            _, row[accel] = raycast.visibility(flat, 1024, 1024, accel=accel, stats=True)
        out.append(row)
        if log:
            log.write(f"  tests {row}\n")
    return out


def _table(result) -> str:
    lines = [f"## {result['title']}", ""]
    for sweep in ("surfaces", "image_side", "depth_spread"):
        rows = [r for r in result["rows"] if r["sweep"] == sweep]
        xs = list(dict.fromkeys(r["x"] for r in rows))
        methods = list(dict.fromkeys(r["method"] for r in rows))
        lines.append(f"### {sweep} (ms; differing px vs z-buffer)")
        lines.append("| method | " + " | ".join(str(x) for x in xs) + " |")
        lines.append("|---" * (len(xs) + 1) + "|")
        for m in methods:
            cells = []
            for x in xs:
                r = next(r for r in rows if r["method"] == m and r["x"] == x)
                cells.append("skipped" if "skipped" in r else f"{r['seconds'] * 1e3:.1f} ({r.get('differing_px', '-')})")
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    mem = result.get("memory") or []
    for sweep in ("surfaces", "image_side"):
        rows = [r for r in mem if r["sweep"] == sweep]
        if not rows:
            continue
        xs = list(dict.fromkeys(r["x"] for r in rows))
        lines.append(f"### peak memory added, MiB ({sweep})")
        lines.append("| method | " + " | ".join(str(x) for x in xs) + " |")
        lines.append("|---" * (len(xs) + 1) + "|")
        for m in dict.fromkeys(r["method"] for r in rows):
            cells = []
            for x in xs:
                v = next(r["peak_mib_added"] for r in rows if r["method"] == m and r["x"] == x)
                cells.append("-" if v is None else f"{v:.1f}")
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("### z-buffer triangle rate at 1024 x 1024 (dense mesh)")
    for r in result["triangle_rate"]:
        peer = (f", llvmpipe 1 thread {r['llvmpipe_mtri_s']:.2f} M tri/s, time ratio {r['ratio_time_ours_over_llvmpipe']:.2f}"
                if "llvmpipe_s" in r else f", llvmpipe skipped: {r['llvmpipe_skipped']}")
        lines.append(f"- n = {r['n_triangles']}: ours {r['ours_mtri_s']:.2f} M tri/s{peer}")
    rays = result.get("ray_throughput")
    if rays:
        lines += ["", f"### closest-hit rays, one thread, {rays['n_triangles']} triangles (M rays/s)"]
        for kind in ("primary", "incoherent"):
            r = rays[kind]
            emb = (f", Embree {r['embree_mrays_s']:.2f} (BVH/Embree {r['ratio_bvh_over_embree_throughput']:.2f}, "
                   f"same primitive {100 * r['same_primitive_as_embree']:.3f} %)" if "embree_mrays_s" in r
                   else f", Embree skipped: {rays['embree']}")
            lines.append(f"- {kind}: BVH {r['bvh_mrays_s']:.2f} ({r['bvh_tests_per_ray']:.1f} tests/ray), grid "
                         f"{r['grid_mrays_s']:.2f} ({r['grid_tests_per_ray']:.1f} tests/ray){emb}")
    tests = result.get("intersection_tests")
    if tests:
        lines += ["", "### ray-object intersection tests, primary rays at 1024 x 1024"]
        lines.append("| scene | objects | no acceleration | BVH | grid |")
        lines.append("|---|---|---|---|---|")
        for r in tests:
            lines.append(f"| {r['scene']} | {r['primitives']} | {r['no_acceleration']:.3g} | {r['bvh']:.3g} | {r['grid']:.3g} |")
    return "\n".join(lines) + "\n"



def _sweep_panels(axes, rows, value, marker, ylabel) -> None:
    """One log-log panel per sweep (triangles, image side): ``value(row)`` per method against x."""
    for ax, sweep, xlabel in ((axes[0], "surfaces", "triangles n (256 x 256)"),
                              (axes[1], "image_side", "image side in pixels (cornell-box)")):
        sel = [r for r in rows if r["sweep"] == sweep]
        for m in dict.fromkeys(r["method"] for r in sel):
            ax.plot(*zip(*[(r["x"], value(r)) for r in sel if r["method"] == m]), marker=marker, label=m)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)


def _chart(result, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid = plt.subplots(2, 3, figsize=(15, 8.5))
    axes = grid[0]
    mem = result.get("memory") or []
    _sweep_panels((grid[1][0], grid[1][1]), [r for r in mem if r["peak_mib_added"] is not None],
                  lambda r: max(r["peak_mib_added"], 0.05), "s", "peak memory added, MiB")
    grid[1][0].legend(fontsize=8)
    grid[1][2].axis("off")
    _sweep_panels(axes[:2], [r for r in result["rows"] if "seconds" in r], lambda r: r["seconds"] * 1e3, "o",
                  "ms per render (visibility)")
    axes[0].legend(fontsize=8)
    rows = [r for r in result["rows"] if r["sweep"] == "depth_spread" and "seconds" in r]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    xs = list(dict.fromkeys(r["x"] for r in rows))
    width = 0.8 / max(1, len(xs))
    for i, x in enumerate(xs):
        vals = [next((r["seconds"] * 1e3 for r in rows if r["method"] == m and r["x"] == x), np.nan) for m in methods]
        axes[2].bar(np.arange(len(methods)) + i * width, vals, width, label=str(x))
    axes[2].set_xticks(np.arange(len(methods)) + width * (len(xs) - 1) / 2)
    axes[2].set_xticklabels(methods, rotation=30, fontsize=8)
    axes[2].set_yscale("log")
    axes[2].set_ylabel("ms per render, 100 triangles")
    axes[2].set_title("depth spread")
    axes[2].legend(fontsize=8)
    fig.suptitle(result["title"], fontsize=10)
    fig.tight_layout()
    from .harness import _atomic_write

    _atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), "wb")
    plt.close(fig)
