r"""Fitting an analytic model (``phong``, ``cooktorrance``) to any BSDF by Dr.Jit's autodiff.

The target is any BSDF Mitsuba can load (a plugin of this package, a
built-in, a measured MERL table through the ``merl`` plugin). It is evaluated
once on a fixed set of direction pairs (:func:`directions`); the model's
parameters are then moved, through the model plugin's own ``eval`` and
Dr.Jit's automatic differentiation, to minimise one of the metrics below.

Directions
----------
The pairs are the cell centres of a regular grid in Rusinkiewicz's
half/difference angles ``(theta_h, theta_d, phi_d)``, the coordinates MERL's
tables use, with MERL's non-linear ``theta_h = (pi/2) u^2`` (``u`` uniform), so
cells crowd near the specular peak where the BRDF changes fastest. Each pair
carries its cell's measure in ``dwi dwo``: ``dwi dwo = 4 cos(theta_d) dw_h dw_d``,
so ``w = 4 cos theta_d sin theta_h sin theta_d * dtheta_h dtheta_d dphi_d * 2 pi``
(``2 pi`` for the azimuth ``phi_h`` of an isotropic BSDF, and ``phi_d`` runs over
``[0, pi)`` with a factor 2 for the reciprocal half). Pairs with ``theta_i`` or
``theta_o`` beyond :data:`MAX_THETA_DEG` (80 degrees) are left out, as in Ngan
et al.: grazing data are the least reliable in measurements and dominate a
cosine-free metric.

Metrics (:data:`METRICS`)
-------------------------
With ``f`` the model's BRDF, ``f'`` the target's, channel by channel,
``theta_o`` the light direction's polar angle (Mitsuba's ``eval`` returns
``f cos theta_o``) and ``w`` the solid-angle weights above:

``ngan`` (the default)
    The metric of Ngan, Durand and Matusik, *Experimental Analysis of BRDF
    Models*, EGSR 2005: ``E = sqrt( sum w (f cos theta_o - f' cos theta_o)^2 / sum w )``,
    the solid-angle weighted L2 distance of the cosine-weighted BRDF values
    (what a surface lit from ``theta_o`` sends towards ``theta_i``), directions
    beyond 80 degrees excluded. The cosine tempers the grazing values and
    keeps the specular peak from dominating the diffuse part.
``l2``
    ``E = sqrt( sum w (f - f')^2 / sum w )``: the plain BRDF values. A sharp
    highlight dominates it; useful to fit the peak of a glossy lobe.
``log``
    ``E = sqrt( sum w (log(1 + f cos theta_o) - log(1 + f' cos theta_o))^2 / sum w )``
    (after Löw et al., *BRDF models for accurate and efficient rendering of
    glossy surfaces*, 2012): compresses the dynamic range, so the tail of the
    lobe and the diffuse level count as much as the peak.

Every metric is a sum of squares, averaged over the RGB channels. The
*relative error* is ``E`` divided by the same norm of the target alone
(``sqrt(sum w m'^2 / sum w)`` with ``m'`` the target's transformed value): 0 for
a perfect fit, 1 for a fit no better than zero. A fit **succeeds** when the
relative error is at most :data:`SUCCESS_THRESHOLD` (5%, changeable): the
analytic model then reproduces the target to within a few percent of its
own size. A target outside the model's reach (``toon``'s bands, a measured
material with a second lobe) ends above it and is reported as a failure,
with its residual, not as a fit.

Reparameterisation
------------------
The optimiser moves unconstrained latent numbers ``z``; each model parameter
is a smooth function of its own latent that cannot leave the range the
plugin accepts (:class:`Parameter`):

* ``alpha``, ``exponent``, a specular multiplier: log-scale
  between bounds, ``p = exp(log lo + (log hi - log lo) sigmoid(z))`` (a
  log-parameterisation that cannot overflow);
* a reflectance in [0, 1] (``f0``, ``diffuse_reflectance``): ``p = sigmoid(z)``;
* ``phong``'s ``specular_reflectance``: ``p = (1 - diffuse_reflectance) sigmoid(z)``,
  which keeps ``diffuse + specular <= 1`` (the plugin's energy check) whatever
  the latents;
* a conductor's ``eta`` and ``k``, per channel, through its normal-incidence
  reflectance F0 = 0.999 sigmoid(z1) and edge tint g = sigmoid(z2)
  (:func:`conductor_from_reflectivity`, Gulbrandsen 2014): F0 is what the
  data determine best, and in (eta, k) a fit from a distant start can stall
  on the plateau of small eta where F(0) ~ 1 whatever k.

Latents are kept within [-8, 8], where the sigmoid's slope (3e-4) is still
far above float32 rounding: a latent pushed further would lose its gradient
for good.

The model plugin is loaded once; each iteration writes the new values into
``mi.traverse(bsdf)`` and calls ``params.update()``. The values are Dr.Jit
variables computed from the latents (never Python literals), so the traced
kernel is the same at every iteration and is compiled once.

Optimiser
---------
Levenberg-Marquardt on the residual vector ``r = sqrt(w) (m - m')``: each
iteration takes the Jacobian ``dr/dz`` by Dr.Jit's forward-mode AD through the
plugin (one directional derivative per latent), solves the damped normal
equations ``(J^T J + lambda diag(J^T J)) dz = -J^T r`` and accepts the step if
it lowers the error (then ``lambda`` shrinks) or retries with a larger
``lambda`` (the step turns into a short gradient-descent step). For a target
the model can represent exactly this converges to float32 precision in a
few dozen iterations, where a fixed-step gradient descent would still
oscillate. It is the default (:data:`DEFAULT_OPTIMIZER`): an exact target is
matched in about 20 iterations.

``adam`` (:data:`OPTIMIZERS`) is plain gradient descent through Dr.Jit's
reverse-mode autodiff instead: each iteration evaluates the squared error
``E^2`` (the same residual, the same latents), ``dr.backward`` takes its
gradient through the plugin to the latents in one pass, and ``mi.ad.Adam``
(Kingma and Ba 2015) steps them with learning rate ``learning_rate``
(:data:`DEFAULT_LEARNING_RATE` in latent units). Its cost per iteration does
not grow with the number of parameters (Levenberg-Marquardt's Jacobian takes
one forward pass per latent), but it needs hundreds of iterations where
Levenberg-Marquardt needs tens, and its momentum oscillates around the
minimum instead of landing on it; the result is the iterate with the lowest
error seen. Use it to check a gradient, or for a model with many parameters.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mitsuba_shade.io import InputError

#: The metrics, the default first.
METRICS = ("ngan", "l2", "log")
DEFAULT_METRIC = "ngan"
#: Pairs with theta_i or theta_o above this are not used (Ngan et al. 2005).
MAX_THETA_DEG = 80.0
#: A fit succeeds when its relative error is at most this.
SUCCESS_THRESHOLD = 0.05
#: Default number of optimiser iterations.
DEFAULT_ITERATIONS = 100
MAX_ITERATIONS = 100_000
#: The grid of :func:`directions`: theta_h (MERL's squared mapping), theta_d, phi_d cells.
GRID = (32, 16, 16)
#: The models that can be fitted.
MODELS = ("phong", "cooktorrance")
#: Settings of each model that choose its form (not fitted); any other name is refused in --model.
MODEL_SETTINGS = {
    "phong": ("lobe",),
    "cooktorrance": ("distribution", "shadowing", "fresnel", "sample_visible", "int_ior", "ext_ior"),
}
#: The optimisation stops when an accepted step lowers the squared error by less than this fraction.
RELATIVE_TOLERANCE = 1e-10
#: Damping of the first Levenberg-Marquardt step, and its bounds.
LAMBDA_START, LAMBDA_MIN, LAMBDA_MAX = 1e-3, 1e-12, 1e12
#: The optimisers (module docstring), the default first.
OPTIMIZERS = ("lm", "adam")
DEFAULT_OPTIMIZER = "lm"
#: Adam's step size in latent units (a latent step of 0.1 changes alpha by ~5% in its log range).
DEFAULT_LEARNING_RATE = 0.1
#: Iterations when none are given: Levenberg-Marquardt converges in tens, Adam needs hundreds.
DEFAULT_ITERATIONS_BY_OPTIMIZER = {"lm": DEFAULT_ITERATIONS, "adam": 500}


# --------------------------------------------------------------------------- directions

@dataclass
class Directions:
    """Direction pairs and their weights.

    ``wi``, ``wo`` : (n, 3) float64 unit vectors in the local frame (z = normal);
    ``weight`` : (n,) float64, the measure of each pair's cell in ``dwi dwo``.
    """

    wi: np.ndarray
    wo: np.ndarray
    weight: np.ndarray

    def __len__(self) -> int:
        return len(self.weight)


def directions(grid=GRID, max_theta_deg: float = MAX_THETA_DEG) -> Directions:
    """Cell centres of a ``(theta_h, theta_d, phi_d)`` grid, with their ``dwi dwo`` measure (module docstring).

    ``grid``: cell counts ``(n_theta_h, n_theta_d, n_phi_d)``; the default
    (32, 16, 16) keeps about 5100 pairs below 80 degrees.
    """
    from mitsuba_shade.compare.lobes import rusinkiewicz_directions

    n_h, n_d, n_p = (int(g) for g in grid)
    if min(n_h, n_d, n_p) < 1:
        raise InputError(f"direction grid {grid}: every count must be at least 1")
    if not (math.isfinite(max_theta_deg) and 0 < max_theta_deg <= 90):
        raise InputError(f"max_theta_deg {max_theta_deg}: must be in (0, 90] degrees")
    u = (np.arange(n_h) + 0.5) / n_h
    theta_h = 0.5 * np.pi * u ** 2
    d_theta_h = 0.5 * np.pi * 2 * u / n_h  # d(theta_h)/du * du
    theta_d = (np.arange(n_d) + 0.5) * (0.5 * np.pi / n_d)
    phi_d = (np.arange(n_p) + 0.5) * (np.pi / n_p)
    th, td, pd = np.meshgrid(theta_h, theta_d, phi_d, indexing="ij")
    dth = np.broadcast_to(d_theta_h[:, None, None], th.shape)
    weight = (4 * np.cos(td) * np.sin(th) * np.sin(td) * dth * (0.5 * np.pi / n_d) * (np.pi / n_p)
              * 2 * np.pi * 2)
    wi, wo = rusinkiewicz_directions(th.ravel(), td.ravel(), pd.ravel())
    cos_max = math.cos(math.radians(max_theta_deg))
    keep = (wi[:, 2] > max(cos_max, 1e-6)) & (wo[:, 2] > max(cos_max, 1e-6))
    return Directions(wi[keep], wo[keep], weight.ravel()[keep])


def metric_values(eval_values: np.ndarray, wo: np.ndarray, metric: str) -> np.ndarray:
    """The quantity ``m`` a metric compares, from ``eval`` (f cos theta_o) values (n, c) (NumPy)."""
    if metric == "ngan":
        return eval_values
    if metric == "l2":
        return eval_values / wo[:, 2:3]
    return np.log1p(np.maximum(eval_values, 0.0))


def _metric_dr(value, cos_theta_o, metric: str):
    """:func:`metric_values` on Dr.Jit arrays (differentiable)."""
    import drjit as dr

    if metric == "ngan":
        return value
    if metric == "l2":
        return value / cos_theta_o
    return dr.log(1.0 + dr.maximum(value, 0.0))


# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class Parameter:
    """One fitted parameter of a model.

    ``channels``: 1 (a float) or 3 (RGB); ``transform``: ``"log"`` (log-scale
    between ``low`` and ``high``), ``"unit"`` (a sigmoid onto (0, 1)),
    ``"budget"`` (``(1 - budget_of) sigmoid(z)``), or the conductor pair
    ``"reflectivity"`` / ``"edge_tint"`` (``eta`` and ``k`` from F0 and the edge
    tint, :func:`conductor_from_reflectivity`; ``budget_of`` names the partner);
    ``default``: the starting value.
    """

    name: str
    channels: int
    transform: str
    low: float
    high: float
    default: float
    meaning: str
    budget_of: str | None = None

    @property
    def allowed(self) -> str:
        if self.transform == "budget":
            return f"[0, 1 - {self.budget_of}]"
        if self.transform in ("reflectivity", "edge_tint"):
            return "[0, inf)"
        return f"({self.low:g}, {self.high:g})"


_ALPHA = Parameter("alpha", 1, "log", 1e-3, 10.0, 0.5, "microfacet roughness")
_ETA = Parameter("eta", 3, "reflectivity", 0.0, math.inf, 1.0, "real part of the conductor's IOR", budget_of="k")
_K = Parameter("k", 3, "edge_tint", 0.0, math.inf, 1.0, "imaginary part of the conductor's IOR", budget_of="eta")
_F0 = Parameter("f0", 3, "unit", 0.0, 1.0, 0.1, "Schlick reflectance at normal incidence")
_DIFFUSE = Parameter("diffuse_reflectance", 3, "unit", 0.0, 1.0, 0.3, "Lambertian albedo")
_SPECULAR_MULTIPLIER = Parameter("specular_reflectance", 3, "log", 1e-4, 100.0, 1.0,
                                 "multiplier of the specular lobe")


def model_parameters(model: dict) -> list[Parameter]:
    """The parameters fitted for a model dictionary (``{"type": "phong", ...settings}``), in a fixed order.

    * ``phong``: ``exponent``, ``diffuse_reflectance``, ``specular_reflectance``
      (the latter within ``1 - diffuse_reflectance``);
    * ``cooktorrance`` with ``fresnel=conductor`` (default): ``alpha``, ``eta``, ``k``;
      with ``schlick``: ``alpha``, ``f0``, ``diffuse_reflectance``;
      with ``dielectric``: ``alpha``, ``specular_reflectance`` (a multiplier),
      ``diffuse_reflectance``.
    """
    kind = model["type"]
    if kind == "phong":
        return [Parameter("exponent", 1, "log", 1e-2, 1e5, 10.0, "Phong exponent"),
                Parameter("diffuse_reflectance", 3, "unit", 0.0, 1.0, 0.3, "Lambertian albedo"),
                Parameter("specular_reflectance", 3, "budget", 0.0, 1.0, 0.3,
                          "specular albedo at normal incidence", budget_of="diffuse_reflectance")]
    fresnel = model.get("fresnel", "conductor")
    if fresnel == "conductor":
        return [_ALPHA, _ETA, _K]
    if fresnel == "schlick":
        return [_ALPHA, _F0, _DIFFUSE]
    return [_ALPHA, _SPECULAR_MULTIPLIER, _DIFFUSE]


def parse_model(text) -> dict:
    """``"cooktorrance"`` or ``"cooktorrance:distribution=ggx,fresnel=schlick"`` (or a dict) -> model dict.

    Only the settings of :data:`MODEL_SETTINGS` are accepted there: the fitted
    parameters' starting values go to ``init``.
    """
    from mitsuba_shade.spec import parse_bsdf_spec

    if isinstance(text, dict):
        model = dict(text)
    else:
        text = str(text)
        model = parse_bsdf_spec(text) if ":" in text else {"type": text}
    kind = model.get("type")
    if kind not in MODELS:
        raise InputError(f"--model '{kind}' cannot be fitted; choose one of: {', '.join(MODELS)}")
    fitted = None
    for name in model:
        if name == "type":
            continue
        if name not in MODEL_SETTINGS[kind]:
            if fitted is None:
                fitted = [p.name for p in model_parameters({"type": kind, **{k: v for k, v in model.items()
                                                                            if k in MODEL_SETTINGS[kind]}})]
            hint = f"; give a starting value with --init {name}=..." if name in fitted else ""
            raise InputError(f"--model {kind}: '{name}' is not a setting of the fit; allowed settings: "
                             f"{', '.join(MODEL_SETTINGS[kind])}{hint}")
    if kind == "cooktorrance":
        fresnel = model.get("fresnel", "conductor")
        if fresnel not in ("conductor", "dielectric", "schlick"):
            raise InputError(f"--model cooktorrance: fresnel '{fresnel}'; allowed: conductor, dielectric, schlick")
        if fresnel != "dielectric" and ("int_ior" in model or "ext_ior" in model):
            raise InputError("--model cooktorrance: int_ior/ext_ior only apply with fresnel=dielectric")
    return model


def parse_assignments(text, option: str = "--init") -> dict:
    """``"alpha=0.3,eta=0.2:0.9:1.1"`` (or a dict) -> ``{"alpha": 0.3, "eta": [0.2, 0.9, 1.1]}``.

    A value is one number (every channel) or three separated by ``:`` (R:G:B).
    """
    if text is None:
        return {}
    if isinstance(text, dict):
        return dict(text)
    out = {}
    for item in filter(None, (t.strip() for t in str(text).split(","))):
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise InputError(f"{option}: '{item}' is not name=value (e.g. alpha=0.3 or eta=0.2:0.9:1.1)")
        try:
            numbers = [float(v) for v in value.split(":")]
        except ValueError:
            raise InputError(f"{option}: '{item}': the value must be a number or R:G:B numbers") from None
        if len(numbers) not in (1, 3) or not all(math.isfinite(v) for v in numbers):
            raise InputError(f"{option}: '{item}': give one finite number or three (R:G:B)")
        out[name.strip()] = numbers[0] if len(numbers) == 1 else numbers
    return out


def parse_names(text, option: str = "--fix") -> list[str]:
    """``"alpha,eta"`` (or a list) -> ``["alpha", "eta"]``."""
    if text is None:
        return []
    items = text if isinstance(text, (list, tuple, set)) else str(text).split(",")
    return [t.strip() for t in items if t and t.strip()]


def _channels(value, parameter: Parameter) -> np.ndarray:
    v = np.atleast_1d(np.asarray(value, np.float64))
    if parameter.channels == 1 and v.size != 1:
        raise InputError(f"--init {parameter.name}: one number, not {v.size}")
    return np.repeat(v, 3) if parameter.channels == 3 and v.size == 1 else v


def check_options(parameters: list[Parameter], init: dict, fix: list[str]) -> dict:
    """Validate ``init`` and ``fix`` against the fitted parameters; returns the starting values (arrays).

    Unknown names are refused with the allowed ones listed; values outside a
    parameter's range are refused with the range.
    """
    names = [p.name for p in parameters]
    for option, given in (("--init", list(init)), ("--fix", list(fix))):
        for name in given:
            if name not in names:
                raise InputError(f"{option}: unknown parameter '{name}'; this model fits: {', '.join(names)}")
    for p in parameters:
        if p.transform in ("reflectivity", "edge_tint") and (p.name in fix) != (p.budget_of in fix):
            raise InputError(f"--fix: {p.name} and {p.budget_of} are fitted as one pair (F0 and edge tint); "
                             f"fix both or neither")
    if len(set(fix)) == len(names):
        raise InputError(f"--fix: every parameter ({', '.join(names)}) is fixed; leave at least one free")
    start = {}
    for p in parameters:
        value = _channels(init.get(p.name, p.default), p)
        if p.transform == "budget":
            other = start[p.budget_of]
            if np.any(value < 0) or np.any(value + other > 1):
                raise InputError(f"--init {p.name}: {value.tolist()} with {p.budget_of} {other.tolist()}: "
                                 f"allowed: {p.name} >= 0 and {p.name} + {p.budget_of} <= 1 per channel")
        elif p.transform == "unit":
            if np.any(value < 0) or np.any(value > 1):
                raise InputError(f"--init {p.name}: {value.tolist()}; allowed: values in [0, 1]")
        elif p.transform in ("reflectivity", "edge_tint"):
            if np.any(value < 0) or np.any(value > 1e4):
                raise InputError(f"--init {p.name}: {value.tolist()}; allowed: values in [0, 10000]")
        elif np.any(value <= p.low) or np.any(value >= p.high):
            raise InputError(f"--init {p.name}: {value.tolist()}; allowed: values in {p.allowed}")
        start[p.name] = value
    return start


def _arrange(parameters: list[Parameter], fix) -> list[Parameter]:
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
                                partner.meaning, budget_of=p.name)
            fixed = Parameter(p.name, p.channels, "unit", 0.0, 1.0, p.default, p.meaning)
            out[j], out[i] = fixed, swapped
    return out


# --------------------------------------------------------------------------- transforms (latent <-> value)

#: Latents are kept inside this logit range when the value sits on a bound (0 or 1).
_LOGIT_CLAMP = 8.0


def _logit(x):
    x = np.clip(np.asarray(x, np.float64), 1e-6, 1 - 1e-6)
    return np.clip(np.log(x / (1 - x)), -_LOGIT_CLAMP, _LOGIT_CLAMP)


#: The fitted F0 of a conductor stays below this: at F0 -> 1 eta grows without bound (4000 here, within
#: the plugin's 10^4); the brightest metal in the visible, silver, has F0 ~ 0.975.
F0_MAX = 0.999


def conductor_from_reflectivity(r, g):
    """``(eta, k)`` of a conductor from its normal-incidence reflectance ``r`` and edge tint ``g``, both in [0, 1).

    Gulbrandsen, *Artist Friendly Metallic Fresnel*, JCGT 2014:
    ``eta = g (1 - r)/(1 + r) + (1 - g)(1 + sqrt r)/(1 - sqrt r)`` and
    ``k = sqrt((r (eta + 1)^2 - (eta - 1)^2) / (1 - r))``, so that F(0) = r exactly.
    It covers every conductor with eta^2 + k^2 >= 1 (all metals) one to one
    (:func:`reflectivity_from_conductor` is its inverse). Fitting F0 and the
    tint instead of eta and k removes the plateau where a small eta gives
    F(0) ~ 1 whatever k, on which a fit from a distant start would stall.
    Works on NumPy and Dr.Jit arrays.
    """
    import drjit as dr

    if isinstance(r, (np.ndarray, float)):
        sqrt, safe_sqrt = np.sqrt, lambda x: np.sqrt(np.maximum(x, 0.0))
    else:
        sqrt, safe_sqrt = dr.sqrt, dr.safe_sqrt
    sqrt_r = sqrt(r)
    eta = g * (1 - r) / (1 + r) + (1 - g) * (1 + sqrt_r) / (1 - sqrt_r)
    k = safe_sqrt((r * (eta + 1) ** 2 - (eta - 1) ** 2) / (1 - r))
    return eta, k


def reflectivity_from_conductor(eta, k):
    """``(r, g)`` of :func:`conductor_from_reflectivity` for NumPy ``eta``, ``k`` (g clipped to [0, 1])."""
    eta, k = np.asarray(eta, np.float64), np.asarray(k, np.float64)
    r = ((eta - 1) ** 2 + k ** 2) / ((eta + 1) ** 2 + k ** 2)
    r = np.clip(r, 1e-6, 1 - 1e-6)
    low, high = (1 - r) / (1 + r), (1 + np.sqrt(r)) / (1 - np.sqrt(r))
    g = np.clip((high - eta) / (high - low), 0.0, 1.0)
    return r, g


def _to_latent(p: Parameter, value: np.ndarray, values: dict) -> np.ndarray:
    if p.transform in ("reflectivity", "edge_tint"):
        eta, k = (value, values[p.budget_of]) if p.transform == "reflectivity" else (values[p.budget_of], value)
        r, g = reflectivity_from_conductor(eta, k)
        return _logit(r / F0_MAX if p.transform == "reflectivity" else g)
    if p.transform == "log":
        lo, hi = math.log(p.low), math.log(p.high)
        return _logit((np.log(value) - lo) / (hi - lo))
    if p.transform == "unit":
        return _logit(value)
    room = 1.0 - values[p.budget_of]
    return _logit(np.where(room > 0, value / np.where(room > 0, room, 1.0), 0.0))


def _from_latent(p: Parameter, z, values: dict):
    """The parameter's value from its latent (Dr.Jit, differentiable; numpy alike)."""
    import drjit as dr

    s = dr.rcp(1.0 + dr.exp(-z))
    if p.transform == "log":
        lo, hi = math.log(p.low), math.log(p.high)
        return dr.exp(lo + (hi - lo) * s)
    if p.transform == "unit":
        return s
    return (1.0 - values[p.budget_of]) * s


