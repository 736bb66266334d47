"""One lab page's state, on plain arrays: no Bokeh here.

The lab shows one object rasterized at the three shading *frequencies*
(flat, Gouraud, Phong) times the three *models* (classic, toon, bsdf): nine
panels (:data:`PANELS`) that share one visibility buffer (the geometry and
the camera change only with the tessellation), so a light drag or a
coefficient re-shades without rasterizing again.

Values from the page enter only through the ``set_*`` methods of
:class:`Lab`, with the raw value as the page sent it (a slider position, a
menu entry, a click's coordinates). Each parses its value (numbers through
:func:`mitsuba_shade.spec.to_number`: finite, no text evaluated), checks it
against the control's range or choices, and either applies it entirely and
returns the panels it changed, or raises :class:`~mitsuba_shade.io.InputError`
with the message the page shows and changes nothing.

Which control changes which panels (:data:`AFFECTS`): kd and ks are the
classic and toon models' coefficients (six panels), the exponent the classic
model's (three: the toon highlight is its own threshold), bands, smooth and
the highlight the toon model's only (three), a parameter of the
object's BSDF (its controls come from the plugin's declaration,
:func:`bsdf_controls`) the bsdf model's (three); the light and the
tessellation change all nine.

The object: an icosphere (subdivision 0 to 6) with the ``phong`` plugin by
default, or a mesh file (PLY, OBJ: read with trimesh) or a Mitsuba scene
(its shapes, with the first shape's BSDF; its sensor and emitters are replaced
by the lab's camera and light), scaled into the unit sphere. The light is a
point light at :data:`LIGHT_DISTANCE` in the direction the page chooses, of
intensity ``pi LIGHT_DISTANCE^2`` (a white Lambertian facing it has radiance
1 in the bsdf model) and classic intensity 1; a constant ambient
:data:`AMBIENT` lights the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mitsuba_shade.io import InputError

FREQUENCIES = ("flat", "gouraud", "phong")
MODELS = ("classic", "toon", "bsdf")
#: The nine panels, row by row: (frequency, model).
PANELS = tuple((f, m) for f in FREQUENCIES for m in MODELS)
#: Pixels of a panel's side (384^2: six such panels update within the lab's latency budget); ``--size`` changes it.
DEFAULT_SIZE = 384
SIZE_RANGE = (32, 1024)
#: Icosphere subdivisions offered (6: 81,920 triangles).
SUBDIVISION_RANGE = (0, 6)
DEFAULT_SUBDIVISION = 2
#: The camera: on +z at this distance, looking at the origin, with this horizontal field of view (degrees).
CAMERA_DISTANCE, CAMERA_FOV = 4.0, 34.0
#: The point light's distance from the origin, and the ambient (= background) radiance.
LIGHT_DISTANCE = 6.0
AMBIENT = 0.03
#: The light's direction ranges (degrees): azimuth from +x (the panel's right) toward the viewer, elevation up.
AZIMUTH_RANGE, ELEVATION_RANGE = (-360.0, 360.0), (-90.0, 90.0)
DEFAULT_LIGHT = (55.0, 30.0)
#: A point of a panel, in the panel's own units ([0, size] both ways): a drag may leave the panel, so more, but bounded.
POINT_LIMIT = 1e6
#: Which panels each control changes.
CLASSIC_MODELS, TOON_MODELS, BSDF_MODELS = ("classic", "toon"), ("toon",), ("bsdf",)
#: The per-pixel difference to Phong frequency is shown on this fixed scale (linear radiance at full colour).
DIFFERENCE_SCALE = 0.1
#: At most this many normals are drawn per panel (evenly taken from those facing the camera).
MAX_NORMALS = 400
#: Length of a drawn normal, in object units (the object fits the unit sphere).
NORMAL_LENGTH = 0.15
#: Rec. 709 luminance weights (linear RGB): the scanline's intensity.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
#: The Chevreul staircase: number of bars offered, and the display levels (sRGB-encoded) of the first and last bar.
BARS_RANGE, DEFAULT_BARS = (2, 16), 8
CHEVREUL_LEVELS = (0.2, 0.8)
#: The path-traced panel: samples per pixel per pass, and where it stops refining.
TRACE_SPP_PER_PASS, TRACE_MAX_SPP = 4, 256
#: Overlays: the names the page uses.
OVERLAYS = ("wireframe", "normals", "difference")


def _number(name: str, raw) -> float:
    from mitsuba_shade.spec import to_number

    if isinstance(raw, bool):
        raise InputError(f"{name} is {raw!r}; allowed: a finite number")
    return to_number(raw, name)


def _in_range(name: str, raw, low: float, high: float, unit: str = "") -> float:
    value = _number(name, raw)
    if not low <= value <= high:
        raise InputError(f"{name} is {value:g}; allowed: [{low:g}, {high:g}]{' ' + unit if unit else ''}")
    return value


def _choice(name: str, raw, choices):
    if isinstance(raw, bool) or raw not in list(choices):
        raise InputError(f"{name} is {raw!r}; allowed: {', '.join(map(str, choices))}")
    return raw


def _flag(name: str, raw) -> bool:
    if not isinstance(raw, bool):
        raise InputError(f"{name} is {raw!r}; allowed: true or false")
    return raw


@dataclass(frozen=True)
class Control:
    """One slider or menu of the page.

    ``kind``: ``number`` (a slider from ``start`` to ``end``, in log10 units
    where ``log``), ``int`` (an integer slider) or ``choice`` (a menu of
    ``choices``). ``low``/``high``/``low_open`` are the values allowed (a
    slider cannot leave its ends; a crafted message can, and is refused).
    """

    name: str
    kind: str
    default: object
    start: float = 0.0
    end: float = 1.0
    log: bool = False
    choices: tuple = ()
    label: str = ""

    @property
    def step(self) -> float:
        return 1.0 if self.kind == "int" else (self.end - self.start) / 200

    def position(self, value) -> float:
        """The slider position that shows ``value``."""
        value = float(value)
        if self.log:
            value = math.log10(max(value, 10.0 ** self.start))
        return min(max(value, self.start), self.end)

    def value(self, raw):
        """The value at the page's ``raw`` position or menu entry; InputError outside the control."""
        if self.kind == "choice":
            return _choice(f"'{self.name}'", raw, self.choices)
        name = f"'{self.name}'" + (" (log10)" if self.log else "")
        where = _number(name, raw)
        slack = 1e-9 * (self.end - self.start)  # the browser's rounding of a step may land a hair past an end
        if self.start - slack <= where <= self.end + slack:
            where = min(max(where, self.start), self.end)
        where = _in_range(name, where, self.start, self.end)
        if self.kind == "int":
            if where != round(where):
                raise InputError(f"{name} is {where:g}; allowed: an integer in [{self.start:g}, {self.end:g}]")
            return int(round(where))
        return 10.0 ** where if self.log else where


