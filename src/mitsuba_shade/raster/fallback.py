"""Classic coefficients for a BSDF that has none: those of its fitted Phong.

The ``classic`` and ``toon`` models need kd, ks and a shininess. A BSDF that
does not give a specular coefficient through the plugin base's
``classic_coefficients()`` protocol (``cooktorrance``: a microfacet lobe has
no ks or exponent) or that is not one of ours (``roughplastic``,
``roughconductor``, ``measured``, ...; a plain ``diffuse`` is exact as kd
alone and is not fitted) gets the coefficients of the ``phong`` BSDF fitted
to it (:func:`mitsuba_shade.fit.fit` with ``model="phong"``), read through
phong's own mapping (kd = diffuse_reflectance, ks = specular_reflectance,
shininess = exponent). A textured kd the plugin reports
(``classic_textures()``) is kept: the fit gives one colour for the whole surface.

The fit runs on first use (a classic or toon frame showing the material),
once per BSDF (cached by its description, so the same material in another
scene is not fitted again), and says so once on stderr. Where the fit cannot
run, the material keeps its defaults (kd 0.5 grey, ks 0) and stderr says that.
"""

from __future__ import annotations

import sys

import numpy as np

from mitsuba_shade.errors import InputError

#: BSDF description -> (kd, ks, shininess) or None (the fit failed), the fits done in this process.
_CACHE: dict = {}


def needs_fit(bsdf, ks) -> bool:
    """Whether a material of ``bsdf`` whose protocol gave specular coefficient ``ks`` (None: none) is fitted."""
    if bsdf is None or ks is not None:
        return False
    return bsdf.class_name() != "SmoothDiffuse"


def _key(bsdf) -> str:
    try:
        return f"{bsdf.class_name()}:{bsdf.to_string()}"
    except Exception:  # noqa: BLE001 (a plugin whose to_string fails: cache by identity)
        return f"{bsdf.class_name()}@{id(bsdf)}"


def _describe(bsdf) -> str:
    """``id (Class)``, or the class alone: what the stderr note names."""
    try:
        kind = bsdf.to_string().splitlines()[0].strip().rstrip("[ ") or bsdf.class_name()
    except Exception:  # noqa: BLE001
        kind = bsdf.class_name()
    return f"{bsdf.id()} ({kind})" if bsdf.id() and bsdf.id() != kind else kind


def fitted_coefficients(bsdf):
    """(kd, ks, shininess) of the phong fitted to ``bsdf`` (cached; stderr once), or None where it cannot be fitted."""
    key = _key(bsdf)
    if key in _CACHE:
        return _CACHE[key]
    from mitsuba_shade import fit  # cycle: fit -> measure.lobes -> raster (shade imports this module)

    name = _describe(bsdf)
    try:
        result = fit.fit(bsdf, model="phong")
        values = result.parameters
        coefficients = (np.broadcast_to(np.asarray(values["diffuse_reflectance"], np.float64), (3,)).copy(),
                        np.broadcast_to(np.asarray(values["specular_reflectance"], np.float64), (3,)).copy(),
                        float(values["exponent"]))
        if not all(np.all(np.isfinite(c)) for c in coefficients):
            raise ValueError("the fit gave a non-finite coefficient")
        kd, ks, exponent = coefficients
        print(f"raster: BSDF {name} has no classic coefficients; the classic and toon models use its fitted "
              f"phong: kd {np.round(kd, 3).tolist()}, ks {np.round(ks, 3).tolist()}, exponent {exponent:.3g} "
              f"(relative fit error {result.relative_error:.2g})", file=sys.stderr)
    except (InputError, ValueError, RuntimeError, TypeError, KeyError) as exc:
        coefficients = None
        print(f"raster: BSDF {name} has no classic coefficients and its phong fit failed ({exc}); the classic "
              "and toon models use kd 0.5 grey, ks 0", file=sys.stderr)
    _CACHE[key] = coefficients
    return coefficients


def classic_material(material):
    """``material`` with its classic coefficients filled from the fitted phong where it needs them (once)."""
    if not material.needs_fit:
        return material
    material.needs_fit = False
    coefficients = fitted_coefficients(material.bsdf)
    if coefficients is not None:
        kd, ks, shininess = coefficients
        material.kd, material.ks, material.shininess = kd, ks, shininess
        material.fitted = True
        material.check("the fitted phong")
    return material
