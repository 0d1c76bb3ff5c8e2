"""Mitsuba 3 as the reference renderer of the bundled Cornell box, and the comparison metric.

:func:`mitsuba_cornell` renders Mitsuba's own ``mi.cornell_box()`` (so that our scene code is not
trusted) with its ``scalar_rgb`` variant and a box pixel filter instead of its Gaussian (FACTS), by
the ``direct`` integrator or the ``path`` integrator (``max_depth=-1`` by default: its depth 8 loses
0.7 % of the luminance). :func:`comparison_mask` keeps the pixels that see geometry, the light and the
2 pixels around it (8-connected) excluded; :func:`rel_rmse` is the relative RMSE of luminance (Rec.
709 weights of linear RGB), ``sqrt(mean((Y - Y_ref)^2)) / mean(Y_ref)``. The benchmarks
(``raytrace_mitsuba``, ``radiosity_mitsuba``, the ``gi`` area) and the tests use these.
"""

from __future__ import annotations

import numpy as np

from colorproc.cie import REC709_LUMA as LUMA
from render3d.estimate import comparison_mask  # the pixels the render's own estimate uses too

__all__ = ["LUMA", "mitsuba_cornell", "comparison_mask", "rel_rmse"]


def mitsuba_cornell(size: int, spp: int, integrator: str = "path", *, seed: int = 1, max_depth: int = -1) -> np.ndarray:
    """Mitsuba's Cornell box, ``size`` x ``size`` at ``spp``, linear RGB float64 (H, W, 3)."""
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    d = mi.cornell_box()
    d["integrator"] = {"type": "direct"} if integrator == "direct" else {"type": "path", "max_depth": max_depth}
    d["sensor"]["film"].update(width=size, height=size, rfilter={"type": "box"})
    d["sensor"]["sampler"] = {"type": "independent", "sample_count": spp}
    return np.array(mi.render(mi.load_dict(d), spp=spp, seed=seed), dtype=np.float64)[..., :3]


def rel_rmse(img, ref, mask) -> float:
    """``sqrt(mean((Y - Y_ref)^2)) / mean(Y_ref)`` over ``mask``."""
    y = np.asarray(img, np.float64)[mask] @ LUMA
    yr = np.asarray(ref, np.float64)[mask] @ LUMA
    return float(np.sqrt(np.mean((y - yr) ** 2)) / yr.mean())
