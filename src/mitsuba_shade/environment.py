"""Environments that show materials: a studio map and Mitsuba's sun and sky, as emitters for ``mi.load_dict``.

A metal reflects its surroundings: under one point light and a uniform grey
sky, copper looks like pink satin and gold like olive plastic. These
environments give a metal something to reflect:

* ``studio``: :func:`studio_map`, a photographer's studio as a
  latitude-longitude map in Mitsuba's ``envmap`` convention (u runs over the
  azimuth phi = 2 pi u, v over the polar angle theta = pi v from +Y down; a
  texel's direction is (sin phi sin theta, cos theta, -cos phi sin theta), so
  u = 0.5 looks along +Z, towards the cameras of the scenes, which sit on +Z
  and look at the origin): a gradient (a soft warm-grey ceiling over a horizon
  and a dark floor, so a metal sphere shows a horizon line) and three softboxes
  with soft edges, a large key above-left in front, a weaker fill to the right
  and a narrow rim strip behind. A glossy sphere shows them as shaped
  highlights (rounded rectangles), not as one clipped disc. The map is
  closed-form (no random numbers); ``scenes/textures/make_studio.py`` writes
  it as ``scenes/textures/studio.exr`` for the scenes' XML.
* ``sunsky``: Mitsuba's analytic ``sunsky`` emitter (Mitsuba >= 3.9.1), the
  sun 40 degrees above the horizon, front left, the model's Z-up frame
  turned to the scenes' Y-up (:data:`SUNSKY_ROTATE_X`).

:func:`environment_emitter` returns either as a ``load_dict`` dictionary (the
studio map passed as a ``mi.Bitmap``, so no file is needed), for a scene built
in Python (the viewer's and ``lobes``' spheres, ``fit``'s report spheres).
The XML scenes include ``scenes/environments/NAME.xml`` (the scene parameter ``environment=studio``).
"""

from __future__ import annotations

import mitsuba as mi
import numpy as np

#: The environments :func:`environment_emitter` knows.
ENVIRONMENTS = ("studio", "sunsky")
#: The sun's direction of the ``sunsky`` environment (towards the sun), as in scenes/environments/sunsky.xml.
SUN_DIRECTION = (-0.55, 0.64, 0.53)
#: Mitsuba's ``sunsky`` model is Z-up (zenith = local +Z) and the project's scenes are Y-up: a rotation about
#: x by this angle (degrees) turns local +Z to world +Y. Without it the sky rendered black above the scenes'
#: horizon (its own horizon stood vertical) and lit below the floor. ``sun_direction`` is in world space.
SUNSKY_ROTATE_X = -90.0
WIDTH, HEIGHT = 256, 128
#: (centre phi, centre theta, half width in phi, half height in theta, edge softness, RGB radiance); angles in degrees.
SOFTBOXES = (
    (180 + 40, 50, 22, 16, 3.0, (6.0, 5.9, 5.6)),    # key: front left, above (x < 0 is phi in (180, 360))
    (180 - 55, 65, 14, 12, 3.0, (2.5, 2.5, 2.6)),    # fill: front right, lower, weaker
    (10, 30, 40, 4, 2.0, (4.0, 4.0, 4.2)),            # rim: a long strip behind the subject, high
)
CEILING, HORIZON, FLOOR = (0.45, 0.44, 0.42), (0.25, 0.25, 0.26), (0.04, 0.04, 0.04)


def _smooth_box(x, half, softness):
    """1 inside |x| < half, 0 outside, with a smoothstep edge `softness` wide (degrees)."""
    t = np.clip((half + softness / 2 - np.abs(x)) / softness, 0, 1)
    return t * t * (3 - 2 * t)


