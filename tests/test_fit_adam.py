"""``fit --optimizer adam``: reverse-mode gradient descent (``dr.backward``, ``mi.ad.Adam``) on the fit's latents.

Levenberg-Marquardt (the default) is tested in test_fit.py; here the second optimiser
recovers the same target, its loss is the same metric, its reverse-mode gradient
agrees with the forward-mode Jacobian, and bad options are refused.
"""

import numpy as np
import pytest

from mitsuba_shade import cli, fit
from mitsuba_shade.io import InputError

CU = "roughconductor:alpha=0.15,material=Cu"
#: A distant start: alpha 4x the truth, F0 0.2 against Cu's 0.5-0.95 (as in test_fit.py).
DISTANT_START = "alpha=0.6,eta=1,k=1"
#: Adam oscillates around the minimum instead of landing on it: after 300 steps at the default
#: learning rate alpha is within 0.2% and F0 within 0.5% (measured), so 1% and 2% here, against
#: LM's 1e-3 of float32 noise.
ADAM_ALPHA_TOLERANCE = 0.01
ADAM_F0_TOLERANCE = 0.02


def _cu_f0():
    import mitsuba as mi

    params = mi.traverse(mi.load_dict({"type": "roughconductor", "material": "Cu"}))
    return np.array(fit.conductor_f0(*(np.asarray(params[f"{n}.value"]).ravel() for n in ("eta", "k"))))


def test_adam_recovers_roughconductor_alpha():
    """Adam from the distant start recovers alpha and F0 of roughconductor(Cu).

    Catches a reverse-mode gradient that does not reach the latents (dr.backward through
    params.update lost: Adam would not move, alpha stays 0.6), a sign error (it would climb
    away), latents not clipped (a sigmoid saturates and the gradient vanishes), and a
    result that is the last oscillating iterate rather than the best one.
    """
    result = fit.fit(CU, "cooktorrance", init=DISTANT_START, optimizer="adam", iterations=300)
    print(result.summary())
    assert result.optimizer == "adam" and result.iterations == 300
    assert result.parameters["alpha"] == pytest.approx(0.15, rel=ADAM_ALPHA_TOLERANCE)
    np.testing.assert_allclose(result.f0, _cu_f0(), rtol=ADAM_F0_TOLERANCE)
    assert result.success and result.relative_error < 0.02
    # Its reported error is the lowest it saw: never above the start, and history shows the descent.
    assert result.error <= min(result.history) + 1e-12 and result.history[-1] < 0.05 * result.history[0]


def test_adam_without_iterations_stays_at_the_start():
    """Negative control: 0 Adam iterations report the start's parameters and a failed fit,
    so the recovery above is Adam's doing, not the start's."""
    result = fit.fit(CU, "cooktorrance", init=DISTANT_START, optimizer="adam", iterations=0)
    assert result.parameters["alpha"] == pytest.approx(0.6, rel=1e-5)
    assert not result.success and result.relative_error > 0.3


def test_both_optimisers_report_the_same_metric_for_the_same_parameters():
    """At the same latents, Adam's differentiable loss equals LM's squared error, and the two
    fits report the same error for the same parameters.

    Catches a loss for Adam that is another metric than the one reported (a missing weight,
    the channels summed instead of averaged, a cosine dropped), which would make the two
    optimisers' errors incomparable.
    """
    import mitsuba as mi

    problem = fit.prepare(CU, "cooktorrance", init=DISTANT_START)
    for z in (problem.start, problem.start + 0.3):
        loss = float(problem.loss([mi.Float(float(x)) for x in z])[0])
        assert loss == pytest.approx(problem.squared(z), rel=1e-5)

    lm = fit.fit(CU, "cooktorrance", init=DISTANT_START, iterations=3)
    adam = fit.fit(CU, "cooktorrance", init=DISTANT_START, optimizer="adam", iterations=40)
    for result in (lm, adam):
        init = {k: v for k, v in result.parameters.items()}
        for optimizer in fit.OPTIMIZERS:
            again = fit.fit(CU, "cooktorrance", init=init, optimizer=optimizer, iterations=0)
            assert again.error == pytest.approx(result.error, rel=1e-3), (result.optimizer, optimizer)
    assert lm.error != pytest.approx(adam.error, rel=1e-2)  # two different points: the check is not vacuous


def test_reverse_mode_gradient_matches_the_forward_jacobian():
    """d(E^2)/dz by dr.backward equals 2 J^T r from the forward-mode Jacobian LM uses.

    Catches a reverse pass that misses a latent (the conductor pair shares one transform:
    a gradient reaching only eta's latent), or accumulates the gradient across iterations.
    """
    import drjit as dr
    import mitsuba as mi

    problem = fit.prepare(CU, "cooktorrance", init=DISTANT_START)
    z = problem.start + 0.1
    r, jac = problem.jacobian(z)
    expected = 2 * jac.T @ r
    for _ in range(2):  # twice: a gradient left over from the first pass would double the second
        leaves = [mi.Float(float(x)) for x in z]
        for leaf in leaves:
            dr.enable_grad(leaf)
        dr.backward(problem.loss(leaves))
        got = np.array([float(dr.grad(leaf)[0]) for leaf in leaves])
        np.testing.assert_allclose(got, expected, rtol=2e-3, atol=1e-6 * np.abs(expected).max())


@pytest.mark.parametrize("kwargs,message", [
    ({"optimizer": "sgd"}, "choose one of: lm, adam"),
    ({"optimizer": "adam", "learning_rate": float("nan")}, "learning_rate: nan"),  # the option, not a flag
    ({"optimizer": "adam", "learning_rate": -0.1}, "(0, 10]"),
])
def test_bad_optimizer_options_are_refused(kwargs, message):
    """An unknown optimiser or a bad learning rate is refused, naming what is allowed, before any work."""
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace("]", r"\]")):
        fit.fit(CU, "cooktorrance", **kwargs)


def test_cli_optimizer_adam(capsys):
    """The CLI passes --optimizer and --learning-rate through, and refuses a bad one in one line (exit 2)."""
    code = cli.main(["fit", CU, "--model", "cooktorrance", "--init", DISTANT_START, "--optimizer", "adam",
                     "--iterations", "200", "--learning-rate", "0.1"])
    out = capsys.readouterr().out
    print(out)
    assert code == 0 and "(adam)" in out and "200 iterations" in out
    code = cli.main(["fit", CU, "--optimizer", "adam", "--learning-rate", "0"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("mitsuba-shade: error: ") and "--learning-rate" in err
    assert len(err.strip().splitlines()) == 1
