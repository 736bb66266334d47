"""The plugin declarations: one per plugin, read by the registry, the
load-time validation and :func:`validate_spec`; the docstring table agrees.

Grouped by property: the docstring agrees with the declaration, the
declaration agrees with what the plugin does, discovery, spec validation
(built-ins too), and one-line messages for a wrong kind of value."""

import ast
import importlib.util
import textwrap

import mitsuba as mi
import pytest

from mitsuba_shade import _registry, declaration as d
from mitsuba_shade.brdf import microfacet, phong as phong_math, toon as toon_math
from mitsuba_shade.io import mitsuba_error_message

OURS = sorted(_registry.MODULES)


def _doc_of(name):
    """The plugin module's docstring, read from its source (the module runs only per variant)."""
    spec = importlib.util.find_spec(_registry.MODULES[name])
    return ast.get_docstring(ast.parse(spec.loader.get_source(spec.name)), clean=False)


# --- the docstring's table and the declaration -------------------------------

@pytest.mark.parametrize("name", OURS)
def test_docstring_table_agrees_with_the_declaration(name):
    """Catches a parameter added, renamed or re-defaulted in one place only
    (the viewer and the docs read the table, the plugin the declaration)."""
    problems = d.docstring_disagreements(_doc_of(name), _registry.declaration(name))
    assert problems == []


def test_docstring_check_rejects_each_kind_of_drift():
    """Negative controls: the comparison must see a wrong default, a missing
    or extra name, a wrong differentiable flag and a lost (Required)."""
    doc = _doc_of("phong")
    decl = _registry.declaration("phong")
    wrong_default = d.replace(decl, parameters=tuple(
        d.replace(p, default=40.0) if p.name == "exponent" else p for p in decl.parameters))
    assert any("exponent: declared default 40" in m for m in d.docstring_disagreements(doc, wrong_default))
    # 3 is a prefix of 30: the match must be on the whole number.
    prefix = d.replace(decl, parameters=tuple(
        d.replace(p, default=3.0) if p.name == "exponent" else p for p in decl.parameters))
    assert d.docstring_disagreements(doc, prefix)
    extra = d.replace(decl, parameters=decl.parameters + (d.Parameter("shininess", "float", 1.0),))
    assert any("shininess" in m for m in d.docstring_disagreements(doc, extra))
    fewer = d.replace(decl, parameters=decl.parameters[1:])
    assert any("not declared: diffuse_reflectance" in m for m in d.docstring_disagreements(doc, fewer))
    flag = d.replace(decl, parameters=tuple(
        d.replace(p, differentiable=False) if p.name == "exponent" else p for p in decl.parameters))
    assert any("differentiable" in m for m in d.docstring_disagreements(doc, flag))
    merl = _registry.declaration("merl")
    optional = d.replace(merl, parameters=tuple(d.replace(p, required=False) for p in merl.parameters))
    assert any("filename" in m for m in d.docstring_disagreements(_doc_of("merl"), optional))


# --- the declaration and what the plugin does --------------------------------

@pytest.mark.parametrize("name", [n for n in OURS if n != "merl"])  # merl has no default to load
def test_declared_defaults_are_the_loaded_defaults(name):
    """Every uniform default the declaration states is the value the plugin
    holds when loaded without parameters (traverse), so the tools that read
    the declaration start from what the plugin really does."""
    decl = _registry.declaration(name)
    loaded = mi.load_dict({"type": name}) if decl.kind == "bsdf" else \
        mi.load_dict({"type": "diffuse", "reflectance": {"type": name}})
    params = mi.traverse(loaded)
    prefix = "" if decl.kind == "bsdf" else "reflectance."
    checked = 0
    for p in decl.parameters:
        key = f"{prefix}{p.name}.value"
        if p.kind in ("spectrum", "texture") and isinstance(p.default, float) and key in params.keys():
            assert float(params[key][0]) == pytest.approx(p.default), key
            checked += 1
    assert checked >= 1  # the comparison must not pass vacuously


def _out_of_range_cases():
    cases = []
    for name in OURS:
        if name == "merl":
            continue
        decl = _registry.declaration(name)
        for p in decl.parameters:
            if p.range is None or p.kind not in ("float", "int", "texture", "spectrum"):
                continue
            setting = {p.only_with[0]: p.only_with[1]} if p.only_with else {}
            low = p.range.low if p.range.low_open else p.range.low - 1.0
            cases.append((name, p.name, low, setting))
            if p.range.high != float("inf"):
                cases.append((name, p.name, p.range.high * 1.01 + 1.0, setting))
    return cases


@pytest.mark.parametrize("name, parameter, value, setting", _out_of_range_cases())
def test_a_value_outside_the_declared_range_is_refused_at_load_and_by_validate_spec(name, parameter, value,
                                                                                   setting):
    """The plugin's load-time check and validate_spec read one range: a value
    just outside it is refused by both, each naming the plugin and the parameter."""
    spec = {"type": name, parameter: value, **setting}
    if _registry.declaration(name).kind == "texture":
        spec = {"type": "diffuse", "reflectance": spec}
    with pytest.raises(RuntimeError) as loaded:
        mi.load_dict(spec)
    assert f"{name}: parameter '{parameter}'" in mitsuba_error_message(loaded.value)
    with pytest.raises(d.SpecError) as validated:
        _registry.validate_spec({"type": name, parameter: value, **setting})
    assert (validated.value.plugin, validated.value.parameter) == (name, parameter)


def test_the_clamps_of_brdf_come_from_the_table_of_ranges():
    """One table: the evaluation clamps and the load-time bounds are the same numbers."""
    assert microfacet.ALPHA_MAX == d.ALPHA.high == d.ALPHA_CLAMP[1]
    assert phong_math.EXPONENT_MAX == d.EXPONENT.high
    assert toon_math.MAX_BANDS == d.BANDS.high


