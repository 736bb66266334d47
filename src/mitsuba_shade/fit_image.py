"""Fit scene parameters to a target image with the differentiable rasterizer, and confirm with the path tracer.

The parameters are named as ``mi.traverse(scene)`` names them (e.g.
``sphere.bsdf.alpha.value``, ``light.intensity.value``). Each step renders the
scene with :meth:`mitsuba_shade.raster.Renderer.render_tensor` (or, for
comparison, Mitsuba's ``prb``), takes the mean squared error against the
target, and moves the parameters with ``mi.ad.Adam``. Both renderers read the
same BSDF objects, so the fitted values go back into the scene as they are, and
the path tracer's render of the fitted scene checks the fit.

Each parameter is optimised in units of its own scale (its starting
magnitude; 1 for roughness and reflectances), so that one learning rate suits
an exponent of 30 and a roughness of 0.3, and it is clamped to its range
after every step, in the parameter's own units (:func:`value_range`): a BSDF
parameter within the bounds its plugin's declaration gives a fit
(:func:`mitsuba_shade.fit.fit_bounds`: the ``Fit`` bounds, else the declared
range), a light's or the vertices' values within :data:`SCENE_RANGES`.

The fit keeps the best iterate, not the last: Adam is not monotone, so the
scene is given the values of the lowest loss evaluated (the values after the
last step included, rendered once more to compare). Ctrl-C (a
``KeyboardInterrupt``, also when Dr.Jit wraps it in a ``RuntimeError`` from a
render) stops the loop at once: the scene gets the best values so far, and
:class:`FitInterrupted`, itself a ``KeyboardInterrupt``, carries the
:class:`FitResult` to the caller, which writes it and exits 130.
"""

from __future__ import annotations

import contextlib
import difflib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsuba_shade
from mitsuba_shade import _registry, io
from mitsuba_shade import declaration as _declaration
from mitsuba_shade.fit.jobs import is_interrupt
from mitsuba_shade.fit.parameters import fit_bounds
from mitsuba_shade.errors import FitInterrupted, InputError, OptionError
from mitsuba_shade.raster import Renderer, from_mitsuba

RENDERERS = ("raster", "prb")
#: Files :func:`run_fit` writes into its folder (checked before any work).
OUTPUTS = ("convergence.png", "fitted.xml", "fitted.json", "start.exr", "fit.exr", "confirm.exr")
#: Seed of the path-traced renders of the start and the fit. ``mitsuba-shade render`` defaults to seed 0 and
#: advances it by 7919 per pass (``io.render``); this value is neither 0 nor a multiple of 7919, so a target
#: rendered by that command does not share their noise, which would understate the error.
CONFIRM_SEED = 104729
#: The most characters of the convergence plot's title line that fit its width.
TITLE_CHARS = 60
#: Bounded learning rate of :func:`run_fit` (in units of each parameter's scale).
MAX_LR = 10.0

#: Ranges of fitted values that no plugin declares (lights, vertex colours), by parameter name, from the
#: declaration module's table of ranges.
SCENE_RANGES = {"intensity": _declaration.NONNEGATIVE, "irradiance": _declaration.NONNEGATIVE,
                "radiance": _declaration.NONNEGATIVE, "vertex_color": _declaration.REFLECTANCE}
#: Keys optimised in units of 1 (their natural scale); others in units of their starting magnitude.
UNIT_SCALE = ("alpha.value", "alpha", "alpha_u.value", "alpha_v.value", "reflectance.value", "reflectance",
              "vertex_color", "position", "vertex_positions", "vertex_normals")


def parameter_name(key: str) -> str:
    """The parameter a ``mi.traverse`` key names: ``sphere.bsdf.alpha.value`` -> ``alpha``."""
    parts = key.split(".")
    return parts[-2] if parts[-1] == "value" and len(parts) > 1 else parts[-1]


def value_range(key: str, plugin: str | None = None):
    """(low, high) of a fitted parameter: from the declaration of ``plugin`` (the BSDF that owns the key,
    :func:`bsdf_plugins`) when it declares the parameter, else :data:`SCENE_RANGES`; (-inf, inf) where
    nothing is known."""
    name = parameter_name(key)
    if plugin is not None:
        declaration = _registry.declaration(plugin)
        if name in declaration.names:
            return fit_bounds(declaration.parameter(name))
    if name in SCENE_RANGES:
        return (SCENE_RANGES[name].low, SCENE_RANGES[name].high)
    return (-math.inf, math.inf)


