"""Fitting analytic models to BSDFs (``mitsuba_shade.fit``): recovery, metrics, reparameterisation, options.

Every fit here uses the default direction grid (about 5100 pairs) and at most
100 iterations; each takes a fraction of a second on 2 cores.
"""

import math
import secrets

import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import fit
from mitsuba_shade.compare import bsdf_checks as bc
from mitsuba_shade.io import InputError

#: Relative tolerance of an exactly representable target's recovered alpha and F0: the fit reaches
#: float32 noise (relative error ~1e-7); 1e-3 leaves room for another CPU's rounding.
EXACT_TOLERANCE = 1e-3
#: eta and k: each pair (eta, k) along a curve of equal F0 changes F(theta) only near grazing
#: angles, which the metric cuts at 80 degrees, so they are less well determined than F0.
IOR_TOLERANCE = 1e-2
#: A distant start: alpha 4x the truth, eta and k far from the preset (F0 0.2 against 0.5-0.95).
DISTANT_START = "alpha=0.6,eta=1,k=1"


def _truth(spec):
    """eta, k and F0 of a roughconductor, read from the loaded plugin."""
    params = mi.traverse(mi.load_dict(spec))
    eta, k = (np.asarray(params[f"{n}.value"], np.float64).ravel() for n in ("eta", "k"))
    return eta, k, np.array(fit.conductor_f0(eta, k))


@pytest.mark.parametrize("spec,model", [
    ({"type": "roughconductor", "alpha": 0.15, "material": "Cu"}, "cooktorrance"),
    ({"type": "roughconductor", "alpha": 0.05, "material": "Au", "distribution": "ggx"},
     "cooktorrance:distribution=ggx"),
])
def test_cooktorrance_recovers_roughconductor(spec, model):
    """alpha, eta, k and F0 of a roughconductor preset, from a distant start.

    Catches a gradient that does not reach the plugin's parameters (params.update not
    propagating: the fit would stay at the start), a wrong chain rule through the
    reparameterisation, a transform whose range misses the truth, and an optimiser that stops early.
    """
    result = fit.fit(spec, model, init=DISTANT_START)
    eta, k, f0 = _truth(spec)
    print(result.summary())
    print(f"truth: alpha={spec['alpha']}, eta={eta}, k={k}, F0={f0}")
    assert result.success and result.relative_error < 1e-4
    assert result.parameters["alpha"] == pytest.approx(spec["alpha"], rel=EXACT_TOLERANCE)
    np.testing.assert_allclose(result.f0, f0, rtol=EXACT_TOLERANCE)
    np.testing.assert_allclose(result.parameters["eta"], eta, rtol=IOR_TOLERANCE)
    np.testing.assert_allclose(result.parameters["k"], k, rtol=IOR_TOLERANCE)
    assert result.initial["alpha"] == 0.6 and result.iterations <= fit.DEFAULT_ITERATIONS


def test_fixed_wrong_roughness_cannot_succeed():
    """Negative control of the recovery test: with alpha held at the distant start the same target
    is not matched, and alpha stays exactly where --fix put it.

    Catches a metric that cannot tell lobes apart (every fit would 'succeed') and a --fix that is ignored.
    """
    result = fit.fit("roughconductor:alpha=0.15,material=Cu", "cooktorrance", init=DISTANT_START, fix="alpha",
                     iterations=30)
    assert result.parameters["alpha"] == pytest.approx(0.6, rel=1e-6)
    assert not result.success and result.relative_error > 0.3
    assert result.fixed == ["alpha"]


#: n ~ 2/alpha^2 - 2 matches the peaks of a Blinn lobe cos^n(theta_h) and a Beckmann D
#: (exp(-n theta^2/2) against exp(-tan^2 theta / alpha^2)) for small angles; phong lacks the
#: Fresnel term, the shadowing and the 1/(4 cos_i cos_o) of roughplastic's lobe, which pull the
#: fit away from the peak. Measured: alpha 0.1 -> 199.7 (relation 198), 0.2 -> 44.9 (48);
#: 0.3 -> 17.3 (20.2) and 0.5 -> 4.3 (6) show the relation is a small-alpha one, hence alpha <= 0.2 here.
PHONG_EXPONENT_TOLERANCE = 0.10


