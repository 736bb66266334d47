"""``mitsuba-shade report``: one static HTML page with every check's results.

The page builder and the gatherers are :mod:`mitsuba_shade.compare.report`.
"""

from __future__ import annotations

from pathlib import Path

from mitsuba_shade.commands._common import (ProgressBar, add_force_argument, add_variant_argument, default_output_path,
                                            use_variant)

HELP = "run verify, regress, the lobe comparisons and the figures; write one HTML page"
DESCRIPTION = ("Run the verification battery, the regression set at its default size, the demo's lobe "
               "comparisons and the teaching figures, and write one static HTML page (OUT/index.html) "
               "with their tables and images beside it. The page opens offline. Prints its path.")


def add_arguments(parser) -> None:
    default = default_output_path("report")
    parser.add_argument("-o", "--output", default=str(default), metavar="DIR", help=f"output folder (default: {default})")
    add_force_argument(parser, "an existing report in DIR")
    add_variant_argument(parser, default=None,
                         help_text="Mitsuba JIT variant (default: cuda_ad_rgb where a GPU exists, else llvm_ad_rgb)")


def run(args) -> int:
    from mitsuba_shade.compare import report  # start-up: 5 ms (html, platform), which every command paid
    from mitsuba_shade.compare import verify  # start-up: ~0.65 s (trimesh, SciPy) that `report --help` need not pay

    out_dir = Path(args.output)
    report.check_report_output(out_dir, args.force)  # before the variant switch and any work
    variant = args.variant or verify.default_variant()
    use_variant(variant, jit_only=True)
    with ProgressBar("report", unit="section") as bar:
        index = report.build_report(out_dir, force=args.force, progress=bar, variant=variant)
    print(index)
    return 0
