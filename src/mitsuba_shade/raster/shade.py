"""Shading models (*what* is computed), independent of the frequency (*where*).

Each model is a :class:`ShadingModel` subclass registered with
:func:`register_model` (adding a model is one class); :func:`shade` looks the
model up by name. Every model maps a batch of :class:`ShadingPoints` (face centroids for flat,
vertices for Gouraud, fragments for Phong) to linear RGB radiance:

* ``classic`` -- :func:`mitsuba_shade.brdf.classic.direct` per light, plus ka Ia
* ``toon``    -- :func:`mitsuba_shade.brdf.classic.toon_direct` per light, plus ka Ia
* ``bsdf``    -- the mesh's Mitsuba BSDF: ``bsdf.eval(ctx, si, wo)`` (f cos) times
  the point light's intensity / r^2 (or the directional irradiance), plus the
  ambient term Ia times the BSDF's directional albedo at ``wi``, which is what
  a uniform environment of radiance Ia gives an unoccluded surface. The albedo
  is tabulated once per material against cos(theta_i) (:func:`albedo_table`,
  quasi-Monte Carlo with the BSDF's own sampling), only for materials that are
  visible in a frame with a constant emitter, and interpolated per shading
  point: no noise in the picture, about 0.2% error. The table is taken at uv = (0.5,
  0.5) and azimuth 0, so for textured or anisotropic BSDFs it is an approximation.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import measure
from mitsuba_shade.brdf import clamp, classic, finite_or_zero
from mitsuba_shade.brdf.phong import half_vector
from mitsuba_shade.errors import InputError
from mitsuba_shade.raster import fallback

#: The least cosine between the ``bsdf`` model's shading normal and the view direction (see
#: :func:`visible_normal`).
VIEW_COS_MIN = 1e-3
#: Directional-albedo table of the ``bsdf`` model's ambient term: cos(theta_i)
#: entries, and low-discrepancy BSDF samples per entry (see :func:`albedo_table`).
ALBEDO_TABLE_SIZE = 64
ALBEDO_TABLE_SAMPLES = 4096


@dataclass
class ShadingPoints:
    """Where to evaluate a model, k points at once.

    Attributes
    ----------
    position : mi.Point3f of width k, world space
    normal : mi.Vector3f of width k, unit shading normal
    uv : mi.Point2f of width k
    shape : mi.UInt32 of width k, mesh index (into the scene's materials)
    color : mi.Color3f of width k or None, the vertex colour there (replaces kd
        in the classic and toon models)
    """

    position: object
    normal: object
    uv: object
    shape: object
    color: object = None

    def take(self, index) -> "ShadingPoints":
        """The points at ``index`` (mi.UInt32)."""
        color = None if self.color is None else dr.gather(mi.Color3f, self.color, index)
        return ShadingPoints(dr.gather(mi.Point3f, self.position, index), dr.gather(mi.Vector3f, self.normal, index),
                             dr.gather(mi.Point2f, self.uv, index), dr.gather(mi.UInt32, self.shape, index), color)


def _light_direction(light, position):
    """Unit direction to the light, and the factor the intensity is divided by (r^2 or 1)."""
    if light.kind == "point":
        to_light = _opaque_point(light.vector) - position
        distance2 = dr.squared_norm(to_light)
        return to_light * dr.rsqrt(distance2), distance2
    if dr.is_array_v(light.vector):  # a Dr.Jit vector (differentiable frames): unit length by contract
        direction = -mi.Vector3f(light.vector)
    else:
        direction = mi.Vector3f(*(dr.opaque(mi.Float, -float(v)) for v in light.vector))
    return direction + dr.zeros(mi.Vector3f, dr.width(position)), mi.Float(1.0)


def visible_normal(n, view):
    """The shading normal ``n`` (unit) bent towards the unit ``view`` direction where it faces away from the eye.

    An interpolated vertex normal can face away from the eye near a silhouette
    although the triangle itself faces the eye (its geometric normal does):
    the view direction is then below the shading horizon, ``wi.z <= 0``, where
    a Mitsuba BSDF's ``eval`` is 0 and its directional albedo too: a black
    point. Mitsuba's path tracer has the same zero there (its ``si.wi`` is below
    ``si.sh_frame`` at those hits, measured on the shading comparison), but
    only on a sliver of each silhouette pixel, which its film filter averages
    with the lit rest; the rasterizer's one sample at the pixel centre made
    the whole pixel black (144 pixels in the shading comparison at 480x200).
    Here ``n`` is moved in the plane of ``n`` and ``view`` (by
    ``(VIEW_COS_MIN - n . view) view``, then normalised) so that ``n . view``
    is at least ``VIEW_COS_MIN`` (just above the horizon: what the surface
    looks like at grazing view, as its neighbours inside the silhouette do);
    everywhere else ``n`` is unchanged.
    """
    cos = dr.dot(n, view)
    bent = dr.normalize(n + (VIEW_COS_MIN - cos) * view)
    return dr.select(cos < VIEW_COS_MIN, bent, n)


def _opaque_point(values):
    """A point as opaque scalars: kernels read it instead of compiling it in, so that a moving
    eye or light reuses the compiled kernels. A Dr.Jit point (of a differentiable frame) is used as is."""
    if dr.is_array_v(values):
        return mi.Point3f(values)
    return mi.Point3f(*(dr.opaque(mi.Float, float(v)) for v in values))


def _color(values):
    """A colour as opaque scalars, or a Dr.Jit colour (of a differentiable frame, which may carry gradients) as is.

    Opaque, not literals: a literal is compiled into the kernel, so every new
    kd, ks or light intensity (a slider of ``mitsuba-shade lab``) would compile
    the frame's kernels again; an opaque value is read by the same kernel."""
    if dr.is_array_v(values):
        return mi.Color3f(values)
    return mi.Color3f(*(dr.opaque(mi.Float, float(v)) for v in np.broadcast_to(values, (3,))))


