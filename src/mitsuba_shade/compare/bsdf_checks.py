"""Property checks of a BSDF, shared by the test suite and ``mitsuba-shade verify``.

Every function takes *loaded* BSDF objects (``mi.load_dict(...)``) so that a
plugin and its reference are driven through exactly the same calls. Arrays
cross the Dr.Jit boundary as NumPy: directions are ``(n, 3) float32`` in the
local shading frame (z = normal), spectra ``(n, c) float32``.

Checks run in JIT variants (``llvm_*``/``cuda_*``); ``eval``/``pdf`` helpers
also work in scalar variants, where they loop in Python (keep ``n`` small).
"""

from __future__ import annotations

import os
import shutil
import tempfile

from dataclasses import dataclass, field
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
from mitsuba import chi2

from mitsuba_shade import measure
from mitsuba_shade.compare import references as ref

# ---------------------------------------------------------------------------
# directions and interactions


def spherical_to_vector(theta, phi=0.0) -> np.ndarray:
    """Unit vector(s) at polar angle ``theta`` (from +z) and azimuth ``phi``, radians."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, np.float64), np.asarray(phi, np.float64))
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)


def random_direction_pairs(n: int, seed: int = 0, special_fraction: float = 0.25):
    """``(wi, wo)``, each ``(n, 3) float32``: mostly uniform on the sphere, plus hard cases.

    A ``special_fraction`` of the pairs are the cases that break naive code:
    grazing directions (|z| <= 1e-6), wo = -wi, wo = mirror(wi), wo = wi,
    directions exactly on the normal and below the horizon.
    """
    rng = np.random.default_rng(seed)

    def uniform(m):
        v = rng.normal(size=(m, 3))
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    wi, wo = uniform(n), uniform(n)
    n_special = int(n * special_fraction)
    kinds = rng.integers(0, 6, n_special)
    idx = rng.choice(n, n_special, replace=False)
    for kind in range(6):
        sel = idx[kinds == kind]
        if kind == 0:  # grazing wi and wo
            for v in (wi, wo):
                v[sel, 2] = rng.uniform(-1e-6, 1e-6, sel.size)
        elif kind == 1:
            wo[sel] = -wi[sel]
        elif kind == 2:
            wo[sel] = wi[sel] * np.array([-1, -1, 1])
        elif kind == 3:
            wo[sel] = wi[sel]
        elif kind == 4:
            wi[sel] = [0, 0, 1]
        else:
            wo[sel] = [0, 0, 1] if rng.random() < 0.5 else [0, 0, -1]
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    return wi.astype(np.float32), wo.astype(np.float32)


def upper_hemisphere_pairs(n: int, seed: int = 0):
    """``(wi, wo)`` uniform on the upper hemisphere, ``(n, 3) float32`` each."""
    wi, wo = random_direction_pairs(n, seed, special_fraction=0.0)
    wi[:, 2], wo[:, 2] = np.abs(wi[:, 2]), np.abs(wo[:, 2])
    return wi, wo


def to_vector3f(v) -> "mi.Vector3f":
    """``(n, 3)`` NumPy directions -> a ``mi.Vector3f`` of width n."""
    return mi.Vector3f(np.ascontiguousarray(np.asarray(v, np.float32).T))


def local_interaction(wi, n=None):
    """A SurfaceInteraction3f in the local frame with incident direction(s) ``wi``.

    Parameters
    ----------
    wi : (n, 3) array or (3,) array; a single direction is broadcast to width ``n``.
    """
    wi = np.asarray(wi, np.float32)
    if wi.ndim == 1:
        width = n or 1
        si = dr.zeros(mi.SurfaceInteraction3f, width)
        si.wi = mi.Vector3f(*[float(c) for c in wi])
    else:
        si = dr.zeros(mi.SurfaceInteraction3f, wi.shape[0])
        si.wi = to_vector3f(wi)
    si.uv = mi.Point2f(0.5, 0.5)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(550.0)
    return si


def _np_spectrum(value, n: int | None = None) -> np.ndarray:
    array = np.array(value, dtype=np.float64)
    array = array.T if array.ndim == 2 else array.reshape(-1, 1)
    return _widen(array, n)


def _widen(array: np.ndarray, n: int | None) -> np.ndarray:
    """``array`` with its first axis broadcast to ``n``: a BSDF may return a width-1
    literal (e.g. a constant pdf) for a width-n call, which Dr.Jit broadcasts."""
    if n is not None and array.shape[0] == 1 and n != 1:
        return np.broadcast_to(array, (n,) + array.shape[1:]).copy()
    return array


def evaluate(bsdf, wi, wo, ctx=None) -> dict:
    """``eval``, ``pdf`` and ``eval_pdf`` of ``bsdf`` on direction pairs.

    Returns a dict of NumPy arrays: ``eval`` (n, c), ``pdf`` (n,),
    ``eval_pdf_value`` (n, c), ``eval_pdf_pdf`` (n,), float64.
    In scalar variants this loops over the pairs in Python.
    """
    ctx = ctx or mi.BSDFContext()
    if not dr.is_jit_v(mi.Float):
        rows = [_evaluate_scalar(bsdf, a, b, ctx) for a, b in zip(wi, wo)]
        return {k: np.array([r[k] for r in rows]) for k in rows[0]}
    si = local_interaction(wi)
    wo_v = to_vector3f(wo)
    value = bsdf.eval(ctx, si, wo_v)
    pdf = bsdf.pdf(ctx, si, wo_v)
    ep_value, ep_pdf = bsdf.eval_pdf(ctx, si, wo_v)
    n = len(wi)
    return {
        "eval": _np_spectrum(value, n),
        "pdf": _widen(np.array(pdf, dtype=np.float64).reshape(-1), n),
        "eval_pdf_value": _np_spectrum(ep_value, n),
        "eval_pdf_pdf": _widen(np.array(ep_pdf, dtype=np.float64).reshape(-1), n),
    }


def _evaluate_scalar(bsdf, wi, wo, ctx):
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = mi.Vector3f(*map(float, wi))
    si.uv = mi.Point2f(0.5, 0.5)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum(550.0)
    wo_v = mi.Vector3f(*map(float, wo))
    ep_value, ep_pdf = bsdf.eval_pdf(ctx, si, wo_v)
    return {
        "eval": np.atleast_1d(np.array(bsdf.eval(ctx, si, wo_v), dtype=np.float64)),
        "pdf": float(bsdf.pdf(ctx, si, wo_v)),
        "eval_pdf_value": np.atleast_1d(np.array(ep_value, dtype=np.float64)),
        "eval_pdf_pdf": float(ep_pdf),
    }


def sample(bsdf, wi, sample1, sample2, ctx=None) -> dict:
    """``sample`` of ``bsdf`` (JIT variants).

    Parameters
    ----------
    wi : (n, 3) or (3,) float32
    sample1 : (n,) float32 in [0, 1)
    sample2 : (n, 2) float32 in [0, 1)^2

    Returns a dict of NumPy arrays: ``wo`` (n, 3), ``pdf`` (n,), ``weight``
    (n, c), ``sampled_type`` (n,), ``sampled_component`` (n,).
    """
    ctx = ctx or mi.BSDFContext()
    sample1 = np.asarray(sample1, np.float32)
    si = local_interaction(wi, sample1.shape[0])
    bs, weight = bsdf.sample(ctx, si, mi.Float(sample1), mi.Point2f(np.ascontiguousarray(np.asarray(sample2, np.float32).T)))
    n = sample1.shape[0]
    wo = np.array(bs.wo, dtype=np.float64)
    return {
        "wo": _widen(wo.T if wo.ndim == 2 else wo.reshape(1, 3), n),
        "pdf": _widen(np.array(bs.pdf, dtype=np.float64).reshape(-1), n),
        "weight": _np_spectrum(weight, n),
        "sampled_type": _widen(np.array(bs.sampled_type).reshape(-1), n),
        "sampled_component": _widen(np.array(bs.sampled_component).reshape(-1), n),
    }


def uniform_samples(n: int, seed: int = 0):
    """``(sample1 (n,), sample2 (n, 2))`` float32 uniform in [0, 1)."""
    rng = np.random.default_rng(seed)
    s = rng.random((n, 3), dtype=np.float32)
    return s[:, 0], s[:, 1:]


# ---------------------------------------------------------------------------
# comparisons


def max_relative_error(value, reference, floor: float = 1e-6) -> float:
    """``max |value - reference| / max(|reference|, floor)`` over all entries.

    ``floor`` keeps values at float-noise level from dominating: where the
    reference is below it, the error is absolute (scaled by 1/floor).
    """
    err = relative_errors(value, reference, floor)
    return float(err.max()) if err.size else 0.0


def relative_errors(value, reference, floor: float = 1e-6) -> np.ndarray:
    """The per-row error of :func:`max_relative_error`: ``(n,)`` float64 for ``(n,)`` or ``(n, c)`` inputs.

    A non-finite entry on either side is an infinite error (a NaN must not
    vanish in a max), so ``argmax`` names the pair where two BSDFs differ most.
    """
    value = np.asarray(value, np.float64)
    reference = np.asarray(reference, np.float64)
    if value.shape != reference.shape:
        raise ValueError(f"shape mismatch {value.shape} vs {reference.shape}")
    with np.errstate(invalid="ignore"):
        err = np.abs(value - reference) / np.maximum(np.abs(reference), floor)
    err[~np.isfinite(value) | ~np.isfinite(reference)] = np.inf
    if err.ndim <= 1:
        return err
    return err.reshape(err.shape[0], -1).max(axis=1) if err.size else np.zeros(err.shape[0])


def finite_nonnegative_report(arrays: dict) -> list[str]:
    """Names of the arrays (by key) that hold NaN, Inf or negative entries, with counts."""
    problems = []
    for name, a in arrays.items():
        a = np.asarray(a, np.float64)
        bad_finite = int((~np.isfinite(a)).sum())
        bad_sign = int((a < 0).sum())
        if bad_finite or bad_sign:
            problems.append(f"{name}: {bad_finite} non-finite, {bad_sign} negative")
    return problems


# ---------------------------------------------------------------------------
# sampling: chi-square and consistency


class TangentSphericalDomain:
    """Equal-area ``(phi, cos theta)`` map of the sphere with its pole on the tangent +y axis.

    ``mitsuba.chi2.SphericalDomain`` puts its pole on the normal, where its
    cells are thin slivers, and the horizon in the middle of a row of cells
    when ``res`` is odd: sharp lobes at normal incidence and lobes cut by the
    horizon are then integrated badly and the test rejects a correct sampler.
    Here the normal lies on the domain's equator (uniform resolution), and the
    horizon z = 0 is the pair of meridians phi = 0 and phi = +-pi, which are
    always cell boundaries. Keep ``wi`` in the xz plane (the lobes then stay
    away from the poles at +-y).
    """

    def bounds(self):
        return mi.ScalarBoundingBox2f([-dr.pi, -1], [dr.pi, 1])

    def aspect(self):
        return 2

    def map_forward(self, p):
        cos_theta = -p.y
        sin_theta = dr.safe_sqrt(dr.fma(-cos_theta, cos_theta, 1))
        sin_phi, cos_phi = dr.sincos(p.x)
        return mi.Vector3f(cos_phi * sin_theta, cos_theta, sin_phi * sin_theta)

    def map_backward(self, v):
        return mi.Vector2f(dr.atan2(v.z, v.x), -v.y)


def chi2_sampling(bsdf, wi, ctx=None, sample_count: int = ref.CHI2_SAMPLES, res: int = ref.CHI2_RES, ires: int = 12,
                  pdf_func=None, seed: int = 0, significance_level: float = ref.CHI2_SIGNIFICANCE,
                  keep_data=None):
    """Pearson chi-square test of ``bsdf.sample`` against ``bsdf.pdf`` (``mitsuba.chi2``).

    Parameters
    ----------
    bsdf : loaded BSDF
    wi : (3,) incident direction, local frame, preferably in the xz plane
    res, ires : histogram rows and trapezoid points per cell side; raise
        ``res`` (e.g. 201) for very sharp lobes (Phong n > 1000, alpha < 0.03)
    pdf_func : optional callable(wo: Vector3f) -> Float replacing ``bsdf.pdf``
        (a negative control passes a deliberately wrong density here)
    keep_data : optional path: on a failure, the harness's ``chi2_data.py``
        (histogram and integrated pdf, for plotting) is moved there. The harness
        writes it into the working folder; here it runs in a scratch folder, so
        without ``keep_data`` nothing is ever left behind.

    Returns ``(passed: bool, p_value: float, messages: str)``.
    """
    ctx = ctx or mi.BSDFContext()
    wi = [float(c) for c in np.asarray(wi, np.float64) / np.linalg.norm(wi)]

    def make_si(n):
        si = dr.zeros(mi.SurfaceInteraction3f, n)
        si.wi = mi.Vector3f(*wi)
        si.uv = mi.Point2f(0.5, 0.5)
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        if mi.is_spectral:
            si.wavelengths = mi.Spectrum(550.0)
        return si

    def sample_func(u, *args):
        si = make_si(dr.width(u))
        bs, weight = bsdf.sample(ctx, si, u[0], mi.Point2f(u[1], u[2]))
        invalid = dr.all(weight == 0) | (bs.pdf <= 0) | ~dr.all(dr.isfinite(bs.wo))
        # A rejected sample may carry a NaN direction (e.g. a visible-normal
        # sample on the disk rim at normal incidence, in Mitsuba's own plugins
        # too); the harness rejects any point outside the domain, so park it
        # on the normal with weight 0: it still counts as lost probability.
        wo = dr.select(invalid, mi.Vector3f(0, 0, 1), bs.wo)
        return wo, mi.Float(dr.select(invalid, 0.0, 1.0))

    def default_pdf(wo, *args):
        return bsdf.pdf(ctx, make_si(dr.width(wo)), wo)

    def pdf_wrapper(wo, *args):
        if pdf_func is None:
            return default_pdf(wo)
        return pdf_func(wo)

    test = chi2.ChiSquareTest(domain=TangentSphericalDomain(), sample_func=sample_func, pdf_func=pdf_wrapper,
                              sample_dim=3, sample_count=sample_count, res=res, ires=ires, seed=seed)
    # The harness writes chi2_data.py into the working directory on failure:
    # keep that out of the caller's folders.
    with tempfile.TemporaryDirectory() as scratch:
        cwd = os.getcwd()
        os.chdir(scratch)
        try:
            passed = bool(test.run(significance_level=significance_level, quiet=True))
            if not passed and keep_data is not None and hasattr(test, "_dump_tables"):
                # run(quiet=False) would write the tables, but also print to stdout
                test._dump_tables()
        finally:
            os.chdir(cwd)
        written = os.path.join(scratch, "chi2_data.py")
        if keep_data is not None and os.path.exists(written):
            target = Path(keep_data)
            target.parent.mkdir(parents=True, exist_ok=True)
            stem, k = target.stem, 1
            while target.exists():  # never overwrite an earlier run's file
                target, k = target.with_name(f"{stem}_{k}{target.suffix}"), k + 1
            shutil.move(written, target)
    p_value = float(test.p_value) if getattr(test, "p_value", None) is not None else float("nan")
    return passed, p_value, test.messages


def sampling_consistency(bsdf, wi, n: int = 100_000, seed: int = 0, ctx=None):
    """Relative errors of ``weight`` vs ``eval/pdf`` and of ``bs.pdf`` vs ``pdf`` at sampled directions.

    Returns ``(weight_error, pdf_error, n_valid)``; only samples with a
    non-zero weight and pdf above 1e-3 count (below it, float noise dominates).
    """
    ctx = ctx or mi.BSDFContext()
    s1, s2 = uniform_samples(n, seed)
    s = sample(bsdf, wi, s1, s2, ctx)
    valid = (s["pdf"] > 1e-3) & np.any(s["weight"] != 0, axis=1) & (s["wo"][:, 2] > 1e-4)
    wi_rep = np.broadcast_to(np.asarray(wi, np.float32), (n, 3))[valid]
    if not valid.any():
        return 0.0, 0.0, 0
    e = evaluate(bsdf, wi_rep, s["wo"][valid].astype(np.float32), ctx)
    expected_weight = e["eval"] / e["pdf"][:, None]
    weight_error = max_relative_error(s["weight"][valid], expected_weight, floor=1e-4)
    pdf_error = max_relative_error(s["pdf"][valid], e["pdf"], floor=1e-3)
    return weight_error, pdf_error, int(valid.sum())


def eval_pdf_consistency(bsdf, wi, wo, ctx=None) -> dict:
    """Whether ``eval_pdf`` returns exactly ``(eval, pdf)`` on the pairs ``(wi, wo)``.

    Returns ``value_equal`` and ``pdf_equal`` (bit for bit, bools) and
    ``nonzero_pdf_fraction``: the share of pairs with a positive pdf, which
    the caller bounds from below so that the equality is not that of two
    all-zero arrays.
    """
    e = evaluate(bsdf, wi, wo, ctx)
    return {
        "value_equal": bool(np.array_equal(e["eval"], e["eval_pdf_value"])),
        "pdf_equal": bool(np.array_equal(e["pdf"], e["eval_pdf_pdf"])),
        "nonzero_pdf_fraction": float((e["pdf"] > 0).mean()),
    }


@dataclass
class AngleResult:
    """The sampling checks at one incident angle (see :func:`sampling_battery`)."""
    theta_deg: float
    weight_error: float
    pdf_error: float
    n_valid: int
    chi2_passed: bool | None  # None: chi-square not run at this angle
    chi2_p: float
    chi2_messages: str = ""


@dataclass
class BatteryResult:
    """What :func:`sampling_battery` measured; :meth:`failures` judges it."""
    n_pairs: int
    value_equal: bool
    pdf_equal: bool
    nonzero_pdf_fraction: float
    angles: list = field(default_factory=list)

    def failures(self, min_nonzero_pdf_fraction: float = 0.05, min_valid_fraction: float = 0.25,
                 tol: float = ref.CONSISTENCY_TOL) -> list[str]:
        """One line per broken promise; empty when the BSDF passes.

        Parameters
        ----------
        min_nonzero_pdf_fraction : the share of the random pairs that must have
            a positive pdf (the eval_pdf equality must not hold vacuously)
        min_valid_fraction : the share of the samples at each angle that must
            count in the weight == eval/pdf check (non-zero weight, pdf > 1e-3)
        tol : largest relative error of weight vs eval/pdf and bs.pdf vs pdf
        """
        problems = []
        if not self.value_equal:
            problems.append("eval_pdf value != eval")
        if not self.pdf_equal:
            problems.append("eval_pdf pdf != pdf")
        if not self.nonzero_pdf_fraction > min_nonzero_pdf_fraction:
            problems.append(f"only {self.nonzero_pdf_fraction:.3f} of the pairs have pdf > 0 "
                            f"(need > {min_nonzero_pdf_fraction})")
        for a in self.angles:
            at = f"theta_i={a.theta_deg:g}:"
            if not a.n_valid > min_valid_fraction * self.n_pairs:
                problems.append(f"{at} only {a.n_valid} of {self.n_pairs} samples valid")
            if not a.weight_error < tol:
                problems.append(f"{at} weight != eval/pdf (relative error {a.weight_error:.2e})")
            if not a.pdf_error < tol:
                problems.append(f"{at} sampled pdf != pdf (relative error {a.pdf_error:.2e})")
            if a.chi2_passed is False:
                problems.append(f"{at} chi-square rejects sample vs pdf (p = {a.chi2_p:.3g})\n"
                                f"{a.chi2_messages[-400:]}")
        return problems

    @property
    def min_chi2_p(self) -> float:
        """The smallest chi-square p-value over the angles (nan without angles)."""
        return min((a.chi2_p for a in self.angles if a.chi2_passed is not None), default=float("nan"))


def sampling_battery(bsdf, angles_deg, ctx=None, n_pairs: int = ref.N_PAIRS, chi2_res: int = ref.CHI2_RES,
                     chi2_samples: int = ref.CHI2_SAMPLES, significance_level: float = ref.CHI2_SIGNIFICANCE,
                     chi2_angles_deg=None) -> BatteryResult:
    """The consistency and sampling checks every BSDF must pass, in one call.

    * ``eval_pdf == (eval, pdf)`` bit for bit on ``n_pairs``
      :func:`random_direction_pairs` (seed 1), hard cases included;
    * at each incident polar angle in ``angles_deg`` (degrees, in the xz plane):
      the sampled weight equals eval/pdf and the sampled pdf equals pdf at the
      sampled directions (:func:`sampling_consistency`, ``n_pairs`` samples,
      seed 2), and the chi-square test of ``sample`` against ``pdf``
      (:func:`chi2_sampling`, ``chi2_samples`` samples, ``chi2_res`` rows),
      at the angles of ``chi2_angles_deg`` only where given (the chi-square
      test costs ten times the rest).

    Catches: an ``eval_pdf`` that drifts from ``eval``/``pdf`` (e.g. a mask
    applied in one only), a weight that is not f cos / pdf (a missing cosine or
    mixture weight in ``sample``), and a sampler whose density is not ``pdf``
    (a missing Jacobian, a wrong lobe probability). Returns a
    :class:`BatteryResult`; ``result.failures()`` lists what broke.
    """
    wi, wo = random_direction_pairs(n_pairs, seed=1)
    e = eval_pdf_consistency(bsdf, wi, wo, ctx)
    result = BatteryResult(n_pairs, e["value_equal"], e["pdf_equal"], e["nonzero_pdf_fraction"])
    for theta_deg in angles_deg:
        wi1 = spherical_to_vector(np.radians(theta_deg)).astype(np.float32)
        weight_error, pdf_error, n_valid = sampling_consistency(bsdf, wi1, n=n_pairs, seed=2, ctx=ctx)
        passed, p_value, messages = None, float("nan"), ""
        if chi2_angles_deg is None or theta_deg in chi2_angles_deg:
            passed, p_value, messages = chi2_sampling(bsdf, wi1, ctx=ctx, sample_count=chi2_samples, res=chi2_res,
                                                      significance_level=significance_level)
        result.angles.append(AngleResult(float(theta_deg), weight_error, pdf_error, n_valid, passed, p_value,
                                         messages))
    return result


def lobe_choice_fraction(bsdf, wi, component: int, n: int = 100_000, ctx=None) -> float:
    """Share of ``sample`` calls at ``wi`` that pick ``component`` (``bs.sampled_component``).

    ``sample1`` is stratified, ``(k + 0.5) / n`` for k = 0 .. n-1, so for a
    plugin that picks a lobe by ``sample1 < p`` the share equals p to within
    1/n: a lobe-selection probability can be checked to 1e-5, far below any
    slip in its formula, without Monte Carlo noise.
    """
    sample1 = ((np.arange(n) + 0.5) / n).astype(np.float32)
    sample2 = np.full((n, 2), 0.5, np.float32)
    s = sample(bsdf, np.asarray(wi, np.float32), sample1, sample2, ctx)
    return float((s["sampled_component"] == component).mean())


def non_differentiable(params, key: str) -> bool:
    """Whether ``mi.traverse`` marked ``key`` non-differentiable.

    ``mi.ParamFlags.Differentiable`` is 0, so ``flags & Differentiable`` is 0
    for every parameter; only the ``NonDifferentiable`` bit tells.
    """
    return bool(int(params.flags(key)) & int(mi.ParamFlags.NonDifferentiable))


# ---------------------------------------------------------------------------
# robustness: the sweep of hard inputs, and reciprocity


#: The input kinds of :func:`sweep_directions`, in the order of their codes.
SWEEP_KINDS = ("uniform", "exact grazing (z = 0)", "below the horizon", "wo = -wi", "NaN/Inf input")


def sweep_directions(n: int, seed: int = 0):
    """``(wi, wo, kind)``: ``n`` direction pairs, a fifth of each kind of :data:`SWEEP_KINDS`.

    ``wi``, ``wo`` are ``(n, 3) float32``; ``kind`` is ``(n,) int8``, the index
    into :data:`SWEEP_KINDS` of the case each pair belongs to:

    * uniform on the sphere;
    * exact grazing: ``z = 0`` exactly in ``wi``, in ``wo``, or in both (so
      ``cos theta_i + cos theta_o`` and ``cos theta_i cos theta_o`` are 0);
    * below the horizon: ``wi`` and/or ``wo`` with ``z < 0``, including the
      straight-down direction;
    * ``wo = -wi`` (exactly);
    * a NaN, +Inf or -Inf component in ``wi`` or ``wo``.
    """
    rng = np.random.default_rng(seed)

    def uniform(m):
        v = rng.normal(size=(m, 3))
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    kind = (np.arange(n) * len(SWEEP_KINDS) // max(n, 1)).astype(np.int8)
    wi, wo = uniform(n), uniform(n)
    grazing = np.flatnonzero(kind == 1)
    which = grazing % 3  # 0: wi, 1: wo, 2: both on the horizon
    for v, sel in ((wi, grazing[which != 1]), (wo, grazing[which != 0])):
        v[sel, 2] = 0.0
        v[sel] /= np.linalg.norm(v[sel], axis=1, keepdims=True)
    below = np.flatnonzero(kind == 2)
    wi[below[below % 3 != 1], 2] = -np.abs(wi[below[below % 3 != 1], 2])
    wo[below[below % 3 != 0], 2] = -np.abs(wo[below[below % 3 != 0], 2])
    wo[below[::7]] = [0.0, 0.0, -1.0]
    opposite = np.flatnonzero(kind == 3)
    wi[opposite, 2] = np.abs(wi[opposite, 2])
    wo[opposite] = -wi[opposite]
    bad = np.flatnonzero(kind == 4)
    values = np.array([np.nan, np.inf, -np.inf])[np.arange(bad.size) % 3]
    component = (np.arange(bad.size) // 3) % 3
    target = (np.arange(bad.size) // 9) % 2
    for v, t in ((wi, 0), (wo, 1)):
        sel = target == t
        v[bad[sel], component[sel]] = values[sel]
    return wi.astype(np.float32), wo.astype(np.float32), kind


def _sample_scalar(bsdf, wi, sample1, sample2, ctx):
    rows = {"wo": [], "pdf": [], "weight": []}
    for a, u, v in zip(wi, sample1, sample2):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wi = mi.Vector3f(*map(float, a))
        si.uv = mi.Point2f(0.5, 0.5)
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        if mi.is_spectral:
            si.wavelengths = mi.Spectrum(550.0)
        bs, weight = bsdf.sample(ctx, si, float(u), mi.Point2f(float(v[0]), float(v[1])))
        rows["wo"].append(np.array(bs.wo, np.float64))
        rows["pdf"].append(float(bs.pdf))
        rows["weight"].append(np.atleast_1d(np.array(weight, np.float64)))
    return {k: np.array(v) for k, v in rows.items()}


def sweep(bsdf, n: int = ref.N_ROBUST, seed: int = 0, ctx=None) -> dict:
    """Drive ``eval``, ``pdf``, ``eval_pdf`` and ``sample`` with :func:`sweep_directions`.

    The promise checked: on any input, finite or not, every output is finite
    and non-negative, and no call raises. ``sample`` gets the pairs' ``wi``
    with uniform ``(sample1, sample2)``, a tenth of them the corners 0 and
    1 - 2^-24; its ``wo`` and ``pdf`` are judged only where its weight is
    non-zero (a rejected sample may carry anything), its weight everywhere.
    In scalar variants the calls loop in Python (keep ``n`` at a few thousand).

    Returns a dict: ``n`` (pairs), ``problems`` (one line per output and input
    kind that broke, with counts and one offending pair), ``error`` (the
    exception's one-line text, or ``None``).
    """
    ctx = ctx or mi.BSDFContext()
    wi, wo, kind = sweep_directions(n, seed)
    s1, s2 = uniform_samples(n, seed + 1)
    corners = np.arange(n) % 10 == 0
    edge = np.float32(1 - 2 ** -24)
    s1[corners] = np.where(np.arange(n)[corners] % 20 == 0, 0.0, edge)
    s2[corners] = np.where((np.arange(n)[corners] % 20 == 0)[:, None], 0.0, edge)
    try:
        e = evaluate(bsdf, wi, wo, ctx)
        if dr.is_jit_v(mi.Float):
            s = sample(bsdf, wi, s1, s2, ctx)
        else:
            s = _sample_scalar(bsdf, wi, s1, s2, ctx)
    except Exception as exc:  # the check is "no exception": report it, do not crash the caller
        text = str(exc).strip().splitlines()
        return {"n": n, "problems": [], "error": f"{type(exc).__name__}: {text[-1] if text else ''}"}
    valid = np.any(s["weight"] != 0, axis=1)
    outputs = {
        "eval": (e["eval"], np.ones(n, bool)), "pdf": (e["pdf"], np.ones(n, bool)),
        "eval_pdf value": (e["eval_pdf_value"], np.ones(n, bool)), "eval_pdf pdf": (e["eval_pdf_pdf"], np.ones(n, bool)),
        "sample weight": (s["weight"], np.ones(n, bool)), "sample pdf": (s["pdf"], valid),
        "sample wo": (s["wo"], valid),
    }
    problems = []
    for name, (values, judged) in outputs.items():
        values = values.reshape(n, -1)
        non_finite = ~np.all(np.isfinite(values), axis=1) & judged
        negative = np.any(values < 0, axis=1) & judged & (name != "sample wo")
        for code, label in enumerate(SWEEP_KINDS):
            here = kind == code
            bad = (non_finite | negative) & here
            if bad.any():
                first = int(np.flatnonzero(bad)[0])
                problems.append(f"{name}: {int((non_finite & here).sum())} non-finite, "
                                f"{int((negative & here).sum())} negative on {label} "
                                f"(e.g. wi={_fmt_vector(wi[first])}, wo={_fmt_vector(wo[first])})")
    return {"n": n, "problems": problems, "error": None}


def _fmt_vector(v) -> str:
    return "(" + ", ".join(f"{float(c):.3g}" for c in v) + ")"


def reciprocity_error(bsdf, n: int = ref.N_PAIRS, seed: int = 0, ctx=None, floor: float = ref.NOISE_FLOOR):
    """Largest relative asymmetry of ``f(wi, wo)`` and ``f(wo, wi)`` (Helmholtz reciprocity).

    ``f = eval / cos theta_o`` (``eval`` includes the cosine), on
    :func:`upper_hemisphere_pairs` with both directions at least 3 degrees
    above the horizon (there the division by the cosine turns float noise
    into large errors). Returns ``(error, (theta_i, theta_o, delta_phi) in
    degrees of the worst pair, number of pairs compared)``; pairs where both
    values are below ``floor`` count as equal.
    """
    wi, wo = upper_hemisphere_pairs(n, seed)
    keep = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)
    wi, wo = wi[keep], wo[keep]
    forward = evaluate(bsdf, wi, wo, ctx)["eval"] / wo[:, 2:3].astype(np.float64)
    backward = evaluate(bsdf, wo, wi, ctx)["eval"] / wi[:, 2:3].astype(np.float64)
    err = relative_errors(forward, backward, floor)
    if not err.size:
        return 0.0, (float("nan"),) * 3, 0
    worst = int(np.argmax(err))
    return float(err[worst]), pair_angles(wi[worst], wo[worst]), int(err.size)


def pair_angles(wi, wo) -> tuple:
    """``(theta_i, theta_o, phi_o - phi_i)`` in degrees of one direction pair (local frame)."""
    wi, wo = np.asarray(wi, np.float64), np.asarray(wo, np.float64)
    theta = [float(np.degrees(np.arccos(np.clip(v[2] / np.linalg.norm(v), -1, 1)))) for v in (wi, wo)]
    dphi = float(np.degrees(np.arctan2(wo[1], wo[0]) - np.arctan2(wi[1], wi[0])))
    return theta[0], theta[1], (dphi + 180.0) % 360.0 - 180.0


# ---------------------------------------------------------------------------
# energy


def directional_albedo(bsdf, theta_i: float, n: int = 1_000_000, seed: int = 0, ctx=None,
                       method: str = "sample"):
    """Directional albedo ``integral f cos dwo`` at incident polar angle ``theta_i`` (radians).

    ``method="sample"`` averages the sampled weights (low variance; trusts the
    sampler, which chi-square and :func:`sampling_consistency` check);
    ``method="uniform"`` averages ``eval / (1 / 2 pi)`` over uniform
    hemisphere directions (independent of the sampler, noisier for sharp lobes).

    Returns ``(albedo (c,), standard_error (c,))`` as float64 arrays:
    :func:`mitsuba_shade.measure.albedo`'s ``mc`` method (``strategy`` ``bsdf`` / ``uniform``).
    """
    if method not in ("sample", "uniform"):
        raise ValueError(f"method must be 'sample' or 'uniform', got '{method}'")
    return measure.albedo(bsdf, theta_i, "mc", samples=n, seed=seed, ctx=ctx,
                          strategy="bsdf" if method == "sample" else "uniform")


# ---------------------------------------------------------------------------
# plugin against reference


def compare_to_reference(bsdf, reference, n: int = 100_000, seed: int = 0, ctx=None, floor: float = 1e-4,
                         ctx_reference=None, pairs=None) -> dict:
    """Drive ``bsdf`` and ``reference`` with identical inputs and report their largest differences.

    ``eval``, ``pdf`` and ``eval_pdf`` are compared on :func:`random_direction_pairs`
    (hard cases included); ``sample`` on ``n`` incident directions uniform on the
    upper hemisphere with the same ``(sample1, sample2)`` for both.

    Parameters
    ----------
    floor : errors are relative where the reference exceeds ``floor`` and
        absolute / floor below it (float noise of values near 0 does not count)
    ctx_reference : context for the reference (default: ``ctx``), e.g. to
        select a component index that differs between the two
    pairs : optional ``(wi, wo)`` (n, 3) float32 replacing the random pairs
        (e.g. :func:`upper_hemisphere_pairs` where a reference is only defined there)

    Returns a dict of floats: ``eval``, ``pdf``, ``eval_pdf`` (eval_pdf of the
    plugin against eval/pdf of the reference, value and pdf together),
    ``sample_wo`` (largest component difference of the sampled unit vectors,
    where the reference's weight is non-zero), ``sample_pdf``,
    ``sample_weight``; and ``n_nonzero`` (pairs where the reference's eval is
    above ``floor``), ``n_valid_samples`` (samples with non-zero reference weight).
    """
    ctx = ctx or mi.BSDFContext()
    ctx_reference = ctx_reference or ctx
    wi, wo = pairs if pairs is not None else random_direction_pairs(n, seed)
    e = evaluate(bsdf, wi, wo, ctx)
    r = evaluate(reference, wi, wo, ctx_reference)
    result = {
        "eval": max_relative_error(e["eval"], r["eval"], floor),
        "pdf": max_relative_error(e["pdf"], r["pdf"], floor),
        "eval_pdf": max(max_relative_error(e["eval_pdf_value"], r["eval"], floor),
                        max_relative_error(e["eval_pdf_pdf"], r["pdf"], floor)),
        "n_nonzero": int((np.abs(r["eval"]).max(axis=1) > floor).sum()),
    }
    wi_s, _ = upper_hemisphere_pairs(n, seed + 1)
    s1, s2 = uniform_samples(n, seed + 2)
    s = sample(bsdf, wi_s, s1, s2, ctx)
    t = sample(reference, wi_s, s1, s2, ctx_reference)
    valid = np.any(t["weight"] != 0, axis=1)
    result["sample_wo"] = float(np.abs(s["wo"][valid] - t["wo"][valid]).max()) if valid.any() else 0.0
    both = valid & np.any(s["weight"] != 0, axis=1)
    result["sample_pdf"] = max_relative_error(np.where(both, s["pdf"], 0), np.where(both, t["pdf"], 0), floor)
    result["sample_weight"] = max_relative_error(s["weight"], t["weight"], floor)
    result["n_valid_samples"] = int(valid.sum())
    return result


# ---------------------------------------------------------------------------
# plugin-specific comparisons with float64 references


def _component_context(component: int):
    ctx = mi.BSDFContext()
    ctx.component = component
    return ctx


def vcavity_ratio_error(vcavity, smith, params, n, seed):
    """Largest relative error of ``eval_vcavity / eval_smith`` against ``G_vcav / (G1 G1)``.

    Both BSDFs share D, F and every other factor, so their ratio is the ratio
    of the shadowing terms, computed here in float64 from
    :mod:`~mitsuba_shade.compare.references` (isotropic ``alpha``). Pairs with
    a direction within 3 degrees of the horizon are left out (float32 noise of
    the tiny values there). Returns ``(error, number of pairs compared)``.
    """
    wi, wo = upper_hemisphere_pairs(n, seed=seed)
    keep = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)
    wi, wo = wi[keep], wo[keep]
    v, s = evaluate(vcavity, wi, wo)["eval"][:, 0], evaluate(smith, wi, wo)["eval"][:, 0]
    h = ref.half_vector(wi, wo)
    alpha, kind = params["alpha"], params.get("distribution", "beckmann")
    g_smith = ref.smith_g1(wi, h, kind, alpha) * ref.smith_g1(wo, h, kind, alpha)
    lit = (s > ref.NOISE_FLOOR) & (g_smith > 0)
    if not lit.any():
        return 0.0, 0
    g_v = ref.vcavity_g(wi, wo, h)
    return max_relative_error(v[lit] / s[lit], g_v[lit] / g_smith[lit]), int(lit.sum())


def plastic_base_error(ours, plastic, eta, n, seed):
    """Largest relative error of cooktorrance's diffuse base against ``plastic``'s times
    :func:`~mitsuba_shade.compare.references.plastic_diffuse_ratio`.

    Returns ``(error, ratio, number of pairs compared)`` (pairs where plastic's
    diffuse value is above the noise floor, upper hemisphere).
    """
    wi, wo = upper_hemisphere_pairs(n, seed=seed)
    e, r = evaluate(ours, wi, wo, _component_context(1)), evaluate(plastic, wi, wo, _component_context(1))
    fdr = float(np.atleast_1d(np.array(mi.fresnel_diffuse_reflectance(mi.Float(1 / eta))))[0])
    factor = ref.plastic_diffuse_ratio(eta, fdr)
    lit = r["eval"][:, 0] > ref.NOISE_FLOOR
    if not lit.any():
        return 0.0, factor, 0
    return max_relative_error(e["eval"][lit], r["eval"][lit] * factor), factor, int(lit.sum())


def toon_band_error(bsdf, rho, bands, smooth, n, seed, ks=None, highlight_size=0.1):
    """Largest relative error of toon's ``eval`` against
    ``rho Q(cos theta_o) / pi + ks / pi [n.h >= cos(size 90 deg)]`` in float64.

    Q is :func:`~mitsuba_shade.compare.references.toon_band_table`; ``rho``
    and ``ks`` are (3,) arrays (``ks=None``: no highlight). Pairs whose n.h
    lies within 1e-5 of the highlight's threshold are left out (float32
    rounding may put them on either side). Returns ``(error, number of pairs
    with a non-zero reference value)``.
    """
    wi, wo = upper_hemisphere_pairs(n, seed=seed)
    expected = np.asarray(rho, np.float64)[None, :] * ref.toon_band_table(wo[:, 2], bands, smooth)[:, None] / np.pi
    keep = np.ones(n, bool)
    if ks is not None:
        n_h = ref.half_vector(wi, wo)[:, 2]
        cos_h = ref.toon_highlight_cos(highlight_size)
        expected = expected + np.asarray(ks, np.float64)[None, :] * (n_h >= cos_h)[:, None] / np.pi
        keep = np.abs(n_h - cos_h) > 1e-5
    e = evaluate(bsdf, wi, wo)["eval"]
    return (max_relative_error(e[keep], expected[keep], floor=ref.NOISE_FLOOR),
            int((expected[keep].max(axis=1) > 0).sum()))


def fresnel_ratio_error(layered, mirror, fresnel, n, seed):
    """Largest relative error of ``eval_layered / eval_mirror`` against ``fresnel(wi.h)``.

    ``layered`` and ``mirror`` are the same microfacet BSDF with a Fresnel
    term and with F = 1 (no diffuse base), so their ratio is F at the
    microfacet, computed here in float64: ``fresnel`` maps ``(n,)`` cosines to
    ``(n,)`` or ``(n, c)`` reflectances. Pairs within 3 degrees of the horizon
    are left out. Returns ``(error, number of pairs compared)``.
    """
    wi, wo = upper_hemisphere_pairs(n, seed=seed)
    keep = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05)
    wi, wo = wi[keep], wo[keep]
    a, b = evaluate(layered, wi, wo)["eval"], evaluate(mirror, wi, wo)["eval"]
    lit = b.min(axis=1) > ref.NOISE_FLOOR
    if not lit.any():
        return 0.0, 0
    f = np.asarray(fresnel(np.sum(wi * ref.half_vector(wi, wo), axis=1)), np.float64)
    f = f[:, None] if f.ndim == 1 else f
    expected = np.broadcast_to(f, a.shape)
    return max_relative_error(a[lit] / b[lit], expected[lit]), int(lit.sum())


def sphere_scene(bsdf: dict, width: int = 64, height: int = 64, spp: int = 16, max_depth: int = 4) -> dict:
    """A small scene dict for render comparisons: ``bsdf`` on a sphere over a diffuse floor.

    A point light and a constant environment light it, so emitter sampling
    (``eval``/``pdf``) and BSDF sampling (``sample``) both contribute; the
    floor adds indirect light. Load with ``mi.load_dict``.
    """
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {
            "type": "perspective",
            "fov": 35,
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 1.0, 4.5], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp},
        },
        "sphere": {"type": "sphere", "bsdf": bsdf},
        "floor": {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(4),
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.4, 0.4, 0.4]}},
        },
        "light": {"type": "point", "position": [2.0, 3.0, 3.0], "intensity": {"type": "rgb", "value": [30, 30, 30]}},
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": [0.3, 0.3, 0.3]}},
    }


def render_array(scene, seed: int = 0, spp: int | None = None) -> np.ndarray:
    """``mi.render`` of a loaded scene as a float64 ``(h, w, c)`` NumPy array."""
    image = mi.render(scene, seed=seed, spp=spp or 0)
    return np.array(image, dtype=np.float64)
