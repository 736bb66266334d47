"""Registration of the Python BSDF plugins in every Mitsuba variant.

A Python BSDF class must derive from the ``mi.BSDF`` of the variant it is used
in, so each plugin module in :mod:`mitsuba_shade.plugins` is executed once per
variant (while that variant is active) and its class is registered under the
plugin name. :func:`register` runs at ``import mitsuba_shade`` for the current
variant and again, through Mitsuba's variant callback, on every
``mi.set_variant``. Registering a variant twice is a no-op.
"""

from __future__ import annotations

import importlib.util
from types import ModuleType

import mitsuba as mi

from ._llvm import require_llvm

#: plugin name (the XML ``type``) -> class name in ``mitsuba_shade/plugins/<name>.py``
PLUGINS: dict[str, str] = {
    "phong": "PhongBSDF",
    "cooktorrance": "CookTorranceBSDF",
    "toon": "ToonBSDF",
}

_registered: dict[str, dict[str, type]] = {}


def _load_fresh(module_name: str) -> ModuleType:
    """Execute a plugin module anew, so its classes bind the current variant."""
    spec = importlib.util.find_spec(module_name)
    if spec is None or spec.loader is None:
        raise ImportError(f"mitsuba-shade: plugin module {module_name} not found")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _make_factory(cls: type):
    def factory(props):
        return cls(props)

    return factory


def register(variant: str | None = None) -> None:
    """Register every plugin in ``variant`` (default: the current one).

    ``variant`` must be the active variant, since classes are created under it.
    Safe to call repeatedly.
    """
    variant = variant or mi.variant()
    if variant is None or variant in _registered:
        return
    if variant != mi.variant():
        raise ValueError(f"mitsuba-shade: can only register in the active variant ({mi.variant()}), not {variant}")
    require_llvm(variant)
    classes = {}
    for name, class_name in PLUGINS.items():
        module = _load_fresh(f"mitsuba_shade.plugins.{name}")
        cls = getattr(module, class_name)
        mi.register_bsdf(name, _make_factory(cls))
        classes[name] = cls
    _registered[variant] = classes


def plugin_class(name: str, variant: str | None = None) -> type:
    """The class registered for plugin ``name`` in ``variant`` (default: current)."""
    variant = variant or mi.variant()
    register(variant)
    try:
        return _registered[variant][name]
    except KeyError:
        raise KeyError(f"mitsuba-shade: no plugin named '{name}'; known: {sorted(PLUGINS)}") from None


def _on_variant_change(old: str | None, new: str | None) -> None:
    register(new)


def install_variant_hook() -> None:
    """Register now and on every future ``mi.set_variant``."""
    mi.detail.add_variant_callback(_on_variant_change)
    register()
