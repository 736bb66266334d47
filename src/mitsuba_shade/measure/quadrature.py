"""Directions on the hemisphere, the product quadrature rule, and ``eval`` on NumPy direction arrays."""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.errors import InputError

#: Gauss-Legendre nodes in cos(theta_o) and uniform nodes in phi_o of :func:`hemisphere_quadrature` (the metric's).
QUADRATURE_MU, QUADRATURE_PHI = 128, 256


def direction(theta, phi=0.0) -> np.ndarray:
    """Unit vector(s) (..., 3) float64 at polar angle ``theta`` (from +z) and azimuth ``phi``, radians."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, np.float64), np.asarray(phi, np.float64))
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)


def incident(theta_i_deg: float, phi_i_deg: float = 0.0) -> np.ndarray:
    """``wi`` (3,) float64 at ``theta_i_deg`` in [0, 90) degrees and azimuth ``phi_i_deg``; InputError otherwise."""
    if not (math.isfinite(theta_i_deg) and 0 <= theta_i_deg < 90):
        raise InputError(f"incident angle {theta_i_deg} must be in [0, 90) degrees")
    if not math.isfinite(phi_i_deg):
        raise InputError(f"incident azimuth {phi_i_deg} must be a finite number of degrees")
    return direction(math.radians(theta_i_deg), math.radians(phi_i_deg))


def hemisphere_quadrature(n_mu: int = QUADRATURE_MU, n_phi: int = QUADRATURE_PHI):
    """Nodes and weights of a fixed product rule on the upper hemisphere.

    ``integral g(wo) dwo = integral_0^1 dmu integral_0^2pi dphi g``: Gauss-Legendre
    in ``mu = cos(theta_o)`` (``n_mu`` nodes, none at the horizon; exact for
    polynomials in ``mu`` of degree < ``2 n_mu``) times the periodic
    trapezoid rule in ``phi`` (``n_phi`` nodes, exact for trigonometric
    polynomials of degree < ``n_phi``). Returns ``(wo (n, 3), mu (n,),
    weight (n,))`` float64 with ``sum(weight) = 2 pi``.
    """
    x, w = np.polynomial.legendre.leggauss(n_mu)
    mu, w_mu = 0.5 * (x + 1), 0.5 * w
    phi = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    mu_grid, phi_grid = np.meshgrid(mu, phi, indexing="ij")
    sin_theta = np.sqrt(np.maximum(0.0, 1 - mu_grid ** 2))
    wo = np.stack([sin_theta * np.cos(phi_grid), sin_theta * np.sin(phi_grid), mu_grid], axis=-1).reshape(-1, 3)
    weight = np.repeat(w_mu, n_phi) * (2 * np.pi / n_phi)
    return wo, mu_grid.ravel(), weight


def interaction(wi, width: int, time: float = 0.0):
    """A SurfaceInteraction3f of ``width`` lanes in the local frame (uv = (0.5, 0.5)) with ``wi`` (Vector3f)."""
    si = dr.zeros(mi.SurfaceInteraction3f, width)
    si.wi = wi
    si.uv = mi.Point2f(0.5, 0.5)
    si.time = dr.opaque(mi.Float, float(time))  # opaque: another time reuses the compiled kernel
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(550.0)
    return si


def _spectrum(value) -> np.ndarray:
    array = np.array(value, dtype=np.float64)
    return array.T if array.ndim == 2 else array.reshape(-1, 1)


def fcos(bsdf, wi, wo, ctx=None) -> np.ndarray:
    """``f cos(theta_o)`` (Mitsuba's ``eval``) of a loaded BSDF on direction pairs.

    Parameters
    ----------
    wi : (n, 3) or (3,) float array (one ``wi`` is broadcast), local frame
    wo : (n, 3) float array

    Returns (n, c) float64, one column per channel. In scalar variants this
    loops over the pairs in Python (keep ``n`` small).
    """
    ctx = ctx or mi.BSDFContext()
    wo = np.asarray(wo, np.float32).reshape(-1, 3)
    wi = np.ascontiguousarray(np.broadcast_to(np.asarray(wi, np.float32), wo.shape))
    if not dr.is_jit_v(mi.Float):
        rows = []
        for a, b in zip(wi, wo):
            si = interaction(mi.Vector3f(*map(float, a)), 1)
            rows.append(np.atleast_1d(np.array(bsdf.eval(ctx, si, mi.Vector3f(*map(float, b))), np.float64)))
        return np.array(rows).reshape(len(wo), -1)
    si = interaction(mi.Vector3f(np.ascontiguousarray(wi.T)), len(wo))
    return _spectrum(bsdf.eval(ctx, si, mi.Vector3f(np.ascontiguousarray(wo.T))))
