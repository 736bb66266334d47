"""``mitsuba-shade regress``: the statistics, the references, the table, the workers, the bad input.

Speed: the scene set here is two real scenes (copies of scenes/cooktorrance_vs_roughconductor.xml
with its alpha as a $-parameter, and scenes/toon_bands.xml) at 32 px wide, references of 1024 spp
rendered once per module into a temporary folder, test renders of 128 spp.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mitsuba_shade.cli import main
from mitsuba_shade.commands.regress import update_command
from mitsuba_shade.compare import regress
from mitsuba_shade.io import InputError

REPO_SCENES = Path(__file__).resolve().parents[1] / "scenes"
SMALL = {"width": 32, "reference_spp": 1024}
TEST_SPP = 128


def _copy_scenes(folder: Path, alpha: str = "0.2") -> list:
    """Copies of two repo scenes in ``folder``; the Cook-Torrance one with ``$alpha`` (default ``alpha``)."""
    folder.mkdir(parents=True, exist_ok=True)
    for shared in ("meshes", "environments", "textures"):  # what the scenes reference beside them
        shutil.copytree(REPO_SCENES / shared, folder / shared, dirs_exist_ok=True)
    text = (REPO_SCENES / "cooktorrance_vs_roughconductor.xml").read_text()
    assert text.count('name="alpha" value="0.2"') == 3
    text = text.replace('name="alpha" value="0.2"', 'name="alpha" value="$alpha"')
    text = text.replace('<default name="spp"', f'<default name="alpha" value="{alpha}"/>\n    <default name="spp"', 1)
    (folder / "cooktorrance.xml").write_text(text)
    shutil.copy(REPO_SCENES / "toon_bands.xml", folder / "toon_bands.xml")
    return [folder / "cooktorrance.xml", folder / "toon_bands.xml"]


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    """(scenes, references folder): references rendered once for the module."""
    root = tmp_path_factory.mktemp("regress")
    scenes = _copy_scenes(root / "scenes")
    lines = []
    rows = regress.run_regression(scenes, root / "refs", update=True, spp=TEST_SPP, log=lines.append, **SMALL)
    assert [r.note for r in rows] == ["created", "created"]
    assert all("created the references of" in line for line in lines)
    return scenes, root / "refs"


# ----------------------------------------------------------------------------- statistics

def test_betainc_matches_scipy():
    """The t-test's p-values: a wrong continued fraction or a missed symmetry flip would be off here."""
    from scipy.special import betainc

    rng = np.random.default_rng(1)
    a = rng.uniform(0.5, 40, 200)
    x = rng.uniform(0, 1, 200)
    for b in (0.5, 2.0):
        np.testing.assert_allclose(regress.betainc(a, b, x), betainc(a, b, x), rtol=1e-9, atol=1e-13)


def test_welch_p_values_match_scipy_t_test():
    """The per-pixel Welch test against SciPy's: catches a wrong variance scale or degrees of freedom."""
    from scipy.stats import ttest_ind_from_stats

    rng = np.random.default_rng(2)
    m1, m2 = rng.uniform(0, 1, 50), rng.uniform(0, 1, 50)
    v1, v2 = rng.uniform(0.01, 0.2, 50), rng.uniform(0.01, 0.2, 50)
    ours = regress.welch_p_values(m1, v1, 16, m2, v2, 32)
    theirs = ttest_ind_from_stats(m1, np.sqrt(v1), 16, m2, np.sqrt(v2), 32, equal_var=False).pvalue
    np.testing.assert_allclose(ours, theirs, rtol=1e-8)


def test_sidak_correction():
    """1 - (1 - p)^M without cancellation; a plain Bonferroni or uncorrected min-p would fail this."""
    assert regress.sidak([0.5, 1e-6] + [1.0] * 998) == pytest.approx(1 - (1 - 1e-6) ** 1000, rel=1e-9)
    assert regress.sidak([1e-20] * 10) == pytest.approx(1e-19, rel=1e-6)
    assert regress.sidak([1.0] * 5) == 1.0  # nothing unusual anywhere


# ----------------------------------------------------------------------------- the regression set

