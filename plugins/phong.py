r"""
.. _bsdf-phong:

Phong (:monosp:`phong`)
-----------------------

.. pluginparameters::

 * - diffuse_reflectance
   - |spectrum| or |texture|
   - Albedo of the Lambertian base, rho_d, finite and >= 0. (Default: 0.5)
   - |exposed|, |differentiable|

 * - specular_reflectance
   - |spectrum| or |texture|
   - Albedo of the specular lobe at normal incidence, rho_s, finite and >= 0. (Default: 0.2)
   - |exposed|, |differentiable|

 * - exponent
   - |float| or |texture|
   - Phong exponent n in (0, 1e6]: larger is sharper. A texture whose range
     cannot be checked at load is clamped to [1e-4, 1e6] at evaluation.
     (Default: 30)
   - |exposed|, |differentiable|

 * - lobe
   - |string|
   - ``blinn``: the half-vector lobe (n.h)^n of the classic shader;
     ``mirror``: the lobe (r.wo)^n about the mirror direction r (modified
     Phong of Lafortune and Willems, as Mitsuba 0.6's ``phong``). (Default: ``blinn``)

The Phong reflection model made physically plausible: a Lambertian base plus
an energy-normalised cosine-power lobe,

.. math::

    f(\omega_i, \omega_o) = \frac{\rho_d}{\pi} + \rho_s\, N(n)\, c^n,
    \qquad c = \begin{cases} n\cdot h & \texttt{blinn} \\ r\cdot\omega_o & \texttt{mirror}\end{cases}

with :math:`N_\texttt{mirror}(n) = (n+2)/(2\pi)` and the exact normal-incidence
normalisation :math:`N_\texttt{blinn}(n) = (n+2)(n+4) / (8\pi(2^{-n/2}+n))`.
Both make the specular directional albedo exactly rho_s at normal incidence
and smaller at every other angle (the lobe is clipped by the horizon), so
``rho_d + rho_s <= 1`` (checked per channel at load) keeps the BSDF
energy-conserving. The common approximation (n+8)/(8 pi) of N_blinn is not
used. ``blinn`` is reciprocal; ``mirror`` is too, since r(wi).wo = r(wo).wi.
The classic shader's ambient term is not part of a BSDF: in Mitsuba it comes
from lighting (e.g. a ``constant`` emitter).

*Sampling*: the lobe is chosen with ``sample1`` with probability
p_s = mean(rho_s) / (mean(rho_d) + mean(rho_s)); the diffuse lobe draws a
cosine-weighted direction from ``sample2`` (exactly as ``diffuse`` does), the
specular lobe draws cos(alpha) = u^(1/(n+1)) about its axis (the normal for the
half vector of ``blinn``, r for ``mirror``). The returned pdf is the mixture
density, so emitter sampling and MIS see one consistent BSDF. With
``specular_reflectance = 0`` the plugin reproduces ``diffuse`` exactly.

Components: 0 = diffuse reflection, 1 = glossy reflection; front side only
(wrap it in ``twosided`` for two-sided use). Polarized variants are not supported.

.. tabs::
    .. code-tab:: xml

        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.6, 0.2, 0.2"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="60"/>
            <string name="lobe" value="blinn"/>
        </bsdf>

    .. code-tab:: python

        'type': 'phong',
        'diffuse_reflectance': {'type': 'rgb', 'value': [0.6, 0.2, 0.2]},
        'specular_reflectance': 0.3,
        'exponent': 60.0,
"""

import math
from typing import NamedTuple

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import _params, _plugin
from mitsuba_shade import declaration as d
from mitsuba_shade.brdf import lambert
from mitsuba_shade.brdf import phong as lobes

