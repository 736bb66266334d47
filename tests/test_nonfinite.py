"""Bad input: NaN and infinite directions, samples and times give 0 (or the documented value), never garbage.

Dr.Jit 1.5 made ``dr.minimum``/``dr.maximum``/``dr.clip`` propagate NaN, and a
NaN converted to an integer index is undefined (an arbitrary value that changes
from run to run in LLVM, an out-of-bounds gather, a ``ValueError`` in scalar).
The rule (:mod:`mitsuba_shade.brdf`): :func:`~mitsuba_shade.brdf.clamp` maps
NaN to its lower bound, :func:`~mitsuba_shade.brdf.cell_index` clamps before
the integer conversion, and the plugin base zeroes non-finite lanes and outputs.

Every plugin (phong, toon, cooktorrance, merl, and hosts of a ``timevarying``
texture, built-in roughconductor included) is asked ``eval``, ``pdf``,
``eval_pdf`` and ``sample`` at NaN/Inf directions and at NaN/Inf times, twice,
in scalar_rgb and llvm_ad_rgb: every number must be finite, >= 0 and the same
in both runs, and the valid lanes of a batch must not change because of their
NaN neighbours.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import _plugin, brdf, merl
from mitsuba_shade.brdf import classic, microfacet, toon
from mitsuba_shade.brdf import merl as merl_math
from mitsuba_shade.raster import shade

NAN, INF = math.nan, math.inf
VARIANTS = ["scalar_rgb", "llvm_ad_rgb"]

#: The incident direction of the valid lanes (unit, above the surface).
WI = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
#: (wi, wo) pairs: non-finite directions and wo = -wi, then a valid pair (the control lane of each batch).
PAIRS = [
    (WI, [NAN, NAN, NAN]),          # NaN wo
    (WI, [INF, 0.0, 1.0]),          # Inf wo: no half vector (the merl out-of-bounds gather)
    (WI, [0.0, 0.0, -INF]),
    (WI, -WI),                      # wo = -wi: theta_h undefined (the merl ValueError in scalar)
    ([NAN, NAN, NAN], [0.3, 0.1, 0.9]),
    ([0.0, INF, 1.0], [0.3, 0.1, 0.9]),
    (WI, [0.3, 0.1, 0.9]),          # valid
]
VALID = len(PAIRS) - 1
#: Times: a normal one, and the non-finite ones a host must survive.
TIMES = (0.4, NAN, INF, -INF)
#: Samples of `sample`: a valid pair, then NaN ones.
SAMPLES = [(0.3, (0.4, 0.6)), (NAN, (0.4, 0.6)), (0.3, (NAN, 0.6)), (0.3, (0.4, INF))]


def tv(curve="linear", start=0.05, end=0.4, **extra):
    return {"type": "timevarying", "start": start, "end": end, "curve": curve, **extra}


@pytest.fixture(scope="module")
def merl_table(tmp_path_factory):
    """A small synthetic MERL table with a specular lobe (so that the half-vector sampler and its
    theta_h cells are used) and a diffuse floor: f = 0.1 + 3 exp(-i / 4) at theta_h index i."""
    i = np.arange(merl_math.THETA_H_RES, dtype=np.float64)[:, None, None, None]
    values = np.broadcast_to(0.1 + 3.0 * np.exp(-i / 4.0), (*merl_math.DIMENSIONS, 3))
    return merl.write(tmp_path_factory.mktemp("nonfinite") / "lobe.binary", values)


def specs(table):
    """name -> BSDF dict: every plugin, and hosts of a timevarying texture with each curve kind."""
    return {
        "phong": {"type": "phong"},
        "phong_mirror": {"type": "phong", "lobe": "mirror"},
        "toon": {"type": "toon", "specular_reflectance": 0.3, "smooth": 0.05},
        "cooktorrance": {"type": "cooktorrance", "material": "Cu"},
        "cooktorrance_base": {"type": "cooktorrance", "fresnel": "schlick", "diffuse_reflectance": 0.5,
                              "shadowing": "vcavity", "sample_visible": False},
        "merl": {"type": "merl", "filename": str(table)},
        "ward": {"type": "ward", "alpha_u": 0.1, "alpha_v": 0.3},
        "merl_nearest": {"type": "merl", "filename": str(table), "interpolation": "nearest"},
        # hosts of a timevarying texture: NaN si.time reaches their roughness / exponent / colour
        "cooktorrance_tv": {"type": "cooktorrance", "alpha": tv("tabulated", values="0, 0.7, 1")},
        "cooktorrance_tv_ggx": {"type": "cooktorrance", "distribution": "ggx", "alpha": tv("sigmoid")},
        "roughconductor_tv": {"type": "roughconductor", "alpha": tv("tabulated", values="0, 0.7, 1")},
        "phong_tv": {"type": "phong", "exponent": tv("smoothstep", start=10.0, end=200.0)},
        "toon_tv": {"type": "toon", "reflectance": tv("sigmoid", start=0.2, end=0.8)},
    }


def test_every_registered_plugin_is_covered(tmp_path):
    """A plugin added to the package (found by the registry) without an entry here would escape the
    non-finite rule's tests: every registered BSDF plugin must have one."""
    from mitsuba_shade import _registry

    covered = {spec["type"] for spec in specs(tmp_path / "unused.binary").values()}
    assert set(_registry.PLUGINS) <= covered, set(_registry.PLUGINS) - covered


