"""Start-up cost of the command line: ``mitsuba-shade raster`` against a bare scene load.

Times, each in a fresh subprocess and alternating so that machine noise hits
both alike,

* (a) ``mitsuba-shade raster SCENE -o TMP.exr --resolution 256x256``, and
* (b) ``python -c "import mitsuba_shade, mitsuba as mi; mi.set_variant('llvm_ad_rgb'); mi.load_file(SCENE)"``,

the unavoidable part: importing Mitsuba, setting the variant (which loads
its AD integrators) and loading the same scene. It prints the median and the
range of each and the ratio of the medians a/b against the target <= 1.3.
Kernel compilation is cached by Dr.Jit on disk and Python's byte code in
``__pycache__``, so one untimed warm-up run of each comes first. The children
run with ``PYTHONDONTWRITEBYTECODE`` removed from their environment (some
sandboxes set it): with it every module is compiled from source at every
start, which no installed package pays and which would time Python's
compiler rather than the command.

With ``--all`` it loops over every scene under ``scenes/`` and
``bench/scenes/startup_sphere.xml`` (an analytic ``<shape type="sphere">``,
which the rasterizer tessellates) and prints one row per scene.

Usage: ``.venv/bin/python bench/bench_startup.py [--runs N] [--scene XML ... | --all] [--raster-args ARGS]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1.3


#: The children's environment: this one, with byte-code caching allowed.
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _timed(cmd, cwd) -> float:
    start = time.perf_counter()
    result = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=CHILD_ENV)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        sys.exit(f"bench_startup: {' '.join(map(str, cmd))} failed ({result.returncode}):\n{result.stderr}")
    return elapsed


#: The scene with an analytic sphere that ``--all`` adds to those under scenes/.
SPHERE_SCENE = ROOT / "bench" / "scenes" / "startup_sphere.xml"


def measure(exe, scene: Path, runs: int, raster_args: str) -> dict:
    """Median and range of (a) and (b) for one scene: ``{name: [seconds, ...]}``, alternating."""
    scene = str(scene.resolve())
    with tempfile.TemporaryDirectory() as tmp:
        output = Path(tmp) / "startup.exr"
        cli = [exe, "raster", scene, "-o", str(output), "--resolution", "256x256", "--force"] + raster_args.split()
        bare = [sys.executable, "-c",
                "import mitsuba_shade, mitsuba as mi; mi.set_variant('llvm_ad_rgb'); "
                f"mi.load_file({scene!r})"]
        commands = {f"cli raster 256x256 {raster_args}".rstrip(): cli, "bare import+set_variant+load_file": bare}
        times = {name: [] for name in commands}
        for cmd in commands.values():  # warm-up: fills Dr.Jit's kernel cache
            _timed(cmd, tmp)
        for _ in range(runs):
            for name, cmd in commands.items():
                times[name].append(_timed(cmd, tmp))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7, help="timed runs of each command (default: 7)")
    parser.add_argument("--scene", nargs="+", default=[str(ROOT / "scenes" / "phong_vs_roughplastic.xml")],
                        help="one or more scenes (default: scenes/phong_vs_roughplastic.xml)")
    parser.add_argument("--all", action="store_true",
                        help="every scene under scenes/ and bench/scenes/startup_sphere.xml, one row each")
    parser.add_argument("--raster-args", default="",
                        help="extra arguments of the raster command, e.g. '--model classic' (no albedo table)")
    args = parser.parse_args()

    exe = shutil.which("mitsuba-shade", path=str(Path(sys.executable).parent)) or shutil.which("mitsuba-shade")
    if exe is None:
        sys.exit("bench_startup: the mitsuba-shade console script is not installed next to this python")
    scenes = (sorted((ROOT / "scenes").glob("*.xml")) + [SPHERE_SCENE]) if args.all else [Path(s) for s in args.scene]
    print(f"start-up, {args.runs} runs each, alternating, fresh processes ({os.cpu_count()} CPUs)"
          + (f", raster args '{args.raster_args}'" if args.raster_args else ""))
    if len(scenes) > 1:
        print(f"  {'scene':44s} {'cli s':>6s} {'bare s':>6s} {'ratio':>6s}")
    worst = 0.0
    for scene in scenes:
        times = measure(exe, scene, args.runs, args.raster_args)
        a, b = (statistics.median(v) for v in times.values())
        worst = max(worst, a / b)
        if len(scenes) > 1:
            print(f"  {scene.name:44s} {a:6.3f} {b:6.3f} {a / b:6.2f}  {'ok' if a / b <= TARGET else 'ABOVE'}",
                  flush=True)
            continue
        for name, values in times.items():
            print(f"  {name:36s} median {statistics.median(values):.3f} s  range {min(values):.3f}-{max(values):.3f} s")
        print(f"ratio cli / bare = {a / b:.2f}  (target <= {TARGET})  {'ok' if a / b <= TARGET else 'ABOVE TARGET'}")
    if len(scenes) > 1:
        print(f"worst ratio cli / bare = {worst:.2f}  (target <= {TARGET})  {'ok' if worst <= TARGET else 'ABOVE TARGET'}")


if __name__ == "__main__":
    main()
