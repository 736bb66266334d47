"""``mitsuba-shade lobes``: compare BRDF lobes of BSDFs in several views."""

from __future__ import annotations

import argparse
import math
import sys

from mitsuba_shade import io
from mitsuba_shade.compare import plotting
from mitsuba_shade.errors import InputError
from mitsuba_shade.commands._common import (add_force_argument, add_variant_argument, check_variant,
                                            default_output_path, use_variant)

HELP = "compare BRDF lobes of BSDFs: polar, 3D, θh/θd slice, albedo, lit sphere"
VIEW_NAMES = ("polar", "3d", "slice", "albedo", "sphere")  # compare.lobes.VIEWS (not imported: --help stays light)
DESCRIPTION = (
    "Compare BSDFs in the chosen views; the first BSDF is the reference. Each BSDF is\n"
    "  TYPE:name=value,...   e.g. phong:exponent=30 or roughplastic:alpha=0.25\n"
    "  FILE.xml              a <bsdf type=\"...\">...</bsdf> snippet (mi.load_string)\n"
    "  FILE.json             a mi.load_dict dictionary, {\"type\": \"phong\", \"exponent\": 30}\n"
    "Views (--view, comma-separated or repeated): polar (f.cos in the plane of incidence,\n"
    "--log for a log radius), 3d (the lobe over the hemisphere), slice (f over theta_h x theta_d,\n"
    "Rusinkiewicz, phi_d = 90), albedo (directional albedo against theta_i), sphere (a sphere\n"
    "rasterized with the bsdf model under one directional light).\n"
    "With two or more BSDFs the figure adds their differences and the relative L2 metric\n"
    "sqrt(int (f - f_ref)^2 cos dw / int f_ref^2 cos dw) per theta_i, printed and written to\n"
    "OUTPUT.metrics.json (null, and exit status 1, where it is undefined: a reference that is 0 or\n"
    "not finite over the hemisphere). --csv writes the numbers behind every view.\n"
    "  mitsuba-shade lobes phong:exponent=30 roughplastic:alpha=0.25 --view polar,slice -o lobes.png")
FORMATTER = argparse.RawDescriptionHelpFormatter
FIGURE_EXTENSIONS = (".png", ".pdf", ".svg")
#: One panel per incident angle; more than this makes an unreadably wide figure.
MAX_ANGLES = 8
#: One panel (or curve) per BSDF.
MAX_BSDFS = 6


def add_arguments(parser) -> None:
    parser.add_argument("bsdfs", nargs="+", metavar="BSDF", help="TYPE:name=value,... or FILE.xml or FILE.json")
    parser.add_argument("-o", "--output", default=str(default_output_path("lobes.png")),
                        help=f"output figure (.png, .pdf, .svg; default {default_output_path('lobes.png')})")
    parser.add_argument("--view", action="append", metavar="VIEW[,VIEW...]",
                        help=f"views, any of {', '.join(VIEW_NAMES)} (default: all)")
    parser.add_argument("--theta", default="0,30,60,80",
                        help=f"incident angles in degrees, each in [0, 90), at most {MAX_ANGLES} (default 0,30,60,80)")
    parser.add_argument("--log", action="store_true", help="logarithmic radius in the polar view")
    parser.add_argument("--sphere-environment", choices=("studio", "sunsky", "none"), default="studio",
                        help="what the sphere view reflects besides its directional light (default: studio)")
    parser.add_argument("--csv", metavar="OUT.csv", help="also write the numbers behind every view")
    add_variant_argument(parser)
    add_force_argument(parser, "existing outputs")


def parse_angles(text: str) -> list[float]:
    """``"0,30,60"`` -> ``[0.0, 30.0, 60.0]``, each finite and in [0, 90), at most :data:`MAX_ANGLES`."""
    try:
        thetas = [float(t) for t in text.split(",")]
    except ValueError:
        raise InputError(f"--theta expects comma-separated degrees, got '{text}'") from None
    for theta in thetas:
        if not (math.isfinite(theta) and 0 <= theta < 90):
            raise InputError(f"--theta: incident angle {theta:g} must be in [0, 90) degrees")
    if len(thetas) > MAX_ANGLES:
        raise InputError(f"--theta: at most {MAX_ANGLES} angles (one panel each), got {len(thetas)}")
    return thetas


def parse_views(values) -> list[str]:
    """``["polar,slice", "3d"]`` -> ``["polar", "slice", "3d"]``; all views when none given."""
    if not values:
        return list(VIEW_NAMES)
    views = []
    for value in values:
        for view in value.split(","):
            view = view.strip().lower()
            if view not in VIEW_NAMES:
                raise InputError(f"--view: unknown view '{view}'; choose from {', '.join(VIEW_NAMES)}")
            if view not in views:
                views.append(view)
    return views


def run(args) -> int:
    # start-up: 2-3.5 s here (trimesh, scipy): every command would pay it at the top
    from mitsuba_shade.compare import lobes

    views = parse_views(args.view)
    thetas = parse_angles(args.theta)
    if len(args.bsdfs) > MAX_BSDFS:
        raise io.InputError(f"at most {MAX_BSDFS} BSDFs (one panel each), got {len(args.bsdfs)}")
    sources = [lobes.read_checked(text) for text in args.bsdfs]  # parsed and checked against its declaration
    lobes.check_outputs(args.output, args.csv, args.force, with_metrics=len(sources) >= 2)
    plotting.pyplot("lobe plots")  # a missing `plot` extra is refused before any work
    check_variant(args.variant)  # an unknown name first: the sphere's need below assumes a real variant
    if "sphere" in views and not (args.variant.startswith(("llvm_", "cuda_")) and args.variant.endswith("_rgb")):
        raise io.InputError(f"--view sphere rasterizes with Dr.Jit and needs an RGB JIT variant, not "
                            f"'{args.variant}': use --variant llvm_ad_rgb, or leave sphere out of --view")
    use_variant(args.variant, jit_only="rgb" if "sphere" in views else False)  # the rasterizer is Dr.Jit
    bsdfs = {}
    for source in sources:
        label = source.label
        while label in bsdfs:  # the same BSDF twice: keep both curves apart
            label += "'"
        bsdfs[label] = source.load()
    result = lobes.compare(bsdfs, args.output, views, thetas, log=args.log, csv=args.csv, force=args.force,
                           echo=print, sphere_environment=args.sphere_environment)
    written = [result.figure] + [p for p in (result.metrics_json, result.csv) if p is not None]
    print(f"wrote {', '.join(map(str, written))}")
    undefined = lobes.undefined_metrics(result.metrics)
    for pair, thetas in undefined.items():
        print(f"mitsuba-shade lobes: the relative L2 of {pair} is undefined at θi = "
              f"{', '.join(f'{t:g}°' for t in thetas)}: the reference is 0 at every quadrature node or not finite "
              "there (a lobe too sharp to integrate, e.g. alpha = 1e-4); written as null", file=sys.stderr)
    return 1 if undefined else 0
