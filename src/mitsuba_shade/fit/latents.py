r"""Latents: the unconstrained numbers an optimiser moves, and the parameter values they map to.

Each model parameter is a smooth function of its own latent that cannot
leave the range the plugin accepts (the declared ``Fit`` mapping,
:class:`mitsuba_shade.fit.parameters.Parameter`):

* ``log`` (``alpha``, ``exponent``, a specular multiplier): log-scale
  between bounds, ``p = exp(log lo + (log hi - log lo) sigmoid(z))`` (a
  log-parameterisation that cannot overflow);
* ``unit`` (a reflectance in [0, 1]: ``f0``, ``diffuse_reflectance``): ``p = sigmoid(z)``;
* ``budget`` (``phong``'s ``specular_reflectance``): ``p = (1 - partner) sigmoid(z)``,
  which keeps ``diffuse + specular <= 1`` (the plugin's energy check) whatever
  the latents;
* ``reflectivity`` / ``edge_tint`` (a conductor's ``eta`` and ``k``, per channel):
  through its normal-incidence reflectance F0 = 0.999 sigmoid(z1) and edge tint
  g = sigmoid(z2) (:func:`conductor_from_reflectivity`, Gulbrandsen 2014): F0 is
  what the data determine best, and in (eta, k) a fit from a distant start can
  stall on the plateau of small eta where F(0) ~ 1 whatever k.

Latents are kept within [-:data:`LATENT_BOUND`, :data:`LATENT_BOUND`], where the
sigmoid's slope (3e-4) is still far above float32 rounding: a latent pushed
further would lose its gradient for good.
"""

from __future__ import annotations

import math

import drjit as dr
import numpy as np

from mitsuba_shade.fit.parameters import Parameter

#: Latents are kept inside this logit range (also when the value sits on a bound, 0 or 1).
LATENT_BOUND = 8.0
#: The fitted F0 of a conductor stays below this: at F0 -> 1 eta grows without bound (4000 here, within
#: the plugin's 10^4); the brightest metal in the visible, silver, has F0 ~ 0.975.
F0_MAX = 0.999


def logit(x):
    """The latent of a value in [0, 1] (NumPy), clipped to the latent range."""
    x = np.clip(np.asarray(x, np.float64), 1e-6, 1 - 1e-6)
    return np.clip(np.log(x / (1 - x)), -LATENT_BOUND, LATENT_BOUND)


def sigmoid(z):
    """``1 / (1 + exp(-z))`` on Dr.Jit arrays (differentiable)."""
    return dr.rcp(1.0 + dr.exp(-z))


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


def to_latent(p: Parameter, value: np.ndarray, values: dict) -> np.ndarray:
    """The latent of value ``value`` of ``p`` (NumPy); ``values``: the starting values of its partners."""
    if p.transform in ("reflectivity", "edge_tint"):
        eta, k = (value, values[p.budget_of]) if p.transform == "reflectivity" else (values[p.budget_of], value)
        r, g = reflectivity_from_conductor(eta, k)
        return logit(r / F0_MAX if p.transform == "reflectivity" else g)
    if p.transform == "log":
        lo, hi = math.log(p.low), math.log(p.high)
        return logit((np.log(value) - lo) / (hi - lo))
    if p.transform == "unit":
        return logit(value)
    room = 1.0 - values[p.budget_of]
    return logit(np.where(room > 0, value / np.where(room > 0, room, 1.0), 0.0))


def from_latent(p: Parameter, z, values: dict):
    """The parameter's value from its latent (Dr.Jit, differentiable); ``values``: the partners computed before it.

    The conductor pair is mapped together, by :func:`conductor_from_reflectivity`.
    """
    s = sigmoid(z)
    if p.transform == "log":
        lo, hi = math.log(p.low), math.log(p.high)
        return dr.exp(lo + (hi - lo) * s)
    if p.transform == "unit":
        return s
    return (1.0 - values[p.budget_of]) * s