#: Built-ins answer NaN directions and samples with their own (C++) code, outside this package (roughconductor
#: returns a NaN bs.pdf there): only the times, which reach them through our timevarying texture.
BUILTIN = {"roughconductor_tv"}


def _interaction(wi, time):
    if dr.is_jit_v(mi.Float):
        si = dr.zeros(mi.SurfaceInteraction3f, len(wi))
        si.wi = mi.Vector3f(*(mi.Float(np.ascontiguousarray(c, np.float32)) for c in np.asarray(wi).T))
        si.time = mi.Float(np.full(len(wi), time, np.float32))  # an array, not a literal: computed as a render would
    else:
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wi = mi.Vector3f(*map(float, wi))
        si.time = float(time)
    si.uv = mi.Point2f(0.5, 0.5)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    return si


def _vector(v):
    if dr.is_jit_v(mi.Float):
        return mi.Vector3f(*(mi.Float(np.ascontiguousarray(c, np.float32)) for c in np.asarray(v).T))
    return mi.Vector3f(*map(float, v))


def _flat(*values):
    return np.concatenate([np.ravel(np.array(v, dtype=np.float64)) for v in values])


def _answers(bsdf, pairs, time, samples=SAMPLES):
    """Every number ``eval``, ``pdf``, ``eval_pdf`` and ``sample`` return, (lanes, k) float64, in lane order."""
    ctx = mi.BSDFContext()
    wi = np.array([p[0] for p in pairs], np.float64)
    wo = np.array([p[1] for p in pairs], np.float64)
    if not dr.is_jit_v(mi.Float):  # one lane at a time: Python runs per call
        return np.stack([_answers_one(bsdf, ctx, _interaction(a, time), _vector(b), samples) for a, b in zip(wi, wo)])
    return _answers_one(bsdf, ctx, _interaction(wi, time), _vector(wo), samples).reshape(-1, len(pairs)).T


def _answers_one(bsdf, ctx, si, wo, samples):
    parts = [bsdf.eval(ctx, si, wo), bsdf.pdf(ctx, si, wo), *bsdf.eval_pdf(ctx, si, wo)]
    for s1, (s2x, s2y) in samples:
        bs, weight = bsdf.sample(ctx, si, s1, mi.Point2f(s2x, s2y))
        parts += [weight, bs.pdf]
    if dr.is_jit_v(mi.Float):  # lane-major rows -> stack per quantity, lanes last
        return np.concatenate([np.array(p, np.float64).reshape(-1, dr.width(si.wi)) for p in parts])
    return _flat(*parts)


def assert_sane(first, second, what):
    """Finite, non-negative, and the same in two runs (the garbage of an undefined NaN index changes)."""
    assert np.all(np.isfinite(first)), f"{what}: non-finite output {first}"
    assert np.all(first >= 0), f"{what}: negative output {first}"
    assert np.array_equal(first, second), f"{what}: differs between runs\n{first}\n{second}"


@pytest.mark.parametrize("variant", VARIANTS, indirect=True)
@pytest.mark.parametrize("name", list(specs("x")))
def test_nonfinite_directions_and_times_give_finite_repeatable_answers(variant, name, merl_table):
    """Catches: NaN time through timevarying (dr.clip passes NaN: NaN roughness, garbage gather of the
    tabulated curve); NaN/Inf directions and wo = -wi into merl (ValueError / out-of-bounds gather);
    NaN directions into every plugin. Valid lanes must keep their values next to bad neighbours."""
    bsdf = mi.load_dict(specs(merl_table)[name])
    pairs, samples = ([PAIRS[VALID]], SAMPLES[:1]) if name in BUILTIN else (PAIRS, SAMPLES)
    valid_alone = _answers(bsdf, [PAIRS[VALID]], 0.4, samples)
    assert np.any(valid_alone > 0), "the control lane must be lit, or the checks below prove nothing"
    for time in TIMES:
        first, second = _answers(bsdf, pairs, time, samples), _answers(bsdf, pairs, time, samples)
        assert_sane(first, second, f"{name} at time {time}")
        if time == 0.4:
            np.testing.assert_array_equal(first[-1], valid_alone[0], err_msg="a valid lane changed beside bad ones")


@pytest.mark.parametrize("variant", VARIANTS, indirect=True)
@pytest.mark.parametrize("name", ["phong", "toon", "cooktorrance", "merl", "ward"])
def test_bad_directions_answer_zero(variant, name, merl_table):
    """A lane with a NaN/Inf direction, or wo = -wi, is not a reflection: eval and pdf are exactly 0."""
    bsdf = mi.load_dict(specs(merl_table)[name])
    answers = _answers(bsdf, PAIRS[:-1], 0.4, samples=[])
    assert np.all(answers == 0), answers


