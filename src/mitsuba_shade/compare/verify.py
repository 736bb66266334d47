"""``mitsuba-shade verify``: the plugins' self-check against Mitsuba's built-ins.

Every row drives one plugin configuration and, where one exists, its
reference through :mod:`mitsuba_shade.compare.bsdf_checks` and records

* the largest relative error of ``eval``, ``pdf`` and ``sample`` (sampled
  direction, pdf and weight, with identical sample inputs) against the reference,
* the chi-square p-value of ``sample`` against ``pdf`` (at 45 degrees), after
  the rest of the sampling battery (``eval_pdf == (eval, pdf)``, weight ==
  eval/pdf; :func:`~mitsuba_shade.compare.bsdf_checks.sampling_battery`),
* the largest directional albedo over incident angles (the furnace), and
* pass/fail against the limits of :mod:`mitsuba_shade.compare.references`,
  the same limits and configurations the test suite uses.

The ``merl`` rows tabulate a built-in and a plugin into a temporary MERL file
and compare the table, read back by the plugin, with its source within the
tabulation error (relative L2 of ``f cos``, not :data:`MATCH_TOL`: a table
interpolates between its samples), then run its sampling battery.

The command prints one table, optionally writes the same rows as JSON, and
exits with status 1 when any row fails. It runs in well under two minutes on
two CPU cores (JIT kernel compilation dominates).
"""

from __future__ import annotations

import importlib
import json
import math
import re
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable
from xml.etree import ElementTree

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsuba_shade
from mitsuba_shade import _registry, merl
from mitsuba_shade import spec as spec_module
from mitsuba_shade.compare import bsdf_checks as bc
from mitsuba_shade.compare import lobes
from mitsuba_shade.compare import references as ref
from mitsuba_shade.compare.references import (  # noqa: F401  (re-exported: verify's limits)
    CHI2_SIGNIFICANCE as SIGNIFICANCE,
    MATCH_TOL,
    N_PAIRS,
    NOISE_FLOOR,
    RGB,
)
from mitsuba_shade.declaration import BUILTINS, Declaration, Verification
from mitsuba_shade.errors import InputError, OptionError
from mitsuba_shade.io import reraise_interrupt

#: Samples per furnace estimate (standard error ~2e-4).
N_FURNACE = 200_000
FURNACE_ANGLES_DEG = (0.0, 45.0, 80.0)
CHI2_ANGLE_DEG = 45.0
#: weight == eval/pdf also at a near-grazing angle, where Smith's G1(wi) < 1
#: (at 45 degrees it is exactly 1 for alpha <= 0.6 in Beckmann's rational form,
#: which hides a weight missing its 1/G1(wi)).
CONSISTENCY_ANGLES_DEG = (45.0, 80.0)
#: A comparison must see at least this many pairs where the reference is
#: non-zero (and samples with a non-zero reference weight): a match on an empty
#: selection proves nothing.
MIN_COMPARED = N_PAIRS // 100


@dataclass
class Row:
    plugin: str
    configuration: str
    reference: str
    eval_error: float | None = None
    pdf_error: float | None = None
    sample_error: float | None = None
    chi2_p: float | None = None
    albedo: float | None = None
    passed: bool = False
    note: str = ""
    seconds: float = 0.0


@dataclass
class Check:
    """One row to compute: ``run()`` fills a :class:`Row`."""
    plugin: str
    configuration: str
    reference: str
    run: Callable[["Row"], None]
    tags: tuple = field(default_factory=tuple)


# ---------------------------------------------------------------------------
# building blocks


def _load(kind, params):
    return mi.load_dict({"type": kind, **params})


def _context(component=None):
    ctx = mi.BSDFContext()
    if component is not None:
        ctx.component = component
    return ctx


def _describe(params) -> str:
    def value(v):
        if isinstance(v, dict):
            return "rgb(" + ",".join(f"{c:g}" for c in v["value"]) + ")"
        return f"{v:g}" if isinstance(v, float) else str(v)

    return ", ".join(f"{k}={value(v)}" for k, v in params.items()) or "defaults"


def _grey_or_rgb(value, default):
    """A reflectance parameter (float or ``RGB(...)`` dict) as three floats."""
    if value is None:
        value = default
    if isinstance(value, dict):
        return np.asarray(value["value"], np.float64)
    return np.full(3, float(value))


def _fill_reference(row, bsdf, reference, ctx=None, ctx_reference=None, pairs=None, tol=MATCH_TOL):
    r = bc.compare_to_reference(bsdf, reference, n=N_PAIRS, seed=7, ctx=ctx, floor=NOISE_FLOOR,
                                ctx_reference=ctx_reference, pairs=pairs)
    row.eval_error = max(r["eval"], r["eval_pdf"])
    row.pdf_error = r["pdf"]
    row.sample_error = max(r["sample_wo"], r["sample_pdf"], r["sample_weight"])
    compared = r["n_nonzero"] >= MIN_COMPARED and r["n_valid_samples"] >= MIN_COMPARED
    if not compared:
        row.note += f" only {r['n_nonzero']} non-zero pairs / {r['n_valid_samples']} valid samples compared;"
    return compared and max(row.eval_error, row.pdf_error, row.sample_error) <= tol


