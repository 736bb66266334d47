"""What makes a rasterized frame differentiable: the frame's inputs as Dr.Jit values, and edge antialiasing.

:meth:`mitsuba_shade.raster.Renderer.render_tensor` renders through the same
stages as :meth:`~mitsuba_shade.raster.Renderer.render`, with two changes:

* **Inputs** (:func:`frame_inputs`): light intensities and positions, the
  ambient radiance, vertex positions, normals and colours are read, for each
  frame, from the Mitsuba scene's parameters (``mi.traverse(scene)``) as Dr.Jit
  arrays, so gradients enabled on them (``dr.enable_grad``) flow into the
  image. BSDF parameters need nothing here: the ``bsdf`` model evaluates the
  scene's BSDF objects, which ``params.update()`` has updated. Values that are
  Dr.Jit variables are opaque to the kernels, so a loop that changes them does
  not recompile.
* **Coverage** (:func:`antialias`): visibility (which triangle a sample sees)
  is discrete and has no derivative. An analytic edge-antialiasing step, after
  the idea of Laine et al. 2020 ("Modular Primitives for High-Performance
  Differentiable Rendering", nvdiffrast's ``antialias``), blends the two
  samples on either side of each silhouette edge by how far the edge lies
  between their centres. The blend weight is a continuous function of the edge's
  projected vertices, so the image's derivative with respect to vertex
  positions includes the silhouette's motion.

How the antialiasing step works (:func:`antialias`):

1. The frame's silhouette edges: each unique mesh edge (:func:`mesh_edges`,
   vertices welded by position) on a boundary, or whose two faces lie on the
   same side of it on screen (the surface folds there, front against back).
2. Each is walked along the rows of sample centres it crosses if it is
   steeper than 45 degrees, else along the columns, so that each edge's
   motion is counted once. At each crossing it lies between two adjacent
   samples: the inner one on the side of its faces, the outer one beyond.
3. It is used where it is visible: the inner sample sees its mesh, the outer
   one nothing, another mesh behind the edge, or its own mesh well behind it
   (:data:`SELF_OCCLUSION_GAP`). The same mesh near the edge's depth means
   the surface continues past the edge: one of the hidden zigzags that the
   contour of a tessellated smooth surface makes. Of several edges between
   the same two samples, the outermost counts.
4. With d the edge's distance from the inner centre (0 to 1): for d > 1/2 the
   edge covers d - 1/2 of the outer pixel, whose colour moves towards the
   inner one by that weight; for d < 1/2 it uncovers 1/2 - d of the inner
   pixel, whose colour moves towards the outer one. The weight is zero at
   d = 1/2, so the image is continuous as an edge crosses a sample centre, and
   d carries the gradients of the edge's projected vertices: per row,
   (c_inner - c_outer) times the derivative of d, the exact derivative of the
   covered area for a straight edge over pixels of constant colour.

Reuse between frames (:class:`EdgeBlend`, :class:`Reuse`, and the renderer's
frame cache in :meth:`~mitsuba_shade.raster.Renderer.render_tensor`): while
the vertex positions are the same Dr.Jit variables without gradients and the
camera stays, a frame takes the visibility, the silhouette blend and the
shading inputs of the previous one; docs/differentiable.md ("What a step
reuses") says what and why.

Not differentiated (by construction): the visibility itself (which triangle is
nearest at a sample), triangles clipped at the near plane or the guard band
(their new edges get no antialiasing), and the vertex normals that the
rasterizer computes itself when a mesh has none in its file (they are
computed once, on the host; a mesh with ``vertex_normals`` has them as a
parameter, read each frame). Tessellated analytic shapes (``sphere``,
``disk``) have no vertex parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.brdf import clamp
from mitsuba_shade.raster import pipeline

#: Neighbour index of a mesh boundary edge (no triangle on the other side).
NO_NEIGHBOUR = 0xFFFFFFFF
#: Where a mesh's outline passes over the same mesh, the surface seen beyond it
#: must lie this factor farther (in depth) than the edge for the edge to be
#: antialiased: nearer, the sample sees the surface continuing past a hidden
#: zigzag of the tessellated contour (see :func:`antialias`).
SELF_OCCLUSION_GAP = 1.1


@dataclass
class FrameLight:
    """A light of one differentiable frame: :class:`~mitsuba_shade.raster.scene.Light`'s fields as Dr.Jit
    values where the scene's parameters give them (NumPy values elsewhere)."""

    kind: str
    vector: object
    intensity: object
    classic_intensity: object


