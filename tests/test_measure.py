"""mitsuba_shade.measure and the formulas written once: the albedo API's three methods, Rusinkiewicz twins, sRGB.

Each test names the bug it catches; the albedo methods are checked against
analytic values and against each other (independent routes to one integral).
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import measure
from mitsuba_shade.brdf import colour, rusinkiewicz
from mitsuba_shade.cli import main
from mitsuba_shade.compare import lobes

#: Incident angles (radians) of the albedo checks: normal, oblique, near grazing.
THETAS = (0.0, 0.6, 1.3)
#: Monte Carlo samples: the standard error is then ~1e-3 for the lobes below.
MC_SAMPLES = 200_000


def test_albedo_of_diffuse_is_rho_by_every_method():
    """Lambertian albedo is rho at every incident angle. Catches a missing cos (quadrature gives 2 rho),
    a missing 2 pi weight, a per-channel mix-up (channels are 0.6, 0.4, 0.2), and a qmc row order bug."""
    rho = np.array([0.6, 0.4, 0.2])
    bsdf = mi.load_dict({"type": "diffuse", "reflectance": {"type": "rgb", "value": rho.tolist()}})
    quad = measure.albedo(bsdf, THETAS, "quadrature")
    assert quad.error is None and quad.value.shape == (3, 3)
    assert np.allclose(quad.value, rho, rtol=1e-6)
    assert np.allclose(measure.albedo(bsdf, THETAS, "qmc").value, rho, rtol=1e-4)
    mc = measure.albedo(bsdf, THETAS, "mc", samples=20_000, strategy="uniform", seed=3)
    assert np.all(np.abs(mc.value - rho) < 5 * mc.error + 1e-9)  # uniform sampling: a real variance
    one = measure.albedo(bsdf, 0.6)  # a scalar angle gives one row
    assert one.value.shape == (3,)


def test_albedo_of_a_white_smooth_conductor_is_close_to_one():
    """roughconductor, F = 1, alpha = 0.1: energy is lost only to masking (single scattering), under 2% at these angles.
    The three methods agree within the quadrature's stated 1e-3 and the MC error. Catches a sampler
    whose weight drops a term (qmc/mc move, quadrature does not) and a quadrature weight bug."""
    bsdf = mi.load_dict({"type": "roughconductor", "alpha": 0.1, "distribution": "ggx"})
    quad = measure.albedo(bsdf, THETAS[:2], "quadrature").value[:, 0]
    qmc = measure.albedo(bsdf, THETAS[:2], "qmc").value[:, 0]
    mc, error = measure.albedo(bsdf, THETAS[:2], "mc", samples=MC_SAMPLES, seed=1)
    assert np.all((quad > 0.98) & (quad <= 1.0 + 1e-6))
    assert np.allclose(quad, qmc, rtol=2e-3)
    assert np.all(np.abs(mc[:, 0] - quad) < 5 * error[:, 0] + 1e-3)


@pytest.mark.parametrize("spec", [{"type": "phong", "exponent": 30.0},
                                  {"type": "roughplastic", "alpha": 0.25, "diffuse_reflectance": 0.3}])
def test_albedo_methods_agree_on_glossy_lobes(spec):
    """Quadrature, QMC and both MC strategies estimate one integral for a plugin and a built-in with two
    lobes. Catches a lobe-choice sample taken from the wrong Halton base (qmc off) or a strategy switch."""
    bsdf = mi.load_dict(spec)
    quad = measure.albedo(bsdf, THETAS, "quadrature").value.mean(axis=1)
    qmc = measure.albedo(bsdf, THETAS, "qmc").value.mean(axis=1)
    sampled, error = measure.albedo(bsdf, THETAS, "mc", samples=MC_SAMPLES, seed=2)
    assert np.allclose(quad, qmc, rtol=5e-3)
    assert np.all(np.abs(sampled.mean(axis=1) - quad) < 5 * error.mean(axis=1) + 1e-3)


def test_albedo_negative_control_a_halved_reflectance_is_detected():
    """The agreement above is not vacuous: a BSDF with half the reflectance is far outside the tolerance."""
    full = measure.albedo(mi.load_dict({"type": "diffuse", "reflectance": 0.8}), 0.5, "qmc").value
    half = measure.albedo(mi.load_dict({"type": "diffuse", "reflectance": 0.4}), 0.5, "quadrature").value
    assert not np.allclose(full, half, rtol=5e-3)


def test_albedo_quadrature_of_a_plain_function():
    """A function f cos = cos(theta_o) / pi (Lambertian, rho = 1) integrates to 1; qmc refuses a function
    (it needs a sampler) and an unknown method is refused. Catches merl info's table path breaking."""
    value = measure.albedo(lambda wi, wo: wo[:, 2:3] / np.pi, [0.0, 1.0]).value
    assert np.allclose(value, 1.0, rtol=1e-9)
    with pytest.raises(ValueError, match="samples the BSDF"):
        measure.albedo(lambda wi, wo: wo[:, 2:3], 0.0, "qmc")
    with pytest.raises(ValueError, match="method"):
        measure.albedo(mi.load_dict({"type": "diffuse"}), 0.0, "simpson")
    with pytest.raises(ValueError, match="theta_i"):
        measure.albedo(mi.load_dict({"type": "diffuse"}), math.pi / 2, "quadrature")


