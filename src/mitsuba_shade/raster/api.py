"""The rasterizer's Python API: render a Mitsuba scene or arrays held in hand.

>>> import mitsuba_shade, mitsuba as mi
>>> mitsuba_shade.set_variant("llvm_ad_rgb")
>>> from mitsuba_shade import raster
>>> image = raster.render_file("scenes/phong_vs_roughplastic.xml", shading="phong", model="classic")
>>> image.shape, image.dtype    # (h, w, 3) float32, linear
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import io
from mitsuba_shade.errors import InputError, OptionError
from mitsuba_shade.io import MEMORY_BUDGET_ENV, format_bytes, memory_budget
from mitsuba_shade.raster import differentiable, pipeline
from mitsuba_shade.raster.scene import SPHERE_SUBDIVISIONS, DeviceScene, RasterScene, from_mitsuba, prepare
from mitsuba_shade.raster.shade import MODELS, ShadingPoints, shade

FREQUENCIES = ("flat", "gouraud", "phong")
MAX_SSAA = 16

#: Estimated peak bytes per sample of a frame: the z-buffer (8 B), the
#: visibility buffer (triangle id, covered index, barycentrics, depth: 24 B),
#: the shading inputs and colours of the covered samples and the sample image
#: before the resolve. Measured: 40 to 75 B per sample (every frequency and
#: model, 1024^2 at ssaa 4); the estimate keeps a margin.
BYTES_PER_SAMPLE = 96
#: Peak bytes per fragment of one fragment batch (marker, rank, indices).
BYTES_PER_FRAGMENT = 32
#: Peak bytes per triangle and per vertex of a frame of an uploaded scene: the
#: host-side preparation (float64 face normals, centroids, vertex normals), the
#: device copies (positions, normals, indices, face attributes), the clip's
#: masks and kept faces, the raster positions, the passes' index lists.
#: Measured (bench/bench_raster.py, peak RSS growth, 1024^2): 1.31M-triangle
#: icosphere (655k vertices) +465 MB, 1M random triangles (3M vertices)
#: +615 MB: about 280 B per triangle and 105 B per vertex over the samples'
#: part; the figures keep a margin over both.
BYTES_PER_TRIANGLE = 360
BYTES_PER_VERTEX = 140
#: Samples are indexed with 32-bit integers.
MAX_SAMPLES = (1 << 32) - 1


def _check_options(shading, model, ssaa):
    if shading not in FREQUENCIES:
        raise InputError(f"unknown shading frequency '{shading}'; allowed: {', '.join(FREQUENCIES)}")
    if model not in MODELS:
        raise InputError(f"unknown shading model '{model}'; allowed: {', '.join(MODELS)}")
    if not isinstance(ssaa, (int, np.integer)) or not 1 <= ssaa <= MAX_SSAA:
        raise InputError(f"ssaa must be an integer from 1 to {MAX_SSAA}, got {ssaa}")


def _check_time(time) -> float:
    """The frame time as a float; NaN, Inf and non-numbers are refused."""
    try:
        value = float(time)
    except (TypeError, ValueError):
        raise InputError(f"time must be a finite number, got {time!r}") from None
    if not np.isfinite(value):
        raise InputError(f"time must be a finite number, got {time!r}")
    return value


def frame_memory_estimate(width: int, height: int, ssaa: int, options: pipeline.RasterOptions | None = None,
                          triangles: int = 0, vertices: int = 0) -> int:
    """Estimated peak bytes of one frame of ``width x height`` pixels at ``ssaa`` (N x N samples per pixel)
    of a scene of ``triangles`` triangles and ``vertices`` vertices (0: the samples' part alone)."""
    options = options or pipeline.RasterOptions()
    samples = width * ssaa * height * ssaa
    return (samples * BYTES_PER_SAMPLE + min(options.batch_fragments, samples) * BYTES_PER_FRAGMENT
            + triangles * BYTES_PER_TRIANGLE + vertices * BYTES_PER_VERTEX)


def check_frame_memory(width: int, height: int, ssaa: int, options: pipeline.RasterOptions | None = None,
                       triangles: int = 0, vertices: int = 0) -> None:
    """Refuse (:class:`InputError`, with the estimate and the fix) a frame too large to rasterize here.

    Runs before anything is allocated. Limits: fewer than 2^32 samples (the
    sample index is 32-bit), and :func:`frame_memory_estimate` within
    ``options.memory_budget`` (default: :func:`mitsuba_shade.io.memory_budget`, the
    budget of every command: half the physical memory, or ``$MITSUBA_SHADE_MEMORY_BUDGET``).
    """
    options = options or pipeline.RasterOptions()
    samples = width * ssaa * height * ssaa
    if options.memory_budget is None:
        budget = memory_budget()
        where = f"half this machine's memory, or ${MEMORY_BUDGET_ENV}"
    else:
        budget, where = options.memory_budget, "RasterOptions.memory_budget"
    estimate = frame_memory_estimate(width, height, ssaa, options, triangles, vertices)
    if samples <= MAX_SAMPLES and estimate <= budget:
        return
    fits = [n for n in range(1, ssaa) if width * n * height * n <= MAX_SAMPLES
            and frame_memory_estimate(width, height, n, options, triangles, vertices) <= budget]
    fix = f"use {{ssaa}} {fits[-1]} or a smaller resolution" if fits else "use a smaller resolution"
    if samples > MAX_SAMPLES:
        raise OptionError(None, f"{width}x{height} pixels at ssaa {ssaa} are {samples:,} samples; the rasterizer's "
                          f"32-bit sample index allows at most {MAX_SAMPLES:,}; {fix}", ("ssaa",))
    scene = f", {triangles:,} triangles" if triangles else ""
    raise OptionError(None, f"{width}x{height} pixels at ssaa {ssaa} ({samples:,} samples{scene}) need about "
                          f"{format_bytes(estimate)}, more than the budget of {format_bytes(budget)} ({where}); {fix}",
                      ("ssaa",))


class Renderer:
    """A scene uploaded once and rendered as many frames as wanted.

    Parameters
    ----------
    scene : RasterScene
    normals : 'auto' | 'file' | 'uniform' | 'area' | 'angle', see :func:`scene.mesh_normals`
    crease_angle : float degrees or None
    options : pipeline.RasterOptions, how samples are enumerated (speed and
        memory knobs; the image does not depend on them)
    """

    def __init__(self, scene: RasterScene, normals: str = "auto", crease_angle=None,
                 options: pipeline.RasterOptions | None = None):
        scene.check()
        scene.check_lit()
        self.scene = scene
        self.options = options or pipeline.RasterOptions()
        self.device: DeviceScene = prepare(scene, normals, crease_angle)

    def uses_fitted_phong(self, model: str) -> bool:
        """Whether ``model`` shades some mesh with the coefficients of a fitted phong
        (:mod:`~mitsuba_shade.raster.fallback`): classic or toon, and a BSDF without classic coefficients."""
        return model in ("classic", "toon") and any(m.needs_fit or m.fitted for m in self.scene.materials)

    def visibility(self, ssaa: int = 1, cull_backfaces: bool = False):
        """Transform, clip and rasterize at ``ssaa`` times the resolution.

        Returns
        -------
        (ClippedGeometry, VisibilityBuffer), or (None, None) when the scene has no triangle
        """
        device = self.device
        check_frame_memory(self.scene.camera.width, self.scene.camera.height, ssaa, self.options,
                           dr.width(device.faces[0]), dr.width(device.positions))
        camera = self.scene.camera.scaled(ssaa)
        if dr.width(device.faces[0]) == 0:  # empty meshes: nothing to rasterize
            return None, None
        p_camera = pipeline.to_camera(device.positions, camera.world_to_camera)
        geometry = pipeline.clip(p_camera, device.faces, camera.near, camera.far, camera.focal_pixels,
                                 camera.width, camera.height)
        x, y, inv_z = pipeline.project(geometry.positions, camera.focal_pixels, camera.width, camera.height)
        dr.eval(x, y, inv_z, geometry.faces)  # one kernel (the rasterizer's gathers would evaluate each apart)
        visibility = pipeline.rasterize(x, y, inv_z, geometry.faces, camera.width, camera.height,
                                        camera.near, camera.far, cull_backfaces, self.options)
        return geometry, visibility

    def shade_samples(self, geometry, visibility, shading: str, model: str, time: float = 0.0, inputs=None,
                      reuse=None):
        """Colours of the covered samples (mi.Color3f of width k) at the chosen frequency, at ``time``.

        ``inputs``: a :class:`~mitsuba_shade.raster.differentiable.FrameInputs`
        (a differentiable frame's), else the uploaded scene. ``reuse``: a
        :class:`~mitsuba_shade.raster.differentiable.Reuse` of frames with this
        geometry and visibility: the interpolated vertex attributes are then
        taken again while the attributes stay.
        """
        # A differentiable frame's BSDF parameters may change between frames: its albedo is tabulated afresh.
        args = self._shade_args(model, time, inputs, fresh_albedo=inputs is not None)
        inputs = args.inputs
        if shading in ("flat", "gouraud"):
            return self._to_samples(shading, self._shade_points(shading, args), geometry, visibility)
        return self._shade_fragments(geometry, visibility, args, reuse)

    def shade_panels(self, geometry, visibility, panels, time: float = 0.0) -> list:
        """:meth:`shade_samples` of the uploaded scene for each (shading, model) of ``panels``, built so that
        one evaluation computes them all: the per-face and per-vertex colours of every flat and Gouraud
        panel are evaluated together first (one kernel per size), so that gathering them to the samples
        evaluates nothing in between and the panels' sample kernels fuse into one."""
        args = {panel: self._shade_args(panel[1], time) for panel in panels}
        points = {panel: self._shade_points(panel[0], args[panel]) for panel in panels
                  if panel[0] in ("flat", "gouraud")}
        dr.eval(*points.values())
        return [self._to_samples(panel[0], points[panel], geometry, visibility) if panel in points
                else self._shade_fragments(geometry, visibility, args[panel], None) for panel in panels]

    def _shade_args(self, model, time, inputs=None, fresh_albedo=False) -> "_ShadeArgs":
        """What :func:`~mitsuba_shade.raster.shade.shade` reads: ``inputs`` (a differentiable frame's) or
        the uploaded scene's, and the scene's materials, eye, the model and time."""
        if inputs is None:
            device, scene = self.device, self.scene
            # The flat points as None: read from the device where flat shading needs them (made on first use).
            inputs = differentiable.FrameInputs(device.positions, device.normals, device.uvs, device.colors,
                                                None, None, None, scene.lights, scene.ambient, scene.background)
        return _ShadeArgs(inputs, (self.scene.materials, inputs.lights, inputs.ambient, self.scene.camera.origin,
                                   model, time, fresh_albedo))

    def _shade_points(self, shading, args: "_ShadeArgs"):
        """Flat: the colour of each face, at its centroid with its Newell normal. Gouraud: of each vertex."""
        device, inputs = self.device, args.inputs
        colors = inputs.colors
        if shading == "flat":
            face_colors = None
            if colors is not None:
                face_colors = sum(dr.gather(mi.Color3f, colors, f) for f in device.faces) * (1.0 / 3.0)
            uploaded = inputs.face_normals is None
            points = ShadingPoints(device.face_centroids if uploaded else inputs.face_centroids,
                                   device.face_normals if uploaded else inputs.face_normals,
                                   device.face_uvs if uploaded else inputs.face_uvs, device.face_shape, face_colors)
        else:
            points = ShadingPoints(inputs.positions, inputs.normals, inputs.uvs, device.vertex_shape, colors)
        return shade(points, *args.shade)

    @staticmethod
    def _to_samples(shading, values, geometry, visibility):
        """Per-face (flat) or per-vertex (Gouraud) colours at the covered samples."""
        if shading == "flat":
            return pipeline.per_face(values, geometry, visibility)
        return pipeline.interpolate(values, geometry, visibility)

    def _shade_fragments(self, geometry, visibility, args: "_ShadeArgs", reuse):
        """Phong frequency: the model at every covered sample, from the interpolated attributes."""
        inputs = args.inputs

        def at_samples(name, attribute, how):
            if attribute is None:
                return None
            if reuse is None:
                return how(attribute, geometry, visibility)
            return reuse.get(name, [attribute], lambda: how(attribute, geometry, visibility))

        fragments = ShadingPoints(
            at_samples("sample positions", inputs.positions, pipeline.interpolate),
            at_samples("sample normals", inputs.normals, pipeline.interpolate),
            at_samples("sample uvs", inputs.uvs, pipeline.interpolate),
            at_samples("sample shapes", self.device.face_shape, pipeline.per_face),
            at_samples("sample colors", inputs.colors, pipeline.interpolate))
        return shade(fragments, *args.shade)

    def render_tensor(self, shading: str = "phong", model: str = "bsdf", ssaa: int = 1,
                      cull_backfaces: bool = False, time: float = 0.0, params=None, antialias: bool = True):
        """One differentiable frame: an ``mi.TensorXf`` of shape (h, w, 3) that keeps Dr.Jit's AD graph.

        Parameters
        ----------
        shading, model, ssaa, cull_backfaces, time : as :meth:`render`
        params : ``mi.traverse`` of the Mitsuba scene this renderer was made from
            (``mi.SceneParameters``, or a dict key -> value), or None. The keys
            of :attr:`RasterScene.parameter_map` (light intensities and
            positions, the ambient radiance, vertex positions, normals and
            colours) are read from it for this frame, with their gradients;
            BSDF parameters are read by the BSDFs themselves (call
            ``params.update()`` after changing them, as for Mitsuba's renders).
        antialias : bool, blend silhouette edges analytically
            (:func:`~mitsuba_shade.raster.differentiable.antialias`), which is
            what gives vertex positions a derivative at the silhouette. Without
            it, the image matches :meth:`render` (up to float rounding).

        Returns
        -------
        mi.TensorXf (h, w, 3), linear radiance. Differentiate with
        ``dr.enable_grad`` on the parameters, then ``dr.backward`` of a loss or
        ``dr.forward``. What is and is not differentiable: docs/differentiable.md.
        The bsdf model's ambient term is tabulated afresh each frame (its BSDF
        may have changed), on the device.

        Successive frames reuse what cannot have changed: while the vertex
        positions are the same Dr.Jit variables without gradients and the
        camera and culling are the same, the visibility, the silhouette blend
        and the interpolated shading inputs of the last frame are taken again
        (an optimisation of materials or lights rasterizes once). The image and
        its gradients are the same either way (docs/differentiable.md).
        """
        _check_options(shading, model, ssaa)
        time = _check_time(time)
        device = self.device
        check_frame_memory(self.scene.camera.width, self.scene.camera.height, ssaa, self.options,
                           dr.width(device.faces[0]), dr.width(device.positions))
        camera = self.scene.camera.scaled(ssaa)
        bound = differentiable.bound_parameters(self.scene, params)
        key = self._frame_geometry_key(bound, camera, cull_backfaces)
        cached = self._frame_geometry if key is not None and self._frame_geometry_matches(key) else None
        inputs = differentiable.frame_inputs(self.scene, device, params, bound,
                                             None if cached is None else cached.positions_inputs,
                                             None if cached is None else cached.reuse)
        width, height = camera.width, camera.height
        background = differentiable_background(inputs.background, width * height)
        if dr.width(device.faces[0]) == 0:
            return _tensor(pipeline.resolve(background, self.scene.camera.width, self.scene.camera.height, ssaa),
                           self.scene.camera)
        if cached is None:
            p_camera = pipeline.to_camera(inputs.positions, camera.world_to_camera)
            geometry = pipeline.clip(p_camera, device.faces, camera.near, camera.far, camera.focal_pixels,
                                     width, height)
            x, y, inv_z = pipeline.project(geometry.positions, camera.focal_pixels, width, height)
            dr.eval(x, y, inv_z, geometry.faces)
            # Visibility from the detached positions (integer ids and a z-buffer: no derivative), then the
            # barycentrics again from the attached ones, which carry the vertex positions' gradients.
            visibility = pipeline.rasterize(dr.detach(x), dr.detach(y), dr.detach(inv_z), geometry.faces, width,
                                            height, camera.near, camera.far, cull_backfaces, self.options)
            if dr.width(visibility.covered) > 0:
                visibility.barycentric, visibility.depth = pipeline.barycentrics(
                    visibility.triangle, visibility.covered, x, y, inv_z, geometry.faces, width)
            blend = None
            if antialias:
                blend = differentiable.edge_blend(visibility, geometry, x, y, p_camera.z, self.mesh_edges(),
                                                  device.face_shape, camera.near)
            if key is not None:
                # Nothing here carries a gradient: keep it, evaluated, for the frames that share the key.
                dr.eval(inputs.positions, inputs.face_normals, inputs.face_centroids, visibility.barycentric,
                        visibility.depth)
                positions_inputs = (inputs.positions, inputs.face_normals, inputs.face_centroids)
                cached = _FrameGeometry(key, device, bound, positions_inputs, geometry, visibility,
                                        None if blend is None else blend.compressed(),
                                        (p_camera.z, x, y) if blend is None else None)
                self._frame_geometry = cached
                blend = cached.blend
        else:
            geometry, visibility = cached.geometry, cached.visibility
            blend = cached.edge_blend(self, camera) if antialias else None
        image = background
        if dr.width(visibility.covered) > 0:
            colors = self.shade_samples(geometry, visibility, shading, model, time, inputs,
                                        None if cached is None else cached.reuse)
            image = mi.Color3f(background)
            dr.scatter(image, colors, visibility.covered)
            # Evaluated here, once: left lazy, every kernel of the backward pass would recompute the shading.
            dr.eval(image)
        if blend is not None:
            image = blend.apply(image)  # left lazy: one addition, done in the kernel that lays the image out
        image = pipeline.resolve(image, self.scene.camera.width, self.scene.camera.height, ssaa)
        return _tensor(image, self.scene.camera)

    _frame_geometry = None

    @staticmethod
    def _frame_geometry_key(bound, camera, cull_backfaces):
        """What a frame's visibility and silhouette blend depend on, or None where they must be recomputed.

        The vertex positions' :func:`~mitsuba_shade.raster.differentiable.geometry_stamp`,
        the (supersampled) camera, back-face culling. None when the positions carry gradients.
        """
        stamp = differentiable.geometry_stamp(bound)
        if stamp is None:
            return None
        return (stamp, camera.to_world.tobytes(), camera.fov_x, camera.width, camera.height, camera.near,
                camera.far, bool(cull_backfaces))

    def _frame_geometry_matches(self, key) -> bool:
        cached = self._frame_geometry
        return cached is not None and cached.key == key and cached.device is self.device

    def mesh_edges(self) -> differentiable.MeshEdges:
        """The unique edges of the device meshes, with the faces on either side (computed once, on first use)."""
        if getattr(self, "_mesh_edges", None) is None:
            faces = np.stack([f.numpy() for f in self.device.faces], axis=1)
            positions = np.stack([c.numpy() for c in self.device.positions], axis=1)
            self._mesh_edges = differentiable.mesh_edges(positions, faces)
        return self._mesh_edges

    def render(self, shading: str = "phong", model: str = "bsdf", ssaa: int = 1,
               cull_backfaces: bool = False, time: float = 0.0) -> np.ndarray:
        """One frame.

        Parameters
        ----------
        shading : 'flat' | 'gouraud' | 'phong' (where the model is evaluated)
        model : 'classic' | 'toon' | 'bsdf' (what is evaluated)
        ssaa : int in 1..16, N x N supersamples per pixel, box-filtered
        cull_backfaces : bool
        time : float, the time at which textures and BSDFs are looked up
            (``si.time``; time-varying textures read it, nothing else does)

        Returns
        -------
        (h, w, 3) float32 numpy array, linear radiance.
        """
        _check_options(shading, model, ssaa)
        time = _check_time(time)
        geometry, visibility = self.visibility(ssaa, cull_backfaces)
        camera = self.scene.camera
        if visibility is None or dr.width(visibility.covered) == 0:  # nothing visible: the background alone
            image = np.empty((camera.height, camera.width, 3), np.float32)
            image[...] = np.asarray(self.scene.background, np.float32)
            return image
        colors = self.shade_samples(geometry, visibility, shading, model, time)
        if ssaa == 1:  # shaded straight into the (h, w, 3) layout: one kernel, read back without a copy
            image = pipeline.interleaved_image(colors, visibility, self.scene.background)
            dr.eval(image)
            return image.numpy().reshape(camera.height, camera.width, 3)
        image = pipeline.scatter_image(colors, visibility, self.scene.background)
        image = pipeline.resolve(image, camera.width, camera.height, ssaa)
        return to_numpy(image, camera.width, camera.height)


@dataclass
class _ShadeArgs:
    """The frame inputs of a shading, and the arguments of :func:`~mitsuba_shade.raster.shade.shade` after
    the points (materials, lights, ambient, eye, model, time, fresh_albedo)."""

    inputs: object
    shade: tuple


class _FrameGeometry:
    """A differentiable frame's visibility and silhouette blend, kept for the next frames of the same geometry.

    When no vertex position carries a gradient and positions, camera and
    culling are those of the previous frame (the same ``key``), which triangle
    each sample sees, its barycentrics and the silhouette edges' blend
    weights are the same: an optimisation of materials or lights then
    rasterizes once, and its antialiasing step is a fixed gather, lerp and
    scatter of the shaded samples. ``values`` holds the bound position arrays,
    so that their Dr.Jit variable indices (in ``key``) stay theirs.
    """

    def __init__(self, key, device, bound, positions_inputs, geometry, visibility, blend, blend_inputs):
        self.key, self.device = key, device
        # Copies that hold the variables themselves: an in-place update of the caller's array gives it a
        # new index and frees the old one, which must not be reused while the key names it.
        self.values = [differentiable.pinned(value) for value in bound.get("vertex_positions", {}).values()]
        self.positions_inputs = positions_inputs
        self.geometry, self.visibility = geometry, visibility
        self.blend = blend
        self._blend_inputs = blend_inputs  # (z, x, y) until the blend is first asked for
        self.reuse = differentiable.Reuse()  # shading inputs of these samples (see Renderer.shade_samples)

    def edge_blend(self, renderer, camera):
        if self.blend is None:
            z, x, y = self._blend_inputs
            self.blend = differentiable.edge_blend(self.visibility, self.geometry, x, y, z, renderer.mesh_edges(),
                                                   renderer.device.face_shape, camera.near).compressed()
            self._blend_inputs = None
        return self.blend


def differentiable_background(background, n):
    """A background of ``n`` samples (mi.Color3f) from (3,) floats or a Dr.Jit colour (which keeps its gradient)."""
    if dr.is_array_v(background):
        return dr.zeros(mi.Color3f, n) + mi.Color3f(background)
    return mi.Color3f(*(dr.full(mi.Float, float(background[c]), n) for c in range(3)))


def _tensor(image, camera):
    """A row-major mi.Color3f image as an (h, w, 3) mi.TensorXf (differentiable)."""
    return mi.TensorXf(pipeline.interleave(image), shape=(camera.height, camera.width, 3))


def to_numpy(image, width, height) -> np.ndarray:
    """A row-major mi.Color3f image as an ``(h, w, 3) float32`` array (reads it back to the host)."""
    image = pipeline.interleave(image)
    dr.eval(image)
    return image.numpy().reshape(height, width, 3)


def render(scene, shading: str = "phong", model: str = "bsdf", ssaa: int = 1, cull_backfaces: bool = False,
           normals: str = "auto", crease_angle=None, time: float = 0.0,
           subdivisions: int = SPHERE_SUBDIVISIONS) -> np.ndarray:
    """Rasterize a Mitsuba scene (``mi.Scene``) or a :class:`RasterScene`.

    ``subdivisions``: icosphere subdivision of a Mitsuba scene's ``sphere``
    shapes (see :func:`~mitsuba_shade.raster.scene.from_mitsuba`).

    Returns
    -------
    (h, w, 3) float32 numpy array, linear radiance; see :meth:`Renderer.render`.
    """
    _check_options(shading, model, ssaa)
    if not isinstance(scene, RasterScene):
        scene = from_mitsuba(scene, subdivisions)
    return Renderer(scene, normals, crease_angle).render(shading, model, ssaa, cull_backfaces, time)


def render_tensor(scene, params=None, shading: str = "phong", model: str = "bsdf", ssaa: int = 1,
                  cull_backfaces: bool = False, normals: str = "auto", crease_angle=None, time: float = 0.0,
                  antialias: bool = True):
    """A differentiable frame of a Mitsuba scene (``mi.Scene``), see :meth:`Renderer.render_tensor`.

    ``params`` defaults to ``mi.traverse(scene)``. Each call uploads the scene
    anew: an optimisation loop should keep one :class:`Renderer` instead.
    """
    _check_options(shading, model, ssaa)
    if params is None:
        params = mi.traverse(scene)
    renderer = Renderer(from_mitsuba(scene), normals, crease_angle)
    return renderer.render_tensor(shading, model, ssaa, cull_backfaces, time, params, antialias)


def render_file(path, defines=None, **options) -> np.ndarray:
    """Load a scene file with :func:`mitsuba_shade.io.load_scene` and :func:`render` it."""
    return render(io.load_scene(path, defines), **options)