@dataclass
class FrameInputs:
    """Everything the shading of one frame reads, on the device (see :func:`frame_inputs`).

    positions : mi.Point3f (device vertices); normals : mi.Vector3f; uvs : mi.Point2f
    colors : mi.Color3f or None; face_normals : mi.Vector3f; face_centroids : mi.Point3f
    face_uvs : mi.Point2f (the three None: the device scene's own, made where flat shading reads them)
    lights : list of FrameLight; ambient, background : Color3f or (3,) floats
    """

    positions: object
    normals: object
    uvs: object
    colors: object
    face_normals: object
    face_centroids: object
    face_uvs: object
    lights: list
    ambient: object
    background: object


def _identity(value):
    """The Dr.Jit variable indices of ``value`` (nested arrays: of each component), or None where it carries
    gradients (its result must then carry them too) or is a host value (NumPy: changed in place unseen).
    ``None`` itself is ``"none"``."""
    if value is None:
        return "none"
    if not dr.is_jit_v(value):
        return None
    if dr.grad_enabled(value):
        return None
    if dr.depth_v(value) > 1:
        parts = tuple(_identity(component) for component in value)
        return None if any(part is None for part in parts) else parts
    return value.index


def pinned(value):
    """A second object holding the same variables: the caller's may be updated in place later."""
    if dr.is_array_v(value):
        return type(value)(value)
    return value


class Reuse:
    """Results of a frame's steps that the next frame may take again, one slot per name.

    A slot is taken again while each of its inputs is the same Dr.Jit
    variable (and none carries a gradient): an input changed or replaced has a
    new variable index. The inputs are held (pinned), so that their indices
    cannot be handed to another variable while the slot names them. Results
    are evaluated when stored.
    """

    def __init__(self):
        self.slots = {}

    def get(self, name, inputs, compute):
        key = tuple(_identity(value) for value in inputs)
        if any(part is None for part in key):
            return compute()
        slot = self.slots.get(name)
        if slot is not None and slot[0] == key:
            return slot[2]
        result = compute()
        if result is not None:
            dr.eval(result)
        self.slots[name] = (key, [pinned(value) for value in inputs], result)
        return result


def _lookup(params, key):
    if params is None:
        return None
    try:
        return params[key]
    except KeyError:
        return None


def bound_parameters(scene, params) -> dict:
    """What ``params`` gives for the scene's parameter map: {what: {index: value}} (see :func:`frame_inputs`).

    An empty per-vertex buffer is not bound: Mitsuba lists ``vertex_normals``
    (and ``vertex_color``) of every mesh, empty where the mesh has none (an OBJ
    or PLY loaded with ``face_normals=true``), and such a mesh keeps the normals
    it was uploaded with, as :meth:`Renderer.render` uses them.
    """
    bound = {}
    for key, (what, index) in scene.parameter_map.items():
        value = _lookup(params, key)
        if value is None or (what in _VERTEX_ATTRIBUTES and dr.width(value) == 0):
            continue
        bound.setdefault(what, {})[index] = value
    return bound


#: The per-vertex attributes a mesh may lack (an empty buffer in ``mi.traverse``).
_VERTEX_ATTRIBUTES = ("vertex_normals", "vertex_colors")


def geometry_stamp(bound: dict):
    """What identifies a frame's vertex positions for reuse, or None where they cannot be reused.

    ``()`` when no vertex positions are bound (the uploaded ones); else one
    ``(mesh, Dr.Jit variable index)`` per bound mesh (:func:`_identity`). None where a bound value
    carries gradients (the visibility's barycentrics and the silhouette blend
    must then carry them too) or is not a Dr.Jit array (no identity to compare).
    A value changed in place (``params[key] += ...``) or replaced gets a new
    variable index, so its stamp changes.
    """
    stamp = tuple((mesh, _identity(value)) for mesh, value in sorted(bound.get("vertex_positions", {}).items()))
    return None if any(identity is None for _, identity in stamp) else stamp


