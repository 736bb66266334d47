"""The viewer's parameter controls, the checks of values sent by the page, and the file rule.

Nothing here imports Bokeh; the functions are pure and unit-testable.

Controls
    Every control comes from the BSDF's declaration
    (:func:`mitsuba_shade._registry.declaration`: a plugin module's
    ``DECLARATION``, or the table of Mitsuba's built-ins in
    :data:`mitsuba_shade.declaration.BUILTINS`), never from its prose: the
    control's kind (:func:`control_kind`), default, allowed range, choices and
    slider (:func:`slider_of`). A plugin file added to the plugins package is
    offered by the page (:func:`offered_types`) with its controls, with no
    edit here. A parameter allowed only with a setting (``only_with``:
    cooktorrance's ``int_ior`` with ``fresnel=dielectric``) gets a control
    only while that setting holds.

Sliders
    A number's slider is derived from its declaration by one rule
    (:func:`slider_of`): a fitted parameter with a log mapping slides
    log-uniformly over its fit bounds (the useful range, e.g. the phong
    exponent over [1e-2, 1e5], though 1e6 is allowed; ``alpha_u`` as ``alpha``,
    whose range it shares); a range spanning more
    than :data:`LOG_RATIO` slides in log10 units (from :data:`LOG_DECADES`
    decades below the top where the range starts at 0); an integer slides
    linearly over at most :data:`INT_SLIDER_SPAN` values; any other range
    slides linearly, one step inside an open end. The text field beside it
    takes every allowed value.

Values from the page
    Everything the page sends is text or a number and is parsed here
    (``float()``, a fixed list of choices); nothing is evaluated. NaN and Inf
    are refused for every number. A value is then accepted only if the spec
    passes :func:`mitsuba_shade._registry.validate_spec` (the declared ranges
    and choices: a built-in's meaningless value, ``roughplastic`` with
    ``alpha = -1`` which Mitsuba takes silently, is refused as a plugin's is)
    and the BSDF loads with it (:func:`load_checked`, the plugins' own
    load-time checks and their ``ParameterError`` message).

Files
    :class:`FileRule`: a BSDF that reads a file (a parameter declared of kind
    ``file``: ``measured``, ``merl``) may only read a file named on the command line or
    one inside a folder given with ``--data``; every other path (``..``,
    symbolic links leading out included, as paths are resolved first) is
    refused before Mitsuba opens it. A relative path is a command-line file
    (relative to the working directory) or one inside a ``--data`` folder. The
    page offers the allowed files with the suffix of the BSDF type
    (:data:`FILE_SUFFIXES`: ``.binary`` for ``merl``, ``.bsdf`` for
    ``measured``) in a menu beside the file's text field.
"""

from __future__ import annotations

import math
import re
import xml.sax.saxutils
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi

from mitsuba_shade import _registry
from mitsuba_shade import declaration as _declaration
from mitsuba_shade.brdf import colour
from mitsuba_shade.io import InputError, mitsuba_error_message
from mitsuba_shade.spec import to_number

#: Kinds of control: a number slider (+ text), an integer slider, a colour (spectrum), a choice, a file, a boolean.
KINDS = ("float", "int", "spectrum", "choice", "file", "bool", "text")
#: A declared range whose high end is more than this many times its low end gets a log10 slider.
LOG_RATIO = 100.0
#: A range from 0 wider than the unit interval gets a log10 slider over the top this many decades.
LOG_DECADES = 5
#: An integer's slider spans at most this many values above its low end (toon's bands: 1 to 17 of 4096).
INT_SLIDER_SPAN = 16
#: Steps of a slider over its length.
SLIDER_STEPS = 200


