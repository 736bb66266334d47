"""Normals: Newell face normals, weighted vertex normals, crease splitting, cross-checked with trimesh."""

import mitsuba_shade  # noqa: F401
import numpy as np
import pytest
import trimesh

from mitsuba_shade.raster import normals


@pytest.fixture(scope="module")
def meshes():
    rng = np.random.default_rng(5)
    blob = trimesh.creation.icosphere(subdivisions=2)
    blob.vertices *= rng.uniform(0.7, 1.3, size=(len(blob.vertices), 1))  # irregular, still closed
    return {"box": trimesh.creation.box(), "blob": blob, "cylinder": trimesh.creation.cylinder(0.5, 2.0, sections=12)}


@pytest.mark.parametrize("name", ["box", "blob", "cylinder"])
def test_newell_face_normals_match_trimesh(meshes, name):
    mesh = meshes[name]
    np.testing.assert_allclose(normals.face_normals(mesh.vertices, mesh.faces), mesh.face_normals, atol=1e-9)


def test_newell_handles_a_degenerate_face_with_a_zero_normal():
    positions = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float)
    result = normals.face_normals(positions, [[0, 1, 2], [0, 1, 3]])
    np.testing.assert_array_equal(result[0], 0.0)
    np.testing.assert_allclose(result[1], [0, 0, 1])


@pytest.mark.parametrize("name", ["box", "blob", "cylinder"])
def test_angle_weighted_vertex_normals_match_trimesh(meshes, name):
    mesh = meshes[name]
    np.testing.assert_allclose(normals.vertex_normals(mesh.vertices, mesh.faces, "angle"), mesh.vertex_normals,
                               atol=1e-6)


def test_uniform_weighting_differs_from_angle_at_box_corners(meshes):
    # The textbook plain average differs from trimesh's angle weighting by up to 19.5 degrees
    # at a box corner (docs/conventions.md, "Vertex normals").
    box = meshes["box"]
    uniform = normals.vertex_normals(box.vertices, box.faces, "uniform")
    angle = normals.vertex_normals(box.vertices, box.faces, "angle")
    degrees = np.degrees(np.arccos(np.clip((uniform * angle).sum(-1), -1, 1)))
    assert 15 < degrees.max() < 20
    assert normals.DEFAULT_WEIGHTING == "angle"


def test_area_weighting_is_the_sum_of_cross_products(meshes):
    blob = meshes["blob"]
    cross = np.cross(blob.vertices[blob.faces[:, 1]] - blob.vertices[blob.faces[:, 0]],
                     blob.vertices[blob.faces[:, 2]] - blob.vertices[blob.faces[:, 0]])
    expected = np.zeros((len(blob.vertices), 3))
    np.add.at(expected, blob.faces.ravel(), np.repeat(cross, 3, axis=0))
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(normals.vertex_normals(blob.vertices, blob.faces, "area"), expected, atol=1e-9)


def test_crease_angle_splits_sharp_edges_only(meshes):
    box = meshes["box"]
    positions, faces, source = normals.split_creases(box.vertices, box.faces, 30.0)
    assert len(positions) == 24  # each corner splits into its 3 faces
    split_normals = normals.vertex_normals(positions, faces)
    # Every corner normal is now the normal of its face: axis-aligned.
    np.testing.assert_allclose(np.abs(split_normals).max(axis=1), 1.0, atol=1e-9)
    np.testing.assert_array_equal(positions, box.vertices[source])
    kept, kept_faces, _ = normals.split_creases(box.vertices, box.faces, 180.0)
    assert len(kept) == 8
    # A smooth sphere is not split at a generous crease angle.
    sphere = trimesh.creation.icosphere(subdivisions=2)
    assert len(normals.split_creases(sphere.vertices, sphere.faces, 40.0)[0]) == len(sphere.vertices)


def test_crease_split_cylinder_keeps_the_side_smooth(meshes):
    cylinder = meshes["cylinder"]
    positions, faces, _ = normals.split_creases(cylinder.vertices, cylinder.faces, 45.0)
    split_normals = normals.vertex_normals(positions, faces)
    # Side vertices keep a radial normal (z = 0), cap vertices an axial one (|z| = 1).
    z = np.abs(split_normals[:, 2])
    assert np.all((z < 1e-9) | (z > 1 - 1e-9))
    assert (z < 1e-9).sum() == 2 * 12