def _scalar(value):
    """A material's number (shininess, highlight cos) as an opaque scalar (see :func:`_color`); a Dr.Jit value as is."""
    return value if dr.is_array_v(value) else dr.opaque(mi.Float, float(value))


def _has_ambient(ambient) -> bool:
    """Whether the ambient radiance may be nonzero (a Dr.Jit value always counts: its gradient may be wanted)."""
    return dr.is_array_v(ambient) or bool(np.any(np.asarray(ambient) > 0))


#: Textures whose ``eval`` returns their ``value`` parameter as it is (RGB variants), whatever its width.
UNIFORM_TEXTURES = ("UniformSpectrum", "SRGBReflectanceSpectrum")


def _uniform_textures(material) -> list:
    """``mi.traverse`` of each uniform texture of the material's BSDF (found once per material)."""
    found = getattr(material, "_uniform_textures", None)
    if found is None:
        found = []
        # Only AD variants have gradients to gather; spectral ones evaluate a texture's value, not return it.
        if dr.is_diff_v(mi.Float) and not mi.is_spectral:
            params = mi.traverse(material.bsdf)
            for key in params.keys():
                node = params.properties[key][2]
                if key.endswith(".value") and isinstance(node, mi.Texture) and node.class_name() in UNIFORM_TEXTURES:
                    texture_params = mi.traverse(node)
                    if "value" in texture_params.keys():
                        found.append(texture_params)
        material._uniform_textures = found
    return found


@contextmanager
def uniform_parameters_at_width(material, width: int):
    """While inside, the material's uniform textures that carry gradients hold their value gathered to ``width``.

    Why: a single value (width 1) that enters a wide expression is broadcast,
    and Dr.Jit's backward pass sums its adjoint over the width once per use
    (one kernel each, and each one recomputes the shading: 10 kernels for a
    cooktorrance alpha and colour under one light). A gathered copy has one
    adjoint per sample instead, which the gather's backward scatter-adds into
    the value: every parameter's gradient in the same backward kernel. The
    values and their gradients are the same (up to float summation order); the
    textures hold their own values again on exit, and their
    ``parameters_changed`` is not called (nothing changed).
    """
    swapped = []
    try:
        for texture_params in _uniform_textures(material):
            held = texture_params["value"]  # the texture's member itself: assigning to it changes this object
            if dr.grad_enabled(held) and dr.width(held) == 1 and width > 1:
                value = type(held)(held)  # the same variable, in an object of its own
                texture_params["value"] = dr.gather(type(value), value, dr.zeros(mi.UInt32, width))
                swapped.append((texture_params, value))
        yield
    finally:
        for texture_params, value in swapped:
            texture_params["value"] = value