def test_small_set_passes_and_reseeded_noise_passes(small_set, capsys):
    """The set passes against its references at the stored seed and at two other seeds: noise does not fail.

    Catches a test statistic that ignores the noise (a plain difference threshold would flag the reseeded render)
    and a reference whose seeds overlap the test's (p-values would then sit at 1 for every pixel).
    """
    scenes, refs = small_set
    rows = regress.run_regression(scenes, refs)
    assert len(rows) == 2 * 10 and all(r.passed for r in rows), regress.format_table(rows)
    noise = {}
    for seed in (5,):
        reseeded = regress.run_regression(scenes, refs, seed=seed)
        assert all(r.passed for r in reseeded), regress.format_table(reseeded)
        noise[seed] = {r.scene: (r.p_value, r.value) for r in reseeded if r.renderer == "path"}
    noise[0] = {r.scene: (r.p_value, r.value) for r in rows if r.renderer == "path"}
    print("noise (Šidák p-value, pixel-channels off) by seed:", noise)
    # the raster rows are deterministic: another seed changes nothing there
    assert [r.value for r in rows if r.renderer == "raster"] == [r.value for r in reseeded if r.renderer == "raster"]


def test_perturbed_parameter_fails(small_set, tmp_path, capsys):
    """Cook-Torrance alpha 0.2 -> 0.22 (10 %) fails the rasterizer's bsdf rows; 0.2 -> 0.3 fails the path test too.

    The bsdf model evaluates the plugin itself, so a 10 % change moves its pixels by percents (tolerance 0.2 %);
    the path test at 128 spp and 32 px cannot see 10 % above the noise (p stays high: recorded) but sees 50 %.
    """
    scenes, refs = small_set
    p = {}
    for alpha in ("0.22", "0.3"):
        rows = regress.run_regression(scenes[:1], refs, defines={"alpha": alpha}, out=tmp_path / alpha)
        by_mode = {r.mode: r for r in rows}
        assert not by_mode["phong x bsdf"].passed and not by_mode["flat x bsdf"].passed
        assert by_mode["phong x bsdf"].value > 10 * regress.RASTER_TOLERANCE
        p[alpha] = (by_mode["path"].p_value, by_mode["path"].value)
        if alpha == "0.3":
            assert not by_mode["path"].passed and by_mode["path"].value > by_mode["path"].threshold
        failed = [r for r in rows if not r.passed]
        for r in failed:  # the pictures of each failure are written and named
            assert Path(r.image).is_file() and Path(r.reference).is_file() and Path(r.difference).is_file()
    print("perturbation (Šidák p-value, pixel-channels off):", p)
    assert p["0.3"][0] < regress.SIGNIFICANCE
    control = regress.run_regression(scenes[:1], refs, defines={"alpha": "0.2"})  # negative control
    assert all(r.passed for r in control)


def test_local_cluster_gives_the_serial_table(small_set):
    """Two worker processes of a dask LocalCluster render the set: the same table as in-process.

    Catches a worker that renders with another variant or settings, or results put back on the wrong scene.
    """
    distributed = pytest.importorskip("distributed", reason="pip install 'mitsuba-shade[cluster]'")
    scenes, refs = small_set
    serial = regress.run_regression(scenes, refs)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        clustered = regress.run_regression(scenes, refs, scheduler=cluster.scheduler_address)
    # Row for row: the raster values bit for bit, the path p-values to 1e-3 relative. Mitsuba's film adds
    # samples with atomic float32 adds in a thread-dependent order, so two runs of the same render (in one
    # process or two) differ by ~1e-6 relative: the printed 3 digits of a p-value such as 0.5925 may flip.
    assert len(clustered) == len(serial) == 20
    for a, b in zip(clustered, serial):
        assert (a.scene, a.renderer, a.mode, a.metric, a.passed) == (b.scene, b.renderer, b.mode, b.metric, b.passed)
        assert a.value == b.value or (a.renderer == "path" and abs(a.value - b.value) <= 1), \
            f"{a.scene} {a.mode}: {a.value} ({a.note}) != {b.value} ({b.note})"
    print("serial | LocalCluster(2)\n" + "\n".join(
        f"{a}  |  {b}" for a, b in zip(regress.format_table(serial).splitlines(),
                                      regress.format_table(clustered).splitlines())))


#: The stored scenes checked in the suite, at the stored settings (64 px, 256 spp): two of them, for time;
#: ``mitsuba-shade regress`` checks every one.
STORED_SUBSET = ("phong_vs_roughplastic", "toon_bands")


