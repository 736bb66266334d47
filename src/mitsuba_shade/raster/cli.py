"""The ``mitsuba-shade raster`` subcommand."""

from __future__ import annotations

import sys
import time
from pathlib import Path


def add_raster_command(subparsers) -> None:
    """Register ``raster`` on the ``mitsuba-shade`` argument parser."""
    # Imported here: mitsuba_shade.cli imports this module while it is itself loading.
    from mitsuba_shade.cli import add_scene_arguments
    from mitsuba_shade.raster.api import FREQUENCIES, MAX_SSAA
    from mitsuba_shade.raster.scene import NORMAL_SOURCES
    from mitsuba_shade.raster.shade import MODELS

    p = subparsers.add_parser(
        "raster", help="rasterize a scene with flat, Gouraud or Phong shading (Dr.Jit)",
        description="Rasterize SCENE.xml with the Dr.Jit rasterizer: the frequency (--shading) says where the "
                    "model (--model) is evaluated. With --compare, also path-trace the scene with Mitsuba and "
                    "write OUT.pt.EXT and the absolute difference OUT.diff.EXT beside OUT.")
    add_scene_arguments(p)
    p.add_argument("--shading", choices=FREQUENCIES, default="phong", help="shading frequency (default: phong)")
    p.add_argument("--model", choices=MODELS, default="bsdf", help="shading model (default: bsdf)")
    p.add_argument("--ssaa", type=int, default=1, help=f"N: N x N supersamples per pixel, 1..{MAX_SSAA} (default: 1)")
    p.add_argument("--cull-backfaces", action="store_true", help="skip triangles seen from behind")
    p.add_argument("--normals", choices=NORMAL_SOURCES, default="auto",
                   help="vertex normals: auto (the file's if present, else angle-weighted), file, or recompute "
                        "with uniform/area/angle weighting (default: auto)")
    p.add_argument("--crease-angle", type=float, metavar="DEG",
                   help="split vertices on edges sharper than DEG before averaging normals")
    p.add_argument("--compare", action="store_true",
                   help="also path-trace the scene and write the render and a difference image")
    p.add_argument("--spp", type=int, default=64, help="samples per pixel of the --compare render (default: 64)")
    p.set_defaults(run=run_raster)


def _sibling(output: Path, tag: str) -> Path:
    return output.with_name(f"{output.stem}.{tag}{output.suffix}")


def run_raster(args) -> int:
    from mitsuba_shade import io
    from mitsuba_shade.cli import _progress_printer, prepare_scene
    from mitsuba_shade.raster.api import FREQUENCIES, MAX_SSAA, Renderer  # noqa: F401
    from mitsuba_shade.raster.scene import from_mitsuba

    if not 1 <= args.ssaa <= MAX_SSAA:
        raise io.InputError(f"--ssaa must be from 1 to {MAX_SSAA}, got {args.ssaa}")
    if args.spp < 1:
        raise io.InputError(f"--spp must be >= 1, got {args.spp}")
    if args.crease_angle is not None and not 0 <= args.crease_angle <= 180:
        raise io.InputError(f"--crease-angle must be in [0, 180] degrees, got {args.crease_angle}")
    output = Path(args.output) if args.output else Path(args.scene).with_suffix(".raster.exr")
    extra = [_sibling(output, "pt"), _sibling(output, "diff")] if args.compare else []
    for path in extra:  # refuse before any work, like the main output
        io.check_output(path, args.force)
    args.output = str(output)
    scene, output = prepare_scene(args)
    start = time.perf_counter()
    renderer = Renderer(from_mitsuba(scene), args.normals, args.crease_angle)
    image = renderer.render(args.shading, args.model, args.ssaa, args.cull_backfaces)
    elapsed = time.perf_counter() - start
    io.write_image(output, image)
    print(f"wrote {output} ({args.shading} x {args.model}, {elapsed * 1000:.0f} ms)")
    if args.compare:
        reference = io.render(scene, spp=args.spp, progress=_progress_printer("path trace"))
        io.write_image(extra[0], reference)
        io.write_image(extra[1], abs(image - reference))
        print(f"wrote {extra[0]} and {extra[1]}; mean |raster - path traced| = {abs(image - reference).mean():.4g}",
              file=sys.stdout)
    return 0
