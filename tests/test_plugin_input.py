"""What the plugins accept from their callers: parameter values at load, and
arguments of their methods called from Python (lists, Python floats and bools,
degenerate directions in the scalar variants), and the shared plugin contract.

Every test here names the bug it catches; most were real bugs of the plugins
before the shared base (``mitsuba_shade._plugin``) existed.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401  (registers the plugins)
from mitsuba_shade import _plugin
from mitsuba_shade.brdf import toon as toon_math
from mitsuba_shade.raster.scene import material_from_bsdf

NAN, INF = float("nan"), float("inf")


def load(plugin, **params):
    return mi.load_dict({"type": plugin, **params})


def interaction(wi, uv=(0.5, 0.5)):
    """A surface interaction in the local frame with incident direction ``wi`` (a Python triple)."""
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = mi.Vector3f(*wi)
    si.uv = mi.Point2f(*uv)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    return si


def numbers(value):
    return np.array(value, dtype=np.float64).ravel()


# --- bad parameter values fail at load, naming plugin, parameter and what is allowed ----------

BAD_PARAMETERS = [
    # toon bands: was a bare ValueError (nan) / OverflowError (inf) without the plugin's name,
    # a segfault at trace time (1e5: the bands were unrolled) or > 5 GB of memory (1e9).
    ("toon", {"bands": NAN}, "bands"),
    ("toon", {"bands": INF}, "bands"),
    ("toon", {"bands": -INF}, "bands"),
    ("toon", {"bands": 100000}, "bands"),
    ("toon", {"bands": 1e9}, "bands"),
    ("toon", {"bands": toon_math.MAX_BANDS + 1}, "bands"),
    ("toon", {"bands": "4"}, "bands"),
    ("toon", {"bands": True}, "bands"),  # a bool is an int to Python, not a band count
    ("toon", {"smooth": NAN}, "smooth"),
    ("toon", {"smooth": INF}, "smooth"),
    ("toon", {"smooth": "0.1"}, "smooth"),
    ("toon", {"smooth": True}, "smooth"),  # was accepted as 1 with bands = 1
    ("toon", {"highlight_size": NAN}, "highlight_size"),
    ("toon", {"highlight_size": INF}, "highlight_size"),
    ("toon", {"highlight_size": True}, "highlight_size"),  # was accepted as 1
    ("toon", {"highlight_size": "0.1"}, "highlight_size"),
    ("toon", {"reflectance": NAN}, "reflectance"),
    ("toon", {"reflectance": INF}, "reflectance"),
    ("toon", {"specular_reflectance": NAN}, "specular_reflectance"),
    ("toon", {"specular_reflectance": INF}, "specular_reflectance"),
    # cooktorrance: an infinite IOR was accepted and rendered NaN; "false" was taken as True.
    ("cooktorrance", {"fresnel": "dielectric", "int_ior": INF}, "int_ior"),
    ("cooktorrance", {"fresnel": "dielectric", "int_ior": NAN}, "int_ior"),
    ("cooktorrance", {"fresnel": "dielectric", "ext_ior": INF}, "ext_ior"),
    ("cooktorrance", {"fresnel": "dielectric", "ext_ior": -INF}, "ext_ior"),
    ("cooktorrance", {"fresnel": "dielectric", "int_ior": 1e5}, "int_ior"),
    ("cooktorrance", {"fresnel": "dielectric", "int_ior": True}, "int_ior"),
    ("cooktorrance", {"sample_visible": "false"}, "sample_visible"),
    ("cooktorrance", {"sample_visible": "true"}, "sample_visible"),
    ("cooktorrance", {"sample_visible": 0.0}, "sample_visible"),
    ("cooktorrance", {"sample_visible": 1}, "sample_visible"),
    ("cooktorrance", {"alpha": NAN}, "alpha"),
    ("cooktorrance", {"alpha": INF}, "alpha"),
    ("cooktorrance", {"alpha": 1e3}, "alpha"),
    ("cooktorrance", {"alpha_u": NAN, "alpha_v": 0.1}, "alpha_u"),
    ("cooktorrance", {"alpha_u": 0.1, "alpha_v": INF}, "alpha_v"),
    ("cooktorrance", {"eta": INF}, "eta"),
    ("cooktorrance", {"eta": NAN}, "eta"),
    ("cooktorrance", {"eta": -1.0}, "eta"),
    ("cooktorrance", {"eta": 1e6}, "eta"),  # 4 k^2 eta^2 overflows float32 soon after
    ("cooktorrance", {"k": INF}, "k"),
    ("cooktorrance", {"k": -0.5}, "k"),
    ("cooktorrance", {"fresnel": "schlick", "f0": NAN}, "f0"),
    ("cooktorrance", {"fresnel": "schlick", "f0": -0.1}, "f0"),
    ("cooktorrance", {"fresnel": "schlick", "diffuse_reflectance": NAN}, "diffuse_reflectance"),
    ("cooktorrance", {"specular_reflectance": INF}, "specular_reflectance"),
    ("cooktorrance", {"specular_reflectance": NAN}, "specular_reflectance"),
    ("cooktorrance", {"distribution": 3}, "distribution"),
    ("cooktorrance", {"material": 3.0}, "material"),
    # phong
    ("phong", {"exponent": NAN}, "exponent"),
    ("phong", {"exponent": INF}, "exponent"),
    ("phong", {"exponent": 1e7}, "exponent"),  # (n+2)(n+4) overflows float32 near 1e19
    ("phong", {"diffuse_reflectance": NAN}, "diffuse_reflectance"),
    ("phong", {"diffuse_reflectance": INF}, "diffuse_reflectance"),
    ("phong", {"specular_reflectance": NAN}, "specular_reflectance"),
    ("phong", {"lobe": 1.0}, "lobe"),
    # a string or bool for a texture: Mitsuba's "wrong type" error named no plugin
    ("phong", {"exponent": True}, "exponent"),
    ("phong", {"diffuse_reflectance": "red"}, "diffuse_reflectance"),
    ("toon", {"reflectance": "0.5"}, "reflectance"),
    ("cooktorrance", {"alpha": "0.1"}, "alpha"),
    ("cooktorrance", {"eta": "x"}, "eta"),
]


@pytest.mark.parametrize("plugin,params,name", BAD_PARAMETERS,
                         ids=[f"{p}-{','.join(f'{k}={v!r}' for k, v in d.items())}" for p, d, _ in BAD_PARAMETERS])
def test_bad_parameter_fails_at_load_naming_it(plugin, params, name):
    # Catches: a value accepted silently (NaN renders, a string taken by its truth
    # value), an exception without the plugin's name, or a crash at trace time.
    with pytest.raises(Exception) as info:
        load(plugin, **params)
    message = str(info.value)
    assert f"{plugin}: parameter '{name}'" in message and "allowed" in message, message


@pytest.mark.parametrize("plugin,params", [
    ("toon", {"bands": 4.0}),  # an integral float: XML <float> for an integer is harmless
    ("toon", {"bands": toon_math.MAX_BANDS}),
    ("cooktorrance", {"sample_visible": False}),
    ("cooktorrance", {"fresnel": "dielectric", "int_ior": 1000.0, "ext_ior": "air"}),
    ("cooktorrance", {"alpha": 100.0}),
    ("phong", {"exponent": 1e6}),
])
def test_values_at_the_bounds_are_accepted_and_finite(plugin, params):
    # Negative control of the bounds above: the largest allowed values load and
    # evaluate to finite, non-negative numbers.
    bsdf = load(plugin, **params)
    ctx = mi.BSDFContext()
    for wi, wo in [((0.0, 0.6, 0.8), (0.0, -0.6, 0.8)), ((0.3, 0.0, 0.954), (0.0, 0.0, 1.0))]:
        value, pdf = bsdf.eval_pdf(ctx, interaction(wi), mi.Vector3f(*wo))
        assert np.all(np.isfinite(numbers(value))) and np.all(numbers(value) >= 0)
        assert np.isfinite(numbers(pdf)).all() and np.all(numbers(pdf) >= 0)


def test_sample_visible_from_xml_boolean_is_honoured():
    # XML <boolean> gives a Python bool; "false" must mean False (was: any non-empty value meant True).
    xml = """<bsdf version="3.0.0" type="cooktorrance"><boolean name="sample_visible" value="false"/></bsdf>"""
    assert "sample_visible = False" in str(mi.load_string(xml))
    assert "sample_visible = True" in str(load("cooktorrance"))


def test_many_bands_cost_nothing_and_are_exact():
    # Catches: the band loop unrolled at trace time (kernel size and memory grow
    # with N; 1e5 segfaulted), and an arithmetic band that misses an edge.
    bands = toon_math.MAX_BANDS
    c = np.float32(np.concatenate([np.linspace(0, 1, 10001), np.arange(1, bands) / bands]))
    q = np.array(toon_math.band_quantize(mi.Float(c), bands), dtype=np.float64)
    edges = np.float32(np.arange(1, bands) / bands)
    expected = np.searchsorted(edges, c, side="right") / bands  # edges at or below c
    assert np.max(np.abs(q - expected)) <= 1.5 / bands  # at most one band off, only at an edge's float rounding
    assert np.mean(q == np.float32(expected)) > 0.99
    bsdf = load("toon", bands=bands)
    ctx = mi.BSDFContext()
    si = interaction((0.0, 0.0, 1.0))
    bs, weight = bsdf.sample(ctx, si, 0.3, [0.4, 0.6])
    assert math.isclose(float(numbers(weight)[0]), 0.5 * (bands - 1) / bands, rel_tol=1e-6)


@pytest.mark.parametrize("bands,smooth", [(7, 0.0), (7, 0.1), (64, 0.0), (1000, 0.0005)])
def test_band_sampling_matches_band_pdf(bands, smooth):
    # Catches: the arithmetic choice of the band step (a quadratic solved for the
    # cdf) picking the wrong step: the histogram of sampled cosines against the
    # density Q(mu)/(2 pi int Q) integrated over mu bins. A wrong step changes
    # whole bands (errors of 1/N of the mass or more).
    n = 400_000
    rng = np.random.default_rng(5)
    u, s2 = rng.random(n), rng.random((n, 2))
    wo = toon_math.sample_bands(mi.Float(u), mi.Point2f(s2[:, 0], s2[:, 1]), bands, smooth)
    mu = np.array(wo.z, dtype=np.float64)
    bins = np.linspace(0, 1, 41)
    hist = np.histogram(mu, bins)[0] / n
    fine = np.linspace(0, 1, 400_001)
    density = np.array(toon_math.band_quantize(mi.Float(np.float32(fine)), bands, smooth), dtype=np.float64)
    density /= np.trapezoid(density, fine)
    expected = np.array([np.trapezoid(density[(fine >= a) & (fine <= b)], fine[(fine >= a) & (fine <= b)])
                         for a, b in zip(bins[:-1], bins[1:])])
    assert np.max(np.abs(hist - expected)) < 4e-3, np.max(np.abs(hist - expected))
    # Negative control: a wrong inversion of the step cdf (u^2 for u: steps chosen
    # with the wrong probabilities) fails the same bound.
    wrong = toon_math.sample_bands(mi.Float(u * u), mi.Point2f(s2[:, 0], s2[:, 1]), bands, smooth)
    wrong_hist = np.histogram(np.array(wrong.z), bins)[0] / n
    assert np.max(np.abs(wrong_hist - expected)) > 4e-3


# --- methods called from Python accept what the built-ins accept -----------------------

PAIRS = [
    ("phong", {"specular_reflectance": 0.0}, "diffuse", {}),
    ("cooktorrance", {"alpha": 0.3}, "roughconductor", {"alpha": 0.3}),
]
PLUGIN_CONFIGS = [
    ("phong", {}), ("phong", {"lobe": "mirror", "exponent": 10.0}),
    ("toon", {}), ("toon", {"specular_reflectance": 0.4, "smooth": 0.05}),
    ("cooktorrance", {}), ("cooktorrance", {"fresnel": "dielectric", "diffuse_reflectance": 0.4}),
    ("cooktorrance", {"distribution": "ggx", "alpha_u": 0.1, "alpha_v": 0.3, "sample_visible": False}),
]
WO = [0.6, 0.0, 0.8]
S2 = [0.5, 0.5]


def call_with_plain_python(bsdf, si):
    ctx = mi.BSDFContext()
    return {
        "eval": numbers(bsdf.eval(ctx, si, WO)),
        "eval_active": numbers(bsdf.eval(ctx, si, WO, True)),
        "pdf": numbers(bsdf.pdf(ctx, si, WO, True)),
        "eval_pdf": np.concatenate([numbers(x) for x in bsdf.eval_pdf(ctx, si, (0.6, 0.0, 0.8), True)]),
        "sample": np.concatenate([numbers(bsdf.sample(ctx, si, 0.3, S2)[1]),
                                  numbers(bsdf.sample(ctx, si, 0.3, S2, True)[0].wo)]),
        "inactive": numbers(bsdf.eval(ctx, si, WO, False)),
    }


def call_with_mitsuba_types(bsdf, si):
    ctx = mi.BSDFContext()
    wo, s2 = mi.Vector3f(*WO), mi.Point2f(*S2)
    return {
        "eval": numbers(bsdf.eval(ctx, si, wo)),
        "eval_active": numbers(bsdf.eval(ctx, si, wo, mi.Bool(True))),
        "pdf": numbers(bsdf.pdf(ctx, si, wo, mi.Bool(True))),
        "eval_pdf": np.concatenate([numbers(x) for x in bsdf.eval_pdf(ctx, si, wo, mi.Bool(True))]),
        "sample": np.concatenate([numbers(bsdf.sample(ctx, si, mi.Float(0.3), s2)[1]),
                                  numbers(bsdf.sample(ctx, si, mi.Float(0.3), s2, mi.Bool(True))[0].wo)]),
        "inactive": numbers(bsdf.eval(ctx, si, wo, mi.Bool(False))),
    }


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"], indirect=True)
@pytest.mark.parametrize("plugin,params", PLUGIN_CONFIGS, ids=lambda x: x if isinstance(x, str) else ",".join(x))
def test_methods_accept_lists_floats_and_bools(variant, plugin, params):
    # Catches: AttributeError ('list' object has no attribute 'x') from sample,
    # pdf, eval or eval_pdf given plain Python values, as Mitsuba's built-ins take them.
    bsdf = load(plugin, **params)
    si = interaction((0.0, 0.0, 1.0))
    plain, typed = call_with_plain_python(bsdf, si), call_with_mitsuba_types(bsdf, si)
    for key in typed:
        np.testing.assert_array_equal(plain[key], typed[key], err_msg=key)
    assert np.all(plain["inactive"] == 0)


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"], indirect=True)
@pytest.mark.parametrize("plugin,params,builtin,builtin_params", PAIRS, ids=["phong-diffuse", "cooktorrance-rough"])
def test_plain_python_calls_match_the_builtin_called_the_same_way(variant, plugin, params, builtin, builtin_params):
    # The reference: the built-in BSDF where the models coincide, called with the same plain values.
    ours, theirs = load(plugin, **params), load(builtin, **builtin_params)
    si = interaction((0.3, 0.0, 0.954))
    a, b = call_with_plain_python(ours, si), call_with_plain_python(theirs, si)
    for key in a:
        if key != "inactive":  # scalar built-ins ignore active=False; ours return 0 (tested above)
            np.testing.assert_allclose(a[key], b[key], rtol=1e-5, atol=1e-7, err_msg=key)


# --- degenerate directions in the scalar variants -------------------------------------------

DEGENERATE = {
    "wi.z = 0": ((1.0, 0.0, 0.0), (0.0, 0.6, 0.8)),
    "wo.z = 0": ((0.0, 0.6, 0.8), (1.0, 0.0, 0.0)),
    "both grazing": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "wo = -wi": ((0.0, 0.6, 0.8), (0.0, -0.6, -0.8)),
    "wo = -wi grazing": ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)),
    "normal": ((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)),
    "wi below": ((0.0, 0.6, -0.8), (0.0, 0.6, 0.8)),
    "zero vector": ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
}
SCALAR_CONFIGS = PLUGIN_CONFIGS + [
    ("cooktorrance", {"shadowing": "vcavity"}),
    ("cooktorrance", {"shadowing": "vcavity", "sample_visible": False, "distribution": "ggx"}),
    ("cooktorrance", {"fresnel": "schlick", "diffuse_reflectance": 0.5, "sample_visible": False}),
    ("cooktorrance", {"material": "Cu", "distribution": "ggx"}),
    ("toon", {"bands": 1, "specular_reflectance": 0.3}),
]


@pytest.mark.variant("scalar_rgb")
@pytest.mark.parametrize("plugin,params", SCALAR_CONFIGS, ids=lambda x: x if isinstance(x, str) else ",".join(x))
def test_scalar_degenerate_directions_do_not_raise(plugin, params):
    # Catches: ZeroDivisionError in scalar_rgb (mi.Float is a Python float there, so
    # x / 0.0 raises even where the result is masked), e.g. cooktorrance at wi.z = 0,
    # and NaN or negative values leaking out of the masks.
    bsdf = load(plugin, **params)
    ctx = mi.BSDFContext()
    samples = [(s1, (u, v)) for s1 in (0.0, 0.3, 0.999) for u in (0.0, 0.5, 0.9999999) for v in (0.0, 0.25, 0.75)]
    for case, (wi, wo) in DEGENERATE.items():
        si = interaction(wi)
        value, pdf = bsdf.eval_pdf(ctx, si, mi.Vector3f(*wo))
        results = {"eval": bsdf.eval(ctx, si, mi.Vector3f(*wo)), "pdf": bsdf.pdf(ctx, si, mi.Vector3f(*wo)),
                   "eval_pdf.value": value, "eval_pdf.pdf": pdf}
        for s1, s2 in samples:
            bs, weight = bsdf.sample(ctx, si, s1, mi.Point2f(*s2))
            results[f"sample{s1},{s2}.weight"] = weight
            results[f"sample{s1},{s2}.pdf"] = bs.pdf
        for key, x in results.items():
            x = numbers(x)
            assert np.all(np.isfinite(x)) and np.all(x >= 0), (case, key, x)


# --- the plugin contract: one base per variant, public accessors ------------------------

def test_plugin_base_is_made_per_variant_and_plugins_work_after_switching():
    # Catches: a base class bound to the first variant only (a Python BSDF must
    # derive from the mi.BSDF of the active variant), and state leaking between
    # variants through the shared base module.
    values = {}
    for variant in ["llvm_ad_rgb", "scalar_rgb", "llvm_ad_rgb", "scalar_rgb"]:
        mi.set_variant(variant)
        base = _plugin.plugin_base()
        assert issubclass(base, mi.BSDF) and base is _plugin.plugin_base()
        for plugin in ("phong", "toon", "cooktorrance"):
            bsdf = load(plugin)
            assert isinstance(bsdf, mi.BSDF) and isinstance(bsdf, base)
            assert bsdf.plugin_name == plugin
            value = numbers(bsdf.eval(mi.BSDFContext(), interaction((0.0, 0.6, 0.8)), [0.0, -0.6, 0.8]))
            values.setdefault(plugin, []).append(value)
        other = "scalar_rgb" if variant == "llvm_ad_rgb" else "llvm_ad_rgb"
        mi.set_variant(other)
        assert not issubclass(base, mi.BSDF)  # the other variant's BSDF is another class
        mi.set_variant(variant)
    for plugin, runs in values.items():
        for run in runs[1:]:
            np.testing.assert_allclose(run, runs[0], rtol=1e-6)


def test_polarized_variant_is_refused_naming_the_plugin():
    if "llvm_ad_rgb_polarized" not in mi.variants() and "scalar_spectral_polarized" not in mi.variants():
        pytest.fail("no polarized variant installed to test the refusal with")
    variant = "scalar_spectral_polarized" if "scalar_spectral_polarized" in mi.variants() else "llvm_ad_rgb_polarized"
    mi.set_variant(variant)
    for plugin in ("phong", "toon", "cooktorrance"):
        with pytest.raises(Exception, match=f"{plugin}: polarized variants are not supported"):
            load(plugin)


def test_public_accessors_and_material_mapping():
    # Catches: the rasterizer reading private attributes or guessing the plugin
    # from parameter names (a phong with a textured exponent was taken for "another BSDF").
    toon = load("toon", bands=3, smooth=0.1, specular_reflectance=0.5, highlight_size=0.2)
    assert (toon.bands, toon.smooth, toon.highlight_size) == (3, 0.1, 0.2)
    assert math.isclose(toon.highlight_cos, math.cos(0.2 * math.pi / 2))
    material = material_from_bsdf(toon)
    assert (material.bands, material.smooth) == (3, 0.1) and material.highlight_cos == toon.highlight_cos
    np.testing.assert_allclose(material.ks, 0.5)

    checker = {"type": "checkerboard", "color0": 10.0, "color1": 50.0}
    phong = load("phong", exponent=checker, specular_reflectance=0.25, diffuse_reflectance=0.5)
    assert phong.plugin_name == "phong" and phong.lobe == "blinn"
    material = material_from_bsdf(phong)
    np.testing.assert_allclose(material.ks, 0.25)
    assert math.isclose(material.shininess, 30.0, rel_tol=1e-5)  # the checkerboard's mean
    kd_checker = {"type": "checkerboard", "color0": 0.1, "color1": 0.3}
    np.testing.assert_allclose(material_from_bsdf(load("phong", diffuse_reflectance=kd_checker)).kd, 0.2, rtol=1e-5)
    ct = load("cooktorrance", fresnel="schlick", diffuse_reflectance={"type": "rgb", "value": [0.2, 0.3, 0.4]})
    np.testing.assert_allclose(material_from_bsdf(ct).kd, [0.2, 0.3, 0.4], rtol=1e-6)
    np.testing.assert_allclose(material_from_bsdf(load("cooktorrance")).kd, 0.5)  # no base: the default grey


@pytest.mark.parametrize("plugin", ["cooktorrance", "ward"])
def test_roughness_pairs_are_refused_naming_the_parameter(plugin):
    """Bug caught: an anisotropic roughness given half (alpha_u alone, which would silently use alpha_u for
    both axes or the default for the other) or mixed with alpha (two answers for one roughness)."""
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    with pytest.raises(RuntimeError, match="'alpha_u' is given without its partner"):
        mi.load_dict({"type": plugin, "alpha_u": 0.2})
    with pytest.raises(RuntimeError, match="'alpha' is given together with alpha_u/alpha_v"):
        mi.load_dict({"type": plugin, "alpha": 0.1, "alpha_u": 0.2, "alpha_v": 0.3})
    pair = mi.load_dict({"type": plugin, "alpha_u": 0.2, "alpha_v": 0.3})  # control: the whole pair loads
    assert mi.has_flag(pair.flags(), mi.BSDFFlags.Anisotropic)