# --------------------------------------------------------------------------- results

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
    optimizer: str = DEFAULT_OPTIMIZER
    history: list = field(default_factory=list, repr=False)

    def summary(self) -> str:
        """A few lines: the fitted parameters, the error, the verdict and the time."""
        values = ", ".join(f"{k}={_format_value(v)}" for k, v in self.parameters.items())
        verdict = (f"success (relative error {self.relative_error:.3g} <= {self.threshold:g})" if self.success
                   else f"NO FIT: relative error {self.relative_error:.3g} > {self.threshold:g}; "
                        f"the fitted {self.model} does not reproduce this target")
        lines = [f"{self.target} -> {self.model}: {values}"]
        if self.f0 is not None:
            lines.append(f"  F0 = {_format_value(self.f0)}")
        lines.append(f"  {self.metric} error {self.error:.4g}, {verdict}; "
                     f"{self.iterations} iterations{' (adam)' if self.optimizer == 'adam' else ''}, {self.seconds:.2f} s, {self.directions} direction pairs")
        return "\n".join(lines)

    def to_json(self) -> dict:
        return asdict(self)


def _format_value(v) -> str:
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
    """The model plugin loaded (active variant) at ``values``; :class:`InputError` naming ``--model``
    when the plugin refuses one of its settings (``phong:lobe=bad``, ``cooktorrance:int_ior=-1``)."""
    from mitsuba_shade.compare import lobes

    return lobes.BSDFSource(f"--model {_model_label(model)}", "json", model_spec(model, parameters, values)).load()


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
    import mitsuba as mi

    from mitsuba_shade.brdf import fresnel

    eta, k = (np.asarray(v, np.float64).ravel() for v in (eta, k))
    f = fresnel.conductor(mi.Float(1.0), mi.Float(eta.astype(np.float32)), mi.Float(k.astype(np.float32)))
    return [float(x) for x in np.asarray(f, np.float64).ravel()]


