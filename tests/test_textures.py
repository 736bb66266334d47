"""Textured parameters of every plugin: bitmap, checkerboard, nested rgb/spectrum
and a Python-defined texture, in scalar and JIT variants; load-time checks
where a texture's range is known, clamps where it is not; agreement with the
built-in BSDFs under the same textures; textured renders.

Interactions are built here with varying uv (a texture at one fixed uv would
hide a plugin that evaluates it at the wrong point or not at all).
"""

from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401  (registers the plugins)
from mitsuba_shade.brdf import microfacet
from mitsuba_shade.brdf import phong as phong_math

SCENES = Path(__file__).resolve().parent.parent / "scenes"

#: uv points in the two halves of every texture built below (colour ``lo`` at
#: the first, ``hi`` at the second): a 2x2 checkerboard, a 2x2 bitmap and the
#: Python texture all split at u = 0.5 on the row v = 0.25.
UV_LO, UV_HI = (0.25, 0.25), (0.75, 0.25)


# --- textures ----------------------------------------------------------------------

def register_python_texture():
    """A Python ``mi.Texture`` of the active variant: ``lo`` where u < 0.5, else ``hi``.

    It provides ``mean()`` but not ``max()`` (as most user textures), so its
    range is unknown at load. Registered under ``uv_step`` (once per variant:
    the class must derive from that variant's ``mi.Texture``).
    """

    class UVStep(mi.Texture):
        def __init__(self, props):
            mi.Texture.__init__(self, props)
            self.lo, self.hi = float(props.get("lo", 0.0)), float(props.get("hi", 1.0))

        def _value(self, si):
            return dr.select(si.uv.x < 0.5, self.lo, self.hi)

        def eval(self, si, active=True):
            return mi.Color3f(self._value(si))

        def eval_1(self, si, active=True):
            return mi.Float(self._value(si))

        def mean(self):
            return 0.5 * (self.lo + self.hi)

        def is_spatially_varying(self):
            return True

    mi.register_texture("uv_step", lambda props: UVStep(props))


def bitmap_data(lo, hi, channels=3):
    """2x2 texels, ``lo`` in the left column, ``hi`` in the right (rows: v)."""
    data = np.empty((2, 2, channels), dtype=np.float32)
    data[:, 0], data[:, 1] = lo, hi
    return mi.TensorXf(data)


def texture(kind, lo, hi):
    """A texture dict of ``kind`` taking ``lo`` at UV_LO and ``hi`` at UV_HI (uniform kinds: ``lo``)."""
    if kind == "rgb":
        return {"type": "rgb", "value": [lo, lo, lo]}
    if kind == "spectrum":
        return {"type": "spectrum", "value": lo}
    if kind == "checkerboard":  # Mitsuba's checkerboard has color1 on the tile of (0.25, 0.25)
        return {"type": "checkerboard", "color0": hi, "color1": lo}
    if kind == "bitmap":
        return {"type": "bitmap", "data": bitmap_data(lo, hi), "raw": True, "filter_type": "nearest"}
    if kind == "python":
        register_python_texture()
        return {"type": "uv_step", "lo": lo, "hi": hi}
    raise ValueError(kind)


# --- interactions with varying uv ------------------------------------------------

def interactions(wi, uv):
    """Surface interactions in the local frame, one per row of ``wi`` (n, 3) and ``uv`` (n, 2)."""
    wi, uv = np.asarray(wi, dtype=np.float32), np.asarray(uv, dtype=np.float32)
    si = dr.zeros(mi.SurfaceInteraction3f, len(wi))
    si.wi = mi.Vector3f(wi[:, 0], wi[:, 1], wi[:, 2])
    si.uv = mi.Point2f(uv[:, 0], uv[:, 1])
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    return si


def evaluate_at(bsdf, wi, wo, uv):
    """eval, pdf of one direction pair at each uv (works in scalar variants: one call per point)."""
    ctx = mi.BSDFContext()
    values, pdfs = [], []
    for point in uv:
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wi, si.uv = mi.Vector3f(*wi), mi.Point2f(*point)
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        value, pdf = bsdf.eval_pdf(ctx, si, mi.Vector3f(*wo))
        bs, weight = bsdf.sample(ctx, si, 0.4, mi.Point2f(0.3, 0.6))
        values.append(np.concatenate([np.array(value, dtype=np.float64).ravel(),
                                      np.array(weight, dtype=np.float64).ravel()]))
        pdfs.append(np.concatenate([np.array(pdf, dtype=np.float64).ravel(), np.array(bs.pdf, dtype=np.float64).ravel()]))
    return np.array(values), np.array(pdfs)


