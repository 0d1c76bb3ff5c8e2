"""Batch print previews: many inputs, parallel processes, skip what is done, resume after a kill.

:func:`run_batch` takes files and folders (a folder contributes its image, RAW and scene files, not
recursing, in name order), gives each input its own output folder ``OUT_DIR/<stem>-preview`` (a
``-2``, ``-3``... suffix where two inputs share a stem) and runs :func:`halftone.press.pipeline.print_preview`
on each in ``jobs`` worker processes (or on a Dask cluster, see below). Each input's result is the
same as a one-by-one run: the pipeline is deterministic and a worker is a fresh process.

Bookkeeping: ``OUT_DIR/manifest.json`` records every input (its absolute path, size and
modification time, the options' fingerprint, the output folder, ``done`` or ``failed`` with the error
message, seconds). It is rewritten atomically after each input finishes, so a run that is killed
keeps what it finished; the next run with the same options skips inputs recorded ``done`` whose file
is unchanged and whose ``report.json`` is there, and redoes the rest. ``overwrite=False``
(``--no-overwrite``) also skips any input whose output folder already holds a ``report.json``,
manifest or not. A failing input is reported and recorded; the others go on.

Dask (the optional ``distributed`` extra): ``scheduler="local"`` starts an embedded
``dask.distributed.LocalCluster`` of ``jobs`` single-threaded worker processes; any other string is
the address of a running scheduler (``tcp://host:8786``). The bookkeeping is the same.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

__all__ = ["expand_inputs", "output_names", "run_batch", "BatchResult", "MANIFEST", "INPUT_SUFFIXES"]

MANIFEST = "manifest.json"
INPUT_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp", ".dng", ".cr2", ".cr3", ".nef",
                  ".arw", ".orf", ".rw2", ".raf", ".pef", ".srw", ".json", ".obj")


class BatchResult(dict):
    """``{"done": [...], "skipped": [...], "failed": [(input, message), ...], "manifest": path}``."""


def expand_inputs(inputs) -> list[Path]:
    """Files as given (in order), folders replaced by their input files in name order; duplicates
    (the same file twice) kept once. A missing path raises ``FileNotFoundError`` naming it."""
    out, seen = [], set()
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            files = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in INPUT_SUFFIXES)
        elif p.exists():
            files = [p]
        else:
            raise FileNotFoundError(f"{item}: no such file or folder")
        for f in files:
            key = os.path.realpath(f)
            if key not in seen:
                seen.add(key)
                out.append(f)
    return out


def output_names(files) -> list[str]:
    """``<stem>-preview`` per input, made unique with ``-2``, ``-3``... in input order."""
    names, used = [], {}
    for f in files:
        base = f"{Path(f).stem}-preview"
        k = used.get(base, 0) + 1
        used[base] = k
        names.append(base if k == 1 else f"{base}-{k}")
    return names


#: Options that change no output (a safety limit), left out of the fingerprint so that changing them
#: does not redo finished inputs.
_NOT_FINGERPRINTED = ("max_device_pixels",)


def _fingerprint(options: dict) -> str:
    kept = {k: v for k, v in options.items() if k not in _NOT_FINGERPRINTED}
    text = json.dumps(kept, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _stat(path: Path) -> dict:
    st = path.stat()
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _load_manifest(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(data, dict) and isinstance(data.get("entries"), dict):
            return data
    except (OSError, ValueError):
        pass
    return {"version": 1, "entries": {}}


def _write_manifest(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _worker_init(threads: int) -> None:  # pragma: no cover - runs in the workers
    # SIGTERM (sent by the parent when the batch is stopped) raises in the worker, so that the
    # input it is on cleans up its staging folder as Ctrl-C does
    import signal

    from colorproc.commands import raise_terminated

    signal.signal(signal.SIGTERM, raise_terminated)
    try:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    except Exception:  # noqa: BLE001 - threads are an optimisation only
        pass


def _one(src: str, outdir: str, options: dict) -> tuple[str, float, str]:
    """Run one input; returns (status, seconds, message). Never raises for a bad input."""
    t0 = time.perf_counter()
    try:
        from colorproc.errors import ColorprocError

        from .pipeline import print_preview

        try:
            print_preview(src, outdir, **options)
        except (ColorprocError, ValueError, OSError) as exc:
            return "failed", time.perf_counter() - t0, " ".join(str(exc).split())
    except Exception as exc:  # noqa: BLE001 - one input's failure must not stop the batch
        return "failed", time.perf_counter() - t0, f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    return "done", time.perf_counter() - t0, ""


def run_batch(inputs, out_dir, *, jobs: int = 1, overwrite: bool = True, scheduler: str | None = None,
              progress=None, **options) -> BatchResult:
    """Preview every input into ``out_dir`` (see the module docstring). ``options`` are
    :func:`halftone.press.pipeline.print_preview`'s keyword arguments; ``progress(done, total, input,
    status)`` is called as inputs finish. Returns a :class:`BatchResult`."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    from .options import PressOptions

    PressOptions(**options)  # a bad option stops the batch before any input is read
    files = expand_inputs(inputs)
    if not files:
        raise ValueError("no input files (folders contribute files ending in " + ", ".join(INPUT_SUFFIXES) + ")")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK | os.X_OK):
        raise PermissionError(f"{out}: output folder is not writable")
    mpath = out / MANIFEST
    manifest = _load_manifest(mpath)
    key = _fingerprint(options)
    entries = manifest["entries"]
    todo, result = [], BatchResult(done=[], skipped=[], failed=[], manifest=str(mpath))
    for f, name in zip(files, output_names(files)):
        src = os.path.realpath(f)
        target = out / name
        finished = (target / "report.json").is_file()
        e = entries.get(src)
        same = e is not None and e.get("status") == "done" and e.get("options") == key and e.get("input") == _stat(f)
        if finished and (same or not overwrite):
            result["skipped"].append(str(f))
            continue
        todo.append((str(f), src, str(target)))
    manifest.update(version=1, options=options, options_key=key)
    _write_manifest(mpath, manifest)

    def record(f, src, target, status, seconds, message):
        entries[src] = {"status": status, "outdir": Path(target).name, "options": key,
                        "input": _stat(Path(f)), "seconds": round(seconds, 3), "error": message or None}
        _write_manifest(mpath, manifest)
        if status == "done":
            result["done"].append(f)
        else:
            result["failed"].append((f, message))
        if progress is not None:
            progress(len(result["done"]) + len(result["failed"]), len(todo), f, status)

    if not todo:
        return result
    if scheduler is not None:
        _run_dask(todo, options, jobs, scheduler, record)
    elif jobs == 1:
        for f, src, target in todo:
            record(f, src, target, *_one(f, target, options))
    else:
        import multiprocessing as mp

        threads = max(1, (os.cpu_count() or 1) // jobs)
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"),
                                   initializer=_worker_init, initargs=(threads,))
        from colorproc.commands import on_forced_stop

        # a command ended for it (colorproc.commands) takes its workers along
        forget = on_forced_stop(lambda: [p.kill() for p in list((getattr(pool, "_processes", None) or {}).values())])
        try:
            futures = {pool.submit(_one, f, target, options): (f, src, target) for f, src, target in todo}
            for fut in as_completed(futures):
                f, src, target = futures[fut]
                try:
                    status, seconds, message = fut.result()
                except Exception as exc:  # noqa: BLE001 - a crashed worker fails its input only
                    status, seconds, message = "failed", 0.0, f"worker failed: {type(exc).__name__}: {exc}"
                record(f, src, target, status, seconds, message)
        except BaseException:  # Ctrl-C, SIGTERM: stop now, not after the queue
            _stop_pool(pool)
            raise
        finally:
            forget()
        pool.shutdown(wait=True)
    return result


def _stop_pool(pool, grace_s: float = 1.0) -> None:
    """Cancel what has not started and stop the workers: each gets SIGTERM, which its input's clean-up
    handles (see :func:`_worker_init`), and is killed if still there after ``grace_s``."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()


def _run_dask(todo, options, jobs, scheduler, record):
    try:
        from dask.distributed import Client, LocalCluster, as_completed as dask_completed
    except ImportError as exc:
        raise RuntimeError("the Dask scheduler needs the 'distributed' extra "
                           "(pip install 'printkit[distributed]')") from exc
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        submitted, items = [], {}
        for f, src, target in todo:
            fut = client.submit(_one, f, target, options, pure=False)
            items[fut.key] = (f, src, target)
            submitted.append(fut)
        for fut in dask_completed(submitted):
            f, src, target = items[fut.key]
            try:
                status, seconds, message = fut.result()
            except Exception as exc:  # noqa: BLE001
                status, seconds, message = "failed", 0.0, f"worker failed: {type(exc).__name__}: {exc}"
            record(f, src, target, status, seconds, message)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
