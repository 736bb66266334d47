"""Animations of time-varying scenes: one frame per time, each through an open shutter.

Frame k of N is rendered at ``t_k = t0 + k (t1 - t0) / (N - 1)`` (a single
frame at ``t0``). The sensor's shutter opens at ``t_k`` and stays open for
``shutter``: the path tracer draws each ray's time uniformly in
``[t_k, t_k + shutter]`` (Mitsuba's ``shutter_open`` / ``shutter_open_time``),
so a frame is the average of the instantaneous appearance over the interval.
The rasterizer (``raster=FREQUENCY``, model ``bsdf``) has no ray times: it
averages ``shutter_samples`` stills at the midpoints of equal sub-intervals.

Frames are written to ``OUTDIR/frame_KKKK.exr`` (linear) and ``.png`` (sRGB)
as each one finishes (atomically), beside ``animation.json``, the settings
they were made with, including a SHA-256 of the scene file and of every
file it reads (meshes, textures, included XML). An interrupted run keeps its
finished frames; a re-run with ``resume`` renders only the missing ones and
refuses, naming what changed, when the settings or any of those files differ. The sequence becomes a GIF or MP4 through imageio (and its ffmpeg
plugin), the optional ``anim`` extra.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mitsuba as mi
import numpy as np

from mitsuba_shade import denoise, io
from mitsuba_shade.tone import ViewTransform
from mitsuba_shade.errors import InputError, OptionError

#: How the messages of :func:`plan` write ``force`` and ``resume`` (the command line writes its flags).
RESUME = {"force": "force=True", "resume": "resume=True"}

MANIFEST = "animation.json"
#: How many frames at most: a typing slip (an extra zero or two) should not start hours of work.
MAX_FRAMES = 100_000
#: Stills averaged per rasterized frame when the shutter is open (the rasterizer has no per-sample time).
RASTER_SHUTTER_SAMPLES = 8
#: Largest |time| and shutter: Mitsuba keeps times in float32 (inf beyond 3.4e38, and t1 - t0 overflows
#: float64 near 1e308); the ``timevarying`` texture's fixed ``time`` has the same bound.
MAX_TIME = 1e12
VIDEO_EXTENSIONS = (".gif", ".mp4")


@dataclass(frozen=True)
class Settings:
    """What a sequence of frames is made with; two runs may share frames only when these agree."""

    scene: str
    frames: int
    t0: float = 0.0
    t1: float = 1.0
    shutter: float = 0.0
    spp: int | None = None
    seed: int = 0
    raster: str | None = None
    defines: dict = field(default_factory=dict)
    resolution: list | None = None
    variant: str = "llvm_ad_rgb"
    #: The PNGs' view transform (``tone.VIEWS`` key) and exposure in stops, and whether they are denoised
    #: (path tracing only; the EXRs never are).
    view: str = "aces"
    exposure: float = 0.0
    denoise: bool = False
    #: ``{file: SHA-256}`` of the scene file and every file it reads (:func:`mitsuba_shade.io.scene_file_hashes`):
    #: an edit of the scene, a mesh, a texture or an included XML makes the finished frames stale.
    #: ``None`` (the default): hashed from ``scene`` and ``defines`` when the settings are made.
    inputs: dict | None = None

    def __post_init__(self):
        if self.inputs is None:
            object.__setattr__(self, "inputs", io.scene_file_hashes(self.scene, self.defines))

    def as_json(self) -> dict:
        return asdict(self)


def check_times(frames, t0, t1, shutter=0.0) -> None:
    """Refuse, naming the option and what is allowed: zero or too many frames, a non-finite time or one beyond
    :data:`MAX_TIME` in magnitude, ``t0 > t1``, a negative, non-finite or too long shutter."""
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= MAX_FRAMES:
        raise OptionError(None, f"{{frames}} is {frames!r}; allowed: an integer from 1 to {MAX_FRAMES}", ("frames",))
    for name, value in (("t0", t0), ("t1", t1), ("shutter", shutter)):
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise OptionError(None, f"{{{name}}} is {value!r}; allowed: a finite number", (name,))
        if abs(value) > MAX_TIME:
            raise OptionError(None, f"{{{name}}} is {value:g}; allowed: a number from {-MAX_TIME:g} to {MAX_TIME:g}",
                              (name,))
    if t0 > t1:
        raise OptionError(None, f"{{t0}} ({t0:g}) is after {{t1}} ({t1:g}); allowed: t0 <= t1", ("t0", "t1"))
    if shutter < 0:
        raise OptionError(None, f"{{shutter}} is {shutter:g}; allowed: a duration >= 0 (0: instantaneous frames)",
                          ("shutter",))


def frame_times(frames: int, t0: float = 0.0, t1: float = 1.0) -> list[float]:
    """``t_k = t0 + k (t1 - t0) / (frames - 1)`` for k = 0 .. frames-1 (``[t0]`` for one frame)."""
    check_times(frames, t0, t1)
    if frames == 1:
        return [float(t0)]
    return [float(t0 + k * (t1 - t0) / (frames - 1)) for k in range(frames)]


def frame_paths(outdir, k: int) -> tuple[Path, Path]:
    """``(EXR, PNG)`` of frame ``k``."""
    stem = Path(outdir) / f"frame_{k:04d}"
    return stem.with_suffix(".exr"), stem.with_suffix(".png")


def existing_frames(outdir) -> list[Path]:
    outdir = Path(outdir)
    return sorted(outdir.glob("frame_*.exr")) + sorted(outdir.glob("frame_*.png")) if outdir.is_dir() else []


def plan(outdir, settings: Settings, force: bool = False, resume: bool = False) -> list[int]:
    """The frames still to render, after refusing what must be refused (before any work).

    Refuses: ``force`` with ``resume``; an output path that is a file or an
    unwritable folder; a folder where a frame or the manifest goes; frames (or
    a manifest) already in ``outdir`` without ``force`` or ``resume``;
    ``resume`` over frames made with other settings. With ``resume`` a frame
    whose EXR and PNG both exist and read as images is skipped; a damaged one is
    rendered again.
    """
    outdir = Path(outdir)
    if force and resume:
        raise OptionError(None, "{force} and {resume} exclude each other: {force} re-renders every frame, "
                          "{resume} keeps the finished ones", RESUME)
    if outdir.exists() and not outdir.is_dir():
        raise InputError(f"output folder '{outdir}' is a file; give a folder for the frames")
    io.check_output_folder(outdir)
    manifest = outdir / MANIFEST
    found = existing_frames(outdir)
    blocked = next((p for p in [manifest, *found] if p.is_dir()), None)
    if blocked is not None:
        raise InputError(f"'{blocked}' is a folder where a frame or the manifest goes; remove it or choose "
                         "another output folder")
    if (found or manifest.exists()) and not (force or resume):
        what = f"{len(found)} frame file(s)" if found else f"'{MANIFEST}'"
        raise OptionError(None, f"output folder '{outdir}' already holds {what}; pass {{resume}} to finish that "
                          "sequence or {force} to render it anew", RESUME)
    todo = list(range(settings.frames))
    if resume and (found or manifest.exists()):
        try:
            stored = json.loads(manifest.read_text())
        except (OSError, ValueError):
            raise OptionError("resume", f"'{manifest}' is missing or unreadable, so the frames in '{outdir}' "
                              "cannot be matched to these settings; use {force} to render them anew", RESUME) from None
        if not isinstance(stored, dict):
            raise OptionError("resume", f"'{manifest}' is not a manifest of frames; use {{force}} to render them anew",
                              RESUME)
        current = settings.as_json()
        changed = sorted(k for k in set(stored) | set(current) if k != "inputs" and stored.get(k) != current.get(k))
        if changed:
            raise OptionError("resume", f"the frames in '{outdir}' were made with other settings "
                              f"({', '.join(changed)} differ); use {{force}} to render them anew", RESUME)
        edited = changed_inputs(stored.get("inputs"), current["inputs"])
        if edited:
            raise OptionError("resume", f"the frames in '{outdir}' were rendered from other file contents "
                              f"({edited}); use {{force}} to render them anew", RESUME)
        todo = [k for k in todo if not all(_readable_image(p) for p in frame_paths(outdir, k))]
    return todo


def changed_inputs(stored, current: dict, limit: int = 3) -> str:
    """What differs between two ``Settings.inputs`` maps, for a message ('' when nothing does).

    ``stored`` may be missing (a manifest written before the hashes were recorded): then the frames cannot be
    shown to match, and that is said.
    """
    if not isinstance(stored, dict):
        return f"'{MANIFEST}' records no content hashes of the scene's files"
    def shown(name):  # relative to the working folder where that is shorter
        relative = os.path.relpath(name)
        return relative if len(relative) < len(name) else name

    parts = []
    for name in sorted(set(stored) | set(current), key=lambda n: (n not in current, n)):
        before, after = stored.get(name), current.get(name)
        if name not in stored:
            parts.append(f"'{shown(name)}' is newly read")
        elif name not in current:
            parts.append(f"'{shown(name)}' is no longer read")
        elif before != after:
            parts.append(f"'{shown(name)}' " + ("is missing" if after is None else "was edited" if before else "appeared"))
    if len(parts) > limit:
        parts = parts[:limit] + [f"{len(parts) - limit} more"]
    return "; ".join(parts)


def _readable_image(path: Path) -> bool:
    """Whether ``path`` is a file that reads as an image (a truncated or foreign file does not)."""
    if not path.is_file():
        return False
    try:
        mi.Bitmap(str(path))
    except RuntimeError:
        return False
    return True


def write_manifest(outdir, settings: Settings, force: bool = True) -> None:
    """Write ``animation.json``; without ``force`` it must not exist yet (a claim on the folder)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    with io.atomic_output(outdir / MANIFEST, force=force) as tmp:
        tmp.write_text(json.dumps(settings.as_json(), indent=1) + "\n")


