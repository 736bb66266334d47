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
        # The mean squared distance over a sphere's surface is d^2 + R^2 (the tessellation moves it by < 1e-4).
        expected = 300.0 / (np.pi * (LIGHT_DISTANCE ** 2 + SPHERE_RADIUS ** 2))
        np.testing.assert_allclose(light.classic_intensity, expected, rtol=1e-5)
    else:
        np.testing.assert_allclose(light.classic_intensity, 3.0 / np.pi, rtol=1e-6)
    renderer = raster.Renderer(raster_scene)
    classic = renderer.render("phong", "classic")
    physical = renderer.render("phong", "bsdf")
    covered = physical[..., 0] > 0.01
    assert covered.sum() > 500
    ratio = classic[covered].mean(axis=0) / physical[covered].mean(axis=0)
    np.testing.assert_allclose(ratio, 1.0, atol=0.02)


# Cornell box panels at a small size: the walls' exposure does not depend on the resolution.
CORNELL_SIZE = 64


def test_classic_cornell_box_walls_are_not_blown_to_white():
    """Catches the classic model's Id taken at the distance from the light to the bounding box's centre: the
    Cornell box's point light hangs near the ceiling, 0.63 from the centre but about 1.4 from the walls on
    average, and without falloff every wall was lit as if at 0.63 (99th percentile 1.7, half the pixels
    white). With the area-weighted mean squared distance the classic panels stay below 1. Negative control:
    the old centre-distance intensity on the same scene exceeds 1, so the scene does test the choice."""
    from mitsuba_shade import io
    from mitsuba_shade.raster.scene import mean_squared_distance

    scene = io.load_scene("scenes/cornell_box.xml", {"res_x": CORNELL_SIZE, "res_y": CORNELL_SIZE})
    raster_scene = from_mitsuba(scene)
    light = raster_scene.lights[0]
    r2 = mean_squared_distance(raster_scene.meshes, light.vector)
    np.testing.assert_allclose(light.classic_intensity, light.intensity / (np.pi * r2), rtol=1e-9)
    for shading in ("flat", "phong"):
        image = raster.Renderer(raster_scene).render(shading, "classic")
        assert np.isfinite(image).all() and 0.1 < np.percentile(image, 99) < 1.0
    points = np.concatenate([m.positions for m in raster_scene.meshes])
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    light.classic_intensity = light.intensity / (np.pi * np.sum((light.vector - centre) ** 2))
    assert np.percentile(raster.Renderer(raster_scene).render("phong", "classic"), 99) > 1.0


def test_mean_squared_distance_is_exact_on_a_triangle():
    """The per-triangle second moment |c - p|^2 + sum |v - c|^2 / 12 against a Monte Carlo mean of uniform
    points on the triangle. Catches a wrong moment (1/6 instead of 1/12, or the centroid alone: both 21% off here)."""
    from mitsuba_shade.raster import Mesh
    from mitsuba_shade.raster.scene import mean_squared_distance

    corners = np.array([[0.0, 0, 0], [2, 0, 0], [0, 1, 0]])
    point = np.array([0.5, 0.5, 1.0])
    u, v = np.random.default_rng(1).random((2, 400_000))
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    samples = corners[0] + u[:, None] * (corners[1] - corners[0]) + v[:, None] * (corners[2] - corners[0])
    monte_carlo = np.mean(np.sum((samples - point) ** 2, axis=1))
    exact = mean_squared_distance([Mesh(corners, np.array([[0, 1, 2]]))], point)
    np.testing.assert_allclose(exact, monte_carlo, rtol=3e-3)