class ShadingModel:
    """A shading model (*what* is computed): one class, registered by :func:`register_model`.

    Subclasses set ``name`` and implement :meth:`shade` for the points of one
    material. Everything a model needs arrives as arguments (no state between
    frames): ``points`` (:class:`ShadingPoints` of width k), the mesh's
    :class:`~mitsuba_shade.raster.scene.Material`, the lights, the ambient
    radiance Ia ((3,) float or a Dr.Jit colour), the eye position, the frame's
    ``time`` and ``fresh_albedo`` (see :func:`shade`). Returns mi.Color3f of width k.
    """

    name = ""

    def shade(self, points: "ShadingPoints", material, lights, ambient, eye, time=0.0, fresh_albedo=False):
        raise NotImplementedError


#: name -> model instance; :data:`MODELS` lists the names.
REGISTRY: dict[str, ShadingModel] = {}


def register_model(cls):
    """Class decorator: register a :class:`ShadingModel` subclass under its ``name``."""
    if not cls.name or cls.name in REGISTRY:
        raise ValueError(f"shading model name {cls.name!r} is empty or taken; taken: {', '.join(REGISTRY)}")
    REGISTRY[cls.name] = cls()
    return cls


@register_model
class ClassicModel(ShadingModel):
    """I = ka Ia + sum over lights of :func:`mitsuba_shade.brdf.classic.direct` (kd, ks, shininess of the material).

    Id = Is is each light's ``classic_intensity``, with no per-fragment falloff. For a point light read from
    a Mitsuba scene it is ``I / (pi r2)``, r2 the area-weighted mean squared distance from the light to the
    meshes' surface (:func:`mitsuba_shade.raster.scene.mean_squared_distance`): a Lambertian surface of albedo
    kd at that distance has the radiance ``kd Id (l.n)``, so a light scaled for the path tracer exposes the
    classic panels as it does the bsdf one. (Taken at the distance to the meshes' centre instead, a point
    light near a Cornell box's ceiling lit every wall as if it were that close, and blew them to white.)
    A directional light of irradiance E gives ``E / pi``.
    """

    name = "classic"

    def direct(self, cos_ln, cos_nh, kd, ks, material, intensity):
        return classic.direct(cos_ln, cos_nh, kd, ks, _scalar(material.shininess), intensity)

    def shade(self, points, material, lights, ambient, eye, time=0.0, fresh_albedo=False):
        material = fallback.classic_material(material)  # a BSDF without classic coefficients: its fitted phong
        n = dr.normalize(points.normal)
        view = dr.normalize(_opaque_point(eye) - points.position)
        kd = _color(material.kd)
        if points.color is not None:  # vertex colours: OpenGL's colour material, kd = ka = the colour
            kd = mi.Color3f(points.color)
        kd = _coefficient(kd, material.kd_texture, points, time)
        result = classic.ambient(kd, _color(ambient))
        ks = _coefficient(_color(material.ks), material.ks_texture, points, time)
        for light in lights:
            direction, _ = _light_direction(light, points.position)
            half, _ = half_vector(direction, view)
            cos_ln, cos_nh = dr.dot(direction, n), dr.dot(n, half)
            result += self.direct(cos_ln, cos_nh, kd, ks, material, _color(light.classic_intensity))
        return result


@register_model
class ToonModel(ClassicModel):
    """The classic model with l.n replaced by its band (:func:`mitsuba_shade.brdf.classic.toon_direct`)."""

    name = "toon"

    def direct(self, cos_ln, cos_nh, kd, ks, material, intensity):
        highlight_cos = material.highlight_cos
        if highlight_cos is None:
            highlight_cos = classic.half_peak_cos(material.shininess)
        return classic.toon_direct(cos_ln, cos_nh, kd, ks, _scalar(highlight_cos), intensity, material.bands,
                                   material.smooth)


