"""Denoising of path-traced pictures with Intel Open Image Denoise (OIDN, the ``pyoidn`` package).

Only pictures are denoised: a PNG made from a path-traced render. The EXR
beside it, regression references and ``regress`` itself always get the
unbiased, noisy estimate: a denoiser trades noise for bias, which data must
not carry.

OIDN's ``RT`` filter (HDR colour, CPU device) is guided by two auxiliary
images that Mitsuba's ``aov`` integrator renders cheaply (first hit only, no
light transport): the surface ``albedo`` and the shading normal
(``sh_normal``, world space, in [-1, 1]). They are averaged over
:data:`AUX_SPP` samples, so edges are antialiased like the colour, and handed
to OIDN as noisy (``clean_aux`` false: OIDN prefilters them).

Mitsuba's albedo AOV is a BSDF's diffuse reflectance, 0 for a conductor and
for a Python plugin without ``eval_diffuse_reflectance``. OIDN reads an
albedo of 0 as "black surface" and may smear a metal's reflections; where
the AOV is below :data:`MIN_ALBEDO` (and the pixel sees a surface) the albedo
passed is 1, OIDN's documented choice for metallic and specular surfaces
("the albedo should be ... 1 for perfect specular").

``pyoidn`` is optional (the ``denoise`` extra: ``pip install
'mitsuba-shade[denoise]'``); :func:`require` refuses, in one line, to
denoise without it.
"""

from __future__ import annotations

import numpy as np

from mitsuba_shade.errors import DenoiseError  # noqa: F401 (raised here; importable from here)

#: Samples per pixel of the albedo and normal AOVs (first hits only: cheap, and enough to antialias edges).
AUX_SPP = 16
#: An albedo AOV below this (all channels) on a surface is replaced by 1 (a specular surface, see the module).
MIN_ALBEDO = 1e-3
#: The AOVs rendered: Mitsuba's aov integrator, albedo then shading normal (3 channels each).
AOVS = "albedo:albedo,nn:sh_normal"


def require() -> None:
    """Raise :class:`DenoiseError` (one line, naming the extra) when pyoidn is not installed."""
    try:
        import pyoidn  # noqa: F401  (optional: the `denoise` extra)
    except ImportError:
        raise DenoiseError("denoising needs Intel Open Image Denoise: pip install 'mitsuba-shade[denoise]'") from None


def render_aux(scene, spp: int = AUX_SPP, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The albedo and shading-normal AOVs of ``scene``'s first sensor: two ``(h, w, 3) float32`` arrays.

    The albedo is prepared for OIDN (clipped to [0, 1], near-zero on a surface -> 1); the normal is in [-1, 1]
    and 0 where the pixel sees no surface.
    """
    import mitsuba as mi

    integrator = mi.load_dict({"type": "aov", "aovs": AOVS})
    data = np.asarray(mi.render(scene, integrator=integrator, spp=spp, seed=seed), dtype=np.float32)
    albedo, normal = data[..., 0:3], data[..., 3:6]
    surface = np.linalg.norm(normal, axis=-1, keepdims=True) > 0.5
    dark = (albedo.max(axis=-1, keepdims=True) < MIN_ALBEDO) & surface
    albedo = np.where(dark, 1.0, np.clip(albedo, 0, 1)).astype(np.float32)
    return np.ascontiguousarray(albedo), np.ascontiguousarray(np.clip(normal, -1, 1))


def denoise(image, albedo=None, normal=None) -> np.ndarray:
    """OIDN's ``RT`` filter on a linear HDR ``(h, w, c)`` image (first three channels): ``(h, w, 3) float32``.

    ``albedo`` and ``normal``: ``(h, w, 3) float32`` from :func:`render_aux` (both or neither). Non-finite
    inputs are refused by :func:`mitsuba_shade.io.render`'s callers before this; the output is clipped to >= 0.
    """
    require()
    import pyoidn

    color = np.ascontiguousarray(np.clip(np.asarray(image, dtype=np.float32)[..., :3], 0, None))
    out = pyoidn.denoise(color, albedo, normal, hdr=True, quality="high")
    return np.clip(np.nan_to_num(np.asarray(out, dtype=np.float32), nan=0.0, posinf=0.0), 0, None)


def denoise_render(scene, image, seed: int = 0) -> np.ndarray:
    """``image`` (a path-traced render of ``scene``) denoised with the scene's own albedo and normal AOVs."""
    albedo, normal = render_aux(scene, seed=seed)
    return denoise(image, albedo, normal)
