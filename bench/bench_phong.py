"""Render time of the Python `phong` plugin against Mitsuba's native `roughplastic`.

Same Cornell box, same resolution and spp, the plugin at exponent n and the
reference at the equivalent Beckmann roughness alpha = sqrt(2 / (n + 2)).
Runs alternate (A B A B ...) after a warm-up render of each (which also pays
the kernel compilation), and the medians are compared. Prints the ratio
phong / roughplastic: 1.00 means the Python plugin costs what the native one does.

    python bench/bench_phong.py                 # llvm_ad_rgb, 256x256, 64 spp
    python bench/bench_phong.py --variant scalar_rgb --resolution 64 --spp 4
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import mitsuba_shade  # noqa: F401  (before mitsuba: chooses the LLVM library)
import drjit as dr
import mitsuba as mi


def cornell_box(material: dict, resolution: int, max_depth: int) -> dict:
    """Mitsuba's Cornell box with every wall and box made of ``material`` (colour kept)."""
    scene = mi.cornell_box()
    scene["integrator"]["max_depth"] = max_depth
    scene["sensor"]["film"]["width"] = scene["sensor"]["film"]["height"] = resolution
    for name in ("white", "red", "green"):
        colour = scene[name]["reflectance"]
        scene[name] = {**material, "diffuse_reflectance": colour}
    return scene


def time_render(scene, spp: int, seed: int) -> float:
    start = time.perf_counter()
    image = mi.render(scene, spp=spp, seed=seed)
    dr.eval(image)
    dr.sync_thread()
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variant", default="llvm_ad_rgb")
    parser.add_argument("--resolution", type=int, default=256)
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--max-depth", type=int, default=6)
    parser.add_argument("--exponent", type=float, default=30.0)
    parser.add_argument("--lobe", default="blinn", choices=["blinn", "mirror"])
    parser.add_argument("--runs", type=int, default=7, help="timed runs of each side (default 7)")
    args = parser.parse_args(argv)

    mitsuba_shade.set_variant(args.variant)
    alpha = (2.0 / (args.exponent + 2.0)) ** 0.5
    # specular_reflectance 0.1 keeps rho_d + rho_s <= 1 for the box's colours (up to 0.886).
    ours = mi.load_dict(cornell_box({"type": "phong", "exponent": args.exponent, "lobe": args.lobe,
                                     "specular_reflectance": 0.1}, args.resolution, args.max_depth))
    peer = mi.load_dict(cornell_box({"type": "roughplastic", "alpha": alpha}, args.resolution, args.max_depth))

    for scene in (ours, peer):  # warm-up: kernel compilation and caches
        time_render(scene, args.spp, seed=0)
    times = {"phong": [], "roughplastic": []}
    for run in range(args.runs):
        times["phong"].append(time_render(ours, args.spp, seed=run + 1))
        times["roughplastic"].append(time_render(peer, args.spp, seed=run + 1))
        print(f"run {run + 1}/{args.runs}: phong {times['phong'][-1]:.3f} s, "
              f"roughplastic {times['roughplastic'][-1]:.3f} s", file=sys.stderr)

    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"variant {args.variant}, Cornell box {args.resolution}x{args.resolution}, {args.spp} spp, "
          f"max_depth {args.max_depth}, phong n={args.exponent:g} ({args.lobe}) vs roughplastic alpha={alpha:.3f}")
    print(f"median phong        {med['phong']:.3f} s")
    print(f"median roughplastic {med['roughplastic']:.3f} s")
    print(f"ratio phong / roughplastic = {med['phong'] / med['roughplastic']:.3f}  (target <= 1.05 on JIT variants)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
