"""A user's BSDF plugin files (the commands' ``load`` option, ``FILE.py``): checked before any work, then run in a variant.

One mechanism for every command that takes a ``load`` option (``verify``, ``rgl
tabulate``): :func:`check_files` refuses a bad file before any work, and
:func:`run_files` executes each file in the active Mitsuba variant, where it
registers its BSDFs.

A file registers a BSDF in one of two ways:

* it calls ``mi.register_bsdf(name, factory)`` itself, or
* it defines a module-level ``DECLARATION`` (a
  :class:`mitsuba_shade.declaration.Declaration`) whose ``class_name`` is a
  class of the file: that class is registered under the declaration's
  ``name`` (a file that also registers it itself is left as it is: the
  registration below is the same one).

Since Mitsuba registers plugins per variant, a command that works in
several variants runs the file once in each (while that variant is active);
a file that switches the variant itself is refused.
"""

from __future__ import annotations

import runpy
import sys
import traceback
from pathlib import Path

import mitsuba as mi

from mitsuba_shade.errors import OptionError

#: The ``__name__`` a user's file runs under (not ``"__main__"``: its script part does not run).
RUN_NAME = "__mitsuba_shade_load__"


def check_files(paths) -> list[Path]:
    """The resolved paths of ``paths`` (the ``load`` option's values), after refusing a missing, non-``.py``,
    unreadable or not-Python file, before any work (an :class:`~mitsuba_shade.io.InputError` naming it)."""
    files = []
    for text in paths or ():
        path = Path(text)
        if path.suffix != ".py":
            raise OptionError("load", f"'{text}': expected a Python file (.py) that calls mi.register_bsdf "
                             "or defines a DECLARATION")
        if not path.is_file():
            raise OptionError("load", f"'{text}' {'is not a file' if path.exists() else 'does not exist'}")
        try:
            compile(path.read_text(), str(path), "exec")
        except (OSError, UnicodeDecodeError) as exc:
            raise OptionError("load", f"'{text}': cannot read it: {exc}") from None
        except SyntaxError as exc:
            raise OptionError("load", f"'{text}': syntax error at line {exc.lineno}: {exc.msg}") from None
        files.append(path.resolve())
    return files


def run_files(files) -> None:
    """Execute each of ``files`` (from :func:`check_files`) in the active variant; it registers its BSDFs there.

    The file runs as a script would, under the name :data:`RUN_NAME`, with
    its own folder on ``sys.path`` while it runs, so it may import its
    neighbours. An exception in it (one line: its type, message and the
    file's line), or a file that changes the variant, is an
    :class:`~mitsuba_shade.io.InputError`. Ctrl-C passes through.
    """
    for path in files:
        path = Path(path)
        variant = mi.variant()
        sys.path.insert(0, str(path.parent))
        try:
            namespace = runpy.run_path(str(path), run_name=RUN_NAME)
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == str(path)]
            where = f" (line {frames[-1].lineno})" if frames else ""
            text = str(exc).strip().splitlines()
            raise OptionError("load", f"'{path}' failed in variant {variant}{where}: "
                             f"{type(exc).__name__}: {text[-1] if text else ''}") from None
        finally:
            sys.path.remove(str(path.parent))
        if mi.variant() != variant:
            mi.set_variant(variant)
            raise OptionError("load", f"'{path}' switched the variant to another one; remove its mi.set_variant call "
                             "(the file is run once in each variant a command uses)")
        _register_declared(path, namespace)


def _register_declared(path: Path, namespace: dict) -> None:
    """Register the class a file's ``DECLARATION`` names, under the declared name."""
    declaration = namespace.get("DECLARATION")
    if declaration is None or getattr(declaration, "kind", "bsdf") != "bsdf":
        return
    name, class_name = getattr(declaration, "name", None), getattr(declaration, "class_name", None)
    if not name or not class_name:
        return
    cls = namespace.get(class_name)
    if not isinstance(cls, type):
        raise OptionError("load", f"'{path}': its DECLARATION names class '{class_name}', which the file does not "
                         "define")
    mi.register_bsdf(name, lambda props: cls(props))


__all__ = ["RUN_NAME", "check_files", "run_files"]