def plugin_of(bsdf) -> str | None:
    """The declared plugin name of a loaded BSDF: ours by its ``plugin_name``; a Mitsuba built-in by its C++
    class name, which is the plugin's name in CamelCase, with ``Smooth`` before the smooth ones'
    (``RoughConductor`` -> roughconductor, ``SmoothDiffuse`` -> diffuse); ``None`` if undeclared."""
    name = getattr(bsdf, "plugin_name", None)
    if name:
        return name
    known = _registry.declarations()
    lower = bsdf.class_name().lower()
    return next((n for n in (lower, lower.removeprefix("smooth")) if n in known), None)


def bsdf_plugins(scene, params) -> dict:
    """``{key: plugin name}`` for the keys of ``params`` that belong to a shape's BSDF (or its textures)."""
    owners = {}
    for shape in scene.shapes():
        bsdf = shape.bsdf()
        if bsdf is None:
            continue
        inner = mi.traverse(bsdf)
        plugin = plugin_of(bsdf)
        owners[id(bsdf)] = plugin
        owners.update({id(inner.properties[k][2]): plugin for k in inner.keys()})
    return {k: owners[id(params.properties[k][2])] for k in params.keys() if id(params.properties[k][2]) in owners}


def _scale(key: str, value) -> float:
    if any(key == s or key.endswith("." + s) for s in UNIT_SCALE):
        return 1.0
    magnitude = float(np.max(np.abs(np.asarray(value, dtype=np.float64)))) if dr.width(value) else 0.0
    return magnitude if magnitude > 0 else 1.0


def bsdf_parameter_keys(scene, params) -> set:
    """The keys of ``params`` that belong to a shape's BSDF (and its textures): the rasterizer's bsdf model reads them."""
    nodes = set()
    for shape in scene.shapes():
        bsdf = shape.bsdf()
        if bsdf is None:
            continue
        inner = mi.traverse(bsdf)
        nodes.add(id(bsdf))
        nodes.update(id(inner.properties[k][2]) for k in inner.keys())
    return {k for k in params.keys() if id(params.properties[k][2]) in nodes}


def check_keys(scene, params, keys, parameter_map, renderer: str = "raster") -> list:
    """The keys, each checked: known (else the nearest keys are named), floating point, differentiable, and read
    by the rasterizer (a BSDF parameter or one of ``parameter_map``). Raises InputError.

    Mitsuba flags some parameters non-differentiable for its own renderers (a point light's ``position``):
    the rasterizer reads those of ``parameter_map`` itself and differentiates them, so they are refused only
    for ``renderer='prb'`` (whose backward pass would fail on them)."""
    if not keys:
        raise OptionError("keys", "needs at least one key, e.g. sphere.bsdf.alpha.value")
    all_keys = list(params.keys())
    readable = bsdf_parameter_keys(scene, params) | set(parameter_map)
    seen = []
    for key in keys:
        if key in seen:
            raise OptionError("keys", f"names '{key}' twice")
        seen.append(key)
        if key not in all_keys:
            near = difflib.get_close_matches(key, all_keys, n=3, cutoff=0.4)
            hint = f"; nearest: {', '.join(near)}" if near else f"; differentiable keys: {', '.join(sorted(readable))}"
            raise InputError(f"unknown parameter '{key}'{hint}")
        value, flags = params[key], params.flags(key)
        floating = dr.is_array_v(value) and dr.is_float_v(value) and dr.is_jit_v(value)
        non_differentiable = bool(flags & mi.ParamFlags.NonDifferentiable)
        if not floating or flags & mi.ParamFlags.ReadOnly or (non_differentiable and key not in parameter_map):
            raise InputError(f"parameter '{key}' is not differentiable ({type(value).__name__}); "
                             "choose a BSDF parameter, a light's intensity or position, or vertex data")
        if non_differentiable and renderer != "raster":
            raise OptionError(None, f"parameter '{key}' is not differentiable by Mitsuba's {renderer}; "
                              "fit it with {renderer} raster", ("renderer",))
        if key not in readable:
            choices = ", ".join(sorted(readable)) or "none"
            raise InputError(f"the rasterizer does not read parameter '{key}', so it cannot fit it; "
                             f"fittable keys of this scene: {choices}")
    return seen


