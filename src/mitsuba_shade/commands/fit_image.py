"""``mitsuba-shade fit-image``: fit scene parameters to a target image with the rasterizer, confirm with the path tracer."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from mitsuba_shade.commands._common import (MAX_UINT32, PROG, ProgressBar, add_force_argument, add_variant_argument,
                                            bounded_int, finite_float)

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

#: Files written into OUTDIR (checked before any work).
OUTPUTS = ("convergence.png", "fitted.xml", "fitted.json", "start.exr", "fit.exr", "confirm.exr")
#: The default OUTDIR's parent, relative to the working folder (never the folder of an input).
DEFAULT_PARENT = Path("out")
#: Seed of the path-traced renders of the start and the fit. ``mitsuba-shade render`` defaults to seed 0 and
#: advances it by 7919 per pass (``io.render``); this value is neither 0 nor a multiple of 7919, so a target
#: rendered by that command does not share their noise, which would understate the error.
CONFIRM_SEED = 104729
#: The most characters of the convergence plot's title line that fit its width.
TITLE_CHARS = 60
#: Bounded learning rate (in units of each parameter's scale, see mitsuba_shade.fit_image).
MAX_LR = 10.0


def add_arguments(parser) -> None:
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


def default_output(scene) -> Path:
    """``out/STEM.fit`` under the working folder: a default output never goes into an input's folder."""
    return DEFAULT_PARENT / f"{Path(scene).stem}.fit"


def _check_outputs(args):
    from mitsuba_shade import io

    if not 0 < args.lr <= MAX_LR:
        raise io.InputError(f"--lr must be in (0, {MAX_LR:g}], got {args.lr:g}")
    folder = Path(args.output) if args.output else default_output(args.scene)
    io.check_output_folder(folder)
    paths = {name: folder / name for name in OUTPUTS}
    for name, path in paths.items():
        if path.exists() and not args.force:
            raise io.InputError(f"output '{path}' exists; pass --force to overwrite it")
    json_path = io.check_output(args.json, args.force, extensions=(".json",)) if args.json else None
    return folder, paths, json_path


def _convergence_plot(path, result, label, force):
    """The loss per iteration (log scale), the kept values marked; the title says if the fit was interrupted."""
    from mitsuba_shade import io
    from mitsuba_shade.compare.plotting import pyplot

    losses = result.losses
    plt = pyplot("convergence plot")
    figure, axes = plt.subplots(figsize=(5, 3.2), dpi=100)
    axes.semilogy(range(1, len(losses) + 1), losses, color="C0", label="loss")
    if result.best_iteration and math.isfinite(result.best_loss) and result.best_loss > 0:
        axes.semilogy([result.best_iteration], [result.best_loss], "o", color="C3",
                      label=f"kept: iteration {result.best_iteration}")
        axes.legend(fontsize=8)
    label = label if len(label) <= TITLE_CHARS else label[:TITLE_CHARS - 1] + "…"
    if result.interrupted:
        label += f"\ninterrupted (Ctrl-C) at iteration {len(losses)}"
    axes.set_xlabel("iteration")
    axes.set_ylabel("loss (mean squared error)")
    axes.set_title(label, fontsize=9)
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    with io.atomic_output(path, force) as tmp:
        figure.savefig(tmp, format="png")
    plt.close(figure)


