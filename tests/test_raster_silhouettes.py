"""Silhouettes of smooth-shaded meshes in the bsdf model: no black pixels where the path tracer has none.

The bug this catches: an interpolated vertex normal faces away from the eye
near a silhouette (the triangle itself faces the eye), so the view direction
is below the shading horizon, where a Mitsuba BSDF's eval and albedo are 0: the
rasterizer's one sample at the pixel centre painted the pixel black (144
pixels of the shading comparison at 480x200, 32 at 240x100), while Mitsuba's
film filter averages the same zero sliver with the lit rest of the pixel.
"""

from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401
from mitsuba_shade import io, raster
from mitsuba_shade.raster import shade

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "shading_comparison.xml"
WIDTH, HEIGHT = 240, 100
#: A pixel darker than this in every channel is black: the scene's constant emitter (0.05) lights every
#: surface and the background above it.
BLACK = 1e-3


def black_pixels(image) -> int:
    return int((np.asarray(image).max(axis=-1) < BLACK).sum())


@pytest.fixture
def scene():  # in the suite's default variant (llvm_ad_rgb), set by conftest's autouse fixture
    return io.load_scene(SCENE, {"res_x": str(WIDTH), "res_y": str(HEIGHT)})


def test_the_scene_has_pixel_centres_whose_view_is_below_the_shading_normal(scene):
    """Negative control: the cause is present in this scene. Mitsuba's own hits at the pixel centres include
    some whose ``si.wi`` is below ``si.sh_frame`` (there its BSDF is 0): without the rasterizer's bent normal,
    those pixels are the black ones."""
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH]
    position = mi.Point2f(mi.Float(((xs.ravel() + 0.5) / WIDTH).astype(np.float32)),
                          mi.Float(((ys.ravel() + 0.5) / HEIGHT).astype(np.float32)))
    ray, _ = scene.sensors()[0].sample_ray(0.0, 0.5, position, mi.Point2f(0.5))
    si = scene.ray_intersect(ray)
    below = si.is_valid() & (si.wi.z <= 0) & (dr.dot(si.n, -ray.d) > 0)
    assert int(np.asarray(below).sum()) > 10
    # ... and the BSDF answers 0 there, for any light direction above the surface
    n = si.n
    value = si.bsdf().eval(mi.BSDFContext(), si, si.to_local(mi.Vector3f(n)), below)
    assert np.asarray(dr.select(below, mi.Color3f(value).y, 0.0)).max() == 0.0


@pytest.mark.parametrize("shading", ["phong", "gouraud"])
def test_bsdf_model_has_no_black_silhouette_pixels_like_the_path_tracer(scene, shading):
    image = raster.render(scene, shading, "bsdf")
    reference = io.render(scene, spp=4)
    assert black_pixels(reference) == 0  # the path tracer has none
    assert black_pixels(image) == 0, f"{black_pixels(image)} black pixels in {shading} x bsdf"


def test_bent_normal_only_where_the_view_is_below_it():
    """The fix changes no normal that faces the eye, and lifts one facing away to just above the horizon."""
    view = mi.Vector3f(0, 0, 1)
    facing = dr.normalize(mi.Vector3f([0.3, -0.5], [0.1, 0.2], [0.9, 0.01]))
    bent = shade.visible_normal(facing, view)
    np.testing.assert_array_equal(np.array(bent), np.array(facing))
    away = dr.normalize(mi.Vector3f([0.9, 0.0], [0.0, 0.8], [-0.3, -0.6]))
    bent = shade.visible_normal(away, view)
    cos = np.array(dr.dot(bent, view))
    assert np.all(cos >= shade.VIEW_COS_MIN * 0.9999) and np.all(cos < 10 * shade.VIEW_COS_MIN)  # just above
    np.testing.assert_allclose(np.array(dr.norm(bent)), 1.0, atol=1e-6)
