"""The generic benchmark harness: time contestants on one shared input, measure accuracy, report.

An area module (see :mod:`benchmarks`) builds :class:`Case` objects. A case has one seeded source
input, shared by all its contestants, and a named *reference peer*; every contestant (our function,
the peers' nearest analogues, the numpy copy floors the harness adds) is

1. prepared without timing (``prepare(source)`` gives the call's arguments: a peer's own input format,
   for example OpenCV's HSV of the same image),
2. called once as a warm-up (numba compilation, caches, first-touch page faults: reported as
   ``first_call_s``, never mixed into the timings),
3. compared with a stated reference computed in float64 on the same input (``post`` converts the output
   to the reference's convention first, untimed),
4. timed in ``repeat`` rounds, the garbage collector off, each round calling every contestant of the
   case once in a rotating order (so that a change of load on a shared machine falls on all alike);
   the median is the figure, min, max and the spread ``(max - min) / median`` come with it.

Ratios are *this contestant's median / the reference peer's median in the same run*, so < 1 means
faster. Contestants marked ``slow`` (scikit-image, colour-science at 4096²) are timed, in a full run, on
a crop of ``Config.crop``² pixels and scaled per megapixel; their rows say so (``timed_on_mp``,
``scaled_from_crop``). Thread counts are left at the libraries' defaults and recorded.
"""

from __future__ import annotations

import datetime as _dt
import gc
import importlib
import io
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, TextIO

import numpy as np

__all__ = [
    "SCHEMA",
    "RESULTS_DIR",
    "Config",
    "Reference",
    "Contestant",
    "Case",
    "Derived",
    "max_abs_metric",
    "lab_metric",
    "run_case",
    "run_area",
    "machine_info",
    "markdown_table",
    "write_json_atomic",
    "write_chart",
]

SCHEMA = "printkit-bench/1"
RESULTS_DIR = Path(__file__).resolve().parent / "results"

#: Environment variables that change how many threads a library uses; recorded, never set.
THREAD_ENV = (
    "OPENBLAS_CORETYPE",
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "NUMBA_THREADING_LAYER",
    "OPENCV_FOR_THREADS_NUM",
)

#: Display name of a library -> module whose ``__version__`` is reported.
_VERSION_MODULES = {
    "numpy": "numpy",
    "OpenCV": "cv2",
    "scikit-image": "skimage",
    "colour-science": "colour",
    "numba": "numba",
    "Pillow": "PIL",
}


# --------------------------------------------------------------------------------------------------
# Description of a benchmark


@dataclass(frozen=True)
class Config:
    """How an area is run.

    ``size`` is (height, width) of the source image; ``crop`` the side of the square crop on which
    ``slow`` contestants are timed (``None``: always the full input).
    """

    quick: bool = False
    size: tuple[int, int] = (4096, 4096)
    repeat: int = 5
    crop: int | None = 1024
    seed: int = 20240611
    cases: tuple[str, ...] = ()

    @classmethod
    def make(
        cls,
        *,
        quick: bool = False,
        repeat: int | None = None,
        size: int | None = None,
        crop: int | None | str = "default",
        seed: int | None = None,
        cases: Sequence[str] = (),
    ) -> "Config":
        """The defaults of a quick (512², 3 repeats) or a full (4096², 5 repeats) run, overridable."""
        side = size if size is not None else (512 if quick else 4096)
        if side < 1:
            raise ValueError(f"size: expected a positive side length, got {side}")
        reps = repeat if repeat is not None else (3 if quick else 5)
        if reps < 1:
            raise ValueError(f"repeat: expected at least 1, got {reps}")
        if crop == "default":
            crop = None if quick else 1024
        if crop is not None and crop >= side:
            crop = None
        return cls(
            quick=quick,
            size=(side, side),
            repeat=reps,
            crop=crop,
            seed=cls.seed if seed is None else seed,
            cases=tuple(cases),
        )


