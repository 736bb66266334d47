"""Benchmark: the Python plugins against their built-in peers (not a test).

1. Render time of the same scene (``bsdf_checks.sphere_scene``) with
   ``cooktorrance`` vs ``roughconductor`` and ``toon`` vs ``diffuse``, in
   llvm_ad_rgb: one warm-up render each (kernel compilation), then alternating
   runs; medians and their ratio (target <= 1.02).
2. Direct ``eval`` throughput over 2^22 random direction pairs, plugin vs
   built-in in one process, alternating, medians; ratio of evaluations per
   second (target >= 0.95), from the wall clock (tracing the Python plugin on
   every call included) and from Dr.Jit's kernel history (execution only).

Run: ``.venv/bin/python bench/bench_bsdf.py [--runs N] [--size PX] [--spp N]``.
Prints the figures; asserts nothing.
"""

import argparse
import statistics
import time

import mitsuba_shade  # noqa: F401  (must precede mitsuba/drjit)
import drjit as dr
import mitsuba as mi

PAIRS = [
    ("cooktorrance", {"type": "cooktorrance", "distribution": "ggx", "alpha": 0.2, "material": "Cu"},
     "roughconductor", {"type": "roughconductor", "distribution": "ggx", "alpha": 0.2, "material": "Cu"}),
    ("toon", {"type": "toon", "reflectance": 0.6}, "diffuse", {"type": "diffuse", "reflectance": 0.6}),
]


def time_render(scene, spp, seed):
    dr.sync_thread()
    start = time.perf_counter()
    image = mi.render(scene, seed=seed, spp=spp)
    dr.eval(image)
    dr.sync_thread()
    return time.perf_counter() - start


def time_eval(bsdf, si, wo, ctx):
    """Wall time of one ``eval`` call (tracing + kernel), and the kernels' own execution time.

    The second figure comes from Dr.Jit's kernel history: it is what the
    evaluations cost once traced, and is far less sensitive than the wall
    clock to other processes on a shared machine. Both in seconds.
    """
    dr.kernel_history()  # clear
    dr.sync_thread()
    start = time.perf_counter()
    value = bsdf.eval(ctx, si, wo)
    dr.eval(value)
    dr.sync_thread()
    wall = time.perf_counter() - start
    kernels = sum(k.get("execution_time", 0.0) for k in dr.kernel_history()) * 1e-3  # reported in ms
    return wall, kernels


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs per BSDF (default 5)")
    parser.add_argument("--size", type=int, default=256, help="image width = height (default 256)")
    parser.add_argument("--spp", type=int, default=32, help="samples per pixel (default 32)")
    parser.add_argument("--log2-pairs", type=int, default=22, help="eval over 2^N pairs (default 22)")
    args = parser.parse_args()
    mi.set_variant("llvm_ad_rgb")
    from mitsuba_shade.compare import bsdf_checks as bc

    print(f"variant llvm_ad_rgb, {args.size}x{args.size}, {args.spp} spp, path max_depth 6, "
          f"{args.runs} alternating runs after warm-up; medians")
    for name, params, ref_name, ref_params in PAIRS:
        scenes = {n: mi.load_dict(bc.sphere_scene(p, args.size, args.size, args.spp, max_depth=6))
                  for n, p in ((name, params), (ref_name, ref_params))}
        for n in scenes:  # warm-up: trace and compile
            time_render(scenes[n], args.spp, 0)
        times = {n: [] for n in scenes}
        for run in range(args.runs):
            for n in (scenes if run % 2 == 0 else list(scenes)[::-1]):
                times[n].append(time_render(scenes[n], args.spp, run + 1))
        a, b = statistics.median(times[name]), statistics.median(times[ref_name])
        print(f"render  {name:>12}: {a * 1e3:8.1f} ms   {ref_name:>14}: {b * 1e3:8.1f} ms   "
              f"ratio {a / b:.3f} (target <= 1.02)")

    n = 1 << args.log2_pairs
    wi, wo = bc.upper_hemisphere_pairs(n, seed=0)
    si = bc.local_interaction(wi)
    wo_v = bc.to_vector3f(wo)
    dr.eval(si, wo_v)
    ctx = mi.BSDFContext()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    print(f"eval throughput over 2^{args.log2_pairs} = {n} random direction pairs (upper hemisphere)")
    for name, params, ref_name, ref_params in PAIRS:
        bsdfs = {name: mi.load_dict(params), ref_name: mi.load_dict(ref_params)}
        for b in bsdfs.values():
            time_eval(b, si, wo_v, ctx)
        walls = {k: [] for k in bsdfs}
        kernels = {k: [] for k in bsdfs}
        # one eval is ~1-20 ms: many more runs than renders, or timer noise dominates
        for run in range(max(25, args.runs)):
            for k in (bsdfs if run % 2 == 0 else list(bsdfs)[::-1]):
                wall, kernel = time_eval(bsdfs[k], si, wo_v, ctx)
                walls[k].append(wall)
                kernels[k].append(kernel)
        for label, times in (("wall  ", walls), ("kernel", kernels)):
            rate = {k: n / statistics.median(v) for k, v in times.items()}
            print(f"eval {label} {name:>12}: {rate[name] / 1e6:8.1f} M/s    {ref_name:>14}: "
                  f"{rate[ref_name] / 1e6:8.1f} M/s    ratio {rate[name] / rate[ref_name]:.3f} (target >= 0.95)")


if __name__ == "__main__":
    main()
