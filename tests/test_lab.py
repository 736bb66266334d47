"""The shading lab's state (``mitsuba_shade.lab.state``): real Mitsuba, real rasterizer, small panels.

Grouped by property: each control changes the panels it should and no other; bad values change
nothing; the scanline and the overlays show what the visibility buffer holds; the light follows a
click; controls come from the declaration; a new coefficient compiles no kernel; the path-traced
panel agrees with the rasterizer; the command refuses bad input in one line.
"""

from __future__ import annotations

import math
import secrets
import subprocess
import sys

import numpy as np
import pytest

import mitsuba_shade

#: Pixels of a panel's side in these tests: enough for a sphere of a few hundred faces, fast to shade.
SIZE = 64


@pytest.fixture(scope="module", autouse=True)
def variant():
    mitsuba_shade.set_variant("llvm_ad_rgb")


def make_lab(**kwargs):
    from mitsuba_shade.lab import state

    return state.Lab(size=SIZE, **kwargs)


def snapshot(lab):
    return {p: image.copy() for p, image in lab.images.items()}


def changed(before, lab):
    return {p for p, image in lab.images.items() if not np.array_equal(image, before[p])}


# -- each control changes the panels it should and no other ----------------------------------------

@pytest.mark.parametrize("name, position, models", [
    ("kd", 0.8, {"classic", "toon"}),
    ("ks", 0.4, {"classic", "toon"}),
    ("exponent", 2.5, {"classic"}),
    ("bands", 3, {"toon"}),
    ("highlight", 0.9, {"toon"}),
])
def test_classic_controls_change_their_models_only(name, position, models):
    """A classic/toon coefficient re-shades exactly the panels of its models, at every frequency, and the
    panels it reports are those that changed. Catches a control wired to the wrong model (kd reaching the
    bsdf column) or one that re-shades nothing (a coefficient copied but not read by the frame)."""
    from mitsuba_shade.lab import state

    lab = make_lab()
    before = snapshot(lab)
    reported = set(lab.set_classic(name, position))
    expected = {p for p in state.PANELS if p[1] in models}
    assert changed(before, lab) == expected == reported


def test_bsdf_parameter_changes_the_bsdf_column_only():
    """The object's BSDF exponent (log10 slider) changes the three bsdf panels and no classic or toon one;
    its lobe menu too. Catches the BSDF control editing the classic coefficients (or nothing: a warm copy
    of the parameters that the kernels never see)."""
    lab = make_lab()
    before = snapshot(lab)
    assert set(lab.set_bsdf_param("exponent", 2.0)) == {("flat", "bsdf"), ("gouraud", "bsdf"), ("phong", "bsdf")}
    assert changed(before, lab) == {("flat", "bsdf"), ("gouraud", "bsdf"), ("phong", "bsdf")}
    assert lab.spec["exponent"] == pytest.approx(100.0)


def test_light_and_tessellation_change_every_panel():
    """A light drag and a new tessellation re-shade all nine panels. Catches a light whose new position
    reaches some models only (the classic one reads ``classic_intensity``, the bsdf one ``intensity``)."""
    from mitsuba_shade.lab import state

    lab = make_lab()
    before = snapshot(lab)
    lab.set_light_from_point(SIZE * 0.2, SIZE * 0.8)
    assert changed(before, lab) == set(state.PANELS)
    before = snapshot(lab)
    lab.set_tessellation("icosphere 0")
    assert changed(before, lab) == set(state.PANELS)


# -- bad values change nothing -----------------------------------------------------------------------

