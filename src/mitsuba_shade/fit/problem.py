r"""One fit: the target evaluated on the direction grid, the model loaded once, the optimiser run, the result.

The target is any BSDF Mitsuba can load (a plugin of this package, a
built-in, a measured MERL table through the ``merl`` plugin). It is evaluated
once on the direction pairs of :func:`mitsuba_shade.fit.grid.directions`; the
model's parameters are then moved, through the model plugin's own ``eval``
and Dr.Jit's automatic differentiation, to minimise the chosen metric
(:mod:`mitsuba_shade.fit.grid`).

The *relative error* is ``E`` divided by the same norm of the target alone
(``sqrt(sum w m'^2 / sum w)`` with ``m'`` the target's transformed value): 0 for
a perfect fit, 1 for a fit no better than zero. A fit **succeeds** when the
relative error is at most :data:`SUCCESS_THRESHOLD` (5%, changeable): the
analytic model then reproduces the target to within a few percent of its
own size. A target outside the model's reach (``toon``'s bands, a measured
material with a second lobe) ends above it and is reported as a failure,
with its residual, not as a fit.

The model plugin is loaded once; each iteration writes the new values into
``mi.traverse(bsdf)`` and calls ``params.update()``. The values are Dr.Jit
variables computed from the latents (never Python literals), so the traced
kernel is the same at every iteration and is compiled once.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.brdf import fresnel
from mitsuba_shade.compare import bsdf_checks as bc
from mitsuba_shade.errors import InputError, OptionError
from mitsuba_shade.measure.lobes import describe
from mitsuba_shade.fit import grid as _grid
from mitsuba_shade.fit import latents as _latents
from mitsuba_shade.fit import optimizers as _optimizers
from mitsuba_shade.fit.options import parse_assignments, parse_names
from mitsuba_shade.fit.parameters import (CONDUCTOR_TRANSFORMS, Parameter, arrange, check_options, model_label,
                                          model_parameters, parse_model)
from mitsuba_shade.spec import BSDFSource, read_bsdf_argument

#: A fit succeeds when its relative error is at most this.
SUCCESS_THRESHOLD = 0.05


@dataclass
class FitResult:
    """One fit.

    ``parameters``: fitted values (a float, or ``[r, g, b]``); ``initial`` the
    starting values; ``error``: the metric ``E``; ``relative_error``: ``E``
    over the target's own norm; ``success``: ``relative_error <= threshold``;
    ``seconds``: wall time of the optimisation (target evaluation included);
    ``history``: ``E`` after each iteration; ``spec``: the ``mi.load_dict``
    dictionary of the fitted model; ``xml``: the same as a ``<bsdf>`` snippet;
    ``f0``: for a conductor fit, the fitted ``F(0)`` per channel;
    ``optimizer``: ``"lm"`` or ``"adam"`` (:data:`OPTIMIZERS`).
    """

    target: str
    model: str
    metric: str
    parameters: dict
    initial: dict
    fixed: list
    error: float
    relative_error: float
    threshold: float
    success: bool
    iterations: int
    seconds: float
    directions: int
    spec: dict
    xml: str
    f0: list | None = None
    optimizer: str = _optimizers.DEFAULT_OPTIMIZER
    history: list = field(default_factory=list, repr=False)

    def summary(self) -> str:
        """A few lines: the fitted parameters, the error, the verdict and the time."""
        values = ", ".join(f"{k}={format_value(v)}" for k, v in self.parameters.items())
        verdict = (f"success (relative error {self.relative_error:.3g} <= {self.threshold:g})" if self.success
                   else f"NO FIT: relative error {self.relative_error:.3g} > {self.threshold:g}; "
                        f"the fitted {self.model} does not reproduce this target")
        lines = [f"{self.target} -> {self.model}: {values}"]
        if self.f0 is not None:
            lines.append(f"  F0 = {format_value(self.f0)}")
        lines.append(f"  {self.metric} error {self.error:.4g}, {verdict}; "
                     f"{self.iterations} iterations{' (adam)' if self.optimizer == 'adam' else ''}, {self.seconds:.2f} s, {self.directions} direction pairs")
        return "\n".join(lines)

    def to_json(self) -> dict:
        return asdict(self)


def format_value(v) -> str:
    """A fitted value for a line of text: ``0.15`` or ``(0.2, 0.9235, 1.102)``."""
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
    return f"{v:.4g}"


def _plain(value: np.ndarray, channels: int):
    value = np.asarray(value, np.float64).ravel()
    return float(value[0]) if channels == 1 else [float(x) for x in value]


def model_spec(model: dict, parameters: list[Parameter], values: dict) -> dict:
    """The ``mi.load_dict`` dictionary of ``model`` with the parameters' ``values`` (RGB as ``rgb`` dicts)."""
    spec = dict(model)
    for p in parameters:
        v = np.asarray(values[p.name], np.float64).ravel()
        spec[p.name] = float(v[0]) if p.channels == 1 else {"type": "rgb", "value": [float(x) for x in v]}
    return spec