def _fill_chi2(row, bsdf, ctx=None, res=ref.CHI2_RES, reference=None):
    """The sampling battery at CHI2_ANGLE_DEG; the row shows its chi-square p-value.

    With a ``reference`` BSDF, weight == eval/pdf may be off by as much as it
    is for the reference itself (a float32 limit of the formula both share:
    e.g. GGX at alpha 0.02 sampled from D cos, 9e-4 in roughconductor too).
    """
    battery = bc.sampling_battery(bsdf, CONSISTENCY_ANGLES_DEG, ctx=ctx, n_pairs=N_PAIRS, chi2_res=res,
                                  chi2_angles_deg=[CHI2_ANGLE_DEG])
    row.chi2_p = battery.min_chi2_p
    tol = ref.CONSISTENCY_TOL
    if reference is not None:
        own = 0.0
        for theta in CONSISTENCY_ANGLES_DEG:
            wi = bc.spherical_to_vector(math.radians(theta)).astype(np.float32)
            own = max(own, *bc.sampling_consistency(reference, wi, n=N_PAIRS, seed=2, ctx=ctx)[:2])
        if own >= tol:
            tol = own * (1 + 1e-3)
            row.note += f" weight/pdf consistency bound {tol:.1e}, the reference's own;"
    problems = battery.failures(tol=tol)
    for problem in problems:
        row.note += f" {problem.splitlines()[0]};"
    return not problems


def _fill_furnace(row, bsdf, limit=1.0):
    """Directional albedo at FURNACE_ANGLES_DEG; ``limit`` a float or one value per channel."""
    worst, ok = 0.0, True
    for theta in FURNACE_ANGLES_DEG:
        albedo, se = bc.directional_albedo(bsdf, math.radians(theta), n=N_FURNACE, seed=5)
        worst = max(worst, float(albedo.max()))
        ok &= bool((albedo <= np.asarray(limit) + ref.FURNACE_SIGMAS * se + ref.FURNACE_SLACK).all())
    row.albedo = worst
    return ok


# ---------------------------------------------------------------------------
# the battery: every plugin the registry finds, in the configurations its declaration pairs
# with a reference (``DECLARATION.verification``); nothing here names a plugin.


def _resolve(path: str):
    """``"module:function"`` -> the function (a declared float64 reference)."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def _changed(params: dict, changes: dict) -> dict:
    """``params`` with ``changes`` applied (a value ``None`` removes the parameter)."""
    out = {**params, **changes}
    return {k: v for k, v in out.items() if v is not None}


def _value(declaration, config: dict, name: str):
    """A parameter of a row: the configuration's value, else the declared default (grey: a float)."""
    value = config.get(name, declaration.parameter(name).default)
    if isinstance(value, dict):
        channels = value["value"]
        if len(set(channels)) != 1:
            raise ValueError(f"the float64 reference takes a grey '{name}', the configuration gives {channels}")
        value = channels[0]
    return value


def _tol(entry) -> float:
    return MATCH_TOL if entry.tol is None else entry.tol


def _fill_common(row, entry, plugin, config, bsdf, reference=None):
    """The declared sampling battery and furnace of a row (``entry.chi2``, ``entry.furnace``)."""
    ok = True
    if entry.chi2:
        ok &= _fill_chi2(row, bsdf, res=_chi2_res(config),
                         reference=reference if entry.reference_consistency else None)
    if entry.furnace is not False:
        white = bsdf if entry.furnace is True else _load(plugin, _changed(config, entry.furnace))
        ok &= _fill_furnace(row, white)
    return ok


def _run_builtin(row, declaration, entry, config, own):
    bsdf = _load(declaration.name, config)
    reference = _load(entry.reference, own if entry.reference_parameters is None else entry.reference_parameters)
    ctx = None if entry.component is None else _context(entry.component)
    pairs = bc.upper_hemisphere_pairs(N_PAIRS, seed=5) if entry.upper else None
    ok = _fill_reference(row, bsdf, reference, ctx=ctx, pairs=pairs, tol=_tol(entry))
    return ok & _fill_common(row, entry, declaration.name, config, bsdf, reference)


def _run_formula(row, declaration, entry, config, own):
    bsdf = _load(declaration.name, config)
    formula = _resolve(entry.reference)
    wi, wo = bc.random_direction_pairs(N_PAIRS, seed=9)
    e = bc.evaluate(bsdf, wi, wo)
    value, pdf = formula(wi, wo, *(_value(declaration, config, a) for a in entry.arguments))
    row.eval_error = bc.max_relative_error(e["eval"], np.repeat(value[:, None], 3, 1), NOISE_FLOOR)
    row.pdf_error = bc.max_relative_error(e["pdf"], pdf, NOISE_FLOOR)
    n_lit = int((value > NOISE_FLOOR).sum())
    ok = max(row.eval_error, row.pdf_error) <= _tol(entry) and n_lit >= MIN_COMPARED
    row.note += f" eval/pdf vs {entry.reference.rpartition(':')[2]} on {n_lit} lit pairs;"
    return ok & _fill_common(row, entry, declaration.name, config, bsdf)


def _run_render(row, declaration, entry, config, own):
    images = [bc.render_array(mi.load_dict(bc.sphere_scene({"type": kind, **params}, 32, 32, 8)), seed=1)
              for kind, params in ((declaration.name, config), (entry.reference, own))]
    diff = float(np.abs(images[0] - images[1]).max())
    row.eval_error = diff / max(1.0, float(images[1].max()))
    row.note += f" rendered image, max abs pixel difference {diff:.2e};"
    return row.eval_error <= _tol(entry) and images[1].max() > 0


def _run_albedo(row, declaration, entry, config, own):
    bsdf = _load(declaration.name, config)
    reference = _load(entry.reference, own if entry.reference_parameters is None else entry.reference_parameters)
    worst, albedo = 0.0, 0.0
    for theta in FURNACE_ANGLES_DEG + (85.0,):
        a, _ = bc.directional_albedo(bsdf, math.radians(theta), n=N_FURNACE, seed=2)
        b, _ = bc.directional_albedo(reference, math.radians(theta), n=N_FURNACE, seed=2)
        worst = max(worst, float(abs(a - b).max()))
        albedo = max(albedo, float(a.max()))
    row.albedo = albedo
    row.note += f" full BSDF: max albedo difference {worst:.3f} (bound {_tol(entry):g});"
    return worst <= _tol(entry) and _fill_common(row, entry, declaration.name, config, bsdf)


