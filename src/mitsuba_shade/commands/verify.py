"""``mitsuba-shade verify``: the plugins' self-check against Mitsuba's built-ins.

The battery itself (checks, limits, table) is :mod:`mitsuba_shade.compare.verify`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from mitsuba_shade.commands._common import add_force_argument, add_variant_argument, use_variant

HELP = "check every plugin against Mitsuba's built-ins and print the report"
DESCRIPTION = ("Run the verification battery (reference match, chi-square, weight = eval/pdf, furnace) "
               "for every plugin and print one table. Exit status 1 if any row fails.")


def add_arguments(parser) -> None:
    add_variant_argument(parser, default=None,
                         help_text="Mitsuba JIT variant (default: cuda_ad_rgb where a GPU exists, else llvm_ad_rgb)")
    parser.add_argument("--plugin", action="append", choices=("phong", "cooktorrance", "toon", "merl"),
                        help="only this plugin's rows (repeatable; default: all)")
    parser.add_argument("--json", metavar="OUT", help="also write the rows to OUT (.json)")
    add_force_argument(parser, "an existing --json file")


def run(args) -> int:
    from dataclasses import asdict

    from mitsuba_shade import io
    from mitsuba_shade.compare import verify  # looked up at run time: tests replace verify.all_checks

    out = io.check_output(args.json, args.force, extensions=(".json",)) if args.json else None
    variant = args.variant or verify.default_variant()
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
        text = io.json_text({"variant": variant, "seconds": elapsed, "rows": [asdict(r) for r in rows]}, indent=2)
        with io.atomic_output(out, args.force) as tmp:
            Path(tmp).write_text(text)
        print(f"wrote {out}")
    return 1 if failed else 0
