"""Flat shading shades a polygon once: coplanar adjacent triangles of one mesh share one shading point.

A floor stored as two triangles under a point light showed a diagonal seam in flat shading: each
triangle was shaded at its own centroid, where the light direction differs. Now the faces of one
mesh that share an edge and a plane form one polygon, shaded at its area-weighted centroid with its
normal, in scene preparation (``render``) and in the differentiable frame inputs (``render_tensor``)
alike; a folded pair (not coplanar) stays two faces.
"""

from __future__ import annotations

import numpy as np
import pytest

import mitsuba_shade
from mitsuba_shade.raster import api as raster
from mitsuba_shade.raster.scene import flat_polygons

#: The camera looks straight down at a quad much larger than its view: every pixel sees the quad.
SIZE = 24
#: A corner lifted by this (of a quad 20 wide) folds the quad along its diagonal: not coplanar.
FOLD = 3.0


def _quad_scene(tmp_path, lift: float = 0.0):
    import mitsuba as mi

    mitsuba_shade.set_variant("llvm_ad_rgb")
    obj = tmp_path / f"quad{lift:g}.obj"
    obj.write_text(f"v -10 -10 0\nv 10 -10 0\nv 10 10 {lift}\nv -10 10 0\nf 1 2 3\nf 1 3 4\n")
    return mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at([0, 0, 3], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE}},
        "light": {"type": "point", "position": [2.0, 1.0, 2.0], "intensity": 10.0},
        "floor": {"type": "obj", "filename": str(obj),
                  "bsdf": {"type": "phong", "exponent": 10.0}},
    })


def _values(image) -> int:
    return len(np.unique(np.round(np.asarray(image).reshape(-1, 3), 6), axis=0))


def test_the_floors_two_triangles_get_one_flat_colour(tmp_path):
    """Catches the seam: the two triangles of a flat floor shaded at different centroids (2 colours).
    Negative control: the folded quad's two faces are not one polygon and keep two colours."""
    flat = _quad_scene(tmp_path)
    for model in ("classic", "bsdf"):
        assert _values(raster.render(flat, shading="flat", model=model)) == 1, model
    folded = _quad_scene(tmp_path, FOLD)
    assert _values(raster.render(folded, shading="flat", model="classic")) == 2


def test_render_and_render_tensor_agree_on_the_polygon(tmp_path):
    """The differentiable frame (vertex positions read from the parameters, face points recomputed) shades
    the polygon as scene preparation does. Catches frame_inputs going back to one point per triangle."""
    import mitsuba as mi

    scene = _quad_scene(tmp_path)
    plain = raster.render(scene, shading="flat", model="classic")
    params = mi.traverse(scene)
    assert any(k.endswith("vertex_positions") for k in params.keys())
    tensor = raster.render_tensor(scene, params, shading="flat", model="classic").numpy()
    assert _values(tensor) == 1
    np.testing.assert_allclose(tensor, plain, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("lift, polygons", [(0.0, 1), (FOLD, 2)])
def test_flat_polygons_joins_only_coplanar_neighbours(lift, polygons):
    """Catches joining across a fold, or across meshes (the same quad twice, as two meshes, is two polygons)."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, lift], [-1, 1, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    assert len(set(flat_polygons(positions, faces))) == polygons
    twice = np.vstack([positions, positions])
    labels = flat_polygons(twice, np.vstack([faces, faces + 4]), np.array([0, 0, 1, 1]))
    assert len(set(labels)) == 2 * polygons
    # an icosphere: no two faces coplanar
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=1)
    assert len(set(flat_polygons(sphere.vertices, sphere.faces))) == len(sphere.faces)