def load_model(model: dict, parameters: list[Parameter], values: dict):
    """The model plugin loaded (active variant) at ``values``; :class:`OptionError` (option ``model``)
    when the plugin refuses one of its settings (``phong:lobe=bad``, ``cooktorrance:int_ior=-1``)."""
    label = model_label(model)
    try:
        return BSDFSource(label, "json", model_spec(model, parameters, values)).load()
    except InputError as exc:
        raise OptionError("model", str(exc)) from None


def xml_snippet(spec: dict) -> str:
    """A ``<bsdf type=...>`` element for a ``mi.load_dict`` dictionary of plain values and ``rgb`` dicts."""
    lines = [f'<bsdf type="{spec["type"]}">']
    for name, value in spec.items():
        if name == "type":
            continue
        if isinstance(value, dict):
            text = ", ".join(f"{x:.6g}" for x in value["value"])
            lines.append(f'    <rgb name="{name}" value="{text}"/>')
        elif isinstance(value, bool):
            lines.append(f'    <boolean name="{name}" value="{str(value).lower()}"/>')
        elif isinstance(value, (int, float)):
            lines.append(f'    <float name="{name}" value="{value:.6g}"/>')
        else:
            lines.append(f'    <string name="{name}" value="{value}"/>')
    lines.append("</bsdf>")
    return "\n".join(lines)


def conductor_f0(eta, k) -> list:
    """Normal-incidence reflectance of a conductor, per channel, by the plugins' own Fresnel term."""
    eta, k = (np.asarray(v, np.float64).ravel() for v in (eta, k))
    f = fresnel.conductor(mi.Float(1.0), mi.Float(eta.astype(np.float32)), mi.Float(k.astype(np.float32)))
    return [float(x) for x in np.asarray(f, np.float64).ravel()]


def _label(target) -> str:
    if isinstance(target, mi.BSDF):
        return describe(target)
    return str(target)


def load_target(target):
    """A loaded target ``mi.BSDF`` from a BSDF, a dictionary, a ``TYPE:name=value`` spec,
    an XML/JSON spec file or a MERL ``.binary`` file."""
    if isinstance(target, mi.BSDF):
        return target
    if isinstance(target, dict):
        return BSDFSource(target.get("type", "?"), "json", target).load()
    text = str(target)
    if text.lower().endswith(".binary"):
        path = Path(text)
        if not path.is_file():
            raise InputError(f"MERL file '{text}' {'is not a file' if path.exists() else 'does not exist'}")
        return BSDFSource(text, "json", {"type": "merl", "filename": str(path)}).load()
    return read_bsdf_argument(text).load()


def check_variant():
    """Refuse a variant without RGB autodiff (fitting differentiates through Dr.Jit)."""
    variant = mi.variant()
    if variant is None or not dr.is_diff_v(mi.Float) or not variant.endswith("_rgb"):
        raise InputError(f"fitting needs an RGB autodiff variant (llvm_ad_rgb or cuda_ad_rgb), not '{variant}'")


@dataclass
class FitProblem:
    """A prepared fit (:func:`prepare`): the target evaluated, the model loaded, the residual ready.

    ``start``: the latents of the starting values, (P,) float64;
    ``squared(z)``: the squared error ``E^2`` at latents ``z``;
    ``residual(z)``: the residual vector ``sqrt(w) (m - m')``, (3 n,) float64;
    ``jacobian(z)``: ``(residual, d residual / d z)``, the latter (3 n, P) by forward-mode AD;
    ``values(z)``: the model's parameter values at ``z`` (NumPy, a float or RGB each);
    ``loss(leaves)``: ``E^2`` as a differentiable Dr.Jit Float from the latents given as
    Dr.Jit Floats (one per latent), for reverse-mode AD (:func:`adam`).
    """

    label: str
    model: dict
    metric: str
    parameters: list
    fix: list
    initial: dict
    target_norm: float
    directions: int
    start: np.ndarray
    squared: object
    residual: object
    jacobian: object
    values: object
    loss: object = None




