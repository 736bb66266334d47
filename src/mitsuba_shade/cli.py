"""The ``mitsuba-shade`` command.

Subcommands live in small ``add_*_command`` functions; each registers its
arguments and a ``run(args)`` that returns an exit status. Errors a user can
fix (bad scene, bad parameter, no LLVM, existing output) print one message and
exit with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

DEFAULT_VARIANT = "llvm_ad_rgb"


def _progress_printer(label: str):
    start = time.perf_counter()

    def report(done, total):
        if total <= 0:
            return
        width = 30
        filled = int(width * done / total)
        elapsed = time.perf_counter() - start
        end = "\n" if done >= total else "\r"
        print(f"{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} spp, {elapsed:.1f} s",
              end=end, file=sys.stderr, flush=True)

    return report


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by every command that reads a scene."""
    parser.add_argument("scene", help="Mitsuba XML scene file")
    parser.add_argument("-o", "--output", help="output image (.exr linear or .png sRGB); default: SCENE.exr beside the scene")
    parser.add_argument("--resolution", metavar="WxH", help="override the film resolution")
    parser.add_argument("--variant", default=DEFAULT_VARIANT, help=f"Mitsuba variant (default: {DEFAULT_VARIANT})")
    parser.add_argument("-D", dest="defines", action="append", default=[], metavar="name=value",
                        help="set the scene parameter $name (repeatable), as Mitsuba's own command does")
    parser.add_argument("-f", "--force", action="store_true", help="overwrite an existing output file")


def prepare_scene(args, default_suffix=".exr"):
    """Set the variant, check the output path, load the scene: in that order.

    Returns ``(scene, output_path)``.
    """
    import mitsuba_shade
    from mitsuba_shade import io

    output = Path(args.output) if args.output else Path(args.scene).with_suffix(default_suffix)
    io.check_output(output, args.force)
    defines = io.parse_defines(args.defines)
    resolution = io.parse_resolution(args.resolution) if args.resolution else None
    mitsuba_shade.set_variant(args.variant)
    scene = io.load_scene(args.scene, defines)
    if resolution is not None:
        io.set_film_size(scene, resolution)
    return scene, output


# --- render ------------------------------------------------------------------

