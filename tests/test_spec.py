"""The one BSDF-argument parser (`mitsuba_shade.spec`): the number rule, spec-or-path, every command through it.

Bad input: before the fix a 400-digit number in a ``TYPE:name=value`` spec gave "unexpected
OverflowError" (``int(float(...))``, a traceback-class error, exit status 1) in ``lobes``,
``merl tabulate`` and ``view``; ``fit`` said "File name too long" (the spec was taken for a path
and handed to the OS first); ``alpha=1e999`` reached ``roughconductor``, which took it and gave
NaN metrics. The fuzz tests (hypothesis) feed random text and random specs and accept only a
valid result or a one-line :class:`InputError`.
"""

import importlib.util
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mitsuba_shade import spec
from mitsuba_shade.cli import main
from mitsuba_shade.compare import lobes
from mitsuba_shade.io import InputError
from mitsuba_shade.view import params

HUGE = "1" * 400  # beyond the float range: float() gives inf, int(float()) raises OverflowError
#: Enough random cases to meet the odd characters (NUL, newline, unicode digits) in a second or two.
FUZZ_EXAMPLES = 200
FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                derandomize=True)
#: Whole JSON documents cost more each (a file written and read): fewer of them.
FUZZ_FILES = settings(FUZZ, max_examples=80)


def _one_line_error(call):
    with pytest.raises(InputError) as caught:
        call()
    message = str(caught.value)
    assert "\n" not in message and "\r" not in message, message
    return message


# --- the number rule ---------------------------------------------------------------------------

@pytest.mark.parametrize("text", [HUGE, "-" + HUGE, "1e999", "inf", "-Infinity", 10 ** 400, float("inf")])
def test_numbers_beyond_the_float_range_are_one_message(text):
    """Every too-large number, as text or as a Python number, gives the one message. Before: OverflowError
    (``float(10**400)``, ``int(float(HUGE))``) or inf passed on."""
    message = _one_line_error(lambda: spec.to_number(text, "parameter 'alpha'"))
    assert message.startswith("parameter 'alpha' is inf/too large") and "allowed: a finite number" in message


def test_the_number_rule_keeps_finite_numbers_and_refuses_the_rest():
    """The positive control: the largest float and integers pass unchanged; nan, bool and words do not."""
    assert spec.to_number("1.7976931348623157e308", "x") == 1.7976931348623157e308
    assert spec.to_number(" -2.5 ", "x") == -2.5 and spec.to_number(7, "x") == 7.0
    assert "is nan" in _one_line_error(lambda: spec.to_number("nan", "x"))
    assert "expected a number" in _one_line_error(lambda: spec.to_number(True, "x"))
    assert "'abc' is not a number" in _one_line_error(lambda: spec.to_number("abc", "x"))


def test_the_viewer_reads_page_numbers_by_the_same_rule():
    """The viewer's own value parsing (parse_number, parse_spectrum, parse_value) uses the rule: a 400-digit
    integer from the page was ``float(10**400)``, an OverflowError, the viewer's "internal error" path."""
    assert "is inf/too large" in _one_line_error(lambda: params.parse_number("alpha", 10 ** 400))
    assert "is inf/too large" in _one_line_error(lambda: params.parse_spectrum("diffuse_reflectance", f"0.1 {HUGE} 0"))
    bands = params.ParamSpec("bands", "int", 4, 1, 16)
    assert "is inf/too large" in _one_line_error(lambda: params.parse_value(bands, HUGE))
    assert params.parse_value(bands, "5") == 5  # the positive control


# --- TYPE:name=value ----------------------------------------------------------------------------

def test_spec_values_are_typed():
    assert spec.parse_bsdf_spec("toon:bands=4,smooth=0.1,lobe=mirror,sample_visible=False") == {
        "type": "toon", "bands": 4, "smooth": 0.1, "lobe": "mirror", "sample_visible": False}
    assert spec.parse_bsdf_spec("merl:filename=gold.binary") == {"type": "merl", "filename": "gold.binary"}
    assert lobes.parse_bsdf_spec is spec.parse_bsdf_spec  # the old name stays importable


