"""Regression renders: each scene rendered at a small fixed size and compared with stored references.

For every scene this renders

* the path-traced image (the scene's own integrator, fixed spp and seed), and
* the rasterizer's 3 frequencies x 3 models (flat / gouraud / phong x classic / toon / bsdf),

at the scene's film scaled to :data:`WIDTH` pixels wide, and compares each
with its reference in :data:`REFERENCES` (``scenes/references/``: one folder
per scene plus ``index.json`` recording size, spp, seeds, variant and a
SHA-256 of every file, so that a damaged reference is named, not trusted).

**Path tracing is noisy, so it gets a statistical test**, after Mitsuba's own
render tests (``src/render/tests/test_renders.py``: a reference of many
samples with a stored variance image, a per-pixel test of the new render's
mean against it, a Šidák correction for the number of pixels). Here each
image is rendered as independent batches (own seeds, :data:`SEED_STRIDE`
apart); the spread of the batch means estimates the variance of each pixel's
mean directly, so neighbouring pixels that share samples through the pixel
filter do not make it wrong (Mitsuba's ``moment`` integrator, which Mitsuba's
tests use, records the per-sample second moment after the filter and, on these
scenes, overestimates the noise several times over). The reference stores its
mean and batch variance; a test render's mean is compared pixel by pixel and
channel by channel with Welch's t-test (unequal variances, Welch-Satterthwaite
degrees of freedom, the t distribution through :func:`betainc`). With M
pixel-channels, each is tested at the Šidák-corrected level
``1 - (1 - 0.01)^(1/M)`` (:data:`SIGNIFICANCE` for the whole image), and, as
Mitsuba's render tests do, the image passes when at most
:data:`MAX_OFF_FRACTION` (0.25%) of its pixel-channels fail that test. The
allowance is what makes the test robust: Monte Carlo noise is heavy-tailed
(a pixel whose rare bright paths, e.g. light reflected by a glossy sphere
onto a wall, are missed by one render has a batch variance that understates
its noise), and a strict "no pixel may fail" rule then fails the noise of such
scenes several times in ten (seen: the Cornell box, 3 of 8 seeds), while a
real change moves hundreds of pixel-channels at once (alpha 0.2 -> 0.25: about
250 of 9216). The row reports the number of failing pixel-channels and, in
its ``p_value``, the Šidák-combined p-value of the smallest one,
``1 - (1 - p_min)^M`` (the probability that noise alone makes at least one of
M independent tests that extreme).

**Rasterized images are deterministic** and are compared to a stated
tolerance: the references are float16 EXR (small), whose rounding is a
relative 2^-11 = 4.9e-4, and a different CPU or LLVM may round float32
arithmetic differently in the last bits. The metric is the largest
``|image - ref| / (|ref| + 1e-3)`` over the image, threshold
:data:`RASTER_TOLERANCE` = 2e-3: four times float16 rounding, while a 10%
change of a BRDF parameter moves pixels by whole percents.

Scenes run in-process, in ``workers`` local processes, or on a Dask cluster
(``scheduler``); each worker imports ``mitsuba_shade`` before Mitsuba and sets
the variant itself (:func:`render_scene`), and the comparison happens back in
the calling process, so the table does not depend on where a scene ran.

**The index** (``index.json``) is the references' contract. Every field is
checked for type and range before use (a wrong one is a *damaged reference*,
named). An entry records the scene's own film size (``film``), its ``$``
parameters (``defines``), its path relative to the folder and a SHA-256 of its
content; optional per-scene ``thresholds`` (``significance``,
``max_off_fraction``, ``raster_tolerance``) and the test render's spp replace
the defaults for that scene, and ``update`` keeps them. A scene whose film or
aspect no longer matches its entry is not rendered at the old size: its row is
"reference is stale" and fails. Entries written before these fields existed
are read as they are (defaults; the aspect is checked from ``width`` and
``height``). Updates render outside any lock, then re-read the index, write
their scenes' files and merge their own entries under an exclusive lock on
the folder (:func:`index_lock`), so concurrent updates of different scenes
all survive.

**Pictures.** A failing row (or every row, ``keep_images``) writes its image,
its reference and a difference figure: the row's own error per pixel on a
fixed scale tied to its threshold (black, blue at the threshold, red, yellow,
white from 4x), with a colour bar, and beside it NVIDIA FLIP's perceptual
error map (the optional ``flip`` extra), whose mean is the table's FLIP
column: information beside the test, which alone decides. With
``difference_figures=False`` the difference PNG is the plain false-colour image
on the same scale, at the render's size, without the figure (the report page
shows one shared colour bar; a figure per row costs most of a second).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path, PurePosixPath

import mitsuba as mi
import numpy as np

import mitsuba_shade
from mitsuba_shade import io
from mitsuba_shade.compare import parallel
from mitsuba_shade.compare.plotting import pyplot, srgb
from mitsuba_shade.errors import InputError, OptionError
from mitsuba_shade.io import atomic_output, write_image
# The rasterizer's frequencies and models, declared once there: the modes of a raster regression.
from mitsuba_shade.raster.api import FREQUENCIES, Renderer
from mitsuba_shade.raster.scene import from_mitsuba
from mitsuba_shade.raster.shade import MODELS

#: The documented folder of the stored references (EXR files and index.json).
REFERENCES = Path(__file__).resolve().parents[3] / "scenes" / "references"
INDEX = "index.json"
#: The lock file that serialises index updates (:func:`index_lock`).
LOCK = ".index.lock"
INDEX_VERSION = 1
#: The film is scaled to this width (height keeps the aspect ratio).
WIDTH = 64
#: Samples per pixel of the test render and of the reference (16x: its noise adds 1/16 to the variance),
#: each rendered as independent batches (own seeds) whose spread estimates the noise.
TEST_SPP = 256
TEST_BATCHES = 16
REFERENCE_SPP = 4096
REFERENCE_BATCHES = 32
#: Batch b renders with seed SEED + b * SEED_STRIDE. The reference's seeds never
#: meet the test's (0..15 strides from 0 or from a small --seed): independent samples.
TEST_SEED = 0
REFERENCE_SEED = 1_000_003
SEED_STRIDE = 104729
SIGNIFICANCE = 0.01
#: Fraction of an image's pixel-channels that may fail their Šidák-corrected
#: test before the image fails (Mitsuba's render tests allow the same 0.25%).
MAX_OFF_FRACTION = 0.0025
RASTER_TOLERANCE = 2e-3
#: Added to the relative error's denominator: black pixels compare absolutely.
RASTER_ABS = 1e-3
#: The per-scene thresholds an index entry may set (``"thresholds"``), their defaults and open ranges.
DEFAULT_THRESHOLDS = {"significance": SIGNIFICANCE, "max_off_fraction": MAX_OFF_FRACTION,
                      "raster_tolerance": RASTER_TOLERANCE}
THRESHOLD_RANGES = {"significance": (0.0, 1.0), "max_off_fraction": (-1e-300, 1.0), "raster_tolerance": (0.0, 1e6)}

#: The stored path-traced reference: the mean and the variance of one batch mean, per channel.
PATH_CHANNELS = ["R", "G", "B", "batchvar.R", "batchvar.G", "batchvar.B"]


@dataclass
class RegressionRow:
    scene: str
    renderer: str  # "path" or "raster"
    mode: str      # "path" or "FREQUENCY x MODEL"
    metric: str
    value: float
    threshold: float
    passed: bool
    note: str = ""
    image: str | None = None
    reference: str | None = None
    difference: str | None = None
    p_value: float | None = None  # path rows: the Šidák-combined p-value of the smallest pixel p-value
    flip: float | None = None     # mean NVIDIA FLIP of image against reference (information; None: not installed)
    stale: bool = False           # the reference no longer describes the scene (its film or aspect changed)


def raster_modes():
    return [(f, m) for f in FREQUENCIES for m in MODELS]


def film_size(scene, width: int = WIDTH) -> tuple[int, int]:
    """The scene's film scaled to ``width`` pixels wide (height rounded, at least 1)."""
    w, h = (int(v) for v in scene.sensors()[0].film().size())
    return width, max(1, round(h * width / w))