def run(args) -> int:
    from mitsuba_shade import io
    from mitsuba_shade.commands._common import use_variant

    keys = [k.strip() for k in args.params.split(",") if k.strip()]
    folder, paths, json_path = _check_outputs(args)
    defines = io.parse_defines(args.defines)
    scene_path = io.check_scene_path(args.scene)
    target_path = Path(args.target)
    if not target_path.is_file():
        raise io.InputError(f"target image '{target_path}' "
                            f"{'is a folder' if target_path.is_dir() else 'does not exist'}; give an .exr or .png file")
    if target_path.suffix.lower() not in (".exr", ".png"):
        raise io.InputError(f"target image '{target_path}' must be .exr or .png")
    use_variant(args.variant, jit_only="rgb")

    import mitsuba as mi

    from mitsuba_shade import fit_image
    from mitsuba_shade.raster import Renderer, from_mitsuba

    scene = io.load_scene(scene_path, defines)
    try:
        target = io.read_image(target_path)
    except RuntimeError as exc:
        raise io.InputError(f"cannot read target image '{target_path}': {io.mitsuba_error_message(exc)}") from None
    target = fit_image.check_target(target, scene, f"target '{target_path}'")
    raster_scene = from_mitsuba(scene)
    params = mi.traverse(scene)
    keys = fit_image.check_keys(scene, params, keys, raster_scene.parameter_map, args.renderer)
    io.pass_size(scene, args.confirm_spp)  # the confirmation's memory check, before the fit runs
    if args.renderer == "prb":  # each step renders --spp samples per pixel in one pass
        sensor = scene.sensors()[0]
        io.check_render_memory(*fit_image.film_size(scene), args.spp, int(sensor.film().base_channels_count()) + 2)

    start_image = Renderer(raster_scene).render_tensor(shading=args.shading, params=params).numpy()
    fit_image.check_start(start_image, target)
    with ProgressBar("path trace (start)") as bar:
        start_render = io.render(scene, spp=args.confirm_spp, seed=CONFIRM_SEED, progress=bar)
    start_error = fit_image.relative_rmse(start_render, target)

    interrupt = None
    with ProgressBar(f"fit ({args.renderer})", unit="it") as bar:
        def progress(done, total, loss):
            print(f"iteration {done}/{total}  loss {loss:.6g}", flush=True)
            bar(done, total)

        try:
            result = fit_image.fit(scene, target, keys, args.iterations, args.lr, args.shading, args.renderer,
                                   args.spp, progress=progress)
        except fit_image.FitInterrupted as exc:  # the scene holds the best values so far: write them, then stop
            result, interrupt = exc.result, exc
    status = 0
    if result.diverged_at is not None:
        print(f"{PROG}: the optimisation diverged: the loss or the parameters of "
              f"iteration {result.diverged_at + 1} are NaN or Inf; stopped and kept the parameters of iteration "
              f"{result.best_iteration}, the lowest loss (try a smaller --lr)", file=sys.stderr)
        status = 1
    fitted_image = result.image if result.image is not None else Renderer(from_mitsuba(scene)).render_tensor(
        shading=args.shading, params=mi.traverse(scene)).numpy()
    for key, value in result.values.items():
        print(f"{key} = {', '.join(f'{v:.6g}' for v in value[:8])}{' ...' if len(value) > 8 else ''}"
              f"  (start {', '.join(f'{v:.6g}' for v in result.start[key][:8])})")
    kept = ("the start" if not result.best_iteration else "the values after the last step"
            if result.best_iteration > len(result.losses) else f"iteration {result.best_iteration}")
    print(f"fit: {len(result.losses)} iterations in {result.seconds:.2f} s ({result.step_seconds * 1000:.1f} ms "
          f"per step), loss {result.losses[0] if result.losses else float('nan'):.4g} -> "
          f"{result.losses[-1] if result.losses else float('nan'):.4g}; kept {kept} (loss {result.best_loss:.4g})")

    confirm = None
    if interrupt is None:
        try:
            with ProgressBar("path trace (confirm)") as bar:
                confirm = io.render(scene, spp=args.confirm_spp, seed=CONFIRM_SEED, progress=bar)
        except BaseException as exc:  # Ctrl-C here keeps the finished fit
            if not fit_image.is_interrupt(exc):
                raise
            interrupt = exc
    record = {"scene": str(scene_path), "target": str(target_path), "renderer": args.renderer,
              "parameters": result.values, "start": result.start, "losses": result.losses,
              "iterations": len(result.losses), "best_iteration": result.best_iteration,
              "best_loss": result.best_loss if result.best_iteration else None,
              "final_loss": result.final_loss if result.final_loss is not None and math.isfinite(
                  result.final_loss) else None,
              "interrupted": interrupt is not None,
              "diverged_at_iteration": None if result.diverged_at is None else result.diverged_at + 1,
              "fit_seconds": result.seconds, "step_seconds": result.step_seconds, "confirm": None}
    raster_error = fit_image.relative_rmse(fitted_image, target)
    if confirm is not None:
        confirm_error = fit_image.relative_rmse(confirm, target)
        print(f"confirmation: path-traced fitted scene vs target, relative RMSE {confirm_error:.4f} "
              f"(start: {start_error:.4f}; {args.confirm_spp} spp); rasterizer's fit vs target {raster_error:.4f}")
        record["confirm"] = {"spp": args.confirm_spp, "relative_rmse": confirm_error,
                             "start_relative_rmse": start_error, "raster_relative_rmse": raster_error}

    io.write_image(paths["start.exr"], start_image, force=args.force)
    io.write_image(paths["fit.exr"], fitted_image, force=args.force)
    if confirm is not None:
        io.write_image(paths["confirm.exr"], confirm, force=args.force)
    if result.losses:
        _convergence_plot(paths["convergence.png"], result, f"{args.renderer} fit of {', '.join(keys)}",
                          args.force)
    with io.atomic_output(paths["fitted.xml"], args.force) as tmp:
        tmp.write_text(fit_image.xml_snippet(result.values, "fitted.json"))
    text = json.dumps(record, indent=2, allow_nan=False) + "\n"
    with io.atomic_output(paths["fitted.json"], args.force) as tmp:
        tmp.write_text(text)
    written = [paths[n] for n in OUTPUTS if (n != "convergence.png" or result.losses)
               and (n != "confirm.exr" or confirm is not None)]
    if args.force:  # no stale file of an earlier run stays beside these
        for path in set(paths.values()) - set(written):
            path.unlink(missing_ok=True)
    print(f"wrote {', '.join(str(p) for p in written)}")
    if json_path is not None:
        with io.atomic_output(json_path, args.force) as tmp:
            tmp.write_text(text)
        print(f"wrote {json_path}")
    if interrupt is not None:
        where = f"iteration {len(result.losses) + 1}" if result.interrupted else "the confirmation"
        print(f"{PROG}: interrupted during {where}; wrote the best values so far ({kept})", file=sys.stderr)
        raise KeyboardInterrupt from interrupt
    return status
