"""The ``mitsuba-shade`` command: the entry point.

The subcommands live in :mod:`mitsuba_shade.commands` (one module each, the
shared options in ``commands/_common.py``, the output policy in
:mod:`mitsuba_shade.io`). :func:`main` parses the command line and turns every
error a user can fix (bad option, bad scene, bad parameter, no LLVM, no GPU,
unwritable or existing output, a render too large for memory) into one line
``mitsuba-shade: error: ...`` on stderr and exit status 2, never a traceback.

Ctrl-C is handled here, once for every command: ``mitsuba-shade: interrupted``
and exit status 130, also when Dr.Jit re-raised the interrupt as a
``RuntimeError`` (see :func:`mitsuba_shade.io.interrupt_of`). What a command
had finished (frames, a fit's best iterate, atomically written files) stays.
"""

from __future__ import annotations

import os
import sys

from mitsuba_shade.commands import build_parser as build
from mitsuba_shade.commands import chosen_command
from mitsuba_shade.commands._common import one_line, usage_hint
from mitsuba_shade.errors import InputError, LLVMUnavailableError, OptionError, ParameterError, UsageError
from mitsuba_shade.io import interrupt_of

#: Set to 1 to get the traceback of an unexpected error instead of its one-line summary.
DEBUG_ENV = "MITSUBA_SHADE_DEBUG"


def build_parser(argv=None):
    return build(argv)


def _error(message: str, status: int = 2) -> int:
    print(f"mitsuba-shade: error: {message}", file=sys.stderr, flush=True)
    return status


#: The exit status of a run stopped by Ctrl-C (128 + SIGINT), as shells report it.
INTERRUPTED = 130


def _interrupted() -> int:
    print("mitsuba-shade: interrupted", file=sys.stderr, flush=True)
    return INTERRUPTED


def main(argv=None) -> int:
    """Run ``mitsuba-shade ARGV`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser(argv).parse_args(argv)
    except UsageError as exc:
        return _error(usage_hint(exc, chosen_command(argv)))
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    except KeyboardInterrupt:
        return _interrupted()
    try:
        return args.run(args)
    except KeyboardInterrupt:
        return _interrupted()
    except Exception as exc:
        return _failed(exc, getattr(args, "_flags", {}))


def _failed(exc: Exception, flags: dict | None = None) -> int:
    """One line on stderr for an exception out of a command; returns the exit status.

    An ``OptionError`` names a library parameter: ``flags`` (the command's, name -> flag) writes it as its flag.
    """
    if interrupt_of(exc) is not None:  # Ctrl-C that Dr.Jit re-raised as a RuntimeError
        return _interrupted()
    if isinstance(exc, OptionError):
        exc = InputError(exc.text(flags or {}))
    if isinstance(exc, (InputError, ParameterError, LLVMUnavailableError)):
        return _error(one_line(exc))
    if isinstance(exc, OSError):  # e.g. the disk filled up while writing
        return _error(f"{exc.strerror or one_line(exc)}: '{exc.filename}'" if exc.filename else one_line(exc))
    if os.environ.get(DEBUG_ENV):  # a bug: still one line, the traceback on request
        raise exc
    return _error(f"unexpected {type(exc).__name__}: {one_line(exc)} "
                  f"(a bug: please report it; {DEBUG_ENV}=1 shows the traceback)", status=1)


if __name__ == "__main__":
    sys.exit(main())
