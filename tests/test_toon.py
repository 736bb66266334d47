"""Properties of the `toon` BSDF plugin: band values, albedo, highlight,
consistency, chi-square sampling, robustness, bad input."""

import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401  (registers the plugins)
from mitsuba_shade._params import ParameterError
from mitsuba_shade.brdf import toon as toon_math
from mitsuba_shade.compare import bsdf_checks as bc

N_PAIRS = 100_000
# Robustness: the issue asks for 10^6 pairs incl. grazing and below-horizon.
N_ROBUST = 1_000_000
# Furnace: 5e5 samples; with the bands alone the weight is constant (no noise at all).
N_FURNACE = 500_000
CHI2_ANGLES_DEG = [0, 45, 80]
# Hard band edges are discontinuities of the pdf; 201 histogram rows keep the
# trapezoid integration of the cells at the edges accurate enough (101 gives p ~ 0.02).
CHI2_RES_HARD_EDGES = 201

CONFIGS = [
    {},
    {"bands": 3, "smooth": 0.1},
    {"specular_reflectance": 0.5, "highlight_size": 0.2},
    {"bands": 6, "smooth": 0.05, "specular_reflectance": 0.3, "reflectance": {"type": "rgb", "value": [0.8, 0.3, 0.2]}},
]


@pytest.fixture(autouse=True, scope="module")
def _variant():
    mi.set_variant("llvm_ad_rgb")


def toon(**params):
    return mi.load_dict({"type": "toon", **params})


# --- band values and energy --------------------------------------------------------

def test_band_values_match_the_seed_table():
    rho = 0.6
    cosines = np.array([0.0001, 0.1, 0.2499, 0.25, 0.3, 0.4999, 0.5, 0.6, 0.7499, 0.75, 0.9, 1.0])
    expected_q = np.array([0, 0, 0, 0.25, 0.25, 0.25, 0.5, 0.5, 0.5, 0.75, 0.75, 0.75])
    wo = bc.spherical_to_vector(np.arccos(cosines), 0.3).astype(np.float32)
    wo[:, 2] = cosines  # exact cosines at the band edges
    wi = np.tile(np.float32([0.3, 0.0, 0.954]), (len(cosines), 1))
    value = bc.evaluate(toon(reflectance=rho), wi, wo)["eval"][:, 0]
    np.testing.assert_allclose(value, rho * expected_q / np.pi, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("params,factor", [({}, 0.75), ({"bands": 2}, 0.5), ({"bands": 5, "smooth": 0.15}, 0.8),
                                           ({"bands": 1}, 0.0)])
def test_albedo_is_rho_times_band_factor(params, factor):
    rho = np.array([0.8, 0.4, 0.2])
    bsdf = toon(reflectance={"type": "rgb", "value": rho.tolist()}, **params)
    for theta in np.radians([0, 40, 80]):
        sampled, _ = bc.directional_albedo(bsdf, theta, n=N_FURNACE, seed=1)
        uniform, se = bc.directional_albedo(bsdf, theta, n=N_FURNACE, seed=1, method="uniform")
        np.testing.assert_allclose(sampled, factor * rho, rtol=1e-5, atol=1e-7)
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

@pytest.mark.parametrize("params", CONFIGS, ids=lambda p: ",".join(p) or "defaults")
def test_consistency_and_chi2(params):
    bsdf = toon(**params)
    wi, wo = bc.random_direction_pairs(N_PAIRS, seed=1)
    e = bc.evaluate(bsdf, wi, wo)
    assert np.array_equal(e["eval"], e["eval_pdf_value"])
    assert np.array_equal(e["pdf"], e["eval_pdf_pdf"])
    assert (e["pdf"] > 0).mean() > 0.1
    res = CHI2_RES_HARD_EDGES if params.get("smooth", 0) == 0 else 101
    for theta in np.radians(CHI2_ANGLES_DEG):
        wi1 = bc.spherical_to_vector(theta).astype(np.float32)
        weight_error, pdf_error, n_valid = bc.sampling_consistency(bsdf, wi1, n=N_PAIRS, seed=2)
        assert n_valid > N_PAIRS // 2
        assert weight_error < 1e-4 and pdf_error < 1e-4
        passed, p_value, messages = bc.chi2_sampling(bsdf, wi1, res=res)
        assert passed, (np.degrees(theta), p_value, messages[-400:])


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
