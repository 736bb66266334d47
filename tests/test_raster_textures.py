"""Textured coefficients in the classic and toon models: looked up at each shading point's uv."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import raster
from mitsuba_shade.raster import Camera, Light, Mesh, RasterScene
from mitsuba_shade.raster.scene import material_from_bsdf

COLOR0, COLOR1 = 0.1, 0.6


def checker(**overrides):
    """A checkerboard of 4 x 4 cells over the quad's uv square."""
    return {"type": "checkerboard", "color0": COLOR0, "color1": COLOR1,
            "to_uv": mi.ScalarTransform4f().scale([2, 2, 1]), **overrides}


def quad_scene(material):
    """A quad facing the camera with uv = its xy mapped to [0, 1]^2, a light straight in front."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    uvs = (positions[:, :2] + 1) / 2
    camera = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 40.0, 48, 48)
    return RasterScene([Mesh(positions, [[0, 1, 2], [0, 2, 3]], uvs=uvs)], [material],
                       [Light("point", np.array([0.0, 0.0, 3.0]), 2.0)], camera, ambient=np.full(3, 0.1))


def render_with_kd(kd, shading="phong", model="classic"):
    bsdf = mi.load_dict({"type": "phong", "diffuse_reflectance": kd, "specular_reflectance": 0.0})
    return raster.Renderer(quad_scene(material_from_bsdf(bsdf))).render(shading, model)


def test_plugins_expose_their_varying_textures():
    textured = mi.load_dict({"type": "phong", "diffuse_reflectance": checker()})
    kd, ks = textured.classic_textures()
    assert kd is not None and ks is None  # ks is uniform: one colour per mesh suffices
    assert mi.load_dict({"type": "phong"}).classic_textures() == (None, None)
    assert mi.load_dict({"type": "toon", "reflectance": checker()}).classic_textures()[0] is not None
    base = {"type": "cooktorrance", "fresnel": "schlick", "diffuse_reflectance": checker()}
    assert mi.load_dict(base).classic_textures()[0] is not None


@pytest.mark.parametrize("model", ["classic", "toon"])
def test_textured_kd_is_looked_up_per_fragment(model):
    # The classic formula is linear in kd (ka = kd): each covered pixel of the
    # textured render equals the render with a uniform kd of one of the two
    # checker colours, and both colours appear. A model that used one colour per
    # mesh (e.g. the texture's mean, as before) matches neither.
    textured = render_with_kd(checker(), model=model)
    dark, bright = render_with_kd(COLOR0, model=model), render_with_kd(COLOR1, model=model)
    covered = bright.max(axis=-1) > dark.max(axis=-1) + 1e-3
    assert covered.sum() > 500
    is_dark = np.all(np.abs(textured - dark) < 1e-5, axis=-1) & covered
    is_bright = np.all(np.abs(textured - bright) < 1e-5, axis=-1) & covered
    assert is_dark.sum() > 0.3 * covered.sum() and is_bright.sum() > 0.3 * covered.sum()
    # Apart from pixels on a cell edge, every covered pixel is one or the other.
    assert (is_dark | is_bright)[covered].mean() > 0.9
    mean_grey = render_with_kd((COLOR0 + COLOR1) / 2, model=model)
    assert not np.allclose(textured[covered], mean_grey[covered], atol=1e-3)


def test_flat_shading_takes_the_texture_at_the_face_centroid():
    # Flat shading evaluates once per polygon (the quad's two coplanar triangles form one): the whole quad
    # is one colour, the texture's value at the polygon's area-weighted centroid uv (0.5, 0.5).
    # (A stretched checker: the two triangles' own centroids, mirror images across the diagonal, fall in
    # cells of different colours, so a per-triangle lookup would show here.)
    stretched = checker(to_uv=mi.ScalarTransform4f().scale([3, 1, 1]))
    image = render_with_kd(stretched, shading="flat")
    texture = mi.load_dict(stretched)

    def kd_at(uv):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.uv = mi.Point2f(float(uv[0]), float(uv[1]))
        return float(np.array(texture.eval(si)).ravel()[0])

    expected = render_with_kd(kd_at([0.5, 0.5]), shading="flat")
    for pixel in [(34, 30), (14, 18)]:  # (row, col) inside each triangle
        np.testing.assert_allclose(image[pixel], expected[pixel], rtol=1e-5)
    per_triangle = [kd_at([2 / 3, 1 / 3]), kd_at([1 / 3, 2 / 3])]  # faces (0, 1, 2) and (0, 2, 3)
    assert per_triangle[0] != per_triangle[1]  # the check has teeth: a per-triangle lookup differs


def test_negative_texels_read_as_zero():
    # A checkerboard's range is unknown at load, so a negative colour gets
    # through the plugin; the classic model must not turn it into negative light.
    bad = dict(checker(), color0=-0.5)
    image = render_with_kd(bad)
    assert np.isfinite(image).all() and image.min() >= 0


def test_the_frame_time_reaches_every_texture_and_bsdf_lookup():
    """A texture that reads ``si.time`` (Python texture returning time as its value) must see the
    frame's time in the classic coefficients and in the bsdf model. Catches a lookup that leaves
    ``si.time`` at 0 (dr.zeros), which would freeze every time-varying texture at t = 0."""
    import mitsuba as mi

    from mitsuba_shade import raster
    from mitsuba_shade.io import InputError

    class TimeTexture(mi.Texture):
        def __init__(self, props):
            mi.Texture.__init__(self, props)

        def eval(self, si, active=True):
            return mi.Color3f(si.time * 0.1)

        def eval_1(self, si, active=True):
            return si.time * 0.1

        def mean(self):
            return 0.05

        def to_string(self):
            return "TimeTexture"

    mi.register_texture("test_time_texture", lambda props: TimeTexture(props))
    scene = mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 30, "to_world": mi.ScalarTransform4f().look_at(
            origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": 16, "height": 16}},
        "light": {"type": "point", "position": [0, 0, 4], "intensity": {"type": "rgb", "value": 16.0}},
        "ball": {"type": "sphere", "bsdf": {"type": "diffuse", "reflectance": {"type": "test_time_texture"}}},
    })
    renderer = raster.Renderer(raster.from_mitsuba(scene))
    centre = {t: renderer.render("phong", "bsdf", time=t)[8, 8, 0] for t in (1.0, 3.0)}
    assert centre[1.0] > 0 and abs(centre[3.0] / centre[1.0] - 3.0) < 1e-3
    with pytest.raises(InputError, match="time must be a finite number"):
        renderer.render(time=float("nan"))