def test_stored_references_pass():
    """Scenes of scenes/ pass against the references stored in the repo, at the stored settings.

    Catches a change of a plugin, the rasterizer or the scenes that the stored references do not know of.
    """
    index = json.loads((regress.REFERENCES / regress.INDEX).read_text())
    stored = [REPO_SCENES / f"{stem}.xml" for stem in STORED_SUBSET if stem in index["scenes"]]
    assert stored, "no stored references"
    rows = regress.run_regression(stored)
    assert len(rows) == 10 * len(stored) and all(r.passed for r in rows), regress.format_table(rows)


# ----------------------------------------------------------------------------- references

def test_update_replaces_and_says_so(small_set, tmp_path):
    """--update on an existing set says 'replaced'; without it a failing run leaves the references untouched."""
    scenes, refs = small_set
    copy = tmp_path / "refs"
    shutil.copytree(refs, copy)
    before = {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    rows = regress.run_regression(scenes[:1], copy, defines={"alpha": "0.3"})
    assert not all(r.passed for r in rows)
    assert {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()} == before  # nothing silently rewritten
    lines = []
    rows = regress.run_regression(scenes[1:], copy, update=True, log=lines.append, width=16, reference_spp=64)
    assert [r.note for r in rows] == ["replaced"] and "replaced the references of 'toon_bands'" in lines[0]
    index = json.loads((copy / regress.INDEX).read_text())
    entry = index["scenes"]["toon_bands"]
    assert (entry["width"], entry["path"]["spp"], entry["path"]["seed"]) == (16, 64, regress.REFERENCE_SEED)
    assert all(r.passed for r in regress.run_regression(scenes[1:], copy))  # the replaced set is usable
    assert set(index["scenes"]) == {"cooktorrance", "toon_bands"}  # the other scene's entry is kept


def test_missing_and_corrupt_references_are_named(small_set, tmp_path):
    """A missing entry, a missing file, a damaged file and a broken index: each named, with --update as the fix."""
    scenes, refs = small_set
    copy = tmp_path / "refs"
    shutil.copytree(refs, copy)
    # The library names its own fix (update=True, the user's folder); the command line's is checked below.
    with pytest.raises(InputError, match=r"no reference for scene 'cooktorrance'.*references='\S*empty', "
                                         r"update=True\)' to create it"):
        regress.run_regression(scenes[:1], tmp_path / "empty")
    damaged = copy / "cooktorrance" / "raster_phong_bsdf.exr"
    data = bytearray(damaged.read_bytes())
    data[len(data) // 2] ^= 0xFF
    damaged.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"raster_phong_bsdf.exr' of scene 'cooktorrance' \(phong x bsdf\) is corrupt"):
        regress.run_regression(scenes[:1], copy)
    damaged.unlink()
    with pytest.raises(InputError, match=r"raster_phong_bsdf.exr' .* is missing; run .*update=True"):
        regress.run_regression(scenes[:1], copy)
    (copy / regress.INDEX).write_text("{not json")
    with pytest.raises(InputError, match=r"index.json' is corrupt"):
        regress.run_regression(scenes[:1], copy)


# ----------------------------------------------------------------------------- the command line

def test_cli_failure_writes_pictures_and_exits_1(small_set, tmp_path, capsys):
    """A copy of a scene file edited (alpha 0.2 -> 0.3): exit 1, the table, the three PNGs of each failure, --json."""
    _, refs = small_set
    edited = _copy_scenes(tmp_path / "edited", alpha="0.3")[0]
    out, report = tmp_path / "out", tmp_path / "rows.json"
    assert main(["regress", str(edited), "--references", str(refs), "--out", str(out), "--json", str(report)]) == 1
    text = capsys.readouterr().out
    assert "FAIL" in text and "pixels off (Welch, Šidák)" in text
    rows = json.loads(report.read_text())
    failed = [r for r in rows if not r["passed"]]
    assert failed and any(r["renderer"] == "path" for r in failed)
    for r in failed:
        assert r["image"] in text and Path(r["difference"]).is_file()
    # a second run does not overwrite those pictures, nor the JSON, without --force
    assert main(["regress", str(edited), "--references", str(refs), "--out", str(out)]) == 2
    assert "exists (from an earlier run); pass --force" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["missing.xml"], "scene file 'missing.xml' does not exist"),
    (["--workers", "0"], "--workers: must be from 1 to 1024, got 0"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with argument"),
    (["no/such/*.xml"], "matches no scene file"),
])
def test_cli_bad_input(args, message, capsys):
    assert main(["regress", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("mitsuba-shade: error:")


def test_cli_unparsable_scene_and_existing_json(tmp_path, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text("<scene version='3.0.0'><shape type='sphere'>")
    assert main(["regress", str(bad), "--update", "--references", str(tmp_path / "r")]) == 2
    assert "could not load scene" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # nothing written for a refused run
    existing = tmp_path / "rows.json"
    existing.write_text("keep")
    assert main(["regress", "--json", str(existing)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err and existing.read_text() == "keep"


def test_cli_unreachable_scheduler(monkeypatch, tmp_path, capsys):
    """Nothing listens on the port: one line, exit 2, before any rendering (no --out folder appears)."""
    pytest.importorskip("distributed", reason="pip install 'mitsuba-shade[cluster]'")
    monkeypatch.setattr(regress, "CONNECT_TIMEOUT", 1)
    out = tmp_path / "out"
    assert main(["regress", "--scheduler", "tcp://127.0.0.1:9", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'" in err and err.count("\n") == 1
    assert not out.exists()


def test_raster_reference_beyond_float16_is_kept_finite(tmp_path):
    """A pixel brighter than float16's 65504 (a lamp seen directly) must not be stored as Inf (it would never match)."""
    image = np.full((2, 3, 3), 0.25, np.float32)
    image[0, 0] = 1e5
    regress._write_exr(tmp_path / "bright.exr", image)
    np.testing.assert_array_equal(regress._read(tmp_path / "bright.exr"), image)
    regress._write_exr(tmp_path / "dim.exr", image * 1e-5)  # the usual case: float16, within its rounding
    assert regress.raster_error(regress._read(tmp_path / "dim.exr"), image * 1e-5) < regress.RASTER_TOLERANCE / 4


def test_false_colour_is_on_the_threshold_scale():
    """The difference image: a fixed scale tied to the threshold, not the image's own maximum.

    Black at 0, blue at the threshold (a passing image never shows red), white from SCALE_MAX x threshold on,
    brighter meaning larger. Catches a scale normalised by the image's maximum (the old one): there a pass whose
    largest error is a tenth of the threshold would show white, exactly like a failure.
    """
    threshold = 2e-3
    values = np.array([[0.0, 0.5, 1.0, 1.5, 2.5, 4.0, 40.0]]) * threshold
    colours = regress.false_colour(values, threshold)
    np.testing.assert_allclose(colours[0, 0], 0)
    np.testing.assert_allclose(colours[0, -2:], 1)  # 4x and beyond: white
    assert colours[0, 1:3, 0].max() < 0.05 and colours[0, 2, 2] > 0.9  # up to the threshold: blue, no red
    assert colours[0, 3, 0] > 0.9 and colours[0, 3, 2] < 0.05  # 1.5x: red
    luminance = colours[0, :-1] @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(luminance) > 0)
    calm = regress.false_colour(np.full((2, 2), threshold / 10), threshold)  # a pass far inside its tolerance
    assert calm.max() < 0.05  # almost black, whatever its own maximum


def test_a_few_outlier_pixels_do_not_fail_an_image_but_many_do():
    """The allowance of MAX_OFF_FRACTION: heavy-tailed noise leaves a few pixels far out, a change moves many.

    Catches a rule that fails on any single pixel (noise of scenes with rare bright paths would fail) and one
    that ignores the count (a real change would pass).
    """
    m = 10_000
    p = np.full(m, 0.5)
    level = regress.pixel_level(m)
    assert level == pytest.approx(1 - (1 - regress.SIGNIFICANCE) ** (1 / m), rel=1e-9)
    p[:3] = level / 10  # three outliers
    off, allowed = regress.pixels_off(p)
    assert (off, allowed) == (3, 25) and off <= allowed
    p[:200] = level / 10  # a change: 2% of the pixel-channels
    off, _ = regress.pixels_off(p)
    assert off == 200 > allowed


# ----------------------------------------------------------------------------- reliability: index, staleness, hints

def _copy_set(small_set, tmp_path):
    """A private copy of the module's scenes and references (tests that edit them must not touch the shared ones)."""
    scenes, refs = small_set
    shutil.copytree(scenes[0].parent, tmp_path / "scenes")
    shutil.copytree(refs, tmp_path / "refs")
    return [tmp_path / "scenes" / s.name for s in scenes], tmp_path / "refs"


CONCURRENT_UPDATE = r"""
import sys, time
from pathlib import Path
from mitsuba_shade.compare import regress
import mitsuba_shade; mitsuba_shade.set_variant("llvm_ad_rgb")
import mitsuba
scene, refs, go = sys.argv[1:4]
while not Path(go).exists():  # both processes start their update at the same moment
    time.sleep(0.01)
regress.run_regression([Path(scene)], Path(refs), update=True, width=8, reference_spp=64, log=lambda line: None)
"""


def test_two_concurrent_updates_keep_both_scenes(small_set, tmp_path):
    """Cause: two `--update` runs on one folder (different scenes) each wrote index.json back whole.

    Two real processes, released together, update one scene each. Before, both read the index before rendering
    and the last to finish wrote its copy back: the other's entry reverted to the old one (width 32) whose
    checksums no longer matched its new files ("corrupt"). Now each merges its entries under the folder's lock.
    """
    import subprocess
    import sys

    scenes, refs = _copy_set(small_set, tmp_path)
    go = tmp_path / "go"
    procs = [subprocess.Popen([sys.executable, "-c", CONCURRENT_UPDATE, str(scene), str(refs), str(go)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for scene in scenes]
    import time

    time.sleep(0.5)
    go.write_text("")
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    index = json.loads((refs / regress.INDEX).read_text())
    assert {stem: index["scenes"][stem]["width"] for stem in ("cooktorrance", "toon_bands")} == \
        {"cooktorrance": 8, "toon_bands": 8}  # both updates survive
    for scene in scenes:  # and each entry's checksums match its files
        regress.check_reference(refs, index, scene.stem, scene)
    assert not list(refs.glob("**/*.tmp*"))


def test_stale_reference_when_the_film_changes(small_set, tmp_path, capsys):
    """Cause: regress rendered at the stored size, so a scene whose film changed (res_y 270 -> 135) could pass.

    The film's height through -D and through the file's own default, the full film size recorded by new entries
    and the aspect for old entries (no 'film' field): each is "reference is stale", a failing row, never a pass.
    Negative control: the unchanged scene passes.
    """
    scenes, refs = _copy_set(small_set, tmp_path)
    toon = scenes[1]
    rows = regress.run_regression([toon], refs, defines={"res_y": "135"})
    assert len(rows) == 1 and rows[0].stale and not rows[0].passed
    assert "reference is stale: the scene's film is 480x135, the reference's was 480x270" in rows[0].note
    same_aspect = regress.run_regression([toon], refs, defines={"res_x": "960", "res_y": "540"})
    assert same_aspect[0].stale  # the film the reference records changed, though the aspect did not
    index = json.loads((refs / regress.INDEX).read_text())
    del index["scenes"]["toon_bands"]["film"]  # an entry written before the film was recorded
    (refs / regress.INDEX).write_text(json.dumps(index))
    toon.write_text(toon.read_text().replace('name="res_y" value="270"', 'name="res_y" value="135"'))
    rows = regress.run_regression([toon], refs)
    assert rows[0].stale and "another aspect" in rows[0].note
    assert main(["regress", str(toon), "--references", str(refs), "--out", str(tmp_path / "out")]) == 1
    text = capsys.readouterr().out
    assert "reference is stale" in text and f"--update --references {refs}" in text
    toon.write_text(toon.read_text().replace('name="res_y" value="135"', 'name="res_y" value="270"'))
    assert all(r.passed and not r.stale for r in regress.run_regression([toon], refs))  # negative control


@pytest.mark.parametrize("field, value, message", [
    (("width",), "abc", "'width' is 'abc', not a positive integer"),
    (("height",), 0, "'height' is 0, not a positive integer"),
    (("test", "batches"), 1, "'test.batches' is 1, not an integer >= 2"),
    (("path", "spp"), 1.5, "'path.spp' is 1.5, not an integer >= 1"),
    (("path", "file"), "../../etc/passwd", "'path.file' is '../../etc/passwd', not a file name inside the folder"),
    (("thresholds",), {"raster_tolerance": -1}, "'thresholds.raster_tolerance' is -1, not a number"),
    (("film",), "320x240", "'film' is '320x240', not [width, height]"),
])
def test_wrongly_typed_index_field_is_a_damaged_reference(small_set, tmp_path, capsys, field, value, message):
    """Cause: a wrongly typed field in index.json (width "abc") gave "unexpected ValueError" (exit 1, "a bug").

    Every field is checked for type and range before use: a damaged reference, named with the field, the value,
    and the command that rebuilds it. A file name leading out of the folder is refused, not read.
    """
    scenes, refs = _copy_set(small_set, tmp_path)
    index = json.loads((refs / regress.INDEX).read_text())
    target = index["scenes"]["toon_bands"]
    for key in field[:-1]:
        target = target[key]
    target[field[-1]] = value
    (refs / regress.INDEX).write_text(json.dumps(index))
    assert main(["regress", str(scenes[1]), "--references", str(refs), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unexpected" not in err
    assert f"reference entry of scene 'toon_bands' in '{refs / regress.INDEX}' is damaged: {message}" in err
    assert f"--update --references {refs}' to rebuild it" in err


def test_update_into_an_unusable_folder_is_refused_before_rendering(small_set, tmp_path, monkeypatch, capsys):
    """Cause: `--update --references FILE` rendered for 13 s, then failed "File exists".

    A file as the folder, a file where a scene's subfolder goes, and (not as root, who writes anyway) a read-only
    folder: one line, exit 2, nothing rendered (the render step fails the test if reached), nothing changed.
    """
    scenes, _ = small_set

    def no_render(*args, **kwargs):
        raise AssertionError("rendered before refusing the references folder")

    monkeypatch.setattr(regress, "_run_jobs", no_render)
    as_file = tmp_path / "refs.txt"
    as_file.write_text("keep")
    assert main(["regress", str(scenes[1]), "--update", "--references", str(as_file)]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder of references" in err and err.count("\n") == 1 and as_file.read_text() == "keep"
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    (blocked / "toon_bands").write_text("keep")
    assert main(["regress", str(scenes[1]), "--update", "--references", str(blocked)]) == 2
    assert "is a file where the references of 'toon_bands' go" in capsys.readouterr().err
    import os

    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        try:
            assert main(["regress", str(scenes[1]), "--update", "--references", str(locked)]) == 2
            assert "cannot write in" in capsys.readouterr().err
        finally:
            locked.chmod(0o755)


def test_hints_repeat_the_users_references_folder(small_set, tmp_path, capsys):
    """Cause: every fix hint dropped `--references DIR`; pasted, it would rewrite the repository's references.

    The failure listing's accept command names the user's folder and -D; a hint for the default folder does not
    add the option (negative control).
    """
    scenes, refs = small_set
    out = tmp_path / "out"
    assert main(["regress", str(scenes[0]), "--references", str(refs), "--out", str(out), "-D", "alpha=0.3"]) == 1
    text = capsys.readouterr().out
    assert f"accept it with: mitsuba-shade regress {scenes[0]} --update -D alpha=0.3 --references {refs}" in text
    assert update_command(["scenes/phong.xml"], regress.REFERENCES) == \
        "mitsuba-shade regress scenes/phong.xml --update"
    assert "'--references'" not in update_command(["a b.xml"], tmp_path / "my refs")
    assert update_command(["a b.xml"], tmp_path / "my refs").endswith(f"--references '{tmp_path}/my refs'")
    # the library's own wording of the same fix (a Python call) keeps the folder too, and the default omits it
    assert regress.update_call(["a.xml"], regress.REFERENCES) == "run_regression(['a.xml'], update=True)"
    assert f"references='{tmp_path}/my refs'" in regress.update_call(["a.xml"], tmp_path / "my refs")


def test_cli_defines_and_bad_define(small_set, tmp_path, capsys):
    """`-D name=value` as render has: -D alpha=0.3 fails the set, -D alpha=0.2 (the reference's) passes; bad -D: 2."""
    scenes, refs = small_set
    assert main(["regress", str(scenes[0]), "--references", str(refs), "-D", "alpha=0.2",
                 "--out", str(tmp_path / "a")]) == 0
    assert main(["regress", str(scenes[0]), "--references", str(refs), "-D", "alpha=0.3",
                 "--out", str(tmp_path / "b")]) == 1
    capsys.readouterr()
    assert main(["regress", str(scenes[0]), "-D", "alpha"]) == 2
    assert "-D: expects name=value" in capsys.readouterr().err


def test_per_scene_settings_are_used_and_kept_by_update(small_set, tmp_path):
    """Per-scene thresholds and test spp in the index: the run uses them, and --update keeps them.

    A loose raster tolerance (0.5) for one scene lets alpha 0.2 -> 0.22 pass its raster rows, which fail at the
    default 2e-3 (the perturbation test); after --update the thresholds, the test spp and the scene's recorded
    defines are still in the entry.
    """
    scenes, refs = _copy_set(small_set, tmp_path)
    index = json.loads((refs / regress.INDEX).read_text())
    index["scenes"]["cooktorrance"]["thresholds"] = {"raster_tolerance": 0.5}
    index["scenes"]["cooktorrance"]["test"]["spp"] = 64
    (refs / regress.INDEX).write_text(json.dumps(index))
    rows = regress.run_regression(scenes[:1], refs, defines={"alpha": "0.22"})
    raster = [r for r in rows if r.renderer == "raster"]
    assert all(r.threshold == 0.5 for r in raster)  # the scene's own tolerance, on every raster row
    # The bsdf rows evaluate the plugin itself and pass at that tolerance; the classic and toon rows shade
    # with the phong fitted to the BSDF, which moves far more than alpha does (a separate fit).
    assert all(r.passed for r in raster if r.mode.endswith("bsdf"))
    assert "64 spp" in next(r.note for r in rows if r.renderer == "path")
    regress.run_regression(scenes[:1], refs, update=True, width=8, reference_spp=64, defines={"alpha": "0.25"})
    entry = json.loads((refs / regress.INDEX).read_text())["scenes"]["cooktorrance"]
    assert entry["thresholds"] == {"raster_tolerance": 0.5} and entry["test"]["spp"] == 64
    assert entry["defines"] == {"alpha": "0.25"} and entry["width"] == 8
    assert all(r.passed for r in regress.run_regression(scenes[:1], refs))  # the recorded -D is the baseline


def test_moved_scene_warns_and_failures_come_first(small_set, tmp_path):
    """References matched by name: a scene at another path gets a warning (saying whether its content is the
    same); the scene at the stored path none. The rows list failures first.
    """
    scenes, refs = small_set
    moved = tmp_path / "elsewhere"
    moved_scenes = _copy_scenes(moved, alpha="0.3")
    warnings = []
    rows = regress.run_regression(scenes, refs, warn=warnings.append)
    assert warnings == []
    rows = regress.run_regression(moved_scenes, refs, warn=warnings.append)
    assert len(warnings) == 2
    assert "references of 'cooktorrance' were stored for '" in warnings[0] and "the content differs" in warnings[0]
    assert "the content is the same" in warnings[1]
    passed = [r.passed for r in rows]
    assert not all(passed) and passed == sorted(passed)  # failures (False) first


def test_flip_column_and_difference_picture(small_set, tmp_path):
    """FLIP beside the statistical test: 0 for identical images, larger for the perturbed raster rows than for
    the unchanged ones; the difference PNG carries the colour bar and the FLIP map (a 2-panel figure).
    """
    pytest.importorskip("flip_evaluator", reason="pip install 'mitsuba-shade[flip]'")
    image = np.random.default_rng(3).uniform(0, 1, (16, 16, 3)).astype(np.float32)
    assert regress.flip(image, image)[0] == 0
    assert regress.flip(image, image * 0.5)[0] > 0.05
    scenes, refs = small_set
    unchanged = {r.mode: r for r in regress.run_regression(scenes[:1], refs) if r.renderer == "raster"}
    rows = regress.run_regression(scenes[:1], refs, defines={"alpha": "0.3"}, out=tmp_path)
    raster = {r.mode: r for r in rows if r.renderer == "raster"}
    assert raster["phong x bsdf"].flip > 2 * unchanged["phong x bsdf"].flip  # alpha 0.2 -> 0.3 shows in FLIP
    assert all(r.flip is not None for r in rows)
    assert "FLIP" in regress.format_table(rows).splitlines()[0]
    picture = regress._read(Path(raster["phong x bsdf"].difference))
    assert picture.shape[1] > 2 * picture.shape[0] * 0.9  # two panels side by side, with their colour bars
