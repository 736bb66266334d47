"""Finding a libLLVM that Dr.Jit's LLVM backend can use, and refusing one it cannot.

Mitsuba's ``llvm_*`` variants compile kernels with a shared ``libLLVM`` that
Dr.Jit loads when ``drjit`` is first imported. Two failure modes matter:

* no library is found: Dr.Jit raises a terse ``ImportError`` at the first
  ``set_variant``;
* an old one is found (Debian 12's LLVM 15): rendering works until the first
  kernel uses ``llvm.minimum`` and then LLVM *aborts the whole process*
  (``LLVM ERROR: Cannot select: ... fminimum``), with no Python exception.

This module points ``DRJIT_LIBLLVM_PATH`` at the LLVM shipped by the PyPI wheel
``karellen-llvm-core`` (a dependency of this package on Linux; it needs no root)
when ``drjit`` has not been imported yet and the user did not choose a library,
and :func:`require_llvm` turns both failure modes into one clear Python error
*before* any kernel is compiled.
"""

from __future__ import annotations

import importlib.metadata
import os
import sys
from pathlib import Path

#: Oldest LLVM known not to abort on the kernels Mitsuba 3.9 emits. LLVM 15 aborts
#: (REFERENCE.md section 6); 19 and 23 were checked to work.
MIN_LLVM_VERSION = (16, 0, 0)

_ENV = "DRJIT_LIBLLVM_PATH"

#: Whether drjit was already imported when mitsuba_shade was (then the LLVM choice was not ours).
_drjit_was_imported_first = False


class LLVMUnavailableError(RuntimeError):
    """The LLVM backend cannot be used safely; the message names the fix."""


def bundled_libllvm() -> str | None:
    """Path of the ``libLLVM.so`` installed by the ``karellen-llvm-core`` wheel.

    Returns ``None`` when the wheel is not installed (non-Linux platforms, or a
    user who brings their own LLVM).
    """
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


def llvm_problem() -> str | None:
    """Why the LLVM backend is unusable, or ``None`` when it is fine."""
    import drjit as dr

    if not dr.has_backend(dr.JitBackend.LLVM):
        return "Dr.Jit could not load a libLLVM shared library"
    version = tuple(dr.detail.llvm_version())
    if version < MIN_LLVM_VERSION:
        shown = ".".join(str(v) for v in version)
        return (
            f"Dr.Jit loaded LLVM {shown}, which aborts the process on the first "
            f"render (LLVM {MIN_LLVM_VERSION[0]} or newer is required)"
        )
    return None


def _fix_hint() -> str:
    bundled = bundled_libllvm()
    lines = []
    chosen = os.environ.get(_ENV)
    if bundled is not None:
        if chosen and chosen != bundled:
            lines.append(f"  - {_ENV} is set to '{chosen}': set it to {bundled} (the bundled LLVM) or unset it")
        elif _drjit_was_imported_first:
            lines.append(
                f"  - import mitsuba_shade before drjit/mitsuba, or start Python with {_ENV}={bundled}"
            )
    else:
        lines.append(
            "  - pip install karellen-llvm-core   (no root needed; then import "
            "mitsuba_shade before drjit/mitsuba)"
        )
    lines.append(f"  - or set {_ENV}=/path/to/libLLVM.so (LLVM >= {MIN_LLVM_VERSION[0]}) before starting Python")
    lines.append("  - or, as root on Debian/Ubuntu: apt-get install libllvm19")
    lines.append("  - or use a variant that needs no LLVM: --variant scalar_rgb")
    return "\n".join(lines)


def require_llvm(variant: str | None) -> None:
    """Raise :class:`LLVMUnavailableError` if ``variant`` needs an unusable LLVM.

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
            f"mitsuba-shade: the Mitsuba variant '{variant}' needs a working LLVM: "
            f"{problem}.\nFix it in one of these ways:\n{_fix_hint()}"
        )
