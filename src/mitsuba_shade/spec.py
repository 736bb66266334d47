"""BSDF arguments, the one parser every command uses: ``TYPE:name=value,...``, an XML snippet, a JSON file.

``lobes``, ``merl tabulate``, ``view`` (its BSDFs and the values its page
sends), ``fit`` (targets and the model) all read BSDFs and numbers here, so
one input gives one answer, and one message, everywhere.

The number rule (:func:`to_number`)
    A number is what Python's ``float()`` reads, and it must be finite. A
    value too large for a float (``1e999``, a 400-digit integer) and the words
    ``inf``/``nan`` are refused with one message, ``"... is inf/too large;
    allowed: a finite number ..."``; they never reach a plugin (Mitsuba's
    built-ins accept ``alpha = inf`` and return NaN) or ``int()`` (which
    raises ``OverflowError`` on an infinite float). JSON spec files and the
    ``<float>``/``<integer>`` values of XML snippets follow the same rule.

Spec or path (:func:`looks_like_spec`)
    Text that starts with a plugin name and a colon (``phong:``,
    ``merl:filename=gold.binary``) is a spec, whatever its suffix, decided on
    the text alone: no file-system call, so a 400-character spec never meets
    the operating system's name-length limit. Anything else ending in
    ``.xml`` or ``.json`` is a spec file; a bare name (``diffuse``) is a spec
    without parameters.

RGL files (``measured:filename=FILE.bsdf``)
    are read and checked (:func:`mitsuba_shade.rgl.read`) where the argument
    is read, and again, with the variant (RGB data needs an RGB variant,
    spectra a spectral one), when it is loaded.

Every refusal is an :class:`~mitsuba_shade.io.InputError` of one line that
shows the offending text (control characters escaped, long text shortened).
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import mitsuba as mi

from mitsuba_shade import _registry, rgl
from mitsuba_shade.declaration import SpecError
from mitsuba_shade.errors import InputError
from mitsuba_shade.io import mitsuba_error_message

#: File suffixes read as a BSDF spec file.
SPEC_FILE_SUFFIXES = (".xml", ".json")
#: The largest finite float, for the message of the number rule.
FLOAT_MAX = 1.7976931348623157e308
#: A plugin type and a parameter name: ASCII identifiers (a parameter may have dots, as Mitsuba's keys do).
_TYPE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*")
_SPEC_PREFIX = re.compile(r"[A-Za-z_][A-Za-z0-9_]*:")
#: Longer text is shortened in messages (the start, then how long it was).
SHOWN_CHARACTERS = 80


def shown(text, limit: int = SHOWN_CHARACTERS) -> str:
    """``text`` for a one-line message: control characters escaped, cut after ``limit`` characters."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))
    if len(text) <= limit:
        return text
    return f"{text[:max(limit - 20, 8)]}…({len(text)} characters)"


def to_number(value, what: str) -> float:
    """The number rule: ``value`` (text, int or float, not bool) as a finite float.

    ``what`` names the value in the message (``"parameter 'alpha'"``).
    Raises :class:`InputError` ``"WHAT: 'abc' is not a number"``, ``"WHAT is
    inf/too large; allowed: ..."`` or ``"WHAT is nan; allowed: ..."``.
    """
    allowed = f"allowed: a finite number (magnitude at most {FLOAT_MAX:.4g})"
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise InputError(f"{what}: expected a number, got {shown(repr(value))}")
    try:
        number = float(value.strip() if isinstance(value, str) else value)
    except OverflowError:  # an int beyond the float range
        number = math.inf
    except ValueError:
        raise InputError(f"{what}: '{shown(value)}' is not a number") from None
    if math.isnan(number):
        raise InputError(f"{what} is nan (not a number); {allowed}")
    if math.isinf(number):
        raise InputError(f"{what} is inf/too large ({shown(value, 30)}); {allowed}")
    return number


def looks_like_number(text: str) -> bool:
    """Whether ``float()`` reads ``text`` (``inf``, ``nan`` and ``1e999`` included: the rule then refuses them)."""
    try:
        float(text)
    except (ValueError, OverflowError):
        return False
    return True


def looks_like_spec(text: str) -> bool:
    """``TYPE:...`` (a plugin name, then a colon): a spec, decided without touching the file system."""
    return _SPEC_PREFIX.match(text) is not None


# ---------------------------------------------------------------------------
# TYPE:name=value,...


