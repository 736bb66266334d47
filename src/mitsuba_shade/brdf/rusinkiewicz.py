r"""Rusinkiewicz (1998) half/difference angles, both ways, as Dr.Jit and NumPy twins.

For a pair ``(wi, wo)`` in the local frame (z = normal) the half vector is
``h = normalize(wi + wo)``, with polar angle ``theta_h`` and azimuth
``phi_h``; the difference vector ``d`` is ``wi`` seen from the frame of ``h``:

.. math::

    d = R_y(-\theta_h)\, R_z(-\phi_h)\, \omega_i, \qquad
    \theta_d = \operatorname{acos} d_z, \qquad \phi_d = \operatorname{atan2}(d_y, d_x),

``phi_d`` folded into ``[0, pi)`` (swapping ``wi`` and ``wo`` adds ``pi``).
The inverse (:func:`directions`) rotates ``d`` by ``R_z(phi_h) R_y(theta_h)``
into the shading frame to get ``wi`` and reflects it about ``h`` to get
``wo``.

Each function has a twin: :func:`half_diff_angles` / :func:`directions` on
the active variant's types (``mi.Vector3f``, ``mi.Float``; scalar and JIT),
:func:`half_diff_angles_numpy` / :func:`directions_numpy` on NumPy float64
arrays (statistics of a table, lobe slices), and ``tests/test_measure.py``
checks that the twins agree. Mitsuba types are looked up at call time, as in
the rest of :mod:`mitsuba_shade.brdf`.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np


def theta_h_of(h):
    """Polar angle of a unit vector, accurate near the normal (float32 ``acos(h.z)`` is not)."""
    return dr.atan2(dr.sqrt(h.x * h.x + h.y * h.y), h.z)


def half_diff_angles(wi, wo):
    """``(theta_h, theta_d, phi_d)`` of direction pairs (Vector3f), ``phi_d`` folded into ``[0, pi)``.

    Undefined (possibly NaN) where ``wi + wo = 0``; callers mask those lanes.
    """
    h = dr.normalize(wi + wo)
    sin_h = dr.sqrt(h.x * h.x + h.y * h.y)
    theta_h = dr.atan2(sin_h, h.z)  # as theta_h_of: accurate near the normal
    # cos and sin of phi_h straight from h (no atan2 and sincos); phi_h = 0 where h is the normal
    on_axis = sin_h == 0
    inv_sin_h = dr.rcp(dr.select(on_axis, 1.0, sin_h))
    cos_phi = dr.select(on_axis, 1.0, h.x * inv_sin_h)
    sin_phi = dr.select(on_axis, 0.0, h.y * inv_sin_h)
    x = cos_phi * wi.x + sin_phi * wi.y  # R_z(-phi_h) wi
    y = cos_phi * wi.y - sin_phi * wi.x
    d_x = h.z * x - sin_h * wi.z  # R_y(-theta_h)
    d_z = h.z * wi.z + sin_h * x
    theta_d = dr.safe_acos(d_z)
    phi_d = dr.atan2(y, d_x)
    return theta_h, theta_d, dr.select(phi_d < 0, phi_d + dr.pi, phi_d)


def half_diff_angles_numpy(wi, wo):
    """:func:`half_diff_angles` for (n, 3) float64 arrays: ``(theta_h, theta_d, phi_d)``, each (n,)."""
    wi, wo = np.asarray(wi, np.float64), np.asarray(wo, np.float64)
    h = wi + wo
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    sin_h = np.hypot(h[..., 0], h[..., 1])
    theta_h = np.arctan2(sin_h, h[..., 2])
    on_axis = sin_h == 0
    safe = np.where(on_axis, 1.0, sin_h)
    cos_phi = np.where(on_axis, 1.0, h[..., 0] / safe)
    sin_phi = np.where(on_axis, 0.0, h[..., 1] / safe)
    x = cos_phi * wi[..., 0] + sin_phi * wi[..., 1]
    y = cos_phi * wi[..., 1] - sin_phi * wi[..., 0]
    d_x = h[..., 2] * x - sin_h * wi[..., 2]
    d_z = h[..., 2] * wi[..., 2] + sin_h * x
    theta_d = np.arccos(np.clip(d_z, -1, 1))
    phi_d = np.arctan2(y, d_x)
    return theta_h, theta_d, np.where(phi_d < 0, phi_d + np.pi, phi_d)


def directions(theta_h, theta_d, phi_d, phi_h=0.0):
    """``(wi, wo)`` (Vector3f) of the angles: the inverse of :func:`half_diff_angles` (``mi.Float`` inputs)."""
    sin_d, cos_d = dr.sincos(theta_d)
    sin_p, cos_p = dr.sincos(phi_d)
    sin_h, cos_h = dr.sincos(theta_h)
    sin_a, cos_a = dr.sincos(mi.Float(phi_h))
    d = mi.Vector3f(sin_d * cos_p, sin_d * sin_p, cos_d)
    x = cos_h * d.x + sin_h * d.z  # R_y(theta_h) d
    z = cos_h * d.z - sin_h * d.x
    wi = mi.Vector3f(cos_a * x - sin_a * d.y, sin_a * x + cos_a * d.y, z)  # then R_z(phi_h)
    h = mi.Vector3f(sin_h * cos_a, sin_h * sin_a, cos_h)
    wo = 2 * dr.dot(wi, h) * h - wi
    return wi, wo


def directions_numpy(theta_h, theta_d, phi_d=np.pi / 2, phi_h=0.0):
    """:func:`directions` on NumPy: the angles (radians) broadcast together; ``(wi, wo)`` each (..., 3) float64."""
    theta_h, theta_d, phi_d, phi_h = np.broadcast_arrays(*(np.asarray(a, np.float64)
                                                           for a in (theta_h, theta_d, phi_d, phi_h)))
    d = np.stack([np.sin(theta_d) * np.cos(phi_d), np.sin(theta_d) * np.sin(phi_d), np.cos(theta_d)], axis=-1)
    cos_h, sin_h = np.cos(theta_h), np.sin(theta_h)
    x = cos_h * d[..., 0] + sin_h * d[..., 2]
    z = cos_h * d[..., 2] - sin_h * d[..., 0]
    y = d[..., 1]
    cos_a, sin_a = np.cos(phi_h), np.sin(phi_h)
    wi = np.stack([cos_a * x - sin_a * y, sin_a * x + cos_a * y, z], axis=-1)
    h = np.stack([sin_h * cos_a, sin_h * sin_a, cos_h], axis=-1)
    wo = 2 * np.sum(wi * h, axis=-1, keepdims=True) * h - wi
    return wi, wo
