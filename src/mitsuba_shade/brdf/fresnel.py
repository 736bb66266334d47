r"""Fresnel reflectance: conductor, dielectric and Schlick's approximation.

All three take the cosine between the incident direction and the (micro)normal
and work per channel on any array type (``Float``, ``Color3f``, spectra).

* :func:`conductor` -- unpolarised reflectance of a conductor with complex IOR
  :math:`\eta + i k` (the expression Mitsuba's
  ``fresnel_conductor`` evaluates). :math:`\eta = 0, k = 1` gives exactly 1.
* :func:`dielectric` -- unpolarised reflectance of a dielectric interface with
  relative IOR :math:`\eta` (``int_ior / ext_ior``), total internal reflection
  included; 0 for index-matched interfaces.
* :func:`schlick` -- :math:`F_0 + (1 - F_0)(1 - \cos\theta)^5`.

:func:`conductor_ior` loads the tabulated complex IOR of a named material
(``Cu``, ``Au``, ...) from Mitsuba's ``data/ior`` folder as the textures the
active variant needs, exactly as ``roughconductor``'s ``material`` does.
"""

from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.brdf import clamp, safe_divide

FRESNEL = ("conductor", "dielectric", "schlick")


def conductor(cos_theta_i, eta, k):
    """Unpolarised Fresnel reflectance of a conductor (eta + i k), per channel."""
    cos_theta_i_2 = cos_theta_i * cos_theta_i
    sin_theta_i_2 = 1.0 - cos_theta_i_2
    sin_theta_i_4 = sin_theta_i_2 * sin_theta_i_2
    temp_1 = eta * eta - k * k - sin_theta_i_2
    a_2_pb_2 = dr.safe_sqrt(temp_1 * temp_1 + 4.0 * k * k * eta * eta)
    a = dr.safe_sqrt(0.5 * (a_2_pb_2 + temp_1))
    term_1 = a_2_pb_2 + cos_theta_i_2
    term_2 = 2.0 * cos_theta_i * a
    r_s = safe_divide(term_1 - term_2, term_1 + term_2)
    term_3 = a_2_pb_2 * cos_theta_i_2 + sin_theta_i_4
    term_4 = term_2 * sin_theta_i_2
    r_p = safe_divide(r_s * (term_3 - term_4), term_3 + term_4)
    return 0.5 * (r_s + r_p)


def dielectric(cos_theta_i, eta):
    """Unpolarised Fresnel reflectance of a dielectric interface of relative IOR ``eta``.

    ``cos_theta_i < 0`` means incidence from the inside. Returns 1 under total
    internal reflection and at exactly grazing incidence, 0 where ``eta == 1``.
    """
    outside = cos_theta_i >= 0
    rcp_eta = dr.rcp(eta)
    eta_it = dr.select(outside, eta, rcp_eta)
    eta_ti = dr.select(outside, rcp_eta, eta)
    cos_theta_t_sqr = dr.fma(-dr.fma(-cos_theta_i, cos_theta_i, 1.0), eta_ti * eta_ti, 1.0)
    cos_i = dr.abs(cos_theta_i)
    cos_t = dr.safe_sqrt(cos_theta_t_sqr)
    index_matched = eta == 1.0
    special = index_matched | (cos_i == 0)
    a_s = safe_divide(dr.fma(-eta_it, cos_t, cos_i), dr.fma(eta_it, cos_t, cos_i))
    a_p = safe_divide(dr.fma(-eta_it, cos_i, cos_t), dr.fma(eta_it, cos_i, cos_t))
    r = 0.5 * (dr.square(a_s) + dr.square(a_p))
    return dr.select(special, dr.select(index_matched, 0.0, 1.0), r)


def schlick(cos_theta_i, f0):
    """Schlick's approximation ``f0 + (1 - f0) (1 - cos)^5`` (cosine clamped to [0, 1], NaN as 0)."""
    c = 1.0 - clamp(cos_theta_i, 0.0, 1.0)
    c2 = c * c
    return f0 + (1.0 - f0) * (c2 * c2 * c)


def ior_folder() -> Path:
    """Mitsuba's folder of tabulated IORs (``<mitsuba>/data/ior``)."""
    return Path(mi.__file__).parent / "data" / "ior"


def conductor_materials() -> list[str]:
    """Names accepted by :func:`conductor_ior` (those with both eta and k tables)."""
    folder = ior_folder()
    names = {p.name[: -len(".eta.spd")] for p in folder.glob("*.eta.spd")}
    return sorted(n for n in names if (folder / f"{n}.k.spd").is_file())


def _ior_texture(path: Path):
    """The tabulated spectrum at ``path`` as a texture of the active variant.

    Built through ``mi.Properties`` and the plugin manager, never
    ``mi.load_dict``: this runs inside a plugin constructor, possibly on one of
    ``mi.load_file``'s worker threads, and a nested ``load_dict`` there
    corrupts the parallel load (seen: ``std::bad_alloc`` and crashes in a
    neighbouring ``roughconductor`` about 1 load in 100).
    """
    wavelengths, values = mi.spectrum_from_file(str(path))
    if mi.is_spectral:
        props = mi.Properties("irregular")
        props["wavelengths"] = ", ".join(repr(float(w)) for w in wavelengths)
        props["values"] = ", ".join(repr(float(v)) for v in values)
        return mi.PluginManager.instance().create_object(props)
    color = mi.spectrum_list_to_srgb(wavelengths, values, bounded=False, d65=False)
    props = mi.Properties()
    if mi.is_monochromatic:
        props["value"] = float(np.asarray(mi.luminance(color)).ravel()[0])  # a width-1 array in JIT variants
    else:
        props["value"] = mi.ScalarColor3f(color)
    return props.get_unbounded_texture("value")


def conductor_ior(material: str):
    """``(eta, k)`` textures of a tabulated conductor, as ``roughconductor`` loads them.

    Raises ``KeyError`` for a name without tables; see :func:`conductor_materials`.
    """
    folder = ior_folder()
    eta_path, k_path = folder / f"{material}.eta.spd", folder / f"{material}.k.spd"
    if not (eta_path.is_file() and k_path.is_file()):
        raise KeyError(material)
    return _ior_texture(eta_path), _ior_texture(k_path)