def test_albedo_device_is_differentiable():
    """The rasterizer's ambient table follows a fitted parameter: d albedo / d rho = 1 for diffuse.
    Catches an estimate detached from the BSDF's parameters (gradient 0)."""
    bsdf = mi.load_dict({"type": "diffuse", "reflectance": 0.5})
    params = mi.traverse(bsdf)
    key = "reflectance.value"
    dr.enable_grad(params[key])
    params.update()
    columns = measure.albedo_device(bsdf, mi.Float([0.2, 0.9]), samples=256)
    total = dr.sum(columns[0])
    dr.backward(total)
    assert np.allclose(np.asarray(dr.grad(params[key])), 2.0, atol=1e-4)  # two rows, each d/d rho = 1


# --- Rusinkiewicz ----------------------------------------------------------------

def test_rusinkiewicz_twins_agree_and_invert():
    """The Dr.Jit and NumPy conversions give the same directions and angles, and angles -> directions ->
    angles is the identity. Catches a sign or rotation order that differs between the twins (before, two
    separate copies lived in brdf/merl and compare/lobes) and a dropped phi_h."""
    rng = np.random.default_rng(4)
    th, td = rng.uniform(0.01, 1.5, 200), rng.uniform(0.01, 1.5, 200)
    pd, ph = rng.uniform(0.01, np.pi - 0.01, 200), rng.uniform(-3, 3, 200)
    wi_np, wo_np = rusinkiewicz.directions_numpy(th, td, pd, ph)
    wi_dr, wo_dr = rusinkiewicz.directions(*(mi.Float(a.astype(np.float32)) for a in (th, td, pd, ph)))
    assert np.allclose(np.array(wi_dr).T, wi_np, atol=1e-5) and np.allclose(np.array(wo_dr).T, wo_np, atol=1e-5)
    back_np = rusinkiewicz.half_diff_angles_numpy(wi_np, wo_np)
    back_dr = rusinkiewicz.half_diff_angles(mi.Vector3f(wi_np.T.astype(np.float32)),
                                            mi.Vector3f(wo_np.T.astype(np.float32)))
    for got_np, got_dr, want in zip(back_np, back_dr, (th, td, pd)):
        assert np.allclose(got_np, want, atol=1e-9)
        assert np.allclose(np.asarray(got_dr), want, atol=2e-3)
    # negative control: another phi_h moves the directions
    other, _ = rusinkiewicz.directions_numpy(th, td, pd, ph + 0.5)
    assert np.abs(other - wi_np).max() > 0.1
    assert lobes.rusinkiewicz_directions is rusinkiewicz.directions_numpy  # the old name is the one function


# --- sRGB ------------------------------------------------------------------------

def test_srgb_round_trip_and_known_values():
    """encode(0.5) = 0.7354, encode(0.0031308) = 0.04045 (the knee), decode inverts encode, NaN reads 0.
    Catches a plain gamma 2.2 (0.7297) or a knee in the wrong domain."""
    assert float(colour.encode(0.5)) == pytest.approx(0.735357, abs=1e-6)
    assert float(colour.encode(colour.LINEAR_KNEE)) == pytest.approx(colour.ENCODED_KNEE, abs=1e-5)
    x = np.linspace(0, 1, 101)
    assert np.allclose(colour.decode(colour.encode(x)), x, atol=1e-12)
    assert float(colour.encode(np.nan)) == 0.0 and float(colour.encode(2.0)) == pytest.approx(1.0, abs=1e-12)
    from mitsuba_shade.compare import plotting
    from mitsuba_shade.view import params
    assert np.array_equal(plotting.srgb(x), colour.encode(x))
    assert params.linear_to_srgb_hex(0.5) == "#bcbcbc" and params.srgb_to_linear(0.735357) == pytest.approx(0.5)


# --- lobes reads the declarations ---------------------------------------------------

def test_lobes_refuses_a_builtin_value_mitsuba_accepts(tmp_path, capsys):
    """``roughplastic:alpha=-1`` loads in Mitsuba (NaN lobes); lobes refuses it as our plugins' values are:
    exit 2, one line naming plugin and parameter, nothing written. Control: alpha=0.3 is accepted."""
    out = tmp_path / "l.png"
    assert main(["lobes", "roughplastic:alpha=-1", "--view", "albedo", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "roughplastic: parameter 'alpha' is -1" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert main(["lobes", "roughplastic:alpha=0.3", "--view", "albedo", "-o", str(out)]) == 0


def test_ward_appears_in_lobes_with_no_edit_naming_it(tmp_path, capsys):
    """ward (declared only in plugins/ward.py) is drawn by lobes, and its declared ranges apply there."""
    out = tmp_path / "w.png"
    assert main(["lobes", "ward:alpha_u=0.2,alpha_v=0.4", "roughconductor:alpha=0.3", "--view", "polar,albedo",
                 "--theta", "30", "-o", str(out)]) == 0
    assert out.stat().st_size > 0
    assert main(["lobes", "ward:alpha_u=-0.2", "--view", "albedo", "-o", str(tmp_path / "bad.png")]) == 2
    assert "ward: parameter 'alpha_u'" in capsys.readouterr().err
