"""``mitsuba-shade figures``: write the teaching figures (library: :mod:`mitsuba_shade.compare.figures`)."""

from __future__ import annotations

from pathlib import Path

from mitsuba_shade.commands._common import ProgressBar, add_force_argument, default_output_path
from mitsuba_shade.compare import figures

HELP = "write the teaching figures (Mach bands, Gouraud highlight miss, toon bands, shading grid)"
DESCRIPTION = ("Render the phenomena a shading course teaches with the rasterizer and plot them with their numbers: "
               "Mach bands on a flat-shaded sphere, the highlight peak against mesh subdivision for flat, Gouraud "
               "and Phong shading, the toon band function against the cosine, and the shading frequency x model "
               "grid. Writes mach_bands.png, gouraud_highlight.png, toon_bands.png, shading_grid.png and "
               "figures.json (captions and numbers) into OUT. Needs matplotlib (the plot extra).")


def add_arguments(parser) -> None:
    default = default_output_path("figures")
    parser.add_argument("-o", "--output", default=str(default), help=f"output folder (default: {default})")
    add_force_argument(parser, "existing figures")


def run(args) -> int:
    with ProgressBar("figures", unit="figure") as progress:
        made = figures.make_figures(Path(args.output), force=args.force, progress=progress)
    for figure in made:
        print(f"wrote {figure.path}: {figure.title}")
    print(f"wrote {Path(args.output) / figures.INDEX_FILE} (captions and numbers)")
    return 0
