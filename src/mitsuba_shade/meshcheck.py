"""Validation of the mesh files a scene refers to, before Mitsuba reads them.

Mitsuba's PLY and OBJ loaders trust their input: a face index beyond the
vertex count crashes the process (a segmentation fault, not an exception),
and a file of random bytes fails with a decoding error that does not name the
file. :func:`check_scene_meshes` reads the scene XML itself, finds every
``ply`` and ``obj`` shape, and checks each mesh file (and each ``measured``
BSDF's RGL file, with :func:`mitsuba_shade.rgl.read`: one line naming the
file and the field):

* it exists, is a regular file and is readable;
* it parses: a PLY header (``ascii``, ``binary_little_endian`` or
  ``binary_big_endian``) with ``vertex`` and ``face`` elements, and as much
  data as the header announces (no truncation); an OBJ as text with numeric
  ``v``/``vt``/``vn`` lines and ``f`` lines of vertex references;
* every face index refers to an existing vertex (OBJ: 1-based, and the same
  for texture and normal indices; relative (negative) OBJ indices are refused
  with a message, since Mitsuba's OBJ loader misreads them as huge indices);
* no vertex position is NaN or infinite.

A defect raises :class:`mitsuba_shade.io.InputError` with one line naming the
scene, the mesh file and the defect.

How the scene XML is read (the subset of Mitsuba's rules that locates files):
``$name`` in attribute values is replaced by the define (``defines``) of that name,
else by the scene's ``<default name=... value=...>``; ``<include
filename=...>`` files are read the same way (relative to the including file);
relative mesh paths are looked up in the folders of ``<path value=...>``
elements, then in the scene file's folder, as Mitsuba's file resolver does.
A scene that is not well-formed XML, or a mesh path that still contains an
unresolved ``$name``, is left to Mitsuba's own (clear) error.
"""

from __future__ import annotations

import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mitsuba_shade import rgl
from mitsuba_shade.errors import InputError, MeshError  # noqa: F401 (raised here; importable from here)

#: Mesh shape types whose files are checked, and the checker of each.
MESH_TYPES = ("ply", "obj")

#: BSDF types whose data files are checked too (RGL ``.bsdf`` files, by :func:`mitsuba_shade.rgl.read`):
#: Mitsuba's ``measured`` reader trusts field sizes, and a wrong one crashes or misreads.
MEASURED_TYPES = ("measured",)

#: PLY scalar types and their NumPy codes (both spellings of the PLY spec).
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
#: Upper bound on the header's size: a PLY header is a few hundred bytes; a
#: file without ``end_header`` in its first 64 KiB is not a PLY file.
_PLY_MAX_HEADER = 1 << 16
SCENE_PARAMETER = re.compile(r"\$(\w+)")


# --- the scene XML --------------------------------------------------------------

def substitute(text: str, values: dict) -> str:
    """``text`` with each ``$name`` of a scene file replaced by ``values[name]`` (unknown names kept)."""
    return SCENE_PARAMETER.sub(lambda m: str(values.get(m.group(1), m.group(0))), text)


def scene_parameters(root, defines=None) -> dict:
    """The ``$name`` values of a parsed scene file: its ``<default>`` elements, overridden by ``defines``."""
    values = {d.get("name"): d.get("value") for d in root.iter("default") if d.get("name")}
    values.update({k: str(v) for k, v in (defines or {}).items()})
    return values


def scene_mesh_files(path, defines=None) -> list[tuple[str, Path]]:
    """The ``(type, file)`` of every ply/obj shape and ``measured`` BSDF of the scene at ``path`` (resolved, maybe missing).

    Returns an empty list for a scene that is not well-formed XML (Mitsuba reports that itself).
    """
    path = Path(path)
    defines = {k: str(v) for k, v in (defines or {}).items()}
    found: list[tuple[str, Path]] = []
    _collect(path, defines, {}, [], found, depth=0)
    return found