@dataclass(frozen=True)
class ParamSpec:
    """One parameter's control: ``kind`` (:data:`KINDS`), default, allowed range, slider and choices.

    ``low``/``high``/``low_open``: the declared range (``None``: none);
    ``slider``: ``(low, high)`` of the slider in the value's units and
    ``log`` its scale (:func:`slider_of`); ``parameter``: the declared
    :class:`mitsuba_shade.declaration.Parameter` (``None`` for a parameter
    of an undeclared type, given on the command line).
    """

    name: str
    kind: str
    default: object = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    log: bool = False
    choices: tuple = ()
    slider: tuple | None = None
    parameter: object = field(default=None, compare=False, repr=False)

    def slider_range(self) -> tuple[float, float]:
        """The slider's (low, high) in the value's units (the slider itself moves in log10 units when ``log``)."""
        if self.slider is not None:
            return self.slider
        return (0.0 if self.low is None else self.low), (1.0 if self.high is None else self.high)

    def slider_scale(self) -> tuple[float, float, float, bool]:
        """``(start, end, step, log)`` of the slider itself: in log10 units where ``log`` (and the low end
        positive), else in the value's units. The page's slider is built from it and a position it sends is
        mapped back by :meth:`slider_value`, so the two cannot disagree."""
        low, high = self.slider_range()
        if self.log and low > 0:
            start, end = math.log10(low), math.log10(high)
            return start, end, (end - start) / SLIDER_STEPS, True
        return float(low), float(high), 1 if self.kind == "int" else (high - low) / SLIDER_STEPS, False

    def slider_value(self, position) -> float | int:
        """The parameter value at a slider ``position`` the page sent; :class:`InputError` unless it is a
        finite number inside the slider (a real slider cannot leave it; a crafted message can, and
        ``10 ** 1e308`` would overflow)."""
        start, end, _, log = self.slider_scale()
        name = f"slider of '{self.name}'" + (" (log10)" if log else "")
        where = parse_number(name, position)
        slack = SLIDER_SLACK * (end - start)  # a step's rounding in the browser may land a hair past an end
        where = min(max(where, start), end) if start - slack <= where <= end + slack else where
        where = parse_in_range(name, where, start, end)
        value = 10.0 ** where if log else where
        return int(round(value)) if self.kind == "int" else value


#: Slider positions this fraction of the slider's length past an end are taken as that end.
SLIDER_SLACK = 1e-9


def declared(bsdf_type: str) -> _declaration.Declaration | None:
    """The declaration of ``bsdf_type`` (ours or a built-in's), or ``None`` for an undeclared type."""
    try:
        return _registry.declaration(bsdf_type)
    except KeyError:
        return None


def offered_types() -> list[str]:
    """The BSDF types the page offers in its menus (besides those named on the command line): every
    declared BSDF, our plugins (as the registry discovers them) first, then Mitsuba's built-ins."""
    return [name for name, d in _registry.declarations().items() if d.kind == "bsdf"]


def control_kind(p: _declaration.Parameter) -> str:
    """The control of a declared parameter: a menu for a string with choices, a number for a ``texture``
    (a scalar that may vary; the page sets a uniform value), else the declared kind."""
    if p.choices is not None:
        return "choice"
    return {"texture": "float", "string": "text"}.get(p.kind, p.kind)


def slider_of(p: _declaration.Parameter, declaration: _declaration.Declaration | None = None
              ) -> tuple[tuple[float, float] | None, bool]:
    """``((low, high), log)``: the slider of a declared number parameter (see the module docstring).

    A parameter without a fit of its own takes the log fit of a parameter of
    ``declaration`` with the same range and a number kind (the same quantity: ``alpha_u`` and
    ``alpha_v`` slide as ``alpha`` does).
    """
    siblings = [q for q in (declaration.parameters if declaration else ())
                if q.range == p.range and q.kind in ("float", "texture", "int")]
    fits = [p.fit] + [q.fit for q in siblings]
    fit = next((f for f in fits if f is not None and f.transform == "log"), None)
    if fit is not None:
        return (fit.low, fit.high), True
    if p.range is None:
        return None, False
    low, high = p.range.low, p.range.high
    if not math.isfinite(high):  # no upper end: a slider over the unit interval above its low end
        high = max(low, 0.0) + 1.0
    if p.kind == "int":  # integers slide linearly, each one a step, over at most INT_SLIDER_SPAN of them
        low, high = math.ceil(low + p.range.low_open), math.floor(high - p.range.high_open)
        return (low, min(high, low + INT_SLIDER_SPAN)), False
    if low > 0 and high / low > LOG_RATIO:
        return (low, high), True
    if low == 0 and high > 10:
        return (high * 10.0 ** -LOG_DECADES, high), True
    step = (high - low) / SLIDER_STEPS
    return (low + step if p.range.low_open else low, high - step if p.range.high_open else high), False


def control_of(p: _declaration.Parameter, declaration: _declaration.Declaration | None = None) -> ParamSpec:
    """The control of one declared parameter (of ``declaration``, whose fits may give its slider)."""
    kind = control_kind(p)
    slider, log = slider_of(p, declaration) if kind in ("float", "int") else (None, False)
    low, high, low_open = (p.range.low, p.range.high, p.range.low_open) if p.range is not None else (None, None, False)
    return ParamSpec(p.name, kind, p.default, low, high, low_open, log, tuple(p.choices or ()), slider, p)