def fit(target, model="cooktorrance", init=None, fix=None, metric: str = _grid.DEFAULT_METRIC,
        iterations: int | None = None, threshold: float = SUCCESS_THRESHOLD, grid=_grid.GRID,
        target_label: str | None = None, optimizer: str = _optimizers.DEFAULT_OPTIMIZER,
        learning_rate: float = _optimizers.DEFAULT_LEARNING_RATE) -> FitResult:
    """Fit ``model`` to ``target`` (see :mod:`mitsuba_shade.fit` for the method).

    Every option is checked before the target is evaluated; a bad one raises
    :class:`~mitsuba_shade.fit.options.OptionError` naming the keyword argument and what is allowed.

    Parameters
    ----------
    target : a loaded ``mi.BSDF``, a ``mi.load_dict`` dict, a ``TYPE:name=value``
        spec, a spec file or a MERL ``.binary`` path
    model : a fittable plugin's name (:data:`mitsuba_shade.fit.MODELS`), with settings
        (``"cooktorrance:fresnel=schlick"``) or as a dict (settings only,
        :func:`mitsuba_shade.fit.parameters.settings_of`)
    init : ``{name: value or [r, g, b]}`` or ``"name=value,..."``: starting values
        (default: the declared ``Fit`` start, a deliberately generic one)
    fix : names (list or ``"a,b"``) held at their starting values
    metric : one of :data:`mitsuba_shade.fit.grid.METRICS`
    iterations : the most optimiser iterations (Levenberg-Marquardt: one Jacobian, one or more
        trial steps each; Adam: one gradient and one step each); default
        :data:`mitsuba_shade.fit.optimizers.DEFAULT_ITERATIONS_BY_OPTIMIZER`
    threshold : the relative error at or below which the fit counts as a success
    optimizer : ``"lm"`` (Levenberg-Marquardt, forward-mode Jacobians) or ``"adam"``
        (reverse-mode gradient, ``mi.ad.Adam``), see :mod:`mitsuba_shade.fit.optimizers`
    learning_rate : Adam's step size in latent units (ignored by ``lm``)

    """
    _optimizers.check_optimizer(optimizer, learning_rate)
    iterations = _optimizers.check_iterations(iterations, optimizer)
    check_threshold(threshold)
    t0 = time.perf_counter()
    problem = prepare(target, model, init, fix, metric, grid, target_label)
    if optimizer == "adam":
        latent, current, history, done = _optimizers.adam(problem, iterations, learning_rate)
    else:
        latent, current, history, done = _optimizers.levenberg_marquardt(problem, iterations)
    fitted = problem.values(latent)
    seconds = time.perf_counter() - t0
    error = math.sqrt(current)
    relative = error / problem.target_norm
    spec = model_spec(problem.model, problem.parameters, {k: np.atleast_1d(v) for k, v in fitted.items()})
    # A conductor's F(0), from the pair mapped through F0 and edge tint (its "reflectivity" is eta's role).
    eta = next((p for p in problem.parameters if p.transform == "reflectivity"), None)
    f0 = conductor_f0(fitted[eta.name], fitted[eta.budget_of]) if eta is not None else None
    return FitResult(target=problem.label, model=model_label(problem.model), metric=problem.metric,
                     parameters=fitted, initial=problem.initial, fixed=sorted(set(problem.fix)), error=error,
                     relative_error=relative, threshold=float(threshold), success=bool(relative <= threshold),
                     iterations=done, seconds=seconds, directions=problem.directions, spec=spec,
                     xml=xml_snippet(spec), f0=f0, optimizer=optimizer, history=history)


def check_threshold(threshold) -> None:
    if isinstance(threshold, bool) or not (isinstance(threshold, (int, float)) and math.isfinite(threshold)
                                           and threshold > 0):
        raise OptionError("threshold", f"{threshold!r}: must be a positive number")


