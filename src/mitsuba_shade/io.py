"""Scene loading, image writing and the output policy shared by every command.

Policy: an existing output file is never overwritten unless ``force`` is
given, and the check happens *before* any rendering, so a refused run costs
nothing and loses nothing. Images are never written with NaN or Inf pixels.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.meshcheck import check_scene_meshes

#: Output formats by extension: EXR keeps linear float data, PNG is sRGB 8-bit.
IMAGE_EXTENSIONS = (".exr", ".png")


class InputError(ValueError):
    """A user-supplied file, value or path cannot be used; the message says why."""


def parse_defines(items) -> dict[str, str]:
    """``["name=value", ...]`` (the ``-D`` option) -> ``{name: value}``."""
    defines = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name or not name.replace("_", "a").isalnum() or name[0].isdigit():
            raise InputError(f"-D expects name=value with a parameter name, got '{item}'")
        defines[name] = value
    return defines


def parse_resolution(text: str) -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)`` with both positive."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--resolution expects WxH (e.g. 640x480), got '{text}'") from None
    if width <= 0 or height <= 0 or width > 65536 or height > 65536:
        raise InputError(f"--resolution must be between 1x1 and 65536x65536, got '{text}'")
    return width, height


def load_scene(path, defines=None):
    """Load a Mitsuba XML scene, filling ``$name`` defaults from ``defines``.

    Raises :class:`InputError` naming the file for a missing, unreadable or
    malformed scene (Mitsuba's own message is kept).
    """
    check_scene_meshes(path, defines)  # before Mitsuba: its PLY/OBJ loaders crash on bad indices
    path = Path(path)
    if not path.is_file():
        raise InputError(f"scene file '{path}' does not exist")
    try:
        return mi.load_file(str(path), **(defines or {}))
    except Exception as exc:  # Mitsuba raises RuntimeError/ValueError with parser details
        raise InputError(f"could not load scene '{path}': {mitsuba_error_message(exc)}") from exc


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
    """Validate an output path before any work: known extension, no clobbering."""
    path = Path(path)
    if path.suffix.lower() not in extensions:
        raise InputError(f"output '{path}' must end in one of {', '.join(extensions)}")
    if path.exists() and not force:
        raise InputError(f"output '{path}' exists; pass --force to overwrite it")
    if path.exists() and path.is_dir():
        raise InputError(f"output '{path}' is a directory")
    return path


def to_numpy_image(image) -> np.ndarray:
    """A Mitsuba/Dr.Jit image tensor or array as an ``(h, w, c) float32`` array."""
    array = np.asarray(image, dtype=np.float32)
    if array.ndim == 2:
        array = array[..., None]
    return array


def write_image(path, image) -> Path:
    """Write a linear float image: EXR as is, PNG converted to sRGB 8-bit.

    Parameters
    ----------
    path : str or Path, ending in .exr or .png
    image : (h, w, c) float array or Mitsuba tensor, linear radiance

    Refuses (``InputError``) an image with NaN or Inf pixels instead of writing it.
    The file is written to a temporary name first and renamed, so an
    interrupted write never leaves a truncated file in place of an old one.
    """
    path = Path(path)
    array = to_numpy_image(image)
    bad = ~np.isfinite(array)
    if bad.any():
        raise InputError(f"refusing to write '{path}': {int(bad.any(axis=-1).sum())} pixels are NaN or Inf")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    bitmap = mi.Bitmap(array)
    if path.suffix.lower() == ".png":
        bitmap = bitmap.convert(mi.Bitmap.PixelFormat.RGB if array.shape[-1] >= 3 else mi.Bitmap.PixelFormat.Y,
                                mi.Struct.Type.UInt8, srgb_gamma=True)
    bitmap.write(str(tmp))
    os.replace(tmp, path)
    return path


def read_image(path) -> np.ndarray:
    """Read an EXR/PNG written by :func:`write_image` as linear ``(h, w, c) float32``."""
    bitmap = mi.Bitmap(str(path))
    bitmap = bitmap.convert(component_format=mi.Struct.Type.Float32, srgb_gamma=False)
    return to_numpy_image(bitmap)


def render(scene, spp=None, seed: int = 0, max_samples_per_pass: int = 1 << 22, progress=None):
    """Path-trace ``scene`` with its own integrator, in passes for progress and memory.

    Parameters
    ----------
    scene : mi.Scene
    spp : int, optional. Samples per pixel; default: the sensor's sampler count.
    seed : int. Seed of the first pass; pass ``i`` uses ``seed + i * 7919``.
    max_samples_per_pass : int. Pass size bound (pixels x spp), bounding memory.
    progress : callable(done_spp, total_spp), optional

    Returns
    -------
    (h, w, c) float32 numpy array, the average of the passes.
    """
    sensor = scene.sensors()[0]
    if spp is None:
        spp = sensor.sampler().sample_count()
    if spp < 1:
        raise InputError(f"spp must be >= 1, got {spp}")
    width, height = sensor.film().crop_size()
    per_pass = max(1, min(spp, max_samples_per_pass // max(1, width * height)))
    passes = [per_pass] * (spp // per_pass) + ([spp % per_pass] if spp % per_pass else [])
    total = None
    done = 0
    for i, n in enumerate(passes):
        image = to_numpy_image(mi.render(scene, spp=n, seed=(seed + i * 7919) % (1 << 32)))
        total = image * n if total is None else total + image * n
        done += n
        if progress is not None:
            progress(done, spp)
    return total / spp
