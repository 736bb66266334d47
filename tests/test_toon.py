"""Properties of the `toon` BSDF plugin: band values, albedo, highlight,
consistency, chi-square sampling, robustness, bad input."""

import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401  (registers the plugins)
from mitsuba_shade._params import ParameterError
from mitsuba_shade.brdf import toon as toon_math
from mitsuba_shade.compare import bsdf_checks as bc
from mitsuba_shade.compare import references as ref
# Pair and sample counts, and the chi-square rows for hard band edges: shared
# with `mitsuba-shade verify` (see compare/references.py for why each).
from mitsuba_shade.compare.references import CHI2_RES, CHI2_RES_HARD_EDGES, N_PAIRS, N_ROBUST

# Furnace: 5e5 samples; with the bands alone the weight is constant (no noise at all).
N_FURNACE = 500_000
CHI2_ANGLES_DEG = [0, 45, 80]


def toon(**params):
    return mi.load_dict({"type": "toon", **params})


# --- band values and energy --------------------------------------------------------

def test_band_values_match_the_four_band_table():
    rho = 0.6
    cosines = np.array([0.0001, 0.1, 0.2499, 0.25, 0.3, 0.4999, 0.5, 0.6, 0.7499, 0.75, 0.9, 1.0])
    expected_q = np.array([0, 0, 0, 0.25, 0.25, 0.25, 0.5, 0.5, 0.5, 0.75, 0.75, 0.75])
    wo = bc.spherical_to_vector(np.arccos(cosines), 0.3).astype(np.float32)
    wo[:, 2] = cosines  # exact cosines at the band edges
    wi = np.tile(np.float32([0.3, 0.0, 0.954]), (len(cosines), 1))
    value = bc.evaluate(toon(reflectance=rho), wi, wo)["eval"][:, 0]
    np.testing.assert_allclose(value, rho * expected_q / np.pi, rtol=1e-6, atol=1e-9)
    # the float64 reference that verify uses agrees with the literal table
    np.testing.assert_array_equal(ref.toon_band_table(cosines.astype(np.float32), 4), expected_q)


@pytest.mark.parametrize("params", [{"bands": 3}, {"bands": 5, "smooth": 0.15}, {"bands": 7, "smooth": 0.02},
                                    {"bands": 4, "specular_reflectance": 0.4, "highlight_size": 0.3}],
                         ids=["3", "5-smooth", "7-smooth", "4-highlight"])
def test_band_values_match_the_reference_table(params):
    # eval = rho Q(cos theta_o) / pi (+ ks / pi where n.h >= cos(size 90 deg))
    # on 1e5 pairs against the float64 table: catches a wrong edge (k/N off by
    # one), a ramp not centred on its edge, a highlight threshold or value slip.
    rho = np.array([0.9, 0.5, 0.2])
    bands, smooth = params["bands"], params.get("smooth", 0.0)
    ks = np.full(3, params["specular_reflectance"]) if "specular_reflectance" in params else None
    bsdf = toon(**{**params, "reflectance": ref.RGB(*rho)})
    error, n_lit = bc.toon_band_error(bsdf, rho, bands, smooth, N_PAIRS, seed=4, ks=ks,
                                      highlight_size=params.get("highlight_size", 0.1))
    assert n_lit > N_PAIRS // 2
    assert error < ref.MATCH_TOL


@pytest.mark.parametrize("params,factor", [({}, 0.75), ({"bands": 2}, 0.5), ({"bands": 5, "smooth": 0.15}, 0.8),
                                           ({"bands": 1}, 0.0)])
def test_albedo_is_rho_times_band_factor(params, factor):
    rho = np.array([0.8, 0.4, 0.2])
    bsdf = toon(reflectance={"type": "rgb", "value": rho.tolist()}, **params)
    for theta in np.radians([0, 40, 80]):
        sampled, _ = bc.directional_albedo(bsdf, theta, n=N_FURNACE, seed=1)
        uniform, se = bc.directional_albedo(bsdf, theta, n=N_FURNACE, seed=1, method="uniform")
        np.testing.assert_allclose(sampled, factor * rho, rtol=1e-5, atol=1e-7)
        assert ref.toon_band_albedo_factor(params.get("bands", 4)) == pytest.approx(factor, abs=1e-12)
        assert np.all(np.abs(uniform - factor * rho) <= 4 * se + 1e-6)  # independent of the sampler


