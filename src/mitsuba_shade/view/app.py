"""The Bokeh server app of ``mitsuba-shade view``: one document (and one :class:`state.Viewer`) per tab.

Bokeh's widgets and plots do the work; the only JavaScript is the glue that
turns an export into a file download (:data:`DOWNLOAD_JS`). The page loads
BokehJS from this server (Bokeh's "server" resources), nothing from the
network. Every callback catches :class:`InputError` (and, as a last resort,
any exception) and shows it in the page's message box, so a bad value never
stops the server.

Updates: a parameter change first pushes the in-plane curve and the lit
sphere (the views the latency target names), then, :data:`SLOW_DELAY_MS`
after the last change, the slice, the albedo, the 3D lobe and the metric (an
angle change: only those of :data:`SLOW_VIEWS` that depend on the angle).
"""

from __future__ import annotations

import csv as csv_module
import functools
import html
import io as io_module
import logging
import math
import time
import traceback
from pathlib import Path

import numpy as np

from mitsuba_shade.compare import lobes
from mitsuba_shade.io import InputError
from mitsuba_shade.server_guard import PeriodicTask
from mitsuba_shade.view import data, params, state

log = logging.getLogger("mitsuba_shade.view")

#: Line colours of the BSDF slots (reference first).
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")
NONE = "(none)"
#: The file menu's entry before a file is picked.
NO_FILE = "(choose a file)"
#: Milliseconds after the last change at which the slow views (slice, albedo, 3D lobe, metric) update.
SLOW_DELAY_MS = 120
#: The slow views, in the order they update. An angle change needs only those that depend on it:
#: the slice depends on neither angle, the albedo (an integral over θi) only on φi.
SLOW_VIEWS = ("albedo", "slice", "lobe", "metric")
#: Milliseconds between two passes of the path-traced sphere.
TRACE_PERIOD_MS = 150
#: The glue behind the export buttons: a changed ``download`` source becomes a file download.
DOWNLOAD_JS = """
const d = source.data;
if (!d.text || d.text.length == 0) { return; }
const blob = new Blob([d.text[0]], {type: d.mime[0]});
const a = document.createElement('a');
a.href = URL.createObjectURL(blob);
a.download = d.filename[0];
document.body.appendChild(a); a.click(); a.remove();
"""


def _slot_label(index: int) -> str:
    return "reference" if index == 0 else f"BSDF {chr(ord('A') + index - 1)}"