# --------------------------------------------------------------------------- rendering (any process)

def render_scene(job: dict) -> dict:
    """Render one scene: the path tracer's mean and batch variance and the 9 raster images, as numpy arrays.

    A module-level function of plain data so that it runs in a local worker
    process or on a Dask worker alike: importing this module imports ``mitsuba_shade``
    first (it picks the LLVM library before Dr.Jit loads); it sets ``job["variant"]``.
    """
    mitsuba_shade.set_variant(job["variant"])

    scene = io.load_scene(job["path"], job.get("defines"))
    io.set_film_size(scene, job["size"])
    batches, per_batch = job["batches"], job["spp"] // job["batches"]
    _, per_pass = io.pass_size(scene, per_batch)
    total = total_sq = None
    for b in range(batches):  # independent batches (own seeds): their spread is the noise, whatever the pixel filter
        image = np.asarray(io.render(scene, spp=per_batch, seed=job["seed"] + b * SEED_STRIDE), np.float64)[..., :3]
        if total is None:
            total, total_sq = np.zeros_like(image), np.zeros_like(image)
        total += image
        total_sq += image ** 2
    path = _batch_stats(total, total_sq, batches)
    renderer = Renderer(from_mitsuba(scene))
    # Copies: Renderer.render may return a view of Dr.Jit memory that the next frame reuses.
    raster = {f"{f} x {m}": np.array(renderer.render(f, m), np.float32, copy=True) for f, m in raster_modes()}
    return {"path": path.astype(np.float32), "raster": raster}


def _batch_stats(total, total_sq, batches):
    """Sums over batches -> (mean, unbiased variance of one batch's mean), channels side by side."""
    mean = total / batches
    batch_var = np.maximum(total_sq - batches * mean ** 2, 0.0) / (batches - 1)
    return np.concatenate([mean, batch_var], axis=-1)


def _run_jobs(jobs, workers=None, scheduler=None, progress=None):
    """Run :func:`render_scene` on every job: in-process, in local processes, or on a Dask cluster."""
    client = connect(scheduler) if scheduler is not None else None
    try:
        return parallel.run_jobs(render_scene, jobs, workers, progress=progress, client=client)
    finally:
        if client is not None:
            client.close()


#: Seconds to wait for a scheduler before calling it unreachable.
CONNECT_TIMEOUT = parallel.CONNECT_TIMEOUT


def connect(address: str):
    """A ``dask.distributed`` Client for ``address``, or :class:`InputError` if none answers in a few seconds."""
    return parallel.connect(address, CONNECT_TIMEOUT)


# --------------------------------------------------------------------------- statistics

def _log_beta(a, b):
    lgamma = np.vectorize(math.lgamma, otypes=[np.float64])
    return lgamma(a) + lgamma(b) - lgamma(a + b)


