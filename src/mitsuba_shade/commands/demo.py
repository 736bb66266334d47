"""``mitsuba-shade demo``: render every demo scene, rasterize it, plot the demo's lobes."""

from __future__ import annotations

import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mitsuba as mi

from mitsuba_shade import denoise, io
from mitsuba_shade.commands._common import (MAX_UINT32, ProgressBar, add_force_argument, add_picture_arguments,
                                            add_variant_argument, bounded_int, default_output_path,
                                            picture_settings, use_variant)

HELP = "render every demo scene and write the pictures"
DESCRIPTION = ("Path-trace each scene in SCENES (default: ./scenes) to OUT as EXR and PNG, rasterize it (flat, "
               "Gouraud, Phong x classic, Phong x toon, Phong x bsdf) into SCENE.raster.png, animate each scene "
               "with time-varying appearance (a 'timevarying' texture) over t in [0, 1] into SCENE.gif, and compare "
               "the lobes of the demo scenes' materials (lobes_NAME.png, .metrics.json, .csv).")

#: The rasterizer's panels of each demo scene, left to right: the three
#: frequencies of the classic formula, toon bands, then the scene's own BSDFs per fragment.
DEMO_RASTER_PANELS = [("flat", "classic"), ("gouraud", "classic"), ("phong", "classic"), ("phong", "toon"),
                      ("phong", "bsdf")]
#: The icosphere subdivision of the spheres in the demo's raster strips: 320 triangles, coarse enough
#: that the facets of flat shading and the polygonal, dimmed highlights of Gouraud shading show beside
#: Phong's. The strips draw ``sphere`` shapes, and the scenes' stand-in unit spheres (the 5120-triangle
#: ``meshes/icosphere4.ply``, in scenes that use no other icosphere), at this subdivision
#: (:func:`_raster_scene`); scenes that compare icosphere levels (shading_comparison) keep their meshes.
DEMO_RASTER_SUBDIVISIONS = 2
#: The mesh file the demo scenes use as a smooth unit sphere (trimesh's icosphere, radius 1, at the origin).
DEMO_SPHERE_MESH = "meshes/icosphere4.ply"
#: The animation of each time-varying demo scene: frames over t in [0, 1], the scene's $res_x x $res_y (every
#: demo scene takes them), and a quarter of the still's samples per pixel; a GIF at DEMO_ANIMATION_FPS.
DEMO_ANIMATION_FRAMES = 12
DEMO_ANIMATION_RESOLUTION = (160, 90)
DEMO_ANIMATION_FPS = 6.0
#: How the demo lights its path-traced stills and animations where a scene offers it (declares these
#: ``$`` parameters): the studio environment (softboxes over a gradient) beside the scene's point light,
#: so metals reflect shapes while the toon and Phong rows keep the light their bands and highlights come
#: from. The rasterizer panels use the scene's own lights (point + constant: all it reads).
DEMO_LIGHTING = {"environment": "studio"}
#: What the animated scenes add: the studio alone (key light off), since the point light's caustics
#: through polished copper onto the diffuse floor are the copper animation's fireflies.
DEMO_ANIMATED_LIGHTING = {"key": "0"}


def _lobe_outputs(scenes_dir: Path, out: Path) -> list:
    """The lobe comparisons' outputs, or none when the folder lacks a scene they read their materials from."""
    # start-up: compare.lobes (matplotlib) is heavy; demo imports it at its top
    from mitsuba_shade import demo
    from mitsuba_shade.compare import lobes

    if not all((scenes_dir / scene).is_file() for _, _, scene, _ in demo.DEMO_COMPARISONS):
        return []
    outputs = []
    for name, *_ in demo.DEMO_COMPARISONS:
        figure = out / f"lobes_{name}.png"
        outputs += [figure, lobes.metrics_path(figure), out / f"lobes_{name}.csv"]
    return outputs


def add_arguments(parser) -> None:
    parser.add_argument("--scenes", default="scenes", help="folder of XML scenes (default: ./scenes)")
    default = default_output_path("demo")
    parser.add_argument("-o", "--output", default=str(default), help=f"output folder (default: {default})")
    parser.add_argument("--spp", type=bounded_int(1, MAX_UINT32), default=64, help="samples per pixel (default: 64)")
    add_picture_arguments(parser, denoise=True)
    add_variant_argument(parser)
    add_force_argument(parser, "existing pictures")