def _run_vcavity(row, declaration, entry, config, own):
    bsdf = _load(declaration.name, config)
    smith = _load(declaration.name, {k: v for k, v in config.items() if k != "shadowing"})
    row.eval_error, n_lit = bc.vcavity_ratio_error(bsdf, smith, config, N_PAIRS, seed=8)
    ok = row.eval_error <= _tol(entry) and n_lit >= MIN_COMPARED
    row.note += f" eval error: ratio to smith vs G_vcav/(G1 G1) on {n_lit} lit pairs;"
    return ok & _fill_common(row, entry, declaration.name, config, bsdf)


def _run_fresnel_ratio(row, declaration, entry, config, own):
    bsdf = _load(declaration.name, config)
    # the glossy lobe alone against the F = 1 lobe times the declared F(wi.h) in float64
    glossy = {k: v for k, v in config.items() if k != "diffuse_reflectance"}
    unit = {k: v for k, v in glossy.items() if k not in ("fresnel", *entry.arguments)}
    formula = _resolve(entry.reference)
    arguments = [_value(declaration, config, a) for a in entry.arguments]
    row.eval_error, n_lit = bc.fresnel_ratio_error(_load(declaration.name, glossy), _load(declaration.name, unit),
                                                   lambda c: formula(c, *arguments), N_PAIRS, seed=3)
    ok = row.eval_error <= _tol(entry) and n_lit >= MIN_COMPARED
    row.note += f" eval error: glossy lobe over the F = 1 lobe vs {entry.reference.rpartition(':')[2]}(wi.h);"
    return ok & _fill_common(row, entry, declaration.name, config, bsdf)


def _run_plastic_base(row, declaration, entry, config, own):
    bsdf = _load(declaration.name, config)
    plastic = _load(entry.reference, own if entry.reference_parameters is None else entry.reference_parameters)
    eta = float(config["int_ior"])
    row.eval_error, factor, n_lit = bc.plastic_base_error(bsdf, plastic, eta, N_PAIRS, seed=6)
    ok = row.eval_error <= _tol(entry) and n_lit >= MIN_COMPARED
    row.note += (f" diffuse part = plastic's x eta^2 (1 - fdr_int) = {factor:.4f} (no 1/eta^2, no"
                 " re-reflection under the coating);")
    return ok & _fill_common(row, entry, declaration.name, config, bsdf)


def _run_band_table(row, declaration, entry, config, own):
    rho = _grey_or_rgb(config.get("reflectance"), declaration.parameter("reflectance").default)
    config = {**config, "reflectance": ref.RGB(*rho)}
    bsdf = _load(declaration.name, config)
    bands = config.get("bands", declaration.parameter("bands").default)
    smooth = config.get("smooth", declaration.parameter("smooth").default)
    ks = _grey_or_rgb(config.get("specular_reflectance"), declaration.parameter("specular_reflectance").default)
    has_highlight = bool(ks.any())
    # eval against the float64 band table rho Q(cos theta_o) / pi plus the highlight band
    row.eval_error, n_lit = bc.toon_band_error(bsdf, rho, bands, smooth, N_PAIRS, seed=4,
                                               ks=ks if has_highlight else None,
                                               highlight_size=config.get("highlight_size",
                                                                         declaration.parameter("highlight_size").default))
    ok = row.eval_error <= _tol(entry) and n_lit >= MIN_COMPARED
    if entry.chi2:  # hard band edges are discontinuities of the pdf: a finer histogram
        ok &= _fill_chi2(row, bsdf, res=ref.CHI2_RES_HARD_EDGES if smooth == 0 else ref.CHI2_RES)
    factor = ref.toon_band_albedo_factor(bands)
    if entry.furnace is not False:
        ok &= _fill_furnace(row, bsdf, limit=1.0 if has_highlight else factor * rho)
        if not has_highlight:
            ok &= abs(row.albedo - factor * rho.max()) <= 1e-4
            row.note += f" albedo = {factor:.4g} rho (rho = {_describe({'r': ref.RGB(*rho)})[2:]});"
    return ok


def _run_sampling(row, declaration, entry, config, own):
    bsdf = _load(declaration.name, config)
    ok = _fill_chi2(row, bsdf, res=_chi2_res(config)) if entry.chi2 else True
    if entry.furnace is not False and declaration.capabilities.energy_conserving:
        white = bsdf if entry.furnace is True else _load(declaration.name, _changed(config, entry.furnace))
        ok &= _fill_furnace(row, white)
    row.note += " no declared reference: sampling battery" + \
        (" and furnace;" if declaration.capabilities.energy_conserving else " (no energy claim: no furnace);")
    return ok


#: ``Verification.method`` -> ``run(row, declaration, entry, configuration, reference_parameters) -> passed``.
METHODS = {
    "builtin": _run_builtin, "formula": _run_formula, "render": _run_render, "albedo": _run_albedo,
    "vcavity": _run_vcavity, "fresnel_ratio": _run_fresnel_ratio, "plastic_base": _run_plastic_base,
    "band_table": _run_band_table, "sampling": _run_sampling,
}
#: The rows of a plugin that declares no verification: its sampling battery (and furnace) at its defaults.
DEFAULT_VERIFICATION = Verification("sampling", label="defaults", reference_label="- (sampling only)")


def _chi2_res(params):
    """Histogram rows for a microfacet lobe: 201 below alpha 0.03, where 101 rows
    integrate the sharp peak too coarsely and reject a correct sampler."""
    alphas = [v for k, v in params.items() if k in ("alpha", "alpha_u", "alpha_v") and isinstance(v, (int, float))]
    return ref.CHI2_RES_HARD_EDGES if alphas and min(alphas) < 0.03 else ref.CHI2_RES


