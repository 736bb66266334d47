"""Bad and awkward input: behind the camera, near-plane crossing, degenerate, NaN, empty, unlit, huge."""

import mitsuba_shade  # noqa: F401
import mitsuba as mi
import numpy as np
import pytest


from mitsuba_shade import raster
from mitsuba_shade.io import InputError
from mitsuba_shade.raster import Camera, Light, Material, Mesh, RasterScene, SceneError, pipeline
from mitsuba_shade.raster.scene import to_mitsuba_mesh

WIDTH, HEIGHT = 40, 30
CAMERA = Camera.look_at([0, 0, 0], [0, 0, -1], [0, 1, 0], 60.0, WIDTH, HEIGHT)
LIGHT = Light("point", [0, 5, 0], 10.0)


def render(positions, faces, lights=(LIGHT,), shading="flat", **kwargs):
    scene = RasterScene([Mesh(positions, faces)], [Material(kd=np.full(3, 0.5))], list(lights), CAMERA)
    return raster.Renderer(scene).render(shading, "classic", **kwargs)


def pixel_rays():
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH] + 0.5
    f = CAMERA.focal_pixels
    d_cam = np.stack([-(xs - WIDTH / 2) / f, -(ys - HEIGHT / 2) / f, np.ones_like(xs)], -1)
    return d_cam @ CAMERA.to_world[:3, :3].T


def test_mesh_entirely_behind_the_camera_draws_nothing():
    image = render([[-1, -1, 3], [1, -1, 3], [0, 1, 3]], [[0, 1, 2]])
    assert np.all(image == 0)
    # Negative control: the same triangle mirrored in front of the camera is drawn (a renderer
    # that drew nothing at all would pass the check above).
    assert (render([[-1, -1, -3], [1, -1, -3], [0, 1, -3]], [[0, 1, 2]]).sum(-1) > 0).sum() > 20