def scene_input_files(path, defines=None) -> list[Path]:
    """Every file the scene at ``path`` reads: itself, its ``<include>`` files and each ``filename`` property.

    ``filename`` properties of any element count (mesh shapes, bitmap textures,
    MERL tables, spectra, environment maps), resolved as meshes are; one whose
    value still holds an unresolved ``$name`` is left out. In order of first
    appearance, without repeats; files may be missing.
    """
    path = Path(path)
    defines = {k: str(v) for k, v in (defines or {}).items()}
    files: list[Path] = [path]
    _collect(path, defines, {}, [], [], depth=0, files=files)
    return list(dict.fromkeys(files))


def _collect(path: Path, defines, defaults, search, found, depth, files=None):
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError, UnicodeDecodeError):
        return
    # Defaults first (Mitsuba applies them to the whole file), defines override them.
    for element in root.iter("default"):
        name, value = element.get("name"), element.get("value")
        if name and value is not None:
            defaults.setdefault(name, value)
    values = {**defaults, **defines}
    folders = list(search)
    for element in root.iter("path"):
        value = element.get("value")
        if value:
            folder = Path(substitute(value, values))
            folders.append(folder if folder.is_absolute() else path.parent / folder)
    folders.append(path.parent)
    for element in root.iter():
        if element.tag == "include" and element.get("filename") and depth < 8:
            included = _resolve(substitute(element.get("filename"), values), folders)
            if files is not None:
                files.append(included)
            _collect(included, defines, defaults, folders, found, depth + 1, files)
        elif (files is not None and element.tag == "string" and element.get("name") == "filename"
              and element.get("value") is not None):
            value = substitute(element.get("value"), values)
            if not SCENE_PARAMETER.search(value):
                files.append(_resolve(value, folders))
        if ((element.tag == "shape" and substitute(element.get("type", ""), values) in MESH_TYPES)
                or (element.tag == "bsdf" and substitute(element.get("type", ""), values) in MEASURED_TYPES)):
            kind = substitute(element.get("type"), values)
            for child in element:
                if child.tag == "string" and child.get("name") == "filename" and child.get("value") is not None:
                    value = substitute(child.get("value"), values)
                    if not SCENE_PARAMETER.search(value):
                        found.append((kind, _resolve(value, folders)))


def _resolve(name: str, folders) -> Path:
    candidate = Path(name)
    if candidate.is_absolute():
        return candidate
    for folder in folders:
        if (folder / candidate).exists():
            return folder / candidate
    return folders[-1] / candidate  # not found anywhere: report it relative to the scene's folder


def check_scene_meshes(path, defines=None) -> None:
    """Raise :class:`~mitsuba_shade.io.InputError` if a ply/obj mesh of the scene at ``path`` is unusable.

    See the module docstring for what is checked and how the XML is read.
    """
    for kind, mesh_path in scene_mesh_files(path, defines):
        if kind in MEASURED_TYPES:
            _check_measured_file(path, mesh_path)
            continue
        try:
            check_mesh_file(mesh_path, kind)
        except MeshError as exc:
            raise InputError(f"scene '{path}': mesh file '{mesh_path}' {exc}") from None


def _check_measured_file(scene, path: Path) -> None:
    """An RGL file of a ``measured`` BSDF, through the RGL checker (one line naming the scene, file and field).

    An RGB file in a non-RGB variant (or a spectral one outside a spectral
    variant) is refused too, naming the variant to use, when a variant is active.
    """
    try:
        stat = path.stat()
    except OSError:
        stat = None
    key = ("measured", str(path.resolve()), stat.st_size, stat.st_mtime_ns) if stat else None
    try:
        table = _checked.get(key) if key else None
        if table is None:
            table = rgl.read(path)
            _checked[key] = table
        variant = _active_variant()
        if variant:
            rgl.check_variant(table, variant)
    except rgl.RGLFileError as exc:
        raise InputError(f"scene '{scene}': measured BSDF: {exc}") from None