# --------------------------------------------------------------------------- the fit

def _label(target) -> str:
    import mitsuba as mi

    from mitsuba_shade.compare.lobes import describe

    if isinstance(target, mi.BSDF):
        return describe(target)
    return str(target)


def load_target(target):
    """A loaded target ``mi.BSDF`` from a BSDF, a dictionary, a ``TYPE:name=value`` spec,
    an XML/JSON spec file or a MERL ``.binary`` file."""
    import mitsuba as mi

    from mitsuba_shade.compare import lobes

    if isinstance(target, mi.BSDF):
        return target
    if isinstance(target, dict):
        return lobes.BSDFSource(target.get("type", "?"), "json", target).load()
    text = str(target)
    if text.lower().endswith(".binary"):
        path = Path(text)
        if not path.is_file():
            raise InputError(f"MERL file '{text}' {'is not a file' if path.exists() else 'does not exist'}")
        return lobes.BSDFSource(text, "json", {"type": "merl", "filename": str(path)}).load()
    return lobes.read_bsdf_argument(text).load()


def _check_variant():
    import drjit as dr
    import mitsuba as mi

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


def fit(target, model="cooktorrance", init=None, fix=None, metric: str = DEFAULT_METRIC,
        iterations: int | None = None, threshold: float = SUCCESS_THRESHOLD, grid=GRID,
        target_label: str | None = None, optimizer: str = DEFAULT_OPTIMIZER,
        learning_rate: float = DEFAULT_LEARNING_RATE) -> FitResult:
    """Fit ``model`` to ``target`` (see the module docstring for the method).

    Parameters
    ----------
    target : a loaded ``mi.BSDF``, a ``mi.load_dict`` dict, a ``TYPE:name=value``
        spec, a spec file or a MERL ``.binary`` path
    model : ``"phong"``, ``"cooktorrance"``, ``"cooktorrance:fresnel=schlick"`` or a dict
        (settings only, :data:`MODEL_SETTINGS`)
    init : ``{name: value or [r, g, b]}`` or ``"name=value,..."``: starting values
        (default: :class:`Parameter`'s ``default``, a deliberately generic start)
    fix : names (list or ``"a,b"``) held at their starting values
    metric : one of :data:`METRICS`
    iterations : the most optimiser iterations (Levenberg-Marquardt: one Jacobian, one or more
        trial steps each; Adam: one gradient and one step each); default
        :data:`DEFAULT_ITERATIONS_BY_OPTIMIZER`
    threshold : the relative error at or below which the fit counts as a success
    optimizer : ``"lm"`` (Levenberg-Marquardt, forward-mode Jacobians) or ``"adam"``
        (reverse-mode gradient, ``mi.ad.Adam``), see the module docstring
    learning_rate : Adam's step size in latent units (ignored by ``lm``)

    Every option is checked, with a message naming what is allowed, before
    the target is evaluated.
    """
    check_optimizer(optimizer, learning_rate)
    if iterations is None:
        iterations = DEFAULT_ITERATIONS_BY_OPTIMIZER[optimizer]
    if isinstance(iterations, bool) or not isinstance(iterations, int) or not 0 <= iterations <= MAX_ITERATIONS:
        raise InputError(f"--iterations {iterations!r}: an integer from 0 to {MAX_ITERATIONS}")
    if not (isinstance(threshold, (int, float)) and math.isfinite(threshold) and threshold > 0):
        raise InputError(f"threshold {threshold!r}: must be a positive number")
    t0 = time.perf_counter()
    problem = prepare(target, model, init, fix, metric, grid, target_label)
    if optimizer == "adam":
        latent, current, history, done = adam(problem, iterations, learning_rate)
    else:
        latent, current, history, done = levenberg_marquardt(problem, iterations)
    fitted = problem.values(latent)
    seconds = time.perf_counter() - t0
    error = math.sqrt(current)
    relative = error / problem.target_norm
    spec = model_spec(problem.model, problem.parameters, {k: np.atleast_1d(v) for k, v in fitted.items()})
    f0 = conductor_f0(fitted["eta"], fitted["k"]) if "eta" in fitted else None
    return FitResult(target=problem.label, model=_model_label(problem.model), metric=problem.metric,
                     parameters=fitted, initial=problem.initial, fixed=sorted(set(problem.fix)), error=error,
                     relative_error=relative, threshold=float(threshold), success=bool(relative <= threshold),
                     iterations=done, seconds=seconds, directions=problem.directions, spec=spec,
                     xml=xml_snippet(spec), f0=f0, optimizer=optimizer, history=history)


