"""The compile area: what a first use costs, in fresh processes with a fresh numba cache.

Every public entry point below runs three times, each in a fresh Python process:

1. **cold**: ``NUMBA_CACHE_DIR`` pointing at an empty folder, as on a new machine or after an
   upgrade. Recorded: the import, the first call (which compiles every kernel it needs, or loads it
   from the cache), a second call in the same process (the warm speed), and every kernel numba
   compiled with its signature count and its own compile seconds (exclusive of the kernels it calls),
   by :class:`colorproc.jit.CompileLog`.
2. **warm**: the same cache folder, so every kernel loads from it: the import and the first call
   (what every later run pays).
3. for the command-line entries, the command itself (``print-preview ...``) as a user runs it, cold
   and then warm, wall time of the whole process.

Options are measured as what their first use adds: ``print-preview photo --screening fm`` runs
cold on a cache that already holds the kernels of the plain photo run. The chart puts each entry
point's cold first call against its warm call (log-log), so the trade between compile time and speed
is visible, and the kernels by compile time. Writes ``benchmarks/results/compile.json`` and
``compile.png``. Nothing else should run on the machine meanwhile: compiling is CPU-bound.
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

TITLE = "first use: cold compile and warm call of each entry point, in fresh processes with a fresh numba cache"
SCHEMA = "printkit-compile-bench/1"

_IMG = "import numpy as np\nrgb = np.random.default_rng(0).random((512, 512, 3), dtype=np.float32)\n"
_GREY = "import numpy as np\ngrey = np.random.default_rng(0).random((512, 512), dtype=np.float32)\n"

#: name -> (setup code, call code, the entry whose cache it starts from or None for an empty one).
#: Setup is timed as the import; the call is timed twice (first, then warm).
ENTRIES: dict[str, tuple[str, str, str | None]] = {
    "colorproc.convert rgb->lab": (_IMG + "import colorproc", "colorproc.convert(rgb, 'rgb', 'lab')", None),
    "colorproc.convert lab->rgb": (_IMG + "import colorproc\nlab = colorproc.convert(rgb, 'rgb', 'lab')",
                                   "colorproc.convert(lab, 'lab', 'rgb')", "colorproc.convert rgb->lab"),
    "colorproc.equalize yiq": (_IMG + "import colorproc", "colorproc.equalize(rgb, 'yiq')", None),
    "halftone.dither fs": (_GREY + "import halftone", "halftone.dither(grey, 'fs')", None),
    "halftone.dither jjn": (_GREY + "import halftone", "halftone.dither(grey, 'jjn')", None),
    "halftone.dither ostromoukhov": (_GREY + "import halftone", "halftone.dither(grey, 'ostromoukhov')", None),
    "halftone.dither fs to a palette": (_IMG + "import halftone\npal = [[0, 0, 0], [255, 255, 255], [200, 30, 30]]",
                                        "halftone.dither(rgb, 'fs', palette=pal)", None),
    "render3d.render cornell-box zbuffer 128x128": (
        "import render3d\nscene = render3d.scenes.load('cornell-box')", "render3d.render(scene, 128, 128)", None),
    "render3d.render cornell-box two-pass 64x64": (
        "import render3d\nscene = render3d.scenes.load('cornell-box')",
        "render3d.render(scene, 64, 64, method='two-pass', max_patches=200)", None),
    "render3d.render still-life raytrace 160x120": (
        "import render3d\nscene = render3d.scenes.load('still-life')",
        "render3d.render(scene, 160, 120, method='raytrace')", None),
}

#: name -> (arguments after ``print-preview``, the entry whose cache it starts from or None).
#: ``{photo}`` is a 600 x 400 photo (scikit-image's astronaut) written for the run.
COMMANDS: dict[str, tuple[list[str], str | None]] = {
    "print-preview demo": (["demo"], None),
    "print-preview photo": (["{photo}"], None),
    "print-preview photo --screening fm": (["{photo}", "--screening", "fm"], "print-preview photo"),
    "print-preview photo --spot euclidean --equalize lab": (["{photo}", "--spot", "euclidean", "--equalize", "lab"],
                                                             "print-preview photo"),
}
QUICK = ("colorproc.convert rgb->lab", "halftone.dither fs", "print-preview photo")

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from colorproc.jit import CompileLog
exec(compile(sys.argv[1], "<setup>", "exec"))
t1 = time.perf_counter()
with CompileLog() as log:
    exec(compile(sys.argv[2], "<call>", "exec"))
t2 = time.perf_counter()
exec(compile(sys.argv[2], "<call>", "exec"))
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_s": t2 - t1, "second_s": t3 - t2, "compile_s": log.total_s,
                  "kernels": log.kernels}))
"""