def _active_variant():
    mi = sys.modules.get("mitsuba")
    try:
        return mi.variant() if mi is not None else None
    except Exception:  # noqa: BLE001  (no variant set yet)
        return None


_checked: dict = {}


def check_mesh_file(path, kind: str | None = None) -> None:
    """Check one mesh file (``kind`` 'ply' or 'obj', default: from the extension); raise :class:`MeshError`.

    A file that passed is remembered (by path, size and modification time), so
    a mesh used by several shapes is read once.
    """
    path = Path(path)
    kind = kind or path.suffix.lower().lstrip(".")
    if not path.exists():
        raise MeshError("does not exist")
    if not path.is_file():
        raise MeshError("is not a regular file")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key in _checked:
        return
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MeshError(f"cannot be read ({exc.strerror or exc})") from None
    if kind == "ply":
        positions = _ply_check(data)
    elif kind == "obj":
        positions = _obj_check(data)
    else:
        raise MeshError(f"has an unknown mesh type '{kind}' (expected ply or obj)")
    if positions.size and not np.all(np.isfinite(positions)):
        bad = int((~np.isfinite(positions)).any(axis=1).sum())
        raise MeshError(f"has {bad} vertices with NaN or Inf coordinates; fix or remove them")
    _checked[key] = True


# --- PLY --------------------------------------------------------------------------

def _ply_header(data: bytes):
    if not data.startswith(b"ply"):
        raise MeshError("is not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header", 0, _PLY_MAX_HEADER)
    if end < 0:
        raise MeshError("is not a valid PLY file (no 'end_header' line)")
    body_start = data.find(b"\n", end)
    if body_start < 0:
        raise MeshError("is truncated after its header")
    try:
        lines = data[:end].decode("ascii").replace("\r", "").split("\n")
    except UnicodeDecodeError:
        raise MeshError("is not a valid PLY file (its header is not ASCII text)") from None
    fmt, elements = None, []
    for number, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) < 2 or words[1] not in _PLY_FORMATS:
                raise MeshError(f"has an unknown PLY format on header line {number}: '{line.strip()}'")
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise MeshError(f"has a malformed PLY element on header line {number}: '{line.strip()}'")
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                raise MeshError(f"has a PLY property before any element on header line {number}")
            if len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES and words[3] in _PLY_TYPES:
                if _PLY_TYPES[words[2]][0] == "f":
                    raise MeshError(f"has a PLY list with a non-integer length type on header line {number}: "
                                    f"'{line.strip()}' (allowed: an integer type such as uchar)")
                elements[-1][2].append((words[4], (_PLY_TYPES[words[2]], _PLY_TYPES[words[3]])))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise MeshError(f"has a malformed PLY property on header line {number}: '{line.strip()}'")
        else:
            raise MeshError(f"has an unknown PLY header line {number}: '{line.strip()}'")
    if fmt is None:
        raise MeshError("is not a valid PLY file (no 'format' line)")
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise MeshError("has no 'vertex' element")
    vertex_props = [p[0] for p in elements[names.index("vertex")][2]]
    if not {"x", "y", "z"} <= set(vertex_props):
        raise MeshError("has vertices without x, y, z properties")
    return fmt, elements, body_start + 1


def _ply_check(data: bytes) -> np.ndarray:
    """Parse a PLY file's header and data; return the vertex positions (k, 3); raise MeshError."""
    fmt, elements, offset = _ply_header(data)
    if fmt == "ascii":
        return _ply_ascii(data[offset:], elements)
    order = _PLY_FORMATS[fmt]
    positions, vertex_count, faces = np.zeros((0, 3)), 0, []
    for name, count, props in elements:
        if not any(isinstance(p[1], tuple) for p in props):  # fixed-size records: one NumPy view
            dtype = np.dtype([(pname, order + code) for pname, code in props])
            size = dtype.itemsize * count
            if offset + size > len(data):
                raise MeshError(f"is truncated: its '{name}' element needs {size} bytes, "
                                f"{max(len(data) - offset, 0)} remain")
            records = np.frombuffer(data, dtype, count, offset)
            offset += size
            if name == "vertex":
                positions = np.stack([records[c].astype(np.float64) for c in "xyz"], axis=-1)
                vertex_count = count
            continue
        indices, offset = _ply_binary_lists(data, offset, name, count, props, order)
        if name == "face":
            faces = indices
    _check_ply_faces(faces, vertex_count)
    return positions


