"""Labels of the raster strips (``raster.strip``): the objects of a tessellation comparison named by subdivision.

The shading comparison's panels show icospheres of subdivision 1 to 4 and a torus, which Mitsuba merges into
meshes by BSDF; the labels come from the connected pieces of those meshes, placed under each piece's
projected outline, and drawn into every panel of the demo's strip.
"""

from pathlib import Path

import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.raster import strip
from mitsuba_shade.raster.scene import from_mitsuba

COMPARISON = Path("scenes/shading_comparison.xml")
#: Film of the comparison in these tests: half the scene's 480 x 200 (labels still fit between objects).
SIZE = {"res_x": 240, "res_y": 100}


@pytest.fixture
def comparison():
    return from_mitsuba(io.load_scene(COMPARISON, SIZE))


def test_comparison_objects_are_labelled_by_subdivision_left_to_right(comparison):
    """Catches: the merged icospheres labelled as one mesh (one label with 6800 triangles), a wrong
    subdivision or triangle count, labels placed at the wrong object (the scene orders them left to
    right, subdivision 1 to 4, then the torus)."""
    labels = sorted(strip.object_labels(comparison))
    assert [title for _, _, title, _ in labels] == ["sub 1", "sub 2", "sub 3", "sub 4", ""]
    assert [detail for *_, detail in labels] == [f"{n} triangles" for n in (80, 320, 1280, 5120, 120)]
    xs = np.array([x for x, *_ in labels])
    expected = (np.arange(5) + 0.5) * SIZE["res_x"] / 5  # the objects sit about a fifth of the width apart
    assert np.abs(xs - expected).max() < 0.06 * SIZE["res_x"]
    assert all(0.5 * SIZE["res_y"] < top < SIZE["res_y"] for _, top, *_ in labels)  # under the objects


def test_a_scene_of_one_tessellation_gets_no_object_labels():
    """Negative control: only a comparison of subdivisions is labelled; the Cornell box (walls, boxes, two
    spheres of one subdivision) is not, so the demo's other strips stay clean."""
    scene = from_mitsuba(io.load_scene("scenes/cornell_box.xml", {"res_x": 32, "res_y": 32}), 2)
    assert strip.object_labels(scene) == []
    assert strip.icosphere_level(42, 80) == 1 and strip.icosphere_level(42, 81) is None


def test_draw_text_writes_white_on_its_box_and_clips_at_the_border():
    """Catches: text drawn outside its box, a label at the image border raising (numpy shape mismatch), or
    nothing drawn."""
    image = np.full((40, 60, 3), 0.5, np.float32)
    strip.draw_text(image, "sub 4", 30, 10, 2)
    lit = image[..., 0] == strip.TEXT_VALUE
    boxed = image[..., 0] != 0.5
    assert lit.sum() > 40 and boxed.sum() > lit.sum()
    rows, cols = np.nonzero(boxed)
    assert rows.min() >= 8 and rows.max() < 10 + 20 and abs((cols.min() + cols.max()) / 2 - 30) <= 2
    edge = np.full((20, 20, 3), 0.5, np.float32)
    strip.draw_text(edge, "1280 triangles", 2, 15, 2)  # mostly outside: cut off, not an error
    assert (edge[..., 0] == strip.TEXT_VALUE).any()


def test_demo_strip_draws_the_labels_in_every_panel(comparison):
    """The demo's raster row of the comparison: every one of its five panels has label text under each
    object (white pixels in the label rows), where the unlabelled panels have none."""
    from mitsuba_shade.commands.demo import DEMO_RASTER_PANELS, _demo_raster_row

    scene = io.load_scene(COMPARISON, SIZE)
    row = _demo_raster_row(scene)
    labels = strip.object_labels(comparison)
    width, height = SIZE["res_x"], SIZE["res_y"]
    columns = max(1, min(len(DEMO_RASTER_PANELS), strip.MAX_STRIP_WIDTH // width))
    cell = row.shape[0] // -(-len(DEMO_RASTER_PANELS) // columns)
    band = cell - height
    for k in range(len(DEMO_RASTER_PANELS)):
        top, left = (k // columns) * cell + band, (k % columns) * width
        panel = row[top: top + height, left: left + width]
        for x, y, *_ in labels:
            window = panel[int(y): int(y) + 24, max(0, int(x) - 20): int(x) + 20, 0]
            assert (window == strip.TEXT_VALUE).sum() > 10, (k, x)
