"""``mitsuba-shade lab``: the shading lab in the browser (a local Bokeh server)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.commands._common import (add_server_arguments, add_variant_argument, bounded_int, check_variant,
                                            serve_until_stopped, use_variant)

HELP = "shading lab in the browser: one object at flat/Gouraud/Phong x classic/toon/bsdf, live"
DESCRIPTION = (
    "Start a local web server with the shading lab and open it in the browser.\n"
    "The page shows one object rasterized at flat, Gouraud and Phong frequency times the classic,\n"
    "toon and bsdf models, nine panels updating together, with controls for the tessellation,\n"
    "the light (drag it on any panel), kd, ks, exponent, the toon bands / smooth / highlight and\n"
    "every parameter of the object's BSDF (from its plugin declaration); overlays (wireframe,\n"
    "face or vertex normals, the difference to Phong frequency); a draggable scanline with the\n"
    "intensity profile of each frequency (the Mach bands) beside a Chevreul staircase; and, on\n"
    "demand, a progressive path-traced panel (Mitsuba) with its difference to the rasterizer.\n"
    "The default object is an icosphere with the phong plugin; a scene (.xml: its shapes and the\n"
    "first shape's BSDF) or a mesh (.ply, .obj) replaces it.\n"
    "The server binds 127.0.0.1 unless --host says otherwise, reads no file but the one named, and\n"
    "answers only requests whose Host (and Origin) is the bound address, localhost or 127.0.0.1\n"
    "with its port, or a name given with --allow-websocket-origin. Ctrl-C stops it.\n"
    "  mitsuba-shade lab\n"
    "  mitsuba-shade lab scenes/phong_vs_roughplastic.xml --port 8080 --no-browser\n"
    "  mitsuba-shade lab bunny.ply --size 256")
FORMATTER = argparse.RawDescriptionHelpFormatter


def add_arguments(parser) -> None:
    from mitsuba_shade.lab.state import DEFAULT_SIZE, SIZE_RANGE  # start-up: 60-150 ms here; only lab's options

    parser.add_argument("object", nargs="?", metavar="SCENE.xml | MESH.ply | MESH.obj",
                        help="the object (default: an icosphere with the phong plugin)")
    add_server_arguments(parser)
    parser.add_argument("--size", type=bounded_int(*SIZE_RANGE), default=DEFAULT_SIZE,
                        help=f"pixels of a panel's side (default {DEFAULT_SIZE})")
    add_variant_argument(parser)


def run(args) -> int:
    if args.object is not None:
        path = Path(args.object)
        if not path.is_file():
            raise io.InputError(f"'{path}' is not a file")
        if path.suffix.lower() not in (".xml", ".ply", ".obj"):
            raise io.InputError(f"'{path}': give a scene (.xml) or a mesh (.ply, .obj)")
    try:
        import bokeh  # noqa: F401  optional: the `view` extra, checked before any work
    except ImportError:
        raise io.InputError("the lab needs Bokeh: .venv/bin/python -m pip install -e '.[view]'") from None
    check_variant(args.variant, jit_only="rgb")
    use_variant(args.variant, jit_only="rgb")  # the panels are rasterized with Dr.Jit
    from mitsuba_shade.lab import state  # start-up: 60-150 ms here: every command would pay it at the top

    source = state.read_object(args.object) if args.object is not None else None
    state.Lab(source, args.size)  # the object loads and renders (one-line error otherwise) before the server starts
    return serve(source, args.size, args.host, args.port, not args.no_browser, extra_hosts=args.allow_hosts)


def serve(source, size: int, host: str, port: int, open_browser: bool, echo=print, extra_hosts=()) -> int:
    """Run the server until SIGINT or SIGTERM, then stop it cleanly (exit status 0)."""
    # optional: the Bokeh app comes with bokeh, the `view` extra
    from mitsuba_shade.lab import app

    def make_server(loop):
        return app.make_server(source, size, host, port, io_loop=loop, extra_hosts=extra_hosts)

    return serve_until_stopped("lab", make_server, host, port, open_browser, echo)
