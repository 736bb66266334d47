"""The copy-paste examples of the README sections "Verify your own BSDF" and
"Regression tests in your own suite" run as written: a README example that
drifts from the API fails here."""

import re
import shutil
from pathlib import Path

import mitsuba_shade.compare.regress  # noqa: F401  (imported before pytester runs; see test_pytest_plugin)
import mitsuba_shade.testing  # noqa: F401

pytest_plugins = ["pytester"]

README = Path(__file__).resolve().parents[1] / "README.md"


def python_block(section: str) -> str:
    """The first ```python block of the README section titled ``section``."""
    text = README.read_text()
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", body, re.S).group(1)


def test_verify_your_own_bsdf_example_runs(capsys):
    exec(compile(python_block("Verify your own BSDF"), "README: Verify your own BSDF", "exec"), {})
    printed = capsys.readouterr().out
    for check in ("chi2", "weight", "eval_pdf", "energy", "reciprocity", "sweep"):
        assert f" {check} " in printed
    assert "FAIL" not in printed


def test_regression_suite_example_regenerates_then_passes(pytester, tiny_scene):
    scene = tiny_scene(exponent=20)
    text = scene.read_text().replace('type="phong"', 'type="diffuse"').replace(
        '<float name="exponent" value="$exponent"/>', "")
    (pytester.path / "scene.xml").write_text(text)
    pytester.makepyfile(test_example=python_block("Regression tests in your own suite"))
    args = ("-p", "no:cacheprovider", "-q", "--mitsuba-variants=llvm_ad_rgb")
    pytester.runpytest(*args, "--force-regen").assert_outcomes(failed=1)
    shutil.rmtree(pytester.path / "__pycache__", ignore_errors=True)
    pytester.runpytest(*args).assert_outcomes(passed=1)
    assert (pytester.path / "test_example" / "test_scene_renders_as_before_llvm_ad_rgb_.exr").is_file()
