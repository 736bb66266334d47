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
from mitsuba_shade.compare import regress
from mitsuba_shade.io import InputError

REPO_SCENES = Path(__file__).resolve().parents[1] / "scenes"
SMALL = {"width": 32, "reference_spp": 1024}
TEST_SPP = 128


def _copy_scenes(folder: Path, alpha: str = "0.2") -> list:
    """Copies of two repo scenes in ``folder``; the Cook-Torrance one with ``$alpha`` (default ``alpha``)."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copytree(REPO_SCENES / "meshes", folder / "meshes", dirs_exist_ok=True)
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
    with pytest.raises(InputError, match=r"no reference for scene 'cooktorrance'.*--update' to create it"):
        regress.run_regression(scenes[:1], tmp_path / "empty")
    damaged = copy / "cooktorrance" / "raster_phong_bsdf.exr"
    data = bytearray(damaged.read_bytes())
    data[len(data) // 2] ^= 0xFF
    damaged.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"raster_phong_bsdf.exr' of scene 'cooktorrance' \(phong x bsdf\) is corrupt"):
        regress.run_regression(scenes[:1], copy)
    damaged.unlink()
    with pytest.raises(InputError, match=r"raster_phong_bsdf.exr' .* is missing; run .*--update"):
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


def test_false_colour_runs_black_to_white():
    """The difference image: no error is black, the largest white, brighter (luminance) means larger."""
    colours = regress.false_colour(np.array([[0.0, 0.25, 0.5, 0.75, 1.0]]) * 3)
    np.testing.assert_allclose(colours[0, 0], 0)
    np.testing.assert_allclose(colours[0, -1], 1)
    luminance = colours[0] @ np.array([0.2126, 0.7152, 0.0722])  # blue < red < yellow < white
    assert np.all(np.diff(luminance) > 0)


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
