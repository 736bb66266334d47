r"""
.. _bsdf-cooktorrance:

Cook-Torrance microfacet BSDF (:monosp:`cooktorrance`)
------------------------------------------------------

.. pluginparameters::

 * - distribution
   - |string|
   - Microfacet normal distribution: ``beckmann`` or ``ggx``. (Default: ``beckmann``)

 * - alpha, alpha_u, alpha_v
   - |texture| or |float|
   - Roughness (root mean square slope for Beckmann). ``alpha`` gives an
     isotropic surface; ``alpha_u`` (tangent) and ``alpha_v`` (bitangent),
     given together and without ``alpha``, an anisotropic one. Allowed: (0, 100]
     (checked at load for uniform values and for textures providing a
     ``max()``); at evaluation every value, texels of any texture included,
     is clamped to [1e-4, 100]. (Default: ``alpha`` = 0.1; ``alpha_u``, ``alpha_v``: none)
   - |exposed|, |differentiable|

 * - sample_visible
   - |bool|
   - Sample visible normals (true) or the distribution D cos(theta_m) (false).
     A boolean only (XML ``<boolean>``, Python ``bool``): a string such as
     "false" or a number is refused. (Default: true)

 * - shadowing
   - |string|
   - ``smith``: separable Smith G1(wi) G1(wo), as ``roughconductor``;
     ``vcavity``: the V-cavity G of Cook and Torrance 1982,
     min(1, 2 (n.h)(n.wo)/(wo.h), 2 (n.h)(n.wi)/(wi.h)). (Default: ``smith``)

 * - fresnel
   - |string|
   - ``conductor`` (complex IOR from ``material`` or ``eta``/``k``),
     ``dielectric`` (``int_ior``/``ext_ior``) or ``schlick`` (``f0``).
     (Default: ``conductor``)

 * - material
   - |string|
   - ``fresnel=conductor``: a tabulated conductor of Mitsuba's ``data/ior``
     (``Cu``, ``Au``, ``Ag``, ``Al``, ...), or ``none`` for a perfect mirror
     (eta = 0, k = 1: F = 1). Not together with ``eta``/``k``. (Default: ``none``)

 * - eta, k
   - |spectrum| or |texture|
   - ``fresnel=conductor``: real and imaginary part of the IOR, finite, in
     [0, 10000]. (Default: 0 and 1)
   - |exposed|, |differentiable|

 * - int_ior, ext_ior
   - |float| or |string|
   - ``fresnel=dielectric``: interior / exterior IOR, a number or a name
     (``polypropylene``, ``bk7``, ...); a number must be finite, in (0, 1000].
     (Default: ``polypropylene`` 1.49 / ``air``)

 * - f0
   - |spectrum| or |texture|
   - ``fresnel=schlick``: reflectance at normal incidence, in [0, 1]. (Default: 0.04)
   - |exposed|, |differentiable|

 * - specular_reflectance
   - |spectrum| or |texture|
   - Optional multiplier of the specular lobe (as ``roughconductor``'s),
     finite and >= 0. (Default: none, i.e. 1)
   - |exposed|, |differentiable|

 * - diffuse_reflectance
   - |spectrum| or |texture|
   - Optional Lambertian base under a ``dielectric`` or ``schlick`` layer,
     in [0, 1]. (Default: none)
   - |exposed|, |differentiable|

Every spectrum/texture parameter takes a uniform value (a number, ``rgb``,
``spectrum``) or any texture (``bitmap``, ``checkerboard``, a Python texture).
Ranges are checked at load for uniform values and, through ``max()``, for
textures that provide one (``bitmap``); for the others (``checkerboard``)
keeping ``f0`` and ``diffuse_reflectance`` within [0, 1] is the user's
responsibility, and the roughness is clamped as stated above.

The specular lobe is the Walter et al. 2007 form of the Cook-Torrance model,

.. math::

    f_s(\omega_i, \omega_o) = \frac{F(\omega_i\cdot h)\, D(h)\, G(\omega_i, \omega_o, h)}
                                  {4 \cos\theta_i \cos\theta_o}\, k_s,
    \qquad h = \frac{\omega_i + \omega_o}{\|\omega_i + \omega_o\|}

(``eval`` returns it times cos(theta_o)). The 1982 paper's
:math:`(F/\pi) D G / (\cos\theta_i\cos\theta_o)` with its unnormalised Beckmann
D is the same lobe: :math:`D_{1982} = \pi D`, and the paper's 1/pi against
Walter's 1/4 only changes the reflectance convention. D, G1, the normal
sampling and the Fresnel terms live in :mod:`mitsuba_shade.brdf.microfacet`
and :mod:`mitsuba_shade.brdf.fresnel`; this plugin only composes them. With
no parameters it *is* ``roughconductor`` (Beckmann, alpha 0.1, F = 1, visible
normal sampling), with the same parameter names and defaults, so a scene can
swap ``type="roughconductor"`` for ``type="cooktorrance"`` and keep its image.

*Diffuse base* (``diffuse_reflectance``, only with a dielectric or Schlick
layer): :math:`f_d = \frac{\rho}{\pi}(1 - F(\cos\theta_i))(1 - F(\cos\theta_o))`
with F the layer's Fresnel term at the macro-normal. Light enters the base
through the layer and leaves through it again, each time losing the part F
that the interface reflects, so the diffuse energy at incidence theta_i is at
most :math:`\rho (1 - F(\cos\theta_i))` and the sum with the specular lobe
stays at or below 1 (checked by the white-furnace test for rho = 1 and alpha
up to 1). The weighting is symmetric, so the BSDF stays reciprocal. Unlike
``plastic``/``roughplastic`` there is no 1/eta^2 factor and no internal
re-reflection term R/(1 - fdr R): the base is not brightened by light trapped
under the coating (see ``mitsuba-shade verify`` for the bounded difference).

*Sampling*: the microfacet normal m is drawn with the visible-normal method
(or from D cos theta_m) and reflected, wo = 2 (wi.m) m - wi, with
pdf(m) / (4 wo.m). Weights: ``smith`` G1(wo, m) F k_s (visible) as
``roughconductor``; ``vcavity`` F k_s G_vcav / G1(wi, m). With a diffuse
base, ``sample1`` chooses the lobe with probability
:math:`p_s = \bar F_i \bar k_s / (\bar F_i \bar k_s + (1 - \bar F_i)\bar\rho)`
(channel means, F at the macro-normal), the diffuse lobe is cosine-weighted,
and the pdf and weight are those of the mixture.

Components: 0 = glossy reflection, 1 = diffuse reflection (only with a base);
front side only. Polarized variants are not supported.

.. tabs::
    .. code-tab:: xml

        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.2"/>
            <string name="material" value="Au"/>
        </bsdf>

        <bsdf type="cooktorrance">
            <string name="fresnel" value="dielectric"/>
            <string name="shadowing" value="vcavity"/>
            <float name="alpha" value="0.3"/>
            <rgb name="diffuse_reflectance" value="0.5, 0.1, 0.1"/>
        </bsdf>

    .. code-tab:: python

        'type': 'cooktorrance',
        'distribution': 'ggx',
        'alpha': 0.2,
        'material': 'Au',
"""