def set_shutter(scene, open_at: float, duration: float) -> None:
    """Open the first sensor's shutter at ``open_at`` for ``duration`` (0: every ray at ``open_at``)."""
    params = mi.traverse(scene.sensors()[0])
    if "shutter_open" not in params.keys() or "shutter_open_time" not in params.keys():
        raise InputError(f"the scene's sensor ({scene.sensors()[0].class_name()}) has no shutter to open; "
                         "use a perspective or orthographic sensor")
    params["shutter_open"] = float(open_at)
    params["shutter_open_time"] = float(duration)
    params.update()


def raster_renderer(scene):
    """A :class:`mitsuba_shade.raster.Renderer` of ``scene``, to rasterize its frames with (reused across them)."""
    # start-up: the rasterizer (~170 ms) loads only for raster frames; `animate --help` imports this module
    from mitsuba_shade import raster
    from mitsuba_shade.raster.scene import from_mitsuba

    return raster.Renderer(from_mitsuba(scene))


def render_frame(scene, time: float, shutter: float = 0.0, spp=None, seed: int = 0, raster: str | None = None,
                 renderer=None, shutter_samples: int = RASTER_SHUTTER_SAMPLES, denoised: bool = False) -> np.ndarray:
    """One frame at ``time`` through a shutter open for ``shutter``: ``(h, w, 3) float32``, linear.

    ``raster``: a rasterizer frequency (``flat``, ``gouraud``, ``phong``; model ``bsdf``) instead of the
    path tracer; ``renderer`` a :func:`raster_renderer` of the scene, to reuse across frames. ``denoised``: the
    frame will be denoised, so it is path-traced through ``denoise.picture_sensor`` (a box-filtered film).
    """
    if raster is None:
        set_shutter(scene, time, shutter)
        sensor = None
        if denoised:
            sensor = denoise.picture_sensor(scene)
        return np.ascontiguousarray(io.render(scene, spp=spp, seed=seed, sensor=sensor)[..., :3])
    if renderer is None:
        renderer = raster_renderer(scene)
    if shutter == 0:
        return renderer.render(raster, "bsdf", time=time)
    stills = [renderer.render(raster, "bsdf", time=time + (j + 0.5) * shutter / shutter_samples)
              for j in range(shutter_samples)]
    return np.mean(stills, axis=0, dtype=np.float64).astype(np.float32)