def check_optimizer(optimizer, learning_rate=DEFAULT_LEARNING_RATE) -> None:
    """Refuse an unknown optimiser or a learning rate that is not a positive finite number."""
    if optimizer not in OPTIMIZERS:
        raise InputError(f"--optimizer '{optimizer}'; choose one of: {', '.join(OPTIMIZERS)}")
    if (isinstance(learning_rate, bool) or not isinstance(learning_rate, (int, float))
            or not math.isfinite(learning_rate) or not 0 < learning_rate <= 10):
        raise InputError(f"--learning-rate {learning_rate!r}: a number in (0, 10] (latent units)")


def adam(problem: FitProblem, iterations: int, learning_rate: float = DEFAULT_LEARNING_RATE):
    """Minimise ``problem.loss`` by ``mi.ad.Adam`` on reverse-mode gradients; returns as
    :func:`levenberg_marquardt` ``(latents, E^2, history of E, iterations)``.

    Each iteration evaluates ``E^2`` at the optimiser's latents, ``dr.backward``
    propagates it to them, ``opt.step()`` moves them, and they are clipped to
    the latent range. Adam is not monotone: the latents returned are those of
    the lowest ``E^2`` evaluated (the final ones included); ``history`` holds
    ``E`` at each iteration's latents.
    """
    import drjit as dr
    import mitsuba as mi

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
            opt[key] = dr.clip(opt[key], -_LOGIT_CLAMP, _LOGIT_CLAMP)
    final = np.array([float(opt[key][0]) for key in keys])
    final_value = problem.squared(final)
    if math.isfinite(final_value) and final_value < best:
        best, best_latent = final_value, final
    return best_latent, best, history, done


