"""The viewer's parameter controls, the checks of values sent by the page, and the file rule.

Nothing here imports Bokeh; the functions are pure and unit-testable.

Parameter tables
    For the plugins (``phong``, ``toon``, ``cooktorrance``, and any other
    plugin module in :mod:`mitsuba_shade.plugins` with a
    ``.. pluginparameters::`` table) the table is read from the module's own
    docstring (without executing it): names, types (|float|, |int|, |bool|,
    |string|, |spectrum|), the default, the ``choice`` words of a string and a
    stated range ``in [a, b]`` / ``(a, b]``. For Mitsuba's built-ins, whose
    documentation is not shipped with the wheel, :data:`BUILTIN_PARAMETERS` is
    a small table of the parameters worth a control. :data:`SLIDER_HINTS` gives
    the slider ranges (and a log scale) of parameters whose useful range is
    much smaller than what is allowed (an exponent allowed up to 1e6).

Values from the page
    Everything the page sends is text or a number and is parsed here
    (``float()``, a fixed list of choices); nothing is evaluated. NaN and Inf
    are refused for every number. A value is then accepted only if the BSDF
    loads with it (:func:`load_checked`): the plugins' own load-time checks
    give their ``ParameterError`` message; for built-ins, which accept some
    meaningless values silently (``roughplastic`` takes ``alpha = -1``), the
    ranges of :data:`BUILTIN_PARAMETERS` are checked as well.

Files
    :class:`FileRule`: a BSDF that reads a file (``measured``, ``merl``: any
    ``filename`` parameter) may only read a file named on the command line or
    one inside a folder given with ``--data``; every other path (``..``,
    symbolic links leading out included, as paths are resolved first) is
    refused before Mitsuba opens it. A relative path is a command-line file
    (relative to the working directory) or one inside a ``--data`` folder. The
    page offers the allowed files with the suffix of the BSDF type
    (:data:`FILE_SUFFIXES`: ``.binary`` for ``merl``, ``.bsdf`` for
    ``measured``) in a menu beside the file's text field.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import xml.sax.saxutils
from dataclasses import dataclass, field
from pathlib import Path

from mitsuba_shade.brdf import colour
from mitsuba_shade.io import InputError

#: Kinds of control: a number slider (+ text), an integer slider, a colour (spectrum), a choice, a file, a boolean.
KINDS = ("float", "int", "spectrum", "choice", "file", "bool", "text")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter's control: ``kind`` (:data:`KINDS`), default, slider range and scale, choices."""

    name: str
    kind: str
    default: object = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    log: bool = False
    choices: tuple = ()
    doc: str = ""

    def slider_range(self) -> tuple[float, float]:
        """The slider's (low, high) in the value's units (the slider itself moves in log10 units when ``log``)."""
        hint = SLIDER_HINTS.get(self.name)
        if hint is not None:
            return hint[0], hint[1]
        low = 0.0 if self.low is None else self.low
        high = 1.0 if self.high is None or self.high > 1e3 else self.high
        if self.kind == "int" and self.high is not None and self.high > 64:
            high = 16
        return low, high

    def slider_scale(self) -> tuple[float, float, float, bool]:
        """``(start, end, step, log)`` of the slider itself: in log10 units where ``log`` (and the low end
        positive), else in the value's units. The page's slider is built from it and a position it sends is
        mapped back by :meth:`slider_value`, so the two cannot disagree."""
        low, high = self.slider_range()
        if self.log and low > 0:
            start, end = math.log10(low), math.log10(high)
            return start, end, (end - start) / 200, True
        return float(low), float(high), 1 if self.kind == "int" else (high - low) / 200, False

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
#: name -> (slider low, slider high, log scale): the useful range of parameters allowed far beyond it.
SLIDER_HINTS = {
    "exponent": (0.5, 10000.0, True),
    "alpha": (0.005, 1.0, True),
    "alpha_u": (0.005, 1.0, True),
    "alpha_v": (0.005, 1.0, True),
    "roughness": (0.0, 1.0, False),
    "bands": (1, 16, False),
    "int_ior": (1.0, 3.0, False),
    "ext_ior": (1.0, 3.0, False),
    "eta": (1.0, 3.0, False),
    "highlight_size": (0.01, 1.0, False),
}

