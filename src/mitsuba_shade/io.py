"""Scene loading, image writing and the output policy shared by every command.

Policy:

* :func:`check_output` runs *before* any rendering: a known extension, no
  existing file unless ``force`` is given, and a folder that exists (or can be
  created) and is writable. A refused run costs nothing and loses nothing.
* Every file is written through :func:`atomic_output`: to a uniquely named
  temporary file in the target folder, then published in one step. Without
  ``force`` the publication refuses a target that appeared meanwhile (another
  process writing the same path), so two concurrent writers never corrupt a
  file and never overwrite each other; with ``force`` the last one wins whole.
  The temporary file is removed on any exit, Ctrl-C included.
* Images are never written with NaN or Inf pixels.
* :func:`render` estimates its memory before it starts and refuses a render
  that would not fit (:func:`check_render_memory`).
* A command's default output (no output path given) goes under ``out/`` in the working
  folder (``mitsuba_shade.commands._common.default_output_path``), never into
  the folder of an input: a scene in a source tree or a share stays as it was.
* Ctrl-C is a :class:`KeyboardInterrupt`, but when it arrives inside a Dr.Jit
  operation (``mi.render`` runs as a ``drjit.custom`` op) Dr.Jit re-raises it
  as a ``RuntimeError`` whose ``__cause__`` is the interrupt.
  :func:`interrupt_of` finds it; every broad ``except`` lets it through.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import tone
from mitsuba_shade.errors import InputError, OptionError
from mitsuba_shade.meshcheck import (SCENE_PARAMETER, check_scene_meshes, scene_input_files, scene_parameters,
                                     substitute)

#: How a library message asks for ``force`` (``OptionError`` mentions; the command line writes its flag).
FORCE = {"force": "force=True"}
#: Output formats by extension: EXR keeps linear float data, PNG is 8-bit through a view transform (tone.py).
IMAGE_EXTENSIONS = (".exr", ".png")


#: How deep :func:`interrupt_of` follows ``__cause__`` / ``__context__`` (a cycle guard too).
_CHAIN_LIMIT = 32
#: Dr.Jit's wording when it wraps an exception raised inside one of its operations.
_WRAPPED_INTERRUPT = re.compile(r"\bKeyboardInterrupt\b")


def interrupt_of(exc: BaseException | None) -> BaseException | None:
    """The Ctrl-C behind ``exc``: ``exc`` itself, a :class:`KeyboardInterrupt` in its chain, or ``None``.

    Dr.Jit re-raises an exception from inside its operations (``drjit.custom``,
    which ``mi.render`` uses, symbolic loops and calls) as ``RuntimeError:
    drjit.custom(...): error while performing a custom differentiable operation.
    (see above)``, with the original as ``__cause__``; where the chain is lost
    the message still names ``KeyboardInterrupt``. Both count as an interrupt.
    """
    seen = set()
    while exc is not None and id(exc) not in seen and len(seen) < _CHAIN_LIMIT:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return exc
        if isinstance(exc, RuntimeError) and _WRAPPED_INTERRUPT.search(str(exc)):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


def reraise_interrupt(exc: BaseException) -> None:
    """In a broad ``except Exception``: raise :class:`KeyboardInterrupt` if ``exc`` wraps one, else return."""
    if interrupt_of(exc) is not None:
        raise KeyboardInterrupt from exc


def file_digest(path) -> str | None:
    """The SHA-256 (hex) of a file's content, or ``None`` if it is missing or unreadable."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return None
    return digest.hexdigest()


def scene_file_hashes(path, defines=None) -> dict[str, str | None]:
    """``{file: SHA-256}`` of a scene file and every file it references, for telling an edit apart.

    The files are those of :func:`mitsuba_shade.meshcheck.scene_input_files`:
    the scene, its ``<include>`` files (recursively) and every ``filename``
    property (meshes, textures, MERL tables, spectra), with ``$name`` filled
    from ``defines``. Keys are resolved absolute paths; a missing file hashes
    to ``None``.
    """
    return {str(Path(p).resolve()): file_digest(p) for p in scene_input_files(path, defines)}


def parse_defines(items) -> dict[str, str]:
    """``["name=value", ...]`` (the scene's ``$name`` values) -> ``{name: value}``.

    A bad item raises :class:`OptionError` (option ``defines``).
    """
    defines = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name or not name.replace("_", "a").isalnum() or name[0].isdigit():
            raise OptionError("defines", f"expects name=value with a parameter name, got '{item}'")
        defines[name] = value
    return defines


