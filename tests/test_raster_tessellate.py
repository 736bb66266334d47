"""The NumPy icosphere that stands for Mitsuba's analytic sphere, cross-checked against trimesh's."""

import mitsuba_shade  # noqa: F401  (sets up LLVM before mitsuba/drjit)
import numpy as np
import pytest

from mitsuba_shade.raster.tessellate import icosphere


@pytest.mark.parametrize("subdivisions", [0, 1, 3])
def test_icosphere_is_trimeshs_vertex_set_with_outward_winding(subdivisions):
    """Same vertices as trimesh.creation.icosphere (a wrong midpoint or a missed projection moves them),
    every face counter-clockwise seen from outside (a swapped corner would show the inside to the camera),
    and every edge shared by exactly two faces (a midpoint made twice would open cracks)."""
    import trimesh

    vertices, faces = icosphere(subdivisions, radius=2.0)
    reference = trimesh.creation.icosphere(subdivisions=subdivisions, radius=2.0)
    assert faces.shape == np.asarray(reference.faces).shape
    np.testing.assert_allclose(np.linalg.norm(vertices, axis=1), 2.0, rtol=1e-12)

    def rows(v):
        v = np.round(np.asarray(v), 9) + 0.0
        return v[np.lexsort(v.T[::-1])]

    np.testing.assert_allclose(rows(vertices), rows(reference.vertices), atol=1e-8)
    corners = vertices[faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, corners.mean(axis=1)) > 0)
    edges = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert np.all(count == 2)


def test_icosphere_refuses_a_negative_subdivision():
    with pytest.raises(ValueError, match="subdivisions"):
        icosphere(-1)
