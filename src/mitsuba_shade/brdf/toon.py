r"""Toon (cel) shading bands: the cosine l.n replaced by the lower end of its band.

With ``bands = N`` the band edges are ``k/N`` (k = 1 .. N-1) and

.. math:: Q(c) = \frac{1}{N} \sum_{k=1}^{N-1} \mathrm{step}(c - k/N),

so for N = 4: [0.75, 1] -> 0.75, [0.5, 0.75) -> 0.5,
[0.25, 0.5) -> 0.25, [0, 0.25) -> 0. With ``smooth = s > 0`` each step is a
linear ramp of width ``s`` centred on its edge (Blender's Toon BSDF ``smooth``):
the ramps are symmetric, so the integral of Q, and hence the albedo
``2 rho int_0^1 Q(mu) d mu`` of a BSDF with ``eval = rho Q(cos theta_o) / pi``,
is unchanged while the ramps stay inside [0, 1]: ``(N - 1) / N`` times rho, 0.75
rho for the default four bands.
"""

import math

import drjit as dr
import mitsuba as mi

from mitsuba_shade import declaration
from mitsuba_shade.brdf import clamp

#: Largest number of bands the toon plugin accepts. The band is computed
#: arithmetically (cost independent of N); the bound keeps a band wider than
#: float32's resolution of the cosine (1/4096 against 6e-8) and the value
#: meaningful: beyond a few hundred bands the picture is a smooth cosine.
MAX_BANDS = int(declaration.BANDS.high)  # from the table of ranges
#: Up to this many bands :func:`sample_bands` picks the band with a chain of
#: selects (a smaller kernel for the usual few bands); above, arithmetically.
UNROLLED_BANDS = 16


def band_quantize(c, bands: int, smooth: float = 0.0):
    """Q(c): the banded replacement of a cosine ``c`` (values below 0, and NaN, give 0).

    Computed arithmetically, with a cost independent of ``bands`` (and below
    that of a loop over the edges already for N = 4): hard bands count the
    edges below ``c`` as ``floor(c N)`` clamped to [0, N-1] (float32: an edge
    is where ``c N`` rounds to k, which is ``c >= k/N`` up to one ulp exactly at
    an edge); with ramps, which do not overlap since ``smooth <= 1/N``, every
    edge below the nearest one is a full step and only the nearest edge
    ``k/N``, ``k = round(c N)`` clamped to [1, N-1], can be on its ramp.

    Parameters
    ----------
    c : Float, the cosine (l.n)
    bands : int in [1, MAX_BANDS], number of bands (a Python int)
    smooth : float in [0, 1/bands], width of the linear ramp at each band edge
    """
    if bands < 2:
        return dr.zeros(type(c), dr.width(c)) if dr.is_array_v(c) else 0.0
    if smooth > 0:
        k = clamp(dr.round(c * bands), 1.0, bands - 1.0)
        q = (k - 1.0) + clamp((c - k * (1.0 / bands)) / smooth + 0.5, 0.0, 1.0)
    else:
        q = clamp(dr.floor(c * bands), 0.0, bands - 1.0)
    return q * (1.0 / bands)


def band_albedo_factor(bands: int) -> float:
    """Albedo over rho, ``2 int_0^1 Q(mu) d mu = (bands - 1) / bands`` (hard bands or ramps inside [0, 1])."""
    return 2.0 * band_integral(bands)


# --- the toon BSDF: sampling proportional to the bands, highlight band -------

def band_integral(bands: int) -> float:
    """``int_0^1 Q(mu) d mu = (bands - 1) / (2 bands)``, for hard bands and for ramps inside [0, 1]."""
    return (bands - 1) / (2 * bands)


def max_smooth(bands: int) -> float:
    """Largest ``smooth`` that keeps every ramp inside (0, 1): ``1 / bands``."""
    return 1.0 / bands


def band_pdf(mu, bands: int, smooth: float = 0.0):
    """Density per solid angle of :func:`sample_bands`: ``Q(mu) / (2 pi int Q)`` (0 for mu <= 0)."""
    if bands < 2:
        return dr.zeros(type(mu), dr.width(mu)) if dr.is_array_v(mu) else 0.0
    q = band_quantize(mu, bands, smooth)
    return dr.select(mu > 0, q * (1.0 / (2 * dr.pi * band_integral(bands))), 0.0)


def sample_bands(u_band, sample2, bands: int, smooth: float = 0.0):
    """Direction about +z with density :func:`band_pdf` (``bands >= 2``).

    Q is (1/N) times a sum of steps, so one step k (edge ``k/N``) is chosen
    with probability proportional to its integral ``1 - k/N`` (from
    ``u_band``), then ``mu = cos theta`` from that step's density (uniform
    above the edge, linear on its ramp; from ``sample2.x``) and the azimuth
    uniformly (``sample2.y``). Returns a ``Vector3f``.
    """
    total = (bands - 1) / 2.0  # S(N-1), with S(m) = sum_{j<=m} (1 - j/N) = m - m(m+1)/(2N)
    if bands <= UNROLLED_BANDS:
        # Few steps: a chain of selects over the step cdf is the cheapest kernel.
        edge = mi.Float(1.0 / bands)
        cdf = 0.0
        for k in range(1, bands):
            edge = dr.select(u_band >= cdf, k / bands, edge)
            cdf += (1.0 - k / bands) / total
    else:
        # Many steps: solve S(m) = u S(N-1) for m (a quadratic), then correct
        # the rounding by one step each way against the cdf S(k-1) / S(N-1)
        # itself. Constant cost in N.
        width = 2.0 * bands - 1.0

        def cdf(k):  # probability of the steps below k
            m = k - 1.0
            return (m - m * (m + 1.0) * (0.5 / bands)) * (1.0 / total)

        u = clamp(u_band, 0.0, 1.0)
        m = 0.5 * (width - dr.safe_sqrt(width * width - 8.0 * bands * total * u))
        k = clamp(dr.floor(m) + 1.0, 1.0, bands - 1.0)
        k = dr.select((k < bands - 1) & (u >= cdf(k + 1.0)), k + 1.0, k)
        k = dr.select((k > 1) & (u < cdf(k)), k - 1.0, k)
        edge = k / bands
    t = sample2.x * (1.0 - edge)
    half = 0.5 * smooth
    on_ramp = t < half
    mu = dr.select(on_ramp, edge - half + dr.safe_sqrt(2.0 * smooth * t), edge + half + (t - half))
    mu = clamp(mu, 0.0, 1.0)
    sin_theta = dr.safe_sqrt(1.0 - mu * mu)
    sin_phi, cos_phi = dr.sincos(2.0 * dr.pi * sample2.y)
    return mi.Vector3f(sin_theta * cos_phi, sin_theta * sin_phi, mu)


def highlight_cos_threshold(size: float) -> float:
    """``cos(size * 90 deg)``: the n.h above which the highlight band is lit (size in (0, 1])."""
    return math.cos(size * 0.5 * math.pi)


def highlight_band(cos_nh, cos_threshold: float):
    """1 where ``n.h >= cos_threshold`` (a hard-edged highlight), else 0.

    The toon plugin's threshold is :func:`highlight_cos_threshold` of its
    ``highlight_size``; the rasterizer's toon model uses the same function.
    """
    return dr.select(cos_nh >= cos_threshold, 1.0, 0.0)
