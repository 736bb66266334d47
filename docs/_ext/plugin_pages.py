"""One reference page per plugin, generated at build time from what the plugin says about itself.

The list of plugins is the registry's (:data:`mitsuba_shade._registry.PLUGINS`
and ``TEXTURES``, discovered from the ``DECLARATION`` of each module of
``mitsuba_shade.plugins``), so a new plugin file gets its page with no edit
here. Each page ``plugins/NAME.rst`` holds

* the module docstring, in Mitsuba's dialect (``mitsuba_dialect`` renders it):
  parameter table, formula, sampling, the XML / ``mi.load_dict`` example;
* the declaration (:func:`mitsuba_shade._registry.declaration`): every
  parameter's kind, default, allowed values, differentiable flag, fit mapping
  and the setting it depends on, and the capabilities;
* a picture of the docstring's own XML example, path traced by Mitsuba on a
  sphere (128 x 128 pixels, 16 samples per pixel: small, so the build stays
  short); for a texture plugin, its example at three times;
* for a BSDF, its lobe figure (``mitsuba_shade.compare.lobes``: f cos in the
  plane of incidence, and the directional albedo).

Pictures are cached in ``plugins/_generated`` under a key made of the
plugin's source and this file, so a rebuild re-renders only what changed.
Everything generated is ignored by git.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import re
import textwrap
from pathlib import Path

from sphinx.util import logging

logger = logging.getLogger(__name__)

#: Size of the pictures: the build renders every plugin on every fresh clone.
SIZE, SPP = 128, 16
#: The times at which a texture plugin's example is shown.
TEXTURE_TIMES = (0.0, 0.5, 1.0)
#: Incident angles of the lobe figure.
LOBE_THETA_I = (0, 30, 60, 80)
ROOT = Path(__file__).resolve().parents[2]


def _module_source(name: str) -> str:
    from mitsuba_shade import _registry

    spec = importlib.util.find_spec(_registry.MODULES[name])
    return spec.loader.get_source(spec.name)


def plugin_docstring(name: str) -> str:
    import ast

    return ast.get_docstring(ast.parse(_module_source(name)), clean=True) or ""


def xml_example(doc: str) -> str | None:
    """The first top-level ``<bsdf ...>...</bsdf>`` of the docstring's ``code-tab:: xml`` (the example)."""
    found = re.search(r"^( *)\.\. code-tab:: xml\n\n((?:\1[ \t]+.*\n|[ \t]*\n)+)", doc + "\n", re.M)
    if found is None:
        return None
    block = textwrap.dedent(found.group(2))
    element = re.search(r"^<bsdf\b.*?^</bsdf>", block, re.S | re.M)
    return element.group(0) if element else None


# --- data a docstring example names but the repository does not ship ----------

def _merl_table(out: Path) -> tuple[dict, str]:
    """A MERL table tabulated from roughconductor (gold, alpha 0.2): the MERL database's files are not shipped."""
    import mitsuba as mi

    from mitsuba_shade import merl

    path = out / "merl_gold.binary"
    if not path.exists():
        merl.tabulate(mi.load_dict({"type": "roughconductor", "material": "Au", "alpha": 0.2}), path, force=True)
    return {"filename": str(path)}, ("the example's ``filename`` is a table tabulated from ``roughconductor`` "
                                     "(gold, alpha 0.2) by :func:`mitsuba_shade.merl.tabulate`, since the MERL "
                                     "database's files are not shipped")


#: Plugin name -> a function writing the data its example needs: returns (string parameters to replace, note).
EXAMPLE_DATA = {"merl": _merl_table}


def _with_strings(xml: str, values: dict) -> str:
    for key, value in values.items():
        xml = re.sub(rf'(<string name="{key}" value=")[^"]*(")', rf"\g<1>{value}\g<2>", xml)
    return xml


# --- pictures -------------------------------------------------------------------

def _scene(bsdf, time: float = 0.0):
    """A sphere with ``bsdf`` on a checkerboard floor, lit by an area light, a point light and a dim sky:
    structure for a glossy surface to reflect (in a uniform sky a metal looks like its background)."""
    import mitsuba as mi

    T = mi.ScalarTransform4f
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 4},
        "sensor": {"type": "perspective", "fov": 30.0, "shutter_open": time, "shutter_close": time,
                   "to_world": T().look_at(origin=[0, 1.2, 4.6], target=[0, -0.15, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": SPP}},
        "sphere": {"type": "sphere", "bsdf": bsdf},
        "floor": {"type": "rectangle", "to_world": T().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(6),
                  "bsdf": {"type": "diffuse", "reflectance": {
                      "type": "checkerboard", "color0": {"type": "rgb", "value": 0.15},
                      "color1": {"type": "rgb", "value": 0.6},
                      "to_uv": mi.ScalarTransform3f().scale([8, 8])}}},
        "panel": {"type": "rectangle", "to_world": T().look_at(origin=[-3, 4, 2], target=[0, 0, 0], up=[0, 1, 0])
                  .scale([1.5, 1.5, 1]), "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 3.0}}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": [0.08, 0.1, 0.14]}},
        "light": {"type": "point", "position": [3.0, 3.0, 4.0], "intensity": {"type": "rgb", "value": 20.0}},
    })