def _ply_binary_lists(data, offset, name, count, props, order):
    """Records with list properties. Fast path: every list of the element has the length of the first."""
    indices = []
    if count == 0:
        return indices, offset
    # Try the common layout (all lists of one length, e.g. triangles) as one fixed dtype.
    fields, probe = [], offset
    try:
        for pname, code in props:
            if isinstance(code, tuple):
                length = _list_length(data, order + code[0], probe, name)
                if probe + length * np.dtype(code[1]).itemsize > len(data):
                    raise ValueError("past the end")
                fields.append((pname + "#n", order + code[0]))
                if length:
                    fields.append((pname, order + code[1], (length,)))
                probe += np.dtype(code[0]).itemsize + length * np.dtype(code[1]).itemsize
            else:
                fields.append((pname, order + code))
                probe += np.dtype(code).itemsize
    except MeshError:
        raise
    except ValueError:
        raise MeshError(f"is truncated in its '{name}' element") from None
    dtype = np.dtype(fields)
    if offset + dtype.itemsize * count <= len(data):
        records = np.frombuffer(data, dtype, count, offset)
        uniform = all(np.all(records[f[0]] == records[f[0]][0]) for f in fields if f[0].endswith("#n"))
        if uniform:
            for pname, code in props:
                if isinstance(code, tuple) and pname in ("vertex_indices", "vertex_index"):
                    indices = [records[pname].reshape(count, -1)] if pname in records.dtype.names else []
            return indices, offset + dtype.itemsize * count
    # Mixed list lengths (polygons of several sizes): walk the records.
    chunks = []
    for _ in range(count):
        for pname, code in props:
            if isinstance(code, tuple):
                count_size, item_size = np.dtype(code[0]).itemsize, np.dtype(code[1]).itemsize
                if offset + count_size > len(data):
                    raise MeshError(f"is truncated in its '{name}' element")
                length = _list_length(data, order + code[0], offset, name)
                offset += count_size
                if offset + length * item_size > len(data):
                    raise MeshError(f"is truncated in its '{name}' element")
                values = np.frombuffer(data, order + code[1], length, offset)
                offset += length * item_size
                if pname in ("vertex_indices", "vertex_index"):
                    chunks.append(values)
            else:
                offset += np.dtype(code).itemsize
                if offset > len(data):
                    raise MeshError(f"is truncated in its '{name}' element")
    return ([np.concatenate(chunks)] if chunks else []), offset


def _list_length(data, code, offset, name) -> int:
    """The length of one PLY list at ``offset`` (ValueError past the end; MeshError if negative)."""
    length = int(np.frombuffer(data, code, 1, offset)[0])
    if length < 0:
        raise MeshError(f"has a negative list length ({length}) in its '{name}' element")
    return length


def _check_ply_faces(faces, vertex_count):
    for block in faces:
        block = np.asarray(block).ravel()
        if block.size == 0:
            continue
        if not np.all(np.isfinite(block)):  # float index types: NaN cannot be compared with the bound
            raise MeshError("has a NaN or infinite face index")
        low, high = int(block.min()), int(block.max())
        if low < 0 or high >= vertex_count:
            bad = low if low < 0 else high
            raise MeshError(f"has face index {bad} outside its {vertex_count} vertices (allowed: 0 to "
                            f"{vertex_count - 1})")


