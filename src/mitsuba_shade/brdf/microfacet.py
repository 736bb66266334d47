r"""Microfacet distributions (Beckmann, GGX), shadowing and normal sampling.

Written from the formulas Mitsuba's ``MicrofacetDistribution`` implements
(``include/mitsuba/render/microfacet.h``), in
the same order of operations, so that a plugin composed from these pieces
reproduces ``roughconductor`` to float rounding. Everything works in the local
shading frame (z = normal) on the array types of the active variant.

Distributions, anisotropic with roughness :math:`\alpha_u` (x) and
:math:`\alpha_v` (y), both clamped to [``ALPHA_MIN``, ``ALPHA_MAX``] = [1e-4, 100]:

.. math::

    D_\mathrm{Beckmann}(m) = \frac{\exp(-(m_x^2/\alpha_u^2 + m_y^2/\alpha_v^2)/m_z^2)}
                                 {\pi \alpha_u \alpha_v m_z^4}, \qquad
    D_\mathrm{GGX}(m) = \frac{1}{\pi \alpha_u \alpha_v (m_x^2/\alpha_u^2 + m_y^2/\alpha_v^2 + m_z^2)^2}

(set to 0 where :math:`D \cos\theta_m \le 10^{-20}`).

Shadowing:

* Smith, separable: :math:`G = G_1(\omega_i, m) G_1(\omega_o, m)` with the
  Beckmann rational approximation (< 0.35 % error) or the exact GGX
  :math:`G_1 = 2/(1+\sqrt{1+t})`, :math:`t = (\alpha_u^2 v_x^2 + \alpha_v^2 v_y^2)/v_z^2`.
* V-cavity (Cook and Torrance 1982):
  :math:`G = \min(1, 2 m_z \cos\theta_o / (\omega_o\cdot m), 2 m_z \cos\theta_i / (\omega_i\cdot m))`.

Sampling of the microfacet normal ``m``:

* visible normals (Heitz and d'Eon 2014): density
  :math:`D(m) G_1(\omega_i, m) |\omega_i\cdot m| / \cos\theta_i`;
* the distribution itself: density :math:`D(m) \cos\theta_m`.
"""

import drjit as dr
import mitsuba as mi

from mitsuba_shade import declaration
from mitsuba_shade.brdf import clamp, safe_divide

DISTRIBUTIONS = declaration.MICROFACET_DISTRIBUTIONS
SHADOWING = ("smith", "vcavity")

#: Roughness below this is clamped (as Mitsuba does): the formulas overflow otherwise.
#: Roughness above ALPHA_MAX is clamped (Mitsuba does not): a texel of a texture
#: whose range is unknown at load cannot reach values where alpha_u alpha_v
#: overflows float32. 100 is far rougher than any surface (alpha = 1 is
#: already nearly Lambertian-wide). Both come from the table of ranges
#: (:data:`mitsuba_shade.declaration.ALPHA_CLAMP`).
ALPHA_MIN, ALPHA_MAX = declaration.ALPHA_CLAMP


