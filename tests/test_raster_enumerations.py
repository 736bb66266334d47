"""The rasterizer's two enumerations (per-triangle loop, fragment batches) agree bit for bit.

Kept apart from the exactness tests, which run every case once per enumeration:
this one compares the enumerations itself.
"""

import mitsuba_shade  # noqa: F401  (sets up LLVM before mitsuba/drjit)
import mitsuba as mi
import numpy as np
import pytest

mi.set_variant("llvm_ad_rgb")

from mitsuba_shade.raster import pipeline  # noqa: E402
from test_raster_exactness import raster2d, triangle_image  # noqa: E402


@pytest.mark.parametrize("loop_lanes", [1, pipeline.LOOP_LANES])  # 1: one lane per triangle, else several
def test_loop_and_fragment_enumerations_agree_bit_for_bit(loop_lanes, monkeypatch):
    """Small and large boxes in one mesh: the split between the two enumerations changes nothing."""
    monkeypatch.setattr(pipeline, "LOOP_LANES", loop_lanes)
    rng = np.random.default_rng(11)
    size, m = 96, 400
    centres = rng.uniform(-10, size + 10, (m, 1, 2))
    scale = np.where(rng.uniform(size=(m, 1, 1)) < 0.1, 60.0, rng.uniform(1, 12, (m, 1, 1)))  # 10% large
    v = (centres + scale * rng.uniform(-1, 1, (m, 3, 2))).reshape(-1, 2)
    inv_z = rng.uniform(0.1, 1.0, 3 * m)
    faces = np.arange(3 * m)
    split = raster2d(v[:, 0], v[:, 1], faces, inv_z, size, size, small_box=256)
    loop = raster2d(v[:, 0], v[:, 1], faces, inv_z, size, size, small_box=size * size)
    fragments = raster2d(v[:, 0], v[:, 1], faces, inv_z, size, size, small_box=0)
    assert (triangle_image(fragments) != pipeline.NO_TRIANGLE).sum() > size * size // 2
    for vb in (split, loop):
        np.testing.assert_array_equal(triangle_image(vb), triangle_image(fragments))
        np.testing.assert_array_equal(np.asarray(vb.depth), np.asarray(fragments.depth))
        np.testing.assert_array_equal(np.asarray(vb.barycentric), np.asarray(fragments.barycentric))
