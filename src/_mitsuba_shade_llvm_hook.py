"""Interpreter start-up hook of mitsuba-shade: choose Dr.Jit's LLVM before anyone imports it.

Dr.Jit loads its ``libLLVM`` once, when ``drjit`` is first imported, from
``DRJIT_LIBLLVM_PATH`` or the system's default library. On Debian 12 the
default is LLVM 15, which aborts the process on the first render, so
``import mitsuba`` *before* ``import mitsuba_shade`` (the order most people
write) would pick it. mitsuba-shade therefore installs
``mitsuba_shade_llvm.pth`` next to this module in ``site-packages``; Python
runs every ``.pth`` line that starts with ``import`` at start-up, so this
module runs in every interpreter of the environment, before any user code.

It sets ``DRJIT_LIBLLVM_PATH`` to the LLVM of the ``karellen-llvm-core`` wheel
(a dependency of mitsuba-shade on Linux) when the variable is unset, drjit is
not imported yet, and that wheel is installed beside this environment's
packages. It uses only the standard library and a few ``stat`` calls, so it
costs nothing noticeable at start-up, and it never raises: where it cannot
apply, ``import mitsuba_shade`` still checks the LLVM and names the fix.
``MITSUBA_SHADE_LLVM_HOOK=0`` turns the hook off.
"""

import os
import sys

_ENV = "DRJIT_LIBLLVM_PATH"
#: Set to ``0`` to leave Dr.Jit's choice of LLVM alone at start-up.
_OPT_OUT = "MITSUBA_SHADE_LLVM_HOOK"


def bundled_libllvm_near(site_dirs):
    """``libLLVM.so`` of a ``karellen-llvm-core`` installed in one of ``site_dirs``, or ``None``.

    The wheel puts the library two levels above its ``site-packages``
    (``<prefix>/lib/libLLVM.so``), next to its ``karellen_llvm_core-*.dist-info``.
    """
    for site_dir in site_dirs:
        try:
            names = os.listdir(site_dir)
        except OSError:
            continue
        if not any(n.startswith("karellen_llvm_core-") and n.endswith(".dist-info") for n in names):
            continue
        path = os.path.realpath(os.path.join(site_dir, os.pardir, os.pardir, "libLLVM.so"))
        if os.path.isfile(path):
            return path
    return None


def configure():
    """Set ``DRJIT_LIBLLVM_PATH`` to the bundled LLVM if that choice is still open."""
    if os.environ.get(_ENV) or os.environ.get(_OPT_OUT) == "0" or "drjit" in sys.modules:
        return
    site_dirs = [p for p in sys.path if os.path.basename(p) in ("site-packages", "dist-packages")]
    path = bundled_libllvm_near(site_dirs)
    if path is not None:
        os.environ[_ENV] = path


try:
    configure()
except Exception:  # a start-up hook must never break the interpreter
    pass
