"""The teaching figures (``compare.figures``, ``mitsuba-shade figures``): produced, readable, and numerically right.

The figures are made once per module (about 5 s); the checks compare their
numbers with references computed independently of the rasterizer: the
analytic highlight peak, a ray-cast list of the faces a scanline crosses and
their Lambert values, and the closed form of the toon bands.
"""

import json
import sys

import numpy as np
import pytest

from mitsuba_shade import io
from mitsuba_shade.cli import main
from mitsuba_shade.compare import figures


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """The figures written by the command, once per module, with --force over a stale file already there.

    Returns (folder, list of Figure read back from figures.json).
    """
    out = tmp_path_factory.mktemp("figures")
    (out / "mach_bands.png").write_text("stale")
    assert main(["figures", "-o", str(out), "--force"]) == 0  # --force passed through, else exit 2
    index = json.loads((out / figures.INDEX_FILE).read_text())
    return out, [figures.Figure(out / e["path"], e["title"], e["caption"], e["numbers"]) for e in index]


def test_every_figure_is_written_decodes_and_is_not_blank(made):
    """Catches: a figure silently skipped or left stale, an empty canvas, a caption or numbers lost from figures.json."""
    out, made_figures = made
    assert [f.path.name for f in made_figures] == list(figures.FIGURE_FILES)
    for figure in made_figures:
        image = io.read_image(figure.path)  # also: the stale text file was replaced by a real PNG
        assert image.shape[0] > 200 and image.shape[1] > 300
        assert image.std() > 0.05  # drawn on, not a uniform canvas
        assert figure.title and len(figure.caption) > 80 and figure.numbers


def test_highlight_peak_phong_meets_the_analytic_peak_gouraud_misses_it_at_low_subdivision(made):
    """Phong interpolates the normal, so its brightest pixel reaches the analytic peak ks I = 1 at every
    subdivision; Gouraud only interpolates vertex colours, so a highlight narrower than the vertex spacing
    and placed between vertices is missed (below 0.1 up to subdivision 2: a margin of 0.9) and found only as
    the mesh gets fine. Catches: Gouraud evaluating per pixel (it would equal Phong), Phong interpolating
    colours (it would miss too), a wrong exponent or light (the analytic peak would be missed)."""
    numbers = next(f for f in made[1] if f.path.name == "gouraud_highlight.png").numbers
    analytic = numbers["analytic"]
    assert analytic == 1.0
    assert numbers["subdivisions"] == [0, 1, 2, 3, 4, 5]
    assert min(numbers["phong"]) >= 0.98 * analytic
    assert max(numbers["gouraud"][:3]) <= 0.1 * analytic
    assert numbers["gouraud"][-1] >= 0.9 * analytic
    assert numbers["gouraud"][-1] > numbers["gouraud"][0]
    assert numbers["flat"][-1] >= 0.95 * analytic  # many facets: one faces the half vector closely
    assert numbers["flat"][0] <= 0.3 * analytic


def test_gouraud_finds_a_highlight_placed_on_a_vertex():
    """Negative control of the test above: the miss is caused by the highlight falling between vertices.
    On a vertex, Gouraud's peak is the vertex's own value, the analytic peak, at every subdivision."""
    peaks = figures.highlight_peaks(subdivisions=(0, 1), size=96, on_vertex=True)
    assert min(peaks["gouraud"]) >= 0.98
    assert min(peaks["phong"]) >= 0.98


def test_mach_profile_is_a_staircase_of_the_faces_it_crosses_with_lambert_values():
    """The flat profile is constant over each face the scanline crosses (faces found by ray casting, not by
    the rasterizer), changes only at face boundaries, and each value is kd I max(0, l.n_face) of that face.
    Catches: flat shading interpolating (not constant), using vertex normals or the wrong face (wrong value),
    a step counter merging or splitting steps. Negative control: Gouraud's profile is not a staircase."""
    data = figures.mach_profiles(size=120)
    covered = data["covered"]
    assert covered.sum() > 60
    from mitsuba_shade.raster import Material

    tilt = figures._rotation_between([0, 0, 1], [0.15, 0.2, 1.0])
    mesh = figures.icosphere(figures.MACH_SUBDIVISION, tilt)
    scene = figures._scene(mesh, Material(kd=0.8, ks=0.0), figures.MACH_LIGHT, 120)
    faces = figures._scanline_faces(scene, data["row"])
    light = figures.MACH_LIGHT / np.linalg.norm(figures.MACH_LIGHT)
    p = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    expected = 0.8 * np.maximum(0.0, normals @ light)
    flat = data["flat"]
    # Pixels next to a face boundary may see the neighbour (pixel centre vs. edge rounding): skip those.
    interior = [i for i in np.flatnonzero(covered)
                if 0 < i < len(faces) - 1 and faces[i - 1] == faces[i] == faces[i + 1]]
    assert len(interior) > 40
    np.testing.assert_allclose(flat[interior], expected[faces[interior]], atol=2e-3)
    runs = figures.steps(flat, covered)
    face_runs = 1 + int(np.count_nonzero(np.diff(faces[covered]) != 0))
    lit_distinct = len({round(float(v), 4) for v in expected[np.unique(faces[covered])]})
    assert lit_distinct - 1 <= len(runs) <= face_runs + 2  # one step per face, shadowed faces share the 0 step
    assert len(runs) >= 8
    assert len(figures.steps(data["gouraud"], covered)) > 3 * len(runs)  # control: interpolation is no staircase