def declared_checks(declaration) -> list[Check]:
    """The rows of one plugin: each configuration of each of its declared :class:`Verification` groups."""
    checks = []
    for entry in declaration.verification or (DEFAULT_VERIFICATION,):
        for config in entry.configurations:
            if entry.method == "tabulate":
                checks.append(merl_check(config, _tol(entry), plugin=declaration.name))
                continue
            full = {**entry.parameters, **config}

            def run(row, entry=entry, full=full, own=config):
                row.passed = METHODS[entry.method](row, declaration, entry, full, own)
                if entry.note:
                    row.note += " " + entry.note

            reference = entry.reference_label or (entry.reference or "-").rpartition(":")[2]
            checks.append(Check(declaration.name, entry.label or _describe(config), reference, run))
    return checks


def battery_plugins() -> list[str]:
    """The BSDF plugins the registry finds (each has rows in the battery)."""
    return list(_registry.PLUGINS)


def all_checks(plugins=None) -> list[Check]:
    """Every row of the battery: each BSDF plugin the registry finds (or those of ``plugins``),
    in the configurations its declaration pairs with a reference."""
    return [c for name in battery_plugins() if plugins is None or name in plugins
            for c in declared_checks(_registry.declaration(name))]


def merl_check(source: dict, bound: float, reference: dict | None = None, plugin: str = "merl") -> Check:
    """A ``tabulate`` row: ``source`` tabulated into a temporary MERL file, read back by ``plugin``.

    eval error: the largest relative L2 of ``f cos`` against ``reference`` (default: the
    source itself) over the hemisphere of wo at :data:`references.MERL_L2_ANGLES_DEG`; it
    passes within ``bound``, the tabulation error. Then the table's own sampling battery
    (chi-square of sample against pdf, weight = eval/pdf) and the furnace. pdf and sample
    errors have no reference: the table's sampler is its own, not the source's.
    """
    reference = reference or source
    label = _describe({k: v for k, v in source.items() if k != "type"})

    def run(row):
        with tempfile.TemporaryDirectory(prefix="mitsuba-shade-verify-") as folder:
            path = merl.tabulate(mi.load_dict(source), Path(folder) / "table.binary")
            bsdf = mi.load_dict({"type": plugin, "filename": str(path)})  # read into memory here
        l2 = lobes.relative_l2(bsdf, mi.load_dict(reference), ref.MERL_L2_ANGLES_DEG)
        row.eval_error = max(l2.values())
        ok = row.eval_error <= bound
        ok &= _fill_chi2(row, bsdf)
        ok &= _fill_furnace(row, bsdf)
        row.note += (f" eval error: relative L2 of f.cos vs the source over wo at "
                     f"{'/'.join(f'{t:g}' for t in ref.MERL_L2_ANGLES_DEG)} deg, bound {bound:g} "
                     "(the tabulation error);")
        row.passed = ok

    return Check(plugin, f"table of {source['type']} {label}, trilinear", f"{reference['type']} (source)", run)


# ---------------------------------------------------------------------------
# running and reporting


def run_checks(checks, progress=None) -> list[Row]:
    """Run ``checks`` in order; an exception in one marks its row failed."""
    rows = []
    for check in checks:
        row = Row(check.plugin, check.configuration, check.reference)
        start = time.perf_counter()
        try:
            check.run(row)
        except Exception as exc:  # a crashing check is a failed row, not a crashed report
            reraise_interrupt(exc)  # but Ctrl-C (that Dr.Jit may have wrapped) stops the run
            row.passed = False
            row.note += f" error: {type(exc).__name__}: {str(exc).splitlines()[-1] if str(exc) else ''}"
        row.seconds = time.perf_counter() - start
        row.note = row.note.strip()
        row.passed = bool(row.passed)
        for name in ("eval_error", "pdf_error", "sample_error", "chi2_p", "albedo"):
            value = getattr(row, name)
            if value is not None:
                setattr(row, name, float(value))
        rows.append(row)
        if progress:
            progress(row)
    return rows


def _fmt(value, spec=".1e"):
    if value is None:
        return "-"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return format(value, spec)


def format_table(rows) -> str:
    header = ("plugin", "configuration", "reference", "eval err", "pdf err", "sample err", "chi2 p", "albedo", "result")
    body = [(r.plugin, r.configuration, r.reference, _fmt(r.eval_error), _fmt(r.pdf_error), _fmt(r.sample_error),
             _fmt(r.chi2_p, ".3f"), _fmt(r.albedo, ".4f"), "pass" if r.passed else "FAIL") for r in rows]
    widths = [max(len(str(x[i])) for x in [header] + body) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(line, widths)).rstrip() for line in [header] + body]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = [f"  [{i + 1}] {r.plugin} {r.configuration}: {r.note}" for i, r in enumerate(rows) if r.note]
    return "\n".join(lines + (["", "notes:"] + notes if notes else []))


def default_variant() -> str:
    """``cuda_ad_rgb`` where a CUDA device is usable, else ``llvm_ad_rgb``."""
    if "cuda_ad_rgb" in mi.variants():
        try:
            if dr.has_backend(dr.JitBackend.CUDA):
                return "cuda_ad_rgb"
        except Exception:
            pass
    return "llvm_ad_rgb"


# ---------------------------------------------------------------------------
# any BSDF: the checks of ``mitsuba-shade verify SPEC`` and of :mod:`mitsuba_shade.testing`

