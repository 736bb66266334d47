"""``mitsuba-shade animate``: render a time-varying scene as a sequence of frames, and a GIF or MP4."""

from __future__ import annotations

from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.commands._common import (MAX_UINT32, ProgressBar, add_force_argument, add_picture_arguments,
                                            add_variant_argument, bounded_int, finite_float, picture_settings,
                                            use_variant)

HELP = "render frames of a time-varying scene over [t0, t1] (EXR + PNG, GIF or MP4)"
DESCRIPTION = ("Render SCENE.xml at N times t0 + k (t1 - t0) / (N - 1), each frame through a shutter that opens "
               "at its time and stays open for --shutter (the frame averages the appearance over that interval), "
               "into OUTDIR/frame_KKKK.exr and .png, and the sequence as --gif or --mp4 (imageio, the 'anim' "
               "extra). Frames are kept as they finish: after an interruption, --resume renders only the missing "
               "ones, and refuses when the settings, the scene file or a file it reads (mesh, texture, included "
               "XML) changed. --raster renders with the Dr.Jit rasterizer (model bsdf) at the frames' times instead.")


def add_arguments(parser) -> None:
    from mitsuba_shade.animate import MAX_FRAMES  # start-up: only the chosen command's options are built

    parser.add_argument("scene", help="Mitsuba XML scene file")
    parser.add_argument("--frames", type=bounded_int(1, MAX_FRAMES), required=True, metavar="N",
                        help="number of frames N >= 1")
    parser.add_argument("--t0", type=finite_float, default=0.0, help="time of the first frame, |T0| <= 1e12 (default: 0)")
    parser.add_argument("--t1", type=finite_float, default=1.0, help="time of the last frame, T0 <= T1, |T1| <= 1e12 (default: 1)")
    parser.add_argument("--shutter", type=finite_float, default=0.0, metavar="S",
                        help="how long each frame's shutter stays open, 0 <= S <= 1e12 (default: 0, a still)")
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder of the frames")
    video = parser.add_mutually_exclusive_group()
    video.add_argument("--gif", metavar="OUT.gif", help="also write the frames as an animated GIF")
    video.add_argument("--mp4", metavar="OUT.mp4", help="also write the frames as an H.264 MP4")
    parser.add_argument("--strip", metavar="OUT.png",
                        help="also write a strip of --strip-frames frames, evenly spaced, side by side")
    parser.add_argument("--strip-frames", type=bounded_int(1, 64), default=5, metavar="K",
                        help="frames in the --strip (default: 5)")
    parser.add_argument("--fps", type=finite_float, default=12.0, help="frames per second of the video (default: 12)")
    parser.add_argument("--spp", type=bounded_int(1, MAX_UINT32), help="samples per pixel (default: the scene's)")
    parser.add_argument("--seed", type=bounded_int(0, MAX_UINT32), default=0,
                        help="random seed of every frame (default: 0; one seed keeps the noise still across frames)")
    parser.add_argument("--raster", choices=("flat", "gouraud", "phong"),
                        help="rasterize at this shading frequency (model bsdf) instead of path tracing")
    parser.add_argument("--resolution", metavar="WxH", help="override the film resolution")
    parser.add_argument("-D", dest="defines", action="append", default=[], metavar="name=value",
                        help="set the scene parameter $name (repeatable)")
    add_picture_arguments(parser, denoise=False)
    add_variant_argument(parser)
    parser.add_argument("--resume", action="store_true", help="keep the finished frames in OUTDIR, render the rest")
    add_force_argument(parser, "existing frames and video")


def run(args) -> int:
    from mitsuba_shade import animate  # start-up: 5-30 ms here: every command would pay it at the top

    animate.check_times(args.frames, args.t0, args.t1, args.shutter)
    if not args.output.strip():  # Path("") is the working folder: an unset shell variable would fill it
        raise io.InputError("-o/--output is empty; give the folder for the frames")
    if not 0 < args.fps <= 1000:
        raise io.InputError(f"--fps is {args.fps:g}; allowed: a number in (0, 1000]")
    view = picture_settings(args)  # OpenColorIO (and pyoidn with --denoise), before any work
    video = args.gif or args.mp4
    animate.require_imageio(video)
    # --resume finishes this sequence: its video and strip may be replaced, as its frames are.
    replace = args.force or args.resume
    if video is not None:
        io.check_output(video, replace, extensions=animate.VIDEO_EXTENSIONS)
    if args.strip is not None:
        io.check_output(args.strip, replace)
    defines = io.parse_defines(args.defines)
    resolution = io.parse_resolution(args.resolution) if args.resolution is not None else None
    scene_path = io.check_scene_path(args.scene)
    settings = animate.Settings(scene=str(Path(scene_path).resolve()), frames=args.frames, t0=args.t0, t1=args.t1,
                                shutter=args.shutter, spp=args.spp, seed=args.seed, raster=args.raster,
                                defines=defines, resolution=list(resolution) if resolution else None,
                                variant=args.variant, view=args.view, exposure=args.exposure,
                                denoise=bool(args.denoise and args.raster is None))  # hashes the scene's files too
    outdir = Path(args.output)
    todo = animate.plan(outdir, settings, force=args.force, resume=args.resume)
    use_variant(args.variant, jit_only="rgb" if args.raster else False)
    scene = io.load_scene(scene_path, defines)
    if resolution is not None:
        io.set_film_size(scene, resolution)
    if args.raster is None:
        io.pass_size(scene, args.spp)  # the memory estimate, before any frame
        animate.set_shutter(scene, args.t0, args.shutter)  # a sensor without a shutter is refused here
    else:
        # start-up: raster.api 170-270 ms here: every command would pay it at the top
        from mitsuba_shade.raster.api import check_frame_memory

        width, height = (int(v) for v in scene.sensors()[0].film().crop_size())
        check_frame_memory(width, height, 1)
    with ProgressBar("animate", unit="frame") as progress:
        pngs = animate.render_animation(scene, outdir, settings, todo, progress=progress, replace=replace)
    skipped = args.frames - len(todo)
    print(f"wrote {len(todo)} frame(s) to {outdir}" + (f" (kept {skipped} finished)" if skipped else ""))
    if video is not None:
        animate.write_video(video, animate.read_png_frames(pngs), fps=args.fps, force=replace)
        print(f"wrote {video}")
    if args.strip is not None:
        chosen = animate.strip_indices(args.frames, args.strip_frames)
        times = animate.frame_times(args.frames, args.t0, args.t1)
        images = []
        for k in chosen:  # from the linear EXR frames, denoised as their PNGs were
            if settings.denoise:
                animate.set_shutter(scene, times[k], args.shutter)
            images.append(animate.display_image(scene, io.read_image(animate.frame_paths(outdir, k)[0]), settings))
        io.write_image(args.strip, animate.frame_strip(images, [times[k] for k in chosen]), force=replace,
                       view=view)
        print(f"wrote {args.strip} (frames {', '.join(map(str, chosen))})")
    return 0
