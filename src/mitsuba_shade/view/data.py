"""The numbers and images behind the viewer's plots: pure functions of loaded BSDFs, no Bokeh.

The in-plane curve, the slice image, the albedo and the metric are the
functions of :mod:`mitsuba_shade.compare.lobes` (the ``lobes`` command's), so
the page and the figures of ``mitsuba-shade lobes`` show the same numbers. The
lit sphere and the 3D lobe are rendered by the rasterizer
(:mod:`mitsuba_shade.raster`): the sphere with its ``bsdf`` model (the BSDF
evaluated per fragment), the lobe as a mesh shaded with the ``classic`` model.

Kernels stay warm: a :class:`LitSphere` keeps one :class:`raster.Renderer`
per BSDF, a parameter change reaches the BSDF through ``mi.traverse`` +
``params.update()`` (values opaque to the JIT), and the light direction is an
opaque value of the rasterizer, so moving a slider or the light compiles
nothing new.
"""

from __future__ import annotations

import math

import numpy as np

from mitsuba_shade import environment as env
from mitsuba_shade.compare import lobes
from mitsuba_shade.io import InputError

#: Outgoing angles of the in-plane curve (every half degree).
POLAR_SAMPLES = 361
#: Incident angles of the albedo curve.
ALBEDO_ANGLES = np.linspace(0.0, 88.0, 23)
#: Quadrature of the page's metric: coarser than the lobes command's 128 x 256 (a live view; see
#: :func:`mitsuba_shade.compare.lobes.relative_l2` for the accuracy of the node counts).
METRIC_NODES = (64, 128)
SPHERE_RES = 256
LOBE_IMAGE_RES = 192
SLICE_RES = lobes.SLICE_RES


def polar_data(bsdf, theta_i_deg: float, phi_i_deg: float = 0.0, samples: int = POLAR_SAMPLES):
    """``(theta_o_deg, f cos theta_o)`` in the plane of incidence (azimuth ``phi_i_deg``), channel-averaged.

    ``theta_o < 0`` lies on the side of ``wi``, ``> 0`` on the mirror side;
    the values are Mitsuba's ``eval`` (which includes the cosine).
    """
    theta_o, curves = lobes.lobe_curves({"bsdf": bsdf}, [theta_i_deg], samples, phi_i_deg=phi_i_deg)
    return theta_o, curves["bsdf"][0]


def polar_xy(theta_o_deg, values, log: bool = False, floor: float | None = None):
    """Cartesian points of the polar plot: ``x = r sin theta_o``, ``y = r cos theta_o``.

    ``log``: the radius is the number of decades above ``floor`` (:data:`lobes.LOG_DECADES` below the peak
    when not given), 0 at or below it.
    """
    values = np.asarray(values, dtype=np.float64)
    if log:
        peak = float(np.max(values)) if values.size and np.max(values) > 0 else 1.0
        floor = floor or peak * 10.0 ** -lobes.LOG_DECADES
        radius = np.log10(np.maximum(values, floor) / floor)
    else:
        radius = values
    t = np.radians(theta_o_deg)
    return radius * np.sin(t), radius * np.cos(t)


def slice_data(bsdf, res: int = SLICE_RES):
    """The theta_h / theta_d slice image: :func:`mitsuba_shade.compare.lobes.slice_image` itself."""
    return lobes.slice_image(bsdf, res)


def albedo_data(bsdf, angles=ALBEDO_ANGLES, phi_i_deg: float = 0.0):
    """``(theta_i_deg, directional albedo)``: :func:`mitsuba_shade.compare.lobes.albedo_curve`."""
    return np.asarray(angles, dtype=np.float64), lobes.albedo_curve(bsdf, angles, phi_i_deg=phi_i_deg)


def metric(bsdf, reference, theta_i_deg: float, phi_i_deg: float = 0.0, nodes=METRIC_NODES) -> float:
    """The relative L2 difference at one incident angle: :func:`mitsuba_shade.compare.lobes.relative_l2`."""
    return lobes.relative_l2(bsdf, reference, [theta_i_deg], nodes[0], nodes[1], phi_i_deg=phi_i_deg)[
        float(theta_i_deg)]