@pytest.mark.parametrize("call, args, words", [
    ("set_classic", ("kd", 1e308), "allowed: [0, 1]"),
    ("set_classic", ("kd", "nan"), "finite"),
    ("set_classic", ("kd", "__import__('os')"), "number"),
    ("set_classic", ("kd", True), "finite number"),
    ("set_classic", ("bands", 2.5), "integer"),
    ("set_classic", ("nosuch", 1), "allowed: kd"),
    ("set_bsdf_param", ("exponent", 1e308), "allowed"),
    ("set_bsdf_param", ("lobe", "abc"), "allowed: "),
    ("set_tessellation", ("icosphere 7",), "allowed: icosphere 0"),
    ("set_light", (1e308, 0), "light azimuth"),
    ("set_light_from_point", ("inf", 3), "finite"),
    ("set_scanline", (SIZE,), "allowed"),
    ("set_overlay", ("wireframe", "yes"), "true or false"),
    ("set_profile_model", ("glsl",), "allowed: classic"),
])
def test_bad_values_raise_and_change_nothing(call, args, words):
    """Values a crafted page can send: each gets an InputError saying what is allowed, and no panel, no
    coefficient, no light and no scanline changes. Catches a value applied before its check, or one that
    reaches the arithmetic (an OverflowError instead of a message)."""
    from mitsuba_shade.io import InputError

    lab = make_lab()
    before = snapshot(lab)
    held = (dict(lab.classic), dict(lab.spec), lab.light, lab.scanline, dict(lab.overlays), lab.tessellation)
    with pytest.raises(InputError) as caught:
        getattr(lab, call)(*args)
    assert words in str(caught.value) and "\n" not in str(caught.value)
    assert not changed(before, lab)
    assert held == (lab.classic, lab.spec, lab.light, lab.scanline, lab.overlays, lab.tessellation)


def test_smooth_wider_than_a_band_is_refused():
    """Toon ramps must not overlap (smooth <= 1/bands): with 8 bands a smooth of 0.2 is refused, and 0.1 is
    taken. Catches overlapping ramps, which make the banded cosine non-monotonic."""
    from mitsuba_shade.io import InputError

    lab = make_lab()
    lab.set_classic("bands", 8)
    with pytest.raises(InputError, match="at most 1/bands"):
        lab.set_classic("smooth", 0.2)
    lab.set_classic("smooth", 0.1)
    assert lab.classic["smooth"] == pytest.approx(0.1)


# -- the scanline and the overlays ---------------------------------------------------------------------