@register_model
class BsdfModel(ShadingModel):
    """The mesh's Mitsuba BSDF: ``eval`` (f cos) x intensity / r^2, plus Ia x its directional albedo."""

    name = "bsdf"

    def shade(self, points, material, lights, ambient, eye, time=0.0, fresh_albedo=False):
        if material.bsdf is None:
            raise InputError("the bsdf model needs a Mitsuba BSDF on every mesh")
        eye = _opaque_point(eye)
        view = dr.normalize(eye - points.position)
        n = visible_normal(dr.normalize(points.normal), view)  # never below the view: a black silhouette
        si = dr.zeros(mi.SurfaceInteraction3f, dr.width(points.position))
        si.p = points.position
        si.n = n
        si.sh_frame = mi.Frame3f(n)
        si.uv = points.uv
        si.wi = si.sh_frame.to_local(view)
        si.t = dr.norm(eye - points.position)
        si.time = _opaque_time(time)
        ctx = mi.BSDFContext()
        result = dr.zeros(mi.Color3f, dr.width(points.position))
        if _has_ambient(ambient):
            if fresh_albedo:  # parameters may change between frames: tabulate now, on the device, with gradients
                table = albedo_table_device(material.bsdf, time=time)
            else:
                tables = material.albedo_tables  # once per material and time, on first use
                if float(time) not in tables:
                    tables[float(time)] = albedo_table(material.bsdf, time=time)
                table = tables[float(time)]
            result += _lookup_albedo(table, mi.Frame3f.cos_theta(si.wi)) * _color(ambient)
        with uniform_parameters_at_width(material, dr.width(points.position)):
            for light in lights:
                direction, falloff = _light_direction(light, points.position)
                value = material.bsdf.eval(ctx, si, si.sh_frame.to_local(direction))
                result += value * _color(light.intensity) * dr.rcp(falloff)
        return result


#: The registered models' names (those defined in this module; :data:`REGISTRY` holds any added later).
MODELS = tuple(REGISTRY)


def _shade_one_material(points: ShadingPoints, material, lights, ambient, eye, model, time=0.0,
                        fresh_albedo=False):
    return REGISTRY[model].shade(points, material, lights, ambient, eye, time, fresh_albedo)


def _opaque_time(time):
    """The frame's time as an opaque scalar, so that frames at other times reuse the compiled kernels."""
    return dr.opaque(mi.Float, float(time))


def _coefficient(constant, texture, points: ShadingPoints, time=0.0):
    """A classic/toon coefficient at ``points``: ``texture`` at their uv and ``time`` if given (RGB variants),
    else ``constant``.

    Texture values below 0 or NaN (which a plugin cannot always rule out at load,
    e.g. for a ``checkerboard``) read as 0, so the classic formula never gives a
    negative or NaN pixel.
    """
    if texture is None or not mi.is_rgb:
        return constant
    si = dr.zeros(mi.SurfaceInteraction3f, dr.width(points.position))
    si.uv = points.uv
    si.time = _opaque_time(time)
    value = mi.Color3f(texture.eval(si))
    return dr.select(value >= 0, value, 0.0)


def albedo_table(bsdf, size: int = ALBEDO_TABLE_SIZE, samples: int = ALBEDO_TABLE_SAMPLES,
                 time: float = 0.0) -> np.ndarray:
    """Directional albedo ``integral f cos dwo`` of ``bsdf`` at ``size`` values of cos(theta_i), at ``time``:
    :func:`mitsuba_shade.measure.albedo`'s ``qmc`` method (its error is stated there).

    Returns
    -------
    (size, 3) float32: row j at cos(theta_i) = j / (size - 1) (1e-4 for row 0,
    just above the horizon), the mean sampled weight of ``samples`` BSDF
    samples at uv = (0.5, 0.5), azimuth 0.

    The samples are the first points of the Halton sequence (bases 2 and 3 for
    the 2D sample, 5 for the lobe choice), the same for every row: a
    low-discrepancy set, whose error falls about as 1/samples instead of the
    1/sqrt(samples) of random samples. Measured against 2^18 random samples
    (phong exponent 3 to 300, roughplastic, roughconductor alpha 0.1 and 0.5,
    cooktorrance GGX): 4096 points err by at most 0.2% (mean 0.05%, at the
    reference's own noise), as 65536 random samples did. The sums are taken on
    the device (one block sum per row), so only the table comes back.
    """
    sums = albedo_table_device(bsdf, size, samples, time)
    dr.eval(sums)
    return np.stack([np.asarray(column, dtype=np.float64) for column in sums], axis=-1).astype(np.float32)


