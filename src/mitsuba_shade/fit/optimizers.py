r"""The optimisers of a fit: Levenberg-Marquardt (the default) and Adam.

Both minimise the squared error ``E^2`` of a prepared problem
(:class:`mitsuba_shade.fit.problem.FitProblem`) over its latents
(:mod:`mitsuba_shade.fit.latents`).

``lm``: Levenberg-Marquardt on the residual vector ``r = sqrt(w) (m - m')``:
each iteration takes the Jacobian ``dr/dz`` by Dr.Jit's forward-mode AD
through the plugin (one directional derivative per latent), solves the
damped normal equations ``(J^T J + lambda diag(J^T J)) dz = -J^T r`` and
accepts the step if it lowers the error (then ``lambda`` shrinks) or retries
with a larger ``lambda`` (the step turns into a short gradient-descent step).
For a target the model can represent exactly this converges to float32
precision in a few dozen iterations, where a fixed-step gradient descent
would still oscillate: an exact target is matched in about 20 iterations.

``adam``: plain gradient descent through Dr.Jit's reverse-mode autodiff:
each iteration evaluates ``E^2`` (the same residual, the same latents),
``dr.backward`` takes its gradient through the plugin to the latents in one
pass, and ``mi.ad.Adam`` (Kingma and Ba 2015) steps them with learning rate
``learning_rate`` (:data:`DEFAULT_LEARNING_RATE` in latent units). Its cost
per iteration does not grow with the number of parameters
(Levenberg-Marquardt's Jacobian takes one forward pass per latent), but it
needs hundreds of iterations where Levenberg-Marquardt needs tens, and its
momentum oscillates around the minimum instead of landing on it; the result
is the iterate with the lowest error seen. Use it to check a gradient, or
for a model with many parameters.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.fit.latents import LATENT_BOUND
from mitsuba_shade.errors import OptionError

#: The optimisers, the default first.
OPTIMIZERS = ("lm", "adam")
DEFAULT_OPTIMIZER = "lm"
#: Default number of Levenberg-Marquardt iterations, and the most any optimiser may be given.
DEFAULT_ITERATIONS = 100
MAX_ITERATIONS = 100_000
#: Iterations when none are given: Levenberg-Marquardt converges in tens, Adam needs hundreds.
DEFAULT_ITERATIONS_BY_OPTIMIZER = {"lm": DEFAULT_ITERATIONS, "adam": 500}
#: Adam's step size in latent units (a latent step of 0.1 changes alpha by ~5% in its log range).
DEFAULT_LEARNING_RATE = 0.1
#: The optimisation stops when an accepted step lowers the squared error by less than this fraction.
RELATIVE_TOLERANCE = 1e-10
#: Damping of the first Levenberg-Marquardt step, and its bounds.
LAMBDA_START, LAMBDA_MIN, LAMBDA_MAX = 1e-3, 1e-12, 1e12


def check_optimizer(optimizer, learning_rate=DEFAULT_LEARNING_RATE) -> None:
    """Refuse an unknown optimiser or a learning rate that is not a positive finite number (:class:`OptionError`)."""
    if optimizer not in OPTIMIZERS:
        raise OptionError("optimizer", f"'{optimizer}'; choose one of: {', '.join(OPTIMIZERS)}")
    if (isinstance(learning_rate, bool) or not isinstance(learning_rate, (int, float))
            or not math.isfinite(learning_rate) or not 0 < learning_rate <= 10):
        raise OptionError("learning_rate", f"{learning_rate!r}: a number in (0, 10] (latent units)")


def check_iterations(iterations, optimizer: str = DEFAULT_OPTIMIZER) -> int:
    """The iterations to run: the optimiser's default for ``None``, else an integer in [0, MAX_ITERATIONS]."""
    if iterations is None:
        return DEFAULT_ITERATIONS_BY_OPTIMIZER[optimizer]
    if isinstance(iterations, bool) or not isinstance(iterations, int) or not 0 <= iterations <= MAX_ITERATIONS:
        raise OptionError("iterations", f"{iterations!r}: an integer from 0 to {MAX_ITERATIONS}")
    return iterations


def adam(problem, iterations: int, learning_rate: float = DEFAULT_LEARNING_RATE):
    """Minimise ``problem.loss`` by ``mi.ad.Adam`` on reverse-mode gradients; returns as
    :func:`levenberg_marquardt` ``(latents, E^2, history of E, iterations)``.

    Each iteration evaluates ``E^2`` at the optimiser's latents, ``dr.backward``
    propagates it to them, ``opt.step()`` moves them, and they are clipped to
    the latent range. Adam is not monotone: the latents returned are those of
    the lowest ``E^2`` evaluated (the final ones included); ``history`` holds
    ``E`` at each iteration's latents.
    """
    latent = np.asarray(problem.start, np.float64)
    best_latent, best = latent, problem.squared(latent)
    history = []
    if not latent.size or iterations == 0:
        return best_latent, best, history, 0
    opt = mi.ad.Adam(lr=float(learning_rate))
    keys = [f"z{i}" for i in range(latent.size)]
    for key, x in zip(keys, latent):
        opt[key] = mi.Float(float(x))
    done = 0
    for done in range(1, iterations + 1):
        leaves = [opt[key] for key in keys]
        loss = problem.loss(leaves)
        value = float(loss[0])
        if math.isfinite(value) and value < best:
            best, best_latent = value, np.array([float(leaf[0]) for leaf in leaves])
        history.append(math.sqrt(value) if math.isfinite(value) else math.inf)
        dr.backward(loss)
        opt.step()
        for key in keys:
            opt[key] = dr.clip(opt[key], -LATENT_BOUND, LATENT_BOUND)
    final = np.array([float(opt[key][0]) for key in keys])
    final_value = problem.squared(final)
    if math.isfinite(final_value) and final_value < best:
        best, best_latent = final_value, final
    return best_latent, best, history, done


def levenberg_marquardt(problem, iterations: int):
    """Minimise ``problem.squared`` from ``problem.start``; returns ``(latents, E^2, history of E, iterations)``.

    Each iteration: the Jacobian at the current latents, the damped normal
    equations, trial steps with growing damping until one lowers the error.
    Stops after ``iterations``, or when an accepted step gains less than
    :data:`RELATIVE_TOLERANCE` of the squared error, or no damping helps.
    """
    latent = problem.start
    history = []
    lam = LAMBDA_START
    current = problem.squared(latent)
    done = 0
    for done in range(1, iterations + 1) if latent.size else ():
        r0, jac = problem.jacobian(latent)
        current = float(r0 @ r0)
        gradient = jac.T @ r0
        normal = jac.T @ jac
        diag = np.maximum(np.diag(normal), 1e-30)
        improved = False
        while lam <= LAMBDA_MAX:
            try:
                step = np.linalg.solve(normal + lam * np.diag(diag), -gradient)
            except np.linalg.LinAlgError:
                lam *= 4
                continue
            trial = np.clip(latent + step, -LATENT_BOUND, LATENT_BOUND)
            trial_value = problem.squared(trial)
            if math.isfinite(trial_value) and trial_value < current:
                latent, lam = trial, max(lam / 3, LAMBDA_MIN)
                improved = current - trial_value > RELATIVE_TOLERANCE * current
                current = trial_value
                break
            lam *= 4
        history.append(math.sqrt(current))
        if not improved:
            break
    return latent, current, history, done