def controls_of(declaration: _declaration.Declaration, settings: dict | None = None) -> tuple[ParamSpec, ...]:
    """The controls of a declaration, in declaration order, leaving out the parameters that are not
    allowed with ``settings`` (a spec's string values; ``only_with``)."""
    strings = {k: v for k, v in (settings or {}).items() if isinstance(v, str) and k != "type"}
    return tuple(control_of(p, declaration) for p in declaration.parameters if declaration.applies(p.name, **strings))


def parameter_specs(bsdf_type: str, given: dict | None = None) -> tuple[ParamSpec, ...]:
    """The controls of a BSDF type, with the settings of ``given`` (a spec).

    A declared type: :func:`controls_of` its declaration (the spec's values
    are checked against it where they are applied). An undeclared type named
    on the command line: a control per parameter of ``given``, guessed from
    its value (number, colour, string, file), since nothing else says what it takes.
    """
    declaration = declared(bsdf_type)
    if declaration is not None:
        return controls_of(declaration, given)
    specs = []
    for name, value in (given or {}).items():
        if name == "type":
            continue
        if name == "filename":
            specs.append(ParamSpec(name, "file", ""))
        elif isinstance(value, bool):
            specs.append(ParamSpec(name, "bool", value))
        elif isinstance(value, (int, float)):
            specs.append(ParamSpec(name, "float", float(value), slider=(0.0, max(1.0, 4 * abs(float(value))))))
        elif isinstance(value, dict) and value.get("type") == "rgb":
            specs.append(ParamSpec(name, "spectrum", 0.5, 0.0, 1.0))
        elif isinstance(value, str):
            specs.append(ParamSpec(name, "text", value))
    return tuple(specs)


def applicable(spec: dict) -> dict:
    """``spec`` without the parameters its declaration no longer allows with its settings (``only_with``:
    cooktorrance's ``int_ior`` once ``fresnel`` is no longer ``dielectric``); an undeclared type as it is."""
    declaration = declared(spec.get("type"))
    if declaration is None:
        return dict(spec)
    strings = {k: v for k, v in spec.items() if isinstance(v, str) and k != "type"}
    return {k: v for k, v in spec.items()
            if k not in declaration.names or declaration.applies(k, **strings)}


# ---------------------------------------------------------------------------
# values from the page


def parse_number(name: str, text) -> float:
    """A finite number from the page (text or number); :class:`InputError` naming the parameter otherwise.

    The command line's number rule (:func:`mitsuba_shade.spec.to_number`): inf, nan and numbers too large
    for a float (``1e999``, a 400-digit integer) are refused with its message.
    """
    return to_number(text, f"parameter '{name}'")


def parse_in_range(name: str, raw, low: float, high: float, unit: str = "", high_open: bool = False) -> float:
    """A finite number from the page inside ``[low, high]`` (``[low, high)`` if ``high_open``); otherwise
    :class:`InputError` "NAME is V; allowed: [low, high] UNIT", the message of every range the page has."""
    value = parse_number(name, raw)
    if not low <= value or not (value < high if high_open else value <= high):
        raise InputError(f"{name} is {value:g}; allowed: [{low:g}, {high:g}{')' if high_open else ']'}"
                         f"{' ' + unit if unit else ''}")
    return value


def parse_choice(name: str, raw, choices) -> object:
    """One of ``choices`` (compared as given: a menu's strings, a button group's integers); the page can
    send any value of the widget's type, so a value outside the list gets the list."""
    if isinstance(raw, bool) or raw not in list(choices):
        raise InputError(f"{name} is {raw!r}; allowed: {', '.join(map(str, choices))}")
    return raw


