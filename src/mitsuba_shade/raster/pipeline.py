"""The rasterizer's stages, each a function on plain Dr.Jit arrays.

Stages, in order (every one is vectorised array code: no per-pixel or
per-triangle Python loop, so it runs on the LLVM and the CUDA backends):

1. :func:`to_camera`   world positions -> camera space (Mitsuba's sensor frame)
2. :func:`clip`        frustum culling and near-plane clipping; triangles that
                       cross the near plane are cut there (never wrapped behind
                       the eye), producing a :class:`ClippedGeometry` whose new
                       vertices remember the edge they lie on
3. :func:`project`     camera space -> raster position (pixels) and 1/z
4. :func:`rasterize`   the visibility buffer (:class:`VisibilityBuffer`):
                       nearest triangle, perspective-correct barycentrics and
                       depth per sample
5. :func:`interpolate` any per-vertex attribute at every covered sample
6. shading (:mod:`mitsuba_shade.raster.shade`), then
7. :func:`resolve`     box-filter N x N supersamples down to pixels
   (:func:`interleaved_image` / :func:`interleave`: the (h, w, 3) layout that
   reads back to the host without a copy).

Conventions
-----------
Raster space: pixel (x, y) covers [x, x+1) x [y, y+1), y down, sample at its
centre (x + 0.5, y + 0.5). Array types are looked up on ``mi`` at call time
(``mi.Float`` ...), so the active Mitsuba variant picks the backend.

Fill rule (no gaps, no double coverage): a sample is inside a triangle when
its three edge functions are positive, or zero on a *top-left* edge. The edge
function of an edge is always evaluated from its endpoints in one canonical
order (lexicographic on the raster position) and negated as needed, so two
triangles sharing an edge compute bit-identical values of opposite sign:
every sample on a shared edge goes to exactly one of them, in any precision.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import drjit as dr
import mitsuba as mi
import numpy as np

#: Triangle id of a sample that no triangle covers.
NO_TRIANGLE = 0xFFFFFFFF

#: Default bound on the fragments (bounding-box samples) tested per batch. It
#: bounds peak memory (about 8 bytes per fragment) whatever the mesh size.
DEFAULT_BATCH_FRAGMENTS = 1 << 24



def filled(kind, value, n):
    """An evaluated array of ``n`` copies of ``value`` (a Dr.Jit type ``kind``), written by a kernel.

    ``dr.full`` of a nonzero value fills the array with a memset that runs on
    one thread: 0.74 ms for a 1024^2 z-buffer and 2.4 ms for a 1024^2 RGB
    image on the LLVM backend, where this kernel, spread over every core,
    takes 0.21 and 0.35 ms.
    """
    array = dr.zeros(kind, n) + dr.opaque(kind, value)
    dr.eval(array)
    return array


def _types():
    return mi.Float, mi.UInt32, dr.uint64_array_t(mi.Float), dr.int32_array_t(mi.Float)


# --- 1. transform -------------------------------------------------------------

def to_camera(positions, world_to_camera):
    """World positions to camera space.

    Parameters
    ----------
    positions : mi.Point3f of width n, world space
    world_to_camera : (4, 4) array-like, affine

    Returns
    -------
    mi.Point3f of width n: camera space, +z forward, +y up, +x to the image's left.
    """
    # Opaque (a value read by the kernel, not a literal compiled into it): a
    # moving camera then reuses the compiled kernels instead of recompiling them.
    m = [[dr.opaque(mi.Float, float(world_to_camera[r][c])) for c in range(4)] for r in range(3)]
    x, y, z = positions.x, positions.y, positions.z
    return mi.Point3f(m[0][0] * x + m[0][1] * y + m[0][2] * z + m[0][3],
                      m[1][0] * x + m[1][1] * y + m[1][2] * z + m[1][3],
                      m[2][0] * x + m[2][1] * y + m[2][2] * z + m[2][3])


# --- 2. clip ------------------------------------------------------------------

@dataclass
class ClippedGeometry:
    """Triangles after culling and near-plane clipping.

    Vertex ``k`` of the clipped geometry lies on the input edge
    ``(edge_start[k], edge_end[k])`` at parameter ``edge_t[k]``: its attributes
    are ``lerp(attr[edge_start], attr[edge_end], edge_t)``. The first n vertices
    are the input vertices themselves (start = end = k, t = 0). Vertices made
    by the guard-band clip lie inside an input triangle: their attributes are
    ``lerp(lerp(attr[edge_start], attr[edge_end], edge_t), attr[edge_third], edge_u)``
    (``edge_third`` and ``edge_u`` are None when no triangle needed it, the
    common case, so interpolation then costs two gathers per corner, not three).

    Attributes
    ----------
    positions : mi.Point3f of width n', camera space
    edge_start, edge_end : mi.UInt32 of width n', input vertex indices
    edge_t : mi.Float of width n', in [0, 1]
    faces : list of 3 mi.UInt32 of width m', clipped-vertex indices
    source_face : mi.UInt32 of width m', the input triangle of each output triangle
    edge_third : mi.UInt32 of width n' or None, input vertex index
    edge_u : mi.Float of width n' or None, in [0, 1]
    direct : bool, True when the clip made no vertex (n' = n, vertex k is input
        vertex k, ``edge_t`` all 0): :func:`interpolate` then gathers the
        attribute at the vertex itself, one gather per corner instead of
        start, end, t and two attribute gathers (the same values:
        ``lerp(a, a, 0) == a`` exactly, and the same derivatives)
    """

    positions: object
    edge_start: object
    edge_end: object
    edge_t: object
    faces: list
    source_face: object
    edge_third: object = None
    edge_u: object = None
    direct: bool = False

    @property
    def face_count(self) -> int:
        return dr.width(self.source_face)


def _frustum_outside(p, focal, width, height, far):
    """Per vertex, a bit per frustum side plane (and far) it lies outside of."""
    _, UInt32, _, _ = _types()
    half_w, half_h = 0.5 * width, 0.5 * height
    # px = W/2 - f x / z < 0  <=>  f x - (W/2) z > 0: a half-space through the eye,
    # valid for any sign of z, so "all three vertices outside" culls exactly.
    bits = dr.select(focal * p.x - half_w * p.z > 0, UInt32(1), UInt32(0))
    bits |= dr.select(-focal * p.x - half_w * p.z > 0, UInt32(2), UInt32(0))
    bits |= dr.select(focal * p.y - half_h * p.z > 0, UInt32(4), UInt32(0))
    bits |= dr.select(-focal * p.y - half_h * p.z > 0, UInt32(8), UInt32(0))
    bits |= dr.select(p.z > far, UInt32(16), UInt32(0))
    return bits


#: Guard band of the clip, in pixels beyond each side of the raster: triangles
#: reaching further out are clipped to it (:func:`_clip_to_guard_band`), so that
#: the raster-space setup never sees coordinates beyond about 2^14 + the raster
#: size. Without it, a triangle with vertices at 1e19 in front of the camera
#: overflowed float32 in its edge functions and drew nothing. Within the band,
#: float32 places edges to about 1/500 pixel.
GUARD_BAND = 1 << 14


def clip(positions_camera, faces, near, far, focal, width, height, guard_band=GUARD_BAND):
    """Cull triangles outside the view frustum, clip those crossing the near plane, then those beyond the guard band.

    Parameters
    ----------
    positions_camera : mi.Point3f of width n, camera space
    faces : list of 3 mi.UInt32 of width m, vertex indices
    near, far : float, clip distances (z in camera space)
    focal : float, pixels per unit x/z (:attr:`Camera.focal_pixels`)
    width, height : int, raster size
    guard_band : float pixels or None (no guard-band clip), see :data:`GUARD_BAND`

    Returns
    -------
    ClippedGeometry. A triangle with one vertex in front of the near plane
    becomes one triangle; with two, a quad split into two triangles. Intersection
    points are computed from the inside vertex towards the outside one, so two
    triangles sharing a clipped edge get bit-identical new vertices. Triangles
    reaching beyond the guard band are cut to it and fanned into triangles
    (keeping their winding).
    """
    keep, partial, beyond = _classify_faces(positions_camera, faces, near, far, focal, width, height,
                                            guard_band)
    # The common case (every triangle whole and inside the guard band) costs one kernel for the
    # masks and two compressions, as a clip without a guard band would.
    special = partial | (keep & beyond)
    dr.eval(keep, special)
    kept = dr.compress(keep)
    # Every triangle kept whole (a mesh in view): its index lists as they are, not gathered again.
    out_faces = [list(faces) if dr.width(kept) == dr.width(faces[0]) else [dr.gather(mi.UInt32, f, kept)
                                                                           for f in faces]]
    sources = [kept]
    if dr.width(dr.compress(special)) == 0:
        return _assemble(positions_camera, None, out_faces, sources)
    crossing = dr.compress(partial)
    new_vertices = None
    if dr.width(crossing) > 0:
        cut = _cut_at_near_plane(positions_camera, faces, crossing, near)
        out_faces += cut.faces
        sources += cut.sources
        new_vertices = cut.vertices
    geometry = _assemble(positions_camera, new_vertices, out_faces, sources)
    if guard_band is not None:
        # Without near-plane cuts the output triangles are the kept input ones, whose guard
        # flags came with the masks; new vertices need their own test.
        flagged = dr.gather(mi.Bool, beyond, kept) if new_vertices is None else None
        geometry = _clip_to_guard_band(geometry, faces, focal, width, height, guard_band, flagged)
    return geometry


def _classify_faces(positions_camera, faces, near, far, focal, width, height, guard_band=None):
    """Masks (width m) of the triangles kept whole, of those crossing the near plane (the rest is culled),
    and of those with a corner beyond the guard band (all False without one)."""
    Float, UInt32, _, _ = _types()
    outside_bits = _frustum_outside(positions_camera, focal, width, height, far)
    corner_bits = [dr.gather(UInt32, outside_bits, f) for f in faces]
    culled = (corner_bits[0] & corner_bits[1] & corner_bits[2]) != 0
    if guard_band is None:
        beyond = dr.full(mi.Bool, False, dr.width(faces[0]))
    else:
        outside = _outside_guard_band(positions_camera, focal, width, height, guard_band)
        beyond = dr.gather(mi.Bool, outside, faces[0]) | dr.gather(mi.Bool, outside, faces[1]) | dr.gather(
            mi.Bool, outside, faces[2])
    inside_count = _count_true([dr.gather(Float, positions_camera.z, f) >= near for f in faces])
    keep = (inside_count == 3) & ~culled
    partial = (inside_count > 0) & (inside_count < 3) & ~culled
    return keep, partial, beyond


def _count_true(masks):
    return dr.select(masks[0], 1, 0) + dr.select(masks[1], 1, 0) + dr.select(masks[2], 1, 0)


@dataclass
class _NearCut:
    """The output of :func:`_cut_at_near_plane` for c crossing triangles.

    vertices : (positions, edge_start, edge_end, edge_t) of the 2 c new vertices
        (vertex 2 i and 2 i + 1 belong to crossing triangle i; indices from n on)
    faces : two lists of 3 mi.UInt32: one triangle per crossing triangle, then the
        second triangle of each quad (two vertices in front)
    sources : the input triangle of each of those triangles, in the same two groups
    """

    vertices: tuple
    faces: list
    sources: list


def _cut_at_near_plane(positions_camera, faces, crossing, near) -> _NearCut:
    """Cut the triangles ``crossing`` (indices into ``faces``) at z = near, keeping the part in front."""
    Float, UInt32, _, _ = _types()
    n = dr.width(positions_camera)
    c = dr.width(crossing)
    v = [dr.gather(UInt32, f, crossing) for f in faces]
    ins = [dr.gather(Float, positions_camera.z, vk) >= near for vk in v]
    one_inside = _count_true(ins) == 1
    # The odd vertex: the lone inside one (1 inside) or the lone outside one (2 inside);
    # p and q follow it in the triangle's order, which keeps the winding.
    odd = [ins[k] == one_inside for k in range(3)]
    o = dr.select(odd[0], v[0], dr.select(odd[1], v[1], v[2]))
    p = dr.select(odd[0], v[1], dr.select(odd[1], v[2], v[0]))
    q = dr.select(odd[0], v[2], dr.select(odd[1], v[0], v[1]))

    def cut(a, b):
        # Always parametrise from the inside vertex to the outside one.
        za, zb = dr.gather(Float, positions_camera.z, a), dr.gather(Float, positions_camera.z, b)
        a_in = za >= near
        start, end = dr.select(a_in, a, b), dr.select(a_in, b, a)
        z_start, z_end = dr.select(a_in, za, zb), dr.select(a_in, zb, za)
        t = (z_start - near) / (z_start - z_end)
        p_start = dr.gather(mi.Point3f, positions_camera, start)
        p_end = dr.gather(mi.Point3f, positions_camera, end)
        point = p_start + t * (p_end - p_start)
        point.z = Float(near) + dr.zeros(Float, dr.width(t))  # exactly on the plane
        return point, start, end, t

    e1, s1, d1, t1 = cut(o, p)
    e2, s2, d2, t2 = cut(o, q)
    ids = dr.arange(UInt32, c)
    i1 = n + 2 * ids
    i2 = n + 2 * ids + 1
    # One inside: (o, e1, e2). Two inside: quad (e1, p, q, e2) -> (e1, p, q), (e1, q, e2).
    first = [dr.select(one_inside, o, i1), dr.select(one_inside, i1, p), dr.select(one_inside, i2, q)]
    second_ids = dr.compress(~one_inside)
    second = [dr.gather(UInt32, i1, second_ids), dr.gather(UInt32, q, second_ids), dr.gather(UInt32, i2, second_ids)]
    # The new vertices interleaved: e1 of triangle i at n + 2 i, e2 at n + 2 i + 1.
    interleave = dr.arange(UInt32, 2 * c)
    half = interleave >> 1
    is_second = (interleave & 1) == 1

    def pick(kind, a, b):
        return dr.select(is_second, dr.gather(kind, b, half), dr.gather(kind, a, half))

    vertices = (pick(mi.Point3f, e1, e2), pick(UInt32, s1, s2), pick(UInt32, d1, d2), pick(Float, t1, t2))
    return _NearCut(vertices, [first, second], [crossing, dr.gather(UInt32, crossing, second_ids)])


def _assemble(positions_camera, new_vertices, out_faces, sources) -> ClippedGeometry:
    """The input vertices followed by the clip's new ones, and the triangle groups concatenated."""
    Float, UInt32, _, _ = _types()
    n = dr.width(positions_camera)
    identity = dr.arange(UInt32, n)
    if new_vertices is None:
        positions, start, end, t = positions_camera, identity, identity, dr.zeros(Float, n)
    else:
        new_positions, new_start, new_end, new_t = new_vertices
        positions = mi.Point3f(*(dr.concat([positions_camera[k], new_positions[k]]) for k in range(3)))
        start = dr.concat([identity, new_start])
        end = dr.concat([identity, new_end])
        t = dr.concat([dr.zeros(Float, n), new_t])
    # dr.concat cannot take empty pieces: drop them (keeping one if all are empty).
    pieces = [i for i, src in enumerate(sources) if dr.width(src) > 0] or [0]
    faces_out = [_concat([out_faces[i][k] for i in pieces]) for k in range(3)]
    source = _concat([sources[i] for i in pieces])
    return ClippedGeometry(positions, start, end, t, faces_out, source, direct=new_vertices is None)


