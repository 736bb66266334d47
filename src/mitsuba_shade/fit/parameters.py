"""Which models can be fitted, with which parameters, settings and ranges: all read from the plugins' declarations.

A model is any plugin (of this package, or a user's, found by
:mod:`mitsuba_shade._registry`) whose declaration has parameters with a
``Fit`` latent mapping (:class:`mitsuba_shade.declaration.Fit`). For a model
dictionary ``{"type": NAME, setting: value, ...}``:

* the fitted parameters are ``declaration(NAME).fittable(**settings)``, each
  with its declared mapping, bounds and starting value (:class:`Parameter`);
* the *settings* (what may follow ``NAME:`` in a model spec) are the declared
  parameters that choose the model's form rather than being fitted: strings
  with choices, booleans and plain numbers, not fittable;
  :func:`parse_model` checks them against the declaration (choices, ranges,
  ``only_with``).

Order. The fit lists (and optimises) the single-channel parameters first
(the lobe's shape: roughness, exponent), then the colours, each group in
declaration order: ``phong`` fits ``exponent``, ``diffuse_reflectance``,
``specular_reflectance`` although its declaration (the docstring's table)
lists the exponent last. A budget's partner is always declared before it
(``phong``'s diffuse before its specular), so it comes before it here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mitsuba_shade import _registry
from mitsuba_shade import declaration as _declaration
from mitsuba_shade.errors import OptionError
from mitsuba_shade.spec import parse_bsdf_spec

#: The latent transforms whose value is a conductor's eta or k (through F0 and edge tint).
CONDUCTOR_TRANSFORMS = ("reflectivity", "edge_tint")
#: Kinds of a declared parameter that may be a setting of a fit (see the module docstring).
SETTING_KINDS = ("string", "bool", "float", "int")


@dataclass(frozen=True)
class Parameter:
    """One fitted parameter of a model (a declared parameter with its ``Fit`` mapping, flattened).

    ``channels``: 1 (a float) or 3 (RGB); ``transform``: ``"log"`` (log-scale
    between ``low`` and ``high``), ``"unit"`` (a sigmoid onto (0, 1)),
    ``"budget"`` (``(1 - budget_of) sigmoid(z)``), or the conductor pair
    ``"reflectivity"`` / ``"edge_tint"`` (``eta`` and ``k`` from F0 and the edge
    tint, :func:`mitsuba_shade.fit.latents.conductor_from_reflectivity`;
    ``budget_of`` names the partner); ``default``: the starting value.
    """

    name: str
    channels: int
    transform: str
    low: float
    high: float
    default: float
    budget_of: str | None = None

    @property
    def allowed(self) -> str:
        if self.transform == "budget":
            return f"[0, 1 - {self.budget_of}]"
        if self.transform in CONDUCTOR_TRANSFORMS:
            return "[0, inf)"
        return f"({self.low:g}, {self.high:g})"

    @classmethod
    def declared(cls, p: _declaration.Parameter) -> Parameter:
        """The fit's view of a declared parameter with a ``Fit`` mapping."""
        return cls(p.name, p.channels, p.fit.transform, p.fit.low, p.fit.high, p.fit.start, p.fit.budget_of)


def fit_bounds(p: _declaration.Parameter) -> tuple[float, float]:
    """``(low, high)``: the values a fit may give declared parameter ``p``, in its own units.

    Its ``Fit`` bounds for a ``log`` or ``unit`` mapping, [0, 1] for a budget
    (the partner's share is not known here), the declared range for a
    conductor's eta and k, and the declared range when ``p`` has no ``Fit``
    (``(-inf, inf)`` where neither is declared).
    """
    if p.fit is not None and p.fit.transform in ("log", "unit"):
        return (p.fit.low, p.fit.high)
    if p.fit is not None and p.fit.transform == "budget":
        return (0.0, 1.0)
    if p.range is not None:
        return (p.range.low, p.range.high)
    return (-math.inf, math.inf)


