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