def _render(bsdf, time: float = 0.0):
    import mitsuba as mi
    import numpy as np

    image = np.asarray(mi.render(_scene(bsdf, time), seed=0), dtype=np.float32)[..., :3]
    if not np.all(np.isfinite(image)):
        raise ValueError("the render has NaN or infinite pixels")
    return image


def _save_panels(path: Path, panels: list, title: str) -> None:
    from mitsuba_shade.compare import plotting

    plt = plotting.pyplot("docs")
    fig, axes = plt.subplots(1, len(panels), figsize=(max(3.2, 2.2 * len(panels)), 3.0), squeeze=False)
    for ax, (label, image) in zip(axes[0], panels):
        ax.imshow(plotting.srgb(image))
        ax.set_title(label, fontsize=9)
        ax.set_axis_off()
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def make_pictures(name: str, kind: str, xml: str, out: Path) -> dict:
    """Render plugin ``name``'s XML example into ``out``; returns {"render": path, "lobes": path or None, "note"}."""
    import mitsuba as mi

    from mitsuba_shade.compare import lobes

    note = ""
    if name in EXAMPLE_DATA:
        values, note = EXAMPLE_DATA[name](out)
        xml = _with_strings(xml, values)
    xml = xml.replace("<bsdf ", '<bsdf version="3.0.0" ', 1)
    bsdf = mi.load_string(xml)
    render = out / f"{name}.png"
    caption = f"path traced, {SIZE}x{SIZE}, {SPP} spp"
    if kind == "texture":
        panels = [(f"t = {t:g}", _render(bsdf, t)) for t in TEXTURE_TIMES]
        _save_panels(render, panels, f"{name}: the docstring's example at three times ({caption})")
        return {"render": render, "lobes": None, "note": note}
    _save_panels(render, [(name, _render(bsdf))], f"the docstring's example\n({caption})")
    figure = out / f"{name}_lobes.png"
    lobes.compare({name: bsdf}, figure, views=("polar", "albedo"), theta_i_deg=LOBE_THETA_I,
                  title=f"{name}: the example's lobes", force=True)
    return {"render": render, "lobes": figure, "note": note}


# --- the pages ------------------------------------------------------------------