def frame_inputs(scene, device, params=None, bound=None, positions_inputs=None, reuse=None) -> FrameInputs:
    """The inputs of a frame: those the scene's parameter map names read from ``params``, the rest as uploaded.

    Parameters
    ----------
    scene : RasterScene (its :attr:`~mitsuba_shade.raster.scene.RasterScene.parameter_map` says which keys)
    device : DeviceScene
    params : ``mi.SceneParameters`` of the Mitsuba scene (or a dict key -> value), or None
    bound : :func:`bound_parameters` of ``params`` where already computed
    positions_inputs : (positions, face_normals, face_centroids) of an earlier frame with the same
        :func:`geometry_stamp`, used instead of reading the vertex positions again; or None
    reuse : :class:`Reuse` of the frames that share the geometry, or None: the vertex normals and colours
        are then taken again while the parameters that set them stay
    """
    if bound is None:
        bound = bound_parameters(scene, params)
    positions, normals, colors = device.positions, device.normals, device.colors
    face_normals, face_centroids = device.face_normals, device.face_centroids
    if positions_inputs is not None:
        positions, face_normals, face_centroids = positions_inputs
        bound = {what: values for what, values in bound.items() if what != "vertex_positions"}
    for mesh, value in bound.get("vertex_positions", {}).items():
        positions = _replace_vertices(positions, device, mesh, dr.unravel(mi.Point3f, mi.Float(value)))
    normal_values, color_values = bound.get("vertex_normals", {}), bound.get("vertex_colors", {})

    def replaced_normals():
        result = normals
        for mesh, value in normal_values.items():
            result = _replace_vertices(result, device, mesh, dr.unravel(mi.Vector3f, mi.Float(value)))
        return result

    def replaced_colors():
        result = colors
        for mesh, value in color_values.items():
            result = _replace_vertices(result, device, mesh, dr.unravel(mi.Color3f, mi.Float(value)))
        # A colour stepped below zero (or to NaN) by an optimiser shades as black.
        return None if result is None else clamp(result, 0.0)

    if reuse is None:
        normals, colors = replaced_normals(), replaced_colors()
    else:
        normals = reuse.get("vertex normals", [normals, *normal_values.values()], replaced_normals)
        colors = reuse.get("vertex colors", [colors, *color_values.values()], replaced_colors)
    if "vertex_positions" in bound and dr.width(device.faces[0]) > 0:
        corners = [dr.gather(mi.Point3f, positions, f) for f in device.faces]
        cross = dr.cross(corners[1] - corners[0], corners[2] - corners[0])
        length = dr.norm(cross)
        face_centroids = (corners[0] + corners[1] + corners[2]) * (1.0 / 3.0)
        polygon = getattr(device, "face_polygon", None)
        if polygon is not None and device.polygon_count < dr.width(polygon):
            # One shading point per flat polygon, as prepare() computes it (scene.polygon_points): the summed
            # area vector, and the area-weighted centroid; differentiable (scatter-add, gather).
            count = device.polygon_count

            def polygon_sum(value):  # each face gets the sum of its polygon's faces' values
                total = dr.zeros(mi.Float, count)
                dr.scatter_add(total, value, polygon)
                return dr.gather(mi.Float, total, polygon)

            area = polygon_sum(length)
            weighted = mi.Point3f(*(polygon_sum(face_centroids[k] * length) for k in range(3)))
            face_centroids = dr.select(area > 0, weighted / dr.select(area > 0, area, 1.0), face_centroids)
            cross = mi.Vector3f(*(polygon_sum(cross[k]) for k in range(3)))
            length = dr.norm(cross)
        face_normals = dr.select(length > 0, cross / dr.select(length > 0, length, 1.0), 0.0)
    lights = []
    intensities, light_positions = bound.get("light_intensity", {}), bound.get("light_position", {})
    for index, light in enumerate(scene.lights):
        intensity, classic = light.intensity, light.classic_intensity
        if index in intensities:
            intensity = mi.Color3f(intensities[index])
            # The classic models' Id is a fixed multiple of I (1 / (pi d^2) or 1 / pi, see scene.py).
            ratio = np.where(light.intensity > 0, light.classic_intensity / np.where(light.intensity > 0,
                                                                                     light.intensity, 1.0), 0.0)
            classic = intensity * mi.Color3f(*(float(r) for r in ratio))
        vector = mi.Point3f(light_positions[index]) if index in light_positions else light.vector
        lights.append(FrameLight(light.kind, vector, intensity, classic))
    ambient, background = scene.ambient, scene.background
    if "ambient" in bound:
        total = None
        for value in bound["ambient"].values():
            total = mi.Color3f(value) if total is None else total + mi.Color3f(value)
        if np.array_equal(np.asarray(scene.background), np.asarray(scene.ambient)):
            background = total  # a constant emitter is also what the camera sees behind the meshes
        ambient = total
    return FrameInputs(positions, normals, device.uvs, colors, face_normals, face_centroids, device.face_uvs,
                       lights, ambient, background)


