"""The rasterizer's two enumerations (per-triangle loop, fragment batches) agree bit for bit.

Kept apart from the exactness tests, which run every case once per enumeration:
this one compares the enumerations itself.
"""

import mitsuba_shade  # noqa: F401  (sets up LLVM before mitsuba/drjit)
import numpy as np
import pytest

from mitsuba_shade.raster import pipeline
from mitsuba_shade.raster.pipeline import RasterOptions
from test_raster_exactness import raster2d, triangle_image


# 1: one lane per triangle; the default: several lanes share a triangle's rows.
@pytest.mark.parametrize("loop_lanes", [1, RasterOptions().loop_lanes])
def test_loop_and_fragment_enumerations_agree_bit_for_bit(loop_lanes):
    """Small and large boxes in one mesh: the split between the two enumerations changes nothing."""
    rng = np.random.default_rng(11)
    size, m = 96, 400
    centres = rng.uniform(-10, size + 10, (m, 1, 2))
    scale = np.where(rng.uniform(size=(m, 1, 1)) < 0.1, 60.0, rng.uniform(1, 12, (m, 1, 1)))  # 10% large
    v = (centres + scale * rng.uniform(-1, 1, (m, 3, 2))).reshape(-1, 2)
    inv_z = rng.uniform(0.1, 1.0, 3 * m)
    faces = np.arange(3 * m)

    def run(small_box):
        return raster2d(v[:, 0], v[:, 1], faces, RasterOptions(small_box=small_box, loop_lanes=loop_lanes), inv_z,
                        size, size)

    split, loop, fragments = run(256), run(size * size), run(0)
    assert (triangle_image(fragments) != pipeline.NO_TRIANGLE).sum() > size * size // 2
    for vb in (split, loop):
        np.testing.assert_array_equal(triangle_image(vb), triangle_image(fragments))
        np.testing.assert_array_equal(np.asarray(vb.depth), np.asarray(fragments.depth))
        np.testing.assert_array_equal(np.asarray(vb.barycentric), np.asarray(fragments.barycentric))


def test_loop_lanes_follow_the_options():
    """The lane count per triangle is the options' (a stale module global would ignore them)."""
    assert RasterOptions(loop_lanes=1).lanes_per_triangle(10) == 1
    assert RasterOptions().lanes_per_triangle(10) == RasterOptions().max_lanes_per_triangle
    assert RasterOptions(loop_lanes=1 << 16, max_lanes_per_triangle=64).lanes_per_triangle(4096) == 16
    with pytest.raises(ValueError, match="small_box"):
        RasterOptions(small_box=-1)