Metric = Callable[[np.ndarray, np.ndarray], dict]


@dataclass
class Reference:
    """What a contestant's output is compared with.

    ``fn(source)`` returns the expected output in float64 for the case's source image (it applies the
    same preparation as the contestants, so a reference for an inverse conversion inverts exactly the
    float32 values the contestants receive). ``name`` is stated in every row.
    """

    name: str
    fn: Callable[[np.ndarray], np.ndarray]
    metric: Metric | None = None
    units: str = ""


@dataclass
class Contestant:
    """One implementation in a case.

    ``fn(*prepare(source))`` is what is timed. ``fn=None`` marks a function that does not exist (yet):
    its row says 'not available' with ``unavailable`` as the reason. ``role`` is 'ours', 'peer' or
    'floor'. ``reference`` overrides the case's reference (a peer computing a different model, such as
    OpenCV's HSV beside our HSI, is checked against a reference of its own model).
    """

    name: str
    library: str
    fn: Callable[..., Any] | None
    prepare: Callable[[np.ndarray], tuple] | None = None
    post: Callable[[Any], np.ndarray] | None = None
    reference: Reference | None = None
    slow: bool = False
    role: str = "peer"
    note: str = ""
    unavailable: str = ""
    version: str | None = None


@dataclass
class Case:
    """One operation, its contestants, the peer that ratios are taken to, and the accuracy reference.

    ``make_input()`` returns the seeded source, shared by every contestant; ``copy_floors`` adds the
    numpy copy rows (an array of the output's size, and one of input + output size).
    """

    name: str
    make_input: Callable[[], np.ndarray]
    contestants: list[Contestant]
    reference_peer: str
    reference: Reference | None = None
    description: str = ""
    note: str = ""
    copy_floors: bool = True


class Derived:
    """Cache of ``fn(source)`` for the last couple of sources (the full input and its crop).

    Preparations and references often share an expensive float64 step (the HSI of the image is both the
    input of ``hsi->rgb`` and what its reference inverts); this computes it once per source. The cache
    holds the source itself, so an ``id`` is never reused while it is cached.
    """

    def __init__(self, fn: Callable[[np.ndarray], Any], keep: int = 2):
        self.fn = fn
        self.keep = keep
        self._items: list[tuple[np.ndarray, Any]] = []

    def __call__(self, source: np.ndarray):
        for src, value in self._items:
            if src is source:
                return value
        value = self.fn(source)
        self._items.append((source, value))
        del self._items[: -self.keep]
        return value

    def clear(self) -> None:
        self._items.clear()


# --------------------------------------------------------------------------------------------------
# Accuracy