def random_batch(n, seed):
    """n random (wi, wo, uv): directions mostly above the horizon, uv uniform in [0, 1)^2."""
    rng = np.random.default_rng(seed)

    def directions():
        v = rng.normal(size=(n, 3))
        v[:, 2] = np.abs(v[:, 2]) * np.where(rng.random(n) < 0.9, 1, -1)
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    return directions(), directions(), rng.random((n, 2)), rng.random(n), rng.random((n, 2))


def batch_results(bsdf, wi, wo, uv, s1, s2):
    ctx = mi.BSDFContext()
    si = interactions(wi, uv)
    wo_ = mi.Vector3f(*np.float32(wo).T)
    value, pdf = bsdf.eval_pdf(ctx, si, wo_)
    bs, weight = bsdf.sample(ctx, si, mi.Float(np.float32(s1)), mi.Point2f(*np.float32(s2).T))
    as_np = lambda x: np.array(x, dtype=np.float64)  # noqa: E731
    return {"eval": as_np(bsdf.eval(ctx, si, wo_)), "pdf": as_np(bsdf.pdf(ctx, si, wo_)),
            "eval_pdf.value": as_np(value), "eval_pdf.pdf": as_np(pdf),
            "sample.wo": as_np(bs.wo), "sample.pdf": as_np(bs.pdf), "sample.weight": as_np(weight)}


# --- every texture parameter of every plugin, every kind of texture ------------------

#: (plugin, parameter, lo, hi, other parameters, wi, wo): a direction pair where the
#: parameter changes eval.
GLOSSY = ((0.3, 0.0, 0.954), (-0.25, 0.05, 0.967))
PARAMETERS = [
    ("phong", "diffuse_reflectance", 0.1, 0.5, {"specular_reflectance": 0.2}, GLOSSY),
    ("phong", "specular_reflectance", 0.1, 0.4, {"diffuse_reflectance": 0.3}, GLOSSY),
    ("phong", "exponent", 5.0, 80.0, {}, GLOSSY),
    ("toon", "reflectance", 0.2, 0.8, {}, GLOSSY),
    ("toon", "specular_reflectance", 0.2, 0.6, {"highlight_size": 0.3}, GLOSSY),
    ("cooktorrance", "alpha", 0.05, 0.5, {}, GLOSSY),
    ("cooktorrance", "alpha_u", 0.05, 0.5, {"alpha_v": 0.2}, GLOSSY),
    ("cooktorrance", "alpha_v", 0.05, 0.5, {"alpha_u": 0.2}, ((0.0, 0.3, 0.954), (0.05, -0.25, 0.967))),
    ("cooktorrance", "eta", 0.2, 1.5, {"k": 3.0}, GLOSSY),
    ("cooktorrance", "k", 1.0, 4.0, {"eta": 0.5}, GLOSSY),
    ("cooktorrance", "f0", 0.02, 0.5, {"fresnel": "schlick"}, GLOSSY),
    ("cooktorrance", "specular_reflectance", 0.3, 0.9, {}, GLOSSY),
    ("cooktorrance", "diffuse_reflectance", 0.2, 0.7, {"fresnel": "dielectric"}, ((0.3, 0.0, 0.954), (0.0, 0.6, 0.8))),
]
KINDS = ["rgb", "spectrum", "checkerboard", "bitmap", "python"]


#: Parameters read with ``eval_1`` (float textures); the others with ``eval``.
FLOAT_PARAMETERS = ("exponent", "alpha", "alpha_u", "alpha_v")