def betainc(a, b, x, iterations: int = 300) -> np.ndarray:
    """The regularized incomplete beta function I_x(a, b), elementwise (numpy arrays).

    Its continued fraction (evaluated by the modified Lentz method, as in
    Numerical Recipes' ``betacf``), on the side of ``x`` where it converges
    fast, ``I_x(a, b) = 1 - I_{1-x}(b, a)`` on the other. The tests check it
    against SciPy's ``betainc``; it is here so that ``regress`` needs no SciPy.
    """
    a, b, x = np.broadcast_arrays(*(np.asarray(v, np.float64) for v in (a, b, x)))
    flip = x > (a + 1) / (a + b + 2)
    a, b, x = np.where(flip, b, a), np.where(flip, a, b), np.where(flip, 1 - x, x)
    tiny = 1e-300
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        c = np.ones_like(x)
        d = 1 - (a + b) * x / (a + 1)
        d = 1 / np.where(np.abs(d) < tiny, tiny, d)
        h = d.copy()
        for m in range(1, iterations + 1):
            for num in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                        -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
                d = 1 + num * d
                d = 1 / np.where(np.abs(d) < tiny, tiny, d)
                c = 1 + num / c
                c = np.where(np.abs(c) < tiny, tiny, c)
                h = h * d * c
        front = np.exp(a * np.log(x) + b * np.log1p(-x) - _log_beta(a, b)) / a
        result = np.where(x <= 0, 0.0, front * h)
    result = np.clip(np.nan_to_num(result, nan=0.0), 0.0, 1.0)
    return np.where(flip, 1 - result, result)


def welch_p_values(test_mean, test_var, test_batches, ref_mean, ref_var, ref_batches) -> np.ndarray:
    """Welch's t-test per pixel-channel: two-sided p-value that the two means are equal.

    ``*_var`` is the variance of one batch's mean (estimated from ``*_batches``
    independent batches), so the variance of each image's mean is
    ``var / batches``; the degrees of freedom are Welch and Satterthwaite's.
    Each variance is floored at float32 rounding, ``(1e-5 * |mean|)^2``: Mitsuba's
    film adds samples with atomic float32 adds in a thread-dependent order, so
    a pixel's mean differs by ~1e-6 relative between runs and processes; pixels
    with (almost) no noise, e.g. the black background or an evenly lit wall,
    would otherwise turn that rounding into a significant difference.
    """
    test_mean, ref_mean = np.asarray(test_mean, np.float64), np.asarray(ref_mean, np.float64)
    floor = (1e-5 * np.maximum(np.abs(test_mean), np.abs(ref_mean))) ** 2 + 1e-30
    a = np.maximum(np.asarray(test_var, np.float64) / test_batches, floor)
    b = np.maximum(np.asarray(ref_var, np.float64) / ref_batches, floor)
    t2 = (test_mean - ref_mean) ** 2 / (a + b)
    dof = (a + b) ** 2 / (a ** 2 / (test_batches - 1) + b ** 2 / (ref_batches - 1))
    return betainc(dof / 2, 0.5, dof / (dof + t2))


def sidak(p_values) -> float:
    """The Šidák-corrected combined p-value: 1 - (1 - min p)^M, computed without cancellation.

    The probability that, with no real change, at least one of M independent
    tests gives a p-value as small as the smallest one seen.
    """
    p = np.asarray(p_values, np.float64).ravel()
    if p.size == 0:
        return 1.0
    return float(-math.expm1(p.size * math.log1p(-min(float(p.min()), 1.0 - 1e-16))))


def pixel_level(m: int, significance: float = SIGNIFICANCE) -> float:
    """The per-test level that keeps the chance of any of ``m`` independent tests failing at ``significance``."""
    return -math.expm1(math.log1p(-significance) / m)


def pixels_off(p_values, significance: float = SIGNIFICANCE,
               max_off_fraction: float = MAX_OFF_FRACTION) -> tuple[int, int]:
    """``(failing, allowed)``: pixel-channels below :func:`pixel_level`, and ``max_off_fraction`` of them."""
    p = np.asarray(p_values, np.float64).ravel()
    return int((p < pixel_level(p.size, significance)).sum()), int(max_off_fraction * p.size)


def path_p_values(test: np.ndarray, test_batches: int, ref: np.ndarray, ref_batches: int) -> np.ndarray:
    """Per pixel-channel p-values of a test render against the reference (both PATH_CHANNELS layout)."""
    return welch_p_values(test[..., :3], test[..., 3:6], test_batches, ref[..., :3], ref[..., 3:6], ref_batches)


