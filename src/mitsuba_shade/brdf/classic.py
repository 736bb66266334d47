r"""The classic (OpenGL-style) Phong / Blinn-Phong illumination formula.

.. math::

    I = k_a I_a + k_d I_d \max(l\cdot n, 0) + k_s I_s \max(n\cdot h, 0)^{s}

with the specular term dropped where ``l.n <= 0`` (the classic fragment shader)
and no distance falloff. This is *not* a BSDF (it is neither reciprocal nor
energy-conserving); it is the formula the rasterizer's ``classic`` model
evaluates, kept here so that it exists in exactly one place. The toon variant
replaces ``max(l.n, 0)`` by its band (:func:`mitsuba_shade.brdf.toon.band_quantize`).

All arguments are Dr.Jit arrays (or Python floats) that broadcast together;
colours are ``Color3f`` (or anything multiplying like one), cosines ``Float``.
"""

import drjit as dr

from mitsuba_shade.brdf import clamp
from mitsuba_shade.brdf.phong import power_cosine
from mitsuba_shade.brdf.toon import band_quantize, highlight_band


def diffuse_term(cos_ln):
    """``max(l.n, 0)``: the diffuse factor of the classic formula (0 for a NaN cosine)."""
    return clamp(cos_ln, 0.0)


def specular_term(cos_ln, cos_nh, shininess):
    """``max(n.h, 0)^shininess`` where ``l.n > 0``, else 0 (no NaN for any shininess > 0)."""
    return dr.select(cos_ln > 0, power_cosine(cos_nh, shininess), 0.0)


def direct(cos_ln, cos_nh, kd, ks, shininess, light_intensity):
    """Contribution ``kd Id max(l.n,0) + ks Is max(n.h,0)^s`` of one light (``Id = Is``).

    Parameters
    ----------
    cos_ln : Float, l.n with l the unit direction to the light
    cos_nh : Float, n.h with h = normalize(l + v)
    kd, ks : Color3f, diffuse and specular coefficients
    shininess : float or Float, the exponent s > 0
    light_intensity : Color3f or float, Id = Is of this light
    """
    return light_intensity * (kd * diffuse_term(cos_ln) + ks * specular_term(cos_ln, cos_nh, shininess))


def half_peak_cos(shininess):
    """The n.h at which ``(n.h)^shininess`` falls to half its peak: ``0.5^(1/shininess)``."""
    return 0.5 ** (1.0 / shininess)


def toon_direct(cos_ln, cos_nh, kd, ks, highlight_cos, light_intensity, bands=4, smooth=0.0):
    """The toon variant of :func:`direct`: ``max(l.n, 0)`` replaced by its band.

    The optional hard highlight is ``ks`` wherever ``n.h >= highlight_cos`` and
    l.n > 0 (:func:`mitsuba_shade.brdf.toon.highlight_band`, as the toon
    plugin), else 0. For a phong material the rasterizer passes
    :func:`half_peak_cos` of its shininess.
    """
    quantized = band_quantize(cos_ln, bands, smooth)
    highlight = dr.select(cos_ln > 0, highlight_band(cos_nh, highlight_cos), 0.0)
    return light_intensity * (kd * quantized + ks * highlight)


def ambient(ka, ambient_intensity):
    """``ka Ia``: the ambient term."""
    return ka * ambient_intensity
