"""The copy-paste examples of the guide pages "Verify your own BSDF" and
"Regression tests in your own suite" (former README sections, now under
``docs/guide/``) run as written: an example that drifts from the API fails here."""

import re
import shutil
from pathlib import Path

import mitsuba_shade.compare.regress  # noqa: F401  (imported before pytester runs; see test_pytest_plugin)
import mitsuba_shade.testing  # noqa: F401

pytest_plugins = ["pytester"]

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide"
#: The page of each section (docs/readme_map.md says where every former README section went).
PAGES = {"Verify your own BSDF": "verify_your_bsdf.md", "Regression tests in your own suite": "pytest_plugin.md"}


def python_block(section: str) -> str:
    """The first ```python block of the guide page titled ``section``."""
    text = (GUIDE / PAGES[section]).read_text()
    assert f"# {section}\n" in text, f"{PAGES[section]} is no longer the page of '{section}'"
    return re.search(r"```python\n(.*?)```", text, re.S).group(1)


def test_verify_your_own_bsdf_example_runs(capsys):
    exec(compile(python_block("Verify your own BSDF"), "docs/guide/verify_your_bsdf.md", "exec"), {})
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
