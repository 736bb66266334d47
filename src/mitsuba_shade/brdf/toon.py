r"""Toon (cel) shading bands: the cosine l.n replaced by the lower end of its band.

With ``bands = N`` the band edges are ``k/N`` (k = 1 .. N-1) and

.. math:: Q(c) = \frac{1}{N} \sum_{k=1}^{N-1} \mathrm{step}(c - k/N),

so the seed's table comes out for N = 4: [0.75, 1] -> 0.75, [0.5, 0.75) -> 0.5,
[0.25, 0.5) -> 0.25, [0, 0.25) -> 0. With ``smooth = s > 0`` each step is a
linear ramp of width ``s`` centred on its edge (Blender's Toon BSDF ``smooth``):
the ramps are symmetric, so the integral of Q, and hence the albedo
``2 rho int_0^1 Q(mu) d mu`` of a BSDF with ``eval = rho Q(cos theta_o) / pi``,
is unchanged while the ramps stay inside [0, 1]: ``(N - 1) / N`` times rho, 0.75
rho for the default four bands.
"""

import drjit as dr


def band_quantize(c, bands: int, smooth: float = 0.0):
    """Q(c): the banded replacement of a cosine ``c`` (values below 0 give 0).

    Parameters
    ----------
    c : Float, the cosine (l.n)
    bands : int >= 1, number of bands (a Python int: the loop unrolls at trace time)
    smooth : float >= 0, width of the linear ramp at each band edge
    """
    q = dr.zeros(type(c), dr.width(c)) if dr.is_array_v(c) else 0.0
    for k in range(1, bands):
        edge = k / bands
        if smooth > 0:
            step = dr.clip((c - edge) / smooth + 0.5, 0.0, 1.0)
        else:
            step = dr.select(c >= edge, 1.0, 0.0)
        q = q + step
    return q * (1.0 / bands)


def band_albedo_factor(bands: int) -> float:
    """``2 int_0^1 Q(mu) d mu`` for hard bands: ``(bands - 1) / bands``."""
    return (bands - 1) / bands