#: The classic and toon models' coefficients (kd, ks as greys).
CLASSIC_CONTROLS = (
    Control("kd", "number", 0.5, 0.0, 1.0, label="kd (diffuse)"),
    Control("ks", "number", 0.2, 0.0, 1.0, label="ks (specular)"),
    Control("exponent", "number", 30.0, 0.0, 3.0, log=True, label="exponent (log10)"),
    Control("bands", "int", 4, 1, 16, label="toon bands"),
    Control("smooth", "number", 0.0, 0.0, 0.25, label="toon smooth (band edge width)"),
    Control("highlight", "number", 0.95, 0.5, 1.0, label="toon highlight (n·h threshold)"),
)
#: control name -> the models whose panels it changes.
AFFECTS = {"kd": CLASSIC_MODELS, "ks": CLASSIC_MODELS, "exponent": ("classic",),
           "bands": TOON_MODELS, "smooth": TOON_MODELS, "highlight": TOON_MODELS}


def bsdf_controls(declaration, spec: dict) -> tuple:
    """The controls of a BSDF's parameters, read from its declaration (:mod:`mitsuba_shade.declaration`).

    Colours (``spectrum``) get a grey slider over [0, 1] within their range,
    numbers and textures a slider over their range (log where the useful range
    spans decades: the viewer's :func:`mitsuba_shade.view.params.slider_of`),
    integers an integer slider, booleans and strings with choices a menu.
    Files and free strings get none (the lab reads no file from the page).
    The default shown is the spec's value where it gives a number, else the declaration's.
    """
    from mitsuba_shade.view.params import slider_of

    controls = []
    for p in declaration.parameters:
        given = spec.get(p.name, p.default)
        if p.choices is not None:
            controls.append(Control(p.name, "choice", given if given in p.choices else p.choices[0],
                                    choices=tuple(p.choices), label=p.name))
        elif p.kind == "bool":
            controls.append(Control(p.name, "choice", "true" if given else "false", choices=("true", "false"),
                                    label=p.name))
        elif p.kind in ("spectrum", "texture", "float", "int"):
            slider, log = slider_of(p, declaration)  # the viewer's one slider rule, read from the declaration
            low, high = slider if slider is not None else (0.0, 1.0)
            number = _grey(given)
            if number is None:
                number = _grey(p.default)
            if number is None:
                number = low
            if log:
                controls.append(Control(p.name, "number", number, math.log10(low), math.log10(high), log=True,
                                        label=f"{p.name} (log10)"))
            else:
                controls.append(Control(p.name, "int" if p.kind == "int" else "number", number, float(low),
                                        float(high), label=p.name))
    return tuple(controls)