def require_imageio(video) -> None:
    """Refuse, before any work, a video output without the optional dependencies it needs."""
    if video is None:
        return
    suffix = Path(video).suffix.lower()
    if suffix not in VIDEO_EXTENSIONS:
        raise InputError(f"video output '{video}' must end in one of {', '.join(VIDEO_EXTENSIONS)}")
    try:
        import imageio  # noqa: F401  (optional: the `anim` extra, checked before any frame)
        if suffix == ".mp4":
            import imageio_ffmpeg  # noqa: F401  (optional: the ffmpeg plugin of the `anim` extra)
    except ImportError as exc:
        raise InputError(f"writing '{video}' needs {exc.name}: pip install 'mitsuba-shade[anim]'") from None


def write_video(path, frames, fps: float = 12.0, force: bool = False) -> Path:
    """Write sRGB ``uint8`` frames ``(h, w, 3)`` as an animated GIF (looping) or an H.264 MP4, atomically.

    MP4 frames are padded to even sizes by repeating the last row/column (yuv420p needs them).
    """
    import imageio.v3 as iio  # optional: the `anim` extra

    path = Path(path)
    frames = np.stack([np.asarray(f, dtype=np.uint8)[..., :3] for f in frames])
    with io.atomic_output(path, force) as tmp:
        if path.suffix.lower() == ".gif":
            iio.imwrite(tmp, frames, extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            h, w = frames.shape[1:3]
            frames = np.pad(frames, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            iio.imwrite(tmp, frames, extension=".mp4", plugin="FFMPEG", fps=fps, codec="libx264",
                        macro_block_size=1)  # imageio's default pixel format is yuv420p
    return path


def render_animation(scene, outdir, settings: Settings, todo, progress=None, replace: bool = True) -> list[Path]:
    """Render the frames ``todo`` of ``settings`` into ``outdir`` (see :func:`plan`); returns every PNG in order.

    Each frame's EXR and PNG are written as soon as it is done, so an interruption keeps them. ``replace``
    false (a first run, neither ``force`` nor ``resume``): the manifest and frames must not exist yet, so a second
    run started on the same folder at the same time stops at the manifest instead of mixing its frames in.
    """
    outdir = Path(outdir)
    write_manifest(outdir, settings, force=replace)
    times = frame_times(settings.frames, settings.t0, settings.t1)
    renderer = raster_renderer(scene) if settings.raster is not None and todo else None
    done = settings.frames - len(todo)
    if progress is not None:
        progress(done, settings.frames)
    view = ViewTransform(settings.view, settings.exposure)
    for k in todo:
        image = render_frame(scene, times[k], settings.shutter, settings.spp, settings.seed, settings.raster,
                             renderer, denoised=settings.denoise)
        exr, png = frame_paths(outdir, k)
        io.write_image(exr, image, force=replace)
        io.write_image(png, display_image(scene, image, settings), force=replace, view=view)
        done += 1
        if progress is not None:
            progress(done, settings.frames)
    return [frame_paths(outdir, k)[1] for k in range(settings.frames)]


def display_image(scene, image, settings: Settings) -> np.ndarray:
    """The linear image a frame's PNG shows: ``image`` itself, or denoised (``settings.denoise``, path tracing)
    with the scene's albedo and normal AOVs at the frame's time (the scene's shutter is already set there)."""
    if not settings.denoise or settings.raster is not None:
        return image
    return denoise.denoise_render(scene, image, seed=settings.seed)


def strip_indices(frames: int, count: int = 5) -> list[int]:
    """``count`` frame indices evenly spread over ``0 .. frames-1``, first and last included (fewer if short)."""
    count = max(1, min(count, frames))
    return sorted({round(k * (frames - 1) / max(count - 1, 1)) for k in range(count)})


#: Characters a strip frame's label needs ("t = 0.27"): its font scale is the largest that fits them, up to
#: STRIP_LABEL_MAX_SCALE (12 px characters: legible at README width without a band taller than a third
#: of a 108-px frame).
STRIP_LABEL_CHARS, STRIP_LABEL_MAX_SCALE = 9, 2


def frame_strip(images, times=None, gap: int = 2) -> np.ndarray:
    """Linear ``(h, w, 3)`` images side by side, separated by ``gap`` white columns: ``(H, W, 3) float32``.

    ``times``: one time per image; each frame then stands under a dark band reading ``t = 0.27``
    (:func:`mitsuba_shade.raster.strip.labelled_strip`'s bitmap font, as large as fits the frame's width).
    """
    from mitsuba_shade.raster import strip  # start-up: loads the whole rasterizer package (~170 ms), see above

    images = [np.asarray(img, np.float32)[..., :3] for img in images]
    if times is not None:
        if len(times) != len(images):
            raise ValueError("frame_strip needs one time per image")
        width = images[0].shape[1]
        scale = max(1, min(STRIP_LABEL_MAX_SCALE, width // (STRIP_LABEL_CHARS * (strip.GLYPH_W + 1) + 4)))
        images = [strip.labelled_strip([image], [f"t = {time:.2f}"], columns=1, scale=scale)
                  for image, time in zip(images, times)]
    h = images[0].shape[0]
    white = np.ones((h, gap, 3), np.float32)
    parts = []
    for k, image in enumerate(images):
        parts += ([white] if k else []) + [image]
    return np.concatenate(parts, axis=1)


def srgb8(image) -> np.ndarray:
    """A linear ``(h, w, 3)`` image as sRGB ``uint8`` (Mitsuba's own conversion, as for PNG output)."""
    bitmap = mi.Bitmap(np.ascontiguousarray(np.asarray(image, np.float32)[..., :3]))
    return np.array(bitmap.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, srgb_gamma=True), copy=True)


def display8(image, view=None) -> np.ndarray:
    """A linear ``(h, w, 3)`` image as display ``uint8`` through ``view`` (a ``tone.ViewTransform``; ``None``:
    plain sRGB, :func:`srgb8`), as its PNG would show it: a video's frames match the PNGs."""
    if view is None:
        return srgb8(image)
    return np.round(view.apply(np.asarray(image, np.float32)[..., :3]) * 255).astype(np.uint8)


def read_png_frames(paths) -> list[np.ndarray]:
    frames = []
    for path in paths:
        bitmap = mi.Bitmap(str(path)).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, srgb_gamma=True)
        frames.append(np.array(bitmap, copy=True))
    return frames