def _guard_planes(focal, width, height, guard):
    """The guard band's four side planes through the eye, (4, 3) normals with inside where normal . d >= 0.

    px = W/2 - f x / z stays within [-guard, W + guard] iff f |x| <= (W/2 + guard) z
    (for z > 0), and likewise for y; listed in order around the band, so that
    consecutive planes meet in the band's corner rays.
    """
    half_w, half_h = 0.5 * width + guard, 0.5 * height + guard
    return np.array([[-focal, 0.0, half_w], [0.0, -focal, half_h], [focal, 0.0, half_w], [0.0, focal, half_h]])


def _outside_guard_band(p, focal, width, height, guard):
    """Per vertex (mi.Point3f, camera space): True where it projects beyond the guard band (or lies behind the eye)."""
    outside = None
    for normal in _guard_planes(focal, width, height, guard):
        side = (float(normal[0]) * p.x + float(normal[1]) * p.y + float(normal[2]) * p.z) < 0
        outside = side if outside is None else outside | side
    return outside


def _clip_to_guard_band(geometry: ClippedGeometry, input_faces, focal, width, height, guard,
                        flagged=None) -> ClippedGeometry:
    """Cut the triangles of ``geometry`` that reach beyond the guard band to it.

    ``flagged`` (mi.Bool per triangle of ``geometry``, optional) says which
    reach beyond; otherwise it is computed on the device. The flagged
    triangles, few in any real scene, are clipped on the host by
    :func:`_clip_triangles_to_band`, and fanned into triangles whose vertices
    carry their barycentric weights on the input triangle.
    """
    Float, UInt32, _, _ = _types()
    planes = _guard_planes(focal, width, height, guard)
    p = geometry.positions
    if flagged is None:
        outside = _outside_guard_band(p, focal, width, height, guard)
        corners_out = [dr.gather(mi.Bool, outside, f) for f in geometry.faces]
        flagged = corners_out[0] | corners_out[1] | corners_out[2]
    chosen = dr.compress(flagged)
    if dr.width(chosen) == 0:
        return geometry
    kept = dr.compress(~flagged)
    # The flagged triangles' corners on the host: positions and barycentric weights on the source triangle.
    corner_ids = mi.UInt32(np.stack([dr.gather(UInt32, f, chosen).numpy() for f in geometry.faces], 1).ravel())
    source = dr.gather(UInt32, geometry.source_face, chosen).numpy()
    source_corners = np.stack([dr.gather(UInt32, f, mi.UInt32(source)).numpy() for f in input_faces], axis=1)
    corners = np.stack([dr.gather(Float, p[c], corner_ids).numpy() for c in range(3)], -1).astype(np.float64)
    start = dr.gather(UInt32, geometry.edge_start, corner_ids).numpy().reshape(-1, 3)
    end = dr.gather(UInt32, geometry.edge_end, corner_ids).numpy().reshape(-1, 3)
    t = dr.gather(Float, geometry.edge_t, corner_ids).numpy().astype(np.float64).reshape(-1, 3)
    corner_weights = _corner_weights(start, end, t, source_corners)  # (T, 3 corners, 3 source corners)
    positions, weights, owner, fan = _clip_triangles_to_band(corners.reshape(-1, 3, 3), planes)
    weights = np.einsum("vk,vks->vs", weights, corner_weights[owner])  # on the source triangle's corners
    n = dr.width(geometry.positions)
    columns = source_corners[owner].astype(np.uint32)
    w01 = weights[:, 0] + weights[:, 1]
    new_t = np.where(w01 > 0, weights[:, 1] / np.where(w01 > 0, w01, 1.0), 0.0)

    def cat(device, host, kind):
        return _concat([device, kind(host)])

    fan_faces = [UInt32((fan[:, k] + n).astype(np.uint32)) for k in range(3)]
    return ClippedGeometry(
        positions=mi.Point3f(*(cat(p[c], positions[:, c].astype(np.float32), Float) for c in range(3))),
        edge_start=cat(geometry.edge_start, columns[:, 0], UInt32),
        edge_end=cat(geometry.edge_end, columns[:, 1], UInt32),
        edge_t=cat(geometry.edge_t, new_t.astype(np.float32), Float),
        faces=[_concat([dr.gather(UInt32, f, kept), fan_faces[k]]) for k, f in enumerate(geometry.faces)],
        source_face=_concat([dr.gather(UInt32, geometry.source_face, kept),
                             UInt32(source[owner[fan[:, 0]]].astype(np.uint32))]),
        edge_third=cat(geometry.edge_start, columns[:, 2], UInt32),
        edge_u=cat(dr.zeros(Float, n), weights[:, 2].astype(np.float32), Float))


