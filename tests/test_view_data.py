"""Server-side tests of ``mitsuba-shade view``: the view data, the checks of page values, the file rule,
the warm kernels, and the Bokeh page driven from Python (no browser: tests/test_view_browser.py has those).
"""

from __future__ import annotations

import math
import os
import re
import time

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade.compare import lobes
from mitsuba_shade.io import InputError
from mitsuba_shade.view import data, params, state


def viewer(*specs, files=None) -> state.Viewer:
    return state.Viewer([lobes.read_bsdf_argument(s) for s in specs], files)


# ---------------------------------------------------------------------------
# the view data against references


@pytest.mark.parametrize("phi_i", [0.0, 70.0])
def test_polar_data_is_eval_at_those_directions(phi_i):
    """The in-plane curve equals Mitsuba's eval (f cos) at the directions it names, computed here apart
    in scalar_rgb one direction at a time. Catches: the mirror side on the wrong sign of theta_o, a
    missing or doubled cosine, the azimuth of wi or of the plane of incidence ignored."""
    spec = {"type": "cooktorrance", "alpha_u": 0.15, "alpha_v": 0.4}  # anisotropic: the azimuth matters
    theta_o, values = data.polar_data(mi.load_dict(spec), 35.0, phi_i)
    mi.set_variant("scalar_rgb")
    bsdf = mi.load_dict(spec)
    phi = math.radians(phi_i)
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    t_i = math.radians(35.0)
    si.wi = mi.Vector3f(math.sin(t_i) * math.cos(phi), math.sin(t_i) * math.sin(phi), math.cos(t_i))
    for k in range(0, len(theta_o), 24):
        t = math.radians(abs(theta_o[k]))
        azimuth = phi + math.pi if theta_o[k] >= 0 else phi  # theta_o > 0: the mirror side
        wo = mi.Vector3f(math.sin(t) * math.cos(azimuth), math.sin(t) * math.sin(azimuth), math.cos(t))
        expected = float(np.mean(np.array(bsdf.eval(mi.BSDFContext(), si, wo))))
        assert values[k] == pytest.approx(expected, rel=1e-4, abs=1e-7), theta_o[k]


def test_polar_data_of_diffuse_is_rho_over_pi_cos():
    """Analytic reference: diffuse f cos = rho/pi cos(theta_o), at every incident angle."""
    theta_o, values = data.polar_data(mi.load_dict({"type": "diffuse", "reflectance": 0.4}), 60.0)
    expected = 0.4 / math.pi * np.cos(np.radians(theta_o))
    assert np.allclose(values, expected, rtol=1e-5, atol=1e-7)


def test_polar_azimuth_rotates_the_plane():
    """phi_i = 90 of (alpha_u, alpha_v) is phi_i = 0 of the swapped roughnesses; the unswapped one differs
    (negative control: the anisotropy is visible at all)."""
    a = mi.load_dict({"type": "cooktorrance", "alpha_u": 0.1, "alpha_v": 0.4})
    b = mi.load_dict({"type": "cooktorrance", "alpha_u": 0.4, "alpha_v": 0.1})
    _, rotated = data.polar_data(a, 40.0, 90.0)
    _, swapped = data.polar_data(b, 40.0, 0.0)
    _, unrotated = data.polar_data(a, 40.0, 0.0)
    assert np.allclose(rotated, swapped, rtol=1e-4, atol=1e-6)
    assert not np.allclose(unrotated, swapped, rtol=1e-2)


def test_slice_image_equals_the_lobes_commands():
    """The page's slice is the lobes command's (same function, same grid). Catches a second slice
    implementation drifting from the figures (axes swapped, another phi_d)."""
    bsdf = mi.load_dict({"type": "phong", "exponent": 40.0})
    _, _, page = data.slice_data(bsdf)
    command = lobes.compute_views({"p": bsdf}, ["slice"], [30.0])["slice"]["images"]["p"]
    np.testing.assert_array_equal(page, command)


def test_albedo_and_metric_match_references():
    """Albedo: diffuse 0.5 is 0.5 at every angle (the quadrature's exactness). Metric: f = c f_ref gives
    |c - 1| (0.5 here); identical BSDFs give ~0; the page's metric agrees with the lobes command's
    finer quadrature to 1e-3. Catches a metric normalised by the wrong BSDF or squared twice."""
    half, quarter = (mi.load_dict({"type": "diffuse", "reflectance": r}) for r in (0.5, 0.25))
    _, albedo = data.albedo_data(half)
    assert np.allclose(albedo, 0.5, atol=1e-4)
    assert data.metric(quarter, half, 30.0) == pytest.approx(0.5, abs=1e-5)
    assert data.metric(half, half, 30.0) < 1e-5
    p, r = mi.load_dict({"type": "phong", "exponent": 30.0}), mi.load_dict({"type": "roughplastic", "alpha": 0.25})
    assert data.metric(p, r, 45.0) == pytest.approx(lobes.relative_l2(p, r, [45.0])[45.0], rel=1e-3)


def test_polar_xy_and_log_radius():
    """x = r sin, y = r cos; log: decades above the floor (0 at the floor). Catches x and y swapped."""
    x, y = data.polar_xy(np.array([0.0, 90.0, -90.0]), np.array([2.0, 3.0, 4.0]))
    assert np.allclose(x, [0, 3, -4], atol=1e-12) and np.allclose(y, [2, 0, 0], atol=1e-12)
    x, y = data.polar_xy(np.array([0.0, 0.0]), np.array([1e-2, 1e-6]), log=True, floor=1e-4)
    assert np.allclose(y, [2.0, 0.0])


def test_rgba_image_is_the_srgb_curve():
    """The table-driven encoding equals the sRGB curve rounded to 8 bits within one level, rows flipped
    (Bokeh draws the first row at the bottom), alpha opaque. Catches a linear (unencoded) image and an
    upside-down sphere."""
    from mitsuba_shade.compare import plotting

    rng = np.random.default_rng(3)
    linear = rng.random((5, 4, 3)).astype(np.float32) ** 3
    rgba = data.rgba_image(linear).view(np.uint8).reshape(5, 4, 4)
    expected = np.round(plotting.srgb(linear) * 255)
    assert np.abs(rgba[::-1, :, :3].astype(int) - expected).max() <= 1
    assert (rgba[..., 3] == 255).all()


