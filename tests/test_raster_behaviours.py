"""The known behaviours of the shading frequencies, measured."""

import mitsuba_shade  # noqa: F401
import numpy as np
import trimesh


from mitsuba_shade import raster
from mitsuba_shade.raster import Camera, Light, Material, RasterScene

#: Highlight exponent: sharp enough that a coarse mesh's vertices miss the peak.
SHININESS = 60.0
#: Light directions swept around the sphere (the "rotating light").
LIGHT_ANGLES_DEG = np.linspace(0, 72, 7)
RESOLUTION = 64


def sphere_scene(subdivisions, light_position, kd, ks):
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    mesh = raster.mesh_from_trimesh(ico, "sphere", use_normals=True)
    camera = Camera.look_at([0, 0, 4], [0, 0, 0], [0, 1, 0], 40.0, RESOLUTION, RESOLUTION)
    return RasterScene([mesh], [Material(kd=np.full(3, kd), ks=np.full(3, ks), shininess=SHININESS)],
                       [Light("point", light_position, 1.0)], camera)


def peak_highlight(subdivisions, shading):
    peaks = []
    for angle in np.radians(LIGHT_ANGLES_DEG):
        light = 10 * np.array([np.sin(angle) * np.cos(0.3), np.sin(0.3), np.cos(angle)])
        image = raster.Renderer(sphere_scene(subdivisions, light, 0.0, 1.0)).render(shading, "classic")
        peaks.append(image.max())
    return np.array(peaks)


def test_gouraud_misses_the_highlight_on_coarse_meshes_and_converges():
    ratios = []
    for subdivisions in (1, 2, 3, 4):
        phong, gouraud = peak_highlight(subdivisions, "phong"), peak_highlight(subdivisions, "gouraud")
        # Phong's per-fragment peak is ~1 wherever the mirror point is visible.
        assert phong.min() > 0.95
        ratios.append(float((gouraud / phong).mean()))
    ratios = np.array(ratios)
    assert ratios[0] < 0.6, ratios            # coarse: the highlight falls between vertices
    assert np.all(np.diff(ratios) > 0), ratios  # refining recovers it step by step
    assert ratios[-1] > 0.9, ratios


def scanline_steps(shading):
    light = np.array([6.0, 5.0, 8.0])
    image = raster.Renderer(sphere_scene(2, light, 0.8, 0.0)).render(shading, "classic")[..., 0]
    covered = image > 0
    rows = slice(RESOLUTION // 2 - 8, RESOLUTION // 2 + 8)
    diffs = np.abs(np.diff(image[rows], axis=1))
    both = covered[rows][:, 1:] & covered[rows][:, :-1]
    # Stay away from the silhouette where coverage, not shading, changes.
    inner = both.copy()
    inner[:, 2:] &= both[:, :-2]
    inner[:, :-2] &= both[:, 2:]
    d = diffs[inner]
    return float((d < 1e-6).mean()), float(d.max() / d.mean())


def test_flat_shading_shows_steps_that_gouraud_and_phong_do_not():
    flat_zero_fraction, flat_jump = scanline_steps("flat")
    assert flat_zero_fraction > 0.5 and flat_jump > 4, (flat_zero_fraction, flat_jump)
    for shading in ("gouraud", "phong"):
        zero_fraction, jump = scanline_steps(shading)
        assert zero_fraction < 0.1 and jump < 3, (shading, zero_fraction, jump)