def light_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """The direction a directional light travels, from where it comes: azimuth about the view axis
    (0: from the right, 90: from above) and elevation above the image plane (90: from the camera)."""
    for name, value in (("light azimuth", azimuth_deg), ("light elevation", elevation_deg)):
        if not math.isfinite(value):
            raise InputError(f"{name} must be a finite number of degrees, got {value}")
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    towards_light = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return -towards_light


def light_from_point(x: float, y: float) -> tuple[float, float]:
    """``(azimuth, elevation)`` of the light shining from the point ``(x, y)`` of the sphere's image
    (coordinates in sphere radii, the centre at 0): the sphere's normal there points at the light;
    outside the disc the light lies on the horizon (elevation 0)."""
    r2 = x * x + y * y
    z = math.sqrt(max(0.0, 1.0 - r2))
    if r2 > 1.0:
        x, y = x / math.sqrt(r2), y / math.sqrt(r2)
    return math.degrees(math.atan2(y, x)), math.degrees(math.atan2(z, math.hypot(x, y)))


def _sphere_mesh():
    import trimesh

    from mitsuba_shade import raster

    return raster.mesh_from_trimesh(trimesh.creation.icosphere(subdivisions=4), "sphere", use_normals=True)


#: The sphere's camera: on +z at distance 4, 40 degrees of view, so the sphere's radius is this fraction
#: of the image's half width.
SPHERE_CAMERA_DISTANCE, SPHERE_FOV = 4.0, 40.0


def sphere_radius_fraction() -> float:
    """The sphere's silhouette radius as a fraction of the image's half width (for light dragging)."""
    d = SPHERE_CAMERA_DISTANCE
    angular_radius = math.asin(1.0 / d)
    return math.tan(angular_radius) / math.tan(math.radians(SPHERE_FOV / 2))


#: The viewer's environment choices (``none``: the directional light alone) and the default.
ENVIRONMENT_CHOICES, DEFAULT_ENVIRONMENT = env.SPHERE_ENVIRONMENTS, env.DEFAULT_SPHERE_ENVIRONMENT


def environment_emitters(environment: str) -> dict:
    """The ``load_dict`` emitters of an :data:`ENVIRONMENT_CHOICES` entry (none: ``{}``)."""
    if environment not in ENVIRONMENT_CHOICES:
        raise InputError(f"environment '{environment}' is not one of {', '.join(ENVIRONMENT_CHOICES)}")
    return env.sphere_emitters(environment)


def _sphere_scene_dict(bsdf, res: int, emitters: dict, integrator: dict) -> dict:
    return env.sphere_scene_dict(bsdf, res, emitters, integrator, SPHERE_CAMERA_DISTANCE, SPHERE_FOV)


class LitSphere:
    """A unit sphere lit by one directional light, rasterized with the ``bsdf`` model at Phong frequency,
    plus (:meth:`render`'s ``environment``) an :class:`mitsuba_shade.environment.SphereEnvironment`.

    One :class:`raster.Renderer` for the BSDF given; :meth:`render` with a new light direction reuses it
    (the rasterizer passes the light as opaque values), and so does a parameter changed through
    ``mi.traverse(bsdf)`` + ``update()``. A new BSDF (another type, a string parameter) needs a new
    LitSphere.
    """

    _mesh = None

    def __init__(self, bsdf, res: int = SPHERE_RES):
        from mitsuba_shade import raster

        if LitSphere._mesh is None:
            LitSphere._mesh = _sphere_mesh()
        self.bsdf = bsdf
        camera = raster.Camera.look_at([0, 0, SPHERE_CAMERA_DISTANCE], [0, 0, 0], [0, 1, 0], SPHERE_FOV, res, res)
        light = raster.Light("directional", lobes.SPHERE_LIGHT_DIRECTION, lobes.SPHERE_LIGHT_IRRADIANCE)
        scene = raster.RasterScene([LitSphere._mesh], [raster.Material(bsdf=bsdf)], [light], camera,
                                   background=np.full(3, lobes.SPHERE_BACKGROUND))
        self.renderer = raster.Renderer(scene)
        self.res = res
        self._environments: dict[str, env.SphereEnvironment] = {}

    def render(self, direction=lobes.SPHERE_LIGHT_DIRECTION, environment: str = "none") -> np.ndarray:
        """The linear RGB image (res, res, 3) float32 under a light travelling along ``direction``, plus the
        light of ``environment`` (:data:`ENVIRONMENT_CHOICES`; ``none``: the directional light alone)."""
        from mitsuba_shade import raster

        self.renderer.scene.lights[0] = raster.Light("directional", direction, lobes.SPHERE_LIGHT_IRRADIANCE)
        image = self.renderer.render("phong", "bsdf")
        if environment == "none":
            return image
        if environment not in self._environments:
            environment_emitters(environment)  # an unknown name: the one-line InputError
            self._environments[environment] = env.SphereEnvironment(self.bsdf, environment, self.res,
                                                                    SPHERE_CAMERA_DISTANCE, SPHERE_FOV)
        return (image + self._environments[environment].render()).astype(np.float32)


