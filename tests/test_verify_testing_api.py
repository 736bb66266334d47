"""mitsuba_shade.testing: the assertions raise with their evidence, and pass their positive controls."""

from pathlib import Path

import mitsuba as mi
import numpy as np
import pytest

import mitsuba_shade  # noqa: F401
from mitsuba_shade import testing
from mitsuba_shade.compare import verify

USER = Path(__file__).parent / "data" / "user_bsdfs"


def _batches(mean, var):
    return np.concatenate([mean, var], axis=-1)


def test_assert_render_matches_reports_p_values_and_mask(tmp_path):
    # Two synthetic renders with the same per-pixel noise (batch variance 1e-4):
    # identical means pass; a 4x4 block raised by 0.1 (10 standard errors of
    # 8 batches) fails, and the mask is exactly that block.
    rng = np.random.default_rng(0)
    mean = rng.uniform(0.2, 0.8, (16, 16, 3))
    var = np.full_like(mean, 1e-4)
    testing.assert_render_matches(_batches(mean, var), _batches(mean, var), batches=8)
    shifted = mean.copy()
    shifted[4:8, 4:8] += 0.1
    with pytest.raises(testing.RenderMismatchError) as info:
        testing.assert_render_matches(_batches(shifted, var), _batches(mean, var), batches=8, out=tmp_path, name="x")
    err = info.value
    expected = np.zeros((16, 16), bool)
    expected[4:8, 4:8] = True
    assert np.array_equal(err.mask, expected)
    assert err.p_values.shape == (16, 16, 3) and err.failing == 48 and err.p_value < 1e-6
    assert set(err.files) == {"obtained", "reference", "difference", "p_value"}
    assert all(Path(p).is_file() and Path(p).with_suffix(".png").is_file() for p in err.files.values())


def test_assert_render_matches_refuses_a_changed_film():
    a = np.zeros((16, 16, 6))
    with pytest.raises(ValueError, match="stale reference"):
        testing.assert_render_matches(a, np.zeros((16, 8, 6)))


def test_batches_round_trip_through_exr(tmp_path):
    a = np.random.default_rng(1).uniform(0, 1, (8, 8, 6)).astype(np.float32)
    path = testing.write_batches(tmp_path / "r.exr", a)
    testing.assert_render_matches(path, a, batches=8)


def test_assert_bsdf_valid_raises_naming_the_failed_check():
    verify.run_load_files(verify.check_load_files([str(USER / "bright.py")]))
    with pytest.raises(testing.BSDFCheckError, match=r"failed energy \(max albedo 1\.19"):
        testing.assert_bsdf_valid({"type": "user_bright"}, ["energy", "weight"], sizes=testing.SMALL)
    # positive control: the same calls on Mitsuba's diffuse pass
    report = testing.assert_bsdf_valid("diffuse:reflectance=0.9", ["energy", "weight"], sizes=testing.SMALL)
    assert report.passed and report.result("energy").value == pytest.approx(0.9, abs=0.02)


def test_assert_bsdf_equal():
    testing.assert_bsdf_equal({"type": "roughconductor", "alpha": 0.2}, {"type": "roughconductor", "alpha": 0.2},
                              sizes=testing.SMALL)
    with pytest.raises(testing.BSDFCheckError, match="reference"):
        testing.assert_bsdf_equal({"type": "roughconductor", "alpha": 0.2},
                                  mi.load_dict({"type": "roughconductor", "alpha": 0.21}), sizes=testing.SMALL)