def _replace_vertices(current, device, mesh: int, values):
    """``current`` (per device vertex) with mesh ``mesh``'s vertices taken from ``values`` (per input vertex)."""
    mine = device.vertex_shape == mesh
    local = device.vertex_source - device.source_offsets[mesh]
    return dr.select(mine, dr.gather(type(current), values, local, active=mine), current)


# --- edge antialiasing ------------------------------------------------------------

@dataclass
class MeshEdges:
    """The unique edges of the device meshes (host topology, computed once per renderer by :func:`mesh_edges`).

    Attributes (mi.UInt32, one entry per edge)
    ----------
    start, end : its two vertices, as ordered in ``face0``
    third0, third1 : the third vertex of ``face0`` and of ``face1``
    face0, face1 : the faces on either side; ``face1`` is :data:`NO_NEIGHBOUR` on a mesh boundary
    """

    start: object
    end: object
    third0: object
    third1: object
    face0: object
    face1: object


def mesh_edges(positions: np.ndarray, faces: np.ndarray) -> MeshEdges:
    """Each edge of the triangle list once, with the faces on either side.

    Vertices are welded by position first, so that vertices split for normals
    or uvs (at creases, seams) still join their faces: such an edge is inside
    the surface, not a boundary. An edge with more than two faces keeps two of them.
    """
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    m = len(faces)
    empty = np.zeros(0, np.uint32)
    if m == 0:
        return MeshEdges(*(mi.UInt32(empty) for _ in range(6)))
    _, welded = np.unique(np.asarray(positions, np.float32), axis=0, return_inverse=True)
    welded = welded.ravel()[faces]
    a, b = welded, np.roll(welded, -1, axis=1)
    lo, hi = np.minimum(a, b).ravel(), np.maximum(a, b).ravel()
    key = lo * (int(welded.max()) + 1) + hi
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    starts = np.concatenate([[True], sorted_key[1:] != sorted_key[:-1]])
    first = order[starts]  # half-edge (face * 3 + k) that represents each edge
    group = np.cumsum(starts) - 1
    has_second = np.zeros(len(first), bool)
    second = np.zeros(len(first), np.int64)
    nxt = np.nonzero(~starts)[0]
    # The second half-edge of each group (the first one that is not the group's representative).
    g = group[nxt]
    keep = np.concatenate([[True], g[1:] != g[:-1]]) if len(g) else np.zeros(0, bool)
    has_second[g[keep]] = True
    second[g[keep]] = order[nxt[keep]]
    degenerate = lo[first] == hi[first]
    first, second, has_second = first[~degenerate], second[~degenerate], has_second[~degenerate]
    f0, k0 = first // 3, first % 3
    f1, k1 = second // 3, second % 3
    u32 = lambda array: mi.UInt32(np.ascontiguousarray(array, dtype=np.uint32))  # noqa: E731
    return MeshEdges(start=u32(faces[f0, k0]), end=u32(faces[f0, (k0 + 1) % 3]), third0=u32(faces[f0, (k0 + 2) % 3]),
                     third1=u32(np.where(has_second, faces[f1, (k1 + 2) % 3], 0)), face0=u32(f0),
                     face1=u32(np.where(has_second, f1, NO_NEIGHBOUR)))