def prepare(target, model="cooktorrance", init=None, fix=None, metric: str = _grid.DEFAULT_METRIC, grid=_grid.GRID,
            target_label: str | None = None) -> FitProblem:
    """Check the options, evaluate the target, load the model: a :class:`FitProblem` (arguments as :func:`fit`)."""
    model = parse_model(model)
    parameters = model_parameters(model)
    init, fix = parse_assignments(init, "init"), parse_names(fix)
    _grid.check_metric(metric)
    start = check_options(parameters, init, fix)
    parameters = arrange(parameters, fix)
    check_variant()

    target_bsdf = load_target(target)
    label = target_label or (target if isinstance(target, str) else _label(target_bsdf))
    pairs = _grid.directions(grid)
    target_eval = bc.evaluate(target_bsdf, pairs.wi, pairs.wo)["eval"]
    if target_eval.shape[1] != 3:
        target_eval = np.repeat(target_eval[:, :1], 3, axis=1)
    if not np.all(np.isfinite(target_eval)):
        raise InputError(f"target '{label}' evaluates to NaN or Inf at some directions; it cannot be fitted")
    negative = int(np.any(target_eval < 0, axis=1).sum())
    if negative:  # no model is negative: the fit would only report a residual of about 1
        raise InputError(f"target '{label}' evaluates to negative values at {negative:,} of the {len(pairs):,} "
                         "direction pairs; a BRDF is non-negative")
    target_m = _grid.metric_values(target_eval, pairs.wo, metric)
    total_weight = float(np.sum(pairs.weight)) * 3
    target_norm = math.sqrt(float(np.sum(pairs.weight[:, None] * target_m ** 2)) / total_weight)
    if target_norm == 0:
        raise InputError(f"target '{label}' is zero at every direction below {_grid.MAX_THETA_DEG:g} degrees; "
                         "nothing to fit")

    # The model plugin, loaded once at the starting values; the free parameters' latents.
    bsdf = load_model(model, parameters, start)
    params = mi.traverse(bsdf)
    free = [p for p in parameters if p.name not in fix]
    latent = np.concatenate([_latents.to_latent(p, start[p.name], start) for p in free]) if free else np.zeros(0)

    si = bc.local_interaction(pairs.wi)
    wo = bc.to_vector3f(pairs.wo)
    cos_o = mi.Float(pairs.wo[:, 2].astype(np.float32))
    ctx = mi.BSDFContext()
    sqrt_w = mi.Float(np.sqrt(pairs.weight / total_weight).astype(np.float32))
    target_dr = mi.Color3f(*(mi.Float(target_m[:, c].astype(np.float32)) for c in range(3)))

    def residual(z: np.ndarray, with_grad: bool):
        """The residual (a Color3f) at latents ``z``, and the latent leaves (Floats) when ``with_grad``.

        ``z``: NumPy latents, or a list of Dr.Jit Floats used as the leaves themselves
        (:func:`adam`'s, already differentiable).
        """
        if isinstance(z, list):
            leaves = z
        else:
            leaves = [mi.Float(float(x)) for x in z]
            for leaf in leaves:
                dr.make_opaque(leaf)
                if with_grad:
                    dr.enable_grad(leaf)
        latents, k = {}, 0
        for p in free:
            latents[p.name] = leaves[k] if p.channels == 1 else mi.Color3f(*leaves[k:k + 3])
            k += p.channels
        values = {}
        for p in parameters:
            if p.name in fix:
                v = start[p.name]
                values[p.name] = mi.Float(float(v[0])) if p.channels == 1 else mi.Color3f(*map(float, v))
            elif p.transform == "reflectivity":
                values[p.name], values[p.budget_of] = _latents.conductor_from_reflectivity(
                    _latents.F0_MAX * _latents.sigmoid(latents[p.name]), _latents.sigmoid(latents[p.budget_of]))
            elif p.transform != "edge_tint":
                values[p.name] = _latents.from_latent(p, latents[p.name], values)
        for p in parameters:
            params[f"{p.name}.value"] = values[p.name]
        params.update()
        value = bsdf.eval(ctx, si, wo)
        r = sqrt_w * (_grid.metric_dr(value, cos_o, metric) - target_dr)
        return r, leaves, values

    def squared(z: np.ndarray) -> float:
        with dr.suspend_grad():
            r, _, _ = residual(z, False)
        return _sum_squares(r)

    def jacobian(z: np.ndarray):
        r, leaves, _ = residual(z, True)
        r0 = _flatten(dr.detach(r))
        columns = []
        for leaf in leaves:
            dr.set_grad(leaf, 1.0)
            dr.forward_to(r, flags=dr.ADFlag.ClearInterior)
            columns.append(_flatten(dr.grad(r)))
            dr.clear_grad(r)
            dr.set_grad(leaf, 0.0)
        return r0, np.stack(columns, axis=1)

    def values(z: np.ndarray) -> dict:
        with dr.suspend_grad():
            _, _, result = residual(z, False)
        return {p.name: _plain(np.asarray(result[p.name], np.float64), p.channels) for p in parameters}

    def loss(leaves: list):
        r, _, _ = residual(list(leaves), False)
        return dr.sum(dr.squared_norm(r))

    def residual_vector(z: np.ndarray) -> np.ndarray:
        with dr.suspend_grad():
            r, _, _ = residual(z, False)
        return _flatten(r)

    return FitProblem(label=str(label), model=model, metric=metric, parameters=parameters, fix=list(fix),
                      initial={p.name: _plain(start[p.name], p.channels) for p in parameters},
                      target_norm=target_norm, directions=len(pairs), start=latent, squared=squared,
                      residual=residual_vector, jacobian=jacobian, values=values, loss=loss)


def _flatten(color) -> np.ndarray:
    """A Color3f of width n -> (3 n,) float64."""
    return np.asarray(color, np.float64).reshape(-1)


def _sum_squares(r) -> float:
    return float(np.sum(np.asarray(r, np.float64) ** 2))


def fitted_bsdf(result: FitResult):
    """The fitted model, loaded in the active variant."""
    return mi.load_dict(result.spec)