def _text(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"``{value}``"


def declaration_table(decl) -> str:
    rows = [("Parameter", "Kind", "Default", "Allowed", "Differentiable", "Fit (latent mapping)", "Only with")]
    for p in decl.parameters:
        fit = "" if p.fit is None else f"{p.fit.transform} [{p.fit.low:g}, {p.fit.high:g}], start {p.fit.start:g}"
        only = "" if p.only_with is None else f"``{p.only_with[0]}`` = " + ", ".join(f"``{v}``" for v in p.only_with[1:])
        default = "(required)" if p.required else _text(p.default)
        rows.append((f"``{p.name}``", p.kind, default, p.allowed(), "yes" if p.differentiable else "",
                     fit, only))
    lines = [".. list-table::", "   :header-rows: 1", "   :class: declaration", ""]
    for row in rows:
        lines.append(f"   * - {row[0]}")
        lines += [f"     - {cell}" if cell else "     -" for cell in row[1:]]
    return "\n".join(lines)


def capabilities_text(decl) -> str:
    import dataclasses

    caps = dataclasses.asdict(decl.capabilities)
    return ", ".join(f"{key.replace('_', ' ')}: {'yes' if value else 'no'}" for key, value in caps.items())


def page(name: str, decl, doc: str, pictures: dict | None, module: str) -> str:
    parts = [f".. This page is generated by docs/_ext/plugin_pages.py from {module}; edit the plugin, not this file.",
             "", doc.strip(), "",
             "Declaration", "~~~~~~~~~~~", "",
             f"``{module}.DECLARATION``: what the registry, the load-time checks, ``validate_spec``, "
             f"``verify``, ``fit`` and the viewer read (kind ``{decl.kind}``, class ``{decl.class_name}``).", "",
             declaration_table(decl), ""]
    if decl.kind == "bsdf":
        parts += [f"Capabilities: {capabilities_text(decl)}.", ""]
    parts += ["Rendered", "~~~~~~~~", ""]
    if pictures is None:
        parts += ["The docstring has no XML example to render.", ""]
    else:
        what = ("The texture's XML example above on a sphere at three times (the sensor's shutter time is "
                "``si.time``)" if decl.kind == "texture" else "The XML example above on a sphere")
        note = f" Here {pictures['note']}." if pictures["note"] else ""
        parts += [f".. figure:: _generated/{pictures['render'].name}", f"   :alt: {name} rendered", "",
                  f"   {what}, path traced by Mitsuba ({SIZE}x{SIZE}, {SPP} samples per pixel) on a checkerboard "
                  f"floor, lit by an area light, a point light and a dim sky.{note}", ""]
        if pictures["lobes"] is not None:
            parts += ["Lobes", "~~~~~", "",
                      f".. figure:: _generated/{pictures['lobes'].name}", f"   :alt: {name} lobes", "",
                      "   The example's f cos(theta_o) in the plane of incidence for theta_i = "
                      + ", ".join(f"{t}" for t in LOBE_THETA_I) + " degrees, and its directional albedo "
                      "(``mitsuba-shade lobes`` draws the same, and compares BSDFs).", ""]
        else:
            parts += ["A texture has no lobe of its own: see the BSDF it drives.", ""]
    return "\n".join(parts)


def index_page(entries: list) -> str:
    lines = [".. This page is generated by docs/_ext/plugin_pages.py from the plugin registry.", "",
             "Plugin reference", "================", "",
             "One page per plugin of ``mitsuba_shade.plugins``, found by the registry "
             "(``mitsuba_shade._registry.PLUGINS`` and ``TEXTURES``): the docstring, the declaration, "
             "a render of the example and its lobes. ``docs/contributing.md`` says how to add one.", "",
             ".. list-table::", "   :header-rows: 1", "", "   * - Plugin", "     - Kind", "     - Class"]
    for name, kind, class_name in entries:
        lines += [f"   * - :doc:`{name}`", f"     - {kind}", f"     - ``{class_name}``"]
    lines += ["", ".. toctree::", "   :hidden:", ""] + [f"   {name}" for name, _, _ in entries]
    return "\n".join(lines) + "\n"


def _write_if_changed(path: Path, text: str) -> None:
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def generate(app) -> None:
    import mitsuba_shade  # noqa: F401  (before mitsuba: the bundled LLVM)
    import mitsuba as mi

    from mitsuba_shade import _registry

    out_dir = Path(app.srcdir) / "plugins"
    pictures_dir = out_dir / "_generated"
    pictures_dir.mkdir(parents=True, exist_ok=True)
    if mi.variant() is None or not mi.variant().startswith("llvm_ad_rgb"):
        mi.set_variant("llvm_ad_rgb")
    mi.Thread.thread().file_resolver().append(str(ROOT / "scenes"))
    tool_key = hashlib.sha256(inspect.getsource(inspect.getmodule(generate)).encode()).hexdigest()
    entries = []
    for name in sorted({**_registry.PLUGINS, **_registry.TEXTURES}):
        decl = _registry.declaration(name)
        module = _registry.MODULES[name]
        source = _module_source(name)
        doc = plugin_docstring(name)
        entries.append((name, decl.kind, decl.class_name))
        xml = xml_example(doc)
        pictures = None
        if xml is not None:
            key = hashlib.sha256((tool_key + source).encode()).hexdigest()
            key_file = pictures_dir / f"{name}.key"
            cached = {"render": pictures_dir / f"{name}.png",
                      "lobes": pictures_dir / f"{name}_lobes.png" if decl.kind == "bsdf" else None,
                      "note": ""}
            if (key_file.exists() and key_file.read_text().split("\n", 1)[0] == key
                    and all(p is None or p.exists() for p in (cached["render"], cached["lobes"]))):
                cached["note"] = key_file.read_text().split("\n", 1)[1]
                pictures = cached
            else:
                logger.info(f"plugin_pages: rendering {name}")
                try:
                    pictures = make_pictures(name, decl.kind, xml, pictures_dir)
                except Exception as exc:  # the page says what failed; -W turns the warning into a failure
                    logger.warning(f"plugin_pages: the XML example of '{name}' could not be rendered: {exc}")
                    pictures = None
                else:
                    key_file.write_text(key + "\n" + pictures["note"])
        _write_if_changed(out_dir / f"{name}.rst", page(name, decl, doc, pictures, module))
    _write_if_changed(out_dir / "index.rst", index_page(entries))


def setup(app):
    app.connect("builder-inited", generate)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
