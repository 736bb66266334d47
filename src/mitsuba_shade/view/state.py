"""One page's state: its BSDFs, angles and light, with every change validated; no Bokeh here.

Each browser tab gets its own :class:`Viewer` (tabs are independent). A
change from the page is a method call with the raw value; it either applies
entirely or raises :class:`InputError` with the message the page shows, and
leaves the state as it was.

These methods are the one place where values from the page enter: the page
(:mod:`.app`) hands each widget's value over as it came, and does no
arithmetic on it first (a slider's position is mapped to its value by
:meth:`Viewer.set_param_slider`, a click on a sphere to a light by
:meth:`Viewer.set_light_from_point`). A browser can send any value of a
widget's type, not only those the widget offers (a slider at 1e308, the
menu entry "abc"); every such value gets a range or choice message, never an
error from the arithmetic.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field

import numpy as np

from mitsuba_shade.io import InputError
from mitsuba_shade.view import data, params

#: The page compares one to this many BSDFs.
MAX_BSDFS = 4
#: The ranges (degrees) of the page's angle controls, which the values it sends must keep to.
THETA_I_RANGE, PHI_I_RANGE = (0.0, 90.0), (0.0, 360.0)
LIGHT_AZIMUTH_RANGE, LIGHT_ELEVATION_RANGE = (-360.0, 360.0), (-90.0, 90.0)
VIEW_AZIMUTH_RANGE, VIEW_ELEVATION_RANGE = (-180.0, 180.0), (-10.0, 89.0)
#: A point on a sphere's picture (a click or a drag; the picture spans [-1, 1]): a drag may leave the
#: picture, so more than 1, but bounded (x² + y² overflows past 1e154).
SPHERE_POINT_LIMIT = 1e3
#: The polar plot's scales, by the index of the page's button group.
SCALES = ("linear", "log")
#: The type a new page starts with when the command line names no BSDF.
DEFAULT_SPECS = ({"type": "phong", "exponent": 30.0},)


@dataclass
class Slot:
    """One BSDF of the page: its load_dict spec (the parameters set), the loaded BSDF and its sphere renderer."""

    spec: dict
    bsdf: object
    controls: tuple
    label: str
    editable: bool = True
    sphere: object = field(default=None, repr=False)
    source: object = field(default=None, repr=False)  # the command-line argument it came from, if any

    @property
    def type(self) -> str:
        return self.spec["type"]

    def lit_sphere(self):
        if self.sphere is None:
            self.sphere = data.LitSphere(self.bsdf)
        return self.sphere


def spec_from_xml(text: str) -> tuple[dict, bool]:
    """A load_dict spec from a ``<bsdf>`` snippet's direct ``float/integer/boolean/string/rgb`` children.

    Returns ``(spec, complete)``: ``complete`` is False when the snippet has
    nested elements (textures, nested BSDFs) that the dictionary leaves out, or
    a value this reading does not take as written (``value="abc"`` for a float,
    ``$name`` defaults, a boolean other than true/false); such a slot is loaded
    by Mitsuba's own XML parser, which refuses a bad value with its message,
    and is shown but not edited (its controls would not reach those).
    """
    root = ElementTree.fromstring(text)
    spec = {"type": root.get("type")}
    complete = True
    for element in root:
        name, value = element.get("name"), element.get("value")
        if name is None or value is None or len(element):
            complete = False
            continue
        try:
            if element.tag == "float":
                spec[name] = float(value)
            elif element.tag == "integer":
                spec[name] = int(value)
            elif element.tag == "boolean" and value.lower() in ("true", "false"):
                spec[name] = value.lower() == "true"
            elif element.tag == "rgb":
                spec[name] = {"type": "rgb", "value": [float(v) for v in value.replace(",", " ").split()]}
            elif element.tag == "string":
                spec[name] = value
            else:
                complete = False
        except ValueError:
            complete = False
    return spec, complete


class Viewer:
    """The state of one page.

    Parameters
    ----------
    sources : list of :class:`mitsuba_shade.compare.lobes.BSDFSource` (the command line's BSDFs, checked)
    files : :class:`params.FileRule`, the files this viewer may read
    """

    def __init__(self, sources=(), files: params.FileRule | None = None):
        self.files = files or params.FileRule()
        self.theta_i, self.phi_i = 30.0, 0.0
        self.light = (45.0, 35.0)  # azimuth, elevation of the sphere's light (degrees)
        self.environment = data.DEFAULT_ENVIRONMENT  # what the sphere reflects besides the light
        self.view = (-60.0, 25.0)  # azimuth, elevation of the 3D lobe's camera (degrees)
        self.log = False
        self.slots: list[Slot] = []
        specs = []
        for source in sources:
            if source.kind == "xml":
                spec, complete = spec_from_xml(source.content)
            else:
                spec = dict(source.content)
                # nested dictionaries other than an rgb value (textures, nested BSDFs): shown, not edited
                complete = all(not isinstance(v, dict) or v.get("type") == "rgb" for k, v in spec.items())
            specs.append((spec, complete, source))
        if not specs:
            specs = [(dict(s), True, None) for s in DEFAULT_SPECS]
        self.types = list(dict.fromkeys([s[0]["type"] for s in specs] + params.offered_types()))
        for spec, complete, source in specs[:MAX_BSDFS]:
            controls = params.parameter_specs(spec["type"], spec)
            for control in controls:  # "exponent=30" on the command line is the float 30, as in the page
                if control.kind == "float" and isinstance(spec.get(control.name), int) \
                        and not isinstance(spec.get(control.name), bool):
                    spec[control.name] = float(spec[control.name])
            try:
                if source is not None and not complete:
                    params.check_spec(spec)  # the values it gives directly; nested ones are Mitsuba's to check
                    bsdf = source.load()
                else:
                    bsdf = self._load(spec)
            except InputError as exc:
                if source is None or str(exc).startswith("could not load"):
                    raise
                raise InputError(f"could not load BSDF '{source.text}': {exc}") from None
            self.slots.append(Slot(spec, bsdf, controls,
                                   source.label if source is not None else spec["type"], complete,
                                   source=source))

    # -- changes from the page ---------------------------------------------------------------

    def _load(self, spec: dict):
        for name, value in spec.items():
            if name == "filename":
                self.files.check(value)
        return params.load_checked(spec)

    def set_type(self, index: int, bsdf_type: str | None) -> None:
        """Put a BSDF of ``bsdf_type`` (default parameters) in slot ``index``; None removes the slot (not the first)."""
        if not isinstance(index, int) or not 0 <= index < MAX_BSDFS:
            raise InputError(f"BSDF slot {index!r}; allowed: 0 to {MAX_BSDFS - 1}")
        if bsdf_type is None:
            if index == 0:
                raise InputError("the first BSDF (the reference) cannot be removed")
            if index < len(self.slots):
                del self.slots[index]
            return
        if bsdf_type not in self.types:
            raise InputError(f"unknown BSDF type '{bsdf_type}'; allowed: {', '.join(self.types)}")
        spec = {"type": bsdf_type}
        controls = params.parameter_specs(bsdf_type)
        if any(c.kind == "file" for c in controls):  # a file BSDF cannot load before a file is named
            bsdf = None
        else:
            bsdf = self._load(spec)
        slot = Slot(spec, bsdf, controls, bsdf_type)
        if index < len(self.slots):
            self.slots[index] = slot
        else:
            self.slots.append(slot)

    def control(self, index: int, name: str) -> params.ParamSpec:
        slot = self.slot(index)
        spec = next((c for c in slot.controls if c.name == name), None)
        if spec is None:
            raise InputError(f"{slot.type} has no parameter '{name}'; allowed: "
                             f"{', '.join(c.name for c in slot.controls)}")
        if not slot.editable:
            raise InputError(f"BSDF '{slot.label}' has nested elements and is not edited here; edit its file")
        return spec

    def slot(self, index: int) -> Slot:
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(self.slots):
            raise InputError(f"BSDF slot {index!r}; allowed: 0 to {len(self.slots) - 1}")
        return self.slots[index]

    def slot_index(self, raw) -> int:
        """The slot a menu entry names (the text "0" .. "3" of the page's "parameters of" menu)."""
        text = "" if isinstance(raw, bool) else str(raw).strip()
        if not re.fullmatch(r"[0-9]{1,3}", text) or not int(text) < len(self.slots):
            raise InputError(f"BSDF slot {raw!r}; allowed: {', '.join(map(str, range(len(self.slots))))}")
        return int(text)

    def set_param_slider(self, index: int, name: str, position) -> str:
        """:meth:`set_param` from a slider's ``position`` (log10 units on a log slider), which must lie inside
        the slider (:meth:`params.ParamSpec.slider_value`)."""
        return self.set_param(index, name, self.control(index, name).slider_value(position))

    def set_param(self, index: int, name: str, raw) -> str:
        """Set one parameter from its raw page value; returns 'warm' (same kernels) or 'new' (a new BSDF).

        The value is parsed (:func:`params.parse_value`: numbers finite, choices from the list, files by
        the :class:`params.FileRule`), checked against the type's declaration (:func:`params.check_spec`),
        then the BSDF is loaded with it exactly as at plugin load; only if
        that succeeds does the page's BSDF change. Where the loaded BSDF has the same parameter layout,
        the new values are copied into the page's BSDF through ``mi.traverse`` so the kernels compiled
        for it are reused. A new choice (a setting such as cooktorrance's ``fresnel``) drops the
        parameters the declaration no longer allows with it and gives the slot the controls it now has.
        """
        control = self.control(index, name)
        slot = self.slots[index]
        value = params.parse_value(control, raw, self.files)
        spec = params.with_param(slot.spec, name, value)
        if control.kind == "choice":  # a setting: parameters it no longer allows go, controls follow
            spec = params.applicable(spec)
        bsdf = params.load_checked(spec)
        how = "new"
        if slot.bsdf is not None and _copy_parameters(bsdf, slot.bsdf, name):
            how = "warm"
        else:
            slot.bsdf, slot.sphere = bsdf, None
        slot.spec = spec
        if control.kind == "choice":
            slot.controls = params.parameter_specs(slot.type, spec)
        return how

    def set_angles(self, theta_i=None, phi_i=None) -> None:
        theta = self.theta_i if theta_i is None else params.parse_in_range("theta_i", theta_i, *THETA_I_RANGE,
                                                                           "degrees", high_open=True)
        phi = self.phi_i if phi_i is None else params.parse_in_range("phi_i", phi_i, *PHI_I_RANGE, "degrees")
        self.theta_i, self.phi_i = theta, phi

    def set_light(self, azimuth, elevation) -> None:
        azimuth = params.parse_in_range("light azimuth", azimuth, *LIGHT_AZIMUTH_RANGE, "degrees")
        elevation = params.parse_in_range("light elevation", elevation, *LIGHT_ELEVATION_RANGE, "degrees")
        self.light = (azimuth % 360.0, elevation)

    def set_environment(self, environment) -> None:
        """The sphere's environment: one of :data:`data.ENVIRONMENT_CHOICES` (a browser may send anything)."""
        if environment not in data.ENVIRONMENT_CHOICES:
            raise InputError(f"environment '{environment}' is not one of {', '.join(data.ENVIRONMENT_CHOICES)}")
        self.environment = environment

    def set_light_from_point(self, x, y) -> None:
        """The light shining from the point ``(x, y)`` of a sphere's picture (which spans [-1, 1]; the
        sphere's radius is :func:`data.sphere_radius_fraction` of it)."""
        point = [params.parse_in_range(f"sphere point {axis}", v, -SPHERE_POINT_LIMIT, SPHERE_POINT_LIMIT)
                 for axis, v in (("x", x), ("y", y))]
        radius = data.sphere_radius_fraction()
        self.set_light(*data.light_from_point(point[0] / radius, point[1] / radius))

    def set_view(self, azimuth, elevation) -> None:
        """The 3D lobe's camera: azimuth and elevation in degrees."""
        self.view = (params.parse_in_range("view azimuth", azimuth, *VIEW_AZIMUTH_RANGE, "degrees"),
                     params.parse_in_range("view elevation", elevation, *VIEW_ELEVATION_RANGE, "degrees"))

    def set_scale(self, active) -> None:
        """The polar plot's scale from the index of the page's button group (0 linear, 1 log)."""
        self.log = params.parse_choice("scale", active, range(len(SCALES))) == SCALES.index("log")

    # -- what the page shows -----------------------------------------------------------------

    def loaded(self) -> list[tuple[int, Slot]]:
        """The slots whose BSDF is loaded (a ``measured`` slot waits for its file)."""
        return [(i, s) for i, s in enumerate(self.slots) if s.bsdf is not None]

    def polar(self) -> dict:
        """``{slot: (theta_o_deg, f cos)}`` at the current incident direction."""
        return {i: data.polar_data(s.bsdf, self.theta_i, self.phi_i) for i, s in self.loaded()}

    def sphere(self, index: int) -> np.ndarray:
        slot = self.slot(index)
        return slot.lit_sphere().render(data.light_direction(*self.light), self.environment)

    def slice(self, index: int):
        return data.slice_data(self.slot(index).bsdf)

    def albedo(self) -> dict:
        return {i: data.albedo_data(s.bsdf, phi_i_deg=self.phi_i) for i, s in self.loaded()}

    def metrics(self) -> dict:
        """``{slot: relative L2 from slot 0}`` at the current incident direction, for slots 1..."""
        loaded = self.loaded()
        if not loaded or loaded[0][0] != 0:
            return {}
        reference = loaded[0][1].bsdf
        return {i: data.metric(s.bsdf, reference, self.theta_i, self.phi_i) for i, s in loaded[1:]}

    def lobe(self, index: int, azimuth=None, elevation=None):
        """The 3D lobe image and peak, seen from :attr:`view` (or from ``azimuth``, ``elevation``, which
        then become the view)."""
        if azimuth is not None or elevation is not None:
            self.set_view(self.view[0] if azimuth is None else azimuth,
                          self.view[1] if elevation is None else elevation)
        return data.lobe_image(self.slot(index).bsdf, self.theta_i, self.phi_i, *self.view)

    def xml(self, index: int) -> str:
        """The slot's BSDF as a ``<bsdf>`` element; a non-editable one as its file gave it (XML), or a note."""
        slot = self.slot(index)
        if slot.editable:
            return params.xml_snippet(slot.spec)
        if slot.source is not None and slot.source.kind == "xml":
            return slot.source.content
        return f"<!-- {slot.label}: nested elements; export its file {slot.source.text if slot.source else ''} -->"


def _copy_parameters(source, target, name: str) -> bool:
    """Copy ``mi.traverse(source)``'s values into ``target`` if both have the same layout and ``name`` is one
    of them (so the change reaches the kernels as data); False, copying nothing, otherwise."""
    import drjit as dr
    import mitsuba as mi

    if type(source) is not type(target) or source.class_name() != target.class_name():
        return False
    new, live = mi.traverse(source), mi.traverse(target)
    keys = list(live.keys())
    if keys != list(new.keys()) or not ({name, f"{name}.value"} & set(keys)):
        return False
    for key in keys:
        if type(new[key]) is not type(live[key]) or dr.width(new[key]) != dr.width(live[key]):
            return False
    for key in keys:
        live[key] = type(live[key])(new[key])
    live.update()
    return True
