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


def _slivers(size, m, seed):
    """Long thin triangles at every angle (near-horizontal and near-vertical edges, whose row crossings are
    the least well conditioned), some with corners on sample centres (ties of the fill rule), some reaching
    far beyond the raster."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-5, size + 5, (m, 2))
    length = rng.uniform(5, 3 * size, (m, 1))
    angle = rng.uniform(0, np.pi, (m, 1))
    angle[: m // 4] = rng.choice([0.0, np.pi / 2], (m // 4, 1)) + rng.normal(0, 1e-4, (m // 4, 1))
    b = a + length * np.hstack([np.cos(angle), np.sin(angle)])
    width = rng.uniform(0.05, 2.0, (m, 1)) * np.hstack([-np.sin(angle), np.cos(angle)])
    c = 0.5 * (a + b) + width
    v = np.stack([a, b, c], 1)
    v[: m // 8] = np.floor(v[: m // 8]) + 0.5  # corners on sample centres
    return v.reshape(-1, 2), rng.uniform(0.1, 1.0, 3 * m), np.arange(3 * m)


@pytest.mark.parametrize("seed", [3, 4])
def test_row_spans_keep_every_sample_of_thin_triangles(seed):
    """The loop visits only each row's span (:class:`pipeline.RowCrossings`): on slivers it must still find
    every sample the box walk of the fragment batches finds, bit for bit."""
    size = 64
    v, inv_z, faces = _slivers(size, 300, seed)

    def run(options):
        return raster2d(v[:, 0], v[:, 1], faces, options, inv_z, size, size)

    loop, fragments = run(RasterOptions(small_box=size * size)), run(RasterOptions(small_box=0))
    assert (triangle_image(fragments) != pipeline.NO_TRIANGLE).sum() > size * size // 4
    np.testing.assert_array_equal(triangle_image(loop), triangle_image(fragments))
    np.testing.assert_array_equal(np.asarray(loop.depth), np.asarray(fragments.depth))


def test_a_span_without_its_margin_loses_samples(monkeypatch):
    """Negative control of the test above: spans cut one sample inside the estimated crossings (margin -1
    instead of +1) drop covered samples of the slivers, and the comparison sees it."""
    size = 64
    v, inv_z, faces = _slivers(size, 300, 3)
    monkeypatch.setattr(pipeline, "SPAN_MARGIN", -1.0)
    loop = raster2d(v[:, 0], v[:, 1], faces, RasterOptions(small_box=size * size), inv_z, size, size)
    fragments = raster2d(v[:, 0], v[:, 1], faces, RasterOptions(small_box=0), inv_z, size, size)
    assert (triangle_image(loop) != triangle_image(fragments)).sum() > 0


def test_loop_lanes_follow_the_options():
    """The lane count per triangle is the options' (a stale module global would ignore them)."""
    assert RasterOptions(loop_lanes=1).lanes_per_triangle(10) == 1
    assert RasterOptions().lanes_per_triangle(10) == RasterOptions().max_lanes_per_triangle
    assert RasterOptions(loop_lanes=1 << 16, max_lanes_per_triangle=64).lanes_per_triangle(4096) == 16
    with pytest.raises(ValueError, match="small_box"):
        RasterOptions(small_box=-1)


def _front_layer_and_back_faces(size=64, cell=4, back_count=300, seed=5):
    """A grid of front faces at 1/z = 0.5 covering the raster, and back faces (listed first, so that they
    win depth ties by id) scattered in front of it, behind it, on it, and sloped through it."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, size, (back_count, 1, 2))
    corners = centres + rng.uniform(1, 5, (back_count, 1, 1)) * rng.uniform(-1, 1, (back_count, 3, 2))
    x, y = corners[..., 0], corners[..., 1]
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (y[:, 1] - y[:, 0]) * (x[:, 2] - x[:, 0])
    x[area < 0] = x[area < 0][:, [0, 2, 1]]  # positive area: a back face (y down)
    y[area < 0] = y[area < 0][:, [0, 2, 1]]
    kind = rng.integers(0, 4, back_count)
    depth = np.select([kind[:, None] == 0, kind[:, None] == 1, kind[:, None] == 2],
                      [rng.uniform(0.6, 0.9, (back_count, 3)), rng.uniform(0.2, 0.45, (back_count, 3)),
                       np.full((back_count, 3), 0.5)], rng.uniform(0.4, 0.6, (back_count, 3)))
    xs, ys, inv_z = list(x.ravel()), list(y.ravel()), list(depth.ravel())
    for j in range(0, size, cell):
        for i in range(0, size, cell):
            p00, p10, p01, p11 = (i, j), (i + cell, j), (i, j + cell), (i + cell, j + cell)
            for tri in ((p00, p01, p10), (p10, p01, p11)):  # negative area: front faces
                xs.extend(p[0] for p in tri)
                ys.extend(p[1] for p in tri)
                inv_z.extend([0.5] * 3)
    return np.array(xs), np.array(ys), np.array(inv_z), back_count


def test_hierarchical_z_changes_no_bit():
    """Dropping back faces the front faces' tiles hide gives the same visibility buffer bit for bit.

    Catches a depth bound that is optimistic (a back face in front of, on, or sloped through the front
    layer dropped although it wins a sample): the images would then differ where it shows.
    """
    x, y, inv_z, back_count = _front_layer_and_back_faces()
    faces = np.arange(len(x))
    on, off = (raster2d(x, y, faces, RasterOptions(hierarchical_z=flag), inv_z, 64, 64) for flag in (True, False))
    shown = triangle_image(off)
    assert 0 < (shown < back_count).sum() < shown.size  # some back faces win samples, the front layer the rest
    np.testing.assert_array_equal(triangle_image(on), shown)
    np.testing.assert_array_equal(np.asarray(on.depth), np.asarray(off.depth))
    np.testing.assert_array_equal(np.asarray(on.barycentric), np.asarray(off.barycentric))


def test_tile_test_drops_hidden_back_faces_and_keeps_every_visible_one():
    """The tile test itself: it drops back faces (or it would save nothing) and never one that shows."""
    import drjit as dr
    import mitsuba as mi

    x, y, inv_z, back_count = _front_layer_and_back_faces()
    faces = np.arange(len(x), dtype=np.uint32).reshape(-1, 3)
    shown = set(np.unique(triangle_image(raster2d(x, y, faces.ravel(), RasterOptions(hierarchical_z=False), inv_z,
                                                  64, 64))).tolist())
    f = [mi.UInt32(faces[:, c]) for c in range(3)]
    triangles = pipeline.ScreenTriangles.gather(mi.Float(x.astype(np.float32)), mi.Float(y.astype(np.float32)),
                                                mi.Float(inv_z.astype(np.float32)), f, 64, 64, False)
    target = pipeline.DepthTarget(dr.full(dr.uint64_array_t(mi.Float), 0xFFFFFFFFFFFFFFFF, 64 * 64), 64, 0.0,
                                  float("inf"))
    pipeline._loop_over_boxes(target, triangles, dr.compress(triangles.front & (triangles.count > 0)))
    back = dr.compress(~triangles.front & (triangles.count > 0))
    kept = set(np.asarray(pipeline._unoccluded(target, triangles, back)).tolist())
    # A quarter of the back faces lie wholly behind the layer; most of those (the ones whose box fits
    # 2 x 2 tiles) must go.
    assert dr.width(back) - len(kept) > dr.width(back) // 8
    visible_back = {t for t in shown if t < back_count}
    assert visible_back and visible_back <= kept
