"""Rasterizer exactness on small cases: coverage, fill rule, depth order, barycentrics, projection."""

import mitsuba_shade  # noqa: F401  (sets up LLVM before mitsuba/drjit)
import mitsuba as mi
import numpy as np
import pytest


from mitsuba_shade.raster import Camera, pipeline

#: Raster size of the 2D cases: big enough for slivers and fans, tiny to run.
SIZE = 24


#: The two enumerations every test of this module runs with (the ``options``
#: fixture): fragment batches only, and the per-triangle loop for boxes up to
#: the default small-box bound (every box of a SIZE^2 raster).
ENUMERATIONS = {"fragments": pipeline.RasterOptions(small_box=0), "loop": pipeline.RasterOptions()}


@pytest.fixture(params=list(ENUMERATIONS))
def options(request):
    """The RasterOptions of the enumeration under test."""
    return ENUMERATIONS[request.param]


def raster2d(xs, ys, faces, options, inv_z=None, width=SIZE, height=SIZE, **kwargs):
    n = len(xs)
    inv_z = np.ones(n) if inv_z is None else inv_z
    faces = np.asarray(faces, dtype=np.uint32).reshape(-1, 3)
    return pipeline.rasterize(mi.Float(np.asarray(xs, np.float32)), mi.Float(np.asarray(ys, np.float32)),
                              mi.Float(np.asarray(inv_z, np.float32)), [mi.UInt32(faces[:, c]) for c in range(3)],
                              width, height, options=options, **kwargs)


def triangle_image(vb):
    return np.asarray(vb.triangle, dtype=np.int64).reshape(vb.height, vb.width)


def analytic_cover(v, width, height):
    """Reference coverage in float64: strict edge test, top-left rule on ties (same convention)."""
    ys, xs = np.mgrid[0:height, 0:width] + 0.5
    area = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[1][1] - v[0][1]) * (v[2][0] - v[0][0])
    sign = 1.0 if area > 0 else -1.0
    inside = np.ones_like(xs, dtype=bool)
    for a, b in ((1, 2), (2, 0), (0, 1)):
        (ax, ay), (bx, by) = v[a], v[b]
        e = sign * ((bx - ax) * (ys - ay) - (by - ay) * (xs - ax))
        dx, dy = sign * (bx - ax), sign * (by - ay)
        top_left = dy < 0 or (dy == 0 and dx > 0)
        inside &= (e > 0) | ((e == 0) & top_left)
    return inside


# Vertices on a 1/8-pixel grid: float32 edge functions are then exact, so the
# float64 reference must agree on every pixel, ties included.
@pytest.mark.parametrize("vertices", [
    [(2.375, 3.125), (20.75, 5.875), (9.25, 21.375)],  # generic, one winding
    [(2.375, 3.125), (9.25, 21.375), (20.75, 5.875)],  # same, other winding
    [(0.5, 0.5), (12.5, 0.5), (0.5, 12.5)],      # edges through pixel centres: the tie rule decides
    [(1.0, 1.0), (23.0, 2.0), (3.0, 1.5)],       # sliver
    [(-30.0, -10.0), (60.0, -5.0), (5.0, 70.0)],  # larger than the raster
])
def test_single_triangle_covers_the_analytic_pixel_set(vertices, options):
    vb = raster2d([v[0] for v in vertices], [v[1] for v in vertices], [0, 1, 2], options)
    expected = analytic_cover([np.array(v, float) for v in vertices], SIZE, SIZE)
    got = triangle_image(vb) == 0
    assert expected.sum() > 0
    np.testing.assert_array_equal(got, expected)