#: The checks :func:`check_bsdf` knows, in the order of the table.
CHECKS = ("chi2", "weight", "eval_pdf", "energy", "reciprocity", "sweep", "reference")
#: What each check promises (the table's legend and the docs).
CHECK_DESCRIPTIONS = {
    "chi2": "chi-square of sample() against pdf() at each theta_i",
    "weight": "sample weight = eval/pdf and bs.pdf = pdf() on the sampled directions",
    "eval_pdf": "eval_pdf() equals (eval(), pdf())",
    "energy": "directional albedo <= 1 (white furnace, uniform directions, independent of the sampler); "
              "judged where claimed, else information",
    "reciprocity": "f(wi, wo) = f(wo, wi); judged where claimed, else information",
    "sweep": "no NaN, Inf or negative output and no exception on hard and non-finite inputs",
    "reference": "eval, pdf and sample equal those of the reference BSDF within rtol",
}
#: Incident polar angles of the sampling checks, in degrees: normal incidence,
#: two in between, and a grazing one (where Smith's G1(wi) < 1 and lobes are
#: cut by the horizon).
ANGLES_DEG = (0.0, 30.0, 60.0, 85.0)
#: The checks run in the variants after the first (the sampling-density and
#: energy figures do not depend on the colour representation; the robustness
#: and consistency of the code paths do).
SECONDARY_CHECKS = ("weight", "eval_pdf", "sweep")
#: ... and in scalar variants, where every call loops in Python.
SCALAR_CHECKS = ("eval_pdf", "sweep")
#: Variants checked after the first where this Mitsuba has them (polarized
#: variants are left out: their spectra are Mueller matrices).
EXTRA_VARIANTS = ("llvm_ad_mono", "llvm_ad_spectral", "scalar_rgb")
#: Largest relative asymmetry f(wi, wo) vs f(wo, wi) of a BSDF that claims
#: reciprocity: float32 evaluation of the same formula in two orders differs
#: by ~1e-6; a real asymmetry (a factor of one angle only) by percents.
RECIPROCITY_TOL = 1e-3
#: The share of the random pairs that must have pdf > 0 and of the samples
#: that must count in the weight check: a consistency on no data proves nothing.
MIN_NONZERO_FRACTION = 0.01
#: What a BSDF may claim (read by :func:`claims_of`: ``claims=`` (the command line's claims option), the
#: declaration's capabilities, or class attributes): the reciprocity and energy checks
#: are judged where claimed, information elsewhere.
CLAIMS = ("reciprocal", "energy_conserving")


@dataclass(frozen=True)
class Sizes:
    """The sample counts of :func:`check_bsdf` (defaults: the ``verify`` command's)."""
    pairs: int = N_PAIRS
    chi2_samples: int = ref.CHI2_SAMPLES
    chi2_res: int = ref.CHI2_RES
    sweep: int = ref.N_ROBUST
    furnace: int = N_FURNACE
    #: pairs of the sweep and the eval_pdf check in scalar variants (Python loops)
    scalar: int = 2_000


#: Sizes for unit tests: the bugs they look for are large against the noise at these counts.
SMALL = Sizes(pairs=20_000, chi2_samples=200_000, sweep=50_000, furnace=50_000, scalar=300)


@dataclass
class CheckResult:
    """One row of the table: ``status`` is ``pass``, ``FAIL`` or ``info`` (reported, not judged)."""
    check: str
    variant: str
    status: str
    figure: str
    detail: str = ""
    value: float | None = None
    files: list = field(default_factory=list)

    @property
    def failed(self) -> bool:
        return self.status == "FAIL"


@dataclass
class BSDFReport:
    """What :func:`check_bsdf` found for one BSDF (in one or more variants)."""
    label: str
    results: list = field(default_factory=list)

    def failures(self) -> list:
        return [r for r in self.results if r.failed]

    @property
    def passed(self) -> bool:
        return not self.failures()

    def failed_checks(self) -> set:
        """The names of the checks that failed (in any variant)."""
        return {r.check for r in self.failures()}

    def result(self, check: str, variant: str | None = None) -> CheckResult:
        for r in self.results:
            if r.check == check and (variant is None or r.variant == variant):
                return r
        raise KeyError(f"no '{check}' result{f' in {variant}' if variant else ''} in the report of {self.label}")

    def format_table(self) -> str:
        return format_bsdf_table([self])

    def to_dict(self) -> dict:
        return {"bsdf": self.label, "passed": self.passed, "results": [asdict(r) for r in self.results]}


def format_bsdf_table(reports) -> str:
    """One table for the reports: bsdf, variant, check, figure, result; then the failures' details."""
    header = ("bsdf", "variant", "check", "figure", "result")
    body = [(rep.label, r.variant, r.check, r.figure, r.status) for rep in reports for r in rep.results]
    widths = [max(len(str(x[i])) for x in [header] + body) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(line, widths)).rstrip() for line in [header] + body]
    lines.insert(1, "  ".join("-" * w for w in widths))
    details = [f"  {rep.label} [{r.variant}] {r.check}: {r.detail}" + (f" (files: {', '.join(r.files)})" if r.files else "")
               for rep in reports for r in rep.results if r.detail and r.status != "pass"]
    return "\n".join(lines + (["", "details:"] + details if details else []))


def declaration_of(bsdf):
    """The :class:`~mitsuba_shade.declaration.Declaration` of a loaded BSDF, or ``None``.

    Ours (and any plugin class with a ``declaration`` attribute) carry it on
    their class; a Mitsuba built-in is found by its class name
    (``RoughPlastic`` -> ``roughplastic``, ``SmoothDiffuse`` -> ``diffuse``:
    Mitsuba names its smooth variants ``Smooth...``) among the declared built-ins.
    """
    own = getattr(type(bsdf), "declaration", None)
    if isinstance(own, Declaration):
        return own
    try:
        name = bsdf.class_name().lower()
    except Exception:  # not a Mitsuba object: nothing declared
        return None
    return BUILTINS.get(name) or BUILTINS.get(name.removeprefix("smooth"))


