"""Mesh files of a scene are validated before Mitsuba reads them (its loaders crash on bad indices).

Each defect is written into a real file and must raise ``InputError`` naming
the scene, the mesh file and the defect, from :func:`mitsuba_shade.io.load_scene`
itself, before Mitsuba sees the file (a face index beyond the vertex count
would otherwise be a segmentation fault of the test process). Positive
controls: the same files without the defect load in Mitsuba.
"""

import struct
import subprocess
import sys

import numpy as np
import pytest

from mitsuba_shade import io, meshcheck
from mitsuba_shade.io import InputError

#: A tetrahedron: 4 vertices, 4 triangles.
VERTICES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32)

SCENE = """<scene version="3.0.0">
    <default name="mesh" value="{mesh}"/>
    <sensor type="perspective"/>
    <emitter type="point"><point name="position" x="2" y="2" z="2"/></emitter>
    <shape type="{kind}"><string name="filename" value="$mesh"/></shape>
</scene>
"""


def ply_bytes(fmt="binary_little_endian", vertices=VERTICES, faces=FACES):
    header = (f"ply\nformat {fmt} 1.0\ncomment written by the test\nelement vertex {len(vertices)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    if fmt == "ascii":
        body = "".join(" ".join(repr(float(c)) for c in v) + "\n" for v in vertices)
        body += "".join("3 " + " ".join(str(int(i)) for i in f) + "\n" for f in faces)
        return header + body.encode()
    order = "<" if fmt == "binary_little_endian" else ">"
    body = vertices.astype(order + "f4").tobytes()
    body += b"".join(struct.pack(order + "Biii", 3, *map(int, f)) for f in faces)
    return header + body


def obj_text(vertices=VERTICES, faces=FACES, one_based=True):
    lines = ["# tetrahedron"] + ["v " + " ".join(repr(float(c)) for c in v) for v in vertices]
    lines += ["f " + " ".join(str(int(i) + (1 if one_based else 0)) for i in f) for f in faces]
    return "\n".join(lines) + "\n"


def write_scene(tmp_path, kind, content, name=None):
    name = name or f"mesh.{kind}"
    mesh = tmp_path / "meshes" / name
    mesh.parent.mkdir(exist_ok=True)
    mesh.write_bytes(content if isinstance(content, bytes) else content.encode())
    scene = tmp_path / "scene.xml"
    scene.write_text(SCENE.format(mesh=f"meshes/{name}", kind=kind))
    return scene


@pytest.fixture(autouse=True)
def fresh_cache():
    meshcheck.reset_cache()
    yield
    meshcheck.reset_cache()


@pytest.mark.parametrize("kind,content", [
    ("ply", ply_bytes("binary_little_endian")),
    ("ply", ply_bytes("binary_big_endian")),
    ("ply", ply_bytes("ascii")),
    ("obj", obj_text()),
], ids=["ply-le", "ply-be", "ply-ascii", "obj"])
def test_valid_meshes_pass_and_load_in_mitsuba(tmp_path, kind, content):
    """Positive control: the checker accepts every encoding Mitsuba reads, and Mitsuba reads the same mesh."""
    scene = io.load_scene(write_scene(tmp_path, kind, content))
    shape = scene.shapes()[0]
    assert shape.face_count() == len(FACES)
    assert shape.vertex_count() >= len(VERTICES)


def too_far(faces):
    faces = faces.copy()
    faces[2, 1] = 7  # only 4 vertices
    return faces


def at_count(faces):
    """One index equal to the vertex count: the first index past the end (an off-by-one bound accepts it)."""
    faces = faces.copy()
    faces[1, 2] = len(VERTICES)
    return faces


def with_nan(vertices, value=np.nan):
    vertices = vertices.copy()
    vertices[3, 1] = value
    return vertices


RANDOM = np.random.default_rng(0).bytes(3000)

DEFECTS = {
    # Each defect: the file, and what the message must say about it.
    "ply-le-index": ("ply", ply_bytes(faces=too_far(FACES)), "face index 7 outside its 4 vertices"),
    "ply-be-index": ("ply", ply_bytes("binary_big_endian", faces=too_far(FACES)), "face index 7 outside"),
    "ply-ascii-index": ("ply", ply_bytes("ascii", faces=too_far(FACES)), "face index 7 outside"),
    # The bound exactly: index == vertex count is outside (catches `>` written for `>=`).
    "ply-le-index-at-count": ("ply", ply_bytes(faces=at_count(FACES)), "face index 4 outside its 4 vertices"),
    "ply-be-index-at-count": ("ply", ply_bytes("binary_big_endian", faces=at_count(FACES)), "face index 4 outside"),
    "ply-ascii-index-at-count": ("ply", ply_bytes("ascii", faces=at_count(FACES)), "face index 4 outside"),
    "obj-index-at-count": ("obj", obj_text(faces=at_count(FACES)), "face index 5 (v) outside its 4 entries"),
    "ply-negative-index": ("ply", ply_bytes(faces=np.where(FACES == 3, -1, FACES)), "face index -1 outside"),
    "ply-truncated": ("ply", ply_bytes()[:-7], "truncated"),
    "ply-truncated-vertices": ("ply", ply_bytes()[:200], "truncated"),
    "ply-ascii-truncated": ("ply", ply_bytes("ascii").rsplit(b"3 ", 1)[0], "truncated"),
    "ply-random": ("ply", RANDOM, "is not a PLY file"),
    "ply-random-after-magic": ("ply", b"ply\n" + RANDOM, "not a valid PLY file"),
    "ply-nan": ("ply", ply_bytes(vertices=with_nan(VERTICES)), "1 vertices with NaN or Inf"),
    "ply-ascii-inf": ("ply", ply_bytes("ascii", vertices=with_nan(VERTICES, np.inf)), "NaN or Inf"),
    "obj-index": ("obj", obj_text(faces=too_far(FACES)), "face index 8 (v) outside its 4 entries"),
    "obj-zero": ("obj", obj_text(faces=FACES, one_based=False), "face index 0"),
    # Relative indices (valid OBJ), which Mitsuba's loader misreads as 2^32 - 4: refused with the fix.
    "obj-negative": ("obj", obj_text(faces=FACES - 4, one_based=False), "face index -4 (v) is relative"),
    "obj-texture-index": ("obj", obj_text().replace("f 1 3 2", "f 1/9 3/9 2/9"), "(vt) outside"),
    "obj-nan": ("obj", obj_text(vertices=with_nan(VERTICES)), "NaN or Inf"),
    "obj-random": ("obj", RANDOM, "not a text OBJ file"),
    "obj-garbage-vertex": ("obj", obj_text().replace("v 1.0", "v one"), "'v' needs numbers"),
}


@pytest.mark.parametrize("name", list(DEFECTS))
def test_each_mesh_defect_is_one_line_naming_scene_file_and_defect(tmp_path, name):
    """Catches a defect handed to Mitsuba (a crash, a decoding error without the file's name)."""
    kind, content, defect = DEFECTS[name]
    scene = write_scene(tmp_path, kind, content)
    with pytest.raises(InputError) as caught:
        io.load_scene(scene)
    message = str(caught.value)
    assert "\n" not in message
    assert f"scene '{scene}'" in message and f"mesh.{kind}" in message, message
    assert defect in message, message


def test_a_missing_mesh_file_is_named(tmp_path):
    scene = tmp_path / "scene.xml"
    scene.write_text(SCENE.format(mesh="meshes/nowhere.ply", kind="ply"))
    with pytest.raises(InputError, match=r"mesh file '.*meshes/nowhere\.ply' does not exist"):
        io.load_scene(scene)


def test_defines_override_defaults_and_includes_are_followed(tmp_path):
    """The mesh path is the one Mitsuba would read: -D overrides <default>, <include> files are checked too."""
    bad = write_scene(tmp_path, "ply", ply_bytes(faces=too_far(FACES)), name="bad.ply")
    (tmp_path / "meshes" / "good.ply").write_bytes(ply_bytes())
    with pytest.raises(InputError, match="bad.ply"):
        io.load_scene(bad)
    assert io.load_scene(bad, {"mesh": "meshes/good.ply"}).shapes()[0].face_count() == len(FACES)
    # An included file with the bad shape, relative to the including scene's folder.
    (tmp_path / "part.xml").write_text('<scene version="3.0.0"><shape type="ply">'
                                       '<string name="filename" value="meshes/bad.ply"/></shape></scene>')
    main = tmp_path / "main.xml"
    main.write_text('<scene version="3.0.0"><sensor type="perspective"/><emitter type="point"/>'
                    '<include filename="part.xml"/></scene>')
    with pytest.raises(InputError, match=r"mesh file '.*bad\.ply' has face index 7"):
        io.load_scene(main)


def test_render_of_a_scene_with_a_bad_ply_exits_2_with_one_line(tmp_path):
    """The end-to-end case that used to be a segmentation fault of the whole command."""
    scene = write_scene(tmp_path, "ply", ply_bytes(faces=too_far(FACES)))
    result = subprocess.run([sys.executable, "-m", "mitsuba_shade.cli", "render", str(scene), "-o",
                             str(tmp_path / "out.exr"), "--spp", "1"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mitsuba-shade: error:"), result.stderr
    assert "mesh.ply" in lines[0] and "face index 7" in lines[0]
    assert not (tmp_path / "out.exr").exists()