def run(args) -> int:
    view = picture_settings(args)  # OpenColorIO and (with --denoise, the default) pyoidn, before any work
    folder = Path(args.scenes)
    if not folder.is_dir():
        raise io.InputError(f"--scenes '{folder}' {'is not a folder' if folder.exists() else 'does not exist'}; "
                            "give the folder of the demo's XML scenes")
    scenes = sorted(folder.glob("*.xml"))
    if not scenes:
        raise io.InputError(f"no .xml scenes in '{args.scenes}'")
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise io.InputError(f"demo output folder '{out}' is a file; give a folder (it is created if missing)")
    targets = [(s, out / f"{s.stem}.exr", out / f"{s.stem}.png", out / f"{s.stem}.raster.png") for s in scenes]
    for _, *outputs in targets:  # refuse before rendering anything
        for path in outputs:
            io.check_output(path, args.force)
    animated = _animated_scenes(scenes)
    for scene_path in animated:
        io.check_output(out / f"{scene_path.stem}.gif", args.force, extensions=(".gif",))
    lobe_outputs = _lobe_outputs(folder, out)
    for path in lobe_outputs:
        io.check_output(path, args.force, extensions=(path.suffix,))
    use_variant(args.variant)
    if lobe_outputs:  # a scene without a material the lobe comparisons need: refused before rendering
        from mitsuba_shade import demo  # start-up: imports compare.lobes (matplotlib), a heavy module

        demo.demo_comparison_materials(folder)
    loaded = [(io.load_scene(scene_path, demo_lighting(scene_path)), scene_path, *outputs)
              for scene_path, *outputs in targets]
    for scene, *_ in loaded:  # every memory estimate before the first render
        io.pass_size(scene, args.spp)
    for scene, scene_path, exr, png, raster_png in loaded:
        sensor = None
        if args.denoise:  # OIDN needs uncorrelated pixel noise: a box-filtered film (the EXR is that raw estimate)
            sensor = denoise.picture_sensor(scene)
        with ProgressBar(scene_path.stem) as progress:
            image = io.render(scene, spp=args.spp, progress=progress, sensor=sensor)
        io.write_image(exr, image, force=args.force)  # the raw estimate: never denoised
        if args.denoise:
            image = denoise.denoise_render(scene, image, sensor=sensor)
        io.write_image(png, image, force=args.force, view=view)
        print(f"wrote {exr} and {png}")
        lit = demo_lighting(scene_path)
        raster_scene = io.load_scene(scene_path) if lit else scene  # the rasterizer reads the scene's own lights
        io.write_image(raster_png, _demo_raster_row(_raster_scene(scene_path, raster_scene)), force=args.force,
                       view=view)
        print(f"wrote {raster_png} (rasterized: {', '.join(f'{s} x {m}' for s, m in DEMO_RASTER_PANELS)})")
    for scene_path in animated:
        _demo_animation(scene_path, out / f"{scene_path.stem}.gif", max(1, args.spp // 4), args.force, view,
                        args.denoise)
    if lobe_outputs:
        _demo_lobe_figures(folder, out, args.force)
    return 0


def _animated_scenes(scenes) -> list:
    """The scene files among ``scenes`` whose appearance changes with time: a ``<texture type="timevarying">``
    anywhere in them. A file that is not well-formed XML counts as not animated (loading it reports the error)."""

    def animated(path) -> bool:
        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError):
            return False
        return any(element.get("type") == "timevarying" for element in root.iter("texture"))

    return [path for path in scenes if animated(path)]


def demo_lighting(scene_path: Path) -> dict:
    """:data:`DEMO_LIGHTING` (and for a time-varying scene :data:`DEMO_ANIMATED_LIGHTING`) if the scene
    declares all those parameters (``<default name=...>``), else ``{}``."""
    lighting = {**DEMO_LIGHTING, **(DEMO_ANIMATED_LIGHTING if _animated_scenes([scene_path]) else {})}
    try:
        names = {d.get("name") for d in ET.parse(scene_path).getroot().iter("default")}
    except (ET.ParseError, OSError):
        return {}
    return lighting if set(lighting) <= names else {}