def claims_of(bsdf, claims=None) -> set:
    """What ``bsdf`` claims (a subset of :data:`CLAIMS`): the one place claims are read.

    In this order: ``claims`` given (an iterable of names: exactly these, e.g.
    from the command line); else the declaration's capabilities (``reciprocal``,
    ``energy_conserving``) for our plugins and the declared built-ins
    (:func:`declaration_of`); else, for a user's Python BSDF, class attributes:
    ``reciprocal = True`` claims reciprocity, and energy conservation is
    claimed unless ``energy_conserving = False``.
    """
    if claims is not None:
        claims = set(claims)
        unknown = claims - set(CLAIMS)
        if unknown:
            raise InputError(f"unknown claim(s) {', '.join(sorted(unknown))}; known: {', '.join(CLAIMS)}")
        return claims
    declared = declaration_of(bsdf)
    if declared is not None:
        return {name for name in CLAIMS if getattr(declared.capabilities, name)}
    cls = type(bsdf)
    found = {"reciprocal"} if getattr(cls, "reciprocal", None) is True else set()
    if getattr(cls, "energy_conserving", None) is not False:
        found.add("energy_conserving")
    return found


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")[:60] or "bsdf"


def _check_chi2(bsdf, sizes, ctx, keep_dir, label, variant):
    per_angle, files = [], []
    for theta in ANGLES_DEG:
        keep = None
        if keep_dir is not None:
            keep = keep_dir / f"chi2_data_{_slug(label)}_{variant}_theta{theta:g}.py"
        wi = bc.spherical_to_vector(math.radians(theta)).astype(np.float32)
        passed, p, _ = bc.chi2_sampling(bsdf, wi, ctx=ctx, sample_count=sizes.chi2_samples, res=sizes.chi2_res,
                                        keep_data=keep)
        if keep is not None:
            files += sorted(str(f) for f in keep.parent.glob(f"{keep.stem}*.py") if str(f) not in files)
        per_angle.append((theta, passed, p))
    rejected = [(t, p) for t, passed, p in per_angle if not passed]
    p_min, theta_min = min((p, t) for t, _, p in per_angle)
    figure = f"min p = {p_min:.3g} at theta_i {theta_min:g}"
    detail = "p-values " + ", ".join(f"{t:g} deg: {p:.3g}" for t, _, p in per_angle) + \
        f" (level {SIGNIFICANCE}, Sidak-corrected over the histogram cells by mitsuba.chi2)"
    if rejected:
        detail = "rejected at theta_i " + ", ".join(f"{t:g}" for t, _ in rejected) + " deg; " + detail
    return ("FAIL" if rejected else "pass"), figure, detail, p_min, files


def _check_weight(bsdf, sizes, ctx):
    worst_w, worst_p, valid, where = 0.0, 0.0, 0, []
    for theta in ANGLES_DEG:
        wi = bc.spherical_to_vector(math.radians(theta)).astype(np.float32)
        w, p, n = bc.sampling_consistency(bsdf, wi, n=sizes.pairs, seed=2, ctx=ctx)
        worst_w, worst_p, valid = max(worst_w, w), max(worst_p, p), valid + n
        if w >= ref.CONSISTENCY_TOL or p >= ref.CONSISTENCY_TOL:
            where.append(f"theta_i {theta:g}: weight {w:.2e}, bs.pdf {p:.2e}")
    total = sizes.pairs * len(ANGLES_DEG)
    figure = f"rel err weight {worst_w:.1e}, bs.pdf {worst_p:.1e}"
    detail = f"{valid} of {total} samples counted (weight != 0, pdf > 1e-3); bound {ref.CONSISTENCY_TOL:g}"
    ok = not where and valid >= MIN_NONZERO_FRACTION * total
    if where:
        detail = "; ".join(where) + "; " + detail
    return ("pass" if ok else "FAIL"), figure, detail, max(worst_w, worst_p), []


def _check_eval_pdf(bsdf, sizes, ctx, scalar):
    n = sizes.scalar if scalar else sizes.pairs
    wi, wo = bc.random_direction_pairs(n, seed=1)
    e = bc.evaluate(bsdf, wi, wo, ctx)
    value = bc.relative_errors(e["eval_pdf_value"], e["eval"], ref.NOISE_FLOOR)
    pdf = bc.relative_errors(e["eval_pdf_pdf"], e["pdf"], ref.NOISE_FLOOR)
    err = np.maximum(value, pdf)
    worst = float(err.max()) if err.size else 0.0
    nonzero = float((e["pdf"] > 0).mean())
    figure = f"rel err value {float(value.max()):.1e}, pdf {float(pdf.max()):.1e}"
    at = bc.pair_angles(wi[int(np.argmax(err))], wo[int(np.argmax(err))])
    detail = (f"worst at (theta_i, theta_o, dphi) = ({at[0]:.1f}, {at[1]:.1f}, {at[2]:.1f}) deg; "
              f"{nonzero:.3f} of {n} pairs have pdf > 0; bound {ref.CONSISTENCY_TOL:g}")
    ok = worst < ref.CONSISTENCY_TOL and nonzero > MIN_NONZERO_FRACTION
    return ("pass" if ok else "FAIL"), figure, detail, worst, []


def _check_energy(bsdf, sizes, ctx, claimed=True):
    rows = []
    for theta in ANGLES_DEG:
        albedo, se = bc.directional_albedo(bsdf, math.radians(theta), n=sizes.furnace, seed=5, ctx=ctx,
                                           method="uniform")
        c = int(np.argmax(albedo))
        rows.append((float(albedo[c]), float(se[c]), theta,
                     bool((albedo - ref.FURNACE_SIGMAS * se > 1 + ref.FURNACE_SLACK).any())))
    a, se, theta, _ = max(rows)
    over = [f"{t:g} deg: {x:.4f} +- {s:.1e}" for x, s, t, bad in rows if bad]
    figure = f"max albedo {a:.4f} +- {se:.1e} at theta_i {theta:g}" + ("" if claimed else " (not claimed)")
    detail = (f"above 1 by more than {ref.FURNACE_SIGMAS:g} standard errors at " + ", ".join(over)) if over else \
        "albedo " + ", ".join(f"{t:g} deg: {x:.4f}" for x, _, t, _ in rows)
    if not claimed:
        return "info", figure, detail + "; information only: the BSDF does not claim energy conservation", a, []
    return ("FAIL" if over else "pass"), figure, detail, a, []


