"""The measured tables of ``benchmarks/README.md``, generated from the committed results.

Each area's table is written between two markers in the README::

    <!-- table AREA: generated from results/FILE by python -m benchmarks.tables; do not edit -->
    ...
    <!-- end table AREA -->

``python -m benchmarks.tables`` rewrites every such block from ``benchmarks/results`` with the area's
own table function (the one its run prints); ``--check`` only says which blocks differ (exit status 1),
as the test suite does, so a table cannot drift from the results it claims to show.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
from pathlib import Path

from .harness import RESULTS_DIR

README = Path(__file__).resolve().parent / "README.md"

#: area -> (results file, module, table function): the function each area's run prints its table with.
TABLES = {
    "colorproc": ("colorproc.json", "benchmarks.harness", "markdown_table"),
    "halftone": ("halftone.json", "benchmarks.harness", "markdown_table"),
    "halftone-4096": ("4096/halftone.json", "benchmarks.harness", "markdown_table"),
    "render": ("render.json", "benchmarks.render_bench", "_table"),
    "gi": ("gi.json", "benchmarks.gi_bench", "_table"),
    "targets": ("targets.json", "benchmarks.targets_bench", "_table"),
    "pipeline": ("pipeline.json", "benchmarks.pipeline_bench", "_table"),
    "compile": ("compile.json", "benchmarks.compile_bench", "_table"),
}

_BLOCK = re.compile(r"(<!-- table (?P<area>[a-z0-9_-]+): generated from results/(?P<file>[^ ]+) by python -m "
                    r"benchmarks\.tables; do not edit -->\n)(?P<body>.*?)(<!-- end table (?P=area) -->)", re.S)


def table(area: str, results: Path = RESULTS_DIR) -> str:
    """The Markdown table of ``area`` from its committed results file."""
    if area not in TABLES:
        raise ValueError(f"area: expected one of {', '.join(TABLES)}, got {area!r}")
    name, module, function = TABLES[area]
    result = json.loads((Path(results) / name).read_text(encoding="utf-8"))
    text = getattr(importlib.import_module(module), function)(result).strip("\n")
    # the tables' own headings become bold lines: the README's sections hold them
    text = re.sub(r"^#+ (.*)$", r"**\1**", text, flags=re.M)
    return text + "\n"


def refresh(text: str, results: Path = RESULTS_DIR) -> tuple[str, list[str]]:
    """``text`` with every generated block made anew; also the areas whose block changed."""
    changed: list[str] = []

    def block(m: re.Match) -> str:
        area, file = m.group("area"), m.group("file")
        if area not in TABLES or TABLES[area][0] != file:
            raise ValueError(f"{README.name}: a table block names area {area!r} and file {file!r}, "
                             f"which {__name__}.TABLES does not pair")
        body = table(area, results)
        if body != m.group("body"):
            changed.append(area)
        return m.group(1) + body + m.group(5)

    return _BLOCK.sub(block, text), changed


def blocks(text: str) -> list[str]:
    """The areas that have a generated block in ``text``, in order."""
    return [m.group("area") for m in _BLOCK.finditer(text)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.tables", description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="only report the blocks that differ (exit status 1)")
    args = p.parse_args(argv)
    old = README.read_text(encoding="utf-8")
    new, changed = refresh(old)
    if args.check:
        if changed:
            print(f"{README}: generated tables out of date: {', '.join(changed)} "
                  "(run python -m benchmarks.tables)", file=sys.stderr)
            return 1
        return 0
    if new != old:
        README.write_text(new, encoding="utf-8")
    print(f"{README}: {len(blocks(new))} tables, {len(changed)} rewritten ({', '.join(changed) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
