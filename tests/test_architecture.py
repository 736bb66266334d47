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
import subprocess
import sys
from pathlib import Path

import pytest

from mitsuba_shade.commands import build_parser

SRC = Path(__file__).resolve().parents[1] / "src" / "mitsuba_shade"

#: Library modules that still name flags, because another change is editing them now. Each entry is
#: (module, flags it may still name): a new flag in one of them still fails. The lead empties this after
#: merging those changes; an entry that is no longer needed fails ``test_allowlist_is_not_stale``.
ALLOWED = {
    # busy: the viewer
    "view/app.py": {"--data"},
    "view/params.py": {"--data"},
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


# --- the import graph ------------------------------------------------------------
#
# Read with ``ast`` (nothing is imported): each ``import`` / ``from ... import`` of every module of
# ``src/`` and ``plugins/`` (installed as ``mitsuba_shade.plugins``), relative ones resolved, with
# ``from P import name`` an edge to the module ``P.name`` where that is a module, else to ``P``.
# Module-level imports run when the module is imported; function-level ones when the function runs.

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"mitsuba_shade": SRC, "mitsuba_shade.plugins": ROOT / "plugins"}


def package_modules(packages: dict) -> dict:
    """Module name -> file, for each ``{package name: folder}``."""
    modules = {}
    for package, folder in packages.items():
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join([package, *parts])] = path
    return modules


def _is_type_checking(test) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports_of(path: Path, module: str | None, modules) -> list[tuple]:
    """``(target module, name or None, line, local)`` of each import in ``path``; ``local`` is True inside a
    function. ``module`` is the file's module name (for relative imports); ``if TYPE_CHECKING:`` is skipped."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module if path.name == "__init__.py" else (module or "").rpartition(".")[0]
    found = []

    def visit(node, local):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                visit(child, True)
            elif isinstance(child, ast.If) and _is_type_checking(child.test):
                for other in child.orelse:
                    visit(ast.Module(body=[other], type_ignores=[]), local)
            elif isinstance(child, ast.Import):
                found.extend((alias.name, None, child.lineno, local) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    parts = package.split(".")
                    base = ".".join(parts[:len(parts) - child.level + 1] + ([child.module] if child.module else []))
                for alias in child.names:
                    full = f"{base}.{alias.name}"
                    found.append((full, None, child.lineno, local) if full in modules
                                 else (base, alias.name, child.lineno, local))
            else:
                visit(child, local)

    visit(tree, False)
    return found


def import_graph(packages: dict) -> dict:
    """``{module: [(target, name, line, local), ...]}`` for every module of ``packages``."""
    modules = package_modules(packages)
    return {name: imports_of(path, name, modules) for name, path in modules.items()}


def find_cycle(graph: dict) -> list | None:
    """A cycle of module-level imports among the graph's own modules, as ``[a, b, ..., a]``; None if none."""
    edges = {m: sorted({t for t, _, _, local in imports if not local and t in graph and t != m})
             for m, imports in graph.items()}
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for t in edges[m]:
            if state.get(t) == "open":
                return stack[stack.index(t):] + [t]
            if t not in state and (cycle := visit(t)):
                return cycle
        state[m] = "done"
        stack.pop()
        return None

    for m in sorted(edges):
        if m not in state and (cycle := visit(m)):
            return cycle
    return None


def command_imports(graph: dict, root: str = "mitsuba_shade") -> list[str]:
    """Imports of ``ROOT.commands`` (at any level) by a library module: not ``commands/`` itself, nor
    ``ROOT.cli``, the entry point that runs them."""
    layer = f"{root}.commands"
    return [f"{m}:{line}: imports {t}" for m, imports in graph.items()
            if m != f"{root}.cli" and m != layer and not m.startswith(layer + ".")
            for t, _, line, _ in imports if t == layer or t.startswith(layer + ".")]


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def private_imports(folders, modules: dict, root: str = "mitsuba_shade") -> list[str]:
    """Imports of a ``_private`` module or name of ``root`` by the scripts in ``folders``."""
    found = []
    for folder in folders:
        for path in sorted(Path(folder).rglob("*.py")):
            for target, name, line, _ in imports_of(path, None, modules):
                if target.split(".")[0] != root:
                    continue
                if any(map(_private, target.split("."))) or (name and _private(name)):
                    found.append(f"{path.name}:{line}: {target}{'.' + name if name else ''}")
    return found


@pytest.fixture(scope="module")
def graph():
    return import_graph(PACKAGES)