def _grey(value):
    """A number, or the mean of an ``rgb`` value, else None (a texture)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, dict) and value.get("type") == "rgb":
        return float(np.mean(value["value"]))
    return None


# --- the object -------------------------------------------------------------------------------------


@dataclass
class LabObject:
    """What the lab shows: meshes (world space, inside the unit sphere) and the BSDF spec they share.

    ``spec`` is a ``load_dict`` spec; ``editable`` is False where the BSDF has
    nested elements (textures) that the spec leaves out: then ``bsdf`` (as the
    file gave it) is shown and its controls are not offered.
    """

    label: str
    meshes: list | None  # None: the icosphere at the page's subdivision
    spec: dict = field(default_factory=lambda: {"type": "phong"})
    editable: bool = True
    bsdf: object = None


def _normalised(meshes):
    """The meshes moved and scaled together so that their bounding sphere is the unit sphere at the origin."""
    from mitsuba_shade.raster import Mesh

    points = np.concatenate([m.positions for m in meshes]).astype(np.float64)
    if len(points) == 0:
        raise InputError("the object has no vertices")
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    radius = float(np.max(np.linalg.norm(points - centre, axis=1)))
    if not radius > 0:
        raise InputError("the object has no extent (all its vertices coincide)")
    return [Mesh((m.positions - centre) / radius, m.faces, m.normals, m.uvs, m.name) for m in meshes]


def read_object(path) -> LabObject:
    """The :class:`LabObject` of a command-line file: ``.ply``/``.obj`` (trimesh) or ``.xml`` (a Mitsuba scene).

    Raises :class:`InputError` (one line, naming the file) for a missing,
    unreadable or empty file, a scene without shapes, or a shape the
    rasterizer cannot tessellate. Needs a Mitsuba variant for a scene.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"'{path}' is not a file")
    suffix = path.suffix.lower()
    if suffix in (".ply", ".obj"):
        import trimesh

        from mitsuba_shade.raster import mesh_from_trimesh

        try:
            mesh = trimesh.load(str(path), force="mesh", process=False)
        except Exception as exc:  # trimesh raises many kinds for a bad file
            raise InputError(f"cannot read mesh '{path}': {type(exc).__name__}: {exc}") from None
        if not hasattr(mesh, "faces") or len(mesh.faces) == 0:
            raise InputError(f"mesh '{path}' has no triangles")
        return LabObject(path.name, _normalised([mesh_from_trimesh(mesh, path.stem)]))
    if suffix == ".xml":
        return _read_scene(path)
    raise InputError(f"'{path}': give a scene (.xml) or a mesh (.ply, .obj)")


def _read_scene(path: Path) -> LabObject:
    import xml.etree.ElementTree as ElementTree

    from mitsuba_shade import _registry, io
    from mitsuba_shade.raster.scene import mesh_from_shape
    from mitsuba_shade.view.state import spec_from_xml

    scene = io.load_scene(path)
    shapes = list(scene.shapes())
    if not shapes:
        raise InputError(f"scene '{path}' has no shapes")
    meshes = [mesh_from_shape(shape, i) for i, shape in enumerate(shapes)]
    bsdf = shapes[0].bsdf()
    name = getattr(bsdf, "plugin_name", None) or bsdf.class_name().lower()
    spec, editable = {"type": name}, False
    try:
        _registry.declaration(name)
        # the first <bsdf type=NAME> of the file (not evaluated: its direct float/rgb/string children)
        for element in ElementTree.parse(path).getroot().iter("bsdf"):
            if element.get("type") == name:
                spec, editable = spec_from_xml(ElementTree.tostring(element, encoding="unicode"))
                break
    except (KeyError, ElementTree.ParseError):
        editable = False
    return LabObject(f"{path.name} ({len(meshes)} shape{'s' if len(meshes) > 1 else ''}, {name})",
                     _normalised(meshes), spec, editable, bsdf)


def rgba(picture: np.ndarray) -> np.ndarray:
    """An (h, w, 3) uint8 picture packed as (h, w) uint32 RGBA (alpha 255), rows bottom-up: the layout of
    an image plot (Bokeh's ``image_rgba``), whose y axis points up."""
    out = np.empty(picture.shape[:2] + (4,), np.uint8)
    out[..., :3] = picture
    out[..., 3] = 255
    return np.ascontiguousarray(out[::-1]).view(np.uint32).reshape(picture.shape[:2])