def test_triangles_sharing_edges_cover_each_pixel_exactly_once(options):
    # A jittered grid whose vertices often sit exactly on pixel centres/edges:
    # every pixel inside the grid's hull must be covered by exactly one triangle.
    rng = np.random.default_rng(7)
    g = 7
    gx, gy = np.meshgrid(np.linspace(-2, SIZE + 2, g), np.linspace(-2, SIZE + 2, g))
    jitter = rng.choice([0.0, 0.5, 0.25, 0.37], size=gx.shape)
    gx = np.round(gx * 2) / 2 + jitter
    gy = np.round(gy * 2) / 2 + jitter[::-1]
    idx = np.arange(g * g).reshape(g, g)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    counts = np.zeros((SIZE, SIZE), int)
    for t in range(len(faces)):  # the reference: each triangle alone (test-side loop over 72 triangles)
        counts += triangle_image(raster2d(gx.ravel(), gy.ravel(), faces[t], options)) == 0
    assert counts.max() == 1 and counts.min() == 1
    together = triangle_image(raster2d(gx.ravel(), gy.ravel(), faces, options))
    assert (together != pipeline.NO_TRIANGLE).all()


def test_fan_around_a_pixel_centre_covers_it_once(options):
    centre = (10.5, 10.5)
    angles = np.linspace(0, 2 * np.pi, 9)[:-1]
    xs = [centre[0]] + list(centre[0] + 8 * np.cos(angles))
    ys = [centre[1]] + list(centre[1] + 8 * np.sin(angles))
    faces = [[0, 1 + k, 1 + (k + 1) % 8] for k in range(8)]
    owners = [triangle_image(raster2d(xs, ys, f, options))[10, 10] == 0 for f in faces]
    assert sum(owners) == 1


def test_nearest_triangle_wins_whatever_the_order(options):
    xs = [2, 20, 10, 2, 20, 10]
    ys = [2, 2, 20, 2, 2, 20]
    inv_z = [1 / 2.0] * 3 + [1 / 5.0] * 3  # triangle 0 at z = 2, triangle 1 at z = 5
    for order in ([0, 1, 2, 3, 4, 5], [3, 4, 5, 0, 1, 2]):
        vb = raster2d(xs, ys, order, options, inv_z)
        img = triangle_image(vb)
        near_id = 0 if order[0] == 0 else 1
        covered = img != pipeline.NO_TRIANGLE
        assert covered.sum() > 50 and (img[covered] == near_id).all()
        np.testing.assert_allclose(np.asarray(vb.depth), 2.0, rtol=1e-5)


def test_batched_fragments_give_the_same_visibility(options):
    rng = np.random.default_rng(3)
    xs, ys = rng.uniform(-3, SIZE + 3, 60), rng.uniform(-3, SIZE + 3, 60)
    inv_z = rng.uniform(0.1, 1.0, 60)
    faces = np.arange(60)
    whole = raster2d(xs, ys, faces, options, inv_z)
    # many batches, triangles split across them (the fragment enumeration: the loop has no batches)
    batched = raster2d(xs, ys, faces, pipeline.RasterOptions(batch_fragments=37, small_box=0), inv_z)
    np.testing.assert_array_equal(triangle_image(whole), triangle_image(batched))


def camera_case():
    camera = Camera.look_at([0.3, 0.2, 3.0], [0, 0, 0], [0, 1, 0], 50.0, 40, 30)
    tri = np.array([[-1.0, -0.8, 0.2], [1.2, -0.5, -0.6], [0.1, 1.0, -0.1]])
    return camera, tri


def test_projection_matches_mitsuba_sensor_rays():
    camera, _ = camera_case()
    sensor = mi.load_dict({"type": "perspective", "fov": camera.fov_x, "fov_axis": "x",
                           "to_world": mi.ScalarTransform4f(camera.to_world),
                           "film": {"type": "hdrfilm", "width": camera.width, "height": camera.height}})
    px, py = np.array([0.5, 7.25, 39.5, 20.0]), np.array([0.5, 28.75, 3.0, 15.0])
    rays, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(px / camera.width, py / camera.height), mi.Point2f(0.5, 0.5))
    points = rays.o + 2.5 * rays.d
    x, y, _ = pipeline.project(pipeline.to_camera(points, camera.world_to_camera), camera.focal_pixels,
                               camera.width, camera.height)
    np.testing.assert_allclose(np.asarray(x), px, atol=1e-3)
    np.testing.assert_allclose(np.asarray(y), py, atol=1e-3)


