"""Speed and accuracy of printkit beside its peers: ``python -m benchmarks [AREA ...] [--quick]``.

:data:`AREAS` is the registry: area name -> module. An area module defines ``TITLE`` (one line) and
``build_cases(config)`` returning a list of :class:`benchmarks.harness.Case`; the generic harness times
every contestant of every case, measures its accuracy against a stated reference and writes
``benchmarks/results/<area>.json`` and ``<area>.png``. Adding an area (halftone, render3d) is one module
and one line here. Modules are imported only when their area runs, so one area's missing dependency
does not stop the others. An area that sweeps scenes rather than timing operations on one image
(``render``, ``pipeline``, ``gi``, ``targets``, ``compile``) defines ``run(config, out_dir, chart=..., stream=..., log=...)`` instead of
``build_cases`` and writes the same kind of files.
"""

from __future__ import annotations

AREAS: dict[str, str] = {
    "colorproc": "benchmarks.colorproc_bench",
    "halftone": "benchmarks.halftone_bench",
    "render": "benchmarks.render_bench",
    "pipeline": "benchmarks.pipeline_bench",
    "gi": "benchmarks.gi_bench",
    "targets": "benchmarks.targets_bench",
    "compile": "benchmarks.compile_bench",
}

__all__ = ["AREAS"]