def test_triangles_crossing_the_near_plane_are_clipped_not_wrapped():
    # A floor quad at y = -1 from 50 in front of the eye to 50 behind it.
    extent = 50.0
    positions = [[-extent, -1, -extent], [extent, -1, -extent], [extent, -1, extent], [-extent, -1, extent]]
    image = render(positions, [[0, 2, 1], [0, 3, 2]])
    covered = image.sum(-1) > 0
    d = pixel_rays()
    t = np.where(d[..., 1] < 0, -1.0 / np.minimum(d[..., 1], -1e-12), np.inf)
    hit = t[..., None] * d
    expected = (d[..., 1] < 0) & (np.abs(hit[..., 0]) < extent) & (np.abs(hit[..., 2]) < extent)
    assert not covered[: HEIGHT // 2].any()  # a wrapped triangle would paint the sky
    assert expected.sum() > 100
    assert (covered == expected).mean() > 0.99
    assert np.isfinite(image).all()


def test_near_plane_cuts_triangles_with_one_and_two_vertices_in_front():
    # Near = 1: a triangle with one vertex in front and one with two; the clipped
    # coverage must equal the part of each triangle beyond the near plane.
    camera = Camera.look_at([0, 0, 0], [0, 0, -1], [0, 1, 0], 90.0, WIDTH, HEIGHT, near=1.0)
    for positions in ([[-2, -0.5, -3], [2, -0.5, -3], [0, -0.5, 2]], [[-2, -0.5, 2], [2, -0.5, 2], [0, -0.5, -3]]):
        scene = RasterScene([Mesh(positions, [[0, 1, 2]])], [Material()], [LIGHT], camera)
        renderer = raster.Renderer(scene)
        geometry, visibility = renderer.visibility()
        depth = np.asarray(visibility.depth)
        assert len(depth) > 20
        assert depth.min() >= 1.0 - 1e-4
        # Two vertices in front (world z = -3 is in front) -> a quad, two triangles; one -> one.
        assert geometry.face_count == (2 if positions[2][2] == 2 else 1)
        image = renderer.render("flat", "classic")
        assert np.isfinite(image).all()


def test_degenerate_triangles_cover_nothing_and_make_no_nan():
    positions = [[-1, -1, -3], [1, -1, -3], [0, 1, -3], [2, 2, -3], [3, 3, -3]]
    # Triangle 1 is a segment (collinear), triangle 2 a point.
    faces = [[0, 1, 2], [0, 3, 4], [4, 4, 4]]
    scene = RasterScene([Mesh(positions, faces)], [Material()], [LIGHT], CAMERA)
    renderer = raster.Renderer(scene)
    _, visibility = renderer.visibility()
    assert set(np.unique(np.asarray(visibility.triangle))) == {0, 0xFFFFFFFF}
    for shading in raster.FREQUENCIES:
        assert np.isfinite(renderer.render(shading, "classic")).all()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_vertices_are_a_clear_error(bad):
    positions = np.array([[-1, -1, -3], [1, -1, -3], [0, 1, -3]], float)
    positions[1, 2] = bad
    with pytest.raises(SceneError, match="NaN or Inf"):
        Mesh(positions, [[0, 1, 2]], name="broken")
    # Through Mitsuba's loader too.
    scene = mi.load_dict({"type": "scene", "sensor": {"type": "perspective"}, "light": {"type": "point"},
                          "broken": to_mitsuba_mesh(Mesh(np.zeros((3, 3)), [[0, 1, 2]], name="broken"))})
    params = mi.traverse(scene)
    key = next(k for k in params.keys() if k.endswith("vertex_positions"))
    params[key] = mi.Float(positions.astype(np.float32).ravel())
    params.update()
    with pytest.raises(InputError, match="broken.*NaN or Inf"):
        raster.from_mitsuba(scene)


def test_empty_mesh_renders_the_background():
    scene = RasterScene([Mesh(np.zeros((0, 3)), np.zeros((0, 3), int))], [Material()], [LIGHT], CAMERA,
                        background=np.array([0.1, 0.2, 0.3]))
    image = raster.Renderer(scene).render("phong", "classic")
    np.testing.assert_allclose(image, np.broadcast_to([0.1, 0.2, 0.3], image.shape), rtol=1e-6)


def test_scene_without_lights_is_refused():
    with pytest.raises(SceneError, match="no point, directional or constant emitter"):
        render([[-1, -1, -3], [1, -1, -3], [0, 1, -3]], [[0, 1, 2]], lights=())


def test_a_huge_triangle_covers_every_pixel():
    big = 1e5
    image = render([[-big, -big, -10], [big, -big, -10], [0, big, -10]], [[0, 1, 2]], ssaa=2)
    assert (image.sum(-1) > 0).all()
    assert np.isfinite(image).all()


def test_non_mesh_shapes_are_tessellated_or_refused_by_name():
    base = {"type": "scene", "sensor": {"type": "perspective"}, "light": {"type": "point", "position": [0, 0, 5]}}
    sphere = raster.from_mitsuba(mi.load_dict(base | {"ball": {"type": "sphere", "radius": 0.5,
                                                              "center": [0, 0, 3]}}))
    assert len(sphere.meshes[0].faces) > 1000
    np.testing.assert_allclose(np.linalg.norm(sphere.meshes[0].positions - [0, 0, 3], axis=1), 0.5, rtol=1e-5)
    with pytest.raises(SceneError, match=r"tube.*Cylinder.*convert it to a mesh"):
        raster.from_mitsuba(mi.load_dict(base | {"tube": {"type": "cylinder"}}))


@pytest.mark.parametrize("options,message", [
    ({"shading": "wireframe"}, "shading frequency"),
    ({"model": "lambert"}, "shading model"),
    ({"ssaa": 0}, "ssaa"),
])
def test_bad_options_are_input_errors(options, message):
    scene = RasterScene([Mesh([[-1, -1, -3], [1, -1, -3], [0, 1, -3]], [[0, 1, 2]])], [Material()], [LIGHT], CAMERA)
    with pytest.raises(InputError, match=message):
        raster.render(scene, **options)


def test_backface_culling_keeps_every_front_face_of_a_floor_cut_at_the_near_plane():
    """Catches a wrong winding of the clip's new triangles (the second triangle of a cut quad).

    The floor faces the camera (counter-clockwise seen from above); near-plane
    clipping cuts one of its triangles into a quad (two triangles) and the
    other into one. With culling on, every one of them is a front face, so the
    covered pixels must be the same as with culling off.
    """
    extent = 50.0
    positions = [[-extent, -1, -extent], [extent, -1, -extent], [extent, -1, extent], [-extent, -1, extent]]
    scene = RasterScene([Mesh(positions, [[0, 2, 1], [0, 3, 2]])], [Material()], [LIGHT], CAMERA)
    renderer = raster.Renderer(scene)
    p_camera = pipeline.to_camera(renderer.device.positions, CAMERA.world_to_camera)
    near_cut = pipeline.clip(p_camera, renderer.device.faces, CAMERA.near, CAMERA.far, CAMERA.focal_pixels, WIDTH,
                             HEIGHT, guard_band=None)
    assert near_cut.face_count == 3  # the quad's two triangles and the single one: both clip cases present
    # (The frame then also clips them to the guard band: the clipped floor reaches far beyond the raster.)
    culled = renderer.render("flat", "classic", cull_backfaces=True).sum(-1) > 0
    unculled = renderer.render("flat", "classic").sum(-1) > 0
    assert unculled.sum() > 100
    np.testing.assert_array_equal(culled, unculled)
    # Negative control: the floor seen from below (winding reversed) is culled entirely.
    flipped = RasterScene([Mesh(positions, [[0, 1, 2], [0, 2, 3]])], [Material()], [LIGHT], CAMERA)
    assert not raster.Renderer(flipped).render("flat", "classic", cull_backfaces=True).any()


def test_backface_culling_of_a_closed_mesh_changes_no_pixel():
    """Catches culling the wrong side (front faces dropped): a closed sphere hides its back faces anyway."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=2)
    camera = Camera.look_at([0, 0, 4], [0, 0, 0], [0, 1, 0], 40.0, WIDTH, HEIGHT)
    scene = RasterScene([raster.mesh_from_trimesh(ico)], [Material()], [Light("point", [2, 3, 4], 10.0)], camera)
    renderer = raster.Renderer(scene)
    unculled = renderer.render("phong", "classic")
    assert (unculled.sum(-1) > 0).sum() > 200
    np.testing.assert_array_equal(renderer.render("phong", "classic", cull_backfaces=True), unculled)


TRIANGLE = [[-1, -1, -3], [1, -1, -3], [0, 1, -3]]


@pytest.mark.parametrize("faces,message", [
    (np.array([[0.5, 1.7, 2.2]]), "non-integer face index 0.5"),  # used to be truncated to (0, 1, 2)
    (np.array([[0, 1, np.nan]]), "NaN or Inf face indices"),
    ([[0, 1, -1]], "face index -1 outside its 3 vertices"),
    ([[0, 1, 3]], "face index 3 outside its 3 vertices"),
    (np.array([[True, False, True]]), "must be integer vertex indices"),
    ([0, 1], r"must be \(m, 3\)"),
])
def test_bad_face_arrays_are_refused_naming_the_mesh(faces, message):
    """Catches face arrays cast to uint32 silently (fractions truncated, NaN or -1 wrapped to huge indices)."""
    with pytest.raises(SceneError, match=rf"mesh 'tri'.*{message}"):
        Mesh(TRIANGLE, faces, name="tri")


def test_integral_float_faces_are_the_same_mesh():
    """Positive control: faces read as floats (np.loadtxt) but integral are accepted and draw the same."""
    as_float = render(TRIANGLE, np.array([[0.0, 1.0, 2.0]]))
    assert (as_float.sum(-1) > 0).sum() > 20
    np.testing.assert_array_equal(as_float, render(TRIANGLE, [[0, 1, 2]]))


@pytest.mark.parametrize("make,message", [
    (lambda: Material(kd=[np.nan, 0.2, 0.2]), "kd"),
    (lambda: Material(kd=-0.1), "kd"),
    (lambda: Material(ks=[0.1, -0.2, 0.1]), "ks"),
    (lambda: Material(shininess=0.0), "shininess"),
    (lambda: Material(bands=2.5), "bands"),
    (lambda: Light("point", [0, 5, 0], -1.0), "intensity"),
    (lambda: Light("point", [0, 5, 0], [1.0, np.nan, 1.0]), "intensity"),
    (lambda: Light("directional", [0, -1, 0], 1.0, classic_intensity=-2.0), "classic_intensity"),
])
def test_nan_or_negative_coefficients_are_refused_at_construction(make, message):
    """Catches NaN or negative kd, ks or light intensity reaching the shader (NaN or negative pixels)."""
    with pytest.raises(SceneError, match=message):
        make()


def test_coefficients_changed_after_construction_are_checked_by_the_renderer():
    scene = RasterScene([Mesh(TRIANGLE, [[0, 1, 2]])], [Material()], [Light("point", [0, 5, 0], 10.0)], CAMERA)
    scene.materials[0].kd = np.array([0.5, np.nan, 0.5])
    with pytest.raises(SceneError, match="material of mesh 'mesh'.*kd"):
        raster.Renderer(scene)
    scene.materials[0].kd = np.full(3, 0.5)
    scene.lights[0].intensity = np.full(3, -1.0)
    with pytest.raises(SceneError, match="intensity"):
        raster.Renderer(scene)


def test_nan_or_negative_values_read_from_a_mitsuba_scene_are_refused_naming_the_object():
    """Mitsuba's own checks do not cover values set afterwards (mi.traverse) or light intensities."""
    base = {"type": "scene", "sensor": {"type": "perspective"},
            "ball": {"type": "sphere", "center": [0, 0, 3], "bsdf": {"type": "diffuse"}},
            "lamp": {"type": "point", "position": [0, 0, 5], "intensity": {"type": "rgb", "value": [-1.0, 1.0, 1.0]}}}
    with pytest.raises(SceneError, match=r"emitter 'lamp'.*intensity \[-1.0, 1.0, 1.0\]"):
        raster.from_mitsuba(mi.load_dict(base))
    scene = mi.load_dict(base | {"lamp": {"type": "point", "position": [0, 0, 5]}})
    params = mi.traverse(scene)
    key = next(k for k in params.keys() if k.endswith("reflectance.value"))
    params[key] = mi.Float(float("nan"))
    params.update()
    with pytest.raises(SceneError, match="BSDF of shape .ball.: parameter .reflectance.value. is \\[nan\\]"):
        raster.from_mitsuba(scene)


def big_frame(width, height):
    camera = Camera.look_at([0, 0, 0], [0, 0, -1], [0, 1, 0], 60.0, width, height)
    return RasterScene([Mesh(TRIANGLE, [[0, 1, 2]])], [Material()], [LIGHT], camera)


def assert_refused_without_allocating(renderer, match, **options):
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(InputError, match=match) as caught:
        renderer.render("phong", "classic", **options)
    # The refusal comes before the z-buffer (8 bytes per sample, gigabytes here) is allocated.
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200 * 1024  # KiB
    assert "\n" not in str(caught.value)
    return str(caught.value)


def test_ssaa_16_at_4096_squared_is_refused_beyond_the_32_bit_sample_index():
    """Used to be a traceback: 4096^2 x 16^2 = 2^32 samples overflow the sample index."""
    message = assert_refused_without_allocating(raster.Renderer(big_frame(4096, 4096)), "32-bit sample index",
                                                ssaa=16)
    assert "4,294,967,296 samples" in message and "use ssaa " in message  # the parameter; the CLI says --ssaa


def test_a_frame_over_the_default_budget_is_refused_with_the_estimate_and_the_fix():
    """Used to run away in memory (ssaa 8 at 4096^2): the estimate is checked against the commands' budget."""
    from mitsuba_shade import io
    from mitsuba_shade.raster import api

    budget = io.memory_budget()
    side = int(np.sqrt(budget / api.BYTES_PER_SAMPLE / 4)) + 1  # at ssaa 2 the estimate exceeds the budget
    renderer = raster.Renderer(big_frame(side, side))
    message = assert_refused_without_allocating(renderer, r"GiB, more than the budget of .* GiB", ssaa=2)
    assert "use ssaa 1" in message  # the parameter; the CLI says --ssaa 1
    assert api.frame_memory_estimate(side, side, 2) > budget >= api.frame_memory_estimate(side // 2, side // 2, 2)


def test_the_memory_budget_is_an_option():
    """A stated budget replaces the default; the check counts every sample (negative control: a frame that fits)."""
    options = pipeline.RasterOptions(memory_budget=64 << 20)
    renderer = raster.Renderer(big_frame(1024, 1024), options=options)
    assert_refused_without_allocating(
        renderer, r"need about 128 MiB, more than the budget of 64 MiB \(RasterOptions.memory_budget\); "
                  "use a smaller resolution", ssaa=1)
    small = raster.Renderer(big_frame(64, 48), options=options)
    assert small.render("phong", "classic", ssaa=4).shape == (48, 64, 3)


def ray_cover(corners):
    """Reference coverage in float64: pixel-centre rays (from the eye at the origin) that hit the triangle."""
    d = pixel_rays()
    corners = np.asarray(corners, np.float64)
    planes = [np.cross(corners[(k + 1) % 3], corners[(k + 2) % 3]) for k in range(3)]  # edge planes through the eye
    volume = corners[0] @ planes[0]
    inside = np.ones(d.shape[:2], bool)
    for plane in planes:
        inside &= np.sign(volume) * (d @ plane) > 0
    return inside


@pytest.mark.parametrize("exponent", [16, 18, 19, 20, 24, 30])
@pytest.mark.parametrize("shape", ["around the view", "half plane", "far apex"])
def test_huge_coordinates_draw_what_they_cover(exponent, shape):
    """Catches the float32 overflow of the raster-space setup (at 1e19 a triangle around the view drew nothing).

    Triangles reaching far beyond the raster are clipped to the guard band in
    camera space first; the covered pixels must be those whose rays hit the
    triangle (float64 reference), and the image finite.
    """
    big = 10.0 ** exponent
    corners = {"around the view": [[-big, -big, -10], [big, -big, -10], [0, big, -10]],
               "half plane": [[0, -big, -10], [big, -big, -10], [0, big, -10]],
               "far apex": [[-1, -1, -10], [1, -1, -10], [0, big, -10]]}[shape]
    scene = RasterScene([Mesh(corners, [[0, 1, 2]])], [Material()], [LIGHT], CAMERA, ambient=np.full(3, 0.2))
    renderer = raster.Renderer(scene)
    _, visibility = renderer.visibility()
    covered = (np.asarray(visibility.triangle) != pipeline.NO_TRIANGLE).reshape(HEIGHT, WIDTH)
    expected = ray_cover(np.asarray(corners, np.float32))
    assert expected.sum() > 50
    np.testing.assert_array_equal(covered, expected)
    for shading in raster.FREQUENCIES:
        image = renderer.render(shading, "classic")
        assert np.isfinite(image).all() and (image >= 0).all()
        assert (image[covered] > 0).all()


def test_guard_band_clipping_changes_neither_coverage_nor_interpolation():
    """The guard-band path against the plain path on a triangle both can draw (1e4: beyond the band, no overflow).

    Catches wrong winding, lost pieces or wrong barycentric weights of the
    guard-band fan: same covered samples, same source triangle, interpolated
    world positions on each pixel's ray.
    """
    corners = np.array([[-1e4, -3e3, -10], [1e4, -2e3, -12], [500, 1e4, -9]])
    positions = mi.Point3f(*(mi.Float(corners[:, c]) for c in range(3)))
    p_camera = pipeline.to_camera(positions, CAMERA.world_to_camera)
    faces = [mi.UInt32([0]), mi.UInt32([1]), mi.UInt32([2])]
    results = []
    for guard_band in (pipeline.GUARD_BAND, None):
        geometry = pipeline.clip(p_camera, faces, CAMERA.near, CAMERA.far, CAMERA.focal_pixels, WIDTH, HEIGHT,
                                 guard_band=guard_band)
        x, y, inv_z = pipeline.project(geometry.positions, CAMERA.focal_pixels, WIDTH, HEIGHT)
        visibility = pipeline.rasterize(x, y, inv_z, geometry.faces, WIDTH, HEIGHT, CAMERA.near, CAMERA.far)
        world = pipeline.interpolate(positions, geometry, visibility)
        results.append((geometry.face_count, np.asarray(visibility.covered), np.asarray(world), visibility))
    (guarded_faces, guarded, guarded_world, vb), (plain_faces, plain, plain_world, _) = results
    assert guarded_faces > plain_faces == 1  # the guard path did cut the triangle
    np.testing.assert_array_equal(guarded, plain)
    assert len(plain) > 100
    # On the pixel's ray (through the eye at the origin): as close as the plain path gets (float32
    # interpolation of coordinates of 1e4 places a point to about 2e-3 pixels here).
    def ray_error(world):
        px, py, _ = pipeline.project(pipeline.to_camera(mi.Point3f(*world), CAMERA.world_to_camera),
                                     CAMERA.focal_pixels, WIDTH, HEIGHT)
        return max(np.abs(np.asarray(px) - (plain % WIDTH + 0.5)).max(),
                   np.abs(np.asarray(py) - (plain // WIDTH + 0.5)).max())

    assert ray_error(guarded_world) < max(2 * ray_error(plain_world), 1e-3) < 1e-2
    np.testing.assert_allclose(guarded_world, plain_world, rtol=1e-4, atol=1e-2)


def test_the_raster_and_the_path_tracer_share_one_budget(monkeypatch):
    """MITSUBA_SHADE_MEMORY_BUDGET bounds the rasterizer's frames too (one budget for every command)."""
    monkeypatch.setenv("MITSUBA_SHADE_MEMORY_BUDGET", "64M")
    renderer = raster.Renderer(big_frame(1024, 1024))
    message = assert_refused_without_allocating(renderer, r"more than the budget of 64 MiB", ssaa=1)
    assert "MITSUBA_SHADE_MEMORY_BUDGET" in message
    monkeypatch.setenv("MITSUBA_SHADE_MEMORY_BUDGET", "1G")
    assert raster.Renderer(big_frame(64, 48)).render("phong", "classic").shape == (48, 64, 3)


def test_the_memory_check_counts_the_triangles():
    """A 1M-triangle frame at 1024^2 peaks at several times its samples' memory (measured in
    bench/bench_raster.py): an estimate of the samples alone let it past a budget it then overran.
    Negative control: the same budget with a few triangles renders."""
    from mitsuba_shade.raster import api

    samples_only = api.frame_memory_estimate(64, 48, 1)
    many = 100_000
    assert api.frame_memory_estimate(64, 48, 1, triangles=many, vertices=3 * many) > samples_only + many * 300
    budget = samples_only + (1 << 20)  # room for the samples and a small mesh, not for 100k triangles
    rng = np.random.default_rng(2)
    vertices = rng.uniform(-1, 1, (3 * many, 3)) * 0.01
    scene = big_frame(64, 48)
    crowded = raster.Renderer(RasterScene([Mesh(vertices, np.arange(3 * many).reshape(-1, 3))], [Material()], [LIGHT],
                                          scene.camera), options=pipeline.RasterOptions(memory_budget=budget))
    assert_refused_without_allocating(crowded, r"100,000 triangles\) need about .* more than the budget", ssaa=1)
    small = raster.Renderer(scene, options=pipeline.RasterOptions(memory_budget=budget))
    assert small.render("phong", "classic").shape == (48, 64, 3)
