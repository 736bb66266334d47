"""``mitsuba-shade demo``: render every demo scene, rasterize it, plot the demo's lobes."""

from __future__ import annotations

import sys
from pathlib import Path

from mitsuba_shade.commands._common import (MAX_UINT32, ProgressBar, add_force_argument, add_variant_argument,
                                            bounded_int, use_variant)

HELP = "render every demo scene and write the pictures"
DESCRIPTION = ("Path-trace each scene in SCENES (default: ./scenes) to OUT as EXR and PNG, rasterize it (flat, "
               "Gouraud, Phong x classic, Phong x toon, Phong x bsdf) into SCENE.raster.png, and plot the lobes "
               "of the phong demo's materials.")

#: The rasterizer's panels of each demo scene, left to right: the three
#: frequencies of the classic formula, toon bands, then the scene's own BSDFs per fragment.
DEMO_RASTER_PANELS = [("flat", "classic"), ("gouraud", "classic"), ("phong", "classic"), ("phong", "toon"),
                      ("phong", "bsdf")]

LOBE_FIGURE = "lobes_phong_vs_roughplastic.png"


def add_arguments(parser) -> None:
    parser.add_argument("--scenes", default="scenes", help="folder of XML scenes (default: ./scenes)")
    parser.add_argument("-o", "--output", default="out/demo", help="output folder (default: out/demo)")
    parser.add_argument("--spp", type=bounded_int(1, MAX_UINT32), default=64, help="samples per pixel (default: 64)")
    add_variant_argument(parser)
    add_force_argument(parser, "existing pictures")


def run(args) -> int:
    from mitsuba_shade import io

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
    lobe_figure = io.check_output(out / LOBE_FIGURE, args.force)
    use_variant(args.variant)
    loaded = [(io.load_scene(scene_path), scene_path, *outputs) for scene_path, *outputs in targets]
    for scene, *_ in loaded:  # every memory estimate before the first render
        io.pass_size(scene, args.spp)
    for scene, scene_path, exr, png, raster_png in loaded:
        with ProgressBar(scene_path.stem) as progress:
            image = io.render(scene, spp=args.spp, progress=progress)
        io.write_image(exr, image, force=args.force)
        io.write_image(png, image, force=args.force)
        print(f"wrote {exr} and {png}")
        io.write_image(raster_png, _demo_raster_row(scene), force=args.force)
        print(f"wrote {raster_png} (rasterized: {', '.join(f'{s} x {m}' for s, m in DEMO_RASTER_PANELS)})")
    _demo_lobe_figure(lobe_figure, args.force)
    return 0


def _demo_raster_row(scene):
    """The scene rasterized once per :data:`DEMO_RASTER_PANELS` entry, side by side."""
    import numpy as np

    from mitsuba_shade import raster
    from mitsuba_shade.raster.scene import from_mitsuba

    renderer = raster.Renderer(from_mitsuba(scene))
    return np.concatenate([renderer.render(shading, model) for shading, model in DEMO_RASTER_PANELS], axis=1)


def _demo_lobe_figure(path: Path, force: bool) -> None:
    """The lobes of the demo scene's two materials, side by side."""
    try:
        import matplotlib  # noqa: F401  (optional: the `plot` extra)
    except ImportError:
        print("skipped the lobe figure: matplotlib is not installed (pip install 'mitsuba-shade[plot]')",
              file=sys.stderr)
        return
    import mitsuba as mi

    from mitsuba_shade import io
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
    with io.atomic_output(path, force) as tmp:
        lobes.plot_lobes(theta_o, curves, thetas, tmp)
    print(f"wrote {path}")