def test_flat_profile_is_a_staircase_with_one_step_per_face():
    """Along the scanline the flat panel's profile is constant on each face: it jumps only where the
    visibility buffer's row changes triangle (a staircase), and is the row of the panel's image.
    Catches a profile read from another row or panel (the Gouraud one has no such steps: negative control)."""
    lab = make_lab()
    lab.set_scanline(SIZE // 2 + 3)
    row = lab.triangle[lab.scanline]
    covered = row >= 0
    faces = [k for k in range(1, len(row)) if covered[k] and covered[k - 1] and row[k] != row[k - 1]]
    for frequency, expect_steps in (("flat", True), ("gouraud", False)):
        profile = lab.profile("classic")[frequency]
        assert np.array_equal(profile, lab.images[frequency, "classic"][lab.scanline] @ lab_luminance())
        inside = [k for k in range(1, len(row)) if covered[k] and covered[k - 1]]
        jumps = [k for k in inside if abs(profile[k] - profile[k - 1]) > 1e-6]
        if expect_steps:  # every jump at a face boundary (two unlit faces share the ambient level: no jump)
            assert set(jumps) <= set(faces) and len(jumps) >= 3
        else:
            assert set(jumps) - set(faces)  # Gouraud varies inside a face


def lab_luminance():
    from mitsuba_shade.lab import state

    return state.LUMINANCE


def test_scanline_from_a_drag_point():
    """A drag at height y (panel units, y up) puts the scanline on image row size - y (top row 0), clamped.
    Catches the row counted from the bottom."""
    lab = make_lab()
    lab.set_scanline_from_point(SIZE - 10.5)
    assert lab.scanline == 10
    lab.set_scanline_from_point(-50)
    assert lab.scanline == SIZE - 1


def test_wireframe_marks_edges_only_inside_the_object():
    """The wireframe pixels lie on the object (never the background) and grow with the tessellation:
    20 faces give fewer edge pixels than 320. Catches a wireframe of every pixel or of none."""
    lab = make_lab()
    lab.set_tessellation("icosphere 0")
    coarse = lab.wireframe()
    lab.set_tessellation("icosphere 2")
    fine = lab.wireframe()
    assert 0 < coarse.sum() < fine.sum() < (lab.triangle >= 0).sum()
    assert not np.any(fine & (lab.triangle < 0))
    lab.set_overlay("wireframe", True)
    picture = lab.shown("phong", "classic")
    assert np.all(picture[fine] == (40, 200, 255))


def test_normals_point_out_of_the_sphere():
    """On the icosphere every drawn normal starts inside the sphere's projected disk and points away from
    the panel's centre (they are radial), face normals for flat and vertex normals for the others, only
    those facing the camera, at most MAX_NORMALS. Catches normals projected with the wrong camera model
    (another focal length or centre) and normals drawn inward."""
    from mitsuba_shade.lab import state

    lab = make_lab()
    lab.set_tessellation("icosphere 1")
    lab.set_overlay("normals", True)
    for frequency, count in (("flat", 80), ("phong", 42)):
        seg = {k: np.asarray(v) for k, v in lab.normals(frequency).items()}
        assert 0 < len(seg["x0"]) <= min(count, state.MAX_NORMALS)
        centre = SIZE / 2
        out = (seg["x1"] - seg["x0"]) * (seg["x0"] - centre) + (seg["y1"] - seg["y0"]) * (seg["y0"] - centre)
        assert np.all(out >= -1e-6)
        radius = lab.sphere_radius_fraction() * SIZE / 2
        assert np.all(np.hypot(seg["x0"] - centre, seg["y0"] - centre) <= radius + 0.5)
        assert np.max(np.hypot(seg["x1"] - seg["x0"], seg["y1"] - seg["y0"])) > 1.0  # visible segments


def test_difference_overlay_on_flat_and_gouraud_only():
    """With the difference on, the Phong-frequency panels show their image as before, the flat ones
    |L - L_phong| on the fixed scale (the background, where both are the same, black). Catches a
    difference taken against the panel itself (all black) or shown on the Phong row."""
    lab = make_lab()
    plain = {p: lab.shown(*p) for p in (("phong", "classic"), ("flat", "classic"))}
    lab.set_overlay("difference", True)
    assert np.array_equal(lab.shown("phong", "classic"), plain["phong", "classic"])
    shown = lab.shown("flat", "classic")
    assert not np.array_equal(shown, plain["flat", "classic"])
    assert np.all(shown[lab.triangle < 0] == 0) and shown[lab.triangle >= 0].max() > 0


def test_chevreul_bars_are_uniform_steps():
    """The staircase has ``bars`` uniform bars of increasing level; its profile is those levels.
    Catches a ramp instead of steps (which would show no illusion)."""
    lab = make_lab()
    lab.set_bars(5)
    picture, levels = lab.chevreul()
    assert len(np.unique(levels)) == 5 and np.all(np.diff(levels) >= 0)
    assert np.all(picture == picture[:1]) and len(np.unique(picture[0, :, 0])) == 5


# -- the light follows a click -------------------------------------------------------------------------

def test_click_sets_the_light_toward_that_point():
    """A click at the panel's centre puts the light toward the viewer (azimuth 90, elevation 0); one near
    the right rim of the sphere, at the right (azimuth ~0); one above, elevation ~90. Catches x or y flipped."""
    lab = make_lab()
    lab.set_light_from_point(SIZE / 2, SIZE / 2)
    assert lab.light[0] == pytest.approx(90.0) and lab.light[1] == pytest.approx(0.0, abs=1e-9)
    r = lab.sphere_radius_fraction() * SIZE / 2
    lab.set_light_from_point(SIZE / 2 + 0.99 * r, SIZE / 2)
    assert lab.light[0] < 10 and abs(lab.light[1]) < 1e-6
    lab.set_light_from_point(SIZE / 2, SIZE / 2 + 0.999 * r)
    assert lab.light[1] > 80


# -- controls from the declaration -------------------------------------------------------------------------

@pytest.mark.parametrize("plugin", ["phong", "toon", "cooktorrance", "roughplastic"])
def test_bsdf_controls_come_from_the_declaration(plugin):
    """One control per declared parameter that is a number, colour, boolean or choice (files and free
    strings have none), in declaration order, each default inside its slider. Catches a control list kept
    by hand that drifts from the plugin."""
    from mitsuba_shade import _registry
    from mitsuba_shade.lab import state

    declaration = _registry.declaration(plugin)
    controls = state.bsdf_controls(declaration, {"type": plugin})
    wanted = [p.name for p in declaration.parameters
              if p.choices is not None or p.kind in ("spectrum", "texture", "float", "int", "bool")]
    assert [c.name for c in controls] == wanted
    for c in controls:
        if c.kind != "choice":
            assert c.start <= c.position(c.default) <= c.end


# -- a new coefficient compiles no kernel ----------------------------------------------------------------

def _compiled_kernels(run) -> int:
    import drjit as dr

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        run()
        return sum(1 for k in dr.kernel_history([dr.KernelType.JIT]) if not k["cache_hit"])
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)


