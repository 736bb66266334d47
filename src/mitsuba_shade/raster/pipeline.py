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

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

#: Triangle id of a sample that no triangle covers.
NO_TRIANGLE = 0xFFFFFFFF

#: Default bound on the fragments (bounding-box samples) tested per batch. It
#: bounds peak memory (about 8 bytes per fragment) whatever the mesh size.
DEFAULT_BATCH_FRAGMENTS = 1 << 24

#: Default bound on the bounding-box area (samples) of the triangles that the
#: per-triangle loop rasterizes (see :func:`rasterize`); larger boxes go through
#: the fragment batches, which spread one triangle over many lanes.
DEFAULT_SMALL_BOX = 1024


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
    are the input vertices themselves (start = end = k, t = 0).

    Attributes
    ----------
    positions : mi.Point3f of width n + 2 c, camera space
    edge_start, edge_end : mi.UInt32 of width n + 2 c, input vertex indices
    edge_t : mi.Float of width n + 2 c, in [0, 1]
    faces : list of 3 mi.UInt32 of width m', clipped-vertex indices
    source_face : mi.UInt32 of width m', the input triangle of each output triangle
    """

    positions: object
    edge_start: object
    edge_end: object
    edge_t: object
    faces: list
    source_face: object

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


def clip(positions_camera, faces, near, far, focal, width, height):
    """Cull triangles outside the view frustum and clip those crossing the near plane.

    Parameters
    ----------
    positions_camera : mi.Point3f of width n, camera space
    faces : list of 3 mi.UInt32 of width m, vertex indices
    near, far : float, clip distances (z in camera space)
    focal : float, pixels per unit x/z (:attr:`Camera.focal_pixels`)
    width, height : int, raster size

    Returns
    -------
    ClippedGeometry. A triangle with one vertex in front of the near plane
    becomes one triangle; with two, a quad split into two triangles. Intersection
    points are computed from the inside vertex towards the outside one, so two
    triangles sharing a clipped edge get bit-identical new vertices.
    """
    Float, UInt32, _, _ = _types()
    n = dr.width(positions_camera)
    outside_bits = _frustum_outside(positions_camera, focal, width, height, far)
    corner_bits = [dr.gather(UInt32, outside_bits, f) for f in faces]
    culled = (corner_bits[0] & corner_bits[1] & corner_bits[2]) != 0
    z = [dr.gather(Float, positions_camera.z, f) for f in faces]
    inside = [zk >= near for zk in z]
    inside_count = (dr.select(inside[0], 1, 0) + dr.select(inside[1], 1, 0) + dr.select(inside[2], 1, 0))
    keep = (inside_count == 3) & ~culled
    partial = (inside_count > 0) & (inside_count < 3) & ~culled

    kept = dr.compress(keep)
    kept_faces = [dr.gather(UInt32, f, kept) for f in faces]
    sources = [kept]
    out_faces = [kept_faces]

    crossing = dr.compress(partial)
    c = dr.width(crossing)
    new_positions = None
    if c > 0:
        v = [dr.gather(UInt32, f, crossing) for f in faces]
        zc = [dr.gather(Float, zk, crossing) for zk in z]
        ins = [zk >= near for zk in zc]
        one_inside = (dr.select(ins[0], 1, 0) + dr.select(ins[1], 1, 0) + dr.select(ins[2], 1, 0)) == 1
        # The odd vertex: the lone inside one (1 inside) or the lone outside one (2 inside).
        odd = [ins[k] == one_inside for k in range(3)]
        o = dr.select(odd[0], v[0], dr.select(odd[1], v[1], v[2]))
        p = dr.select(odd[0], v[1], dr.select(odd[1], v[2], v[0]))
        q = dr.select(odd[0], v[2], dr.select(odd[1], v[0], v[1]))
        zo, zp, zq = (dr.gather(Float, positions_camera.z, idx) for idx in (o, p, q))

        def cut(a, za, b, zb):
            # Always parametrise from the inside vertex to the outside one.
            a_in = za >= near
            start = dr.select(a_in, a, b)
            end = dr.select(a_in, b, a)
            z_start = dr.select(a_in, za, zb)
            z_end = dr.select(a_in, zb, za)
            t = (z_start - near) / (z_start - z_end)
            p_start = dr.gather(mi.Point3f, positions_camera, start)
            p_end = dr.gather(mi.Point3f, positions_camera, end)
            point = p_start + t * (p_end - p_start)
            point.z = Float(near) + dr.zeros(Float, dr.width(t))  # exactly on the plane
            return point, start, end, t

        e1, s1, d1, t1 = cut(o, zo, p, zp)
        e2, s2, d2, t2 = cut(o, zo, q, zq)
        ids = dr.arange(UInt32, c)
        i1 = n + 2 * ids
        i2 = n + 2 * ids + 1
        # One inside: (o, e1, e2). Two inside: quad (e1, p, q, e2) -> (e1, p, q), (e1, q, e2).
        first = [dr.select(one_inside, o, i1), dr.select(one_inside, i1, p), dr.select(one_inside, i2, q)]
        second_ids = dr.compress(~one_inside)
        second = [dr.gather(UInt32, i1, second_ids), dr.gather(UInt32, q, second_ids),
                  dr.gather(UInt32, i2, second_ids)]
        out_faces += [first, second]
        sources += [crossing, dr.gather(UInt32, crossing, second_ids)]
        interleave = dr.arange(UInt32, 2 * c)
        half = interleave >> 1
        is_second = (interleave & 1) == 1
        new_positions = dr.select(is_second, dr.gather(mi.Point3f, e2, half), dr.gather(mi.Point3f, e1, half))
        new_start = dr.select(is_second, dr.gather(UInt32, s2, half), dr.gather(UInt32, s1, half))
        new_end = dr.select(is_second, dr.gather(UInt32, d2, half), dr.gather(UInt32, d1, half))
        new_t = dr.select(is_second, dr.gather(Float, t2, half), dr.gather(Float, t1, half))

    identity = dr.arange(UInt32, n)
    if new_positions is None:
        positions, start, end, t = positions_camera, identity, identity, dr.zeros(Float, n)
    else:
        positions = mi.Point3f(*(dr.concat([positions_camera[k], new_positions[k]]) for k in range(3)))
        start = dr.concat([identity, new_start])
        end = dr.concat([identity, new_end])
        t = dr.concat([dr.zeros(Float, n), new_t])
    # dr.concat cannot take empty pieces: drop them (keeping one if all are empty).
    pieces = [i for i, src in enumerate(sources) if dr.width(src) > 0] or [0]
    faces_out = [_concat([out_faces[i][k] for i in pieces]) for k in range(3)]
    source = _concat([sources[i] for i in pieces])
    return ClippedGeometry(positions, start, end, t, faces_out, source)


def _concat(arrays):
    return arrays[0] if len(arrays) == 1 else dr.concat(arrays)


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


def _edge(ax, ay, bx, by, px, py):
    """Edge function (b - a) x (p - a): positive with p to the left of a -> b (y down: clockwise)."""
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def _canonical_edge(ax, ay, bx, by):
    """Endpoints of edge a -> b in canonical order, and the sign that restores a -> b."""
    a_first = (ax < bx) | ((ax == bx) & (ay < by))
    return (dr.select(a_first, ax, bx), dr.select(a_first, ay, by),
            dr.select(a_first, bx, ax), dr.select(a_first, by, ay),
            dr.select(a_first, 1.0, -1.0))


def rasterize(x, y, inv_z, faces, width, height, near=0.0, far=float("inf"), cull_backfaces=False,
              batch_fragments=DEFAULT_BATCH_FRAGMENTS, small_box=DEFAULT_SMALL_BOX):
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
    batch_fragments : int, bound on the bounding-box samples processed at once
    small_box : int, triangles whose bounding box gives each of its loop lanes
        at most this many samples are rasterized by the per-triangle loop; 0
        sends every triangle through the fragment batches

    Returns
    -------
    VisibilityBuffer

    Method: each triangle's bounding box (clamped to the raster) is enumerated;
    samples that pass the edge test scatter a 64-bit key (depth bits << 32 |
    triangle id) with an atomic minimum into the z-buffer. Two enumerations,
    which test a sample with the same arithmetic (same bits, same fill rule):

    * small boxes (the bulk of a dense mesh): one lane per triangle runs a
      symbolic loop over its box, with the triangle's setup in registers. One
      kernel for all of them, no per-fragment memory, no host round trip. When
      the mesh has few triangles (too few lanes to keep every core busy), each
      triangle gets several lanes, which share its rows.
    * large boxes: the boxes are flattened into fragments (prefix sum of the box
      areas), each lane one fragment, processed in batches of ``batch_fragments``
      so that one huge triangle is spread over every core.
    """
    Float, UInt32, UInt64, Int32 = _types()
    m = dr.width(faces[0])
    zbuffer = dr.full(UInt64, 0xFFFFFFFFFFFFFFFF, width * height)
    if m > 0:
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
        count = UInt32(box_w * box_h)
        if small_box > 0:
            lanes = _loop_lanes(m)
            per_lane = ((box_h + (lanes - 1)) // lanes) * box_w  # samples of the busiest lane
            small = (count > 0) & (per_lane <= small_box)
            if cull_backfaces:
                _rasterize_small(zbuffer, small, x_lo, x_hi, y_lo, y_hi, vx, vy, vw, orientation, width, near,
                                 far, lanes)
            else:
                # Front faces first, then back faces, which mostly lie behind them (all of them, on a
                # closed mesh): their samples read the z-buffer first and skip the costly atomic
                # when it already holds a nearer key.
                _rasterize_small(zbuffer, small & front, x_lo, x_hi, y_lo, y_hi, vx, vy, vw, orientation, width,
                                 near, far, lanes)
                _rasterize_small(zbuffer, small & ~front, x_lo, x_hi, y_lo, y_hi, vx, vy, vw, orientation, width,
                                 near, far, lanes, read_first=True)
            large = (count > 0) & ~small
        else:
            large = count > 0
        nonempty = dr.compress(large)
        k = dr.width(nonempty)
        if k > 0:
            _rasterize_nonempty(zbuffer, nonempty, count, x_lo, y_lo, box_w, vx, vy, vw, orientation,
                                width, near, far, batch_fragments)
    triangle = UInt32(zbuffer & 0xFFFFFFFF)
    hit = triangle != NO_TRIANGLE
    dr.eval(triangle, hit)  # one pass over the z-buffer (the shading gathers from triangle)
    covered = dr.compress(hit)
    if dr.width(covered) == 0:  # Dr.Jit cannot mix empty arrays with literals below
        return VisibilityBuffer(width, height, triangle, covered, dr.zeros(mi.Vector3f, 0), dr.zeros(Float, 0))
    tri = dr.gather(UInt32, triangle, covered)
    px = Float(covered % width) + 0.5
    py = Float(covered // width) + 0.5
    cx = [dr.gather(Float, x, dr.gather(UInt32, f, tri)) for f in faces]
    cy = [dr.gather(Float, y, dr.gather(UInt32, f, tri)) for f in faces]
    cw = [dr.gather(Float, inv_z, dr.gather(UInt32, f, tri)) for f in faces]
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
    return VisibilityBuffer(width, height, triangle, covered, barycentric, depth)


def _rasterize_nonempty(zbuffer, nonempty, count, x_lo, y_lo, box_w, vx, vy, vw, orientation,
                        width, near, far, batch_fragments):
    """Edge tests and depth test of every bounding-box fragment, in batches."""
    Float, UInt32, UInt64, Int32 = _types()
    counts = dr.gather(UInt32, count, nonempty)
    offsets = dr.prefix_sum(counts)  # exclusive: first fragment of each triangle
    total = int(dr.sum(UInt64(counts))[0])
    if total >= 1 << 32:
        raise ValueError(f"{total} fragments exceed the 32-bit fragment index; lower the resolution or SSAA")
    # Per-triangle setup, gathered once per fragment below.
    g = lambda a: dr.gather(Float, a, nonempty)  # noqa: E731
    tx, ty, tw = [g(a) for a in vx], [g(a) for a in vy], [g(a) for a in vw]
    edges, (plane_x, plane_y, plane_0) = _triangle_setup(tx, ty, tw, g(orientation))
    box_x, box_y, box_width = g(x_lo), g(y_lo), dr.gather(Int32, box_w, nonempty)
    triangle_id = UInt64(nonempty)
    setup = [plane_x, plane_y, plane_0, box_x, box_y, box_width, triangle_id, offsets]
    for e in edges:
        setup += list(e)
    dr.eval(*setup)

    offsets_host = offsets.numpy() if total > batch_fragments else None
    start = 0
    while start < total:
        length = min(batch_fragments, total - start)
        if start == 0:
            first = 0
        else:
            first = int(np.searchsorted(offsets_host, start, side="right")) - 1
        marker = dr.zeros(UInt32, length)
        rel = offsets - start
        starts_here = (offsets > start) & (offsets < start + length)
        dr.scatter_reduce(dr.ReduceOp.Add, marker, UInt32(1), rel, active=starts_here)
        rank = dr.cumsum(marker) + first
        fragment = dr.arange(UInt32, length) + start
        gi = lambda a: dr.gather(type(a), a, rank)  # noqa: E731
        local = Int32(fragment - gi(offsets))
        bw = dr.maximum(gi(box_width), 1)  # padding lanes of a packet gather 0: never divide by it
        row = local // bw
        px = gi(box_x) + Float(local - row * bw)
        py = gi(box_y) + Float(row)
        _test_and_store(zbuffer, px, py, [tuple(gi(a) for a in e) for e in edges],
                        [gi(a) for a in (plane_x, plane_y, plane_0)], gi(triangle_id), width, near, far,
                        dr.full(mi.Bool, True, length))
        dr.eval(zbuffer)
        start += length


def _triangle_setup(tx, ty, tw, sign):
    """Edge functions (canonical order, top-left flags) and the 1/z plane of triangles."""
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
    return edges, (plane_x, plane_y, plane_0)


def _test_and_store(zbuffer, px, py, edges, plane, triangle_id, width, near, far, active, read_first=False):
    """Edge and depth test of the sample at pixel (px, py) (mi.Float, integral), atomic-min into the z-buffer.

    The one place where a sample is tested: both enumerations call it, so they
    agree bit for bit.
    """
    _, UInt32, UInt64, _ = _types()
    sx, sy = px + 0.5, py + 0.5
    inside = active
    for ax, ay, ex, ey, s, top_left in edges:
        value = s * (ex * (sy - ay) - ey * (sx - ax))
        inside &= (value > 0) | ((value == 0) & top_left)
    plane_x, plane_y, plane_0 = plane
    inv_depth = plane_0 + plane_x * sx + plane_y * sy
    depth = dr.rcp(inv_depth)
    inside &= (depth >= near * (1 - 1e-6)) & (depth <= far) & (inv_depth > 0)
    key = (UInt64(dr.reinterpret_array(UInt32, depth)) << 32) | triangle_id
    pixel = UInt32(py) * width + UInt32(px)
    # Direct: plain atomics. (Auto would pick Expand on LLVM up to 1024^2 samples: a copy of
    # the z-buffer per core, merged afterwards, which measures no faster and costs memory.)
    if read_first:  # a plain (vector) read: the atomic only where the key may win
        inside &= key < dr.gather(UInt64, zbuffer, pixel, active=inside)
    dr.scatter_reduce(dr.ReduceOp.Min, zbuffer, key, pixel, active=inside, mode=dr.ReduceMode.Direct)


#: Lanes the per-triangle loop aims at: a mesh with fewer triangles gives each
#: triangle several lanes (up to :data:`MAX_LANES_PER_TRIANGLE`), so that the
#: kernel still spreads over every core (the LLVM backend splits kernels into
#: blocks of 16384 lanes, one core each).
LOOP_LANES = 1 << 16
MAX_LANES_PER_TRIANGLE = 64


def _loop_lanes(m):
    """Lanes per triangle of the per-triangle loop for m triangles."""
    return max(1, min(MAX_LANES_PER_TRIANGLE, -(-LOOP_LANES // max(m, 1))))


def _rasterize_small(zbuffer, small, x_lo, x_hi, y_lo, y_hi, vx, vy, vw, orientation, width, near, far, lanes=1,
                     read_first=False):
    """Every triangle flagged ``small``: ``lanes`` lanes each, a symbolic loop over its bounding box.

    The setup is computed once per lane and stays in registers; lane j of a
    triangle walks rows j, j + lanes, ... of its box. Lanes of triangles not
    flagged run no iteration.
    """
    Float, UInt32, UInt64, _ = _types()
    m = dr.width(small)
    if lanes > 1:
        index = dr.arange(UInt32, m * lanes)
        tri = index // lanes
        g = lambda a: dr.gather(type(a), a, tri)  # noqa: E731
        vx, vy, vw = [g(a) for a in vx], [g(a) for a in vy], [g(a) for a in vw]
        orientation, small, x_lo, x_hi, y_lo, y_hi = (g(a) for a in (orientation, small, x_lo, x_hi, y_lo, y_hi))
        first_row = y_lo + Float(index % lanes)
    else:
        tri = dr.arange(UInt32, m)
        first_row = y_lo
    edges, plane = _triangle_setup(vx, vy, vw, orientation)
    triangle_id = UInt64(tri)
    n = dr.width(tri)
    px = Float(x_lo)
    py = dr.select(small, first_row, y_hi + 1.0)  # not small: the loop condition fails at once

    def body(px, py):
        _test_and_store(zbuffer, px, py, edges, plane, triangle_id, width, near, far, dr.full(mi.Bool, True, n),
                        read_first)
        wrap = px >= x_hi
        return dr.select(wrap, x_lo, px + 1.0), dr.select(wrap, py + float(lanes), py)

    # Symbolic whatever the JitFlag: one kernel (an evaluated loop would launch one per iteration).
    dr.while_loop(state=(px, py), cond=lambda px, py: py <= y_hi, body=body, label="rasterize_small",
                  mode="symbolic")
    dr.eval(zbuffer)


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
        start = dr.gather(mi.UInt32, geometry.edge_start, vertex)
        end = dr.gather(mi.UInt32, geometry.edge_end, vertex)
        t = dr.gather(mi.Float, geometry.edge_t, vertex)
        a, b = dr.gather(kind, attribute, start), dr.gather(kind, attribute, end)
        value = dr.lerp(a, b, t) * visibility.barycentric[corner]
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
    image = mi.Color3f(*(dr.full(mi.Float, float(background[c]), n) for c in range(3)))
    dr.scatter(image, values, visibility.covered)
    return image


def interleaved_image(values, visibility: VisibilityBuffer, background):
    """Covered-sample colours into a row-major, channel-interleaved image: mi.Float of width 3 w h.

    The layout of an ``(h, w, 3)`` array, so that reading it back is a single
    zero-copy ``.numpy()``. values : mi.Color3f of width k.
    """
    n = visibility.width * visibility.height
    image = _background(background, n)
    # One nested scatter (writes 3 i + c): three separate scatters into the same
    # target would each launch a kernel and recompute the shading.
    dr.scatter(image, values, visibility.covered)
    return image


def interleave(image):
    """A row-major mi.Color3f image as mi.Float of width 3 n, channels interleaved."""
    n = dr.width(image)
    out = dr.empty(mi.Float, 3 * n)
    dr.scatter(out, image, dr.arange(mi.UInt32, n))  # nested scatter: out[3 i + c] = image[c][i]
    return out


def _background(background, n):
    values = [float(background[c]) for c in range(3)]
    if values[0] == values[1] == values[2]:
        return dr.full(mi.Float, values[0], 3 * n)
    return dr.gather(mi.Float, mi.Float(values), dr.arange(mi.UInt32, 3 * n) % 3)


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
