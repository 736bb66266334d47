"""``mitsuba-shade verify``: the checks of any BSDF, or the plugins' self-check.

With BSDF arguments (``SPEC``: ours, a built-in, ``TYPE:name=value,...``, an
XML or JSON snippet, or one that a ``--load`` file registers) it runs
:func:`mitsuba_shade.compare.verify.verify_sources`; without, the battery of
our plugins against Mitsuba's built-ins (:mod:`mitsuba_shade.compare.verify`).
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict
from pathlib import Path

from mitsuba_shade import _registry  # loaded with the package anyway: the plugins it found
from mitsuba_shade import io
from mitsuba_shade.commands._common import add_force_argument, check_variant, finite_float, use_variant

#: What a BSDF may claim (``compare.verify.CLAIMS``; written here so --help needs no Mitsuba variant).
CLAIMS = ("reciprocal", "energy_conserving")
HELP = "check any BSDF (chi-square, weight, eval_pdf, energy, reciprocity, sweep), or every plugin of ours"
DESCRIPTION = ("With SPEC: run the checks on each BSDF in each variant and print one table (check, figure, result). "
               "Without SPEC: the verification battery of our plugins against Mitsuba's built-ins. "
               "Exit status 1 if any check fails, 2 for a usage error.")


def add_arguments(parser) -> None:
    parser.add_argument("spec", nargs="*", metavar="SPEC",
                        help="a BSDF: TYPE (e.g. roughplastic), TYPE:name=value,... (e.g. roughplastic:alpha=0.3), "
                             "an XML or JSON file or inline snippet, or a type a --load file registers")
    parser.add_argument("--load", action="append", default=[], metavar="FILE.py",
                        help="run FILE.py (which calls mi.register_bsdf) in every variant checked, before the "
                             "SPECs are read (repeatable)")
    parser.add_argument("--reference", metavar="SPEC",
                        help="also check that eval, pdf and sample equal those of this BSDF within --rtol")
    parser.add_argument("--rtol", type=finite_float, default=None, metavar="R",
                        help="relative tolerance of --reference (default 1e-4)")
    parser.add_argument("--claims", action="append", choices=CLAIMS,
                        help="what the BSDFs claim, exactly (judged; default: the plugin's declared capabilities, "
                             "else class attributes reciprocal = True / energy_conserving = False)")
    parser.add_argument("--variant", action="append", metavar="V",
                        help="Mitsuba variant (repeatable). With SPEC: all checks in the first, the robustness "
                             "checks in the others (default: llvm_ad_rgb, or cuda_ad_rgb with a GPU, then "
                             "llvm_ad_mono, llvm_ad_spectral, scalar_rgb). Without SPEC: one JIT variant")
    parser.add_argument("--out", metavar="DIR",
                        help="keep the chi-square harness's chi2_data.py of each rejected angle here "
                             "(without --out none is kept; none is ever written into the working folder)")
    parser.add_argument("--plugin", action="append", choices=tuple(_registry.PLUGINS),
                        help="without SPEC: only this plugin's rows (repeatable; default: every BSDF plugin "
                             "found, each in the configurations its declaration pairs with a reference)")
    parser.add_argument("--json", metavar="OUT", help="also write the rows to OUT (.json)")
    add_force_argument(parser, "an existing --json file")


def run(args) -> int:
    out = io.check_output(args.json, args.force, extensions=(".json",)) if args.json else None
    if args.spec or args.load or args.reference is not None:  # --reference '' is a SPEC to refuse, not none
        return _run_specs(args, out)
    for name in ("claims", "rtol", "out"):
        if getattr(args, name) is not None:
            raise io.InputError(f"--{name} applies to SPEC arguments; give a BSDF to check")
    return _run_battery(args, out)


def _write_json(out, force, payload) -> None:
    with io.atomic_output(out, force) as tmp:
        Path(tmp).write_text(io.json_text(payload, indent=2))
    print(f"wrote {out}")


def _run_specs(args, out) -> int:
    # start-up: 2-3.5 s here (trimesh, scipy): every command would pay it at the top
    from mitsuba_shade.compare import verify

    if args.plugin:
        raise io.InputError("--plugin selects rows of the battery of our plugins; with SPEC, name the BSDFs instead")
    if not args.spec:
        raise io.InputError("--load and --reference need a SPEC to check (e.g. the type the file registers)")
    files = verify.check_load_files(args.load)
    sources = [verify.read_bsdf_text(text) for text in args.spec]
    if args.rtol is not None and args.reference is None:
        raise io.InputError("--rtol is the tolerance of --reference; give --reference SPEC too")
    reference = verify.read_bsdf_text(args.reference) if args.reference is not None else None
    variants = list(dict.fromkeys(args.variant)) if args.variant else verify.default_variants()
    for variant in variants:
        check_variant(variant)
        if "polarized" in variant:
            raise io.InputError(f"--variant {variant}: polarized variants are not checked (their spectra are "
                                "Mueller matrices)")
    keep = None
    if args.out:
        keep = io.check_output_folder(args.out, f"--out '{args.out}'")
    start = time.perf_counter()

    def progress(report, part):
        for r in part.results:
            print(f"  {r.status:4}  {report.label} [{r.variant}] {r.check}: {r.figure}", file=sys.stderr, flush=True)

    reports = verify.verify_sources(sources, variants, files, reference, claims=args.claims,
                                    rtol=args.rtol if args.rtol is not None else verify.MATCH_TOL,
                                    keep_dir=keep, progress=progress)
    elapsed = time.perf_counter() - start
    print(f"mitsuba-shade verify: {len(reports)} BSDF(s), variants {', '.join(variants)}, {elapsed:.1f} s")
    print(verify.format_bsdf_table(reports))
    failed = [(rep.label, r.variant, r.check) for rep in reports for r in rep.failures()]
    print("\nchecks: " + "; ".join(f"{k}: {v}" for k, v in verify.CHECK_DESCRIPTIONS.items()))
    if failed:
        print(f"\nFAILED: " + ", ".join(f"{label} {check} [{variant}]" for label, variant, check in failed))
    else:
        print("\nall checks passed")
    if out is not None:
        _write_json(out, args.force, {"variants": variants, "seconds": elapsed,
                                      "bsdfs": [rep.to_dict() for rep in reports]})
    return 1 if failed else 0


def _run_battery(args, out) -> int:
    from mitsuba_shade.compare import verify  # looked up at run time: tests replace verify.all_checks

    if args.variant and len(args.variant) > 1:
        raise io.InputError("the battery of our plugins runs in one --variant; give SPEC arguments "
                            "(e.g. phong cooktorrance) to check several variants")
    variant = args.variant[0] if args.variant else verify.default_variant()
    use_variant(variant, jit_only=True)

    checks = [c for c in verify.all_checks() if not args.plugin or c.plugin in args.plugin]
    start = time.perf_counter()

    def progress(row):
        print(f"  {'pass' if row.passed else 'FAIL'}  {row.plugin}: {row.configuration} ({row.seconds:.1f} s)",
              file=sys.stderr, flush=True)

    rows = verify.run_checks(checks, progress)
    elapsed = time.perf_counter() - start
    print(f"mitsuba-shade verify: variant {variant}, {len(rows)} rows, {elapsed:.1f} s")
    print(verify.format_table(rows))
    failed = [r for r in rows if not r.passed]
    print(f"\n{len(rows) - len(failed)} passed, {len(failed)} failed")
    if out is not None:
        _write_json(out, args.force, {"variant": variant, "seconds": elapsed, "rows": [asdict(r) for r in rows]})
    return 1 if failed else 0