def studio_map(width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """The studio map, ``(height, width, 3) float32`` linear radiance, texel centres."""
    v, u = (np.mgrid[0:height, 0:width] + 0.5) / np.array([height, width])[:, None, None]
    phi, theta = 360 * u, 180 * v
    elevation = 90 - theta  # +90 straight up, -90 straight down
    up = np.clip(elevation / 90, 0, 1)[..., None]
    down = np.clip(-elevation / 8, 0, 1)[..., None]  # the floor darkens within 8 degrees below the horizon
    sky = np.asarray(HORIZON) + (np.asarray(CEILING) - np.asarray(HORIZON)) * np.sqrt(up)
    image = sky * (1 - down) + np.asarray(FLOOR) * down
    for c_phi, c_theta, half_phi, half_theta, soft, rgb in SOFTBOXES:
        d_phi = (phi - c_phi + 180) % 360 - 180  # wraps around in phi
        mask = _smooth_box(d_phi, half_phi, soft) * _smooth_box(theta - c_theta, half_theta, soft)
        image = image * (1 - mask[..., None]) + np.asarray(rgb) * mask[..., None]
    return image.astype(np.float32)




def environment_emitter(kind: str = "studio", scale: float = 1.0) -> dict:
    """An environment emitter for ``mi.load_dict`` (a Mitsuba variant must be set): ``kind`` in
    :data:`ENVIRONMENTS`, its radiance times ``scale``."""
    if kind not in ENVIRONMENTS:
        raise ValueError(f"environment '{kind}' is not one of {', '.join(ENVIRONMENTS)}")
    if not np.isfinite(scale) or scale < 0:
        raise ValueError(f"environment scale must be a finite number >= 0, got {scale}")
    if kind == "studio":
        return {"type": "envmap", "bitmap": mi.Bitmap(studio_map()), "scale": float(scale)}
    return {"type": "sunsky", "sun_direction": mi.ScalarVector3f(*SUN_DIRECTION), "turbidity": 3.0,
            "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], SUNSKY_ROTATE_X),
            "sun_scale": float(scale), "sky_scale": float(scale)}


#: The choices for a lit sphere (``none``: its directional light alone) and the default, where it helps a
#: material read (a metal under one light is a black ball with one highlight).
SPHERE_ENVIRONMENTS, DEFAULT_SPHERE_ENVIRONMENT = ENVIRONMENTS + ("none",), "studio"
#: Radiance scale of each environment beside the spheres' directional light (irradiance pi).
SPHERE_SCALE = {"studio": 0.6, "sunsky": 0.5}
#: Samples per pixel of the environment term, rendered at 1/SPHERE_SUBSAMPLING of the sphere's resolution
#: and upsampled (4x the samples for the time of 16 at full resolution: less grain); fixed seed, so a
#: picture does not flicker when a parameter changes and two BSDFs' spheres share their sample pattern.
SPHERE_SPP, SPHERE_SUBSAMPLING = 64, 2


def sphere_emitters(kind: str) -> dict:
    """The ``load_dict`` emitters of a :data:`SPHERE_ENVIRONMENTS` entry at its :data:`SPHERE_SCALE` (none: ``{}``)."""
    if kind not in SPHERE_ENVIRONMENTS:
        raise ValueError(f"environment '{kind}' is not one of {', '.join(SPHERE_ENVIRONMENTS)}")
    return {} if kind == "none" else {"environment": environment_emitter(kind, SPHERE_SCALE[kind])}


def sphere_scene_dict(bsdf, res: int, emitters: dict, integrator: dict, distance: float = 4.0,
                      fov: float = 40.0) -> dict:
    """A unit ``sphere`` with ``bsdf`` seen from ``(0, 0, distance)`` (``fov`` degrees, x axis), a box-filtered
    ``res`` x ``res`` film, for ``mi.load_dict``: the camera of the viewer's and ``lobes``' spheres."""
    return {"type": "scene", "integrator": integrator,
            "sensor": {"type": "perspective", "fov": float(fov), "fov_axis": "x",
                       "to_world": mi.ScalarTransform4f().look_at([0, 0, distance], [0, 0, 0], [0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}},
                       "sampler": {"type": "independent"}},
            "shape": {"type": "sphere", "bsdf": bsdf}, **emitters}


class SphereEnvironment:
    """The light an environment adds to a unit sphere: Mitsuba's ``direct`` integrator (emitter and BSDF
    sampling, MIS), emitters hidden (0 off the sphere).

    The rasterizer lights with point, directional and constant emitters only, so a rasterized lit sphere
    is its directional-light picture plus this term. Parameters changed in place on the shared BSDF are
    seen on the next :meth:`render` (its kernel stays warm).
    """

    def __init__(self, bsdf, kind: str, res: int, distance: float = 4.0, fov: float = 40.0):
        self.kind, self.res = kind, res
        factor = SPHERE_SUBSAMPLING if res % SPHERE_SUBSAMPLING == 0 else 1
        self.scene = mi.load_dict(sphere_scene_dict(bsdf, res // factor, sphere_emitters(kind),
                                                    {"type": "direct", "hide_emitters": True}, distance, fov))

    def render(self) -> np.ndarray:
        """The environment's light on the sphere, ``(res, res, 3) float32`` linear, 0 off the sphere."""
        image = np.asarray(mi.render(self.scene, spp=SPHERE_SPP, seed=0), dtype=np.float32)[..., :3]
        return upsample(np.nan_to_num(image, nan=0.0, posinf=0.0), self.res)


def upsample(image, res: int) -> np.ndarray:
    """A ``(n, n, c)`` image resampled bilinearly (pixel centres aligned, edges clamped) to ``(res, res, c)``."""
    n = image.shape[0]
    if n == res:
        return image
    at = np.clip((np.arange(res) + 0.5) * n / res - 0.5, 0, n - 1)
    lo = np.floor(at).astype(int)
    hi = np.minimum(lo + 1, n - 1)
    w = (at - lo).astype(np.float32)
    rows = image[lo] * (1 - w)[:, None, None] + image[hi] * w[:, None, None]
    return (rows[:, lo] * (1 - w)[None, :, None] + rows[:, hi] * w[None, :, None]).astype(np.float32)
