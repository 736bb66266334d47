"""Shading models: the material mapping from Mitsuba BSDFs and the classic formula, evaluated exactly."""

import subprocess
import sys

import mitsuba_shade  # noqa: F401
import mitsuba as mi
import numpy as np
import pytest


from mitsuba_shade import raster
from mitsuba_shade.raster import Camera, Light, Material, Mesh, RasterScene
from mitsuba_shade.raster.scene import material_from_bsdf


def test_phong_bsdf_maps_to_the_classic_coefficients():
    bsdf = mi.load_dict({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.2, 0.1]},
                         "specular_reflectance": 0.25, "exponent": 42.0})
    material = material_from_bsdf(bsdf)
    np.testing.assert_allclose(material.kd, [0.6, 0.2, 0.1], rtol=1e-6)
    np.testing.assert_allclose(material.ks, 0.25, rtol=1e-6)
    assert material.shininess == pytest.approx(42.0)


def test_other_bsdfs_map_to_diffuse_only():
    material = material_from_bsdf(mi.load_dict({"type": "diffuse", "reflectance": {"type": "rgb",
                                                                                  "value": [0.1, 0.2, 0.3]}}))
    np.testing.assert_allclose(material.kd, [0.1, 0.2, 0.3], rtol=1e-6)
    np.testing.assert_array_equal(material.ks, 0.0)
    conductor = material_from_bsdf(mi.load_dict({"type": "roughconductor"}))
    np.testing.assert_array_equal(conductor.kd, 0.5)  # no constant diffuse colour: documented grey


def test_toon_bsdf_bands_are_read():
    material = material_from_bsdf(mi.load_dict({"type": "toon", "bands": 3, "smooth": 0.05,
                                                 "specular_reflectance": 0.4, "highlight_size": 0.2}))
    assert material.bands == 3 and material.smooth == pytest.approx(0.05)
    # The plugin's hard highlight band: lit where n.h >= cos(0.2 * 90 degrees).
    assert material.highlight_cos == pytest.approx(np.cos(np.radians(18.0)))
    np.testing.assert_allclose(material.ks, 0.4, rtol=1e-6)


@pytest.mark.parametrize("model", ["classic", "toon"])
def test_flat_face_colour_is_the_formula_at_the_centroid(model):
    # One quad facing the camera, lit by a point light: flat shading gives the quad (its two coplanar
    # triangles form one polygon) the classic (or toon) formula at the polygon's area-weighted centroid,
    # no distance falloff; so both triangles get the same colour (no seam along the diagonal).
    kd, ks, shininess, intensity, ambient = np.array([0.5, 0.3, 0.2]), np.array([0.4, 0.4, 0.4]), 8.0, 2.0, 0.1
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    faces = [[0, 1, 2], [0, 2, 3]]
    camera = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 30.0, 32, 32)
    light = np.array([2.0, 1.5, 2.0])
    scene = RasterScene([Mesh(positions, faces)], [Material(kd=kd, ks=ks, shininess=shininess)],
                        [Light("point", light, intensity)], camera, ambient=np.full(3, ambient))
    image = raster.Renderer(scene).render("flat", model)
    for face, pixel in ((0, (24, 20)), (1, (8, 12))):  # (row, col) well inside each triangle
        triangles = positions[np.array(faces)]  # the polygon's centroid: its triangles' centroids by area
        areas = 0.5 * np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]),
                                     axis=1)
        centroid = (areas[:, None] * triangles.mean(axis=1)).sum(axis=0) / areas.sum()
        n = np.array([0.0, 0.0, 1.0])
        l = (light - centroid) / np.linalg.norm(light - centroid)
        v = (camera.origin - centroid) / np.linalg.norm(camera.origin - centroid)
        h = (l + v) / np.linalg.norm(l + v)
        diffuse = l @ n if model == "classic" else np.floor(4 * (l @ n)) / 4
        specular = (n @ h) ** shininess
        if model == "toon":
            specular = float(specular >= 0.5)
        expected = kd * ambient + intensity * (kd * diffuse + ks * specular)
        np.testing.assert_allclose(image[pixel], expected, rtol=1e-4)
    # one polygon, one colour: a per-triangle centroid would give the two halves different colours
    np.testing.assert_array_equal(image[24, 20], image[8, 12])