def _corner_weights(start, end, t, source_corners):
    """Barycentric weights (T, 3, 3) on the source triangle's corners of vertices lerp(start, end, t) (each (T, 3))."""
    weights = np.zeros(start.shape + (3,))
    rows = np.arange(len(start))
    for k in range(3):
        for index, weight in ((start[:, k], 1.0 - t[:, k]), (end[:, k], t[:, k])):
            # The first corner holding this vertex index (a repeated index counts once).
            match = source_corners == index[:, None]
            weights[rows, k, np.argmax(match, axis=1)] += np.where(match.any(axis=1), weight, 0.0)
    return weights


def _clip_triangles_to_band(corners, planes):
    """Triangles (T, 3, 3) (camera space, z > 0) intersected with the guard band's pyramid, as triangle fans.

    Works on rays from the eye (the guard planes pass through it), so that no
    point is ever a difference of huge coordinates: the triangle's edges are the
    planes through the eye ``P_j x P_k`` (exact products of float32 inputs in
    float64); every vertex of the clipped polygon is a triangle corner inside the
    band, an edge plane crossed with a band plane, or a band corner ray inside
    the triangle. Its barycentric weights are the ray's dot products with the
    three edge planes (normalised), its depth the weighted corner depths (all
    positive: no cancellation).

    Returns
    -------
    positions (V, 3) camera space, weights (V, 3) on the triangle's corners,
    owner (V,) the triangle of each vertex, fan (F, 3) vertex indices (same winding).
    """
    count = len(corners)
    p0, p1, p2 = corners[:, 0], corners[:, 1], corners[:, 2]
    edges = np.stack([np.cross(p1, p2), np.cross(p2, p0), np.cross(p0, p1)], axis=1)  # (T, 3, 3), opposite corner k
    volume = np.einsum("ti,ti->t", p0, edges[:, 0])
    orientation = np.where(volume < 0, -1.0, 1.0)
    edges *= orientation[:, None, None]  # inside the triangle: d . edge >= 0
    corner_rays = np.cross(planes, np.roll(planes, -1, axis=0))  # (4, 3): band plane k with k + 1
    corner_rays *= np.sign(corner_rays[:, 2:3])
    candidates = [corners]  # (T, 3, 3)
    for k in range(3):
        crossing = np.cross(edges[:, k][:, None, :], planes[None, :, :])  # (T, 4, 3)
        candidates.append(np.where(crossing[..., 2:3] < 0, -crossing, crossing))
    candidates.append(np.broadcast_to(corner_rays, (count, 4, 3)))
    rays = np.concatenate(candidates, axis=1)  # (T, 19, 3)
    scale = np.linalg.norm(rays, axis=-1)

    def inside(normals):  # (T or 1, P, 3) -> (T, 19) all planes hold, with a relative tolerance
        dots = np.einsum("tci,tpi->tcp", rays, np.broadcast_to(normals, (count,) + normals.shape[-2:]))
        tolerance = 1e-9 * scale[..., None] * np.linalg.norm(normals, axis=-1)[:, None, :]
        return np.all(dots >= -tolerance, axis=-1)

    valid = inside(planes[None]) & inside(edges) & (rays[..., 2] > 0)
    # Screen direction of each ray (bounded: inside the band), to order the polygon.
    u, v = rays[..., 0] / np.where(valid, rays[..., 2], 1.0), rays[..., 1] / np.where(valid, rays[..., 2], 1.0)
    kept = np.maximum(valid.sum(axis=1), 1)
    cu = np.where(valid, u, 0).sum(axis=1) / kept
    cv = np.where(valid, v, 0).sum(axis=1) / kept
    angle = np.where(valid, np.arctan2(v - cv[:, None], u - cu[:, None]), np.inf)
    # (u, v) = (x/z, y/z) has the orientation of the triple product: order the polygon to match it.
    angle = np.where(valid & (orientation[:, None] < 0), -angle, angle)
    order = np.argsort(angle, axis=1, kind="stable")
    rays = np.take_along_axis(rays, order[..., None], axis=1)
    sizes = valid.sum(axis=1)
    used = np.arange(rays.shape[1])[None, :] < sizes[:, None]
    owner = np.repeat(np.arange(count), sizes)
    chosen = rays[used]  # (V, 3)
    weights = np.einsum("vi,vki->vk", chosen, edges[owner])
    weights = np.maximum(weights, 0.0)
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-300)
    depth = np.einsum("vk,vk->v", weights, corners[owner][..., 2])
    positions = chosen * (depth / chosen[:, 2])[:, None]
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    fans = [np.stack([first[sizes > i + 1], first[sizes > i + 1] + i, first[sizes > i + 1] + i + 1], axis=1)
            for i in range(1, int(sizes.max(initial=0)) - 1)]
    fan = np.concatenate(fans) if fans else np.zeros((0, 3), np.int64)
    return positions, weights, owner, fan


