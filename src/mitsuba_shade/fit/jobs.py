"""Many fits: the targets of a command line, one fit as a plain-data job, and the run over local processes or Dask."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mitsuba as mi

import mitsuba_shade
from mitsuba_shade import merl
from mitsuba_shade.compare import parallel
from mitsuba_shade.errors import InputError, OptionError
from mitsuba_shade.fit.optimizers import DEFAULT_LEARNING_RATE, DEFAULT_OPTIMIZER, check_optimizer
from mitsuba_shade.fit.options import parse_assignments, parse_names
from mitsuba_shade.fit.parameters import check_options, model_parameters, parse_model
from mitsuba_shade.fit.problem import FitResult, fit, load_model, load_target
from mitsuba_shade.spec import looks_like_spec, read_bsdf_argument, shown


@dataclass
class Target:
    """One target: ``text`` as given (or the file), ``name`` a file-name-safe label for its report files."""

    text: str
    name: str
    merl: bool = False

    def source(self):
        """What :func:`load_target` takes: the MERL path or the spec text."""
        return self.text


def report_name(text: str) -> str:
    """A file-name-safe report name for a target given as ``text`` (a spec or a path)."""
    keep = "".join(c if c.isalnum() or c in "-_.=" else "_" for c in text)
    return keep.strip("._") or "target"


def expand_targets(items, check_files: bool = True) -> list[Target]:
    """Command-line targets -> :class:`Target` list, each checked without Mitsuba.

    An item is a MERL ``.binary`` file, a folder (its ``*.binary`` files,
    sorted; none is an error), a ``TYPE:name=value,...`` spec or an XML/JSON
    spec file. Report names are the file stems or the spec made file-safe;
    two targets with one name are refused. With ``check_files`` each MERL
    file is read and checked (:func:`mitsuba_shade.merl.read`: size,
    dimensions, truncation, NaN/Inf, no data) before any fit starts, about
    0.1 s per file, so a bad file in a folder stops the run before any work.
    """
    targets = []
    for item in items:
        path = Path(item)
        if looks_like_spec(str(item)):  # TYPE:...: decided on the text, before any file-system call
            read_bsdf_argument(str(item))
            targets.append(Target(str(item), report_name(str(item))))
            continue
        try:
            is_dir = path.is_dir()
        except (OSError, ValueError) as exc:  # a name too long for the OS, a NUL in it
            raise InputError(f"target '{shown(item)}': {getattr(exc, 'strerror', None) or exc}") from None
        if is_dir:
            found = sorted(path.glob("*.binary"))
            if not found:
                raise InputError(f"folder '{item}' holds no MERL .binary file")
            targets += [Target(str(p), p.stem, True) for p in found]
        elif str(item).lower().endswith(".binary"):
            if not path.is_file():
                raise InputError(f"MERL file '{item}' {'is not a file' if path.exists() else 'does not exist'}")
            targets.append(Target(str(path), path.stem, True))
        else:
            source = read_bsdf_argument(str(item))
            targets.append(Target(str(item), path.stem if source.kind != "spec" else report_name(str(item))))
    if not targets:
        raise InputError("no target to fit")
    if check_files and any(t.merl for t in targets):
        for t in targets:
            if t.merl:
                merl.read(t.text)
    names = [t.name for t in targets]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise InputError(f"two targets share the report name '{dupes[0]}'; give each target once")
    return targets


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is Ctrl-C: a ``KeyboardInterrupt``, or an error whose cause or context chain holds one
    (Dr.Jit raises ``RuntimeError: drjit.custom(<_RenderOp>) ...`` from a render that was interrupted)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def fit_job(job: dict) -> dict:
    """Fit one target described by plain data (for local processes and Dask workers): returns :meth:`FitResult.to_json`.

    ``job``: ``variant``, ``target`` (spec text or MERL path), ``name`` and the
    keyword arguments of :func:`fit` (``model``, ``init``, ``fix``, ``metric``,
    ``iterations``, ``threshold``). It imports ``mitsuba_shade`` first (LLVM
    is chosen before Dr.Jit loads: importing this module imports the package first) and sets the variant itself.
    """
    mitsuba_shade.set_variant(job["variant"])
    keys = ("model", "init", "fix", "metric", "iterations", "threshold", "optimizer", "learning_rate")
    result = fit(job["target"], target_label=job.get("label"), **{k: job[k] for k in keys if k in job})
    return result.to_json()


def result_from_json(data: dict) -> FitResult:
    return FitResult(**data)


def fit_many(targets: list[Target], variant: str = "llvm_ad_rgb", workers: int | None = None,
             scheduler: str | None = None, progress=None, on_result=None, **options) -> list[FitResult]:
    """Fit every target (in-process, ``workers`` local processes or a Dask cluster); results in the targets' order.

    ``on_result(index, result)``, if given, is called with each :class:`FitResult` as soon as its fit
    finishes (``index`` into ``targets``), so that a caller can write it before the others end: Ctrl-C
    (``KeyboardInterrupt`` from here) then loses only the fits still running.

    ``options``: :func:`fit`'s ``model``, ``init``, ``fix``, ``metric``,
    ``iterations``, ``threshold``, ``optimizer``, ``learning_rate``; they are checked
    once here, before any job starts.
    """
    if workers is not None and scheduler is not None:
        raise OptionError("workers", "{workers} and {scheduler} exclude each other: local processes or a Dask cluster",
                          mentions=("workers", "scheduler"))
    model = parse_model(options.get("model", "cooktorrance"))
    check_optimizer(options.get("optimizer", DEFAULT_OPTIMIZER), options.get("learning_rate", DEFAULT_LEARNING_RATE))
    parameters = model_parameters(model)
    start = check_options(parameters, parse_assignments(options.get("init")), parse_names(options.get("fix")))
    if mi.variant() is not None:  # the model's settings, checked once here rather than in every job
        load_model(model, parameters, start)
        for target in targets:  # and each spec target loads (its file was read by expand_targets), before any fit
            if not target.merl:
                load_target(target.source())
    jobs = [{"variant": variant, "target": t.source(), "label": t.text, **options} for t in targets]
    results = [None] * len(jobs)

    def finished(i, row):
        results[i] = result_from_json(row)
        if on_result is not None:
            on_result(i, results[i])

    parallel.run_jobs(fit_job, jobs, workers, scheduler, progress, on_result=finished)  # connects (or refuses) first
    return results