@pytest.mark.parametrize("alpha", [0.1, 0.2])
def test_phong_fits_roughplastic_near_the_beckmann_exponent(alpha):
    """phong fitted to roughplastic lands within 10% of n = 2/alpha^2 - 2, with diffuse + specular <= 1.

    Catches an exponent transform off by a factor (log base, bounds), a lobe fitted to the wrong
    feature (the diffuse part), and a reparameterisation that lets the energy check fail mid-fit.
    """
    result = fit.fit(f"roughplastic:alpha={alpha}", "phong")
    expected = 2 / alpha ** 2 - 2
    print(result.summary(), f"(2/alpha^2 - 2 = {expected:.4g})")
    assert result.parameters["exponent"] == pytest.approx(expected, rel=PHONG_EXPONENT_TOLERANCE)
    total = np.add(result.parameters["diffuse_reflectance"], result.parameters["specular_reflectance"])
    assert np.all(total <= 1 + 1e-6)


def test_toon_reports_its_residual_and_no_success(capsys):
    """No phong matches toon's bands: the fit ends above the threshold and says so, with the residual.

    The control, a diffuse target that phong represents exactly, succeeds with the same options:
    catches a verdict that never succeeds as much as one that always does.
    """
    toon = fit.fit("toon:reflectance=0.8", "phong")
    print(toon.summary())
    assert not toon.success and toon.relative_error > 2 * fit.SUCCESS_THRESHOLD
    assert "NO FIT" in toon.summary() and f"{toon.relative_error:.3g}" in toon.summary()
    control = fit.fit("diffuse:reflectance=0.8", "phong")
    assert control.success and control.relative_error < 1e-3
    np.testing.assert_allclose(control.parameters["diffuse_reflectance"], 0.8, rtol=1e-3)


@pytest.mark.parametrize("material", ["Cu", "Au", "Ag", "Al"])
def test_conductor_reparameterisation_round_trips(material):
    """eta, k -> (F0, edge tint) -> eta, k gives the preset back, and F0 is the conductor's F(0).

    Catches a wrong inverse (the fit would start elsewhere than --init says) and a forward map
    whose F(0) is not its F0 latent.
    """
    eta, k, f0 = _truth({"type": "roughconductor", "material": material})
    r, g = fit.reflectivity_from_conductor(eta, k)
    np.testing.assert_allclose(r, f0, rtol=1e-5)
    back = fit.conductor_from_reflectivity(r, g)
    np.testing.assert_allclose(back[0], eta, rtol=1e-6)
    np.testing.assert_allclose(back[1], k, rtol=1e-6)


def test_direction_weights_integrate_the_domain():
    """The grid's weights are the measure dwi dwo of the pairs below 80 degrees.

    Sum of w = (2 pi (1 - cos 80))^2, and sum of w * (f cos) for f = 1/pi is
    2 pi (1 - cos 80) * sin^2 80. Catches a wrong Jacobian of the half/difference
    parameterisation (a missing cos(theta_d), MERL's squared theta_h mapping without its
    derivative), which would weight the specular peak wrongly in every metric.
    """
    pairs = fit.directions()
    cap = 2 * math.pi * (1 - math.cos(math.radians(80)))
    assert np.sum(pairs.weight) == pytest.approx(cap ** 2, rel=0.02)
    assert np.sum(pairs.weight * pairs.wo[:, 2] / math.pi) == pytest.approx(cap * math.sin(math.radians(80)) ** 2,
                                                                             rel=0.02)
    assert np.all(pairs.wi[:, 2] >= math.cos(math.radians(80))) and np.all(pairs.wo[:, 2] >= math.cos(math.radians(80)))


