"""Triangle meshes of analytic shapes, in NumPy (host-side, once per shape).

The rasterizer draws triangles only: a Mitsuba ``sphere`` is drawn as an
icosphere. It is built here rather than with trimesh because importing
trimesh pulls in SciPy, which cost a command that rasterizes a scene with an
analytic sphere about half a second of start-up before it drew anything; the
mesh is the same as ``trimesh.creation.icosphere`` (the same vertex set,
outward counter-clockwise winding), which the tests check.
"""

from __future__ import annotations

import numpy as np

_T = (1.0 + 5.0 ** 0.5) / 2.0
#: The regular icosahedron (vertices on the unit sphere after normalising; faces counter-clockwise seen
#: from outside).
ICOSAHEDRON_VERTICES = np.array([[-1, _T, 0], [1, _T, 0], [-1, -_T, 0], [1, -_T, 0], [0, -1, _T], [0, 1, _T],
                                 [0, -1, -_T], [0, 1, -_T], [_T, 0, -1], [_T, 0, 1], [-_T, 0, -1], [-_T, 0, 1]],
                                dtype=np.float64)
ICOSAHEDRON_FACES = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                              [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                              [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)


def icosphere(subdivisions: int, radius: float = 1.0):
    """An icosphere: the icosahedron, each triangle split in four ``subdivisions`` times, projected on the sphere.

    Returns
    -------
    vertices : (10 4^s + 2, 3) float64, on the sphere of ``radius`` about the origin
    faces : (20 4^s, 3) int64, counter-clockwise seen from outside
    """
    if not isinstance(subdivisions, (int, np.integer)) or subdivisions < 0:
        raise ValueError(f"icosphere subdivisions must be an integer >= 0, got {subdivisions!r}")
    vertices, faces = _unit(ICOSAHEDRON_VERTICES), ICOSAHEDRON_FACES
    for _ in range(subdivisions):
        # Each edge once (sorted endpoints), its midpoint a new vertex shared by both faces.
        edges = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        mid = (len(vertices) + inverse.reshape(-1)).reshape(-1, 3)  # midpoints of (a b), (b c), (c a)
        vertices = np.concatenate([vertices, _unit(vertices[unique[:, 0]] + vertices[unique[:, 1]])])
        a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
        ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
        faces = np.concatenate([np.stack(corners, axis=1) for corners in
                                ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))])
    return vertices * radius, faces
