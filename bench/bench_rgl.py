"""Benchmark: RGL files (``mitsuba_shade.rgl``), not a test.

1. Time to tabulate a roughconductor (alpha 0.2, gold) into an RGL file at the
   default resolution (16 theta_i x 32 x 32, RGB), median of ``--runs``; and
   of an anisotropic one (alpha_u 0.1, alpha_v 0.3), once.
2. Render time of ``bsdf_checks.sphere_scene`` with Mitsuba's ``measured`` on
   the tabulated file against the analytic source, in llvm_ad_rgb: one
   warm-up render each, then alternating runs; medians, the ratio, and Dr.Jit's
   kernel-history time (execution only, less sensitive to a loaded machine).
3. The tabulation error of that file (L1 of eval on 100k random pairs).

Run: ``.venv/bin/python bench/bench_rgl.py [--runs N] [--size PX] [--spp N]``.
Prints the figures, and the load average, since other processes share the cores.
"""

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import mitsuba_shade  # noqa: F401  (must precede mitsuba/drjit)

import _timing
import drjit as dr
import mitsuba as mi


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _timing.add_render_eval_arguments(parser, runs=5)
    args = parser.parse_args()
    mitsuba_shade.set_variant("llvm_ad_rgb")
    from mitsuba_shade import rgl
    from mitsuba_shade.compare import bsdf_checks

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    source = {"type": "roughconductor", "alpha": 0.2, "material": "Au"}
    bsdf = mi.load_dict(source)
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / "gold.bsdf"
        times = []
        for _ in range(args.runs):
            start = time.perf_counter()
            rgl.tabulate(bsdf, path, force=True)
            times.append(time.perf_counter() - start)
        print(f"tabulate roughconductor alpha 0.2 (isotropic, {path.stat().st_size / 1e6:.1f} MB): "
              f"median {statistics.median(times):.2f} s [{min(times):.2f}-{max(times):.2f}]")
        aniso = mi.load_dict({"type": "roughconductor", "alpha_u": 0.1, "alpha_v": 0.3})
        start = time.perf_counter()
        rgl.tabulate(aniso, Path(scratch) / "aniso.bsdf")
        print(f"tabulate anisotropic roughconductor ({(Path(scratch) / 'aniso.bsdf').stat().st_size / 1e6:.1f} MB): "
              f"{time.perf_counter() - start:.2f} s")
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        scenes = {name: mi.load_dict(bsdf_checks.sphere_scene(b, width=args.size, height=args.size, spp=args.spp))
                  for name, b in (("roughconductor", source), ("measured", {"type": "measured", "filename": str(path)}))}
        results = _timing.alternating(_timing.render_timers(scenes, args.spp), args.runs)
        walls = {name: statistics.median(r[0]) for name, r in results.items()}
        kernels = {name: statistics.median(r[1]) for name, r in results.items()}
        for name in scenes:
            print(f"render {args.size}^2 {args.spp} spp, {name:14s}: wall {1000 * walls[name]:8.1f} ms, "
                  f"kernels {1000 * kernels[name]:8.1f} ms")
        print(f"measured / roughconductor: wall {walls['measured'] / walls['roughconductor']:.2f}x, "
              f"kernels {kernels['measured'] / kernels['roughconductor']:.2f}x")
        error = rgl.tabulation_error(bsdf, mi.load_dict({"type": "measured", "filename": str(path)}))
        print(f"tabulation error (alpha 0.2): L1 {100 * error['l1']:.2f}%, albedo ratio {error['albedo_ratio']:.4f}, "
              f"per-pair median {100 * error['median']:.2f}%, p90 {100 * error['p90']:.2f}%")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