from typing import NamedTuple

import drjit as dr
import mitsuba as mi

from mitsuba_shade import _params, _plugin
from mitsuba_shade import declaration as d
from mitsuba_shade.brdf import fresnel as fresnel_terms
from mitsuba_shade.brdf import lambert
from mitsuba_shade.brdf import microfacet
from mitsuba_shade.brdf import safe_divide


def _alpha(name, default):
    return d.Parameter(name, "texture", default, d.ALPHA, differentiable=True, unbounded=True,
                       fit=d.ALPHA_FIT if name == "alpha" else None)


_CONDUCTOR, _DIELECTRIC, _SCHLICK = ("fresnel", "conductor"), ("fresnel", "dielectric"), ("fresnel", "schlick")
#: verify: cooktorrance = roughconductor for every one of these (same dict for both).
#: Every factor appears at least once: Beckmann/GGX, isotropic/anisotropic
#: (alpha_u > alpha_v and alpha_u < alpha_v), sample_visible on/off, presets
#: none/Cu/Au/Al, explicit eta/k, specular_reflectance scalar and RGB, alpha
#: from 0.02 to 0.6.
_ROUGHCONDUCTOR_CONFIGS = (
    {},
    {"distribution": "ggx", "alpha": 0.3, "material": "Cu"},
    {"distribution": "ggx", "alpha_u": 0.1, "alpha_v": 0.4, "material": "Cu"},
    {"alpha_u": 0.05, "alpha_v": 0.3, "material": "Au", "specular_reflectance": d.rgb(0.9, 0.6, 0.3)},
    {"sample_visible": False, "alpha": 0.3, "material": "Au", "specular_reflectance": d.rgb(0.9, 0.6, 0.3)},
    {"distribution": "ggx", "alpha_u": 0.4, "alpha_v": 0.1, "sample_visible": False, "material": "Al"},
    {"distribution": "ggx", "sample_visible": False, "alpha_u": 0.5, "alpha_v": 0.2, "material": "Al"},
    {"sample_visible": False, "alpha": 0.5, "eta": d.rgb(0.2, 1.5, 3.0), "k": d.rgb(3.0, 2.1, 0.5)},
    {"alpha": 0.05, "eta": d.rgb(0.2, 1.5, 3.0), "k": d.rgb(3.0, 2.1, 0.5)},
    {"distribution": "ggx", "sample_visible": False, "alpha": 0.02, "specular_reflectance": 0.7},
    {"alpha_u": 0.6, "alpha_v": 0.2, "sample_visible": False, "material": "Cu"},
    {"distribution": "ggx", "alpha_u": 0.1, "alpha_v": 0.25, "eta": d.rgb(1.1, 0.8, 0.5), "k": d.rgb(2.0, 3.0, 4.0)},
)
#: Largest allowed directional-albedo difference against roughplastic (dielectric layer over a
#: diffuse base of 0.5, eta 1.5, alpha 0.2): roughplastic's base uses a tabulated rough
#: transmittance and re-reflection under the coating, ours the smooth (1 - F) weights; measured
#: 0.03 at normal incidence and 0.12 at 85 degrees.
_ROUGHPLASTIC_ALBEDO_BOUND = 0.15
_NO_FRESNEL = {"material": None, "eta": None, "k": None, "specular_reflectance": None}
DECLARATION = d.Declaration(
    name="cooktorrance", kind="bsdf", class_name="CookTorranceBSDF",
    parameters=(
        d.Parameter("distribution", "string", "beckmann", choices=microfacet.DISTRIBUTIONS),
        _alpha("alpha", 0.1), _alpha("alpha_u", None), _alpha("alpha_v", None),
        d.Parameter("sample_visible", "bool", True),
        d.Parameter("shadowing", "string", "smith", choices=microfacet.SHADOWING),
        d.Parameter("fresnel", "string", "conductor", choices=fresnel_terms.FRESNEL),
        d.Parameter("material", "string", "none", only_with=_CONDUCTOR),
        d.Parameter("eta", "spectrum", 0.0, d.CONDUCTOR_IOR, differentiable=True, unbounded=True,
                    fit=d.ETA_FIT, only_with=_CONDUCTOR),
        d.Parameter("k", "spectrum", 1.0, d.CONDUCTOR_IOR, differentiable=True, unbounded=True,
                    fit=d.K_FIT, only_with=_CONDUCTOR),
        d.Parameter("int_ior", "float", "polypropylene", d.IOR, only_with=_DIELECTRIC),
        d.Parameter("ext_ior", "float", "air", d.IOR, only_with=_DIELECTRIC),
        d.Parameter("f0", "spectrum", 0.04, d.REFLECTANCE, differentiable=True, fit=d.F0_FIT, only_with=_SCHLICK),
        d.Parameter("specular_reflectance", "spectrum", None, d.NONNEGATIVE, differentiable=True,
                    fit=d.replace(d.SPECULAR_MULTIPLIER_FIT, only_with=_DIELECTRIC)),
        d.Parameter("diffuse_reflectance", "spectrum", None, d.REFLECTANCE, differentiable=True,
                    fit=d.replace(d.DIFFUSE_FIT, only_with=("fresnel", "dielectric", "schlick"))),
    ),
    capabilities=d.Capabilities(reciprocal=True, energy_conserving=True, classic=True),
    verification=(
        d.Verification("builtin", _ROUGHCONDUCTOR_CONFIGS, "roughconductor", reference_consistency=True,
                       furnace=_NO_FRESNEL, note="furnace with F=1;", name="roughconductor"),
        d.Verification("render", ({"distribution": "ggx", "alpha": 0.25, "material": "Cu"},), "roughconductor",
                       chi2=False, furnace=False, label="render 32x32 8spp, ggx 0.25 Cu"),
        # V-cavity compared with Smith through G_vcav / (G1 G1) (isotropic alpha).
        d.Verification("vcavity", ({"shadowing": "vcavity", "alpha": 0.3},
                                   {"shadowing": "vcavity", "distribution": "ggx", "sample_visible": False,
                                    "alpha": 0.5}),
                       reference_label="smith (analytic)", name="vcavity"),
        # With a dielectric layer the glossy component equals roughplastic's ...
        d.Verification("builtin", ({"alpha": 0.2, "int_ior": 1.5, "specular_reflectance": 0.8},), "roughplastic",
                       parameters={"fresnel": "dielectric"}, component=0, upper=True, furnace=False,
                       label="fresnel=dielectric, alpha=0.2, int_ior=1.5", reference_label="roughplastic glossy",
                       note="glossy component (index 0) only; upper hemisphere;", name="roughplastic glossy"),
        # ... its diffuse base plastic's up to a constant factor ...
        d.Verification("plastic_base", ({"fresnel": "dielectric", "int_ior": 1.5, "alpha": 0.2,
                                         "diffuse_reflectance": 0.5},), "plastic",
                       reference_parameters={"int_ior": 1.5, "diffuse_reflectance": 0.5},
                       furnace={"diffuse_reflectance": 1.0}, label="fresnel=dielectric + diffuse 0.5",
                       reference_label="plastic diffuse", note="furnace with rho = 1;"),
        # ... and the whole BSDF roughplastic's directional albedo within a bound.
        d.Verification("albedo", ({"alpha": 0.2, "int_ior": 1.5, "diffuse_reflectance": 0.5},), "roughplastic",
                       parameters={"fresnel": "dielectric"}, tol=_ROUGHPLASTIC_ALBEDO_BOUND, chi2=False,
                       furnace=False, label="fresnel=dielectric + diffuse 0.5 (full)",
                       note="roughplastic's base uses the rough transmittance table and re-reflection;",
                       name="roughplastic full"),
        d.Verification("fresnel_ratio", ({"fresnel": "schlick", "f0": 0.1, "alpha": 0.4, "shadowing": "vcavity",
                                          "diffuse_reflectance": 1.0},),
                       "mitsuba_shade.compare.references:schlick", arguments=("f0",),
                       label="fresnel=schlick f0=0.1 vcavity + diffuse 1", reference_label="F=1 x schlick (analytic)"),
    ),
)
PLUGIN = DECLARATION.name