def test_highlight_band_is_hard_edged_on_n_dot_h():
    size, ks = 0.2, 0.5
    bsdf = toon(reflectance=0.0, specular_reflectance=ks, highlight_size=size)
    threshold = np.cos(size * np.pi / 2)
    # wi and wo symmetric about the normal at polar angle t: h = n, n.h = 1 (lit);
    # tilt wo so that h leaves the cone.
    wi = bc.spherical_to_vector(np.radians([30.0, 30.0]), 0.0).astype(np.float32)
    wo = bc.spherical_to_vector(np.radians([30.0, 80.0]), np.pi).astype(np.float32)
    h = (wi + wo) / np.linalg.norm(wi + wo, axis=1, keepdims=True)
    assert h[0, 2] >= threshold > h[1, 2]
    value = bc.evaluate(bsdf, wi, wo)["eval"][:, 0]
    np.testing.assert_allclose(value, [ks / np.pi, 0.0], rtol=1e-6)
    # The edge itself: h 0.05 degrees inside and outside the 18-degree cone
    # (n.h differs by 2.7e-4 from the threshold, float32 noise is 1e-7).
    # Catches a threshold off by more than 0.05 degrees, e.g. size * 90 * 0.9.
    edge = size * np.pi / 2
    h_edge = bc.spherical_to_vector(np.array([edge - np.radians(0.05), edge + np.radians(0.05)]), 0.0)
    wi_edge = np.tile(bc.spherical_to_vector(np.radians(30.0), 0.0), (2, 1))
    wo_edge = 2 * np.sum(wi_edge * h_edge, 1, keepdims=True) * h_edge - wi_edge
    assert np.all(wo_edge[:, 2] > 0.1)
    value = bc.evaluate(bsdf, wi_edge.astype(np.float32), wo_edge.astype(np.float32))["eval"][:, 0]
    np.testing.assert_allclose(value, [ks / np.pi, 0.0], rtol=1e-6)
    assert ref.toon_highlight_cos(size) == pytest.approx(threshold)
    # the same function the rasterizer can use
    cos_threshold = toon_math.highlight_cos_threshold(size)
    assert list(np.array(toon_math.highlight_band(mi.Float(h[:, 2]), cos_threshold))) == [1.0, 0.0]


def test_is_not_reciprocal_as_documented():
    bsdf = toon()
    wi = bc.spherical_to_vector(np.radians([10.0]), 0.0).astype(np.float32)
    wo = bc.spherical_to_vector(np.radians([78.0]), 2.0).astype(np.float32)  # cos 0.21: band 0
    f = bc.evaluate(bsdf, wi, wo)["eval"][0, 0] / wo[0, 2]
    g = bc.evaluate(bsdf, wo, wi)["eval"][0, 0] / wi[0, 2]
    assert abs(f - g) > 0.1 * max(f, g)


# --- consistency and sampling ------------------------------------------------------

@pytest.mark.parametrize("params", ref.TOON_CONFIGS, ids=lambda p: ",".join(f"{k}={v}" if not isinstance(v, dict) else k
                                                                  for k, v in p.items()) or "defaults")
def test_consistency_and_chi2(params):
    # eval_pdf == (eval, pdf) on pairs with > 10% non-zero pdf; weight == eval/pdf
    # and bs.pdf == pdf (1e-4) on > 50% valid samples; chi-square at each angle.
    res = CHI2_RES_HARD_EDGES if params.get("smooth", 0) == 0 else CHI2_RES
    report = bc.sampling_battery(toon(**params), CHI2_ANGLES_DEG, chi2_res=res)
    assert len(report.angles) == len(CHI2_ANGLES_DEG)
    assert report.failures(min_nonzero_pdf_fraction=0.1, min_valid_fraction=0.5, tol=1e-4) == []