def parse_bsdf_spec(text: str) -> dict:
    """``"type:name=value,name=value"`` -> a ``mi.load_dict`` dictionary.

    Values that parse as numbers become finite floats (``int`` for integer
    text such as ``bands=4``; :func:`to_number` refuses inf, nan and numbers
    too large for a float), ``true``/``false`` become booleans, anything else
    stays a string. Names are identifiers, each given once, never ``type``.
    Example: ``"phong:exponent=30,lobe=mirror"``.
    """
    kind, _, rest = str(text).partition(":")
    if not _TYPE.fullmatch(kind):
        raise InputError(f"BSDF spec '{shown(text)}' must look like type:name=value,... (e.g. phong:exponent=30), "
                         f"or be an existing {' or '.join(SPEC_FILE_SUFFIXES)} file")
    spec = {"type": kind}
    for item in filter(None, (i.strip() for i in rest.split(","))):
        name, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not name or not value:
            raise InputError(f"BSDF spec '{shown(text)}': '{shown(item)}' is not name=value (e.g. exponent=30)")
        if not _NAME.fullmatch(name) or name == "type":
            raise InputError(f"BSDF spec '{shown(text)}': '{shown(name)}' is not a parameter name "
                             "(letters, digits, _ and ., not 'type')")
        if name in spec:
            raise InputError(f"BSDF spec '{shown(text)}': parameter '{name}' is given twice")
        spec[name] = parse_value(value, f"BSDF spec '{shown(text)}': parameter '{name}'")
    return spec


def parse_value(value: str, what: str = "value"):
    """One spec value: ``true``/``false`` -> bool, a number -> int or float (the number rule), else the text."""
    if value.lower() in ("true", "false"):
        return value.lower() == "true"
    if not looks_like_number(value):
        return value
    number = to_number(value, what)
    return int(number) if value.strip().lstrip("+-").isdecimal() else number


# ---------------------------------------------------------------------------
# a BSDF argument: spec, XML snippet file, JSON file


@dataclass
class BSDFSource:
    """A BSDF argument, checked but not loaded: ``kind`` is 'spec', 'xml' or 'json'."""

    text: str
    kind: str
    content: object  # the load_dict dictionary (spec, json) or the XML text (xml)

    @property
    def label(self) -> str:
        if self.kind == "spec":
            return self.text
        return f"{Path(self.text).name}: " + (_dict_label(self.content) if self.kind == "json"
                                             else _xml_label(self.content))

    def load(self):
        """The loaded ``mi.BSDF`` (in the active variant); :class:`InputError` naming the argument if Mitsuba refuses."""
        measured = self.measured_file()
        if measured is not None:  # checked again here: the file may have changed since the argument was read

            rgl.check_variant(rgl.read(measured), mi.variant())
        try:
            if self.kind == "xml":
                bsdf = mi.load_string(self.content)
            else:
                bsdf = mi.load_dict(self.content)
        except Exception as exc:
            raise InputError(f"could not load BSDF '{shown(self.text)}': {mitsuba_error_message(exc)}") from None
        if not isinstance(bsdf, mi.BSDF):
            raise InputError(f"BSDF '{shown(self.text)}' is a {type(bsdf).__name__}, not a BSDF")
        return bsdf


    def measured_file(self) -> str | None:
        """The ``filename`` of a ``measured`` BSDF (an RGL file), else ``None``."""
        if self.kind == "xml":
            root = ElementTree.fromstring(self.content)
            if root.get("type") != "measured":
                return None
            return next((e.get("value") for e in root if e.get("name") == "filename"), None)
        if self.content.get("type") == "measured" and isinstance(self.content.get("filename"), str):
            return self.content["filename"]
        return None


def _dict_label(spec: dict) -> str:
    params = ",".join(f"{k}={v}" for k, v in spec.items() if k != "type" and not isinstance(v, dict))
    return f"{spec.get('type')}:{params}" if params else str(spec.get("type"))


def _xml_label(text: str) -> str:
    root = ElementTree.fromstring(text)
    params = ",".join(f"{e.get('name')}={e.get('value')}" for e in root if e.get("value") is not None)
    return f"{root.get('type')}:{params}" if params else str(root.get("type"))


def read_bsdf_argument(text: str) -> BSDFSource:
    """Check one BSDF argument without Mitsuba: a ``TYPE:name=value`` spec, or an XML or JSON spec file.

    Raises :class:`InputError` for a bad spec, a missing or unreadable file,
    a file that is not valid XML/JSON, an XML root other than ``<bsdf
    type=...>``, a JSON value other than an object with a ``"type"``, or a
    number that breaks the number rule in any of them.
    """
    source = _read_source(str(text))
    measured = source.measured_file()
    if measured is not None:  # an RGL file is checked where the spec is read, before Mitsuba sees it

        rgl.read(measured)
    return source


def _read_source(text: str) -> BSDFSource:
    if looks_like_spec(text) or Path(text).suffix.lower() not in SPEC_FILE_SUFFIXES:
        return validate(BSDFSource(text, "spec", parse_bsdf_spec(text)))
    path = Path(text)
    try:
        found = "file" if path.is_file() else "other" if path.exists() else None
        content = path.read_text() if found == "file" else None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: a NUL in the name
        raise InputError(f"cannot read BSDF file '{shown(text)}': {getattr(exc, 'strerror', None) or exc}") from None
    if content is None:
        raise InputError(f"BSDF file '{shown(text)}' {'is not a file' if found else 'does not exist'}; "
                         "give an XML <bsdf type=...> snippet or a JSON {\"type\": ...} file")
    if path.suffix.lower() == ".json":
        return validate(BSDFSource(text, "json", _read_json_spec(text, content)))
    return validate(BSDFSource(text, "xml", _read_xml_spec(text, content)))