def _concat(arrays):
    """``dr.concat`` of the non-empty arrays (it cannot take empty pieces); an empty array if all are empty."""
    pieces = [a for a in arrays if dr.width(a) > 0] or arrays[:1]
    return pieces[0] if len(pieces) == 1 else dr.concat(pieces)


# --- 3. project ---------------------------------------------------------------

def project(positions_camera, focal, width, height):
    """Camera space to raster space.

    Returns
    -------
    x, y : mi.Float, raster position in pixels (see the module conventions)
    inv_z : mi.Float, 1 / z, the quantity that is affine in raster space
    """
    inv_z = dr.rcp(positions_camera.z)
    x = 0.5 * width - focal * positions_camera.x * inv_z
    y = 0.5 * height - focal * positions_camera.y * inv_z
    return x, y, inv_z


# --- 4. rasterize -------------------------------------------------------------

@dataclass
class VisibilityBuffer:
    """What the rasterizer saw at each sample (row-major, width x height).

    Attributes
    ----------
    width, height : int
    triangle : mi.UInt32 of width w h, index into the clipped geometry's faces,
        :data:`NO_TRIANGLE` where nothing is visible
    covered : mi.UInt32 of width k, the indices of the covered samples
    barycentric : mi.Vector3f of width k, perspective-correct barycentric
        coordinates (b0, b1, b2) of each covered sample, summing to one
    depth : mi.Float of width k, camera-space z of each covered sample
    """

    width: int
    height: int
    triangle: object
    covered: object
    barycentric: object
    depth: object

    @property
    def covered_triangle(self):
        """mi.UInt32 of width k: the triangle of each covered sample."""
        return dr.gather(mi.UInt32, self.triangle, self.covered)


def rasterize(x, y, inv_z, faces, width, height, near=0.0, far=float("inf"), cull_backfaces=False,
              options: RasterOptions | None = None):
    """The visibility buffer of a triangle list.

    Parameters
    ----------
    x, y : mi.Float of width n, raster positions of the vertices
    inv_z : mi.Float of width n, 1 / camera-space z (> 0: clip first)
    faces : list of 3 mi.UInt32 of width m
    width, height : int, raster size
    near, far : float, samples whose depth falls outside [near, far] are dropped
    cull_backfaces : bool, drop triangles seen from behind (clockwise on
        screen for a counter-clockwise mesh, i.e. whose outward normal faces away)
    options : RasterOptions (default: ``RasterOptions()``), how the samples are
        enumerated; the result does not depend on it

    Returns
    -------
    VisibilityBuffer

    Method: each triangle's bounding box (clamped to the raster) is enumerated;
    samples that pass the edge test scatter a 64-bit key (depth bits << 32 |
    triangle id) with an atomic minimum into the z-buffer. Two enumerations,
    which test a sample with the same arithmetic (:func:`_test_and_store`: same
    bits, same fill rule):

    * small boxes (the bulk of a dense mesh): one lane per triangle runs a
      symbolic loop over its box, with the triangle's setup in registers. One
      kernel for all of them, no per-fragment memory, no host round trip. When
      the mesh has few triangles (too few lanes to keep every core busy), each
      triangle gets several lanes, which share its rows.
    * large boxes: the boxes are flattened into fragments (prefix sum of the box
      areas), each lane one fragment, processed in batches of
      ``options.batch_fragments`` so that one huge triangle is spread over every core.
    """
    options = options or RasterOptions()
    _, _, UInt64, _ = _types()
    target = DepthTarget(filled(UInt64, 0xFFFFFFFFFFFFFFFF, width * height), width, near, far)
    if dr.width(faces[0]) > 0:
        triangles = ScreenTriangles.gather(x, y, inv_z, faces, width, height, cull_backfaces)
        if options.small_box > 0:
            large = _rasterize_small_boxes(target, triangles, cull_backfaces, options)
        else:
            large = triangles.count > 0
        nonempty = dr.compress(large)
        if dr.width(nonempty) > 0:
            _rasterize_fragments(target, triangles, nonempty, options.batch_fragments)
    return _visibility_from_zbuffer(target.zbuffer, x, y, inv_z, faces, width, height)