DECLARATION = d.Declaration(
    name="phong", kind="bsdf", class_name="PhongBSDF",
    parameters=(
        d.Parameter("diffuse_reflectance", "spectrum", 0.5, d.NONNEGATIVE, differentiable=True, fit=d.DIFFUSE_FIT),
        d.Parameter("specular_reflectance", "spectrum", 0.2, d.NONNEGATIVE, differentiable=True,
                    fit=d.Fit("budget", 0.0, 1.0, 0.3, budget_of="diffuse_reflectance")),
        d.Parameter("exponent", "texture", 30.0, d.EXPONENT, differentiable=True, fit=d.EXPONENT_FIT,
                    unbounded=True),
        d.Parameter("lobe", "string", "blinn", choices=lobes.LOBES),
    ),
    capabilities=d.Capabilities(reciprocal=True, energy_conserving=True, classic=True),
    verification=(
        # the diffuse lobe alone (specular 0) equals Mitsuba's diffuse ...
        d.Verification("builtin", tuple({"diffuse_reflectance": 0.5, "specular_reflectance": 0.0, "lobe": lobe}
                                        for lobe in lobes.LOBES), "diffuse",
                       reference_parameters={"reflectance": 0.5}, chi2=False, furnace=False),
        # ... and the specular lobe its float64 formula (normalisation, cosine, mixture pdf).
        d.Verification("formula", tuple({"diffuse_reflectance": 0.5, "specular_reflectance": 0.4, "exponent": 30.0,
                                         "lobe": lobe} for lobe in lobes.LOBES),
                       "mitsuba_shade.compare.references:phong_eval_pdf",
                       arguments=("diffuse_reflectance", "specular_reflectance", "exponent", "lobe"),
                       reference_label="modified phong formula (float64)", name="formula"),
    ),
)
PLUGIN = DECLARATION.name


class PhongSetup(NamedTuple):
    """What ``eval``, ``pdf`` and ``sample`` need at one set of shading points."""

    has_diffuse: bool  # the context enables component 0 (a Python bool: chosen at trace time)
    has_specular: bool  # the context enables component 1
    kd: object  # Spectrum, rho_d
    ks: object  # Spectrum, rho_s
    n: object  # Float, exponent (clamped to the valid range)
    p_specular: object  # Float, probability of sampling the specular lobe

    @property
    def enabled(self) -> bool:
        return self.has_diffuse or self.has_specular


