"""The frame's way back to the host: (h, w, 3) layout, background, supersampling, camera motion."""

import mitsuba_shade  # noqa: F401
import drjit as dr
import numpy as np
import pytest


from mitsuba_shade import raster
from mitsuba_shade.raster import Camera, Light, Material, Mesh, RasterScene, pipeline

WIDTH, HEIGHT = 40, 30
BACKGROUND = np.array([0.1, 0.2, 0.3])


def scene(camera=None):
    camera = camera or Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 40.0, WIDTH, HEIGHT)
    # A triangle over part of the view, and a colour per axis so that a channel mix-up shows.
    mesh = Mesh([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], [[0, 1, 2]])
    material = Material(kd=np.array([0.9, 0.5, 0.1]), ks=np.array([0.2, 0.3, 0.4]), shininess=8.0)
    return RasterScene([mesh], [material], [Light("point", [1, 2, 4], 3.0)], camera, ambient=np.full(3, 0.05),
                       background=BACKGROUND)


def reference(renderer, shading, model, ssaa):
    """The frame through the planar path: one Color3f image, channels stacked on the host."""
    geometry, visibility = renderer.visibility(ssaa)
    colors = renderer.shade_samples(geometry, visibility, shading, model)
    camera = renderer.scene.camera
    image = pipeline.resolve(pipeline.scatter_image(colors, visibility, BACKGROUND), camera.width, camera.height,
                             ssaa)
    dr.eval(image)
    return np.stack([np.asarray(image[c]) for c in range(3)], axis=-1).reshape(camera.height, camera.width, 3)


def test_frame_is_h_w_3_float32_with_the_background_where_nothing_is_drawn():
    renderer = raster.Renderer(scene())
    for ssaa in (1, 2):
        image = renderer.render("phong", "classic", ssaa=ssaa)
        assert image.shape == (HEIGHT, WIDTH, 3) and image.dtype == np.float32
        np.testing.assert_array_equal(image, reference(renderer, "phong", "classic", ssaa))
        empty = np.all(image == BACKGROUND.astype(np.float32), axis=-1)
        assert 0.2 * empty.size < empty.sum() < 0.9 * empty.size  # the triangle and the background both show
        assert np.all(image[0, 0] == BACKGROUND.astype(np.float32))


def test_frames_do_not_alias_each_other():
    renderer = raster.Renderer(scene())
    first = renderer.render("phong", "classic")
    kept = first.copy()
    first[...] = -1.0  # the caller owns the array: writing it changes nothing of later frames
    np.testing.assert_array_equal(renderer.render("phong", "classic"), kept)


def test_moving_camera_frames_match_fresh_renderers():
    """The camera's matrix and eye are opaque kernel inputs: a reused renderer sees each new pose."""
    s = scene()
    renderer = raster.Renderer(s)
    for angle in (0.0, 0.3, -0.5):
        camera = Camera.look_at([3 * np.sin(angle), 0.2, 3 * np.cos(angle)], [0, 0, 0], [0, 1, 0], 40.0,
                                WIDTH, HEIGHT)
        s.camera = camera
        moved = renderer.render("phong", "classic")
        fresh = raster.Renderer(scene(camera)).render("phong", "classic")
        np.testing.assert_array_equal(moved, fresh)


@pytest.mark.parametrize("ssaa", [2, 3])
def test_supersampled_pixels_are_the_means_of_their_sample_blocks(ssaa):
    """Catches a resolve that reads the wrong samples (e.g. ``+dx`` for ``+dy``).

    The expectation does not go through :func:`pipeline.resolve`: the same view
    rendered at ssaa times the resolution, averaged over ssaa x ssaa blocks with NumPy.
    """
    coarse = scene()
    fine = raster.Renderer(scene(coarse.camera.scaled(ssaa))).render("phong", "classic")
    expected = fine.reshape(HEIGHT, ssaa, WIDTH, ssaa, 3).mean(axis=(1, 3))
    got = raster.Renderer(coarse).render("phong", "classic", ssaa=ssaa)
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-7)
    # The blocks are not uniform (the triangle's edges and the highlight): picking any one
    # sample of each block, or the wrong ones, would differ.
    assert np.abs(fine[::ssaa, ::ssaa] - expected).max() > 0.05
