"""What every BSDF plugin of mitsuba-shade shares: the plugin contract.

A Python BSDF class must derive from the ``mi.BSDF`` of the variant it runs
in, and the plugin modules are executed once per variant for that reason
(:mod:`mitsuba_shade._registry`). A base class written at module level here
would bind only the variant active at the first import, so the base is made
by :func:`plugin_base`, once per variant, and the plugins write::

    class PhongBSDF(_plugin.plugin_base()):
        plugin_name = "phong"
        def _setup(self, ctx, si, active): ...        # -> a NamedTuple with .enabled
        def _eval_pdf(self, ctx, si, wo, setup, active, want_pdf=True): ...  # -> (f cos, pdf)
        def _sample(self, ctx, si, sample1, sample2, setup, active): ...    # -> (BSDFSample3f, weight)

(nanobind types take one base only, so a mixin combined with ``mi.BSDF``
cannot be used.) Every ``mi.`` name in the base is looked up at call time.

The base provides:

* the refusal of polarized variants, naming the plugin (``__init__``);
* ``eval``, ``pdf``, ``eval_pdf`` and ``sample``: coerce the arguments, call
  ``_setup`` once, return zeros when no lobe is enabled by the context,
  otherwise delegate. The coercion accepts what Mitsuba's built-in BSDFs
  accept from Python: plain lists or tuples for directions and samples, a
  Python float for ``sample1`` and a Python bool for ``active``. It runs in
  Python at trace time only (JIT variants), so it adds nothing per sample;
* ``declaration`` (each plugin sets it to its module's ``DECLARATION``) and
  ``plugin_name``, the XML ``type``;
* the *classic coefficients protocol*, read by the rasterizer's classic and
  toon models where the declaration's ``capabilities.classic`` (``.toon``)
  is set: :meth:`classic_coefficients` ``-> (kd, ks, shininess)``,
  :meth:`classic_textures` ``-> (kd_texture, ks_texture)`` and
  :meth:`toon_coefficients` ``-> (bands, smooth, highlight_cos)``. The base
  returns "nothing known" (``None``) for each; a plugin that declares the
  capability overrides them.
* the non-finite rule of :mod:`mitsuba_shade.brdf`: lanes whose ``si.wi``,
  ``wo`` or samples hold a NaN or an infinity are inactive, and every value
  returned (``eval``, ``pdf``, the sample's weight and pdf) is 0 wherever it
  is not finite (``brdf.finite_or_zero``): a few selects per sample;
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import _params
from mitsuba_shade.brdf import finite_or_zero, is_finite_vector

_BASES: dict[str, type] = {}


def _vector(v):
    return v if isinstance(v, mi.Vector3f) else mi.Vector3f(v)


def _float(v):
    return v if isinstance(v, mi.Float) else mi.Float(v)


def _point2(v):
    return v if isinstance(v, mi.Point2f) else mi.Point2f(v)


def _mask(v):
    return v if isinstance(v, mi.Bool) else mi.Bool(v)


def _make_base() -> type:
    class PluginBSDF(mi.BSDF):
        """Base of the mitsuba-shade BSDF plugins in one variant (see :mod:`mitsuba_shade._plugin`)."""

        #: The plugin's declaration (set by each plugin to its module's ``DECLARATION``).
        declaration = None
        #: The plugin's XML ``type`` (set by each plugin).
        plugin_name = "plugin"

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            if mi.is_polarized:
                raise _params.ParameterError(
                    f"{self.plugin_name}: polarized variants are not supported (variant {mi.variant()}); "
                    "use an rgb, spectral or mono variant")

        # --- the dispatch every plugin shares ---------------------------------

        def sample(self, ctx, si, sample1, sample2, active=True):
            sample1, sample2, active = _float(sample1), _point2(sample2), _mask(active)
            active = active & is_finite_vector(si.wi) & dr.isfinite(sample1) & dr.isfinite(sample2.x) \
                & dr.isfinite(sample2.y)
            setup = self._setup(ctx, si, active)
            if not setup.enabled:
                return dr.zeros(mi.BSDFSample3f), dr.zeros(mi.Spectrum)
            bs, weight = self._sample(ctx, si, sample1, sample2, setup, active)
            bs.pdf = finite_or_zero(bs.pdf)
            return bs, finite_or_zero(weight)

        def eval(self, ctx, si, wo, active=True):
            wo, active = _vector(wo), _mask(active)
            active = active & is_finite_vector(si.wi) & is_finite_vector(wo)
            setup = self._setup(ctx, si, active)
            if not setup.enabled:
                return dr.zeros(mi.Spectrum)
            return finite_or_zero(self._eval_pdf(ctx, si, wo, setup, active, want_pdf=False)[0])

        def pdf(self, ctx, si, wo, active=True):
            wo, active = _vector(wo), _mask(active)
            active = active & is_finite_vector(si.wi) & is_finite_vector(wo)
            setup = self._setup(ctx, si, active)
            if not setup.enabled:
                return mi.Float(0.0)
            return finite_or_zero(self._eval_pdf(ctx, si, wo, setup, active)[1])

        def eval_pdf(self, ctx, si, wo, active=True):
            wo, active = _vector(wo), _mask(active)
            active = active & is_finite_vector(si.wi) & is_finite_vector(wo)
            setup = self._setup(ctx, si, active)
            if not setup.enabled:
                return dr.zeros(mi.Spectrum), mi.Float(0.0)
            value, pdf = self._eval_pdf(ctx, si, wo, setup, active)
            return finite_or_zero(value), finite_or_zero(pdf)

        def eval_diffuse_reflectance(self, si, active=True):
            return self._diffuse_reflectance(si, _mask(active))

        # --- the classic coefficients protocol (capabilities.classic / .toon) ---

        def classic_coefficients(self):
            """``(kd, ks, shininess)`` of the classic formula: RGB triples (NumPy float64) and a
            float, each ``None`` where the plugin has no such coefficient."""
            return None, None, None

        def classic_textures(self):
            """``(kd, ks)``: textures of the classic coefficients that vary over the surface, else ``None``."""
            return None, None

        def toon_coefficients(self):
            """``(bands, smooth, highlight_cos)`` of the toon model, or ``None`` (not a toon BSDF)."""
            return None

    return PluginBSDF


def plugin_base() -> type:
    """The plugins' base class for the active variant (made on first use in each variant)."""
    variant = mi.variant()
    if variant is None:
        raise RuntimeError("mitsuba-shade: set a Mitsuba variant before loading the plugins")
    base = _BASES.get(variant)
    if base is None:
        base = _BASES[variant] = _make_base()
    return base


def varying_texture(texture):
    """``texture`` if it varies over the surface, else ``None``.

    Used by the plugins' ``classic_textures()``: the rasterizer's classic and
    toon models look such a coefficient up at each shading point's uv instead
    of using one colour per mesh.
    """
    return texture if texture is not None and texture.is_spatially_varying() else None


def representative_color(texture):
    """One RGB triple (NumPy, float64) standing for ``texture``, or ``None``.

    A uniform texture gives its value (a single channel broadcast to three);
    a spatially varying one its ``mean()`` as a grey where the texture
    provides one (``bitmap``, ``checkerboard``); otherwise ``None``. Used by
    the plugins' ``classic_coefficients()``: the rasterizer's classic and toon
    models have one colour per mesh.
    """
    values = _params.uniform_values(texture)
    if values is not None:
        return np.broadcast_to(values, (3,)).astype(np.float64).copy() if values.size in (1, 3) else None
    mean = _params.texture_mean(texture)
    return None if mean is None or not np.isfinite(mean) else np.full(3, mean)