def parse_resolution(text: str) -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)`` with both positive; else :class:`OptionError` (option ``resolution``)."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise OptionError("resolution", f"expects WxH (e.g. 640x480), got '{text}'") from None
    if width <= 0 or height <= 0 or width > 65536 or height > 65536:
        raise OptionError("resolution", f"must be between 1x1 and 65536x65536, got '{text}'")
    return width, height


def load_scene(path, defines=None):
    """Load a Mitsuba XML scene, filling ``$name`` defaults from ``defines``.

    Raises :class:`InputError` naming the file for a missing, unreadable or
    malformed scene (Mitsuba's own message is kept).
    """
    path = check_scene_path(path)
    check_scene_meshes(path, defines)  # before Mitsuba: its PLY/OBJ loaders crash on bad indices
    check_film_xml(path, defines)
    try:
        scene = mi.load_file(str(path), **(defines or {}))
    except Exception as exc:  # Mitsuba raises RuntimeError/ValueError with parser details
        reraise_interrupt(exc)  # Ctrl-C while a plugin's constructor ran
        raise InputError(f"could not load scene '{path}': {mitsuba_error_message(exc)}") from exc
    check_film(scene, path, defines)
    return scene


def check_scene_path(path) -> Path:
    """Refuse a scene path that is missing, a directory, or not a regular file (a device, a FIFO)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"scene '{path}' is a directory; give the path of a Mitsuba XML scene file")
    if not path.exists():
        raise InputError(f"scene file '{path}' does not exist")
    if not path.is_file():
        raise InputError(f"scene '{path}' is not a regular file; give the path of a Mitsuba XML scene file")
    return path


def check_film_xml(path, defines=None) -> None:
    """Refuse a film ``width``/``height`` below 1 in the scene file, before Mitsuba loads it.

    Mitsuba accepts a zero width and then fails deep inside (a perspective
    sensor's field of view check, or a Dr.Jit size mismatch at render time),
    naming neither the film nor the define (``defines``) that set it. Only the file's
    own ``<film>`` elements are read (with ``$name`` filled from ``<default>``
    and ``defines``); anything else is left to Mitsuba and :func:`check_film`.
    """
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return  # Mitsuba's loader reports it, with line and column
    values = scene_parameters(root, defines)
    for film in root.iter("film"):
        for child in film:
            name, raw = child.get("name"), child.get("value", "")
            if child.tag != "integer" or name not in ("width", "height"):
                continue
            used = SCENE_PARAMETER.findall(raw)
            try:
                value = int(substitute(raw, values))
            except ValueError:
                continue
            if value < 1:
                origin = ", ".join(f"{{defines}} {v}={values[v]}" if v in (defines or {}) else f"${v} = {values.get(v)}"
                                   for v in used)
                raise OptionError(None, f"scene '{path}': the film's '{name}' is {value}"
                                  + (f" (set by {origin})" if origin else "") + "; it must be at least 1 pixel",
                                  mentions=("defines",))


def check_film(scene, path, defines=None) -> None:
    """Refuse a scene whose film has no pixels (Mitsuba accepts ``width = 0`` and fails at render).

    The message names the film parameter and, when a define (``defines``) set it, that value.
    """
    for sensor in scene.sensors():
        width, height = (int(v) for v in sensor.film().size())
        for name, value in (("width", width), ("height", height)):
            if value < 1:
                culprits = [f"{{defines}} {k}={v}" for k, v in (defines or {}).items() if _same_number(v, value)]
                hint = f" (set by {' or '.join(culprits)})" if culprits else ""
                raise OptionError(None, f"scene '{path}': the film's '{name}' is {value}{hint}; "
                                  "it must be at least 1 pixel", mentions=("defines",))


def _same_number(text, value) -> bool:
    try:
        return float(text) == value
    except ValueError:
        return False


def mitsuba_error_message(exc: BaseException) -> str:
    """Mitsuba's loader error in one line: where (line, col) and the plugin's own message.

    When a Python plugin's constructor raises, Mitsuba's parser embeds the whole
    Python traceback in its message; a user needs only the location and the
    last line (``ParameterError: phong: parameter 'exponent' ...``).
    """
    text = str(exc).strip()
    where = re.search(r"\(line \d+, col \d+\)", text)
    if "Traceback (most recent call last):" in text:
        last = text.splitlines()[-1]
        message = last.split(": ", 1)[1] if re.match(r"^\w+(Error|Exception): ", last) else last
    else:
        message = re.sub(r"^\[[\w.]+:\d+\] ", "", " ".join(line.strip() for line in text.splitlines()))
    return f"{where.group(0)} {message}" if where and where.group(0) not in message else message


def set_film_size(scene, resolution) -> None:
    """Change the resolution of the scene's first sensor's film in place."""
    params = mi.traverse(scene)
    key = next((k for k in params.keys() if k.endswith("film.size")), None)
    if key is None:
        raise InputError("the scene has no sensor with a film whose size can be set")
    params[key] = mi.ScalarVector2u(*resolution)
    params.update()


def check_output(path, force: bool = False, extensions=IMAGE_EXTENSIONS) -> Path:
    """Validate an output path before any work.

    Refuses (:class:`InputError`, naming the path and the fix) an unknown
    extension, a directory, an existing file without ``force``, and a target
    folder that cannot be written: one under a regular file, or one without
    write permission (tested by creating and removing a temporary file there, so
    read-only mounts and ``/sys`` are caught too).
    """
    path = Path(path)
    if path.suffix.lower() not in extensions:
        raise InputError(f"output '{path}' must end in one of {', '.join(extensions)}")
    if path.is_dir():
        raise InputError(f"output '{path}' is a directory; give a file name inside it")
    if path.exists() and not force:
        raise OptionError(None, f"output '{path}' exists; pass {{force}} to overwrite it", FORCE)
    check_output_folder(path.parent, f"output '{path}'")
    return path


def check_output_folder(folder, label: str | None = None) -> Path:
    """Refuse a folder that neither exists as a writable folder nor can be created as one."""
    folder = Path(folder)
    label = label or f"output folder '{folder}'"
    existing = folder
    while not existing.exists() and not existing.is_symlink() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{label}: '{existing}' is not a folder (it is a file); choose another output path")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".mitsuba-shade-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{label}: cannot write in '{existing}' ({exc.strerror or exc}); "
                         "choose a writable folder") from None
    return folder


def current_umask() -> int:
    """The process's umask (read without changing it for longer than a call)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path, force: bool = False):
    """Context manager: yields a temporary path beside ``path``; publishes it on success.

    The temporary name is unique (``tempfile.mkstemp`` in the target folder,
    ``.NAME.XXXXXXXX.tmp.EXT``, so writers that pick the format by extension
    still see ``.EXT``) and never a user's file. On success it becomes ``path``
    atomically: without ``force`` by a hard link, which fails if ``path`` has
    appeared meanwhile (then :class:`InputError`, and the existing file is
    untouched); with ``force`` by ``os.replace``. On any exit the temporary
    file is removed.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    except OSError as exc:
        raise InputError(f"cannot write '{path}': {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(name)
    try:
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp creates 0600; outputs get the usual permissions
        yield tmp
        publish(tmp, path, force)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def publish(tmp: Path, path: Path, force: bool) -> None:
    """Give the finished file ``tmp`` the name ``path`` in one step (see :func:`atomic_output`).

    Without ``force`` an existing ``path`` is kept and :class:`InputError` raised.
    """
    if force:
        os.replace(tmp, path)
        return
    exists = OptionError(None, f"output '{path}' was created by another process while this one worked; "
                         "it was kept: pass {force} to overwrite it", FORCE)
    try:
        os.link(tmp, path)  # atomic, and fails if path exists
    except FileExistsError:
        raise exists from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        # A file system without hard links: claim the name exclusively, then replace the claim.
        try:
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
        except FileExistsError:
            raise exists from None
        os.replace(tmp, path)


def json_text(value, indent: int | None = 1) -> str:
    """``value`` as strict JSON text (with a final newline): every non-finite number becomes ``null``.

    Python's ``json.dumps`` writes NaN and Infinity as the bare words ``NaN``
    and ``Infinity``, which no strict JSON parser reads (RFC 8259 has no such
    numbers). Every JSON file the commands write goes through here, so an
    undefined number (a metric of a reference that is 0 everywhere) is
    ``null``. NumPy scalars and arrays are written as numbers and lists.
    """
    return json.dumps(_json_safe(value), indent=indent, allow_nan=False) + "\n"


def _json_safe(value):
    if isinstance(value, dict):
        return {_json_key(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_key(key):
    key = key.item() if isinstance(key, np.generic) else key
    return str(key) if isinstance(key, float) and not math.isfinite(key) else key


def to_numpy_image(image) -> np.ndarray:
    """A Mitsuba/Dr.Jit image tensor or array as an ``(h, w, c) float32`` array."""
    array = np.asarray(image, dtype=np.float32)
    if array.ndim == 2:
        array = array[..., None]
    return array


def write_image(path, image, force: bool = False, view=None) -> Path:
    """Write a linear float image: EXR as is, PNG through a view transform to 8 bits.

    Parameters
    ----------
    path : str or Path, ending in .exr or .png
    image : (h, w, c) float array or Mitsuba tensor, linear radiance
    force : bool. Replace an existing ``path``; without it an existing file
        (even one created by another process during this call) is kept and
        :class:`InputError` raised.
    view : :class:`mitsuba_shade.tone.ViewTransform` or None. The PNG's view
        transform (OpenColorIO), recorded in the PNG's ``view_transform`` text
        chunk; ``None``: Mitsuba's plain sRGB encoding, recorded as such. An EXR
        ignores it: EXRs stay linear.

    Refuses (``InputError``) an image with NaN or Inf pixels instead of writing it.
    Written through :func:`atomic_output`: an interrupted or concurrent write
    never leaves a truncated file, nor a temporary file, behind.
    """
    path = Path(path)
    array = to_numpy_image(image)
    bad = ~np.isfinite(array)
    if bad.any():
        raise InputError(f"refusing to write '{path}': {int(bad.any(axis=-1).sum())} pixels are NaN or Inf")
    if path.suffix.lower() == ".png":
        bitmap = tone.png_bitmap(array, view)
    else:
        bitmap = mi.Bitmap(array)
    with atomic_output(path, force) as tmp:
        bitmap.write(str(tmp))
    return path


def read_image(path) -> np.ndarray:
    """Read an EXR (linear) or PNG (sRGB-decoded; a tone-mapped PNG is not linear data) as ``(h, w, c) float32``."""
    bitmap = mi.Bitmap(str(path))
    bitmap = bitmap.convert(component_format=mi.Struct.Type.Float32, srgb_gamma=False)
    return to_numpy_image(bitmap)


#: Environment variable overriding :func:`memory_budget` (bytes, or with a K/M/G/T suffix).
MEMORY_BUDGET_ENV = "MITSUBA_SHADE_MEMORY_BUDGET"
#: Default budget: this fraction of the machine's physical memory.
MEMORY_BUDGET_FRACTION = 0.5
#: Bytes per film pixel and channel: Mitsuba's image block (float32), the developed
#: tensor, and this module's float32 copy and running sum.
FILM_BYTES_PER_PIXEL_CHANNEL = 4 * 4
#: Bytes of integrator state per sample of one pass. Measured on llvm_ad_rgb with the
#: path integrator: about 8 (the loop runs as one kernel); wavefront execution and
#: AD integrators hold more, so the estimate is deliberately generous.
BYTES_PER_SAMPLE = 64
#: Dr.Jit's largest array (entries).
JIT_MAX_ENTRIES = 1 << 32


def memory_budget() -> int:
    """Bytes a render may use: ``$MITSUBA_SHADE_MEMORY_BUDGET``, else half the physical memory."""
    text = os.environ.get(MEMORY_BUDGET_ENV, "").strip()
    if text:
        match = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([kmgt]?)i?b?", text.lower())
        if not match:
            raise InputError(f"{MEMORY_BUDGET_ENV}='{text}' is not a size; use bytes or e.g. 16G")
        return int(float(match.group(1)) * 1024 ** "_kmgt".index(match.group(2) or "_"))
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        physical = 16 << 30  # unknown (non-POSIX): assume a 16 GiB machine
    return int(physical * MEMORY_BUDGET_FRACTION)


def format_bytes(n: float) -> str:
    """``n`` bytes for a message, in binary units: ``1.5 GiB``, ``128 MiB``."""
    return f"{n / 2**30:,.1f} GiB" if n >= 2**30 else f"{n / 2**20:,.0f} MiB"


def render_memory(width: int, height: int, spp_per_pass: int, channels: int = 5) -> int:
    """Conservative bytes of one render pass: the film and the samples in flight."""
    return width * height * (channels * FILM_BYTES_PER_PIXEL_CHANNEL + spp_per_pass * BYTES_PER_SAMPLE)


def check_render_memory(width: int, height: int, spp_per_pass: int, channels: int = 5, budget=None) -> None:
    """Refuse, before any work, a render that would exceed the memory budget or Dr.Jit's array limit.

    The message gives the estimate, the budget and the fix (a smaller
    resolution, fewer samples per pass, or a larger ``$MITSUBA_SHADE_MEMORY_BUDGET``).
    """
    samples = width * height * spp_per_pass
    fix = "use a smaller {resolution}" + (" or fewer samples per pass" if spp_per_pass > 1 else "")
    need = render_memory(width, height, spp_per_pass, channels)
    budget = memory_budget() if budget is None else budget
    if need > budget:
        raise OptionError(None, f"a {width}x{height} render ({spp_per_pass} spp per pass) needs about "
                          f"{format_bytes(need)}, more than the memory budget of {format_bytes(budget)}; {fix}, or "
                          f"raise the budget with {MEMORY_BUDGET_ENV}=BYTES", mentions=("resolution",))
    if samples >= JIT_MAX_ENTRIES or width * height * channels >= JIT_MAX_ENTRIES:
        raise OptionError(None, f"a {width}x{height} render with {spp_per_pass} spp per pass exceeds Dr.Jit's "
                          f"limit of 2^32 entries per array; {fix}", mentions=("resolution",))


def render_passes(spp: int, per_pass: int):
    """The sample counts of the passes, lazily: ``per_pass`` each, the remainder last."""
    full, rest = divmod(spp, per_pass)
    for _ in range(full):
        yield per_pass
    if rest:
        yield rest


def pass_size(scene, spp=None, max_samples_per_pass: int = 1 << 22) -> tuple[int, int]:
    """``(spp, spp_per_pass)`` that :func:`render` uses for ``scene``; checks its memory first."""
    if not scene.sensors():
        raise InputError("the scene has no sensor to render from; add a <sensor> (e.g. type=\"perspective\")")
    if scene.integrator() is None:
        raise InputError("the scene has no integrator; add one, e.g. <integrator type=\"path\"/>")
    sensor = scene.sensors()[0]
    if spp is None:
        spp = sensor.sampler().sample_count()
    if spp < 1:
        raise InputError(f"spp must be >= 1, got {spp}")
    width, height = (int(v) for v in sensor.film().crop_size())
    per_pass = max(1, min(spp, max_samples_per_pass // max(1, width * height)))
    check_render_memory(width, height, per_pass, int(sensor.film().base_channels_count()) + 2)
    return spp, per_pass


def render(scene, spp=None, seed: int = 0, max_samples_per_pass: int = 1 << 22, progress=None, sensor=None):
    """Path-trace ``scene`` with its own integrator, in passes for progress and memory.

    Parameters
    ----------
    scene : mi.Scene
    spp : int, optional. Samples per pixel; default: the sensor's sampler count.
    seed : int. Seed of the first pass; pass ``i`` uses ``seed + i * 7919``.
    max_samples_per_pass : int. Pass size bound (pixels x spp), bounding memory.
    progress : callable(done_spp, total_spp), optional
    sensor : mi.Sensor, optional. Default: the scene's first; ``denoise.picture_sensor`` for a PNG to denoise.

    Returns
    -------
    (h, w, c) float32 numpy array, the average of the passes.

    Raises :class:`InputError` before rendering when the estimated memory of a
    pass exceeds :func:`memory_budget` (see :func:`check_render_memory`).
    """
    spp, per_pass = pass_size(scene, spp, max_samples_per_pass)
    total = None
    done = 0
    for i, n in enumerate(render_passes(spp, per_pass)):
        image = to_numpy_image(mi.render(scene, sensor=scene.sensors()[0] if sensor is None else sensor, spp=n,
                                         seed=(seed + i * 7919) % (1 << 32)))
        total = image * n if total is None else total + image * n
        done += n
        if progress is not None:
            progress(done, spp)
    return total / spp