def texture_value(tex, uv, as_float):
    """What Mitsuba's own texture gives at ``uv`` (``eval_1`` or ``eval``, first channel).

    The plugin must use the texture exactly as Mitsuba evaluates it. (Mitsuba's
    ``checkerboard`` swaps its two colours between ``eval`` and ``eval_1``: the
    reference follows whichever the parameter uses.)
    """
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.uv = mi.Point2f(*uv)
    value = tex.eval_1(si) if as_float else tex.eval(si)
    return float(np.array(value, dtype=np.float64).ravel()[0])


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"], indirect=True)
@pytest.mark.parametrize("plugin,name,lo,hi,others,directions", PARAMETERS, ids=[f"{p[0]}.{p[1]}" for p in PARAMETERS])
def test_every_texture_parameter_takes_every_kind_of_texture(variant, plugin, name, lo, hi, others, directions):
    # Catches: a load failure on textures without max() ("Texture::max(): not
    # implemented!" for checkerboard, "pure virtual" for a Python texture), a
    # texture evaluated at the wrong point or not at all (both uv points alike),
    # and a textured value that differs from the same value given uniformly.
    # (One test per parameter, looping over the kinds: a variant switch per test is the slow part.)
    for kind in KINDS:
        if kind == "rgb" and lo > 1:
            continue  # Mitsuba's nested rgb is a reflectance, bounded to [0, 1]; the float kinds cover it
        bsdf = mi.load_dict({"type": plugin, name: texture(kind, lo, hi), **others})
        values, pdfs = evaluate_at(bsdf, *directions, [UV_LO, UV_HI])
        assert np.all(np.isfinite(values)) and np.all(values >= 0), kind
        assert np.all(np.isfinite(pdfs)) and np.all(pdfs >= 0), kind
        tex = mi.load_dict(texture(kind, lo, hi))  # a fresh dict: a bitmap's data moves into its first load
        for row, uv in enumerate((UV_LO, UV_HI)):
            here = texture_value(tex, uv, name in FLOAT_PARAMETERS)
            assert np.isclose(here, lo, rtol=1e-5) or np.isclose(here, hi, rtol=1e-5), kind
            expected, expected_pdf = evaluate_at(mi.load_dict({"type": plugin, name: here, **others}), *directions, [uv])
            np.testing.assert_allclose(values[row], expected[0], rtol=2e-5, atol=1e-7, err_msg=kind)
            np.testing.assert_allclose(pdfs[row], expected_pdf[0], rtol=2e-5, atol=1e-7, err_msg=kind)
        if kind in ("checkerboard", "bitmap", "python"):
            assert not np.allclose(values[0][:3], values[1][:3], rtol=1e-3), kind  # the pattern is there


# --- load-time checks where the range is known, clamps where it is not -----------------

@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"], indirect=True)
def test_energy_check_uses_a_bitmaps_texels_and_trusts_unknown_textures(variant):
    # Catches: the energy check skipped for bitmaps (their range is known from
    # the texels), or a crash on textures whose range is unknown (checkerboard,
    # Python texture: accepted, documented as the user's responsibility).
    def bright():  # a fresh dict each time: a bitmap's data moves into its first load
        return {"type": "bitmap", "data": bitmap_data(0.1, 0.9), "raw": True}

    with pytest.raises(Exception, match="phong: parameter 'specular_reflectance'.*energy conservation"):
        mi.load_dict({"type": "phong", "diffuse_reflectance": bright(), "specular_reflectance": 0.3})
    mi.load_dict({"type": "phong", "diffuse_reflectance": bright(), "specular_reflectance": 0.1})  # 0.9 + 0.1 = 1
    for kind in ("checkerboard", "python"):
        mi.load_dict({"type": "phong", "diffuse_reflectance": texture(kind, 0.1, 0.9), "specular_reflectance": 0.3})
    with pytest.raises(Exception, match="toon: parameter 'reflectance' reaches 1.5"):
        mi.load_dict({"type": "toon", "reflectance": {"type": "bitmap", "data": bitmap_data(0.2, 1.5), "raw": True}})
    with pytest.raises(Exception, match="cooktorrance: parameter 'alpha' reaches -0.1"):
        mi.load_dict({"type": "cooktorrance", "alpha": {"type": "bitmap", "data": bitmap_data(-0.1, 0.3, 1),
                                                        "raw": True}})
    with pytest.raises(Exception, match="phong: parameter 'exponent' reaches 0"):
        mi.load_dict({"type": "phong", "exponent": {"type": "bitmap", "data": bitmap_data(0.0, 30.0, 1), "raw": True}})


def test_unknown_exponent_and_alpha_textures_are_clamped_at_evaluation():
    # A checkerboard's range is unknown at load, so a negative or huge texel
    # reaches evaluation. Catches: a negative/NaN pdf or value from it, and a
    # clamp to the wrong value: each texel must behave exactly as the clamped
    # uniform value does.
    cases = [
        ("phong", "exponent", -5.0, 1e9, phong_math.EXPONENT_MIN, phong_math.EXPONENT_MAX, {"specular_reflectance": 0.5}),
        ("cooktorrance", "alpha", -1.0, 1e6, microfacet.ALPHA_MIN, microfacet.ALPHA_MAX, {}),
    ]
    n = 20_000
    for plugin, name, lo, hi, clamp_lo, clamp_hi, others in cases:
        bsdf = mi.load_dict({"type": plugin, name: texture("checkerboard", lo, hi), **others})
        wi, wo, uv, s1, s2 = random_batch(n, seed=3)
        results = batch_results(bsdf, wi, wo, uv, s1, s2)
        for key, x in results.items():
            finite = np.isfinite(x) if key != "sample.wo" else np.isfinite(x[:, wi[:, 2] > 0])
            assert np.all(finite), (plugin, key)
            if key != "sample.wo":
                assert np.all(x >= 0), (plugin, key)
        for uv_point, clamped in ((UV_LO, clamp_lo), (UV_HI, clamp_hi)):
            fixed_uv = np.tile(uv_point, (n, 1))
            textured = batch_results(bsdf, wi, wo, fixed_uv, s1, s2)
            uniform = batch_results(mi.load_dict({"type": plugin, name: clamped, **others}), wi, wo, fixed_uv, s1, s2)
            for key in ("eval", "pdf", "sample.weight"):
                np.testing.assert_allclose(textured[key], uniform[key], rtol=1e-5, atol=1e-6, err_msg=(plugin, key))