def test_the_graph_reads_real_imports(graph):
    """Negative control of the reader: edges every reader knows are there (module level, function level,
    ``from P import module``, a plugin), so an empty or broken graph cannot pass the checks below."""
    assert ("mitsuba_shade.errors", "InputError") in {(t, n) for t, n, _, local in graph["mitsuba_shade.io"]
                                                       if not local}
    # rgl's function-level import of io (which imports meshcheck, which imports rgl: kept local)
    assert any(t == "mitsuba_shade.io" and local for t, _, _, local in graph["mitsuba_shade.rgl"])
    assert "mitsuba_shade.plugins.ward" in graph
    assert len(graph) > 80


def test_no_import_cycle(graph):
    """Bug caught: two modules that import each other at module level (``io`` <-> ``meshcheck`` once), which
    works only in one import order and forces function-local imports to break it."""
    assert find_cycle(graph) is None, "import cycle: " + " -> ".join(find_cycle(graph))


def test_no_library_module_imports_the_commands(graph):
    """Bug caught: library code that reaches up into ``commands/`` (an argparse helper, a flag table), so the
    library cannot be used, or tested, without the command layer."""
    assert not command_imports(graph), "\n".join(command_imports(graph))


def test_examples_and_benchmarks_use_public_names():
    """Bug caught: ``examples/`` or ``bench/`` importing ``commands._common.bounded_int`` or a ``_private``
    name, which a user copying the example cannot rely on (``mitsuba_shade.argtypes`` is its public home)."""
    found = private_imports([ROOT / "examples", ROOT / "bench"], package_modules(PACKAGES))
    assert not found, "private imports in examples/bench:\n" + "\n".join(found)


def _package(tmp_path, files: dict) -> dict:
    """A synthetic package ``pkg`` under ``tmp_path`` (``{relative path: source}``); returns its graph."""
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    return import_graph({"pkg": tmp_path / "pkg"})


def test_the_checks_fail_on_a_broken_graph(tmp_path):
    """Negative controls: each check reports the defect it exists for, in a small synthetic package."""
    graph = _package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": "from . import b\n",
        "pkg/b.py": "from pkg.c import thing\n",
        "pkg/c.py": "import pkg.a\n\ndef f():\n    from pkg.commands import _common\n",
        "pkg/d.py": "def later():\n    from pkg import a  # function level: not a cycle\n",
        "pkg/commands/__init__.py": "from pkg.commands._common import helper\n",
        "pkg/commands/_common.py": "from pkg import a\n",
        "ex/example.py": "from pkg.commands._common import helper\nfrom pkg.a import _hidden\nimport pkg._x\n"
                         "from pkg import __version__, a\n",
    })
    assert find_cycle(graph) == ["pkg.a", "pkg.b", "pkg.c", "pkg.a"]
    assert find_cycle({m: i for m, i in graph.items() if m != "pkg.c"}) is None
    assert command_imports(graph, root="pkg") == ["pkg.c:4: imports pkg.commands._common"]
    found = private_imports([tmp_path / "ex"], package_modules({"pkg": tmp_path / "pkg"}), root="pkg")
    assert found == ["example.py:1: pkg.commands._common.helper", "example.py:2: pkg.a._hidden", "example.py:3: pkg._x"]


# --- function-local imports ------------------------------------------------------
#
# Imports go at the top of the module. A function-local import is kept only for an optional extra
# (bokeh, dask, imageio, matplotlib, PyOpenColorIO, pyoidn, flip_evaluator, selenium, moderngl, scipy,
# trimesh where it costs start-up), a measured start-up cost, or a real cycle, and says which in a one-line
# ``# why`` comment: on the import itself, or on the line above a run of local imports.

#: Modules another change is editing now; the lead empties this after merging them.
PENDING = {
    "lab/", "view/",
    "compare/figures.py",
}

#: Function-local imports still without a reason, per module: a ratchet, not a permission. A new
#: unexplained import fails; so does a count that went down (lower it here). Hoist each one to the top of
#: its module, or give it its ``# why``, and lower the count until this is empty.
UNEXPLAINED: dict = {}


