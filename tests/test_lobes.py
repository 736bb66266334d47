"""BRDF lobe comparisons (`mitsuba-shade lobes`, `compare.lobes`): views, metric, CSV, demo, bad input."""

import json
import shutil
from pathlib import Path

import matplotlib.image
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade import demo, io
from mitsuba_shade.cli import main
from mitsuba_shade.compare import bsdf_checks as bc
from mitsuba_shade.compare import lobes

ROOT = Path(__file__).resolve().parents[1]


def test_parse_bsdf_spec():
    assert lobes.parse_bsdf_spec("phong:exponent=30,lobe=mirror,sample_visible=false,bands=4") == {
        "type": "phong", "exponent": 30.0, "lobe": "mirror", "sample_visible": False, "bands": 4}
    assert lobes.parse_bsdf_spec("diffuse") == {"type": "diffuse"}
    for bad in ["", ":alpha=1", "phong:exponent", "phong:exponent="]:
        with pytest.raises(io.InputError):
            lobes.parse_bsdf_spec(bad)


def test_curves_follow_the_formulas():
    bsdfs = {"lambert": mi.load_dict({"type": "phong", "specular_reflectance": 0.0, "diffuse_reflectance": 0.5}),
             "mirror": mi.load_dict({"type": "phong", "lobe": "mirror", "exponent": 10.0,
                                     "diffuse_reflectance": 0.0, "specular_reflectance": 1.0})}
    theta_o, curves = lobes.lobe_curves(bsdfs, [0, 40], samples=181)
    expected = 0.5 / np.pi * np.cos(np.radians(theta_o))
    assert np.allclose(curves["lambert"][0], expected, atol=1e-6)
    # The mirror lobe's f peaks at the mirror direction, theta_o = +theta_i; its
    # f cos peaks a little closer to the normal.
    inside = np.abs(theta_o) < 89
    f = curves["mirror"][1][inside] / np.cos(np.radians(theta_o[inside]))
    assert theta_o[inside][np.argmax(f)] == pytest.approx(40, abs=1.0)
    assert 30 < theta_o[np.argmax(curves["mirror"][1])] < 40
    assert np.allclose(curves["mirror"][0], curves["mirror"][0][::-1], atol=1e-5)  # symmetric at normal incidence


# --- the metric ---------------------------------------------------------------

def test_quadrature_integrates_the_hemisphere_exactly():
    """Catches wrong Gauss-Legendre mapping to [0, 1] or phi weights: sum w = 2 pi, sum w mu = pi, sum w mu^2 = 2pi/3."""
    wo, mu, weight = lobes.hemisphere_quadrature()
    assert np.allclose(np.linalg.norm(wo, axis=1), 1) and (wo[:, 2] > 0).all()
    assert weight.sum() == pytest.approx(2 * np.pi, rel=1e-12)
    assert np.sum(weight * mu) == pytest.approx(np.pi, rel=1e-12)
    assert np.sum(weight * mu ** 2) == pytest.approx(2 * np.pi / 3, rel=1e-12)
    assert np.sum(weight * wo[:, 0] ** 2) == pytest.approx(2 * np.pi / 3, rel=1e-12)


def test_relative_l2_has_the_hand_computed_values():
    """f = c f_ref gives |c - 1| exactly; the same BSDF in two guises gives 0.

    Catches a metric normalised by the wrong BSDF (0.5 instead of 1 for the
    first pair), a missing square root (3 instead of 2 for the third), or a
    cos weight applied twice (it cancels only for a constant ratio, so the
    phong/diffuse pair would still be 0: the V-cavity control checks shape).
    """
    angles = (0, 45, 80)
    half, quarter = (mi.load_dict({"type": "diffuse", "reflectance": r}) for r in (0.5, 0.25))
    assert all(v == pytest.approx(1.0, abs=1e-6) for v in lobes.relative_l2(half, quarter, angles).values())
    assert all(v == pytest.approx(0.5, abs=1e-6) for v in lobes.relative_l2(quarter, half, angles).values())
    tripled = mi.load_dict({"type": "diffuse", "reflectance": 0.75})
    assert all(v == pytest.approx(2.0, abs=1e-6) for v in lobes.relative_l2(tripled, quarter, angles).values())
    phong = mi.load_dict({"type": "phong", "specular_reflectance": 0.0, "diffuse_reflectance": 0.5})
    assert max(lobes.relative_l2(phong, half, angles).values()) < 1e-6


