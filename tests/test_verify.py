"""`mitsuba-shade verify`: the whole battery passes here, the report has the
promised columns and JSON rows, a wrong plugin makes the exit status non-zero,
and the output policy holds."""

import json

import mitsuba_shade  # noqa: F401
from mitsuba_shade import _registry
from mitsuba_shade import cli
from mitsuba_shade.compare import references as ref
from mitsuba_shade.compare import verify

#: The report's promise: a plugin equals its reference to this relative error.
#: Written out here, not read from verify, so that loosening verify's limit
#: fails these tests instead of moving their goalposts with it.
PROMISED_MATCH = 1e-4


def test_full_battery_passes_and_writes_json(tmp_path, capsys):
    out = tmp_path / "report.json"
    status = cli.main(["verify", "--variant", "llvm_ad_rgb", "--json", str(out)])
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    failed = [r for r in report["rows"] if not r["passed"]]
    assert status == 0, failed
    # every BSDF plugin the registry finds has rows, ward (added as one file) included
    assert {r["plugin"] for r in report["rows"]} == {"phong", "cooktorrance", "toon", "merl", "ward"} == \
        set(_registry.PLUGINS)
    assert {"roughconductor", "roughplastic", "plastic diffuse", "diffuse", "band table"} <= \
        {r["reference"] for r in report["rows"]}
    for column in ("plugin", "configuration", "reference", "eval err", "pdf err", "sample err", "chi2 p", "albedo"):
        assert column in printed
    assert printed.count(" pass") >= len(report["rows"])
    # the reference matches are real numbers, and small
    conductor = [r for r in report["rows"] if r["reference"] == "roughconductor" and r["pdf_error"] is not None]
    assert len(conductor) == len(ref.ROUGHCONDUCTOR_CONFIGS)
    assert all(max(r["eval_error"], r["pdf_error"], r["sample_error"]) <= PROMISED_MATCH for r in conductor)


def _conductor_row(reference_params, plugin_params=None):
    def run(row):
        row.passed = verify._fill_reference(row, verify._load("cooktorrance", plugin_params or {}),
                                            verify._load("roughconductor", reference_params))
    return verify.Check("cooktorrance", "defaults", f"roughconductor {reference_params}", run)


def test_match_tolerance_rejects_a_0_1_percent_slip():
    # A reference whose specular_reflectance is 0.999 instead of 1: eval and the
    # sampled weight are off by 1.0e-3 relative, ten times the promised match
    # and ten times below a loosened 1e-2 limit, which would let it pass. The
    # same reference with the right value must pass (positive control).
    assert verify.MATCH_TOL <= PROMISED_MATCH
    slipped, exact = verify.run_checks([_conductor_row({"specular_reflectance": 0.999}), _conductor_row({})])
    assert 0.9e-3 < slipped.eval_error < 1.1e-3 and 0.9e-3 < slipped.sample_error < 1.1e-3
    assert not slipped.passed
    assert exact.passed and exact.eval_error <= PROMISED_MATCH


def test_a_match_on_an_empty_selection_fails():
    # Plugin and reference both zero everywhere (specular_reflectance 0): every
    # error is 0, computed on no lit pair at all; the row must fail, not pass vacuously.
    black = {"specular_reflectance": 0.0}
    (row,) = verify.run_checks([_conductor_row(black, black)])
    assert row.eval_error == 0 and row.pdf_error == 0
    assert not row.passed and "non-zero pairs" in row.note


def test_a_wrong_plugin_fails_the_run(tmp_path, monkeypatch, capsys):
    # A real mismatch: cooktorrance at alpha 0.1 against roughconductor at alpha 0.12.
    def run(row):
        row.passed = verify._fill_reference(row, verify._load("cooktorrance", {"alpha": 0.1}),
                                            verify._load("roughconductor", {"alpha": 0.12}))

    wrong = verify.Check("cooktorrance", "alpha=0.1", "roughconductor alpha=0.12", run)
    monkeypatch.setattr(verify, "all_checks", lambda: [wrong])
    out = tmp_path / "r.json"
    assert cli.main(["verify", "--json", str(out)]) == 1
    assert "FAIL" in capsys.readouterr().out
    row = json.loads(out.read_text())["rows"][0]
    assert row["passed"] is False and row["eval_error"] > 0.01


def test_a_crashing_check_is_a_failed_row():
    def run(row):
        raise RuntimeError("boom")

    rows = verify.run_checks([verify.Check("toon", "x", "y", run)])
    assert not rows[0].passed and "boom" in rows[0].note


def test_refuses_to_overwrite_json(tmp_path, capsys):
    out = tmp_path / "report.json"
    out.write_text("keep")
    assert cli.main(["verify", "--plugin", "toon", "--json", str(out)]) == 2
    assert out.read_text() == "keep"
    assert "--force" in capsys.readouterr().err


def test_refuses_scalar_variant(capsys):
    assert cli.main(["verify", "--variant", "scalar_rgb", "--plugin", "toon"]) == 2
    assert "JIT variant" in capsys.readouterr().err
