"""``mitsuba-shade report``: one static HTML page with every check's results.

The page (``OUT/index.html``) gathers

* the verification battery (:mod:`mitsuba_shade.compare.verify`) as a table,
  and every plugin the registry discovers with its verify rows (:func:`plugins_table`),
* the regression renders (:mod:`mitsuba_shade.compare.regress`) as a table and
  reference / render / difference thumbnails,
* the ready-made BRDF lobe comparisons (:func:`mitsuba_shade.demo.demo_comparisons`)
  with their metrics,
* the teaching figures (:mod:`mitsuba_shade.compare.figures`),

and says when, where and with which versions it was made. It opens offline:
plain HTML with a small inline style sheet, no script, font or style sheet from
the network; every image lies in ``OUT`` (written there, or copied into
``OUT/images/``) and is referenced by a relative path, so the folder can be
moved, zipped or served as is. All text is HTML-escaped.

The page builder is generic: a :class:`Section` holds :class:`Table` s and
:class:`Image` s with captions, and :func:`render_page` turns sections into
HTML. The ``*_section`` functions turn each tool's results into a section;
the ``gather_*`` functions run the tool. A gatherer whose module is not
installed yields a section that says "not available: ..." on the page; any
other error is an error.
"""

from __future__ import annotations

import datetime
import html
import importlib
import math
import os
import platform
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import drjit as dr
import mitsuba as mi

import mitsuba_shade
from mitsuba_shade import _registry, io
from mitsuba_shade.errors import OptionError

#: The sections of a full report, in page order.
SECTIONS = ("verify", "regress", "lobes", "figures")
#: Sub-folders of the output folder that the gatherers and the builder write.
SECTION_FOLDERS = {"verify": None, "regress": "regress", "lobes": "lobes", "figures": "figures"}
IMAGES_FOLDER = "images"
#: The repository's scenes (the regression set and the lobe comparisons' materials).
SCENES_DIR = Path(__file__).resolve().parents[3] / "scenes"


# ---------------------------------------------------------------------------
# the page's content


@dataclass
class Table:
    """A table: ``rows`` of cell texts; ``passed[i]`` colours row i (True green, False red, None plain)."""
    columns: list[str]
    rows: list[list[str]]
    passed: list[bool | None] | None = None
    caption: str = ""

    def __post_init__(self):
        if self.passed is None:
            self.passed = [None] * len(self.rows)
        if len(self.passed) != len(self.rows):
            raise ValueError(f"table '{self.caption}': {len(self.rows)} rows but {len(self.passed)} pass/fail marks")
        for i, row in enumerate(self.rows):
            if len(row) != len(self.columns):
                raise ValueError(f"table '{self.caption}': row {i} has {len(row)} cells, "
                                 f"the header {len(self.columns)}")


@dataclass
class Image:
    """An image file shown on the page with its caption.

    ``thumbnail``: drawn 160 px high, a link to the full size; ``pixelated``: scaled
    without smoothing (renders compared pixel by pixel; not for plots).
    """
    path: Path
    caption: str
    thumbnail: bool = False
    pixelated: bool = False


@dataclass
class Group:
    """Images shown side by side under one heading (e.g. reference, render, difference), then its tables."""
    title: str
    images: list[Image]
    passed: bool | None = None
    text: str = ""
    tables: list[Table] = field(default_factory=list)


@dataclass
class ColourScale:
    """A colour bar drawn in CSS (no image): ``colours`` (r, g, b in 0..1, sRGB) at ``stops`` (ascending),
    ``labels`` {stop: text} under it, ``title`` beside it."""
    stops: Sequence[float]
    colours: Sequence[Sequence[float]]
    labels: dict
    title: str