def test_relative_l2_of_cooktorrance_and_roughconductor():
    """Identical models give ~0 (float noise); V-cavity shadowing differs, most at grazing incidence."""
    params = {"distribution": "ggx", "alpha": 0.2, "material": "Cu"}
    reference = mi.load_dict({"type": "roughconductor", **params})
    smith = mi.load_dict({"type": "cooktorrance", **params})
    vcavity = mi.load_dict({"type": "cooktorrance", "shadowing": "vcavity", **params})
    angles = (0, 30, 60, 80)
    assert max(lobes.relative_l2(smith, reference, angles).values()) < 1e-5
    difference = lobes.relative_l2(vcavity, reference, angles)
    assert difference[0] > 1e-3 and difference[80] > 10 * difference[0]  # negative control: a real difference


# --- the slice ----------------------------------------------------------------

def test_rusinkiewicz_directions_have_their_angles():
    """Catches a rotation by -theta_h or a swapped theta_h/theta_d: h = (wi + wo)/|.| has polar angle theta_h
    and angle theta_d to wi; at phi_d = 90 degrees wi - wo is perpendicular to the plane of n and h."""
    th, td = np.meshgrid(np.radians([5, 30, 60]), np.radians([10, 45, 80]))
    wi, wo = lobes.rusinkiewicz_directions(th, td)
    h = wi + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    assert np.allclose(np.arccos(h[..., 2]), th)
    assert np.allclose(np.arccos(np.sum(wi * h, axis=-1)), td)
    assert np.allclose((wi - wo)[..., [0, 2]], 0, atol=1e-12)
    assert np.allclose(np.linalg.norm(wo, axis=-1), 1)


def test_slice_of_a_blinn_lobe_is_constant_along_theta_d():
    """The Blinn lobe depends on n.h only: each column (fixed theta_h) of the slice is one value,
    rho_s N (cos theta_h)^n. Catches transposed image axes (rows would then be constant) and a slice of
    f cos instead of f. Control: roughplastic's Fresnel term varies along theta_d."""
    n = 30.0
    blinn = mi.load_dict({"type": "phong", "exponent": n, "diffuse_reflectance": 0.0, "specular_reflectance": 0.5})
    theta_h, theta_d, image = lobes.slice_image(blinn, res=30)
    columns = [np.isfinite(image[:, i]) for i in range(len(theta_h))]
    norm = (n + 2) * (n + 4) / (8 * np.pi * (2 ** (-n / 2) + n))
    for i, defined in enumerate(columns):
        values = image[defined, i]
        assert len(values) >= 2
        assert np.allclose(values, 0.5 * norm * np.cos(np.radians(theta_h[i])) ** n, rtol=2e-4, atol=1e-7)
    # At phi_d = 90 degrees cos theta_i = cos theta_o = cos theta_h cos theta_d > 0: every cell is defined.
    assert np.isfinite(image).all()
    plastic = lobes.slice_image(mi.load_dict({"type": "roughplastic", "alpha": 0.25, "diffuse_reflectance": 0.0}),
                                res=30)[2]
    assert np.nanmax(plastic[:, 0]) > 2 * np.nanmin(plastic[:, 0])