def test_light_direction_and_dragging():
    """A click at the sphere's centre puts the light at the camera; at its right rim on the horizon to the
    right; the light then travels towards -z and -x. Catches a light pointing away from the scene."""
    assert data.light_from_point(0.0, 0.0)[1] == pytest.approx(90.0)
    azimuth, elevation = data.light_from_point(1.0, 0.0)
    assert (azimuth, elevation) == (pytest.approx(0.0), pytest.approx(0.0))
    assert np.allclose(data.light_direction(0.0, 90.0), [0, 0, -1], atol=1e-12)
    assert np.allclose(data.light_direction(0.0, 0.0), [-1, 0, 0], atol=1e-12)


def test_lit_sphere_follows_the_light():
    """Lit from the right the right half is brighter, from the left the left half; the image is the
    rasterizer's bsdf model (a diffuse sphere facing the light shows radiance rho: irradiance pi)."""
    v = viewer("diffuse:reflectance=0.8")
    v.set_environment("none")  # the light alone: the environment would add its own light everywhere
    v.set_light(0.0, 10.0)
    right = v.sphere(0)
    v.set_light(180.0, 10.0)
    left = v.sphere(0)
    half = right.shape[1] // 2
    assert right[:, half:].mean() > 3 * right[:, :half].mean()
    assert left[:, :half].mean() > 3 * left[:, half:].mean()
    v.set_light(0.0, 90.0)
    centre = v.sphere(0)[128, 128]
    assert np.allclose(centre, 0.8, rtol=0.02)


@pytest.mark.parametrize("spec", ["diffuse:reflectance=0.8", "phong:exponent=40"])
def test_rasterized_sphere_agrees_with_mitsubas_path_tracer(spec):
    """The lit sphere (rasterizer) and the path-traced one (Mitsuba, same camera, light and BSDF) agree to
    1.5% of the peak; the negative control, a light mirrored left-right for the path tracer, does
    not. Catches the light direction's convention or the camera differing between the two."""
    v = viewer(spec)
    direction = data.light_direction(30.0, 40.0)
    raster = data.LitSphere(v.slots[0].bsdf, 64).render(direction)
    inside = raster.mean(axis=2) > lobes.SPHERE_BACKGROUND + 1e-3  # lit pixels of the sphere

    def traced(d):
        sphere = data.TracedSphere(v.slots[0].bsdf, d, res=64, spp_per_pass=16)
        for _ in range(2):
            image = sphere.step()
        assert sphere.spp == 32
        return image

    same = np.abs(traced(direction) - raster)[inside].mean()
    mirrored = np.abs(traced(direction * [-1, 1, 1]) - raster)[inside].mean()
    peak = float(raster.max())
    assert same < 0.015 * peak, (same, peak)  # measured: 0.7% (diffuse), 0.3% (phong)
    assert mirrored > 5 * same


def _sphere_pixels(image, floor):
    return image[image.mean(axis=2) > floor]


def test_copper_sphere_reflects_the_environment():
    """The bug: with a directional light alone a copper sphere is a black ball with one white blob (a metal
    reflects nothing else). Under the default studio nearly every pixel of the disc is lit, and coloured like
    copper (red > blue); the negative control, environment none, leaves most of the disc black."""
    v = viewer("roughconductor:material=Cu,alpha=0.1")
    assert v.environment == data.DEFAULT_ENVIRONMENT == "studio"
    radius = data.sphere_radius_fraction() * data.SPHERE_RES / 2
    yy, xx = np.mgrid[0:data.SPHERE_RES, 0:data.SPHERE_RES] + 0.5 - data.SPHERE_RES / 2
    disc = np.hypot(xx, yy) < 0.95 * radius
    lit = v.sphere(0)[disc]
    v.set_environment("none")
    dark = v.sphere(0)[disc]
    assert (lit.mean(axis=1) > 0.005).mean() > 0.9  # even the reflected dark studio floor is ~0.015
    assert (dark.mean(axis=1) > 0.005).mean() < 0.3  # the highlight only
    assert lit[:, 0].mean() > 1.2 * lit[:, 2].mean()  # copper, not grey


@pytest.mark.parametrize("environment", ["studio", "sunsky"])
def test_environment_term_agrees_with_the_path_traced_sphere(environment):
    """The rasterized sphere plus its environment term and Mitsuba's path-traced sphere under the same light
    and environment agree (diffuse: one bounce is all there is); the negative control, the path tracer
    without the environment, does not. Catches an environment scaled or oriented differently in the two."""
    v = viewer("diffuse:reflectance=0.8")
    direction = data.light_direction(30.0, 40.0)
    raster = data.LitSphere(v.slots[0].bsdf, 64).render(direction, environment)
    inside = raster.mean(axis=2) > lobes.SPHERE_BACKGROUND + 1e-3

    def traced(env):
        sphere = data.TracedSphere(v.slots[0].bsdf, direction, res=64, spp_per_pass=32, environment=env)
        return sphere.step()

    def blocks(image):  # 8x8-pixel means of the blocks wholly on the sphere: the estimators' grain averages out
        tiles = image.reshape(8, 8, 8, 8, 3).mean(axis=(1, 3))
        return tiles[inside.reshape(8, 8, 8, 8).all(axis=(1, 3))]

    same = np.abs(blocks(traced(environment)) - blocks(raster)).mean()
    without = np.abs(blocks(traced("none")) - blocks(raster)).mean()
    assert same < 0.02 * float(raster.max()), same  # measured: 1.0% (studio), 1.2% (sunsky); without: 21%, 3.6%
    assert without > 2 * same


def test_environment_choice_is_validated():
    v = viewer("diffuse")
    with pytest.raises(InputError, match="not one of studio, sunsky, none"):
        v.set_environment("cave")
    assert v.environment == "studio"