@dataclass(frozen=True)
class RasterOptions:
    """How :func:`rasterize` enumerates samples: speed and memory knobs, not the image.

    Every choice gives the same visibility buffer bit for bit (the tests compare
    the enumerations); only the time and the peak memory change.

    Attributes
    ----------
    batch_fragments : int >= 1, bound on the bounding-box samples tested at once
        by the fragment enumeration; bounds its peak memory (about 8 bytes per
        fragment) whatever the mesh size
    small_box : int >= 0, triangles whose bounding box gives each of its loop
        lanes at most this many samples go through the per-triangle loop, the
        others through the fragment batches (which spread one triangle over many
        lanes); 0 sends every triangle through the fragment batches
    loop_lanes : int >= 1, lanes the per-triangle loop aims at: a mesh with fewer
        triangles gives each triangle several lanes (up to
        ``max_lanes_per_triangle``), so that the kernel still spreads over every
        core (the LLVM backend splits kernels into blocks of 16384 lanes, one core each)
    max_lanes_per_triangle : int >= 1
    hierarchical_z : bool, drop whole back faces (culling off) that the front
        faces' z-buffer tiles already hide, before their loop (exact: see
        :func:`_unoccluded`)
    memory_budget : int bytes or None, the most a frame may be estimated to
        need (see :func:`mitsuba_shade.raster.api.frame_memory_estimate`); None:
        :data:`mitsuba_shade.raster.api.MEMORY_FRACTION` of the physical memory
    """

    batch_fragments: int = DEFAULT_BATCH_FRAGMENTS
    small_box: int = 1024
    loop_lanes: int = 1 << 16
    max_lanes_per_triangle: int = 64
    memory_budget: int | None = None
    hierarchical_z: bool = True

    def __post_init__(self):
        for name, low in (("batch_fragments", 1), ("small_box", 0), ("loop_lanes", 1), ("max_lanes_per_triangle", 1)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
                raise ValueError(f"RasterOptions.{name} must be an integer >= {low}, got {value!r}")
        if not isinstance(self.hierarchical_z, (bool, np.bool_)):
            raise ValueError(f"RasterOptions.hierarchical_z must be a bool, got {self.hierarchical_z!r}")
        if self.memory_budget is not None and not (isinstance(self.memory_budget, (int, np.integer))
                                                   and self.memory_budget > 0):
            raise ValueError(f"RasterOptions.memory_budget must be a positive integer (bytes) or None, "
                             f"got {self.memory_budget!r}")

    def lanes_per_triangle(self, m: int) -> int:
        """Lanes per triangle of the per-triangle loop for m triangles."""
        return max(1, min(self.max_lanes_per_triangle, -(-self.loop_lanes // max(m, 1))))


@dataclass
class DepthTarget:
    """The z-buffer a pass writes (UInt64 keys, row-major, ``width`` samples a row) and its depth range."""

    zbuffer: object
    width: int
    near: float
    far: float


def _edge(ax, ay, bx, by, px, py):
    """Edge function (b - a) x (p - a): positive with p to the left of a -> b (y down: clockwise)."""
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def _canonical_edge(ax, ay, bx, by):
    """Endpoints of edge a -> b in canonical order, and the sign that restores a -> b."""
    a_first = (ax < bx) | ((ax == bx) & (ay < by))
    return (dr.select(a_first, ax, bx), dr.select(a_first, ay, by),
            dr.select(a_first, bx, ax), dr.select(a_first, by, ay),
            dr.select(a_first, 1.0, -1.0))


def _gather_all(values, index):
    """``values`` (a Dr.Jit array, or a list/tuple of them, nested) gathered at ``index``."""
    if isinstance(values, (list, tuple)):
        return type(values)(_gather_all(v, index) for v in values)
    return dr.gather(type(values), values, index)


@dataclass
class ScreenTriangles:
    """The triangles in raster space, one lane each, with their clamped bounding boxes.

    Attributes
    ----------
    vx, vy, vw : lists of 3 mi.Float, raster x, y and 1/z of the corners
    orientation : mi.Float, +1 for counter-clockwise on screen (y down), -1 otherwise
    front : mi.Bool, seen from the front (counter-clockwise in world, negative area here)
    x_lo, x_hi, y_lo, y_hi : mi.Float, first and last sample column/row of the box
    box_w, box_h : Int32, box size in samples (0 for triangles that draw nothing)
    count : mi.UInt32, box_w * box_h
    """

    vx: list
    vy: list
    vw: list
    orientation: object
    front: object
    x_lo: object
    x_hi: object
    y_lo: object
    y_hi: object
    box_w: object
    box_h: object
    count: object

    @classmethod
    def gather(cls, x, y, inv_z, faces, width, height, cull_backfaces) -> "ScreenTriangles":
        Float, UInt32, _, Int32 = _types()
        vx = [dr.gather(Float, x, f) for f in faces]
        vy = [dr.gather(Float, y, f) for f in faces]
        vw = [dr.gather(Float, inv_z, f) for f in faces]
        area = _edge(vx[0], vy[0], vx[1], vy[1], vx[2], vy[2])
        # Counter-clockwise in world (seen from the front) is counter-clockwise
        # with y up, i.e. clockwise with y down: negative area here.
        front = area < 0
        valid = (area != 0) & dr.isfinite(area)
        if cull_backfaces:
            valid &= front
        orientation = dr.select(area > 0, 1.0, -1.0)
        x_lo = dr.maximum(dr.ceil(dr.minimum(dr.minimum(vx[0], vx[1]), vx[2]) - 0.5), 0.0)
        x_hi = dr.minimum(dr.floor(dr.maximum(dr.maximum(vx[0], vx[1]), vx[2]) - 0.5), width - 1.0)
        y_lo = dr.maximum(dr.ceil(dr.minimum(dr.minimum(vy[0], vy[1]), vy[2]) - 0.5), 0.0)
        y_hi = dr.minimum(dr.floor(dr.maximum(dr.maximum(vy[0], vy[1]), vy[2]) - 0.5), height - 1.0)
        valid &= (x_hi >= x_lo) & (y_hi >= y_lo)
        box_w = dr.select(valid, Int32(x_hi - x_lo) + 1, 0)
        box_h = dr.select(valid, Int32(y_hi - y_lo) + 1, 0)
        triangles = cls(vx, vy, vw, orientation, front, x_lo, x_hi, y_lo, y_hi, box_w, box_h, UInt32(box_w * box_h))
        triangles.inputs = (x, y, inv_z, faces, width, height, cull_backfaces)
        return triangles

    def subset(self, index) -> "ScreenTriangles":
        """The triangles at ``index``, computed afresh from the (evaluated) vertex arrays.

        The same bits as :meth:`take`, but it stays lazy: the kernel that uses
        it gathers the vertices itself, where :meth:`take` would first evaluate
        every attribute of every triangle.
        """
        x, y, inv_z, faces, width, height, cull_backfaces = self.inputs
        return ScreenTriangles.gather(x, y, inv_z, [dr.gather(type(f), f, index) for f in faces], width, height,
                                      cull_backfaces)

    def take(self, index) -> "ScreenTriangles":
        """The triangles at ``index`` (mi.UInt32; repeats allowed: one triangle on several lanes)."""
        return ScreenTriangles(*(_gather_all(getattr(self, f.name), index) for f in fields(self)))


@dataclass
class TriangleSetup:
    """What the edge and depth test of one sample needs from its triangle (one lane per triangle,
    per loop lane or per fragment).

    Attributes
    ----------
    edges : list of 3 tuples (ax, ay, ex, ey, sign, top_left): each edge from its
        canonical first endpoint (ax, ay) along (ex, ey); ``sign`` makes the
        inside positive, ``top_left`` says whether a sample exactly on it is inside
    plane : (plane_x, plane_y, plane_0), 1/z = plane_0 + plane_x sx + plane_y sy
    triangle_id : UInt64, written into the low bits of the z-buffer key
    """

    edges: list
    plane: tuple
    triangle_id: object

    @classmethod
    def of(cls, triangles: ScreenTriangles, triangle_id) -> "TriangleSetup":
        """Edge functions (canonical order, top-left flags) and the 1/z plane of ``triangles``."""
        tx, ty, tw, sign = triangles.vx, triangles.vy, triangles.vw, triangles.orientation
        edges = []
        for a, b in ((1, 2), (2, 0), (0, 1)):
            ax, ay, bx, by, s = _canonical_edge(tx[a], ty[a], tx[b], ty[b])
            # Top-left rule on the edge direction as the inside-positive orientation sees it.
            dx, dy = s * sign * (bx - ax), s * sign * (by - ay)
            top_left = (dy < 0) | ((dy == 0) & (dx > 0))
            edges.append((ax, ay, bx - ax, by - ay, s * sign, top_left))
        area = _edge(tx[0], ty[0], tx[1], ty[1], tx[2], ty[2])
        # 1/z is affine in raster space: inv_z(p) = (l0 w0 + l1 w1 + l2 w2) / area.
        inv_area = dr.rcp(area)
        plane_x = ((ty[1] - ty[2]) * tw[0] + (ty[2] - ty[0]) * tw[1] + (ty[0] - ty[1]) * tw[2]) * inv_area
        plane_y = ((tx[2] - tx[1]) * tw[0] + (tx[0] - tx[2]) * tw[1] + (tx[1] - tx[0]) * tw[2]) * inv_area
        plane_0 = tw[0] - plane_x * tx[0] - plane_y * ty[0]
        return cls(edges, (plane_x, plane_y, plane_0), triangle_id)

    def arrays(self) -> list:
        """Every array of the setup (to evaluate them together)."""
        return [a for e in self.edges for a in e] + list(self.plane) + [self.triangle_id]

    def take(self, index) -> "TriangleSetup":
        return TriangleSetup(_gather_all(self.edges, index), _gather_all(self.plane, index),
                             dr.gather(type(self.triangle_id), self.triangle_id, index))


def _test_and_store(target: DepthTarget, setup: TriangleSetup, px, py, active):
    """Edge and depth test of the sample at pixel (px, py) (mi.Float, integral), atomic-min into the z-buffer.

    The one place where a sample is tested: both enumerations call it, so they
    agree bit for bit.
    """
    _, UInt32, UInt64, _ = _types()
    sx, sy = px + 0.5, py + 0.5
    inside = active
    for ax, ay, ex, ey, s, top_left in setup.edges:
        value = s * (ex * (sy - ay) - ey * (sx - ax))
        inside &= (value > 0) | ((value == 0) & top_left)
    plane_x, plane_y, plane_0 = setup.plane
    inv_depth = plane_0 + plane_x * sx + plane_y * sy
    depth = dr.rcp(inv_depth)
    inside &= (depth >= target.near * (1 - 1e-6)) & (depth <= target.far) & (inv_depth > 0)
    key = (UInt64(dr.reinterpret_array(UInt32, depth)) << 32) | setup.triangle_id
    pixel = UInt32(py) * target.width + UInt32(px)
    # Direct: plain atomics. (Auto would pick Expand on LLVM up to 1024^2 samples: a copy of
    # the z-buffer per core, merged afterwards, which measures no faster and costs memory.) The
    # LLVM backend's atomic minimum loads the current key first and skips the locked exchange
    # where it is not larger, so a sample behind the z-buffer costs a plain load. (Reading the
    # z-buffer here as well made Dr.Jit copy the whole z-buffer before the kernel, because the
    # kernel both read and wrote it: 8 MB at 1024^2, more than the back faces' atomics saved.)
    dr.scatter_reduce(dr.ReduceOp.Min, target.zbuffer, key, pixel, active=inside, mode=dr.ReduceMode.Direct)


def _rasterize_small_boxes(target: DepthTarget, triangles: ScreenTriangles, cull_backfaces, options: RasterOptions):
    """The per-triangle loop over every triangle whose box is small; returns the mask of the others (to batch).

    Each pass loops over the triangles it draws only (compressed first), so
    that no SIMD packet iterates for lanes of the other pass.
    """
    _, UInt32, _, _ = _types()
    lanes = options.lanes_per_triangle(dr.width(triangles.count))
    per_lane = ((triangles.box_h + (lanes - 1)) // lanes) * triangles.box_w  # samples of the busiest lane
    drawn = triangles.count > 0
    small = drawn & (per_lane <= options.small_box)
    large = drawn & ~small
    if cull_backfaces:
        passes = [small]
    else:
        # Front faces first, then back faces, which mostly lie behind them (all of them, on a
        # closed mesh): those the tiles' farthest depth already hides are dropped whole
        # (:func:`_unoccluded`); the others mostly lose their samples' depth tests, which
        # cost a plain load each (see :func:`_test_and_store`).
        passes = [small & triangles.front, small & ~triangles.front]
    dr.eval(large, *passes)  # one kernel for the masks
    # Each pass spreads its own triangles over the lanes (more lanes per triangle than ``lanes``
    # when it draws fewer of them: the LLVM backend gives each core a block of 16384 lanes, so a
    # pass of a few thousand triangles on one lane each would run on one core).
    front = dr.compress(passes[0])
    _loop_over_boxes(target, triangles, front, max(lanes, options.lanes_per_triangle(dr.width(front))))
    if not cull_backfaces:
        back = dr.compress(passes[1])
        if options.hierarchical_z and dr.width(back) > 0:
            back = _unoccluded(target, triangles, back)
        _loop_over_boxes(target, triangles, back, max(lanes, options.lanes_per_triangle(dr.width(back))))
    return large


#: Side of the square tiles of :func:`tile_farthest_depth`, in samples.
TILE = 8


def tile_farthest_depth(target: DepthTarget):
    """The farthest depth in the z-buffer of each ``TILE x TILE`` tile (mi.Float, row-major over tiles).

    NaN for a tile with a sample no triangle covers yet (its key's depth bits
    are all ones), so that every comparison with it is False.
    """
    Float, UInt32, UInt64, _ = _types()
    width = target.width
    height = dr.width(target.zbuffer) // width
    tiles_w, tiles_h = -(-width // TILE), -(-height // TILE)
    tile = dr.arange(UInt32, tiles_w * tiles_h)
    x0, y0 = (tile % tiles_w) * TILE, (tile // tiles_w) * TILE
    farthest = dr.zeros(UInt32, tiles_w * tiles_h)
    for dy in range(TILE):  # unrolled: one kernel, TILE^2 gathers per tile
        for dx in range(TILE):
            x, y = x0 + dx, y0 + dy
            inside = (x < width) & (y < height)
            key = dr.gather(UInt64, target.zbuffer, y * width + x, active=inside)  # 0 outside: no effect
            farthest = dr.maximum(farthest, UInt32(key >> 32))
    return dr.reinterpret_array(Float, farthest), tiles_w


#: Relative bound on the float32 rounding of the 1/z plane at a sample (a few
#: units in the last place of its largest term; 1e-6 is about 8 of them).
_PLANE_ROUNDING = 1e-6


def _unoccluded(target: DepthTarget, triangles: ScreenTriangles, ids):
    """The triangles ``ids`` (mi.UInt32) that may still win a sample: those the z-buffer's tiles do not hide.

    A triangle is hidden when its box lies within 2 x 2 tiles and a lower bound
    of the depth it computes at any sample of its box exceeds the farthest depth
    held in each of those tiles: then every one of its samples fails the
    z-test, so dropping it changes no bit of the result. The bound: 1/z is
    affine, so over the box it is largest at a corner sample; the float32
    value :func:`_test_and_store` computes exceeds that by at most
    ``_PLANE_ROUNDING`` times its terms' magnitudes, and ``rcp`` loses less
    than another ``_PLANE_ROUNDING``. NaN anywhere (an empty tile, a
    degenerate plane) keeps the triangle.
    """
    Float, UInt32, UInt64, _ = _types()
    farthest, tiles_w = tile_farthest_depth(target)
    chosen = triangles.subset(ids)
    plane_x, plane_y, plane_0 = TriangleSetup.of(chosen, UInt64(ids)).plane
    sx_lo, sx_hi, sy_lo, sy_hi = chosen.x_lo + 0.5, chosen.x_hi + 0.5, chosen.y_lo + 0.5, chosen.y_hi + 0.5
    corners = [plane_0 + plane_x * sx + plane_y * sy for sx in (sx_lo, sx_hi) for sy in (sy_lo, sy_hi)]
    largest = dr.maximum(dr.maximum(corners[0], corners[1]), dr.maximum(corners[2], corners[3]))
    magnitude = dr.abs(plane_0) + dr.abs(plane_x) * sx_hi + dr.abs(plane_y) * sy_hi
    nearest = dr.rcp(largest + _PLANE_ROUNDING * magnitude) * (1.0 - _PLANE_ROUNDING)
    tx0, tx1 = UInt32(chosen.x_lo) // TILE, UInt32(chosen.x_hi) // TILE
    ty0, ty1 = UInt32(chosen.y_lo) // TILE, UInt32(chosen.y_hi) // TILE
    hidden = (tx1 - tx0 <= 1) & (ty1 - ty0 <= 1) & (largest > 0)
    for tx, ty in ((tx0, ty0), (tx1, ty0), (tx0, ty1), (tx1, ty1)):
        hidden &= nearest > dr.gather(Float, farthest, ty * tiles_w + tx, active=hidden)
    return dr.gather(UInt32, ids, dr.compress(~hidden))


def _loop_over_boxes(target: DepthTarget, triangles: ScreenTriangles, ids, lanes=1):
    """The triangles ``ids`` (mi.UInt32): ``lanes`` lanes each, a symbolic loop over its bounding box.

    The setup is computed once per lane and stays in registers; lane j of a
    triangle walks rows j, j + lanes, ... of its box, each over its span only
    (:class:`RowCrossings`).
    """
    Float, UInt32, UInt64, _ = _types()
    if dr.width(ids) == 0:
        return
    if lanes > 1:
        index = dr.arange(UInt32, dr.width(ids) * lanes)
        tri = dr.gather(UInt32, ids, index // lanes)
        row_offset = Float(index % lanes)
    else:
        tri, row_offset = ids, 0.0
    chosen = triangles.subset(tri)
    setup = TriangleSetup.of(chosen, UInt64(tri))
    x_lo, x_hi, y_hi = chosen.x_lo, chosen.x_hi, chosen.y_hi
    n = dr.width(tri)
    py = chosen.y_lo + row_offset  # past the box (a lane beyond its rows): no iteration
    crossings = RowCrossings.of(setup)
    px, last = crossings.span(py, x_lo, x_hi)

    def body(px, py, last):
        _test_and_store(target, setup, px, py, dr.full(mi.Bool, True, n))
        wrap = px >= last
        next_py = py + float(lanes)
        first, next_last = crossings.span(next_py, x_lo, x_hi)
        return dr.select(wrap, first, px + 1.0), dr.select(wrap, next_py, py), dr.select(wrap, next_last, last)

    # Symbolic whatever the JitFlag: one kernel (an evaluated loop would launch one per iteration).
    dr.while_loop(state=(px, py, last), cond=lambda px, py, last: py <= y_hi, body=body, label="rasterize_small",
                  mode="symbolic")
    dr.eval(target.zbuffer)


#: Samples added on either side of a row's span by :class:`RowCrossings`. The span's ends are
#: float32 estimates of where the edge functions change sign, off by at most a few units in the
#: last place of the coordinates (below 1/100 sample within the guard band): one whole sample
#: of margin keeps every sample the exact test passes inside the span.
SPAN_MARGIN = 1.0


@dataclass
class RowCrossings:
    """Where each edge of a triangle crosses a row, so that the loop visits only a row's span, not its box.

    Along a row the edge function of :func:`_test_and_store` is monotone in
    x (also in float32: every rounding step is monotone), so the samples it
    passes form one interval, bounded by the edge's crossing: above it for an
    edge with ``sign * ey < 0``, below it for ``sign * ey > 0``, no bound for
    a horizontal edge. The span is the intersection of the three intervals,
    widened by :data:`SPAN_MARGIN` and clamped to the box; the exact test
    still decides each sample in it, so the result is the box walk's bit for
    bit. Thin triangles gain most: their box is mostly outside them.
    """

    edges: list  # (ax, ay, slope = ex / ey, limits_first, limits_last) per edge

    @classmethod
    def of(cls, setup: TriangleSetup) -> "RowCrossings":
        edges = []
        for ax, ay, ex, ey, s, _ in setup.edges:
            direction = s * ey
            edges.append((ax, ay, ex / ey, direction < 0, direction > 0))  # a lower, an upper bound
        return cls(edges)

    def span(self, py, x_lo, x_hi):
        """(first, last) sample columns of row ``py`` that may be inside, first <= last, within [x_lo, x_hi]."""
        sy = py + 0.5
        lower, upper = x_lo, x_hi
        for ax, ay, slope, limits_first, limits_last in self.edges:
            crossing = ax + (sy - ay) * slope
            known = dr.isfinite(crossing)  # NaN or inf (a horizontal edge's 0/0, an overflow): no bound
            lower = dr.select(known & limits_first, dr.maximum(lower, dr.ceil(crossing - 0.5 - SPAN_MARGIN)), lower)
            upper = dr.select(known & limits_last, dr.minimum(upper, dr.floor(crossing - 0.5 + SPAN_MARGIN)), upper)
        first = dr.minimum(lower, x_hi)
        return first, dr.maximum(upper, first)


def _rasterize_fragments(target: DepthTarget, triangles: ScreenTriangles, nonempty, batch_fragments):
    """Edge and depth tests of every bounding-box fragment of the triangles ``nonempty``, in batches."""
    Float, UInt32, UInt64, Int32 = _types()
    counts = dr.gather(UInt32, triangles.count, nonempty)
    offsets = dr.prefix_sum(counts)  # exclusive: first fragment of each triangle
    total = int(dr.sum(UInt64(counts))[0])
    if total >= 1 << 32:
        raise ValueError(f"{total} fragments exceed the 32-bit fragment index; lower the resolution or SSAA")
    # Per-triangle setup, computed once and gathered once per fragment below.
    chosen = triangles.take(nonempty)
    setup = TriangleSetup.of(chosen, UInt64(nonempty))
    box_x, box_y, box_width = chosen.x_lo, chosen.y_lo, chosen.box_w
    dr.eval(*setup.arrays(), box_x, box_y, box_width, offsets)

    offsets_host = offsets.numpy() if total > batch_fragments else None
    start = 0
    while start < total:
        length = min(batch_fragments, total - start)
        first = 0 if start == 0 else int(np.searchsorted(offsets_host, start, side="right")) - 1
        # The triangle of each fragment: 1 where a triangle's fragments start, summed up.
        marker = dr.zeros(UInt32, length)
        starts_here = (offsets > start) & (offsets < start + length)
        dr.scatter_reduce(dr.ReduceOp.Add, marker, UInt32(1), offsets - start, active=starts_here)
        rank = dr.cumsum(marker) + first
        fragment = dr.arange(UInt32, length) + start
        local = Int32(fragment - dr.gather(UInt32, offsets, rank))
        bw = dr.maximum(dr.gather(Int32, box_width, rank), 1)  # padding lanes of a packet gather 0: never divide
        row = local // bw
        px = dr.gather(Float, box_x, rank) + Float(local - row * bw)
        py = dr.gather(Float, box_y, rank) + Float(row)
        _test_and_store(target, setup.take(rank), px, py, dr.full(mi.Bool, True, length))
        dr.eval(target.zbuffer)
        start += length


def _visibility_from_zbuffer(zbuffer, x, y, inv_z, faces, width, height) -> VisibilityBuffer:
    """The visibility buffer of a filled z-buffer: covered samples, their perspective-correct barycentrics, depth."""
    Float, UInt32, _, _ = _types()
    triangle = UInt32(zbuffer & 0xFFFFFFFF)
    hit = triangle != NO_TRIANGLE
    dr.eval(triangle, hit)  # one pass over the z-buffer (the shading gathers from triangle)
    covered = dr.compress(hit)
    if dr.width(covered) == 0:  # Dr.Jit cannot mix empty arrays with literals below
        return VisibilityBuffer(width, height, triangle, covered, dr.zeros(mi.Vector3f, 0), dr.zeros(Float, 0))
    barycentric, depth = barycentrics(triangle, covered, x, y, inv_z, faces, width)
    return VisibilityBuffer(width, height, triangle, covered, barycentric, depth)


def barycentrics(triangle, covered, x, y, inv_z, faces, width):
    """Perspective-correct barycentrics (mi.Vector3f) and depth (mi.Float) of the ``covered`` samples.

    Parameters as in :func:`rasterize` (``triangle``: the visibility buffer's
    triangle ids). Differentiable with respect to ``x``, ``y`` and ``inv_z``
    (the triangle ids are not: visibility is discrete).
    """
    Float, UInt32, _, _ = _types()
    tri = dr.gather(UInt32, triangle, covered)
    px = Float(covered % width) + 0.5
    py = Float(covered // width) + 0.5
    corners = [dr.gather(UInt32, f, tri) for f in faces]
    cx = [dr.gather(Float, x, c) for c in corners]
    cy = [dr.gather(Float, y, c) for c in corners]
    cw = [dr.gather(Float, inv_z, c) for c in corners]
    # Screen-space barycentrics, then perspective correction by 1/z.
    lam0 = _edge(cx[1], cy[1], cx[2], cy[2], px, py)
    lam1 = _edge(cx[2], cy[2], cx[0], cy[0], px, py)
    lam2 = _edge(cx[0], cy[0], cx[1], cy[1], px, py)
    w0, w1, w2 = lam0 * cw[0], lam1 * cw[1], lam2 * cw[2]
    total = w0 + w1 + w2
    lam_total = lam0 + lam1 + lam2
    inv_total = dr.rcp(total)
    barycentric = mi.Vector3f(w0 * inv_total, w1 * inv_total, w2 * inv_total)
    depth = lam_total * inv_total
    return barycentric, depth


# --- 5. interpolate -----------------------------------------------------------

def interpolate(attribute, geometry: ClippedGeometry, visibility: VisibilityBuffer):
    """A per-vertex attribute at every covered sample, perspective-correct.

    Parameters
    ----------
    attribute : Dr.Jit array (mi.Float, mi.Vector3f, mi.Color3f ...) of width n,
        one value per *input* vertex
    geometry : the ClippedGeometry the visibility buffer was rasterized from
    visibility : VisibilityBuffer

    Returns
    -------
    Same type as ``attribute``, width k (``visibility.covered``).
    """
    kind = type(attribute)
    tri = visibility.covered_triangle
    result = None
    for corner in range(3):
        vertex = dr.gather(mi.UInt32, geometry.faces[corner], tri)
        if geometry.direct:
            value = dr.gather(kind, attribute, vertex) * visibility.barycentric[corner]
            result = value if result is None else result + value
            continue
        start = dr.gather(mi.UInt32, geometry.edge_start, vertex)
        end = dr.gather(mi.UInt32, geometry.edge_end, vertex)
        t = dr.gather(mi.Float, geometry.edge_t, vertex)
        a, b = dr.gather(kind, attribute, start), dr.gather(kind, attribute, end)
        value = dr.lerp(a, b, t)
        if geometry.edge_u is not None:  # guard-band vertices: inside an input triangle
            third = dr.gather(mi.UInt32, geometry.edge_third, vertex)
            value = dr.lerp(value, dr.gather(kind, attribute, third), dr.gather(mi.Float, geometry.edge_u, vertex))
        value = value * visibility.barycentric[corner]
        result = value if result is None else result + value
    return result


def per_face(attribute, geometry: ClippedGeometry, visibility: VisibilityBuffer):
    """A per-input-face attribute (width m) at every covered sample (width k)."""
    source = dr.gather(mi.UInt32, geometry.source_face, visibility.covered_triangle)
    return dr.gather(type(attribute), attribute, source)


# --- 7. resolve ---------------------------------------------------------------

def scatter_image(values, visibility: VisibilityBuffer, background):
    """Covered-sample colours into a full row-major sample image (width w h).

    values : mi.Color3f of width k; background : (3,) floats for uncovered samples
    """
    n = visibility.width * visibility.height
    image = mi.Color3f(*(filled(mi.Float, float(background[c]), n) for c in range(3)))
    dr.scatter(image, values, visibility.covered)
    return image


def interleaved_image(values, visibility: VisibilityBuffer, background):
    """Covered-sample colours into a row-major, channel-interleaved image: mi.Float of width 3 w h.

    The layout of an ``(h, w, 3)`` array, so that reading it back is a single
    zero-copy ``.numpy()``. values : mi.Color3f of width k.
    """
    image = backgrounds(background, visibility.width * visibility.height, 1)[0]
    return scatter_interleaved(image, values, visibility)


def scatter_interleaved(image, values, visibility: VisibilityBuffer):
    """``values`` (mi.Color3f of width k) scattered into ``image`` (an evaluated mi.Float of width 3 w h,
    see :func:`interleaved_image`) at the covered samples; returns it."""
    # One nested scatter (writes 3 i + c): three separate scatters into the same
    # target would each launch a kernel and recompute the shading.
    dr.scatter(image, values, visibility.covered)
    return image


def backgrounds(background, n, count):
    """``count`` evaluated images (mi.Float of width 3 n, channels interleaved) of the colour ``background``
    ((3,) floats), written by one kernel (see :func:`filled`)."""
    values = [float(background[c]) for c in range(3)]
    if values[0] == values[1] == values[2]:
        images = [dr.zeros(mi.Float, 3 * n) + dr.opaque(mi.Float, values[0]) for _ in range(count)]
    else:
        pattern = dr.gather(mi.Float, mi.Float(values), dr.arange(mi.UInt32, 3 * n) % 3)
        images = [pattern + dr.opaque(mi.Float, 0.0) for _ in range(count)]  # opaque: distinct arrays
    dr.eval(*images)
    return images


def interleave(image):
    """A row-major mi.Color3f image as mi.Float of width 3 n, channels interleaved."""
    n = dr.width(image)
    out = dr.empty(mi.Float, 3 * n)
    dr.scatter(out, image, dr.arange(mi.UInt32, n))  # nested scatter: out[3 i + c] = image[c][i]
    return out


def resolve(image, width, height, factor):
    """Average ``factor x factor`` blocks of a supersampled image (box filter).

    Parameters
    ----------
    image : mi.Color3f of width (width * factor) * (height * factor), row-major
    width, height : int, the output size

    Returns
    -------
    mi.Color3f of width width * height, row-major.
    """
    if factor == 1:
        return image
    index = dr.arange(mi.UInt32, width * height)
    x, y = index % width, index // width
    fine_width = width * factor
    total = dr.zeros(mi.Color3f, width * height)
    for dy in range(factor):  # factor^2 gathers of whole images, not a per-pixel loop
        for dx in range(factor):
            fine = (y * factor + dy) * fine_width + x * factor + dx
            total += dr.gather(mi.Color3f, image, fine)
    return total * (1.0 / (factor * factor))