def test_barycentrics_are_perspective_correct_and_sum_to_one(options):
    camera, tri = camera_case()
    points = mi.Point3f(*(mi.Float(tri[:, c]) for c in range(3)))
    p_cam = pipeline.to_camera(points, camera.world_to_camera)
    x, y, inv_z = pipeline.project(p_cam, camera.focal_pixels, camera.width, camera.height)
    faces = [mi.UInt32([0]), mi.UInt32([1]), mi.UInt32([2])]
    vb = pipeline.rasterize(x, y, inv_z, faces, camera.width, camera.height, options=options)
    bary = np.stack([np.asarray(vb.barycentric[c]) for c in range(3)], -1)
    assert len(bary) > 100
    np.testing.assert_allclose(bary.sum(-1), 1.0, atol=1e-5)
    # Reference: intersect each pixel-centre ray with the triangle's plane.
    covered = np.asarray(vb.covered)
    px, py = covered % camera.width + 0.5, covered // camera.width + 0.5
    f = camera.focal_pixels
    d_cam = np.stack([-(px - camera.width / 2) / f, -(py - camera.height / 2) / f, np.ones_like(px)], -1)
    d = d_cam @ camera.to_world[:3, :3].T
    o = camera.origin
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    normal = np.cross(e1, e2)
    t = ((tri[0] - o) @ normal) / (d @ normal)
    hit = o + t[:, None] * d
    # Barycentrics of the hit point by solving hit = v0 + b1 e1 + b2 e2.
    solve = np.linalg.lstsq(np.stack([e1, e2], 1), (hit - tri[0]).T, rcond=None)[0].T
    np.testing.assert_allclose(bary[:, 1:], solve, atol=2e-4)
    depth = (hit - o) @ camera.to_world[:3, 2]
    np.testing.assert_allclose(np.asarray(vb.depth), depth, rtol=1e-4)
    # The check has teeth: screen-space (affine, not perspective-corrected)
    # barycentrics of the same pixels, from the projected corners in float64,
    # differ from the true ones by far more than the tolerance above. A
    # rasterizer that skipped the 1/z correction would fail the first check.
    corners = tri @ camera.world_to_camera[:3, :3].T + camera.world_to_camera[:3, 3]
    sx = camera.width / 2 - f * corners[:, 0] / corners[:, 2]
    sy = camera.height / 2 - f * corners[:, 1] / corners[:, 2]
    area = (sx[1] - sx[0]) * (sy[2] - sy[0]) - (sy[1] - sy[0]) * (sx[2] - sx[0])
    affine_1 = ((sx[2] - sx[0]) * (py - sy[0]) - (sy[2] - sy[0]) * (px - sx[0])) / -area
    affine_2 = ((sx[1] - sx[0]) * (py - sy[0]) - (sy[1] - sy[0]) * (px - sx[0])) / area
    affine = np.stack([affine_1, affine_2], -1)
    assert np.abs(affine - solve).max() > 0.02  # 100x the tolerance of the perspective-correct check
    assert np.abs(affine - bary[:, 1:]).max() > 0.02


def test_interpolate_reproduces_linear_attributes(options):
    camera, tri = camera_case()
    points = mi.Point3f(*(mi.Float(tri[:, c]) for c in range(3)))
    p_cam = pipeline.to_camera(points, camera.world_to_camera)
    faces = [mi.UInt32([0]), mi.UInt32([1]), mi.UInt32([2])]
    geometry = pipeline.clip(p_cam, faces, camera.near, camera.far, camera.focal_pixels, camera.width, camera.height)
    x, y, inv_z = pipeline.project(geometry.positions, camera.focal_pixels, camera.width, camera.height)
    vb = pipeline.rasterize(x, y, inv_z, geometry.faces, camera.width, camera.height, options=options)
    # World position is linear on the triangle: interpolating it must land on the pixel's ray.
    world = pipeline.interpolate(points, geometry, vb)
    back = pipeline.to_camera(world, camera.world_to_camera)
    px, py, _ = pipeline.project(back, camera.focal_pixels, camera.width, camera.height)
    covered = np.asarray(vb.covered)
    np.testing.assert_allclose(np.asarray(px), covered % camera.width + 0.5, atol=2e-3)
    np.testing.assert_allclose(np.asarray(py), covered // camera.width + 0.5, atol=2e-3)