def test_lobe_surface_puts_the_mirror_lobe_opposite_wi():
    """The 3D view's grid: phi_o = 0 on the side of wi (drawn at +x), the mirror lobe around phi_o = 180 degrees.
    Catches a flipped azimuth (the lobe drawn on the side of the light) or theta/phi swapped in the grid."""
    mirror = mi.load_dict({"type": "phong", "lobe": "mirror", "exponent": 50.0, "diffuse_reflectance": 0.0,
                           "specular_reflectance": 1.0})
    theta_o, phi_o, surface = lobes.lobe_surface(mirror, 45.0, res=(46, 73))
    i, k = np.unravel_index(np.argmax(surface), surface.shape)
    assert phi_o[k] == pytest.approx(180.0, abs=5.0) and 35 <= theta_o[i] <= 45
    assert surface[:, 0].max() < 1e-3 * surface.max()  # nothing on the side of wi
    theta, curves = lobes.lobe_curves({"m": mirror}, [45.0], samples=181)
    assert surface.max() == pytest.approx(curves["m"].max(), rel=0.05)  # the same lobe as the polar view


# --- albedo and sphere ---------------------------------------------------------

def test_albedo_view_agrees_with_sampled_albedo():
    """The quadrature albedo against bsdf_checks.directional_albedo (BSDF sampling, another method).
    Catches wrong quadrature weights or a missing cos in the albedo curve."""
    bsdf = mi.load_dict({"type": "roughplastic", "alpha": 0.25, "diffuse_reflectance": 0.3})
    angles = [0.0, 45.0, 75.0]
    curve = lobes.albedo_curve(bsdf, angles)
    for theta, value in zip(angles, curve):
        sampled, error = bc.directional_albedo(bsdf, np.radians(theta), n=200_000)
        assert value == pytest.approx(sampled.mean(), abs=5 * error.mean() + 2e-3)


def test_sphere_view_shows_the_lambert_radiance():
    """Irradiance pi: a diffuse sphere's brightest point, the normal facing the light, shows radiance rho.
    Catches a wrong light direction (the peak would fall on the hidden side) or irradiance scale."""
    image = lobes.sphere_image(mi.load_dict({"type": "diffuse", "reflectance": 0.5}), res=64,
                               environment="none")  # the light alone (the environment adds its own)
    assert image.shape == (64, 64, 3) and np.isfinite(image).all()
    assert image.max() == pytest.approx(0.5, rel=0.03)
    assert np.isclose(image[0, 0], lobes.SPHERE_BACKGROUND).all()  # the corner: background
    brightest = np.unravel_index(np.argmax(image.mean(axis=2)), image.shape[:2])
    assert brightest[0] < 32 < brightest[1]  # lit from the upper right


# --- figures and CSV -------------------------------------------------------------

def _coloured_fraction(path):
    """Fraction of pixels with colour (channel spread > 0.15): curves, surfaces, colour maps; not text, axes, grids."""
    image = matplotlib.image.imread(path)[..., :3]
    return float(np.mean(np.ptp(image, axis=-1) > 0.15))


PAIR = {"phong:exponent=30": {"type": "phong", "exponent": 30.0},
        "roughplastic:alpha=0.25": {"type": "roughplastic", "alpha": 0.25}}


@pytest.mark.parametrize("view", lobes.VIEWS)
def test_every_view_draws_a_figure(view, tmp_path):
    """Each view alone: a PNG with drawn content (curves, surfaces, images), finite numbers behind it.
    Catches a view whose panel stays empty (axes and titles only: the negative control below, a polar
    view whose only curve is zero, has 0.0002 of its pixels coloured; the views measured 0.004 to 0.01)."""
    bsdfs = {label: mi.load_dict(spec) for label, spec in PAIR.items()}
    result = lobes.compare(bsdfs, tmp_path / f"{view}.png", views=[view], theta_i_deg=(0, 60))
    assert result.figure.read_bytes()[:4] == b"\x89PNG"
    arrays = [np.asarray(v) for d in result.data[view].values() if isinstance(d, dict) for v in d.values()]
    assert arrays and all(np.isfinite(a[~np.isnan(a)]).all() and np.nanmax(a) > 0 for a in arrays)
    assert _coloured_fraction(result.figure) > 0.002, view
    metrics = json.loads(result.metrics_json.read_text())
    assert set(metrics["metrics"]) == {"roughplastic:alpha=0.25 vs phong:exponent=30"}


