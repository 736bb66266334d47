"""``mitsuba-shade rgl``: write any BSDF (or a MERL table) into an RGL ``.bsdf`` file, or check and summarise one."""

from __future__ import annotations

import argparse
import time

import mitsuba as mi

# rgl is loaded with io (io -> meshcheck -> rgl); userplugins takes ~2 ms
from mitsuba_shade import io, rgl, userplugins
from mitsuba_shade.commands._common import add_force_argument, add_variant_argument, bounded_int, use_variant

HELP = "RGL measured-BRDF files (.bsdf, Mitsuba's 'measured'): tabulate any BSDF, convert MERL, check one"
DESCRIPTION = (
    "RGL .bsdf files (Dupuy & Jakob 2018: NDF, sigma, VNDF and luminance warps, RGB or spectral\n"
    "data in Mitsuba's tensor_file), rendered by Mitsuba's own 'measured' plugin and by pbrt-v4.\n"
    "  mitsuba-shade rgl tabulate roughconductor:alpha=0.2,material=Au -o gold.bsdf\n"
    "      any BSDF (TYPE:name=value,..., an XML or JSON spec file, a plugin of --load FILE.py,\n"
    "      merl:filename=T.binary); llvm_ad_rgb writes RGB data, --variant llvm_ad_spectral spectra\n"
    "  mitsuba-shade rgl convert gold-metallic-paint.binary -o gold-paint.bsdf\n"
    "      a MERL table resampled into RGL's parameterisation, with its round-trip error\n"
    "  mitsuba-shade rgl info gold.bsdf [--json]\n"
    "      checks the file (magic, truncation, fields, dimensions, NaN) and prints its fields,\n"
    "      description and albedo against theta_i\n"
    "Then: measured:filename=gold.bsdf in lobes, fit, view --data, merl tabulate, raster.")
FORMATTER = argparse.RawDescriptionHelpFormatter


def _resolution_arguments(parser) -> None:
    parser.add_argument("--theta-i", type=bounded_int(2, 90), default=rgl.THETA_I_NODES, metavar="N",
                        help=f"incident-elevation slices (default {rgl.THETA_I_NODES})")
    parser.add_argument("--sample-res", type=bounded_int(4, 256), default=rgl.SAMPLE_RES, metavar="N",
                        help=f"nodes per side of the data's sample square (default {rgl.SAMPLE_RES})")
    parser.add_argument("--description", default="", help="the material's description stored in the file")
    add_force_argument(parser)


def add_arguments(parser) -> None:
    actions = parser.add_subparsers(dest="rgl_action", metavar="ACTION", required=True)
    tabulate = actions.add_parser("tabulate", help="write a BSDF into an RGL .bsdf file",
                                  description="Tabulate a BSDF in RGL's parameterisation and write the file.")
    tabulate.add_argument("bsdf", metavar="BSDF", help="TYPE:name=value,... or FILE.xml or FILE.json")
    tabulate.add_argument("-o", "--output", required=True, metavar="FILE.bsdf", help="the file to write")
    tabulate.add_argument("--load", action="append", default=[], metavar="FILE.py",
                          help="a plugin file to run first, which registers a user's BSDF (repeatable)")
    symmetry = tabulate.add_mutually_exclusive_group()
    symmetry.add_argument("--isotropic", dest="isotropic", action="store_const", const=True, default=None,
                          help="tabulate as isotropic (default: decided by evaluating the BSDF)")
    symmetry.add_argument("--anisotropic", dest="isotropic", action="store_const", const=False,
                          help="tabulate over incident azimuths too")
    add_variant_argument(tabulate, help_text="Mitsuba variant: llvm_ad_rgb (RGB data, the default) or "
                                             "llvm_ad_spectral (spectra)")
    _resolution_arguments(tabulate)
    convert = actions.add_parser("convert", help="resample a MERL .binary table into an RGL .bsdf file",
                                 description="Convert a MERL table to RGL's format and report the round-trip error.")
    convert.add_argument("input", metavar="IN.binary", help="a MERL .binary file")
    convert.add_argument("-o", "--output", required=True, metavar="OUT.bsdf", help="the file to write")
    convert.add_argument("--pairs", type=bounded_int(1000, 10_000_000), default=100_000, metavar="N",
                         help="random direction pairs of the round-trip error (default 100000)")
    _resolution_arguments(convert)
    info = actions.add_parser("info", help="check an RGL file and print a summary",
                              description="Check an RGL .bsdf file and print its fields and albedo.")
    info.add_argument("file", metavar="FILE.bsdf", help="an RGL .bsdf file")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.add_argument("--no-albedo", action="store_true", help="skip the albedo (no Mitsuba)")