def _env(cache: Path) -> dict:
    root = Path(__file__).resolve().parent.parent
    return {**os.environ, "NUMBA_CACHE_DIR": str(cache),
            "PYTHONPATH": str(root) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _run_entry(setup: str, call: str, cache: Path, cwd: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, setup, call], env=_env(cache), cwd=cwd,
                         capture_output=True, text=True, timeout=1800)
    if out.returncode != 0:
        raise RuntimeError(f"child failed ({out.returncode}): {out.stderr.strip()[-800:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _run_command(args: list[str], cache: Path, cwd: Path, outdir: Path) -> dict:
    cmd = [sys.executable, "-c", "import sys; from halftone.press.cli import main; sys.exit(main())"]
    t = time.perf_counter()
    out = subprocess.run(cmd + args + ["-o", str(outdir), "--quiet"], env=_env(cache), cwd=cwd,
                         capture_output=True, text=True, timeout=1800)
    dt = time.perf_counter() - t
    if out.returncode != 0:
        raise RuntimeError(f"print-preview {' '.join(args)} failed ({out.returncode}): {out.stderr.strip()[-800:]}")
    shutil.rmtree(outdir, ignore_errors=True)
    return {"seconds": dt, "stderr": out.stderr.strip()[-400:]}


def _photo(folder: Path) -> Path:
    import cv2
    from skimage import data

    path = folder / "photo.png"
    img = cv2.resize(data.astronaut(), (600, 400), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(path), img[..., ::-1])
    return path


def run(config, out_dir, *, chart=True, stream=None, log=None) -> dict:
    from .harness import finish_run, machine_info

    stream = sys.stdout if stream is None else stream
    out_dir = Path(out_dir)
    started = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="printkit-compile-"))
    picked = [c.lower() for c in (config.cases or [])]

    def wanted(name):
        if picked:
            return any(p in name.lower() for p in picked)
        return not config.quick or name in QUICK

    result = {"schema": SCHEMA, "area": "compile", "title": TITLE, "mode": "quick" if config.quick else "full",
              "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "machine": machine_info(),
              "entries": [], "commands": [], "chart": None}
    caches: dict[str, Path] = {}

    def cache_for(name, base):
        folder = work / f"cache-{len(caches)}"
        if base is not None and base in caches:
            shutil.copytree(caches[base], folder)
        else:
            folder.mkdir()
        caches[name] = folder
        return folder

    try:
        photo = _photo(work)
        for name, (setup, call, base) in ENTRIES.items():
            if not wanted(name):
                continue
            cache = cache_for(name, base)
            cold = _run_entry(setup, call, cache, work)
            warm = _run_entry(setup, call, cache, work)
            row = {"name": name, "call": call, "cache_from": base, "cold": cold,
                   "warm": {k: warm[k] for k in ("import_s", "first_s", "second_s", "compile_s")}}
            result["entries"].append(row)
            if log:
                log.write(f"  {name}: cold first call {cold['first_s']:.2f} s ({len(cold['kernels'])} kernels "
                          f"compiled in {cold['compile_s']:.2f} s), warm first call {warm['first_s']:.3f} s, "
                          f"warm call {warm['second_s']:.4f} s\n")
        for name, (args, base) in COMMANDS.items():
            if not wanted(name):
                continue
            args = [a.format(photo=photo) for a in args]
            cache = cache_for(name, base)
            cold = _run_command(args, cache, work, work / "out")
            warm = _run_command(args, cache, work, work / "out")
            result["commands"].append({"name": name, "args": args[:], "cache_from": base, "cold_s": cold["seconds"],
                                       "warm_s": warm["seconds"], "cold_stderr": cold["stderr"]})
            if log:
                log.write(f"  {name}: cold {cold['seconds']:.2f} s, warm {warm['seconds']:.2f} s\n")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for row in result["commands"]:
        row["args"] = ["photo.png" if a == str(photo) else a for a in row["args"]]
    finish_run("compile", result, out_dir, chart=chart and bool(result["entries"] or result["commands"]), draw=_chart,
               table=_table, stream=stream, started=started)
    return result


