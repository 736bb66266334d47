"""The report page (``mitsuba-shade report``), checked in a real browser.

The page is built from real results: verify rows of the toon plugin (and one
check that crashes, which ``run_checks`` turns into a failed row), a
path-traced render, a rasterizer render of the same scene and their
false-colour difference. Headless Chromium (Debian's ``chromium`` and
``chromium-driver``) then loads it from ``file://`` and the test asserts that
the page logs no console error, loads nothing from outside its folder, and
decodes every image to something that is not one flat colour.

Without Chromium the browser tests skip with a message naming the package, and
fail where ``CI=true`` (CI installs it, see ``.ci/run``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mitsuba_shade
from mitsuba_shade import io
from mitsuba_shade.compare import report

import browser as browser_helper  # tests/browser.py: Debian's Chromium under Selenium, shared by the browser tests


def _need_browser():
    browser_helper.need_browser("the report's browser test")


@pytest.fixture(scope="module")
def browser():
    _need_browser()
    with browser_helper.opened_browser() as driver:
        yield driver


#: An image whose channels each span at most this many 8-bit levels counts as blank (one flat colour).
FLAT_LEVELS = 4
#: For every <img>: decoded size, and whether its pixels are one flat colour (read back through a canvas).
IMAGE_PROBE = """
const FLAT_LEVELS = %d;
const out = [];
for (const im of document.images) {
    const r = {src: im.getAttribute('src'), complete: im.complete, width: im.naturalWidth,
               height: im.naturalHeight, flat: null, error: null};
    try {
        const c = document.createElement('canvas');
        c.width = im.naturalWidth; c.height = im.naturalHeight;
        const g = c.getContext('2d');
        g.drawImage(im, 0, 0);
        const d = g.getImageData(0, 0, c.width, c.height).data;
        let spread = 0;  // the largest range of any channel (8-bit dithering of a flat image spans 1-2 levels)
        for (let k = 0; k < 4; k++) {
            let lo = 255, hi = 0;
            for (let i = k; i < d.length; i += 4) { lo = Math.min(lo, d[i]); hi = Math.max(hi, d[i]); }
            spread = Math.max(spread, hi - lo);
        }
        r.spread = spread;
        // a difference image may be one colour (black: no error at all); any other image may not
        r.flat = spread <= FLAT_LEVELS && !im.classList.contains('difference');
    } catch (e) { r.error = String(e); }
    out.push(r);
}
return out;
"""


def page_problems(driver, index: Path) -> list[str]:
    """Load ``index`` and list what is wrong: console errors, outside resources, undecoded or flat images."""
    driver.get_log("browser")  # drop earlier pages' messages
    driver.get(index.resolve().as_uri())
    problems = [f"console: {e['message']}" for e in driver.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    folder = index.resolve().parent.as_uri() + "/"
    # every URL the page refers to (images, links, scripts, style sheets), resolved against the page
    urls = driver.execute_script(
        "return [...document.querySelectorAll('[src], link[href], a[href]')]"
        ".map(e => e.src || e.href).filter(u => !u.startsWith(location.href.split('#')[0] + '#'))")
    for url in urls:
        if not url.startswith(folder):
            problems.append(f"refers to something outside the report's folder: {url}")
    images = driver.execute_script(IMAGE_PROBE % FLAT_LEVELS)
    if not images:
        problems.append("no images on the page")
    for im in images:
        if not im["complete"] or im["width"] == 0 or im["height"] == 0:
            problems.append(f"image not decoded: {im['src']}")
        elif im["error"]:
            problems.append(f"image not readable: {im['src']}: {im['error']}")
        elif im["flat"]:
            problems.append(f"image is one flat colour: {im['src']}")
    return problems


# ---------------------------------------------------------------------------
# the page's content: real results


def _false_colour(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| averaged over channels, scaled to its maximum: black -> red -> yellow."""
    d = np.abs(a - b).mean(axis=-1)
    d = d / max(float(d.max()), 1e-12)
    return np.stack([np.clip(2 * d, 0, 1), np.clip(2 * d - 1, 0, 1), np.zeros_like(d)], axis=-1)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Real verify rows (two toon checks and one crashing check) and three real images, outside the report."""
    import mitsuba as mi

    from mitsuba_shade.compare import verify
    from mitsuba_shade.raster import api as raster

    from conftest import TINY_SCENE

    mitsuba_shade.set_variant("llvm_ad_rgb")
    folder = tmp_path_factory.mktemp("results")
    scene_path = folder / "tiny.xml"
    scene_path.write_text(TINY_SCENE.format(spp=16, res_x=48, res_y=32, exponent=20))
    scene = io.load_scene(scene_path)
    path_traced = io.to_numpy_image(io.render(scene, seed=0))
    rasterized = raster.render(scene, shading="phong", model="bsdf")
    images = {"reference": path_traced, "render": rasterized, "difference": _false_colour(path_traced, rasterized)}
    paths = {}
    for name, image in images.items():
        paths[name] = io.write_image(folder / f"tiny.{name}.png", image)

    def crash(row):
        raise RuntimeError("deliberately broken check")

    checks = [c for c in verify.all_checks() if c.plugin == "toon"][:2]
    checks.append(verify.Check("toon", "a check that crashes", "none", crash))
    rows = verify.run_checks(checks)
    mi.set_variant("llvm_ad_rgb")
    return rows, paths


def _sections(results):
    rows, paths = results
    images = [report.Image(paths[k], k, thumbnail=True) for k in ("reference", "render", "difference")]
    return [report.verify_section(rows, "llvm_ad_rgb"),
            report.Section("renders", "Renders", "The path tracer against the rasterizer <on one scene>.",
                           groups=[report.Group("tiny: phong x bsdf", images, True),
                                   report.Group("tiny, full size", [report.Image(paths["reference"], "path")])])]


# ---------------------------------------------------------------------------
# tests


def test_page_opens_offline_in_chromium(browser, results, tmp_path):
    """The page loads without console errors, only from its folder, and shows every image.

    Catches: an absolute or missing image path (not decoded / outside the
    folder), an image referenced but not copied beside the page (broken once
    the folder moves: the page is checked after moving it), a CDN style sheet
    or script (a resource outside the folder), a blank PNG written from an
    empty render (flat colour), and a script error (console).
    """
    built = tmp_path / "built"
    index = report.build_report(built, sections=_sections(results), variant="llvm_ad_rgb")
    assert index == built / "index.html"
    moved = tmp_path / "moved"
    shutil.move(str(built), str(moved))  # the page refers to its images relatively: it works anywhere
    index = moved / "index.html"
    assert page_problems(browser, index) == []

    n_images = browser.execute_script("return document.images.length")
    assert n_images == 4  # three thumbnails and one full-size image
    assert sorted(p.name for p in (moved / "images").iterdir()) == \
        ["tiny.difference.png", "tiny.reference.png", "tiny.render.png"]  # the full-size reference: copied once

    # pass/fail colouring: every verify row is marked, and the crashed check's row is red
    rows, _ = results
    classes = browser.execute_script(
        "return [...document.querySelectorAll('#verify ~ table.data')].slice(0, 1)"
        ".flatMap(t => [...t.querySelectorAll('tr')].slice(1).map(r => r.className))")
    assert classes == ["pass" if r.passed else "fail" for r in rows]
    assert classes.count("fail") == 1 and classes.count("pass") == 2
    colours = browser.execute_script(
        "return ['tr.pass td', 'tr.fail td'].map(s => getComputedStyle(document.querySelector(s)).backgroundColor)")
    assert colours[0] != colours[1]

    # the header says when, where and with what
    text = browser.find_element("tag name", "body").text
    for needle in ("generated", "llvm_ad_rgb", "cores", "mitsuba ", "drjit ", "mitsuba-shade 0"):
        assert needle in text

    shot = tmp_path / "report.png"
    assert browser.save_screenshot(str(shot))
    pixels = io.read_image(shot)
    assert pixels.shape[0] > 100 and pixels.std() > 0.01  # a rendered page, not a blank window


def test_browser_check_catches_broken_pages(browser, results, tmp_path):
    """Negative controls of :func:`page_problems`: it sees a missing image, a flat one, a console error
    and a resource from outside the folder; without them the same page is clean."""
    index = report.build_report(tmp_path / "r", sections=_sections(results))
    (tmp_path / "r" / "images" / "tiny.render.png").unlink()
    io.write_image(tmp_path / "r" / "images" / "tiny.difference.png", np.full((8, 8, 3), 0.5), force=True)
    page = index.read_text()
    index.write_text(page.replace("</body>", '<img src="../outside.png"><script>undefined_name();</script></body>'))
    io.write_image(tmp_path / "outside.png", np.random.default_rng(1).random((8, 8, 3)))
    problems = page_problems(browser, index)
    assert any("not decoded: images/tiny.render.png" in p for p in problems), problems
    assert any("flat colour: images/tiny.difference.png" in p for p in problems), problems
    assert any(p.startswith("console:") and "undefined_name" in p for p in problems), problems
    assert any("outside the report's folder" in p and "outside.png" in p for p in problems), problems


def test_page_escapes_text_and_uses_no_network(results, tmp_path):
    """Catches: unescaped text (a note or configuration with '<' would break or inject markup),
    and any http(s) URL in the page (it must open offline)."""
    rows, paths = results
    section = report.Section("x", "A <b>title</b> & more", 'text with <script>alert("x")</script>',
                             tables=[report.Table(["a<b"], [["<i>cell</i>"]], [False])],
                             groups=[report.Group("g", [report.Image(paths["render"], 'cap "quoted" <x>')])])
    page = report.build_report(tmp_path / "r", sections=[section]).read_text()
    assert "<script>" not in page and "<b>title" not in page and "<i>cell" not in page
    assert "A &lt;b&gt;title&lt;/b&gt; &amp; more" in page and "&lt;i&gt;cell&lt;/i&gt;" in page
    assert 'alt="cap &quot;quoted&quot; &lt;x&gt;"' in page
    assert "http://" not in page and "https://" not in page
    assert 'src="images/tiny.render.png"' in page


def test_refuses_existing_report_without_force(results, tmp_path):
    """Catches: a second run silently replacing a report (or its images), and the check coming after
    the (slow) gathering instead of before it."""
    out = tmp_path / "r"
    sections = _sections(results)
    index = report.build_report(out, sections=sections)
    before = index.read_text()
    with pytest.raises(io.InputError, match="exists.*force=True"):  # the library's words; the CLI's: below
        report.build_report(out, sections=sections)
    assert index.read_text() == before
    index.unlink()
    with pytest.raises(io.InputError, match=r"images' exists.*force=True"):  # the folder of the earlier images
        report.build_report(out, sections=sections)

    def gathered(*args, **kwargs):
        raise AssertionError("gathered before the output check")

    report.GATHERERS["verify"], saved = gathered, report.GATHERERS["verify"]
    try:
        (out / "index.html").write_text("old")
        with pytest.raises(io.InputError, match="exists"):
            report.build_report(out, sections=["verify"])
    finally:
        report.GATHERERS["verify"] = saved
    assert report.build_report(out, sections=sections, force=True).read_text() != "old"


def test_bad_sections_and_images_are_errors(results, tmp_path):
    """Catches: a mistyped section name ignored, and a missing image silently dropped from the page."""
    with pytest.raises(io.InputError, match="unknown section 'verfy'; choose from verify, regress, lobes, figures"):
        report.build_report(tmp_path / "a", sections=["verfy"])
    assert not (tmp_path / "a").exists()
    gone = report.Section("x", "x", groups=[report.Group("g", [report.Image(tmp_path / "nope.png", "c")])])
    with pytest.raises(io.InputError, match="nope.png' does not exist"):
        report.build_report(tmp_path / "b", sections=[gone])
    assert not (tmp_path / "b" / "index.html").exists()


def test_optional_module_only_skips_when_that_module_is_missing(tmp_path, monkeypatch):
    """A section is "not available" only if its own module is absent; a module that exists but
    fails to import (a missing dependency inside it) is an error, not a quietly empty section."""
    module, missing = report._import_optional("mitsuba_shade.compare.no_such_module")
    assert module is None and missing.name == "mitsuba_shade.compare.no_such_module"
    section = report.unavailable_section("figures", "Figures", "mitsuba_shade.compare.no_such_module", missing)
    assert section.unavailable.startswith("module mitsuba_shade.compare.no_such_module is not installed")
    (tmp_path / "broken_report_probe.py").write_text("import a_dependency_that_is_not_installed\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="a_dependency_that_is_not_installed"):
        report._import_optional("broken_report_probe")
    page = report.build_report(tmp_path / "r", sections=[section]).read_text()
    assert '<p class="note">not available: module mitsuba_shade.compare.no_such_module' in page


def test_sections_of_the_other_tools_read_their_fields(results, tmp_path):
    """The sections of regress, lobes and figures, fed records with exactly the fields of their dataclasses.

    Catches: a field read under another name, a failed regression row not
    coloured, a row without images given empty thumbnails, metrics not tabled by angle.
    """
    from types import SimpleNamespace as Record

    _, paths = results
    regress_rows = [
        Record(scene="tiny", renderer="path", mode="path", metric="p-value", value=0.42, threshold=0.01,
               passed=True, note="", image=str(paths["render"]), reference=str(paths["reference"]),
               difference=str(paths["difference"])),
        Record(scene="tiny", renderer="raster", mode="phong x bsdf", metric="max abs error", value=0.2,
               threshold=1e-5, passed=False, note="changed", image=None, reference=None, difference=None)]
    s = report.regression_section(regress_rows)
    assert s.tables[0].passed == [False, True] and s.passed is False  # failures first
    assert [len(g.images) for g in s.groups] == [3]
    comparisons = [Record(name="a_vs_b", title="a against b", figure=paths["render"], csv=None,
                          metrics={"a vs b": {0: 0.01, 60: 0.2}, "a vs c": {0: 0.0, 30: 0.5}})]
    s = report.lobes_section(comparisons)
    assert s.tables[0].columns == ["pair", "θi = 0°", "θi = 30°", "θi = 60°"]
    assert s.tables[0].rows == [["a vs b", "0.01", "-", "0.2"], ["a vs c", "0", "0.5", "-"]]
    figures = [Record(path=paths["reference"], title="Mach bands", caption="steps of 0.1",
                      numbers={"steps": 5, "peak": {"flat": [0.5, 0.25]}, "profile": list(range(100))})]
    s = report.figures_section(figures)
    steps, peak, profile = s.groups[0].tables[0].rows
    assert (steps, peak) == (["steps", "5"], ["peak: flat", "0.5, 0.25"]) and s.groups[0].images[0].caption == "steps of 0.1"
    assert profile[1] == ", ".join(map(str, range(100)))  # whole, not cut off
    page = report.build_report(tmp_path / "r", sections=[report.regression_section(regress_rows),
                                                         report.lobes_section(comparisons),
                                                         report.figures_section(figures)]).read_text()
    assert page.count('<tr class="fail">') == 1 and "a against b" in page and "Mach bands" in page


def test_every_discovered_plugin_has_a_row_ward_included(results, tmp_path):
    """The verify section lists every BSDF plugin the registry discovers (ward, added as one file,
    included) with its declared parameters and its verify rows; a plugin without rows is marked failed,
    not left out. Negative control: toon with only its passing rows passes; with the crashing check it fails.
    Catches a report whose plugin list is written by hand (a new plugin missing from it)."""
    from mitsuba_shade import _registry

    rows, _ = results
    table = report.plugins_table(rows)
    listed = {r[0]: (r, ok) for r, ok in zip(table.rows, table.passed)}
    assert set(listed) == {n for n, d in _registry.declarations().items() if not d.builtin and d.kind == "bsdf"}
    assert "ward" in listed and "timevarying" not in listed  # a texture plugin
    ward, _ = listed["ward"]
    assert ward[1] == ", ".join(_registry.declaration("ward").names)
    toon, toon_ok = listed["toon"]
    assert toon[3] == str(sum(r.plugin == "toon" for r in rows)) and not toon_ok  # the crashing check
    assert report.plugins_table([r for r in rows if r.passed]).passed[list(listed).index("toon")] is True
    for name, (row, ok) in listed.items():
        if not any(r.plugin == name for r in rows):
            assert not ok and row[-1] == "no verify configuration"
    only = report.plugins_table(rows, plugins=["ward"])
    assert [r[0] for r in only.rows] == ["ward"]
    page = report.build_report(tmp_path / "r", sections=[report.Section("verify", "v", tables=[table])]).read_text()
    assert "<td>ward</td>" in page


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mitsuba_shade.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


def test_cli_refuses_existing_report_and_bad_variant(tmp_path):
    """One line on stderr, exit 2, before any work: an existing report, an unknown variant."""
    (tmp_path / "index.html").write_text("old")
    result = _cli("report", "-o", str(tmp_path))
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        f"mitsuba-shade: error: output '{tmp_path / 'index.html'}' exists; pass --force to overwrite it"]
    assert (tmp_path / "index.html").read_text() == "old"
    result = _cli("report", "-o", str(tmp_path / "new"), "--variant", "no_such_variant")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "'no_such_variant' is not a variant" in result.stderr
    assert not (tmp_path / "new").exists()


def test_missing_chromium_names_the_package(monkeypatch, tmp_path):
    """Without Chromium: skipped on a developer's machine, failed under CI=true, both naming the package.

    Catches: the browser test silently skipped in CI (where it must run), and a message
    that does not say what to install."""
    monkeypatch.setattr(browser_helper, "CHROMIUM", tmp_path / "no-chromium")
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="apt-get install chromium chromium-driver"):
        _need_browser()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="apt-get install chromium chromium-driver"):
        _need_browser()


def screenshot(index: Path, png: Path, width: int = 1200, max_height: int = 2600) -> list[str]:
    """Open ``index`` in headless Chromium and write a screenshot of its top ``max_height`` pixels to ``png``;
    returns :func:`page_problems` of the page (empty when it is clean)."""
    with browser_helper.opened_browser(width, 900) as driver:
        problems = page_problems(driver, Path(index))
        height = min(driver.execute_script("return document.documentElement.scrollHeight"), max_height)
        driver.set_window_size(width, height + 140)  # + the headless window's frame
        driver.save_screenshot(str(png))
        return problems


if __name__ == "__main__":
    # python tests/test_report.py out/report/index.html docs/images/report.png
    found = screenshot(Path(sys.argv[1]), Path(sys.argv[2]))
    print("\n".join(found) or f"{sys.argv[1]}: no problems; wrote {sys.argv[2]}")
    sys.exit(1 if found else 0)


# ---------------------------------------------------------------------------
# interruption: nothing half-published, a rerun not refused


def _files(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")) if folder.exists() else []


@pytest.mark.parametrize("wrapped", [False, True], ids=["KeyboardInterrupt", "wrapped by Dr.Jit"])
def test_an_interrupted_report_leaves_nothing_and_the_rerun_is_not_refused(results, tmp_path, monkeypatch, wrapped):
    """Ctrl-C while a section is gathered (after an earlier section wrote its images): the output folder
    holds no report file, and the same command then succeeds without --force.
    Catches: sections written straight into OUT, so an interrupted run leaves a folder of images without an
    index.html and the rerun is refused as 'an earlier report'; the staging folder left behind."""
    out = tmp_path / "r"
    sections = _sections(results)

    def figures_then_ctrl_c(out_dir, force=False, variant=None):
        (Path(out_dir) / "figures").mkdir()
        (Path(out_dir) / "figures" / "half.png").write_bytes(b"written before the interrupt")
        interrupt = KeyboardInterrupt()
        if not wrapped:
            raise interrupt
        raise RuntimeError("drjit.custom(<_RenderOp>): error while performing a custom differentiable "
                           "operation. (see above).") from interrupt

    monkeypatch.setitem(report.GATHERERS, "figures", figures_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt if not wrapped else RuntimeError):
        report.build_report(out, sections=[*sections, "figures"])
    assert _files(out) == []
    index = report.build_report(out, sections=sections)
    assert index.is_file() and "images/tiny.reference.png" in index.read_text()
    assert not [p for p in _files(out) if report.STAGE_PREFIX in p]


def test_force_replaces_an_earlier_reports_folders_whole(results, tmp_path):
    """--force over an earlier report: its section folders are replaced, so none of its stale files stay,
    and files of the user's beside the report are kept. Catches: a publish that merges into old folders."""
    out = tmp_path / "r"
    report.build_report(out, sections=_sections(results))
    (out / "images" / "stale.png").write_bytes(b"from an older report")
    (out / "notes.txt").write_text("mine")
    report.build_report(out, sections=_sections(results), force=True)
    assert "images/stale.png" not in _files(out) and (out / "notes.txt").read_text() == "mine"
    assert (out / "images" / "tiny.reference.png").is_file()
    assert oct((out / "images").stat().st_mode & 0o777) != oct(0o700)  # not the private mode of a temp folder


