"""The Bokeh server app of ``mitsuba-shade lab``: one document (and one :class:`state.Lab`) per tab.

Bokeh's widgets and plots do the work; the page loads BokehJS from this
server, nothing from the network. Every callback hands the widget's value to
a :class:`state.Lab` method as it came (the one place values are checked) and
catches :class:`InputError` (and, as a last resort, any exception) into the
page's message box; a refused value leaves every panel as it was, and the
widget is put back to the value in force.

Layout: the controls on the left; the nine panels (rows: flat, Gouraud,
Phong frequency; columns: classic, toon, bsdf model), each titled with its
frequency and model; below them the scanline's intensity profile of each
frequency (the model chosen in the menu) and the Chevreul staircase with its
own profile; the path-traced panel and its difference to the Phong-frequency
bsdf panel appear when switched on.
"""

from __future__ import annotations

import functools
import html
import logging
import time
import traceback

import numpy as np

from mitsuba_shade.io import InputError
from mitsuba_shade.server_guard import PeriodicTask
from mitsuba_shade.lab import state

log = logging.getLogger("mitsuba_shade.lab")

#: Line colours of the frequencies in the profile plot.
COLOURS = {"flat": "#d62728", "gouraud": "#2ca02c", "phong": "#1f77b4"}
#: Milliseconds between two passes of the path-traced panel.
TRACE_PERIOD_MS = 200
#: What a drag (or click) on a panel moves, by the index of the page's button group.
DRAG_TARGETS = ("light", "scanline")
#: Pixels of a panel on the page (the image itself is Lab.size pixels wide).
PANEL_PIXELS = 250


rgba = state.rgba


