"""The Lambertian lobe, written exactly as Mitsuba's ``diffuse`` computes it.

The order of operations matches ``diffuse.cpp`` so that a plugin built on these
functions reproduces the built-in bit for bit where only this lobe is active.
"""

import drjit as dr
import mitsuba as mi


def eval(reflectance, wo):
    """f . cos(theta_o) of a Lambertian surface: ``reflectance / pi * cos(theta_o)``.

    Parameters
    ----------
    reflectance : Spectrum
    wo : Vector3f, local frame

    Returns the value without any hemisphere mask; the caller masks.
    """
    return reflectance * dr.inv_pi * mi.Frame3f.cos_theta(wo)


def pdf(wo):
    """Density (per solid angle) of cosine-hemisphere sampling at ``wo``."""
    return mi.warp.square_to_cosine_hemisphere_pdf(wo)


def sample(sample2):
    """Cosine-hemisphere direction from a 2D uniform sample, and its density."""
    wo = mi.warp.square_to_cosine_hemisphere(sample2)
    return wo, mi.warp.square_to_cosine_hemisphere_pdf(wo)
