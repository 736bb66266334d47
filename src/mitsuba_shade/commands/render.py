"""``mitsuba-shade render``: path-trace a scene with its own integrator."""

from __future__ import annotations

from mitsuba_shade import denoise, io
from mitsuba_shade.commands._common import (MAX_UINT32, ProgressBar, add_picture_arguments, add_scene_arguments,
                                            bounded_int, picture_settings, prepare_scene)

HELP = "path-trace a scene with Mitsuba (plugins registered)"
DESCRIPTION = ("Path-trace SCENE.xml with its own integrator and write the image. It renders in passes "
               "(bounded memory, a progress bar on stderr) and refuses, before starting, a render whose "
               "estimated memory exceeds the budget (half the physical memory, or $MITSUBA_SHADE_MEMORY_BUDGET).")


def add_arguments(parser) -> None:
    add_scene_arguments(parser)
    parser.add_argument("--spp", type=bounded_int(1, MAX_UINT32),
                        help="samples per pixel (default: the scene's sampler)")
    parser.add_argument("--seed", type=bounded_int(0, MAX_UINT32), default=0, help="random seed (default: 0)")
    add_picture_arguments(parser, denoise=False)


def run(args) -> int:
    png = str(args.output or "").lower().endswith(".png")
    view = picture_settings(args, pngs=png)  # the optional packages the PNG needs, before any work
    scene, output = prepare_scene(args)
    io.pass_size(scene, args.spp)  # the memory estimate, before any sample is traced
    denoising = args.denoise and output.suffix.lower() == ".png"  # never an EXR: data stays the raw estimate
    sensor = None
    if denoising:  # OIDN needs uncorrelated pixel noise: rendered through a box-filtered copy of the sensor
        sensor = denoise.picture_sensor(scene)
    with ProgressBar("render") as progress:
        image = io.render(scene, spp=args.spp, seed=args.seed, progress=progress, sensor=sensor)
    if denoising:
        image = denoise.denoise_render(scene, image, seed=args.seed, sensor=sensor)
    io.write_image(output, image, force=args.force, view=view)
    print(f"wrote {output}")
    return 0
