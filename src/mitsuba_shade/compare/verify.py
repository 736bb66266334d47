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

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from mitsuba_shade.compare import references as ref
from mitsuba_shade.compare.references import (  # noqa: F401  (re-exported: verify's limits)
    CHI2_SIGNIFICANCE as SIGNIFICANCE,
    MATCH_TOL,
    N_PAIRS,
    NOISE_FLOOR,
    ROUGHCONDUCTOR_CONFIGS,
    ROUGHPLASTIC_ALBEDO_BOUND,
    RGB,
)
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
    import mitsuba as mi

    return mi.load_dict({"type": kind, **params})


def _context(component=None):
    import mitsuba as mi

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
    import numpy as np

    if value is None:
        value = default
    if isinstance(value, dict):
        return np.asarray(value["value"], np.float64)
    return np.full(3, float(value))


def _fill_reference(row, bsdf, reference, ctx=None, ctx_reference=None, pairs=None):
    from mitsuba_shade.compare import bsdf_checks as bc

    r = bc.compare_to_reference(bsdf, reference, n=N_PAIRS, seed=7, ctx=ctx, floor=NOISE_FLOOR,
                                ctx_reference=ctx_reference, pairs=pairs)
    row.eval_error = max(r["eval"], r["eval_pdf"])
    row.pdf_error = r["pdf"]
    row.sample_error = max(r["sample_wo"], r["sample_pdf"], r["sample_weight"])
    compared = r["n_nonzero"] >= MIN_COMPARED and r["n_valid_samples"] >= MIN_COMPARED
    if not compared:
        row.note += f" only {r['n_nonzero']} non-zero pairs / {r['n_valid_samples']} valid samples compared;"
    return compared and max(row.eval_error, row.pdf_error, row.sample_error) <= MATCH_TOL


def _fill_chi2(row, bsdf, ctx=None, res=ref.CHI2_RES, reference=None):
    """The sampling battery at CHI2_ANGLE_DEG; the row shows its chi-square p-value.

    With a ``reference`` BSDF, weight == eval/pdf may be off by as much as it
    is for the reference itself (a float32 limit of the formula both share:
    e.g. GGX at alpha 0.02 sampled from D cos, 9e-4 in roughconductor too).
    """
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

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
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

    worst, ok = 0.0, True
    for theta in FURNACE_ANGLES_DEG:
        albedo, se = bc.directional_albedo(bsdf, math.radians(theta), n=N_FURNACE, seed=5)
        worst = max(worst, float(albedo.max()))
        ok &= bool((albedo <= np.asarray(limit) + ref.FURNACE_SIGMAS * se + ref.FURNACE_SLACK).all())
    row.albedo = worst
    return ok


# ---------------------------------------------------------------------------
# the battery


#: phong's lobe in the rows' sampling, furnace and float64-formula checks.
PHONG_FULL = {"diffuse_reflectance": 0.5, "specular_reflectance": 0.4, "exponent": 30.0}


def _phong_checks():
    checks = []
    for lobe in ref.PHONG_LOBES:
        def run(row, lobe=lobe):
            import numpy as np

            from mitsuba_shade.compare import bsdf_checks as bc

            base = {"diffuse_reflectance": 0.5}
            ok = _fill_reference(row, _load("phong", {**base, "specular_reflectance": 0.0, "lobe": lobe}),
                                 _load("diffuse", {"reflectance": 0.5}))
            full = _load("phong", {**PHONG_FULL, "lobe": lobe})
            # The specular lobe against its float64 formula (normalisation, cosine, mixture pdf).
            wi, wo = bc.random_direction_pairs(N_PAIRS, seed=9)
            e = bc.evaluate(full, wi, wo)
            value, pdf = ref.phong_eval_pdf(wi, wo, PHONG_FULL["diffuse_reflectance"],
                                            PHONG_FULL["specular_reflectance"], PHONG_FULL["exponent"], lobe)
            formula_error = max(bc.max_relative_error(e["eval"], np.repeat(value[:, None], 3, 1), NOISE_FLOOR),
                                bc.max_relative_error(e["pdf"], pdf, NOISE_FLOOR))
            row.eval_error = max(row.eval_error, formula_error)
            ok &= formula_error <= MATCH_TOL
            ok &= _fill_chi2(row, full)
            ok &= _fill_furnace(row, full)
            row.note += (" errors: specular 0 vs diffuse, and ks 0.4, n 30 vs the float64 formula;"
                         " chi2/furnace: ks 0.4, n 30;")
            row.passed = ok
        checks.append(Check("phong", f"lobe={lobe}", "diffuse", run))
    return checks


