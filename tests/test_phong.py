"""Properties of the `phong` BSDF plugin, grouped as pbrt/Mitsuba do:
consistency, chi-square sampling, energy, reciprocity, match-the-reference,
variants and gradients, robustness, bad input."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade
from mitsuba_shade.brdf import phong as phong_math
from mitsuba_shade.compare import bsdf_checks as bc
from mitsuba_shade.compare import references as ref
# Chi-square samples (1M resolve a 1% density error in the 101 x 202
# histogram), pairs per consistency check, robustness pairs: shared with
# `mitsuba-shade verify` (compare/references.py says why each).
from mitsuba_shade.compare.references import CHI2_SAMPLES, N_PAIRS, N_ROBUST

# Chi-square: exponents from a broad lobe (1) to a near-mirror one (1000),
# incident angles from normal to grazing (85 degrees): the lobe's sampler
# changes regime across both (the mirror lobe is cut by the horizon at grazing
# angles, the n = 1000 lobe is narrower than one histogram cell at 101 rows).
CHI2_EXPONENTS = [1, 10, 100, 1000]
CHI2_ANGLES_DEG = [0, 30, 60, 85]
# Furnace: 10^6 sampled weights give a standard error ~1e-4 on the albedo.
N_FURNACE = 1_000_000
# Seed of the gradient pass, shared by the finite differences.
GRAD_SEED = 2


def phong(**params):
    return mi.load_dict({"type": "phong", **params})


# --- consistency ---------------------------------------------------------------

@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
@pytest.mark.parametrize("exponent", [1.0, 30.0, 500.0])
def test_eval_pdf_equals_eval_and_pdf(lobe, exponent):
    bsdf = phong(lobe=lobe, exponent=exponent)
    wi, wo = bc.random_direction_pairs(N_PAIRS, seed=1)
    e = bc.eval_pdf_consistency(bsdf, wi, wo)
    assert e["value_equal"] and e["pdf_equal"]
    # The check above must not pass vacuously on all-zero arrays.
    assert e["nonzero_pdf_fraction"] > 0.2


@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
@pytest.mark.parametrize("exponent", [1.0, 30.0, 1000.0])
@pytest.mark.parametrize("theta_deg", [0, 45, 80])
def test_sampled_weight_is_eval_over_pdf(lobe, exponent, theta_deg):
    bsdf = phong(lobe=lobe, exponent=exponent, specular_reflectance=0.4)
    wi = bc.spherical_to_vector(np.radians(theta_deg)).astype(np.float32)
    weight_error, pdf_error, n_valid = bc.sampling_consistency(bsdf, wi, n=N_PAIRS, seed=2)
    assert n_valid > N_PAIRS // 2
    assert weight_error < 1e-4
    assert pdf_error < 1e-4


def test_sampled_component_and_type_follow_the_lobe():
    # p_s = mean(rho_s) / (mean(rho_d) + mean(rho_s)) = 0.45 / (0.3 + 0.45) = 0.6.
    # Unequal reflectances, channel means: a p_s with the two swapped, or taken
    # from one channel only, is unbiased (so chi-square and the furnace pass)
    # but gives another share of glossy samples.
    bsdf = phong(exponent=200.0, diffuse_reflectance=ref.RGB(0.2, 0.4, 0.3), specular_reflectance=0.45)
    assert bc.lobe_choice_fraction(bsdf, [0, 0, 1], component=1) == pytest.approx(0.6, abs=2e-5)
    s1, s2 = bc.uniform_samples(20_000, seed=3)
    s = bc.sample(bsdf, [0, 0, 1], s1, s2)
    glossy = s["sampled_component"] == 1
    assert abs(glossy.mean() - 0.6) < 0.02
    assert np.all(s["sampled_type"][glossy] == int(mi.BSDFFlags.GlossyReflection))
    assert np.all(s["sampled_type"][~glossy] == int(mi.BSDFFlags.DiffuseReflection))


def test_flags_enable_emitter_sampling():
    bsdf = phong()
    assert mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
    assert mi.has_flag(bsdf.flags(), mi.BSDFFlags.FrontSide)
    assert bsdf.component_count() == 2
    assert mi.has_flag(bsdf.flags(0), mi.BSDFFlags.DiffuseReflection)
    assert mi.has_flag(bsdf.flags(1), mi.BSDFFlags.GlossyReflection)


def test_component_selection_through_context():
    bsdf = phong(exponent=40.0, specular_reflectance=0.3)
    wi, wo = bc.upper_hemisphere_pairs(10_000, seed=4)
    full = bc.evaluate(bsdf, wi, wo)
    ctx_d = mi.BSDFContext(mi.TransportMode.Radiance, mi.BSDFFlags.All, 0)
    ctx_s = mi.BSDFContext(mi.TransportMode.Radiance, mi.BSDFFlags.All, 1)
    diffuse = bc.evaluate(bsdf, wi, wo, ctx_d)
    specular = bc.evaluate(bsdf, wi, wo, ctx_s)
    assert bc.max_relative_error(diffuse["eval"] + specular["eval"], full["eval"]) < 1e-5
    lambert = 0.5 / np.pi * wo[:, 2:3]
    assert bc.max_relative_error(diffuse["eval"], np.repeat(lambert, 3, 1)) < 1e-5
    # A single enabled component is sampled with probability one.
    assert bc.chi2_sampling(bsdf, bc.spherical_to_vector(0.5), ctx=ctx_s)[0]


# --- chi-square sampling --------------------------------------------------------

@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
@pytest.mark.parametrize("exponent", CHI2_EXPONENTS)
def test_chi2_sampling(lobe, exponent):
    # A strong specular lobe so that its shape dominates the histogram.
    bsdf = phong(lobe=lobe, exponent=float(exponent), diffuse_reflectance=0.1, specular_reflectance=0.8)
    for theta in CHI2_ANGLES_DEG:
        passed, p_value, messages = bc.chi2_sampling(bsdf, bc.spherical_to_vector(np.radians(theta)),
                                                     sample_count=CHI2_SAMPLES)
        assert passed, f"theta={theta}: p={p_value}\n{messages}"


@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
def test_chi2_rejects_a_wrong_pdf(lobe):
    """Negative control: the harness must notice a density that is 20% off in a band."""
    bsdf = phong(lobe=lobe, exponent=30.0, specular_reflectance=0.5)
    wi = bc.spherical_to_vector(np.radians(30))
    ctx = mi.BSDFContext()

    def wrong_pdf(wo):
        si = bc.local_interaction(wi, dr.width(wo))
        return bsdf.pdf(ctx, si, wo) * dr.select(wo.z > 0.5, 1.2, 1.0)

    assert bc.chi2_sampling(bsdf, wi)[0]
    assert not bc.chi2_sampling(bsdf, wi, pdf_func=wrong_pdf)[0]


def test_chi2_rejects_a_missing_jacobian():
    """Negative control: the Blinn density without the 1/(4 wo.h) Jacobian is rejected."""
    bsdf = phong(lobe="blinn", exponent=30.0, diffuse_reflectance=0.0, specular_reflectance=1.0)
    wi = bc.spherical_to_vector(np.radians(20))

    def no_jacobian(wo):
        wi_v = mi.Vector3f(*map(float, wi))
        h = dr.normalize(wi_v + wo)
        pdf_h = phong_math.power_cosine_pdf(h.z, 30.0)
        return dr.select((wo.z > 0), pdf_h, 0.0)

    assert not bc.chi2_sampling(bsdf, wi, pdf_func=no_jacobian)[0]


# --- energy ------------------------------------------------------------------------

@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
@pytest.mark.parametrize("exponent", [1.0, 10.0, 100.0, 1000.0])
def test_white_furnace(lobe, exponent):
    """Albedo <= 1 at every angle, and rho_d + rho_s exactly at normal incidence."""
    kd, ks = 0.3, 0.7
    bsdf = phong(lobe=lobe, exponent=exponent, diffuse_reflectance=kd, specular_reflectance=ks)
    albedo0, error0 = bc.directional_albedo(bsdf, 0.0, n=N_FURNACE, seed=5)
    assert abs(albedo0[0] - (kd + ks)) < 4 * error0[0] + 1e-4
    for theta in np.radians([20, 40, 60, 75, 85, 89]):
        albedo, error = bc.directional_albedo(bsdf, theta, n=N_FURNACE, seed=6)
        assert albedo[0] <= 1 + 4 * error[0], f"theta={np.degrees(theta):.0f}: {albedo[0]}"


@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
def test_furnace_independent_of_the_sampler(lobe):
    """Uniform-hemisphere integration of eval gives the analytic normal-incidence albedo."""
    bsdf = phong(lobe=lobe, exponent=10.0, diffuse_reflectance=0.0, specular_reflectance=1.0)
    albedo, error = bc.directional_albedo(bsdf, 0.0, n=4_000_000, seed=7, method="uniform")
    assert abs(albedo[0] - 1.0) < 4 * error[0]


@pytest.mark.variant("scalar_rgb")
def test_blinn_normalization_is_exact_and_differs_from_the_approximation():
    # The exact factor integrates (n.h)^n cos(theta_o) to one at normal incidence;
    # check against 1D quadrature in theta_o (h is at theta_o / 2).
    for n in [1.0, 8.0, 100.0, 1000.0]:
        assert abs(phong_math.blinn_normalization(n) / ref.blinn_normalization_quadrature(n) - 1) < 1e-6
    assert abs((8 + 8) / (8 * np.pi) / phong_math.blinn_normalization(8.0) - 1.075) < 1e-3
    # and the quadrature itself reproduces the closed form of the mirror lobe's
    # normalisation (the same integral with cos(theta) in place of cos(theta/2)^n)
    assert ref.mirror_normalization(30.0) == pytest.approx((30 + 2) / (2 * np.pi))


# --- reciprocity --------------------------------------------------------------------

@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
def test_reciprocity(lobe):
    bsdf = phong(lobe=lobe, exponent=50.0, specular_reflectance=0.4)
    wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=8)
    forward = bc.evaluate(bsdf, wi, wo)["eval"] / wo[:, 2:3]
    backward = bc.evaluate(bsdf, wo, wi)["eval"] / wi[:, 2:3]
    keep = (wi[:, 2] > 1e-3) & (wo[:, 2] > 1e-3)
    assert bc.max_relative_error(forward[keep], backward[keep], floor=1e-3) < 1e-4


# --- match the reference: zero specular is `diffuse` ----------------------------

def test_zero_specular_equals_diffuse_eval_pdf_sample():
    rho = [0.7, 0.4, 0.1]
    ours = phong(diffuse_reflectance={"type": "rgb", "value": rho}, specular_reflectance=0.0)
    ref = mi.load_dict({"type": "diffuse", "reflectance": {"type": "rgb", "value": rho}})
    wi, wo = bc.random_direction_pairs(N_PAIRS, seed=9)
    a, b = bc.evaluate(ours, wi, wo), bc.evaluate(ref, wi, wo)
    assert np.array_equal(a["eval"], b["eval"])
    assert np.array_equal(a["pdf"], b["pdf"])
    s1, s2 = bc.uniform_samples(N_PAIRS, seed=10)
    sa, sb = bc.sample(ours, wi, s1, s2), bc.sample(ref, wi, s1, s2)
    assert np.array_equal(sa["weight"], sb["weight"])
    up = wi[:, 2] > 0
    assert np.array_equal(sa["wo"][up], sb["wo"][up])
    assert np.array_equal(sa["pdf"][up], sb["pdf"][up])


def _sphere_scene(bsdf, integrator="path", res=48, emitters=("point", "constant"), max_depth=3):
    scene = {
        "type": "scene",
        "integrator": {"type": integrator, "max_depth": max_depth},
        "sensor": {
            "type": "perspective",
            "fov": 35,
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": 8},
        },
        "sphere": {"type": "sphere", "bsdf": bsdf},
        "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(4),
                  "bsdf": {"type": "diffuse"}},
    }
    if "point" in emitters:
        scene["light"] = {"type": "point", "position": [2, 3, 3], "intensity": {"type": "rgb", "value": 20}}
    if "constant" in emitters:
        scene["ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": 0.2}}
    return mi.load_dict(scene)


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"], indirect=True)
def test_zero_specular_renders_the_diffuse_image(variant):
    assert mi.variant() == variant
    res = 48 if variant.startswith("llvm") else 12  # scalar runs Python per sample
    rho = {"type": "rgb", "value": [0.7, 0.4, 0.1]}
    ours = mi.render(_sphere_scene({"type": "phong", "diffuse_reflectance": rho, "specular_reflectance": 0.0}, res=res), seed=3)
    ref = mi.render(_sphere_scene({"type": "diffuse", "reflectance": rho}, res=res), seed=3)
    ours, ref = np.array(ours), np.array(ref)
    assert ref.mean() > 0.05
    if variant.startswith("llvm"):
        assert np.array_equal(ours, ref)
    else:
        # scalar_rgb: the plugin's Python arithmetic runs in double precision
        # (mi.Float is a Python float there), the built-in in float32.
        assert np.abs(ours - ref).max() < 1e-5


# --- variants and gradients ---------------------------------------------------------

@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"], indirect=True)
@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
def test_scalar_and_llvm_agree(lobe, variant):
    # Each variant against the float64 formula to 5e-5, so the two variants
    # agree to 1e-4 with each other; unlike a comparison of the two variants
    # alone, this also fails on a slip both share (e.g. a normalisation factor).
    kd, ks, n = 0.5, 0.3, 20.0
    wi, wo = bc.random_direction_pairs(300, seed=11)
    e = bc.evaluate(phong(lobe=lobe, exponent=n, diffuse_reflectance=kd, specular_reflectance=ks), wi, wo)
    value, pdf = ref.phong_eval_pdf(wi, wo, kd, ks, n, lobe)
    assert (pdf > 0).sum() > 50
    assert bc.max_relative_error(e["eval"], np.repeat(value[:, None], 3, 1), floor=1e-5) < 5e-5
    assert bc.max_relative_error(e["pdf"], pdf, floor=1e-5) < 5e-5


@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
@pytest.mark.parametrize("exponent", [1.0, 30.0, 300.0])
def test_eval_and_pdf_match_the_float64_formula(lobe, exponent):
    # 1e5 pairs incl. the hard cases: normalisation, cosine factor, lobe axis,
    # Jacobian and the mixture pdf all at once (float32 pow: ~1e-7 n relative).
    kd, ks = 0.4, 0.5
    wi, wo = bc.random_direction_pairs(N_PAIRS, seed=12)
    e = bc.evaluate(phong(lobe=lobe, exponent=exponent, diffuse_reflectance=kd, specular_reflectance=ks), wi, wo)
    value, pdf = ref.phong_eval_pdf(wi, wo, kd, ks, exponent, lobe)
    assert (value > ref.NOISE_FLOOR).mean() > 0.2
    assert bc.max_relative_error(e["eval"], np.repeat(value[:, None], 3, 1), ref.NOISE_FLOOR) < ref.MATCH_TOL
    assert bc.max_relative_error(e["pdf"], pdf, ref.NOISE_FLOOR) < ref.MATCH_TOL


@pytest.mark.parametrize("key, value, step", [("exponent.value", 20.0, 1.0),
                                              ("diffuse_reflectance.value", 0.4, 0.02)])
def test_render_gradient_matches_finite_differences(key, value, step):
    # Direct light from a point source only (no ambient, max_depth 2): the image is
    # a smooth function of the parameter at a fixed seed, so central differences
    # are accurate. Mitsuba differentiates with the random numbers of `seed_grad`
    # (it refuses seed_grad == seed), so the differences use that seed too and
    # the two estimates see the same samples.
    bsdf = {"type": "phong", "exponent": 20.0, "diffuse_reflectance": 0.4, "specular_reflectance": 0.3}
    scene = _sphere_scene(bsdf, integrator="prb", res=32, emitters=("point",), max_depth=2)
    params = mi.traverse(scene)
    full_key = f"sphere.bsdf.{key}"

    def loss_at(v):
        params[full_key] = type(params[full_key])(v)
        params.update()
        return float(np.mean(np.array(mi.render(scene, params, spp=4, seed=GRAD_SEED))))

    fd = (loss_at(value + step) - loss_at(value - step)) / (2 * step)
    params[full_key] = type(params[full_key])(value)
    dr.enable_grad(params[full_key])
    params.update()
    loss = dr.mean(mi.render(scene, params, spp=4, seed=GRAD_SEED + 1, seed_grad=GRAD_SEED), axis=None)
    dr.backward(loss)
    grad = float(np.sum(np.array(dr.grad(params[full_key]))))
    assert abs(fd) > 1e-5
    assert abs(grad - fd) < 0.01 * abs(fd), f"AD {grad} vs FD {fd}"


@pytest.mark.variant("llvm_ad_spectral")
def test_spectral_variant_loads_and_renders():
    assert mi.variant() == "llvm_ad_spectral"
    image = np.array(mi.render(_sphere_scene({"type": "phong", "exponent": 40.0}, res=16), spp=4))
    assert np.isfinite(image).all() and image.mean() > 0.01


# --- robustness ------------------------------------------------------------------------

@pytest.mark.parametrize("lobe", ["blinn", "mirror"])
@pytest.mark.parametrize("exponent", [0.01, 1.0, 1e4])
def test_no_nan_inf_or_negative_values(lobe, exponent):
    bsdf = phong(lobe=lobe, exponent=exponent, specular_reflectance=0.5)
    wi, wo = bc.random_direction_pairs(N_ROBUST, seed=12)
    e = bc.evaluate(bsdf, wi, wo)
    s1, s2 = bc.uniform_samples(N_ROBUST, seed=13)
    s = bc.sample(bsdf, wi, s1, s2)
    assert bc.finite_nonnegative_report({**e, "sample.weight": s["weight"], "sample.pdf": s["pdf"]}) == []
    assert np.isfinite(s["wo"]).all()
    below = (wi[:, 2] <= 0) | (wo[:, 2] <= 0)
    assert np.all(e["eval"][below] == 0) and np.all(e["pdf"][below] == 0)


# --- bad input ------------------------------------------------------------------------

@pytest.mark.parametrize("params, fragment", [
    ({"exponent": 0.0}, "'exponent'"),
    ({"exponent": -3.0}, "'exponent'"),
    ({"diffuse_reflectance": -0.1}, "'diffuse_reflectance'"),
    # Mitsuba's own RGB parser rejects this one, naming the plugin and the range.
    ({"specular_reflectance": {"type": "rgb", "value": [0.1, -0.2, 0.1]}}, "range [0, 1]"),
    ({"lobe": "cook"}, "allowed: blinn, mirror"),
    ({"diffuse_reflectance": 0.8, "specular_reflectance": 0.4}, "energy conservation"),
    ({"diffuse_reflectance": {"type": "rgb", "value": [0.2, 0.9, 0.2]}, "specular_reflectance": 0.2}, "<= 1"),
])
def test_bad_parameters_fail_at_load(params, fragment):
    with pytest.raises(Exception) as info:
        phong(**params)
    message = str(info.value)
    assert "phong" in message and fragment in message


def test_energy_limit_is_inclusive():
    bsdf = phong(diffuse_reflectance=0.7, specular_reflectance=0.3)
    assert "PhongBSDF" in repr(bsdf)


def test_to_string_names_the_parameters():
    text = str(phong(lobe="mirror", exponent=12.0))
    assert "mirror" in text and "12" in text and "diffuse_reflectance" in text


def test_traverse_exposes_differentiable_parameters():
    params = mi.traverse(phong())
    for key in ("diffuse_reflectance.value", "specular_reflectance.value", "exponent.value"):
        assert key in params
        # ParamFlags.Differentiable is 0: only the NonDifferentiable bit tells.
        assert not bc.non_differentiable(params, key)


def test_non_differentiable_flag_is_detected():
    # Negative control of the check above: dielectric exposes its IOR ratio as
    # NonDifferentiable, and a flags test with `& Differentiable` cannot see it.
    params = mi.traverse(mi.load_dict({"type": "dielectric"}))
    assert bc.non_differentiable(params, "eta")
    assert int(params.flags("eta")) & int(mi.ParamFlags.Differentiable) == 0  # the old, vacuous test


def test_parameters_changed_revalidates():
    scene_bsdf = phong()
    params = mi.traverse(scene_bsdf)
    params["exponent.value"] = type(params["exponent.value"])(-2.0)
    with pytest.raises(Exception, match="exponent"):
        params.update()


# --- random parameters (hypothesis) ------------------------------------------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


# Reflectances are 0 or >= 1e-3: below that, float32 rounds p_s = rho_s / (rho_d + rho_s)
# to exactly 1 and a 1e-30 diffuse lobe gets no samples (harmless, but not "consistent").
REFLECTANCE = st.one_of(st.just(0.0), st.floats(1e-3, 1.0))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kd=REFLECTANCE, share=REFLECTANCE, log_n=st.floats(-2.0, 4.0),
       lobe=st.sampled_from(["blinn", "mirror"]), seed=st.integers(0, 2**16))
def test_random_parameters_give_finite_consistent_values(kd, share, log_n, lobe, seed):
    ks = (1.0 - kd) * share
    bsdf = phong(lobe=lobe, exponent=10.0 ** log_n, diffuse_reflectance=kd, specular_reflectance=ks)
    wi, wo = bc.random_direction_pairs(2_000, seed=seed)
    e = bc.evaluate(bsdf, wi, wo)
    assert bc.finite_nonnegative_report(e) == []
    s1, s2 = bc.uniform_samples(2_000, seed=seed)
    s = bc.sample(bsdf, wi, s1, s2)
    assert bc.finite_nonnegative_report({"weight": s["weight"], "pdf": s["pdf"]}) == []
    assert np.array_equal(e["eval"], e["eval_pdf_value"]) and np.array_equal(e["pdf"], e["eval_pdf_pdf"])
    # Wherever a direction can be sampled its value is non-zero, and vice versa
    # for the upper hemisphere (pdf > 0 exactly where eval > 0 when both lobes are on).
    up = (wi[:, 2] > 1e-3) & (wo[:, 2] > 1e-3)
    if kd > 0 and ks > 0:
        assert np.array_equal(e["pdf"][up] > 0, e["eval"][up, 0] > 0)
