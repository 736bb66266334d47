"""What every subcommand shares: the parser class, option types, the scene
options, the variant check, the progress bar and the output policy.

Importing this module is cheap (no Mitsuba, Dr.Jit, NumPy or plotting): the
commands import their heavy modules inside ``run``, so ``--help`` and the
commands that do not need them stay fast.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

import drjit as dr
import mitsuba as mi

# No start-up cost: Mitsuba comes with the package, every command runs with io (numpy), and denoise and
# tone take < 1 ms after io (measured with python -X importtime).
import mitsuba_shade
from mitsuba_shade import denoise, io, tone
from mitsuba_shade.argtypes import allowed_host, bounded_int, finite_float, host_address  # noqa: F401 (their public home)
from mitsuba_shade.errors import PROG, InputError, UsageError  # noqa: F401 (importable from here)

DEFAULT_VARIANT = "llvm_ad_rgb"
#: Mitsuba's sample counts and seeds are 32-bit unsigned integers.
MAX_UINT32 = (1 << 32) - 1


def usage_hint(error: UsageError, command: str | None = None) -> str:
    """The message of ``error`` and where to read the usage: the command's own ``--help`` where one was named."""
    prog = f"{PROG} {command}" if error.prog == PROG and command else error.prog
    return f"{error.message} (see '{prog} --help')"


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line naming the fix, not usage + error.

    ``error`` raises :class:`UsageError` instead of printing the usage and
    exiting, so ``main`` prints ``mitsuba-shade: error: ...`` like every other
    user error. Subparsers created by ``add_subparsers`` are of the same class.
    ``--help`` still prints the full help.
    """

    def error(self, message):
        raise UsageError(message, self.prog)

    def _get_values(self, action, arg_strings):
        # An empty value ('' from an unset shell variable: -o "$OUT") is refused for every argument:
        # falsy, it read as "not given" (--json '' wrote nothing, --references '' meant the
        # repository's own references, -o '' the default output), and as a path it is '.'.
        # After the option's own type, whose message about '' is the more specific one.
        values = super()._get_values(action, arg_strings)
        own = not isinstance(action, argparse._SubParsersAction)  # a subcommand's words are its parser's
        if own and action.dest not in EMPTY_ALLOWED and "" in (arg_strings or ()):
            name = "/".join(action.option_strings) or action.metavar or action.dest
            raise UsageError(f"{name} is empty; give a value" + (", or leave the option out" if action.option_strings
                                                                 else ""), self.prog)
        return values


#: The ``dest`` of the options whose value may be empty (a text, not a path or a choice).
EMPTY_ALLOWED = frozenset({"description"})


def option_flags(parser: argparse.ArgumentParser, extra: dict | None = None) -> dict:
    """The flag of each option of ``parser``, by the name a library uses for it: ``{dest: flag}``.

    A library error (:class:`mitsuba_shade.errors.OptionError`) names a keyword argument; most
    are the ``dest`` of the command's option (``defines`` is ``-D``, ``learning_rate`` is
    ``--learning-rate``), written here as the option's longest string. ``extra`` (a command's
    ``FLAGS``) adds or overrides names that differ from a ``dest`` (``keys`` is ``--params``).
    """
    flags = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):  # a command with its own subcommands (merl tabulate)
            for sub in action.choices.values():
                flags.update(option_flags(sub))
        elif action.option_strings and action.dest not in ("help", "version"):
            flags[action.dest] = max(action.option_strings, key=len)
    flags.update(extra or {})
    return flags


def add_variant_argument(parser, default=DEFAULT_VARIANT, help_text=None) -> None:
    parser.add_argument("--variant", default=default,
                        help=help_text or f"Mitsuba variant (default: {default})")


#: The port of ``view`` and ``lab`` without ``--port`` (Bokeh's own default).
DEFAULT_PORT = 5006


def add_server_arguments(parser) -> None:
    """The options of a command that starts a local web server: ``--port``, ``--host``,
    ``--allow-websocket-origin`` (``allow_hosts``) and ``--no-browser`` (see :mod:`mitsuba_shade.server_guard`)."""
    parser.add_argument("--port", type=bounded_int(0, 65535), default=DEFAULT_PORT,
                        help=f"TCP port (default {DEFAULT_PORT}; 0: any free port)")
    parser.add_argument("--host", type=host_address, default="127.0.0.1",
                        help="address (IPv4) or host name to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--allow-websocket-origin", action="append", default=[], type=allowed_host,
                        metavar="HOST[:PORT]", dest="allow_hosts",
                        help="another host name the page may be opened as (e.g. this machine's name on the "
                             "network, with --host 0.0.0.0); repeatable. Requests naming any other host "
                             "(Host or Origin header) are refused with 403")
    parser.add_argument("--no-browser", action="store_true", help="do not open a browser")


def add_force_argument(parser, what="an existing output file") -> None:
    parser.add_argument("-f", "--force", action="store_true", help=f"overwrite {what}")


#: Where commands write without ``-o``: this folder of the working folder (``demo``, ``figures``, ``report``
#: use sub-folders of it). Never the folder of an input: a scene in a repository's ``docs/`` or on a
#: read-only share must not receive files.
DEFAULT_OUTPUT_FOLDER = "out"


def default_output_path(name) -> Path:
    """The default output ``out/NAME`` (relative to the working folder) for a file or folder ``name``.

    ``name`` is reduced to its last component, so an input's folder never leaks in:
    ``default_output_path(Path("docs/scene.xml").stem + ".exr")`` is ``out/scene.exr``.
    """
    return Path(DEFAULT_OUTPUT_FOLDER) / Path(name).name


def add_scene_arguments(parser: argparse.ArgumentParser, default_suffix: str = ".exr") -> None:
    """Arguments shared by every command that reads a scene; ``default_suffix``: of the default output."""
    parser.add_argument("scene", help="Mitsuba XML scene file")
    parser.add_argument("-o", "--output",
                        help=f"output image (.exr linear or .png sRGB); default: {DEFAULT_OUTPUT_FOLDER}/"
                             f"SCENE{default_suffix} in the working folder (SCENE: the scene file's name)")
    parser.add_argument("--resolution", metavar="WxH", help="override the film resolution")
    add_variant_argument(parser)
    parser.add_argument("-D", dest="defines", action="append", default=[], metavar="name=value",
                        help="set the scene parameter $name (repeatable), as Mitsuba's own command does")
    add_force_argument(parser)


def check_variant(name: str, jit_only: bool | str = False) -> str:
    """Refuse, before any work, a variant this machine cannot run; returns ``name``.

    Catches a name Mitsuba was not built with, a ``cuda_*`` variant without a
    usable CUDA device (Dr.Jit would raise an ``ImportError`` from deep inside
    ``set_variant``), with ``jit_only`` a scalar variant, and with
    ``jit_only="rgb"`` also a mono, spectral or polarized one.
    """
    available = list(mi.variants())
    if name not in available:
        raise InputError(f"--variant '{name}' is not a variant of this Mitsuba; choose one of: {', '.join(available)}")
    if jit_only and not name.startswith(("llvm_", "cuda_")):
        raise InputError(f"this command needs a JIT variant (llvm_* or cuda_*), not '{name}'")
    if jit_only == "rgb" and not name.endswith("_ad_rgb"):
        raise InputError(f"this command needs an RGB JIT variant (llvm_ad_rgb or cuda_ad_rgb), not '{name}'")
    if name.startswith("cuda_"):
        if not dr.has_backend(dr.JitBackend.CUDA):
            cpu = "llvm_" + name[len("cuda_"):]
            raise InputError(f"--variant '{name}' needs a CUDA GPU and driver, and none is usable on this machine; "
                             f"use --variant {cpu if cpu in available else DEFAULT_VARIANT} (CPU)")
    return name


def use_variant(name: str, jit_only: bool | str = False) -> None:
    """:func:`check_variant`, then make it the active variant (with the LLVM check)."""
    check_variant(name, jit_only)
    try:
        mitsuba_shade.set_variant(name)
    except ImportError as exc:  # what Dr.Jit raises for a backend it cannot start
        raise InputError(f"cannot use --variant '{name}': {one_line(exc)}") from None


def prepare_scene(args, default_suffix=".exr", jit_only: bool | str = False):
    """Check the output, the options and the variant, then load the scene: in that order.

    ``jit_only``: the command needs an llvm_*/cuda_* variant (``"rgb"``: an RGB one), see :func:`check_variant`.

    Without ``-o`` the output is ``out/SCENE{default_suffix}`` in the working folder, never beside the scene.

    Returns ``(scene, output_path)``; nothing is rendered before every check passed.
    """
    output = (Path(args.output) if args.output is not None
              else default_output_path(Path(args.scene).stem + default_suffix))
    io.check_output(output, args.force)
    defines = io.parse_defines(args.defines)
    resolution = io.parse_resolution(args.resolution) if args.resolution is not None else None
    scene_path = io.check_scene_path(args.scene)  # before the variant switch: the cheapest checks first
    use_variant(args.variant, jit_only)
    scene = io.load_scene(scene_path, defines)
    if resolution is not None:
        io.set_film_size(scene, resolution)
    return scene, output


class ProgressBar:
    """A ``progress(done, total)`` callable for :func:`mitsuba_shade.io.render`, drawn by tqdm on stderr.

    Use it as a context manager: on success the finished bar stays; on an
    exception it is erased, so the one-line error that ``main`` prints next
    starts at the beginning of a clean line. Off when stderr is not a terminal
    (tqdm's ``disable=None``), unless ``enabled`` says otherwise.
    """

    def __init__(self, label: str, unit: str = "spp", file=None, enabled: bool | None = None):
        self.label, self.unit, self.file = label, unit, file
        self.disable = None if enabled is None else not enabled
        self._bar = None

    def __call__(self, done: int, total: int) -> None:
        if self._bar is None:
            from tqdm import tqdm  # start-up: 30-70 ms here, paid only by a command that shows a bar

            self._bar = tqdm(total=total, desc=self.label, unit=self.unit, file=self.file or sys.stderr,
                             disable=self.disable, dynamic_ncols=True, unit_scale=total >= 10_000)
        if not self._bar.update(done - self._bar.n):
            self._bar.refresh()  # a pass takes long enough: show each one, not only after tqdm's mininterval

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        if self._bar is not None:
            self._bar.leave = kind is None
            self._bar.close()
        return False


def one_line(exc: BaseException) -> str:
    """An exception's message as one line without a leading ``mitsuba-shade:`` / ``error:`` prefix."""
    text = " ".join(line.strip() for line in str(exc).strip().splitlines() if line.strip())
    for prefix in (f"{PROG}: ", "error: "):
        if text.startswith(prefix):
            text = text[len(prefix):]
    return text or type(exc).__name__


def add_picture_arguments(parser, denoise: bool | None = None) -> None:
    """``--view`` and ``--exposure`` (the PNGs' view transform, ``mitsuba_shade.tone``); with ``denoise``
    not None also ``--denoise`` / ``--no-denoise`` (OIDN on path-traced PNGs), defaulting to ``denoise``."""
    parser.add_argument("--view", choices=("aces", "standard"), default="aces",
                        help="PNG view transform (OpenColorIO studio config, sRGB display): aces = ACES 2.0 SDR "
                             "(highlights roll off), standard = un-tone-mapped sRGB (default: aces; EXRs stay linear)")
    parser.add_argument("--exposure", type=finite_float, default=0.0, metavar="STOPS",
                        help="scale the PNGs' linear image by 2^STOPS before the view transform (default: 0)")
    if denoise is not None:
        parser.add_argument("--denoise", action=argparse.BooleanOptionalAction, default=denoise,
                            help="denoise path-traced PNGs with Intel Open Image Denoise guided by albedo and "
                                 f"normal AOVs (the 'denoise' extra; EXRs stay the raw estimate; default: "
                                 f"{'on' if denoise else 'off'})")


def picture_settings(args, pngs: bool = True):
    """The ``ViewTransform`` of ``args`` (``--view``, ``--exposure``), after checking the optional packages
    the pictures need (OpenColorIO; pyoidn with ``--denoise``): a one-line error before any work.
    ``pngs`` false (the command writes no PNG): nothing is required."""
    if not pngs:
        return None
    try:
        tone.require()
        if getattr(args, "denoise", False):
            denoise.require()
        return tone.ViewTransform(args.view, args.exposure)
    except (tone.ToneError, denoise.DenoiseError) as exc:
        raise InputError(str(exc)) from None


def serve_until_stopped(command: str, make_server, host: str, port: int, open_browser: bool, echo=print) -> int:
    """Start ``make_server(io_loop)`` (a Bokeh server behind :mod:`mitsuba_shade.server_guard`), say where it
    listens and which host names it answers, and run it until SIGINT or SIGTERM; then stop it cleanly
    (exit status 0). A name that does not resolve or a port in use is one line naming --host or --port.
    Shared by ``view`` and ``lab``."""
    import socket  # start-up: ~10 ms here with its selectors, only when a server starts

    from tornado.ioloop import IOLoop  # optional: tornado comes with bokeh, the `view` extra

    loop = IOLoop.current()
    try:
        server = make_server(loop)
    except socket.gaierror as exc:  # the name does not resolve: the host is wrong, not the port
        raise io.InputError(f"cannot listen on --host '{host}' ({exc.strerror or exc}); "
                            "give an address of this machine, e.g. 127.0.0.1") from None
    except OSError as exc:
        raise io.InputError(f"cannot listen on {host}:{port} ({exc.strerror or exc}); "
                            "choose another --port (0: any free port) or --host") from None
    server.start()
    url = f"http://{host}:{server.port}/"
    from mitsuba_shade.server_guard import LOOPBACK_HOSTS  # the loopback names the guard itself allows

    where = (f"bound to {host} only: other machines cannot connect (--host to change)" if host in LOOPBACK_HOSTS
             else f"bound to {host}: other machines on the network CAN connect")
    echo(f"{PROG} {command}: serving {url} ({where}); Ctrl-C stops it", flush=True)
    echo(f"{PROG} {command}: answering only requests for {', '.join(server.guard.allowed)} "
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
    echo(f"{PROG} {command}: stopped", flush=True)
    sys.stdout.flush()
    return 0
