"""Registration of the Python BSDF and texture plugins in every Mitsuba variant.

A Python BSDF (texture) class must derive from the ``mi.BSDF`` (``mi.Texture``) of the variant it is used
in, so each plugin module in :mod:`mitsuba_shade.plugins` is executed once per
variant (while that variant is active) to create its class there.

What this costs, and what is done about it (measured on the 2-core
development machine, llvm_ad_rgb): the first registration took 0.15 s, of
which 0.14 s was the first ``import numpy`` (made by ``plugins/phong.py``;
any command needs NumPy anyway) and about 15 ms compiling and executing the
three modules. Hence:

* :func:`register` only registers a *factory* per plugin name in a variant
  (microseconds); a plugin's module is executed the first time that plugin is
  instantiated in that variant, so a variant that is set but never loads a
  plugin, or a scene that uses only ``phong``, executes nothing it does not use;
* each module's code object is compiled once and re-executed per variant;
* a variant is registered once: :func:`register` runs at ``import
  mitsuba_shade`` for the current variant (if any) and, through Mitsuba's
  variant callback, on every ``mi.set_variant``; repeating it is a no-op.

Plugins are *discovered*: every module of the :mod:`mitsuba_shade.plugins`
package with a module-level ``DECLARATION = Declaration(name=..., kind=...,
class_name=..., ...)`` (:mod:`mitsuba_shade.declaration`) is a plugin, so
adding one is adding its file. The scan reads the three literal arguments
with :mod:`ast`, without executing the module (that needs a variant); the
whole declaration is read when the module is executed
(:func:`declaration`). :data:`PLUGINS` and :data:`TEXTURES` are derived from
the scan.

Factories may be called from Mitsuba's parallel scene loader threads; a lock
makes each variant's class creation happen once.
"""

from __future__ import annotations

import ast
import importlib.util
import pkgutil
import threading
from types import ModuleType

import mitsuba as mi

from . import declaration as _declaration
from ._llvm import require_llvm

PACKAGE = "mitsuba_shade.plugins"
_SCANNED = ("name", "kind", "class_name")


def _declaration_lines(source: str) -> tuple[list[str], int, int] | None:
    """``(lines, start, end)``: the module-level ``DECLARATION = ...`` statement is ``lines[start:end]``
    (it runs up to the next top-level line)."""
    lines = source.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith("DECLARATION =")), None)
    if start is None:
        return None
    end = start + 1
    while end < len(lines) and (not lines[end] or lines[end][0] in " \t)]}#"):
        end += 1
    return lines, start, end


def _declaration_statement(source: str) -> str | None:
    """The text of the module-level ``DECLARATION = ...`` statement.

    Only that statement is parsed: parsing whole modules cost 10-70 ms per
    import on the 2-core machine, the statement alone well under 1 ms.
    """
    found = _declaration_lines(source)
    return None if found is None else "\n".join(found[0][found[1]:found[2]])


def _declared_in(source: str) -> dict | None:
    """``{name, kind, class_name}`` of a module's ``DECLARATION = Declaration(...)``, or ``None``."""
    statement = _declaration_statement(source)
    if statement is None:
        return None
    for node in ast.parse(statement).body:
        if not (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name) and node.targets[0].id == "DECLARATION"
                and isinstance(node.value, ast.Call)):
            continue
        call = node.value
        found = dict(zip(_SCANNED, call.args))
        found.update({k.arg: k.value for k in call.keywords if k.arg in _SCANNED})
        try:
            return {key: ast.literal_eval(found[key]) for key in _SCANNED}
        except (KeyError, ValueError) as exc:
            raise ImportError(f"mitsuba-shade: the DECLARATION of a plugin must give name, kind and class_name "
                              f"as literal strings ({exc})") from None
    return None