def levenberg_marquardt(problem: FitProblem, iterations: int):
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
            trial = np.clip(latent + step, -_LOGIT_CLAMP, _LOGIT_CLAMP)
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


def prepare(target, model="cooktorrance", init=None, fix=None, metric: str = DEFAULT_METRIC, grid=GRID,
            target_label: str | None = None) -> FitProblem:
    """Check the options, evaluate the target, load the model: a :class:`FitProblem` (arguments as :func:`fit`)."""
    import drjit as dr
    import mitsuba as mi

    from mitsuba_shade.compare import bsdf_checks as bc

    model = parse_model(model)
    parameters = model_parameters(model)
    init, fix = parse_assignments(init, "--init"), parse_names(fix, "--fix")
    if metric not in METRICS:
        raise InputError(f"--metric '{metric}'; choose one of: {', '.join(METRICS)}")
    start = check_options(parameters, init, fix)
    parameters = _arrange(parameters, fix)
    _check_variant()

    target_bsdf = load_target(target)
    label = target_label or (target if isinstance(target, str) else _label(target_bsdf))
    pairs = directions(grid)
    target_eval = bc.evaluate(target_bsdf, pairs.wi, pairs.wo)["eval"]
    if target_eval.shape[1] != 3:
        target_eval = np.repeat(target_eval[:, :1], 3, axis=1)
    if not np.all(np.isfinite(target_eval)):
        raise InputError(f"target '{label}' evaluates to NaN or Inf at some directions; it cannot be fitted")
    negative = int(np.any(target_eval < 0, axis=1).sum())
    if negative:  # no model is negative: the fit would only report a residual of about 1
        raise InputError(f"target '{label}' evaluates to negative values at {negative:,} of the {len(pairs):,} "
                         "direction pairs; a BRDF is non-negative")
    target_m = metric_values(target_eval, pairs.wo, metric)
    total_weight = float(np.sum(pairs.weight)) * 3
    target_norm = math.sqrt(float(np.sum(pairs.weight[:, None] * target_m ** 2)) / total_weight)
    if target_norm == 0:
        raise InputError(f"target '{label}' is zero at every direction below {MAX_THETA_DEG:g} degrees; "
                         "nothing to fit")

    # The model plugin, loaded once at the starting values; the free parameters' latents.
    bsdf = load_model(model, parameters, start)
    params = mi.traverse(bsdf)
    free = [p for p in parameters if p.name not in fix]
    latent = np.concatenate([_to_latent(p, start[p.name], start) for p in free]) if free else np.zeros(0)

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
                sigmoid = lambda z: dr.rcp(1.0 + dr.exp(-z))  # noqa: E731
                values[p.name], values[p.budget_of] = conductor_from_reflectivity(
                    F0_MAX * sigmoid(latents[p.name]), sigmoid(latents[p.budget_of]))
            elif p.transform != "edge_tint":
                values[p.name] = _from_latent(p, latents[p.name], values)
        for p in parameters:
            params[f"{p.name}.value"] = values[p.name]
        params.update()
        value = bsdf.eval(ctx, si, wo)
        r = sqrt_w * (_metric_dr(value, cos_o, metric) - target_dr)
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


