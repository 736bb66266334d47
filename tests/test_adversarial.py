"""Bad input found by an adversarial pass over the commands: each is refused with one line on
stderr and exit status 2 (a usage error for the pytest plugin), before any work, naming the flag
on the command line and the parameter in the library.
"""

import math
from pathlib import Path

import pytest

from mitsuba_shade import testing
from mitsuba_shade.cli import main
from mitsuba_shade.compare import verify
from mitsuba_shade.errors import OptionError

#: A check row's progress line on stderr ("  pass  diffuse [llvm_ad_rgb] chi2: ..."): its
#: absence shows that a refusal came before any check ran.
ROW_MARKS = ("  pass  ", "  FAIL  ", "  info  ")


def run(args, capsys):
    status = main(args)
    err = capsys.readouterr().err.strip().splitlines()
    return status, err


# Catches: verify --rtol -1 / 0 (or the library's rtol=nan) accepted; the reference check passes
# where the worst difference is <= rtol, so every BSDF then failed it, even one compared with itself,
# after a full run of every check in every variant.
@pytest.mark.parametrize("rtol", ["-1", "0"])
def test_verify_refuses_a_tolerance_no_comparison_can_meet(rtol, capsys):
    status, err = run(["verify", "diffuse", "--reference", "diffuse", "--rtol", rtol, "--variant", "scalar_rgb"],
                      capsys)
    assert status == 2 and len(err) == 1, err
    assert err[0].startswith("mitsuba-shade: error: --rtol: must be a finite number > 0"), err
    assert not any(line.startswith(ROW_MARKS) for line in err)


# Catches: the library side of the same bug (testing.assert_bsdf_equal, verify.check_bsdf), where a
# NaN tolerance fails every comparison and an infinite one passes every comparison. Negative
# control: the default tolerance passes diffuse against itself.
@pytest.mark.parametrize("rtol", [-1e-4, 0.0, math.nan, math.inf, "abc"])
def test_library_reference_check_refuses_a_bad_rtol_naming_the_parameter(rtol):
    with pytest.raises(OptionError, match=r"^rtol: must be") as caught:
        testing.assert_bsdf_equal("diffuse", "diffuse", rtol=rtol, sizes=verify.SMALL)
    assert caught.value.option == "rtol"


def test_library_reference_check_accepts_a_positive_rtol():
    report = testing.assert_bsdf_equal("diffuse", "diffuse", sizes=verify.SMALL)
    assert report.passed and report.result("reference").value < 1e-6


# Catches: verify --reference '' silently dropped (an empty string is false), so the run checked
# without the comparison the user asked for and could print "all checks passed".
def test_verify_refuses_an_empty_reference(capsys):
    status, err = run(["verify", "diffuse", "--reference", "", "--variant", "scalar_rgb"], capsys)
    assert status == 2 and len(err) == 1, err
    assert "--reference is empty" in err[0]


# Catches: verify SPEC --rtol without --reference: the tolerance was silently ignored.
def test_verify_refuses_rtol_without_reference(capsys):
    status, err = run(["verify", "diffuse", "--rtol", "1e-3", "--variant", "scalar_rgb"], capsys)
    assert status == 2 and len(err) == 1, err
    assert "--rtol" in err[0] and "--reference" in err[0]


pytest_plugins = ["pytester"]

SCENES = Path(__file__).resolve().parents[1] / "scenes"


# Catches: an empty value ('' from an unset shell variable, -o "$OUT") read as "not given" because
# '' is false: --json '' wrote no JSON and exited 0, --references '' with --update meant the
# repository's own scenes/references, fit --json/-o '' wrote nothing, raster -o '' the default
# output. One rule in the shared parser now refuses '' for every argument, before any work.
@pytest.mark.parametrize("args, flag", [
    (["verify", "diffuse", "--json", "", "--variant", "scalar_rgb"], "--json"),
    # (with --update it rewrote them: not run here, a failing test must not touch the source tree)
    (["regress", str(SCENES / "toon.xml"), "--references", ""], "--references"),
    (["regress", str(SCENES / "toon.xml"), "--out", ""], "--out"),
    (["fit", "roughconductor:alpha=0.15", "--json", ""], "--json"),
    (["fit", "roughconductor:alpha=0.15", "-o", ""], "-o/--output"),
    (["raster", str(SCENES / "phong.xml"), "-o", ""], "-o/--output"),
    (["fit-image", str(SCENES / "phong.xml"), "t.exr", "--params", "x", "--json", ""], "--json"),
    (["render", ""], "scene"),
    (["lobes", "diffuse", "--csv", ""], "--csv"),
])
def test_an_empty_value_is_refused_not_taken_as_absent(args, flag, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a default output, were '' taken as absent, lands here
    status, err = run(args, capsys)
    assert status == 2 and len(err) == 1, err
    assert err[0].startswith(f"mitsuba-shade: error: {flag} is empty; give a value"), err
    assert not list(tmp_path.iterdir())


# Negative control: an option whose value is a text, not a path, still takes ''; and an option's
# own type keeps its more specific message about ''.
def test_an_empty_text_option_is_still_accepted_and_types_keep_their_message(capsys):
    from mitsuba_shade.commands import build_parser

    argv = ["rgl", "tabulate", "diffuse", "-o", "x.bsdf", "--description", ""]
    assert build_parser(argv).parse_args(argv).description == ""
    status, err = run(["render", str(SCENES / "phong.xml"), "--exposure", ""], capsys)
    assert status == 2 and "argument --exposure: expected a number, got ''" in err[0]


VARIANT_TEST = """
def test_v(mitsuba_variant):
    import mitsuba as mi
    assert mi.variant() == mitsuba_variant
"""


# Catches: the pytest plugin's --mitsuba-variants with a name Mitsuba lacks (or a cuda_* variant
# without a GPU): every test errored with an ImportError traceback of its own; with ',' (no name)
# every test was skipped in silence. Now one usage error before collection. Negative control: a
# good list runs the test once per variant.
@pytest.mark.parametrize("option, message", [
    ("nope", "'nope' is not a variant of this Mitsuba"),
    ("scalar_rgb,nope", "'nope' is not a variant of this Mitsuba"),
    (",", "names no variant"),
])
def test_pytest_plugin_refuses_a_bad_variant_list_once(option, message, pytester):
    pytester.makepyfile(VARIANT_TEST)
    result = pytester.runpytest_subprocess(f"--mitsuba-variants={option}", "-p", "no:cacheprovider")
    assert result.ret == pytest.ExitCode.USAGE_ERROR, result.stdout.str() + result.stderr.str()
    errors = [line for line in result.stderr.lines if line.startswith("ERROR: --mitsuba-variants")]
    assert len(errors) == 1 and message in errors[0], result.stderr.str()
    assert "Traceback" not in result.stdout.str() + result.stderr.str()


def test_pytest_plugin_runs_a_good_variant_list(pytester):
    pytester.makepyfile(VARIANT_TEST)
    result = pytester.runpytest_subprocess("--mitsuba-variants=scalar_rgb, llvm_ad_rgb", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=2)