# --- against the built-ins with the same textures, at varying uv -------------------------

def checker(lo, hi, scale=4.0):
    """A checkerboard of ``scale`` x ``scale`` tiles per unit of uv (built lazily: see :func:`built`)."""
    return {"type": "checkerboard", "color0": lo, "color1": hi, "to_uv": ("scale", scale)}


def built(params):
    """``params`` with the lazy ``("scale", s)`` transforms made (Mitsuba types need a variant)."""
    if isinstance(params, tuple) and params[:1] == ("scale",):
        return mi.ScalarTransform3f().scale([params[1], params[1]])
    if isinstance(params, dict):
        return {k: built(v) for k, v in params.items()}
    return params


def load(plugin, **params):
    return mi.load_dict(built({"type": plugin, **params}))


@pytest.mark.parametrize("distribution,sample_visible", [("beckmann", True), ("ggx", False)])
def test_cooktorrance_equals_roughconductor_with_textured_reflectance_and_alpha(distribution, sample_visible):
    # Catches: a textured alpha or specular_reflectance evaluated differently from
    # Mitsuba's roughconductor (wrong uv, eval vs eval_1, the load-time clamp of
    # alpha changing valid values), at 1e5 interactions with random uv.
    params = {"distribution": distribution, "sample_visible": sample_visible, "material": "Cu",
              "alpha": checker(0.08, 0.4), "specular_reflectance": checker({"type": "rgb", "value": [0.9, 0.5, 0.3]},
                                                                          0.7, scale=3.0)}
    ours = batch_results(load("cooktorrance", **params), *random_batch(100_000, seed=7))
    theirs = batch_results(load("roughconductor", **params), *random_batch(100_000, seed=7))
    wi = random_batch(100_000, seed=7)[0]
    valid = wi[:, 2] > 0  # roughconductor's sample.wo/pdf are unmasked (NaN) below the horizon
    # roughconductor leaves bs.wo/bs.pdf unmasked where it rejects a sample (weight 0); ours sets 0 there.
    accepted = valid & np.any(theirs["sample.weight"] > 0, axis=0)
    for key in ours:
        a, b = ours[key], theirs[key]
        if key in ("sample.wo", "sample.pdf"):
            a, b = a[..., accepted], b[..., accepted]
        scale = np.maximum(np.abs(b), 1e-4)
        assert np.max(np.abs(a - b) / scale) < 1e-4, key
    # Negative control: the same comparison against roughconductor with a uniform alpha fails.
    uniform = batch_results(load("roughconductor", **{**params, "alpha": 0.08}),
                            *random_batch(100_000, seed=7))
    assert np.max(np.abs(ours["eval"] - uniform["eval"]) / np.maximum(np.abs(uniform["eval"]), 1e-4)) > 1e-2


def test_phong_without_specular_is_diffuse_bit_for_bit_with_a_textured_reflectance():
    # Catches: any difference from Mitsuba's diffuse in how the textured albedo is
    # evaluated or used (eval, pdf, sampled direction and weight), bit for bit.
    kd = checker({"type": "rgb", "value": [0.7, 0.2, 0.1]}, {"type": "rgb", "value": [0.1, 0.3, 0.8]})
    batch = random_batch(100_000, seed=11)
    ours = batch_results(load("phong", diffuse_reflectance=kd, specular_reflectance=0.0), *batch)
    theirs = batch_results(load("diffuse", reflectance=kd), *batch)
    up = batch[0][:, 2] > 0  # diffuse's sampled wo/pdf below the horizon are unmasked (weight 0 in both)
    for key in ours:
        a, b = (ours[key][..., up], theirs[key][..., up]) if key in ("sample.wo", "sample.pdf") else (ours[key], theirs[key])
        assert np.array_equal(a, b), key
    assert np.unique(np.round(ours["sample.weight"][0], 6)).size >= 2  # both checker colours were hit