#: Largest dielectric IOR accepted (from the table of ranges).
IOR_MAX = d.IOR.high
#: Largest conductor eta and k accepted (from the table of ranges).
CONDUCTOR_IOR_MAX = d.CONDUCTOR_IOR.high


def _read_ior(props, name, default_name):
    value = props.get(name, default_name)
    if isinstance(value, str):
        try:
            return float(mi.lookup_ior(props, name, default_name))
        except Exception as exc:  # Mitsuba's lookup error lists the known names
            known = str(exc).split("Valid choices are:", 1)[-1].strip()
            _params.fail(PLUGIN, name, f"is '{value}'; allowed: a finite number in (0, {IOR_MAX:g}] or one of {known}")
    return _params.read(props, DECLARATION, name)


class CookTorranceSetup(NamedTuple):
    """Which lobes the context enables (Python bools: chosen at trace time)."""

    has_glossy: bool
    has_diffuse: bool

    @property
    def enabled(self) -> bool:
        return self.has_glossy or self.has_diffuse


class CookTorranceBSDF(_plugin.plugin_base()):
    declaration = DECLARATION
    plugin_name = PLUGIN

    def __init__(self, props):
        super().__init__(props)
        self.m_distribution = _params.read(props, DECLARATION, "distribution")
        self.m_shadowing = _params.read(props, DECLARATION, "shadowing")
        self.m_fresnel = _params.read(props, DECLARATION, "fresnel")
        self.m_sample_visible = _params.read(props, DECLARATION, "sample_visible")

        for p in DECLARATION.parameters:
            if p.only_with is not None and p.name in props and not DECLARATION.applies(p.name, fresnel=self.m_fresnel):
                mine = [q.name for q in DECLARATION.parameters
                        if q.only_with is not None and DECLARATION.applies(q.name, fresnel=self.m_fresnel)]
                _params.fail(PLUGIN, p.name, f"only applies with fresnel={p.only_with[1]}, not "
                             f"fresnel={self.m_fresnel}; allowed with fresnel={self.m_fresnel}: {', '.join(mine)}")

        # roughness: alpha, or alpha_u and alpha_v together
        self.m_anisotropic, self.m_alpha_u, self.m_alpha_v = _params.read_roughness(props, DECLARATION)

        # Fresnel term
        self.m_eta = self.m_k = self.m_f0 = None
        self.m_eta_dielectric = None
        if self.m_fresnel == "conductor":
            material = props.get("material", "none")
            if not isinstance(material, str):
                _params.fail(PLUGIN, "material", f"is {material!r}; allowed: a material name")
            if "eta" in props or "k" in props or material == "none":
                if material != "none":
                    _params.fail(PLUGIN, "material", f"is '{material}' and eta/k are given too; allowed: one of the two")
                self.m_eta = _params.read(props, DECLARATION, "eta")
                self.m_k = _params.read(props, DECLARATION, "k")
            else:
                try:
                    self.m_eta, self.m_k = fresnel_terms.conductor_ior(material)
                except KeyError:
                    _params.fail(PLUGIN, "material", f"is '{material}'; allowed: none, "
                                 + ", ".join(fresnel_terms.conductor_materials()))
            self.m_material = material
        elif self.m_fresnel == "dielectric":
            self.m_int_ior = _read_ior(props, "int_ior", "polypropylene")
            self.m_ext_ior = _read_ior(props, "ext_ior", "air")
            self.m_eta_dielectric = self.m_int_ior / self.m_ext_ior
        else:
            self.m_f0 = _params.read(props, DECLARATION, "f0")

        self.m_specular_reflectance = _params.read(props, DECLARATION, "specular_reflectance")
        self.m_diffuse_reflectance = _params.read(props, DECLARATION, "diffuse_reflectance")
        if self.m_diffuse_reflectance is not None and self.m_fresnel == "conductor":
            _params.fail(PLUGIN, "diffuse_reflectance", "needs a layer that transmits light; "
                         "allowed only with fresnel=dielectric or fresnel=schlick")
        self._validate()

        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        if self.m_anisotropic:
            glossy = glossy | mi.BSDFFlags.Anisotropic
        self.m_components = [glossy]
        self.m_flags = glossy
        if self.m_diffuse_reflectance is not None:
            diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components.append(diffuse)
            self.m_flags = self.m_flags | diffuse

    def _validate(self):
        alphas = (("alpha_u", self.m_alpha_u), ("alpha_v", self.m_alpha_v)) if self.m_anisotropic \
            else (("alpha", self.m_alpha_u),)
        for name, texture in (*alphas, ("eta", self.m_eta), ("k", self.m_k), ("f0", self.m_f0),
                              ("specular_reflectance", self.m_specular_reflectance),
                              ("diffuse_reflectance", self.m_diffuse_reflectance)):
            _params.check(DECLARATION, name, texture)

    def traverse(self, callback):
        flags = mi.ParamFlags.Differentiable
        if self.m_specular_reflectance is not None:
            callback.put("specular_reflectance", self.m_specular_reflectance, flags)
        if self.m_anisotropic:
            callback.put("alpha_u", self.m_alpha_u, flags | mi.ParamFlags.Discontinuous)
            callback.put("alpha_v", self.m_alpha_v, flags | mi.ParamFlags.Discontinuous)
        else:
            callback.put("alpha", self.m_alpha_u, flags | mi.ParamFlags.Discontinuous)
        if self.m_eta is not None:
            callback.put("eta", self.m_eta, flags | mi.ParamFlags.Discontinuous)
            callback.put("k", self.m_k, flags | mi.ParamFlags.Discontinuous)
        if self.m_f0 is not None:
            callback.put("f0", self.m_f0, flags)
        if self.m_diffuse_reflectance is not None:
            callback.put("diffuse_reflectance", self.m_diffuse_reflectance, flags)

    def parameters_changed(self, keys):
        self._validate()

    # --- public accessors ----------------------------------------------------

    def classic_coefficients(self):
        """``(kd, None, None)``: the diffuse base's colour (RGB, NumPy) if there is one, else ``None``.

        A microfacet lobe has no classic specular coefficient or exponent.
        """
        if self.m_diffuse_reflectance is None:
            return None, None, None
        return _plugin.representative_color(self.m_diffuse_reflectance), None, None

    def classic_textures(self):
        """``(kd, None)``: the diffuse base's texture where it varies over the surface, else ``None``."""
        return _plugin.varying_texture(self.m_diffuse_reflectance), None

    # --- shared pieces -------------------------------------------------------

    def _distribution(self, si, active):
        return microfacet.Microfacet(self.m_distribution, self.m_alpha_u.eval_1(si, active),
                                     self.m_alpha_v.eval_1(si, active), self.m_sample_visible,
                                     isotropic=not self.m_anisotropic)

    def _fresnel(self, si, cos_theta, active):
        """F at the cosine ``cos_theta`` (per channel)."""
        if self.m_fresnel == "conductor":
            return fresnel_terms.conductor(mi.UnpolarizedSpectrum(cos_theta), self.m_eta.eval(si, active),
                                           self.m_k.eval(si, active))
        if self.m_fresnel == "dielectric":
            return mi.UnpolarizedSpectrum(fresnel_terms.dielectric(cos_theta, self.m_eta_dielectric))
        return fresnel_terms.schlick(mi.UnpolarizedSpectrum(cos_theta), self.m_f0.eval(si, active))

    def _setup(self, ctx, si, active):
        has_glossy = ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 0)
        has_diffuse = self.m_diffuse_reflectance is not None and ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 1)
        return CookTorranceSetup(has_glossy, has_diffuse)

    def _diffuse_setup(self, si, has_glossy, active):
        """``(rho, F(cos theta_i), p_glossy)`` for the diffuse base."""
        rho = self.m_diffuse_reflectance.eval(si, active)
        f_i = self._fresnel(si, mi.Frame3f.cos_theta(si.wi), active)
        if not has_glossy:
            return rho, f_i, mi.Float(0.0)
        ks_mean = dr.mean(self.m_specular_reflectance.eval(si, active), axis=0) \
            if self.m_specular_reflectance is not None else 1.0
        f_mean = dr.mean(f_i, axis=0)
        w_s = f_mean * ks_mean
        w_d = (1.0 - f_mean) * dr.mean(rho, axis=0)
        total = w_s + w_d
        p_glossy = dr.select(total > 0, w_s / dr.select(total > 0, total, 1.0), 1.0)
        return rho, f_i, p_glossy

    def _glossy_value(self, si, wo, h, distr, active):
        """f cos of the specular lobe (no hemisphere mask), in roughconductor's order."""
        d = distr.eval(h)
        g = microfacet.shadowing(self.m_shadowing, distr, si.wi, wo, h)
        result = mi.UnpolarizedSpectrum(safe_divide(d * g, 4.0 * mi.Frame3f.cos_theta(si.wi)))
        if self.m_specular_reflectance is not None:
            result = result * self.m_specular_reflectance.eval(si, active)
        return self._fresnel(si, dr.dot(si.wi, h), active) * result, d

    def _glossy_pdf(self, si, wo, h, distr):
        if self.m_sample_visible:
            return safe_divide(distr.eval(h) * distr.smith_g1(si.wi, h), 4.0 * mi.Frame3f.cos_theta(si.wi))
        return safe_divide(distr.pdf(si.wi, h), 4.0 * dr.dot(wo, h))

    def _eval_pdf(self, ctx, si, wo, setup, active, want_pdf=True):
        has_glossy, has_diffuse = setup
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        cos_theta_o = mi.Frame3f.cos_theta(wo)
        active = active & (cos_theta_i > 0) & (cos_theta_o > 0)
        value = dr.zeros(mi.Spectrum)
        pdf = mi.Float(0.0)
        p_glossy = mi.Float(1.0)
        if has_diffuse:
            rho, f_i, p_glossy = self._diffuse_setup(si, has_glossy, active)
            f_o = self._fresnel(si, cos_theta_o, active)
            value = dr.select(active, lambert.eval(rho, wo) * ((1.0 - f_i) * (1.0 - f_o)), 0.0)
            pdf = dr.select(active, (1.0 - p_glossy) * lambert.pdf(wo), 0.0)
        if has_glossy:
            h = dr.normalize(wo + si.wi)
            distr = self._distribution(si, active)
            glossy_value, d = self._glossy_value(si, wo, h, distr, active)
            value_active = active & (d != 0)
            value = value + dr.select(value_active, glossy_value, 0.0)
            if want_pdf:
                pdf_active = active & (dr.dot(si.wi, h) > 0) & (dr.dot(wo, h) > 0)
                glossy_pdf = self._glossy_pdf(si, wo, h, distr)
                if has_diffuse:
                    glossy_pdf = p_glossy * glossy_pdf
                pdf = pdf + dr.select(pdf_active, glossy_pdf, 0.0)
        return value, pdf

    # --- sampling (eval, pdf, eval_pdf and sample dispatch in the base) -----

    def _sample(self, ctx, si, sample1, sample2, setup, active):
        has_glossy, has_diffuse = setup
        bs = dr.zeros(mi.BSDFSample3f)
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        active = active & (cos_theta_i > 0)

        bs.eta = 1.0
        if has_glossy:
            distr = self._distribution(si, active)
            m, pdf_m = distr.sample(si.wi, sample2)
            wo_glossy = mi.reflect(si.wi, m)
        if not has_diffuse:
            # The specular lobe alone: exactly roughconductor's sampling routine.
            bs.wo = wo_glossy
            bs.sampled_component = mi.UInt32(0)
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
            active = active & (pdf_m != 0) & (mi.Frame3f.cos_theta(bs.wo) > 0)
            if self.m_shadowing == "smith" and self.m_sample_visible:
                weight = distr.smith_g1(bs.wo, m)
            elif self.m_shadowing == "smith":
                weight = safe_divide(distr.smith_g(si.wi, bs.wo, m) * dr.dot(si.wi, m), cos_theta_i * m.z)
            elif self.m_sample_visible:
                g1_i = distr.smith_g1(si.wi, m)
                weight = microfacet.vcavity_g(si.wi, bs.wo, m) / dr.select(g1_i > 0, g1_i, 1.0)
            else:
                weight = safe_divide(microfacet.vcavity_g(si.wi, bs.wo, m) * dr.dot(si.wi, m), cos_theta_i * m.z)
            # roughconductor leaves bs.pdf unmasked (negative or NaN for rejected
            # samples); here it is 0 there, the weight is 0 in both.
            bs.pdf = dr.select(active, safe_divide(pdf_m, 4.0 * dr.dot(bs.wo, m)), 0.0)
            weight = mi.UnpolarizedSpectrum(weight)
            if self.m_specular_reflectance is not None:
                weight = weight * self.m_specular_reflectance.eval(si, active)
            weight = self._fresnel(si, dr.dot(si.wi, m), active) * weight
            return bs, dr.select(active, weight, 0.0)

        # Diffuse base (with or without the glossy lobe): mixture sampling.
        _, _, p_glossy = self._diffuse_setup(si, has_glossy, active)
        wo_diffuse, _ = lambert.sample(sample2)
        if has_glossy:
            choose_glossy = sample1 < p_glossy
            bs.wo = dr.select(choose_glossy, wo_glossy, wo_diffuse)
        else:
            choose_glossy = mi.Bool(False)
            bs.wo = wo_diffuse
        bs.sampled_component = dr.select(choose_glossy, mi.UInt32(0), mi.UInt32(1))
        bs.sampled_type = dr.select(choose_glossy, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                    mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
        value, pdf = self._eval_pdf(ctx, si, bs.wo, setup, active)
        bs.pdf = pdf
        active = active & (pdf > 0)
        return bs, dr.select(active, value / dr.select(active, pdf, 1.0), 0.0)

    def _diffuse_reflectance(self, si, active):
        if self.m_diffuse_reflectance is None:
            return dr.zeros(mi.Spectrum)
        return self.m_diffuse_reflectance.eval(si, active)

    def to_string(self):
        if self.m_fresnel == "conductor":
            fresnel = f"conductor (material = {self.m_material}, eta = {self.m_eta}, k = {self.m_k})"
        elif self.m_fresnel == "dielectric":
            fresnel = f"dielectric (int_ior = {self.m_int_ior}, ext_ior = {self.m_ext_ior})"
        else:
            fresnel = f"schlick (f0 = {self.m_f0})"
        alpha = (f"alpha_u = {self.m_alpha_u},\n  alpha_v = {self.m_alpha_v}" if self.m_anisotropic
                 else f"alpha = {self.m_alpha_u}")
        return (
            f"CookTorranceBSDF[\n"
            f"  distribution = {self.m_distribution},\n"
            f"  {alpha},\n"
            f"  sample_visible = {self.m_sample_visible},\n"
            f"  shadowing = {self.m_shadowing},\n"
            f"  fresnel = {fresnel},\n"
            f"  specular_reflectance = {self.m_specular_reflectance},\n"
            f"  diffuse_reflectance = {self.m_diffuse_reflectance}\n"
            f"]"
        )
