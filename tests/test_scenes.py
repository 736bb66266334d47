"""Every scene in scenes/ loads, path-traces and rasterizes at a tiny size, and documents its parameters.

Parametrized over the files in scenes/, so a new scene is tested by being
added. A few scenes get a check of what they are meant to show.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from mitsuba_shade import io, raster
from mitsuba_shade.raster.scene import from_mitsuba

SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"
SCENES = sorted(SCENES_DIR.glob("*.xml"))
#: The tiny size of the smoke renders: every scene takes these three $-parameters.
TINY = {"spp": "2", "res_x": "32", "res_y": "18"}
#: Scenes the README, docs/images and the demo refer to by name.
KEPT = ("phong_vs_roughplastic", "cooktorrance_vs_roughconductor", "toon_bands", "textured")


def _ids(paths):
    return [p.stem for p in paths]


def test_the_curated_set_is_complete():
    """Catches: a kept scene renamed or removed (README, demo and images refer to it), a curated one missing."""
    names = {p.stem for p in SCENES}
    assert set(KEPT) <= names
    assert {"phong", "toon", "cooktorrance", "cooktorrance_beckmann_vs_roughconductor", "material_board",
            "shading_comparison", "cornell_box"} <= names


@pytest.mark.parametrize("path", SCENES, ids=_ids(SCENES))
def test_scene_opens_with_a_comment_listing_every_parameter(path):
    """Each scene opens with a comment saying what it shows and naming every ``<default>`` it declares with
    its default; every ``$name`` used is declared (else the scene would not load as is).
    Catches: an undocumented or renamed parameter, a $name with no default."""
    text = path.read_text()
    opening = re.match(r'\s*<scene version="[^"]+">\s*<!--(.*?)-->', text, re.S)
    assert opening, f"{path.name} does not open with a comment"
    comment = " ".join(opening.group(1).split())
    assert "Parameters" in comment
    defaults = dict(re.findall(r'<default name="(\w+)" value="([^"]*)"/>', text))
    assert set(TINY) <= set(defaults), f"{path.name} lacks one of the $-parameters {sorted(TINY)}"
    for name, value in defaults.items():
        assert re.search(rf"\b{name} \({re.escape(value)}\b", comment), f"{path.name}: '{name} ({value}' not listed"
    used = set(re.findall(r'\$(\w+)', re.sub(r"<!--.*?-->", "", text, flags=re.S)))
    assert used <= set(defaults), f"{path.name} uses undeclared {sorted(used - set(defaults))}"


@pytest.mark.parametrize("path", SCENES, ids=_ids(SCENES))
def test_scene_path_traces_and_rasterizes_at_a_tiny_size(path):
    """Path tracer and every rasterizer frequency x model: finite, not black.
    Catches: a scene that does not load (a missing mesh, a bad parameter), one the rasterizer refuses (a
    non-mesh shape, an area light only), an unlit or NaN scene."""
    scene = io.load_scene(path, TINY)
    image = np.asarray(io.render(scene, spp=2), dtype=np.float32)[..., :3]
    assert image.shape == (18, 32, 3)
    assert np.isfinite(image).all() and image.mean() > 0.01
    renderer = raster.Renderer(from_mitsuba(scene))
    for shading in raster.FREQUENCIES:
        for model in raster.MODELS:
            frame = renderer.render(shading, model)
            assert frame.shape == (18, 32, 3)
            assert np.isfinite(frame).all() and frame.mean() > 0.01, (shading, model)


def _columns(image, count):
    """``count`` equal vertical strips of an image (one object each in a row of objects)."""
    width = image.shape[1] // count
    return [image[:, i * width:(i + 1) * width] for i in range(count)]


def test_shading_comparison_frequencies_differ_most_on_the_coarsest_sphere():
    """On icospheres 1..4 flat and Gouraud differ from Phong, most on the coarsest sphere, and Gouraud's
    highlight peak on subdivision 1 falls short of Phong's while on subdivision 4 it nearly reaches it.
    Catches: the scene no longer shows what its comment promises (meshes with file normals, a highlight too
    broad to be missed, objects out of frame)."""
    scene = io.load_scene(SCENES_DIR / "shading_comparison.xml", {"res_x": "480", "res_y": "200"})
    renderer = raster.Renderer(from_mitsuba(scene))
    frames = {f: renderer.render(f, "classic") for f in raster.FREQUENCIES}
    strips = {f: _columns(frames[f], 5) for f in frames}
    flat_gap = [np.abs(a - b).mean() for a, b in zip(strips["flat"], strips["phong"])]
    assert flat_gap[0] > 2 * flat_gap[3]
    peaks = {f: [s.max() for s in strips[f]] for f in ("gouraud", "phong")}
    assert peaks["gouraud"][0] < 0.8 * peaks["phong"][0]
    assert peaks["gouraud"][3] > 0.85 * peaks["phong"][3]
    for strip in strips["phong"]:  # every object in its strip
        assert strip.max() > 0.3


def test_cornell_box_walls_face_inward_and_have_their_colours():
    """Left wall red, right wall green, in both renderers (one-sided BSDFs: a wall turned outward is black).
    Catches: a wall's rotation sign flipped, walls swapped."""
    defines = {"spp": "8", "res_x": "64", "res_y": "64"}
    scene = io.load_scene(SCENES_DIR / "cornell_box.xml", defines)
    path = np.asarray(io.render(scene, spp=8), dtype=np.float32)[..., :3]
    bsdf = raster.Renderer(from_mitsuba(scene)).render("phong", "bsdf")
    for image in (path, bsdf):
        left, right = image[20:44, 1:6].mean(axis=(0, 1)), image[20:44, -6:-1].mean(axis=(0, 1))
        assert left[0] > 2 * left[1] and left[0] > 0.05, left
        assert right[1] > 2 * right[0] and right[1] > 0.05, right
        floor = image[-4:, 24:40].mean()
        assert floor > 0.02
