"""The classic model's light mapping for Mitsuba scenes: Lambertian-equivalent exposure."""

import mitsuba_shade  # noqa: F401
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import raster
from mitsuba_shade.raster.scene import from_mitsuba

# A small sphere far from the light: the light's distance varies by +-1% over
# it, so the classic model (no per-fragment falloff, Id fixed at the centre)
# and the physical bsdf model must agree to about 2%.
LIGHT_DISTANCE = 10.0
SPHERE_RADIUS = 0.1


def scene_dict(emitter):
    return {
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 3.0,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 48, "height": 48}},
        "ball": {"type": "sphere", "radius": SPHERE_RADIUS,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.6, 0.4, 0.2]}}},
        "light": emitter,
    }


@pytest.mark.parametrize("emitter", [
    {"type": "point", "position": [0, 0, LIGHT_DISTANCE], "intensity": {"type": "rgb", "value": 300.0}},
    {"type": "directional", "direction": [0, 0, -1], "irradiance": {"type": "rgb", "value": 3.0}},
])
def test_classic_diffuse_matches_the_physical_lambertian(emitter):
    scene = mi.load_dict(scene_dict(emitter))
    raster_scene = from_mitsuba(scene)
    light = raster_scene.lights[0]
    if light.kind == "point":
        np.testing.assert_allclose(light.classic_intensity, 300.0 / (np.pi * LIGHT_DISTANCE ** 2), rtol=1e-6)
    else:
        np.testing.assert_allclose(light.classic_intensity, 3.0 / np.pi, rtol=1e-6)
    renderer = raster.Renderer(raster_scene)
    classic = renderer.render("phong", "classic")
    physical = renderer.render("phong", "bsdf")
    covered = physical[..., 0] > 0.01
    assert covered.sum() > 500
    ratio = classic[covered].mean(axis=0) / physical[covered].mean(axis=0)
    np.testing.assert_allclose(ratio, 1.0, atol=0.02)