def add_render_command(subparsers) -> None:
    p = subparsers.add_parser("render", help="path-trace a scene with Mitsuba (plugins registered)",
                              description="Path-trace SCENE.xml with its own integrator and write the image.")
    add_scene_arguments(p)
    p.add_argument("--spp", type=int, help="samples per pixel (default: the scene's sampler)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.set_defaults(run=run_render)


def run_render(args) -> int:
    from mitsuba_shade import io

    if args.spp is not None and args.spp < 1:
        raise io.InputError(f"--spp must be >= 1, got {args.spp}")
    scene, output = prepare_scene(args)
    image = io.render(scene, spp=args.spp, seed=args.seed, progress=_progress_printer("render"))
    io.write_image(output, image)
    print(f"wrote {output}")
    return 0


# --- demo ----------------------------------------------------------------------

def add_demo_command(subparsers) -> None:
    p = subparsers.add_parser("demo", help="render every demo scene and write the pictures",
                              description="Path-trace each scene in SCENES (default: ./scenes) to OUT as EXR and PNG, "
                                          "rasterize it (flat, Gouraud, Phong x classic, Phong x toon, Phong x bsdf) into "
                                          "SCENE.raster.png, and plot the lobes of the phong demo's materials.")
    p.add_argument("--scenes", default="scenes", help="folder of XML scenes (default: ./scenes)")
    p.add_argument("-o", "--output", default="out/demo", help="output folder (default: out/demo)")
    p.add_argument("--spp", type=int, default=64, help="samples per pixel (default: 64)")
    p.add_argument("--variant", default=DEFAULT_VARIANT, help=f"Mitsuba variant (default: {DEFAULT_VARIANT})")
    p.add_argument("-f", "--force", action="store_true", help="overwrite existing pictures")
    p.set_defaults(run=run_demo)


def run_demo(args) -> int:
    import mitsuba_shade
    from mitsuba_shade import io

    scenes = sorted(Path(args.scenes).glob("*.xml"))
    if not scenes:
        raise io.InputError(f"no .xml scenes in '{args.scenes}'")
    out = Path(args.output)
    targets = [(s, out / f"{s.stem}.exr", out / f"{s.stem}.png", out / f"{s.stem}.raster.png") for s in scenes]
    for _, *outputs in targets:  # refuse before rendering anything
        for path in outputs:
            io.check_output(path, args.force)
    lobe_figure = out / "lobes_phong_vs_roughplastic.png"
    io.check_output(lobe_figure, args.force)
    mitsuba_shade.set_variant(args.variant)
    for scene_path, exr, png, raster_png in targets:
        scene = io.load_scene(scene_path)
        image = io.render(scene, spp=args.spp, progress=_progress_printer(scene_path.stem))
        io.write_image(exr, image)
        io.write_image(png, image)
        print(f"wrote {exr} and {png}")
        io.write_image(raster_png, _demo_raster_row(scene))
        print(f"wrote {raster_png} (rasterized: {', '.join(f'{s} x {m}' for s, m in DEMO_RASTER_PANELS)})")
    _demo_lobe_figure(lobe_figure)
    return 0


#: The rasterizer's panels of each demo scene, left to right: the three
#: frequencies of the classic formula, toon bands, then the scene's own BSDFs per fragment.
DEMO_RASTER_PANELS = [("flat", "classic"), ("gouraud", "classic"), ("phong", "classic"), ("phong", "toon"),
                      ("phong", "bsdf")]


def _demo_raster_row(scene):
    """The scene rasterized once per :data:`DEMO_RASTER_PANELS` entry, side by side."""
    import numpy as np

    from mitsuba_shade import raster
    from mitsuba_shade.raster.scene import from_mitsuba

    renderer = raster.Renderer(from_mitsuba(scene))
    return np.concatenate([renderer.render(shading, model) for shading, model in DEMO_RASTER_PANELS], axis=1)


def _demo_lobe_figure(path: Path) -> None:
    """The lobes of the demo scene's two materials, side by side."""
    try:
        import matplotlib  # noqa: F401  (optional: the `plot` extra)
    except ImportError:
        print("skipped the lobe figure: matplotlib is not installed (pip install 'mitsuba-shade[plot]')",
              file=sys.stderr)
        return
    import mitsuba as mi

    from mitsuba_shade.compare import lobes

    materials = {
        "phong (blinn, n=30)": {"type": "phong", "exponent": 30.0, "diffuse_reflectance": 0.2,
                                "specular_reflectance": 0.5},
        "roughplastic (alpha=0.25)": {"type": "roughplastic", "alpha": 0.25, "diffuse_reflectance": 0.2},
        "phong (mirror, n=30)": {"type": "phong", "lobe": "mirror", "exponent": 30.0,
                                 "diffuse_reflectance": 0.2, "specular_reflectance": 0.5},
    }
    thetas = [0, 30, 60, 80]
    theta_o, curves = lobes.lobe_curves({k: mi.load_dict(v) for k, v in materials.items()}, thetas)
    lobes.plot_lobes(theta_o, curves, thetas, path)
    print(f"wrote {path}")


# --- entry point ---------------------------------------------------------------

#: Subcommand registration functions, in the order of the help text.
from mitsuba_shade.compare.lobes import add_lobes_command  # noqa: E402
from mitsuba_shade.raster.cli import add_raster_command  # noqa: E402
from mitsuba_shade.compare.verify import add_verify_command  # noqa: E402

COMMANDS = [add_render_command, add_demo_command, add_lobes_command, add_raster_command, add_verify_command]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mitsuba-shade",
        description="Classic shading models as Mitsuba 3 BSDF plugins, a companion rasterizer, and checks.",
    )
    from mitsuba_shade import __version__

    parser.add_argument("--version", action="version", version=f"mitsuba-shade {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add_command in COMMANDS:
        add_command(subparsers)
    return parser


def main(argv=None) -> int:
    from mitsuba_shade import LLVMUnavailableError
    from mitsuba_shade._params import ParameterError
    from mitsuba_shade.io import InputError

    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (InputError, ParameterError, LLVMUnavailableError) as exc:
        print(f"mitsuba-shade: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mitsuba-shade: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
