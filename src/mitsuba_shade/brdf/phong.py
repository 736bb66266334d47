r"""Phong-family specular lobes, energy-normalised.

Both lobes are powers of a cosine, ``cos^n``, about an axis:

* **blinn** -- the axis is the normal and the cosine is ``n.h`` with
  ``h = normalize(wi + wo)`` (Blinn 1977; the classic fragment shader).
  BRDF ``f = N_b(n) (n.h)^n`` with the *exact* normal-incidence normalisation

  .. math:: N_b(n) = \frac{(n+2)(n+4)}{8\pi\,(2^{-n/2} + n)}

  so that the directional albedo at normal incidence is exactly 1 (times the
  specular reflectance). The popular ``(n+8)/(8 pi)`` overestimates it by up
  to 7.5% (n = 8-10; 2.4% at n = 1, 4.8% at n = 30, 0.2% at n = 1000), so it
  would let the lobe reflect more than it receives. Away from normal
  incidence the albedo falls (the lobe is clipped by the horizon), so the lobe
  never creates energy.

* **mirror** -- the axis is the mirror direction ``r`` of ``wi`` and the cosine
  is ``r.wo`` (the modified Phong of Lafortune and Willems 1994, Mitsuba 0.6's
  ``phong``). ``f = (n+2)/(2 pi) max(0, r.wo)^n``; again the albedo is exactly 1
  at normal incidence and lower elsewhere.

Sampling draws the cosine power lobe about its axis:
``cos(alpha) = u^(1/(n+1))``, density ``(n+1)/(2 pi) cos^n(alpha)`` per solid
angle about the axis. For ``blinn`` the sampled vector is the half vector, so
the density of ``wo`` carries the reflection Jacobian ``1 / (4 wo.h)``.

Functions return raw values without hemisphere masks; callers mask with
``cos(theta_i) > 0`` and ``cos(theta_o) > 0``.
"""

import drjit as dr
import mitsuba as mi

from mitsuba_shade import declaration
from mitsuba_shade.brdf import clamp

LOBES = ("blinn", "mirror")  # keys of LOBE_FUNCTIONS, in documentation order

#: Valid exponents, for the clamp of :func:`clamp_exponent`. Above 1e6 the lobe
#: is a mirror for float32 anyway, and (n+2)(n+4) overflows float32 near 1e19
#: (an inf/inf NaN in the normalisation); below 1e-4 nothing changes visibly.
#: From the table of ranges (:data:`mitsuba_shade.declaration.EXPONENT_CLAMP`).
EXPONENT_MIN, EXPONENT_MAX = declaration.EXPONENT_CLAMP


def clamp_exponent(n):
    """The exponent clamped to [EXPONENT_MIN, EXPONENT_MAX] (NaN gives EXPONENT_MIN).

    A no-op for every value the plugin accepts at load; it matters for
    textures whose range cannot be checked then (a negative texel would give a
    negative or NaN pdf, a huge one an inf/inf normalisation).
    """
    return clamp(n, EXPONENT_MIN, EXPONENT_MAX)


def blinn_normalization(n):
    """Exact normal-incidence normalisation of ``(n.h)^n``, see module docstring."""
    return (n + 2) * (n + 4) / (8 * dr.pi * (dr.exp2(-0.5 * n) + n))


def mirror_normalization(n):
    """Normalisation ``(n+2)/(2 pi)`` of ``max(0, r.wo)^n``."""
    return (n + 2) * (0.5 * dr.inv_pi)


def power_cosine(c, n):
    """``max(c, 0)^n`` that is 0 (never NaN) for ``c <= 0`` and any ``n > 0``."""
    return dr.select(c > 0, dr.power(dr.maximum(c, 1e-30), n), 0.0)


def power_cosine_pdf(c, n):
    """Density of the cosine-power lobe at cosine ``c`` about its axis."""
    return power_cosine_density(power_cosine(c, n), n)


def power_cosine_density(lobe, n):
    """``(n+1)/(2 pi)`` times an already computed ``max(c, 0)^n``."""
    return (n + 1) * (0.5 * dr.inv_pi) * lobe


def sample_power_cosine(sample2, n):
    """Direction about +z with density ``power_cosine_pdf`` (local to the axis)."""
    cos_alpha = dr.power(sample2.x, 1 / (n + 1))
    sin_alpha = dr.safe_sqrt(1 - dr.square(cos_alpha))
    sin_phi, cos_phi = dr.sincos(2 * dr.pi * sample2.y)
    return mi.Vector3f(sin_alpha * cos_phi, sin_alpha * sin_phi, cos_alpha)


def half_vector(wi, wo):
    """``normalize(wi + wo)``, and a mask that is False where ``wi + wo = 0``."""
    h = wi + wo
    length2 = dr.squared_norm(h)
    valid = length2 > 0
    return h * dr.rsqrt(dr.select(valid, length2, 1.0)), valid


def mirror_direction(wi):
    """Mirror reflection of ``wi`` about the local normal."""
    return mi.Vector3f(-wi.x, -wi.y, wi.z)


# --- blinn (n.h) ------------------------------------------------------------

def blinn_eval_pdf(wi, wo, n):
    """BRDF ``N_b(n) (n.h)^n`` (no cosine, no reflectance) and the density of ``wo``.

    The density is that of reflecting ``wi`` about a half vector drawn from
    ``(n.h)^n``: ``pdf_h / (4 wo.h)``. Both share the half vector, hence one call.
    """
    h, valid = half_vector(wi, wo)
    lobe = power_cosine(h.z, n)
    wo_dot_h = dr.dot(wo, h)
    f = dr.select(valid, blinn_normalization(n) * lobe, 0.0)
    pdf_h = power_cosine_density(lobe, n)
    pdf = dr.select(valid & (wo_dot_h > 0), pdf_h / (4 * dr.maximum(wo_dot_h, 1e-30)), 0.0)
    return f, pdf


def blinn_sample(wi, sample2, n):
    """Reflect ``wi`` about a half vector drawn from ``(n.h)^n``; returns ``wo``."""
    h = sample_power_cosine(sample2, n)
    return 2 * dr.dot(wi, h) * h - wi


# --- mirror (r.wo) ----------------------------------------------------------

def mirror_eval_pdf(wi, wo, n):
    """BRDF ``(n+2)/(2 pi) max(0, r.wo)^n`` (no cosine, no reflectance) and the
    density ``(n+1)/(2 pi) max(0, r.wo)^n`` of ``wo`` drawn about ``r``."""
    lobe = power_cosine(dr.dot(mirror_direction(wi), wo), n)
    return mirror_normalization(n) * lobe, power_cosine_density(lobe, n)


def mirror_sample(wi, sample2, n):
    """Direction drawn from the cosine-power lobe about the mirror direction."""
    return mi.Frame3f(mirror_direction(wi)).to_world(sample_power_cosine(sample2, n))


LOBE_FUNCTIONS = {
    "blinn": (blinn_eval_pdf, blinn_sample),
    "mirror": (mirror_eval_pdf, mirror_sample),
}


def lobe_functions(lobe):
    """``(eval_pdf, sample)`` of the lobe named ``lobe`` ('blinn' or 'mirror')."""
    try:
        return LOBE_FUNCTIONS[lobe]
    except KeyError:
        raise ValueError(f"unknown Phong lobe '{lobe}'; allowed: {', '.join(LOBES)}") from None