def _rows_of(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    return a.reshape(-1, a.shape[-1]) if a.ndim >= 2 else a.reshape(-1, 1)


def _chunked_errors(got, ref, periodic, chunk=1 << 20):
    """Yield (abs error per channel as float64, NaN mask of errors) over chunks of pixels."""
    g_all, r_all = _rows_of(got), _rows_of(ref)
    for start in range(0, g_all.shape[0], chunk):
        g = g_all[start : start + chunk].astype(np.float64)
        r = r_all[start : start + chunk].astype(np.float64)
        d = g - r
        for ch, period in (periodic or {}).items():
            d[:, ch] = (d[:, ch] + period / 2) % period - period / 2
        np.abs(d, out=d)
        # both NaN (an undefined value on both sides) is agreement, not an error
        both = np.isnan(g) & np.isnan(r)
        d[both] = 0.0
        yield d


def max_abs_metric(periodic: dict[int, float] | None = None) -> Metric:
    """Max absolute error, overall and per channel; ``periodic`` maps a channel to its period (hue),
    whose differences are wrapped. NaN where the reference has a number is counted, not maxed."""

    def metric(got: np.ndarray, ref: np.ndarray) -> dict:
        got, ref = np.asarray(got), np.asarray(ref)
        if got.shape != ref.shape:
            return {"max_abs_error": None, "problem": f"shape {got.shape}, reference {ref.shape}"}
        per_ch = None
        nan_count = 0
        for d in _chunked_errors(got, ref, periodic):
            bad = np.isnan(d)
            nan_count += int(np.count_nonzero(bad.any(axis=1)))
            m = np.where(bad, 0.0, d).max(axis=0)
            per_ch = m if per_ch is None else np.maximum(per_ch, m)
        out = {
            "max_abs_error": float(per_ch.max()),
            "max_abs_error_per_channel": [float(v) for v in per_ch],
            "nan_count": nan_count,
        }
        if periodic:
            out["periodic_channels"] = {str(k): v for k, v in periodic.items()}
        return out

    return metric


def lab_metric() -> Metric:
    """Max absolute error in Lab units and the max CIE76 ΔE (Euclidean distance in L*a*b*)."""
    base = max_abs_metric()

    def metric(got: np.ndarray, ref: np.ndarray) -> dict:
        out = base(got, ref)
        if out.get("max_abs_error") is None:
            return out
        de = 0.0
        for d in _chunked_errors(got, ref, None):
            e = np.sqrt(np.einsum("ij,ij->i", d, d))
            if e.size:
                de = max(de, float(np.nanmax(e)) if not np.isnan(e).all() else 0.0)
        out["delta_e76_max"] = de
        return out

    return metric


_DEFAULT_METRIC = max_abs_metric()


# --------------------------------------------------------------------------------------------------
# Timing


def _nbytes(obj) -> int:
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, (tuple, list)):
        return sum(_nbytes(o) for o in obj)
    return 0


def _library_version(c: Contestant) -> str | None:
    if c.version is not None:
        return c.version
    if c.library == "printkit":
        try:
            from importlib.metadata import version

            return version("printkit")
        except Exception:  # noqa: BLE001 - an uninstalled checkout still benchmarks
            return None
    return _module_version(_VERSION_MODULES.get(c.library, c.library))


def _module_version(name: str) -> str | None:
    """``__version__`` of an importable module, or None. Only a string counts: colour-science puts
    mock objects in ``sys.modules`` for matplotlib when it is missing (and wraps its own module in a
    non-module object, so the type cannot be the test)."""
    try:
        mod = importlib.import_module(name)
        version = getattr(mod, "__version__", None)
    except Exception:  # noqa: BLE001
        return None
    return version if isinstance(version, str) else None


def _row(case: Case, c: Contestant, mp: float) -> dict:
    return {
        "case": case.name,
        "contestant": c.name,
        "role": c.role,
        "library": c.library,
        "version": _library_version(c),
        "status": "ok",
        "note": c.note,
        "megapixels": mp,
        "timed_on_mp": None,
        "scaled_from_crop": False,
        "median_s": None,
        "min_s": None,
        "max_s": None,
        "spread": None,
        "first_call_s": None,
        "cpu_utilisation": None,
        "repeat": 0,
        "times_s": [],
        "mp_per_s": None,
        "ref_peer": case.reference_peer,
        "ratio_to_ref": None,
        "accuracy": None,
    }


def _copy_floor(name: str, nbytes: int, note: str) -> Contestant:
    src = np.ones(max(nbytes, 1), dtype=np.uint8)
    dst = np.empty_like(src)
    return Contestant(
        name=name,
        library="numpy",
        fn=lambda: np.copyto(dst, src),
        prepare=lambda _source: (),
        role="floor",
        note=note,
    )


class _Live:
    """A contestant between its warm-up and its last timed call."""

    def __init__(self, contestant: Contestant, row: dict, args: tuple, scale: float):
        self.c, self.row, self.args, self.scale = contestant, row, args, scale
        self.times: list[float] = []
        self.cpu = 0.0


