"""The report of a fit: its files (lobe comparison, ``<bsdf>`` snippet, JSON) and the table of many fits."""

from __future__ import annotations

from pathlib import Path

from mitsuba_shade import io
# compare.lobes is being split (measurement, plots); its comparison figure is read from its current place.
from mitsuba_shade.compare import lobes
from mitsuba_shade.errors import OptionError
from mitsuba_shade.fit.problem import FitResult, fitted_bsdf, format_value, load_target

#: Views of the lobe comparison in a report (compare.lobes.VIEWS), and its incident angles.
REPORT_VIEWS = ("polar", "slice", "albedo", "sphere")
REPORT_THETAS = (0, 30, 60, 80)


def report_paths(out_dir, name: str) -> dict:
    """The files a report of target ``name`` writes into ``out_dir``."""
    out_dir = Path(out_dir)
    return {"lobes": out_dir / f"{name}.lobes.png", "metrics": out_dir / f"{name}.lobes.metrics.json",
            "xml": out_dir / f"{name}.xml", "json": out_dir / f"{name}.json"}


def check_report_outputs(out_dir, names, force: bool = False) -> None:
    """Refuse, before any work, a report folder that cannot be written or existing files without ``force``
    (:class:`OptionError`, option ``out_dir``)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OptionError("out_dir", f"report folder '{out_dir}' is a file; give a folder")
    io.check_output_folder(out_dir, f"report folder '{out_dir}'")
    if not force:
        for name in names:
            clash = next((p for p in report_paths(out_dir, name).values() if p.exists()), None)
            if clash is not None:
                raise OptionError("out_dir", f"'{clash}' exists (from an earlier fit); pass {{force}} to overwrite "
                                             "it, or choose another {out_dir} folder", mentions=("force", "out_dir"))


def write_report(result: FitResult, target, out_dir, name: str, force: bool = False) -> dict:
    """The lobe comparison of fit against target (:mod:`compare.lobes`' views and metric),
    the ``<bsdf>`` snippet and the result as JSON, into ``out_dir``; returns the paths."""
    paths = report_paths(out_dir, name)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    target_bsdf = load_target(target)
    values = ", ".join(f"{k}={format_value(v)}" for k, v in result.parameters.items())
    bsdfs = {f"target: {result.target}": target_bsdf, f"fit: {result.model}({values})": fitted_bsdf(result)}
    verdict = "success" if result.success else "no fit"
    title = (f"{result.model} fitted to {result.target}: {result.metric} error {result.error:.3g}, "
             f"relative {result.relative_error:.3g} ({verdict})")
    lobes.compare(bsdfs, paths["lobes"], REPORT_VIEWS, REPORT_THETAS, title=title, force=force, name=name)
    with io.atomic_output(paths["xml"], force) as tmp:
        tmp.write_text(f"<!-- {result.model} fitted to {result.target} ({result.metric} error "
                       f"{result.error:.4g}, relative {result.relative_error:.3g}) -->\n{result.xml}\n")
    with io.atomic_output(paths["json"], force) as tmp:
        tmp.write_text(io.json_text(result.to_json()))
    return paths



def format_table(results: list[FitResult]) -> str:
    """One aligned text table of results: target, model, metric, error, relative error, verdict, time, parameters."""
    header = ("target", "model", "metric", "error", "relative", "result", "time (s)", "parameters")
    lines = [header]
    for r in results:
        params = ", ".join(f"{k}={format_value(v)}" for k, v in r.parameters.items())
        lines.append((r.target, r.model, r.metric, f"{r.error:.4g}", f"{r.relative_error:.3g}",
                      "fit" if r.success else "NO FIT", f"{r.seconds:.2f}", params))
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in lines)