def textured_scene(bsdf, spp=4):
    """A disk covering a 32x32 view, facing the camera, lit head-on by a directional light.

    The ``direct`` integrator with one delta light is noise-free (apart from
    antialiasing at tile edges), so pixel values show the texture alone. The
    disk's uv are (radius, angle / 2 pi): a checkerboard gives rings and sectors.
    """
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct"},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 1.6], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": spp},
                   "film": {"type": "hdrfilm", "width": 32, "height": 32, "rfilter": {"type": "box"}}},
        "sun": {"type": "directional", "direction": [0, 0, -1], "irradiance": 3.0},
        "disk": {"type": "disk", "bsdf": built(bsdf)},
    })


def render(scene, seed=0):
    return np.array(mi.render(scene, seed=seed), dtype=np.float64)


def test_phong_without_specular_renders_diffuses_image_with_a_textured_reflectance():
    kd = checker(0.2, 0.7)
    ours = render(textured_scene({"type": "phong", "diffuse_reflectance": kd, "specular_reflectance": 0.0}))
    theirs = render(textured_scene({"type": "diffuse", "reflectance": kd}))
    assert np.array_equal(ours, theirs)


TEXTURED_PLUGINS = [
    ("phong", {"diffuse_reflectance": checker(0.15, 0.6), "specular_reflectance": 0.1}),
    ("toon", {"reflectance": checker(0.2, 0.8)}),
    ("cooktorrance", {"specular_reflectance": checker(0.2, 0.8), "alpha": 0.3}),
    ("cooktorrance", {"fresnel": "schlick", "diffuse_reflectance": checker(0.15, 0.6),
                      "f0": checker(0.02, 0.2), "alpha": 1.0}),
]


@pytest.mark.parametrize("plugin,params", TEXTURED_PLUGINS, ids=[p[0] + "-" + ",".join(p[1]) for p in TEXTURED_PLUGINS])
def test_textured_render_shows_the_pattern(plugin, params):
    # Catches: a texture ignored at render time (one colour everywhere), NaN pixels.
    image = render(textured_scene({"type": plugin, **params}))
    assert np.all(np.isfinite(image)) and np.all(image >= 0)
    low, high = np.percentile(image[..., 0], [10, 90])
    assert high > 1.8 * low > 0, (low, high)  # the colours differ by 3x or 4x
    # Negative control: the same plugin with uniform values shows no such contrast.
    uniform = {k: (0.4 if isinstance(v, dict) else v) for k, v in params.items()}
    flat_low, flat_high = np.percentile(render(textured_scene({"type": plugin, **uniform}))[..., 0], [10, 90])
    assert flat_high < 1.3 * flat_low, (flat_low, flat_high)


@pytest.mark.variant("scalar_rgb")
def test_textured_plugins_render_in_scalar_rgb():
    # The scalar path runs the plugins' Python per sample: textures must work there too.
    for plugin, params in TEXTURED_PLUGINS[:3]:
        image = render(textured_scene({"type": plugin, **params}, spp=1))
        assert np.all(np.isfinite(image)) and np.all(image >= 0)
        assert np.percentile(image[..., 0], 90) > 1.8 * np.percentile(image[..., 0], 10) > 0, plugin


def test_python_texture_and_bitmap_render():
    register_python_texture()
    for tex in ({"type": "uv_step", "lo": 0.15, "hi": 0.6},
                {"type": "bitmap", "filename": str(SCENES / "textures" / "tiles.png")}):
        image = render(textured_scene({"type": "phong", "diffuse_reflectance": tex, "specular_reflectance": 0.05}))
        assert np.all(np.isfinite(image))
        assert np.percentile(image[..., 0], 90) > 1.5 * np.percentile(image[..., 0], 10) > 0


def test_textured_scene_renders_and_rasterizes():
    # The demo renders every scene in scenes/ with the path tracer and the rasterizer.
    from mitsuba_shade import io, raster

    path = SCENES / "textured.xml"
    scene = io.load_scene(path, {"res_x": "48", "res_y": "27", "spp": "4"})
    image = render(scene)
    assert image.shape == (27, 48, 3) and np.all(np.isfinite(image)) and image.max() > 0.05
    rastered = raster.render_file(path, {"res_x": "48", "res_y": "27"}, shading="phong", model="bsdf")
    assert rastered.shape == (27, 48, 3) and np.all(np.isfinite(rastered)) and rastered.max() > 0.05
