"""`mitsuba-shade verify`: the whole battery passes here, the report has the
promised columns and JSON rows, a wrong plugin makes the exit status non-zero,
and the output policy holds."""

import json

import mitsuba as mi
import pytest

import mitsuba_shade  # noqa: F401
from mitsuba_shade import cli
from mitsuba_shade.compare import verify


@pytest.fixture(autouse=True, scope="module")
def _variant():
    mi.set_variant("llvm_ad_rgb")


def test_full_battery_passes_and_writes_json(tmp_path, capsys):
    out = tmp_path / "report.json"
    status = cli.main(["verify", "--variant", "llvm_ad_rgb", "--json", str(out)])
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    failed = [r for r in report["rows"] if not r["passed"]]
    assert status == 0, failed
    assert {r["plugin"] for r in report["rows"]} == {"phong", "cooktorrance", "toon"}
    assert {"roughconductor", "roughplastic", "plastic diffuse", "diffuse", "band table"} <= \
        {r["reference"] for r in report["rows"]}
    for column in ("plugin", "configuration", "reference", "eval err", "pdf err", "sample err", "chi2 p", "albedo"):
        assert column in printed
    assert printed.count(" pass") >= len(report["rows"])
    # the reference matches are real numbers, and small
    conductor = [r for r in report["rows"] if r["reference"] == "roughconductor" and r["pdf_error"] is not None]
    assert len(conductor) >= 4 and all(r["eval_error"] <= verify.MATCH_TOL for r in conductor)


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