class Page:
    """The widgets and plots of one tab, wired to its :class:`state.Lab`."""

    def __init__(self, doc, lab: state.Lab):
        from bokeh import events
        from bokeh.layouts import column, gridplot, row
        from bokeh.models import (Checkbox, ColumnDataSource, Div, RadioButtonGroup, Select, Slider, Span,
                                  Toggle)
        from bokeh.plotting import figure

        self.doc, self.lab = doc, lab
        self._syncing = False
        self._trace = PeriodicTask(doc, self._guard(self.trace_step), TRACE_PERIOD_MS)
        self.timings: list[float] = []  # seconds of each change's update (state + Bokeh sources)
        n = lab.size
        self.message = Div(text="", name="message", width=300, styles={"color": "#b00020"})
        self.status = Div(text="", name="status", width=300)

        # -- controls ------------------------------------------------------------------------------
        self.tessellation = Select(title="tessellation", value=lab.tessellation, options=list(lab.tessellations),
                                   name="tessellation", width=280)
        self.tessellation.on_change("value", self._guard(self.on_tessellation, self.tessellation))
        self.sliders = {}
        classic = []
        for control in state.CLASSIC_CONTROLS:
            slider = self._slider(control, lab.classic[control.name], f"classic_{control.name}")
            slider.on_change("value", self._guard(
                lambda a, o, new, c=control: self.update(self.lab.set_classic(c.name, new)), slider))
            classic.append(slider)
        bsdf_widgets = [Div(text=html.escape(f"{lab.spec['type']} (the bsdf column), from its declaration"),
                            width=280)]
        if not lab.bsdf_controls:
            bsdf_widgets.append(Div(text="this BSDF is shown, not edited here (nested elements or no declaration)",
                                    width=280))
        for control in lab.bsdf_controls:
            if control.kind == "choice":
                widget = Select(title=control.label, value=str(control.default), options=list(control.choices),
                                name=f"bsdf_{control.name}", width=280)
                widget.on_change("value", self._guard(
                    lambda a, o, new, c=control: self.update(self.lab.set_bsdf_param(c.name, new)), widget))
            else:
                widget = self._slider(control, control.default, f"bsdf_{control.name}")
                widget.on_change("value", self._guard(
                    lambda a, o, new, c=control: self.update(self.lab.set_bsdf_param(c.name, new)), widget))
            bsdf_widgets.append(widget)
        self.light_az = Slider(title="light azimuth (degrees; 0 right, 90 toward you)", start=0, end=360, step=1,
                               value=lab.light[0], name="light_azimuth", width=280)
        self.light_el = Slider(title="light elevation (degrees)", start=-90, end=90, step=1, value=lab.light[1],
                               name="light_elevation", width=280)
        for slider in (self.light_az, self.light_el):
            slider.on_change("value", self._guard(lambda a, o, n_: self.on_light_sliders(), slider))
        self.drag = RadioButtonGroup(labels=["drag: light", "drag: scanline"], active=0, name="drag", width=280)
        self.drag.on_change("active", self._guard(lambda a, o, new: self.on_drag(new), self.drag))
        self.overlay_boxes = {}
        for name, label in (("wireframe", "wireframe"), ("normals", "normals (face: flat; vertex: Gouraud, Phong)"),
                            ("difference", "difference to Phong frequency")):
            box = Checkbox(label=label, active=False, name=f"overlay_{name}")
            box.on_change("active", self._guard(lambda a, o, new, k=name: self.on_overlay(k, new), box))
            self.overlay_boxes[name] = box
        self.scanline = Slider(title="scanline row (0: top)", start=0, end=n - 1, step=1, value=lab.scanline,
                               name="scanline", width=280)
        self.scanline.on_change("value", self._guard(lambda a, o, new: self.on_scanline(new), self.scanline))
        self.profile_model = Select(title="profile of the model", value=lab.profile_model, options=list(state.MODELS),
                                    name="profile_model", width=280)
        self.profile_model.on_change("value", self._guard(lambda a, o, new: self.on_profile_model(new),
                                                          self.profile_model))
        self.bars = Slider(title="Chevreul bars", start=state.BARS_RANGE[0], end=state.BARS_RANGE[1], step=1,
                           value=lab.bars, name="bars", width=280)
        self.bars.on_change("value", self._guard(lambda a, o, new: self.on_bars(new), self.bars))
        self.trace_toggle = Toggle(label="path-traced panel (Mitsuba, progressive)", active=False, name="trace",
                                   width=280)
        self.trace_toggle.on_change("active", self._guard(lambda a, o, new: self.on_trace(new)))

        # -- the nine panels -----------------------------------------------------------------------
        self.sources, self.normal_sources, self.figures, self.spans = {}, {}, {}, {}
        for frequency, model in state.PANELS:
            key = f"{frequency}_{model}"
            source = ColumnDataSource({"image": [np.zeros((2, 2), np.uint32)]}, name=f"panel_{key}")
            normals = ColumnDataSource({"x0": [], "y0": [], "x1": [], "y1": []}, name=f"normals_{key}")
            fig = figure(title=f"{frequency} · {model}", frame_width=PANEL_PIXELS, frame_height=PANEL_PIXELS,
                         x_range=(0, n), y_range=(0, n), tools="save", toolbar_location=None,
                         name=f"panel_plot_{key}")
            fig.title.text_font_size = "11pt"
            fig.axis.visible = False
            fig.grid.visible = False
            fig.image_rgba("image", x=0, y=0, dw=n, dh=n, source=source)
            fig.segment("x0", "y0", "x1", "y1", source=normals, color="#ff40ff", line_width=1)
            span = Span(location=n - lab.scanline - 0.5, dimension="width", line_color="#ffcc00", line_width=1,
                        line_dash="dashed", name=f"scanline_{key}")
            fig.add_layout(span)
            for event in (events.Tap, events.Pan, events.PanEnd):
                fig.on_event(event, self._guard(self.on_panel_event))
            self.sources[frequency, model] = source
            self.normal_sources[frequency, model] = normals
            self.figures[frequency, model] = fig
            self.spans[frequency, model] = span
        grid = gridplot([[self.figures[f, m] for m in state.MODELS] for f in state.FREQUENCIES],
                        toolbar_location=None)

        # -- scanline profile and Chevreul staircase -------------------------------------------------
        self.profile_source = ColumnDataSource({"x": [], **{f: [] for f in state.FREQUENCIES}}, name="profile")
        self.profile = figure(title="", width=560, height=260, x_range=(0, n), tools="save,box_zoom,reset",
                              name="profile_plot")
        for f in state.FREQUENCIES:
            self.profile.line("x", f, source=self.profile_source, color=COLOURS[f], line_width=2, legend_label=f)
        self.profile.legend.location = "top_left"
        self.profile.xaxis.axis_label = "pixel column"
        self.profile.yaxis.axis_label = "luminance (linear)"
        self.chevreul_source = ColumnDataSource({"image": [np.zeros((2, 2), np.uint32)]}, name="chevreul")
        self.chevreul_profile = ColumnDataSource({"x": [], "level": []}, name="chevreul_profile")
        self.chevreul = figure(title="Chevreul staircase: each bar is uniform", frame_width=300, min_border_left=40,
                               frame_height=150, x_range=(0, n), y_range=(0, max(n // 2, 1)), tools="save",
                               name="chevreul_plot", toolbar_location=None, x_axis_location=None,
                               y_axis_location=None)
        self.chevreul.axis.visible = False
        self.chevreul.grid.visible = False
        self.chevreul.image_rgba("image", x=0, y=0, dw=n, dh=max(n // 2, 1), source=self.chevreul_source)
        self.chevreul_plot = figure(title="its profile: a true staircase", frame_width=300, frame_height=90,
                                    min_border_left=40,
                                    x_range=(0, n), y_range=(0, 1), tools="", toolbar_location=None,
                                    name="chevreul_profile_plot")
        self.chevreul_plot.step("x", "level", source=self.chevreul_profile, mode="after", line_width=2,
                                color="#333333")
        self.chevreul_plot.xaxis.visible = False

        # -- the path-traced panel ------------------------------------------------------------------
        self.trace_source = ColumnDataSource({"image": [np.zeros((2, 2), np.uint32)]}, name="traced")
        self.trace_diff_source = ColumnDataSource({"image": [np.zeros((2, 2), np.uint32)]}, name="traced_diff")
        self.trace_fig = figure(title="path-traced", frame_width=PANEL_PIXELS, frame_height=PANEL_PIXELS,
                                x_range=(0, n), y_range=(0, n), tools="save", name="traced_plot", visible=False,
                                toolbar_location=None)
        self.trace_diff_fig = figure(title=f"|path − phong·bsdf|, yellow ≥ {state.DIFFERENCE_SCALE:g}",
                                     frame_width=PANEL_PIXELS, frame_height=PANEL_PIXELS, x_range=(0, n),
                                     y_range=(0, n), tools="save", name="traced_diff_plot", visible=False,
                                     toolbar_location=None)
        for fig, source in ((self.trace_fig, self.trace_source), (self.trace_diff_fig, self.trace_diff_source)):
            fig.title.text_font_size = "11pt"
            fig.axis.visible = False
            fig.grid.visible = False
            fig.image_rgba("image", x=0, y=0, dw=n, dh=n, source=source)
        self.trace_diff_fig.title.text_font_size = "9pt"

        title = Div(text=f"<h2 style='margin:4px 0'>mitsuba-shade lab</h2><div>{html.escape(lab.source.label)}: "
                         "rows flat, Gouraud, Phong frequency; columns classic, toon, bsdf model</div>", width=760)
        controls = column(self.message, self.status, self.tessellation, Div(text="<b>classic and toon</b>"),
                          *classic, Div(text="<b>BSDF</b>"), *bsdf_widgets, Div(text="<b>light</b>"),
                          self.light_az, self.light_el, self.drag, Div(text="<b>overlays</b>"),
                          *self.overlay_boxes.values(), self.scanline, self.profile_model, self.bars,
                          self.trace_toggle, width=300)
        below = row(self.profile, column(self.chevreul, self.chevreul_plot, width=360))
        traced = row(self.trace_fig, self.trace_diff_fig)
        doc.add_root(row(controls, column(title, grid, below, traced)))
        doc.title = "mitsuba-shade lab"
        self.update(state.PANELS)
        self.update_chevreul()

    def _slider(self, control: state.Control, value, name: str):
        from bokeh.models import Slider

        return Slider(title=control.label or control.name, start=control.start, end=control.end, step=control.step,
                      value=control.position(value), name=name, width=280)

    def _guard(self, callback, widget=None):
        """``callback`` with every error shown on the page (and logged); the server keeps running. After a
        refused value, ``widget`` is put back to the value the state holds (nothing else changes)."""

        @functools.wraps(callback)  # Bokeh checks a callback's signature: keep the wrapped one's
        def run(*args):
            if self._syncing:
                return
            try:
                callback(*args)
            except InputError as exc:
                self.show_error(str(exc))
                if widget is not None and len(args) == 3:
                    self._put_back(widget, args[1])
            except Exception as exc:  # a bug: show it and keep serving, never let the tab's session die
                log.error("lab callback failed:\n%s", traceback.format_exc())
                self.show_error(f"internal error: {type(exc).__name__}: {exc}")

        return run

    def _put_back(self, widget, old) -> None:
        attribute = "active" if hasattr(widget, "active") and not hasattr(widget, "value") else "value"
        self._syncing = True
        try:
            setattr(widget, attribute, old)
        finally:
            self._syncing = False

    def show_error(self, text: str) -> None:
        self.message.text = html.escape(text, quote=False)

    def clear_error(self) -> None:
        if self.message.text:
            self.message.text = ""

    # -- updates -------------------------------------------------------------------------------------

    def update(self, panels) -> None:
        """Push ``panels`` (already shaded by the state) and the profile to the page; time it."""
        start = time.perf_counter()
        self.doc.hold("combine")  # one message to the page for all of them: the browser draws once
        try:
            for frequency, model in panels:
                self.push_panel(frequency, model)
            self.update_profile()
            self.clear_error()
        finally:
            self.doc.unhold()
        if self.trace_toggle.active and self.lab.traced is None:
            self.restart_trace()
        self.timings.append(time.perf_counter() - start)

    def push_panel(self, frequency: str, model: str) -> None:
        self.sources[frequency, model].data = {"image": [self.lab.picture(frequency, model)]}
        normals = self.lab.normals(frequency)
        if normals["x0"] or self.normal_sources[frequency, model].data["x0"]:
            self.normal_sources[frequency, model].data = normals
        title = f"{frequency} · {model}"
        if self.lab.overlays["difference"] and frequency != "phong":
            title += f": |L − L_phong| (yellow ≥ {state.DIFFERENCE_SCALE:g})"
        self.figures[frequency, model].title.text = title

    def update_profile(self) -> None:
        lab = self.lab
        profile = lab.profile()
        self.profile_source.data = {"x": np.arange(lab.size) + 0.5, **profile}
        self.profile.title.text = (f"scanline row {lab.scanline}: luminance of the {lab.profile_model} "
                                   "model at each frequency")
        for span in self.spans.values():
            span.location = lab.size - lab.scanline - 0.5
        self._syncing = True
        try:
            self.scanline.value = lab.scanline
        finally:
            self._syncing = False

    def update_chevreul(self) -> None:
        picture, levels = self.lab.chevreul()
        self.chevreul_source.data = {"image": [rgba(picture)]}
        x = np.arange(self.lab.size)
        self.chevreul_profile.data = {"x": x, "level": levels}

    # -- callbacks -----------------------------------------------------------------------------------

    def on_tessellation(self, attr, old, new) -> None:
        self.update(self.lab.set_tessellation(new))

    def on_light_sliders(self) -> None:
        self.update(self.lab.set_light(self.light_az.value, self.light_el.value))

    def on_panel_event(self, event) -> None:
        from bokeh import events

        if isinstance(event, events.PanEnd) and (event.x is None or event.y is None):
            return
        if DRAG_TARGETS[self.drag.active] == "scanline":
            self.lab.set_scanline_from_point(event.y)
            self.update_profile()
            self.clear_error()
            return
        if isinstance(event, events.Tap):
            self.move_light(event.x, event.y)
            return
        # A drag sends pan events faster than nine panels are shaded: keep the latest point only, and shade
        # it on the next tick, so that the panels follow the pointer instead of a queue of old positions.
        pending, self._light_point = self._light_point, (event.x, event.y)
        if pending is None:
            self.doc.add_next_tick_callback(self._guard(self._drag_light))

    _light_point = None

    def _drag_light(self) -> None:
        point, self._light_point = self._light_point, None
        if point is not None:
            self.move_light(*point)

    def move_light(self, x, y) -> None:
        """The light from a point of a panel (the state checks the coordinates), the sliders following."""
        self.update(self.lab.set_light_from_point(x, y))
        self._syncing = True
        try:
            self.light_az.value = round(self.lab.light[0], 1)
            self.light_el.value = round(self.lab.light[1], 1)
        finally:
            self._syncing = False

    def on_drag(self, active) -> None:
        if isinstance(active, bool) or active not in range(len(DRAG_TARGETS)):
            raise InputError(f"drag target {active!r}; allowed: {', '.join(map(str, range(len(DRAG_TARGETS))))}")

    def on_overlay(self, name: str, active) -> None:
        self.lab.set_overlay(name, active)
        self.update(state.PANELS if name != "difference" else [p for p in state.PANELS if p[0] != "phong"])

    def on_scanline(self, value) -> None:
        self.lab.set_scanline(value)
        self.update_profile()
        self.clear_error()

    def on_profile_model(self, value) -> None:
        self.lab.set_profile_model(value)
        self.update_profile()
        self.clear_error()

    def on_bars(self, value) -> None:
        self.lab.set_bars(value)
        self.update_chevreul()
        self.clear_error()

    # -- the path-traced panel -----------------------------------------------------------------------

    def on_trace(self, active) -> None:
        self.trace_fig.visible = self.trace_diff_fig.visible = bool(active)
        if active:
            self.restart_trace()
        else:
            self._stop_trace()
            self.lab.traced = None

    def restart_trace(self) -> None:
        self.lab.start_trace()
        self._trace.start()

    def _stop_trace(self) -> None:
        self._trace.stop()

    def trace_step(self) -> None:
        traced = self.lab.traced
        if traced is None:
            if self.trace_toggle.active:
                self.restart_trace()
            return
        if traced.done:
            return
        image = traced.step()
        self.trace_source.data = {"image": [rgba(state.srgb8(image))]}
        difference = np.clip(self.lab.traced_difference() / state.DIFFERENCE_SCALE, 0.0, 1.0)[..., None]
        self.trace_diff_source.data = {"image": [rgba(np.round(difference * np.array([255.0, 215.0, 40.0]))
                                                      .astype(np.uint8))]}
        self.trace_fig.title.text = f"path-traced (Mitsuba), {traced.spp} spp"
        self.trace_diff_fig.title.text = (f"|path − phong·bsdf|: mean {self.lab.traced_difference().mean():.3f}, "
                                          f"yellow ≥ {state.DIFFERENCE_SCALE:g}")


def make_application(source, size: int):
    """A Bokeh ``Application`` that gives every new tab its own :class:`state.Lab` and :class:`Page`."""
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler

    def build(doc):
        Page(doc, state.Lab(source, size))

    return Application(FunctionHandler(build))


def make_server(source, size: int, host: str = "127.0.0.1", port: int = 0, io_loop=None, extra_hosts=()):
    """The Bokeh server on ``host:port`` (0: a free port), not started, behind
    :mod:`mitsuba_shade.server_guard` (the Host and Origin rule of every server of the package)."""
    from mitsuba_shade import server_guard

    return server_guard.bokeh_server({"/": make_application(source, size)}, host, port, extra_hosts,
                                     io_loop=io_loop)