@pytest.mark.parametrize("metric", fit.METRICS)
def test_reported_error_is_the_documented_metric(metric):
    """With 0 iterations the reported error is the metric at the start, recomputed here in NumPy
    from the documented formulas.

    Catches a metric that drops the cosine (ngan), keeps it (l2), or the log; a missing weight.
    """
    start = {"exponent": 20.0, "diffuse_reflectance": 0.3, "specular_reflectance": 0.2}
    result = fit.fit("roughplastic:alpha=0.3", "phong", init=start, iterations=0, metric=metric)
    pairs = fit.directions()
    target = bc.evaluate(mi.load_dict({"type": "roughplastic", "alpha": 0.3}), pairs.wi, pairs.wo)["eval"]
    model = bc.evaluate(mi.load_dict({"type": "phong", **start}), pairs.wi, pairs.wo)["eval"]
    cos_o = pairs.wo[:, 2:3]
    transform = {"ngan": lambda v: v, "l2": lambda v: v / cos_o, "log": lambda v: np.log1p(v)}[metric]
    w = pairs.weight[:, None]
    expected = math.sqrt(np.sum(w * (transform(model) - transform(target)) ** 2) / (3 * np.sum(pairs.weight)))
    norm = math.sqrt(np.sum(w * transform(target) ** 2) / (3 * np.sum(pairs.weight)))
    assert result.error == pytest.approx(expected, rel=1e-4)
    assert result.relative_error == pytest.approx(expected / norm, rel=1e-4)
    assert result.iterations == 0


@pytest.mark.parametrize("metric", ["l2", "log"])
def test_other_metrics_recover_an_exact_target(metric):
    """The alternative metrics reach the same exact answer (their residuals are zero there too).

    Catches a metric whose gradient is wrong (the l2 cosine division, the log's chain rule).
    """
    result = fit.fit("roughconductor:alpha=0.2,material=Al", "cooktorrance", metric=metric)
    assert result.parameters["alpha"] == pytest.approx(0.2, rel=EXACT_TOLERANCE)
    np.testing.assert_allclose(result.f0, _truth({"type": "roughconductor", "material": "Al"})[2],
                               rtol=EXACT_TOLERANCE)


