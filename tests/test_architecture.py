"""Architecture: command-line flag names live only in ``commands/``.

A library function is called from Python as well as from the command line, and
several commands call the same function under different flags (``io.check_output``
serves ``-o`` of ``render`` and ``--json`` of ``fit``). So a library message names
its *parameter* (``defines``, ``force``, ``keys``) through
:class:`mitsuba_shade.errors.OptionError`, and the command line maps that name to
its flag. The check below reads every string literal of every library module
(docstrings and f-string parts included, with ``ast``) and fails on any that
contains a flag of any subcommand as a word.

Bug it catches: a library message that says ``--force`` or ``-D`` (wrong for a
Python caller, and wrong for a command whose flag has another name).
"""

from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

import pytest

from mitsuba_shade.commands import build_parser

SRC = Path(__file__).resolve().parents[1] / "src" / "mitsuba_shade"

#: Library modules that still name flags, because another change is editing them now. Each entry is
#: (module, flags it may still name): a new flag in one of them still fails. The lead empties this after
#: merging those changes; an entry that is no longer needed fails ``test_allowlist_is_not_stale``.
ALLOWED = {
    # busy: raster/ (the rasterizer's speed and shading-model work)
    "raster/api.py": {"--ssaa"},
    # busy: the verification battery from the declarations
    "compare/verify.py": {"--reference"},
    # busy: the RGL file work
    "rgl.py": {"--variant"},
    # busy: the scene/mesh checks
    "meshcheck.py": {"-D"},
    # busy: the spec parser
    "spec.py": {"--model"},
    # busy: the viewer
    "view/app.py": {"--data"},
    "view/params.py": {"--data"},
    # not part of this change (no one assigned yet): the LLVM probe and the server's host check
    "_llvm.py": {"--variant"},
    "server_guard.py": {"--host", "--allow-websocket-origin"},
}


def command_flags() -> set[str]:
    """Every option string of every subcommand (``--force``, ``-o``, ``-D`` ...), from the real parser."""
    flags = set()
    for action in build_parser()._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                for option in sub._actions:
                    flags.update(option.option_strings)
    return flags


def flag_pattern(flags) -> re.Pattern:
    """A flag as a word: not inside a word or a longer flag (``2-D``, ``--forced``, ``---force`` do not match)."""
    names = sorted(flags, key=len, reverse=True)
    return re.compile(r"(?<![\w-])(" + "|".join(map(re.escape, names)) + r")(?![\w-])")


def flags_in(path: Path, pattern: re.Pattern) -> list[tuple[int, str, str]]:
    """(line, flag, excerpt) of each flag in a string literal of ``path`` (f-string parts are literals too)."""
    hits = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            for match in pattern.finditer(node.value):
                excerpt = node.value[max(0, match.start() - 30):match.end() + 30].replace("\n", " ")
                hits.append((node.lineno, match.group(1), excerpt))
    return hits


def library_modules():
    """Every module of the package except the command layer (``commands/``); the plugins live outside ``src/``."""
    return sorted(p for p in SRC.rglob("*.py") if p.relative_to(SRC).parts[0] != "commands")


@pytest.fixture(scope="module")
def pattern():
    return flag_pattern(command_flags())


def test_the_flags_are_collected_from_the_parser():
    """Negative control of the collection: flags every reader knows are there, and no positional names."""
    flags = command_flags()
    assert {"--force", "-o", "--output", "-D", "--variant", "--init", "--params"} <= flags
    assert not any(not f.startswith("-") for f in flags)


@pytest.mark.parametrize("text, found", [
    ("output 'x' exists; pass --force to overwrite it", ["--force"]),
    ("-D expects name=value", ["-D"]),
    ("write it with -o out.exr or -o/--output", ["-o", "-o", "--output"]),
    ("f(x)--force", ["--force"]),  # ')' is not part of a word
    # false positives the matcher must not report
    ("a 2-D array, an x-o axis, a multi-output node", []),
    ("--forced and --outputs are not flags; ---force neither", []),
    ("a -- b, 'x--y', and the em dash", []),
])
def test_the_matcher_finds_flags_as_words_only(pattern, text, found):
    """Bug caught: a matcher that reports '-D' inside '2-D' (false alarm) or misses '-o/--output'."""
    assert [m.group(1) for m in pattern.finditer(text)] == found


def test_the_check_sees_flags_where_they_belong(pattern):
    """Negative control on real code: the command modules do name flags, and the scanner finds them."""
    hits = [flag for path in (SRC / "commands").glob("*.py") for _, flag, _ in flags_in(path, pattern)]
    assert {"--force", "-D", "--output"} <= set(hits)


def test_library_messages_name_parameters_not_flags(pattern):
    """Bug caught: a library module (not ``commands/``) whose strings name a command-line flag."""
    found = []
    for path in library_modules():
        module = path.relative_to(SRC).as_posix()
        allowed = ALLOWED.get(module, set())
        found += [f"{module}:{line}: {flag}  ...{excerpt}..." for line, flag, excerpt in flags_in(path, pattern)
                  if flag not in allowed]
    assert not found, ("library strings that name command-line flags (name the parameter, raise "
                       "mitsuba_shade.errors.OptionError, and let the command map it):\n" + "\n".join(found))


def test_allowlist_is_not_stale(pattern):
    """An allowlisted flag that the module no longer names is removed from :data:`ALLOWED`."""
    stale = []
    for module, allowed in ALLOWED.items():
        path = SRC / module
        named = {flag for _, flag, _ in flags_in(path, pattern)} if path.exists() else set()
        stale += [f"{module}: {flag}" for flag in sorted(allowed - named)]
    assert not stale, "remove from ALLOWED (no longer named there): " + ", ".join(stale)


def test_a_library_error_names_the_parameter_and_the_command_its_flag(tmp_path, capsys):
    """Bug caught: the mapping lost (the command line prints 'defines: ...', which names no flag), or the
    library speaking in flags again ('-D expects ...' from a Python call)."""
    from mitsuba_shade import io
    from mitsuba_shade.cli import main
    from mitsuba_shade.errors import OptionError

    with pytest.raises(OptionError, match=r"^defines: expects name=value"):
        io.parse_defines(["alpha"])
    existing = tmp_path / "x.exr"
    existing.write_bytes(b"keep")
    with pytest.raises(OptionError, match=r"exists; pass force=True to overwrite it$"):
        io.check_output(existing)
    scene = Path(__file__).resolve().parents[1] / "scenes" / "cooktorrance.xml"
    assert main(["render", str(scene), "-o", str(tmp_path / "y.exr"), "-D", "alpha"]) == 2
    assert "error: -D: expects name=value" in capsys.readouterr().err
    assert main(["render", str(scene), "-o", str(existing)]) == 2
    assert f"output '{existing}' exists; pass --force to overwrite it" in capsys.readouterr().err
    assert existing.read_bytes() == b"keep"