def film_size(scene):
    return tuple(int(v) for v in scene.sensors()[0].film().crop_size())


def check_target(target: np.ndarray, scene, label: str = "target") -> np.ndarray:
    """The target as (h, w, 3) float32: refused if its size is not the film's, or with NaN/Inf/negative pixels."""
    target = np.asarray(target, dtype=np.float32)
    if target.ndim == 2:
        target = target[..., None]
    if target.shape[-1] == 1:
        target = np.repeat(target, 3, axis=-1)
    if target.ndim != 3 or target.shape[-1] < 3:
        raise InputError(f"{label} must be an RGB image, got an array of shape {target.shape}")
    target = target[..., :3]
    width, height = film_size(scene)
    if target.shape[:2] != (height, width):
        raise InputError(f"{label} is {target.shape[1]}x{target.shape[0]} pixels but the scene's film is "
                         f"{width}x{height}; render the target at the film's size")
    bad = ~np.isfinite(target)
    if bad.any():
        raise InputError(f"{label} has {int(bad.any(axis=-1).sum())} pixels that are NaN or Inf; "
                         "a fit against them would be NaN")
    if (target < 0).any():
        raise InputError(f"{label} has negative pixels; radiance must be >= 0")
    return np.ascontiguousarray(target)


def _as_list(value):
    array = np.asarray(value, dtype=np.float64).ravel()
    return [float(v) for v in array]


@dataclass
class FitResult:
    """What :func:`fit` did.

    values, start : dict key -> list of float (fitted, and starting values)
    losses : list of float, the loss of each completed iteration (before its step)
    diverged_at : int or None, the iteration whose loss or parameters were NaN/Inf (the fit
        stopped there and kept the best parameters before it)
    best_iteration : int, which values ``values`` are (1-based): iteration k's are those whose loss is
        ``losses[k - 1]``; ``len(losses) + 1`` means the values after the last step (loss ``final_loss``);
        0 when no iteration completed (the start is kept)
    best_loss : float, the loss of ``values`` (NaN when no iteration completed)
    final_loss : float or None, the loss of the values after the last step (None if not evaluated:
        divergence, interruption)
    interrupted : bool, Ctrl-C stopped the fit (see :class:`FitInterrupted`)
    seconds : float, wall time of the loop; step_seconds : median time of one step
    image : (h, w, 3) float32, the renderer's image at the fitted values
    """

    values: dict
    start: dict
    losses: list = field(default_factory=list)
    diverged_at: int | None = None
    best_iteration: int = 0
    best_loss: float = math.nan
    final_loss: float | None = None
    interrupted: bool = False
    seconds: float = 0.0
    step_seconds: float = 0.0
    image: np.ndarray | None = None