#: XML value elements -> how their ``value`` reads, for :func:`validate` (other children, such
#: as textures and nested objects, are left to the plugin, which checks them where it loads them).
_XML_VALUES = {"float": float, "integer": int, "boolean": lambda v: v.strip().lower() == "true", "string": str,
               "rgb": lambda v: [float(c) for c in re.split(r"[,\s]+", v.strip()) if c]}


def _xml_dict(content: str) -> dict:
    """The top-level plain values of an XML ``<bsdf>`` snippet as a ``load_dict``-style dict."""
    root = ElementTree.fromstring(content)
    spec = {"type": root.get("type")}
    for element in root:
        reader, name, value = _XML_VALUES.get(element.tag), element.get("name"), element.get("value")
        if reader is None or name is None or value is None:
            if name is not None:
                spec[name] = {"type": element.get("type") or element.tag}  # an object: checked where it loads
            continue
        try:
            spec[name] = reader(value)
        except ValueError:
            continue  # not a number: Mitsuba's own message when it loads
        if element.tag == "rgb":
            spec[name] = {"type": "rgb", "value": spec[name]}
    return spec


def validate(source: BSDFSource) -> BSDFSource:
    """Check a BSDF argument's values against its plugin's declaration; return it unchanged.

    The one step after parsing that every command's BSDF arguments go through
    (:func:`read_bsdf_argument`): a value outside the declared range, an
    unknown parameter or a bad choice is refused for our plugins and for the
    declared built-ins alike (``roughplastic:alpha=-1``, which Mitsuba
    accepts), as an :class:`InputError` of one line naming the argument, the
    plugin and the parameter. A type without a declaration (a user's plugin,
    ``twosided``) is left to Mitsuba's loader.
    """
    content = _xml_dict(source.content) if source.kind == "xml" else source.content
    kind = content.get("type") if isinstance(content, dict) else None
    if not isinstance(kind, str) or kind not in _registry.declarations():
        return source
    try:
        _registry.validate_spec(content)
    except SpecError as exc:
        raise InputError(f"BSDF '{shown(source.text)}': {shown(str(exc), 200)}") from None
    return source


def _read_json_spec(text: str, content: str) -> dict:
    what = f"BSDF file '{shown(text)}': a number"

    def number(token: str):
        value = to_number(token, what)
        return int(value) if token.lstrip("-").isdecimal() else value

    try:
        spec = json.loads(content, parse_float=number, parse_int=number, parse_constant=number)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"BSDF file '{shown(text)}' is not valid JSON ({exc}); "
                         "give an object such as {\"type\": \"phong\", \"exponent\": 30}") from None
    if not isinstance(spec, dict) or not isinstance(spec.get("type"), str):
        raise InputError(f"BSDF file '{shown(text)}' must hold a JSON object with a \"type\" "
                         "(e.g. {\"type\": \"phong\", \"exponent\": 30})")
    null = _null_path(spec)
    if null is not None:  # mi.load_dict takes None for a value and crashes the process (a segfault)
        raise InputError(f"BSDF file '{shown(text)}': '{shown(null)}' is null; allowed: a number, a string, "
                         "a list of numbers or a nested object")
    return spec


def _null_path(value, path: str = "") -> str | None:
    """The dotted name of the first JSON null in ``value`` (a parsed spec), or None when there is none."""
    if value is None:
        return path or "(the file)"
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found = _null_path(item, f"{path}.{key}" if path else str(key))
        if found is not None:
            return found
    return None


def _read_xml_spec(text: str, content: str) -> str:
    try:
        root = ElementTree.fromstring(content)
    except ElementTree.ParseError as exc:
        raise InputError(f"BSDF file '{shown(text)}' is not valid XML ({exc}); "
                         "give a snippet such as <bsdf type=\"phong\"><float name=\"exponent\" "
                         "value=\"30\"/></bsdf>") from None
    if root.tag != "bsdf" or not root.get("type"):
        raise InputError(f"BSDF file '{shown(text)}': the root element is <{shown(root.tag)}>, "
                         "expected <bsdf type=\"...\">")
    for element in root.iter():
        value = element.get("value")
        # Only the finiteness: text that is no number at all gets Mitsuba's own message when it loads.
        if element.tag in ("float", "integer") and value is not None and looks_like_number(value):
            to_number(value, f"BSDF file '{shown(text)}': <{element.tag} "
                                            f"name=\"{shown(element.get('name'))}\">")
    if root.get("version") is None:  # Mitsuba's parser wants a version on the root element
        root.set("version", "3.0.0")
        content = ElementTree.tostring(root, encoding="unicode")
    return content
