"""``mitsuba-shade lobes``: plot BRDF lobes of BSDFs side by side."""

from __future__ import annotations

import argparse
import math

from mitsuba_shade.commands._common import add_force_argument, add_variant_argument, use_variant

HELP = "plot BRDF lobes of BSDFs side by side (plugin vs reference)"
DESCRIPTION = ("Plot f.cos(theta_o) in the plane of incidence for each BSDF spec, e.g.\n"
               "  mitsuba-shade lobes phong:exponent=30 roughplastic:alpha=0.25 -o lobes.png")
FORMATTER = argparse.RawDescriptionHelpFormatter
FIGURE_EXTENSIONS = (".png", ".pdf", ".svg")
#: One panel per incident angle; more than this makes an unreadably wide figure.
MAX_ANGLES = 8


def add_arguments(parser) -> None:
    parser.add_argument("bsdfs", nargs="+", metavar="TYPE:name=value,...", help="BSDFs to plot")
    parser.add_argument("-o", "--output", default="lobes.png",
                        help="output figure (.png, .pdf, .svg; default lobes.png)")
    parser.add_argument("--theta", default="0,30,60,80",
                        help=f"incident angles in degrees, each in [0, 90), at most {MAX_ANGLES} (default 0,30,60,80)")
    add_variant_argument(parser)
    add_force_argument(parser, "an existing figure")


def parse_angles(text: str) -> list[float]:
    """``"0,30,60"`` -> ``[0.0, 30.0, 60.0]``, each finite and in [0, 90), at most :data:`MAX_ANGLES`."""
    from mitsuba_shade.io import InputError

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


def run(args) -> int:
    import mitsuba as mi

    from mitsuba_shade import io
    from mitsuba_shade.compare import lobes

    output = io.check_output(args.output, args.force, extensions=FIGURE_EXTENSIONS)
    thetas = parse_angles(args.theta)
    specs = [lobes.parse_bsdf_spec(s) for s in args.bsdfs]
    try:
        import matplotlib  # noqa: F401  (optional: the `plot` extra)
    except ImportError:
        raise io.InputError("lobes needs matplotlib: pip install 'mitsuba-shade[plot]'") from None
    use_variant(args.variant)
    bsdfs = {}
    for text, spec in zip(args.bsdfs, specs):
        try:
            bsdfs[text] = mi.load_dict(spec)
        except Exception as exc:
            raise io.InputError(f"could not load BSDF '{text}': {io.mitsuba_error_message(exc)}") from exc
    theta_o, curves = lobes.lobe_curves(bsdfs, thetas)
    with io.atomic_output(output, args.force) as tmp:
        lobes.plot_lobes(theta_o, curves, thetas, tmp)
    print(f"wrote {output}")
    return 0