def _demo_animation(scene_path: Path, gif: Path, spp: int, force: bool, view=None, denoised: bool = False) -> None:
    """Path-trace :data:`DEMO_ANIMATION_FRAMES` frames of the scene over t in [0, 1] into an animated GIF.

    Skipped, with a note, without the optional imageio (the `anim` extra), as the lobe figures are without
    matplotlib.
    """
    try:
        import imageio  # noqa: F401  (optional: the `anim` extra)
    except ImportError:
        print(f"skipped {gif}: imageio is not installed (pip install 'mitsuba-shade[anim]')", file=sys.stderr)
        return
    from mitsuba_shade import animate  # start-up: 5-30 ms, paid only when a scene is animated

    width, height = DEMO_ANIMATION_RESOLUTION
    scene = io.load_scene(scene_path, {"res_x": width, "res_y": height, **demo_lighting(scene_path)})
    times = animate.frame_times(DEMO_ANIMATION_FRAMES)
    frames = []
    with ProgressBar(f"{scene_path.stem} (animation)", unit="frames") as progress:
        for k, time in enumerate(times):
            image = animate.render_frame(scene, time, spp=spp, denoised=denoised)  # one seed: still noise
            if denoised:
                    image = denoise.denoise_render(scene, image)
            frames.append(animate.display8(image, view))
            progress(k + 1, len(times))
    animate.write_video(gif, frames, fps=DEMO_ANIMATION_FPS, force=force)
    print(f"wrote {gif} ({len(frames)} frames over t in [0, 1], {width}x{height}, {spp} spp)")


def _raster_scene(scene_path: Path, scene):
    """The scene the raster strip draws: ``scene`` itself, or where its only icosphere mesh is
    :data:`DEMO_SPHERE_MESH`, the same file read with each such ``<shape type="ply">`` as the
    ``<shape type="sphere">`` it stands for (same transform and BSDF), which the strip tessellates at
    :data:`DEMO_RASTER_SUBDIVISIONS`. The scene file is not changed."""
    text = scene_path.read_text()
    meshes = set(re.findall(r"meshes/icosphere\d+\.ply", text))
    if meshes != {DEMO_SPHERE_MESH}:
        return scene
    root = ET.fromstring(text)
    for shape in root.iter("shape"):
        filename = [c for c in shape if c.tag == "string" and c.get("name") == "filename"]
        if shape.get("type") == "ply" and filename and filename[0].get("value") == DEMO_SPHERE_MESH:
            shape.set("type", "sphere")
            shape.remove(filename[0])
    for element in root.iter("string"):  # the other files (meshes, textures) relative to the scene's folder
        value = element.get("value", "")
        if element.get("name") == "filename" and value and not Path(value).is_absolute():
            element.set("value", str((scene_path.parent / value).resolve()))
    for element in root.iter("include"):  # included XML (the environments) too
        value = element.get("filename", "")
        if value and not Path(value).is_absolute():
            element.set("filename", str((scene_path.parent / value).resolve()))
    return mi.load_string(ET.tostring(root, encoding="unicode"))


def _demo_raster_row(scene):
    """The scene rasterized once per :data:`DEMO_RASTER_PANELS` entry (spheres at
    :data:`DEMO_RASTER_SUBDIVISIONS`), each panel labelled ``frequency × model`` (:mod:`mitsuba_shade.raster.strip`)."""
    # start-up: the rasterizer (~170 ms) must not load with the parser (tests/test_architecture.py)
    from mitsuba_shade import raster
    from mitsuba_shade.raster import strip
    from mitsuba_shade.raster.scene import from_mitsuba

    raster_scene = from_mitsuba(scene, DEMO_RASTER_SUBDIVISIONS)
    renderer = raster.Renderer(raster_scene)
    panels = [renderer.render(shading, model) for shading, model in DEMO_RASTER_PANELS]
    objects = strip.object_labels(raster_scene)  # the shading comparison's spheres: their subdivision
    for panel in panels:
        strip.draw_object_labels(panel, objects)
    labels = [strip.panel_label(shading, model, renderer.uses_fitted_phong(model))
              for shading, model in DEMO_RASTER_PANELS]
    return strip.labelled_strip(panels, labels)


def _demo_lobe_figures(scenes_dir: Path, out: Path, force: bool) -> None:
    """The ready-made lobe comparisons, each material read from its scene file (``demo.demo_comparisons``)."""
    try:
        import matplotlib  # noqa: F401  (optional: the `plot` extra)
    except ImportError:
        print("skipped the lobe figures: matplotlib is not installed (pip install 'mitsuba-shade[plot]')",
              file=sys.stderr)
        return
    from mitsuba_shade import demo  # start-up: imports compare.lobes (matplotlib), a heavy module

    for comparison in demo.demo_comparisons(scenes_dir, out, force, echo=print):
        print(f"wrote {comparison.figure}, {comparison.metrics_json} and {comparison.csv}")
