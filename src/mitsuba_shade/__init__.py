"""mitsuba-shade: classic shading models as verified Mitsuba 3 BSDF plugins.

``import mitsuba_shade`` is all a user needs: afterwards the plugins
(``<bsdf type="phong">`` ...) load through ``mi.load_file`` / ``mi.load_dict``
/ ``mi.load_string`` in whatever variant is active, now or later.
"""

from ._llvm import configure_llvm_path, import_drjit

# Must run before drjit is imported anywhere: Dr.Jit loads libLLVM at import.
configure_llvm_path()
import_drjit()

import mitsuba as mi  # noqa: E402

from ._llvm import LLVMUnavailableError, require_llvm  # noqa: E402
from ._registry import PLUGINS, install_variant_hook, plugin_class, register  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "LLVMUnavailableError",
    "PLUGINS",
    "__version__",
    "plugin_class",
    "register",
    "require_llvm",
    "set_variant",
]


def set_variant(variant: str) -> None:
    """``mi.set_variant`` that checks LLVM first, so a bad LLVM is an exception, not an abort."""
    require_llvm(variant)
    mi.set_variant(variant)


install_variant_hook()