def _check_reciprocity(bsdf, sizes, ctx, claimed):
    err, (ti, to, dphi), n = bc.reciprocity_error(bsdf, n=sizes.pairs, seed=3, ctx=ctx)
    figure = f"max asymmetry {err:.1e}" + (" (claimed)" if claimed else " (not claimed)")
    detail = f"worst at (theta_i, theta_o, dphi) = ({ti:.1f}, {to:.1f}, {dphi:.1f}) deg over {n} pairs; " + \
        (f"bound {RECIPROCITY_TOL:g}" if claimed else "information only: the BSDF does not claim reciprocity")
    status = ("pass" if err <= RECIPROCITY_TOL and n > 0 else "FAIL") if claimed else "info"
    return status, figure, detail, err, []


def _check_sweep(bsdf, sizes, ctx, scalar):
    result = bc.sweep(bsdf, n=sizes.scalar if scalar else sizes.sweep, seed=4, ctx=ctx)
    if result["error"]:
        return "FAIL", f"{result['n']} pairs: raised", result["error"], None, []
    problems = result["problems"]
    figure = f"{result['n']} pairs: " + (f"{len(problems)} broken outputs" if problems else "all finite, >= 0")
    detail = "; ".join(problems) if problems else "inputs: " + ", ".join(bc.SWEEP_KINDS)
    return ("FAIL" if problems else "pass"), figure, detail, float(len(problems)), []


def _check_reference(bsdf, reference, sizes, ctx, rtol):
    wi, wo = bc.random_direction_pairs(sizes.pairs, seed=7)
    e, r = bc.evaluate(bsdf, wi, wo, ctx), bc.evaluate(reference, wi, wo, ctx)
    parts = {"eval": bc.relative_errors(e["eval"], r["eval"], NOISE_FLOOR),
             "pdf": bc.relative_errors(e["pdf"], r["pdf"], NOISE_FLOOR)}
    s = bc.compare_to_reference(bsdf, reference, n=sizes.pairs, seed=7, ctx=ctx, floor=NOISE_FLOOR)
    errors = {k: float(v.max()) for k, v in parts.items()}
    errors["sample"] = max(s["sample_wo"], s["sample_pdf"], s["sample_weight"])
    name = max(errors, key=errors.get)
    worst = errors[name]
    both = np.maximum(parts["eval"], parts["pdf"])
    at = bc.pair_angles(wi[int(np.argmax(both))], wo[int(np.argmax(both))])
    figure = f"max rel err {worst:.1e} ({name})"
    detail = (", ".join(f"{k} {v:.2e}" for k, v in errors.items()) +
              f"; eval/pdf differ most at (theta_i, theta_o, dphi) = ({at[0]:.1f}, {at[1]:.1f}, {at[2]:.1f}) deg"
              f"; rtol {rtol:g}; {s['n_nonzero']} non-zero pairs, {s['n_valid_samples']} valid samples")
    ok = worst <= rtol and s["n_nonzero"] >= MIN_COMPARED
    return ("pass" if ok else "FAIL"), figure, detail, worst, []


def check_rtol(rtol) -> float:
    """Refuse a tolerance of the ``reference`` check that no comparison can meet or fail honestly.

    The check passes where the worst relative difference is ``<= rtol``: a negative, zero or NaN
    ``rtol`` would fail every BSDF (even one compared with itself), an infinite one pass every
    BSDF. Raises :class:`~mitsuba_shade.errors.OptionError` (option ``rtol``); returns it as a float.
    """
    try:
        value = float(rtol)
    except (TypeError, ValueError):
        raise OptionError("rtol", f"must be a number, got {rtol!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise OptionError("rtol", f"must be a finite number > 0 (a relative tolerance, e.g. {MATCH_TOL:g}), "
                          f"got {rtol!r}")
    return value


def check_bsdf(bsdf, checks=None, reference=None, claims=None, sizes: Sizes = Sizes(), ctx=None,
               rtol: float = MATCH_TOL, keep_dir=None, label: str | None = None) -> BSDFReport:
    """Run the checks of :data:`CHECKS` on a loaded BSDF, in the active variant.

    Parameters
    ----------
    bsdf : a loaded ``mi.BSDF`` (``mi.load_dict``), any plugin: built-in, ours or a user's
    checks : names from :data:`CHECKS` (default: all that apply: ``reference``
        only with a ``reference``; in scalar variants :data:`SCALAR_CHECKS`)
    reference : optional loaded BSDF that ``bsdf`` must equal within ``rtol``
    claims : what the BSDF claims (see :func:`claims_of`)
    keep_dir : a folder (``pathlib.Path``) for the chi-square harness's
        ``chi2_data.py`` of each rejected angle; without it none is kept
        (and none is ever written into the working folder)

    A check that raises is a failed row naming the exception. Returns a
    :class:`BSDFReport`.
    """
    variant = mi.variant()
    scalar = not dr.is_jit_v(mi.Float)
    if checks is None:
        checks = [c for c in (SCALAR_CHECKS if scalar else CHECKS) if c != "reference" or reference is not None]
    unknown = [c for c in checks if c not in CHECKS]
    if unknown:
        raise ValueError(f"unknown check(s) {', '.join(unknown)}; known: {', '.join(CHECKS)}")
    if "reference" in checks and reference is None:
        raise ValueError("the 'reference' check needs a reference BSDF")
    if "reference" in checks:
        rtol = check_rtol(rtol)
    if scalar and set(checks) - set(SCALAR_CHECKS):
        raise ValueError(f"in scalar variants only {', '.join(SCALAR_CHECKS)} run (the others need a JIT variant)")
    claimed = claims_of(bsdf, claims)
    label = label or _bsdf_label(bsdf)
    report = BSDFReport(label)
    for name in (c for c in CHECKS if c in checks):
        try:
            if name == "chi2":
                out = _check_chi2(bsdf, sizes, ctx, keep_dir, label, variant)
            elif name == "weight":
                out = _check_weight(bsdf, sizes, ctx)
            elif name == "eval_pdf":
                out = _check_eval_pdf(bsdf, sizes, ctx, scalar)
            elif name == "energy":
                out = _check_energy(bsdf, sizes, ctx, "energy_conserving" in claimed)
            elif name == "reciprocity":
                out = _check_reciprocity(bsdf, sizes, ctx, "reciprocal" in claimed)
            elif name == "sweep":
                out = _check_sweep(bsdf, sizes, ctx, scalar)
            else:
                out = _check_reference(bsdf, reference, sizes, ctx, rtol)
        except Exception as exc:  # a crashing check is a failed row, not a crashed report
            text = str(exc).strip().splitlines()
            out = ("FAIL", "raised", f"{type(exc).__name__}: {text[-1] if text else ''}", None, [])
        status, figure, detail, value, files = out
        report.results.append(CheckResult(name, variant, status, figure, detail,
                                          None if value is None else float(value), files))
    return report