def _chi2_res(params):
    """Histogram rows for a microfacet lobe: 201 below alpha 0.03, where 101 rows
    integrate the sharp peak too coarsely and reject a correct sampler."""
    alphas = [v for k, v in params.items() if k in ("alpha", "alpha_u", "alpha_v")] or [0.1]
    return ref.CHI2_RES_HARD_EDGES if min(alphas) < 0.03 else ref.CHI2_RES


def _cooktorrance_checks():
    checks = []
    for params in ROUGHCONDUCTOR_CONFIGS:
        def run(row, params=params):
            bsdf = _load("cooktorrance", params)
            reference = _load("roughconductor", params)
            ok = _fill_reference(row, bsdf, reference)
            ok &= _fill_chi2(row, bsdf, res=_chi2_res(params), reference=reference)
            white = {k: v for k, v in params.items() if k not in ("material", "eta", "k", "specular_reflectance")}
            ok &= _fill_furnace(row, _load("cooktorrance", white))
            row.note += " furnace with F=1;"
            row.passed = ok
        checks.append(Check("cooktorrance", _describe(params), "roughconductor", run))

    def run_render(row):
        import mitsuba as mi
        import numpy as np

        from mitsuba_shade.compare import bsdf_checks as bc

        params = {"distribution": "ggx", "alpha": 0.25, "material": "Cu"}
        images = [bc.render_array(mi.load_dict(bc.sphere_scene({"type": kind, **params}, 32, 32, 8)), seed=1)
                  for kind in ("cooktorrance", "roughconductor")]
        diff = float(np.abs(images[0] - images[1]).max())
        row.eval_error = diff / max(1.0, float(images[1].max()))
        row.note += f" rendered image, max abs pixel difference {diff:.2e};"
        row.passed = row.eval_error <= MATCH_TOL and images[1].max() > 0
    checks.append(Check("cooktorrance", "render 32x32 8spp, ggx 0.25 Cu", "roughconductor", run_render))

    for params in ref.VCAVITY_CONFIGS:
        def run_vcavity(row, params=params):
            from mitsuba_shade.compare import bsdf_checks as bc

            bsdf = _load("cooktorrance", params)
            smith = _load("cooktorrance", {k: v for k, v in params.items() if k != "shadowing"})
            ratio_err, n_lit = bc.vcavity_ratio_error(bsdf, smith, params, N_PAIRS, seed=8)
            row.eval_error = ratio_err
            ok = ratio_err <= MATCH_TOL and n_lit >= MIN_COMPARED
            ok &= _fill_chi2(row, bsdf)
            ok &= _fill_furnace(row, bsdf)
            row.note += f" eval error: ratio to smith vs G_vcav/(G1 G1) on {n_lit} lit pairs;"
            row.passed = ok
        checks.append(Check("cooktorrance", _describe(params), "smith (analytic)", run_vcavity))

    def run_glossy(row):
        from mitsuba_shade.compare import bsdf_checks as bc

        params = ref.ROUGHPLASTIC_GLOSSY
        bsdf = _load("cooktorrance", {"fresnel": "dielectric", **params})
        ok = _fill_reference(row, bsdf, _load("roughplastic", params), ctx=_context(0),
                             pairs=bc.upper_hemisphere_pairs(N_PAIRS, seed=5))
        ok &= _fill_chi2(row, bsdf)
        row.note += " glossy component (index 0) only; upper hemisphere;"
        row.passed = ok
    checks.append(Check("cooktorrance", "fresnel=dielectric, alpha=0.2, int_ior=1.5", "roughplastic glossy", run_glossy))

    def run_plastic(row):
        from mitsuba_shade.compare import bsdf_checks as bc

        eta = 1.5
        bsdf = _load("cooktorrance", {"fresnel": "dielectric", "int_ior": eta, "alpha": 0.2, "diffuse_reflectance": 0.5})
        plastic = _load("plastic", {"int_ior": eta, "diffuse_reflectance": 0.5})
        row.eval_error, factor, n_lit = bc.plastic_base_error(bsdf, plastic, eta, N_PAIRS, seed=6)
        ok = row.eval_error <= MATCH_TOL and n_lit >= MIN_COMPARED
        ok &= _fill_chi2(row, bsdf)
        ok &= _fill_furnace(row, _load("cooktorrance", {"fresnel": "dielectric", "int_ior": eta, "alpha": 0.2,
                                                         "diffuse_reflectance": 1.0}))
        row.note += (f" diffuse part = plastic's x eta^2 (1 - fdr_int) = {factor:.4f} (no 1/eta^2, no"
                     " re-reflection under the coating); furnace with rho = 1;")
        row.passed = ok
    checks.append(Check("cooktorrance", "fresnel=dielectric + diffuse 0.5", "plastic diffuse", run_plastic))

    def run_roughplastic(row):
        from mitsuba_shade.compare import bsdf_checks as bc

        params = ref.ROUGHPLASTIC_FULL
        bsdf = _load("cooktorrance", {"fresnel": "dielectric", **params})
        reference = _load("roughplastic", params)
        worst, albedo = 0.0, 0.0
        for theta in FURNACE_ANGLES_DEG + (85.0,):
            a, _ = bc.directional_albedo(bsdf, math.radians(theta), n=N_FURNACE, seed=2)
            b, _ = bc.directional_albedo(reference, math.radians(theta), n=N_FURNACE, seed=2)
            worst = max(worst, float(abs(a - b).max()))
            albedo = max(albedo, float(a.max()))
        row.albedo = albedo
        row.note += (f" full BSDF: max albedo difference {worst:.3f} (bound {ROUGHPLASTIC_ALBEDO_BOUND}):"
                     " roughplastic's base uses the rough transmittance table and re-reflection;")
        row.passed = worst <= ROUGHPLASTIC_ALBEDO_BOUND
    checks.append(Check("cooktorrance", "fresnel=dielectric + diffuse 0.5 (full)", "roughplastic", run_roughplastic))

    def run_schlick(row):
        from mitsuba_shade.compare import bsdf_checks as bc

        lobe = {"alpha": 0.4, "shadowing": "vcavity"}
        bsdf = _load("cooktorrance", {"fresnel": "schlick", "f0": 0.1, **lobe, "diffuse_reflectance": 1.0})
        # the glossy lobe alone against F = 1 times Schlick's F(wi.h) in float64
        row.eval_error, n_lit = bc.fresnel_ratio_error(_load("cooktorrance", {"fresnel": "schlick", "f0": 0.1, **lobe}),
                                                       _load("cooktorrance", lobe), lambda c: ref.schlick(c, 0.1),
                                                       N_PAIRS, seed=3)
        ok = row.eval_error <= MATCH_TOL and n_lit >= MIN_COMPARED
        ok &= _fill_chi2(row, bsdf)
        ok &= _fill_furnace(row, bsdf)
        row.note += " eval error: glossy lobe over the F = 1 lobe vs Schlick's F(wi.h);"
        row.passed = ok
    checks.append(Check("cooktorrance", "fresnel=schlick f0=0.1 vcavity + diffuse 1", "F=1 x schlick (analytic)",
                        run_schlick))
    return checks