def _edge_function(ax, ay, bx, by, px, py):
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


@dataclass
class EdgeBlend:
    """Where the silhouette edges of a frame blend samples (see :func:`edge_blend`), one entry per crossing.

    Attributes
    ----------
    target : mi.UInt32, the sample whose colour moves
    other : mi.UInt32, the sample on the other side of the edge, whose colour it moves towards
    weight : mi.Float in [0, 1/2], by how much; carries the gradients of the edge's projected vertices
    active : mi.Bool or None, which entries count (None: all of them, as in a :meth:`compressed` blend)
    """

    target: object
    other: object
    weight: object
    active: object = None

    def apply(self, image):
        """``image`` (mi.Color3f of width w h) with each crossing's blend added: a gather, a lerp, a scatter."""
        if self.target is None:
            return image
        active = True if self.active is None else self.active
        # Few crossings against a whole image: direct (atomic) scatter-adds, here and in the backward pass of
        # the gathers. Left to choose, the LLVM backend gives each thread a copy of the image and reduces
        # them afterwards, a memset and a reduction of the whole image per channel and per scatter.
        direct = dr.ReduceMode.Direct
        c_target = dr.gather(mi.Color3f, image, self.target, active=active, mode=direct)
        c_other = dr.gather(mi.Color3f, image, self.other, active=active, mode=direct)
        delta = dr.zeros(mi.Color3f, dr.width(image))
        dr.scatter_add(delta, self.weight * (c_other - c_target), self.target, active=active, mode=direct)
        return image + delta

    def compressed(self) -> "EdgeBlend":
        """The active entries only, evaluated and detached: a fixed blend, reusable while geometry and camera
        stay (the weights then have no gradient to carry)."""
        if self.target is None:
            return self
        keep = dr.compress(self.active)
        if dr.width(keep) == 0:
            return EdgeBlend(None, None, None)
        blend = EdgeBlend(dr.gather(mi.UInt32, self.target, keep), dr.gather(mi.UInt32, self.other, keep),
                          dr.gather(mi.Float, dr.detach(self.weight), keep))
        dr.eval(blend.target, blend.other, blend.weight)
        return blend


def antialias(image, visibility, geometry, x, y, z, edges: MeshEdges, face_shape, near):
    """The sample image with every visible silhouette edge blended across the two samples it passes between.

    Parameters
    ----------
    image : mi.Color3f of width w h (row-major samples), may carry gradients
    visibility : VisibilityBuffer of those samples (its depth is detached here)
    geometry : ClippedGeometry the visibility was rasterized from (its first
        vertices are the device vertices, which ``edges`` index)
    x, y : mi.Float, raster positions of the clipped vertices, carrying the gradients of the vertex positions
    z : mi.Float, camera-space depth of the device vertices
    edges : MeshEdges of the device faces
    face_shape : mi.UInt32, mesh index of each device face
    near : float, the near clip distance (edges reaching in front of it are skipped)

    Returns
    -------
    mi.Color3f of width w h; see the module docstring for the method.
    """
    return edge_blend(visibility, geometry, x, y, z, edges, face_shape, near).apply(image)