def _bsdf_label(bsdf) -> str:
    text = str(bsdf).strip().splitlines()
    return text[0].rstrip("[ ") if text else type(bsdf).__name__


# ---------------------------------------------------------------------------
# the command's inputs: user files, BSDF arguments, variants


# ``--load`` files: one mechanism for every command (mitsuba_shade.userplugins), under verify's names.
from mitsuba_shade.userplugins import check_files as check_load_files  # noqa: E402
from mitsuba_shade.userplugins import run_files as run_load_files  # noqa: E402


def read_bsdf_text(text: str):
    """A BSDF argument, checked: ``TYPE:name=value,...`` or a type alone, an XML or JSON file, or inline XML/JSON.

    Returns a :class:`~mitsuba_shade.compare.lobes.BSDFSource` (not loaded).
    """
    stripped = text.strip()
    if stripped.startswith("{"):
        try:
            spec = json.loads(stripped)
        except json.JSONDecodeError as exc:
            raise InputError(f"BSDF '{text}' is not valid JSON ({exc})") from None
        if not isinstance(spec, dict) or not isinstance(spec.get("type"), str):
            raise InputError(f"BSDF '{text}' must be a JSON object with a \"type\"")
        return spec_module.validate(lobes.BSDFSource(text, "json", spec))
    if stripped.startswith("<"):
        try:
            root = ElementTree.fromstring(stripped)
        except ElementTree.ParseError as exc:
            raise InputError(f"BSDF '{text}' is not valid XML ({exc})") from None
        if root.tag != "bsdf" or not root.get("type"):
            raise InputError(f"BSDF '{text}': the root element is <{root.tag}>, expected <bsdf type=\"...\">")
        root.set("version", root.get("version") or "3.0.0")
        return spec_module.validate(lobes.BSDFSource(text, "xml", ElementTree.tostring(root, encoding="unicode")))
    return lobes.read_bsdf_argument(text)


def source_label(source) -> str:
    """A short name of a BSDF argument for the table."""
    if source.kind == "spec":
        return source.text
    content = source.content
    if source.kind == "xml":
        content = {"type": ElementTree.fromstring(content).get("type")}
    return source.text if len(source.text) <= 40 else f"{content['type']} ({source.kind})"


def default_variants() -> list:
    """The first variant (:func:`default_variant`) and those of :data:`EXTRA_VARIANTS` this Mitsuba has."""
    return [default_variant()] + [v for v in EXTRA_VARIANTS if v in mi.variants()]


def verify_sources(sources, variants, load_files=(), reference=None, claims=None, sizes: Sizes = Sizes(),
                   rtol: float = MATCH_TOL, keep_dir=None, progress=None) -> list:
    """``verify SPEC ...``: every BSDF of ``sources`` in every variant of ``variants``.

    First, in each variant in turn, the user files run and every BSDF (and
    the reference) loads, so a bad file, spec or variant is an
    :class:`~mitsuba_shade.io.InputError` before any check. Then the checks:
    all of :data:`CHECKS` in the first variant, :data:`SECONDARY_CHECKS`
    (:data:`SCALAR_CHECKS` in scalar variants) in the others. Returns one
    :class:`BSDFReport` per source, its rows in all variants.
    """
    if reference is not None:
        rtol = check_rtol(rtol)  # before any variant switch or check
    for variant in variants:
        mitsuba_shade.set_variant(variant)
        run_load_files(load_files)
        for source in list(sources) + ([reference] if reference is not None else []):
            source.load()
    reports = [BSDFReport(source_label(s)) for s in sources]
    for i, variant in enumerate(variants):
        mitsuba_shade.set_variant(variant)
        scalar = not variant.startswith(("llvm_", "cuda_"))
        for source, report in zip(sources, reports):
            if i == 0:
                checks = [c for c in (SCALAR_CHECKS if scalar else CHECKS) if c != "reference" or reference]
            else:
                checks = SCALAR_CHECKS if scalar else SECONDARY_CHECKS
            part = check_bsdf(source.load(), checks=checks, reference=reference.load() if "reference" in checks else None,
                              claims=claims, sizes=sizes, rtol=rtol, keep_dir=keep_dir, label=report.label)
            report.results.extend(part.results)
            if progress:
                progress(report, part)
    return reports
