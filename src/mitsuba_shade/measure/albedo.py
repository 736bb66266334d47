"""Directional albedo ``a(wi) = integral f(wi, wo) cos(theta_o) dwo`` over the upper hemisphere: one API.

:func:`albedo` computes it three ways (``method=``), each with its error
stated; the rasterizer's ambient term, the checks of ``verify``, the
``lobes`` albedo view and ``merl info`` all call it.

``"quadrature"`` (default)
    The product rule of :func:`~mitsuba_shade.measure.quadrature.hemisphere_quadrature`
    (Gauss-Legendre in ``cos(theta_o)``, trapezoid in ``phi_o``) applied to
    ``eval``: deterministic, independent of the BSDF's sampler, and the only
    method for a plain function (a MERL table). Error: exact up to float32
    ``eval`` noise (~1e-7 relative) for a Lambertian lobe (a polynomial in
    ``mu``); with the default 64 x 128 nodes under 1e-3 relative for lobes
    as broad as GGX/Beckmann alpha >= 0.1 or phong exponent <= 100 (checked
    in ``tests/test_measure.py`` against ``mc``); a lobe much sharper than
    that (alpha < 0.05) falls between the nodes and needs more of them, and a
    delta lobe is invisible to it (0).
``"qmc"``
    The mean sampled weight (``sample``'s ``f cos / pdf``) over the first
    ``samples`` points of the Halton sequence (bases 2, 3 for the 2D sample,
    5 for the lobe choice), the same points for every ``wi``: error falls
    about as 1/samples. Measured against 2^18 random samples (phong exponent
    3 to 300, roughplastic, roughconductor alpha 0.1 and 0.5, cooktorrance
    GGX): 4096 points err by at most 0.2% (mean 0.05%). Trusts the sampler
    (which chi-square checks) and counts delta lobes. No error estimate is
    returned. :func:`albedo_device` is this method left on the device,
    differentiable (the rasterizer's ambient table).
``"mc"``
    Monte Carlo with ``samples`` seeded uniform random numbers, returned with
    its standard error (one sigma, per channel): ``strategy="bsdf"`` averages
    the sampled weights (low variance), ``strategy="uniform"`` averages
    ``eval * 2 pi`` over uniform hemisphere directions (independent of the
    sampler; noisier for sharp lobes, blind to delta lobes).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.measure.quadrature import direction, fcos, hemisphere_quadrature, interaction

METHODS = ("quadrature", "qmc", "mc")
STRATEGIES = ("bsdf", "uniform")
#: Default nodes (cos theta_o x phi_o) of the quadrature, points of the QMC and samples of the MC method.
QUADRATURE_NODES = (64, 128)
QMC_SAMPLES = 4096
MC_SAMPLES = 1_000_000


class Albedo(NamedTuple):
    """``value``: (c,) float64 for one incident angle, (k, c) for k of them; ``error``: the ``mc``
    method's standard error in the same shape, ``None`` for the deterministic methods."""

    value: np.ndarray
    error: np.ndarray | None


