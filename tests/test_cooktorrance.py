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
from mitsuba_shade.compare import references as ref
# Pairs per comparison, the "equal to the reference" bound, the float-noise
# floor and the robustness sample count: shared with `mitsuba-shade verify`.
from mitsuba_shade.compare.references import MATCH_TOL, N_PAIRS, N_ROBUST, NOISE_FLOOR, RGB

# Furnace: 5e5 sampled weights give a standard error ~1e-4 on the albedo.
N_FURNACE = 500_000
# Incident angles from normal to grazing for chi-square and the furnace.
CHI2_ANGLES_DEG = [0, 60, 85]
FURNACE_ANGLES_DEG = [0, 45, 70, 85]

def load(kind="cooktorrance", **params):
    return mi.load_dict({"type": kind, **params})


def context(component):
    ctx = mi.BSDFContext()
    ctx.component = component
    return ctx


# --- match the reference ----------------------------------------------------------

@pytest.mark.parametrize("params", ref.ROUGHCONDUCTOR_CONFIGS,
                         ids=lambda p: ",".join(f"{k}={v}" if not isinstance(v, dict) else k for k, v in p.items()) or "defaults")
def test_matches_roughconductor(params):
    r = bc.compare_to_reference(load(**params), load("roughconductor", **params), n=N_PAIRS, seed=11,
                                floor=NOISE_FLOOR)
    assert r["n_nonzero"] > 1000 and r["n_valid_samples"] > N_PAIRS // 2  # not vacuous
    for key in ("eval", "pdf", "eval_pdf", "sample_wo", "sample_pdf", "sample_weight"):
        assert r[key] <= MATCH_TOL, (key, r[key])


@pytest.mark.parametrize("variant", ["llvm_ad_spectral", "llvm_ad_mono"], indirect=True)
def test_presets_match_roughconductor_in_other_variants(variant):
    # The tabulated IORs become an irregular spectrum (spectral) or a luminance
    # (mono) there, built without a nested mi.load_dict.
    assert mi.variant() == variant
    for material in ("Cu", "Au"):
        params = {"material": material, "alpha": 0.2}
        r = bc.compare_to_reference(load(**params), load("roughconductor", **params), n=20_000, seed=5,
                                    floor=NOISE_FLOOR)
        assert r["n_nonzero"] > 1000
        for key in ("eval", "pdf", "sample_weight"):
            assert r[key] <= MATCH_TOL, (material, key, r[key])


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


@pytest.mark.parametrize("params", [{}, {"alpha_u": 0.1, "alpha_v": 0.3, "material": "Cu", "specular_reflectance": 0.5},
                                    {"distribution": "ggx", "eta": 2.0, "k": 3.0}],
                         ids=["defaults", "anisotropic", "eta-k"])
def test_traverse_flags_equal_roughconductor(params):
    # Same keys and the same flags (Discontinuous for alpha, eta, k) as the
    # built-in, and nothing marked NonDifferentiable. ParamFlags.Differentiable
    # is 0, so only the NonDifferentiable bit can tell (see the phong tests'
    # negative control).
    ours, theirs = mi.traverse(load(**params)), mi.traverse(load("roughconductor", **params))
    assert set(ours.keys()) == set(theirs.keys()) and len(ours.keys()) >= 3
    for key in ours.keys():
        assert int(ours.flags(key)) == int(theirs.flags(key)), key
        assert not bc.non_differentiable(ours, key), key


def test_layer_parameters_are_differentiable():
    params = mi.traverse(load(fresnel="schlick", f0=0.1, diffuse_reflectance=0.5))
    assert {"f0.value", "diffuse_reflectance.value"} <= set(params.keys())
    for key in params.keys():
        assert not bc.non_differentiable(params, key), key