def test_schlick_model_with_diffuse_base():
    """cooktorrance with fresnel=schlick and a diffuse base fits itself back from the defaults.

    Catches the sigmoid reflectances (f0, diffuse) and the diffuse base's gradient.
    """
    target = {"type": "cooktorrance", "fresnel": "schlick", "alpha": 0.25,
              "f0": {"type": "rgb", "value": [0.04, 0.05, 0.06]},
              "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.3, 0.1]}}
    result = fit.fit(target, "cooktorrance:fresnel=schlick")
    assert result.success and result.relative_error < 1e-4
    assert result.parameters["alpha"] == pytest.approx(0.25, rel=EXACT_TOLERANCE)
    np.testing.assert_allclose(result.parameters["diffuse_reflectance"], [0.6, 0.3, 0.1], rtol=1e-2)
    np.testing.assert_allclose(result.parameters["f0"], [0.04, 0.05, 0.06], rtol=2e-2)


def test_fixed_specular_keeps_phong_energy_check():
    """--fix specular_reflectance with the diffuse free: the diffuse lives within 1 - specular.

    A diffuse target of albedo 0.9 pulls the diffuse towards 0.9, above 1 - 0.3; without the swapped
    budget the plugin's energy check would raise mid-fit (a ParameterError).
    """
    result = fit.fit("diffuse:reflectance=0.9", "phong", init="specular_reflectance=0.3", fix="specular_reflectance")
    np.testing.assert_allclose(result.parameters["specular_reflectance"], 0.3, rtol=1e-6)
    assert np.all(np.add(result.parameters["diffuse_reflectance"], 0.3) <= 1 + 1e-6)
    np.testing.assert_allclose(result.parameters["diffuse_reflectance"], 0.7, atol=0.15)  # pulled to its bound


def test_xml_snippet_loads_as_the_fitted_model():
    """The printed <bsdf> snippet is the fitted model: loaded by Mitsuba, it evaluates as the result's spec.

    Catches a snippet with a wrong tag (float for a colour), a lost setting (distribution) or rounding.
    """
    result = fit.fit("roughconductor:alpha=0.3,material=Cu,distribution=ggx", "cooktorrance:distribution=ggx",
                     iterations=5)
    assert '<string name="distribution" value="ggx"/>' in result.xml and '<rgb name="eta"' in result.xml
    snippet = mi.load_string(result.xml.replace("<bsdf ", '<bsdf version="3.0.0" ', 1))
    wi, wo = bc.upper_hemisphere_pairs(500, seed=3)
    a = bc.evaluate(snippet, wi, wo)["eval"]
    b = bc.evaluate(fit.fitted_bsdf(result), wi, wo)["eval"]
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("kwargs,message", [
    ({"init": "roughness=0.2"}, "unknown parameter 'roughness'; this model fits: alpha, eta, k"),
    ({"fix": "alpha,beta"}, "fix: unknown parameter 'beta'; this model fits: alpha, eta, k"),
    ({"fix": "alpha,eta,k"}, "every parameter (alpha, eta, k) is fixed"),
    ({"fix": "eta"}, "eta and k are fitted as one pair (F0 and edge tint); fix both or neither"),
    ({"init": "alpha=0"}, "init: alpha: [0.0]; allowed: values in (0.001, 10)"),
    ({"init": "alpha=1:2:3"}, "init: alpha: one number, not 3"),
    ({"init": "alpha"}, "'alpha' is not name=value"),
    ({"init": "eta=1:x:2"}, "must be a number or R:G:B"),
    ({"init": "alpha=nan"}, "give one finite number or three"),
    ({"metric": "l1"}, "metric: 'l1'; choose one of: ngan, l2, log"),
    ({"iterations": -1}, "iterations: -1"),
    # A built-in declares no Fit mapping: it is no model (the models are the declarations that have one).
    ({"model": "roughconductor"}, "model: 'roughconductor' cannot be fitted; choose one of: cooktorrance, phong"),
    ({"model": "cooktorrance:alpha=0.2"}, "'alpha' is not a setting of the fit; allowed settings: distribution"),
    ({"model": "cooktorrance:fresnel=glass"}, "fresnel 'glass'; allowed: conductor, dielectric, schlick"),
    ({"model": "cooktorrance:int_ior=1.5"}, "int_ior only applies with fresnel=dielectric"),
    ({"model": "ward:alpha_u=0.1"}, "ward: 'alpha_u' is not a setting of the fit; allowed settings: "),
    ({"model": "phong", "init": "diffuse_reflectance=0.8,specular_reflectance=0.5"},
     "specular_reflectance + diffuse_reflectance <= 1"),
])
def test_bad_options_name_what_is_allowed(kwargs, message):
    """Each bad option is refused before the target is evaluated, naming what is allowed, and the
    option by its keyword argument (a command maps it to its flag), never by a flag.

    The target is a file that does not exist: an option check that ran after loading it would
    report the file instead.
    """
    kwargs = {"model": "cooktorrance", **kwargs}
    with pytest.raises(InputError) as info:
        fit.fit("/nonexistent/target.binary", **kwargs)
    assert message in str(info.value)
    assert "--" not in str(info.value)


@pytest.mark.variant("scalar_rgb")
def test_scalar_variant_is_refused():
    """Fitting differentiates through Dr.Jit: a non-AD variant is refused with the fix, not a traceback."""
    with pytest.raises(InputError, match="needs an RGB autodiff variant"):
        fit.fit("diffuse", "phong")


def _compiled_kernels(run) -> int:
    """Number of JIT kernels ``run()`` compiles (not found in Dr.Jit's kernel cache)."""
    import drjit as dr

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()  # clears the history
        run()
        return sum(1 for k in dr.kernel_history([dr.KernelType.JIT]) if not k["cache_hit"])
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)


def test_iterations_reuse_the_compiled_kernels():
    """After the first evaluation, new parameter values compile no new kernel (opaque values, not literals).

    The control shows the check can fail: a value that enters the evaluated expression as a
    Python literal (here a scale factor of the plugin's eval) is baked into the kernel's code, so
    each new value compiles a new kernel; a fit whose values reached its kernel that way would
    compile at every iteration.
    """
    import drjit as dr

    problem = fit.prepare("roughconductor:alpha=0.15,material=Cu", "cooktorrance")
    problem.squared(problem.start)
    problem.jacobian(problem.start)  # warm-up: compiles once
    for step in (0.1, 0.2, 0.3):  # plus a fraction never used before: a disk-cached kernel cannot hide a literal
        z = problem.start + step + secrets.randbelow(10 ** 6) * 1e-9
        assert _compiled_kernels(lambda: (problem.squared(z), problem.jacobian(z))) == 0

    bsdf = mi.load_dict({"type": "cooktorrance", "alpha": 0.3})
    wi, wo = bc.upper_hemisphere_pairs(256, seed=1)

    def literal(scale):
        dr.eval(bsdf.eval(mi.BSDFContext(), bc.local_interaction(wi), bc.to_vector3f(wo)) * mi.Float(scale))

    literal(1.5)
    # A value never used before (Dr.Jit also keeps compiled kernels on disk across runs); it only
    # scales an output that is thrown away, so the test stays deterministic in what it checks.
    fresh = 2.0 + secrets.randbelow(10 ** 9) * 1e-9
    assert _compiled_kernels(lambda: literal(fresh)) > 0