@pytest.mark.parametrize("text, message", [
    (f"roughconductor:alpha={HUGE}", "parameter 'alpha' is inf/too large"),
    ("roughconductor:alpha=1e999", "parameter 'alpha' is inf/too large (1e999)"),
    ("diffuse:reflectance=nan", "parameter 'reflectance' is nan"),
    (f"toon:bands={HUGE}", "parameter 'bands' is inf/too large"),
    ("phong:exponent=1,exponent=2", "parameter 'exponent' is given twice"),
    ("phong:type=diffuse", "'type' is not a parameter name"),
    ("phong:exp onent=3", "'exp onent' is not a parameter name"),
    ("phong:exponent", "'exponent' is not name=value"),
    ("3phong:exponent=1", "must look like type:name=value"),
])
def test_bad_specs_are_one_line_errors(text, message):
    """Before: OverflowError (the first, fourth), inf/nan handed to Mitsuba (second, third), a silent
    last-one-wins (fifth), the BSDF type replaced by a parameter (sixth)."""
    assert message in _one_line_error(lambda: spec.parse_bsdf_spec(text))


def test_spec_or_path_is_decided_on_the_text(tmp_path, monkeypatch):
    """A ``TYPE:`` spec is never handed to the file system, whatever its length or suffix; before, fit
    called ``is_dir()`` on it first ("File name too long"). A file name stays a file."""
    monkeypatch.chdir(tmp_path)
    assert spec.looks_like_spec("merl:filename=gold.binary") and not spec.looks_like_spec("/tmp/a.xml")
    assert spec.read_bsdf_argument("phong:exponent=3.xml").kind == "spec"
    (tmp_path / "p.xml").write_text('<bsdf type="phong"/>')
    assert spec.read_bsdf_argument("p.xml").kind == "xml"
    assert "File name too long" in _one_line_error(lambda: spec.read_bsdf_argument("x" * 400 + ".xml"))
    assert "does not exist" in _one_line_error(lambda: spec.read_bsdf_argument("nul\0.json"))


def test_spec_files_follow_the_number_rule(tmp_path):
    """JSON's NaN/Infinity/1e999 and a huge integer, and XML's ``<float value="1e999">``, are refused by the
    same rule; before, json.loads gave inf (and a 5000-digit integer a ValueError traceback) and the XML
    value reached the plugin."""
    for i, text in enumerate(['{"type": "roughconductor", "alpha": 1e999}', '{"type": "diffuse", "x": NaN}',
                              '{"type": "toon", "bands": ' + "9" * 5000 + "}"]):
        path = tmp_path / f"s{i}.json"
        path.write_text(text)
        message = _one_line_error(lambda: spec.read_bsdf_argument(str(path)))
        assert "allowed: a finite number" in message, message
    xml = tmp_path / "s.xml"
    xml.write_text('<bsdf type="roughconductor"><float name="alpha" value="1e999"/></bsdf>')
    assert "<float name=\"alpha\"> is inf/too large" in _one_line_error(lambda: spec.read_bsdf_argument(str(xml)))
    good = tmp_path / "good.json"  # the positive control
    good.write_text('{"type": "toon", "bands": 4, "smooth": 0.25}')
    assert spec.read_bsdf_argument(str(good)).content == {"type": "toon", "bands": 4, "smooth": 0.25}


# --- every command goes through it ------------------------------------------------------------

COMMANDS = [
    ["lobes", "{spec}", "diffuse", "-o", "{tmp}/l.png"],
    ["merl", "tabulate", "{spec}", "-o", "{tmp}/t.binary"],
    ["fit", "{spec}", "--model", "phong", "--json", "{tmp}/f.json"],
    ["fit", "diffuse", "--model", "cooktorrance:distribution=beckmann,{name}={huge}"],
    pytest.param(["view", "--no-browser", "{spec}"],
                 marks=pytest.mark.skipif(importlib.util.find_spec("bokeh") is None, reason="needs the view extra")),
]


@pytest.mark.parametrize("argv", COMMANDS)
def test_every_command_refuses_a_huge_number_in_one_line(argv, tmp_path, capsys):
    """lobes, merl tabulate, fit (target and --model) and view: exit 2, the one message, nothing written."""
    fill = {"spec": f"roughconductor:alpha={HUGE}", "tmp": str(tmp_path), "name": "eta", "huge": HUGE}
    assert main([a.format(**fill) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mitsuba-shade: error: ") and err.count("\n") == 1, err
    assert "is inf/too large" in err and "allowed: a finite number" in err, err
    assert list(tmp_path.iterdir()) == []


# --- fuzz -----------------------------------------------------------------------------------

def _check_result(result: dict):
    assert isinstance(result["type"], str) and result["type"]
    for name, value in result.items():
        assert isinstance(name, str)
        assert isinstance(value, (bool, int, float, str)), (name, value)
        if isinstance(value, float):
            assert math.isfinite(value), (name, value)


@FUZZ
@given(st.text(max_size=120))
def test_random_text_gives_a_spec_or_a_one_line_error(text):
    try:
        result = spec.parse_bsdf_spec(text)
    except InputError as exc:
        assert "\n" not in str(exc) and "\r" not in str(exc), str(exc)
    else:
        _check_result(result)


NAMES = st.sampled_from(["alpha", "exponent", "bands", "eta", "filename", "type", "a.b", "", "x y", "é"])
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10 ** 500, max_value=10 ** 500).map(str),
    st.sampled_from(["true", "False", "inf", "-nan", "1e999", "1_000", "٣", "0x10", "Au", "", "=", "a=b"]),
    st.text(max_size=12))