def raster_error_map(image: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(h, w): each pixel's largest channel of ``|image - ref| / (|ref| + RASTER_ABS)``."""
    image, ref = np.asarray(image, np.float64), np.asarray(ref, np.float64)
    return np.max(np.abs(image - ref) / (np.abs(ref) + RASTER_ABS), axis=-1)


def raster_error(image: np.ndarray, ref: np.ndarray) -> float:
    """max |image - ref| / (|ref| + RASTER_ABS), see the module docstring."""
    return float(np.max(raster_error_map(image, ref)))


def flip(image: np.ndarray, ref: np.ndarray):
    """NVIDIA FLIP between two linear RGB images as shown (sRGB, clipped to [0, 1]): ``(mean, (h, w) map)``.

    A perceptual difference (0 = the same to the eye, 1 = the largest), from
    the optional ``flip`` extra (``flip-evaluator``); ``(None, None)`` when it
    is not installed. It is information beside the row's own test, which alone
    decides pass or fail.
    """
    try:
        import flip_evaluator  # optional: the `flip` extra
    except ImportError:
        return None, None

    as_shown = [np.ascontiguousarray(srgb(np.nan_to_num(np.asarray(x)[..., :3])), np.float32) for x in (ref, image)]
    error_map, mean, _ = flip_evaluator.evaluate(as_shown[0], as_shown[1], "LDR", applyMagma=False)
    error_map = np.asarray(error_map, np.float64)
    return float(mean), (error_map[..., 0] if error_map.ndim == 3 else error_map)


# --------------------------------------------------------------------------- references

def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def update_call(scene_paths, references: Path, defines: dict | None = None, variant: str | None = None) -> str:
    """The call that (re)creates the references of ``scene_paths``: the fix that messages name by default.

    ``references`` is repeated when it is not :data:`REFERENCES` (a hint without the user's folder, followed,
    would rewrite the repository's own ``scenes/references``), ``defines`` and ``variant`` when given. A caller
    that offers the fix in other words (the command line: its command) passes its own function of the same
    signature as ``fix`` to :func:`run_regression`, :func:`read_index` and :func:`check_reference`.
    """
    words = [f"[{', '.join(repr(str(s)) for s in scene_paths)}]"]
    if Path(references).resolve() != REFERENCES.resolve():
        words.append(f"references={str(references)!r}")
    words.append("update=True")
    if defines:
        words.append(f"defines={dict(defines)!r}")
    if variant is not None:
        words.append(f"variant={variant!r}")
    return f"run_regression({', '.join(words)})"


@contextlib.contextmanager
def index_lock(references: Path):
    """Hold an exclusive lock on the references folder (``.index.lock``, ``fcntl.flock``) for a read-merge-write.

    Two ``update`` runs on one folder each render outside the lock, then,
    under it, re-read ``index.json``, write their scenes' files and merge
    only their own entries: neither reverts the other. The lock is released by
    the kernel when the process ends, Ctrl-C or crash included.
    """
    path = Path(references) / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise InputError(f"cannot lock the reference folder '{references}' ({exc.strerror or exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def read_index(references: Path, scene_paths=(), fix=update_call) -> dict:
    """The references' index (an empty one where there is none); a corrupt one is refused naming ``fix``,
    a function like :func:`update_call`."""
    path = Path(references) / INDEX
    if not path.exists():
        return {"version": INDEX_VERSION, "scenes": {}}
    try:
        index = json.loads(path.read_text())
        if not isinstance(index, dict) or not isinstance(index.get("scenes"), dict):
            raise ValueError("no 'scenes' table")
        version = index.get("version", 1)
        if not isinstance(version, int) or isinstance(version, bool) or version > INDEX_VERSION:
            raise ValueError(f"format version {version!r}; this mitsuba-shade reads version {INDEX_VERSION}")
    except (ValueError, OSError) as exc:
        raise InputError(f"reference index '{path}' is corrupt ({exc}); restore it from git, "
                         f"or run '{fix(scene_paths, references)}' to rebuild the references") from None
    return index


def _entry_files(entry: dict) -> dict:
    return {"path": entry["path"]["file"], **{mode: f for mode, f in entry["raster"].items()}}


def _is_int(value, low=None) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and (low is None or value >= low)


def _is_number(value, low: float, high: float) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            and low < value < high)


def _relative_name(value) -> bool:
    """A file name inside the references folder: relative, no '..', no backslashes."""
    if not isinstance(value, str) or not value or "\\" in value:
        return False
    parts = PurePosixPath(value).parts
    return not PurePosixPath(value).is_absolute() and ".." not in parts


def _entry_problem(entry) -> str | None:
    """What is wrong with an index entry's fields (a name and the value found), or None.

    Old entries (written before ``film``, ``defines``, ``thresholds`` and
    ``scene_sha256`` were recorded) are valid: those fields are optional and
    take their defaults (:func:`entry_settings`).
    """
    if not isinstance(entry, dict):
        return f"the entry is {type(entry).__name__}, not a table"
    checks = [("width", lambda v: _is_int(v, 1), "a positive integer"),
              ("height", lambda v: _is_int(v, 1), "a positive integer"),
              ("variant", lambda v: isinstance(v, str) and v != "", "a variant name")]
    for key, ok, what in checks:
        if key not in entry:
            return f"'{key}' is missing"
        if not ok(entry[key]):
            return f"'{key}' is {entry[key]!r}, not {what}"
    for part in ("path", "test"):
        table = entry.get(part)
        if not isinstance(table, dict):
            return f"'{part}' is {table!r}, not a table"
        for key, low in (("spp", 1), ("seed", 0), ("batches", 2)):
            if not _is_int(table.get(key), low):
                return f"'{part}.{key}' is {table.get(key)!r}, not an integer >= {low}"
    if not _relative_name(entry["path"].get("file")):
        return f"'path.file' is {entry['path'].get('file')!r}, not a file name inside the folder"
    raster = entry.get("raster")
    if not isinstance(raster, dict) or sorted(raster) != sorted(f"{f} x {m}" for f, m in raster_modes()):
        return f"'raster' does not name the {len(raster_modes())} raster images"
    for mode, name in raster.items():
        if not _relative_name(name):
            return f"'raster.{mode}' is {name!r}, not a file name inside the folder"
    sums = entry.get("sha256")
    if not isinstance(sums, dict) or not all(isinstance(v, str) for v in sums.values()):
        return "'sha256' is not a table of checksums"
    film = entry.get("film")
    if film is not None and not (isinstance(film, list) and len(film) == 2 and all(_is_int(v, 1) for v in film)):
        return f"'film' is {film!r}, not [width, height]"
    defines = entry.get("defines", {})
    if not isinstance(defines, dict) or not all(isinstance(v, str) for v in defines.values()):
        return f"'defines' is {defines!r}, not a table of name: value strings"
    thresholds = entry.get("thresholds", {})
    if not isinstance(thresholds, dict):
        return f"'thresholds' is {thresholds!r}, not a table"
    for key, value in thresholds.items():
        if key not in THRESHOLD_RANGES:
            return f"'thresholds.{key}' is not a setting (known: {', '.join(THRESHOLD_RANGES)})"
        low, high = THRESHOLD_RANGES[key]
        if not _is_number(value, low, high):
            return f"'thresholds.{key}' is {value!r}, not a number in ({low:g}, {high:g})"
    for key in ("scene", "scene_path", "scene_sha256"):
        if key in entry and not isinstance(entry[key], str):
            return f"'{key}' is {entry[key]!r}, not a string"
    return None


def entry_settings(entry: dict) -> dict:
    """The per-scene thresholds of a (checked) entry, the defaults filled in where it records none."""
    return {**DEFAULT_THRESHOLDS, **entry.get("thresholds", {})}


def check_reference(references: Path, index: dict, stem: str, scene_path=None, fix=update_call) -> dict:
    """The index entry of scene ``stem`` after checking its fields and that every file it names is intact.

    A field of the wrong type or range (``"width": "abc"``), a file name
    leading out of the folder, a missing or damaged file: each an
    :class:`InputError` naming the scene, the field or file, and the command
    that rebuilds it (``fix``, a function like :func:`update_call`, with the user's ``references``).
    """
    scene_path = scene_path or f"scenes/{stem}.xml"
    fix = fix([scene_path], references)
    entry = index["scenes"].get(stem)
    if entry is None:
        raise InputError(f"no reference for scene '{stem}' in '{references}'; run '{fix}' to create it")
    problem = _entry_problem(entry)
    if problem is not None:
        raise InputError(f"reference entry of scene '{stem}' in '{Path(references) / INDEX}' is damaged: {problem}; "
                         f"restore it from git or run '{fix}' to rebuild it")
    for mode, name in _entry_files(entry).items():
        path = Path(references) / name
        if not path.is_file():
            raise InputError(f"reference '{path}' of scene '{stem}' ({mode}) is missing; run '{fix}' to create it")
        if _sha256(path) != entry["sha256"].get(name):
            raise InputError(f"reference '{path}' of scene '{stem}' ({mode}) is corrupt (its SHA-256 does not "
                             f"match {INDEX}); restore it from git or run '{fix}' to replace it")
    return entry


def stale_reason(entry: dict, scene) -> str | None:
    """Why the reference no longer describes the scene (its film, aspect or a recorded setting), or None.

    The render is made at the stored size, so without this check a scene whose
    film went from 320x240 to 320x120 would be rendered at the old aspect and
    could pass. Entries that record the film compare it whole; old ones
    (without ``film``) compare the aspect: the film scaled to the stored width
    must give the stored height.
    """
    own = tuple(int(v) for v in scene.sensors()[0].film().size())
    if entry.get("film") is not None and tuple(entry["film"]) != own:
        return f"the scene's film is {own[0]}x{own[1]}, the reference's was {entry['film'][0]}x{entry['film'][1]}"
    scaled = film_size(scene, int(entry["width"]))
    if scaled != (int(entry["width"]), int(entry["height"])):
        return (f"the scene's film {own[0]}x{own[1]} scales to {scaled[0]}x{scaled[1]}, "
                f"the reference is {entry['width']}x{entry['height']} (another aspect)")
    return None


def _read(path: Path, hint: str = "replace it with update=True") -> np.ndarray:
    try:
        return np.array(mi.Bitmap(str(path)), np.float32)
    except Exception as exc:  # noqa: BLE001  (Mitsuba's EXR reader raises RuntimeError subclasses)
        raise InputError(f"reference '{path}' cannot be read ({exc}); restore it from git or {hint}") from None


def _write_exr(path: Path, array: np.ndarray, channels=None) -> None:
    if channels is None:
        # float16 (small) unless a pixel is beyond its range (65504), which would be stored as Inf
        small = np.all(np.abs(array) < 6e4)
        bitmap = mi.Bitmap(np.ascontiguousarray(array, np.float16 if small else np.float32))
    else:
        bitmap = mi.Bitmap(np.ascontiguousarray(array, np.float32), mi.Bitmap.PixelFormat.MultiChannel, channels)
    with atomic_output(path, force=True) as tmp:
        bitmap.write(str(tmp))


def write_reference(references: Path, index: dict, stem: str, scene_file: str, result: dict, settings: dict) -> str:
    """Store one scene's reference images and its index entry; returns 'created' or 'replaced'.

    ``settings``: the entry's fields (``width``, ``height``, ``variant``,
    ``film``, ``defines``, ``thresholds``, ``scene_path``, ``scene_sha256``)
    and the renders' ``reference_*`` and ``test_*`` spp, seed and batches.
    """
    verb = "replaced" if stem in index["scenes"] else "created"
    settings = dict(settings)
    nested = {k: settings.pop(k) for k in ("reference_spp", "reference_seed", "reference_batches",
                                             "test_spp", "test_seed", "test_batches")}
    entry = {"scene": scene_file, **settings,
             "path": {"file": f"{stem}/path.exr", "spp": nested["reference_spp"], "seed": nested["reference_seed"],
                      "batches": nested["reference_batches"], "seed_stride": SEED_STRIDE, "channels": PATH_CHANNELS},
             "test": {"spp": nested["test_spp"], "seed": nested["test_seed"], "batches": nested["test_batches"]},
             "raster": {mode: f"{stem}/raster_{mode.replace(' x ', '_')}.exr" for mode in result["raster"]},
             "sha256": {}}
    _write_exr(Path(references) / entry["path"]["file"], result["path"], PATH_CHANNELS)
    for mode, image in result["raster"].items():
        _write_exr(Path(references) / entry["raster"][mode], image)
    for name in _entry_files(entry).values():
        entry["sha256"][name] = _sha256(Path(references) / name)
    index["scenes"][stem] = entry
    return verb


def save_index(references: Path, index: dict) -> None:
    index["version"] = INDEX_VERSION
    index["scenes"] = dict(sorted(index["scenes"].items()))
    with atomic_output(Path(references) / INDEX, force=True) as tmp:
        tmp.write_text(json.dumps(index, indent=1) + "\n")


def check_reference_folder(references: Path, stems, update: bool) -> None:
    """Refuse, before any work, a references folder that cannot serve: a file, or (for ``update``) unwritable.

    With ``update`` every place a file goes is checked: the folder (or the
    nearest existing parent) takes a probe file, ``index.json`` is not a
    folder, and each scene's subfolder is a folder and writable.
    """
    references = Path(references)
    if references.exists() and not references.is_dir():
        raise OptionError("references", f"'{references}' is a file, not a folder of references; give a folder")
    if not update:
        return
    try:
        io.check_output_folder(references, f"'{references}'")
    except InputError as exc:
        raise OptionError("references", str(exc)) from None
    if (references / INDEX).is_dir():
        raise OptionError(None, f"'{references / INDEX}' is a folder; remove it or choose another {{references}}",
                          ("references",))
    for stem in stems:
        sub = references / stem
        if sub.exists() or sub.is_symlink():
            if not sub.is_dir():
                raise OptionError(None, f"'{sub}' is a file where the references of '{stem}' go; "
                                  "remove it or choose another {references}", ("references",))
            try:
                io.check_output_folder(sub, f"'{references}'")
            except InputError as exc:
                raise OptionError("references", str(exc)) from None


# --------------------------------------------------------------------------- pictures

#: The difference pictures' scale, in multiples of the row's threshold: 0 .. SCALE_MAX x threshold.
SCALE_MAX = 4.0
#: Colour stops of the difference scale at these multiples of the threshold: black (0) -> blue (the
#: threshold: everything of a passing row is at most this) -> red -> yellow -> white (4x and beyond).
SCALE_STOPS = (0.0, 1.0, 1.5, 2.5, SCALE_MAX)
SCALE_COLOURS = ((0, 0, 0), (0.15, 0.3, 1.0), (1, 0, 0), (1, 1, 0), (1, 1, 1))


def false_colour(difference: np.ndarray, threshold: float) -> np.ndarray:
    """A (h, w) non-negative error -> (h, w, 3) linear RGB on a fixed scale tied to ``threshold``.

    Black (0) -> blue (the threshold) -> red -> yellow -> white (``SCALE_MAX``
    x threshold and beyond). The scale is the row's, not the image's own
    maximum: a passing row stays black and blue (calm), a failing one shows red
    to white where it fails, and two images on one scale can be compared.
    """
    t = np.clip(np.nan_to_num(np.asarray(difference, np.float64), nan=SCALE_MAX * threshold) / threshold, 0, SCALE_MAX)
    colours = np.array(SCALE_COLOURS, np.float64)
    srgb = np.stack([np.interp(t, SCALE_STOPS, colours[:, c]) for c in range(3)], axis=-1)
    return (srgb ** 2.2).astype(np.float32)  # linear, so the sRGB PNG shows the stops as given


def _colormap():
    from matplotlib.colors import LinearSegmentedColormap  # optional: the `plot` extra

    return LinearSegmentedColormap.from_list(
        "regress", [(x / SCALE_MAX, c) for x, c in zip(SCALE_STOPS, SCALE_COLOURS)])


def _difference_figure(path: Path, row: "RegressionRow", difference: np.ndarray, threshold: float, label: str,
                       flip_map: np.ndarray | None) -> None:
    """The difference PNG: the row's error on its fixed scale with a colour bar; beside it the FLIP heat map."""
    plt = pyplot("difference images")
    h, w = difference.shape
    panels = 2 if flip_map is not None else 1
    fig, axes = plt.subplots(1, panels, figsize=(3.6 * panels, 3.6 * h / w + 1.0), squeeze=False)
    verdict = "pass" if row.passed else "FAIL"
    ax = axes[0, 0]
    shown = ax.imshow(np.clip(np.nan_to_num(difference, nan=SCALE_MAX * threshold), 0, None),
                      cmap=_colormap(), vmin=0, vmax=SCALE_MAX * threshold, interpolation="nearest")
    ax.set_title(f"{label}\n{row.metric} {row.value:.3g} / {row.threshold:.3g}: {verdict}", fontsize=8)
    bar = fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.04)
    bar.set_ticks([x * threshold for x in (0, 1, 2, SCALE_MAX)])
    bar.set_ticklabels(["0", f"{threshold:.2g} threshold", "2x", f"\u2265{SCALE_MAX:g}x"], fontsize=7)
    bar.set_label(f"{row.metric} difference", fontsize=7)
    if flip_map is not None:
        ax = axes[0, 1]
        shown = ax.imshow(flip_map, cmap="magma", vmin=0, vmax=1, interpolation="nearest")
        ax.set_title(f"FLIP (perceptual), mean {row.flip:.3g}\ninformation, not the test", fontsize=8)
        bar = fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.04)
        bar.ax.tick_params(labelsize=7)
        bar.set_label("FLIP error", fontsize=7)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{row.scene}: " + ("path tracer" if row.renderer == "path" else f"rasterizer {row.mode}"),
                 fontsize=9)
    fig.tight_layout()
    try:
        with atomic_output(path, force=True) as tmp:
            fig.savefig(tmp, format="png", dpi=100)
    finally:
        plt.close(fig)


