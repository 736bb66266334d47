"""Properties of the `cooktorrance` BSDF plugin: match-the-reference
(roughconductor, roughplastic, plastic), V-cavity shadowing, consistency,
chi-square sampling, energy, reciprocity, robustness, bad input."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401  (registers the plugins)
from mitsuba_shade._params import ParameterError
from mitsuba_shade.compare import bsdf_checks as bc

# The issue asks for >= 1e5 random direction pairs against the reference.
N_PAIRS = 100_000
# "Equal to the reference": max relative error where the reference is above float noise.
MATCH_TOL = 1e-4
# Below this value a BSDF value/pdf is float noise; errors there count as absolute.
NOISE_FLOOR = 1e-4
# Robustness: the issue asks for 10^6 pairs incl. grazing and below-horizon.
N_ROBUST = 1_000_000
# Furnace: 5e5 sampled weights give a standard error ~1e-4 on the albedo.
N_FURNACE = 500_000
# Incident angles from normal to grazing for chi-square and the furnace.
CHI2_ANGLES_DEG = [0, 60, 85]
FURNACE_ANGLES_DEG = [0, 45, 70, 85]

RGB = lambda *v: {"type": "rgb", "value": list(v)}  # noqa: E731

# Every factor of the issue appears at least once: Beckmann/GGX, iso/aniso,
# sample_visible on/off, presets none/Cu/Au/Al, explicit eta/k, specular_reflectance.
ROUGHCONDUCTOR_CONFIGS = [
    {},
    {"distribution": "ggx", "alpha": 0.3, "material": "Cu"},
    {"alpha_u": 0.05, "alpha_v": 0.3, "material": "Au", "specular_reflectance": RGB(0.9, 0.6, 0.3)},
    {"distribution": "ggx", "alpha_u": 0.4, "alpha_v": 0.1, "sample_visible": False, "material": "Al"},
    {"sample_visible": False, "alpha": 0.5, "eta": RGB(0.2, 1.5, 3.0), "k": RGB(3.0, 2.1, 0.5)},
    {"distribution": "ggx", "sample_visible": False, "alpha": 0.02, "specular_reflectance": 0.7},
    {"alpha_u": 0.6, "alpha_v": 0.2, "sample_visible": False, "material": "Cu"},
    {"distribution": "ggx", "alpha_u": 0.1, "alpha_v": 0.25, "eta": RGB(1.1, 0.8, 0.5), "k": RGB(2.0, 3.0, 4.0)},
]

# Modes for chi-square/consistency: every distribution x sampling x shadowing,
# and the Fresnel layers with a diffuse base.
MODES = [
    {"alpha": 0.2},
    {"distribution": "ggx", "alpha_u": 0.1, "alpha_v": 0.4},
    {"sample_visible": False, "alpha": 0.3, "material": "Cu"},
    {"distribution": "ggx", "sample_visible": False, "alpha": 0.5},
    {"shadowing": "vcavity", "alpha": 0.3},
    {"shadowing": "vcavity", "distribution": "ggx", "sample_visible": False, "alpha_u": 0.5, "alpha_v": 0.2},
    {"fresnel": "dielectric", "alpha": 0.2, "diffuse_reflectance": 0.5},
    {"fresnel": "schlick", "f0": 0.1, "alpha": 0.4, "shadowing": "vcavity", "diffuse_reflectance": RGB(0.8, 0.2, 0.1)},
]


@pytest.fixture(autouse=True, scope="module")
def _variant():
    mi.set_variant("llvm_ad_rgb")


def load(kind="cooktorrance", **params):
    return mi.load_dict({"type": kind, **params})


def context(component):
    ctx = mi.BSDFContext()
    ctx.component = component
    return ctx


# --- match the reference ----------------------------------------------------------

@pytest.mark.parametrize("params", ROUGHCONDUCTOR_CONFIGS, ids=lambda p: ",".join(f"{k}" for k in p) or "defaults")
def test_matches_roughconductor(params):
    r = bc.compare_to_reference(load(**params), load("roughconductor", **params), n=N_PAIRS, seed=11,
                                floor=NOISE_FLOOR)
    assert r["n_nonzero"] > 1000 and r["n_valid_samples"] > N_PAIRS // 2  # not vacuous
    for key in ("eval", "pdf", "eval_pdf", "sample_wo", "sample_pdf", "sample_weight"):
        assert r[key] <= MATCH_TOL, (key, r[key])


@pytest.mark.parametrize("variant", ["llvm_ad_spectral", "llvm_ad_mono"])
def test_presets_match_roughconductor_in_other_variants(variant):
    # The tabulated IORs become an irregular spectrum (spectral) or a luminance
    # (mono) there, built without a nested mi.load_dict.
    mi.set_variant(variant)
    try:
        for material in ("Cu", "Au"):
            params = {"material": material, "alpha": 0.2}
            r = bc.compare_to_reference(load(**params), load("roughconductor", **params), n=20_000, seed=5,
                                        floor=NOISE_FLOOR)
            assert r["n_nonzero"] > 1000
            for key in ("eval", "pdf", "sample_weight"):
                assert r[key] <= MATCH_TOL, (material, key, r[key])
    finally:
        mi.set_variant("llvm_ad_rgb")


# A parallel mi.load_file runs plugin constructors on worker threads; a nested
# mi.load_dict in our constructor used to corrupt the load about once in 100.
PARALLEL_LOADS = 300  # ~0.5 s; the old code failed within it almost always


def test_parallel_scene_loading_with_presets_is_safe(tmp_path):
    shapes = "".join(f'''<shape type="sphere"><transform name="to_world"><translate x="{i}"/></transform>
        <bsdf type="{kind}"><string name="material" value="{m}"/><float name="alpha" value="0.2"/></bsdf></shape>'''
                     for i, (kind, m) in enumerate([("cooktorrance", "Cu"), ("roughconductor", "Cu"),
                                                    ("cooktorrance", "Au"), ("roughconductor", "Au")]))
    scene_file = tmp_path / "presets.xml"
    scene_file.write_text(f'<scene version="3.0.0">{shapes}</scene>')
    for _ in range(PARALLEL_LOADS):
        scene = mi.load_file(str(scene_file), parallel=True)
        assert len(scene.shapes()) == 4


def test_defaults_are_roughconductor_defaults():
    params = mi.traverse(load())
    assert set(params.keys()) == {"alpha.value", "eta.value", "k.value"}
    assert float(params["alpha.value"][0]) == pytest.approx(0.1)
    assert load().m_flags == load("roughconductor").m_flags


@pytest.mark.parametrize("variant,size,spp", [("llvm_ad_rgb", 48, 16), ("scalar_rgb", 16, 4)])
def test_render_equals_roughconductor(variant, size, spp):
    # scalar_rgb runs Python per sample: keep that image tiny (16x16, 4 spp).
    mi.set_variant(variant)
    try:
        bsdf = {"distribution": "ggx", "alpha": 0.25, "material": "Cu"}
        images = [bc.render_array(mi.load_dict(bc.sphere_scene({"type": kind, **bsdf}, size, size, spp)), seed=3)
                  for kind in ("cooktorrance", "roughconductor")]
    finally:
        mi.set_variant("llvm_ad_rgb")
    assert images[1].max() > 0.05  # the sphere and floor are lit
    # Cu's IOR table is converted to RGB in float here and in double in C++: 1e-6 relative.
    assert np.abs(images[0] - images[1]).max() <= 1e-4 * max(1.0, images[1].max())


def test_dielectric_glossy_component_equals_roughplastic():
    params = {"alpha": 0.2, "int_ior": 1.5, "specular_reflectance": 0.8}
    # roughplastic's specular pdf is non-zero below the horizon: compare where both are defined.
    pairs = bc.upper_hemisphere_pairs(N_PAIRS, seed=5)
    r = bc.compare_to_reference(load(fresnel="dielectric", **params), load("roughplastic", **params),
                                n=N_PAIRS, seed=5, ctx=context(0), floor=NOISE_FLOOR, pairs=pairs)
    assert r["n_nonzero"] > 1000
    for key in ("eval", "pdf", "sample_wo", "sample_pdf", "sample_weight"):
        assert r[key] <= MATCH_TOL, (key, r[key])


def test_diffuse_base_against_plastic_is_the_stated_factor():
    # plastic's diffuse lobe is rho/(1 - fdr_int) / eta^2 (1-F_i)(1-F_o) cos/pi (nonlinear=false);
    # ours is rho (1-F_i)(1-F_o) cos/pi: their ratio is exactly eta^2 (1 - fdr_int) (0.907 at eta 1.5).
    eta = 1.5
    ours = load(fresnel="dielectric", int_ior=eta, diffuse_reflectance=0.5)
    plastic = load("plastic", int_ior=eta, diffuse_reflectance=0.5)
    wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=6)
    e, r = bc.evaluate(ours, wi, wo, context(1)), bc.evaluate(plastic, wi, wo, context(1))
    lit = r["eval"][:, 0] > NOISE_FLOOR
    assert lit.mean() > 0.9
    fdr_int = float(np.atleast_1d(np.array(mi.fresnel_diffuse_reflectance(mi.Float(1 / eta))))[0])
    expected = eta ** 2 * (1 - fdr_int)
    assert bc.max_relative_error(e["eval"][lit], r["eval"][lit] * expected) < MATCH_TOL


def test_full_plugin_against_roughplastic_albedo_is_bounded():
    # roughplastic's base uses the tabulated rough transmittance and re-reflection
    # under the coating; ours the smooth (1 - F) weights: directional albedos differ,
    # by at most this much for rho = 0.5, eta = 1.5, alpha = 0.2 (measured 0.03 at
    # normal incidence, 0.12 at 85 degrees, where the rough interface still transmits).
    bound = 0.15
    params = {"alpha": 0.2, "int_ior": 1.5, "diffuse_reflectance": 0.5}
    ours, ref = load(fresnel="dielectric", **params), load("roughplastic", **params)
    for theta in np.radians(FURNACE_ANGLES_DEG):
        a, _ = bc.directional_albedo(ours, theta, n=N_FURNACE, seed=2)
        b, _ = bc.directional_albedo(ref, theta, n=N_FURNACE, seed=2)
        assert np.all(np.abs(a - b) <= bound), (np.degrees(theta), a, b)
        assert np.all(a <= b + 1e-3)  # no brightening under the coating: ours is the darker


# --- V-cavity shadowing ---------------------------------------------------------------

def _beckmann_g1(v, m, alpha):
    tan2 = (v[:, 0] ** 2 + v[:, 1] ** 2) / v[:, 2] ** 2
    a = 1 / (alpha * np.sqrt(tan2))
    g = np.where(a >= 1.6, 1.0, (3.535 * a + 2.181 * a * a) / (1 + 2.276 * a + 2.577 * a * a))
    return np.where(np.sum(v * m, 1) * v[:, 2] > 0, g, 0.0)


def _vcavity(wi, wo, m):
    return np.minimum(1, np.minimum(2 * m[:, 2] * wo[:, 2] / np.sum(wo * m, 1), 2 * m[:, 2] * wi[:, 2] / np.sum(wi * m, 1)))


def test_vcavity_ratio_to_smith_is_analytic():
    alpha = 0.3
    wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=8)
    wi, wo = wi[(wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)], wo[(wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)]
    h = (wi + wo).astype(np.float64)
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    v = bc.evaluate(load(alpha=alpha, shadowing="vcavity"), wi, wo)["eval"][:, 0]
    s = bc.evaluate(load(alpha=alpha), wi, wo)["eval"][:, 0]
    ok = s > NOISE_FLOOR
    assert ok.sum() > 1000
    expected = _vcavity(wi, wo, h) / (_beckmann_g1(wi.astype(np.float64), h, alpha) * _beckmann_g1(wo.astype(np.float64), h, alpha))
    assert bc.max_relative_error(v[ok] / s[ok], expected[ok]) < 1e-4
    # REFERENCE.md 5: theta_i = 80, theta_o = 70 degrees, same azimuth: G_vcav 0.090 vs Smith 0.871
    pi, po = bc.spherical_to_vector(np.radians([80.0]), 0.0), bc.spherical_to_vector(np.radians([70.0]), 0.0)
    hh = (pi + po) / np.linalg.norm(pi + po)
    assert _vcavity(pi, po, hh)[0] == pytest.approx(0.090, abs=5e-4)
    assert (_beckmann_g1(pi, hh, alpha) * _beckmann_g1(po, hh, alpha))[0] == pytest.approx(0.871, abs=5e-4)


def test_vcavity_is_one_at_mirror_configurations():
    # h = n there, so G_vcav = 1; where Smith's G1 is also 1 (tan theta <= 1/(1.6 alpha)) the two agree.
    alpha = 0.3
    theta = np.radians(np.linspace(1, 60, 200))
    phi = np.linspace(0, 2 * np.pi, 200)
    wi = bc.spherical_to_vector(theta, phi).astype(np.float32)
    wo = (wi * np.array([-1, -1, 1])).astype(np.float32)
    v = bc.evaluate(load(alpha=alpha, shadowing="vcavity"), wi, wo)["eval"][:, 0]
    s = bc.evaluate(load(alpha=alpha), wi, wo)["eval"][:, 0]
    assert np.all(s > 0)
    assert bc.max_relative_error(v, s) < 1e-5


# --- consistency ----------------------------------------------------------------------

@pytest.mark.parametrize("params", MODES, ids=lambda p: ",".join(f"{k}={v}" for k, v in p.items() if k != "diffuse_reflectance"))
def test_consistency_and_chi2(params):
    bsdf = load(**params)
    wi, wo = bc.random_direction_pairs(N_PAIRS, seed=1)
    e = bc.evaluate(bsdf, wi, wo)
    assert np.array_equal(e["eval"], e["eval_pdf_value"])
    assert np.array_equal(e["pdf"], e["eval_pdf_pdf"])
    assert (e["pdf"] > 0).mean() > 0.05
    for theta in np.radians(CHI2_ANGLES_DEG):
        wi1 = bc.spherical_to_vector(theta).astype(np.float32)
        weight_error, pdf_error, n_valid = bc.sampling_consistency(bsdf, wi1, n=N_PAIRS, seed=2)
        assert n_valid > N_PAIRS // 4
        assert weight_error < 1e-4 and pdf_error < 1e-4
        passed, p_value, messages = bc.chi2_sampling(bsdf, wi1)
        assert passed, (np.degrees(theta), p_value, messages[-400:])


def test_chi2_rejects_a_wrong_jacobian():
    # Negative control: the pdf without the 1/(4 wo.h) of the half-vector mapping must fail.
    bsdf = load(alpha=0.3)
    wi = bc.spherical_to_vector(np.radians(40))
    ctx = mi.BSDFContext()

    def wrong_pdf(wo):
        si = bc.local_interaction(wi, dr.width(wo))
        h = dr.normalize(si.wi + wo)
        return bsdf.pdf(ctx, si, wo) * 4 * dr.dot(wo, h)

    passed, _, _ = bc.chi2_sampling(bsdf, wi, pdf_func=wrong_pdf)
    assert not passed


@pytest.mark.parametrize("params", [{"alpha": 0.3}, {"shadowing": "vcavity", "distribution": "ggx", "alpha_u": 0.2, "alpha_v": 0.5},
                                    {"fresnel": "schlick", "alpha": 0.3, "diffuse_reflectance": 0.6}])
def test_reciprocity(params):
    bsdf = load(**params)
    wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=4)
    keep = (wi[:, 2] > 1e-3) & (wo[:, 2] > 1e-3)
    wi, wo = wi[keep], wo[keep]
    f = bc.evaluate(bsdf, wi, wo)["eval"] / wo[:, 2:3]
    g = bc.evaluate(bsdf, wo, wi)["eval"] / wi[:, 2:3]
    assert (f > NOISE_FLOOR).any()
    assert bc.max_relative_error(f, g, floor=NOISE_FLOOR) < 1e-3


# --- energy ----------------------------------------------------------------------------

@pytest.mark.parametrize("distribution", ["beckmann", "ggx"])
@pytest.mark.parametrize("shadowing", ["smith", "vcavity"])
def test_white_furnace_at_most_one(distribution, shadowing):
    for alpha in (0.01, 0.1, 0.3, 1.0):
        bsdf = load(distribution=distribution, shadowing=shadowing, alpha=alpha)
        for theta in np.radians(FURNACE_ANGLES_DEG):
            albedo, se = bc.directional_albedo(bsdf, theta, n=N_FURNACE, seed=3)
            assert np.all(albedo <= 1 + 4 * se + 1e-4), (alpha, np.degrees(theta), albedo)
            if alpha <= 0.01 and theta < 1.3:
                assert np.all(albedo > 0.97)  # a smooth white mirror loses (almost) nothing


@pytest.mark.parametrize("fresnel", [{"fresnel": "dielectric"}, {"fresnel": "dielectric", "int_ior": 3.0},
                                     {"fresnel": "schlick", "f0": 0.2}])
def test_white_furnace_with_white_diffuse_base(fresnel):
    for alpha in (0.01, 0.3, 1.0):
        bsdf = load(alpha=alpha, diffuse_reflectance=1.0, **fresnel)
        for theta in np.radians(FURNACE_ANGLES_DEG):
            albedo, se = bc.directional_albedo(bsdf, theta, n=N_FURNACE, seed=3)
            assert np.all(albedo <= 1 + 4 * se + 1e-4), (alpha, np.degrees(theta), albedo)


# --- robustness ------------------------------------------------------------------------

@pytest.mark.parametrize("params", [{"alpha": 1e-4}, {"alpha": 1.0, "distribution": "ggx"},
                                    {"alpha_u": 1e-4, "alpha_v": 1.0, "sample_visible": False, "shadowing": "vcavity"},
                                    {"alpha": 1e-4, "fresnel": "dielectric", "diffuse_reflectance": 0.5},
                                    {"alpha": 1.0, "fresnel": "schlick", "diffuse_reflectance": 0.5}])
def test_no_nan_inf_or_negative(params):
    bsdf = load(**params)
    wi, wo = bc.random_direction_pairs(N_ROBUST, seed=9)
    e = bc.evaluate(bsdf, wi, wo)
    s1, s2 = bc.uniform_samples(N_ROBUST, seed=9)
    s = bc.sample(bsdf, wi, s1, s2)
    problems = bc.finite_nonnegative_report({"eval": e["eval"], "pdf": e["pdf"], "sample.weight": s["weight"],
                                             "sample.pdf": s["pdf"]})
    assert not problems, problems


# --- bad input -------------------------------------------------------------------------

@pytest.mark.parametrize("params,fragment", [
    ({"distribution": "phong"}, "'distribution'"),
    ({"fresnel": "metal"}, "'fresnel'"),
    ({"shadowing": "torrance"}, "'shadowing'"),
    ({"alpha": 0.0}, "'alpha'"),
    ({"alpha": -0.1}, "'alpha'"),
    ({"alpha_u": 0.1}, "'alpha_u'"),
    ({"alpha_v": 0.1}, "'alpha_v'"),
    ({"alpha": 0.1, "alpha_u": 0.1, "alpha_v": 0.2}, "'alpha'"),
    ({"material": "Unobtainium"}, "'material'"),
    ({"material": "Cu", "eta": 1.0}, "'material'"),
    ({"fresnel": "dielectric", "int_ior": "plasma"}, "'int_ior'"),
    ({"fresnel": "dielectric", "int_ior": -1.0}, "'int_ior'"),
    ({"fresnel": "schlick", "f0": 1.5}, "'f0'"),
    ({"fresnel": "schlick", "eta": 1.5}, "'eta'"),
    ({"diffuse_reflectance": 0.5}, "'diffuse_reflectance'"),
    ({"fresnel": "dielectric", "diffuse_reflectance": 2.0}, "'diffuse_reflectance'"),
])
def test_bad_parameters_fail_at_load(params, fragment):
    # mi.load_dict re-raises the plugin's ParameterError as a RuntimeError with its text.
    with pytest.raises((ParameterError, RuntimeError)) as info:
        load(**params)
    message = str(info.value)
    assert f"cooktorrance: parameter {fragment}" in message and "allowed" in message