def kernel_totals(result: dict) -> dict[str, dict]:
    """Every kernel compiled in the cold runs: name -> ``{"seconds", "compiles", "entries"}``
    (seconds and signatures summed over the entry points that compiled it)."""
    tot: dict[str, dict] = {}
    for row in result["entries"]:
        for name, k in row["cold"]["kernels"].items():
            t = tot.setdefault(name, {"seconds": 0.0, "compiles": 0, "entries": []})
            t["seconds"] += k["seconds"]
            t["compiles"] += k["compiles"]
            t["entries"].append(row["name"])
    return tot


def _table(result) -> str:
    lines = [f"## {result['title']}", "",
             "| entry point | cold first call s | kernels (signatures) | compiling s | warm first call s | warm call s |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in result["entries"]:
        c, w = r["cold"], r["warm"]
        sigs = sum(k["compiles"] for k in c["kernels"].values())
        lines.append(f"| `{r['name']}` | {c['first_s']:.2f} | {len(c['kernels'])} ({sigs}) | {c['compile_s']:.2f} | "
                     f"{w['first_s']:.3f} | {w['second_s']:.4f} |")
    if result["commands"]:
        lines += ["", "| command | cold s | warm s | cache starts from |", "|---|---:|---:|---|"]
        for r in result["commands"]:
            lines.append(f"| `{r['name']}` | {r['cold_s']:.2f} | {r['warm_s']:.2f} | {r['cache_from'] or 'empty'} |")
    top = sorted(kernel_totals(result).items(), key=lambda kv: -kv[1]["seconds"])[:12]
    if top:
        lines += ["", "| kernel (most compile time) | compile s | signatures |", "|---|---:|---:|"]
        lines += [f"| `{n}` | {k['seconds']:.2f} | {k['compiles']} |" for n, k in top]
    return "\n".join(lines) + "\n"


def _chart(result, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [1, 1.1]})
    for r in result["entries"]:
        x, y = r["warm"]["second_s"], r["cold"]["first_s"]
        a.loglog([x], [y], "o", color="C0")
        a.annotate(r["name"], (x, y), fontsize=6, textcoords="offset points", xytext=(3, 3))
    for r in result["commands"]:
        a.loglog([r["warm_s"]], [r["cold_s"]], "s", color="C1")
        a.annotate(r["name"], (r["warm_s"], r["cold_s"]), fontsize=6, textcoords="offset points", xytext=(3, -8))
    a.axhline(3.0, color="grey", lw=0.6, ls="--")
    a.set_xlabel("warm call, s (circles: API call; squares: the whole command)")
    a.set_ylabel("cold first call, s (fresh numba cache)")
    top = sorted(kernel_totals(result).items(), key=lambda kv: -kv[1]["seconds"])[:15][::-1]
    b.barh(range(len(top)), [k["seconds"] for _, k in top], color="C2")
    b.set_yticks(range(len(top)))
    b.set_yticklabels([f"{n.split('.', 1)[-1]} ({k['compiles']})" for n, k in top], fontsize=6)
    b.set_xlabel("compile s, own (summed over the entry points; signatures in brackets)", fontsize=8)
    fig.suptitle(result["title"], fontsize=9)
    fig.tight_layout()
    from .harness import _atomic_write

    _atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), "wb")
    plt.close(fig)
