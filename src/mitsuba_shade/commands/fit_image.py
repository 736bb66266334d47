"""``mitsuba-shade fit-image``: fit scene parameters to a target image with the rasterizer, confirm with the path tracer."""

from __future__ import annotations

import sys
from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.commands._common import (MAX_UINT32, PROG, ProgressBar, add_force_argument, add_variant_argument,
                                            bounded_int, check_variant, default_output_path, finite_float)

HELP = "fit material and light parameters to a target image (differentiable rasterizer), confirm by path tracing"
DESCRIPTION = ("Optimise the named mi.traverse parameters of SCENE.xml (e.g. sphere.bsdf.alpha.value, "
               "light.intensity.value) so that the differentiable rasterizer's image matches TARGET, with Adam; "
               "then path-trace the fitted scene and report its agreement with the target. Writes into OUTDIR "
               "(default: out/SCENE.fit in the working folder): convergence.png (loss per iteration), "
               "fitted.xml (the values as XML), fitted.json (every fitted value, vertex data included, the "
               "losses and the confirmation), start.exr and fit.exr (the rasterizer's images before and after), "
               "confirm.exr (the path-traced fitted scene). The fit keeps the values of the lowest loss, not "
               "the last. A fit whose loss or parameters become NaN or Inf stops there, writes its outputs with "
               "the best finite values and exits with status 1. Ctrl-C during the fit or the confirmation "
               "writes the outputs of the best values so far (no confirm.exr if the confirmation did not "
               "finish) and exits with status 130.")

#: Names of the library's options (its OptionError messages) that are not an option's dest -> their flags.
FLAGS = {"keys": "--params", "out_dir": "--output"}
#: Bounded learning rate (mitsuba_shade.fit_image.MAX_LR; not imported: --help stays light).
MAX_LR = 10.0


def add_arguments(parser) -> None:
    # start-up: only the chosen command's options are built; fit_image is 1-3 s here
    from mitsuba_shade.fit_image import RENDERERS
    from mitsuba_shade.raster.api import FREQUENCIES

    parser.add_argument("scene", help="Mitsuba XML scene file (its values are the starting point)")
    parser.add_argument("target", help="target image (.exr linear, or .png sRGB) at the scene's film size")
    parser.add_argument("--params", required=True, metavar="KEY[,KEY...]",
                        help="mi.traverse names of the parameters to fit, comma-separated")
    parser.add_argument("--iterations", type=bounded_int(1, 1_000_000), default=100,
                        help="optimisation steps, 1 to 1000000 (default: 100)")
    parser.add_argument("--lr", type=finite_float, default=0.05,
                        help=f"Adam learning rate, in units of each parameter's scale, in (0, {MAX_LR:g}] "
                             "(default: 0.05)")
    parser.add_argument("--shading", choices=FREQUENCIES, default="phong", help="rasterizer frequency (default: phong)")
    parser.add_argument("--renderer", choices=RENDERERS, default="raster",
                        help="renderer of the fit: the rasterizer, or Mitsuba's prb for comparison (default: raster)")
    parser.add_argument("--spp", type=bounded_int(1, MAX_UINT32), default=4,
                        help="samples per pixel of each prb step (default: 4)")
    parser.add_argument("--confirm-spp", type=bounded_int(1, MAX_UINT32), default=64,
                        help="samples per pixel of the path-traced confirmation (default: 64)")
    parser.add_argument("-o", "--output", metavar="OUTDIR",
                        help="output folder (default: out/SCENE.fit in the working folder, SCENE the scene "
                             "file's name without .xml)")
    parser.add_argument("--json", metavar="OUT", help="also write the fitted values and figures as JSON")
    parser.add_argument("-D", dest="defines", action="append", default=[], metavar="name=value",
                        help="set the scene parameter $name (repeatable)")
    add_variant_argument(parser)
    add_force_argument(parser, "existing outputs")


def run(args) -> int:
    from mitsuba_shade import fit_image  # start-up: 1-3 s here (trimesh, scipy): every command would pay it at the top

    check_variant(args.variant, jit_only="rgb")
    out_dir = Path(args.output) if args.output else default_output_path(Path(args.scene).stem + ".fit")

    def on_iteration(done, total, loss):
        print(f"iteration {done}/{total}  loss {loss:.6g}", flush=True)

    run = fit_image.run_fit(args.scene, args.target, args.params, out_dir, variant=args.variant,
                            iterations=args.iterations, lr=args.lr, shading=args.shading, renderer=args.renderer,
                            spp=args.spp, confirm_spp=args.confirm_spp, defines=io.parse_defines(args.defines),
                            json_path=args.json, force=args.force, bar=ProgressBar, on_iteration=on_iteration)
    result = run.result
    if result.diverged_at is not None:
        print(f"{PROG}: the optimisation diverged: the loss or the parameters of "
              f"iteration {result.diverged_at + 1} are NaN or Inf; stopped and kept the parameters of iteration "
              f"{result.best_iteration}, the lowest loss (try a smaller --lr)", file=sys.stderr)
    for key, value in result.values.items():
        print(f"{key} = {', '.join(f'{v:.6g}' for v in value[:8])}{' ...' if len(value) > 8 else ''}"
              f"  (start {', '.join(f'{v:.6g}' for v in result.start[key][:8])})")
    print(f"fit: {len(result.losses)} iterations in {result.seconds:.2f} s ({result.step_seconds * 1000:.1f} ms "
          f"per step), loss {result.losses[0] if result.losses else float('nan'):.4g} -> "
          f"{result.losses[-1] if result.losses else float('nan'):.4g}; kept {run.kept} (loss {result.best_loss:.4g})")
    if run.confirm_error is not None:
        print(f"confirmation: path-traced fitted scene vs target, relative RMSE {run.confirm_error:.4f} "
              f"(start: {run.start_error:.4f}; {args.confirm_spp} spp); rasterizer's fit vs target "
              f"{run.raster_error:.4f}")
    outputs = run.written[:-1] if args.json else run.written
    print(f"wrote {', '.join(str(p) for p in outputs)}")
    if args.json:
        print(f"wrote {run.written[-1]}")
    if run.interrupted is not None:
        print(f"{PROG}: interrupted during {run.interrupted}; wrote the best values so far ({run.kept})",
              file=sys.stderr)
        raise KeyboardInterrupt
    return 1 if result.diverged_at is not None else 0
