"""render3d's two-pass method against Mitsuba 3 on the bundled cornell-box (standalone; needs
``pip install mitsuba``).

The reference is Mitsuba's ``path`` integrator with ``max_depth=-1`` on its own ``mi.cornell_box()``
(``benchmarks.mitsuba_ref.mitsuba_cornell``), cached under ``~/.cache/printkit/bench`` like the gi
area's references (``PRINTKIT_CACHE_DIR`` moves it; 256 x 256 x 16384 spp takes about 18 minutes on
two cores). Ours: ``render(method="two-pass")`` (radiosity pass with at most ``--patches`` patches,
then the ray-traced pass with ``--gather`` final-gather rays per primary hit, the direct light computed
exactly at the gathered points) for each seed of ``--seeds``.

Reported per seed: seconds, relative RMSE of luminance over the comparison mask
(``benchmarks.mitsuba_ref.rel_rmse``: pixels that see geometry, the light and 2 pixels around it
excluded) and the ratio of mean luminances; then the RMSE of the seeds' mean image and the
seed-to-seed RMSE over sqrt(2), our own noise per render (it adds in quadrature with the bias and
Mitsuba's noise).

Measured (this 2-core VM, 2026-12-13; ``python -m benchmarks.twopass_mitsuba``, defaults): 256 x 256
against Mitsuba 16384 spp, 2000 patches, gather 256, spp 64, 4 light samples: 1.92 % and 1.90 %
(seeds 0 and 1; mean luminance ratio 0.9977), 1.63 % for their mean; own noise 1.41 % per render;
77-81 s per render.

Usage: ``python -m benchmarks.twopass_mitsuba [--size 256] [--mitsuba-spp 16384] [--spp 64]
[--gather 256] [--patches 2000] [--light-samples 4] [--seeds 0,1] [--reference ref.npy]
[--json out.json]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from .mitsuba_ref import LUMA, comparison_mask, rel_rmse


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.twopass_mitsuba", description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--mitsuba-spp", type=int, default=16384)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--gather", type=int, default=256)
    ap.add_argument("--patches", type=int, default=2000)
    ap.add_argument("--light-samples", type=int, default=4)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--reference", default=None, help="a saved Mitsuba image (.npy, (H, W, 3)) instead of the cache")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    import render3d

    from .gi_bench import _reference
    from .harness import write_json_atomic

    if args.reference:
        ref = np.load(args.reference)
    else:
        try:
            import mitsuba  # noqa: F401
        except ImportError as exc:
            print(f"twopass_mitsuba: Mitsuba 3 is not installed (pip install mitsuba): {exc}", file=sys.stderr)
            return 2
        ref = _reference(args.size, "path", args.mitsuba_spp, sys.stdout)
    if ref.shape[:2] != (args.size, args.size):
        print(f"twopass_mitsuba: the reference is {ref.shape[1]} x {ref.shape[0]}, not {args.size}^2", file=sys.stderr)
        return 2
    flat = render3d.flatten(render3d.scenes.load("cornell-box"))
    mask = comparison_mask(flat, render3d.render(flat, args.size, args.size).primitive_id)
    render3d.render(flat, 16, 16, method="two-pass", max_patches=50, gather=4, spp=1)  # compile outside the timings
    yr = ref[mask] @ LUMA
    out = {"size": args.size, "mitsuba_spp": args.mitsuba_spp, "spp": args.spp, "gather": args.gather,
           "max_patches": args.patches, "light_samples": args.light_samples, "runs": []}
    imgs = []
    for seed in (int(s) for s in args.seeds.split(",")):
        t0 = time.perf_counter()
        r = render3d.render(flat, args.size, args.size, method="two-pass", max_patches=args.patches,
                            gather=args.gather, spp=args.spp, light_samples=args.light_samples, seed=seed)
        dt = time.perf_counter() - t0
        img = np.asarray(r.image, np.float64)
        imgs.append(img)
        run = {"seed": seed, "seconds": dt, "rel_rmse": rel_rmse(img, ref, mask),
               "mean_luminance_ratio": float((img[mask] @ LUMA).mean() / yr.mean())}
        out["runs"].append(run)
        print(f"seed {seed}: {dt:.1f} s, relative RMSE {100 * run['rel_rmse']:.2f} %, "
              f"mean luminance ratio {run['mean_luminance_ratio']:.4f}", flush=True)
    if len(imgs) > 1:
        out["rel_rmse_of_mean"] = rel_rmse(np.mean(imgs, axis=0), ref, mask)
        out["own_noise_per_render"] = rel_rmse(imgs[0], imgs[1], mask) / np.sqrt(2.0)
        print(f"mean of the {len(imgs)} renders: {100 * out['rel_rmse_of_mean']:.2f} %; own noise per render "
              f"{100 * out['own_noise_per_render']:.2f} %")
    if args.json:
        write_json_atomic(Path(args.json), out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