def parse_spectrum(name: str, text) -> object:
    """A spectrum from the page: ``0.5`` (grey), ``0.1, 0.2, 0.3`` (RGB) or ``#rrggbb`` (sRGB, decoded to linear)."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return parse_number(name, text)
    text = str(text).strip()
    if re.fullmatch(r"#[0-9a-fA-F]{6}", text):
        encoded = [int(text[i:i + 2], 16) / 255.0 for i in (1, 3, 5)]
        return {"type": "rgb", "value": [round(srgb_to_linear(c), 6) for c in encoded]}
    parts = [p for p in re.split(r"[,\s]+", text) if p]
    if text.startswith("#"):  # a colour, but not six hex digits: say what a colour looks like
        raise InputError(f"parameter '{name}': '{text}' is not a colour; give #rrggbb (six hex digits)")
    if len(parts) == 1:
        return parse_number(name, parts[0])
    if len(parts) == 3:
        return {"type": "rgb", "value": [parse_number(name, p) for p in parts]}
    raise InputError(f"parameter '{name}': '{text}' is not a spectrum; give one number, three (r, g, b) or #rrggbb")


def srgb_to_linear(c: float) -> float:
    """The sRGB decoding curve (IEC 61966-2-1) of one channel in [0, 1]."""
    return float(colour.decode(c))


def linear_to_srgb_hex(value) -> str:
    """``#rrggbb`` of a grey level or an RGB triple (linear, clipped to [0, 1])."""
    values = [float(value)] * 3 if isinstance(value, (int, float)) else list(value.get("value", [0.5] * 3)) \
        if isinstance(value, dict) else [0.5] * 3

    return "#" + "".join(f"{round(255 * float(colour.encode(c))):02x}" for c in values)


def parse_value(spec: ParamSpec, raw, files: "FileRule | None" = None):
    """The load_dict value of one control's raw page value, or :class:`InputError` saying what is allowed."""
    if spec.kind == "float":
        return parse_number(spec.name, raw)
    if spec.kind == "int":
        value = parse_number(spec.name, raw)
        if value != int(value):
            raise InputError(f"parameter '{spec.name}' is {value:g}; allowed: an integer")
        return int(value)
    if spec.kind == "spectrum":
        return parse_spectrum(spec.name, raw)
    if spec.kind == "bool":
        if isinstance(raw, bool):
            return raw
        if str(raw).lower() in ("true", "false"):
            return str(raw).lower() == "true"
        raise InputError(f"parameter '{spec.name}' is '{raw}'; allowed: true or false")
    if spec.kind == "choice":
        if raw not in spec.choices:
            raise InputError(f"parameter '{spec.name}' is '{raw}'; allowed: {', '.join(spec.choices)}")
        return raw
    if spec.kind == "file":
        if files is None:
            raise InputError(f"parameter '{spec.name}': this viewer reads no files")
        return str(files.check(raw))
    return str(raw)


def check_spec(spec: dict) -> dict:
    """``spec`` checked against its type's declaration (:func:`mitsuba_shade._registry.validate_spec`):
    the declared ranges, choices and kinds, the same for a built-in as for a plugin; :class:`InputError`
    with its message (``"PLUGIN: parameter 'NAME' is V; allowed: ..."``). An undeclared type (named on the
    command line) is left to Mitsuba's loader."""
    if declared(spec.get("type")) is None:
        return spec
    try:
        return _registry.validate_spec(spec)
    except _declaration.SpecError as exc:
        raise InputError(str(exc)) from None


def load_checked(spec: dict):
    """Load a ``mi.load_dict`` spec as plugin load does, after :func:`check_spec`; :class:`InputError`
    with the declaration's or the plugin's message if refused."""
    check_spec(spec)
    try:
        bsdf = mi.load_dict(spec)
    except Exception as exc:  # Mitsuba's loader wraps every plugin error in a RuntimeError
        raise InputError(mitsuba_error_message(exc)) from None
    if not isinstance(bsdf, mi.BSDF):
        raise InputError(f"'{spec['type']}' is a {type(bsdf).__name__}, not a BSDF")
    return bsdf


# ---------------------------------------------------------------------------
# files


#: Files a BSDF type reads, by name suffix: the page lists the matching files of --data for its file control.
FILE_SUFFIXES = {"merl": (".binary",), "measured": (".bsdf",)}
#: At most this many files are listed in a file control's menu (a huge --data folder stays usable).
FILE_CHOICES_LIMIT = 200
#: At most this many entries of each --data folder are looked at for that menu: ``--data ~`` or ``--data /``
#: would otherwise walk the whole tree (seconds to minutes) each time a file control is shown. A file
#: deeper in such a folder is still allowed when typed into the text field.
FILE_SCAN_LIMIT = 20000