class PhongBSDF(_plugin.plugin_base()):
    declaration = DECLARATION
    plugin_name = PLUGIN

    def __init__(self, props):
        super().__init__(props)
        self.m_lobe = _params.read(props, DECLARATION, "lobe")
        self._lobe_eval_pdf, self._lobe_sample = lobes.lobe_functions(self.m_lobe)
        self.m_diffuse_reflectance = _params.read(props, DECLARATION, "diffuse_reflectance")
        self.m_specular_reflectance = _params.read(props, DECLARATION, "specular_reflectance")
        self.m_exponent = _params.read(props, DECLARATION, "exponent")
        self._validate()

        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse, glossy]
        self.m_flags = diffuse | glossy

    def _validate(self):
        kd, ks = self.m_diffuse_reflectance, self.m_specular_reflectance
        for name, texture in (("diffuse_reflectance", kd), ("specular_reflectance", ks),
                              ("exponent", self.m_exponent)):
            _params.check(DECLARATION, name, texture)
        kd_values, ks_values = _params.uniform_values(kd), _params.uniform_values(ks)
        if kd_values is not None and ks_values is not None:
            total = float(np.max(kd_values + ks_values))
        else:
            kd_max, ks_max = _params.texture_max(kd), _params.texture_max(ks)
            # Unknown for textures without max(): the user's responsibility (class docstring).
            total = kd_max + ks_max if kd_max is not None and ks_max is not None else None
        # A small slack absorbs float rounding of values such as 0.7 + 0.3.
        if total is not None and not (math.isfinite(total) and total <= 1 + 1e-6):
            _params.fail(
                PLUGIN,
                "specular_reflectance",
                f"plus diffuse_reflectance reaches {total:.4g} in some channel; "
                "allowed: diffuse_reflectance + specular_reflectance <= 1 (energy conservation)",
            )

    def traverse(self, callback):
        callback.put("diffuse_reflectance", self.m_diffuse_reflectance, mi.ParamFlags.Differentiable)
        callback.put("specular_reflectance", self.m_specular_reflectance, mi.ParamFlags.Differentiable)
        callback.put("exponent", self.m_exponent, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys):
        self._validate()

    # --- public accessors ----------------------------------------------------

    @property
    def lobe(self) -> str:
        """``'blinn'`` or ``'mirror'``."""
        return self.m_lobe

    def classic_coefficients(self):
        """``(kd, ks, shininess)`` of the classic shading formula, as numbers.

        kd and ks are RGB triples (NumPy) and shininess the exponent, each the
        uniform value of its parameter, or for a texture its mean where the
        texture provides one (as a grey), else ``None``.
        """
        return (_plugin.representative_color(self.m_diffuse_reflectance),
                _plugin.representative_color(self.m_specular_reflectance),
                _params.texture_mean(self.m_exponent))

    def classic_textures(self):
        """``(kd, ks)``: the textures of ``diffuse_reflectance`` and ``specular_reflectance``
        where they vary over the surface, else ``None`` (the rasterizer's classic
        and toon models evaluate them at each shading point's uv)."""
        return _plugin.varying_texture(self.m_diffuse_reflectance), _plugin.varying_texture(self.m_specular_reflectance)

    # --- shared pieces -------------------------------------------------------

    def _setup(self, ctx, si, active):
        """Reflectances, exponent and specular-lobe probability at ``si``."""
        has_diffuse = ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0)
        has_specular = ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1)
        kd = self.m_diffuse_reflectance.eval(si, active)
        ks = self.m_specular_reflectance.eval(si, active)
        n = lobes.clamp_exponent(self.m_exponent.eval_1(si, active))
        if has_diffuse and has_specular:
            mean_d, mean_s = dr.mean(kd, axis=0), dr.mean(ks, axis=0)
            total = mean_d + mean_s
            p_specular = dr.select(total > 0, mean_s / dr.select(total > 0, total, 1.0), 0.0)
        else:
            p_specular = mi.Float(1.0 if has_specular else 0.0)
        return PhongSetup(has_diffuse, has_specular, kd, ks, n, p_specular)

    def _eval_pdf(self, ctx, si, wo, setup, active, want_pdf=True):
        """``(f cos, pdf)`` of the enabled lobes, masked to the upper hemisphere."""
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        cos_theta_o = mi.Frame3f.cos_theta(wo)
        active = active & (cos_theta_i > 0) & (cos_theta_o > 0)

        value = dr.zeros(mi.Color3f if not mi.is_spectral else mi.Spectrum)
        pdf = mi.Float(0.0)
        if setup.has_diffuse:
            value = lambert.eval(setup.kd, wo)
            pdf = (1 - setup.p_specular) * lambert.pdf(wo)
        if setup.has_specular:
            lobe_value, lobe_pdf = self._lobe_eval_pdf(si.wi, wo, setup.n)
            value = value + setup.ks * (lobe_value * cos_theta_o)
            pdf = pdf + setup.p_specular * lobe_pdf
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    def _sample(self, ctx, si, sample1, sample2, setup, active):
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        active = active & (cos_theta_i > 0)
        bs = dr.zeros(mi.BSDFSample3f)

        choose_specular = sample1 < setup.p_specular
        wo_diffuse, _ = lambert.sample(sample2)
        wo = dr.select(choose_specular, self._lobe_sample(si.wi, sample2, setup.n), wo_diffuse)
        value, pdf = self._eval_pdf(ctx, si, wo, setup, active)

        bs.wo = wo
        bs.pdf = pdf
        bs.eta = 1.0
        bs.sampled_component = dr.select(choose_specular, mi.UInt32(1), mi.UInt32(0))
        bs.sampled_type = dr.select(
            choose_specular,
            mi.UInt32(+mi.BSDFFlags.GlossyReflection),
            mi.UInt32(+mi.BSDFFlags.DiffuseReflection),
        )
        active = active & (pdf > 0)
        weight = value / dr.select(active, pdf, 1.0)
        # Where only the diffuse lobe can be chosen, f cos / pdf is rho_d
        # analytically; return it exactly, as the built-in `diffuse` does.
        weight = dr.select(setup.p_specular == 0, setup.kd, weight)
        return bs, dr.select(active, weight, 0.0)

    def _diffuse_reflectance(self, si, active):
        return self.m_diffuse_reflectance.eval(si, active)

    def to_string(self):
        return (
            f"PhongBSDF[\n"
            f"  lobe = {self.m_lobe},\n"
            f"  diffuse_reflectance = {self.m_diffuse_reflectance},\n"
            f"  specular_reflectance = {self.m_specular_reflectance},\n"
            f"  exponent = {self.m_exponent}\n"
            f"]"
        )