def lit_quad(lights, shininess=1.0, ambient=0.1):
    """A unit quad in z = 0 facing the camera at z = 3, kd/ks coloured so that a channel mix-up shows."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    material = Material(kd=np.array([0.5, 0.3, 0.2]), ks=np.array([0.4, 0.5, 0.6]), shininess=shininess)
    camera = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 50.0, 32, 32)
    scene = RasterScene([Mesh(positions, [[0, 1, 2], [0, 2, 3]])], [material], lights, camera,
                        ambient=np.full(3, ambient))
    return scene, (material.kd.astype(np.float32) * np.float32(ambient))


@pytest.mark.parametrize("model", ["classic", "toon"])
def test_a_light_just_behind_the_surface_leaves_exactly_the_ambient_term(model):
    """Catches a specular (or toon highlight) term kept where l.n <= 0.

    The light sits just behind the quad, off to the side: l.n < 0 at every
    fragment while n.h is well above 0 (the half vector leans towards the eye),
    so with shininess 1 a kept specular term would add up to ks.
    """
    scene, ka_ia = lit_quad([Light("point", [1.5, 0.3, -0.05], 2.0)])
    image = raster.Renderer(scene).render("phong", model)
    covered = image.sum(-1) > 0
    assert covered.sum() > 300
    np.testing.assert_array_equal(image[covered], np.broadcast_to(ka_ia, image[covered].shape))
    # Negative control: the same light mirrored in front of the quad lights it well above the ambient term.
    front, _ = lit_quad([Light("point", [1.5, 0.3, 0.05], 2.0)])
    lit = raster.Renderer(front).render("phong", model)
    assert (lit[covered] > ka_ia + 0.05).any()


@pytest.mark.parametrize("model", ["classic", "toon"])
def test_the_ambient_term_is_added_once_whatever_the_number_of_lights(model):
    """Catches the ambient term added once per light: two lights of zero intensity give exactly ka Ia."""
    scene, ka_ia = lit_quad([Light("point", [1, 1, 2], 0.0), Light("directional", [0, 0, -1], 0.0)])
    image = raster.Renderer(scene).render("phong", model)
    covered = image.sum(-1) > 0
    assert covered.sum() > 300
    np.testing.assert_array_equal(image[covered], np.broadcast_to(ka_ia, image[covered].shape))


def _sphere_scene(bsdf):
    return mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 30, "to_world": mi.ScalarTransform4f().look_at([0, 0, 5], [0, 0, 0],
                                                                                               [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 48, "height": 48}},
        "light": {"type": "point", "position": [2, 2, 4], "intensity": {"type": "rgb", "value": 20.0}},
        "ambient": {"type": "constant", "radiance": {"type": "rgb", "value": 0.05}},
        "ball": {"type": "sphere", "bsdf": bsdf}})


def test_a_bsdf_without_classic_coefficients_gets_its_fitted_phong_once(capsys):
    """The bug: cooktorrance (no classic ks or exponent) drew a plain grey ball in the classic and toon
    models. Now its fitted phong's kd, ks, exponent are used (a highlight and the metal's colour), the
    renderer says so (for the strip's label), and stderr says so once however many frames are drawn."""
    from mitsuba_shade.raster import fallback

    gold = {"type": "cooktorrance", "material": "Au", "alpha": 0.2}
    renderer = raster.Renderer(raster.from_mitsuba(_sphere_scene(gold)))
    assert renderer.scene.materials[0].needs_fit and renderer.uses_fitted_phong("classic")
    assert not renderer.uses_fitted_phong("bsdf")
    classic = renderer.render("phong", "classic")
    renderer.render("phong", "toon")
    material = renderer.scene.materials[0]
    assert material.fitted and material.shininess > 1 and material.ks.max() > 0.1
    assert material.ks[0] > material.ks[2]  # gold: a warm specular colour, not grey
    # Negative control: the same frame with the fit switched off is the old grey ball (kd 0.5, ks 0).
    grey = raster.Renderer(raster.from_mitsuba(_sphere_scene(gold)))
    grey.scene.materials[0].needs_fit = False
    before = grey.render("phong", "classic")
    on_ball = np.abs(before - 0.05).max(axis=-1) > 1e-3  # the sphere's pixels (background: 0.05)
    ball, grey_ball = classic[on_ball], before[on_ball]
    assert np.ptp(grey_ball.mean(axis=0)) < 1e-6 and np.ptp(ball.mean(axis=0)) > 0.005  # coloured now
    # a highlight: the brightest pixel stands out from the median far more than on the grey ball
    assert ball.max() / np.median(ball) > 1.5 * grey_ball.max() / np.median(grey_ball)
    assert capsys.readouterr().err.count("fitted phong") == 1
    # Another scene with the same BSDF: the cached fit, no second message.
    again = raster.Renderer(raster.from_mitsuba(_sphere_scene(gold)))
    again.render("flat", "classic")
    assert again.scene.materials[0].fitted and "fitted phong" not in capsys.readouterr().err
    assert len(fallback._CACHE) >= 1


def test_bsdfs_with_classic_coefficients_or_plain_diffuse_are_not_fitted():
    """Negative control: phong's own coefficients and diffuse's exact kd are never replaced by a fit."""
    for spec in ({"type": "phong", "exponent": 20.0}, {"type": "diffuse"}, {"type": "toon"}):
        renderer = raster.Renderer(raster.from_mitsuba(_sphere_scene(spec)))
        renderer.render("phong", "classic")
        material = renderer.scene.materials[0]
        assert not material.needs_fit and not material.fitted and not renderer.uses_fitted_phong("classic"), spec


def test_sphere_subdivisions_set_the_tessellation_and_flat_shading_shows_it():
    """--subdivisions: a sphere shape was always 5120 triangles, so flat and Phong looked alike. Coarse
    subdivision gives 20 x 4^N triangles and a flat image that differs from Phong's; out-of-range is refused."""
    from mitsuba_shade.io import InputError

    scene = _sphere_scene({"type": "phong", "exponent": 20.0})
    for n in (0, 1, 4):
        assert len(raster.from_mitsuba(scene, n).meshes[0].faces) == 20 * 4 ** n
    assert len(raster.from_mitsuba(scene).meshes[0].faces) == 5120  # the default is unchanged
    coarse = raster.Renderer(raster.from_mitsuba(scene, 1))
    fine = raster.Renderer(raster.from_mitsuba(scene, 4))
    gap = lambda r: np.abs(r.render("flat", "classic") - r.render("phong", "classic")).mean()  # noqa: E731
    assert gap(coarse) > 2 * gap(fine)
    for bad in (-1, 8, 2.5, True):
        with pytest.raises(InputError, match="subdivisions"):
            raster.from_mitsuba(scene, bad)


def test_a_fitted_phong_is_kept_on_disk_for_the_next_process(tmp_path, monkeypatch, capsys):
    """The bug: every `raster --model classic` of a scene with a cooktorrance or roughplastic fitted its phong
    again (about a second per BSDF at start-up). Now the fit is read back from the on-disk cache, with the
    fit's own values (the same image), and stderr still names the fitted phong. Negative controls: another
    parameter value is another BSDF (fitted again), and a corrupted file is ignored, not trusted."""
    from mitsuba_shade import fit
    from mitsuba_shade.raster import fallback

    monkeypatch.setenv(fallback.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(fallback, "_CACHE", {})
    gold = mi.load_dict({"type": "cooktorrance", "material": "Au", "alpha": 0.2})
    fitted = fallback.fitted_coefficients(gold)
    files = list((tmp_path / "fitted-phong").glob("*.json"))
    assert fitted is not None and len(files) == 1
    capsys.readouterr()

    calls = []
    real_fit = fit.fit
    monkeypatch.setattr(fit, "fit", lambda *a, **k: calls.append(a) or real_fit(*a, **k))
    monkeypatch.setattr(fallback, "_CACHE", {})  # a new process: only the disk remembers
    again = fallback.fitted_coefficients(mi.load_dict({"type": "cooktorrance", "material": "Au", "alpha": 0.2}))
    assert calls == [] and "fitted phong" in capsys.readouterr().err
    assert all(np.array_equal(a, b) for a, b in zip(fitted, again))  # bit for bit: the image does not change

    other = fallback.fitted_coefficients(mi.load_dict({"type": "cooktorrance", "material": "Au", "alpha": 0.3}))
    assert len(calls) == 1 and other[2] != fitted[2]  # another roughness: its own fit
    files[0].write_text("{not json")
    monkeypatch.setattr(fallback, "_CACHE", {})
    assert fallback.fitted_coefficients(gold)[2] == fitted[2] and len(calls) == 2  # refitted, not trusted


def test_a_fitted_phong_is_found_again_by_another_process(tmp_path):
    """Two bugs the in-process test above cannot see, since both gave a key that differs between processes:
    a native BSDF (roughconductor) has no ``to_string`` in Python, so it was keyed by its address and
    refitted in every run; and a texture's ``to_uv`` transform hashed as a NumPy object array, i.e. as its
    address, so a textured cooktorrance wrote a new file at every run and never found one. Two real
    processes now fit once: the second fits nothing, and the folder holds one file per BSDF."""
    import os

    code = """
import mitsuba_shade, mitsuba as mi
mitsuba_shade.set_variant("llvm_ad_rgb")
from mitsuba_shade import fit
from mitsuba_shade.raster import fallback
calls, real = [], fit.fit
fit.fit = lambda *a, **k: calls.append(1) or real(*a, **k)
for spec in ({"type": "roughconductor", "material": "Cu", "alpha": 0.2},
             {"type": "cooktorrance", "alpha": {"type": "checkerboard", "color0": 0.1, "color1": 0.3,
                                                 "to_uv": mi.ScalarTransform4f().scale([4, 4, 1])}}):
    assert fallback.fitted_coefficients(mi.load_dict(spec)) is not None
print(len(calls))
"""
    env = dict(os.environ, MITSUBA_SHADE_CACHE_DIR=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
            for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), [r.stderr[-2000:] for r in runs]
    assert [r.stdout.split()[-1] for r in runs] == ["2", "0"]
    assert len(list((tmp_path / "fitted-phong").glob("*.json"))) == 2