def _model_label(model: dict) -> str:
    settings = ",".join(f"{k}={v}" for k, v in model.items() if k != "type")
    return f"{model['type']}:{settings}" if settings else model["type"]


def _flatten(color) -> np.ndarray:
    """A Color3f of width n -> (3 n,) float64."""
    return np.asarray(color, np.float64).reshape(-1)


def _sum_squares(r) -> float:
    return float(np.sum(np.asarray(r, np.float64) ** 2))


def fitted_bsdf(result: FitResult):
    """The fitted model, loaded in the active variant."""
    import mitsuba as mi

    return mi.load_dict(result.spec)


# --------------------------------------------------------------------------- many targets, reports, the table

#: Views of the lobe comparison in a report (compare.lobes.VIEWS), and its incident angles.
REPORT_VIEWS = ("polar", "slice", "albedo", "sphere")
REPORT_THETAS = (0, 30, 60, 80)


@dataclass
class Target:
    """One target: ``text`` as given (or the file), ``name`` a file-name-safe label for its report files."""

    text: str
    name: str
    merl: bool = False

    def source(self):
        """What :func:`load_target` takes: the MERL path or the spec text."""
        return self.text


def _safe_name(text: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_.=" else "_" for c in text)
    return keep.strip("._") or "target"


def expand_targets(items, check_files: bool = True) -> list[Target]:
    """Command-line targets -> :class:`Target` list, each checked without Mitsuba.

    An item is a MERL ``.binary`` file, a folder (its ``*.binary`` files,
    sorted; none is an error), a ``TYPE:name=value,...`` spec or an XML/JSON
    spec file. Report names are the file stems or the spec made file-safe;
    two targets with one name are refused. With ``check_files`` each MERL
    file is read and checked (:func:`mitsuba_shade.merl.read`: size,
    dimensions, truncation, NaN/Inf, no data) before any fit starts, about
    0.1 s per file, so a bad file in a folder stops the run before any work.
    """
    from mitsuba_shade.spec import looks_like_spec, read_bsdf_argument, shown

    targets = []
    for item in items:
        path = Path(item)
        if looks_like_spec(str(item)):  # TYPE:...: decided on the text, before any file-system call
            read_bsdf_argument(str(item))
            targets.append(Target(str(item), _safe_name(str(item))))
            continue
        try:
            is_dir = path.is_dir()
        except (OSError, ValueError) as exc:  # a name too long for the OS, a NUL in it
            raise InputError(f"target '{shown(item)}': {getattr(exc, 'strerror', None) or exc}") from None
        if is_dir:
            found = sorted(path.glob("*.binary"))
            if not found:
                raise InputError(f"folder '{item}' holds no MERL .binary file")
            targets += [Target(str(p), p.stem, True) for p in found]
        elif str(item).lower().endswith(".binary"):
            if not path.is_file():
                raise InputError(f"MERL file '{item}' {'is not a file' if path.exists() else 'does not exist'}")
            targets.append(Target(str(path), path.stem, True))
        else:
            source = read_bsdf_argument(str(item))
            targets.append(Target(str(item), path.stem if source.kind != "spec" else _safe_name(str(item))))
    if not targets:
        raise InputError("no target to fit")
    if check_files and any(t.merl for t in targets):
        from mitsuba_shade import merl

        for t in targets:
            if t.merl:
                merl.read(t.text)
    names = [t.name for t in targets]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise InputError(f"two targets share the report name '{dupes[0]}'; give each target once")
    return targets


def report_paths(out_dir, name: str) -> dict:
    """The files a report of target ``name`` writes into ``out_dir``."""
    out_dir = Path(out_dir)
    return {"lobes": out_dir / f"{name}.lobes.png", "metrics": out_dir / f"{name}.lobes.metrics.json",
            "xml": out_dir / f"{name}.xml", "json": out_dir / f"{name}.json"}


def check_report_outputs(out_dir, names, force: bool = False) -> None:
    """Refuse, before any work, a report folder that cannot be written or existing files without ``force``."""
    from mitsuba_shade import io

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"report folder '{out_dir}' is a file; give a folder (-o REPORT_DIR)")
    io.check_output_folder(out_dir, f"report folder '{out_dir}'")
    if not force:
        for name in names:
            clash = next((p for p in report_paths(out_dir, name).values() if p.exists()), None)
            if clash is not None:
                raise InputError(f"'{clash}' exists (from an earlier fit); pass --force to overwrite it, "
                                 "or choose another -o folder")