@dataclass
class Section:
    """A part of the page: a heading, an introduction, then tables and image groups.

    ``unavailable``: the reason the section has no content (shown on the page).
    """
    name: str
    title: str
    text: str = ""
    tables: list[Table] = field(default_factory=list)
    groups: list[Group] = field(default_factory=list)
    unavailable: str | None = None
    scale: ColourScale | None = None

    @property
    def passed(self) -> bool | None:
        """False if any marked row or group failed, True if all marked ones passed, None if none is marked."""
        marks = [m for t in self.tables for m in t.passed if m is not None]
        marks += [g.passed for g in self.groups if g.passed is not None]
        return all(marks) if marks else None


# ---------------------------------------------------------------------------
# HTML


STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 140em; padding: 0 1.5em; color: #222; }
h1 { margin-bottom: 0.2em; }
h2 { border-bottom: 2px solid #ccc; padding-bottom: 0.2em; margin-top: 2em; }
.meta { color: #555; font-size: 0.9em; }
.meta td { padding: 0 1em 0 0; }
table.data { border-collapse: collapse; margin: 0.8em 0; font-size: 0.85em; }
table.data th, table.data td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; }
table.data th { background: #eee; }
table.data td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.pass td, .pass { background: #e3f4e1; }
tr.fail td, .fail { background: #f8d7d5; }
span.badge { padding: 0.1em 0.5em; border-radius: 0.3em; font-weight: bold; }
span.badge.pass { color: #1d6b1a; } span.badge.fail { color: #a3261d; }
.note { background: #fff4d6; border-left: 4px solid #e0b000; padding: 0.5em 1em; }
.groups { display: grid; grid-template-columns: repeat(auto-fill, minmax(26em, 1fr)); gap: 0.8em;
          margin: 0.8em 0; align-items: start; }
.groups.wide { grid-template-columns: repeat(auto-fill, minmax(40em, 1fr)); }
.group { border: 1px solid #ccc; padding: 0.5em; border-radius: 0.3em; min-width: 0; }
.group p { font-size: 0.8em; margin: 0.2em 0; }
.group table.data { font-size: 0.75em; }
details.passes > summary { cursor: pointer; font-weight: bold; margin: 0.8em 0; }
.scale { display: flex; align-items: center; gap: 0.8em; font-size: 0.8em; margin: 0.6em 0; }
.scale .bar { position: relative; width: 24em; height: 1em; border: 1px solid #888; margin-bottom: 1.3em; }
.scale .bar span { position: absolute; top: 1.15em; transform: translateX(-50%); white-space: nowrap; }
.group.fail { border-color: #a3261d; }
.group h3 { font-size: 0.95em; margin: 0 0 0.4em 0; }
figure { display: inline-block; margin: 0.2em; vertical-align: top; }
figure img { max-width: 100%; image-rendering: auto; }
figure.thumb img { height: 80px; width: auto; max-width: 100%; object-fit: contain; }
img.pixelated { image-rendering: pixelated; }
figure.full { display: block; }
figcaption { font-size: 0.8em; color: #444; max-width: 60em; }
figure.thumb figcaption { max-width: 9em; }
"""


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _status(passed: bool | None) -> str:
    return "" if passed is None else (" pass" if passed else " fail")


def _badge(passed: bool | None) -> str:
    if passed is None:
        return ""
    return f' <span class="badge{_status(passed)}">{"pass" if passed else "FAIL"}</span>'


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return text in ("-", "nan")
    return True


def _table_html(table: Table) -> str:
    out = ['<table class="data">']
    if table.caption:
        out.append(f"<caption>{_e(table.caption)}</caption>")
    out.append("<tr>" + "".join(f"<th>{_e(c)}</th>" for c in table.columns) + "</tr>")
    for row, passed in zip(table.rows, table.passed):
        cells = "".join(f'<td{" class=num" if _looks_numeric(str(c)) else ""}>{_e(c)}</td>' for c in row)
        out.append(f'<tr class="{_status(passed).strip()}">{cells}</tr>' if passed is not None
                   else f"<tr>{cells}</tr>")
    out.append("</table>")
    return "\n".join(out)


def _image_html(image: Image, src: str) -> str:
    kind = "thumb" if image.thumbnail else "full"
    pixelated = ' class="pixelated"' if image.pixelated else ""
    img = f'<img src="{_e(src)}" alt="{_e(image.caption)}"{pixelated}>'
    if image.thumbnail:
        img = f'<a href="{_e(src)}">{img}</a>'
    return f'<figure class="{kind}">{img}<figcaption>{_e(image.caption)}</figcaption></figure>'


def _hex(colour) -> str:
    return "#" + "".join(f"{round(255 * min(max(float(c), 0.0), 1.0)):02x}" for c in colour)


def _scale_html(scale: ColourScale) -> str:
    lo, hi = float(scale.stops[0]), float(scale.stops[-1])
    where = lambda x: 100.0 * (float(x) - lo) / (hi - lo)  # noqa: E731
    gradient = ", ".join(f"{_hex(c)} {where(x):.1f}%" for x, c in zip(scale.stops, scale.colours))
    ticks = "".join(f'<span style="left: {where(x):.1f}%">{_e(t)}</span>' for x, t in scale.labels.items())
    return (f'<div class="scale"><span>{_e(scale.title)}</span>'
            f'<div class="bar" style="background: linear-gradient(to right, {gradient})">{ticks}</div></div>')


def _group_html(g: Group, image_src: Callable[[Path], str]) -> str:
    out = [f'<div class="group{_status(g.passed)}"><h3>{_e(g.title)}{_badge(g.passed)}</h3>']
    if g.text:
        out.append(f"<p>{_e(g.text)}</p>")
    out += [_image_html(im, image_src(im.path)) for im in g.images]
    out += [_table_html(t) for t in g.tables]
    out.append("</div>")
    return "\n".join(out)


def _groups_html(groups: Sequence[Group], image_src: Callable[[Path], str]) -> str:
    """The cards in a grid as wide as the page: failures first, then the unmarked ones, then the passes,
    folded into a closed <details> (a calm row need not be scrolled past to find a failure)."""
    failed = [g for g in groups if g.passed is False]
    plain = [g for g in groups if g.passed is None]
    passed = [g for g in groups if g.passed is True]
    wide = " wide" if any(not im.thumbnail for g in plain for im in g.images) else ""
    out = []
    if failed or plain:
        out.append(f'<div class="groups{wide}">')
        out += [_group_html(g, image_src) for g in failed + plain]
        out.append("</div>")
    if passed:
        out.append(f'<details class="passes"><summary>{len(passed)} passing</summary><div class="groups">')
        out += [_group_html(g, image_src) for g in passed]
        out.append("</div></details>")
    return "\n".join(out)


def render_page(sections: Sequence[Section], meta: dict, image_src: Callable[[Path], str]) -> str:
    """The page's HTML: a header with ``meta`` (label -> value), a summary, then each section.

    ``image_src(path)`` gives the relative URL of an image.
    """
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           "<title>mitsuba-shade report</title>", f"<style>{STYLE}</style>", "</head>", "<body>",
           "<h1>mitsuba-shade report</h1>", '<table class="meta">']
    out += [f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in meta.items()]
    out.append("</table>")
    out.append('<h2 id="summary">Summary</h2><ul>')
    for s in sections:
        state = "not available" if s.unavailable else ""
        out.append(f'<li><a href="#{_e(s.name)}">{_e(s.title)}</a>{_badge(s.passed)}'
                   f'{" — " + _e(state) if state else ""}</li>')
    out.append("</ul>")
    for s in sections:
        out.append(f'<h2 id="{_e(s.name)}">{_e(s.title)}{_badge(s.passed)}</h2>')
        if s.unavailable:
            out.append(f'<p class="note">not available: {_e(s.unavailable)}</p>')
        if s.text:
            out.append(f"<p>{_e(s.text)}</p>")
        out += [_table_html(t) for t in s.tables]
        if s.scale is not None and s.groups:
            out.append(_scale_html(s.scale))
        if s.groups:
            out.append(_groups_html(s.groups, image_src))
    out += ["</body>", "</html>", ""]
    return "\n".join(out)


# ---------------------------------------------------------------------------
# sections from each tool's results


def _num(value, spec=".3g") -> str:
    if value is None:
        return "-"
    value = float(value)
    if math.isnan(value):
        return "nan"
    return format(value, spec)


def verify_section(rows, variant: str | None = None, seconds: float | None = None) -> Section:
    """The verification table from :class:`mitsuba_shade.compare.verify.Row` s."""
    table = Table(
        ["plugin", "configuration", "reference", "eval err", "pdf err", "sample err", "chi2 p", "max albedo",
         "result", "note"],
        [[r.plugin, r.configuration, r.reference, _num(r.eval_error), _num(r.pdf_error), _num(r.sample_error),
          _num(r.chi2_p), _num(r.albedo), "pass" if r.passed else "FAIL", r.note] for r in rows],
        [bool(r.passed) for r in rows])
    failed = sum(not r.passed for r in rows)
    text = (f"Each plugin configuration against Mitsuba's built-in reference (largest relative error of eval, "
            f"pdf and sample), the chi-square test of its sampling and its largest directional albedo: "
            f"{len(rows)} rows, {len(rows) - failed} passed, {failed} failed")
    if variant:
        text += f", variant {variant}"
    if seconds is not None:
        text += f", {seconds:.1f} s"
    return Section("verify", "Verification (mitsuba-shade verify)", text + ".", tables=[table])


def plugins_table(rows, plugins=None) -> Table:
    """One row per BSDF plugin the registry discovers (``plugins``: only these), from its declaration:
    its parameters and capabilities, and how many of the verify ``rows`` are its own. A plugin without a
    verify row, or with a failed one, is marked failed: the page shows a plugin that ``verify`` does not
    check yet instead of leaving it out."""
    mine: dict[str, list] = {}
    for r in rows:
        mine.setdefault(r.plugin, []).append(bool(r.passed))
    table_rows, passed = [], []
    for name, decl in _registry.declarations().items():
        if decl.builtin or decl.kind != "bsdf" or (plugins and name not in plugins):
            continue
        checks = mine.get(name, [])
        capabilities = [k for k, v in vars(decl.capabilities).items() if v is True]
        table_rows.append([name, ", ".join(decl.names), ", ".join(capabilities) or "-", str(len(checks)),
                           "pass" if checks and all(checks) else "FAIL",
                           "" if checks else "no verify configuration"])
        passed.append(bool(checks) and all(checks))
    return Table(["plugin", "parameters", "capabilities", "verify rows", "result", "note"], table_rows, passed,
                 caption="The plugins the registry discovers (their declarations) and their verify rows")


def regression_scale() -> ColourScale:
    """The difference thumbnails' colour bar: :func:`mitsuba_shade.compare.regress.false_colour`'s stops, in
    multiples of each row's own threshold (one bar serves every row)."""
    from mitsuba_shade.compare import regress  # start-up: a heavy module; commands/report imports this one at its top

    top = regress.SCALE_MAX
    return ColourScale(regress.SCALE_STOPS, regress.SCALE_COLOURS,
                       {0.0: "0", 1.0: "1x threshold", 2.0: "2x", top: f"\u2265{top:g}x"},
                       "difference, in multiples of the row's threshold:")


def regression_section(rows) -> Section:
    """The regression table and, per row that has them, reference / render / difference thumbnails.

    ``rows``: :class:`mitsuba_shade.compare.regress.RegressionRow` s (image paths as strings). The
    difference images are expected on the fixed scale of :func:`regression_scale` (what
    ``run_regression`` writes); failed rows come first, in the table and among the cards, and the
    passing cards are folded away.
    """
    rows = sorted(rows, key=lambda r: bool(r.passed))  # failures first; stable
    table = Table(["scene", "renderer", "mode", "metric", "value", "threshold", "result", "note"],
                  [[r.scene, r.renderer, r.mode, r.metric, _num(r.value, ".3g"), _num(r.threshold, ".3g"),
                    "pass" if r.passed else "FAIL", r.note] for r in rows],
                  [bool(r.passed) for r in rows])
    groups = []
    for r in rows:
        images = [Image(Path(p), label, thumbnail=True, pixelated=True)
                  for p, label in ((r.reference, "reference"), (r.image, "render"),
                                   (r.difference, "difference")) if p]
        if images:
            groups.append(Group(f"{r.scene}: {r.mode}", images, bool(r.passed),
                                f"{r.metric} {_num(r.value, '.3g')} (threshold {_num(r.threshold, '.3g')})"))
    failed = sum(not r.passed for r in rows)
    text = (f"Each scene's path-traced render and rasterizer modes against the stored references: "
            f"{len(rows)} rows, {len(rows) - failed} passed, {failed} failed.")
    return Section("regress", "Regression renders (mitsuba-shade regress)", text, tables=[table], groups=groups,
                   scale=regression_scale())


def _metric_table(comparison) -> Table | None:
    metrics = comparison.metrics or {}
    if not metrics:
        return None
    angles = sorted({float(a) for per_angle in metrics.values() for a in per_angle})
    rows = []
    for pair, per_angle in metrics.items():
        values = {float(a): v for a, v in per_angle.items()}
        rows.append([pair] + [_num(values.get(a), ".3g") for a in angles])
    return Table(["pair"] + [f"θi = {a:g}°" for a in angles], rows,
                 caption=f"{comparison.title}: relative L2 difference (cosine-weighted over the hemisphere)")


def lobes_section(comparisons) -> Section:
    """Each :class:`mitsuba_shade.compare.lobes.Comparison`: its figure and its metrics table."""
    tables, groups = [], []
    for c in comparisons:
        table = _metric_table(c)
        if table is not None:
            tables.append(table)
        groups.append(Group(c.title or c.name, [Image(Path(c.figure), c.title or c.name)]))
    return Section("lobes", "BRDF lobe comparisons (mitsuba-shade lobes)",
                   "The ready-made comparisons of the demo, materials read from the scene files.",
                   tables=tables, groups=groups)


def _value_text(value) -> str:
    """A figure's number for a table cell: floats to 3 significant digits, lists comma-separated."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return _num(value)
    if isinstance(value, (list, tuple)):
        return ", ".join(_value_text(v) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{k} {_value_text(v)}" for k, v in value.items())
    return str(value)


def numbers_table(numbers: dict, caption: str = "") -> Table:
    """A teaching figure's numbers as a two-column table; a dict value becomes one row per key
    (``name: key``). Every float to 3 significant digits, nothing cut off."""
    rows = []
    for name, value in (numbers or {}).items():
        if isinstance(value, dict):
            rows += [[f"{name}: {k}", _value_text(v)] for k, v in value.items()]
        else:
            rows.append([str(name), _value_text(value)])
    return Table(["quantity", "value"], rows, caption=caption)


def figures_section(figures) -> Section:
    """Each teaching :class:`mitsuba_shade.compare.figures.Figure` with its caption and its numbers as a table."""
    groups = []
    for f in figures:
        tables = [numbers_table(f.numbers)] if f.numbers else []
        groups.append(Group(f.title, [Image(Path(f.path), f.caption)], tables=tables))
    return Section("figures", "Teaching figures (mitsuba-shade figures)",
                   "The phenomena of a shading course, measured.", groups=groups)


def unavailable_section(name: str, title: str, module: str, exc: ImportError) -> Section:
    return Section(name, title, unavailable=f"module {module} is not installed ({exc})")


def _import_optional(module: str):
    """Import ``module``; ``None`` only if that very module (not one it imports) is missing."""
    try:
        return importlib.import_module(module), None
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        return None, exc


# ---------------------------------------------------------------------------
# gatherers: run a tool, return its section


def gather_verify(out_dir: Path, force: bool = False, variant: str | None = None, plugins=None) -> Section:
    """Run the verification battery (``plugins``: only these plugins' rows) in the active variant."""
    from mitsuba_shade.compare import verify  # start-up: ~0.65 s (trimesh, SciPy), paid only when verify rows run

    checks = [c for c in verify.all_checks() if not plugins or c.plugin in plugins]
    start = time.perf_counter()
    rows = verify.run_checks(checks)
    section = verify_section(rows, variant, time.perf_counter() - start)
    section.tables.append(plugins_table(rows, plugins))
    return section


def gather_regress(out_dir: Path, force: bool = False, variant: str | None = None) -> Section:
    """Run the regression set at its default size, keeping every row's images in ``OUT/regress``."""
    title = "Regression renders (mitsuba-shade regress)"
    regress, missing = _import_optional("mitsuba_shade.compare.regress")
    if regress is None:
        return unavailable_section("regress", title, "mitsuba_shade.compare.regress", missing)
    scenes = sorted(SCENES_DIR.glob("*.xml"))
    # plain false-colour differences (one shared colour bar on the page), not a matplotlib figure per row
    rows = regress.run_regression(scenes, out=Path(out_dir) / SECTION_FOLDERS["regress"],
                                  variant=variant or "llvm_ad_rgb", keep_images=True, difference_figures=False)
    return regression_section(rows)


def gather_lobes(out_dir: Path, force: bool = False, variant: str | None = None) -> Section:
    """The demo's lobe comparisons, written into ``OUT/lobes``."""
    title = "BRDF lobe comparisons (mitsuba-shade lobes)"
    demo = importlib.import_module("mitsuba_shade.demo")
    if not hasattr(demo, "demo_comparisons"):
        return Section("lobes", title, unavailable="mitsuba_shade.demo has no demo_comparisons")
    return lobes_section(demo.demo_comparisons(SCENES_DIR, Path(out_dir) / SECTION_FOLDERS["lobes"], force=force))


def gather_figures(out_dir: Path, force: bool = False, variant: str | None = None) -> Section:
    """The teaching figures, written into ``OUT/figures``."""
    title = "Teaching figures (mitsuba-shade figures)"
    figures, missing = _import_optional("mitsuba_shade.compare.figures")
    if figures is None:
        return unavailable_section("figures", title, "mitsuba_shade.compare.figures", missing)
    return figures_section(figures.make_figures(Path(out_dir) / SECTION_FOLDERS["figures"], force=force))


GATHERERS = {"verify": gather_verify, "regress": gather_regress, "lobes": gather_lobes, "figures": gather_figures}


# ---------------------------------------------------------------------------
# the page


def metadata(variant: str | None = None) -> dict:
    """When, where and with what the page was made."""
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    return {
        "generated": now,
        "machine": f"{platform.node()} ({platform.system()} {platform.machine()}, {os.cpu_count()} cores)",
        "variant": variant or mi.variant() or "-",
        "versions": f"mitsuba-shade {mitsuba_shade.__version__}, mitsuba {mi.__version__}, "
                    f"drjit {dr.__version__}, Python {platform.python_version()}",
    }


def check_report_output(out_dir: Path, force: bool = False, names=SECTIONS) -> Path:
    """Refuse, before any work, an output folder that holds a report and no ``force``.

    Checks ``OUT/index.html`` and the folders the sections write into
    (``images/``, ``regress/``, ``lobes/``, ``figures/``): without ``force``
    none of them may exist. Returns the path of the page.
    """
    out_dir = Path(out_dir)
    index = io.check_output(out_dir / "index.html", force, extensions=(".html",))
    if not force:
        folders = [IMAGES_FOLDER] + [SECTION_FOLDERS[n] for n in names if SECTION_FOLDERS.get(n)]
        for folder in folders:
            if (out_dir / folder).exists():
                raise OptionError(None, f"output '{out_dir / folder}' exists (an earlier report); "
                                  "pass {force} to overwrite it, or choose another output folder", io.FORCE)
    return index


def _image_sources(out_dir: Path, force: bool):
    """``src(path)``: the page-relative URL of ``path``; an image outside ``out_dir`` is copied into ``images/``."""
    out_dir = Path(out_dir).resolve()
    copied: dict[Path, str] = {}

    def src(path: Path) -> str:
        path = Path(path).resolve()
        if not path.is_file():
            raise io.InputError(f"report: image '{path}' does not exist")
        if path.is_relative_to(out_dir):
            return path.relative_to(out_dir).as_posix()
        if path not in copied:
            name = path.name
            used = set(copied.values())
            stem, n = path.stem, 1
            while f"{IMAGES_FOLDER}/{name}" in used:
                n += 1
                name = f"{stem}-{n}{path.suffix}"
            target = out_dir / IMAGES_FOLDER / name
            with io.atomic_output(target, force) as tmp:
                shutil.copyfile(path, tmp)
            copied[path] = f"{IMAGES_FOLDER}/{name}"
        return copied[path]

    return src


#: Prefix of the hidden folder inside ``OUT`` where a report is built before it is published.
STAGE_PREFIX = ".report-partial-"


def build_report(out_dir: Path, force: bool = False, progress=None, sections=None, *,
                 variant: str | None = None) -> Path:
    """Write the report page ``out_dir/index.html``; returns its path.

    ``sections``: section names of :data:`SECTIONS` (run by their gatherer) and/or
    ready :class:`Section` objects, in page order; default all of :data:`SECTIONS`.
    ``progress(done, total)`` is called after each section (e.g. a
    :class:`mitsuba_shade.commands._common.ProgressBar`). ``variant`` is named on
    the page (default: the active one); the gatherers run in the active variant.

    The report is built in a hidden folder inside ``out_dir``
    (``.report-partial-XXXXXXXX``) and published only when the page is done
    (:func:`_publish`): each section folder is moved into ``out_dir`` whole,
    ``index.html`` last. An interrupted or failed run leaves no report files
    (the hidden folder is removed on any exit), so a rerun is not refused as an
    earlier report; ``force`` replaces an earlier report's files whole.
    """
    out_dir = Path(out_dir)
    sections = list(SECTIONS if sections is None else sections)
    for s in sections:
        if not isinstance(s, Section) and s not in GATHERERS:
            raise io.InputError(f"report: unknown section {s!r}; choose from {', '.join(SECTIONS)}")
    names = [s for s in sections if isinstance(s, str)]
    index = check_report_output(out_dir, force, names)

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(dir=out_dir, prefix=STAGE_PREFIX))
    except OSError as exc:
        raise io.InputError(f"cannot write the report into '{out_dir}': {exc.strerror or exc}") from None
    try:
        done = []
        for i, s in enumerate(sections):
            done.append(s if isinstance(s, Section) else GATHERERS[s](stage, force=force, variant=variant))
            if progress:
                progress(i + 1, len(sections))
        page = render_page(done, metadata(variant), _image_sources(stage, force=False))
        (stage / index.name).write_text(page, encoding="utf-8")
        _publish(stage, out_dir, force)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return index


def _publish(stage: Path, out_dir: Path, force: bool) -> None:
    """Move the built report from ``stage`` into ``out_dir``: every folder and file whole, ``index.html`` last.

    Without ``force`` an entry that appeared in ``out_dir`` meanwhile (another run) is kept and
    :class:`InputError` raised; with it, an earlier report's folder is replaced whole (no stale files
    of it stay). Each move is a rename on one file system.
    """
    mode = 0o777 & ~io.current_umask()
    entries = sorted((p for p in stage.iterdir() if p.name != "index.html"), key=lambda p: p.name)
    for entry in entries + [stage / "index.html"]:
        target = out_dir / entry.name
        if entry.is_dir():
            os.chmod(entry, mode)  # mkdtemp-like folders are private; a published one gets the usual mode
            if target.exists() or target.is_symlink():
                if not force:
                    raise OptionError(None, f"output '{target}' was created by another process while the report "
                                      "was built; it was kept: pass {force} to replace it", io.FORCE)
                old = stage / f".replaced-{entry.name}"
                os.replace(target, old)  # removed with the stage folder
            os.replace(entry, target)
        else:
            os.chmod(entry, 0o666 & ~io.current_umask())
            io.publish(entry, target, force)