#: toon's reflectance in the rows where the configuration does not give one.
TOON_RHO = 0.8


def _toon_checks():
    checks = []
    for params in ref.TOON_CONFIGS:
        def run(row, params=params):
            from mitsuba_shade.compare import bsdf_checks as bc

            rho = _grey_or_rgb(params.get("reflectance"), TOON_RHO)
            config = {**params, "reflectance": ref.RGB(*rho)}
            bsdf = _load("toon", config)
            bands, smooth = params.get("bands", 4), params.get("smooth", 0.0)
            has_highlight = params.get("specular_reflectance", 0) != 0
            # eval against the float64 band table rho Q(cos theta_o) / pi plus the highlight band
            ks = _grey_or_rgb(params.get("specular_reflectance"), 0.0) if has_highlight else None
            row.eval_error, n_lit = bc.toon_band_error(bsdf, rho, bands, smooth, N_PAIRS, seed=4, ks=ks,
                                                       highlight_size=params.get("highlight_size", 0.1))
            ok = row.eval_error <= MATCH_TOL and n_lit >= MIN_COMPARED
            hard = smooth == 0
            ok &= _fill_chi2(row, bsdf, res=ref.CHI2_RES_HARD_EDGES if hard else ref.CHI2_RES)
            factor = ref.toon_band_albedo_factor(bands)
            ok &= _fill_furnace(row, bsdf, limit=1.0 if has_highlight else factor * rho)
            if not has_highlight:
                ok &= abs(row.albedo - factor * rho.max()) <= 1e-4
                row.note += f" albedo = {factor:.4g} rho (rho = {_describe({'r': ref.RGB(*rho)})[2:]});"
            row.passed = ok
        checks.append(Check("toon", _describe(params), "band table", run))
    return checks