def test_toon_curves_equal_the_closed_form_bands_at_sample_points(made):
    """The plotted Q(c) is floor(c N)/N clamped to [0, (N-1)/N] (checked away from the edges, where float32
    rounding decides), the ramped curve is linear across each edge and equal elsewhere, and the numbers
    state the (N-1)/N albedo. Catches: a band off by one, ramps centred off the edges, wrong levels."""
    curves = figures.toon_curves(samples=2001)
    c = curves["cos"]
    numbers = next(f for f in made[1] if f.path.name == "toon_bands.png").numbers
    for n in figures.TOON_BANDS:
        edges_distance = np.abs(c * n - np.round(c * n))
        away = edges_distance > 1e-3
        closed = np.clip(np.floor(c * n), 0, n - 1) / n
        np.testing.assert_allclose(curves[f"{n}"][away], closed[away], atol=1e-6)
        smooth = 0.5 / n
        far = edges_distance / n > smooth / 2 + 1e-4
        far &= c < 1 - 1e-3  # the top edge (c = 1) is no band edge: Q stays (N-1)/N there
        np.testing.assert_allclose(curves[f"{n} smooth"][far], closed[far], atol=1e-6)
        for k in range(1, n):  # at an edge the ramp is half-way up the step
            i = int(np.argmin(np.abs(c - k / n)))
            assert curves[f"{n} smooth"][i] == pytest.approx((k - 0.5) / n, abs=2e-3)
        assert numbers["levels"][str(n)] == pytest.approx([k / n for k in range(n)])
        assert numbers["albedo_factor"][str(n)] == pytest.approx((n - 1) / n)
        assert numbers["mean_gap_to_cos"][str(n)] == pytest.approx(1 / (2 * n), abs=2e-3)


def test_grid_has_nine_distinct_lit_panels():
    """Catches: a frequency or model ignored (two panels of a row or column identical), a black panel."""
    images = figures.grid_images(size=48)
    assert len(images) == 9
    for image in images.values():
        assert np.isfinite(image).all() and image.max() > 0.2
    keys = list(images)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            assert np.abs(images[a] - images[b]).max() > 0.02, (a, b)


# --- the command --------------------------------------------------------------

def test_command_refuses_to_overwrite_without_force_and_overwrites_with_it(made, capsys):
    """Catches: figures silently replaced; --force ignored."""
    out, _ = made
    before = {name: (out / name).stat().st_mtime_ns for name in figures.FIGURE_FILES}
    assert main(["figures", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mitsuba-shade: error: ") and err.count("\n") == 1 and "--force" in err
    assert {name: (out / name).stat().st_mtime_ns for name in figures.FIGURE_FILES} == before


@pytest.mark.parametrize("where, message", [
    ("{file}", "is a file; give a folder"),
    ("{file}/sub", "is not a folder (it is a file)"),
    ("/sys/figures", "cannot write in '/sys'"),
])
def test_command_bad_output_folder_is_one_line_exit_2_before_any_work(where, message, tmp_path, capsys,
                                                                      monkeypatch):
    """Catches: a traceback from matplotlib's savefig after the rendering, instead of a refusal up front."""
    regular = tmp_path / "regular.txt"
    regular.write_text("x")

    def forbidden(*args, **kwargs):
        raise AssertionError("rendered before the output was checked")

    monkeypatch.setattr(figures, "mach_band_figure", forbidden)
    monkeypatch.setitem(figures.FIGURE_MAKERS, "mach_bands.png", forbidden)
    assert main(["figures", "-o", where.format(file=regular)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mitsuba-shade: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert message in err


def test_missing_matplotlib_is_a_clear_error(tmp_path, monkeypatch, capsys):
    """Catches: a bare ModuleNotFoundError traceback where the plot extra is not installed."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    assert main(["figures", "-o", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert "matplotlib" in err and "mitsuba-shade[plot]" in err and err.count("\n") == 1
    assert not (tmp_path / "f").exists()


def test_chevreul_staircase_is_uniform_bands_of_increasing_grey():
    """The Mach-band figure's point: the staircase has no light or dark edge in its values. Each band is one
    value over all its pixels and rows, the bands increase, and the profile plotted under it is that row.
    Catches: a staircase drawn with a gradient or an edge overshoot (which would put the bands the eye sees
    into the picture), bands of unequal width. Negative control: the same staircase with a Mach-band-like
    overshoot of one pixel at an edge fails the uniform-band check."""
    image, values = figures.chevreul_staircase(bands=5, band_pixels=7, height=9)
    assert image.shape == (9, 35, 3)
    assert np.array_equal(image[:, :, 0], np.broadcast_to(values, (9, 35)))  # every row is the profile
    levels = values.reshape(5, 7)
    assert np.all(levels == levels[:, :1])  # uniform within a band
    assert np.all(np.diff(levels[:, 0]) > 0)  # increasing grey
    assert np.count_nonzero(np.diff(values)) == 4  # changes only at the four band edges
    banded = values.copy()
    banded[7] += 0.05  # a light edge on the second band
    assert not np.all(banded.reshape(5, 7) == banded.reshape(5, 7)[:, :1])


def test_mach_figure_records_the_sphere_and_the_staircase(made):
    """Catches the figure losing its panels' facts: the sphere's subdivision and triangle count, the
    Chevreul levels, and the highlight figure's triangle counts (its x labels)."""
    numbers = {f.path.name: f.numbers for f in made[1]}
    assert numbers["mach_bands.png"]["triangles"] == 320
    assert len(numbers["mach_bands.png"]["chevreul_levels"]) == figures.CHEVREUL_BANDS
    assert numbers["gouraud_highlight.png"]["triangles"] == [20 * 4 ** s for s in range(6)]
