"""``mitsuba-shade lab``: the shading lab in the browser (a local Bokeh server)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from mitsuba_shade import io
from mitsuba_shade.commands._common import PROG, add_variant_argument, bounded_int, check_variant, use_variant
from mitsuba_shade.commands.view import DEFAULT_PORT, LOOPBACK, allowed_host, host_address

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
    parser.add_argument("--port", type=bounded_int(0, 65535), default=DEFAULT_PORT,
                        help=f"TCP port (default {DEFAULT_PORT}; 0: any free port)")
    parser.add_argument("--host", type=host_address, default="127.0.0.1",
                        help="address (IPv4) or host name to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--allow-websocket-origin", action="append", default=[], type=allowed_host,
                        metavar="HOST[:PORT]", dest="allow_hosts",
                        help="another host name the page may be opened as; repeatable. Requests naming any "
                             "other host (Host or Origin header) are refused with 403")
    parser.add_argument("--size", type=bounded_int(*SIZE_RANGE), default=DEFAULT_SIZE,
                        help=f"pixels of a panel's side (default {DEFAULT_SIZE})")
    parser.add_argument("--no-browser", action="store_true", help="do not open a browser")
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
    # optional: tornado and the Bokeh app come with bokeh, the `view` extra
    from tornado.ioloop import IOLoop

    from mitsuba_shade.lab import app

    import socket  # start-up: ~10 ms here with its selectors, only when a server starts

    loop = IOLoop.current()
    try:
        server = app.make_server(source, size, host, port, io_loop=loop, extra_hosts=extra_hosts)
    except socket.gaierror as exc:
        raise io.InputError(f"cannot listen on --host '{host}' ({exc.strerror or exc}); "
                            "give an address of this machine, e.g. 127.0.0.1") from None
    except OSError as exc:
        raise io.InputError(f"cannot listen on {host}:{port} ({exc.strerror or exc}); "
                            "choose another --port (0: any free port) or --host") from None
    server.start()
    url = f"http://{host}:{server.port}/"
    where = (f"bound to {host} only: other machines cannot connect (--host to change)" if host in LOOPBACK
             else f"bound to {host}: other machines on the network CAN connect")
    echo(f"{PROG} lab: serving {url} ({where}); Ctrl-C stops it", flush=True)
    echo(f"{PROG} lab: answering only requests for {', '.join(server.guard.allowed)} "
         "(others get 403: --allow-websocket-origin adds a name)", flush=True)

    def stop(signum, frame):
        loop.add_callback_from_signal(loop.stop)

    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    if open_browser:
        import webbrowser  # start-up: ~10 ms here, only when a browser is opened

        loop.add_callback(lambda: webbrowser.open(url))
    try:
        loop.start()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        server.stop()
    echo(f"{PROG} lab: stopped", flush=True)
    sys.stdout.flush()
    return 0