@pytest.mark.parametrize("params, theta_deg", [({"specular_reflectance": 0.3, "highlight_size": 0.2}, 0.0),
                                               ({"bands": 6, "specular_reflectance": 0.1, "highlight_size": 0.5,
                                                 "reflectance": ref.RGB(0.8, 0.3, 0.2)}, 50.0)])
def test_lobe_choice_follows_the_documented_probability(params, theta_deg):
    # sample1 < p_h picks the highlight with p_h = 8 ks (1 - cos theta_h) /
    # (8 ks (1 - cos theta_h) + rho (N-1)/N). A wrong p_h stays unbiased
    # (pdf and weight use it alike): chi-square and the furnace cannot see it.
    rho = params.get("reflectance", 0.5)
    rho_mean = float(np.mean(rho["value"])) if isinstance(rho, dict) else rho
    expected = ref.toon_highlight_probability(params["specular_reflectance"], rho_mean, params.get("bands", 4),
                                              params["highlight_size"])
    assert 0.05 < expected < 0.95
    wi = bc.spherical_to_vector(np.radians(theta_deg))
    assert bc.lobe_choice_fraction(toon(**params), wi, component=1) == pytest.approx(expected, abs=2e-5)


def test_traverse_exposes_differentiable_parameters():
    params = mi.traverse(toon(specular_reflectance=0.4))
    assert {"reflectance.value", "specular_reflectance.value"} <= set(params.keys())
    for key in params.keys():
        assert not bc.non_differentiable(params, key), key


def test_chi2_rejects_cosine_pdf_for_band_sampling():
    # Negative control: claiming the cosine-hemisphere density for the band sampler must fail.
    bsdf = toon(bands=3, smooth=0.1)

    def cosine_pdf(wo):
        return mi.warp.square_to_cosine_hemisphere_pdf(wo)

    passed, _, _ = bc.chi2_sampling(bsdf, [0, 0, 1], pdf_func=cosine_pdf)
    assert not passed


# --- robustness and bad input ------------------------------------------------------

@pytest.mark.parametrize("params", [{}, {"bands": 8, "smooth": 0.125, "specular_reflectance": 1.0, "highlight_size": 1.0},
                                    {"bands": 1, "specular_reflectance": 0.4, "highlight_size": 0.01}])
def test_no_nan_inf_or_negative(params):
    bsdf = toon(**params)
    wi, wo = bc.random_direction_pairs(N_ROBUST, seed=9)
    e = bc.evaluate(bsdf, wi, wo)
    s1, s2 = bc.uniform_samples(N_ROBUST, seed=9)
    s = bc.sample(bsdf, wi, s1, s2)
    problems = bc.finite_nonnegative_report({"eval": e["eval"], "pdf": e["pdf"], "sample.weight": s["weight"],
                                             "sample.pdf": s["pdf"], "sample.wo": np.abs(s["wo"])})
    assert not problems, problems


@pytest.mark.parametrize("params,fragment", [
    ({"bands": 0}, "'bands'"),
    ({"bands": 2.5}, "'bands'"),
    ({"smooth": -0.1}, "'smooth'"),
    ({"smooth": 0.5}, "'smooth'"),  # > 1/bands = 0.25
    ({"highlight_size": 0.0}, "'highlight_size'"),
    ({"highlight_size": 1.5}, "'highlight_size'"),
    ({"reflectance": 1.5}, "'reflectance'"),
    ({"specular_reflectance": -1.0}, "'specular_reflectance'"),
])
def test_bad_parameters_fail_at_load(params, fragment):
    # mi.load_dict re-raises the plugin's ParameterError as a RuntimeError with its text.
    with pytest.raises((ParameterError, RuntimeError)) as info:
        toon(**params)
    message = str(info.value)
    assert f"toon: parameter {fragment}" in message and "allowed" in message
