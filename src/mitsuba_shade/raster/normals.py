"""Face and vertex normals of triangle meshes (host-side preprocessing, NumPy).

Normals are computed once per mesh before rendering, on plain arrays:

* :func:`face_normals` -- Newell's method. For a triangle it equals the
  normalised cross product, but it sums over edges symmetrically, so it is
  robust for nearly degenerate triangles (and would be for non-planar polygons).
  Degenerate faces get a zero normal.
* :func:`vertex_normals` -- the average of the incident face normals,
  weighted ``uniform`` (the textbook formula: plain average of unit face
  normals), ``area`` (unit normal times face area, i.e. the raw cross
  product) or ``angle`` (unit normal times the corner angle; trimesh's choice
  and the **default** here, since it does not depend on how a surface is
  triangulated).
* :func:`split_creases` -- duplicates vertices along edges sharper than a
  crease angle, so that averaging keeps those edges sharp.

These run in NumPy rather than Dr.Jit: they are topology work done once per
mesh (sorting, unique), with no per-triangle Python loops.
"""

from __future__ import annotations

import numpy as np

WEIGHTINGS = ("uniform", "area", "angle")
DEFAULT_WEIGHTING = "angle"


def _normalize(vectors: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > 0)


def newell_vectors(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unnormalised Newell normals: twice the vector area of each face.

    Parameters
    ----------
    positions : (n, 3) float
    faces : (m, 3) int, counter-clockwise vertex indices

    Returns
    -------
    (m, 3) float64, sum over edges (a, b) of (a - b) x (a + b) / 2 components,
    equal to (b - a) x (c - a) for a planar triangle.
    """
    corners = np.asarray(positions, dtype=np.float64)[np.asarray(faces)]  # (m, 3, 3)
    current, following = corners, np.roll(corners, -1, axis=1)
    diff, total = current - following, current + following
    # Newell: n_x = sum (y_i - y_j)(z_i + z_j), and cyclically.
    normal = np.stack([
        (diff[..., 1] * total[..., 2]).sum(axis=1),
        (diff[..., 2] * total[..., 0]).sum(axis=1),
        (diff[..., 0] * total[..., 1]).sum(axis=1),
    ], axis=-1)
    return normal


def face_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals by Newell's method; ``(m, 3) float64``, zero for degenerate faces."""
    return _normalize(newell_vectors(positions, faces))


def corner_angles(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angle (radians) at each corner: ``(m, 3) float64``."""
    corners = np.asarray(positions, dtype=np.float64)[np.asarray(faces)]
    to_next = _normalize(np.roll(corners, -1, axis=1) - corners)
    to_prev = _normalize(np.roll(corners, 1, axis=1) - corners)
    return np.arccos(np.clip((to_next * to_prev).sum(axis=-1), -1.0, 1.0))


def vertex_normals(positions: np.ndarray, faces: np.ndarray, weighting: str = DEFAULT_WEIGHTING) -> np.ndarray:
    """Unit vertex normals averaged from the incident faces.

    Parameters
    ----------
    positions : (n, 3) float
    faces : (m, 3) int
    weighting : 'uniform', 'area' or 'angle' (default), see the module docstring

    Returns
    -------
    (n, 3) float64; vertices on no face (or whose faces cancel) get a zero normal.
    A vertex whose area or angle weights all vanish (a sliver's apex) gets the
    plain average of its faces' unit normals instead.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"unknown normal weighting '{weighting}'; allowed: {', '.join(WEIGHTINGS)}")
    faces = np.asarray(faces)
    newell = newell_vectors(positions, faces)
    unit = _normalize(newell)
    if weighting == "uniform":
        per_corner = np.repeat(unit[:, None, :], 3, axis=1)
    elif weighting == "area":
        per_corner = np.repeat(newell[:, None, :], 3, axis=1)
    else:
        per_corner = unit[:, None, :] * corner_angles(positions, faces)[..., None]
    accumulated = _accumulate(faces, per_corner, len(positions))
    if weighting != "uniform":
        # A vertex whose weights all vanish (the apex of a sliver: its angle is ~0 in
        # float64) would get a zero normal and shade NaN: give it the plain average.
        lost = ~np.any(accumulated != 0, axis=1)
        if lost.any():
            uniform = _accumulate(faces, np.repeat(unit[:, None, :], 3, axis=1), len(positions))
            accumulated[lost] = uniform[lost]
    return _normalize(accumulated)


def _accumulate(faces, per_corner, count):
    accumulated = np.zeros((count, 3))
    for axis in range(3):  # three bincounts, one per coordinate: no per-face loop
        accumulated[:, axis] = np.bincount(faces.ravel(), per_corner[..., axis].ravel(), minlength=count)
    return accumulated


def split_creases(positions: np.ndarray, faces: np.ndarray, crease_angle_deg: float):
    """Duplicate vertices so that no smoothing happens across edges sharper than the crease angle.

    Each corner (face, vertex) is grouped with the corners of the same vertex
    reachable through edges whose dihedral angle is below ``crease_angle_deg``;
    each group becomes one output vertex.

    Parameters
    ----------
    positions : (n, 3) float
    faces : (m, 3) int
    crease_angle_deg : float in [0, 180]; 180 keeps every vertex shared

    Returns
    -------
    new_positions : (k, 3) float, k >= n vertices
    new_faces : (m, 3) int64
    source_vertex : (k,) int64, the input vertex of each output vertex
    """
    positions = np.asarray(positions)
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    unit = face_normals(positions, faces)
    # Corners are numbered face * 3 + k; union-find over corners, vectorised by
    # repeated label propagation (min label across smooth edges).
    corner_vertex = faces.ravel()
    # Each directed half-edge (a -> b) of face f; its twin is (b -> a) in another face.
    a = faces.ravel()
    b = np.roll(faces, -1, axis=1).ravel()
    half_face = np.repeat(np.arange(m), 3)
    key = a * (len(positions) + 1) + b
    twin_key = b * (len(positions) + 1) + a
    order = np.argsort(key, kind="stable")
    pos = np.searchsorted(key[order], twin_key)
    pos = np.clip(pos, 0, len(key) - 1)
    has_twin = key[order][pos] == twin_key
    twin = np.where(has_twin, order[pos], -1)
    cos_limit = np.cos(np.radians(crease_angle_deg))
    half = np.nonzero(has_twin)[0]
    smooth = (unit[half_face[half]] * unit[half_face[twin[half]]]).sum(axis=1) >= cos_limit - 1e-12
    half, other = half[smooth], twin[half[smooth]]
    # Half-edge h = (a -> b) in face f, twin (b -> a) in face g: corner of a in f
    # links to corner of a in g (g's half-edge starting at b is followed by a).
    face_f, face_g = half_face[half], half_face[other]
    local_a_f = half % 3
    local_b_g = other % 3
    corner_a_f = face_f * 3 + local_a_f
    corner_a_g = face_g * 3 + (local_b_g + 1) % 3
    corner_b_f = face_f * 3 + (local_a_f + 1) % 3
    corner_b_g = face_g * 3 + local_b_g
    link_from = np.concatenate([corner_a_f, corner_b_f])
    link_to = np.concatenate([corner_a_g, corner_b_g])
    label = np.arange(3 * m)
    while True:  # converges in O(diameter of a vertex fan) sweeps
        new = label.copy()
        np.minimum.at(new, link_from, label[link_to])
        np.minimum.at(new, link_to, label[link_from])
        new = new[new]
        if np.array_equal(new, label):
            break
        label = new
    groups, corner_group = np.unique(label, return_inverse=True)
    source_vertex = np.zeros(len(groups), dtype=np.int64)
    source_vertex[corner_group] = corner_vertex
    return positions[source_vertex], corner_group.reshape(m, 3).astype(np.int64), source_vertex
