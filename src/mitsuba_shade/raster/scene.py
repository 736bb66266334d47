"""What the rasterizer draws, as plain NumPy arrays: meshes, materials, lights, camera.

A :class:`RasterScene` is built either from a Mitsuba scene
(:func:`from_mitsuba`, reading the same objects the path tracer uses) or from
arrays the user holds (:func:`mesh_from_trimesh`, :class:`Camera`,
:class:`Light`). :func:`prepare` turns it into device arrays once; rendering
a frame then touches only those.

Material mapping (documented contract of the ``classic`` and ``toon`` models)
----------------------------------------------------------------------------
* ``phong`` BSDF: kd = ``diffuse_reflectance``, ks = ``specular_reflectance``,
  shininess = ``exponent`` (the plugin's ``classic_coefficients()``). A
  textured kd or ks (of ``phong``, ``toon`` and ``cooktorrance``: the plugin's
  ``classic_textures()``) is looked up at each shading point's uv, in RGB
  variants: at the face centroid (flat), the vertices (Gouraud) or each
  fragment (Phong); a textured exponent gives its mean.
* ``toon`` BSDF: kd = ``reflectance``, ks = ``specular_reflectance`` (0
  without a highlight), and the plugin's ``bands``, ``smooth`` and
  ``highlight_cos`` (the same hard band the plugin has). Other materials in
  the toon model light the highlight where the classic lobe is above half its peak.
* ``cooktorrance`` BSDF (no classic ks or exponent), and any BSDF not
  declaring ``capabilities.classic`` other than a plain ``diffuse``: kd, ks and
  shininess of the ``phong`` fitted to it (:mod:`mitsuba_shade.raster.fallback`:
  fitted on first use in a classic or toon frame, cached per BSDF, said once
  on stderr; a strip labels such panels "(fitted phong)"), keeping a kd texture
  the plugin reports; where the fit fails, the defaults below.
* ``ward`` BSDF: kd, ks = its reflectances, shininess = 2/alpha^2 - 2 (the
  Phong exponent of the same lobe width).
* In general: any plugin declaring ``capabilities.classic`` gives its
  ``classic_coefficients()`` (the plugin base's protocol; ``None`` entries keep
  the defaults below, ks then 0).
* Mitsuba's ``diffuse``: kd = its ``reflectance.value`` when a constant, else
  0.5 grey; ks = 0 (no highlight); shininess 30.
* ka = kd (the ambient colour is the diffuse colour); Ia = the ``constant``
  emitter's radiance; Id = Is = each light's :attr:`Light.classic_intensity`,
  without per-fragment distance falloff (the OpenGL-style classic formula
  of docs/conventions.md). For
  lights read from a Mitsuba scene that is ``I / (pi r2)`` for a point light
  of intensity I, with r2 the area-weighted mean squared distance from the
  light to the meshes' surface, and ``E / pi`` for a directional light of
  irradiance E: the value for which the classic diffuse term ``kd Id (l.n)``
  equals the radiance of a Lambertian surface of albedo kd at the scene's
  typical distance, so classic, toon and bsdf pictures share one exposure. (A
  point light scaled for the path tracer inside a Cornell box is much closer
  to the box's centre than to its walls; without falloff, ``I / (pi d^2)`` at
  the centre lit every wall as brightly as the nearest and blew them to white.) Lights built by hand default to ``classic_intensity = intensity``.

For the ``bsdf`` model the shape's BSDF object is evaluated itself; its
ambient term is the ``constant`` radiance times the BSDF's directional albedo
at the view direction (what a uniform environment gives an unoccluded
surface; see :mod:`mitsuba_shade.raster.shade`). Shadows and occlusion are not
computed by the rasterizer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.errors import InputError, SceneError  # noqa: F401 (importable from here)
from mitsuba_shade.raster import fallback
from mitsuba_shade.raster import normals as normals_mod
from mitsuba_shade.raster.camera import Camera

#: Tessellation of analytic spheres by default (icosphere subdivision N: 20 x 4^N triangles, here 5120).
SPHERE_SUBDIVISIONS = 4
#: The range of ``subdivisions`` (0: the 20-triangle icosahedron; 7: 327,680 triangles per sphere).
MAX_SUBDIVISIONS = 7
#: Segments of a tessellated disk.
DISK_SEGMENTS = 64
NORMAL_SOURCES = ("auto", "file") + normals_mod.WEIGHTINGS


@dataclass
class Light:
    """A light of the rasterizer.

    Attributes
    ----------
    kind : 'point' or 'directional'
    vector : (3,) float, the position (point) or the direction the light travels (directional)
    intensity : (3,) float, radiant intensity (point, W/sr) or irradiance (directional)
    classic_intensity : (3,) float, Id = Is of the classic and toon models
        (default: ``intensity``; see the module docstring for scenes)
    """

    kind: str
    vector: np.ndarray
    intensity: np.ndarray
    classic_intensity: np.ndarray | None = None

    def __post_init__(self):
        if self.kind not in ("point", "directional"):
            raise SceneError(f"light kind must be 'point' or 'directional', got '{self.kind}'")
        self.vector = np.asarray(self.vector, dtype=np.float64).reshape(3)
        self.intensity = np.broadcast_to(np.asarray(self.intensity, dtype=np.float64), (3,)).copy()
        if self.classic_intensity is None:
            self.classic_intensity = self.intensity.copy()
        self.classic_intensity = np.broadcast_to(np.asarray(self.classic_intensity, dtype=np.float64), (3,)).copy()
        self.check()
        if self.kind == "directional":
            norm = np.linalg.norm(self.vector)
            if norm == 0:
                raise SceneError("directional light has a zero direction")
            self.vector = self.vector / norm

    def check(self, name: str | None = None) -> None:
        """Raise :class:`SceneError` for a NaN/Inf position or direction, or a NaN, Inf or negative intensity.

        A negative intensity would give negative pixels and NaN ones NaN pixels;
        zero is allowed (a light switched off).
        """
        what = f"{self.kind} light" + (f" '{name}'" if name else "")
        if not np.all(np.isfinite(self.vector)):
            raise SceneError(f"{what} has NaN or Inf position/direction {self.vector.tolist()}")
        for label, value in (("intensity", self.intensity), ("classic_intensity", self.classic_intensity)):
            value = np.asarray(value, dtype=np.float64)
            if not (np.all(np.isfinite(value)) and np.all(value >= 0)):
                raise SceneError(f"{what} has {label} {value.tolist()}; allowed: finite values >= 0")


def _finite_colour(value, label, what):
    """``value`` as a (3,) float64 colour, or a SceneError naming ``what`` when it is NaN, Inf or negative."""
    try:
        colour = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).copy()
    except (TypeError, ValueError):
        raise SceneError(f"{what}: {label} must be one value or three, got {value!r}") from None
    if not (np.all(np.isfinite(colour)) and np.all(colour >= 0)):
        raise SceneError(f"{what}: {label} {colour.tolist()} must be finite and >= 0 (NaN or negative "
                         "values give NaN or negative pixels)")
    return colour


@dataclass
class Material:
    """Shading parameters of one mesh (see the module docstring for the mapping).

    Attributes
    ----------
    kd, ks : (3,) float, diffuse and specular coefficients of classic/toon
    shininess : float > 0
    bands : int >= 1, toon bands; smooth : float >= 0, toon band-edge ramp width
    highlight_cos : float or None, n.h above which the toon highlight is lit
        (None: where the classic lobe ``(n.h)^shininess`` is above half its peak)
    kd_texture, ks_texture : mi.Texture or None, textures that replace kd / ks
        where given: evaluated at each shading point's uv (face centroid, vertex
        or fragment, by frequency), negative or NaN values read as 0
    bsdf : mi.BSDF or None, evaluated by the ``bsdf`` model
    albedo_tables : dict time -> (64, 3) float32, the BSDF's directional-albedo
        tables for the ``bsdf`` model's ambient term, one per frame time, filled
        on first use (recreate the Material if the BSDF's parameters change)
    needs_fit : bool, the BSDF gives no classic specular coefficient: the
        classic and toon models first fill kd, ks, shininess from its fitted
        phong (:mod:`mitsuba_shade.raster.fallback`); fitted : bool, they did
    """

    kd: np.ndarray = field(default_factory=lambda: np.full(3, 0.5))
    ks: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shininess: float = 30.0
    bands: int = 4
    smooth: float = 0.0
    highlight_cos: float | None = None
    kd_texture: object = None
    ks_texture: object = None
    bsdf: object = None
    albedo_tables: dict = field(default_factory=dict)
    needs_fit: bool = False
    fitted: bool = False

    def __post_init__(self):
        self.check()

    def check(self, name: str = "material") -> None:
        """Raise :class:`SceneError` naming ``name`` for NaN, Inf or negative coefficients.

        kd and ks must be finite and >= 0 (else the classic and toon models give
        NaN or negative pixels), shininess finite and > 0, bands an integer >= 1,
        smooth finite and >= 0, highlight_cos None or finite.
        """
        self.kd = _finite_colour(self.kd, "kd", name)
        self.ks = _finite_colour(self.ks, "ks", name)
        if not (np.isfinite(self.shininess) and self.shininess > 0):
            raise SceneError(f"{name}: shininess {self.shininess} must be finite and > 0")
        if isinstance(self.bands, bool) or not float(self.bands).is_integer() or self.bands < 1:
            raise SceneError(f"{name}: bands {self.bands} must be an integer >= 1")
        if not (np.isfinite(self.smooth) and self.smooth >= 0):
            raise SceneError(f"{name}: smooth {self.smooth} must be finite and >= 0")
        if self.highlight_cos is not None and not np.isfinite(self.highlight_cos):
            raise SceneError(f"{name}: highlight_cos {self.highlight_cos} must be finite")


@dataclass
class Mesh:
    """One triangle mesh in world space.

    Attributes
    ----------
    positions : (n, 3) float32
    faces : (m, 3) uint32, counter-clockwise seen from the outside
    normals : (n, 3) float32 or None, vertex normals from the file
    uvs : (n, 2) float32 or None
    name : str, for messages
    colors : (n, 3) float32 or None, per-vertex colours (a Mitsuba mesh's
        ``vertex_color`` attribute): the kd (and ka) of the classic and toon
        models where given; the bsdf model ignores them
    """

    positions: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    name: str = "mesh"
    colors: np.ndarray | None = None

    def __post_init__(self):
        positions = np.asarray(self.positions, dtype=np.float64)
        if positions.size % 3:
            raise SceneError(f"mesh '{self.name}' positions must be (n, 3), got shape {positions.shape}")
        positions = positions.reshape(-1, 3)
        if not np.all(np.isfinite(positions)):
            bad = int((~np.isfinite(positions)).any(axis=1).sum())
            raise SceneError(f"mesh '{self.name}' has {bad} vertices with NaN or Inf coordinates; fix or remove them")
        if np.abs(positions).max(initial=0.0) > np.finfo(np.float32).max:
            raise SceneError(f"mesh '{self.name}' has coordinates beyond the float32 range (3.4e38)")
        self.positions = positions.astype(np.float32)
        self.faces = _face_indices(self.faces, len(self.positions), self.name)
        if self.normals is not None:
            self.normals = np.asarray(self.normals, dtype=np.float32).reshape(-1, 3)
            if self.normals.shape != self.positions.shape or not np.all(np.isfinite(self.normals)):
                raise SceneError(f"mesh '{self.name}' has vertex normals of the wrong shape or with NaN/Inf")
        if self.uvs is not None:
            self.uvs = np.asarray(self.uvs, dtype=np.float32).reshape(-1, 2)
            if len(self.uvs) != len(self.positions) or not np.all(np.isfinite(self.uvs)):
                raise SceneError(f"mesh '{self.name}' has uvs of the wrong shape or with NaN/Inf")
        if self.colors is not None:
            self.colors = np.asarray(self.colors, dtype=np.float32).reshape(-1, 3)
            if (self.colors.shape != self.positions.shape or not np.all(np.isfinite(self.colors))
                    or np.any(self.colors < 0)):
                raise SceneError(f"mesh '{self.name}' has vertex colours of the wrong shape, NaN/Inf or negative")


def _face_indices(faces, vertex_count: int, name: str) -> np.ndarray:
    """``faces`` as (m, 3) uint32, or a SceneError naming the mesh.

    Allowed: integer arrays, or float arrays whose values are all integral
    (e.g. read with ``np.loadtxt``), each index in [0, vertex_count). Refused
    (never truncated): fractional, NaN or Inf values, negative or too large
    indices, a size that is not a multiple of 3.
    """
    array = np.asarray(faces)
    if array.dtype == bool or not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise SceneError(f"mesh '{name}' faces must be integer vertex indices, got dtype {array.dtype}")
    if array.size % 3:
        raise SceneError(f"mesh '{name}' faces must be (m, 3) vertex indices, got shape {array.shape}")
    array = array.reshape(-1, 3)
    if np.issubdtype(array.dtype, np.floating):
        if not np.all(np.isfinite(array)):
            raise SceneError(f"mesh '{name}' has NaN or Inf face indices")
        if not np.all(array == np.round(array)):
            bad = array[array != np.round(array)].ravel()[0]
            raise SceneError(f"mesh '{name}' has a non-integer face index {bad}; faces must be integer vertex "
                             "indices (refused rather than truncated)")
    if len(array) and (array.min() < 0 or array.max() >= vertex_count):
        bad = array.min() if array.min() < 0 else array.max()
        raise SceneError(f"mesh '{name}' has face index {bad:g} outside its {vertex_count} vertices "
                         f"(allowed: 0 to {vertex_count - 1})")
    return array.astype(np.uint32)


@dataclass
class RasterScene:
    """Everything a frame needs, on the host.

    Attributes
    ----------
    meshes : list of Mesh; materials : list of Material, one per mesh
    lights : list of Light
    ambient : (3,) float, Ia (the constant emitter's radiance)
    background : (3,) float, colour of uncovered pixels
    camera : Camera
    parameter_map : dict, ``mi.traverse`` key -> (what, index): the Mitsuba
        scene parameters the rasterizer reads, filled by :func:`from_mitsuba`
        (what: 'light_intensity', 'light_position', 'ambient' (index None),
        'vertex_positions', 'vertex_normals', 'vertex_colors'; index: of the
        light or mesh). :meth:`Renderer.render_tensor` reads these keys from
        the parameters it is given; BSDF parameters need no entry, since the
        ``bsdf`` model evaluates the scene's BSDF objects themselves.
    """

    meshes: list
    materials: list
    lights: list
    camera: Camera
    ambient: np.ndarray = field(default_factory=lambda: np.zeros(3))
    background: np.ndarray = field(default_factory=lambda: np.zeros(3))
    parameter_map: dict = field(default_factory=dict)

    def check(self) -> None:
        """Raise :class:`SceneError` for a light, material or ambient term that would give NaN or negative pixels.

        Run again by :class:`~mitsuba_shade.raster.Renderer` (attributes may have been changed after construction).
        """
        if len(self.materials) != len(self.meshes):
            raise SceneError(f"the scene has {len(self.meshes)} meshes but {len(self.materials)} materials; "
                             "give one material per mesh")
        for mesh, material in zip(self.meshes, self.materials):
            material.check(f"the material of mesh '{mesh.name}'")
        for light in self.lights:
            light.check()
        self.ambient = _finite_colour(self.ambient, "ambient", "the scene")
        self.background = _finite_colour(self.background, "background", "the scene")

    def check_lit(self) -> None:
        """Raise :class:`SceneError` if no light and no ambient term would light anything."""
        if not self.lights and not np.any(np.asarray(self.ambient) > 0):
            raise SceneError("the scene has no point, directional or constant emitter: the image would be black; "
                             "add e.g. <emitter type=\"point\"> to the scene")


def mesh_from_trimesh(mesh, name: str = "trimesh", use_normals: bool = False) -> Mesh:
    """A :class:`Mesh` from a ``trimesh.Trimesh`` (vertex normals kept only if ``use_normals``)."""
    normals = np.asarray(mesh.vertex_normals, dtype=np.float32) if use_normals else None
    uvs = None
    visual = getattr(mesh, "visual", None)
    if visual is not None and getattr(visual, "uv", None) is not None:
        uvs = np.asarray(visual.uv, dtype=np.float32)
    return Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), normals, uvs, name)


# --- reading a Mitsuba scene --------------------------------------------------

def _vector(value) -> np.ndarray:
    return np.asarray(value, dtype=np.float64).ravel()


def _color(value) -> np.ndarray:
    return np.broadcast_to(_vector(value), (3,)).astype(np.float64).copy() if np.size(value) in (1, 3) else None


def _matrix(transform) -> np.ndarray:
    return np.asarray(transform.matrix, dtype=np.float64).reshape(4, 4)


def camera_from_sensor(sensor) -> Camera:
    """The :class:`Camera` of a Mitsuba ``perspective`` sensor (to_world, fov, clips, film size)."""
    if sensor.class_name() != "PerspectiveCamera":
        raise SceneError(f"the rasterizer needs a perspective sensor, got {sensor.class_name()}; "
                         "use <sensor type=\"perspective\">")
    params = mi.traverse(sensor)
    if abs(float(params["principal_point_offset_x"][0])) > 0 or abs(float(params["principal_point_offset_y"][0])) > 0:
        raise SceneError("the rasterizer does not support a principal point offset; remove it from the sensor")
    width, height = (int(v) for v in sensor.film().crop_size())
    return Camera(_matrix(sensor.world_transform()), float(params["x_fov"][0]), width, height,
                  float(params["near_clip"]), float(params["far_clip"]))


def material_from_bsdf(bsdf) -> Material:
    """The classic/toon coefficients of a Mitsuba BSDF (mapping in the module docstring).

    A plugin whose declaration has ``capabilities.classic`` reports its
    coefficients through the plugin base's classic coefficients protocol,
    ``classic_coefficients()`` (and with ``capabilities.toon``,
    ``toon_coefficients()``: bands, smooth, highlight cos). A textured
    kd or ks of a plugin is kept as the texture itself (``classic_textures()``),
    looked up at each shading point's uv in RGB variants; kd and ks also hold
    the texture's mean as a grey where it provides one (``bitmap``,
    ``checkerboard``), else the default of :class:`Material` (kd 0.5 grey,
    ks 0, shininess 30). A textured exponent gives its mean.
    """
    material = Material(bsdf=bsdf)
    declared = getattr(bsdf, "declaration", None) if bsdf is not None else None
    capabilities = getattr(declared, "capabilities", None)
    if capabilities is not None and capabilities.classic:
        kd, ks, shininess = bsdf.classic_coefficients()
        material.kd_texture, material.ks_texture = bsdf.classic_textures()
        if kd is not None:
            material.kd = kd
        material.ks = ks if ks is not None else np.zeros(3)
        if shininess is not None:
            material.shininess = float(shininess)
        if capabilities.toon:
            bands, smooth, highlight_cos = bsdf.toon_coefficients()
            material.bands, material.smooth, material.highlight_cos = int(bands), float(smooth), float(highlight_cos)
        material.needs_fit = fallback.needs_fit(bsdf, ks)
        return material

    params = mi.traverse(bsdf) if bsdf is not None else {}
    keys = set(params.keys()) if bsdf is not None else set()

    def constant(name):
        key = f"{name}.value"
        if key in keys:
            value = _color(params[key])
            if value is not None and np.all(np.isfinite(value)):
                return value
        return None

    kd = constant("diffuse_reflectance")
    kd = kd if kd is not None else constant("reflectance")
    if kd is not None:
        material.kd = kd
    material.needs_fit = fallback.needs_fit(bsdf, None)
    return material


def check_subdivisions(subdivisions) -> int:
    """``subdivisions`` as an int in 0..:data:`MAX_SUBDIVISIONS`, or :class:`InputError` naming the range."""
    if isinstance(subdivisions, bool) or not isinstance(subdivisions, (int, np.integer)) \
            or not 0 <= subdivisions <= MAX_SUBDIVISIONS:
        raise InputError(f"subdivisions must be an integer from 0 to {MAX_SUBDIVISIONS}, got {subdivisions!r}")
    return int(subdivisions)


def _tessellate(shape, name, subdivisions: int = SPHERE_SUBDIVISIONS):
    """Triangles of an analytic shape (sphere: an icosphere of ``subdivisions``, disk) or a SceneError naming it."""
    kind = shape.class_name()
    to_world = _matrix(mi.traverse(shape)["to_world"]) if "to_world" in mi.traverse(shape).keys() else None
    if kind == "Sphere" and to_world is not None:
        from mitsuba_shade.raster.tessellate import icosphere  # NumPy: no trimesh (SciPy) import at start-up

        local, faces = icosphere(subdivisions)
        normals_local = local.copy()
    elif kind == "Disk" and to_world is not None:
        angle = np.linspace(0, 2 * np.pi, DISK_SEGMENTS, endpoint=False)
        local = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([np.cos(angle), np.sin(angle), 0 * angle], 1)])
        ring = np.arange(DISK_SEGMENTS)
        faces = np.stack([np.zeros_like(ring), ring + 1, (ring + 1) % DISK_SEGMENTS + 1], axis=1)
        normals_local = np.tile([0.0, 0.0, 1.0], (len(local), 1))
    else:
        raise SceneError(
            f"shape '{name}' ({kind}) is not a triangle mesh and the rasterizer tessellates only sphere and disk; "
            "convert it to a mesh (e.g. export it as .ply/.obj with trimesh) or remove it")
    positions = local @ to_world[:3, :3].T + to_world[:3, 3]
    normals_world = normals_local @ np.linalg.inv(to_world[:3, :3])
    normals_world /= np.linalg.norm(normals_world, axis=1, keepdims=True)
    return Mesh(positions, faces, normals_world, None, name)


def mesh_from_shape(shape, index: int = 0, subdivisions: int = SPHERE_SUBDIVISIONS) -> Mesh:
    """The world-space :class:`Mesh` of a Mitsuba shape (meshes as is; sphere and disk tessellated,
    a sphere as an icosphere of ``subdivisions``: 20 x 4^subdivisions triangles)."""
    name = shape.id() or f"{shape.class_name()} #{index}"
    if not shape.is_mesh():
        return _tessellate(shape, name, subdivisions)
    positions = np.asarray(shape.vertex_positions_buffer(), dtype=np.float32).reshape(-1, 3)
    faces = np.asarray(shape.faces_buffer(), dtype=np.uint32).reshape(-1, 3)
    normals = None
    if shape.has_vertex_normals():
        normals = np.asarray(shape.vertex_normals_buffer(), dtype=np.float32).reshape(-1, 3)
    uvs = None
    if shape.has_vertex_texcoords():
        uvs = np.asarray(shape.vertex_texcoords_buffer(), dtype=np.float32).reshape(-1, 2)
    colors = None
    if shape.has_attribute("vertex_color"):
        colors = np.asarray(mi.traverse(shape)["vertex_color"], dtype=np.float32).reshape(-1, 3)
    return Mesh(positions, faces, normals, uvs, name, colors)


def from_mitsuba(scene, subdivisions: int = SPHERE_SUBDIVISIONS) -> RasterScene:
    """Read a loaded Mitsuba scene (``mi.load_file`` / ``mi.load_dict``) for the rasterizer.

    ``subdivisions``: the icosphere subdivision of ``sphere`` shapes (20 x 4^N
    triangles; default :data:`SPHERE_SUBDIVISIONS`, 5120 triangles). Coarse
    spheres (1 or 2) are where flat, Gouraud and Phong shading differ visibly.

    Uses the first sensor, every shape (meshes; sphere and disk tessellated,
    anything else refused with a :class:`SceneError` naming it), ``point`` and
    ``directional`` emitters, and a ``constant`` emitter as ambient and
    background. Other emitters are refused.
    """
    sensors = scene.sensors()
    if not sensors:
        raise SceneError("the scene has no sensor; add a <sensor type=\"perspective\">")
    subdivisions = check_subdivisions(subdivisions)
    camera = camera_from_sensor(sensors[0])
    meshes, materials = [], []
    for index, shape in enumerate(scene.shapes()):
        if shape.is_emitter():
            raise SceneError(f"shape '{shape.id() or index}' is an area light, which the rasterizer does not support; "
                             "use point or directional emitters")
        meshes.append(mesh_from_shape(shape, index, subdivisions))
        _check_bsdf_values(shape.bsdf(), f"the BSDF of shape '{meshes[-1].name}'")
        material = material_from_bsdf(shape.bsdf())
        material.check(f"the BSDF of shape '{meshes[-1].name}'")
        materials.append(material)
    lights, ambient = [], np.zeros(3)
    for emitter in scene.emitters():
        kind = emitter.class_name()
        params = mi.traverse(emitter)
        try:
            if kind == "PointLight":
                lights.append(Light("point", _vector(params["position"]), _color(params["intensity.value"])))
            elif kind == "DirectionalEmitter":
                direction = _matrix(emitter.world_transform())[:3, :3] @ np.array([0.0, 0.0, 1.0])
                lights.append(Light("directional", direction, _color(params["irradiance.value"])))
        except SceneError as exc:
            raise SceneError(f"emitter '{emitter.id() or kind}': {exc}") from None
        if kind in ("PointLight", "DirectionalEmitter"):
            continue
        if kind == "ConstantBackgroundEmitter":
            ambient = ambient + _color(params["radiance.value"])
        else:
            raise SceneError(f"emitter {kind} is not supported by the rasterizer; "
                             "use point, directional or constant emitters")
    _finite_colour(ambient, "radiance", "the constant emitter")
    _set_classic_intensities(lights, meshes)
    return RasterScene(meshes, materials, lights, camera, ambient, ambient.copy(), parameter_map(scene))


#: The ``mi.traverse`` parameter names the rasterizer reads, per object kind:
#: (class name, parameter) -> what it sets (see :attr:`RasterScene.parameter_map`).
_READ_PARAMETERS = {
    ("PointLight", "intensity.value"): "light_intensity",
    ("PointLight", "position"): "light_position",
    ("DirectionalEmitter", "irradiance.value"): "light_intensity",
    ("ConstantBackgroundEmitter", "radiance.value"): "ambient",
    ("mesh", "vertex_positions"): "vertex_positions",
    ("mesh", "vertex_normals"): "vertex_normals",
    ("mesh", "vertex_color"): "vertex_colors",
}


def parameter_map(scene) -> dict:
    """``mi.traverse(scene)`` key -> (what, index) for every parameter the rasterizer reads from the scene.

    Light and mesh indices follow :func:`from_mitsuba`: lights in the order of
    the point and directional emitters, meshes in the order of the shapes.
    Tessellated shapes (sphere, disk) have no entries: their triangles are not
    scene parameters. Keys are matched by the object that owns them (so objects
    without an id, whose keys Mitsuba names ``object_<address>``, work too).
    """
    params = mi.traverse(scene)
    lights = [e for e in scene.emitters() if e.class_name() in ("PointLight", "DirectionalEmitter")]
    owners = {}  # id(object) -> (kind, index)
    for index, shape in enumerate(scene.shapes()):
        if shape.is_mesh():
            owners[id(shape)] = ("mesh", index)
    for index, light in enumerate(lights):
        owners[id(light)] = (light.class_name(), index)
    for emitter in scene.emitters():
        if emitter.class_name() == "ConstantBackgroundEmitter":
            owners[id(emitter)] = ("ConstantBackgroundEmitter", None)
    # Key prefix of each owner, from its own (undotted) parameters such as 'sampling_weight'.
    prefixes = {}
    for key in params.keys():
        node = params.properties[key][2]
        if id(node) in owners and "." in key:
            prefixes[key.rsplit(".", 1)[0]] = owners[id(node)]
    result = {}
    for key in params.keys():
        for (kind, name), what in _READ_PARAMETERS.items():
            if key.endswith("." + name) and prefixes.get(key[:-len(name) - 1], (None,))[0] == kind:
                result[key] = (what, prefixes[key[:-len(name) - 1]][1])
    return result


def _check_bsdf_values(bsdf, what) -> None:
    """Refuse a BSDF whose constant parameters are NaN or Inf, or whose reflectances are negative.

    Mitsuba checks reflectances at load, but not values changed afterwards
    (``mi.traverse``); the ``bsdf`` model evaluates the BSDF itself, which would
    then give NaN or negative pixels.
    """
    if bsdf is None:
        return
    params = mi.traverse(bsdf)
    for key in params.keys():
        value = params[key]
        if not (isinstance(value, (float, int)) or (dr.is_array_v(value) and dr.is_float_v(value))):
            continue
        if dr.is_array_v(value) and dr.width(value) > 16:  # a bitmap texture's data: not a constant
            continue
        array = np.asarray(value, dtype=np.float64).ravel()
        if not np.all(np.isfinite(array)):
            raise SceneError(f"{what}: parameter '{key}' is {array.tolist()}; NaN or Inf would give NaN pixels")
        if key.endswith("reflectance.value") and np.any(array < 0):
            raise SceneError(f"{what}: parameter '{key}' is {array.tolist()}; reflectances must be >= 0")


def _set_classic_intensities(lights, meshes) -> None:
    """Id of the classic/toon models for scene lights: Lambertian-equivalent at the meshes' mean squared distance.

    A point light gets ``I / (pi r2)``, ``r2`` the area-weighted mean of the squared distance from the light
    to the meshes' surface (:func:`mean_squared_distance`); a directional light ``E / pi``.
    """
    for light in lights:
        if light.kind == "directional":
            light.classic_intensity = light.intensity / np.pi
        else:
            distance2 = mean_squared_distance(meshes, light.vector)
            if distance2 is not None:
                light.classic_intensity = light.intensity / (np.pi * max(distance2, 1e-12))


def mean_squared_distance(meshes, point):
    """The area-weighted mean of ``|p - point|^2`` over the surface of ``meshes`` (None: no area).

    Exact per triangle: ``|c - point|^2 + sum_k |v_k - c|^2 / 12``, with c its centroid and v_k its corners
    (the second moment of a uniform point on a triangle). Where the meshes have no area (degenerate or
    none), the squared distance to the centre of their bounding box, or None without vertices.
    """
    point = np.asarray(point, dtype=np.float64)
    total_area = total = 0.0
    corners = []
    for mesh in meshes:
        if len(mesh.positions) == 0 or len(mesh.faces) == 0:
            continue
        v = np.asarray(mesh.positions, dtype=np.float64)[np.asarray(mesh.faces)]  # (f, 3, 3)
        corners.append(v.reshape(-1, 3))
        centroid = v.mean(axis=1)
        area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
        second = np.sum((centroid - point) ** 2, axis=1) + np.sum((v - centroid[:, None]) ** 2, axis=(1, 2)) / 12
        total_area += float(area.sum())
        total += float(np.dot(area, second))
    if total_area > 0:
        return total / total_area
    points = [m.positions for m in meshes if len(m.positions)]
    if not points:
        return None
    stacked = np.concatenate(points)
    centre = 0.5 * (stacked.min(axis=0) + stacked.max(axis=0))
    return float(np.sum((point - centre) ** 2))


# --- device arrays -------------------------------------------------------------

@dataclass
class DeviceScene:
    """The concatenated meshes of a scene as Dr.Jit arrays (built by :func:`prepare`).

    Attributes
    ----------
    positions : mi.Point3f of width n (world); normals : mi.Vector3f of width n (unit)
    uvs : mi.Point2f of width n
    faces : list of 3 mi.UInt32 of width m
    face_normals : mi.Vector3f of width m (Newell, unit); face_centroids : mi.Point3f of width m
    face_uvs : mi.Point2f of width m (centroid uv)
        Flat shading's points: one per *polygon* (see :func:`flat_polygons`), so every face of a
        polygon carries its polygon's normal, area-weighted centroid and centroid uv.
    face_polygon : mi.UInt32 of width m, the polygon of each face; polygon_count : int
        These five are computed on first use (from ``flat_source``, the host arrays): finding the
        polygons is the costliest part of the upload (18 ms at 10k triangles, 240 ms at 100k), and
        only flat shading and differentiable frames read them.
    vertex_shape, face_shape : mi.UInt32, mesh index of each vertex / face
    vertex_source : mi.UInt32 of width n, the vertex of the concatenated input
        meshes each device vertex comes from (they differ where creases split vertices)
    source_offsets : list of int, the first input vertex of each mesh in that concatenation
    colors : mi.Color3f of width n or None (no mesh has vertex colours; the
        others get kd there), see :attr:`Mesh.colors`
    """

    positions: object
    normals: object
    uvs: object
    faces: list
    vertex_shape: object
    face_shape: object
    vertex_source: object = None
    source_offsets: list = field(default_factory=list)
    colors: object = None
    # (positions, faces, uvs, face_shape) on the host, until the flat points are made
    flat_source: tuple = field(default=(), repr=False)
    _flat: dict = field(default_factory=dict, repr=False)

    def _flat_points(self) -> dict:
        if not self._flat:
            positions, faces, uvs, face_shape = self.flat_source
            faces = faces.astype(np.int64)
            polygon = flat_polygons(positions, faces, face_shape)
            if len(faces):
                fnormals, centroids, face_uvs = polygon_points(positions, faces, uvs, polygon)
            else:
                fnormals, centroids, face_uvs = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 2))
            self._flat.update(face_normals=_device_vectors(fnormals, mi.Vector3f),
                              face_centroids=_device_vectors(centroids, mi.Point3f),
                              face_uvs=_device_vectors(face_uvs, mi.Point2f),
                              face_polygon=mi.UInt32(polygon.astype(np.uint32)),
                              polygon_count=int(polygon.max()) + 1 if len(polygon) else 0)
            dr.eval(self._flat["face_normals"], self._flat["face_centroids"], self._flat["face_uvs"],
                    self._flat["face_polygon"])
            self.flat_source = ()
        return self._flat

    face_normals = property(lambda self: self._flat_points()["face_normals"])
    face_centroids = property(lambda self: self._flat_points()["face_centroids"])
    face_uvs = property(lambda self: self._flat_points()["face_uvs"])
    face_polygon = property(lambda self: self._flat_points()["face_polygon"])
    polygon_count = property(lambda self: self._flat_points()["polygon_count"])


def _device_vectors(array, kind):
    """An (n, k) host array as a Dr.Jit vector type ``kind`` (float32)."""
    array = np.ascontiguousarray(np.asarray(array, dtype=np.float32))
    return kind(*(mi.Float(array[:, c]) for c in range(array.shape[1])))


#: Two faces sharing an edge are one flat polygon where their unit normals' dot product is at least
#: 1 - this, and the line between their centroids leaves their plane by at most this (its sine).
COPLANAR_TOLERANCE = 1e-5


def flat_polygons(positions: np.ndarray, faces: np.ndarray, face_shape: np.ndarray | None = None,
                  tolerance: float = COPLANAR_TOLERANCE) -> np.ndarray:
    """The flat polygon of each face: faces of one mesh joined across shared edges where coplanar.

    A rectangle stored as two triangles is one polygon: flat shading evaluates it
    once (at its area-weighted centroid), not once per triangle, which under a
    point light would draw a seam along the diagonal. Faces of different meshes
    (``face_shape``) never join; vertices at the same position count as one (a
    mesh split at uv seams still joins). A curved mesh (an icosphere) has no two
    coplanar neighbours: every face is its own polygon.

    Parameters
    ----------
    positions : (n, 3) float; faces : (m, 3) int; face_shape : (m,) int or None (one mesh)

    Returns
    -------
    (m,) int64 polygon labels 0 .. k-1
    """
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    if m == 0:
        return np.zeros(0, np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    shape = np.zeros(m, np.int64) if face_shape is None else np.asarray(face_shape, np.int64)
    vertex_shape = np.full(len(positions), -1, np.int64)
    vertex_shape[faces] = shape[:, None]
    if np.array_equal(vertex_shape[faces], np.broadcast_to(shape[:, None], faces.shape)):
        # Each vertex in one mesh (as prepare concatenates them): ids per vertex, 6x fewer rows than corners.
        used = vertex_shape >= 0
        ids = np.zeros(len(positions), np.int64)
        ids[used] = _row_ids(np.column_stack([positions[used], vertex_shape[used]]))
        vertex = ids[faces]
    else:  # a vertex shared by two meshes' faces: one id per (position, mesh) of each corner
        corners = positions[faces].reshape(-1, 3)
        vertex = _row_ids(np.column_stack([corners, np.repeat(shape, 3)])).reshape(m, 3)
    start, end = vertex.reshape(-1), np.roll(vertex, -1, axis=1).reshape(-1)  # edges (0 1), (1 2), (2 0)
    # Each edge as one integer (low id, high id): one stable argsort, the order a lexsort of the pairs gives.
    edges = np.minimum(start, end) * (int(vertex.max()) + 1) + np.maximum(start, end)
    owner = np.repeat(np.arange(m), 3)
    order = np.argsort(edges, kind="stable")
    edges, owner = edges[order], owner[order]
    shared = edges[1:] == edges[:-1]
    a, b = owner[:-1][shared], owner[1:][shared]
    normals = normals_mod.face_normals(positions, faces)
    centroids = positions[faces].mean(axis=1)
    between = centroids[b] - centroids[a]
    distance = np.linalg.norm(between, axis=1)
    joined = ((normals[a] * normals[b]).sum(axis=1) >= 1.0 - tolerance) \
        & (np.abs((normals[a] * between).sum(axis=1)) <= tolerance * np.maximum(distance, 1e-30))
    a, b = a[joined], b[joined]
    labels = np.arange(m)
    while True:  # connected components: propagate the smallest label, with pointer jumping
        low = np.minimum(labels[a], labels[b])
        new = labels.copy()
        np.minimum.at(new, a, low)
        np.minimum.at(new, b, low)
        new = new[new]
        if np.array_equal(new, labels):
            break
        labels = new
    return np.unique(labels, return_inverse=True)[1].astype(np.int64)


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """One id per distinct row of ``rows`` ((k, c) float): equal rows (by value) get equal ids.

    What ``np.unique(rows, axis=0, return_inverse=True)`` gives, by a column-wise lexsort: that one
    sorts the rows as opaque records, 30 ms of every frame's start-up for 10k triangles (this: 3 ms).
    """
    if len(rows) == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    ids = np.empty(len(rows), np.int64)
    ids[order] = np.concatenate([[0], np.cumsum(np.any(ordered[1:] != ordered[:-1], axis=1))])
    return ids


def polygon_points(positions: np.ndarray, faces: np.ndarray, uvs: np.ndarray, polygon: np.ndarray):
    """Each face's flat shading point from its polygon: (normals (m, 3), centroids (m, 3), uvs (m, 2)).

    The polygon's normal is its summed Newell vector, normalised; its centroid and uv are the faces'
    centroids weighted by their areas (a face of zero area: its own centroid).
    """
    count = int(polygon.max()) + 1
    newell = normals_mod.newell_vectors(positions, faces)
    area = np.linalg.norm(newell, axis=1)
    sums = np.zeros((count, 3))
    np.add.at(sums, polygon, newell)
    total = np.zeros(count)
    np.add.at(total, polygon, area)
    centroid, uv = positions[faces].mean(axis=1), uvs[faces].mean(axis=1)
    weighted_c, weighted_uv = np.zeros((count, 3)), np.zeros((count, 2))
    np.add.at(weighted_c, polygon, centroid * area[:, None])
    np.add.at(weighted_uv, polygon, uv * area[:, None])
    has_area = (total > 0)[polygon][:, None]
    safe = np.where(total > 0, total, 1.0)[:, None]
    length = np.linalg.norm(sums, axis=1, keepdims=True)
    normals = np.where(length > 0, sums / np.where(length > 0, length, 1.0), 0.0)[polygon]
    return (normals, np.where(has_area, (weighted_c / safe)[polygon], centroid),
            np.where(has_area, (weighted_uv / safe)[polygon], uv))


def mesh_normals(mesh: Mesh, source: str = "auto", crease_angle: float | None = None):
    """Vertex normals for a mesh, possibly splitting vertices at creases.

    Parameters
    ----------
    source : 'auto' (file normals if present, else angle-weighted), 'file', or a
        weighting ('uniform', 'area', 'angle') to recompute them
    crease_angle : float degrees or None; with a value, vertices are split along
        edges sharper than it before averaging (ignored for file normals)

    Returns
    -------
    positions (k, 3) float32, faces (m, 3) uint32, normals (k, 3) float32,
    uvs (k, 2) float32 or None
    """
    return _mesh_normals(mesh, source, crease_angle)[:4]


def _mesh_normals(mesh: Mesh, source: str = "auto", crease_angle: float | None = None):
    """:func:`mesh_normals`, plus the input vertex of each output vertex ((k,) int64)."""
    identity = np.arange(len(mesh.positions))
    if source not in NORMAL_SOURCES:
        raise InputError(f"normals must be one of {', '.join(NORMAL_SOURCES)}, got '{source}'")
    if source == "file" and mesh.normals is None:
        raise InputError(f"mesh '{mesh.name}' has no vertex normals in its file; use normals='auto'")
    if mesh.normals is not None and source in ("auto", "file"):
        return mesh.positions, mesh.faces, mesh.normals, mesh.uvs, identity
    weighting = normals_mod.DEFAULT_WEIGHTING if source in ("auto", "file") else source
    positions, faces, uvs = mesh.positions, mesh.faces.astype(np.int64), mesh.uvs
    source_vertex = identity
    if crease_angle is not None and len(faces):
        positions, faces, source_vertex = normals_mod.split_creases(positions, faces, crease_angle)
        uvs = None if uvs is None else uvs[source_vertex]
    normals = normals_mod.vertex_normals(positions, faces, weighting)
    return positions, faces.astype(np.uint32), normals.astype(np.float32), uvs, source_vertex


def prepare(scene: RasterScene, normals: str = "auto", crease_angle: float | None = None) -> DeviceScene:
    """Concatenate the scene's meshes, compute normals, and upload everything once."""
    parts = [_mesh_normals(m, normals, crease_angle) for m in scene.meshes]
    offset = source_offset = 0
    all_p, all_f, all_n, all_uv, v_shape, f_shape, sources, source_offsets = [], [], [], [], [], [], [], []
    has_colors = any(m.colors is not None for m in scene.meshes)
    all_colors = []
    for index, (p, f, n, uv, source_vertex) in enumerate(parts):
        mesh = scene.meshes[index]
        sources.append(source_vertex + source_offset)
        source_offsets.append(source_offset)
        source_offset += len(mesh.positions)
        if has_colors:
            colors = mesh.colors[source_vertex] if mesh.colors is not None else np.tile(
                np.asarray(scene.materials[index].kd, np.float32), (len(p), 1))
            all_colors.append(colors)
        all_p.append(p)
        all_f.append(f.astype(np.int64) + offset)
        all_n.append(n)
        all_uv.append(uv if uv is not None else np.zeros((len(p), 2), np.float32))
        v_shape.append(np.full(len(p), index, np.uint32))
        f_shape.append(np.full(len(f), index, np.uint32))
        offset += len(p)
    cat = lambda arrays, cols: (np.concatenate(arrays) if arrays else np.zeros((0, cols)))  # noqa: E731
    positions, faces, vnormals, uvs = cat(all_p, 3), cat(all_f, 3).astype(np.int64), cat(all_n, 3), cat(all_uv, 2)
    vertex_shape = np.concatenate(v_shape) if v_shape else np.zeros(0, np.uint32)
    face_shape = np.concatenate(f_shape) if f_shape else np.zeros(0, np.uint32)
    vec = _device_vectors
    device = DeviceScene(
        positions=vec(positions, mi.Point3f), normals=vec(vnormals, mi.Vector3f), uvs=vec(uvs, mi.Point2f),
        faces=[mi.UInt32(np.ascontiguousarray(faces[:, c].astype(np.uint32))) for c in range(3)],
        vertex_shape=mi.UInt32(vertex_shape), face_shape=mi.UInt32(face_shape),
        vertex_source=mi.UInt32(np.concatenate(sources).astype(np.uint32) if sources else np.zeros(0, np.uint32)),
        source_offsets=source_offsets,
        colors=vec(np.concatenate(all_colors), mi.Color3f) if has_colors else None,
        # Kept compact (float32, uint32) until the flat points are made.
        flat_source=(np.asarray(positions, np.float32), faces.astype(np.uint32), np.asarray(uvs, np.float32),
                     face_shape))
    dr.eval(device.positions, device.normals, device.uvs, device.faces, device.vertex_shape, device.face_shape,
            device.vertex_source)
    if device.colors is not None:
        dr.eval(device.colors)
    return device


def to_mitsuba_mesh(mesh: Mesh, bsdf=None, with_normals: bool = True, face_normals: bool = False,
                    name: str | None = None):
    """A ``mi.Mesh`` holding ``mesh`` (for ``mi.load_dict``), so both renderers see the same triangles.

    Parameters
    ----------
    bsdf : mi.BSDF or None (Mitsuba's default diffuse)
    with_normals : bool, store vertex normals (the file's, else angle-weighted)
    face_normals : bool, Mitsuba's ``face_normals`` flag (flat shading in the path tracer)
    """
    normals = mesh.normals if mesh.normals is not None else normals_mod.vertex_normals(mesh.positions, mesh.faces)
    store_normals = with_normals and not face_normals
    props = mi.Properties()
    props["face_normals"] = bool(face_normals)
    if bsdf is not None:
        props["bsdf"] = bsdf
    result = mi.Mesh(name or mesh.name, len(mesh.positions), len(mesh.faces), props,
                     has_vertex_normals=store_normals)
    params = mi.traverse(result)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(mesh.positions, dtype=np.float32).ravel())
    params["faces"] = mi.UInt32(np.ascontiguousarray(mesh.faces, dtype=np.uint32).ravel())
    if store_normals:
        params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, dtype=np.float32).ravel())
    params.update()
    return result
