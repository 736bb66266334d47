"""`mitsuba-shade verify SPEC` / `check_bsdf` on BSDFs we did not write: each
user-style BSDF of tests/data/user_bsdfs (plain Mitsuba Python API) has one
bug, and exactly the check named for it must fail; the correct one passes in
every variant. Also the command's inputs (--load, SPEC forms, usage errors)
and files (chi2_data.py only in --out)."""

import json
from pathlib import Path

import mitsuba as mi
import pytest

import mitsuba_shade  # noqa: F401
from mitsuba_shade import cli
from mitsuba_shade.compare import lobes
from mitsuba_shade.compare import verify

USER = Path(__file__).parent / "data" / "user_bsdfs"

#: file -> (registered type, the checks that must fail). Exactly these: a
#: harness that blames the wrong check, or flags the correct BSDF, fails too.
BUGS = {
    "lambert.py": ("user_lambert", set()),
    "bad_pdf.py": ("user_bad_pdf", {"chi2"}),
    "no_cosine.py": ("user_no_cosine", {"weight"}),
    "bright.py": ("user_bright", {"energy"}),
    "grazing_nan.py": ("user_grazing_nan", {"sweep"}),
    "bad_eval_pdf.py": ("user_bad_eval_pdf", {"eval_pdf"}),
    "nonreciprocal.py": ("user_nonreciprocal", {"reciprocity"}),
}


def _load_user(name):
    verify.run_load_files(verify.check_load_files([str(USER / name)]))
    return mi.load_dict({"type": BUGS[name][0]})


@pytest.mark.parametrize("name", sorted(BUGS))
def test_each_bug_is_caught_by_its_named_check(name):
    report = verify.check_bsdf(_load_user(name), sizes=verify.SMALL)
    assert report.failed_checks() == BUGS[name][1], report.format_table()
    assert {r.check for r in report.results} == set(verify.CHECKS) - {"reference"}


def test_reciprocity_is_information_without_a_claim():
    # The same non-reciprocal BSDF with its claim overridden: reported, not judged.
    report = verify.check_bsdf(_load_user("nonreciprocal.py"), checks=["reciprocity"], claims=(),
                               sizes=verify.SMALL)
    row = report.result("reciprocity")
    assert row.status == "info" and row.value > 0.5 and "not claimed" in row.figure


def test_reference_names_where_two_bsdfs_differ():
    # Positive control: the user's Lambertian equals Mitsuba's diffuse 0.5.
    # A reflectance 0.6 reference is 20% off everywhere it is lit.
    bsdf = _load_user("lambert.py")
    same = verify.check_bsdf(bsdf, checks=["reference"], reference=mi.load_dict({"type": "diffuse"}),
                             sizes=verify.SMALL)
    assert same.passed and same.result("reference").value < 1e-5
    off = verify.check_bsdf(bsdf, checks=["reference"],
                            reference=mi.load_dict({"type": "diffuse", "reflectance": 0.6}), sizes=verify.SMALL)
    row = off.result("reference")
    assert row.failed and 0.1 < row.value < 0.2 and "(theta_i, theta_o, dphi)" in row.detail


def test_correct_bsdf_passes_in_scalar_rgb_and_spectral_variants():
    # --load runs the file in every variant: the class then exists in each.
    files = verify.check_load_files([str(USER / "lambert.py")])
    source = lobes.read_bsdf_argument("user_lambert:reflectance=0.7")
    variants = [v for v in ("llvm_ad_rgb", "scalar_rgb", "llvm_ad_spectral") if v in mi.variants()]
    (report,) = verify.verify_sources([source], variants, files, sizes=verify.SMALL)
    assert report.passed, report.format_table()
    assert {r.variant for r in report.results} == set(variants)
    assert report.result("sweep", "scalar_rgb").status == "pass"


def test_builtin_roughplastic_fails_chi2_as_mitsuba_chi2_itself_does():
    # Not loosened: Mitsuba's roughplastic alpha 0.3 is rejected at theta_i 30
    # (and 60, 85; README "Verify your own BSDF"), at the default sizes.
    report = verify.check_bsdf(mi.load_dict({"type": "roughplastic", "alpha": 0.3}), checks=["chi2"])
    row = report.result("chi2")
    assert row.failed and "rejected at theta_i 30" in row.detail, row.detail


def test_cli_failing_bsdf_exit_1_and_chi2_data_only_in_out(tmp_path, monkeypatch, capsys):
    work, keep = tmp_path / "work", tmp_path / "keep"
    work.mkdir()
    monkeypatch.chdir(work)
    out = tmp_path / "r.json"
    status = cli.main(["verify", "--load", str(USER / "bad_pdf.py"), "user_bad_pdf", "--variant", "llvm_ad_rgb",
                       "--out", str(keep), "--json", str(out)])
    printed = capsys.readouterr().out
    assert status == 1
    assert "FAILED: user_bad_pdf chi2 [llvm_ad_rgb]" in printed
    assert list(work.iterdir()) == []  # Mitsuba's harness would leave chi2_data.py here
    kept = sorted(p.name for p in keep.iterdir())
    assert kept and all(p.startswith("chi2_data_user_bad_pdf_llvm_ad_rgb_theta") for p in kept)
    (bsdf,) = json.loads(out.read_text())["bsdfs"]
    assert not bsdf["passed"] and {r["check"] for r in bsdf["results"] if r["status"] == "FAIL"} == {"chi2"}


def test_cli_inline_xml_and_json_snippets_load(capsys):
    # Two SPEC forms in one run, in the robustness-only scalar variant to keep it short.
    # (Mitsuba's own diffuse would fail here: eval and pdf are Inf for wo = (x, y, Inf).)
    status = cli.main(["verify", "--load", str(USER / "lambert.py"),
                       '<bsdf type="user_lambert"><float name="reflectance" value="0.3"/></bsdf>',
                       '{"type": "user_lambert", "reflectance": 0.4}', "--variant", "scalar_rgb"])
    printed = capsys.readouterr().out
    assert status == 0, printed
    assert printed.count("scalar_rgb  sweep") == 2


def _error(capsys):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize("content, message", [
    (None, "does not exist"),
    ("def broken(:\n", "syntax error at line 1"),
    ("raise RuntimeError('no such material')\n", "RuntimeError: no such material"),
    ("import mitsuba as mi\nmi.set_variant('scalar_rgb')\n", "switched the variant"),
])
def test_bad_load_file_is_one_line_and_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "plugin.py"
    if content is not None:
        path.write_text(content)
    assert cli.main(["verify", "--load", str(path), "diffuse", "--variant", "llvm_ad_rgb"]) == 2
    assert message in _error(capsys)


@pytest.mark.parametrize("argv, message", [
    (["user_not_registered"], "could not load BSDF"),
    (["diffuse:reflectance"], "is not name=value"),
    (["<bsdf type='diffuse'>"], "not valid XML"),
    (["diffuse", "--variant", "no_such_variant"], "not a variant"),
    (["diffuse", "--claims", "reciprocal", "--plugin", "toon"], "--plugin"),
])
def test_usage_errors_exit_2_before_work(capsys, argv, message):
    assert cli.main(["verify", *argv]) == 2
    assert message in _error(capsys)