@dataclass
class FileRule:
    """Which files the viewer may read: those named on the command line, and those inside a ``--data`` folder.

    ``check(path)`` resolves the path (relative paths against the first data
    folder, else the working directory; ``..`` and symbolic links resolved)
    and returns it, or raises :class:`InputError` naming what is allowed.
    """

    files: list = field(default_factory=list)
    folders: list = field(default_factory=list)

    def __post_init__(self):
        self.files = [Path(f).resolve() for f in self.files]
        self.folders = [Path(d).resolve() for d in self.folders]

    def check(self, text) -> Path:
        text = str(text).strip()
        if not text:
            raise InputError("no file given; name a file inside a --data folder")
        if "\x00" in text:
            raise InputError("a file name cannot contain a NUL character")
        path = Path(text).expanduser()
        if not path.is_absolute():
            path = self._resolve_relative(path)
        path = path.resolve()
        if path in self.files or any(path.is_relative_to(folder) for folder in self.folders):
            if path.is_dir():
                raise InputError(f"'{text}' is a folder; name a file inside it")
            if not path.is_file():
                raise InputError(f"file '{text}' does not exist")
            return path
        allowed = ([f"the files named on the command line ({', '.join(map(str, self.files))})"] if self.files
                   else []) + ([f"files inside --data {', '.join(map(str, self.folders))}"] if self.folders else [])
        raise InputError(f"refused to read '{text}': the viewer reads only "
                         f"{' and '.join(allowed) if allowed else 'files inside a folder given with --data'}")


    def _resolve_relative(self, path: Path) -> Path:
        """A relative path: a file named on the command line (relative to the working directory, as the
        command line gave it), else the first --data folder holding it, else the first --data folder."""
        here = (Path.cwd() / path).resolve()
        if here in self.files:
            return here
        for folder in self.folders:
            if (folder / path).is_file():
                return folder / path
        return (self.folders[0] if self.folders else Path.cwd()) / path

    def choices(self, suffixes=(), limit: int = FILE_CHOICES_LIMIT, scan: int = FILE_SCAN_LIMIT) -> list[str]:
        """The files the page may pick, sorted: those named on the command line (absolute paths) and
        those inside the --data folders (relative to their folder, subfolders included), whose name
        ends with one of ``suffixes`` (any file without suffixes); at most ``limit``, from the first
        ``scan`` entries of each folder. Symbolic links leading out of a folder are left out, as
        :meth:`check` would refuse them."""
        def wanted(path: Path) -> bool:
            return not suffixes or path.name.lower().endswith(tuple(s.lower() for s in suffixes))

        found = [str(f) for f in self.files if wanted(f) and f.is_file()]
        for folder in self.folders:
            listed = []
            for seen, path in enumerate(folder.rglob("*")):
                if len(listed) >= limit or seen >= scan:
                    break
                if wanted(path) and path.is_file() and path.resolve().is_relative_to(folder):
                    listed.append(str(path.relative_to(folder)))
            found += sorted(listed)
        return list(dict.fromkeys(found))[:limit]


def named_files(spec: dict) -> list[Path]:
    """The files a command-line BSDF spec names (its ``filename`` parameters)."""
    return [Path(v) for k, v in spec.items() if k == "filename" and isinstance(v, str)]


# ---------------------------------------------------------------------------
# export


def xml_snippet(spec: dict) -> str:
    """The ``<bsdf>`` XML element of a ``mi.load_dict`` spec (numbers, booleans, strings, rgb values)."""
    quote = xml.sax.saxutils.quoteattr
    lines = [f"<bsdf type={quote(str(spec['type']))}>"]
    for name, value in spec.items():
        if name == "type":
            continue
        if isinstance(value, bool):
            lines.append(f"    <boolean name={quote(name)} value=\"{str(value).lower()}\"/>")
        elif isinstance(value, int):
            lines.append(f"    <integer name={quote(name)} value=\"{value}\"/>")
        elif isinstance(value, float):
            lines.append(f"    <float name={quote(name)} value=\"{value:.9g}\"/>")
        elif isinstance(value, dict) and value.get("type") == "rgb":
            rgb = ", ".join(f"{v:.9g}" for v in value["value"])
            lines.append(f"    <rgb name={quote(name)} value=\"{rgb}\"/>")
        else:
            lines.append(f"    <string name={quote(name)} value={quote(str(value))}/>")
    lines.append("</bsdf>")
    return "\n".join(lines)


def with_param(spec: dict, name: str, value) -> dict:
    """A copy of ``spec`` with one parameter set (the others kept)."""
    out = dict(spec)
    out[name] = value
    return out


__all__ = ["FILE_SUFFIXES", "FileRule", "KINDS", "LOG_DECADES", "LOG_RATIO", "ParamSpec", "applicable",
           "check_spec", "control_kind", "control_of", "controls_of", "declared", "linear_to_srgb_hex",
           "load_checked", "named_files", "offered_types", "parameter_specs", "parse_choice", "parse_in_range",
           "parse_number", "parse_spectrum", "parse_value", "slider_of", "with_param", "xml_snippet"]