def test_a_figure_with_nothing_drawn_has_no_colour(tmp_path):
    """The negative control of the non-blank check above: axes, ticks, titles and a legend, a zero curve."""
    path = tmp_path / "zero.png"
    lobes.plot({"polar": {"theta_i_deg": [0.0], "theta_o_deg": np.linspace(-90, 90, 5),
                          "curves": {"zero": np.zeros((1, 5))}}}, path)
    assert _coloured_fraction(path) < 0.001


def test_csv_holds_the_plotted_numbers(tmp_path):
    """Every view's arrays (the ones the figure is drawn from) and the metrics come back from the CSV.
    Catches a transposed slice (theta_h/theta_d swapped), shifted angles or a missing view."""
    bsdfs = {label: mi.load_dict(spec) for label, spec in PAIR.items()}
    result = lobes.compare(bsdfs, tmp_path / "l.png", views=lobes.VIEWS, theta_i_deg=(20, 60),
                           csv=tmp_path / "l.csv")
    rows = lobes.read_csv(result.csv)
    by_view = {}
    for row in rows:
        by_view.setdefault(row["view"], []).append(row)
    assert set(by_view) == set(lobes.VIEWS) | {"metric", "legend"}
    assert {r["bsdf"]: r["value"] for r in by_view["legend"]} == {"reference": "phong:exponent=30",
                                                                  "A": "roughplastic:alpha=0.25"}
    data, ref = result.data, "phong:exponent=30"
    polar = [r for r in by_view["polar"] if r["bsdf"] == "reference" and r["theta_i_deg"] == 60]
    assert np.allclose([r["u"] for r in polar], data["polar"]["theta_o_deg"])
    assert np.allclose([r["value"] for r in polar], data["polar"]["curves"][ref][1], rtol=1e-7, atol=1e-12)
    other = [r["value"] for r in by_view["polar"] if r["bsdf"] == "A" and r["theta_i_deg"] == 20]
    assert np.allclose(other, data["polar"]["curves"]["roughplastic:alpha=0.25"][0], rtol=1e-7, atol=1e-12)
    image = data["slice"]["images"][ref]
    cells = {(r["u"], r["v"]): r["value"] for r in by_view["slice"] if r["bsdf"] == "reference"}
    j, i = 3, 17  # row theta_d[3], column theta_h[17]
    key = (round(data["slice"]["theta_h_deg"][i], 6), round(data["slice"]["theta_d_deg"][j], 6))
    assert cells[next(k for k in cells if np.allclose(k, key))] == pytest.approx(image[j, i], rel=1e-7)
    surface = data["3d"]["surfaces"][ref]
    assert np.allclose([r["value"] for r in by_view["3d"] if r["bsdf"] == "reference"], surface.ravel(), rtol=1e-7,
                       atol=1e-12)
    albedo = [r["value"] for r in by_view["albedo"] if r["bsdf"] == "reference"]
    assert np.allclose(albedo, data["albedo"]["curves"][ref], rtol=1e-7)
    sphere = [r["value"] for r in by_view["sphere"] if r["bsdf"] == "reference"]
    assert np.allclose(sphere, data["sphere"]["images"][ref].mean(axis=2).ravel(), rtol=1e-6, atol=1e-9)
    metric = {r["theta_i_deg"]: r["value"] for r in by_view["metric"]}
    assert metric == pytest.approx(next(iter(result.metrics.values())), rel=1e-7)