def _packed_srgb(image, size: int):
    """:func:`rgba` of :func:`srgb8` of a row-major (size, size, 3) linear image held by Dr.Jit (mi.Float of
    width 3 size^2), computed on the device with the same table: mi.UInt32 of width size^2.

    The table, not the curve: the curve's power function for three channels of
    nine panels took 8 ms of a 384^2 light drag; a table read takes a tenth.
    """
    import drjit as dr
    import mitsuba as mi

    table = mi.UInt32(_srgb_table().astype(np.uint32))
    j = dr.arange(mi.UInt32, size * size)
    row = j // size
    source = ((size - 1 - row) * size + (j - row * size)) * 3  # destination rows bottom-up
    packed = mi.UInt32(255 << 24)
    for c in range(3):
        v = dr.gather(mi.Float, image, source + c)
        scaled = dr.select(dr.isnan(v), 0.0, v) * float(SRGB_TABLE_SIZE - 1) + 0.5  # as srgb8, in float32
        index = mi.UInt32(dr.clip(scaled, 0.0, float(SRGB_TABLE_SIZE - 1)))
        packed |= dr.gather(mi.UInt32, table, index) << (8 * c)
    return packed


def icosphere_mesh(subdivisions: int):
    import trimesh

    from mitsuba_shade.raster import mesh_from_trimesh

    return mesh_from_trimesh(trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0),
                             f"icosphere {subdivisions}")


def light_direction(azimuth: float, elevation: float) -> np.ndarray:
    """The unit vector toward the light (world: +x right, +y up, +z toward the camera)."""
    a, e = math.radians(azimuth), math.radians(elevation)
    return np.array([math.cos(e) * math.cos(a), math.sin(e), math.cos(e) * math.sin(a)])


#: Entries of the sRGB lookup table of :func:`srgb8` (linear steps of 1/16383: at most half an 8-bit level
#: from the exact encoding, also near black where the curve is steepest).
SRGB_TABLE_SIZE = 16384
_SRGB_TABLE = None


def _srgb_table() -> np.ndarray:
    """8-bit sRGB (IEC 61966-2-1) of :data:`SRGB_TABLE_SIZE` evenly spaced linear values in [0, 1] (uint8)."""
    from mitsuba_shade.compare import plotting

    global _SRGB_TABLE
    if _SRGB_TABLE is None:
        levels = np.arange(SRGB_TABLE_SIZE) / (SRGB_TABLE_SIZE - 1)
        _SRGB_TABLE = np.round(plotting.srgb(levels) * 255.0).astype(np.uint8)
    return _SRGB_TABLE


def srgb8(linear) -> np.ndarray:
    """Linear values as 8-bit sRGB (IEC 61966-2-1), clipped to [0, 1] first; NaN reads as 0.

    Through a table (:func:`_srgb_table`, the exact curve at :data:`SRGB_TABLE_SIZE` levels, nearest
    level): a 384^2 panel in about a millisecond, where the power function takes tens."""
    scaled = np.nan_to_num(np.asarray(linear, dtype=np.float32), nan=0.0) * np.float32(SRGB_TABLE_SIZE - 1)
    index = np.clip(scaled + np.float32(0.5), 0, SRGB_TABLE_SIZE - 1).astype(np.int32)
    return _srgb_table()[index]


# --- the lab ----------------------------------------------------------------------------------------


