"""Regression renders: each scene rendered at a small fixed size and compared with stored references.

For every scene this renders

* the path-traced image (the scene's own integrator, fixed spp and seed), and
* the rasterizer's 3 frequencies x 3 models (flat / gouraud / phong x classic / toon / bsdf),

at the scene's film scaled to :data:`WIDTH` pixels wide, and compares each
with its reference in :data:`REFERENCES` (``scenes/references/``: one folder
per scene plus ``index.json`` recording size, spp, seeds, variant and a
SHA-256 of every file, so that a damaged reference is named, not trusted).

**Path tracing is noisy, so it gets a statistical test**, the method of
Mitsuba's own render tests (``src/render/tests/test_renders.py``): the
reference is rendered with many samples through Mitsuba's ``moment``
integrator, which also records each pixel's second moment, so the reference
stores the per-sample variance beside the mean. A test render (fewer samples,
another seed) gets, per pixel and channel (CIE XYZ, the channels the moment
integrator records), Welch's statistic::

    z = (mean_test - mean_ref) / sqrt(var_test / n_test + var_ref / n_ref)

(Mitsuba's test uses the reference variance alone, a z-test; here the
reference's own noise is counted too, and ``var_test`` is taken as at least
``var_ref``: a low-spp variance estimate misses rare bright paths and would
otherwise flag them.) With thousands of samples per pixel the t distribution
is the normal one, so the two-sided p-value is ``erfc(|z| / sqrt 2)``. Testing
M pixel-channels at once, the smallest p-value is Šidák-corrected:
``p = 1 - (1 - p_min)^M`` is the probability that noise alone makes at least
one of M independent tests that extreme. The image passes when ``p >``
:data:`SIGNIFICANCE` (0.01): noise fails 1 run in 100 at most (the pixel
filter correlates neighbours, which makes the correction conservative), while
a real change moves many pixels by many standard errors and drives ``p`` to 0.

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
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mitsuba_shade.io import InputError

#: The documented folder of the stored references (EXR files and index.json).
REFERENCES = Path(__file__).resolve().parents[3] / "scenes" / "references"
INDEX = "index.json"
INDEX_VERSION = 1
#: The film is scaled to this width (height keeps the aspect ratio).
WIDTH = 64
#: Samples per pixel of the test render and of the reference (16x: its noise adds 1/16 to the variance).
TEST_SPP = 64
REFERENCE_SPP = 1024
#: Different seeds: the test and the reference must be independent samples.
TEST_SEED = 0
REFERENCE_SEED = 1_000_003
SIGNIFICANCE = 0.01
RASTER_TOLERANCE = 2e-3
#: Added to the relative error's denominator: black pixels compare absolutely.
RASTER_ABS = 1e-3
#: Per-sample variance floor: pixels whose samples are all equal (black
#: background) still get a finite z; far below any real pixel's variance.
VARIANCE_FLOOR = 1e-10
FREQUENCIES = ("flat", "gouraud", "phong")
MODELS = ("classic", "toon", "bsdf")
PATH_CHANNELS = ["R", "G", "B", "X", "Y", "Z", "var.X", "var.Y", "var.Z"]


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


def raster_modes():
    return [(f, m) for f in FREQUENCIES for m in MODELS]


def film_size(scene, width: int = WIDTH) -> tuple[int, int]:
    """The scene's film scaled to ``width`` pixels wide (height rounded, at least 1)."""
    w, h = (int(v) for v in scene.sensors()[0].film().size())
    return width, max(1, round(h * width / w))


# --------------------------------------------------------------------------- rendering (any process)