def discover(package: str = PACKAGE) -> tuple[dict[str, str], dict[str, str], dict[str, str]]:
    """``(bsdfs, textures, modules)``: plugin name -> class name for each kind, and name -> module.

    Every module of ``package`` with a ``DECLARATION`` is a plugin (modules
    whose name starts with ``_`` are skipped). Two modules declaring one name
    are an error.
    """
    spec = importlib.util.find_spec(package)
    bsdfs, textures, modules = {}, {}, {}
    for info in sorted(pkgutil.iter_modules(spec.submodule_search_locations), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module_name = f"{package}.{info.name}"
        module_spec = importlib.util.find_spec(module_name)
        found = _declared_in(module_spec.loader.get_source(module_name) or "")
        if found is None:
            continue
        if found["name"] in modules:
            raise ImportError(f"mitsuba-shade: plugin '{found['name']}' is declared by both "
                              f"{modules[found['name']]} and {module_name}")
        (textures if found["kind"] == "texture" else bsdfs)[found["name"]] = found["class_name"]
        modules[found["name"]] = module_name
    return bsdfs, textures, modules


#: plugin name (the XML ``type``) -> class name; texture plugins; name -> module (all from :func:`discover`).
PLUGINS, TEXTURES, MODULES = discover()
#: plugin name -> its Declaration, once its module has been executed in some variant.
_declarations: dict[str, _declaration.Declaration] = {}

#: variant -> {plugin name: class, once created}; a variant is a key once its factories are registered.
_registered: dict[str, dict[str, type]] = {}
#: module name -> (spec, compiled code), shared by every variant.
_compiled: dict[str, tuple] = {}
_lock = threading.RLock()


def _load_fresh(module_name: str) -> ModuleType:
    """Execute a plugin module anew, so its classes bind the current variant."""
    if module_name not in _compiled:
        spec = importlib.util.find_spec(module_name)
        if spec is None or spec.loader is None:
            raise ImportError(f"mitsuba-shade: plugin module {module_name} not found")
        _compiled[module_name] = (spec, spec.loader.get_code(module_name))
    spec, code = _compiled[module_name]
    module: ModuleType = importlib.util.module_from_spec(spec)
    exec(code, module.__dict__)  # noqa: S102  (our own module, as importlib would run it)
    return module


def _class_in(variant: str, name: str) -> type:
    """The class of plugin ``name`` in ``variant``, created on first use (``variant`` must be active)."""
    with _lock:
        classes = _registered.setdefault(variant, {})
        cls = classes.get(name)
        if cls is None:
            if variant != mi.variant():
                raise ValueError(f"mitsuba-shade: the '{name}' plugin of variant {variant} is created while "
                                 f"that variant is active, not under {mi.variant()}")
            class_name = PLUGINS[name] if name in PLUGINS else TEXTURES[name]
            module = _load_fresh(MODULES[name])
            _declarations.setdefault(name, module.DECLARATION)
            cls = classes[name] = getattr(module, class_name)
        return cls


def _make_factory(variant: str, name: str):
    def factory(props):
        return _class_in(variant, name)(props)

    return factory


def register(variant: str | None = None) -> None:
    """Register every plugin in ``variant`` (default: the current one).

    ``variant`` must be the active variant, since Mitsuba registers plugins
    per variant. Safe to call repeatedly: a variant is registered once.
    """
    variant = variant or mi.variant()
    if variant is None or variant in _registered:
        return
    if variant != mi.variant():
        raise ValueError(f"mitsuba-shade: can only register in the active variant ({mi.variant()}), not {variant}")
    require_llvm(variant)
    with _lock:
        if variant in _registered:
            return
        for name in PLUGINS:
            mi.register_bsdf(name, _make_factory(variant, name))
        for name in TEXTURES:
            mi.register_texture(name, _make_factory(variant, name))
        _registered[variant] = {}


def plugin_class(name: str, variant: str | None = None) -> type:
    """The class registered for plugin ``name`` in ``variant`` (default: current)."""
    variant = variant or mi.variant()
    if name not in PLUGINS and name not in TEXTURES:
        raise KeyError(f"mitsuba-shade: no plugin named '{name}'; known: {sorted({**PLUGINS, **TEXTURES})}")
    register(variant)
    return _class_in(variant, name)


def _read_declaration(module_name: str) -> _declaration.Declaration:
    """A plugin module's ``DECLARATION``, without a variant: the module's text up to the end of that
    statement (its imports and constants) is executed, not its classes (which need a variant)."""
    spec = importlib.util.find_spec(module_name)
    lines, _, end = _declaration_lines(spec.loader.get_source(module_name))
    namespace = {"__name__": module_name, "__file__": spec.origin}
    exec(compile("\n".join(lines[:end]), spec.origin, "exec"), namespace)  # noqa: S102  (our own module)
    return namespace["DECLARATION"]


def declaration(name: str) -> _declaration.Declaration:
    """The declaration of plugin ``name``: one of ours (its module's ``DECLARATION``,
    readable without a Mitsuba variant) or a Mitsuba built-in's from
    :data:`mitsuba_shade.declaration.BUILTINS`. Raises KeyError for an unknown name."""
    if name in _declarations:
        return _declarations[name]
    if name in MODULES:
        with _lock:
            return _declarations.setdefault(name, _read_declaration(MODULES[name]))
    if name in _declaration.BUILTINS:
        return _declaration.BUILTINS[name]
    raise KeyError(f"mitsuba-shade: no declaration for '{name}'; known: "
                   f"{', '.join(sorted({*MODULES, *_declaration.BUILTINS}))}")


def declarations() -> dict[str, _declaration.Declaration]:
    """Every declaration: our plugins' and the built-ins'."""
    return {**{name: declaration(name) for name in MODULES}, **_declaration.BUILTINS}


def validate_spec(spec: dict) -> dict:
    """:func:`mitsuba_shade.declaration.validate_spec` against the declaration of ``spec["type"]``
    (ours or a built-in's); raises ``SpecError`` naming the plugin and the parameter."""
    return _declaration.validate_spec(spec, declaration(spec.get("type")))


def _on_variant_change(old: str | None, new: str | None) -> None:
    register(new)


def install_variant_hook() -> None:
    """Register now and on every future ``mi.set_variant``."""
    mi.detail.add_variant_callback(_on_variant_change)
    register()