@pytest.mark.parametrize("variant,size,spp", [("llvm_ad_rgb", 48, 16), ("scalar_rgb", 16, 4)], indirect=["variant"])
def test_render_equals_roughconductor(variant, size, spp):
    # scalar_rgb runs Python per sample: keep that image tiny (16x16, 4 spp).
    assert mi.variant() == variant
    bsdf = {"distribution": "ggx", "alpha": 0.25, "material": "Cu"}
    images = [bc.render_array(mi.load_dict(bc.sphere_scene({"type": kind, **bsdf}, size, size, spp)), seed=3)
              for kind in ("cooktorrance", "roughconductor")]
    assert images[1].max() > 0.05  # the sphere and floor are lit
    # Cu's IOR table is converted to RGB in float here and in double in C++: 1e-6 relative.
    assert np.abs(images[0] - images[1]).max() <= 1e-4 * max(1.0, images[1].max())


def test_dielectric_glossy_component_equals_roughplastic():
    params = ref.ROUGHPLASTIC_GLOSSY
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
    # Catches a dropped (1 - F_o) or (1 - F_i) weight: the ratio is then not constant.
    eta = 1.5
    ours = load(fresnel="dielectric", int_ior=eta, diffuse_reflectance=0.5)
    plastic = load("plastic", int_ior=eta, diffuse_reflectance=0.5)
    wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=6)
    e, r = bc.evaluate(ours, wi, wo, context(1)), bc.evaluate(plastic, wi, wo, context(1))
    lit = r["eval"][:, 0] > NOISE_FLOOR
    assert lit.mean() > 0.9
    fdr_int = float(np.atleast_1d(np.array(mi.fresnel_diffuse_reflectance(mi.Float(1 / eta))))[0])
    expected = ref.plastic_diffuse_ratio(eta, fdr_int)
    assert expected == pytest.approx(0.907, abs=1e-3)
    assert bc.max_relative_error(e["eval"][lit], r["eval"][lit] * expected) < MATCH_TOL


def test_full_plugin_against_roughplastic_albedo_is_bounded():
    # roughplastic's base uses the tabulated rough transmittance and re-reflection
    # under the coating; ours the smooth (1 - F) weights: directional albedos differ,
    # by at most this much for rho = 0.5, eta = 1.5, alpha = 0.2 (measured 0.03 at
    # normal incidence, 0.12 at 85 degrees, where the rough interface still transmits).
    bound = ref.ROUGHPLASTIC_ALBEDO_BOUND
    params = ref.ROUGHPLASTIC_FULL
    ours, rough = load(fresnel="dielectric", **params), load("roughplastic", **params)
    for theta in np.radians(FURNACE_ANGLES_DEG):
        a, _ = bc.directional_albedo(ours, theta, n=N_FURNACE, seed=2)
        b, _ = bc.directional_albedo(rough, theta, n=N_FURNACE, seed=2)
        assert np.all(np.abs(a - b) <= bound), (np.degrees(theta), a, b)
        assert np.all(a <= b + 1e-3)  # no brightening under the coating: ours is the darker


# --- V-cavity shadowing ---------------------------------------------------------------

@pytest.mark.parametrize("params", ref.VCAVITY_CONFIGS, ids=lambda p: p.get("distribution", "beckmann"))
def test_vcavity_ratio_to_smith_is_analytic(params):
    # D, F and the rest are shared, so eval_vcavity / eval_smith must be
    # G_vcav / (G1 G1), here in float64. Catches a slip in either shadowing term
    # (e.g. wi and wo swapped in one branch of the min, or a Smith constant).
    vcavity = load(**params)
    smith = load(**{k: v for k, v in params.items() if k != "shadowing"})
    error, n_lit = bc.vcavity_ratio_error(vcavity, smith, params, N_PAIRS, seed=8)
    assert n_lit > 1000
    assert error < 1e-4


def test_reference_shadowing_formulas_give_the_known_values():
    # The float64 references themselves, at a configuration where V-cavity and
    # Smith differ most: theta_i = 80, theta_o = 70 degrees, same azimuth,
    # Beckmann alpha 0.3: G_vcav 0.090 against Smith's G1 G1 0.871.
    alpha = 0.3
    pi, po = bc.spherical_to_vector(np.radians([80.0]), 0.0), bc.spherical_to_vector(np.radians([70.0]), 0.0)
    hh = ref.half_vector(pi, po)
    assert ref.vcavity_g(pi, po, hh)[0] == pytest.approx(0.090, abs=5e-4)
    g_smith = ref.smith_g1(pi, hh, "beckmann", alpha) * ref.smith_g1(po, hh, "beckmann", alpha)
    assert g_smith[0] == pytest.approx(0.871, abs=5e-4)
    # G1 is 0 where the direction sees the back of the microfacet
    assert ref.smith_g1(pi, -hh, "beckmann", alpha)[0] == 0.0


