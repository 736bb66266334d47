#!/usr/bin/env python3
r"""Inverse rendering: recover the roughness of a ``cooktorrance`` sphere from a rendered image.

The reference is a gold ``cooktorrance`` sphere of roughness ``alpha = 0.15``
(``--truth``), lit by a point light and a dim constant sky, rendered by
Mitsuba's ``prb`` integrator (path replay backpropagation) at many samples
per pixel. The optimisation starts from the same scene with ``alpha = 0.4``
(``--start``) and, at each iteration,

1. renders the scene with few samples (a new seed each time, so the noise is
   independent of the reference's),
2. takes the loss ``L = mean((image - reference)^2)`` over pixels and channels,
3. back-propagates ``dL/d alpha`` through ``prb`` and the plugin's ``eval``
   and ``sample`` (Dr.Jit's reverse-mode AD), and
4. lets ``mi.ad.Adam`` update ``alpha``, kept within [0.01, 1] (the plugin
   clamps it anyway; the clamp keeps Adam's state meaningful).

It prints the loss and alpha per iteration and writes into ``--output``
(default ``out/inverse_rendering``): ``reference.png``, ``start.png``,
``final.png`` (the scene at the start and at the recovered alpha, rendered
like the reference), ``convergence.png`` (loss and alpha against the
iteration, the truth as a line) and ``history.json`` (the numbers). Existing
files are kept unless ``--force`` is given.

Run ``python examples/inverse_rendering.py --help`` for the options; the
defaults (64x64, 16 spp, 40 iterations) take a few seconds on two cores.
``alpha`` is flagged discontinuous by the plugin (the highlight's outline
moves with it on a rough sphere); ``prb`` differentiates the shading
continuously and ignores that outline, which is what recovers a BSDF
parameter on a fixed geometry.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

#: The parameter being recovered, as ``mi.traverse`` names it.
KEY = "sphere.bsdf.alpha.value"
#: alpha is kept within these bounds after each Adam step.
ALPHA_RANGE = (0.01, 1.0)
#: The reference and the before/after images use another seed range than the optimisation.
REFERENCE_SEED = 1_000_003


def build_scene(alpha: float, resolution: int, spp: int):
    """The scene as a ``mi.load_dict`` dictionary: a gold cooktorrance sphere, point light, dim sky, prb."""
    import mitsuba as mi

    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "prb", "max_depth": 3},
        "sensor": {
            "type": "perspective", "fov": 30,
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": resolution, "height": resolution, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp},
        },
        "light": {"type": "point", "position": [2, 2, 3], "intensity": {"type": "rgb", "value": 20.0}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": 0.05}},
        "sphere": {"type": "sphere", "bsdf": {"type": "cooktorrance", "alpha": alpha, "material": "Au"}},
    })


def optimise(truth: float = 0.15, start: float = 0.4, iterations: int = 40, resolution: int = 64,
             spp: int = 16, reference_spp: int = 256, learning_rate: float = 0.02, seed: int = 0,
             echo=print) -> dict:
    """Recover alpha; returns ``{"truth", "start", "alpha": [per iteration], "loss": [...], "seconds",
    "reference", "start_image", "final_image"}`` (images as (h, w, 3) float32 NumPy arrays)."""
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    reference_scene = build_scene(truth, resolution, reference_spp)
    reference = mi.render(reference_scene, spp=reference_spp, seed=REFERENCE_SEED)
    scene = build_scene(start, resolution, spp)
    params = mi.traverse(scene)
    optimizer = mi.ad.Adam(lr=learning_rate)
    optimizer[KEY] = params[KEY]
    params.update(optimizer)
    start_image = np.array(mi.render(scene, spp=reference_spp, seed=REFERENCE_SEED + 1), np.float32)

    alphas, losses = [], []
    t0 = time.perf_counter()
    for iteration in range(iterations):
        image = mi.render(scene, params, spp=spp, seed=seed + iteration)
        loss = dr.mean(dr.square(image - reference), axis=None)
        dr.backward(loss)
        optimizer.step()
        optimizer[KEY] = dr.clip(optimizer[KEY], *ALPHA_RANGE)
        params.update(optimizer)
        alphas.append(float(np.asarray(params[KEY]).ravel()[0]))
        losses.append(float(np.asarray(loss).ravel()[0]))
        if echo is not None:
            echo(f"iteration {iteration + 1:3d}: loss {losses[-1]:.5g}, alpha {alphas[-1]:.4f}")
    seconds = time.perf_counter() - t0
    final_image = np.array(mi.render(scene, spp=reference_spp, seed=REFERENCE_SEED + 1), np.float32)
    return {"truth": truth, "start": start, "alpha": alphas, "loss": losses, "seconds": seconds,
            "reference": np.array(reference, np.float32), "start_image": start_image, "final_image": final_image}


def write_outputs(result: dict, output: Path, force: bool = False) -> list[Path]:
    """The three images, the convergence plot and the history, into ``output``."""
    from mitsuba_shade import io
    from mitsuba_shade.compare import plotting

    plt = plotting.pyplot("the convergence plot")
    output = Path(output)
    written = []
    for name, key in (("reference.png", "reference"), ("start.png", "start_image"), ("final.png", "final_image")):
        written.append(io.write_image(output / name, result[key], force=force))
    figure, (ax_loss, ax_alpha) = plt.subplots(1, 2, figsize=(9, 3.2))
    steps = range(1, len(result["loss"]) + 1)
    ax_loss.semilogy(steps, result["loss"], color="tab:blue")
    ax_loss.set_xlabel("iteration")
    ax_loss.set_ylabel("loss (image MSE)")
    ax_alpha.plot(steps, result["alpha"], color="tab:red", label="alpha")
    ax_alpha.axhline(result["truth"], color="0.3", ls="--", lw=1, label=f"truth {result['truth']:g}")
    ax_alpha.set_xlabel("iteration")
    ax_alpha.set_ylabel("cooktorrance alpha")
    ax_alpha.legend(fontsize=8)
    for ax in (ax_loss, ax_alpha):
        ax.grid(alpha=0.3)
    figure.suptitle(f"prb + Adam: alpha {result['start']:g} -> {result['alpha'][-1]:.4f} "
                    f"(truth {result['truth']:g})", fontsize=10)
    figure.tight_layout()
    with io.atomic_output(output / "convergence.png", force) as tmp:
        figure.savefig(tmp, dpi=110)
    plt.close(figure)
    written.append(output / "convergence.png")
    history = {k: result[k] for k in ("truth", "start", "alpha", "loss", "seconds")}
    with io.atomic_output(output / "history.json", force) as tmp:
        tmp.write_text(json.dumps(history, indent=1) + "\n")
    written.append(output / "history.json")
    return written


OUTPUT_NAMES = ("reference.png", "start.png", "final.png", "convergence.png", "history.json")


def parse_args(argv=None) -> argparse.Namespace:
    from mitsuba_shade.argtypes import bounded_int

    parser = argparse.ArgumentParser(
        description="Recover a cooktorrance sphere's roughness alpha from a rendered reference image "
                    "with Mitsuba's prb integrator and mi.ad.Adam.")
    parser.add_argument("--truth", type=float, default=0.15, help="alpha of the reference (default 0.15)")
    parser.add_argument("--start", type=float, default=0.4, help="alpha the optimisation starts from (default 0.4)")
    parser.add_argument("--iterations", type=bounded_int(1, 10_000), default=40, help="Adam steps (default 40)")
    parser.add_argument("--resolution", type=bounded_int(1, 1024), default=64, help="image width and height (default 64)")
    parser.add_argument("--spp", type=bounded_int(1, 4096), default=16, help="samples per pixel per iteration (default 16)")
    parser.add_argument("--reference-spp", type=bounded_int(1, 65536), default=256, help="samples per pixel of the reference (256)")
    parser.add_argument("--lr", type=float, default=0.02, help="Adam's learning rate (default 0.02)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first iteration (default 0)")
    parser.add_argument("--variant", default="llvm_ad_rgb", help="an RGB autodiff variant (default llvm_ad_rgb)")
    parser.add_argument("-o", "--output", default="out/inverse_rendering", help="output folder")
    parser.add_argument("-f", "--force", action="store_true", help="overwrite existing outputs")
    args = parser.parse_args(argv)
    low, high = ALPHA_RANGE
    for name in ("truth", "start"):
        value = getattr(args, name)
        if not low <= value <= high:
            parser.error(f"--{name} {value}: alpha must be in [{low}, {high}]")
    if not 0 < args.lr < 10:
        parser.error(f"--lr {args.lr}: must be in (0, 10)")
    if "_ad_" not in args.variant or not args.variant.endswith("_rgb"):
        parser.error(f"--variant {args.variant}: needs an RGB autodiff variant (llvm_ad_rgb or cuda_ad_rgb)")
    if not args.force:
        clash = next((Path(args.output) / n for n in OUTPUT_NAMES if (Path(args.output) / n).exists()), None)
        if clash is not None:
            parser.error(f"'{clash}' exists; pass --force to overwrite it, or choose another --output")
    from mitsuba_shade import io
    from mitsuba_shade.compare import plotting

    try:  # an unwritable folder or a missing `plot` extra is refused before the optimisation, not after it
        io.check_output_folder(args.output, f"--output '{args.output}'")
        plotting.pyplot("the convergence plot")
    except io.InputError as exc:
        parser.error(str(exc))
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    import mitsuba_shade  # picks the LLVM library before Dr.Jit loads

    mitsuba_shade.set_variant(args.variant)
    result = optimise(args.truth, args.start, args.iterations, args.resolution, args.spp, args.reference_spp,
                      args.lr, args.seed)
    written = write_outputs(result, Path(args.output), args.force)
    print(f"alpha {args.start:g} -> {result['alpha'][-1]:.4f} (truth {args.truth:g}) in {len(result['alpha'])} "
          f"iterations, {result['seconds']:.1f} s")
    print("wrote " + ", ".join(map(str, written)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