def write_report(result: FitResult, target, out_dir, name: str, force: bool = False) -> dict:
    """The lobe comparison of fit against target (:mod:`compare.lobes`' views and metric),
    the ``<bsdf>`` snippet and the result as JSON, into ``out_dir``; returns the paths."""
    from mitsuba_shade import io
    from mitsuba_shade.compare import lobes

    paths = report_paths(out_dir, name)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    target_bsdf = load_target(target)
    values = ", ".join(f"{k}={_format_value(v)}" for k, v in result.parameters.items())
    bsdfs = {f"target: {result.target}": target_bsdf, f"fit: {result.model}({values})": fitted_bsdf(result)}
    verdict = "success" if result.success else "no fit"
    title = (f"{result.model} fitted to {result.target}: {result.metric} error {result.error:.3g}, "
             f"relative {result.relative_error:.3g} ({verdict})")
    lobes.compare(bsdfs, paths["lobes"], REPORT_VIEWS, REPORT_THETAS, title=title, force=force, name=name)
    with io.atomic_output(paths["xml"], force) as tmp:
        tmp.write_text(f"<!-- {result.model} fitted to {result.target} ({result.metric} error "
                       f"{result.error:.4g}, relative {result.relative_error:.3g}) -->\n{result.xml}\n")
    with io.atomic_output(paths["json"], force) as tmp:
        tmp.write_text(io.json_text(result.to_json()))
    return paths


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is Ctrl-C: a ``KeyboardInterrupt``, or an error whose cause or context chain holds one
    (Dr.Jit raises ``RuntimeError: drjit.custom(<_RenderOp>) ...`` from a render that was interrupted)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def fit_job(job: dict) -> dict:
    """Fit one target described by plain data (for local processes and Dask workers): returns :meth:`FitResult.to_json`.

    ``job``: ``variant``, ``target`` (spec text or MERL path), ``name`` and the
    keyword arguments of :func:`fit` (``model``, ``init``, ``fix``, ``metric``,
    ``iterations``, ``threshold``). It imports ``mitsuba_shade`` first (LLVM
    is chosen before Dr.Jit loads) and sets the variant itself.
    """
    import mitsuba_shade

    mitsuba_shade.set_variant(job["variant"])
    keys = ("model", "init", "fix", "metric", "iterations", "threshold", "optimizer", "learning_rate")
    result = fit(job["target"], target_label=job.get("label"), **{k: job[k] for k in keys if k in job})
    return result.to_json()


