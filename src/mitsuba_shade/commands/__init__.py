"""The subcommands of ``mitsuba-shade``, one module each.

Each module ``mitsuba_shade.commands.NAME`` defines

* ``HELP`` (one line for the command list) and ``DESCRIPTION`` (its ``--help``),
  optionally ``FORMATTER`` (an argparse help formatter class),
* ``add_arguments(parser)``: its options, built from the shared ones in
  :mod:`mitsuba_shade.commands._common`,
* ``run(args) -> int``: the exit status. Errors a user can fix raise
  :class:`mitsuba_shade.errors.InputError` (or a plugin's ``ParameterError``)
  *before* any work; :func:`mitsuba_shade.cli.main` prints them as one line.
* optionally ``FLAGS``: ``{library name: flag}`` for the library's option names
  that are not the ``dest`` of one of its options. A library error names a
  parameter (:class:`mitsuba_shade.errors.OptionError`); ``main`` writes it
  with this command's flags (:func:`~mitsuba_shade.commands._common.option_flags`),
  so flag names appear only in this package.

Every command module is imported to build the parser, so what one imports at
module level every command pays: a command module imports ``_common``,
:mod:`mitsuba_shade.io` and light modules at the top (Mitsuba comes with the
package, io with every command) and its heavy library modules (the
rasterizer, ``compare.verify``, ``fit``, the viewer) inside ``run``, each with
a ``# start-up:`` comment giving the time measured with ``python -X importtime``.
Only the chosen command's options are built (the raster options import the
rasterizer for their choices), so a command pays for nothing it does not use.
Adding a command: a module here and its name in :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib

from mitsuba_shade import __version__
from mitsuba_shade.commands._common import PROG, OneLineParser, option_flags

#: Subcommand modules, in the order of the help text.
COMMANDS = ("render", "demo", "lobes", "raster", "verify", "regress", "figures", "report",
            "merl", "rgl", "fit", "animate", "fit-image", "view", "lab")


def command_module(name: str):
    return importlib.import_module(f"mitsuba_shade.commands.{name.replace('-', '_')}")  # fit-image -> fit_image


def chosen_command(argv) -> str | None:
    """The subcommand named in ``argv`` (the first argument not starting with '-'), if it is one."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in COMMANDS else None


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The argument parser; with ``argv``, only the named command's options are built (none for
    ``--help``, ``--version`` or an unknown command: the top-level help lists commands, not their options)."""
    only = chosen_command(argv) if argv is not None else None
    parser = OneLineParser(
        prog=PROG,
        description="Classic shading models as Mitsuba 3 BSDF plugins, a companion rasterizer, and checks.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = command_module(name)
        sub = subparsers.add_parser(name, help=module.HELP, description=module.DESCRIPTION,
                                    formatter_class=getattr(module, "FORMATTER", argparse.HelpFormatter))
        if argv is None or only == name:
            module.add_arguments(sub)
        sub.set_defaults(run=module.run, _flags=option_flags(sub, getattr(module, "FLAGS", None)))
    return parser