def test_an_undefined_metric_is_null_in_valid_json_and_exit_1(tmp_path, capsys):
    """``roughconductor:specular_reflectance=0`` as the reference is 0 at every quadrature node: its relative
    L2 has no value (``alpha=0``, which Mitsuba takes, is refused by the declared range before any work).
    Before the fix the command printed ``nan``, wrote the bare word ``NaN`` into metrics.json (which a
    strict JSON parser refuses) and exited 0. Now: printed as undefined, ``null`` in the JSON, a blank
    cell in the CSV, a note, exit status 1. The control (a defined pair) stays a number and exits 0."""
    out, table = tmp_path / "l.png", tmp_path / "l.csv"
    args = ["lobes", "roughconductor:specular_reflectance=0", "diffuse", "--view", "polar", "--theta", "0,40",
            "-o", str(out)]
    assert main(args + ["--csv", str(table)]) == 1
    captured = capsys.readouterr()
    assert "nan" not in captured.out.lower() and "θi=0°: undefined, θi=40°: undefined" in captured.out
    assert "undefined at θi = 0°, 40°" in captured.err
    text = lobes.metrics_path(out).read_text()
    strict = json.loads(text, parse_constant=lambda word: pytest.fail(f"{word} in metrics.json"))
    assert strict["metrics"] == {"diffuse vs roughconductor:specular_reflectance=0": {"0.0": None, "40.0": None}}
    assert [r["value"] for r in lobes.read_csv(table) if r["view"] == "metric"] == [None, None]
    control = tmp_path / "c.png"
    assert main(["lobes", "roughconductor:alpha=0.3", "diffuse", "--view", "polar", "--theta", "40",
                 "-o", str(control)]) == 0
    values = json.loads(lobes.metrics_path(control).read_text())["metrics"]["diffuse vs roughconductor:alpha=0.3"]
    assert 0 < values["40.0"] < 10


# --- spec files and the command line ------------------------------------------------

def test_xml_and_json_spec_files_load_the_same_bsdf(tmp_path, capsys):
    """An XML snippet, a JSON dict and a TYPE:name=value spec of one BSDF: metric 0 between them, and the
    labels name the parameters. Catches a file whose parameters are dropped (it would load phong's defaults)."""
    xml = tmp_path / "phong.xml"
    xml.write_text('<bsdf type="phong"><float name="exponent" value="80"/>'
                   '<float name="specular_reflectance" value="0.3"/></bsdf>')
    spec = tmp_path / "phong.json"
    spec.write_text(json.dumps({"type": "phong", "exponent": 80, "specular_reflectance": 0.3}))
    sources = [lobes.read_bsdf_argument(str(p)) for p in (xml, spec)]
    assert "exponent=80" in sources[0].label and "exponent=80" in sources[1].label
    out = tmp_path / "l.png"
    assert main(["lobes", "phong:exponent=80,specular_reflectance=0.3", str(xml), str(spec), "phong",
                 "-o", str(out), "--view", "polar", "--theta", "0,60"]) == 0
    metrics = json.loads(lobes.metrics_path(out).read_text())["metrics"]
    values = list(metrics.values())
    assert max(values[0].values()) < 1e-6 and max(values[1].values()) < 1e-6
    assert min(values[2].values()) > 0.1  # control: phong's default exponent 30 is another lobe
    printed = capsys.readouterr().out
    assert "relative L2" in printed and str(out) in printed


def _bad_input_cases(tmp):
    (tmp / "corrupt.xml").write_text('<bsdf type="phong"><float name="exponent" value="30"></bsdf>')
    (tmp / "corrupt.json").write_text('{"type": "phong", "exponent": }')
    (tmp / "list.json").write_text('[1, 2]')
    (tmp / "scene.xml").write_text('<scene version="3.0.0"/>')
    (tmp / "exists.png").write_bytes(b"keep")
    (tmp / "exists.csv").write_text("keep")
    out = ["-o", str(tmp / "new.png")]
    return [
        (["lobes", "nosuchbsdf"] + out, "could not load BSDF 'nosuchbsdf'"),
        (["lobes", "phong:exponent"] + out, "'exponent' is not name=value"),
        (["lobes", "phong:exponent=-1"] + out, "exponent"),
        (["lobes", "phong:nosuchparameter=1"] + out, "nosuchparameter"),
        (["lobes", "phong", "--view", "polar,radar"] + out, "unknown view 'radar'; choose from polar, 3d"),
        (["lobes", str(tmp / "missing.json")] + out, "does not exist"),
        (["lobes", str(tmp / "corrupt.xml")] + out, "is not valid XML"),
        (["lobes", str(tmp / "corrupt.json")] + out, "is not valid JSON"),
        (["lobes", str(tmp / "list.json")] + out, "must hold a JSON object"),
        (["lobes", str(tmp / "scene.xml")] + out, "expected <bsdf"),
        (["lobes", "phong", "--theta", "0,95"] + out, "[0, 90)"),
        (["lobes", "phong", "--theta", "a"] + out, "comma-separated"),
        (["lobes", "phong", "-o", str(tmp / "exists.png")], "exists; pass --force"),
        (["lobes", "phong", "--csv", str(tmp / "exists.csv")] + out, "exists; pass --force"),
        (["lobes", "phong", "--csv", str(tmp / "x.txt")] + out, "must end in one of .csv"),
        (["lobes", "phong", "-o", "/sys/lobes.png"], "cannot write in '/sys'"),
        (["lobes", "phong", "--variant", "scalar_rgb"] + out, "--view sphere rasterizes with Dr.Jit"),
        (["lobes", "phong", "--view", "polar", "--variant", "nosuch"] + out, "--variant 'nosuch' is not a variant"),
    ]


