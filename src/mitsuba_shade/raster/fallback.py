"""Classic coefficients for a BSDF that has none: those of its fitted Phong.

The ``classic`` and ``toon`` models need kd, ks and a shininess. A BSDF that
does not give a specular coefficient through the plugin base's
``classic_coefficients()`` protocol (``cooktorrance``: a microfacet lobe has
no ks or exponent) or that is not one of ours (``roughplastic``,
``roughconductor``, ``measured``, ...; a plain ``diffuse`` is exact as kd
alone and is not fitted) gets the coefficients of the ``phong`` BSDF fitted
to it (:func:`mitsuba_shade.fit.fit` with ``model="phong"``), read through
phong's own mapping (kd = diffuse_reflectance, ks = specular_reflectance,
shininess = exponent). A textured kd the plugin reports
(``classic_textures()``) is kept: the fit gives one colour for the whole surface.

The fit runs on first use (a classic or toon frame showing the material),
once per BSDF (cached by its description, so the same material in another
scene is not fitted again), and says so once on stderr. Where the fit cannot
run, the material keeps its defaults (kd 0.5 grey, ks 0) and stderr says that.

A fit takes about a second per BSDF (and importing :mod:`mitsuba_shade.fit`),
which every classic or toon frame of a new process paid again at start-up,
so successful fits are also kept on disk, one small JSON file each under
:func:`cache_folder` (``$XDG_CACHE_HOME/mitsuba-shade/fitted-phong``,
``~/.cache/...`` by default; :data:`CACHE_ENV` moves it, or set empty turns it
off). A file is found again only by the same BSDF (its class, description and
every traversed parameter value, bit for bit) fitted by the same code (the
versions of Mitsuba, Dr.Jit and this package, and the size and modification
time of each of this package's source files): the coefficients read back are
the fit's own float64 values, so the image is the one a fresh fit draws. A
failed fit is not kept, nor the fit of a BSDF whose description or parameter
values are not the same in every process (a description naming an address, a
value NumPy holds as an object); a cache that cannot be read or written is skipped.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
import tempfile
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsuba_shade
from mitsuba_shade.errors import InputError

#: BSDF description -> (kd, ks, shininess) or None (the fit failed), the fits done in this process.
_CACHE: dict = {}

#: Environment variable: the folder of the on-disk fit cache; set but empty, no cache on disk.
CACHE_ENV = "MITSUBA_SHADE_CACHE_DIR"
#: Bumped when the cache file's layout changes.
CACHE_FORMAT = 1


def needs_fit(bsdf, ks) -> bool:
    """Whether a material of ``bsdf`` whose protocol gave specular coefficient ``ks`` (None: none) is fitted."""
    if bsdf is None or ks is not None:
        return False
    return bsdf.class_name() != "SmoothDiffuse"


def _key(bsdf) -> str:
    """The BSDF's class and description (``str``: Mitsuba's own plugins have no ``to_string`` in Python,
    where a Python plugin's ``str`` is its ``to_string``), or its identity in this process where the
    description fails or names an address (it would name another BSDF in another process)."""
    try:
        description = str(bsdf)
    except Exception:  # noqa: BLE001 (a plugin whose to_string fails: cache by identity)
        description = None
    if description is None or re.search(r"0x[0-9a-fA-F]{6,}", description):
        return f"{bsdf.class_name()}@{id(bsdf)}"
    return f"{bsdf.class_name()}:{description}"


def _describe(bsdf) -> str:
    """``id (Class)``, or the class alone: what the stderr note names."""
    try:
        kind = str(bsdf).splitlines()[0].strip().rstrip("[ ") or bsdf.class_name()
    except Exception:  # noqa: BLE001
        kind = bsdf.class_name()
    return f"{bsdf.id()} ({kind})" if bsdf.id() and bsdf.id() != kind else kind


def fitted_coefficients(bsdf):
    """(kd, ks, shininess) of the phong fitted to ``bsdf`` (cached; stderr once), or None where it cannot be fitted."""
    key = _key(bsdf)
    if key in _CACHE:
        return _CACHE[key]
    name = _describe(bsdf)
    stored = _read_cache(bsdf, key)
    if stored is not None:
        coefficients, relative_error = stored
        _note_fitted(name, coefficients, relative_error)
        _CACHE[key] = coefficients
        return coefficients
    from mitsuba_shade import fit  # cycle: fit -> measure.lobes -> raster (shade imports this module)

    try:
        result = fit.fit(bsdf, model="phong")
        values = result.parameters
        coefficients = (np.broadcast_to(np.asarray(values["diffuse_reflectance"], np.float64), (3,)).copy(),
                        np.broadcast_to(np.asarray(values["specular_reflectance"], np.float64), (3,)).copy(),
                        float(values["exponent"]))
        if not all(np.all(np.isfinite(c)) for c in coefficients):
            raise ValueError("the fit gave a non-finite coefficient")
        _note_fitted(name, coefficients, result.relative_error)
        _write_cache(bsdf, key, coefficients, float(result.relative_error))
    except (InputError, ValueError, RuntimeError, TypeError, KeyError) as exc:
        coefficients = None
        print(f"raster: BSDF {name} has no classic coefficients and its phong fit failed ({exc}); the classic "
              "and toon models use kd 0.5 grey, ks 0", file=sys.stderr)
    _CACHE[key] = coefficients
    return coefficients


def _note_fitted(name, coefficients, relative_error) -> None:
    kd, ks, exponent = coefficients
    print(f"raster: BSDF {name} has no classic coefficients; the classic and toon models use its fitted "
          f"phong: kd {np.round(kd, 3).tolist()}, ks {np.round(ks, 3).tolist()}, exponent {exponent:.3g} "
          f"(relative fit error {relative_error:.2g})", file=sys.stderr)


def cache_folder() -> Path | None:
    """The folder of the on-disk fit cache, or None (:data:`CACHE_ENV` set but empty: no cache on disk)."""
    folder = os.environ.get(CACHE_ENV)
    if folder is not None:
        return Path(folder) / "fitted-phong" if folder else None
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mitsuba-shade" / "fitted-phong"


def _code_stamp() -> list:
    """What identifies the code that fits: versions, and each source file's size and modification time."""
    roots = [Path(mitsuba_shade.__file__).parent]
    plugins = sys.modules.get("mitsuba_shade.plugins")
    roots += [Path(p) for p in getattr(plugins, "__path__", [])]
    files = []
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            stat = path.stat()
            files.append([str(path), stat.st_size, stat.st_mtime_ns])
    return [CACHE_FORMAT, mi.__version__, dr.__version__, mitsuba_shade.__version__, files]


