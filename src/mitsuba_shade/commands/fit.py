"""``mitsuba-shade fit``: fit an analytic model (a plugin with fittable parameters) to a BSDF or a MERL table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.compare import plotting
from mitsuba_shade.commands._common import (PROG, ProgressBar, add_force_argument, add_variant_argument, bounded_int,
                                            finite_float, use_variant)

HELP = "fit an analytic model (phong, cooktorrance, ...) to a BSDF or a MERL file (gradient-based, Dr.Jit autodiff)"
METRIC_NAMES = ("ngan", "l2", "log")  # fit.METRICS (not imported: --help stays light)
OPTIMIZER_NAMES = ("lm", "adam")  # fit.OPTIMIZERS
#: The library's option names (its OptionError messages) -> this command's flags.
FLAGS = {"model": "--model", "init": "--init", "fix": "--fix", "metric": "--metric", "iterations": "--iterations",
         "threshold": "--threshold", "optimizer": "--optimizer", "learning_rate": "--learning-rate",
         "out_dir": "-o", "force": "--force", "workers": "--workers", "scheduler": "--scheduler"}
DESCRIPTION = (
    "Fit an analytic model to each TARGET by Levenberg-Marquardt steps on Jacobians that Dr.Jit's\n"
    "forward-mode autodiff takes through the model plugin (--optimizer adam: plain gradient descent,\n"
    "dr.backward of the metric and mi.ad.Adam; slower to converge). A TARGET is\n"
    "  FILE.binary            a MERL measured BRDF (read by the merl plugin)\n"
    "  FOLDER                 every *.binary file in it\n"
    "  TYPE:name=value,...    any plugin or built-in, e.g. roughconductor:alpha=0.15,material=Cu\n"
    "  FILE.xml | FILE.json   a <bsdf> snippet or a mi.load_dict dictionary\n"
    "--model: any plugin whose declaration has fittable parameters, optionally with settings that\n"
    "choose its form: phong:lobe=mirror, cooktorrance:distribution=ggx,fresnel=schlick\n"
    "Fitted: what the model declares, e.g. phong exponent, diffuse_reflectance, specular_reflectance\n"
    "(their sum <= 1); cooktorrance alpha with eta, k (fresnel=conductor, the default), f0,\n"
    "diffuse_reflectance (schlick) or specular_reflectance, diffuse_reflectance (dielectric).\n"
    "--init name=value sets a start (R:G:B for a colour), --fix name holds it there.\n"
    "Metrics: ngan (default; Ngan, Durand, Matusik 2005): the solid-angle weighted L2 of f.cos, pairs\n"
    "beyond 80 degrees excluded; l2: of f itself; log: of log(1 + f.cos). A fit succeeds when its\n"
    "error relative to the target's own norm is at most --threshold; exit status 1 if one does not.\n"
    "Prints the parameters, the error and the time of each fit and one table; with -o writes per\n"
    "target NAME.lobes.png (the lobes views, fit against target), NAME.xml (a <bsdf> ready to paste)\n"
    "and NAME.json, each as soon as its fit finishes. Ctrl-C keeps the finished fits (their reports,\n"
    "and --json with them) and exits with status 130.\n"
    "  mitsuba-shade fit roughconductor:alpha=0.15,material=Cu --model cooktorrance -o fits/")
FORMATTER = argparse.RawDescriptionHelpFormatter


def add_arguments(parser) -> None:
    parser.add_argument("targets", nargs="+", metavar="TARGET",
                        help="FILE.binary, FOLDER of .binary files, TYPE:name=value,..., FILE.xml or FILE.json")
    parser.add_argument("--model", default="cooktorrance", metavar="MODEL[:setting=value,...]",
                        help="a plugin with fittable parameters (default cooktorrance), optionally with settings")
    parser.add_argument("--init", metavar="name=value,...", help="starting values (R:G:B for a colour)")
    parser.add_argument("--fix", metavar="name,...", help="parameters held at their starting values")
    parser.add_argument("--metric", default="ngan", choices=METRIC_NAMES, help="error metric (default ngan)")
    parser.add_argument("--optimizer", default="lm", choices=OPTIMIZER_NAMES,
                        help="lm: Levenberg-Marquardt on forward-mode Jacobians (default, ~20 iterations); "
                             "adam: reverse-mode gradient descent with mi.ad.Adam")
    parser.add_argument("--learning-rate", type=finite_float, default=0.1, metavar="X",
                        help="adam's step size in latent units (default 0.1)")
    parser.add_argument("--iterations", type=bounded_int(0, 100_000), default=None, metavar="N",
                        help="most optimiser iterations (default 100 for lm, 500 for adam)")
    parser.add_argument("--threshold", type=finite_float, default=0.05, metavar="T",
                        help="relative error at or below which a fit succeeds (default 0.05)")
    parser.add_argument("-o", "--output", metavar="REPORT_DIR",
                        help="write each target's lobe comparison, <bsdf> snippet and JSON here")
    parser.add_argument("--json", metavar="OUT", help="also write every result as JSON")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=bounded_int(1, 1024), metavar="N", help="fit targets in N local processes")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="fit targets on an existing Dask cluster, e.g. tcp://host:8786")
    add_variant_argument(parser)
    add_force_argument(parser, "existing report and --json files")


def _write_json(args, results) -> None:
    """--json: every result given (on Ctrl-C, the finished ones) as one JSON list."""
    if args.json:
        with io.atomic_output(args.json, args.force) as tmp:
            Path(tmp).write_text(io.json_text([r.to_json() for r in results]))
        print(f"wrote {args.json}")


def run(args) -> int:
    from mitsuba_shade import fit  # start-up: 1-5 s here (trimesh, scipy): every command would pay it at the top

    with fit.flag_names(FLAGS):
        return _run(args, fit)


def _run(args, fit) -> int:
    if not args.threshold > 0:
        raise io.InputError(f"--threshold must be positive, got {args.threshold:g}")
    fit.check_optimizer(args.optimizer, args.learning_rate)
    targets = fit.expand_targets(args.targets)
    model = fit.parse_model(args.model)
    fit.check_options(fit.model_parameters(model), fit.parse_assignments(args.init, "init"),
                      fit.parse_names(args.fix))
    if args.json:
        io.check_output(args.json, args.force, extensions=(".json",))
    if args.output:
        fit.check_report_outputs(args.output, [t.name for t in targets], args.force)
        if args.json:
            reports = {p.resolve() for t in targets for p in fit.report_paths(args.output, t.name).values()}
            if Path(args.json).resolve() in reports:
                raise io.InputError(f"--json '{args.json}' is one of the report files that -o writes; "
                                    "give it another name or folder")

        plotting.pyplot("the fit's lobe comparison")  # a missing `plot` extra is refused before any work
    use_variant(args.variant, jit_only="rgb")
    fit.check_variant()
    options = {"model": model, "init": args.init, "fix": args.fix, "metric": args.metric,
               "iterations": args.iterations, "threshold": args.threshold, "optimizer": args.optimizer,
               "learning_rate": args.learning_rate}
    finished = {}  # target index -> FitResult, each written (with -o) as soon as it is done

    def keep(i, result):
        finished[i] = result
        if args.output:
            paths = fit.write_report(result, targets[i].source(), args.output, targets[i].name, args.force)
            print(f"wrote {paths['lobes']}, {paths['xml']}, {paths['json']}", flush=True)

    try:
        with ProgressBar("fit", unit="target") as progress:
            fit.fit_many(targets, args.variant, args.workers, args.scheduler, progress, on_result=keep, **options)
    except BaseException as exc:  # Ctrl-C: the finished fits are kept (reports written above, --json below)
        if not fit.is_interrupt(exc):
            raise
        _write_json(args, [finished[i] for i in sorted(finished)])
        print(f"{PROG}: interrupted: {len(finished)} of {len(targets)} fits had finished and are kept"
              f"{' in ' + args.output if args.output and finished else ''}"
              f"{' and ' + args.json if args.json else ''}", file=sys.stderr)
        raise KeyboardInterrupt from exc
    results = [finished[i] for i in range(len(targets))]
    for result in results:
        print(result.summary())
    if len(results) > 1:
        print(fit.format_table(results))
    if args.output and len(results) == 1:
        print(results[0].xml)
    _write_json(args, results)
    failed = [r for r in results if not r.success]
    if failed:
        print(f"{len(failed)} of {len(results)} fits end above the relative error {args.threshold:g}: "
              + ", ".join(r.target for r in failed))
        return 1
    return 0