def test_cli_bad_input(tmp_path, capsys):
    """One line `mitsuba-shade: error: ...`, exit 2, no new output, existing files untouched."""
    for args, message in _bad_input_cases(tmp_path):
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("mitsuba-shade: error: ") and err.count("\n") == 1, err
        assert message in err, (args, err)
        assert not (tmp_path / "new.png").exists() and not lobes.metrics_path(tmp_path / "new.png").exists()
        assert (tmp_path / "exists.png").read_bytes() == b"keep" and (tmp_path / "exists.csv").read_text() == "keep"


def test_cli_refuses_to_overwrite_and_force_replaces(tmp_path, capsys):
    out = tmp_path / "lobes.png"
    args = ["lobes", "phong:exponent=30", "-o", str(out), "--theta", "45", "--view", "polar", "--log"]
    assert main(args) == 0
    before = out.read_bytes()
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before
    assert main(args + ["--force"]) == 0


# --- the demo's comparisons ---------------------------------------------------------

def _scene_copy(tmp_path):
    folder = tmp_path / "scenes"
    shutil.copytree(ROOT / "scenes", folder)
    return folder


def test_demo_materials_come_from_the_scene_files(tmp_path):
    """Change the roughconductor's alpha in a copy of its scene: cooktorrance vs roughconductor, identical
    before, now differs; the labels show the scene's values. Catches materials written as constants."""
    folder = _scene_copy(tmp_path)
    materials = {name: bsdfs for name, _, bsdfs in demo.demo_comparison_materials(folder)}
    assert set(materials) == {"phong_vs_roughplastic", "cooktorrance_vs_roughconductor", "toon_vs_diffuse"}
    ct = materials["cooktorrance_vs_roughconductor"]
    labels = list(ct)
    assert "alpha=0.2" in labels[0] and "shadowing=vcavity" in labels[2]
    assert max(lobes.relative_l2(ct[labels[1]], ct[labels[0]], (0, 60)).values()) < 1e-5
    phong = list(materials["phong_vs_roughplastic"])
    assert "lobe=blinn" in phong[1] and "lobe=mirror" in phong[2] and "exponent=30" in phong[2]
    toon = list(materials["toon_vs_diffuse"])
    # the sphere's, not the floor's; named by its XML type (diffuse), not Mitsuba's class (SmoothDiffuse)
    assert "diffuse: diffuse(reflectance=(0.2, 0.45, 0.8))" in toon[0] and "smoothdiffuse" not in toon[0]

    path = folder / "cooktorrance_vs_roughconductor.xml"
    text = path.read_text()
    start = text.index('<bsdf type="roughconductor">')
    changed = text[:start] + text[start:].replace('value="0.2"', 'value="0.3"', 1)
    path.write_text(changed)
    ct = dict(demo.demo_comparison_materials(folder)[1][2])
    labels = list(ct)
    assert "alpha=0.3" in labels[0]
    assert min(lobes.relative_l2(ct[labels[1]], ct[labels[0]], (0, 60)).values()) > 0.05


