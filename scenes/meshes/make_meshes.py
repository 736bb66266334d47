"""Regenerate the small PLY meshes of the scenes (run from anywhere: writes beside this file).

    .venv/bin/python scenes/meshes/make_meshes.py

* ``icosphere{1,2,3,4}.ply``: unit icospheres of trimesh, subdivision 1..4
  (80, 320, 1280, 5120 triangles). No normals are stored: Mitsuba and the
  rasterizer derive vertex normals from the faces, so coarse spheres show
  their facets under flat shading and their missed highlights under Gouraud.
* ``lowpoly_torus.ply``: a torus of 10 x 6 quads (120 triangles), radii 1 and
  0.4, around the z axis: a faceted low-poly object.
* ``uvsphere.ply`` (with uv coordinates) is kept as is; it is not regenerated here.

The output is deterministic (same trimesh, same bytes), so ``git diff`` after a
rerun shows only real changes.
"""

from pathlib import Path

import trimesh

HERE = Path(__file__).resolve().parent


def meshes():
    for level in (1, 2, 3, 4):
        yield f"icosphere{level}.ply", trimesh.creation.icosphere(subdivisions=level, radius=1.0)
    yield "lowpoly_torus.ply", trimesh.creation.torus(major_radius=1.0, minor_radius=0.4,
                                                      major_sections=10, minor_sections=6)


def main():
    for name, mesh in meshes():
        (HERE / name).write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary", include_attributes=False))
        print(f"wrote {HERE / name}: {len(mesh.vertices)} vertices, {len(mesh.faces)} triangles")


if __name__ == "__main__":
    main()