def _cache_path(bsdf, key: str) -> Path | None:
    """The cache file of ``bsdf``: named by the hash of its description, parameter values and the code stamp.
    None without a cache folder, for a BSDF keyed by its identity in this process (see :func:`_key`), which
    names nothing in another, or one with a value without stable bytes (see :func:`_value_bytes`)."""
    folder = cache_folder()
    if folder is None or key == f"{bsdf.class_name()}@{id(bsdf)}":
        return None
    digest = hashlib.sha256(json.dumps([key, _code_stamp()]).encode())
    params = mi.traverse(bsdf)
    for name in sorted(params.keys()):  # the values themselves: to_string may round them or leave them out
        value = _value_bytes(params[name])
        if value is None:  # a value without stable bytes would name another file in every process
            return None
        digest.update(name.encode() + value)
    return folder / f"{digest.hexdigest()}.json"


def _value_bytes(value) -> bytes | None:
    """The bytes of a traversed parameter's value that are the same in every process, or None.

    A transform (a texture's ``to_uv``) is its matrix: as an array it is a NumPy object array, whose
    bytes are the object's address, so every process named another file (a scene with a textured
    cooktorrance wrote a new file at every run and never found one).
    """
    matrix = getattr(value, "matrix", None)
    try:
        array = np.ascontiguousarray(np.asarray(matrix if matrix is not None else value))
    except (TypeError, ValueError, RuntimeError):
        return None
    if array.dtype == object:
        return None
    return f"{array.dtype}{array.shape}".encode() + array.tobytes()


def _read_cache(bsdf, key: str):
    """``((kd, ks, shininess), relative error)`` stored for ``bsdf``, or None (no file, another BSDF, unreadable)."""
    try:
        path = _cache_path(bsdf, key)
        if path is None or not path.is_file():
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("key") != key:
            return None
        kd, ks = (np.asarray(data[name], np.float64).reshape(3) for name in ("kd", "ks"))
        shininess, error = float(data["shininess"]), float(data["relative_error"])
    except (OSError, ValueError, TypeError, KeyError, RuntimeError):
        return None
    if not (np.all(np.isfinite(kd)) and np.all(np.isfinite(ks)) and np.isfinite(shininess)):
        return None
    return (kd, ks, shininess), error


def _write_cache(bsdf, key: str, coefficients, relative_error: float) -> None:
    """Keep a successful fit on disk, atomically (a concurrent reader sees the whole file or none)."""
    kd, ks, shininess = coefficients
    try:
        path = _cache_path(bsdf, key)
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"key": key, "kd": kd.tolist(), "ks": ks.tolist(), "shininess": shininess,
                           "relative_error": relative_error})  # floats as repr: they read back bit for bit
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as handle:
                handle.write(text)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except (OSError, RuntimeError, TypeError, ValueError):
        pass  # a read-only or full disk: the next run fits again


def classic_material(material):
    """``material`` with its classic coefficients filled from the fitted phong where it needs them (once)."""
    if not material.needs_fit:
        return material
    material.needs_fit = False
    coefficients = fitted_coefficients(material.bsdf)
    if coefficients is not None:
        kd, ks, shininess = coefficients
        material.kd, material.ks, material.shininess = kd, ks, shininess
        material.fitted = True
        material.check("the fitted phong")
    return material