def render_scene(job: dict) -> dict:
    """Render one scene: the path-traced moments and the 9 raster images, as numpy arrays.

    A module-level function of plain data so that it runs in a local worker
    process or on a Dask worker alike: it imports ``mitsuba_shade`` first (it
    picks the LLVM library before Dr.Jit loads) and sets ``job["variant"]``.
    """
    import mitsuba_shade

    mitsuba_shade.set_variant(job["variant"])
    import mitsuba as mi

    from mitsuba_shade import io
    from mitsuba_shade.raster.api import Renderer
    from mitsuba_shade.raster.scene import from_mitsuba

    scene = io.load_scene(job["path"], job.get("defines"))
    io.set_film_size(scene, job["size"])
    spp = job["spp"]
    moment = mi.load_dict({"type": "moment", "nested": scene.integrator()})
    _, per_pass = io.pass_size(scene, spp)
    total = None
    for i, n in enumerate(io.render_passes(spp, per_pass)):
        image = np.asarray(mi.render(scene, integrator=moment, spp=n, seed=job["seed"] + i * 7919), np.float64)
        total = image * n if total is None else total + image * n
    moments = total / spp
    moments[..., 6:9] = np.maximum(moments[..., 6:9] - moments[..., 3:6] ** 2, 0.0)  # second moment -> variance
    renderer = Renderer(from_mitsuba(scene))
    # Copies: Renderer.render may return a view of Dr.Jit memory that the next frame reuses.
    raster = {f"{f} x {m}": np.array(renderer.render(f, m), np.float32, copy=True) for f, m in raster_modes()}
    return {"path": moments.astype(np.float32), "raster": raster}