def test_slider_moves_reuse_the_compiled_kernels():
    """kd, ks, the exponent, the toon highlight and the light at values never used before compile no
    kernel (they reach the kernels as opaque values, not literals): a slider move costs shading, not
    LLVM compilation. Negative control: toon smooth is still a literal (a Python branch of the band
    formula), so a fresh smooth value does compile, which shows the count can see a literal."""
    lab = make_lab()
    # Warm-up: each control once, since each set of panels (six, three classic, three toon, nine) is
    # shaded by kernels of its own (the panels of a move are evaluated together).
    lab.set_classic("kd", 0.41)
    lab.set_classic("exponent", 1.2)
    lab.set_classic("highlight", 0.91)
    lab.set_light(20.0, 10.0)
    fresh = 0.3 + secrets.randbelow(10 ** 6) * 1e-8  # never used before: Dr.Jit's disk cache cannot hide a literal
    assert _compiled_kernels(lambda: lab.set_classic("kd", fresh)) == 0
    assert _compiled_kernels(lambda: lab.set_classic("ks", fresh / 2)) == 0
    assert _compiled_kernels(lambda: lab.set_classic("exponent", 1.0 + fresh)) == 0
    assert _compiled_kernels(lambda: lab.set_classic("highlight", 0.6 + fresh)) == 0
    assert _compiled_kernels(lambda: lab.set_light(30.0 + fresh, 15.0)) == 0
    assert _compiled_kernels(lambda: lab.set_classic("smooth", 0.1 + fresh / 10)) > 0


# -- objects from the command line ------------------------------------------------------------------------

def test_mesh_file_is_normalised_into_the_unit_sphere(tmp_path):
    """A PLY box far from the origin is moved and scaled into the unit sphere, offered in the tessellation
    menu and shown by default. Catches a mesh left where it was (off-camera: an empty panel)."""
    import trimesh

    from mitsuba_shade.lab import state

    box = trimesh.creation.box(extents=(30, 20, 10))
    box.apply_translation((100, -50, 7))
    path = tmp_path / "box.ply"
    box.export(path)
    source = state.read_object(path)
    points = source.meshes[0].positions
    assert np.max(np.linalg.norm(points, axis=1)) == pytest.approx(1.0, abs=1e-5)
    lab = make_lab(source=source)
    assert lab.tessellation == "box.ply" and "icosphere 3" in lab.tessellations
    assert (lab.triangle >= 0).mean() > 0.2


def test_scene_file_gives_its_shapes_and_bsdf():
    """A scene's first shape's BSDF becomes the bsdf column's, with its XML values as the controls'
    starting values. Catches the default phong used instead of the scene's BSDF."""
    from pathlib import Path

    from mitsuba_shade.lab import state

    scene = Path(__file__).parent.parent / "scenes" / "phong_vs_roughplastic.xml"
    source = state.read_object(scene)
    lab = make_lab(source=source)
    assert lab.spec["type"] == source.spec["type"]
    assert source.label.startswith("phong_vs_roughplastic.xml")