# --------------------------------------------------------------------------- models come from the declarations

def test_models_and_parameters_are_the_declarations():
    """The fit's models, parameters, bounds and starts are read from the plugins' declarations.

    Catches a second table of models or ranges in fit drifting from the declaration (ward's alpha
    is fitted in its own (1e-3, 1], not the microfacet (1e-3, 10)), and a changed parameter order
    (the single-channel shape parameter first, so phong's results and messages keep their order).
    """
    from mitsuba_shade import _registry

    assert {"phong", "cooktorrance", "ward"} <= set(fit.MODELS)
    assert "roughconductor" not in fit.MODELS  # a built-in without Fit mappings is no model
    for name in fit.MODELS:
        declared = {p.name: p.fit for p in _registry.declaration(name).fittable()}
        for p in fit.model_parameters({"type": name}):
            assert (p.transform, p.low, p.high, p.default) == (declared[p.name].transform, declared[p.name].low,
                                                              declared[p.name].high, declared[p.name].start)
    assert [p.name for p in fit.model_parameters({"type": "phong"})] == [
        "exponent", "diffuse_reflectance", "specular_reflectance"]
    assert [p.name for p in fit.model_parameters({"type": "ward"})] == [
        "alpha", "diffuse_reflectance", "specular_reflectance"]
    assert fit.model_parameters({"type": "ward"})[0].high == 1.0


#: Ward's slope distribution exp(-tan^2 theta_h / alpha^2) is Beckmann's, so on a roughconductor (F = 1,
#: "none") ward's alpha lands on the target's; its normalisation and missing shadowing leave a residual of
#: 2.8% (measured: alpha 0.1 -> 0.09986). 2% on alpha leaves room for another CPU's rounding.
WARD_ALPHA_TOLERANCE = 0.02


def test_ward_is_fitted_by_its_declaration_alone():
    """``--model ward`` fits (no fit code names ward): ward's own parameters are recovered exactly,
    and a roughconductor's roughness is found within 2%.

    Catches a model list or parameter table that misses a new plugin, a budget mapping (specular
    within 1 - diffuse) applied to the wrong partner, and ward's alpha range. The negative control,
    alpha held far from the truth, must fail on the same target.
    """
    target = {"type": "ward", "alpha": 0.15, "diffuse_reflectance": {"type": "rgb", "value": [0.5, 0.3, 0.1]},
              "specular_reflectance": {"type": "rgb", "value": [0.3, 0.3, 0.3]}}
    exact = fit.fit(target, "ward")
    assert exact.success and exact.relative_error < 1e-4
    assert exact.parameters["alpha"] == pytest.approx(0.15, rel=EXACT_TOLERANCE)
    np.testing.assert_allclose(exact.parameters["diffuse_reflectance"], [0.5, 0.3, 0.1], rtol=1e-2)
    np.testing.assert_allclose(exact.parameters["specular_reflectance"], [0.3, 0.3, 0.3], rtol=1e-2)
    metal = fit.fit("roughconductor:alpha=0.1", "ward", iterations=40)
    print(metal.summary())
    assert metal.success
    assert metal.parameters["alpha"] == pytest.approx(0.1, rel=WARD_ALPHA_TOLERANCE)
    control = fit.fit("roughconductor:alpha=0.1", "ward", init="alpha=0.5", fix="alpha", iterations=10)
    assert not control.success and control.relative_error > 0.5