def result_from_json(data: dict) -> FitResult:
    return FitResult(**data)


def fit_many(targets: list[Target], variant: str = "llvm_ad_rgb", workers: int | None = None,
             scheduler: str | None = None, progress=None, on_result=None, **options) -> list[FitResult]:
    """Fit every target (in-process, ``workers`` local processes or a Dask cluster); results in the targets' order.

    ``on_result(index, result)``, if given, is called with each :class:`FitResult` as soon as its fit
    finishes (``index`` into ``targets``), so that a caller can write it before the others end: Ctrl-C
    (``KeyboardInterrupt`` from here) then loses only the fits still running.

    ``options``: :func:`fit`'s ``model``, ``init``, ``fix``, ``metric``,
    ``iterations``, ``threshold``, ``optimizer``, ``learning_rate``; they are checked
    once here, before any job starts.
    """
    from mitsuba_shade.compare import parallel

    if workers is not None and scheduler is not None:
        raise InputError("--workers and --scheduler exclude each other: local processes or a Dask cluster")
    model = parse_model(options.get("model", "cooktorrance"))
    check_optimizer(options.get("optimizer", DEFAULT_OPTIMIZER), options.get("learning_rate", DEFAULT_LEARNING_RATE))
    parameters = model_parameters(model)
    start = check_options(parameters, parse_assignments(options.get("init")), parse_names(options.get("fix")))
    import mitsuba as mi

    if mi.variant() is not None:  # the model's settings, checked once here rather than in every job
        load_model(model, parameters, start)
        for target in targets:  # and each spec target loads (its file was read by expand_targets), before any fit
            if not target.merl:
                load_target(target.source())
    jobs = [{"variant": variant, "target": t.source(), "label": t.text, **options} for t in targets]
    results = [None] * len(jobs)

    def finished(i, row):
        results[i] = result_from_json(row)
        if on_result is not None:
            on_result(i, results[i])

    parallel.run_jobs(fit_job, jobs, workers, scheduler, progress, on_result=finished)  # connects (or refuses) first
    return results


def format_table(results: list[FitResult]) -> str:
    """One aligned text table of results: target, model, metric, error, relative error, verdict, time, parameters."""
    header = ("target", "model", "metric", "error", "relative", "result", "time (s)", "parameters")
    lines = [header]
    for r in results:
        params = ", ".join(f"{k}={_format_value(v)}" for k, v in r.parameters.items())
        lines.append((r.target, r.model, r.metric, f"{r.error:.4g}", f"{r.relative_error:.3g}",
                      "fit" if r.success else "NO FIT", f"{r.seconds:.2f}", params))
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in lines)