def fit(scene, target, keys, iterations: int = 100, lr: float = 0.05, shading: str = "phong",
        renderer: str = "raster", spp: int = 4, ssaa: int = 1, progress=None, seed: int = 0) -> FitResult:
    """Optimise ``keys`` of ``scene`` so that its render matches ``target``; the scene keeps the fitted values.

    Parameters
    ----------
    scene : mi.Scene (its parameters are changed in place)
    target : (h, w, 3) array, linear radiance at the film's size (see :func:`check_target`)
    keys : list of ``mi.traverse`` keys (see :func:`check_keys`)
    iterations : int >= 1; lr : float > 0, Adam's learning rate in units of each parameter's scale
    shading : the rasterizer's frequency; renderer : 'raster' or 'prb' (Mitsuba's differentiable
        path tracer, direct light only, ``spp`` samples per pixel and step)
    progress : callable(iteration, iterations, loss) or None

    Raises :class:`FitInterrupted` on Ctrl-C during the loop, after giving the scene the best values so far.
    """
    if renderer not in RENDERERS:
        raise InputError(f"unknown renderer '{renderer}'; allowed: {', '.join(RENDERERS)}")
    for name, value in (("iterations", iterations), ("spp", spp)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(f"{name} must be an integer >= 1, got {value!r}")
    if isinstance(lr, bool) or not isinstance(lr, (int, float, np.number)) or not (math.isfinite(lr) and lr > 0):
        raise InputError(f"lr must be a finite number > 0, got {lr!r}")
    raster_scene = from_mitsuba(scene)
    params = mi.traverse(scene)
    keys = check_keys(scene, params, keys, raster_scene.parameter_map, renderer)
    target = check_target(target, scene)
    height, width = target.shape[:2]
    target_tensor = mi.TensorXf(target.ravel(), shape=target.shape)
    rasterizer = Renderer(raster_scene) if renderer == "raster" else None
    integrator = mi.load_dict({"type": "prb", "max_depth": 2}) if renderer == "prb" else None
    scales = {k: _scale(k, params[k]) for k in keys}
    plugins = bsdf_plugins(scene, params)
    ranges = {k: value_range(k, plugins.get(k)) for k in keys}
    start = {k: _as_list(params[k]) for k in keys}
    optimizer = mi.ad.Adam(lr=lr)
    for key in keys:
        optimizer[key] = type(params[key])(params[key]) * (1.0 / scales[key])

    def apply(values):
        for key in keys:
            params[key] = values[key] * scales[key]
        params.update()

    def render():
        if rasterizer is not None:
            return rasterizer.render_tensor(shading=shading, model="bsdf", ssaa=ssaa, params=params)
        image = mi.render(scene, params, integrator=integrator, spp=spp, seed=seed + len(result.losses))
        return image[:, :, :3] if image.shape[2] > 3 else image

    def loss_of(image) -> float:
        loss = dr.mean(dr.square(image - target_tensor), axis=None)
        return loss, float(loss.numpy().ravel()[0]) if dr.is_array_v(loss) else float(loss)

    def snapshot():
        return {k: dr.detach(type(params[k])(params[k])) for k in keys}

    result = FitResult(values={}, start=start)
    best = snapshot()  # the start, kept if no iteration completes
    step_times = []
    begin = time.perf_counter()
    try:
        for iteration in range(iterations):
            step_start = time.perf_counter()
            apply(optimizer)
            loss, value = loss_of(render())
            if not math.isfinite(value):
                result.diverged_at = iteration
                break
            rendered = snapshot()
            dr.backward(loss)
            optimizer.step()
            for key in keys:  # the range is in the parameter's units; the optimiser's are divided by its scale
                low, high = ranges[key]
                optimizer[key] = dr.clip(optimizer[key], low / scales[key], high / scales[key])
            dr.eval(optimizer)
            result.losses.append(value)
            if not value >= result.best_loss:  # also the first (best_loss NaN)
                best, result.best_loss, result.best_iteration = rendered, value, iteration + 1
            step_times.append(time.perf_counter() - step_start)
            if progress is not None:
                progress(iteration + 1, iterations, value)
            # An overflowing gradient makes Adam's next values NaN: stop before the BSDFs are given them (a
            # plugin refuses NaN in params.update(), a built-in would render NaN).
            if not all(np.all(np.isfinite(np.asarray(dr.ravel(optimizer[key])))) for key in keys):
                result.diverged_at = iteration + 1
                break
        if result.diverged_at is None and result.losses:
            # The last step's values were never rendered: render them once, and keep them only if better.
            with dr.suspend_grad():
                apply({k: dr.detach(optimizer[k]) for k in keys})
                _, result.final_loss = loss_of(render())
            if math.isfinite(result.final_loss) and result.final_loss <= result.best_loss:
                best, result.best_loss, result.best_iteration = snapshot(), result.final_loss, len(result.losses) + 1
    except BaseException as exc:
        if not is_interrupt(exc):
            raise
        result.interrupted = True
    result.seconds = time.perf_counter() - begin
    result.step_seconds = float(np.median(step_times)) if step_times else 0.0
    for key in keys:
        params[key] = best[key]
    params.update()
    result.values = {k: _as_list(params[k]) for k in keys}
    if rasterizer is not None:
        result.image = rasterizer.render_tensor(shading=shading, model="bsdf", ssaa=ssaa, params=params).numpy()
    if result.interrupted:
        raise FitInterrupted(result)
    return result


def image_loss(image, target) -> float:
    """The fit's loss, mean((image - target)^2), in float32 as :func:`fit` takes it (so Inf where it overflows)."""
    difference = np.asarray(image, np.float32)[..., :3] - np.asarray(target, np.float32)[..., :3]
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.mean(np.square(difference), dtype=np.float32))