#: The path-traced sphere: resolution, samples per pixel of each pass, and where it stops refining.
TRACE_RES, TRACE_SPP_PER_PASS, TRACE_MAX_SPP = 128, 4, 256


class TracedSphere:
    """The lit sphere path-traced by Mitsuba, refined pass by pass (:meth:`step`).

    The same unit sphere, camera and directional light as :class:`LitSphere`
    (Mitsuba's ``sphere`` shape, ``perspective`` sensor, ``directional``
    emitter of irradiance pi), the ``path`` integrator, a box pixel filter.
    Each pass renders :data:`TRACE_SPP_PER_PASS` samples per pixel with its
    own seed and the image is their running mean, so it converges to the
    rasterized sphere's picture (up to its one sample per pixel at the rim).
    """

    def __init__(self, bsdf, direction, res: int = TRACE_RES, spp_per_pass: int = TRACE_SPP_PER_PASS,
                 environment: str = "none"):
        import mitsuba as mi

        direction = np.asarray(direction, dtype=np.float64)
        if not np.all(np.isfinite(direction)) or np.linalg.norm(direction) == 0:
            raise InputError(f"light direction {direction.tolist()} must be finite and non-zero")
        self.spp_per_pass = spp_per_pass
        emitters = {"emitter": {"type": "directional", "direction": direction.tolist(),
                                "irradiance": {"type": "rgb", "value": [lobes.SPHERE_LIGHT_IRRADIANCE] * 3}},
                    **environment_emitters(environment)}
        self.scene = mi.load_dict(_sphere_scene_dict(bsdf, res, emitters,
                                                     {"type": "path", "max_depth": 3, "hide_emitters": True}))
        self.bsdf, self.direction, self.environment = bsdf, direction, environment
        self.total = None
        self.passes = 0

    def reset(self) -> None:
        """Start the running mean afresh (after the BSDF's parameters changed in place)."""
        self.total, self.passes = None, 0

    @property
    def spp(self) -> int:
        return self.passes * self.spp_per_pass

    def step(self) -> np.ndarray:
        """One more pass; returns the running mean (res, res, 3) float32, linear."""
        import mitsuba as mi

        image = np.asarray(mi.render(self.scene, spp=self.spp_per_pass, seed=self.passes), dtype=np.float64)
        self.total = image if self.total is None else self.total + image
        self.passes += 1
        return (self.total / self.passes)[..., :3].astype(np.float32)