def _write_pictures(out: Path, row: RegressionRow, image: np.ndarray, ref: np.ndarray, diff: np.ndarray,
                    threshold: float, label: str, flip_map: np.ndarray | None, figure: bool = True) -> None:
    """The row's image, reference and difference PNGs; ``diff`` (h, w) is drawn on the scale of ``threshold``
    (``figure``: as a matplotlib figure with a colour bar, else the plain :func:`false_colour` image)."""
    base = f"{row.scene}.{row.renderer}" + ("" if row.renderer == "path" else "." + row.mode.replace(" x ", "_"))
    names = {k: Path(out) / f"{base}.{k}.png" for k in ("image", "reference", "difference")}
    write_image(names["image"], np.clip(np.nan_to_num(image), 0, None), force=True)
    write_image(names["reference"], np.clip(np.nan_to_num(ref), 0, None), force=True)
    drawn = False
    if figure:
        try:
            _difference_figure(names["difference"], row, diff, threshold, label, flip_map)
            drawn = True
        except InputError:  # no matplotlib: the same fixed scale, without the colour bar's labels
            pass
    if not drawn:
        write_image(names["difference"], false_colour(diff, threshold), force=True)
    row.image, row.reference, row.difference = (str(names[k]) for k in ("image", "reference", "difference"))


