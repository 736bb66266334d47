"""The demo's ready-made lobe comparisons: which materials, from which scene files, in which views.

``mitsuba-shade demo`` and ``mitsuba-shade report`` write them
(``lobes_NAME.png``, ``.metrics.json``, ``.csv``) with
:func:`mitsuba_shade.compare.lobes.compare`; the materials are read from the
demo scenes, so a figure shows what the scene renders.
"""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np

from mitsuba_shade import io
from mitsuba_shade.compare import lobes
from mitsuba_shade.errors import InputError
from mitsuba_shade.measure.lobes import describe

#: Each demo comparison: (name, title, scene file, [(label, selector)], reference first). A selector picks
#: a shape's BSDF in the scene: the plugin/class name (as :func:`describe` spells it) and attribute values;
#: among several matches the leftmost shape (smallest bounding-box centre x) is taken.
DEMO_COMPARISONS = (
    ("phong_vs_roughplastic", "phong (Blinn and mirror lobes) against roughplastic at the equivalent roughness",
     "phong_vs_roughplastic.xml",
     [("roughplastic", ("roughplastic", {})),
      ("phong, Blinn lobe", ("phong", {"m_lobe": "blinn"})),
      ("phong, mirror lobe", ("phong", {"m_lobe": "blinn"}, "mirror"))]),
    ("cooktorrance_vs_roughconductor", "cooktorrance (Smith, V-cavity) against roughconductor",
     "cooktorrance_vs_roughconductor.xml",
     [("roughconductor", ("roughconductor", {})),
      ("cooktorrance, Smith", ("cooktorrance", {"m_shadowing": "smith"})),
      ("cooktorrance, V-cavity", ("cooktorrance", {"m_shadowing": "vcavity"}))]),
    ("toon_vs_diffuse", "toon bands against diffuse", "toon_bands.xml",
     [("diffuse", ("smoothdiffuse", {})),
      ("toon, 4 hard bands", ("toon", {"m_bands": 4})),
      ("toon, 3 smooth bands", ("toon", {"m_bands": 3}))]),
)


def _scene_bsdfs(scene):
    """``[(centre_x, type_name, bsdf)]`` of the scene's shapes, type names as :func:`describe` spells them."""
    out = []
    for shape in scene.shapes():
        extent = np.asarray(shape.bbox().extents(), dtype=np.float64)
        if extent.min() <= 1e-6:  # a flat shape: the stage's floor, not one of the material samples
            continue
        bsdf = shape.bsdf()
        name = type(bsdf).__name__
        name = (bsdf.class_name() if name == "BSDF" else name).removesuffix("BSDF").lower()
        out.append((float(shape.bbox().center().x), name, bsdf))
    return sorted(out, key=lambda item: item[0])


def find_bsdf(scene, kind: str, attributes: dict, scene_path=""):
    """The BSDF of the leftmost shape whose BSDF is ``kind`` with these plugin attributes.

    The scenes' shapes carry no ids, so the BSDF is recognised by its type and
    its parameters; the leftmost (smallest bounding-box centre x) among equal
    matches. Flat shapes (the floor the samples stand on) are not considered.
    """
    for _, name, bsdf in _scene_bsdfs(scene):
        if name == kind and all(getattr(bsdf, a, None) == v for a, v in attributes.items()):
            return bsdf
    wanted = kind + "".join(f", {a[2:]}={v}" for a, v in attributes.items())
    raise InputError(f"scene '{scene_path}' has no shape with a {wanted} BSDF; "
                     "add one or choose another scene folder")


def _with_lobe(bsdf, lobe: str):
    """A phong BSDF with every parameter of ``bsdf`` (read from the scene), only its lobe changed."""
    params = mi.traverse(bsdf)
    spec = {"type": "phong", "lobe": lobe}
    for key in ("diffuse_reflectance", "specular_reflectance", "exponent"):
        value = np.asarray(params[f"{key}.value"], dtype=np.float64).ravel()
        spec[key] = {"type": "rgb", "value": value.tolist()} if value.size == 3 else float(value[0])
    return mi.load_dict(spec)


def demo_comparison_materials(scenes_dir) -> list:
    """``[(name, title, {label: bsdf})]`` of :data:`DEMO_COMPARISONS`, each BSDF loaded from its scene file.

    The mirror-lobe phong is the scene's Blinn phong with only its lobe
    switched (same reflectances and exponent), as the scene shows one lobe.
    Labels end with the parameters the scene gave (:func:`describe`).
    """
    scenes_dir = Path(scenes_dir)
    out = []
    for name, title, scene_file, selectors in DEMO_COMPARISONS:
        path = io.check_scene_path(scenes_dir / scene_file)
        scene = io.load_scene(path)
        bsdfs = {}
        for label, selector in selectors:
            bsdf = find_bsdf(scene, selector[0], selector[1], path)
            if len(selector) > 2:
                bsdf = _with_lobe(bsdf, selector[2])
            bsdfs[f"{label}: {describe(bsdf)}"] = bsdf
        out.append((name, f"{title} ({scene_file})", bsdfs))
    return out


#: The demo's views and incident angles.
DEMO_VIEWS = ("polar", "slice", "albedo", "sphere")
DEMO_THETAS = (0, 30, 60, 80)


def demo_comparisons(scenes_dir: Path, out_dir: Path, force: bool = False, echo=None) -> list[lobes.Comparison]:
    """The ready-made comparisons (:data:`DEMO_COMPARISONS`) from the scene files in ``scenes_dir``.

    Writes ``out_dir/lobes_NAME.png``, ``.metrics.json`` beside it and
    ``lobes_NAME.csv``; every output is checked before anything is computed.
    """
    out_dir = Path(out_dir)
    targets = [(out_dir / f"lobes_{name}.png", out_dir / f"lobes_{name}.csv") for name, *_ in DEMO_COMPARISONS]
    for figure, csv in targets:
        lobes.check_outputs(figure, csv, force)
    materials = demo_comparison_materials(scenes_dir)
    results = []
    for (name, title, bsdfs), (figure, csv) in zip(materials, targets):
        results.append(lobes.compare(bsdfs, figure, DEMO_VIEWS, DEMO_THETAS, csv=csv, title=title, force=force,
                               name=name, echo=echo))
    return results
