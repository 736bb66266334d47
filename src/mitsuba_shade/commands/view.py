"""``mitsuba-shade view``: an interactive BRDF viewer in the browser (a local Bokeh server)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.commands._common import (add_server_arguments, add_variant_argument, check_variant,
                                            serve_until_stopped, use_variant)

HELP = "interactive BRDF viewer in the browser: live polar plot, lit sphere, slice, albedo, 3D lobe"
DESCRIPTION = (
    "Start a local web server with an interactive BRDF viewer and open it in the browser.\n"
    "The page compares one to four BSDFs (the plugins and Mitsuba's built-ins), with a control\n"
    "for each parameter, the incident angles, and live views: the polar plot in the plane of\n"
    "incidence (linear or log) with the differences, the 3D lobe, the theta_h/theta_d slice, the\n"
    "directional albedo, a lit sphere (click or drag to move the light) and the relative L2\n"
    "metric; exports as PNG (each plot's save tool), CSV and an XML <bsdf> snippet.\n"
    "Each BSDF is TYPE:name=value,... or FILE.xml / FILE.json, as for 'lobes'.\n"
    "The server binds 127.0.0.1 unless --host says otherwise, and reads no file but those named\n"
    "on the command line and those inside a --data folder. It answers only requests whose Host\n"
    "(and Origin) is the bound address, localhost or 127.0.0.1 with its port, or a name given with\n"
    "--allow-websocket-origin: another web site cannot reach it (DNS rebinding). Ctrl-C stops it.\n"
    "  mitsuba-shade view phong:exponent=30 roughplastic:alpha=0.25\n"
    "  mitsuba-shade view merl:filename=data/gold.binary cooktorrance --data data   (a MERL table;\n"
    "      the page's file menu lists every .binary file in data/)\n"
    "  mitsuba-shade view measured:filename=data/gold.bsdf --data data --port 8080 --no-browser")
FORMATTER = argparse.RawDescriptionHelpFormatter
def add_arguments(parser) -> None:
    parser.add_argument("bsdfs", nargs="*", metavar="BSDF",
                        help="TYPE:name=value,... or FILE.xml or FILE.json (default: phong:exponent=30)")
    add_server_arguments(parser)
    parser.add_argument("--data", action="append", default=[], metavar="DIR",
                        help="a folder whose files the page may open (e.g. measured BRDFs); repeatable")
    add_variant_argument(parser)


def run(args) -> int:
    # start-up: compare.lobes 2-3.5 s, view.state 1-3.8 s here (bokeh, trimesh, scipy): every command would pay it at the top
    from mitsuba_shade.compare import lobes
    from mitsuba_shade.view.state import MAX_BSDFS

    if len(args.bsdfs) > MAX_BSDFS:
        raise io.InputError(f"at most {MAX_BSDFS} BSDFs (the page's slots), got {len(args.bsdfs)}")
    for folder in args.data:
        if not Path(folder).is_dir():
            raise io.InputError(f"--data '{folder}' is not a folder")
    try:
        import bokeh  # noqa: F401  optional: the `view` extra, checked before any work
    except ImportError:
        raise io.InputError("the viewer needs Bokeh: .venv/bin/python -m pip install -e '.[view]'") from None
    sources = [lobes.read_bsdf_argument(text) for text in args.bsdfs]
    check_variant(args.variant)
    use_variant(args.variant, jit_only="rgb")  # the lit sphere and the 3D lobe are rasterized with Dr.Jit
    from mitsuba_shade.view import params, state  # start-up: as lobes and view.state above

    named = [Path(s.text) for s in sources if s.kind != "spec"]
    named += [f for s in sources if s.kind in ("spec", "json") for f in params.named_files(s.content)]
    for path in named:
        if not path.is_file():
            raise io.InputError(f"file '{path}' does not exist")
    files = params.FileRule(named, args.data)
    state.Viewer(sources, files)  # every BSDF loads (one-line error otherwise) before the server starts
    return serve(sources, files, args.host, args.port, not args.no_browser, extra_hosts=args.allow_hosts)


def serve(sources, files, host: str, port: int, open_browser: bool, echo=print, extra_hosts=()) -> int:
    """Run the server until SIGINT or SIGTERM, then stop it cleanly (exit status 0). It answers only the
    hosts of :class:`mitsuba_shade.server_guard.HostGuard` (``host``, the loopback names, ``extra_hosts``)."""
    # optional: the Bokeh app comes with bokeh, the `view` extra
    from mitsuba_shade.view import app

    def make_server(loop):
        return app.make_server(sources, files, host, port, io_loop=loop, extra_hosts=extra_hosts)

    return serve_until_stopped("view", make_server, host, port, open_browser, echo)