def check_start(image, target) -> None:
    """Refuse (InputError) a start whose loss is already NaN or Inf: no step could improve on it."""
    if not math.isfinite(image_loss(image, target)):
        raise InputError("the loss of the starting values is NaN or Inf in float32 (the scene's radiance or the "
                         "target's pixels are too large to compare); scale the scene's lights or the target down")


def relative_rmse(image, target) -> float:
    """sqrt(mean((image - target)^2)) / sqrt(mean(target^2)): 0 for a perfect match."""
    image, target = np.asarray(image, np.float64)[..., :3], np.asarray(target, np.float64)[..., :3]
    norm = math.sqrt(float(np.mean(target ** 2)))
    return math.sqrt(float(np.mean((image - target) ** 2))) / (norm if norm > 0 else 1.0)


def xml_snippet(values: dict, data_file: str = "fitted.json") -> str:
    """The fitted values as Mitsuba XML elements, each under a comment naming its ``mi.traverse`` key; vertex
    data (more than 3 values) is named by a comment pointing to ``data_file``, which holds every value."""
    lines = ["<!-- parameters fitted by mitsuba-shade fit-image; paste each into the object its key names -->"]
    for key, value in values.items():
        parts = key.split(".")
        name = parts[-2] if parts[-1] == "value" and len(parts) > 1 else parts[-1]
        lines.append(f"<!-- {key} -->")
        if len(value) == 1:
            lines.append(f'<float name="{name}" value="{value[0]:.6g}"/>')
        elif len(value) == 3 and name == "position":
            lines.append(f'<point name="{name}" x="{value[0]:.6g}" y="{value[1]:.6g}" z="{value[2]:.6g}"/>')
        elif len(value) == 3:
            lines.append(f'<rgb name="{name}" value="{value[0]:.6g}, {value[1]:.6g}, {value[2]:.6g}"/>')
        else:
            lines.append(f"<!-- {len(value)} values (vertex data): see \"parameters\" in {data_file} -->")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- the whole job: check, fit, confirm, write

def _no_bar(label: str, unit: str = "spp"):
    """A progress bar that draws nothing (the default of :func:`run_fit`)."""
    return contextlib.nullcontext(lambda done, total: None)


@dataclass
class FitImageRun:
    """What :func:`run_fit` did, for its caller to print.

    result : the :class:`FitResult`; keys : the fitted keys
    written : list of Path, the files written (``json_path`` last, if given)
    record : dict, the content of ``fitted.json``
    start_error, raster_error, confirm_error : relative RMSE against the target of the path-traced start,
        the renderer's fit and the path-traced fitted scene (``confirm_error`` None without confirmation)
    kept : str, which values were kept ("the start", "iteration K", "the values after the last step")
    interrupted : str or None, where Ctrl-C stopped the job ("iteration K" or "the confirmation")
    """

    result: FitResult
    keys: list
    written: list
    record: dict
    start_error: float
    raster_error: float
    confirm_error: float | None
    kept: str
    interrupted: str | None = None


def check_outputs(out_dir, force: bool = False, json_path=None) -> dict:
    """``{name: path}`` of :data:`OUTPUTS` in ``out_dir``, each refused (InputError) if it exists without
    ``force``; ``json_path`` (if given) checked too. Runs before any work."""
    folder = Path(out_dir)
    io.check_output_folder(folder)
    paths = {name: folder / name for name in OUTPUTS}
    for path in paths.values():
        if path.exists() and not force:
            raise OptionError(None, f"output '{path}' exists; pass {{force}} to overwrite it", io.FORCE)
    if json_path is not None:
        io.check_output(json_path, force, extensions=(".json",))
    return paths