def run_case(
    case: Case,
    config: Config,
    log: TextIO | None = None,
    timer: Callable[[], float] = time.perf_counter,
) -> tuple[dict, list[dict]]:
    """Run every contestant of ``case``; returns (case description, rows).

    Each contestant is prepared, called once as a warm-up (``first_call_s``) and checked for accuracy;
    then ``config.repeat`` rounds time every contestant once each, the order rotating from round to
    round, so that a change of load on a shared machine falls on all contestants alike.
    """
    load_at_start = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    src = case.make_input()
    h, w = src.shape[:2]
    mp = h * w / 1e6
    crop_src = None
    ref_cache: dict[tuple[int, str], np.ndarray] = {}
    rows: list[dict] = []
    live: list[_Live] = []
    out_nbytes: dict[str, int] = {}

    contestants = list(case.contestants)
    names = [c.name for c in contestants]
    if len(set(names)) != len(names):
        raise ValueError(f"case {case.name!r}: contestant names must be unique, got {names}")
    if case.reference_peer not in names:
        raise ValueError(
            f"case {case.name!r}: reference peer {case.reference_peer!r} is not among {names}"
        )

    def fail(row: dict, exc: BaseException) -> None:
        row["status"] = "error"
        row["note"] = f"{type(exc).__name__}: {exc}"[:500]

    def warm_up(c: Contestant) -> None:
        nonlocal crop_src
        row = _row(case, c, mp)
        rows.append(row)
        if c.fn is None:
            row["status"] = "not available"
            row["note"] = c.unavailable or "function not available"
            return
        use_crop = c.slow and config.crop is not None and (config.crop < h or config.crop < w)
        if use_crop:
            if crop_src is None:
                crop_src = np.ascontiguousarray(src[: config.crop, : config.crop])
            inp, region = crop_src, "crop"
        else:
            inp, region = src, "full"
        timed_mp = inp.shape[0] * inp.shape[1] / 1e6
        try:
            args = c.prepare(inp) if c.prepare is not None else (inp,)
            gc.collect()
            t0 = timer()
            out = c.fn(*args)
            row["first_call_s"] = timer() - t0
        except Exception as exc:  # noqa: BLE001 - one contestant's failure is a row, not a crash
            fail(row, exc)
            return
        if region == "full" and c.role != "floor":
            out_nbytes.setdefault(c.name, _nbytes(out))
        row.update(timed_on_mp=timed_mp, scaled_from_crop=use_crop)
        if use_crop:
            row["note"] = (row["note"] + "; " if row["note"] else "") + (
                f"timed on {timed_mp:.2g} MP ({inp.shape[0]}x{inp.shape[1]} crop), "
                "scaled per megapixel"
            )
        ref = c.reference or case.reference
        if ref is not None and c.role != "floor":
            try:
                key = (id(ref), region)
                if key not in ref_cache:
                    ref_cache[key] = np.asarray(ref.fn(inp))
                got = c.post(out) if c.post is not None else out
                acc = (ref.metric or _DEFAULT_METRIC)(np.asarray(got), ref_cache[key])
                row["accuracy"] = {"reference": ref.name, "units": ref.units, **acc}
                del got
            except Exception as exc:  # noqa: BLE001
                row["accuracy"] = {
                    "reference": ref.name,
                    "max_abs_error": None,
                    "problem": f"{type(exc).__name__}: {exc}"[:500],
                }
        del out
        live.append(_Live(c, row, args, mp / timed_mp))

    for c in contestants:
        warm_up(c)
    if case.copy_floors:
        ours = [c.name for c in contestants if c.role == "ours" and c.name in out_nbytes]
        basis = ours[0] if ours else (case.reference_peer if case.reference_peer in out_nbytes else None)
        o_bytes = out_nbytes.get(basis, src.nbytes) if basis else src.nbytes
        what = f"the output of {basis}" if basis else "the input"
        warm_up(_copy_floor("numpy copyto (out bytes)", o_bytes, f"{o_bytes / 2**20:.1f} MiB, size of {what}"))
        warm_up(_copy_floor("numpy copyto (in+out bytes)", src.nbytes + o_bytes,
                            f"{(src.nbytes + o_bytes) / 2**20:.1f} MiB, input + output"))
    ref_cache.clear()

    # timed rounds, the garbage collector off, each contestant once per round in a rotating order
    gc.collect()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        for rnd in range(config.repeat):
            k = rnd % len(live) if live else 0
            for item in live[k:] + live[:k]:
                if item.row["status"] != "ok":
                    continue
                try:
                    c0 = time.process_time()
                    t0 = timer()
                    r = item.c.fn(*item.args)
                    t1 = timer()
                    item.cpu += time.process_time() - c0
                    del r
                except Exception as exc:  # noqa: BLE001
                    fail(item.row, exc)
                    continue
                item.times.append(t1 - t0)
    finally:
        if was_enabled:
            gc.enable()

    for item in live:
        row, times = item.row, item.times
        if row["status"] != "ok" or not times:
            continue
        med = float(np.median(times))
        wall = sum(times)
        row.update(
            median_s=med * item.scale,
            min_s=min(times) * item.scale,
            max_s=max(times) * item.scale,
            spread=(max(times) - min(times)) / med if med > 0 else None,
            cpu_utilisation=item.cpu / wall if wall > 0 else None,
            repeat=len(times),
            times_s=times,
            mp_per_s=row["timed_on_mp"] / med if med > 0 else None,
        )
    live.clear()

    ref_row = next(r for r in rows if r["contestant"] == case.reference_peer)
    for r in rows:
        if r["median_s"] is not None and ref_row["median_s"]:
            r["ratio_to_ref"] = r["median_s"] / ref_row["median_s"]
    if log is not None:
        for r in rows:
            log.write(f"  {case.name:<16} {r['contestant']:<44} {_fmt_status(r)}\n")
        log.flush()

    info = {
        "name": case.name,
        "description": case.description,
        "note": case.note,
        "reference": case.reference.name if case.reference else None,
        "reference_peer": case.reference_peer,
        "input": {"shape": list(src.shape), "dtype": str(src.dtype), "seed": config.seed},
        "load_average_at_start": load_at_start,
        "available": any(r["role"] == "ours" and r["status"] == "ok" for r in rows),
    }
    return info, rows