def merl_check(source: dict, bound: float, reference: dict | None = None) -> Check:
    """A ``merl`` row: ``source`` tabulated into a temporary MERL file, read back by the plugin.

    eval error: the largest relative L2 of ``f cos`` against ``reference`` (default: the
    source itself) over the hemisphere of wo at :data:`references.MERL_L2_ANGLES_DEG`; it
    passes within ``bound``, the tabulation error. Then the table's own sampling battery
    (chi-square of sample against pdf, weight = eval/pdf) and the furnace. pdf and sample
    errors have no reference: the table's sampler is its own, not the source's.
    """
    reference = reference or source
    label = _describe({k: v for k, v in source.items() if k != "type"})

    def run(row):
        import tempfile
        from pathlib import Path

        import mitsuba as mi

        from mitsuba_shade import merl
        from mitsuba_shade.compare import lobes

        with tempfile.TemporaryDirectory(prefix="mitsuba-shade-verify-") as folder:
            path = merl.tabulate(mi.load_dict(source), Path(folder) / "table.binary")
            bsdf = mi.load_dict({"type": "merl", "filename": str(path)})  # read into memory here
        l2 = lobes.relative_l2(bsdf, mi.load_dict(reference), ref.MERL_L2_ANGLES_DEG)
        row.eval_error = max(l2.values())
        ok = row.eval_error <= bound
        ok &= _fill_chi2(row, bsdf)
        ok &= _fill_furnace(row, bsdf)
        row.note += (f" eval error: relative L2 of f.cos vs the source over wo at "
                     f"{'/'.join(f'{t:g}' for t in ref.MERL_L2_ANGLES_DEG)} deg, bound {bound:g} "
                     "(the tabulation error);")
        row.passed = ok

    return Check("merl", f"table of {source['type']} {label}, trilinear", f"{reference['type']} (source)", run)


def _merl_checks():
    return [merl_check(source, bound) for source, bound in ref.MERL_SOURCES]


def all_checks() -> list[Check]:
    return _phong_checks() + _cooktorrance_checks() + _toon_checks() + _merl_checks()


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
    import mitsuba as mi

    if "cuda_ad_rgb" in mi.variants():
        try:
            import drjit as dr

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
    "energy": "directional albedo <= 1 (white furnace, uniform directions, independent of the sampler)",
    "reciprocity": "f(wi, wo) = f(wo, wi); judged where claimed, else information",
    "sweep": "no NaN, Inf or negative output and no exception on hard and non-finite inputs",
    "reference": "eval, pdf and sample equal those of --reference within rtol",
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
#: What a BSDF may claim (today read from ``claims=`` / ``--claims`` or a class
#: attribute of the same name set to True; see :func:`claims_of`).
CLAIMS = ("reciprocal",)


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
        from dataclasses import asdict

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


def claims_of(bsdf, claims=None) -> set:
    """What ``bsdf`` claims (a subset of :data:`CLAIMS`): the one place claims are read.

    ``claims`` given (an iterable of names) wins; otherwise a Python BSDF
    claims ``name`` by a class attribute ``name = True`` (e.g. ``reciprocal =
    True``). Built-ins claim nothing here.
    """
    if claims is not None:
        claims = set(claims)
        unknown = claims - set(CLAIMS)
        if unknown:
            from mitsuba_shade.io import InputError

            raise InputError(f"unknown claim(s) {', '.join(sorted(unknown))}; known: {', '.join(CLAIMS)}")
        return claims
    return {name for name in CLAIMS if getattr(type(bsdf), name, None) is True}