#: Built-in BSDFs offered by the page, with the parameters given a control. Ranges are the physically
#: meaningful ones (Mitsuba itself does not check them for every plugin).
BUILTIN_PARAMETERS = {
    "diffuse": (ParamSpec("reflectance", "spectrum", 0.5, 0.0, 1.0),),
    "roughplastic": (ParamSpec("diffuse_reflectance", "spectrum", 0.5, 0.0, 1.0),
                     ParamSpec("alpha", "float", 0.1, 0.0, 1.0, low_open=True, log=True),
                     ParamSpec("distribution", "choice", "beckmann", choices=("beckmann", "ggx")),
                     ParamSpec("int_ior", "float", 1.49, 1.0, 10.0),
                     ParamSpec("nonlinear", "bool", False)),
    "plastic": (ParamSpec("diffuse_reflectance", "spectrum", 0.5, 0.0, 1.0),
                ParamSpec("int_ior", "float", 1.49, 1.0, 10.0),
                ParamSpec("nonlinear", "bool", False)),
    "roughconductor": (ParamSpec("alpha", "float", 0.1, 0.0, 100.0, low_open=True, log=True),
                       ParamSpec("distribution", "choice", "beckmann", choices=("beckmann", "ggx")),
                       ParamSpec("material", "choice", "none", choices=("none", "Cu", "Au", "Ag", "Al", "Cr")),
                       ParamSpec("specular_reflectance", "spectrum", 1.0, 0.0, 1.0)),
    "principled": (ParamSpec("base_color", "spectrum", 0.5, 0.0, 1.0),
                   ParamSpec("roughness", "float", 0.5, 0.0, 1.0),
                   ParamSpec("metallic", "float", 0.0, 0.0, 1.0),
                   ParamSpec("specular", "float", 0.5, 0.0, 1.0)),
    "measured": (ParamSpec("filename", "file", ""),),
}

#: Types the page offers in its BSDF menus, besides those named on the command line.
def offered_types() -> list[str]:
    from mitsuba_shade import _registry

    return list(_registry.PLUGINS) + [t for t in BUILTIN_PARAMETERS if t not in _registry.PLUGINS]


# ---------------------------------------------------------------------------
# the plugins' own tables

_TYPE_WORDS = re.compile(r"\|(\w+)\|")
_RANGE = re.compile(r"in ([\[(])\s*(-?[\d.]+(?:e[+-]?\d+)?)\s*,\s*(-?[\d.]+(?:e[+-]?\d+)?|1/N)\s*([\])])")
_DEFAULT = re.compile(r"\(Default:\s*([^)]*)\)")
_CHOICE = re.compile(r"``(\w+)``")
_CROSS_REFERENCE = re.compile(r"(\bas|'s) ``\w+``")


def _plugin_docstring(plugin: str) -> str | None:
    """The module docstring of ``mitsuba_shade.plugins.<plugin>``, read from the source, not executed."""
    spec = importlib.util.find_spec(f"mitsuba_shade.plugins.{plugin}")
    if spec is None or not spec.origin:
        return None
    return ast.get_docstring(ast.parse(Path(spec.origin).read_text()))


def parse_parameter_table(doc: str) -> tuple[ParamSpec, ...]:
    """The rows of a ``.. pluginparameters::`` list-table as :class:`ParamSpec`\\ s.

    A row is ``* - names`` / ``- |type| or |type|`` / ``- description (Default: x)``;
    several comma-separated names share the row. The kind: ``choice`` for a
    |string| whose description names its values as ``literal`` words (and no
    |float|), ``spectrum`` for |spectrum|, else |float|, |int|, |bool|.
    """
    _, marker, rest = doc.partition(".. pluginparameters::")
    if not marker:
        return ()
    rows, current = [], None
    for line in rest.splitlines():
        stripped = line.strip()
        if stripped.startswith("* - "):
            current = [stripped[4:]]
            rows.append(current)
        elif stripped.startswith("- ") and current is not None:
            current.append(stripped[2:])
        elif stripped and current is not None and line.startswith("     "):
            current[-1] += " " + stripped
        elif stripped and not line.startswith(" "):
            break  # the text after the table
    specs = []
    # Literal words that are parameter names, or follow "as" / "'s" ("as ``roughconductor``"), are
    # cross-references, not a string's values.
    not_choices = {n.strip() for row in rows for n in row[0].split(",")}
    for row in rows:
        if len(row) < 3:
            continue
        names = [n.strip() for n in row[0].split(",")]
        types = set(_TYPE_WORDS.findall(row[1]))
        text = row[2]
        default_text = (_DEFAULT.search(text).group(1) if _DEFAULT.search(text) else "").strip()
        described = _CROSS_REFERENCE.sub("", text.split("(Default")[0])
        choices = tuple(w for w in dict.fromkeys(_CHOICE.findall(described)) if w not in not_choices)
        if any(n == "filename" for n in names) or "file" in types or "filename" in types:
            kind = "file"  # a file the BSDF reads (merl, measured): through the FileRule
        elif "string" in types and "float" not in types and choices:
            kind = "choice"
        elif "spectrum" in types:
            kind = "spectrum"
        elif "float" in types:
            kind = "float"
        elif "int" in types:
            kind = "int"
        elif "bool" in types:
            kind = "bool"
        else:
            kind = "text"
        low = high = None
        low_open = False
        match = _RANGE.search(text)
        if match:
            low_open = match.group(1) == "("
            low = float(match.group(2))
            high = 1.0 if match.group(3) == "1/N" else float(match.group(3))
        for name in names:
            default = _default_value(kind, default_text, name, choices)
            log = SLIDER_HINTS.get(name, (0, 0, False))[2]
            specs.append(ParamSpec(name, kind, default, low, high, low_open, log,
                                   choices if kind == "choice" else (), text))
    return tuple(specs)