def unexplained_local_imports(path: Path) -> list[int]:
    """Lines of the function-local imports of ``path`` that give no reason (no comment on the import's
    lines, nor on the line above the run of local imports it belongs to)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    local = [n for n in ast.walk(ast.parse("\n".join(lines), str(path)))
             if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))]
    imports = {i for f in local for i in ast.walk(f) if isinstance(i, (ast.Import, ast.ImportFrom))}
    import_lines = {k for i in imports for k in range(i.lineno, i.end_lineno + 1)}

    def commented(k):  # 1-based line k holds a comment
        text = lines[k - 1]
        reason = re.sub(r"noqa(:\s*[A-Z]+\d+(,\s*[A-Z]+\d+)*)?", "", text.split("#", 1)[1]) if "#" in text else ""
        return reason.strip(" :") != ""  # a bare '# noqa: F401' gives no reason

    bad = []
    for node in sorted(imports, key=lambda i: i.lineno):
        if any(commented(k) for k in range(node.lineno, node.end_lineno + 1)):
            continue
        above = node.lineno - 1
        while above in import_lines or (above > 0 and not lines[above - 1].strip()):
            above -= 1
        if not (above > 0 and lines[above - 1].lstrip().startswith("#")):
            bad.append(node.lineno)
    return bad


def library_files():
    """``{name: path}`` of every module of ``src/`` (commands too: their imports are start-up) and ``plugins/``."""
    files = {p.relative_to(SRC).as_posix(): p for p in SRC.rglob("*.py")}
    files.update({f"plugins/{p.name}": p for p in (ROOT / "plugins").glob("*.py")})
    return files


def test_function_local_imports_say_why():
    """Bug caught: an import hidden in a function without a reason (it hides the dependency graph, and a
    cycle or a start-up cost it once dodged cannot be checked)."""
    counts = {}
    for name, path in sorted(library_files().items()):
        if not name.startswith(tuple(PENDING)) and (lines := unexplained_local_imports(path)):
            counts[name] = len(lines)
    changed = {name: (UNEXPLAINED.get(name, 0), counts.get(name, 0)) for name in set(counts) | set(UNEXPLAINED)
               if UNEXPLAINED.get(name, 0) != counts.get(name, 0)}
    assert not changed, ("function-local imports without a '# why' comment, module: (recorded, now); hoist "
                         "them to the top or give the reason, and update UNEXPLAINED: " + repr(changed))


def test_pending_names_real_modules():
    """An entry of :data:`PENDING` that names no module is a typo that would exempt nothing (a folder such
    as ``lab/`` may be new in another change, so only module entries are checked)."""
    missing = [p for p in PENDING if p.endswith(".py") and p not in library_files()]
    assert not missing, missing


def test_the_local_import_check_sees_a_missing_reason(tmp_path):
    """Negative control: an unexplained local import is reported; a commented one, a commented run and a
    module-level import are not."""
    path = tmp_path / "m.py"
    path.write_text("import os\n\n"
                    "def f():\n    import json\n    return json\n\n"
                    "def g():\n    import bokeh  # optional: the `view` extra\n\n"
                    "def h():\n    # start-up: Mitsuba is loaded only when the command runs\n"
                    "    import mitsuba\n    from x import (a,\n        b)\n\n"
                    "def k():\n    import csv  # noqa: F401\n")
    assert unexplained_local_imports(path) == [4, 17]


# --- what the command line imports before a command runs ---------------------------

#: Library modules a command module must not import at its top: each costs from ~170 ms (the rasterizer)
#: to several seconds (fit, verify: trimesh and SciPy), which every command would pay to build its parser.
HEAVY = ("mitsuba_shade.raster", "mitsuba_shade.fit", "mitsuba_shade.compare.verify", "mitsuba_shade.compare.lobes",
         "mitsuba_shade.compare.regress", "mitsuba_shade.view.state", "matplotlib", "trimesh", "scipy")


def heavy_modules_after(argv) -> list[str]:
    """The :data:`HEAVY` modules loaded by ``mitsuba-shade ARGV`` (a fresh interpreter; ARGV ends in ``--help``)."""
    code = ("import sys\nfrom mitsuba_shade.cli import main\nmain(sys.argv[1:])\n"
            f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules), file=sys.stderr)")
    result = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stderr.strip().splitlines()[-1].split() if result.stderr.strip() else []


@pytest.mark.parametrize("argv", [["--help"], ["render", "--help"]])
def test_the_parser_imports_no_heavy_module(argv):
    """Bug caught: a command module that imports the rasterizer, fit or verify at its top (or a ``--help`` that
    builds every command's options), so that ``render`` or ``--help`` waits for modules it never uses."""
    assert heavy_modules_after(argv) == []


def test_the_heavy_module_check_sees_an_import():
    """Negative control: ``raster --help`` builds the raster options, which import the rasterizer for their
    choices, and the check sees it."""
    assert "mitsuba_shade.raster" in heavy_modules_after(["raster", "--help"])