@FUZZ
@given(st.sampled_from(["phong", "toon", "roughconductor", "x_1", "", "9a", "ph ong"]),
       st.lists(st.tuples(NAMES, VALUES), max_size=5))
def test_random_specs_give_a_spec_or_a_one_line_error(kind, items):
    """Specs built from plausible pieces: each number is kept finite and typed, or refused in one line."""
    text = kind + ":" + ",".join(f"{n}={v}" for n, v in items)
    try:
        result = spec.parse_bsdf_spec(text)
    except InputError as exc:
        assert "\n" not in str(exc), str(exc)
        return
    _check_result(result)
    for name, value in items:  # a number is taken as float() reads it (the last word of the item)
        if name in result and spec.looks_like_number(value.strip()) and not isinstance(result[name], bool):
            assert result[name] == float(value.strip())


@FUZZ_FILES
@given(st.text(max_size=300))
def test_random_arguments_and_json_files_give_a_source_or_a_one_line_error(tmp_path_factory, text):
    """read_bsdf_argument on random text (paths included: NUL, very long names) and on a JSON file of
    random content: a BSDFSource or a one-line InputError, never another exception."""
    try:
        spec.read_bsdf_argument(text)
    except InputError as exc:
        assert "\n" not in str(exc), str(exc)
    path = tmp_path_factory.mktemp("fuzz") / "spec.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        source = spec.read_bsdf_argument(str(path))
    except InputError as exc:
        assert "\n" not in str(exc), str(exc)
    else:
        json.dumps(source.content, allow_nan=False)  # finite numbers only


JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(allow_nan=True, allow_infinity=True),
              st.integers(min_value=-10 ** 400, max_value=10 ** 400), st.text(max_size=8)),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=8)


@FUZZ_FILES
@given(st.dictionaries(st.text(max_size=8), JSON_VALUES, max_size=4), st.sampled_from(["phong", 3, None]))
def test_random_json_spec_files_give_finite_numbers_or_a_one_line_error(tmp_path_factory, entries, kind):
    """JSON documents with NaN, Infinity (as json.dumps writes them) and 400-digit integers anywhere: the
    source holds only finite numbers, or the file is refused in one line."""
    path = tmp_path_factory.mktemp("fuzz") / "spec.json"
    path.write_text(json.dumps({**entries, "type": kind}))
    try:
        source = spec.read_bsdf_argument(str(path))
    except InputError as exc:
        assert "\n" not in str(exc), str(exc)
    else:
        json.dumps(source.content, allow_nan=False)  # raises ValueError on any inf or nan left in it
        assert all(abs(v) < 2 ** 1024 for v in _numbers(source.content))


def _numbers(value):
    if isinstance(value, dict):
        value = list(value.values())
    if isinstance(value, list):
        return [n for v in value for n in _numbers(v)]
    return [value] if isinstance(value, (int, float)) and not isinstance(value, bool) else []


def test_a_json_null_is_refused_before_mitsuba_sees_it(tmp_path):
    """Bug caught: ``{"type": "phong", "exponent": null}`` reached ``mi.load_dict``, which takes None and
    crashes the whole process (a segfault, found by the snippet fuzz test). It runs in a subprocess so that
    a regression fails this test instead of killing the suite."""
    import subprocess
    import sys

    for text in ('{"type": "phong", "exponent": null}', '{"type": "phong", "x": [1, null]}'):
        path = tmp_path / "null.json"
        path.write_text(text)
        run = subprocess.run([sys.executable, "-m", "mitsuba_shade.cli", "lobes", str(path), "--theta", "0",
                              "-o", str(tmp_path / "lobes.png")], capture_output=True, text=True, timeout=300)
        assert run.returncode == 2, (run.returncode, run.stderr[-2000:])
        assert run.stderr.count("\n") == 1 and "is null" in run.stderr, run.stderr
        assert not (tmp_path / "lobes.png").exists()
    # control: the same file with a number loads and plots
    path.write_text('{"type": "phong", "exponent": 30}')
    assert lobes.read_bsdf_argument(str(path)).content["exponent"] == 30