def test_demo_names_a_missing_material(tmp_path):
    folder = _scene_copy(tmp_path)
    path = folder / "cooktorrance_vs_roughconductor.xml"
    path.write_text(path.read_text().replace('<string name="shadowing" value="vcavity"/>', ""))
    with pytest.raises(io.InputError, match="no shape with a cooktorrance, shadowing=vcavity BSDF"):
        demo.demo_comparison_materials(folder)
    with pytest.raises(io.InputError, match="exists; pass force=True"):  # the library's words; the CLI says --force
        out = tmp_path / "out"
        out.mkdir()
        (out / "lobes_toon_vs_diffuse.csv").write_text("keep")
        demo.demo_comparisons(ROOT / "scenes", out)
    assert not (out / "lobes_phong_vs_roughplastic.png").exists()  # refused before writing anything


def test_demo_refuses_a_scene_without_a_compared_material_before_rendering(tmp_path, capsys):
    """The demo checks the lobe comparisons' materials before its first render: no picture written."""
    folder = _scene_copy(tmp_path)
    path = folder / "toon_bands.xml"
    path.write_text(path.read_text().replace('<integer name="bands" value="3"/>', ""))
    out = tmp_path / "demo"
    assert main(["demo", "--scenes", str(folder), "-o", str(out), "--spp", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mitsuba-shade: error: ") and "toon, bands=3" in err and err.count("\n") == 1
    assert not out.exists() or not any(out.iterdir())


def _overlapping_tick_labels(fig):
    """Pairs of drawn tick labels (in one axes, or of different axes) whose boxes overlap.

    Axes switched off (the sphere images) draw no labels. 3D axes are left out: their labels are placed
    at draw time by the projection and ``get_window_extent`` does not report where they were drawn.
    """
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = []
    for ax in fig.axes:
        if not ax.axison or hasattr(ax, "zaxis"):
            continue
        for axis in (ax.xaxis, ax.yaxis):
            for label in axis.get_ticklabels():
                if label.get_visible() and label.get_text():
                    boxes.append((label.get_text(), label.get_window_extent(renderer)))
    return [(a, b) for i, (a, box_a) in enumerate(boxes) for b, box_b in boxes[i + 1:] if box_a.overlaps(box_b)]


def test_no_tick_labels_overlap_in_any_view():
    """Catches crowded or colliding tick labels, as the radial labels of the old polar plot at theta_i = 60
    were. Control: the same check finds the overlaps of an axis with 60 ticks."""
    import matplotlib.pyplot as plt

    bsdfs = {label: mi.load_dict(spec) for label, spec in PAIR.items()}
    bsdfs["cooktorrance"] = mi.load_dict({"type": "cooktorrance", "alpha": 0.3})
    data = lobes.compute_views(bsdfs, ("polar", "slice", "albedo"), (0, 30, 60, 80))  # the views with axes
    for log in (False, True):
        fig = lobes.figure(data if not log else {"polar": data["polar"], "metrics": data["metrics"]}, log=log)
        assert _overlapping_tick_labels(fig) == []
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.set_yticks(np.linspace(0, 1, 60))
    assert _overlapping_tick_labels(fig)
    plt.close(fig)


def test_command_views_match_the_library():
    """The command lists the views without importing the library (a light --help): the two lists must agree."""
    from mitsuba_shade.commands import lobes as command

    assert command.VIEW_NAMES == lobes.VIEWS


def test_describe_labels_a_textured_bsdf():
    """Bug caught: ``describe`` turned every traversed parameter into floats, and a texture's ``to_uv``
    transform raised TypeError; so ``fit`` (which labels its target) failed on any textured BSDF, and the
    rasterizer's fitted-phong fallback gave up on the demo's textured scenes."""
    import mitsuba as mi

    from mitsuba_shade.measure.lobes import describe

    bsdf = mi.load_dict({"type": "roughconductor", "alpha": {"type": "checkerboard", "color0": 0.1, "color1": 0.3}})
    assert describe(bsdf).startswith("roughconductor(")