def _ply_ascii(body: bytes, elements) -> np.ndarray:
    try:
        lines = body.decode("ascii").split("\n")
    except UnicodeDecodeError:
        raise MeshError("is not a valid ASCII PLY file (its data is not text)") from None
    lines = [line for line in lines if line.strip()]
    row, positions, vertex_count, faces = 0, np.zeros((0, 3)), 0, []
    for name, count, props in elements:
        if row + count > len(lines):
            raise MeshError(f"is truncated: its '{name}' element announces {count} lines, "
                            f"{len(lines) - row} remain")
        block = lines[row:row + count]
        row += count
        if name == "vertex":
            columns = [p[0] for p in props]
            try:
                table = np.array([[float(v) for v in line.split()[:len(columns)]] for line in block], np.float64)
            except ValueError:
                raise MeshError("has a vertex line that is not numbers") from None
            if count and table.shape != (count, len(columns)):
                raise MeshError("has vertex lines with too few values")
            positions = table[:, [columns.index(c) for c in "xyz"]] if count else np.zeros((0, 3))
            vertex_count = count
        elif name == "face":
            indices = []
            for line in block:
                try:
                    values = [int(v) for v in line.split()]
                except ValueError:
                    raise MeshError("has a face line that is not integers") from None
                if not values or values[0] < 0:
                    raise MeshError("has a face line without a vertex count (or a negative one)")
                if len(values) < values[0] + 1:
                    raise MeshError("has a face line with fewer indices than it announces")
                indices.extend(values[1:values[0] + 1])
            faces = [np.array(indices, np.int64)]
    _check_ply_faces(faces, vertex_count)
    return positions


# --- OBJ --------------------------------------------------------------------------

def _obj_check(data: bytes) -> np.ndarray:
    """Parse an OBJ file's v/vt/vn/f lines; return the vertex positions (k, 3); raise MeshError."""
    if b"\0" in data:
        raise MeshError("is not a text OBJ file (it contains NUL bytes)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise MeshError("is not a text OBJ file (not UTF-8)") from None
    positions = []
    counts = {"v": 0, "vt": 0, "vn": 0}
    total = {key: 0 for key in counts}
    for line in text.splitlines():  # first pass: how many of each, for forward references
        head = line.split(None, 1)[0] if line.strip() else ""
        if head in total:
            total[head] += 1
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        head = words[0]
        if head in counts:
            try:
                values = [float(v) for v in words[1:]]
            except ValueError:
                raise MeshError(f"line {number}: '{head}' needs numbers, got '{line.strip()[:60]}'") from None
            if head == "v":
                if len(values) < 3:
                    raise MeshError(f"line {number}: a vertex needs 3 coordinates")
                positions.append(values[:3])
            counts[head] += 1
        elif head == "f":
            if len(words) < 4:
                raise MeshError(f"line {number}: a face needs at least 3 vertices")
            for ref in words[1:]:
                for slot, key in zip(ref.split("/"), ("v", "vt", "vn")):
                    if slot == "" and key != "v":
                        continue
                    try:
                        index = int(slot)
                    except ValueError:
                        raise MeshError(f"line {number}: face reference '{ref}' is not an index") from None
                    if index < 0:
                        raise MeshError(f"line {number}: face index {index} ({key}) is relative (negative), "
                                        "which Mitsuba's OBJ loader does not read; write 1-based indices")
                    if not 1 <= index <= total[key]:
                        raise MeshError(f"line {number}: face index {index} ({key}) outside its "
                                        f"{total[key]} entries (allowed: 1 to {total[key]})")
    return np.array(positions, np.float64).reshape(-1, 3)


def reset_cache() -> None:
    """Forget which files passed (for tests that rewrite a file in place)."""
    _checked.clear()


__all__ = ["MESH_TYPES", "MeshError", "check_mesh_file", "check_scene_meshes", "reset_cache", "scene_mesh_files"]