def _run_jobs(jobs, workers=None, scheduler=None, progress=None):
    """Run :func:`render_scene` on every job: in-process, in local processes, or on a Dask cluster."""
    results = [None] * len(jobs)

    def done(k, i, result):
        results[i] = result
        if progress is not None:
            progress(k + 1, len(jobs))

    if scheduler is not None:
        client = connect(scheduler)
        try:
            futures = client.map(render_scene, jobs, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            from distributed import as_completed

            for k, future in enumerate(as_completed(futures)):
                done(k, index[future.key], future.result())
        finally:
            client.close()
    elif workers is not None and workers > 1 and len(jobs) > 1:
        import concurrent.futures as cf
        import multiprocessing

        # spawn: a fresh interpreter per worker (a forked Dr.Jit/LLVM state is not safe to reuse)
        with cf.ProcessPoolExecutor(min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(render_scene, job): i for i, job in enumerate(jobs)}
            for k, future in enumerate(cf.as_completed(futures)):
                done(k, futures[future], future.result())
    else:
        for i, job in enumerate(jobs):
            done(i, i, render_scene(job))
    return results


#: Seconds to wait for a scheduler before calling it unreachable.
CONNECT_TIMEOUT = 5


def connect(address: str):
    """A ``dask.distributed`` Client for ``address``, or :class:`InputError` if none answers in a few seconds."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'mitsuba-shade[cluster]'") from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at '{address}' within {CONNECT_TIMEOUT} s "
                         f"({type(exc).__name__}); start one with 'dask scheduler' or check the address") from None


# --------------------------------------------------------------------------- statistics

def welch_p_values(test_mean, test_var, test_spp, ref_mean, ref_var, ref_spp) -> np.ndarray:
    """Two-sided p-value of each pixel-channel: are the two means equal? (see the module docstring)."""
    test_var = np.maximum(np.maximum(test_var, ref_var), VARIANCE_FLOOR)
    ref_var = np.maximum(ref_var, VARIANCE_FLOOR)
    z = np.abs(np.asarray(test_mean, np.float64) - ref_mean) / np.sqrt(test_var / test_spp + ref_var / ref_spp)
    return np.vectorize(math.erfc, otypes=[np.float64])(z / math.sqrt(2.0))


def sidak(p_values) -> float:
    """The Šidák-corrected combined p-value: 1 - (1 - min p)^M, computed without cancellation."""
    p = np.asarray(p_values, np.float64).ravel()
    if p.size == 0:
        return 1.0
    return float(-math.expm1(p.size * math.log1p(-min(float(p.min()), 1.0 - 1e-16))))


def compare_path(test: np.ndarray, test_spp: int, ref: np.ndarray, ref_spp: int) -> float:
    """Combined p-value of a test render's moments against the reference's (both PATH_CHANNELS layout)."""
    p = welch_p_values(test[..., 3:6], test[..., 6:9], test_spp, ref[..., 3:6], ref[..., 6:9], ref_spp)
    return sidak(p)


def raster_error(image: np.ndarray, ref: np.ndarray) -> float:
    """max |image - ref| / (|ref| + RASTER_ABS), see the module docstring."""
    image, ref = np.asarray(image, np.float64), np.asarray(ref, np.float64)
    return float(np.max(np.abs(image - ref) / (np.abs(ref) + RASTER_ABS)))


# --------------------------------------------------------------------------- references

def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_index(references: Path) -> dict:
    path = Path(references) / INDEX
    if not path.exists():
        return {"version": INDEX_VERSION, "scenes": {}}
    try:
        index = json.loads(path.read_text())
        if not isinstance(index, dict) or not isinstance(index.get("scenes"), dict):
            raise ValueError("no 'scenes' table")
    except (ValueError, OSError) as exc:
        raise InputError(f"reference index '{path}' is corrupt ({exc}); restore it from git, "
                         "or run 'mitsuba-shade regress --update' to rebuild the references") from None
    return index


def _entry_files(entry: dict) -> dict:
    return {"path": entry["path"]["file"], **{mode: f for mode, f in entry["raster"].items()}}


def check_reference(references: Path, index: dict, stem: str) -> dict:
    """The index entry of scene ``stem`` after checking every file it names exists and is intact."""
    fix = f"run 'mitsuba-shade regress scenes/{stem}.xml --update' to create it"
    entry = index["scenes"].get(stem)
    if entry is None:
        raise InputError(f"no reference for scene '{stem}' in '{references}'; {fix}")
    try:
        files = _entry_files(entry)
        checksums = entry["sha256"]
        for key in ("width", "height", "variant"):
            entry[key]
        for key in ("spp", "seed"):
            int(entry["path"][key]), int(entry["test"][key])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"reference entry of scene '{stem}' in '{references / INDEX}' is incomplete ({exc}); "
                         f"{fix.replace('create', 'rebuild')}") from None
    for mode, name in files.items():
        path = Path(references) / name
        if not path.is_file():
            raise InputError(f"reference '{path}' of scene '{stem}' ({mode}) is missing; {fix}")
        if _sha256(path) != checksums.get(name):
            raise InputError(f"reference '{path}' of scene '{stem}' ({mode}) is corrupt (its SHA-256 does not "
                             f"match {INDEX}); restore it from git or {fix.replace('create', 'replace')}")
    return entry


def _read(path: Path) -> np.ndarray:
    import mitsuba as mi

    try:
        return np.array(mi.Bitmap(str(path)), np.float32)
    except Exception as exc:  # noqa: BLE001  (Mitsuba's EXR reader raises RuntimeError subclasses)
        raise InputError(f"reference '{path}' cannot be read ({exc}); "
                         "restore it from git or replace it with --update") from None


def _write_exr(path: Path, array: np.ndarray, channels=None) -> None:
    import mitsuba as mi

    from mitsuba_shade.io import atomic_output

    if channels is None:
        bitmap = mi.Bitmap(np.ascontiguousarray(array, np.float16))
    else:
        bitmap = mi.Bitmap(np.ascontiguousarray(array, np.float32), mi.Bitmap.PixelFormat.MultiChannel, channels)
    with atomic_output(path, force=True) as tmp:
        bitmap.write(str(tmp))


def write_reference(references: Path, index: dict, stem: str, scene_file: str, result: dict, settings: dict) -> str:
    """Store one scene's reference images and its index entry; returns 'created' or 'replaced'."""
    folder = Path(references) / stem
    verb = "replaced" if stem in index["scenes"] else "created"
    entry = {"scene": scene_file, **settings,
             "path": {"file": f"{stem}/path.exr", "spp": settings["reference_spp"], "seed": settings["reference_seed"],
                      "channels": PATH_CHANNELS},
             "test": {"spp": settings["test_spp"], "seed": settings["test_seed"]},
             "raster": {mode: f"{stem}/raster_{mode.replace(' x ', '_')}.exr" for mode in result["raster"]},
             "sha256": {}}
    for key in ("reference_spp", "reference_seed", "test_spp", "test_seed"):
        entry.pop(key)
    _write_exr(Path(references) / entry["path"]["file"], result["path"], PATH_CHANNELS)
    for mode, image in result["raster"].items():
        _write_exr(Path(references) / entry["raster"][mode], image)
    for name in _entry_files(entry).values():
        entry["sha256"][name] = _sha256(Path(references) / name)
    index["scenes"][stem] = entry
    folder.mkdir(parents=True, exist_ok=True)
    return verb


def save_index(references: Path, index: dict) -> None:
    from mitsuba_shade.io import atomic_output

    index["version"] = INDEX_VERSION
    index["scenes"] = dict(sorted(index["scenes"].items()))
    with atomic_output(Path(references) / INDEX, force=True) as tmp:
        tmp.write_text(json.dumps(index, indent=1) + "\n")


# --------------------------------------------------------------------------- pictures

def false_colour(difference: np.ndarray) -> np.ndarray:
    """A (h, w) non-negative error -> (h, w, 3) linear RGB: black (0) -> blue -> red -> yellow -> white (max).

    Scaled to the image's own largest error (stated in the table), so the
    pattern of a change shows whatever its size.
    """
    d = np.asarray(difference, np.float64)
    t = d / d.max() if d.max() > 0 else d
    stops = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [1, 1, 0], [1, 1, 1]], np.float64)
    x = np.clip(t, 0, 1) * (len(stops) - 1)
    i = np.minimum(x.astype(int), len(stops) - 2)
    f = (x - i)[..., None]
    srgb = stops[i] * (1 - f) + stops[i + 1] * f
    return (srgb ** 2.2).astype(np.float32)  # linear, so the sRGB PNG shows the stops as given


