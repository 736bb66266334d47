"""The viewer's controls come from the plugins' declarations (and the built-ins' table), never from prose.

What a BSDF is said once, in its declaration; the viewer's menus, controls,
sliders and the checks of values typed into the page read it. The design's
test: a plugin file added to the plugins package appears in the viewer, with
its controls, with no edit to the viewer.
"""

from __future__ import annotations

import importlib.util
import math
import shutil
import textwrap

import numpy as np
import pytest

from mitsuba_shade import _registry
from mitsuba_shade import declaration as d
from mitsuba_shade.compare import lobes
from mitsuba_shade.io import InputError
from mitsuba_shade.view import params, state


def viewer(*specs) -> state.Viewer:
    return state.Viewer([lobes.read_bsdf_argument(s) for s in specs])


def test_every_offered_type_has_its_declared_controls():
    """Every declared BSDF (ours, as discovered, and the built-ins' table) is offered, and its controls are
    its declared parameters, in order, with the declared default, choices and range. Catches a control table
    of the viewer's own that drifts from the declarations (a missing parameter, another default)."""
    declared = _registry.declarations()
    offered = params.offered_types()
    assert set(offered) == {n for n, decl in declared.items() if decl.kind == "bsdf"}
    assert "ward" in offered and "roughplastic" in offered and "timevarying" not in offered  # a texture
    for name in offered:
        decl = declared[name]
        controls = params.parameter_specs(name)
        wanted = [p for p in decl.parameters if decl.applies(p.name)]
        assert [c.name for c in controls] == [p.name for p in wanted], name
        for c, p in zip(controls, wanted):
            assert c.default == p.default and c.choices == tuple(p.choices or ()), (name, p.name)
            assert (c.low, c.high) == ((p.range.low, p.range.high) if p.range else (None, None)), (name, p.name)
            if c.kind in ("float", "int"):
                low, high = c.slider_range()
                assert p.range is None or (p.range.contains(low) and p.range.contains(high)), (name, p.name)


def test_ward_appears_with_its_controls():
    """ward (added as one file) is in the page's menu with a control per declared parameter; its alpha
    sliders are log over the declared fit range; a value outside the declared range is refused with it,
    an allowed one changes the lobe. Catches a plugin missing from the viewer until the viewer is edited."""
    v = state.Viewer()
    assert "ward" in v.types
    v.set_type(1, "ward")
    controls = {c.name: c for c in v.slots[1].controls}
    assert list(controls) == list(_registry.declaration("ward").names)
    assert controls["diffuse_reflectance"].kind == "spectrum" and controls["diffuse_reflectance"].default == 0.5
    for name in ("alpha", "alpha_u", "alpha_v"):  # alpha_u/v share alpha's range, so its slider
        assert controls[name].kind == "float" and controls[name].log
        assert controls[name].slider_range() == (d.WARD_ALPHA_FIT.low, d.WARD_ALPHA_FIT.high)
    with pytest.raises(InputError, match=r"^ward: parameter 'alpha' is 2; allowed: finite values in \(0, 1\]$"):
        v.set_param(1, "alpha", "2")
    before = v.polar()[1][1].copy()
    v.set_param(1, "alpha", "0.3")
    assert not np.allclose(v.polar()[1][1], before)


def test_builtin_bad_value_on_the_command_line_is_refused_like_ours():
    """A spec given to the viewer (not only a page value) passes the declaration's check: roughplastic
    alpha=-1, which Mitsuba loads, is refused as phong's exponent=-1 is. Negative control: alpha=0.3 loads."""
    for spec, parameter in (({"type": "roughplastic", "alpha": -1.0}, "alpha"),
                            ({"type": "phong", "exponent": -1.0}, "exponent"),
                            ({"type": "roughplastic", "distribution": "phong"}, "distribution")):
        with pytest.raises(InputError, match=rf"{spec['type']}: parameter '{parameter}' is"):
            state.Viewer([lobes.BSDFSource("cli", "json", spec)])
    assert state.Viewer([lobes.BSDFSource("cli", "json", {"type": "roughplastic", "alpha": 0.3})]).slots


def test_a_setting_shows_the_controls_it_allows():
    """cooktorrance's int_ior is declared only with fresnel=dielectric: no control for it with the default
    conductor Fresnel; choosing dielectric adds it and drops eta/k (controls and spec), choosing conductor
    again drops int_ior from the spec. Catches controls for parameters the plugin refuses in that setting."""
    v = viewer("cooktorrance:alpha=0.2")
    names = lambda: [c.name for c in v.slots[0].controls]  # noqa: E731
    assert "eta" in names() and "int_ior" not in names() and "f0" not in names()
    v.set_param(0, "eta", "1.5")
    v.set_param(0, "fresnel", "dielectric")
    assert "int_ior" in names() and "eta" not in names() and "eta" not in v.slots[0].spec
    v.set_param(0, "int_ior", "1.7")
    v.set_param(0, "fresnel", "conductor")
    assert "int_ior" not in v.slots[0].spec and "eta" in names()


