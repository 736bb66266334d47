r"""
.. _bsdf-toon:

Toon (:monosp:`toon`)
---------------------

.. pluginparameters::

 * - reflectance
   - |spectrum| or |texture|
   - Albedo rho of the banded diffuse lobe, in [0, 1]. (Default: 0.5)
   - |exposed|, |differentiable|

 * - bands
   - |int|
   - Number of bands N >= 1 of the cosine; edges at k/N. (Default: 4)

 * - smooth
   - |float|
   - Width of the linear ramp at each band edge, in [0, 1/N]; 0 gives hard
     edges (Blender's Toon BSDF ``smooth``). (Default: 0)

 * - specular_reflectance
   - |spectrum| or |texture|
   - Value k_s of the optional hard-edged highlight band. (Default: 0, no highlight)
   - |exposed|, |differentiable|

 * - highlight_size
   - |float|
   - Angular size of the highlight on n.h, in (0, 1]: 1 is 90 degrees
     (Blender's Toon ``size``). (Default: 0.1, i.e. 9 degrees)

Cel shading as a BSDF: the cosine l.n = cos(theta_o) of a Lambertian surface
is replaced by the lower end of its band, Q (``brdf.toon.band_quantize``),

.. math::

    f(\omega_i, \omega_o)\cos\theta_o = \frac{\rho\, Q(\cos\theta_o)}{\pi}
        + \frac{k_s}{\pi}\,[\,n\cdot h \ge \cos(\mathrm{size}\cdot 90^\circ)\,],

so for N = 4: cos in [0.75, 1] -> 0.75, [0.5, 0.75) -> 0.5, [0.25, 0.5) -> 0.25,
[0, 0.25) -> 0 (the seed's table). The banded lobe's albedo is
:math:`2\rho\int_0^1 Q = \rho (N-1)/N` at every incident angle: **0.75 rho**
for the default four bands (ramps of ``smooth`` <= 1/N are symmetric about the
edges and keep it). The model is **non-physical**: it is **not reciprocal**
(f depends on the light direction wo through Q(cos theta_o)/cos theta_o but
not symmetrically on wi), and the highlight adds ``k_s/pi`` times the solid
angle of its region without any energy bound; use it for stylised pictures,
not for physically based comparisons.

*Sampling*: the banded lobe is sampled exactly proportionally to Q (a band
step chosen by its integral, cos theta within the step, uniform azimuth), so
its weight is the constant rho (N-1)/N. The highlight draws h uniformly in
its cone about the normal and reflects wi, pdf 1/(2 pi (1 - cos theta_h) 4 wo.h).
With both lobes, ``sample1`` chooses the highlight with probability
:math:`p_h = 8 \bar k_s (1 - \cos\theta_h) / (8 \bar k_s (1 - \cos\theta_h) + \bar\rho (N-1)/N)`
(its approximate albedo against the band albedo) and the pdf and weight are
those of the mixture.

Components: 0 = diffuse reflection (the bands), 1 = glossy reflection (the
highlight, only when ``specular_reflectance`` is not 0); front side only.

.. tabs::
    .. code-tab:: xml

        <bsdf type="toon">
            <rgb name="reflectance" value="0.8, 0.3, 0.2"/>
            <integer name="bands" value="3"/>
            <float name="smooth" value="0.02"/>
            <float name="specular_reflectance" value="0.5"/>
            <float name="highlight_size" value="0.15"/>
        </bsdf>

    .. code-tab:: python

        'type': 'toon',
        'reflectance': {'type': 'rgb', 'value': [0.8, 0.3, 0.2]},
        'bands': 3,
"""

import drjit as dr
import mitsuba as mi

from mitsuba_shade import _params
from mitsuba_shade.brdf import toon as bands_math
from mitsuba_shade.brdf.phong import half_vector

PLUGIN = "toon"


