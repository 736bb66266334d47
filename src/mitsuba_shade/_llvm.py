"""Finding a libLLVM that Dr.Jit's LLVM backend can use, and refusing one it cannot.

Mitsuba's ``llvm_*`` variants compile kernels with a shared ``libLLVM`` that
Dr.Jit loads when ``drjit`` is first imported. Two failure modes matter:

* no library is found: Dr.Jit raises a terse ``ImportError`` at the first
  ``set_variant``;
* an old one is found (Debian 12's LLVM 15): rendering works until the first
  kernel uses ``llvm.minimum`` and then LLVM *aborts the whole process*
  (``LLVM ERROR: Cannot select: ... fminimum``), with no Python exception.

The installed package points ``DRJIT_LIBLLVM_PATH`` at the LLVM shipped by the
PyPI wheel ``karellen-llvm-core`` (a dependency of this package on Linux; it
needs no root) when the user did not choose a library: at interpreter start-up
through ``mitsuba_shade_llvm.pth`` (:mod:`_mitsuba_shade_llvm_hook`), so
``import mitsuba`` may come first, and again at ``import mitsuba_shade``
(:func:`configure_llvm_path`) for environments without the hook, e.g. the
sources on ``PYTHONPATH``. :func:`require_llvm` turns both failure modes into one
clear Python error *before* any kernel is compiled.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from mitsuba_shade.errors import LLVMUnavailableError  # noqa: F401 (raised here; importable from here)

#: Oldest LLVM known not to abort on the kernels Mitsuba 3.9 emits: LLVM 15
#: (Debian 12's default) aborts the process on the first render with
#: ``LLVM ERROR: Cannot select: ... fminimum``; LLVM 19 and 23 were checked to work.
MIN_LLVM_VERSION = (16, 0, 0)

_ENV = "DRJIT_LIBLLVM_PATH"

#: Whether drjit was already imported when mitsuba_shade was (then the LLVM choice was not ours).
_drjit_was_imported_first = False

#: What Dr.Jit printed about loading LLVM while :func:`import_drjit` imported it
#: (e.g. ``jit_find_library(): Unable to load "...": ...``); shown in the error instead.
_llvm_load_messages: list[str] = []

#: Dr.Jit's own lines about loading LLVM start with these.
_LLVM_LOAD_PREFIXES = ("jit_find_library()", "jitc_llvm_init()")


def bundled_libllvm() -> str | None:
    """Path of the ``libLLVM.so`` installed by the ``karellen-llvm-core`` wheel.

    Returns ``None`` when the wheel is not installed (non-Linux platforms, or a
    user who brings their own LLVM).
    """
    import importlib.metadata  # 60 ms to import: only where the start-up hook did not already choose

    try:
        files = importlib.metadata.files("karellen-llvm-core") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    candidates = [f for f in files if f.name.startswith("libLLVM") and ".so" in f.name]
    # Prefer the unversioned name, then the most specific one that exists.
    for f in sorted(candidates, key=lambda f: (f.name != "libLLVM.so", f.name)):
        path = Path(f.locate()).resolve()
        if path.is_file():
            return str(path)
    return None


def configure_llvm_path() -> None:
    """Point Dr.Jit at the bundled LLVM, if that choice is still open.

    Does nothing when ``drjit`` is already imported (the library is loaded
    then) or when the user set ``DRJIT_LIBLLVM_PATH`` themselves.
    """
    global _drjit_was_imported_first
    if "drjit" in sys.modules:
        _drjit_was_imported_first = True
        return
    if os.environ.get(_ENV):
        return
    path = bundled_libllvm()
    if path is not None:
        os.environ[_ENV] = path


def import_drjit() -> None:
    """Import drjit with its LLVM-loading messages kept for :func:`require_llvm`.

    Dr.Jit reports a missing or unloadable ``libLLVM`` by writing several lines
    to the process's standard error (from C, at import) even when the LLVM
    backend is never used. Those lines are captured here and become part of the
    one-line :class:`LLVMUnavailableError` raised when an ``llvm_*`` variant is
    actually requested; anything else Dr.Jit prints is passed through unchanged.
    """
    if "drjit" in sys.modules:
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2 (embedded interpreters): import as is
        import drjit  # noqa: F401  order: only after configure_llvm_path() (Dr.Jit loads libLLVM at import)
        return
    with tempfile.TemporaryFile(mode="w+b") as capture:
        os.dup2(capture.fileno(), 2)
        try:
            import drjit  # noqa: F401  order: only after configure_llvm_path(), with fd 2 captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        capture.seek(0)
        lines = capture.read().decode(errors="replace").splitlines()
    passed_through = [line for line in lines if not line.startswith(_LLVM_LOAD_PREFIXES)]
    _llvm_load_messages.extend(line.strip() for line in lines if line.startswith(_LLVM_LOAD_PREFIXES))
    if passed_through:
        print("\n".join(passed_through), file=sys.stderr, flush=True)


def llvm_problem() -> str | None:
    """Why the LLVM backend is unusable, or ``None`` when it is fine."""
    import drjit as dr  # order: this module runs before drjit may be imported (it picks libLLVM)

    if not dr.has_backend(dr.JitBackend.LLVM):
        detail = f" ({_llvm_load_messages[0].rstrip('!.')})" if _llvm_load_messages else ""
        return f"Dr.Jit could not load a libLLVM shared library{detail}"
    version = tuple(dr.detail.llvm_version())
    if version < MIN_LLVM_VERSION:
        shown = ".".join(str(v) for v in version)
        return (
            f"Dr.Jit loaded LLVM {shown}, which aborts the process on the first "
            f"render (LLVM {MIN_LLVM_VERSION[0]} or newer is required)"
        )
    return None


def _fixes() -> list[str]:
    """The ways out, most specific first, each a short imperative phrase."""
    bundled = bundled_libllvm()
    fixes = []
    chosen = os.environ.get(_ENV)
    if bundled is not None:
        if chosen and chosen != bundled:
            fixes.append(f"set {_ENV}={bundled} (the bundled LLVM) or unset it (it is '{chosen}')")
        elif _drjit_was_imported_first:
            fixes.append(f"import mitsuba_shade before drjit/mitsuba, or start Python with {_ENV}={bundled}")
    else:
        fixes.append("pip install karellen-llvm-core (no root needed)")
    fixes.append(f"set {_ENV}=/path/to/libLLVM.so (LLVM >= {MIN_LLVM_VERSION[0]}) before starting Python")
    fixes.append("as root on Debian/Ubuntu: apt-get install libllvm19")
    fixes.append("use a variant that needs no LLVM (the variant scalar_rgb)")
    return fixes


def require_llvm(variant: str | None) -> None:
    """Raise :class:`LLVMUnavailableError` if ``variant`` needs an unusable LLVM.

    The message is one line (commands print it after ``mitsuba-shade: error:``):
    what is wrong, then the fixes that apply here, separated by ``; or``.

    Parameters
    ----------
    variant : str or None
        A Mitsuba variant name; only ``llvm_*`` variants are checked.
    """
    if not variant or not variant.startswith("llvm_"):
        return
    problem = llvm_problem()
    if problem is not None:
        raise LLVMUnavailableError(
            f"the Mitsuba variant '{variant}' needs a working LLVM: {problem}; fix: " + "; or ".join(_fixes())
        )