class Page:
    """The widgets and plots of one tab, wired to its :class:`state.Viewer`."""

    def __init__(self, doc, viewer: state.Viewer):
        from bokeh import events
        from bokeh.layouts import column, row
        from bokeh.models import (Button, ColorBar, ColumnDataSource, CustomJS, Div, InlineStyleSheet, Legend,
                                  LogColorMapper, PreText, RadioButtonGroup, Select, Slider, Toggle)
        from bokeh.plotting import figure

        self.doc, self.viewer = doc, viewer
        self.edited = 0
        self._syncing = False
        self._slow_pending = None
        self._slow_views: set[str] = set()  # the slow views the pending update will compute
        self.timings: list[float] = []  # seconds of each parameter change's first push (polar + sphere)
        self.message = Div(text="", name="message", width=330, styles={"color": "#b00020"})
        self.status = Div(text="", name="status", width=330)

        self.type_selects = []
        for i in range(state.MAX_BSDFS):
            options = list(viewer.types) if i == 0 else [NONE] + list(viewer.types)
            value = viewer.slots[i].type if i < len(viewer.slots) else NONE
            select = Select(title=_slot_label(i), value=value, options=options, name=f"type_{i}", width=160)
            select.on_change("value", self._guard(lambda attr, old, new, i=i: self.on_type(i, new)))
            self.type_selects.append(select)
        self.edit_select = Select(title="parameters of", value="0", name="edit",
                                  options=self._edit_options(), width=160)
        self.edit_select.on_change("value", self._guard(lambda attr, old, new: self.on_edit(new)))
        self.param_box = column(name="params")

        self.theta = Slider(title="θi (degrees)", start=state.THETA_I_RANGE[0], end=89, step=0.5, value=viewer.theta_i, name="theta_i",
                            width=320)
        self.phi = Slider(title="φi (degrees)", start=state.PHI_I_RANGE[0], end=state.PHI_I_RANGE[1], step=1, value=viewer.phi_i, name="phi_i",
                          width=320)
        self.theta.on_change("value", self._guard(lambda a, o, n: self.on_angles()))
        self.phi.on_change("value", self._guard(lambda a, o, n: self.on_angles()))
        self.scale = RadioButtonGroup(labels=["linear", "log"], active=0, name="scale")
        self.scale.on_change("active", self._guard(lambda a, o, n: self.on_scale(n)))
        self.light_az = Slider(title="light azimuth (degrees)", start=0, end=360, step=1, value=viewer.light[0],
                               name="light_azimuth", width=320)
        self.light_el = Slider(title="light elevation (degrees)", start=-90, end=90, step=1,
                               value=viewer.light[1], name="light_elevation", width=320)
        self.environment = Select(title="environment (what the sphere reflects besides the light)",
                                  value=viewer.environment, options=list(data.ENVIRONMENT_CHOICES),
                                  name="environment", width=320)
        self.environment.on_change("value", self._guard(lambda a, o, n: self.on_environment(n)))
        self.light_az.on_change("value", self._guard(lambda a, o, n: self.on_light_sliders()))
        self.light_el.on_change("value", self._guard(lambda a, o, n: self.on_light_sliders()))
        self.view_az = Slider(title="3D view azimuth", start=state.VIEW_AZIMUTH_RANGE[0],
                              end=state.VIEW_AZIMUTH_RANGE[1], step=5, value=viewer.view[0], name="view_azimuth",
                              width=250)
        self.view_el = Slider(title="3D view elevation", start=state.VIEW_ELEVATION_RANGE[0],
                              end=state.VIEW_ELEVATION_RANGE[1], step=5, value=viewer.view[1],
                              name="view_elevation", width=250)
        for slider in (self.view_az, self.view_el):
            slider.on_change("value", self._guard(lambda a, o, n: self.on_view()))

        # -- plots ---------------------------------------------------------------------------
        self.polar_sources = [ColumnDataSource({"x": [], "y": [], "theta_o": [], "fcos": []}, name=f"polar_{i}")
                              for i in range(state.MAX_BSDFS)]
        self.diff_sources = [ColumnDataSource({"theta_o": [], "diff": []}, name=f"polar_diff_{i}")
                             for i in range(state.MAX_BSDFS)]
        self.incident_source = ColumnDataSource({"x": [], "y": []}, name="incident")
        self.polar = figure(title="f·cos θo in the plane of incidence", width=440, height=260, match_aspect=True,
                            tools="pan,wheel_zoom,box_zoom,reset,save", name="polar_plot")
        self.polar.line("x", "y", source=self.incident_source, color="#999999", line_dash="dashed")
        self.diff = figure(title="difference from the reference", width=440, height=180,
                           tools="pan,wheel_zoom,box_zoom,reset,save", x_range=(-90, 90), name="diff_plot")
        self.diff.xaxis.axis_label = "θo (degrees; < 0: side of ωi)"
        self.albedo_sources = [ColumnDataSource({"theta_i": [], "albedo": []}, name=f"albedo_{i}")
                               for i in range(state.MAX_BSDFS)]
        self.albedo = figure(title="directional albedo against θi", width=360, height=260, x_range=(0, 90),
                             tools="pan,wheel_zoom,box_zoom,reset,save", name="albedo_plot")
        self.albedo.xaxis.axis_label = "θi (degrees)"
        self.polar_lines, self.diff_lines, self.albedo_lines = [], [], []
        for i in range(state.MAX_BSDFS):
            self.polar_lines.append(self.polar.line("x", "y", source=self.polar_sources[i], color=COLOURS[i],
                                                    line_width=2))
            self.diff_lines.append(self.diff.line("theta_o", "diff", source=self.diff_sources[i], color=COLOURS[i],
                                                  line_width=2))
            self.albedo_lines.append(self.albedo.line("theta_i", "albedo", source=self.albedo_sources[i],
                                                      color=COLOURS[i], line_width=2))
        # Legends list the loaded slots only (set_legends): an empty slot's entry would show greyed out. The
        # albedo legend sits below its plot: inside, it covered the reference curve (albedo near 1 at small θi).
        self.legends = {}
        for fig, place in ((self.polar, "top_left"), (self.albedo, "below")):
            legend = Legend(items=[], name=f"{fig.name}_legend", background_fill_alpha=0.6,
                            label_text_font_size="8pt", click_policy="hide")
            if place == "below":
                legend.orientation = "horizontal"
                fig.add_layout(legend, "below")
            else:
                legend.location = place
                fig.add_layout(legend)
            self.legends[fig.name] = legend

        self.sphere_sources, self.spheres = [], []
        extent = 1.0
        for i in range(state.MAX_BSDFS):
            source = ColumnDataSource({"image": [np.zeros((2, 2), np.uint32)]}, name=f"sphere_{i}")
            fig = figure(title=f"{_slot_label(i)}: lit sphere", frame_width=220,
                         frame_height=220, x_range=(-extent, extent), y_range=(-extent, extent), tools="save",
                         toolbar_location="above", name=f"sphere_plot_{i}", title_location="above")
            fig.title.text_font_size = "8pt"
            fig.axis.visible = False
            fig.grid.visible = False
            fig.image_rgba("image", x=-extent, y=-extent, dw=2 * extent, dh=2 * extent, source=source)
            for event in (events.Tap, events.Pan, events.PanEnd):
                fig.on_event(event, self._guard(self.on_sphere_event))
            self.sphere_sources.append(source)
            self.spheres.append(fig)

        self.traced = None  # the edited BSDF's path-traced sphere while the toggle is on
        self._trace = PeriodicTask(doc, self._guard(self.trace_step), TRACE_PERIOD_MS)
        self.trace_toggle = Toggle(label="path-trace the sphere (Mitsuba, progressive)", active=False,
                                   name="trace", width=320)
        self.trace_toggle.on_change("active", self._guard(lambda a, o, n: self.on_trace(n)))
        self.trace_source = ColumnDataSource({"image": [np.zeros((2, 2), np.uint32)]}, name="traced")
        self.trace_fig = figure(title="path-traced", frame_width=220, frame_height=220, x_range=(-1, 1),
                                y_range=(-1, 1), tools="save", name="traced_plot", visible=False)
        self.trace_fig.title.text_font_size = "8pt"
        self.trace_fig.axis.visible = False
        self.trace_fig.grid.visible = False
        self.trace_fig.image_rgba("image", x=-1, y=-1, dw=2, dh=2, source=self.trace_source)

        self.slice_source = ColumnDataSource({"image": [np.zeros((2, 2))]}, name="slice")
        self.slice_mapper = LogColorMapper(palette="Magma256", low=1e-3, high=1.0)
        self.slice = figure(title="f over θh × θd (φd = 90°, log)", frame_width=240, frame_height=240, x_range=(0, 90),
                            y_range=(0, 90), tools="save", name="slice_plot")
        self.slice.image("image", x=0, y=0, dw=90, dh=90, source=self.slice_source, color_mapper=self.slice_mapper)
        self.slice.add_layout(ColorBar(color_mapper=self.slice_mapper, width=8), "right")
        self.slice.xaxis.axis_label, self.slice.yaxis.axis_label = "θh (degrees)", "θd (degrees)"

        self.lobe_source = ColumnDataSource({"image": [np.zeros((2, 2), np.uint32)]}, name="lobe")
        self.lobe = figure(title="3D lobe", frame_width=240, frame_height=240, x_range=(0, 1), y_range=(0, 1), tools="save",
                           name="lobe_plot")
        self.lobe.axis.visible = False
        self.lobe.grid.visible = False
        self.lobe.image_rgba("image", x=0, y=0, dw=1, dh=1, source=self.lobe_source)

        self.metric = Div(text="", name="metric", width=440)
        # the snippet wraps at spaces (then anywhere) inside the controls' width: a long line was clipped
        self.xml = PreText(text="", name="xml", width=330, stylesheets=[InlineStyleSheet(
            css="pre { white-space: pre-wrap; overflow-wrap: anywhere; max-width: 330px; }")])
        self.download = ColumnDataSource({"filename": [], "text": [], "mime": []}, name="download")
        self.download.js_on_change("data", CustomJS(args={"source": self.download}, code=DOWNLOAD_JS))
        csv_button = Button(label="export CSV (current views)", name="export_csv", width=160)
        xml_button = Button(label="export XML <bsdf>", name="export_xml", width=160)
        csv_button.on_click(self._guard(lambda: self.export("csv")))
        xml_button.on_click(self._guard(lambda: self.export("xml")))

        controls = column(Div(text="<b>mitsuba-shade view</b>"), row(*self.type_selects[:2]),
                          row(*self.type_selects[2:]), self.edit_select, self.param_box, self.theta, self.phi,
                          self.scale, Div(text="<i>click or drag on a sphere to move its light</i>"),
                          self.light_az, self.light_el, self.environment, self.trace_toggle, self.message, self.status,
                          row(csv_button, xml_button), self.xml, width=340)
        views = column(row(column(self.polar, self.diff), column(self.albedo, self.metric)),
                       row(*self.spheres, self.trace_fig), row(self.slice, column(self.lobe, self.view_az, self.view_el)))
        self.root = row(controls, views, name="root")
        self.build_controls()
        self.update_all()
        doc.add_root(self.root)
        doc.add_root(self.download)  # not drawn: the export buttons' data, watched by DOWNLOAD_JS
        doc.title = "mitsuba-shade view"

    # -- wiring -------------------------------------------------------------------------------

    def _guard(self, callback):
        """``callback`` with every error shown on the page (and logged); the server keeps running."""

        @functools.wraps(callback)  # Bokeh checks a callback's signature: keep the wrapped one's
        def run(*args):
            try:
                callback(*args)
            except InputError as exc:
                self.show_error(str(exc))
            except Exception as exc:  # a bug: show it and keep serving, never let the tab's session die
                log.error("viewer callback failed:\n%s", traceback.format_exc())
                self.show_error(f"internal error: {type(exc).__name__}: {exc}")

        return run

    def show_error(self, text: str) -> None:
        self.message.text = html.escape(text, quote=False)

    def clear_error(self) -> None:
        if self.message.text:
            self.message.text = ""

    def _edit_options(self):
        return [(str(i), f"{_slot_label(i)}: {s.type}") for i, s in enumerate(self.viewer.slots)]

    # -- parameter controls --------------------------------------------------------------------

    def build_controls(self) -> None:
        """The edited BSDF's controls: a slider and a text field per number, a colour picker and a text
        field per spectrum, a menu per choice, a text field per file."""
        from bokeh.layouts import row
        from bokeh.models import ColorPicker, Div, Select, Slider, TextInput

        slot = self.viewer.slots[self.edited]
        widgets = [Div(text=html.escape(f"{_slot_label(self.edited)}: {slot.label}"), width=320)]
        if not slot.editable:
            widgets.append(Div(text="this BSDF has nested elements (textures): shown, not edited here", width=320))
        for control in slot.controls:
            value = slot.spec.get(control.name, control.default)
            base = f"param_{control.name}"
            if control.kind in ("float", "int"):
                low, high = control.slider_range()
                number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else low
                start, end, step, log_scale = control.slider_scale()
                if log_scale:
                    position = math.log10(min(max(number, low), high))
                    title = f"{control.name} (log10)"
                else:
                    position = min(max(number, start), end)
                    title = control.name
                slider = Slider(title=title, start=start, end=end, step=step, value=position,
                                name=f"{base}_slider", width=200, disabled=not slot.editable)
                shown = "" if value is None else value if isinstance(value, str) else f"{number:g}"  # int_ior="bk7"
                text = TextInput(value=shown, name=f"{base}_text", width=100,
                                 disabled=not slot.editable)
                slider.on_change("value", self._guard(lambda a, o, n, c=control, t=text: self.on_slider(c, n, t)))
                text.on_change("value", self._guard(
                    lambda a, o, n, c=control, s=slider, lg=log_scale: self.on_text(c, n, s, lg)))
                widgets.append(row(slider, text))
            elif control.kind == "spectrum":
                widgets.append(Div(text=html.escape(control.name), width=320))
                picker = ColorPicker(title="colour", color=params.linear_to_srgb_hex(
                    value if value is not None else 0.5), name=f"{base}_color", width=90, disabled=not slot.editable)
                shown = value if value is not None else ""
                if isinstance(shown, dict):
                    shown = ", ".join(f"{v:g}" for v in shown["value"])
                text = TextInput(title="value, or r, g, b", value=f"{shown:g}" if isinstance(shown, float) else
                                 str(shown), name=f"{base}_text", width=200, disabled=not slot.editable)
                picker.on_change("color", self._guard(lambda a, o, n, c=control, t=text: self.on_colour(c, n, t)))
                text.on_change("value", self._guard(lambda a, o, n, c=control: self.apply(c.name, n)))
                widgets.append(row(picker, text))
            elif control.kind in ("choice", "bool"):
                options = list(control.choices) if control.kind == "choice" else ["true", "false"]
                shown = str(value).lower() if control.kind == "bool" else (value if value in options else options[0])
                select = Select(title=control.name, value=shown, options=options, name=f"{base}_select", width=200,
                                disabled=not slot.editable)
                select.on_change("value", self._guard(lambda a, o, n, c=control: self.apply(c.name, n)))
                widgets.append(select)
            else:  # file or free text
                title = f"{control.name} (a file inside --data)" if control.kind == "file" else control.name
                text = TextInput(title=title, value="" if value is None else str(value), name=f"{base}_text",
                                 width=320, disabled=not slot.editable)
                text.on_change("value", self._guard(lambda a, o, n, c=control: self.apply(c.name, n)))
                if control.kind == "file":
                    # the allowed files of this type's suffix, to pick from instead of typing a name
                    offered = self.viewer.files.choices(params.FILE_SUFFIXES.get(slot.type, ()))
                    shown = next((f for f in offered if value and _same_file(self.viewer.files, f, value)),
                                 NO_FILE)
                    menu = Select(title=f"{control.name}: files you may open", value=shown,
                                  options=[NO_FILE] + offered, name=f"{base}_choose", width=320,
                                  disabled=not slot.editable or not offered)
                    menu.on_change("value", self._guard(
                        lambda a, o, n, c=control, t=text: self.on_file_choice(c, n, t)))
                    widgets.append(menu)
                widgets.append(text)
        self.param_box.children = widgets
        self.xml.text = self.viewer.xml(self.edited)
        self.xml.tags = [self.edited]  # which slot the snippet is of

    def on_file_choice(self, control, choice, text) -> None:
        """A file picked from the menu: applied as if typed (the same file rule), shown in the text field."""
        if choice == NO_FILE:
            return
        self.apply(control.name, choice)
        self._syncing = True
        try:
            text.value = choice
        finally:
            self._syncing = False

    def on_slider(self, control, position, text) -> None:
        """A slider moved: its position goes to the viewer as sent (which maps and checks it), then the
        text field shows the value applied."""
        if self._syncing:
            return
        self.apply(control.name, position, slider=True)
        value = self.viewer.slots[self.edited].spec[control.name]
        self._syncing = True
        try:
            text.value = f"{value:.4g}"
        finally:
            self._syncing = False

    def on_text(self, control, raw, slider, log_scale) -> None:
        if self._syncing:
            return
        self.apply(control.name, raw)
        value = float(self.viewer.slots[self.edited].spec[control.name])
        position = math.log10(value) if log_scale and value > 0 else value
        if slider.start <= position <= slider.end:
            self._syncing = True
            try:
                slider.value = position
            finally:
                self._syncing = False

    def on_colour(self, control, colour, text) -> None:
        self.apply(control.name, colour)
        value = self.viewer.slots[self.edited].spec[control.name]
        self._syncing = True
        try:
            text.value = ", ".join(f"{v:.4g}" for v in value["value"]) if isinstance(value, dict) else f"{value:g}"
        finally:
            self._syncing = False

    def apply(self, name: str, raw, slider: bool = False) -> None:
        """One parameter of the edited BSDF from the page (``raw`` a slider position if ``slider``): validated,
        applied, views updated (or the message)."""
        if self._syncing:
            return
        start = time.perf_counter()
        before = self.viewer.slots[self.edited].controls
        how = (self.viewer.set_param_slider if slider else self.viewer.set_param)(self.edited, name, raw)
        if self.viewer.slots[self.edited].controls != before:  # a setting that changes which parameters apply
            self.build_controls()
        self.clear_error()
        self.update_fast(self.edited)
        self.timings.append(time.perf_counter() - start)
        value = self.viewer.slots[self.edited].spec[name]
        shown = f"{value:.4g}" if isinstance(value, float) else str(raw)
        self.status.text = html.escape(f"{name} = {shown}: {1e3 * self.timings[-1]:.0f} ms on the server "
                                       f"({'same BSDF, same kernels' if how == 'warm' else 'new BSDF'})")
        self.xml.text = self.viewer.xml(self.edited)
        self.restart_trace()
        self.schedule_slow()

    def schedule_slow(self, views=SLOW_VIEWS) -> None:
        """The slow ``views``, once, :data:`SLOW_DELAY_MS` after the last change: a dragged slider's fast views
        (pushed at once) are not held up by them, and a burst of changes computes them once (the union of
        the views each change asked for)."""
        self._slow_views.update(views)
        if self._slow_pending is not None:
            try:
                self.doc.remove_timeout_callback(self._slow_pending)
            except ValueError:  # it has just run
                pass
        self._slow_pending = self.doc.add_timeout_callback(self._guard(self._run_slow), SLOW_DELAY_MS)

    def _run_slow(self) -> None:
        views, self._slow_views, self._slow_pending = self._slow_views, set(), None
        self.update_slow(views)

    # -- other controls ------------------------------------------------------------------------

    def on_type(self, index: int, value: str) -> None:
        viewer = self.viewer
        if index >= len(viewer.slots) + 1 and value != NONE:
            index = len(viewer.slots)  # slots are kept contiguous: the next free one
        viewer.set_type(index, None if value == NONE else value)
        self.clear_error()
        for i, select in enumerate(self.type_selects):  # the menus show the slots as they now are
            wanted = viewer.slots[i].type if i < len(viewer.slots) else NONE
            if select.value != wanted:
                select.value = wanted
        self.edit_select.options = self._edit_options()
        self.edited = min(index, len(viewer.slots) - 1) if value != NONE else 0
        self.edit_select.value = str(self.edited)
        self.build_controls()
        self.update_polar()
        self.update_spheres()
        self.restart_trace()
        self.schedule_slow()

    def on_edit(self, value: str) -> None:
        index = self.viewer.slot_index(value)
        self.clear_error()
        if index == self.edited:  # set by on_type, which rebuilds the controls itself
            return
        self.edited = index
        self.build_controls()
        self.restart_trace()
        self.update_slow()

    def on_angles(self) -> None:
        phi_before = self.viewer.phi_i
        self.viewer.set_angles(self.theta.value, self.phi.value)
        self.clear_error()
        self.update_polar()
        self.schedule_slow(("lobe", "metric") + (("albedo",) if self.viewer.phi_i != phi_before else ()))

    def on_scale(self, active) -> None:
        self.viewer.set_scale(active)
        self.clear_error()
        self.update_polar()

    def on_view(self) -> None:
        self.viewer.set_view(self.view_az.value, self.view_el.value)
        self.clear_error()
        self.update_lobe()

    def set_legends(self, shown) -> None:
        """The polar and albedo legends: one entry per slot in ``shown`` (the loaded ones), no empty slot."""
        from bokeh.models import LegendItem

        for name, lines in (("polar_plot", self.polar_lines), ("albedo_plot", self.albedo_lines)):
            if [item.renderers[0] for item in self.legends[name].items] != [lines[i] for i in shown]:
                self.legends[name].items = [LegendItem(label=_slot_label(i), renderers=[lines[i]]) for i in shown]

    def on_environment(self, environment) -> None:
        self.viewer.set_environment(environment)
        self.clear_error()
        self.update_spheres()
        self.restart_trace()

    def on_light_sliders(self) -> None:
        if self._syncing:
            return
        self.viewer.set_light(self.light_az.value, self.light_el.value)
        self.clear_error()
        self.update_spheres()
        self.restart_trace()

    def on_sphere_event(self, event) -> None:
        if event.x is None or event.y is None:
            return
        self.viewer.set_light_from_point(event.x, event.y)
        self.clear_error()
        self._syncing = True
        try:
            self.light_az.value, self.light_el.value = round(self.viewer.light[0]), round(self.viewer.light[1])
        finally:
            self._syncing = False
        self.update_spheres()
        self.restart_trace()

    # -- views ---------------------------------------------------------------------------------

    def update_all(self) -> None:
        self.update_polar()
        self.update_spheres()
        self.update_slow()

    def update_fast(self, index: int) -> None:
        """What a parameter change shows first: the in-plane curves and this BSDF's sphere."""
        self.update_polar()
        self.update_sphere(index)

    def update_slow(self, views=SLOW_VIEWS) -> None:
        updates = {"albedo": self.update_albedo, "slice": self.update_slice, "lobe": self.update_lobe,
                   "metric": self.update_metric}
        for view in SLOW_VIEWS:
            if view in views:
                updates[view]()

    def update_polar(self) -> None:
        viewer = self.viewer
        curves = viewer.polar()
        reference = curves.get(0)
        top = max([float(np.max(c[1])) for c in curves.values()] + [1e-12])
        floor = top * 10.0 ** -lobes.LOG_DECADES
        for i in range(state.MAX_BSDFS):
            if i in curves:
                theta_o, fcos = curves[i]
                x, y = data.polar_xy(theta_o, fcos, viewer.log, floor)
                self.polar_sources[i].data = {"x": x, "y": y, "theta_o": theta_o, "fcos": fcos}
                self.diff_sources[i].data = ({"theta_o": theta_o, "diff": fcos - reference[1]}
                                             if reference is not None and i > 0 else {"theta_o": [], "diff": []})
            else:
                self.polar_sources[i].data = {"x": [], "y": [], "theta_o": [], "fcos": []}
                self.diff_sources[i].data = {"theta_o": [], "diff": []}
            self.polar_lines[i].visible = self.albedo_lines[i].visible = i in curves
        self.set_legends(sorted(curves))
        radius = lobes.LOG_DECADES if viewer.log else top
        t = math.radians(viewer.theta_i)
        self.incident_source.data = {"x": [0.0, -radius * math.sin(t)], "y": [0.0, radius * math.cos(t)]}
        scale = f"log, {lobes.LOG_DECADES} decades below the peak {top:.3g}" if viewer.log else "linear"
        self.polar.title.text = (f"f·cos θo in the plane of incidence, θi = {viewer.theta_i:g}°, "
                                 f"φi = {viewer.phi_i:g}° ({scale})")

    # -- the path-traced sphere -----------------------------------------------------------------

    def on_trace(self, active: bool) -> None:
        self.trace_fig.visible = active
        if active:
            self.restart_trace()
        else:
            self._stop_trace()
            self.traced = None

    def restart_trace(self) -> None:
        """Start refining the edited BSDF's path-traced sphere afresh (after any change it shows)."""
        if not self.trace_toggle.active:
            return
        slot = self.viewer.slots[self.edited]
        if slot.bsdf is None:
            return
        direction = data.light_direction(*self.viewer.light)
        if (self.traced is not None and self.traced.bsdf is slot.bsdf and np.allclose(self.traced.direction, direction)
                and self.traced.environment == self.viewer.environment):
            self.traced.reset()  # the same scene: a parameter changed in place, kernels stay warm
        else:
            self.traced = data.TracedSphere(slot.bsdf, direction, environment=self.viewer.environment)
        self._trace.start()

    def _stop_trace(self) -> None:
        self._trace.stop()

    def trace_step(self) -> None:
        if self.traced is None:
            self._stop_trace()
            return
        image = self.traced.step()
        self.trace_source.data = {"image": [data.rgba_image(image)]}
        self.trace_fig.title.text = f"{_slot_label(self.edited)}: path-traced, {self.traced.spp} spp"
        if self.traced.spp >= data.TRACE_MAX_SPP:
            self._stop_trace()  # converged enough: the picture stays

    def update_sphere(self, index: int) -> None:
        self.spheres[index].visible = True  # a file BSDF's sphere appears once its file has loaded
        self.sphere_sources[index].data = {"image": [data.rgba_image(self.viewer.sphere(index))]}

    def update_spheres(self) -> None:
        loaded = dict(self.viewer.loaded())
        for i in range(state.MAX_BSDFS):
            self.spheres[i].visible = i in loaded
            if i in loaded:
                self.update_sphere(i)

    def update_albedo(self) -> None:
        curves = self.viewer.albedo()
        for i in range(state.MAX_BSDFS):
            theta, value = curves.get(i, ([], []))
            self.albedo_sources[i].data = {"theta_i": theta, "albedo": value}

    def update_slice(self) -> None:
        slot = self.viewer.slots[self.edited]
        if slot.bsdf is None:
            return
        _, _, image = self.viewer.slice(self.edited)
        finite = image[np.isfinite(image) & (image > 0)]
        high = float(finite.max()) if finite.size else 1.0
        low = max(high * 10.0 ** -lobes.LOG_DECADES, float(finite.min()) if finite.size else 1e-4)
        self.slice_mapper.update(low=low, high=high)
        self.slice_source.data = {"image": [np.where(np.isfinite(image), np.maximum(image, low), low)]}
        self.slice.title.text = f"{_slot_label(self.edited)}: f over θh × θd (φd = 90°, log)"

    def update_lobe(self) -> None:
        slot = self.viewer.slots[self.edited]
        if slot.bsdf is None:
            return
        image, peak = self.viewer.lobe(self.edited)
        self.lobe_source.data = {"image": [data.rgba_image(image)]}
        self.lobe.title.text = f"{_slot_label(self.edited)}: 3D lobe at θi = {self.viewer.theta_i:g}° (peak {peak:.3g})"

    def update_metric(self) -> None:
        values = self.viewer.metrics()
        if not values:
            self.metric.text = "<i>add a second BSDF to compare it with the reference</i>"
            self.metric.tags = []
            return
        rows = "".join(f"<tr><td style='color:{COLOURS[i]}'>{_slot_label(i)} vs reference</td>"
                       f"<td class='metric-value' data-slot='{i}'>{v:.6g}</td></tr>" for i, v in values.items())
        self.metric.text = (f"<b>relative L2 at θi = {self.viewer.theta_i:g}°</b> "
                            "√(∫(f − f_ref)² cos θo dωo / ∫ f_ref² cos θo dωo)<table>" + rows + "</table>")
        self.metric.tags = [float(v) for v in values.values()]

    # -- export --------------------------------------------------------------------------------

    def export(self, what: str) -> None:
        if what == "xml":
            text, filename, mime = self.viewer.xml(self.edited) + "\n", "bsdf.xml", "application/xml"
        else:
            text, filename, mime = self.csv_text(), "view.csv", "text/csv"
        self.download.data = {"filename": [filename], "text": [text], "mime": [mime]}

    def csv_text(self) -> str:
        """The numbers of the current views in the ``lobes`` command's CSV layout (:func:`lobes.csv_rows`)."""
        viewer = self.viewer
        loaded = viewer.loaded()
        labels = {i: f"{_slot_label(i)}: {params.xml_snippet(s.spec).splitlines()[0]}" for i, s in loaded}
        polar = viewer.polar()
        albedo = viewer.albedo()
        table = {"polar": {"theta_i_deg": [viewer.theta_i], "theta_o_deg": polar[loaded[0][0]][0],
                           "curves": {labels[i]: polar[i][1][None, :] for i, _ in loaded}},
                 "albedo": {"theta_i_deg": albedo[loaded[0][0]][0], "curves": {labels[i]: albedo[i][1]
                                                                               for i, _ in loaded}},
                 "metrics": {f"{labels[i]} vs {labels[0]}": {viewer.theta_i: v} for i, v in viewer.metrics().items()}}
        out = io_module.StringIO()
        writer = csv_module.writer(out)
        writer.writerow(lobes.CSV_COLUMNS)
        for row in lobes.csv_rows(table):
            writer.writerow([f"{v:.9g}" if isinstance(v, (float, np.floating)) else v for v in row])
        return out.getvalue()


def _same_file(files: params.FileRule, choice: str, value: str) -> bool:
    """Whether the menu entry ``choice`` is the file ``value`` (a path the rule returned earlier)."""
    try:
        return files.check(choice) == Path(value)
    except InputError:  # gone since it was listed
        return False


def make_application(sources, files: params.FileRule):
    """A Bokeh ``Application`` that gives every new tab its own :class:`state.Viewer` and :class:`Page`."""
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler

    def build(doc):
        Page(doc, state.Viewer(sources, files))

    return Application(FunctionHandler(build))


def make_server(sources, files: params.FileRule, host: str = "127.0.0.1", port: int = 0, io_loop=None,
                extra_hosts=()):
    """The Bokeh server on ``host:port`` (0: a free port), not started; BokehJS served by itself.

    It answers only requests whose ``Host`` (and ``Origin``, where sent) is the bound address,
    ``localhost``/``127.0.0.1`` with its port, or one of ``extra_hosts`` (``HOST`` or ``HOST:PORT``):
    :mod:`mitsuba_shade.server_guard`, which every server of the package goes through.
    """
    from mitsuba_shade import server_guard

    return server_guard.bokeh_server({"/": make_application(sources, files)}, host, port, extra_hosts,
                                     io_loop=io_loop)
