"""``mitsuba-shade merl``: write any BSDF into a MERL ``.binary`` table, or check and summarise one."""

from __future__ import annotations

import argparse
import time

from mitsuba_shade import io
from mitsuba_shade.commands._common import add_force_argument, add_variant_argument, use_variant

HELP = "MERL measured-BRDF files: tabulate any BSDF into one, or check and summarise one"
DESCRIPTION = (
    "MERL .binary files (90 x 90 x 180 samples of f per RGB channel over the Rusinkiewicz\n"
    "angles theta_h, theta_d, phi_d), rendered by the 'merl' BSDF plugin.\n"
    "  mitsuba-shade merl tabulate roughconductor:alpha=0.2,material=Au -o gold.binary\n"
    "      evaluates the BSDF (TYPE:name=value,..., or an XML or JSON spec file, plugin or\n"
    "      built-in) at every sample and writes the table (35 MB; RGB JIT variant)\n"
    "  mitsuba-shade merl info gold.binary\n"
    "      checks the file (size, dimensions, truncation, NaN/Inf, data present) and prints\n"
    "      its data fraction, value ranges and normal-incidence albedo (a quick quadrature:\n"
    "      ~1-2% for broad lobes, up to ~10% for a sharp peak)")
FORMATTER = argparse.RawDescriptionHelpFormatter


def add_arguments(parser) -> None:
    actions = parser.add_subparsers(dest="merl_action", metavar="ACTION", required=True)
    tabulate = actions.add_parser("tabulate", help="write a BSDF into a MERL .binary table",
                                  description="Evaluate a BSDF at every sample of a MERL table and write it.")
    tabulate.add_argument("bsdf", metavar="BSDF", help="TYPE:name=value,... or FILE.xml or FILE.json")
    tabulate.add_argument("-o", "--output", required=True, metavar="FILE.binary", help="the table to write")
    add_variant_argument(tabulate, help_text="Mitsuba variant, an RGB JIT one (default: llvm_ad_rgb)")
    add_force_argument(tabulate)
    info = actions.add_parser("info", help="check a MERL file and print a summary",
                              description="Check a MERL .binary file and print a summary.")
    info.add_argument("file", metavar="FILE.binary", help="a MERL .binary file")


def run(args) -> int:
    if args.merl_action == "tabulate":
        return _tabulate(args)
    return _info(args)


def _tabulate(args) -> int:
    # start-up: merl 12-33 ms, compare.lobes 2-3.5 s here: every command would pay it at the top
    from mitsuba_shade import merl
    from mitsuba_shade.compare import lobes

    source = lobes.read_bsdf_argument(args.bsdf)
    output = io.check_output(args.output, args.force, extensions=(merl.SUFFIX,))
    use_variant(args.variant, jit_only="rgb")
    bsdf = source.load()
    start = time.perf_counter()
    merl.tabulate(bsdf, output, force=args.force)
    print(f"wrote {output} ({source.label}, {merl.FILE_BYTES / 1e6:.0f} MB) in {time.perf_counter() - start:.2f} s")
    return 0


def _info(args) -> int:
    from mitsuba_shade import merl  # start-up: 12-33 ms here: every command would pay it at the top

    table = merl.read(args.file)
    summary = merl.info(table)
    print(f"{args.file}: MERL table {' x '.join(map(str, summary['dimensions']))}, "
          f"{100 * summary['data_fraction']:.1f}% of the samples with data")
    for name, c in summary["channels"].items():
        print(f"  {name}: f from {c['min']:.4g} to {c['max']:.4g}, mean {c['mean']:.4g} (1/sr)")
    albedo = ", ".join(f"{a:.3f}" for a in summary["albedo_normal_incidence"])
    print(f"  albedo at normal incidence: ({albedo})")
    return 0