def convergence_plot(path, result: FitResult, label: str, force: bool = False) -> None:
    """The loss per iteration (log scale), the kept values marked; the title says if the fit was interrupted."""
    from mitsuba_shade.compare.plotting import pyplot  # matplotlib: the optional `plot` extra

    losses = result.losses
    plt = pyplot("convergence plot")
    figure, axes = plt.subplots(figsize=(5, 3.2), dpi=100)
    axes.semilogy(range(1, len(losses) + 1), losses, color="C0", label="loss")
    if result.best_iteration and math.isfinite(result.best_loss) and result.best_loss > 0:
        axes.semilogy([result.best_iteration], [result.best_loss], "o", color="C3",
                      label=f"kept: iteration {result.best_iteration}")
        axes.legend(fontsize=8)
    label = label if len(label) <= TITLE_CHARS else label[:TITLE_CHARS - 1] + "…"
    if result.interrupted:
        label += f"\ninterrupted (Ctrl-C) at iteration {len(losses)}"
    axes.set_xlabel("iteration")
    axes.set_ylabel("loss (mean squared error)")
    axes.set_title(label, fontsize=9)
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    with io.atomic_output(path, force) as tmp:
        figure.savefig(tmp, format="png")
    plt.close(figure)


def run_fit(scene_path, target_path, keys, out_dir, *, variant: str = "llvm_ad_rgb", iterations: int = 100,
            lr: float = 0.05, shading: str = "phong", renderer: str = "raster", spp: int = 4,
            confirm_spp: int = 64, defines=None, json_path=None, force: bool = False, bar=_no_bar,
            on_iteration=None) -> FitImageRun:
    """Check everything, fit ``keys`` of the scene file to the target image, confirm by path tracing, write.

    Parameters
    ----------
    scene_path, target_path : the scene XML and the target image (.exr linear or .png sRGB, the film's size)
    keys : list of ``mi.traverse`` keys, or a comma-separated str (see :func:`check_keys`)
    out_dir : folder of :data:`OUTPUTS`; json_path : also write ``fitted.json`` there (or None)
    variant : an RGB JIT variant, made active after the file checks
    iterations, lr, shading, renderer, spp : as :func:`fit` (``lr`` in (0, :data:`MAX_LR`])
    confirm_spp : samples per pixel of the path-traced start and confirmation
    defines : ``{name: value}`` of the scene's ``$name`` parameters
    bar : ``bar(label, unit)`` -> a context manager yielding ``progress(done, total)`` (a progress bar)
    on_iteration : callable(iteration, iterations, loss) or None

    Every check (outputs, options, files, keys, memory, the start's loss) runs before the fit; refusals are
    :class:`~mitsuba_shade.errors.InputError` or :class:`~mitsuba_shade.errors.OptionError` naming the
    parameter. The outputs are written whatever happened: a diverged fit writes the best finite values
    (``result.diverged_at``), and Ctrl-C (during the fit or the confirmation) writes the best values so far
    and returns with ``interrupted`` set (no ``confirm.exr`` if the confirmation did not finish), so the caller
    decides how to stop. With ``force`` a stale output of an earlier run (a plot, a confirmation) is removed.
    """
    from mitsuba_shade.raster import Renderer, from_mitsuba  # the rasterizer imports this module's peers

    if isinstance(keys, str):
        keys = [k.strip() for k in keys.split(",") if k.strip()]
    if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not 0 < lr <= MAX_LR:
        raise OptionError("lr", f"must be in (0, {MAX_LR:g}], got {lr!r}")
    paths = check_outputs(out_dir, force, json_path)
    defines = dict(defines or {})
    scene_path = io.check_scene_path(scene_path)
    target_path = Path(target_path)
    if not target_path.is_file():
        raise InputError(f"target image '{target_path}' "
                         f"{'is a folder' if target_path.is_dir() else 'does not exist'}; give an .exr or .png file")
    if target_path.suffix.lower() not in (".exr", ".png"):
        raise InputError(f"target image '{target_path}' must be .exr or .png")
    try:
        mitsuba_shade.set_variant(variant)
    except ImportError as exc:  # what Dr.Jit raises for a backend it cannot start
        raise OptionError("variant", f"cannot use '{variant}': {exc}") from None

    scene = io.load_scene(scene_path, defines)
    try:
        target = io.read_image(target_path)
    except RuntimeError as exc:
        raise InputError(f"cannot read target image '{target_path}': {io.mitsuba_error_message(exc)}") from None
    target = check_target(target, scene, f"target '{target_path}'")
    raster_scene = from_mitsuba(scene)
    params = mi.traverse(scene)
    keys = check_keys(scene, params, keys, raster_scene.parameter_map, renderer)
    io.pass_size(scene, confirm_spp)  # the confirmation's memory check, before the fit runs
    if renderer == "prb":  # each step renders spp samples per pixel in one pass
        sensor = scene.sensors()[0]
        io.check_render_memory(*film_size(scene), spp, int(sensor.film().base_channels_count()) + 2)

    start_image = Renderer(raster_scene).render_tensor(shading=shading, params=params).numpy()
    check_start(start_image, target)
    with bar("path trace (start)", "spp") as progress:
        start_render = io.render(scene, spp=confirm_spp, seed=CONFIRM_SEED, progress=progress)
    start_error = relative_rmse(start_render, target)

    interrupt = None
    with bar(f"fit ({renderer})", "it") as progress:
        def step(done, total, loss):
            if on_iteration is not None:
                on_iteration(done, total, loss)
            progress(done, total)

        try:
            result = fit(scene, target, keys, iterations, lr, shading, renderer, spp, progress=step)
        except FitInterrupted as exc:  # the scene holds the best values so far: write them, then stop
            result, interrupt = exc.result, f"iteration {len(exc.result.losses) + 1}"
    fitted_image = result.image if result.image is not None else Renderer(from_mitsuba(scene)).render_tensor(
        shading=shading, params=mi.traverse(scene)).numpy()
    kept = ("the start" if not result.best_iteration else "the values after the last step"
            if result.best_iteration > len(result.losses) else f"iteration {result.best_iteration}")

    confirm = None
    if interrupt is None:
        try:
            with bar("path trace (confirm)", "spp") as progress:
                confirm = io.render(scene, spp=confirm_spp, seed=CONFIRM_SEED, progress=progress)
        except BaseException as exc:  # Ctrl-C here keeps the finished fit
            if not is_interrupt(exc):
                raise
            interrupt = "the confirmation"
    record = {"scene": str(scene_path), "target": str(target_path), "renderer": renderer,
              "parameters": result.values, "start": result.start, "losses": result.losses,
              "iterations": len(result.losses), "best_iteration": result.best_iteration,
              "best_loss": result.best_loss if result.best_iteration else None,
              "final_loss": result.final_loss if result.final_loss is not None and math.isfinite(
                  result.final_loss) else None,
              "interrupted": interrupt is not None,
              "diverged_at_iteration": None if result.diverged_at is None else result.diverged_at + 1,
              "fit_seconds": result.seconds, "step_seconds": result.step_seconds, "confirm": None}
    raster_error = relative_rmse(fitted_image, target)
    confirm_error = None
    if confirm is not None:
        confirm_error = relative_rmse(confirm, target)
        record["confirm"] = {"spp": confirm_spp, "relative_rmse": confirm_error,
                             "start_relative_rmse": start_error, "raster_relative_rmse": raster_error}

    io.write_image(paths["start.exr"], start_image, force=force)
    io.write_image(paths["fit.exr"], fitted_image, force=force)
    if confirm is not None:
        io.write_image(paths["confirm.exr"], confirm, force=force)
    if result.losses:
        convergence_plot(paths["convergence.png"], result, f"{renderer} fit of {', '.join(keys)}", force)
    with io.atomic_output(paths["fitted.xml"], force) as tmp:
        tmp.write_text(xml_snippet(result.values, "fitted.json"))
    text = json.dumps(record, indent=2, allow_nan=False) + "\n"
    with io.atomic_output(paths["fitted.json"], force) as tmp:
        tmp.write_text(text)
    written = [paths[n] for n in OUTPUTS if (n != "convergence.png" or result.losses)
               and (n != "confirm.exr" or confirm is not None)]
    if force:  # no stale file of an earlier run stays beside these
        for path in set(paths.values()) - set(written):
            path.unlink(missing_ok=True)
    if json_path is not None:
        with io.atomic_output(json_path, force) as tmp:
            tmp.write_text(text)
        written.append(Path(json_path))
    return FitImageRun(result, keys, written, record, start_error, raster_error, confirm_error, kept, interrupt)