def _default_value(kind, text, name, choices):
    literal = _CHOICE.search(text)
    if kind == "choice":
        return literal.group(1) if literal else (choices[0] if choices else "")
    if kind == "bool":
        return text.lower().startswith("true")
    number = re.search(r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?", text)
    if kind in ("float", "spectrum", "int") and number and "none" not in text.lower().split(",")[0]:
        value = float(number.group(0))
        return int(value) if kind == "int" else value
    return None


def parameter_specs(bsdf_type: str, given: dict | None = None) -> tuple[ParamSpec, ...]:
    """The controls of a BSDF type, plus one for every parameter of ``given`` (a spec) that has none.

    Plugins: their docstring table; built-ins: :data:`BUILTIN_PARAMETERS`;
    a parameter only given on the command line gets a control guessed from its
    value (number, colour, string, file).
    """
    from mitsuba_shade import _registry

    specs: list[ParamSpec] = []
    if bsdf_type in _registry.PLUGINS:
        doc = _plugin_docstring(bsdf_type)
        specs = list(parse_parameter_table(doc or ""))
    else:
        specs = list(BUILTIN_PARAMETERS.get(bsdf_type, ()))
    names = {s.name for s in specs}
    for name, value in (given or {}).items():
        if name == "type" or name in names:
            continue
        if name == "filename":
            specs.append(ParamSpec(name, "file", ""))
        elif isinstance(value, bool):
            specs.append(ParamSpec(name, "bool", value))
        elif isinstance(value, (int, float)):
            specs.append(ParamSpec(name, "float", float(value), 0.0, max(1.0, 4 * abs(float(value)))))
        elif isinstance(value, dict) and value.get("type") == "rgb":
            specs.append(ParamSpec(name, "spectrum", 0.5, 0.0, 1.0))
        elif isinstance(value, str):
            specs.append(ParamSpec(name, "text", value))
    return tuple(specs)


# ---------------------------------------------------------------------------
# values from the page


def parse_number(name: str, text) -> float:
    """A finite number from the page (text or number); :class:`InputError` naming the parameter otherwise.

    The command line's number rule (:func:`mitsuba_shade.spec.to_number`): inf, nan and numbers too large
    for a float (``1e999``, a 400-digit integer) are refused with its message.
    """
    from mitsuba_shade.spec import to_number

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


def check_builtin_range(bsdf_type: str, name: str, value) -> None:
    """The range of a built-in's parameter (:data:`BUILTIN_PARAMETERS`), which Mitsuba does not check itself."""
    spec = next((s for s in BUILTIN_PARAMETERS.get(bsdf_type, ()) if s.name == name), None)
    if spec is None or spec.kind not in ("float", "spectrum", "int"):
        return
    values = value["value"] if isinstance(value, dict) else [value]
    for v in values:
        below = spec.low is not None and (v <= spec.low if spec.low_open else v < spec.low)
        above = spec.high is not None and v > spec.high
        if below or above:
            bracket = "(" if spec.low_open else "["
            raise InputError(f"{bsdf_type}: parameter '{name}' is {v:g}; allowed: {bracket}{spec.low:g}, {spec.high:g}]")


def load_checked(spec: dict):
    """Load a ``mi.load_dict`` spec as plugin load does; :class:`InputError` with the plugin's message if refused."""
    import mitsuba as mi

    from mitsuba_shade.io import mitsuba_error_message

    for name, value in spec.items():
        if name != "type":
            check_builtin_range(spec["type"], name, value)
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


__all__ = ["BUILTIN_PARAMETERS", "FILE_SUFFIXES", "FileRule", "KINDS", "ParamSpec", "SLIDER_HINTS", "check_builtin_range",
           "linear_to_srgb_hex", "load_checked", "named_files", "offered_types", "parameter_specs",
           "parse_choice", "parse_in_range", "parse_number", "parse_parameter_table", "parse_spectrum", "parse_value", "with_param",
           "xml_snippet"]