#: A plugin file written against the documented declaration: a Lambertian scaled by a gain. Its prose
#: deliberately disagrees with its declaration (a range, a default, a word in literal quotes), so a
#: viewer that read the docstring would show other controls.
NEW_PLUGIN = textwrap.dedent('''
    """A Lambertian times a gain (a test plugin).

    The prose says the gain is in [0, 100] (Default: 7), with ``loud`` as a mode.
    """

    from typing import NamedTuple

    import drjit as dr
    import mitsuba as mi

    from mitsuba_shade import _params, _plugin
    from mitsuba_shade import declaration as d
    from mitsuba_shade.brdf import lambert

    DECLARATION = d.Declaration(
        name="gainlambert", kind="bsdf", class_name="GainLambertBSDF",
        parameters=(
            d.Parameter("reflectance", "spectrum", 0.5, d.REFLECTANCE, differentiable=True),
            d.Parameter("gain", "float", 1.0, d.Range(0.5, 2.0)),
            d.Parameter("mode", "string", "plain", choices=("plain", "half")),
        ),
    )


    class Setup(NamedTuple):
        enabled: bool
        albedo: object


    class GainLambertBSDF(_plugin.plugin_base()):
        declaration = DECLARATION
        plugin_name = DECLARATION.name

        def __init__(self, props):
            super().__init__(props)
            self.m_reflectance = _params.read(props, DECLARATION, "reflectance")
            half = _params.read(props, DECLARATION, "mode") == "half"
            self.m_gain = _params.read(props, DECLARATION, "gain") * (0.5 if half else 1.0)
            self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components = [self.m_flags]

        def _setup(self, ctx, si, active):
            return Setup(ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0),
                         self.m_reflectance.eval(si, active) * self.m_gain)

        def _eval_pdf(self, ctx, si, wo, setup, active, want_pdf=True):
            active = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
            return dr.select(active, lambert.eval(setup.albedo, wo), 0.0), dr.select(active, lambert.pdf(wo), 0.0)

        def _sample(self, ctx, si, sample1, sample2, setup, active):
            wo, pdf = lambert.sample(sample2)
            active = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (pdf > 0)
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo, bs.pdf, bs.eta = wo, pdf, 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = mi.UInt32(0)
            return bs, dr.select(active, setup.albedo, 0.0)

        def _diffuse_reflectance(self, si, active):
            return self.m_reflectance.eval(si, active) * self.m_gain

        def traverse(self, callback):
            callback.put("reflectance", self.m_reflectance, mi.ParamFlags.Differentiable)

        def to_string(self):
            return f"GainLambertBSDF[gain={self.m_gain}]"
''')


@pytest.fixture
def plugins_with_a_new_file(tmp_path, monkeypatch):
    """A copy of the plugins package with one more plugin file, made the registry's package: discovered by
    ``_registry.discover`` and registered by ``_registry.register`` as the installed package is."""
    installed = importlib.util.find_spec(_registry.PACKAGE).submodule_search_locations[0]
    copy = tmp_path / "plugins_copy"
    shutil.copytree(installed, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "gainlambert.py").write_text(NEW_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    bsdfs, textures, modules = _registry.discover("plugins_copy")
    for name, value in (("PLUGINS", bsdfs), ("TEXTURES", textures), ("MODULES", modules),
                        ("_declarations", {}), ("_registered", {})):
        monkeypatch.setattr(_registry, name, value)
    _registry.register()  # what a variant switch does: every discovered plugin's factory
    return "gainlambert"


def test_a_new_plugin_file_appears_in_the_viewer(plugins_with_a_new_file):
    """The new file's plugin is in the page's menu with its declared controls (not its docstring's: the
    negative control, whose range [0, 100], default 7 and word ``loud`` must not appear), it loads there,
    a gain of 2 doubles its lobe, and a gain outside the declared range is refused with it. Catches a
    viewer that needs an edit (a table naming the plugin) for each new plugin, or that reads prose."""
    name = plugins_with_a_new_file
    v = state.Viewer()
    assert name in v.types and "ward" in v.types and "phong" in v.types
    v.set_type(1, name)
    controls = {c.name: c for c in v.slots[1].controls}
    assert list(controls) == ["reflectance", "gain", "mode"]
    gain = controls["gain"]
    assert (gain.kind, gain.default, gain.low, gain.high, gain.log) == ("float", 1.0, 0.5, 2.0, False)
    assert gain.slider_range() == (0.5, 2.0)
    assert controls["mode"].kind == "choice" and controls["mode"].choices == ("plain", "half")
    assert controls["reflectance"].kind == "spectrum" and controls["reflectance"].default == 0.5
    before = v.polar()[1][1].copy()
    assert v.set_param(1, "gain", "2") in ("warm", "new")
    np.testing.assert_allclose(v.polar()[1][1], 2 * before, rtol=1e-5, atol=1e-7)
    with pytest.raises(InputError, match=r"^gainlambert: parameter 'gain' is 7; allowed: a finite number in \[0.5, 2\]$"):
        v.set_param(1, "gain", "7")
    with pytest.raises(InputError, match="allowed: plain, half"):
        v.set_param(1, "mode", "loud")
    v.set_param(1, "mode", "half")
    np.testing.assert_allclose(v.polar()[1][1], before, rtol=1e-5, atol=1e-7)  # gain 2 x half


def test_a_new_plugin_file_gets_its_widgets_on_the_page(plugins_with_a_new_file):
    """On the Bokeh page (driven from Python), choosing the new plugin builds a slider for its gain over the
    declared range and a menu of its modes."""
    try:
        from bokeh.document import Document
    except ImportError:
        pytest.skip("the viewer's page needs Bokeh: .venv/bin/python -m pip install -e '.[view]'")
    from mitsuba_shade.view import app

    doc = Document()
    page = app.Page(doc, viewer("phong:exponent=30"))
    page.on_type(0, plugins_with_a_new_file)
    slider = doc.select_one({"name": "param_gain_slider"})
    assert (slider.start, slider.end, slider.value) == (0.5, 2.0, 1.0)
    assert doc.select_one({"name": "param_mode_select"}).options == ["plain", "half"]
    assert math.isclose(float(doc.select_one({"name": "param_gain_text"}).value), 1.0)