def _xyz_to_rgb(xyz: np.ndarray) -> np.ndarray:
    import mitsuba as mi

    bitmap = mi.Bitmap(np.ascontiguousarray(xyz, np.float32), mi.Bitmap.PixelFormat.XYZ)
    return np.array(bitmap.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, False), np.float32)


def _write_pictures(out: Path, row: RegressionRow, image: np.ndarray, ref: np.ndarray, diff: np.ndarray) -> None:
    from mitsuba_shade.io import write_image

    base = f"{row.scene}.{row.renderer}" + ("" if row.renderer == "path" else "." + row.mode.replace(" x ", "_"))
    names = {k: Path(out) / f"{base}.{k}.png" for k in ("image", "reference", "difference")}
    write_image(names["image"], np.clip(np.nan_to_num(image), 0, None), force=True)
    write_image(names["reference"], np.clip(np.nan_to_num(ref), 0, None), force=True)
    write_image(names["difference"], false_colour(diff), force=True)
    row.image, row.reference, row.difference = (str(names[k]) for k in ("image", "reference", "difference"))


def picture_names(out: Path, scenes, keep_images: bool) -> list[Path]:
    """Every PNG that a run might write into ``out`` (for the no-overwrite check before any work)."""
    names = []
    for scene in scenes:
        stem = Path(scene).stem
        bases = [f"{stem}.path"] + [f"{stem}.raster.{f}_{m}" for f, m in raster_modes()]
        names += [Path(out) / f"{b}.{k}.png" for b in bases for k in ("image", "reference", "difference")]
    return names


# --------------------------------------------------------------------------- the run