class Microfacet:
    """A microfacet distribution at one set of shading points.

    Parameters
    ----------
    kind : 'beckmann' or 'ggx' (a Python string: chosen at trace time)
    alpha_u, alpha_v : Float, roughness along the tangent / bitangent
    sample_visible : bool, sample visible normals (True) or D cos (False)
    isotropic : bool, whether alpha_u and alpha_v are the same parameter (picks
        the azimuth sampling formula, as Mitsuba's ``is_isotropic()``)
    """

    def __init__(self, kind, alpha_u, alpha_v, sample_visible=True, isotropic=False):
        if kind not in DISTRIBUTIONS:
            raise ValueError(f"unknown microfacet distribution '{kind}'; allowed: {', '.join(DISTRIBUTIONS)}")
        self.kind = kind
        # clamp, not dr.clip: a NaN roughness (a texture at a NaN time) becomes ALPHA_MIN
        self.alpha_u = clamp(alpha_u, ALPHA_MIN, ALPHA_MAX)
        self.alpha_v = clamp(alpha_v, ALPHA_MIN, ALPHA_MAX)
        self.sample_visible = sample_visible
        self.isotropic = isotropic

    # --- distribution ----------------------------------------------------

    def eval(self, m):
        """D(m): density of microfacet normals per solid angle, normalised so that the integral of D cos(theta_m) is 1."""
        alpha_uv = self.alpha_u * self.alpha_v
        cos_theta = m.z
        cos_theta_2 = dr.square(cos_theta)
        if self.kind == "beckmann":
            result = safe_divide(
                dr.exp(safe_divide(-(dr.square(m.x / self.alpha_u) + dr.square(m.y / self.alpha_v)), cos_theta_2)),
                dr.pi * alpha_uv * dr.square(cos_theta_2))
        else:
            result = dr.rcp(dr.pi * alpha_uv * dr.square(
                dr.square(m.x / self.alpha_u) + dr.square(m.y / self.alpha_v) + dr.square(m.z)))
        return dr.select(result * cos_theta > 1e-20, result, 0.0)

    def smith_g1(self, v, m):
        """Smith's masking G1(v, m); 1 at normal incidence, 0 where v sees the back of m."""
        xy_alpha_2 = dr.square(self.alpha_u * v.x) + dr.square(self.alpha_v * v.y)
        tan_theta_alpha_2 = safe_divide(xy_alpha_2, dr.square(v.z))
        if self.kind == "beckmann":
            a = dr.rsqrt(tan_theta_alpha_2)
            a_sqr = dr.square(a)
            result = dr.select(a >= 1.6, 1.0, (3.535 * a + 2.181 * a_sqr) / (1.0 + 2.276 * a + 2.577 * a_sqr))
        else:
            result = 2.0 / (1.0 + dr.sqrt(1.0 + tan_theta_alpha_2))
        result = dr.select(xy_alpha_2 == 0, 1.0, result)
        return dr.select(dr.dot(v, m) * v.z <= 0, 0.0, result)

    def smith_g(self, wi, wo, m):
        """Separable Smith shadowing-masking ``G1(wi, m) G1(wo, m)``."""
        return self.smith_g1(wi, m) * self.smith_g1(wo, m)

    def pdf(self, wi, m):
        """Density of :meth:`sample` for the normal ``m`` (per solid angle of m)."""
        result = self.eval(m)
        if self.sample_visible:
            return result * safe_divide(self.smith_g1(wi, m) * dr.abs(dr.dot(wi, m)), wi.z)
        return result * m.z

    # --- sampling ----------------------------------------------------------

    def sample(self, wi, sample2):
        """Draw a microfacet normal; returns ``(m: Normal3f, pdf: Float)``."""
        if not self.sample_visible:
            return self._sample_distribution(sample2)
        return self._sample_visible(wi, sample2)

    def _sample_distribution(self, sample2):
        au, av = self.alpha_u, self.alpha_v
        if self.isotropic:
            sin_phi, cos_phi = dr.sincos((2.0 * dr.pi) * sample2.y)
            alpha_2 = au * au
        else:
            ratio = av / au
            tmp = ratio * dr.tan((2.0 * dr.pi) * sample2.y)
            cos_phi = dr.rsqrt(dr.fma(tmp, tmp, 1.0))
            cos_phi = dr.mulsign(cos_phi, dr.abs(sample2.y - 0.5) - 0.25)
            sin_phi = cos_phi * tmp
            alpha_2 = dr.rcp(dr.square(cos_phi / au) + dr.square(sin_phi / av))
        if self.kind == "beckmann":
            cos_theta = dr.rsqrt(dr.fma(-alpha_2, dr.log(1.0 - sample2.x), 1.0))
            cos_theta_2 = dr.square(cos_theta)
            cos_theta_3 = clamp(cos_theta_2 * cos_theta, 1e-20)
            pdf = safe_divide(1.0 - sample2.x, dr.pi * au * av * cos_theta_3)
        else:
            tan_theta_m_2 = safe_divide(alpha_2 * sample2.x, 1.0 - sample2.x)
            cos_theta = dr.rsqrt(1.0 + tan_theta_m_2)
            cos_theta_2 = dr.square(cos_theta)
            temp = 1.0 + tan_theta_m_2 / alpha_2
            cos_theta_3 = clamp(cos_theta_2 * cos_theta, 1e-20)
            pdf = dr.rcp(dr.pi * au * av * cos_theta_3 * dr.square(temp))
        sin_theta = dr.sqrt(1.0 - cos_theta_2)
        return mi.Normal3f(cos_phi * sin_theta, sin_phi * sin_theta, cos_theta), pdf

    def _sample_visible(self, wi, sample2):
        # 1. stretch wi to the alpha = 1 configuration
        wi_p = dr.normalize(mi.Vector3f(self.alpha_u * wi.x, self.alpha_v * wi.y, wi.z))
        sin_phi, cos_phi = mi.Frame3f.sincos_phi(wi_p)
        # 2. sample the slopes of visible normals of the alpha = 1 distribution
        slope_x, slope_y = self.sample_visible_11(wi_p.z, sample2)
        # 3. rotate back and unstretch
        sx = dr.fma(cos_phi, slope_x, -(sin_phi * slope_y)) * self.alpha_u
        sy = dr.fma(sin_phi, slope_x, cos_phi * slope_y) * self.alpha_v
        # 4. normal and density
        m = mi.Normal3f(dr.normalize(mi.Vector3f(-sx, -sy, 1.0)))
        pdf = safe_divide(self.eval(m) * self.smith_g1(wi, m) * dr.abs(dr.dot(wi, m)), wi.z)
        return m, pdf

    def sample_visible_11(self, cos_theta_i, sample2):
        """Slopes ``(x, y)`` of a visible normal of the alpha = 1 distribution.

        Beckmann: numerical inversion of the slope CDF in the erf domain (three
        Newton steps from the grazing-incidence analytic guess); GGX: the
        projected-hemisphere construction of Heitz 2018.
        """
        if self.kind == "beckmann":
            tan_theta_i = safe_divide(dr.safe_sqrt(dr.fma(-cos_theta_i, cos_theta_i, 1.0)), cos_theta_i)
            cot_theta_i = dr.rcp(tan_theta_i)
            maxval = dr.erf(cot_theta_i)
            ux = clamp(sample2.x, 1e-6, 1.0 - 1e-6)
            uy = clamp(sample2.y, 1e-6, 1.0 - 1e-6)
            x = maxval - (maxval + 1.0) * dr.erf(dr.sqrt(-dr.log(ux)))
            ux = ux * (1.0 + maxval + dr.inv_sqrt_pi * tan_theta_i * dr.exp(-dr.square(cot_theta_i)))
            for _ in range(3):
                slope = dr.erfinv(x)
                value = 1.0 + x + dr.inv_sqrt_pi * tan_theta_i * dr.exp(-dr.square(slope)) - ux
                derivative = 1.0 - slope * tan_theta_i
                x = x - safe_divide(value, derivative)
            return dr.erfinv(x), dr.erfinv(dr.fma(2.0, uy, -1.0))
        p = mi.warp.square_to_uniform_disk_concentric(sample2)
        s = 0.5 * (1.0 + cos_theta_i)
        px = p.x
        py = dr.lerp(dr.safe_sqrt(1.0 - dr.square(px)), p.y, s)
        pz = dr.safe_sqrt(1.0 - dr.squared_norm(mi.Point2f(px, py)))
        sin_theta_i = dr.safe_sqrt(1.0 - dr.square(cos_theta_i))
        norm = dr.rcp(dr.fma(sin_theta_i, py, cos_theta_i * pz))
        return dr.fma(cos_theta_i, py, -(sin_theta_i * pz)) * norm, px * norm


def vcavity_g(wi, wo, m):
    """Cook-Torrance V-cavity shadowing ``min(1, 2 m_z cos_o / (wo.m), 2 m_z cos_i / (wi.m))``.

    0 where either direction sees the back of ``m`` (as Smith's G1 is).
    """
    wi_m = dr.dot(wi, m)
    wo_m = dr.dot(wo, m)
    valid = (wi_m * wi.z > 0) & (wo_m * wo.z > 0)
    g_o = 2.0 * m.z * wo.z / dr.select(valid, wo_m, 1.0)
    g_i = 2.0 * m.z * wi.z / dr.select(valid, wi_m, 1.0)
    return dr.select(valid, dr.minimum(1.0, dr.minimum(g_o, g_i)), 0.0)


def shadowing(kind, distribution, wi, wo, m):
    """G of the named ``kind`` ('smith' or 'vcavity') for ``distribution``."""
    if kind == "smith":
        return distribution.smith_g(wi, wo, m)
    if kind == "vcavity":
        return vcavity_g(wi, wo, m)
    raise ValueError(f"unknown shadowing '{kind}'; allowed: {', '.join(SHADOWING)}")