def test_page_path_traced_sphere_refines_and_restarts():
    """The toggle starts the progressive path-traced sphere: each pass adds samples and changes the image;
    a parameter change starts it afresh (its image would otherwise mix two BSDFs); off stops it."""
    page, doc = _page("phong:exponent=30")
    _model(doc, "trace").active = True
    assert page._trace.running and _model(doc, "traced_plot").visible
    page.trace_step()
    first = np.array(_model(doc, "traced").data["image"][0])
    page.trace_step()
    assert page.traced.spp == 2 * data.TRACE_SPP_PER_PASS
    assert not np.array_equal(_model(doc, "traced").data["image"][0], first)
    assert len(np.unique(first)) > 10  # a picture, not one colour
    _model(doc, "param_exponent_text").value = "200"
    assert page.traced.spp == 0 and page.traced.bsdf is page.viewer.slots[0].bsdf
    _model(doc, "trace").active = False
    assert not page._trace.running and page.traced is None


def test_lobe_image_turns_with_the_view():
    """The 3D lobe image changes with the view azimuth and shows the lobe (not the background only)."""
    v = viewer("phong:exponent=30")
    a, peak = v.lobe(0, -60.0, 25.0)
    b, _ = v.lobe(0, 60.0, 25.0)
    assert peak > 0 and (np.abs(a - 0.93).max(axis=2) > 0.05).mean() > 0.02
    assert np.abs(a - b).mean() > 1e-3


# ---------------------------------------------------------------------------
# warm kernels