def albedo_table_device(bsdf, size: int = ALBEDO_TABLE_SIZE, samples: int = ALBEDO_TABLE_SAMPLES,
                        time: float = 0.0) -> list:
    """:func:`albedo_table` as three mi.Float columns of width ``size``, left on the device.

    Differentiable: the BSDF's sampled weights carry the gradients of its
    parameters, so a frame's ambient term follows a BSDF parameter being fitted
    (the sampled directions are held fixed: the derivative of the estimate, not
    of the sampling).
    """
    mu = dr.arange(mi.Float, size) * (1.0 / (size - 1))  # row j at cos(theta_i) = j / (size - 1)
    return measure.albedo_device(bsdf, mu, samples, time)


def _lookup_albedo(table, cos_theta):
    """Linear interpolation of an :func:`albedo_table` (or the columns of
    :func:`albedo_table_device`) at ``cos_theta`` (0 below the horizon)."""
    columns = [mi.Float(table[:, c]) for c in range(3)] if isinstance(table, np.ndarray) else list(table)
    size = dr.width(columns[0])
    x = clamp(cos_theta, 0.0, 1.0) * (size - 1)  # NaN: 0, and never a NaN converted to an index
    i0 = mi.UInt32(clamp(dr.floor(x), 0.0, size - 2.0))
    t = x - mi.Float(i0)
    channels = []
    for c in range(3):
        column = columns[c]
        a, b = dr.gather(mi.Float, column, i0), dr.gather(mi.Float, column, i0 + 1)
        channels.append(dr.select(cos_theta > 0, dr.lerp(a, b, t), 0.0))
    return mi.Color3f(*channels)


def shade(points: ShadingPoints, materials, lights, ambient, eye, model: str, time: float = 0.0,
          fresh_albedo: bool = False):
    """Radiance of ``model`` at every point, at ``time``.

    Parameters
    ----------
    points : ShadingPoints of width k
    materials : list of Material, indexed by ``points.shape``
    lights : list of Light
    ambient : (3,) float, Ia
    eye : (3,) float, camera position in world space
    model : 'classic', 'toon' or 'bsdf'
    time : float, the ``si.time`` of every texture and BSDF lookup (time-varying
        textures read it; everything else ignores it)
    fresh_albedo : bool, tabulate the bsdf model's directional albedo in this
        call, on the device and differentiably (:func:`albedo_table_device`),
        instead of once per material (:attr:`Material.albedo_tables`): for
        frames whose BSDF parameters change, e.g. in an optimisation

    Returns
    -------
    mi.Color3f of width k, linear.

    Points are grouped by mesh (a Python loop over meshes, not over points), so
    each mesh's BSDF is evaluated on all its points in one vectorised call.
    Radiance that is not finite (a NaN normal of a degenerate face, a BSDF
    answering NaN) is 0: a picture never holds a NaN
    (:func:`mitsuba_shade.brdf.finite_or_zero`).
    """
    if model not in REGISTRY:
        raise InputError(f"unknown shading model '{model}'; allowed: {', '.join(REGISTRY)}")
    k = dr.width(points.position)
    if len(materials) == 1:
        return finite_or_zero(_shade_one_material(points, materials[0], lights, ambient, eye, model, time,
                                                  fresh_albedo))
    result = dr.zeros(mi.Color3f, k)
    for index, material in enumerate(materials):
        selected = dr.compress(points.shape == index)
        if dr.width(selected) == 0:
            continue
        value = _shade_one_material(points.take(selected), material, lights, ambient, eye, model, time,
                                    fresh_albedo)
        dr.scatter(result, finite_or_zero(value), selected)
    return result