def edge_blend(visibility, geometry, x, y, z, edges: MeshEdges, face_shape, near) -> EdgeBlend:
    """The blends of :func:`antialias` (parameters as there, without the image): which sample moves towards
    which, and by how much. They depend on the geometry and the camera only, not on the colours."""
    Float, UInt32 = mi.Float, mi.UInt32
    nothing = EdgeBlend(None, None, None)
    width, height = visibility.width, visibility.height
    if dr.width(edges.start) == 0 or dr.width(visibility.covered) == 0:
        return nothing
    depth = dr.full(Float, float("inf"), width * height)
    dr.scatter(depth, dr.detach(visibility.depth), visibility.covered)
    xd, yd = dr.detach(x), dr.detach(y)
    # 1. The silhouette edges of this frame: on a boundary, or between a front and a back face.
    sx, sy = dr.gather(Float, xd, edges.start), dr.gather(Float, yd, edges.start)
    ex, ey = dr.gather(Float, xd, edges.end), dr.gather(Float, yd, edges.end)
    t0x, t0y = dr.gather(Float, xd, edges.third0), dr.gather(Float, yd, edges.third0)
    t1x, t1y = dr.gather(Float, xd, edges.third1), dr.gather(Float, yd, edges.third1)
    side0 = _edge_function(sx, sy, ex, ey, t0x, t0y)
    side1 = _edge_function(sx, sy, ex, ey, t1x, t1y)
    boundary = edges.face1 == NO_NEIGHBOUR
    # Both faces on the same side of the edge on screen: the surface folds there (front against back).
    silhouette = boundary | ((side0 > 0) == (side1 > 0))
    in_front = (dr.gather(Float, z, edges.start) > near) & (dr.gather(Float, z, edges.end) > near) & (
        dr.gather(Float, z, edges.third0) > near)
    silhouette &= in_front & (side0 != 0)
    chosen = dr.compress(silhouette)
    if dr.width(chosen) == 0:
        return nothing
    start, end = dr.gather(UInt32, edges.start, chosen), dr.gather(UInt32, edges.end, chosen)
    inner_positive = dr.gather(Float, side0, chosen) > 0  # which side of the edge the surface lies on
    shape = dr.gather(UInt32, face_shape, dr.gather(UInt32, edges.face0, chosen))
    ax, ay = dr.gather(Float, xd, start), dr.gather(Float, yd, start)
    bx, by = dr.gather(Float, xd, end), dr.gather(Float, yd, end)
    steep = dr.abs(by - ay) >= dr.abs(bx - ax)  # steep edges cross rows (horizontal pairs), the others columns
    # 2. The rows (steep) or columns (flat) of sample centres each edge crosses.
    lo_coord = dr.select(steep, dr.minimum(ay, by), dr.minimum(ax, bx))
    hi_coord = dr.select(steep, dr.maximum(ay, by), dr.maximum(ax, bx))
    extent = dr.select(steep, float(height), float(width))
    first_line = dr.maximum(dr.ceil(lo_coord - 0.5), 0.0)
    last_line = dr.minimum(dr.ceil(hi_coord - 0.5) - 1.0, extent - 1.0)
    lines = clamp(last_line - first_line + 1.0, 0.0)  # an edge with a NaN end crosses no line
    most = int(dr.max(lines)[0]) if dr.width(lines) else 0
    if most == 0:
        return nothing
    count = dr.width(chosen)
    lane = dr.arange(UInt32, count * most)
    edge, offset = lane // most, lane % most
    active = Float(offset) < dr.gather(Float, lines, edge)
    lane_edge = dr.compress(active)
    edge, offset = dr.gather(UInt32, edge, lane_edge), dr.gather(UInt32, offset, lane_edge)
    e_start, e_end = dr.gather(UInt32, start, edge), dr.gather(UInt32, end, edge)
    steep_e = dr.gather(mi.Bool, steep, edge)
    # Attached endpoints: the crossing point moves with the vertices.
    px0, py0 = dr.gather(Float, x, e_start), dr.gather(Float, y, e_start)
    px1, py1 = dr.gather(Float, x, e_end), dr.gather(Float, y, e_end)
    line = dr.gather(Float, first_line, edge) + Float(offset)
    centre = line + 0.5
    # Along the crossing axis (x for steep edges), where the edge passes the line of centres.
    u0, u1 = dr.select(steep_e, py0, px0), dr.select(steep_e, py1, px1)
    v0, v1 = dr.select(steep_e, px0, py0), dr.select(steep_e, px1, py1)
    t = (centre - u0) / dr.select(u1 != u0, u1 - u0, 1.0)
    crossing = v0 + t * (v1 - v0)
    low = dr.floor(dr.detach(crossing) - 0.5)  # the sample centres low + 0.5 and low + 1.5 straddle it
    span = dr.select(steep_e, float(width), float(height))
    inside_raster = (low >= 0) & (low + 1 < span)
    # Which of the two samples lies on the surface's side of the edge: the "inner" one.
    qx = dr.select(steep_e, low + 0.5, centre)
    qy = dr.select(steep_e, centre, low + 0.5)
    low_side = _edge_function(dr.detach(px0), dr.detach(py0), dr.detach(px1), dr.detach(py1), qx, qy) > 0
    inner_low = low_side == dr.gather(mi.Bool, inner_positive, edge)
    d = dr.select(inner_low, crossing - (low + 0.5), (low + 1.5) - crossing)  # from the inner centre, in [0, 1]
    low_pixel = dr.select(steep_e, UInt32(line) * width + UInt32(low), UInt32(low) * width + UInt32(line))
    high_pixel = low_pixel + dr.select(steep_e, UInt32(1), UInt32(width))
    inner = dr.select(inner_low, low_pixel, high_pixel)
    outer = dr.select(inner_low, high_pixel, low_pixel)
    # 3. Visible edges only: the inner sample sees this mesh, the outer one nothing nearer than the edge.
    inner_triangle = dr.gather(UInt32, visibility.triangle, inner, active=inside_raster)
    outer_triangle = dr.gather(UInt32, visibility.triangle, outer, active=inside_raster)
    covered_inner = inner_triangle != pipeline.NO_TRIANGLE
    inner_shape = dr.gather(UInt32, face_shape, dr.gather(UInt32, geometry.source_face, inner_triangle,
                                                          active=covered_inner), active=covered_inner)
    za, zb = dr.gather(Float, z, e_start), dr.gather(Float, z, e_end)
    edge_depth = dr.rcp(dr.lerp(dr.rcp(za), dr.rcp(zb), dr.detach(t)))
    outer_depth = dr.gather(Float, depth, outer, active=inside_raster)
    edge_shape = dr.gather(UInt32, shape, edge)
    visible = inside_raster & covered_inner & (inner_shape == edge_shape)
    covered_outer = outer_triangle != pipeline.NO_TRIANGLE
    outer_shape = dr.gather(UInt32, face_shape, dr.gather(UInt32, geometry.source_face, outer_triangle,
                                                          active=covered_outer), active=covered_outer)
    # The outer sample must see past the edge: nothing, another mesh not in front of it, or this mesh
    # well behind it (a self-occluding outline). Seeing this mesh near the edge's depth means the
    # surface goes on there: the edge is one of the contour's inner zigzags, hidden in the surface.
    behind = dr.select(outer_shape == edge_shape, SELF_OCCLUSION_GAP, 1.0 - 1e-4)
    visible &= ~covered_outer | (outer_depth >= edge_depth * behind)
    visible &= (dr.detach(d) >= 0) & (dr.detach(d) <= 1)
    # One edge per pair of samples: the outermost. The contour of a tessellated smooth surface zigzags,
    # and two of its edges may pass between the same two samples; only the outer one is the outline.
    pair = low_pixel + dr.select(steep_e, UInt32(0), UInt32(width * height))
    outermost = dr.full(Float, -1.0, 2 * width * height)
    dr.scatter_reduce(dr.ReduceOp.Max, outermost, dr.detach(d), pair, active=visible)
    visible &= dr.gather(Float, outermost, pair, active=visible) == dr.detach(d)
    # 4. Blend: the edge covers d - 1/2 of the outer sample (which moves towards the inner one), or
    # uncovers 1/2 - d of the inner one (which moves towards the outer one).
    into_outer = dr.detach(d) > 0.5
    return EdgeBlend(target=dr.select(into_outer, outer, inner), other=dr.select(into_outer, inner, outer),
                     weight=dr.select(into_outer, d - 0.5, 0.5 - d), active=visible)
