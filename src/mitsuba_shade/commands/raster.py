"""``mitsuba-shade raster``: rasterize a scene with the Dr.Jit rasterizer (and, with --compare, path-trace it)."""

from __future__ import annotations

import time
from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.commands._common import (MAX_UINT32, ProgressBar, add_picture_arguments, add_scene_arguments,
                                            bounded_int, default_output_path, finite_float, picture_settings,
                                            prepare_scene)

HELP = "rasterize a scene with flat, Gouraud or Phong shading (Dr.Jit)"
DESCRIPTION = ("Rasterize SCENE.xml with the Dr.Jit rasterizer: the frequency (--shading) says where the "
               "model (--model) is evaluated. With --compare, also path-trace the scene with Mitsuba and "
               "write OUT.pt.EXT and the absolute difference OUT.diff.EXT beside OUT.")


def add_arguments(parser) -> None:
    # The choices live with the rasterizer; imported only when this command's parser is built.
    from mitsuba_shade.raster.api import FREQUENCIES, MAX_SSAA
    from mitsuba_shade.raster.scene import MAX_SUBDIVISIONS, NORMAL_SOURCES, SPHERE_SUBDIVISIONS
    from mitsuba_shade.raster.shade import MODELS

    add_scene_arguments(parser, default_suffix=RASTER_SUFFIX)
    parser.add_argument("--shading", choices=FREQUENCIES, default="phong", help="shading frequency (default: phong)")
    parser.add_argument("--model", choices=MODELS, default="bsdf", help="shading model (default: bsdf)")
    parser.add_argument("--ssaa", type=bounded_int(1, MAX_SSAA), default=1,
                        help=f"N: N x N supersamples per pixel, 1..{MAX_SSAA} (default: 1)")
    parser.add_argument("--cull-backfaces", action="store_true", help="skip triangles seen from behind")
    parser.add_argument("--normals", choices=NORMAL_SOURCES, default="auto",
                        help="vertex normals: auto (the file's if present, else angle-weighted), file, or recompute "
                             "with uniform/area/angle weighting (default: auto)")
    parser.add_argument("--crease-angle", type=finite_float, metavar="DEG",
                        help="split vertices on edges sharper than DEG before averaging normals")
    parser.add_argument("--subdivisions", type=bounded_int(0, MAX_SUBDIVISIONS), default=SPHERE_SUBDIVISIONS,
                        metavar="N", help="tessellate <shape type=\"sphere\"> as an icosphere of subdivision N, "
                        f"20 x 4^N triangles, 0..{MAX_SUBDIVISIONS} (default: {SPHERE_SUBDIVISIONS}, 5120 triangles); "
                        "1 or 2 show flat, Gouraud and Phong apart")
    parser.add_argument("--compare", action="store_true",
                        help="also path-trace the scene and write the render and a difference image")
    parser.add_argument("--spp", type=bounded_int(1, MAX_UINT32), default=64,
                        help="samples per pixel of the --compare render (default: 64)")
    add_picture_arguments(parser)


#: The default output's suffix: out/SCENE.raster.exr, so a path-traced out/SCENE.exr is not overwritten.
RASTER_SUFFIX = ".raster.exr"


def sibling(output: Path, tag: str) -> Path:
    """``OUT.EXT`` -> ``OUT.TAG.EXT``: where --compare writes the render and the difference."""
    return output.with_name(f"{output.stem}.{tag}{output.suffix}")


def run(args) -> int:
    # start-up: raster.api 170-270 ms here and raster.scene 130-180 ms: every command would pay it at the top
    from mitsuba_shade.raster.api import Renderer, check_frame_memory
    from mitsuba_shade.raster.scene import from_mitsuba

    if args.crease_angle is not None and not 0 <= args.crease_angle <= 180:
        raise io.InputError(f"--crease-angle must be in [0, 180] degrees, got {args.crease_angle}")
    view = picture_settings(args, pngs=str(args.output or "").lower().endswith(".png") or args.compare)
    output = Path(args.output) if args.output else default_output_path(Path(args.scene).stem + RASTER_SUFFIX)
    extra = [sibling(output, "pt"), sibling(output, "diff")] if args.compare else []
    for path in extra:  # refuse before any work, like the main output
        io.check_output(path, args.force)
    args.output = str(output)
    scene, output = prepare_scene(args, RASTER_SUFFIX, jit_only="rgb")  # the rasterizer shades Color3f arrays
    width, height = (int(v) for v in scene.sensors()[0].film().crop_size())
    if args.compare:
        io.pass_size(scene, args.spp)  # the path tracer's memory estimate, before the raster runs
    check_frame_memory(width, height, args.ssaa)  # the sample count and memory estimate, before any upload
    start = time.perf_counter()
    renderer = Renderer(from_mitsuba(scene, args.subdivisions), args.normals, args.crease_angle)
    image = renderer.render(args.shading, args.model, args.ssaa, args.cull_backfaces)
    elapsed = time.perf_counter() - start
    io.write_image(output, image, force=args.force, view=view)
    print(f"wrote {output} ({args.shading} x {args.model}, {elapsed * 1000:.0f} ms)")
    if args.compare:
        with ProgressBar("path trace") as progress:
            reference = io.render(scene, spp=args.spp, progress=progress)
        difference = abs(image - reference)
        io.write_image(extra[0], reference, force=args.force, view=view)
        io.write_image(extra[1], difference, force=args.force)  # a difference: plain sRGB, no tone curve
        print(f"wrote {extra[0]} and {extra[1]}; mean |raster - path traced| = {difference.mean():.4g}")
    return 0