def _fittable_anywhere(declaration: _declaration.Declaration) -> bool:
    return declaration.kind == "bsdf" and any(p.fittable for p in declaration.parameters)


def fittable_models() -> tuple[str, ...]:
    """The names of every declared BSDF with fittable parameters (ours, a user's plugin, a built-in's), sorted."""
    return tuple(sorted(name for name, d in _registry.declarations().items() if _fittable_anywhere(d)))


#: The models that can be fitted (:func:`fittable_models` when this module was imported).
MODELS = fittable_models()


def settings_of(kind: str) -> tuple[str, ...]:
    """The settings of model ``kind``: its declared parameters that choose its form and are not fitted."""
    declaration = _registry.declaration(kind)
    return tuple(p.name for p in declaration.parameters
                 if not p.fittable and p.kind in SETTING_KINDS and (p.kind != "string" or p.choices is not None))


#: Each model's settings (:func:`settings_of`).
MODEL_SETTINGS = {name: settings_of(name) for name in MODELS}


def model_parameters(model: dict) -> list[Parameter]:
    """The parameters fitted for a model dictionary (``{"type": "phong", ...settings}``), in the fit's order.

    ``declaration(model["type"]).fittable(**settings)``, single-channel ones
    first (module docstring). E.g. ``phong``: ``exponent``,
    ``diffuse_reflectance``, ``specular_reflectance`` (the latter within
    ``1 - diffuse_reflectance``); ``cooktorrance`` with ``fresnel=conductor``
    (default): ``alpha``, ``eta``, ``k``; with ``schlick``: ``alpha``, ``f0``,
    ``diffuse_reflectance``; with ``dielectric``: ``alpha``,
    ``specular_reflectance`` (a multiplier), ``diffuse_reflectance``.
    """
    declaration = _registry.declaration(model["type"])
    settings = {k: v for k, v in model.items() if k != "type" and isinstance(v, str)}
    fitted = [Parameter.declared(p) for p in declaration.fittable(**settings)]
    return sorted(fitted, key=lambda p: p.channels != 1)  # stable: declaration order within each group


def model_label(model: dict) -> str:
    """``"cooktorrance:distribution=ggx"``: a model dictionary as a spec."""
    settings = ",".join(f"{k}={v}" for k, v in model.items() if k != "type")
    return f"{model['type']}:{settings}" if settings else model["type"]


def parse_model(text) -> dict:
    """``"cooktorrance"`` or ``"cooktorrance:distribution=ggx,fresnel=schlick"`` (or a dict) -> model dict.

    Only the model's settings (:func:`settings_of`) are accepted there, each
    checked against its declaration: the fitted parameters' starting values
    go to ``init``. Raises :class:`OptionError` (option ``model``).
    """
    if isinstance(text, dict):
        model = dict(text)
    else:
        text = str(text)
        model = parse_bsdf_spec(text) if ":" in text else {"type": text}
    kind = model.get("type")
    if kind not in MODELS:
        raise OptionError("model", f"'{kind}' cannot be fitted; choose one of: {', '.join(MODELS)}")
    settings = settings_of(kind)
    declaration = _registry.declaration(kind)
    chosen = {k: v for k, v in model.items() if k != "type" and isinstance(v, str)}
    for name in model:
        if name == "type":
            continue
        if name not in settings:
            fitted = [p.name for p in model_parameters({"type": kind, **{k: v for k, v in chosen.items()
                                                                         if k in settings}})]
            hint = f"; give its starting value in init ({name}=...)" if name in fitted else ""
            raise OptionError("model", f"{kind}: '{name}' is not a setting of the fit; allowed settings: "
                                       f"{', '.join(settings)}{hint}")
        p = declaration.parameter(name)
        if p.choices is not None and (not isinstance(model[name], str) or model[name].lower() not in p.choices):
            raise OptionError("model", f"{kind}: {name} '{model[name]}'; allowed: {p.allowed()}")
        if not declaration.applies(name, **chosen):
            other, *values = p.only_with
            raise OptionError("model", f"{kind}: {name} only applies with {other}={' or '.join(values)}")
    try:
        _registry.validate_spec(model)
    except _declaration.SpecError as exc:
        raise OptionError("model", f"'{model_label(model)}': {exc}") from None
    return model