@pytest.mark.parametrize("fresnel", [{"fresnel": "schlick", "f0": RGB(0.1, 0.5, 0.9)},
                                     {"fresnel": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}],
                         ids=["schlick", "dielectric"])
def test_fresnel_layer_ratio_to_the_mirror_is_analytic(fresnel):
    # The glossy lobe with a Fresnel layer over the same lobe with F = 1 is
    # F(wi.h), per channel, here in float64. Catches a slip in the Schlick
    # polynomial (e.g. exponent 4) or F taken at cos(theta_i) instead of wi.h.
    lobe = {"alpha": 0.3, "shadowing": "vcavity"}
    if fresnel["fresnel"] == "schlick":
        f0 = np.asarray(fresnel["f0"]["value"])
        reference = lambda c: ref.schlick(c[:, None], f0[None, :])  # noqa: E731
    else:
        reference = lambda c: ref.fresnel_dielectric(c, fresnel["int_ior"] / fresnel["ext_ior"])  # noqa: E731
    error, n_lit = bc.fresnel_ratio_error(load(**lobe, **fresnel), load(**lobe), reference, N_PAIRS, seed=3)
    assert n_lit > 1000
    assert error < MATCH_TOL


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

@pytest.mark.parametrize("params", ref.COOKTORRANCE_MODES,
                         ids=lambda p: ",".join(f"{k}={v}" if not isinstance(v, dict) else k for k, v in p.items()))
def test_consistency_and_chi2(params):
    # eval_pdf == (eval, pdf) on pairs with > 5% non-zero pdf; weight == eval/pdf
    # and bs.pdf == pdf (1e-4) on > 25% valid samples; chi-square at each angle.
    report = bc.sampling_battery(load(**params), CHI2_ANGLES_DEG)
    assert len(report.angles) == len(CHI2_ANGLES_DEG)
    assert report.failures(min_nonzero_pdf_fraction=0.05, min_valid_fraction=0.25, tol=1e-4) == []


@pytest.mark.parametrize("params, theta_deg", [
    ({"fresnel": "dielectric", "int_ior": 1.5, "ext_ior": 1.0, "alpha": 0.2, "diffuse_reflectance": 0.5}, 30.0),
    ({"fresnel": "schlick", "f0": 0.1, "alpha": 0.4, "diffuse_reflectance": RGB(0.8, 0.2, 0.1),
      "specular_reflectance": 0.6}, 60.0),
])
def test_lobe_choice_follows_the_documented_probability(params, theta_deg):
    # sample1 < p_s picks the glossy lobe with
    # p_s = F_i k_s / (F_i k_s + (1 - F_i) rho) (channel means, F at the macro-normal).
    # A wrong p_s stays unbiased (pdf and weight use the same p_s), so neither
    # chi-square nor the furnace notices it; this does (e.g. (1 - F_i) dropped
    # from the diffuse weight, or F taken at normal incidence).
    wi = bc.spherical_to_vector(np.radians(theta_deg))
    cos_i = float(wi[2])
    if params["fresnel"] == "dielectric":
        f_i = float(ref.fresnel_dielectric(cos_i, params["int_ior"] / params["ext_ior"]))
    else:
        f_i = float(ref.schlick(cos_i, params["f0"]))
    rho = params["diffuse_reflectance"]
    rho_mean = float(np.mean(rho["value"])) if isinstance(rho, dict) else rho
    ks = params.get("specular_reflectance", 1.0)
    expected = f_i * ks / (f_i * ks + (1 - f_i) * rho_mean)
    assert 0.02 < expected < 0.5
    assert bc.lobe_choice_fraction(load(**params), wi, component=0) == pytest.approx(expected, abs=2e-5)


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