class Lab:
    """The state of one page.

    Parameters
    ----------
    source : LabObject or None (the icosphere with the ``phong`` plugin)
    size : int, pixels of a panel's side

    Needs a JIT RGB Mitsuba variant (the rasterizer runs on Dr.Jit).
    """

    def __init__(self, source: LabObject | None = None, size: int = DEFAULT_SIZE):
        from mitsuba_shade import _registry
        from mitsuba_shade.view.params import load_checked

        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or \
                not SIZE_RANGE[0] <= size <= SIZE_RANGE[1]:
            raise InputError(f"panel size {size!r}; allowed: an integer in [{SIZE_RANGE[0]}, {SIZE_RANGE[1]}]")
        self.size = int(size)
        self.source = source or LabObject("icosphere", None)
        self.spec = dict(self.source.spec)
        self.bsdf = self.source.bsdf if self.source.bsdf is not None else load_checked(self.spec)
        try:
            declaration = _registry.declaration(self.spec["type"])
        except KeyError:
            declaration = None
        self.bsdf_controls = bsdf_controls(declaration, self.spec) if declaration and self.source.editable else ()
        self.classic = {c.name: c.default for c in CLASSIC_CONTROLS}
        self._classic_from_bsdf()
        # the toon highlight where the classic lobe falls to half its peak, as the rasterizer's default
        from mitsuba_shade.brdf.classic import half_peak_cos

        self.classic["highlight"] = float(min(max(half_peak_cos(self.classic["exponent"]), 0.5), 1.0))
        self.tessellations = [f"icosphere {n}" for n in range(SUBDIVISION_RANGE[0], SUBDIVISION_RANGE[1] + 1)]
        if self.source.meshes is not None:
            self.tessellations.append(self.source.label)
        self.tessellation = self.source.label if self.source.meshes is not None else \
            f"icosphere {DEFAULT_SUBDIVISION}"
        self.light = DEFAULT_LIGHT
        self.overlays = {name: False for name in OVERLAYS}
        self.scanline = self.size // 2
        self.profile_model = "classic"
        self.bars = DEFAULT_BARS
        self.images: dict = {}  # (frequency, model) -> (size, size, 3) float32, linear
        self.pictures: dict = {}  # (frequency, model) -> (size, size) uint32, see :meth:`picture`
        self.traced = None
        self._build()

    # -- the frame -------------------------------------------------------------------------------

    def _classic_from_bsdf(self) -> None:
        """kd, ks and the exponent start at the BSDF's classic coefficients where its declaration has them."""
        declared = getattr(self.bsdf, "declaration", None)
        capabilities = getattr(declared, "capabilities", None)
        if capabilities is not None and capabilities.classic:
            kd, ks, shininess = self.bsdf.classic_coefficients()
            for name, value in (("kd", kd), ("ks", ks), ("exponent", shininess)):
                if value is not None and np.all(np.isfinite(value)):
                    control = next(c for c in CLASSIC_CONTROLS if c.name == name)
                    low, high = (10 ** control.start, 10 ** control.end) if control.log else (control.start,
                                                                                               control.end)
                    self.classic[name] = float(min(max(float(np.mean(value)), low), high))

    def _meshes(self):
        if self.tessellation.startswith("icosphere ") and self.tessellation in self.tessellations[:7]:
            return [icosphere_mesh(int(self.tessellation.split()[1]))]
        return self.source.meshes

    def camera(self):
        from mitsuba_shade.raster import Camera

        return Camera.look_at((0, 0, CAMERA_DISTANCE), (0, 0, 0), (0, 1, 0), CAMERA_FOV, self.size, self.size)

    def _material(self):
        from mitsuba_shade.raster import Material

        c = self.classic
        return Material(kd=np.full(3, c["kd"]), ks=np.full(3, c["ks"]), shininess=c["exponent"],
                        bands=int(c["bands"]), smooth=c["smooth"], highlight_cos=c["highlight"], bsdf=self.bsdf)

    def _build(self) -> None:
        """A renderer of the current tessellation; its visibility buffer, kept until the tessellation changes."""
        from mitsuba_shade.raster import Light, RasterScene, Renderer

        meshes = self._meshes()
        self.material = self._material()
        materials = [self.material] * len(meshes)  # one material: the page's coefficients and BSDF for all
        light = Light("point", LIGHT_DISTANCE * light_direction(*self.light), math.pi * LIGHT_DISTANCE ** 2,
                      classic_intensity=np.ones(3))
        scene = RasterScene(meshes, materials, [light], self.camera(), ambient=np.full(3, AMBIENT),
                            background=np.full(3, AMBIENT))
        self.meshes = meshes
        self.renderer = Renderer(scene)
        self.geometry, self.visibility = self.renderer.visibility()
        covered = self.visibility.covered.numpy() if self.visibility is not None else np.zeros(0, np.uint32)
        self.covered = covered.astype(np.int64)
        triangle = np.full(self.size * self.size, -1, np.int64)
        if self.visibility is not None:
            ids = self.visibility.triangle.numpy().astype(np.int64)
            triangle[covered] = ids[covered]
        self.triangle = triangle.reshape(self.size, self.size)
        self.images = {}
        self.render(PANELS)

    def render(self, panels=PANELS) -> list:
        """Shade ``panels`` (a list of (frequency, model)) from the kept visibility; returns them.

        Every panel is traced first and all are evaluated together
        (:meth:`~mitsuba_shade.raster.Renderer.shade_panels`): Dr.Jit then
        shades them in a few kernels (the backgrounds; the per-face and
        per-vertex colours; the samples with their scatters; the sRGB packing),
        and the interpolated attributes the panels share are computed once.
        Evaluated panel by panel, a light drag over nine panels launched about
        240 kernels.
        """
        import drjit as dr

        from mitsuba_shade.raster import pipeline

        background = np.asarray(self.renderer.scene.background, np.float32)
        if not len(self.covered):
            image = np.empty((self.size, self.size, 3), np.float32)
            image[...] = background
            for panel in panels:
                self.pictures[panel] = rgba(srgb8(image))
                self.images[panel] = image
            return list(panels)
        n = self.size * self.size
        backgrounds = pipeline.backgrounds(background, n, len(panels))  # one kernel for all of them
        colors = self.renderer.shade_panels(self.geometry, self.visibility, panels)
        images = [pipeline.scatter_interleaved(image, c, self.visibility) for image, c in zip(backgrounds, colors)]
        dr.eval(*images)
        packed = [_packed_srgb(image, self.size) for image in images]
        dr.eval(*packed)
        for panel, image, picture in zip(panels, images, packed):
            self.pictures[panel] = picture.numpy().reshape(self.size, self.size)
            # finite: shade() zeroes what is not (brdf.finite_or_zero), and the background is a number
            self.images[panel] = image.numpy().reshape(self.size, self.size, 3)
        return list(panels)

    # -- changes from the page --------------------------------------------------------------------

    def _panels_of(self, models):
        return [p for p in PANELS if p[1] in models]

    def set_classic(self, name: str, raw) -> list:
        """A classic/toon coefficient from its slider's raw position; returns the panels changed."""
        control = next((c for c in CLASSIC_CONTROLS if c.name == name), None)
        if control is None:
            raise InputError(f"no control '{name}'; allowed: {', '.join(c.name for c in CLASSIC_CONTROLS)}")
        value = control.value(raw)
        bands = value if name == "bands" else self.classic["bands"]
        smooth = value if name == "smooth" else self.classic["smooth"]
        if bands >= 2 and smooth > 1.0 / bands:  # band ramps must not overlap (brdf.toon.band_quantize)
            raise InputError(f"toon smooth is {smooth:g} with {bands} bands; allowed: at most 1/bands = "
                             f"{1.0 / bands:g} (lower smooth first)")
        self.classic[name] = value
        m = self.material
        m.kd, m.ks = np.full(3, self.classic["kd"]), np.full(3, self.classic["ks"])
        m.shininess, m.bands = self.classic["exponent"], int(self.classic["bands"])
        m.smooth, m.highlight_cos = self.classic["smooth"], self.classic["highlight"]
        m.check("the lab's material")
        return self.render(self._panels_of(AFFECTS[name]))

    def set_bsdf_param(self, name: str, raw) -> list:
        """A parameter of the object's BSDF from its control's raw value: loaded exactly as at plugin load
        (the plugin's own checks); only if that succeeds does the page's BSDF change. Returns the panels."""
        from mitsuba_shade.view.params import load_checked, with_param
        from mitsuba_shade.view.state import _copy_parameters

        control = next((c for c in self.bsdf_controls if c.name == name), None)
        if control is None:
            allowed = ", ".join(c.name for c in self.bsdf_controls) or "none (this BSDF is not edited here)"
            raise InputError(f"{self.spec['type']} has no control '{name}'; allowed: {allowed}")
        value = control.value(raw)
        if control.kind == "choice" and control.choices == ("true", "false"):
            value = value == "true"
        spec = with_param(self.spec, name, value)
        bsdf = load_checked(spec)
        if not _copy_parameters(bsdf, self.bsdf, name):  # same layout: the kernels stay; else the new BSDF
            self.bsdf = bsdf
            self.material.bsdf = bsdf
        self.material.albedo_tables.clear()  # the ambient term's table is of the old parameters
        self.spec = spec
        if self.traced is not None:
            self.traced = None  # the path-traced panel starts again from the new BSDF (see start_trace)
        return self.render(self._panels_of(BSDF_MODELS))

    def set_tessellation(self, raw) -> list:
        """The object's tessellation: a menu entry (``icosphere N`` or the given mesh's label)."""
        choice = _choice("tessellation", raw, self.tessellations)
        previous = self.tessellation
        self.tessellation = choice
        try:
            self._build()
        except InputError:
            self.tessellation = previous
            self._build()
            raise
        self.traced = None
        return list(PANELS)

    def set_light(self, azimuth, elevation) -> list:
        """The light's direction in degrees (azimuth from the right toward the viewer, elevation up)."""
        azimuth = _in_range("light azimuth", azimuth, *AZIMUTH_RANGE, "degrees")
        elevation = _in_range("light elevation", elevation, *ELEVATION_RANGE, "degrees")
        self.light = (azimuth % 360.0, elevation)
        self.renderer.scene.lights[0].vector = LIGHT_DISTANCE * light_direction(*self.light)
        self.traced = None
        return self.render(PANELS)

    def sphere_radius_fraction(self) -> float:
        """The unit sphere's radius on a panel, as a fraction of the panel's half width."""
        return math.tan(math.asin(1.0 / CAMERA_DISTANCE)) / math.tan(math.radians(CAMERA_FOV) / 2)

    def set_light_from_point(self, x, y) -> list:
        """The light from a point of a panel (``x``, ``y`` in the panel's units, [0, size], y up): the
        direction of the unit sphere's point seen there (off the sphere: on its rim)."""
        px, py = (_in_range(f"panel point {a}", v, -POINT_LIMIT, POINT_LIMIT) for a, v in (("x", x), ("y", y)))
        radius = self.sphere_radius_fraction() * self.size / 2
        u, v = (px - self.size / 2) / radius, (py - self.size / 2) / radius
        r2 = u * u + v * v
        if r2 > 1:
            u, v, w = u / math.sqrt(r2), v / math.sqrt(r2), 0.0
        else:
            w = math.sqrt(1 - r2)
        return self.set_light(math.degrees(math.atan2(w, u)), math.degrees(math.asin(max(-1.0, min(1.0, v)))))

    def set_overlay(self, name: str, raw) -> None:
        """Wireframe, normals or the difference to Phong frequency, on or off (the images stay; the page
        redraws what it shows)."""
        _choice("overlay", name, OVERLAYS)
        self.overlays[name] = _flag(name, raw)

    def set_scanline(self, raw) -> None:
        """The scanline's image row (0: top), from its slider or a drag on a panel."""
        self.scanline = int(Control("scanline", "int", 0, 0, self.size - 1).value(raw))

    def set_scanline_from_point(self, y) -> None:
        """The scanline through a panel's point at height ``y`` (panel units, y up), clamped to the image."""
        y = _in_range("panel point y", y, -POINT_LIMIT, POINT_LIMIT)
        self.scanline = int(min(max(math.floor(self.size - y), 0), self.size - 1))

    def set_profile_model(self, raw) -> None:
        self.profile_model = _choice("profile model", raw, MODELS)

    def set_bars(self, raw) -> None:
        self.bars = int(Control("bars", "int", DEFAULT_BARS, *BARS_RANGE).value(raw))

    # -- what the page shows ----------------------------------------------------------------------

    def picture(self, frequency: str, model: str) -> np.ndarray:
        """A panel as shown, packed for an image plot: (size, size) uint32 RGBA (8-bit sRGB, alpha 255),
        rows bottom-up. Without overlays it was encoded with the frame, on the device; with one,
        :meth:`shown` draws it."""
        if not any(self.overlays[k] for k in ("wireframe", "difference")):
            return self.pictures[frequency, model]
        return rgba(self.shown(frequency, model))

    def shown(self, frequency: str, model: str) -> np.ndarray:
        """The (size, size, 3) uint8 sRGB picture of a panel with the overlays drawn into it.

        With ``difference`` on, the flat and Gouraud panels show ``|L - L_phong|`` (luminance, same
        model) on the fixed scale :data:`DIFFERENCE_SCALE` (black 0, yellow at the scale and above);
        the wireframe marks pixels whose neighbour (right or below) sees another triangle.
        """
        image = self.images[frequency, model]
        if self.overlays["difference"] and frequency != "phong":
            difference = np.abs((image - self.images["phong", model]) @ LUMINANCE)
            t = np.clip(difference / DIFFERENCE_SCALE, 0.0, 1.0)[..., None]
            picture = np.round(t * np.array([255.0, 215.0, 40.0])).astype(np.uint8)
        else:
            picture = srgb8(image)
        if self.overlays["wireframe"]:
            picture = picture.copy()
            picture[self.wireframe()] = (40, 200, 255)
        return picture

    def wireframe(self) -> np.ndarray:
        """(size, size) bool: pixels at a visible edge (their right or lower neighbour sees another triangle)."""
        t = self.triangle
        edge = np.zeros(t.shape, bool)
        edge[:, :-1] |= (t[:, :-1] != t[:, 1:]) & ((t[:, :-1] >= 0) | (t[:, 1:] >= 0))
        edge[:-1, :] |= (t[:-1, :] != t[1:, :]) & ((t[:-1, :] >= 0) | (t[1:, :] >= 0))
        return edge & (t >= 0)

    def normals(self, frequency: str) -> dict:
        """Segments of the drawn normals in panel units (y up): face normals at the centroids for flat,
        vertex normals for Gouraud and Phong; only those on the camera's side, at most :data:`MAX_NORMALS`."""
        if not self.overlays["normals"]:
            return {"x0": [], "y0": [], "x1": [], "y1": []}
        device = self.renderer.device
        if frequency == "flat":
            points, normals = device.face_centroids, device.face_normals
        else:
            points, normals = device.positions, device.normals
        p = np.stack([np.asarray(c.numpy(), np.float64) for c in points], axis=1)
        n = np.stack([np.asarray(c.numpy(), np.float64) for c in normals], axis=1)
        camera = self.camera()
        facing = np.einsum("ij,ij->i", n, camera.origin[None, :] - p) > 0
        p, n = p[facing], n[facing]
        if len(p) > MAX_NORMALS:
            keep = np.linspace(0, len(p) - 1, MAX_NORMALS).round().astype(int)
            p, n = p[keep], n[keep]
        x0, y0 = self._project(p, camera)
        x1, y1 = self._project(p + NORMAL_LENGTH * n, camera)
        return {"x0": x0.tolist(), "y0": y0.tolist(), "x1": x1.tolist(), "y1": y1.tolist()}

    def _project(self, points, camera):
        """World points to panel units (x right, y up), with the raster camera's model (raster/camera.py)."""
        local = np.c_[points, np.ones(len(points))] @ camera.world_to_camera.T
        f = camera.focal_pixels
        px = camera.width / 2 - f * local[:, 0] / local[:, 2]
        py = camera.height / 2 - f * local[:, 1] / local[:, 2]
        return px, camera.height - py

    def profile(self, model: str | None = None) -> dict:
        """``{frequency: (size,) float64}``: the luminance of the scanline's row of each frequency's panel."""
        model = self.profile_model if model is None else model
        return {f: self.images[f, model][self.scanline] @ LUMINANCE for f in FREQUENCIES}

    def chevreul(self) -> tuple[np.ndarray, np.ndarray]:
        """The Chevreul staircase: ``(picture, profile)``, a (size/2, size) uint8 grey picture of
        :attr:`bars` uniform bars of evenly stepped display levels, and its (size,) profile (the levels).

        Each bar is uniform, yet looks lighter at the edge to its darker neighbour and darker at the edge
        to its lighter one: the illusion the flat panels' staircases show on the sphere."""
        columns = np.arange(self.size)
        bar = np.minimum(columns * self.bars // self.size, self.bars - 1)
        low, high = CHEVREUL_LEVELS
        levels = low + (high - low) * bar / max(self.bars - 1, 1)
        grey = np.round(levels * 255.0).astype(np.uint8)
        picture = np.repeat(np.repeat(grey[None, :, None], max(self.size // 2, 1), axis=0), 3, axis=2)
        return picture, levels

    # -- the path-traced panel --------------------------------------------------------------------

    def start_trace(self) -> "TracedPanel":
        """A fresh progressive path-traced picture of the current object, BSDF, camera and light."""
        self.traced = TracedPanel(self.meshes, self.bsdf, self.camera(),
                                  LIGHT_DISTANCE * light_direction(*self.light), math.pi * LIGHT_DISTANCE ** 2)
        return self.traced

    def traced_difference(self) -> np.ndarray:
        """(size, size) float64: ``|L_path - L_raster|`` (luminance) against the Phong-frequency bsdf panel."""
        if self.traced is None or self.traced.image is None:
            raise InputError("no path-traced picture yet: turn the path-traced panel on")
        return np.abs((self.traced.image - self.images["phong", "bsdf"]) @ LUMINANCE)


class TracedPanel:
    """The object path-traced by Mitsuba (``path`` integrator, direct light and one bounce), refined
    pass by pass: each :meth:`step` renders :data:`TRACE_SPP_PER_PASS` samples per pixel with its own
    seed and :attr:`image` is the running mean.

    The same triangles (:func:`mitsuba_shade.raster.scene.to_mitsuba_mesh`, with the rasterizer's
    vertex normals), BSDF, camera (a ``perspective`` sensor with the camera's ``to_world`` and field of
    view, a box filter), point light and constant ambient as the rasterized panels.
    """

    def __init__(self, meshes, bsdf, camera, light_position, intensity):
        import mitsuba as mi

        from mitsuba_shade.raster.scene import to_mitsuba_mesh

        self.bsdf = bsdf
        scene = {"type": "scene",
                 "integrator": {"type": "path", "max_depth": 3},
                 "sensor": {"type": "perspective", "fov": camera.fov_x, "fov_axis": "x",
                            "near_clip": camera.near, "far_clip": camera.far,
                            "to_world": mi.ScalarTransform4f(camera.to_world.tolist()),
                            "film": {"type": "hdrfilm", "width": camera.width, "height": camera.height,
                                     "rfilter": {"type": "box"}, "pixel_format": "rgb"}},
                 "light": {"type": "point", "position": [float(v) for v in light_position],
                           "intensity": {"type": "rgb", "value": [float(intensity)] * 3}},
                 "ambient": {"type": "constant", "radiance": {"type": "rgb", "value": [AMBIENT] * 3}}}
        for i, mesh in enumerate(meshes):
            scene[f"shape_{i}"] = to_mitsuba_mesh(mesh, bsdf, with_normals=True)
        self.scene = mi.load_dict(scene)
        self.spp = 0
        self.image = None
        self._sum = None

    def step(self) -> np.ndarray:
        """One more pass; returns the running mean, (h, w, 3) float32 linear."""
        import mitsuba as mi

        passes = self.spp // TRACE_SPP_PER_PASS
        image = np.asarray(mi.render(self.scene, spp=TRACE_SPP_PER_PASS, seed=passes), np.float64)[..., :3]
        self._sum = image if self._sum is None else self._sum + image
        self.spp += TRACE_SPP_PER_PASS
        self.image = np.nan_to_num(self._sum / (passes + 1)).astype(np.float32)
        return self.image

    @property
    def done(self) -> bool:
        return self.spp >= TRACE_MAX_SPP


__all__ = ["AFFECTS", "CLASSIC_CONTROLS", "Control", "FREQUENCIES", "Lab", "LabObject", "MODELS", "PANELS",
           "TracedPanel", "bsdf_controls", "read_object"]