def test_parameter_change_is_warm_and_equals_a_fresh_load():
    """A slider change goes into the loaded BSDF through mi.traverse (no new BSDF) and gives the same curve
    and sphere as a BSDF loaded afresh with that value, for our plugin and a built-in. Catches stale
    derived state (a plugin not recomputing after update()) and a change that never reaches the kernels."""
    for spec, name, value in (("phong:exponent=30", "exponent", 80.0), ("roughplastic:alpha=0.2", "alpha", 0.05),
                              ("cooktorrance:alpha=0.2", "alpha", 0.5)):
        live = viewer(spec)
        before = live.polar()[0][1]
        assert live.set_param(0, name, value) == "warm"
        fresh = state.Viewer([lobes.BSDFSource("x", "json", {**live.slots[0].spec})])
        assert not np.allclose(before, live.polar()[0][1])
        np.testing.assert_allclose(live.polar()[0][1], fresh.polar()[0][1], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(live.sphere(0), fresh.sphere(0), rtol=1e-4, atol=1e-6)


def test_slider_moves_compile_no_kernel():
    """After a first change, further values reuse every kernel (values are opaque). Negative control: a
    kernel with a literal never seen before (unique per run, so Dr.Jit's on-disk cache cannot hold it) is
    reported as compiled, so the history does see a compilation. Catches parameters baked into kernels
    as literals, which would compile anew on every slider move."""
    v = viewer("phong:exponent=30")
    v.set_param(0, "exponent", 40.0)
    v.polar(), v.sphere(0)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        v.set_param(0, "exponent", 55.0)
        v.polar(), v.sphere(0)
        moved = [k for k in dr.kernel_history() if "cache_hit" in k]
        literal = 1.0 + (time.time_ns() % 1_000_003) * 1e-7 + os.getpid() * 1e-13
        dr.eval(dr.arange(mi.Float, 16) * literal)
        new_code = [k for k in dr.kernel_history() if "cache_hit" in k]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert moved and all(k["cache_hit"] for k in moved)
    assert any(not k["cache_hit"] for k in new_code)


# ---------------------------------------------------------------------------
# values from the page


@pytest.mark.parametrize("name, raw, message", [
    ("exponent", "nan", "allowed: a finite number"),
    ("exponent", "inf", "allowed: a finite number"),
    ("exponent", float("nan"), "allowed: a finite number"),
    ("exponent", "1e9", "allowed: finite values in (0, 1e+06]"),  # the plugin's own load-time check
    ("exponent", "-3", "allowed: finite values in (0, 1e+06]"),
    ("exponent", "thirty", "is not a number"),
    ("exponent", "__import__('os')", "is not a number"),
    ("exponent", True, "expected a number"),
    ("lobe", "phong", "allowed: blinn, mirror"),
    ("diffuse_reflectance", "0.2, 0.3", "not a spectrum"),
    ("diffuse_reflectance", "#gggggg", "is not a colour; give #rrggbb"),  # before the fix: "is not a number"
    ("diffuse_reflectance", "0.9", "diffuse_reflectance + specular_reflectance <= 1"),  # 0.9 + 0.2 > 1: phong's energy check at load
    ("nonsense", "1", "has no parameter 'nonsense'"),
])
def test_bad_values_are_refused_and_change_nothing(name, raw, message):
    """NaN, Inf, out of range, wrong types, unknown names and code-like text: a message naming what is
    allowed, and the state as it was. Catches values reaching Mitsuba unchecked (a NaN lobe), and a
    refused value half-applied."""
    v = viewer("phong:exponent=30")
    before_spec, before = dict(v.slots[0].spec), v.polar()[0][1].copy()
    with pytest.raises(InputError) as info:
        v.set_param(0, name, raw)
    assert message in str(info.value)
    assert v.slots[0].spec == before_spec
    np.testing.assert_array_equal(v.polar()[0][1], before)


def test_builtin_ranges_are_checked():
    """roughplastic takes alpha = -1 silently; the viewer refuses it with the range its declaration gives
    (the built-ins' table, through _registry.validate_spec); 0.3 is accepted."""
    v = viewer("roughplastic:alpha=0.2")
    with pytest.raises(InputError, match=r"roughplastic: parameter 'alpha' is -1; allowed: finite values in \(0, 100\]"):
        v.set_param(0, "alpha", "-1")
    v.set_param(0, "alpha", "0.3")
    assert v.slots[0].spec["alpha"] == 0.3


def test_types_angles_and_colours():
    """Only offered types; angles in range; a colour picker's #rrggbb is sRGB-decoded to linear RGB."""
    v = viewer("phong:exponent=30")
    with pytest.raises(InputError, match="unknown BSDF type 'python'"):
        v.set_type(1, "python")
    with pytest.raises(InputError, match=r"theta_i is 95; allowed: \[0, 90\)"):
        v.set_angles(95, 0)
    with pytest.raises(InputError, match="finite"):
        v.set_angles("nan", 0)
    v.set_param(0, "diffuse_reflectance", "#808080")
    assert v.slots[0].spec["diffuse_reflectance"]["value"] == pytest.approx([0.2158605] * 3, abs=1e-6)
    assert params.linear_to_srgb_hex(0.2158605) == "#808080"
    v.set_type(1, "toon")
    assert [s.type for s in v.slots] == ["phong", "toon"]
    v.set_type(1, None)
    assert len(v.slots) == 1


def test_parameter_controls_from_the_plugins_declarations():
    """The controls come from the plugins' declarations: kinds, defaults, choices and ranges. Catches a
    cross-reference (``roughconductor``) offered as a value, and the exponent's slider on a linear scale."""
    phong = {c.name: c for c in params.parameter_specs("phong")}
    assert phong["lobe"].kind == "choice" and phong["lobe"].choices == ("blinn", "mirror")
    assert phong["exponent"].kind == "float" and phong["exponent"].log and phong["exponent"].default == 30.0
    assert phong["diffuse_reflectance"].kind == "spectrum" and phong["diffuse_reflectance"].default == 0.5
    ct = {c.name: c for c in params.parameter_specs("cooktorrance")}
    assert ct["shadowing"].choices == ("smith", "vcavity")
    assert ct["fresnel"].choices == ("conductor", "dielectric", "schlick")
    assert ct["sample_visible"].kind == "bool"
    toon = {c.name: c for c in params.parameter_specs("toon")}
    assert toon["bands"].kind == "int" and toon["bands"].default == 4


def test_a_plugins_filename_parameter_is_a_file_control():
    """A parameter declared of kind file (a merl-like plugin) becomes a file control, which goes through
    the file rule: a path parameter is not read as free text. Catches a file parameter that bypasses
    the --data rule because it is a string to Mitsuba."""
    from mitsuba_shade import declaration as d

    declared = d.Declaration("measuredlike", "bsdf", "MeasuredLike", (
        d.Parameter("filename", "file", None, required=True),
        d.Parameter("scale", "float", 1.0, d.Range(0.0, 10.0)),
    ))
    controls = {c.name: c for c in params.controls_of(declared)}
    assert controls["filename"].kind == "file" and controls["scale"].kind == "float"
    assert (controls["scale"].low, controls["scale"].high, controls["scale"].default) == (0.0, 10.0, 1.0)
    with pytest.raises(InputError, match="refused to read"):
        params.parse_value(controls["filename"], "/etc/passwd", params.FileRule())


def test_xml_snippet_loads_as_the_same_bsdf():
    """The exported <bsdf> loads (mi.load_string) into a BSDF with the same curve: tags match the types
    (an int exponent would be an <integer>, which phong refuses as a float)."""
    v = viewer("phong:exponent=30,lobe=mirror")
    v.set_param(0, "specular_reflectance", "0.1, 0.2, 0.3")
    text = v.xml(0)
    assert '<float name="exponent" value="30"/>' in text and '<string name="lobe" value="mirror"/>' in text
    loaded = mi.load_string(text.replace("<bsdf ", '<bsdf version="3.0.0" ', 1))
    np.testing.assert_allclose(data.polar_data(loaded, 30.0)[1], v.polar()[0][1], rtol=1e-6)


def test_nested_xml_bsdf_is_shown_not_edited(tmp_path):
    """An XML snippet with a nested texture loads as given (its texture kept), is not editable (a control
    could not reach the texture), and exports as its own text. Catches the texture silently dropped by
    the dictionary the page edits."""
    path = tmp_path / "checker.xml"
    path.write_text('<bsdf type="diffuse"><texture type="checkerboard" name="reflectance">'
                    '<rgb name="color0" value="0.1"/><rgb name="color1" value="0.7"/></texture></bsdf>')
    v = viewer(str(path))
    assert not v.slots[0].editable and v.slots[0].bsdf is not None
    with pytest.raises(InputError, match="nested elements"):
        v.set_param(0, "reflectance", "0.5")
    assert "checkerboard" in v.xml(0)


@pytest.mark.parametrize("element, message", [
    ('<float name="exponent" value="abc"/>', 'could not parse floating point value "abc"'),
    ('<float name="exponent" value="$e"/>', "undefined parameter: $e"),
    ('<integer name="bands" value="1.5"/>', 'could not parse integer value "1.5"'),
    ('<boolean name="nonlinear" value="maybe"/>', 'could not parse boolean value "maybe"'),
])
def test_xml_bsdf_with_a_bad_value_is_mitsubas_one_line_error(tmp_path, element, message):
    """A value the snippet reading cannot take goes to Mitsuba's XML parser, whose message names it. Before
    the fix: 'unexpected ValueError' (exit status 1) for the first three, and a boolean 'maybe' read as
    false, so roughplastic loaded and the page showed a BSDF the file does not describe."""
    from mitsuba_shade.cli import main

    bsdf_type = {"bands": "toon", "nonlinear": "roughplastic"}.get(element.split('"')[1], "phong")
    path = tmp_path / "bad.xml"
    path.write_text(f'<bsdf type="{bsdf_type}">{element}</bsdf>')
    with pytest.raises(InputError, match=re.escape(message)):
        viewer(str(path))
    good = tmp_path / "good.xml"  # the positive control: a valid snippet is read into an editable spec
    good.write_text(f'<bsdf type="{bsdf_type}"></bsdf>')
    assert viewer(str(good)).slots[0].editable
    assert main(["view", "--no-browser", str(path)]) == 2


def test_page_log_scale():
    """The log toggle turns the curve's radius into decades above a floor 4 decades below the peak."""
    page, doc = _page("phong:exponent=30")
    source = _model(doc, "polar_0")
    linear = np.hypot(source.data["x"], source.data["y"])
    _model(doc, "scale").active = 1
    log_radius = np.hypot(source.data["x"], source.data["y"])
    assert log_radius.max() == pytest.approx(lobes.LOG_DECADES, rel=1e-6)
    assert log_radius.max() != pytest.approx(linear.max())


# ---------------------------------------------------------------------------
# files


def test_file_rule(tmp_path):
    """Inside --data: allowed; outside, through '..', or through a symbolic link leading out: refused
    before anything reads it; a file named on the command line: allowed."""
    folder = tmp_path / "data"
    folder.mkdir()
    (folder / "inside.bsdf").write_bytes(b"x")
    outside = tmp_path / "outside.bsdf"
    outside.write_bytes(b"x")
    (folder / "link.bsdf").symlink_to(outside)
    named = tmp_path / "named.bsdf"
    named.write_bytes(b"x")
    rule = params.FileRule([named], [folder])
    assert rule.check(folder / "inside.bsdf") == (folder / "inside.bsdf").resolve()
    assert rule.check("inside.bsdf") == (folder / "inside.bsdf").resolve()  # relative: against --data
    assert rule.check(named) == named.resolve()
    for bad in (outside, folder / ".." / "outside.bsdf", folder / "link.bsdf", "/etc/passwd"):
        with pytest.raises(InputError, match="refused to read"):
            rule.check(bad)
    with pytest.raises(InputError, match="refused to read"):
        params.FileRule().check(outside)  # no --data: nothing but named files
    # before the fix: the --data folder itself (or a subfolder) was "file ... does not exist", though it exists
    (folder / "sub").mkdir()
    for a_folder in (folder, "sub"):
        with pytest.raises(InputError, match="is a folder; name a file inside it"):
            rule.check(a_folder)
    with pytest.raises(InputError, match="file 'missing.bsdf' does not exist"):
        rule.check("missing.bsdf")


def test_file_menu_looks_at_a_bounded_part_of_a_huge_data_folder(tmp_path):
    """The file menu stops after ``scan`` entries of a --data folder (before the bound, ``--data ~`` walked the
    whole tree each time a file control was shown); a file it did not reach is still allowed when typed.
    Negative control: with a larger bound the same file is listed."""
    for k in range(30):
        (tmp_path / f"other{k:02d}.txt").write_bytes(b"")
    deep = tmp_path / "z" / "deep.binary"
    deep.parent.mkdir()
    deep.write_bytes(b"x")
    rule = params.FileRule([], [tmp_path])
    assert rule.choices((".binary",), scan=10) == []
    assert rule.choices((".binary",), scan=1000) == ["z/deep.binary"]
    assert rule.check("z/deep.binary") == deep.resolve()
    assert params.FILE_SCAN_LIMIT >= 1000  # a real data folder of tables is listed whole


def test_measured_file_outside_data_is_refused_before_mitsuba_reads_it(tmp_path):
    """A measured BSDF's filename from the page goes through the rule first: outside --data the message is
    the refusal; inside it reaches Mitsuba (whose own error names the bad file): the rule is what refused."""
    folder = tmp_path / "data"
    folder.mkdir()
    (folder / "notabsdf.bsdf").write_bytes(b"not a BSDF")
    v = viewer("phong:exponent=30", files=params.FileRule([], [folder]))
    v.set_type(1, "measured")
    assert v.slots[1].bsdf is None and [i for i, _ in v.loaded()] == [0]
    with pytest.raises(InputError, match="refused to read '/etc/hostname'"):
        v.set_param(1, "filename", "/etc/hostname")
    with pytest.raises(InputError) as info:
        v.set_param(1, "filename", str(folder / "notabsdf.bsdf"))
    assert "refused" not in str(info.value) and "measured" in str(info.value).lower()


# ---------------------------------------------------------------------------
# the Bokeh page, driven from Python


def need_bokeh():
    """Bokeh (the view extra), which setup.sh installs: skipped without it, failed where CI=true."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        message = "the viewer's tests need Bokeh: .venv/bin/python -m pip install -e '.[view]'"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)


def _page(*specs):
    need_bokeh()
    from bokeh.document import Document

    from mitsuba_shade.view import app

    doc = Document()
    return app.Page(doc, viewer(*specs)), doc


def _model(doc, name):
    return doc.select_one({"name": name})


def _run_pending(doc):
    """Run the pending timeout callbacks (the slow views) as the server would after pushing the fast ones."""
    for callback in list(doc.session_callbacks):
        doc.remove_timeout_callback(callback)
        callback.callback()


def test_page_slider_updates_curve_sphere_and_metric():
    """Moving the exponent slider changes the curve's data and the sphere's image; a bad text value shows
    the message and changes nothing; the metric shown is the one computed here. Catches callbacks wired
    to the wrong slot, and an error that escapes a callback (Bokeh would drop the change silently)."""
    page, doc = _page("phong:exponent=30", "roughplastic:alpha=0.25")
    polar, sphere = _model(doc, "polar_0"), _model(doc, "sphere_0")
    y0, image0 = np.array(polar.data["y"]), np.array(sphere.data["image"][0])
    _model(doc, "param_exponent_slider").value = math.log10(200.0)
    assert float(_model(doc, "param_exponent_text").value) == pytest.approx(200.0, rel=1e-3)
    assert not np.allclose(polar.data["y"], y0)
    assert not np.array_equal(sphere.data["image"][0], image0)
    _run_pending(doc)
    shown = _model(doc, "metric").tags[0]
    expected = data.metric(page.viewer.slots[1].bsdf, page.viewer.slots[0].bsdf, page.viewer.theta_i)
    assert shown == pytest.approx(expected)
    y1 = np.array(polar.data["y"])
    _model(doc, "param_exponent_text").value = "nan"
    assert "allowed: a finite number" in _model(doc, "message").text
    np.testing.assert_array_equal(polar.data["y"], y1)
    _model(doc, "param_exponent_text").value = "50"
    assert _model(doc, "message").text == ""


def test_page_angle_change_updates_only_the_views_of_the_angles():
    """θi moves the 3D lobe and the metric (to the values computed here) but recomputes neither the slice
    (no angle in it) nor the albedo (an integral over θi); φi recomputes the albedo as well, and a parameter
    change all four (the negative control). Catches the slow views left stale after an angle change, and
    (before this was split) the slice and albedo of every slot recomputed on each θi move."""
    page, doc = _page("cooktorrance:alpha_u=0.1,alpha_v=0.4", "diffuse:reflectance=0.5")
    _run_pending(doc)

    def shown():
        return {name: _model(doc, name).data for name in ("slice", "albedo_0", "lobe")}

    before, metric_before = shown(), _model(doc, "metric").tags[0]
    _model(doc, "theta_i").value = 60.0
    _run_pending(doc)
    after = shown()
    assert after["slice"] is before["slice"] and after["albedo_0"] is before["albedo_0"]
    assert not np.array_equal(after["lobe"]["image"][0], before["lobe"]["image"][0])
    metric = _model(doc, "metric").tags[0]
    assert metric != pytest.approx(metric_before)
    assert metric == pytest.approx(data.metric(page.viewer.slots[1].bsdf, page.viewer.slots[0].bsdf, 60.0))
    _model(doc, "phi_i").value = 90.0
    _run_pending(doc)
    rotated = shown()
    assert rotated["slice"] is after["slice"] and rotated["albedo_0"] is not after["albedo_0"]
    # anisotropic: at φi = 90° the albedo is that of the swapped roughness at φi = 0
    swapped = lobes.albedo_curve(mi.load_dict({"type": "cooktorrance", "alpha_u": 0.4, "alpha_v": 0.1}),
                                 data.ALBEDO_ANGLES)
    np.testing.assert_allclose(rotated["albedo_0"]["albedo"], swapped, rtol=1e-3, atol=1e-5)
    page.edited = 0
    page.apply("alpha_u", "0.2")
    _run_pending(doc)
    changed = shown()
    assert changed["slice"] is not rotated["slice"] and changed["albedo_0"] is not rotated["albedo_0"]


#: Values a crafted websocket message can put in a widget (any value of its Bokeh type, not only those
#: it offers), the message each must give, and an ordinary value of the same widget with what it sets.
#: Before the fix the first two reached "internal error: OverflowError" (10 ** 1e308 on the log slider)
#: and "internal error: ValueError" (int("abc") on the menu); the scale fell back to linear silently and
#: the 3D view and the light took any number.
CRAFTED_WIDGET_VALUES = [
    # the exponent's slider: log10 over its declared fit range, [1e-2, 1e5]
    ("param_exponent_slider", 1e308, "slider of 'exponent' (log10) is 1e+308; allowed: [-2, 5]",
     2.0, lambda page: page.viewer.slots[0].spec["exponent"] == pytest.approx(100.0)),
    ("param_exponent_slider", -1e308, "slider of 'exponent' (log10) is -1e+308; allowed:",
     1.0, lambda page: page.viewer.slots[0].spec["exponent"] == pytest.approx(10.0)),
    ("edit", "abc", "BSDF slot 'abc'; allowed: 0, 1", "1", lambda page: page.edited == 1),
    ("edit", "9", "BSDF slot '9'; allowed: 0, 1", "1", lambda page: page.edited == 1),
    ("scale", 5, "scale is 5; allowed: 0, 1", 1, lambda page: page.viewer.log),
    ("view_elevation", 1e308, "view elevation is 1e+308; allowed: [-10, 89] degrees", 40.0,
     lambda page: page.viewer.view[1] == 40.0),
    ("light_azimuth", 1e308, "light azimuth is 1e+308; allowed: [-360, 360] degrees", 90.0,
     lambda page: page.viewer.light[0] == 90.0),
    ("theta_i", -1e308, "theta_i is -1e+308; allowed: [0, 90) degrees", 45.0,
     lambda page: page.viewer.theta_i == 45.0),
]


@pytest.mark.parametrize("name, crafted, message, ordinary, applied", CRAFTED_WIDGET_VALUES,
                         ids=[f"{c[0]}={c[1]}" for c in CRAFTED_WIDGET_VALUES])
def test_page_crafted_widget_values_get_range_messages(name, crafted, message, ordinary, applied):
    """A widget value no real widget sends: the range (or choice) message of the typed values, never the
    "internal error" path, and the state and views as they were; the same widget's ordinary value then
    applies and clears the message (the positive control: the refusal is of the value, not the widget)."""
    page, doc = _page("phong:exponent=30", "roughplastic:alpha=0.25")
    _run_pending(doc)
    v = page.viewer
    before = ([dict(s.spec) for s in v.slots], v.theta_i, v.phi_i, v.light, v.view, v.log, page.edited)
    polar_before = _model(doc, "polar_0").data
    widget = _model(doc, name)
    setattr(widget, "active" if name == "scale" else "value", crafted)
    shown = _model(doc, "message").text
    assert "internal error" not in shown and message in shown, shown
    assert ([dict(s.spec) for s in v.slots], v.theta_i, v.phi_i, v.light, v.view, v.log, page.edited) == before
    assert _model(doc, "polar_0").data is polar_before
    setattr(widget, "active" if name == "scale" else "value", ordinary)
    assert _model(doc, "message").text == "" and applied(page)


def test_page_crafted_sphere_click_gets_a_range_message():
    """A click event at (1e308, 0) on a sphere: before the fix x² overflowed to inf and the light silently
    went to the horizon (azimuth 0); now the range message and the light unchanged. A click at the
    sphere's right edge (the positive control) puts the light there (azimuth 0, elevation 0)."""
    from bokeh import events

    page, doc = _page("phong:exponent=30")
    figure = page.spheres[0]
    before = page.viewer.light
    figure._trigger_event(events.Tap(figure, x=1e308, y=0.0))
    assert "sphere point x is 1e+308; allowed: [-1000, 1000]" in _model(doc, "message").text
    assert page.viewer.light == before
    figure._trigger_event(events.Tap(figure, x=data.sphere_radius_fraction(), y=0.0))
    assert _model(doc, "message").text == ""
    assert page.viewer.light == pytest.approx((0.0, 0.0), abs=1e-6)


def test_viewer_takes_page_values_only_in_range():
    """The state API the page goes through: a slider position outside its slider, a menu text that is no
    slot, a scale index, a 3D view or sphere point out of range: InputError with the range; in range they
    apply (a log slider position p sets 10**p)."""
    v = viewer("phong:exponent=30", "toon")
    for call, message in [(lambda: v.set_param_slider(0, "exponent", 400), "allowed: [-2, 5]"),
                          (lambda: v.set_param_slider(1, "bands", "1e308"), "slider of 'bands' is 1e+308"),
                          (lambda: v.set_param_slider(0, "exponent", "abc"), "is not a number"),
                          (lambda: v.slot_index("1.5"), "BSDF slot '1.5'; allowed: 0, 1"),
                          (lambda: v.set_scale(True), "scale is True; allowed: 0, 1"),
                          (lambda: v.set_view(0, 1e308), "view elevation is 1e+308"),
                          (lambda: v.lobe(0, float("nan"), 0), "allowed: a finite number"),
                          (lambda: v.set_light_from_point(0, -1e300), "sphere point y is -1e+300")]:
        with pytest.raises(InputError, match=re.escape(message)):
            call()
    assert v.slots[0].spec["exponent"] == 30.0 and v.view == (-60.0, 25.0) and not v.log
    v.set_param_slider(0, "exponent", 2)
    v.set_param_slider(1, "bands", 3.2)
    assert v.slots[0].spec["exponent"] == pytest.approx(100.0) and v.slots[1].spec["bands"] == 3
    assert v.slot_index("1") == 1
    v.set_param_slider(0, "exponent", 5 + 1e-12)  # a browser's rounding a hair past the end: the end
    assert v.slots[0].spec["exponent"] == pytest.approx(1e5)


def test_page_exports_csv_and_xml():
    """The CSV export has the lobes command's columns and the curve's values; the XML export the snippet."""
    page, doc = _page("phong:exponent=30", "diffuse:reflectance=0.5")
    _run_pending(doc)
    page.export("csv")
    text = _model(doc, "download").data["text"][0]
    assert text.splitlines()[0] == ",".join(lobes.CSV_COLUMNS)
    assert any(line.startswith("metric,") for line in text.splitlines())
    import csv
    import io

    rows = [r for r in csv.DictReader(io.StringIO(text)) if r["view"] == "polar" and r["bsdf"] == "reference"]
    fcos = _model(doc, "polar_0").data["fcos"]
    assert len(rows) == len(fcos)
    assert np.allclose([float(r["value"]) for r in rows], fcos, rtol=1e-7)
    page.export("xml")
    assert _model(doc, "download").data["text"][0].startswith('<bsdf type="phong">')


@pytest.mark.parametrize("argv, message", [
    (["phong:exponent=-1"], "exponent"), (["--data", "/no/such/folder"], "is not a folder"),
    (["phong", "toon", "diffuse", "phong", "toon"], "at most 4"), (["--port", "70000"], "65535"),
    (["measured:filename=/no/such.bsdf"], "does not exist"), (["python:x=1"], "could not load"),
    # before the fix: "unexpected ValueError: Empty host value", exit status 1, after loading the BSDFs
    (["--host", ""], "argument --host: expected a host name or address"),
    (["--host", " "], "argument --host: expected a host name or address"),
    # before the fix: "unexpected ValueError: Invalid host value: ::1:5006" from Bokeh's origin list, exit 1
    (["--host", "::1"], "is an IPv6 address"),
])
def test_view_command_errors_are_one_line(argv, message, capsys):
    """Bad command lines: one line on stderr, exit status 2, before any server starts (main returns
    instead of serving)."""
    from mitsuba_shade.cli import main

    assert main(["view", "--no-browser", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err and err.startswith("mitsuba-shade: error: "), err


def test_view_port_in_use_is_one_line(capsys):
    """A --port another program listens on: one line naming the port and what to do, exit status 2, and
    the port left to its owner. Catches the bind's OSError escaping as a traceback."""
    import socket

    from mitsuba_shade.cli import main

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["view", "--no-browser", "--port", str(port)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("mitsuba-shade: error: cannot listen on 127.0.0.1:") and "choose another --port" in err
        assert len(err.strip().splitlines()) == 1, err
        socket.create_connection(("127.0.0.1", port), timeout=2).close()  # still the owner's


def test_view_help_names_the_safety_rules(capsys):
    """--help works without starting anything and says what the server binds and reads."""
    from mitsuba_shade.cli import main

    assert main(["view", "--help"]) == 0
    out = capsys.readouterr().out
    assert "127.0.0.1" in out and "--data" in out and "mitsuba-shade view phong:exponent=30" in out


# ---------------------------------------------------------------------------
# merl: a measured table from --data or the command line


@pytest.fixture(scope="module")
def merl_files(tmp_path_factory):
    """A --data folder with a table tabulated from roughconductor (alpha 0.2; ~0.5 s, 35 MB) and the same
    table outside it: ``(folder, inside, outside, source spec)``."""
    from mitsuba_shade import merl

    mi.set_variant("llvm_ad_rgb")  # module fixtures run before the per-test variant fixture
    root = tmp_path_factory.mktemp("view_merl")
    folder = root / "data"
    folder.mkdir()
    source = {"type": "roughconductor", "alpha": 0.2}
    inside = merl.tabulate(mi.load_dict(source), folder / "rc.binary")
    outside = root / "outside.binary"
    os.link(inside, outside)  # the same bytes, without another 35 MB
    (folder / "notes.txt").write_text("not a table")
    return folder, inside, outside, source


def test_merl_controls_come_from_the_plugins_declaration():
    """merl's controls are read from plugins/merl.py's declaration: filename a file control (through
    the file rule), interpolation a menu of the two words the plugin accepts, trilinear first/default.
    Catches a misparse that turns the filename into free text (bypassing --data) or loses a choice."""
    controls = {c.name: c for c in params.parameter_specs("merl")}
    assert list(controls) == ["filename", "interpolation"]
    assert controls["filename"].kind == "file"
    assert controls["interpolation"].kind == "choice"
    assert set(controls["interpolation"].choices) == {"trilinear", "nearest"}
    assert controls["interpolation"].default == "trilinear"
    with pytest.raises(InputError, match="allowed: trilinear, nearest|allowed: nearest, trilinear"):
        params.parse_value(controls["interpolation"], "cubic")
    assert "merl" in state.Viewer().types


def test_merl_file_in_data_is_chosen_and_shown(merl_files):
    """A merl slot waits for its file; a table inside --data, named relative to it, loads and its curve is
    the table's (eval of a fresh load) and close to the table's source (the tabulation error); choosing
    nearest interpolation changes it. Catches a file BSDF that never leaves its waiting state, a curve
    of another slot, and an interpolation control that does not reach the plugin."""
    folder, inside, _, source = merl_files
    v = viewer("phong:exponent=30", files=params.FileRule([], [folder]))
    v.set_type(1, "merl")
    assert v.slots[1].bsdf is None and [i for i, _ in v.loaded()] == [0]
    with pytest.raises(InputError, match="'filename' is missing"):  # a choice before the file: a message
        v.set_param(1, "interpolation", "nearest")
    assert v.files.choices(params.FILE_SUFFIXES["merl"]) == ["rc.binary"]  # not notes.txt
    v.set_param(1, "filename", "rc.binary")
    assert v.slots[1].spec["filename"] == str(inside.resolve())
    theta_o, curve = v.polar()[1]
    fresh = data.polar_data(mi.load_dict({"type": "merl", "filename": str(inside)}), v.theta_i)[1]
    np.testing.assert_array_equal(curve, fresh)
    truth = data.polar_data(mi.load_dict(source), v.theta_i)[1]
    assert np.abs(curve - truth).max() < 0.05 * truth.max()
    assert data.metric(v.slots[1].bsdf, mi.load_dict(source), v.theta_i) < 3e-3  # docs/merl.md's bound
    assert v.sphere(1).shape[:2] == (256, 256) and v.slice(1)[2].shape == (90, 90)
    v.set_param(1, "interpolation", "nearest")
    nearest = v.polar()[1][1]
    assert not np.allclose(nearest, curve, rtol=1e-3)
    assert '<string name="interpolation" value="nearest"/>' in v.xml(1)


def test_merl_file_outside_data_is_refused(merl_files, monkeypatch):
    """From the page, a table outside --data (absolute, or through '..') is refused before Mitsuba reads it
    and the slot keeps its table; named on the command line the same file is allowed, also as a path
    relative to the working directory while --data is given. Catches the rule bypassed for merl, and a
    command-line relative path resolved against --data instead (it would not load)."""
    folder, inside, outside, _ = merl_files
    v = viewer("phong:exponent=30", files=params.FileRule([], [folder]))
    v.set_type(1, "merl")
    v.set_param(1, "filename", str(inside))
    before = dict(v.slots[1].spec)
    for bad in (str(outside), "../outside.binary", str(folder / ".." / "outside.binary")):
        with pytest.raises(InputError, match="refused to read"):
            v.set_param(1, "filename", bad)
        assert v.slots[1].spec == before
    monkeypatch.chdir(outside.parent)
    spec = "merl:filename=outside.binary,interpolation=nearest"
    named = params.named_files(lobes.read_bsdf_argument(spec).content)
    cli_viewer = viewer(spec, files=params.FileRule(named, [folder]))
    assert cli_viewer.slots[0].bsdf is not None and cli_viewer.slots[0].editable
    assert [c.name for c in cli_viewer.slots[0].controls] == ["filename", "interpolation"]
    assert cli_viewer.set_param(0, "interpolation", "trilinear") in ("new", "warm")
    assert cli_viewer.files.choices((".binary",)) == [str(outside.resolve()), "rc.binary"]


def test_page_merl_file_menu(merl_files):
    """The Bokeh page: choosing merl offers the tables of --data in a menu; picking one shows its curve and
    sphere; the interpolation menu changes the curve; a path outside --data typed in shows the refusal and
    changes nothing. Catches a file control the page cannot fill without typing, and a refusal that
    escapes the callback."""
    need_bokeh()
    from bokeh.document import Document

    from mitsuba_shade.view import app

    folder, _, outside, _ = merl_files
    doc = Document()
    app.Page(doc, state.Viewer([lobes.read_bsdf_argument("phong:exponent=30")], params.FileRule([], [folder])))
    _model(doc, "type_1").value = "merl"
    menu = _model(doc, "param_filename_choose")
    assert menu.options == [app.NO_FILE, "rc.binary"] and _model(doc, "polar_1").data["fcos"] == []
    _run_pending(doc)  # the slow views with a slot still waiting for its file
    assert _model(doc, "message").text == ""
    menu.value = "rc.binary"
    assert _model(doc, "message").text == "" and _model(doc, "param_filename_text").value == "rc.binary"
    trilinear = np.array(_model(doc, "polar_1").data["fcos"])
    assert len(trilinear) > 0 and trilinear.max() > 0 and _model(doc, "sphere_plot_1").visible
    _run_pending(doc)
    assert _model(doc, "metric").tags  # the metric against slot 0 is computed for the table
    _model(doc, "param_interpolation_select").value = "nearest"
    nearest = np.array(_model(doc, "polar_1").data["fcos"])
    assert not np.allclose(nearest, trilinear, rtol=1e-3)
    _model(doc, "param_filename_text").value = str(outside)
    assert "refused to read" in _model(doc, "message").text
    np.testing.assert_array_equal(_model(doc, "polar_1").data["fcos"], nearest)