def run(args) -> int:
    return {"tabulate": _tabulate, "convert": _convert, "info": _info}[args.rgl_action](args)


def _resolution(args):
    return rgl.Resolution(theta_i=args.theta_i, sample=args.sample_res)


def _tabulate(args) -> int:
    from mitsuba_shade import spec  # start-up: ~9 ms here: every command would pay it at the top

    source = spec.read_bsdf_argument(args.bsdf)
    output = io.check_output(args.output, args.force, extensions=(rgl.SUFFIX,))
    plugins = userplugins.check_files(args.load)
    use_variant(args.variant, jit_only=True)
    userplugins.run_files(plugins)
    bsdf = source.load()
    start = time.perf_counter()
    rgl.tabulate(bsdf, output, force=args.force, isotropic=args.isotropic, resolution=_resolution(args),
                 description=args.description or f"{source.label}, tabulated by mitsuba-shade")
    print(f"wrote {output} ({source.label}, {output.stat().st_size / 1e6:.1f} MB) in "
          f"{time.perf_counter() - start:.2f} s")
    return 0


def _convert(args) -> int:
    from mitsuba_shade import merl  # start-up: 12-33 ms here: every command would pay it at the top

    merl.read(args.input)  # the whole check before any work
    output = io.check_output(args.output, args.force, extensions=(rgl.SUFFIX,))
    use_variant("llvm_ad_rgb", jit_only="rgb")
    source = mi.load_dict({"type": "merl", "filename": str(args.input)})
    start = time.perf_counter()
    rgl.tabulate(source, output, force=args.force, isotropic=True, resolution=_resolution(args),
                 description=args.description or f"MERL {args.input}, converted by mitsuba-shade")
    took = time.perf_counter() - start
    error = rgl.tabulation_error(source, mi.load_dict({"type": "measured", "filename": str(output)}), n=args.pairs)
    print(f"wrote {output} ({output.stat().st_size / 1e6:.1f} MB) in {took:.2f} s")
    print(f"  round trip against the merl plugin on {error['pairs']:,} random pairs: L1 error "
          f"{100 * error['l1']:.2f}%, albedo ratio {error['albedo_ratio']:.4f}, per-pair relative error median "
          f"{100 * error['median']:.2f}%, 90th percentile {100 * error['p90']:.2f}%")
    return 0


def _info(args) -> int:
    table = rgl.read(args.file)
    summary = rgl.info(table, albedo=not args.no_albedo)
    if args.json:
        print(io.json_text(summary), end="")
        return 0
    kind = "spectral" if table.spectral else "RGB"
    print(f"{args.file}: RGL {kind} BSDF, {'isotropic' if table.isotropic else 'anisotropic'}, "
          f"jacobian {int(table.jacobian)}: \"{summary['description']}\"")
    for name, f in summary["fields"].items():
        print(f"  {name:12s} {f['dtype']:8s} {' x '.join(map(str, f['shape']))}")
    if "albedo" in summary:
        label = "mean over wavelengths" if table.spectral else "R, G, B"
        print(f"  albedo against theta_i ({label}):")
        for theta, values in summary["albedo"].items():
            print(f"    {theta:>3s} deg: " + ", ".join(f"{v:.3f}" for v in values))
    return 0