def test_fittable_parameters_follow_the_settings():
    """cooktorrance fits alpha, eta, k as a conductor and alpha, f0, the base
    with Schlick (the order mitsuba_shade.fit uses); phong its three."""
    ct = _registry.declaration("cooktorrance")
    assert [p.name for p in ct.fittable()] == ["alpha", "eta", "k"]
    assert [p.name for p in ct.fittable(fresnel="schlick")] == ["alpha", "f0", "diffuse_reflectance"]
    assert [p.name for p in ct.fittable(fresnel="dielectric")] == ["alpha", "specular_reflectance",
                                                                    "diffuse_reflectance"]
    assert {p.name for p in _registry.declaration("phong").fittable()} == {
        "exponent", "diffuse_reflectance", "specular_reflectance"}


# --- discovery ------------------------------------------------------------------

def test_registry_is_derived_from_the_declarations():
    """PLUGINS/TEXTURES list exactly the declared modules, with the class each declares."""
    for name in OURS:
        decl = _registry.declaration(name)
        table = _registry.TEXTURES if decl.kind == "texture" else _registry.PLUGINS
        assert table[name] == decl.class_name
        assert _registry.plugin_class(name).__name__ == decl.class_name
    assert set(_registry.PLUGINS) | set(_registry.TEXTURES) == set(OURS)


def test_a_new_plugin_file_is_discovered(tmp_path, monkeypatch):
    """Adding a plugin is one file: a package with one declared module (and
    one undeclared helper) yields exactly that plugin."""
    package = tmp_path / "extra_plugins"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "helper.py").write_text("X = 1\n")
    (package / "mine.py").write_text(textwrap.dedent('''
        from mitsuba_shade import declaration as d

        DECLARATION = d.Declaration(
            name="mine", kind="bsdf", class_name="MineBSDF",
            parameters=(d.Parameter("reflectance", "spectrum", 0.5),),
        )
        PLUGIN = DECLARATION.name
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    bsdfs, textures, modules = _registry.discover("extra_plugins")
    assert bsdfs == {"mine": "MineBSDF"} and textures == {} and modules == {"mine": "extra_plugins.mine"}


# --- spec validation against a built-in's declaration ---------------------------

def test_validate_spec_refuses_what_mitsuba_accepts():
    """roughplastic alpha=-1 loads in Mitsuba (NaN lobes later); the
    declaration refuses it with plugin, parameter and what is allowed."""
    mi.load_dict({"type": "roughplastic", "alpha": -1.0})  # the gap this closes
    with pytest.raises(d.SpecError, match=r"^roughplastic: parameter 'alpha' is -1; allowed: finite values in "
                                          r"\(0, 100\]$") as error:
        d.validate_spec({"type": "roughplastic", "alpha": -1.0})
    assert error.value.parameter == "alpha"


@pytest.mark.parametrize("spec", [
    {"type": "roughplastic", "alpha": 0.3, "distribution": "GGX", "nonlinear": True},
    {"type": "roughconductor", "alpha_u": 0.1, "alpha_v": 0.3, "material": "Au"},
    {"type": "plastic", "diffuse_reflectance": {"type": "rgb", "value": [0.2, 0.4, 0.9]}, "int_ior": "bk7"},
    {"type": "diffuse", "reflectance": {"type": "bitmap", "filename": "any.png"}},
    {"type": "measured", "filename": "x.bsdf"},
])
def test_validate_spec_accepts_good_built_in_specs(spec):
    """Negative control: valid specs pass (a texture's values are left to the loader)."""
    assert d.validate_spec(spec) is spec


@pytest.mark.parametrize("spec, parameter", [
    ({"type": "roughplastic", "distribution": "phong"}, "distribution"),
    ({"type": "roughplastic", "alpah": 0.1}, "alpah"),
    ({"type": "roughconductor", "sample_visible": "false"}, "sample_visible"),
    ({"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 1.5, 0.5]}}, "reflectance"),
    ({"type": "plastic", "int_ior": 0.0}, "int_ior"),
    ({"type": "measured"}, "filename"),
])
def test_validate_spec_names_the_bad_parameter(spec, parameter):
    with pytest.raises(d.SpecError) as error:
        d.validate_spec(spec)
    assert error.value.parameter == parameter
    assert str(error.value).startswith(f"{spec['type']}: parameter '{parameter}'")


# --- a texture given for a plain parameter: a one-line message -----------------

#: A texture whose repr spans lines (as a nested timevarying's does): its last line alone said nothing.
_NESTED = {"type": "timevarying", "start": 0.0, "end": 1.0, "offset": {"type": "uniform", "value": 0.0}}


@pytest.mark.parametrize("plugin, parameter", [
    ("toon", "bands"), ("toon", "smooth"), ("toon", "highlight_size"), ("merl", "filename"),
    ("timevarying", "steepness"),
])
def test_a_texture_for_a_plain_parameter_is_named_in_one_line(plugin, parameter):
    """Cause: the message showed the texture's repr, which spans lines; a
    command shows the loader error's last line, which was only its tail
    ("...offset=UniformSpectrum[value=[0]]]; allowed: ..."). Now the message
    is one line and names the plugin, the parameter, the texture and what is allowed."""
    spec = {"type": plugin, parameter: dict(_NESTED)}
    if plugin == "timevarying":
        spec = {"type": "diffuse", "reflectance": {**spec, "curve": "sigmoid"}}
    with pytest.raises(RuntimeError) as error:
        mi.load_dict(spec)
    shown = mitsuba_error_message(error.value)
    assert f"{plugin}: parameter '{parameter}' is a texture (" in shown
    assert "allowed:" in shown and "offset=" not in shown