def _drjit_wrapped_ctrl_c():
    """Raise Ctrl-C inside a real Dr.Jit custom operation, as it arrives during ``mi.render`` (a ``drjit.custom``
    op): Dr.Jit re-raises it as ``RuntimeError: drjit.custom(...): error while performing a custom
    differentiable operation``, the interrupt as its cause."""
    import drjit as dr

    class Interrupted(dr.CustomOp):
        def eval(self, x):
            raise KeyboardInterrupt

    dr.custom(Interrupted, dr.llvm.ad.Float(1.0))


def test_ctrl_c_wrapped_by_drjit_in_the_report_command_is_interrupted_exit_130(tmp_path, monkeypatch, capsys):
    """``mitsuba-shade report`` stopped by a Ctrl-C that Dr.Jit wrapped (after one section wrote its files):
    'interrupted', exit 130, no report files. Catches: that RuntimeError printed as 'unexpected RuntimeError'
    with exit 1 (what a Ctrl-C during the report's regression renders gave)."""
    from mitsuba_shade.cli import main

    with pytest.raises(RuntimeError, match="drjit.custom") as caught:
        _drjit_wrapped_ctrl_c()
    assert isinstance(caught.value.__cause__, KeyboardInterrupt)  # the shape the CLI must recognise

    def lobes(out_dir, force=False, variant=None):
        (Path(out_dir) / "lobes").mkdir()
        (Path(out_dir) / "lobes" / "a.png").write_bytes(b"done before the interrupt")
        return report.Section("lobes", "lobes")

    def regress(out_dir, force=False, variant=None):
        _drjit_wrapped_ctrl_c()

    monkeypatch.setitem(report.GATHERERS, "verify", lobes)
    monkeypatch.setitem(report.GATHERERS, "regress", regress)
    out = tmp_path / "r"
    assert main(["report", "-o", str(out), "--variant", "llvm_ad_rgb"]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "mitsuba-shade: interrupted" and "unexpected" not in err
    assert _files(out) == []


def test_verify_lets_a_wrapped_ctrl_c_through_its_per_check_catch():
    """A crashing check is a failed row, but a Ctrl-C (wrapped by Dr.Jit) stops the battery.
    Catches: the interrupt turned into a 'RuntimeError' failed row while the report runs on."""
    from mitsuba_shade.compare import verify

    crash = verify.Check("toon", "crashes", "none", lambda row: 1 / 0)
    assert verify.run_checks([crash])[0].passed is False  # negative control: an ordinary error is a row
    with pytest.raises(KeyboardInterrupt):
        verify.run_checks([verify.Check("toon", "interrupted", "none", lambda row: _drjit_wrapped_ctrl_c())])


# ---------------------------------------------------------------------------
# the regression section at a glance: fixed scale, failures first, passes folded, a grid as wide as the page

#: The regression set of these tests: the tiny phong sphere at this width; reference and test samples.
REGRESS_SIZE = {"width": 32, "reference_spp": 256}
REGRESS_SPP = 64
#: The page budget: the full report (140 regression rows, lobe and teaching figures) must stay under 5 MB,
#: of which the lobe and teaching figures take about 2 MB: at most this many bytes of images per row.
ROW_BYTES = 20_000
#: At 1400 px the cards of the grid sit at least this many to a row (one column wasted the width).
MIN_COLUMNS = 3


@pytest.fixture(scope="module")
def regression_rows(tmp_path_factory):
    """Real regression rows of the tiny scene: references at exponent 20, then a run at exponent 20
    (its rows pass) and one at exponent 80 (its rows fail)."""
    from mitsuba_shade.compare import regress

    from conftest import TINY_SCENE

    mitsuba_shade.set_variant("llvm_ad_rgb")
    root = tmp_path_factory.mktemp("regress")
    scene = root / "tiny.xml"
    scene.write_text(TINY_SCENE.format(spp=16, res_x=48, res_y=32, exponent=20))
    regress.run_regression([scene], root / "refs", update=True, spp=REGRESS_SPP, log=lambda line: None,
                           **REGRESS_SIZE)
    rows = []
    for exponent in ("20", "80"):  # unchanged: all pass; changed: all fail
        rows += regress.run_regression([scene], root / "refs", spp=REGRESS_SPP, defines={"exponent": exponent},
                                       out=root / f"pictures-{exponent}", keep_images=True,
                                       difference_figures=False)
    assert any(not r.passed for r in rows) and any(r.passed for r in rows)
    return rows


def test_regression_cards_fixed_scale_failures_first_passes_folded(browser, regression_rows, tmp_path):
    """The regression cards read at a glance.

    Catches: difference thumbnails scaled per image (a passing row's tiny error shown saturated: here a
    passing row's difference must have no pixel past the blue of the threshold, while a failing row shows
    red or brighter), a page without the shared colour bar, passing cards listed before the failures or
    left open, cards in one column of a wide window, and thumbnails too heavy for the 5 MB page.
    """
    from mitsuba_shade.compare import regress

    section = report.regression_section(list(reversed(regression_rows)))  # passes first in: the page reorders
    index = report.build_report(tmp_path / "r", sections=[section])
    browser.set_window_size(1400, 900)
    assert page_problems(browser, index) == []

    cards = browser.execute_script(
        "return [...document.querySelectorAll('.group')].map(g => ({fail: g.classList.contains('fail'), "
        "folded: g.closest('details') !== null && !g.closest('details').open}))")
    fails = [c["fail"] for c in cards]
    assert fails == sorted(fails, reverse=True)  # every failure before every pass
    assert all(c["folded"] for c in cards if not c["fail"]) and not any(c["folded"] for c in cards if c["fail"])
    assert browser.execute_script("return document.querySelector('.scale .bar').style.background").count("rgb") >= 4

    browser.execute_script("document.querySelector('details.passes').open = true")
    tops = browser.execute_script("return [...document.querySelectorAll('details .group')]"
                                  ".map(g => Math.round(g.getBoundingClientRect().top))")
    assert tops.count(tops[0]) >= min(MIN_COLUMNS, len(tops))

    blue = regress.SCALE_COLOURS[1]
    for r in regression_rows:
        diff = np.asarray(__import__("mitsuba").Bitmap(r.difference), dtype=np.float64) / 255.0
        assert diff.shape[:2] == io.read_image(r.image).shape[:2]  # a plain image at the render's size, no figure
        if r.passed:
            assert np.all(diff[..., 0] <= blue[0] + 0.02), r.mode  # calm: black to blue
        elif r.value > 2.5 * r.threshold:
            assert diff[..., 0].max() > 0.5, r.mode  # a failure stands out: red, yellow or white (all red > 0.5)
    images = sum(Path(p).stat().st_size for r in regression_rows for p in (r.image, r.reference, r.difference))
    assert images / len(regression_rows) <= ROW_BYTES


def test_numbers_are_tables_to_three_significant_digits():
    """The teaching figures' numbers: a table, one row per quantity (dict values per key), floats to
    3 significant digits. Catches: raw dicts with 16-digit floats, or a number cut off mid-key."""
    numbers = {"peak": {"flat x classic": 0.123456789, "phong x bsdf": 1.0}, "steps": 17,
               "step_values": [0.1234567, 2.0 / 3.0], "name": "x" * 300}
    table = report.numbers_table(numbers)
    assert table.columns == ["quantity", "value"]
    assert table.rows == [["peak: flat x classic", "0.123"], ["peak: phong x bsdf", "1"], ["steps", "17"],
                          ["step_values", "0.123, 0.667"], ["name", "x" * 300]]
    section = report.figures_section([type("F", (), {"title": "t", "caption": "c", "path": "p.png",
                                                      "numbers": numbers})()])
    assert section.groups[0].tables[0].rows == table.rows
    verify_row = report.verify_section([]).tables[0]
    assert verify_row.columns[3] == "eval err"
    assert report._num(1.23456e-5) == "1.23e-05" and report._num(0.98765) == "0.988"