def picture_names(out: Path, scenes) -> list[Path]:
    """Every PNG that a run might write into ``out`` (for the no-overwrite check before any work)."""
    names = []
    for scene in scenes:
        stem = Path(scene).stem
        bases = [f"{stem}.path"] + [f"{stem}.raster.{f}_{m}" for f, m in raster_modes()]
        names += [Path(out) / f"{b}.{k}.png" for b in bases for k in ("image", "reference", "difference")]
    return names


# --------------------------------------------------------------------------- the run

def _warn_stderr(line: str) -> None:
    print(f"mitsuba-shade: warning: {line}", file=sys.stderr)


def _scene_record(path: Path, references: Path) -> dict:
    """Where the scene is, relative to the references folder, and a SHA-256 of its content."""
    return {"scene_path": Path(os.path.relpath(Path(path).resolve(), Path(references).resolve())).as_posix(),
            "scene_sha256": _sha256(Path(path))}


def moved_scene(entry: dict, path: Path, references: Path) -> str | None:
    """A warning when the reference was stored for a scene at another path (the match is by file name)."""
    stored = entry.get("scene_path")
    if stored is not None:
        if (Path(references) / stored).resolve() == Path(path).resolve():
            return None
        where = f"'{stored}' (relative to '{references}')"
    elif entry.get("scene") in (None, Path(path).name):
        return None
    else:
        where = f"a scene file named '{entry['scene']}'"
    same = entry.get("scene_sha256")
    content = ("" if same is None else
               "; the content is the same" if same == _sha256(Path(path)) else "; the content differs")
    return f"the references of '{Path(path).stem}' were stored for {where}, this run uses '{path}'{content}"


