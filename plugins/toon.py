r"""
.. _bsdf-toon:

Toon (:monosp:`toon`)
---------------------

.. pluginparameters::

 * - reflectance
   - |spectrum| or |texture|
   - Albedo rho of the banded diffuse lobe, in [0, 1] (checked at load for
     uniform values and for textures that provide a ``max()``, such as
     ``bitmap``; for others the user's responsibility). (Default: 0.5)
   - |exposed|, |differentiable|

 * - bands
   - |int|
   - Number of bands N, an integer in [1, 4096], of the cosine; edges at k/N.
     The band is computed arithmetically: the cost does not grow with N.
     (Default: 4)

 * - smooth
   - |float|
   - Width of the linear ramp at each band edge, in [0, 1/N]; 0 gives hard
     edges (Blender's Toon BSDF ``smooth``). (Default: 0)

 * - specular_reflectance
   - |spectrum| or |texture|
   - Value k_s >= 0 of the optional hard-edged highlight band. (Default: 0, no highlight)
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
[0, 0.25) -> 0. The banded lobe's albedo is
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
its cone about the normal (``mi.warp.square_to_uniform_cone``) and reflects
wi, pdf 1/(2 pi (1 - cos theta_h) 4 wo.h).
With both lobes, ``sample1`` chooses the highlight with probability
:math:`p_h = 8 \bar k_s (1 - \cos\theta_h) / (8 \bar k_s (1 - \cos\theta_h) + \bar\rho (N-1)/N)`
(its approximate albedo against the band albedo) and the pdf and weight are
those of the mixture.

Components: 0 = diffuse reflection (the bands), 1 = glossy reflection (the
highlight, only when ``specular_reflectance`` is not 0); front side only.
Polarized variants are not supported.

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

from typing import NamedTuple

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import _params, _plugin
from mitsuba_shade import declaration as d
from mitsuba_shade.brdf import safe_divide
from mitsuba_shade.brdf import toon as bands_math
from mitsuba_shade.brdf.phong import half_vector

DECLARATION = d.Declaration(
    name="toon", kind="bsdf", class_name="ToonBSDF",
    parameters=(
        d.Parameter("reflectance", "spectrum", 0.5, d.REFLECTANCE, differentiable=True, fit=d.DIFFUSE_FIT),
        d.Parameter("bands", "int", 4, d.BANDS),
        # [0, 1] here; the constructor narrows it to [0, 1/bands].
        d.Parameter("smooth", "float", 0.0, d.REFLECTANCE),
        d.Parameter("specular_reflectance", "spectrum", 0.0, d.NONNEGATIVE, differentiable=True),
        d.Parameter("highlight_size", "float", 0.1, d.HIGHLIGHT_SIZE),
    ),
    # Q(cos theta_o) / cos theta_o is not symmetric in wi and wo; the highlight has no energy bound.
    capabilities=d.Capabilities(reciprocal=False, energy_conserving=False, classic=True, toon=True),
    # verify: eval against the float64 band table rho Q(cos theta_o) / pi (plus the highlight band);
    # reflectance 0.8 where a configuration gives none.
    verification=(
        d.Verification("band_table", (
            {},
            {"bands": 3, "smooth": 0.1},
            {"specular_reflectance": 0.3, "highlight_size": 0.2},
            {"specular_reflectance": 0.5, "highlight_size": 0.2},
            {"bands": 6, "smooth": 0.05, "specular_reflectance": 0.3, "reflectance": d.rgb(0.8, 0.3, 0.2)},
        ), parameters={"reflectance": 0.8}, reference_label="band table", name="band table"),
    ),
)
PLUGIN = DECLARATION.name


class ToonSetup(NamedTuple):
    """What ``eval``, ``pdf`` and ``sample`` need at one set of shading points."""

    has_bands: bool  # the banded lobe is there (bands > 1) and enabled (a Python bool)
    has_highlight: bool  # the highlight is there and enabled
    rho: object  # Spectrum, band albedo
    ks: object  # Spectrum or None, highlight value
    p_highlight: object  # Float, probability of sampling the highlight

    @property
    def enabled(self) -> bool:
        return self.has_bands or self.has_highlight


class ToonBSDF(_plugin.plugin_base()):
    declaration = DECLARATION
    plugin_name = PLUGIN

    def __init__(self, props):
        super().__init__(props)
        self.m_bands = _params.read(props, DECLARATION, "bands")
        max_smooth = bands_math.max_smooth(self.m_bands)
        smooth = props.get("smooth", 0.0)
        if not (_params.is_number(smooth) and 0 <= smooth <= max_smooth):
            _params.fail(PLUGIN, "smooth", f"is {_params.describe(smooth)}; allowed: 0 <= smooth <= 1/bands "
                         f"= {max_smooth:.4g} (ramps must stay inside [0, 1])")
        self.m_smooth = float(smooth)
        self.m_highlight_size = _params.read(props, DECLARATION, "highlight_size")
        self.m_cos_highlight = bands_math.highlight_cos_threshold(self.m_highlight_size)
        self.m_reflectance = _params.read(props, DECLARATION, "reflectance")
        self.m_specular_reflectance = _params.read(props, DECLARATION, "specular_reflectance")
        self._validate()
        ks_max = _params.texture_max(self.m_specular_reflectance)
        # A texture of unknown range may be non-zero somewhere: keep the highlight.
        self.m_has_highlight = "specular_reflectance" in props and (ks_max is None or ks_max > 0)

        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse]
        self.m_flags = diffuse
        if self.m_has_highlight:
            glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
            self.m_components.append(glossy)
            self.m_flags = self.m_flags | glossy

    def _validate(self):
        _params.check(DECLARATION, "reflectance", self.m_reflectance)
        _params.check(DECLARATION, "specular_reflectance", self.m_specular_reflectance)

    def traverse(self, callback):
        callback.put("reflectance", self.m_reflectance, mi.ParamFlags.Differentiable)
        if self.m_has_highlight:
            callback.put("specular_reflectance", self.m_specular_reflectance, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys):
        self._validate()

    # --- public accessors ----------------------------------------------------

    @property
    def bands(self) -> int:
        """Number of bands N."""
        return self.m_bands

    @property
    def smooth(self) -> float:
        """Width of the ramp at each band edge (0: hard edges)."""
        return self.m_smooth

    @property
    def highlight_size(self) -> float:
        """The highlight's size on n.h, in (0, 1] (1 = 90 degrees)."""
        return self.m_highlight_size

    @property
    def highlight_cos(self) -> float:
        """The n.h at and above which the highlight band is lit: cos(highlight_size * 90 deg)."""
        return self.m_cos_highlight

    def classic_coefficients(self):
        """``(kd, ks, None)``: the band colour and the highlight colour (RGB, NumPy).

        Each is the uniform value of its parameter, or for a texture its mean
        where the texture provides one (as a grey), else ``None``; ks is zero
        without a highlight. Toon has no exponent (the third entry).
        """
        ks = _plugin.representative_color(self.m_specular_reflectance) if self.m_has_highlight else np.zeros(3)
        return _plugin.representative_color(self.m_reflectance), ks, None

    def toon_coefficients(self):
        """``(bands, smooth, highlight_cos)``: the same bands and hard highlight as the plugin."""
        return self.m_bands, self.m_smooth, self.m_cos_highlight

    def classic_textures(self):
        """``(kd, ks)``: the textures of ``reflectance`` and (with a highlight)
        ``specular_reflectance`` where they vary over the surface, else ``None``."""
        ks = _plugin.varying_texture(self.m_specular_reflectance) if self.m_has_highlight else None
        return _plugin.varying_texture(self.m_reflectance), ks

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
        return ToonSetup(has_bands, has_highlight, rho, ks, p_highlight)

    def _highlight_pdf(self, wi, wo, h, valid_h):
        """Density of wo = reflect(wi, h) with h uniform in the highlight cone."""
        wo_h = dr.dot(wo, h)
        ok = valid_h & (h.z >= self.m_cos_highlight) & (wo_h > 0) & (dr.dot(wi, h) > 0)
        pdf_h = mi.warp.square_to_uniform_cone_pdf(h, self.m_cos_highlight)
        return dr.select(ok, safe_divide(pdf_h, 4.0 * wo_h), 0.0)

    def _eval_pdf(self, ctx, si, wo, setup, active, want_pdf=True):
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        cos_theta_o = mi.Frame3f.cos_theta(wo)
        active = active & (cos_theta_i > 0) & (cos_theta_o > 0)
        value = dr.zeros(mi.Spectrum)
        pdf = mi.Float(0.0)
        if setup.has_bands:
            value = setup.rho * (bands_math.band_quantize(cos_theta_o, self.m_bands, self.m_smooth) * dr.inv_pi)
            pdf = (1.0 - setup.p_highlight) * bands_math.band_pdf(cos_theta_o, self.m_bands, self.m_smooth)
        if setup.has_highlight:
            h, valid_h = half_vector(si.wi, wo)
            lit = bands_math.highlight_band(h.z, self.m_cos_highlight)
            value = value + dr.select(valid_h, setup.ks * (lit * dr.inv_pi), 0.0)
            pdf = pdf + setup.p_highlight * self._highlight_pdf(si.wi, wo, h, valid_h)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    def _sample(self, ctx, si, sample1, sample2, setup, active):
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        active = active & (cos_theta_i > 0)
        bs = dr.zeros(mi.BSDFSample3f)
        has_bands, has_highlight, p_highlight = setup.has_bands, setup.has_highlight, setup.p_highlight

        choose_highlight = sample1 < p_highlight
        if has_highlight:
            h = mi.warp.square_to_uniform_cone(sample2, self.m_cos_highlight)
            wo_highlight = mi.reflect(si.wi, h)
        if has_bands:
            u_band = (sample1 - p_highlight) / dr.select(p_highlight < 1, 1.0 - p_highlight, 1.0)
            wo_bands = bands_math.sample_bands(u_band, sample2, self.m_bands, self.m_smooth)
        if has_bands and has_highlight:
            wo = dr.select(choose_highlight, wo_highlight, wo_bands)
        else:
            wo = wo_highlight if has_highlight else wo_bands
        value, pdf = self._eval_pdf(ctx, si, wo, setup, active)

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
            weight = setup.rho * bands_math.band_albedo_factor(self.m_bands)
        return bs, dr.select(active, weight, 0.0)

    def _diffuse_reflectance(self, si, active):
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