class ToonBSDF(mi.BSDF):
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        if mi.is_polarized:
            raise _params.ParameterError(f"{PLUGIN}: polarized variants are not supported (variant {mi.variant()})")
        bands = props.get("bands", 4)
        if isinstance(bands, bool) or not isinstance(bands, (int, float)) or int(bands) != bands or bands < 1:
            _params.fail(PLUGIN, "bands", f"is {bands!r}; allowed: an integer >= 1")
        self.m_bands = int(bands)
        smooth = props.get("smooth", 0.0)
        if not isinstance(smooth, (int, float)) or not (0 <= smooth <= bands_math.max_smooth(self.m_bands)):
            _params.fail(PLUGIN, "smooth", f"is {smooth!r}; allowed: 0 <= smooth <= 1/bands "
                         f"= {bands_math.max_smooth(self.m_bands):.4g} (ramps must stay inside [0, 1])")
        self.m_smooth = float(smooth)
        size = props.get("highlight_size", 0.1)
        if not isinstance(size, (int, float)) or not (0 < size <= 1):
            _params.fail(PLUGIN, "highlight_size", f"is {size!r}; allowed: 0 < highlight_size <= 1 (1 = 90 degrees)")
        self.m_highlight_size = float(size)
        self.m_cos_highlight = bands_math.highlight_cos_threshold(self.m_highlight_size)
        self.m_reflectance = props.get_texture("reflectance", 0.5)
        self.m_specular_reflectance = props.get_texture("specular_reflectance", 0.0)
        self._validate()
        self.m_has_highlight = "specular_reflectance" in props and \
            _params.texture_max(self.m_specular_reflectance) > 0

        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse]
        self.m_flags = diffuse
        if self.m_has_highlight:
            glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
            self.m_components.append(glossy)
            self.m_flags = self.m_flags | glossy

    def _validate(self):
        _params.check_nonnegative(PLUGIN, "reflectance", self.m_reflectance)
        top = _params.texture_max(self.m_reflectance)
        if top > 1 + 1e-6:
            _params.fail(PLUGIN, "reflectance", f"reaches {top:.4g}; allowed: values in [0, 1]")
        _params.check_nonnegative(PLUGIN, "specular_reflectance", self.m_specular_reflectance)

    def traverse(self, callback):
        callback.put("reflectance", self.m_reflectance, mi.ParamFlags.Differentiable)
        if self.m_has_highlight:
            callback.put("specular_reflectance", self.m_specular_reflectance, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys):
        self._validate()

    # --- shared pieces -------------------------------------------------------

    def _setup(self, ctx, si, active):
        has_bands = self.m_bands > 1 and ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0)
        has_highlight = self.m_has_highlight and ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1)
        rho = self.m_reflectance.eval(si, active)
        ks = self.m_specular_reflectance.eval(si, active) if has_highlight else None
        if has_bands and has_highlight:
            w_h = (8.0 * (1.0 - self.m_cos_highlight)) * dr.mean(ks, axis=0)
            w_d = dr.mean(rho, axis=0) * bands_math.band_albedo_factor(self.m_bands)
            total = w_h + w_d
            p_highlight = dr.select(total > 0, w_h / dr.select(total > 0, total, 1.0), 0.5)
        else:
            p_highlight = mi.Float(1.0 if has_highlight else 0.0)
        return has_bands, has_highlight, rho, ks, p_highlight

    def _highlight_pdf(self, wi, wo, h, valid_h):
        cone = 2.0 * dr.pi * (1.0 - self.m_cos_highlight)
        wo_h = dr.dot(wo, h)
        ok = valid_h & (h.z >= self.m_cos_highlight) & (wo_h > 0) & (dr.dot(wi, h) > 0)
        return dr.select(ok, dr.rcp(cone * 4.0 * dr.select(ok, wo_h, 1.0)), 0.0)

    def _eval_pdf(self, si, wo, setup, active):
        has_bands, has_highlight, rho, ks, p_highlight = setup
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        cos_theta_o = mi.Frame3f.cos_theta(wo)
        active = active & (cos_theta_i > 0) & (cos_theta_o > 0)
        value = dr.zeros(mi.Spectrum)
        pdf = mi.Float(0.0)
        if has_bands:
            value = rho * (bands_math.band_quantize(cos_theta_o, self.m_bands, self.m_smooth) * dr.inv_pi)
            pdf = (1.0 - p_highlight) * bands_math.band_pdf(cos_theta_o, self.m_bands, self.m_smooth)
        if has_highlight:
            h, valid_h = half_vector(si.wi, wo)
            lit = bands_math.highlight_band(h.z, self.m_cos_highlight)
            value = value + dr.select(valid_h, ks * (lit * dr.inv_pi), 0.0)
            pdf = pdf + p_highlight * self._highlight_pdf(si.wi, wo, h, valid_h)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    # --- BSDF interface ------------------------------------------------------

    def sample(self, ctx, si, sample1, sample2, active=True):
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        active = active & (cos_theta_i > 0)
        bs = dr.zeros(mi.BSDFSample3f)
        setup = self._setup(ctx, si, active)
        has_bands, has_highlight, rho, _, p_highlight = setup
        if not (has_bands or has_highlight):
            return bs, dr.zeros(mi.Spectrum)

        choose_highlight = sample1 < p_highlight
        if has_highlight:
            cos_t = 1.0 - sample2.x * (1.0 - self.m_cos_highlight)
            sin_t = dr.safe_sqrt(1.0 - cos_t * cos_t)
            sin_p, cos_p = dr.sincos(2.0 * dr.pi * sample2.y)
            h = mi.Vector3f(sin_t * cos_p, sin_t * sin_p, cos_t)
            wo_highlight = mi.reflect(si.wi, h)
        if has_bands:
            u_band = (sample1 - p_highlight) / dr.select(p_highlight < 1, 1.0 - p_highlight, 1.0)
            wo_bands = bands_math.sample_bands(u_band, sample2, self.m_bands, self.m_smooth)
        if has_bands and has_highlight:
            wo = dr.select(choose_highlight, wo_highlight, wo_bands)
        else:
            wo = wo_highlight if has_highlight else wo_bands
        value, pdf = self._eval_pdf(si, wo, setup, active)

        bs.wo = wo
        bs.pdf = pdf
        bs.eta = 1.0
        bs.sampled_component = dr.select(choose_highlight, mi.UInt32(1), mi.UInt32(0))
        bs.sampled_type = dr.select(choose_highlight, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                    mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
        active = active & (pdf > 0)
        weight = value / dr.select(active, pdf, 1.0)
        if not has_highlight:
            # rho Q / pi over Q / (2 pi int Q) is the constant rho (N-1)/N: return it exactly.
            weight = rho * bands_math.band_albedo_factor(self.m_bands)
        return bs, dr.select(active, weight, 0.0)

    def eval(self, ctx, si, wo, active=True):
        setup = self._setup(ctx, si, active)
        if not (setup[0] or setup[1]):
            return dr.zeros(mi.Spectrum)
        return self._eval_pdf(si, wo, setup, active)[0]

    def pdf(self, ctx, si, wo, active=True):
        setup = self._setup(ctx, si, active)
        if not (setup[0] or setup[1]):
            return mi.Float(0.0)
        return self._eval_pdf(si, wo, setup, active)[1]

    def eval_pdf(self, ctx, si, wo, active=True):
        setup = self._setup(ctx, si, active)
        if not (setup[0] or setup[1]):
            return dr.zeros(mi.Spectrum), mi.Float(0.0)
        return self._eval_pdf(si, wo, setup, active)

    def eval_diffuse_reflectance(self, si, active=True):
        return self.m_reflectance.eval(si, active)

    def to_string(self):
        return (
            f"ToonBSDF[\n"
            f"  reflectance = {self.m_reflectance},\n"
            f"  bands = {self.m_bands},\n"
            f"  smooth = {self.m_smooth},\n"
            f"  specular_reflectance = {self.m_specular_reflectance},\n"
            f"  highlight_size = {self.m_highlight_size}\n"
            f"]"
        )