def albedo(bsdf, theta_i, method: str = "quadrature", *, nodes=QUADRATURE_NODES, samples: int | None = None,
           seed: int = 0, phi_i: float = 0.0, strategy: str = "bsdf", ctx=None, time: float = 0.0) -> Albedo:
    """Directional albedo of ``bsdf`` at incident polar angle(s) ``theta_i`` (radians, azimuth ``phi_i``).

    Parameters
    ----------
    bsdf : a loaded ``mi.BSDF``, or (``method="quadrature"`` only) a function
        ``fcos(wi (n, 3) float64, wo (n, 3) float64) -> (n, c)`` giving ``f cos(theta_o)``
    theta_i : float or (k,) sequence, radians in [0, pi/2)
    method : ``"quadrature"``, ``"qmc"`` or ``"mc"`` (the module docstring states each one's error)
    nodes : (n_mu, n_phi) of the quadrature
    samples : points of ``qmc`` (default 4096) or samples of ``mc`` (default 1,000,000)
    seed, strategy : the ``mc`` method's random numbers and sampling (``"bsdf"`` or ``"uniform"``)
    ctx : the BSDFContext (default: all components)
    time : the interaction's time (time-varying BSDFs)

    Returns :class:`Albedo` ``(value, error)``.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got '{method}'")
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {', '.join(STRATEGIES)}, got '{strategy}'")
    single = np.ndim(theta_i) == 0
    thetas = np.atleast_1d(np.asarray(theta_i, dtype=np.float64))
    if not (np.all(np.isfinite(thetas)) and np.all(thetas >= 0) and np.all(thetas < math.pi / 2)):
        raise ValueError(f"theta_i must be in [0, pi/2) radians, got {thetas.tolist()}")
    is_bsdf = isinstance(bsdf, mi.BSDF)
    if not is_bsdf and method != "quadrature":
        raise ValueError(f"method '{method}' samples the BSDF: give a loaded mi.BSDF, or use 'quadrature'")
    ctx = ctx or mi.BSDFContext()
    errors = None
    if method == "quadrature":
        wo, _, weight = hemisphere_quadrature(*nodes)
        rows = []
        for theta in thetas:
            wi = direction(theta, phi_i)
            values = fcos(bsdf, wi, wo, ctx) if is_bsdf else np.asarray(bsdf(np.broadcast_to(wi, wo.shape), wo))
            rows.append((np.asarray(values, np.float64).reshape(len(wo), -1) * weight[:, None]).sum(axis=0))
        values = np.array(rows)
    elif method == "qmc":
        mu = mi.Float(np.cos(thetas).astype(np.float32))
        sums = albedo_device(bsdf, mu, QMC_SAMPLES if samples is None else samples, time, phi_i, ctx)
        dr.eval(sums)
        values = np.stack([np.asarray(c, dtype=np.float64) for c in sums], axis=-1).reshape(len(thetas), -1)
    else:
        values, errors = _monte_carlo(bsdf, thetas, MC_SAMPLES if samples is None else samples, seed, phi_i,
                                      strategy, ctx)
    if single:
        return Albedo(values[0], None if errors is None else errors[0])
    return Albedo(values, errors)


def _monte_carlo(bsdf, thetas, n: int, seed: int, phi_i: float, strategy: str, ctx):
    rng = np.random.default_rng(seed)
    s = rng.random((n, 3), dtype=np.float32)
    s1, s2 = mi.Float(s[:, 0]), mi.Point2f(np.ascontiguousarray(s[:, 1:].T))
    means, errors = [], []
    for theta in thetas:
        wi = direction(theta, phi_i).astype(np.float32)
        if strategy == "bsdf":
            si = interaction(mi.Vector3f(*map(float, wi)), n)
            _, weight = bsdf.sample(ctx, si, s1, s2)
            values = np.array(weight, dtype=np.float64)
            values = values.T if values.ndim == 2 else values.reshape(-1, 1)
        else:
            wo = np.array(mi.warp.square_to_uniform_hemisphere(s2), dtype=np.float32).T
            values = fcos(bsdf, wi, wo, ctx) * (2 * np.pi)
        means.append(values.mean(axis=0))
        errors.append(values.std(axis=0) / np.sqrt(n))
    return np.array(means), np.array(errors)


def albedo_device(bsdf, mu, samples: int = QMC_SAMPLES, time: float = 0.0, phi_i: float = 0.0, ctx=None) -> list:
    """The ``qmc`` albedo at each ``cos(theta_i)`` of ``mu`` (mi.Float, width k) as three mi.Float columns
    of width k, left on the device.

    Differentiable: the BSDF's sampled weights carry the gradients of its
    parameters (the sampled directions are held fixed: the derivative of the
    estimate, not of the sampling). ``mu`` is kept at least 1e-4 (``wi``
    strictly above the horizon).
    """
    points = halton_points(samples)
    size = dr.width(mu)
    index = dr.arange(mi.UInt32, size * samples)
    row, k = index // samples, index % samples
    mu = dr.maximum(dr.gather(mi.Float, mu, row), 1e-4)
    sin_theta = dr.safe_sqrt(1 - mu * mu)
    si = interaction(mi.Vector3f(sin_theta * math.cos(phi_i), sin_theta * math.sin(phi_i), mu), size * samples,
                     time)
    sample1 = dr.gather(mi.Float, points[2], k)
    sample2 = mi.Point2f(dr.gather(mi.Float, points[0], k), dr.gather(mi.Float, points[1], k))
    _, weight = bsdf.sample(ctx or mi.BSDFContext(), si, sample1, sample2)
    weight = mi.Color3f(weight)
    # One kernel for the three channels: each block sum evaluates its input, so without this the BSDF's
    # sampling kernel ran once per channel (three times the work, 20 ms of the raster command's start-up).
    dr.eval(weight)
    return [dr.block_sum(weight[c], samples) * (1.0 / samples) for c in range(3)]


def radical_inverse(k: np.ndarray, base: int) -> np.ndarray:
    """The van der Corput radical inverse of the integers ``k`` in ``base`` (the Halton sequence's coordinate)."""
    k = np.asarray(k).astype(np.int64).copy()
    result, scale = np.zeros(k.shape), 1.0 / base
    while np.any(k > 0):
        result += (k % base) * scale
        k //= base
        scale /= base
    return result


#: samples -> the Halton points as host arrays: the same for every BSDF, computed once (1.4 ms
#: each time otherwise, 30 ms of a raster start-up with 21 materials).
_HALTON: dict = {}


def halton_points(samples: int):
    """The first ``samples`` Halton points in bases 2, 3, 5 as three mi.Float (index 0 skipped: it is the origin)."""
    if samples not in _HALTON:
        k = np.arange(1, samples + 1)
        _HALTON[samples] = [np.minimum(radical_inverse(k, base), 1 - 2 ** -24).astype(np.float32) for base in (2, 3, 5)]
    return [mi.Float(column) for column in _HALTON[samples]]