def run_regression(scenes: list[Path], references: Path = REFERENCES, out: Path | None = None,
                   update: bool = False, variant: str = "llvm_ad_rgb", spp: int | None = None,
                   workers: int | None = None, scheduler: str | None = None,
                   keep_images: bool = False, progress=None, width: int | None = None,
                   reference_spp: int | None = None, defines: dict | None = None,
                   seed: int | None = None, log=print, warn=_warn_stderr,
                   fix=update_call, difference_figures: bool = True) -> list[RegressionRow]:
    """Render ``scenes`` and compare each with its reference (or, with ``update``, store new references).

    Every check runs before any rendering: the references folder (a folder,
    writable for ``update``), the scenes load, the references exist, their
    index entries are well formed and their files intact (unless
    ``update``), the scheduler answers.

    Per-scene settings live in the index entry and ``update`` keeps them when
    it replaces an entry: the test render's spp and batches, the
    ``thresholds`` (``significance``, ``max_off_fraction``,
    ``raster_tolerance``), the width and the reference's spp, and the scene's
    ``defines``. Arguments override them for this run: ``spp`` the test
    render's samples, ``seed`` its seed, ``defines`` the scene's
    ``$`` parameters on top of the recorded ones (a perturbation, in the
    tests); with ``update`` ``width`` and ``reference_spp`` set the stored size
    and samples (default: the entry's, else :data:`WIDTH`,
    :data:`REFERENCE_SPP`). ``log`` receives the lines saying which references
    were created or replaced, ``warn`` the warnings (a reference stored for a
    scene at another path).
    ``fix(scene_paths, references, variant=None) -> str`` writes the fix that
    messages offer (default :func:`update_call`; the command line passes its command).
    ``difference_figures``: the difference PNGs as figures with a colour bar (default), or
    plain false-colour images on the same scale (cheap; the report page's thumbnails).

    A scene whose film or aspect no longer matches its reference is not
    rendered: its row says "reference is stale" and fails.

    Returns one :class:`RegressionRow` per image (10 per scene), failures
    first; with ``update``, one row per scene saying what was written.
    """
    if workers is not None and scheduler is not None:
        raise OptionError(None, "{workers} and {scheduler} exclude each other: local processes or a Dask cluster",
                          ("workers", "scheduler"))
    if workers is not None and workers < 1:
        raise OptionError("workers", f"must be at least 1, got {workers}")
    scenes = [io.check_scene_path(s) for s in scenes]
    if not scenes:
        raise InputError("no scenes to run")
    stems = [s.stem for s in scenes]
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise InputError(f"two scenes share the name '{dupes[0]}'; references are stored by file name")
    references = Path(references)
    check_reference_folder(references, stems, update)
    if scheduler is not None:
        connect(scheduler).close()  # unreachable: one line now, before rendering
    index = read_index(references, scenes, fix)
    defines = dict(defines or {})
    if update:  # the settings an existing, well-formed entry records are kept
        entries = {p.stem: index["scenes"].get(p.stem) for p in scenes}
        entries = {k: (e if e is not None and _entry_problem(e) is None else {}) for k, e in entries.items()}
    else:
        entries = {p.stem: check_reference(references, index, p.stem, p, fix) for p in scenes}
    mitsuba_shade.set_variant(variant)
    jobs, stale_rows = [], {}
    for path in scenes:
        stem, entry = path.stem, entries[path.stem]
        scene_defines = {**entry.get("defines", {}), **defines}
        scene = io.load_scene(path, scene_defines)  # a scene that does not parse fails here
        own_film = [int(v) for v in scene.sensors()[0].film().size()]
        job = {"path": str(path), "variant": variant, "defines": scene_defines, "stem": stem, "film": own_film}
        if update:
            size = film_size(scene, width or entry.get("width") or WIDTH)
            job_spp = reference_spp or entry.get("path", {}).get("spp") or REFERENCE_SPP
            job_seed, batches = REFERENCE_SEED, REFERENCE_BATCHES
        else:
            if entry["variant"] != variant:
                raise OptionError(None, f"the references of '{stem}' were rendered with {{variant}} "
                                  f"{entry['variant']}, not {variant}; use that variant or run "
                                  f"'{fix([path], references, variant=variant)}'", ("variant",))
            moved = moved_scene(entry, path, references)
            if moved is not None and warn is not None:
                warn(moved)
            reason = stale_reason(entry, scene)
            if reason is not None:
                stale_rows[stem] = RegressionRow(
                    stem, "all", "path + 9 raster", "reference is stale", 0.0, 0.0, False,
                    f"reference is stale: {reason}; nothing was compared. If the change is meant, "
                    f"run '{fix([path], references)}'", stale=True)
                continue
            size = (int(entry["width"]), int(entry["height"]))
            job_spp, batches = spp or int(entry["test"]["spp"]), int(entry["test"]["batches"])
            job_seed = int(entry["test"]["seed"]) if seed is None else seed
        job.update(size=size, spp=-(-job_spp // batches) * batches, seed=job_seed, batches=batches)
        jobs.append(job)
    if out is not None:
        io.check_output_folder(out)
    results = _run_jobs([{k: v for k, v in j.items() if k not in ("stem", "film")} for j in jobs],
                        workers, scheduler, progress) if jobs else []

    rows = []
    if update:
        references.mkdir(parents=True, exist_ok=True)
        with index_lock(references):  # re-read: another run may have stored its scenes meanwhile
            index = read_index(references, scenes, fix)
            for path, job, result in zip(scenes, jobs, results):
                old = entries[path.stem]
                test = old.get("test", {})
                settings = {"width": job["size"][0], "height": job["size"][1], "variant": variant,
                            "film": job["film"], "defines": job["defines"],
                            **({"thresholds": old["thresholds"]} if "thresholds" in old else {}),
                            **_scene_record(path, references),
                            "reference_spp": job["spp"], "reference_seed": job["seed"],
                            "reference_batches": job["batches"],
                            "test_spp": spp or test.get("spp") or TEST_SPP, "test_seed": test.get("seed", TEST_SEED),
                            "test_batches": test.get("batches") or TEST_BATCHES}
                verb = write_reference(references, index, path.stem, path.name, result, settings)
                log(f"{verb} the references of '{path.stem}' in {references / path.stem} "
                    f"({job['size'][0]}x{job['size'][1]}, path {job['spp']} spp seed {job['seed']}, 9 raster images)")
                rows.append(RegressionRow(path.stem, "all", "path + 9 raster", "reference", 0.0, 0.0, True, verb))
            save_index(references, index)
        return rows

    by_stem = dict(zip((j["stem"] for j in jobs), zip(jobs, results)))
    for path in scenes:
        stem = path.stem
        if stem in stale_rows:
            rows.append(stale_rows[stem])
            continue
        job, result = by_stem[stem]
        entry = entries[stem]
        limits = entry_settings(entry)
        hint = f"run '{fix([path], references)}' to replace it"
        ref = _read(references / entry["path"]["file"], hint)
        if ref.shape != result["path"].shape:
            raise InputError(f"reference '{references / entry['path']['file']}' is {ref.shape[1]}x{ref.shape[0]}"
                             f"x{ref.shape[2]}, not the {result['path'].shape[1]}x{result['path'].shape[0]}x6 "
                             f"the index records; {hint}")
        p_values = path_p_values(result["path"], job["batches"], ref, int(entry["path"]["batches"]))
        p = sidak(p_values)
        off, allowed = pixels_off(p_values, limits["significance"], limits["max_off_fraction"])
        level = pixel_level(p_values.size, limits["significance"])
        flip_mean, flip_map = flip(result["path"][..., :3], ref[..., :3])
        row = RegressionRow(stem, "path", "path", "pixels off (Welch, Šidák)", off, allowed, off <= allowed,
                            f"{off} of {p_values.size} pixel-channels below p {level:.1e}; "
                            f"Šidák p {p:.3g}; {job['spp']} spp seed {job['seed']} vs {entry['path']['spp']} spp",
                            p_value=p, flip=flip_mean)
        rows.append(row)
        if out is not None and (keep_images or not row.passed):
            # -log10 p of each pixel's most significant channel, on the scale of -log10 of the pixel level
            _write_pictures(out, row, result["path"][..., :3], ref[..., :3],
                            -np.log10(np.maximum(p_values.min(axis=-1), 1e-300)), -math.log10(level),
                            "-log10 p per pixel; threshold: the Šidák level", flip_map, difference_figures)
        for mode, image in result["raster"].items():
            ref_image = _read(references / entry["raster"][mode], hint)
            if ref_image.shape != image.shape:
                raise InputError(f"reference '{references / entry['raster'][mode]}' has the wrong size; {hint}")
            error = raster_error(image, ref_image)
            tolerance = limits["raster_tolerance"]
            flip_mean, flip_map = flip(image, ref_image)
            row = RegressionRow(stem, "raster", mode, "max rel error", error, tolerance,
                                bool(error <= tolerance), flip=flip_mean)
            rows.append(row)
            if out is not None and (keep_images or not row.passed):
                _write_pictures(out, row, image, ref_image, raster_error_map(image, ref_image), tolerance,
                                "relative error per pixel", flip_map, difference_figures)
    return sorted(rows, key=lambda r: r.passed)  # failures first; stable, so scene order otherwise


def format_table(rows) -> str:
    """The rows as one aligned text table (FLIP: the mean perceptual difference, '-' where not computed)."""
    header = ("scene", "renderer", "mode", "metric", "value", "threshold", "FLIP", "result")
    lines = [header]
    for r in rows:
        special = r.metric == "reference" or r.stale
        value = r.note.split(";")[0] if r.stale else r.note if special else f"{r.value:.3g}"
        result = "FAIL" if r.stale else "written" if special else ("pass" if r.passed else "FAIL")
        lines.append((r.scene, r.renderer, r.mode, "reference" if r.stale else r.metric, value,
                      "" if special else f"{r.threshold:.3g}", "-" if r.flip is None else f"{r.flip:.3g}", result))
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in lines)


def rows_to_json(rows) -> list[dict]:
    return [asdict(r) for r in rows]