def _channels(value, parameter: Parameter) -> np.ndarray:
    v = np.atleast_1d(np.asarray(value, np.float64))
    if parameter.channels == 1 and v.size != 1:
        raise OptionError("init", f"{parameter.name}: one number, not {v.size}")
    return np.repeat(v, 3) if parameter.channels == 3 and v.size == 1 else v


def check_options(parameters: list[Parameter], init: dict, fix: list[str]) -> dict:
    """Validate ``init`` and ``fix`` against the fitted parameters; returns the starting values (arrays).

    Unknown names are refused with the allowed ones listed; values outside a
    parameter's range are refused with the range (:class:`OptionError`,
    option ``init`` or ``fix``).
    """
    names = [p.name for p in parameters]
    for option, given in (("init", list(init)), ("fix", list(fix))):
        for name in given:
            if name not in names:
                raise OptionError(option, f"unknown parameter '{name}'; this model fits: {', '.join(names)}")
    for p in parameters:
        if p.transform in CONDUCTOR_TRANSFORMS and (p.name in fix) != (p.budget_of in fix):
            raise OptionError("fix", f"{p.name} and {p.budget_of} are fitted as one pair (F0 and edge tint); "
                                     f"fix both or neither")
    if len(set(fix)) == len(names):
        raise OptionError("fix", f"every parameter ({', '.join(names)}) is fixed; leave at least one free")
    start = {}
    for p in parameters:
        value = _channels(init.get(p.name, p.default), p)
        if p.transform == "budget":
            other = start[p.budget_of]
            if np.any(value < 0) or np.any(value + other > 1):
                raise OptionError("init", f"{p.name}: {value.tolist()} with {p.budget_of} {other.tolist()}: "
                                          f"allowed: {p.name} >= 0 and {p.name} + {p.budget_of} <= 1 per channel")
        elif p.transform == "unit":
            if np.any(value < 0) or np.any(value > 1):
                raise OptionError("init", f"{p.name}: {value.tolist()}; allowed: values in [0, 1]")
        elif p.transform in CONDUCTOR_TRANSFORMS:
            high = _declaration.CONDUCTOR_IOR.high
            if np.any(value < 0) or np.any(value > high):
                raise OptionError("init", f"{p.name}: {value.tolist()}; allowed: values in [0, {high:g}]")
        elif np.any(value <= p.low) or np.any(value >= p.high):
            raise OptionError("init", f"{p.name}: {value.tolist()}; allowed: values in {p.allowed}")
        start[p.name] = value
    return start


def arrange(parameters: list[Parameter], fix) -> list[Parameter]:
    """Swap a budget around when its own parameter is fixed and its partner is free.

    ``phong``'s specular reflectance lives within ``1 - diffuse``; with the
    specular fixed and the diffuse free, the diffuse must live within
    ``1 - specular`` instead (computed after it), or the plugin's energy check
    could fail during the fit.
    """
    out = list(parameters)
    for i, p in enumerate(parameters):
        if p.transform == "budget" and p.name in fix and p.budget_of not in fix:
            j = next(j for j, q in enumerate(out) if q.name == p.budget_of)
            partner = out[j]
            swapped = Parameter(partner.name, partner.channels, "budget", 0.0, 1.0, partner.default,
                                budget_of=p.name)
            fixed = Parameter(p.name, p.channels, "unit", 0.0, 1.0, p.default)
            out[j], out[i] = fixed, swapped
    return out
