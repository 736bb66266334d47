"""Render MERL-format materials: three BSDFs tabulated into MERL ``.binary`` tables, each rendered
by the ``merl`` plugin (bottom row) under the BSDF it was tabulated from (top row).

    .venv/bin/python examples/merl_spheres.py [-o docs/images/merl_spheres.png] [--spp 256]
                                              [--tables DIR] [--force]

The tables (35 MB each) go to a temporary folder unless ``--tables DIR`` keeps
them. With a file of the MERL database, the same is one line of scene XML:
``<bsdf type="merl"><string name="filename" value="gold-metallic-paint.binary"/></bsdf>``.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import mitsuba_shade  # noqa: F401  (must precede mitsuba/drjit)
import mitsuba as mi
import numpy as np

from mitsuba_shade.argtypes import bounded_int
from mitsuba_shade.errors import OptionError

ROOT = Path(__file__).resolve().parents[1]
MATERIALS = [
    ("gold", {"type": "roughconductor", "alpha": 0.15, "material": "Au"}),
    ("red_phong", {"type": "phong", "exponent": 80.0, "specular_reflectance": 0.25,
                   "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.08, 0.06]}}),
    ("copper_cooktorrance", {"type": "cooktorrance", "distribution": "ggx", "alpha": 0.3, "material": "Cu"}),
]


def scene(bsdfs_top, bsdfs_bottom, width=480, height=320, spp=256):
    """Two rows of three spheres on a grey floor, a point light and a dim sky."""
    spheres = {}
    for row, (y, bsdfs) in enumerate(((0.55, bsdfs_top), (-0.55, bsdfs_bottom))):
        for col, bsdf in enumerate(bsdfs):
            spheres[f"s{row}{col}"] = {"type": "sphere", "center": [(col - 1) * 1.1, y, 0.0], "radius": 0.5,
                                       "bsdf": bsdf}
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 6},
        "sensor": {"type": "perspective", "fov": 38,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0.4, 5.2], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": width, "height": height},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "back": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 0, -1.5]).scale(6),
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.35, 0.35, 0.38]}}},
        "light": {"type": "point", "position": [3.0, 4.0, 5.0], "intensity": {"type": "rgb", "value": [60, 60, 60]}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": [0.25, 0.27, 0.3]}},
        **spheres,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(ROOT / "docs" / "images" / "merl_spheres.png"))
    parser.add_argument("--spp", type=bounded_int(1, 65536), default=256, help="samples per pixel (default 256)")
    parser.add_argument("--tables", help="keep the .binary tables in this folder")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    args = parser.parse_args(argv)
    mi.set_variant("llvm_ad_rgb")
    from mitsuba_shade import io, merl

    try:  # every output checked before the first table is written
        io.check_output(args.output, args.force)
        if args.tables:
            for name, _ in MATERIALS:
                io.check_output(Path(args.tables) / f"{name}.binary", args.force, extensions=(merl.SUFFIX,))
    except OptionError as exc:  # the library names its parameter (force); this script's flag is --force
        parser.error(exc.text({"force": "--force"}))
    except io.InputError as exc:
        parser.error(str(exc))
    folder = Path(args.tables) if args.tables else Path(tempfile.mkdtemp(prefix="merl_spheres_"))
    tables = []
    for name, spec in MATERIALS:
        start = time.perf_counter()
        tables.append(merl.tabulate(mi.load_dict(spec), folder / f"{name}.binary", force=args.force))
        print(f"tabulated {name} into {tables[-1]} in {time.perf_counter() - start:.2f} s")
    top = [spec for _, spec in MATERIALS]
    bottom = [{"type": "merl", "filename": str(path)} for path in tables]
    start = time.perf_counter()
    image = mi.render(mi.load_dict(scene(top, bottom, spp=args.spp)), seed=0)
    print(f"rendered in {time.perf_counter() - start:.2f} s")
    io.write_image(args.output, np.array(image), force=args.force)
    print(f"wrote {args.output}")
    if not args.tables:
        for path in tables:
            path.unlink()
        folder.rmdir()
    return 0


if __name__ == "__main__":
    sys.exit(main())
