"""``mitsuba-shade verify``: the plugins' self-check against Mitsuba's built-ins.

Every row drives one plugin configuration and, where one exists, its
reference through :mod:`mitsuba_shade.compare.bsdf_checks` and records

* the largest relative error of ``eval``, ``pdf`` and ``sample`` (sampled
  direction, pdf and weight, with identical sample inputs) against the reference,
* the chi-square p-value of ``sample`` against ``pdf`` (at 45 degrees),
* the largest directional albedo over incident angles (the furnace), and
* pass/fail against the limits below.

The command prints one table, optionally writes the same rows as JSON, and
exits with status 1 when any row fails. It runs in well under two minutes on
two CPU cores (JIT kernel compilation dominates).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

#: A plugin equals its reference when every relative error is at most this.
MATCH_TOL = 1e-4
#: Values below this are float noise (errors there are absolute).
NOISE_FLOOR = 1e-4
#: Direction pairs / samples per comparison (the issue asks for >= 1e5).
N_PAIRS = 100_000
#: Samples per furnace estimate (standard error ~2e-4).
N_FURNACE = 200_000
FURNACE_ANGLES_DEG = (0.0, 45.0, 80.0)
CHI2_ANGLE_DEG = 45.0
#: Chi-square significance level (as Mitsuba's own tests).
SIGNIFICANCE = 0.01
#: Largest allowed albedo difference of cooktorrance(dielectric + base) against roughplastic.
ROUGHPLASTIC_ALBEDO_BOUND = 0.15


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


def _fill_reference(row, bsdf, reference, ctx=None, ctx_reference=None, pairs=None):
    from mitsuba_shade.compare import bsdf_checks as bc

    r = bc.compare_to_reference(bsdf, reference, n=N_PAIRS, seed=7, ctx=ctx, floor=NOISE_FLOOR,
                                ctx_reference=ctx_reference, pairs=pairs)
    row.eval_error = max(r["eval"], r["eval_pdf"])
    row.pdf_error = r["pdf"]
    row.sample_error = max(r["sample_wo"], r["sample_pdf"], r["sample_weight"])
    return max(row.eval_error, row.pdf_error, row.sample_error) <= MATCH_TOL


def _fill_chi2(row, bsdf, ctx=None, res=101):
    import numpy as np

    from mitsuba_shade.compare import bsdf_checks as bc

    wi = bc.spherical_to_vector(math.radians(CHI2_ANGLE_DEG))
    passed, p_value, _ = bc.chi2_sampling(bsdf, wi, ctx=ctx, res=res, significance_level=SIGNIFICANCE)
    row.chi2_p = p_value
    weight_error, pdf_error, _ = bc.sampling_consistency(bsdf, wi.astype(np.float32), n=N_PAIRS, seed=3, ctx=ctx)
    if max(weight_error, pdf_error) > MATCH_TOL:
        row.note += f" weight!=eval/pdf ({max(weight_error, pdf_error):.1e});"
        return False
    return passed


def _fill_furnace(row, bsdf, limit=1.0):
    from mitsuba_shade.compare import bsdf_checks as bc

    worst, ok = 0.0, True
    for theta in FURNACE_ANGLES_DEG:
        albedo, se = bc.directional_albedo(bsdf, math.radians(theta), n=N_FURNACE, seed=5)
        worst = max(worst, float(albedo.max()))
        ok &= bool((albedo <= limit + 4 * se + 1e-4).all())
    row.albedo = worst
    return ok


def _smith_g1_numpy(v, kind, alpha):
    """Isotropic Smith G1 in float64, written independently of brdf.microfacet (upper hemisphere)."""
    import numpy as np

    v = np.asarray(v, np.float64)
    t = alpha ** 2 * (v[:, 0] ** 2 + v[:, 1] ** 2) / v[:, 2] ** 2
    if kind == "ggx":
        return 2 / (1 + np.sqrt(1 + t))
    a = 1 / np.sqrt(np.maximum(t, 1e-300))
    return np.where(a >= 1.6, 1.0, (3.535 * a + 2.181 * a * a) / (1 + 2.276 * a + 2.577 * a * a))


# ---------------------------------------------------------------------------
# the battery


def _phong_checks():
    checks = []
    for lobe in ("blinn", "mirror"):
        def run(row, lobe=lobe):
            base = {"diffuse_reflectance": 0.5}
            ok = _fill_reference(row, _load("phong", {**base, "specular_reflectance": 0.0, "lobe": lobe}),
                                 _load("diffuse", {"reflectance": 0.5}))
            full = _load("phong", {**base, "specular_reflectance": 0.4, "exponent": 30.0, "lobe": lobe})
            ok &= _fill_chi2(row, full)
            ok &= _fill_furnace(row, full)
            row.note += " errors: specular 0 vs diffuse; chi2/furnace: both lobes (ks 0.4, n 30);"
            row.passed = ok
        checks.append(Check("phong", f"lobe={lobe}", "diffuse", run))
    return checks


RGB = lambda *v: {"type": "rgb", "value": list(v)}  # noqa: E731

ROUGHCONDUCTOR_CONFIGS = [
    {},
    {"distribution": "ggx", "alpha_u": 0.1, "alpha_v": 0.4, "material": "Cu"},
    {"sample_visible": False, "alpha": 0.3, "material": "Au", "specular_reflectance": RGB(0.9, 0.6, 0.3)},
    {"distribution": "ggx", "sample_visible": False, "alpha_u": 0.5, "alpha_v": 0.2, "material": "Al"},
    {"alpha": 0.05, "eta": RGB(0.2, 1.5, 3.0), "k": RGB(3.0, 2.1, 0.5)},
]


def _cooktorrance_checks():
    checks = []
    for params in ROUGHCONDUCTOR_CONFIGS:
        def run(row, params=params):
            bsdf = _load("cooktorrance", params)
            ok = _fill_reference(row, bsdf, _load("roughconductor", params))
            ok &= _fill_chi2(row, bsdf)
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

    for params in ({"shadowing": "vcavity", "alpha": 0.3},
                   {"shadowing": "vcavity", "distribution": "ggx", "sample_visible": False, "alpha": 0.5}):
        def run_vcavity(row, params=params):
            import numpy as np

            from mitsuba_shade.compare import bsdf_checks as bc

            bsdf = _load("cooktorrance", params)
            smith = _load("cooktorrance", {k: v for k, v in params.items() if k != "shadowing"})
            wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=8)
            keep = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)
            wi, wo = wi[keep], wo[keep]
            v, s = bc.evaluate(bsdf, wi, wo)["eval"][:, 0], bc.evaluate(smith, wi, wo)["eval"][:, 0]
            h = (wi + wo).astype(np.float64)
            h /= np.linalg.norm(h, axis=1, keepdims=True)
            g_v = np.minimum(1, np.minimum(2 * h[:, 2] * wo[:, 2] / np.sum(wo * h, 1),
                                           2 * h[:, 2] * wi[:, 2] / np.sum(wi * h, 1)))
            alpha, kind = params["alpha"], params.get("distribution", "beckmann")
            g_smith = _smith_g1_numpy(wi, kind, alpha) * _smith_g1_numpy(wo, kind, alpha)
            lit = (s > NOISE_FLOOR) & (g_smith > 0)
            ratio_err = bc.max_relative_error(v[lit] / s[lit], g_v[lit] / g_smith[lit])
            row.eval_error = ratio_err
            ok = ratio_err <= MATCH_TOL
            ok &= _fill_chi2(row, bsdf)
            ok &= _fill_furnace(row, bsdf)
            row.note += " eval error: ratio to smith vs G_vcav/(G1 G1);"
            row.passed = ok
        checks.append(Check("cooktorrance", _describe(params), "smith (analytic)", run_vcavity))

    def run_glossy(row):
        import mitsuba as mi  # noqa: F401

        from mitsuba_shade.compare import bsdf_checks as bc

        params = {"alpha": 0.2, "int_ior": 1.5, "specular_reflectance": 0.8}
        bsdf = _load("cooktorrance", {"fresnel": "dielectric", **params})
        ok = _fill_reference(row, bsdf, _load("roughplastic", params), ctx=_context(0),
                             pairs=bc.upper_hemisphere_pairs(N_PAIRS, seed=5))
        ok &= _fill_chi2(row, bsdf)
        row.note += " glossy component (index 0) only; upper hemisphere;"
        row.passed = ok
    checks.append(Check("cooktorrance", "fresnel=dielectric, alpha=0.2, int_ior=1.5", "roughplastic glossy", run_glossy))

    def run_plastic(row):
        import mitsuba as mi
        import numpy as np

        from mitsuba_shade.compare import bsdf_checks as bc

        eta = 1.5
        bsdf = _load("cooktorrance", {"fresnel": "dielectric", "int_ior": eta, "alpha": 0.2, "diffuse_reflectance": 0.5})
        plastic = _load("plastic", {"int_ior": eta, "diffuse_reflectance": 0.5})
        wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=6)
        e, r = bc.evaluate(bsdf, wi, wo, _context(1)), bc.evaluate(plastic, wi, wo, _context(1))
        fdr = float(np.atleast_1d(np.array(mi.fresnel_diffuse_reflectance(mi.Float(1 / eta))))[0])
        factor = eta ** 2 * (1 - fdr)
        lit = r["eval"][:, 0] > NOISE_FLOOR
        row.eval_error = bc.max_relative_error(e["eval"][lit], r["eval"][lit] * factor)
        ok = row.eval_error <= MATCH_TOL
        ok &= _fill_chi2(row, bsdf)
        ok &= _fill_furnace(row, _load("cooktorrance", {"fresnel": "dielectric", "int_ior": eta, "alpha": 0.2,
                                                         "diffuse_reflectance": 1.0}))
        row.note += (f" diffuse part = plastic's x eta^2 (1 - fdr_int) = {factor:.4f} (no 1/eta^2, no"
                     " re-reflection under the coating); furnace with rho = 1;")
        row.passed = ok
    checks.append(Check("cooktorrance", "fresnel=dielectric + diffuse 0.5", "plastic diffuse", run_plastic))

    def run_roughplastic(row):
        from mitsuba_shade.compare import bsdf_checks as bc

        params = {"alpha": 0.2, "int_ior": 1.5, "diffuse_reflectance": 0.5}
        bsdf = _load("cooktorrance", {"fresnel": "dielectric", **params})
        ref = _load("roughplastic", params)
        worst, albedo = 0.0, 0.0
        for theta in FURNACE_ANGLES_DEG + (85.0,):
            a, _ = bc.directional_albedo(bsdf, math.radians(theta), n=N_FURNACE, seed=2)
            b, _ = bc.directional_albedo(ref, math.radians(theta), n=N_FURNACE, seed=2)
            worst = max(worst, float(abs(a - b).max()))
            albedo = max(albedo, float(a.max()))
        row.albedo = albedo
        row.note += (f" full BSDF: max albedo difference {worst:.3f} (bound {ROUGHPLASTIC_ALBEDO_BOUND}):"
                     " roughplastic's base uses the rough transmittance table and re-reflection;")
        row.passed = worst <= ROUGHPLASTIC_ALBEDO_BOUND
    checks.append(Check("cooktorrance", "fresnel=dielectric + diffuse 0.5 (full)", "roughplastic", run_roughplastic))

    def run_schlick(row):
        bsdf = _load("cooktorrance", {"fresnel": "schlick", "f0": 0.1, "alpha": 0.4, "shadowing": "vcavity",
                                      "diffuse_reflectance": 1.0})
        ok = _fill_chi2(row, bsdf)
        ok &= _fill_furnace(row, bsdf)
        row.passed = ok
    checks.append(Check("cooktorrance", "fresnel=schlick f0=0.1 vcavity + diffuse 1", "-", run_schlick))
    return checks


def _toon_checks():
    checks = []
    for params, factor in (({}, 0.75), ({"bands": 3, "smooth": 0.1}, 2 / 3),
                           ({"specular_reflectance": 0.3, "highlight_size": 0.2}, None)):
        def run(row, params=params, factor=factor):
            import numpy as np

            from mitsuba_shade.brdf import toon as toon_math
            from mitsuba_shade.compare import bsdf_checks as bc

            rho = 0.8
            bsdf = _load("toon", {"reflectance": rho, **params})
            bands, smooth = params.get("bands", 4), params.get("smooth", 0.0)
            # eval against the band table rho Q(cos theta_o) / pi (bands only)
            lobe = _load("toon", {"reflectance": rho, "bands": bands, "smooth": smooth})
            wi, wo = bc.upper_hemisphere_pairs(N_PAIRS, seed=4)
            import mitsuba as mi

            q = np.array(toon_math.band_quantize(mi.Float(wo[:, 2]), bands, smooth), dtype=np.float64)
            e = bc.evaluate(lobe, wi, wo)["eval"][:, 0]
            row.eval_error = bc.max_relative_error(e, rho * q / np.pi, floor=NOISE_FLOOR)
            ok = row.eval_error <= MATCH_TOL
            hard = smooth == 0
            ok &= _fill_chi2(row, bsdf, res=201 if hard else 101)
            ok &= _fill_furnace(row, bsdf, limit=1.0 if factor is None else factor * rho)
            if factor is not None:
                ok &= abs(row.albedo - factor * rho) <= 1e-4
                row.note += f" albedo = {factor:.4g} rho (rho = {rho});"
            row.passed = ok
        checks.append(Check("toon", _describe(params), "band table", run))
    return checks


def all_checks() -> list[Check]:
    return _phong_checks() + _cooktorrance_checks() + _toon_checks()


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
