"""Bad input, fuzzed: random bytes into the readers of user files give a one-line error of the
project's types (or a valid result), never another exception (a traceback, "exit 1: a bug").

* the BSDF snippet reader of ``lobes``/``view``/``fit``/``merl tabulate``
  (:func:`mitsuba_shade.compare.lobes.read_bsdf_argument` for ``.xml``/``.json``
  files, then ``BSDFSource.label`` and ``.load()``): ``InputError``;
* the MERL reader :func:`mitsuba_shade.merl.read`: ``MERLFileError``;
* the PLY/OBJ checker :func:`mitsuba_shade.meshcheck.check_mesh_file`: ``MeshError``.

Random bytes alone rarely get past a magic number, so each reader also gets
inputs that are valid up to some point (a real header, then random bytes; a
snippet of real element names with random values). Examples are small and few
(hypothesis, ``max_examples`` below, no deadline): the suite stays fast.
"""

import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mitsuba_shade import merl, meshcheck
from mitsuba_shade.brdf import merl as merl_math
from mitsuba_shade.compare import lobes
from mitsuba_shade.io import InputError

#: Examples per property: enough to cover the branches of each reader in a few seconds.
EXAMPLES = 80
#: Full-size MERL files are 35 MB each: only a few of them.
FULL_SIZE_EXAMPLES = 6
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def one_line(error):
    message = str(error)
    assert message and "\n" not in message, repr(message)
    return message


def _scratch(folder, suffix):
    """The input file of an example: one path per test, rewritten by each example (tmp_path is shared)."""
    return Path(folder) / f"input{suffix}"


# --- the XML / JSON snippet reader -------------------------------------------------------------

TYPES = st.sampled_from(["phong", "toon", "cooktorrance", "merl", "diffuse", "roughconductor", "nope", ""])
TAGS = st.sampled_from(["float", "string", "rgb", "integer", "boolean", "spectrum", "texture", "bsdf", "ref"])
NAMES = st.sampled_from(["exponent", "alpha", "reflectance", "bands", "smooth", "filename", "lobe", "x", ""])
VALUES = st.one_of(st.sampled_from(["1", "-1", "nan", "inf", "1e400", "0.5, 0.5", "true", "abc", "", "$x",
                                    "9" * 400]),
                   st.text(max_size=12))


def _attribute(text):
    return text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")


@st.composite
def snippets(draw):
    """A ``<bsdf>`` snippet of real element names with random values, sometimes cut short."""
    children = "".join(f'<{draw(TAGS)} name="{draw(NAMES)}" value="{_attribute(draw(VALUES))}"/>'
                       for _ in range(draw(st.integers(0, 3))))
    text = f'<bsdf type="{draw(TYPES)}">{children}</bsdf>'
    cut = draw(st.integers(0, len(text)))
    return (text if draw(st.booleans()) else text[:cut]).encode("utf-8", "surrogatepass")


def _read_snippet(folder, data: bytes, suffix: str):
    path = _scratch(folder, suffix)
    path.write_bytes(data)
    try:
        source = lobes.read_bsdf_argument(str(path))
    except InputError as error:
        one_line(error)
        return
    assert source.label  # a checked snippet always has a label
    try:
        source.load()
    except InputError as error:
        one_line(error)


@FUZZ
@given(data=st.one_of(st.binary(max_size=300), snippets()))
def test_fuzz_xml_snippet_reader(variant, tmp_path, data):
    """Catches an exception other than InputError from reading, labelling or loading a <bsdf> file."""
    _read_snippet(tmp_path, data, ".xml")


@FUZZ
@given(data=st.one_of(st.binary(max_size=200),
                      st.builds(lambda t, k, v: f'{{"type": {t}, "{k}": {v}}}'.encode(),
                                st.sampled_from(['"phong"', '"toon"', '3', 'null', '"nope"']),
                                NAMES, st.sampled_from(["1", "-1", "1e400", '"abc"', "[1, 2]", "{}", "null"]))))
def test_fuzz_json_snippet_reader(variant, tmp_path, data):
    """The same for a JSON dictionary file."""
    _read_snippet(tmp_path, data, ".json")


def test_snippet_reader_control(tmp_path):
    """Positive control: a valid snippet reads and loads (the fuzz is not refusing everything)."""
    path = tmp_path / "ok.xml"
    path.write_text('<bsdf type="phong"><float name="exponent" value="30"/></bsdf>')
    assert "phong" in lobes.read_bsdf_argument(str(path)).load().to_string().lower()


# --- the MERL reader --------------------------------------------------------------------------

HEADER = np.asarray(merl_math.DIMENSIONS, "<i4").tobytes()


def _read_merl(folder, data: bytes):
    path = _scratch(folder, ".binary")
    path.write_bytes(data)
    try:
        table = merl.read(path)
    except merl.MERLFileError as error:
        assert str(path) in one_line(error)
        return None
    assert table.values.shape == (*merl_math.DIMENSIONS, 3) and np.all(np.isfinite(table.values))
    return table


@FUZZ
@given(data=st.one_of(st.binary(max_size=64), st.binary(max_size=64).map(lambda b: HEADER + b),
                      st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1),
                                st.integers(-2**31, 2**31 - 1)).map(lambda d: struct.pack("<3i", *d))))
def test_fuzz_merl_reader_small_files(tmp_path, data):
    """Catches an exception other than MERLFileError for random headers and short files."""
    assert _read_merl(tmp_path, data) is None