def lobe_mesh(theta_o_deg, phi_o_deg, fcos):
    """The lobe surface ``r(wo) = f cos`` of :func:`lobes.lobe_surface` as vertices (n, 3) and faces (m, 3)."""
    t, p = np.meshgrid(np.radians(theta_o_deg), np.radians(phi_o_deg), indexing="ij")
    r = np.nan_to_num(np.asarray(fcos, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    vertices = np.stack([r * np.sin(t) * np.cos(p), r * np.sin(t) * np.sin(p), r * np.cos(t)], -1).reshape(-1, 3)
    rows, cols = t.shape
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (i * cols + j).ravel()
    b, c, d = a + 1, a + cols, a + cols + 1
    faces = np.concatenate([np.stack([a, c, d], -1), np.stack([a, d, b], -1)])
    return vertices, faces


def lobe_image(bsdf, theta_i_deg: float, phi_i_deg: float = 0.0, azimuth_deg: float = -60.0,
               elevation_deg: float = 25.0, res: int = LOBE_IMAGE_RES, colour=(0.35, 0.55, 0.9)):
    """The 3D lobe ``f cos`` over the hemisphere rasterized from a camera orbiting it.

    The lobe is scaled to a unit peak (the image shows its shape; the peak is
    in the plot's title), shaded with the ``classic`` model under a light at
    the camera, on a grey background, with the surface plane's grid left out.
    Returns ``(image (res, res, 3) float32, peak)``.
    """
    from mitsuba_shade import raster

    theta_o, phi_o, fcos = lobes.lobe_surface(bsdf, theta_i_deg, (31, 73), phi_i_deg=phi_i_deg)
    peak = float(np.nanmax(fcos)) if np.isfinite(fcos).any() else 0.0
    scale = 1.0 / peak if peak > 0 else 1.0
    vertices, faces = lobe_mesh(theta_o, phi_o, fcos * scale)
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    target = np.array([0.0, 0.0, 0.35])
    eye = target + 3.2 * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    camera = raster.Camera.look_at(eye, target, [0, 0, 1], 40.0, res, res)
    mesh = raster.Mesh(vertices, faces, None, None, "lobe")
    material = raster.Material(kd=np.asarray(colour), ks=np.full(3, 0.15), shininess=20.0)
    # The surface: a grey disc of radius 1.2 under the lobe, and the incident direction as a thin red bar.
    ring = np.linspace(0.0, 2 * np.pi, 65)[:-1]
    disc_vertices = np.concatenate([[[0.0, 0.0, -1e-3]], np.stack([1.2 * np.cos(ring), 1.2 * np.sin(ring),
                                                                    np.full(64, -1e-3)], -1)])
    disc_faces = np.stack([np.zeros(64, int), 1 + np.arange(64), 1 + (np.arange(64) + 1) % 64], -1)
    disc = raster.Mesh(disc_vertices, disc_faces, None, None, "surface")
    t, p = math.radians(theta_i_deg), math.radians(phi_i_deg)
    wi = np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])
    side = np.cross(wi, [0.0, 0.0, 1.0]) if theta_i_deg > 0 else np.array([0.0, 1.0, 0.0])
    side = 0.015 * side / np.linalg.norm(side)
    bar_vertices = np.array([side, -side, 1.1 * wi - side, 1.1 * wi + side])
    bar = raster.Mesh(bar_vertices, np.array([[0, 1, 2], [0, 2, 3]]), None, None, "incident")
    materials = [material, raster.Material(kd=np.full(3, 0.55)), raster.Material(kd=np.array([0.8, 0.1, 0.1]))]
    # light from above and behind the camera's left shoulder: the lobe's relief shows
    light_from = np.array([math.cos(a + 0.6), math.sin(a + 0.6), 1.4])
    light = raster.Light("directional", -light_from, 1.0)
    scene = raster.RasterScene([mesh, disc, bar], materials, [light], camera, ambient=np.full(3, 0.3),
                               background=np.full(3, 0.93))
    image = raster.Renderer(scene, normals="angle").render("gouraud", "classic")
    return np.asarray(image, dtype=np.float32), peak


#: Entries of the sRGB encoding table of :func:`rgba_image`: linear steps of 1/16383 move the 8-bit code by
#: at most 12.92 * 255 / 16383 = 0.2 levels (the curve's steepest slope, at 0), so the table rounds as the
#: curve itself would to within one level, at a tenth of the cost of evaluating it per pixel.
SRGB_TABLE_SIZE = 16384
_SRGB_TABLE = None


def rgba_image(linear) -> np.ndarray:
    """A linear RGB image (h, w, 3) as Bokeh's ``image_rgba`` array: (h, w) uint32, sRGB, rows bottom-up."""
    from mitsuba_shade.compare import plotting

    global _SRGB_TABLE
    if _SRGB_TABLE is None:
        levels = np.arange(SRGB_TABLE_SIZE) / (SRGB_TABLE_SIZE - 1)
        _SRGB_TABLE = np.round(plotting.srgb(levels) * 255.0).astype(np.uint8)
    linear = np.nan_to_num(np.asarray(linear, dtype=np.float32), nan=0.0)
    index = np.clip(linear * (SRGB_TABLE_SIZE - 1) + 0.5, 0, SRGB_TABLE_SIZE - 1).astype(np.int32)
    encoded = _SRGB_TABLE[index]
    rgba = np.empty(encoded.shape[:2] + (4,), np.uint8)
    rgba[..., :3] = encoded
    rgba[..., 3] = 255
    return np.ascontiguousarray(rgba[::-1]).view(np.uint32).reshape(encoded.shape[:2])