def run_regression(scenes: list[Path], references: Path = REFERENCES, out: Path | None = None,
                   update: bool = False, variant: str = "llvm_ad_rgb", spp: int | None = None,
                   workers: int | None = None, scheduler: str | None = None,
                   keep_images: bool = False, progress=None, width: int = WIDTH,
                   reference_spp: int = REFERENCE_SPP, defines: dict | None = None,
                   seed: int | None = None, log=print) -> list[RegressionRow]:
    """Render ``scenes`` and compare each with its reference (or, with ``update``, store new references).

    Every check runs before any rendering: the scenes load, the references
    exist and are intact (unless ``update``), the scheduler answers.
    ``spp`` overrides the test render's samples (default: the index's, set at
    ``--update`` to :data:`TEST_SPP`), ``seed`` the test render's seed; with ``update`` ``width`` and
    ``reference_spp`` set the stored size and samples. ``defines`` fills
    the scenes' ``$`` parameters (a perturbation, in the tests). ``log``
    receives the lines saying which references were created or replaced.

    Returns one :class:`RegressionRow` per image (10 per scene); with ``update``,
    one row per scene saying what was written.
    """
    import mitsuba_shade

    from mitsuba_shade import io

    if workers is not None and scheduler is not None:
        raise InputError("--workers and --scheduler exclude each other: local processes or a Dask cluster")
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    scenes = [io.check_scene_path(s) for s in scenes]
    if not scenes:
        raise InputError("no scenes to run")
    stems = [s.stem for s in scenes]
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise InputError(f"two scenes share the name '{dupes[0]}'; references are stored by file name")
    references = Path(references)
    index = read_index(references)
    entries = {} if update else {stem: check_reference(references, index, stem) for stem in stems}
    mitsuba_shade.set_variant(variant)
    jobs = []
    for path in scenes:
        scene = io.load_scene(path, defines)  # a scene that does not parse fails here, before any render
        stem = path.stem
        if update:
            size = film_size(scene, width)
            job_spp, job_seed = reference_spp, REFERENCE_SEED
        else:
            entry = entries[stem]
            if entry["variant"] != variant:
                raise InputError(f"the references of '{stem}' were rendered with --variant {entry['variant']}, "
                                 f"not {variant}; use that variant or --update")
            size = (int(entry["width"]), int(entry["height"]))
            job_spp = spp or int(entry["test"]["spp"])
            job_seed = int(entry["test"]["seed"]) if seed is None else seed
        jobs.append({"path": str(path), "variant": variant, "size": size, "spp": job_spp, "seed": job_seed,
                     "defines": defines})
    if scheduler is not None:
        connect(scheduler).close()  # unreachable: one line now, before rendering
    if out is not None:
        io.check_output_folder(out)
    results = _run_jobs(jobs, workers, scheduler, progress)

    rows = []
    if update:
        references.mkdir(parents=True, exist_ok=True)
        for path, job, result in zip(scenes, jobs, results):
            settings = {"width": job["size"][0], "height": job["size"][1], "variant": variant,
                        "reference_spp": job["spp"], "reference_seed": job["seed"],
                        "test_spp": spp or TEST_SPP, "test_seed": TEST_SEED}
            verb = write_reference(references, index, path.stem, path.name, result, settings)
            log(f"{verb} the references of '{path.stem}' in {references / path.stem} "
                f"({job['size'][0]}x{job['size'][1]}, path {job['spp']} spp seed {job['seed']}, 9 raster images)")
            rows.append(RegressionRow(path.stem, "all", "path + 9 raster", "reference", 0.0, 0.0, True, verb))
        save_index(references, index)
        return rows

    for path, job, result in zip(scenes, jobs, results):
        stem = path.stem
        entry = entries[stem]
        ref = _read(references / entry["path"]["file"])
        if ref.shape != result["path"].shape:
            raise InputError(f"reference '{references / entry['path']['file']}' is {ref.shape[1]}x{ref.shape[0]}"
                             f"x{ref.shape[2]}, not the {result['path'].shape[1]}x{result['path'].shape[0]}x9 "
                             "the index records; replace it with --update")
        p = compare_path(result["path"], job["spp"], ref, int(entry["path"]["spp"]))
        row = RegressionRow(stem, "path", "path", "p-value (Welch, Šidák)", p, SIGNIFICANCE, p > SIGNIFICANCE,
                            f"{job['spp']} vs {entry['path']['spp']} spp")
        rows.append(row)
        if out is not None and (keep_images or not row.passed):
            z = np.abs(result["path"][..., 4] - ref[..., 4]) / np.sqrt(
                np.maximum(ref[..., 7], VARIANCE_FLOOR) / job["spp"])
            _write_pictures(out, row, _xyz_to_rgb(result["path"][..., 3:6]), _xyz_to_rgb(ref[..., 3:6]), z)
        for mode, image in result["raster"].items():
            ref_image = _read(references / entry["raster"][mode])
            if ref_image.shape != image.shape:
                raise InputError(f"reference '{references / entry['raster'][mode]}' has the wrong size; "
                                 "replace it with --update")
            error = raster_error(image, ref_image)
            row = RegressionRow(stem, "raster", mode, "max rel error", error, RASTER_TOLERANCE,
                                bool(error <= RASTER_TOLERANCE))
            rows.append(row)
            if out is not None and (keep_images or not row.passed):
                _write_pictures(out, row, image, ref_image, np.abs(image - ref_image).max(axis=-1))
    return rows


def format_table(rows) -> str:
    """The rows as one aligned text table."""
    header = ("scene", "renderer", "mode", "metric", "value", "threshold", "result")
    lines = [header]
    for r in rows:
        value = f"{r.value:.3g}" if r.metric != "reference" else r.note
        result = ("pass" if r.passed else "FAIL") if r.metric != "reference" else "written"
        lines.append((r.scene, r.renderer, r.mode, r.metric, value,
                      f"{r.threshold:.3g}" if r.metric != "reference" else "", result))
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in lines)


def rows_to_json(rows) -> list[dict]:
    return [asdict(r) for r in rows]
