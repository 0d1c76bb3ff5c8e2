"""The print job's kernels compiled in a second process while a scene renders (first use only).

numba compiles on one core, one kernel at a time. A scene input is rendered before it is printed,
and the print stages' kernels (screening, separation, simulation, colour difference) do not depend on
the render, so on a machine with two cores or more their first compile can run beside the render's:
:func:`start` launches ``python -m halftone.press.warm`` with the job's options, which runs the job on
a small synthetic image into a temporary folder, so that numba's cache holds the kernels by the time
the render is done; :func:`finish` waits for it (a kernel the helper has not written yet is simply
compiled by the job itself). Nothing is started when the kernels are already cached, on one core,
or when numba's cache cannot be read; the helper writes nothing but the cache.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["start", "finish", "kernels_cached"]

#: The options a helper run takes from the job (the ones that select which kernels run).
_FIELDS = ("dpi", "lpi", "ppi", "gcr", "ink_limit", "angles", "spot", "yn_n", "equalize", "separation", "intent",
           "linearize_tone", "plate_compression", "screening", "overlap")


def kernels_cached(screening: str = "am") -> bool:
    """Whether numba's cache holds the print job's largest kernel for ``screening`` (the banded AM
    screen, or the FM bands' pass) for the current sources; True when that cannot be told (then
    nothing is started)."""
    try:
        from .screening import FM_SCREENINGS, _am_band, _fm_band

        kernel = _fm_band if screening in FM_SCREENINGS else _am_band
        return bool(kernel._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba's cache internals: when in doubt, do nothing
        return True


def start(opts):
    """The helper process for the job's options ``opts`` (:class:`halftone.press.options.PressOptions`),
    or None when it is not worth starting (kernels cached, one core, a profile or other file input)."""
    if (os.cpu_count() or 1) < 2 or opts.profile is not None or kernels_cached(opts.screening):
        return None
    fields = {k: getattr(opts, k) for k in _FIELDS}
    root = str(Path(__file__).resolve().parents[2])  # the folder holding the packages, as imported here
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH"))))}
    try:
        return subprocess.Popen([sys.executable, "-m", "halftone.press.warm", json.dumps(fields)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=env)
    except OSError:
        return None


def finish(proc, timeout: float = 120.0) -> None:
    """Wait for the helper (at most ``timeout`` seconds), or stop it; None does nothing."""
    if proc is None:
        return
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    except BaseException:  # the job interrupted: the helper goes too
        proc.kill()
        proc.wait()
        raise


def _main(argv) -> int:
    import numpy as np

    from .options import PressOptions
    from .pipeline import print_preview

    fields = json.loads(argv[0])
    if fields.get("angles") is not None:
        fields["angles"] = tuple(fields["angles"])
    opts = PressOptions(**fields)
    rng = np.random.default_rng(0)
    image = rng.random((24, 32, 3), dtype=np.float32)
    with tempfile.TemporaryDirectory(prefix="printkit-warm-") as folder:
        print_preview(image, os.path.join(folder, "out"), opts)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