def _fmt_status(row: dict) -> str:
    if row["status"] != "ok":
        return f"{row['status']}: {row['note']}"
    cpu = row["cpu_utilisation"]
    return (
        f"{row['median_s'] * 1e3:10.2f} ms  (first call {row['first_call_s'] * 1e3:.1f} ms"
        + (f", {cpu:.2f} cores busy)" if cpu is not None else ")")
    )


# --------------------------------------------------------------------------------------------------
# Machine and output


def _git_commit() -> dict:
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        dirty = subprocess.run(
            # the results being rewritten by this very run do not make the code dirty
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)benchmarks/results"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        )
        if rev.returncode == 0:
            return {"git_commit": rev.stdout.strip(), "git_dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        pass
    return {"git_commit": None, "git_dirty": None}


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def machine_info() -> dict:
    """CPU, versions and thread counts that the timings depend on."""
    info: dict[str, Any] = {
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu_model": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    try:
        import numba

        info["numba"] = numba.__version__
        info["numba_threads"] = numba.get_num_threads()
    except ImportError:
        info["numba"] = info["numba_threads"] = None
    try:
        import cv2

        info["cv2"] = cv2.__version__
        info["cv2_threads"] = cv2.getNumThreads()
    except ImportError:
        info["cv2"] = info["cv2_threads"] = None
    for key in ("skimage", "colour", "matplotlib"):
        info[key] = _module_version(key)
    info["thread_env"] = {k: os.environ[k] for k in THREAD_ENV if k in os.environ}
    info["load_average_at_start"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    info.update(_git_commit())
    return info


def _atomic_write(path: Path, write: Callable[[Any], None], mode: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if "b" not in mode else {})) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are for everyone to read
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    return obj


def finish_run(area: str, result: dict, out_dir: Path, *, chart: bool, draw, table, stream, started: float) -> dict:
    """The end of an area's own ``run``: the chart ``draw(result, path)`` as ``<area>.png`` (when
    ``chart``; without matplotlib the result says why there is none), the duration, ``<area>.json``
    written atomically, and the Markdown ``table(result)`` on ``stream``. Returns ``result``."""
    if chart:
        try:
            draw(result, Path(out_dir) / f"{area}.png")
            result["chart"] = f"{area}.png"
        except ImportError as exc:
            result["chart_skipped"] = f"matplotlib is not installed (the 'bench' extra): {exc}"
    result["duration_s"] = time.perf_counter() - started
    write_json_atomic(Path(out_dir) / f"{area}.json", result)
    stream.write(table(result))
    return result


def write_json_atomic(path: Path, data: dict) -> None:
    """Strict JSON (non-finite numbers become null), written to a temp file then renamed."""
    text = json.dumps(_json_safe(data), indent=1, allow_nan=False)
    _atomic_write(Path(path), lambda f: f.write(text + "\n"), "w")


def _err_text(row: dict) -> str:
    if row["status"] != "ok":
        return row["status"]
    acc = row["accuracy"]
    if acc is None:
        return "–"
    if acc.get("score") is not None:  # a quality figure (higher is better), e.g. HVS-PSNR of a halftone
        return f"{acc.get('score_name', 'score')} {acc['score']:.2f}"
    err = acc.get("max_abs_error")
    if err is None:
        return "n/a (" + str(acc.get("problem", "")) + ")"
    text = f"{err:.2e}"
    if "delta_e76_max" in acc:
        text += f" (ΔE {acc['delta_e76_max']:.3g})"
    if acc.get("nan_count"):
        text += f" + {acc['nan_count']} NaN"
    return text


def markdown_table(result: dict) -> str:
    """case | contestant | median ms | MP/s | ratio to peer | max error, with the notes below."""
    lines = [
        f"### {result['area']} ({result['mode']}, {result['settings']['size'][0]}x"
        f"{result['settings']['size'][1]}, median of {result['settings']['repeat']})",
        "",
        "| case | contestant | median ms | MP/s | ratio to peer | max error |",
        "| --- | --- | ---: | ---: | ---: | --- |",
    ]
    notes: list[str] = []
    for r in result["rows"]:
        name = r["contestant"]
        if r["scaled_from_crop"]:
            name += f" [timed on {r['timed_on_mp']:.2g} MP]"
        if r["contestant"] == r["ref_peer"]:
            name += " (peer)"
        med = f"{r['median_s'] * 1e3:.1f}" if r["median_s"] is not None else "–"
        mps = f"{r['mp_per_s']:.0f}" if r["mp_per_s"] is not None else "–"
        ratio = f"{r['ratio_to_ref']:.2f}" if r["ratio_to_ref"] is not None else "–"
        lines.append(f"| {r['case']} | {name} | {med} | {mps} | {ratio} | {_err_text(r)} |")
    case_ref = {c["name"]: c["reference"] for c in result["cases"]}
    for c in result["cases"]:
        notes.append(
            f"- **{c['name']}**: ratio to {c['reference_peer']}; accuracy against "
            f"{c['reference'] or 'a reference per contestant'}." + (f" {c['note']}" if c["note"] else "")
        )
        for r in result["rows"]:
            if r["case"] != c["name"] or r["role"] == "floor":
                continue
            bits = [] if r["status"] == "ok" else [r["status"]]
            if r["note"]:
                bits.append(r["note"])
            acc = r["accuracy"]
            if acc and acc.get("reference") != case_ref[c["name"]]:
                bits.append(f"accuracy against {acc['reference']}")
            if bits:
                notes.append(f"  - {r['contestant']}: " + "; ".join(bits))
    return "\n".join(lines + [""] + notes) + "\n"


_STYLE = {  # library -> (marker, colour); ours is always a blue star
    "printkit": ("*", "tab:blue"),
    "Pillow": ("o", "tab:orange"),
    "OpenCV": ("o", "tab:orange"),
    "scikit-image": ("s", "tab:green"),
    "colour-science": ("^", "tab:red"),
    "numpy": ("D", "tab:purple"),
}


def _score_panel(ax, rows, scored) -> None:
    """A panel of quality scores (linear axis, higher is better) against speed."""
    for r in rows:
        if r["role"] == "floor":
            ax.axvline(r["mp_per_s"], color="0.5", ls=":" if "in+out" in r["contestant"] else "--", lw=1)
    for k, r in enumerate(scored):
        acc = r["accuracy"]
        marker, colour = _STYLE.get(r["library"], ("x", "black"))
        if r["role"] == "ours":
            marker, colour = "*", "tab:blue"
        ax.plot([r["mp_per_s"]], [acc["score"]], marker=marker, color=colour, ms=12 if marker == "*" else 7,
                ls="none")
        ax.annotate(r["contestant"], (r["mp_per_s"], acc["score"]), textcoords="offset points",
                    xytext=(6, (6, -10, 14, -18)[k % 4]), fontsize=7)
    ax.set_ylabel(scored[0]["accuracy"].get("score_name", "score") + " (higher is better)", fontsize=8)


def write_chart(result: dict, path: Path) -> None:
    """Accuracy (log max error) against speed (log MP/s), one panel per case, one labelled marker per
    contestant; the copy floors are vertical lines. A zero error (the reference itself) is drawn a decade
    below the panel's smallest non-zero error and labelled '= 0'. Raises ImportError without matplotlib."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cases = [c["name"] for c in result["cases"]]
    n = max(len(cases), 1)
    ncols = min(4, n)
    nrows = math.ceil(n / ncols)
    single = n == 1  # one case: a larger panel, so that its labels have room
    fig = Figure(figsize=(10.0, 7.0) if single else (4.4 * ncols, 3.5 * nrows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    xs = [r["mp_per_s"] for r in result["rows"] if r["mp_per_s"]]
    for i, ax in enumerate(axes.flat):
        if i >= len(cases):
            ax.set_visible(False)
            continue
        name = cases[i]
        rows = [r for r in result["rows"] if r["case"] == name and r["mp_per_s"] is not None]
        ax.set_title(name, fontsize=9)
        ax.set_xscale("log")
        ax.grid(True, which="major", alpha=0.3)
        scored = [r for r in rows if (r["accuracy"] or {}).get("score") is not None]
        if scored:
            _score_panel(ax, rows, scored)
            if i + ncols >= len(cases):
                ax.set_xlabel("megapixels / s")
                ax.xaxis.set_tick_params(labelbottom=True)
            continue
        ax.set_yscale("log")
        errs = [(r["accuracy"] or {}).get("max_abs_error") for r in rows if r["role"] != "floor"]
        nonzero = [e for e in errs if e]
        zero_at = 10.0 ** (math.floor(math.log10(min(nonzero))) - 1) if nonzero else 1e-16
        k = 0
        for r in rows:
            if r["role"] == "floor":
                ax.axvline(r["mp_per_s"], color="0.5", ls=":" if "in+out" in r["contestant"] else "--", lw=1)
                continue
            err = (r["accuracy"] or {}).get("max_abs_error")
            if err is None:
                continue
            y = err if err > 0 else zero_at
            marker, colour = _STYLE.get(r["library"], ("x", "black"))
            if r["role"] == "ours":
                marker, colour = "*", "tab:blue"
            ax.plot([r["mp_per_s"]], [y], marker=marker, color=colour, ms=12 if marker == "*" else 7, ls="none")
            label = r["contestant"] + (" [crop]" if r["scaled_from_crop"] else "") + (" = 0" if err == 0 else "")
            ax.annotate(label, (r["mp_per_s"], y), textcoords="offset points",
                        xytext=(5, 4 if k % 2 == 0 else -10), fontsize=6.5)
            k += 1
        if not k:
            ax.text(0.5, 0.5, "no accuracy figures", transform=ax.transAxes, ha="center", fontsize=8)
        else:
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo / 3, hi * 3)
        if i % ncols == 0:
            ax.set_ylabel("max abs error")
        if i + ncols >= len(cases):
            ax.set_xlabel("megapixels / s")
            ax.xaxis.set_tick_params(labelbottom=True)
    if xs:
        axes.flat[0].set_xlim(min(xs) / 2, max(xs) * 4)
    s = result["settings"]
    import textwrap

    title = (
        f"{result['area']}: accuracy against speed ({result['mode']} run, {s['size'][0]}x{s['size'][1]}, "
        f"{result['date'][:10]}). Star: ours; dashed line: numpy copy of the output, dotted: of input + "
        "output; [crop]: timed on a crop"
    )
    fig.suptitle("\n".join(textwrap.wrap(title, 120 if single else 40 * ncols)), fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    _atomic_write(Path(path), lambda f: f.write(buf.getvalue()), "wb")


def run_area(
    name: str,
    module,
    config: Config,
    out_dir: Path = RESULTS_DIR,
    *,
    chart: bool = True,
    stream: TextIO | None = None,
    log: TextIO | None = None,
    timer: Callable[[], float] = time.perf_counter,
) -> dict:
    """Run one area; write ``<out_dir>/<name>.json`` (and ``.png``), print the Markdown table."""
    stream = sys.stdout if stream is None else stream
    out_dir = Path(out_dir)
    started = time.perf_counter()
    info = machine_info()
    cases: list[dict] = []
    rows: list[dict] = []
    if log is not None:
        log.write(f"{name}: {getattr(module, 'TITLE', '')}\n")
    case_iter: Iterable[Case] = module.build_cases(config)
    for case in case_iter:
        if config.cases and not any(s in case.name for s in config.cases):
            continue
        ci, cr = run_case(case, config, log=log, timer=timer)
        cases.append(ci)
        rows.extend(cr)
        del case
        gc.collect()
    info["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    result = {
        "schema": SCHEMA,
        "area": name,
        "title": getattr(module, "TITLE", ""),
        "mode": "quick" if config.quick else "full",
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "duration_s": None,
        "machine": info,
        "settings": {
            "size": list(config.size),
            "repeat": config.repeat,
            "crop": config.crop,
            "seed": config.seed,
            "case_filter": list(config.cases),
            "statistic": "median of repeat calls after one warm-up call; min, max, spread=(max-min)/median",
            "order": "interleaved: each round times every contestant of a case once, order rotating",
            "ratio": "this contestant's median / the reference peer's median, same run (< 1: faster)",
            "cpu_utilisation": "process CPU seconds / wall seconds over the timed calls (cores kept busy)",
            "threads": "library defaults, not set by the harness (see machine.cv2_threads, numba_threads)",
        },
        "cases": cases,
        "rows": rows,
        "chart": None,
        "chart_skipped": None,
    }
    if chart:
        png = out_dir / f"{name}.png"
        try:
            write_chart(result, png)
            result["chart"] = png.name
        except ImportError as exc:
            result["chart_skipped"] = f"matplotlib is not installed (the 'bench' extra): {exc}"
    else:
        result["chart_skipped"] = "disabled (--no-chart)"
    result["duration_s"] = time.perf_counter() - started
    write_json_atomic(out_dir / f"{name}.json", result)
    stream.write(markdown_table(result))
    stream.write(f"\nwrote {out_dir.name}/{name}.json")
    if result["chart"]:
        stream.write(f" and {out_dir.name}/{result['chart']}\n")
    else:
        stream.write(f"; chart skipped: {result['chart_skipped']}\n")
    stream.flush()
    return result