@settings(max_examples=FULL_SIZE_EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pattern=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=1, max_size=5),
       extra=st.sampled_from([0, -8, 8]))
def test_fuzz_merl_reader_full_size(tmp_path, pattern, extra):
    """A full-size file of random float64 entries (NaN, Inf, huge, negative), one entry short or long:
    MERLFileError or a valid table."""
    body = np.resize(np.asarray(pattern, "<f8"), 3 * merl_math.SAMPLE_COUNT).tobytes()
    body = body[:len(body) + extra] if extra < 0 else body + bytes(extra)
    table = _read_merl(tmp_path, HEADER + body)
    if table is not None:  # accepted: only if finite, with data, in float32's range
        assert extra == 0 and all(np.isfinite(pattern))


# --- the PLY / OBJ checker --------------------------------------------------------------------

PLY_TYPES = st.sampled_from(["char", "uchar", "int", "uint", "float", "double", "short", "int8", "float32",
                             "bogus"])


@st.composite
def ply_files(draw):
    """A PLY file with a random but well-formed-looking header, then random bytes or ascii numbers."""
    fmt = draw(st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian", "bogus"]))
    lines = ["ply", f"format {fmt} 1.0"]
    elements = draw(st.lists(st.sampled_from(["vertex", "face", "edge"]), min_size=0, max_size=3))
    if draw(st.booleans()):  # mostly the layout that gets furthest: a vertex, then a face element
        elements = ["vertex", "face"]
    for element in elements:
        lines.append(f"element {element} {draw(st.integers(0, 6))}")
        for _ in range(draw(st.integers(0, 4))):
            if draw(st.booleans()):
                lines.append(f"property {draw(PLY_TYPES)} {draw(st.sampled_from(['x', 'y', 'z', 'nx', 'w']))}")
            else:
                lines.append(f"property list {draw(PLY_TYPES)} {draw(PLY_TYPES)} "
                             f"{draw(st.sampled_from(['vertex_indices', 'vertex_index', 'other']))}")
    lines.append("end_header")
    header = ("\n".join(lines) + "\n").encode()
    if fmt == "ascii":
        numbers = draw(st.lists(st.sampled_from(["0", "1", "3", "-1", "2.5", "nan", "inf", "4", "x", "\n"]),
                                max_size=40))
        return header + " ".join(numbers).encode()
    return header + draw(st.binary(max_size=120))


OBJ_WORDS = st.sampled_from(["v", "vt", "vn", "f", "#", "1", "2", "3", "4", "-1", "0", "1/2", "1//3", "2/x",
                             "0.5", "nan", "inf", "o", "\n", "\n", "\n"])


def _ply(format_, face_property, body):
    return (f"ply\nformat {format_} 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
            f"property float z\nelement face 1\n{face_property}\nend_header\n").encode() + body


#: Inputs the fuzz found (or that sit where it looks), kept as fixed examples. Each gave a ValueError
#: traceback from NumPy or int() before the fix: a negative list length of a signed count type, a
#: length beyond a C int, a float count type, a NaN float face index; the ascii file with a negative
#: count was accepted.
PLY_FOUND = [
    _ply("binary_little_endian", "property list char int vertex_indices", bytes(12) + struct.pack("<b", -3) + bytes(12)),
    _ply("binary_little_endian", "property list uint int vertex_indices", bytes(12) + struct.pack("<I", 4 * 10**9)),
    _ply("binary_little_endian", "property list float int vertex_indices", bytes(12) + struct.pack("<f", 3e9)),
    _ply("binary_little_endian", "property list uchar float vertex_indices",
         bytes(12) + struct.pack("<Bfff", 3, float("nan"), 0, 0)),
    _ply("ascii", "property list uchar int vertex_indices", b"0 0 0\n-5 1 2\n"),
]


@FUZZ
@given(data=st.one_of(st.binary(max_size=200), st.binary(max_size=200).map(lambda b: b"ply\n" + b), ply_files()))
@example(data=PLY_FOUND[0])
@example(data=PLY_FOUND[1])
@example(data=PLY_FOUND[2])
@example(data=PLY_FOUND[3])
@example(data=PLY_FOUND[4])
def test_fuzz_ply_checker(tmp_path, data):
    """Catches an exception other than MeshError from the PLY checker (before Mitsuba, which crashes)."""
    path = _scratch(tmp_path, ".ply")
    path.write_bytes(data)
    meshcheck.reset_cache()
    try:
        meshcheck.check_mesh_file(path, "ply")
    except meshcheck.MeshError as error:
        one_line(error)


@FUZZ
@given(data=st.one_of(st.binary(max_size=200),
                      st.lists(OBJ_WORDS, max_size=60).map(lambda words: " ".join(words).encode())))
def test_fuzz_obj_checker(tmp_path, data):
    """The same for the OBJ checker."""
    path = _scratch(tmp_path, ".obj")
    path.write_bytes(data)
    meshcheck.reset_cache()
    try:
        meshcheck.check_mesh_file(path, "obj")
    except meshcheck.MeshError as error:
        one_line(error)


@pytest.mark.parametrize("kind,data", [
    ("ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
    ("obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
])
def test_mesh_checker_control(tmp_path, kind, data):
    """Positive control: a valid triangle passes (the fuzz is not refusing everything)."""
    path = tmp_path / f"tri.{kind}"
    path.write_bytes(data)
    meshcheck.reset_cache()
    meshcheck.check_mesh_file(path, kind)