@pytest.mark.parametrize("content, suffix, words", [
    (b"not a mesh", ".ply", "cannot read mesh"),
    (b"solid x\nendsolid x\n", ".stl", "give a scene (.xml) or a mesh"),
])
def test_bad_object_files_are_one_line(tmp_path, content, suffix, words):
    from mitsuba_shade.io import InputError
    from mitsuba_shade.lab import state

    path = tmp_path / f"bad{suffix}"
    path.write_bytes(content)
    with pytest.raises(InputError, match=words.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        state.read_object(path)


@pytest.mark.parametrize("argv, words", [
    (["lab", "missing.ply"], "is not a file"),
    (["lab", "--size", "5"], "size"),
    (["lab", "--host", "::1"], "IPv6"),
])
def test_command_refuses_bad_input_in_one_line(argv, words):
    """One line on stderr and exit 2, before any server starts."""
    result = subprocess.run([sys.executable, "-m", "mitsuba_shade.cli", *argv, "--no-browser", "--port", "0"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in result.stderr


# -- the path-traced panel agrees with the rasterizer ------------------------------------------------------

def test_path_traced_panel_agrees_with_phong_bsdf():
    """After a few passes the path-traced picture's mean luminance difference to the Phong-frequency bsdf
    panel is small, and smaller than to the flat bsdf panel of a coarse sphere (the negative control:
    the comparison can tell frequencies apart). Catches a traced panel of another camera, light or BSDF."""
    from mitsuba_shade.lab import state

    lab = make_lab()
    lab.set_tessellation("icosphere 1")
    traced = lab.start_trace()
    for _ in range(6):
        traced.step()
    assert traced.spp == 6 * state.TRACE_SPP_PER_PASS and np.all(np.isfinite(traced.image))
    assert lab.traced_difference().shape == (SIZE, SIZE)

    def blocks(image):  # 4x4-pixel means: the path tracer's noise averages out, the shading stays
        luminance = image @ state.LUMINANCE
        return luminance.reshape(SIZE // 4, 4, SIZE // 4, 4).mean(axis=(1, 3))

    to_phong = np.abs(blocks(traced.image) - blocks(lab.images["phong", "bsdf"])).mean()
    to_flat = np.abs(blocks(traced.image) - blocks(lab.images["flat", "bsdf"])).mean()
    assert math.isfinite(to_phong) and to_phong < 0.02 and to_phong < 0.7 * to_flat, (to_phong, to_flat)


# -- the page (in-process, as the server builds it) ----------------------------------------------------------

def test_a_drag_shades_only_its_latest_point():
    """Pan events that arrive while the panels are being shaded are merged: three pan events, then the
    server's next tick, shade once, at the last point. Catches a drag that queues one nine-panel update per
    event (the panels would trail the pointer by seconds)."""
    pytest.importorskip("bokeh", reason="the page needs the view extra (Bokeh)")
    from bokeh import events
    from bokeh.document import Document

    from mitsuba_shade.lab import app, state

    doc = Document()
    page = app.Page(doc, state.Lab(size=SIZE))
    fig = page.figures["phong", "classic"]
    shaded = []
    original = page.lab.render
    page.lab.render = lambda panels=state.PANELS: shaded.append(panels) or original(panels)
    for x in (10.0, 20.0, 50.0):
        page.on_panel_event(events.Pan(fig, x=x, y=SIZE / 2))
    assert not shaded  # nothing shaded before the next tick
    for callback in list(doc.session_callbacks):
        doc.remove_next_tick_callback(callback)
        callback.callback()
    expected = make_lab()
    expected.set_light_from_point(50.0, SIZE / 2)
    assert len(shaded) == 1 and page.lab.light == pytest.approx(expected.light)
    assert page.message.text == ""


def test_device_srgb_packing_equals_the_host_table():
    """The panels are packed to sRGB on the device through ``srgb8``'s table: the same bytes as the host
    conversion, for values in range, below 0, above 1, infinite and NaN. Catches an index computed
    differently on the two sides (rounding, clipping, the NaN rule), which shifts levels by one."""
    import mitsuba as mi

    from mitsuba_shade.lab import state

    rng = np.random.default_rng(3)
    image = rng.uniform(-0.2, 1.3, (32, 32, 3)).astype(np.float32)
    image[0, 0] = (np.nan, np.inf, -np.inf)
    image[1, :, 0] = np.linspace(0.0, 1.0, 32)  # every part of the curve, the linear toe included
    host = state.rgba(state.srgb8(np.clip(image, -1e30, 1e30)))  # host: inf read as a huge value
    device = state._packed_srgb(mi.Float(image.ravel()), 32).numpy().reshape(32, 32)
    np.testing.assert_array_equal(device, host)