@pytest.mark.parametrize("variant", VARIANTS, indirect=True)
def test_timevarying_documented_values_at_nonfinite_times(variant):
    """t' = clamp(R t - O, 0, 1) with NaN -> 0: a NaN time gives ``start``, +inf ``end``, -inf ``start``,
    and R = 0 at an infinite time (0 * inf = NaN) the process that never runs: ``start``."""
    texture = mi.load_dict(tv("tabulated", values="0, 0.7, 1", start=0.25, end=0.75))
    still = mi.load_dict(tv(start=0.25, end=0.75, rate=0.0))
    for time, expected in ((NAN, 0.25), (INF, 0.75), (-INF, 0.25)):
        si = _interaction(np.array([WI]), time) if dr.is_jit_v(mi.Float) else _interaction(WI, time)
        assert np.allclose(np.array(texture.eval_1(si), np.float64), expected), time
        assert np.allclose(np.array(still.eval_1(si), np.float64), 0.25), time


@pytest.mark.parametrize("variant", VARIANTS, indirect=True)
def test_negative_control_old_clamps_give_nan(variant, monkeypatch):
    """The checks above can fail: with Dr.Jit 1.5's dr.clip as the clamps of timevarying and of the
    roughness (the code before the fix) and without the base's guard, a NaN time makes cooktorrance
    answer NaN, and assert_sane rejects it."""
    def old_clamp(x, low, high=None):
        return dr.maximum(x, low) if high is None else dr.clip(x, low, high)

    spec = specs("x")["cooktorrance_tv_ggx"]
    bsdf = mi.load_dict(spec)
    texture = mi.load_dict(spec["alpha"])
    # the plugin module is executed once per variant: patch the globals its methods read
    monkeypatch.setitem(type(texture).local_time.__globals__, "clamp", old_clamp)
    monkeypatch.setattr(microfacet, "clamp", old_clamp)
    monkeypatch.setattr(_plugin, "finite_or_zero", lambda x: x)
    answers = _answers(bsdf, [PAIRS[VALID]], NAN)
    with pytest.raises(AssertionError, match="non-finite"):
        assert_sane(answers, answers, "old clamp")


@pytest.mark.parametrize("variant", VARIANTS, indirect=True)
def test_clamp_rule(variant):
    """brdf.clamp maps NaN to the lower bound and +-inf to the bounds; dr.clip (the control) keeps NaN."""
    assert math.isnan(float(np.ravel(np.array(dr.clip(mi.Float(NAN), 0.0, 1.0)))[0]))
    values = mi.Float([NAN, INF, -INF, 0.5, 2.0]) if dr.is_jit_v(mi.Float) else None
    if values is not None:
        np.testing.assert_array_equal(np.array(brdf.clamp(values, 0.0, 1.0)), [0, 1, 0, 0.5, 1])
        np.testing.assert_array_equal(np.array(brdf.finite_or_zero(values)), [0, 0, 0, 0.5, 2])
        index = brdf.cell_index(mi.Float([NAN, INF, -INF, 3.7, 1e10, -1e10]), 90)
        np.testing.assert_array_equal(np.array(index), [0, 89, 0, 3, 89, 0])
    else:
        assert brdf.clamp(NAN, 0.0, 1.0) == 0.0 and brdf.clamp(INF, 0.0, 1.0) == 1.0
        assert brdf.finite_or_zero(NAN) == 0.0 and brdf.finite_or_zero(-INF) == 0.0
        assert [brdf.cell_index(u, 90) for u in (NAN, INF, -INF, 3.7)] == [0, 89, 0, 3]


@pytest.mark.parametrize("variant", VARIANTS, indirect=True)
def test_shading_formulas_give_zero_for_nan_cosines(variant):
    """The rasterizer's classic/toon terms and its albedo lookup: a NaN cosine (the normal of a
    degenerate face) shades as 0, not NaN (dr.maximum(nan, 0) is NaN since Dr.Jit 1.5)."""
    assert float(classic.diffuse_term(mi.Float(NAN))[0] if dr.is_jit_v(mi.Float) else classic.diffuse_term(NAN)) == 0
    for smooth in (0.0, 0.1):
        q = toon.band_quantize(mi.Float(NAN), 4, smooth)
        assert float(np.ravel(np.array(q))[0]) == 0.0
    if dr.is_jit_v(mi.Float):
        table = np.linspace(0.1, 0.9, 3 * 8, dtype=np.float32).reshape(8, 3)
        albedo = shade._lookup_albedo(table, mi.Float([NAN, INF, 1.0]))
        result = np.array(albedo, np.float64).T  # (lanes, channels)
        assert np.all(result[0] == 0), "NaN cosine: no albedo"
        np.testing.assert_allclose(result[1:], [table[-1], table[-1]], rtol=1e-6)  # +inf clamps to cos = 1
