"""Denoising of path-traced pictures with Intel Open Image Denoise (OIDN, the ``pyoidn`` package).

Only pictures are denoised: a PNG made from a path-traced render. The EXR
beside it, regression references and ``regress`` itself always get the
unbiased, noisy estimate: a denoiser trades noise for bias, which data must
not carry.

OIDN removes noise that is independent from pixel to pixel: it is trained on
renders whose film reconstructs each pixel from its own samples (a 1-pixel
``box`` filter). A ``gaussian`` film (radius 2 px, Mitsuba's default and the
one the project's scenes use) spreads every sample over 4x4 pixels, so the
noise is spatially correlated: OIDN takes that grain for texture and keeps it
(measured on the gold sphere at 32 spp: the error against a 512-spp render
fell only from 0.0189 to 0.0185). A picture to be denoised is therefore
rendered through :func:`picture_sensor`, a copy of the scene's sensor (same
camera, shutter, sampler and size) whose film has a box filter; the same
copy renders the AOVs, so they line up with the colour pixel for pixel.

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

import mitsuba as mi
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


#: Sensor types :func:`picture_sensor` can copy with a box-filtered film (their traversable parameters are enough).
COPYABLE_SENSORS = {"PerspectiveCamera": "perspective", "OrthographicCamera": "orthographic"}


def picture_sensor(scene):
    """The sensor to render a picture for OIDN with: ``scene``'s first sensor itself when its film already has a
    box filter (or it is of a type not in :data:`COPYABLE_SENSORS`), else a copy of it whose ``hdrfilm`` has a
    1-pixel ``box`` filter (see the module: a wider filter correlates the noise OIDN must remove).

    The copy has the same camera transform, field of view, clip planes, principal point, shutter (read now: call
    it after setting the shutter of an animation frame), sampler, film size, crop and pixel format.
    """
    sensor = scene.sensors()[0]
    film = sensor.film()
    kind = COPYABLE_SENSORS.get(sensor.class_name())
    if kind is None or film.rfilter().radius() <= 0.5 or film.class_name() != "HDRFilm":
        return sensor
    params = mi.traverse(sensor)
    size, crop, offset = film.size(), film.crop_size(), film.crop_offset()
    pixel_format = "rgba" if int(film.base_channels_count()) == 4 else "rgb"
    spec = {"type": kind, "near_clip": float(params["near_clip"]), "far_clip": float(params["far_clip"]),
            "shutter_open": float(params["shutter_open"]),
            "shutter_close": float(params["shutter_open"]) + float(params["shutter_open_time"]),
            "to_world": mi.ScalarTransform4f(np.asarray(params["to_world"].matrix.numpy()).reshape(4, 4)),
            "sampler": sensor.sampler().clone(),
            "film": {"type": "hdrfilm", "width": int(size[0]), "height": int(size[1]),
                     "crop_width": int(crop[0]), "crop_height": int(crop[1]),
                     "crop_offset_x": int(offset[0]), "crop_offset_y": int(offset[1]),
                     "pixel_format": pixel_format, "rfilter": {"type": "box"}}}
    if kind == "perspective":
        spec.update(fov=float(dr_scalar(params["x_fov"])), fov_axis="x",
                    principal_point_offset_x=float(dr_scalar(params["principal_point_offset_x"])),
                    principal_point_offset_y=float(dr_scalar(params["principal_point_offset_y"])))
    return mi.load_dict(spec)


def dr_scalar(value) -> float:
    """A traversed 1-wide Dr.Jit value (``Float``) as a Python float."""
    return float(np.asarray(value).reshape(-1)[0])


def render_aux(scene, spp: int = AUX_SPP, seed: int = 0, sensor=None) -> tuple[np.ndarray, np.ndarray]:
    """The albedo and shading-normal AOVs of ``scene`` seen by ``sensor`` (default: :func:`picture_sensor`):
    two ``(h, w, 3) float32`` arrays.

    The albedo is prepared for OIDN (clipped to [0, 1], near-zero on a surface -> 1); the normal is in [-1, 1]
    and 0 where the pixel sees no surface.
    """
    integrator = mi.load_dict({"type": "aov", "aovs": AOVS})
    sensor = picture_sensor(scene) if sensor is None else sensor
    data = np.asarray(mi.render(scene, sensor=sensor, integrator=integrator, spp=spp, seed=seed),
                      dtype=np.float32)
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
    import pyoidn  # optional: the `denoise` extra

    color = np.ascontiguousarray(np.clip(np.asarray(image, dtype=np.float32)[..., :3], 0, None))
    out = pyoidn.denoise(color, albedo, normal, hdr=True, quality="high")
    return np.clip(np.nan_to_num(np.asarray(out, dtype=np.float32), nan=0.0, posinf=0.0), 0, None)


def denoise_render(scene, image, seed: int = 0, sensor=None) -> np.ndarray:
    """``image`` (a path-traced render of ``scene`` through ``sensor``, default :func:`picture_sensor`: render it
    with ``io.render(..., sensor=picture_sensor(scene))``) denoised with the scene's albedo and normal AOVs."""
    albedo, normal = render_aux(scene, seed=seed, sensor=sensor)
    return denoise(image, albedo, normal)
