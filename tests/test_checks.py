"""The verification harness itself (``compare/bsdf_checks.py``, ``compare/references.py``):
each check must fail on the bug it exists for, shown on deliberately wrong
BSDFs built around real ones, and the float64 references must agree with
Mitsuba's own implementations of the same formulas."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401  (registers the plugins)
from mitsuba_shade.compare import bsdf_checks as bc
from mitsuba_shade.compare import references as ref

# A few pairs and samples are enough: the defects below are large against
# float noise, and the correct BSDF (positive control) passes at these sizes.
N = 20_000
ANGLES_DEG = [30]


class Skewed:
    """A real BSDF with one deliberate defect (duck-typed for bsdf_checks).

    defect : ``eval_pdf`` (its value 0.1% off eval), ``weight`` (the sampled
        weight 0.1% off eval/pdf), ``sampled_pdf`` (bs.pdf 0.1% off pdf),
        ``density`` (pdf 20% too high where cos(theta_o) > 0.5, sample unchanged)
        or ``None`` (no defect: the positive control).
    """

    def __init__(self, inner, defect=None):
        self.inner, self.defect = inner, defect

    def eval(self, ctx, si, wo, active=True):
        return self.inner.eval(ctx, si, wo, active)

    def pdf(self, ctx, si, wo, active=True):
        pdf = self.inner.pdf(ctx, si, wo, active)
        if self.defect == "density":
            pdf = pdf * dr.select(wo.z > 0.5, 1.2, 1.0)
        return pdf

    def eval_pdf(self, ctx, si, wo, active=True):
        value, pdf = self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)
        if self.defect == "eval_pdf":
            value = value * 1.001
        return value, pdf

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs, weight = self.inner.sample(ctx, si, sample1, sample2, active)
        if self.defect == "weight":
            weight = weight * 1.001
        if self.defect == "sampled_pdf":
            bs.pdf = bs.pdf * 1.001
        return bs, weight


def phong():
    return mi.load_dict({"type": "phong", "exponent": 20.0, "specular_reflectance": 0.4})


def test_battery_passes_the_real_bsdf():
    report = bc.sampling_battery(Skewed(phong()), ANGLES_DEG, n_pairs=N)
    assert report.failures() == []
    assert report.angles[0].n_valid > N // 2 and report.nonzero_pdf_fraction > 0.2


@pytest.mark.parametrize("defect, message", [
    ("eval_pdf", "eval_pdf value != eval"),
    ("weight", "weight != eval/pdf"),
    ("sampled_pdf", "sampled pdf != pdf"),
    ("density", "chi-square rejects"),
])
def test_battery_reports_each_defect(defect, message):
    # 1e-3 defects are ten times the 1e-4 consistency bound: a harness whose
    # comparison is loosened to 1e-2, or that compares a value with itself,
    # lets them through.
    failures = bc.sampling_battery(Skewed(phong(), defect), ANGLES_DEG, n_pairs=N).failures()
    assert any(message in f for f in failures), failures


def test_battery_refuses_a_vacuous_pass():
    # A black BSDF (both reflectances 0) is consistent in every check, on no
    # data: the battery must say so instead of passing.
    black = mi.load_dict({"type": "phong", "diffuse_reflectance": 0.0, "specular_reflectance": 0.0})
    failures = bc.sampling_battery(black, ANGLES_DEG, n_pairs=N).failures()
    assert any("samples valid" in f for f in failures), failures


def test_max_relative_error_counts_non_finite_values():
    # A NaN in the plugin's output must not vanish in a max().
    assert bc.max_relative_error([1.0, np.nan], [1.0, 1.0]) == np.inf
    assert bc.max_relative_error([1.0, 2.0], [1.0, 1.0]) == pytest.approx(1.0)


def test_lobe_choice_fraction_is_exact_for_a_threshold():
    # phong picks the glossy lobe where sample1 < p_s = 0.4 / (0.5 + 0.4).
    assert bc.lobe_choice_fraction(phong(), [0, 0, 1], component=1) == pytest.approx(0.4 / 0.9, abs=2e-5)


# --- the float64 references against Mitsuba's own implementations --------------


def test_fresnel_dielectric_reference_equals_mitsuba():
    cos = np.linspace(0.0, 1.0, 101)
    for eta in (1.5, 1.0 / 1.33):
        theirs = np.array(mi.fresnel(mi.Float(cos), mi.Float(eta))[0], np.float64)
        np.testing.assert_allclose(ref.fresnel_dielectric(cos, eta), theirs, atol=2e-6)


@pytest.mark.parametrize("distribution", ["beckmann", "ggx"])
def test_smith_g1_reference_equals_mitsuba(distribution):
    # Mitsuba's MicrofacetDistribution is roughconductor's; the reference is
    # what the V-cavity test divides by.
    alpha = 0.3
    kind = mi.MicrofacetType.Beckmann if distribution == "beckmann" else mi.MicrofacetType.GGX
    distr = mi.MicrofacetDistribution(kind, alpha, alpha)
    wi, wo = bc.upper_hemisphere_pairs(2_000, seed=3)
    keep = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)
    wi, wo = wi[keep], wo[keep]
    m = ref.half_vector(wi, wo)
    theirs = np.array(distr.smith_g1(bc.to_vector3f(wi), bc.to_vector3f(m.astype(np.float32))), np.float64)
    np.testing.assert_allclose(ref.smith_g1(wi, m, distribution, alpha), theirs, rtol=2e-5, atol=1e-7)


def test_toon_band_albedo_factor_is_the_integral_of_the_table():
    # 2 int_0^1 Q, by the midpoint rule on the float64 table itself.
    mu = (np.arange(400_000) + 0.5) / 400_000
    for bands, smooth in ((4, 0.0), (3, 0.1), (7, 0.02)):
        integral = 2 * ref.toon_band_table(mu, bands, smooth).mean()
        assert integral == pytest.approx(ref.toon_band_albedo_factor(bands), abs=1e-5)


def test_phong_reference_at_normal_incidence_integrates_to_the_albedo():
    # The float64 phong formula (no diffuse) integrates to ks at normal
    # incidence for both lobes: a check of the reference's normalisations.
    theta = (np.arange(100_000) + 0.5) / 100_000 * np.pi / 2
    wo = bc.spherical_to_vector(theta, 0.0)
    wi = np.tile([0.0, 0.0, 1.0], (theta.size, 1))
    for lobe in ref.PHONG_LOBES:
        value, _ = ref.phong_eval_pdf(wi, wo, 0.0, 0.7, 30.0, lobe)
        albedo = np.sum(value * np.sin(theta)) * (np.pi / 2 / theta.size) * 2 * np.pi
        assert albedo == pytest.approx(0.7, rel=1e-5)