def _slug(text: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")[:60] or "bsdf"


def _check_chi2(bsdf, sizes, ctx, keep_dir, label, variant):
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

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
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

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
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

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


def _check_energy(bsdf, sizes, ctx):
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

    rows = []
    for theta in ANGLES_DEG:
        albedo, se = bc.directional_albedo(bsdf, math.radians(theta), n=sizes.furnace, seed=5, ctx=ctx,
                                           method="uniform")
        c = int(np.argmax(albedo))
        rows.append((float(albedo[c]), float(se[c]), theta,
                     bool((albedo - ref.FURNACE_SIGMAS * se > 1 + ref.FURNACE_SLACK).any())))
    a, se, theta, _ = max(rows)
    over = [f"{t:g} deg: {x:.4f} +- {s:.1e}" for x, s, t, bad in rows if bad]
    figure = f"max albedo {a:.4f} +- {se:.1e} at theta_i {theta:g}"
    detail = (f"above 1 by more than {ref.FURNACE_SIGMAS:g} standard errors at " + ", ".join(over)) if over else \
        "albedo " + ", ".join(f"{t:g} deg: {x:.4f}" for x, _, t, _ in rows)
    return ("FAIL" if over else "pass"), figure, detail, a, []


def _check_reciprocity(bsdf, sizes, ctx, claimed):
    from mitsuba_shade.compare import bsdf_checks as bc

    err, (ti, to, dphi), n = bc.reciprocity_error(bsdf, n=sizes.pairs, seed=3, ctx=ctx)
    figure = f"max asymmetry {err:.1e}" + (" (claimed)" if claimed else " (not claimed)")
    detail = f"worst at (theta_i, theta_o, dphi) = ({ti:.1f}, {to:.1f}, {dphi:.1f}) deg over {n} pairs; " + \
        (f"bound {RECIPROCITY_TOL:g}" if claimed else "information only: the BSDF does not claim reciprocity")
    status = ("pass" if err <= RECIPROCITY_TOL and n > 0 else "FAIL") if claimed else "info"
    return status, figure, detail, err, []


def _check_sweep(bsdf, sizes, ctx, scalar):
    from mitsuba_shade.compare import bsdf_checks as bc

    result = bc.sweep(bsdf, n=sizes.scalar if scalar else sizes.sweep, seed=4, ctx=ctx)
    if result["error"]:
        return "FAIL", f"{result['n']} pairs: raised", result["error"], None, []
    problems = result["problems"]
    figure = f"{result['n']} pairs: " + (f"{len(problems)} broken outputs" if problems else "all finite, >= 0")
    detail = "; ".join(problems) if problems else "inputs: " + ", ".join(bc.SWEEP_KINDS)
    return ("FAIL" if problems else "pass"), figure, detail, float(len(problems)), []


def _check_reference(bsdf, reference, sizes, ctx, rtol):
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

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
    import mitsuba as mi

    import drjit as dr

    variant = mi.variant()
    scalar = not dr.is_jit_v(mi.Float)
    if checks is None:
        checks = [c for c in (SCALAR_CHECKS if scalar else CHECKS) if c != "reference" or reference is not None]
    unknown = [c for c in checks if c not in CHECKS]
    if unknown:
        raise ValueError(f"unknown check(s) {', '.join(unknown)}; known: {', '.join(CHECKS)}")
    if "reference" in checks and reference is None:
        raise ValueError("the 'reference' check needs a reference BSDF")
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
                out = _check_energy(bsdf, sizes, ctx)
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
    import json
    from xml.etree import ElementTree

    from mitsuba_shade.compare import lobes
    from mitsuba_shade.io import InputError

    stripped = text.strip()
    if stripped.startswith("{"):
        try:
            spec = json.loads(stripped)
        except json.JSONDecodeError as exc:
            raise InputError(f"BSDF '{text}' is not valid JSON ({exc})") from None
        if not isinstance(spec, dict) or not isinstance(spec.get("type"), str):
            raise InputError(f"BSDF '{text}' must be a JSON object with a \"type\"")
        return lobes.BSDFSource(text, "json", spec)
    if stripped.startswith("<"):
        try:
            root = ElementTree.fromstring(stripped)
        except ElementTree.ParseError as exc:
            raise InputError(f"BSDF '{text}' is not valid XML ({exc})") from None
        if root.tag != "bsdf" or not root.get("type"):
            raise InputError(f"BSDF '{text}': the root element is <{root.tag}>, expected <bsdf type=\"...\">")
        root.set("version", root.get("version") or "3.0.0")
        return lobes.BSDFSource(text, "xml", ElementTree.tostring(root, encoding="unicode"))
    return lobes.read_bsdf_argument(text)


def source_label(source) -> str:
    """A short name of a BSDF argument for the table."""
    if source.kind == "spec":
        return source.text
    content = source.content
    if source.kind == "xml":
        from xml.etree import ElementTree

        content = {"type": ElementTree.fromstring(content).get("type")}
    return source.text if len(source.text) <= 40 else f"{content['type']} ({source.kind})"


def default_variants() -> list:
    """The first variant (:func:`default_variant`) and those of :data:`EXTRA_VARIANTS` this Mitsuba has."""
    import mitsuba as mi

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
    import mitsuba_shade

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
