"""Checks of a drawn matplotlib figure: what makes a figure unreadable, found from the renderer's extents.

Every figure the project writes (lobe comparisons, the teaching figures, fit
reports, the fit-image convergence plot, regress's difference images) is held
to four rules, each a function returning a list of problems (empty: it passes):

:func:`text_overlaps`
    no two drawn text artists overlap (their window extents intersect by more
    than :data:`OVERLAP_PX` pixels in both directions);
:func:`text_outside`
    no drawn text leaves the figure (more than :data:`OUTSIDE_PX` pixels);
:func:`missing_labels`
    every axis that shows tick labels has an axis label (x, y, and z of a 3D
    axes; colour bars too), and every panel that shows an image has a title.
    Polar axes are exempt from axis labels: their angle ticks carry the degree
    sign, and the radial quantity is named in the panel's title or the row's;
:func:`missing_colour_bars`
    colour that encodes a value has a colour bar: every image or collection
    mapped through a colour map (a 2D ``imshow``, ``pcolormesh``, a surface
    with ``set_array``) is drawn by a colour bar of the figure with the same
    colour map and limits, and a collection whose faces take more than
    :data:`MAX_PLAIN_COLOURS` colours without a mapped array (colours computed
    by hand, e.g. ``facecolors=cm.viridis(values)``) is a problem, since no
    colour bar can be tied to it.

"Drawn" means drawn by ``fig.canvas.draw()``: :func:`drawn_texts` records the
text artists whose ``draw`` ran (so tick labels outside the view limits,
which matplotlib keeps but skips, do not count) and measures them with
``get_window_extent`` on that renderer. :func:`check_figure` runs all four;
:func:`checking_saved_figures` runs them on every figure saved inside a
``with`` block (the tests use it around each figure writer).
"""

from __future__ import annotations

import contextlib

import numpy as np

#: Two text boxes overlap when they share more than this many pixels along both axes.
OVERLAP_PX = 1.0
#: A text box leaves the figure when it passes an edge by more than this many pixels.
OUTSIDE_PX = 1.0
#: A collection with more distinct face colours than this, and no mapped array, colours by hand.
MAX_PLAIN_COLOURS = 16


def _text_class():
    import matplotlib.text  # optional: the `plot` extra

    return matplotlib.text.Text


@contextlib.contextmanager
def _recording_texts():
    """Within the block, every ``Text.draw`` call on a visible, non-empty text appends the text to the list yielded."""
    text_class = _text_class()
    original = text_class.draw
    drawn = []

    def draw(self, renderer):
        if self.get_visible() and self.get_text().strip():
            drawn.append(self)
        return original(self, renderer)

    text_class.draw = draw
    try:
        yield drawn
    finally:
        text_class.draw = original


def drawn_texts(fig) -> list:
    """``[(text artist, Bbox in display pixels)]`` of every text ``fig.canvas.draw()`` draws, in drawing order."""
    with _recording_texts() as drawn:
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    seen, out = set(), []
    for text in drawn:
        if id(text) in seen:
            continue
        seen.add(id(text))
        out.append((text, text.get_window_extent(renderer)))
    return out


def _describe(text) -> str:
    words = " ".join(text.get_text().split())
    return repr(words if len(words) <= 40 else words[:39] + "…")


def text_overlaps(fig, texts=None) -> list[str]:
    """Pairs of drawn texts whose boxes intersect (by more than :data:`OVERLAP_PX` in x and in y)."""
    texts = drawn_texts(fig) if texts is None else texts
    problems = []
    for i, (a, box_a) in enumerate(texts):
        for b, box_b in texts[i + 1:]:
            dx = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
            dy = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
            if dx > OVERLAP_PX and dy > OVERLAP_PX:
                problems.append(f"text {_describe(a)} overlaps text {_describe(b)} ({dx:.0f} x {dy:.0f} px)")
    return problems


def text_outside(fig, texts=None) -> list[str]:
    """Drawn texts that pass an edge of the figure by more than :data:`OUTSIDE_PX` pixels."""
    texts = drawn_texts(fig) if texts is None else texts
    frame = fig.bbox
    problems = []
    for text, box in texts:
        over = max(frame.x0 - box.x0, box.x1 - frame.x1, frame.y0 - box.y0, box.y1 - frame.y1)
        if over > OUTSIDE_PX:
            problems.append(f"text {_describe(text)} leaves the figure by {over:.0f} px")
    return problems


def _all_axes(fig) -> list:
    """Every Axes of the figure and of its subfigures."""
    axes = list(fig.axes)
    for sub in getattr(fig, "subfigs", []):
        axes += [ax for ax in _all_axes(sub) if ax not in axes]
    return axes


def _shows_tick_labels(axis, drawn_ids) -> bool:
    # The Tick objects themselves, not get_ticklabels(), which may make new ones (3D axes rebuild theirs).
    ticks = list(axis.majorTicks) + list(axis.minorTicks)
    return any(id(label) in drawn_ids for tick in ticks for label in (tick.label1, tick.label2))


def _is_colour_bar(ax) -> bool:
    return hasattr(ax, "_colorbar")


def _name(ax) -> str:
    title = _title(ax)
    if title:
        return f"panel {_describe_str(title)}"
    label = ax.get_label()
    return f"axes {label!r}" if label and not label.startswith("<") else "an untitled axes"


def _describe_str(s) -> str:
    words = " ".join(s.split())
    return repr(words if len(words) <= 40 else words[:39] + "…")


def _title(ax) -> str:
    return " ".join(ax.get_title(loc=loc) for loc in ("left", "center", "right")).strip()


def missing_labels(fig, texts=None) -> list[str]:
    """Axes showing tick labels without an axis label; image panels without a title (see the module docstring)."""
    texts = drawn_texts(fig) if texts is None else texts
    drawn_ids = {id(t) for t, _ in texts}
    problems = []
    for ax in _all_axes(fig):
        if not ax.get_visible():
            continue
        if _is_colour_bar(ax):
            bar = ax._colorbar
            axis = bar.long_axis if hasattr(bar, "long_axis") else ax.yaxis
            if _shows_tick_labels(axis, drawn_ids) and not axis.get_label_text().strip():
                problems.append("a colour bar has no label")
            continue
        shown = getattr(ax, "_axis3don", True) if ax.name == "3d" else ax.axison  # 3D axes keep their own switch
        if ax.name != "polar" and shown:
            names = ("x", "y", "z") if ax.name == "3d" else ("x", "y")
            for n in names:
                axis = getattr(ax, f"{n}axis")
                if _shows_tick_labels(axis, drawn_ids) and not axis.get_label_text().strip():
                    problems.append(f"{_name(ax)}: its {n} axis has tick labels but no label")
        if ax.images and not _title(ax):
            problems.append(f"an image panel ({ax.get_label() or 'axes'}) has no title")
    return problems


def _mapped(artist) -> bool:
    """True if the artist's colours come from values through a colour map (not an RGB image)."""
    array = artist.get_array()
    if array is None:
        return False
    import matplotlib.image  # optional: the `plot` extra

    if isinstance(artist, matplotlib.image.AxesImage):
        return getattr(array, "ndim", 0) == 2
    return True


def _same_scale(a, b) -> bool:
    if a is b:
        return True
    if a.get_cmap().name != b.get_cmap().name:
        return False
    na, nb = a.norm, b.norm
    return type(na) is type(nb) and na.vmin == nb.vmin and na.vmax == nb.vmax


def missing_colour_bars(fig) -> list[str]:
    """Colour-mapped artists with no colour bar on their scale; collections coloured by hand (module docstring)."""
    import matplotlib.collections  # optional: the `plot` extra

    fig.canvas.draw()
    bars, mapped = [], []
    for ax in _all_axes(fig):
        if _is_colour_bar(ax):
            bars.append(ax._colorbar.mappable)
            continue
        for artist in list(ax.images) + list(ax.collections):
            if _mapped(artist):
                mapped.append((ax, artist))
            elif isinstance(artist, matplotlib.collections.Collection):
                colours = np.asarray(artist.get_facecolor())
                if colours.ndim == 2 and len(np.unique(np.round(colours, 3), axis=0)) > MAX_PLAIN_COLOURS:
                    mapped.append((ax, None))
    problems = []
    for ax, artist in mapped:
        if artist is None:
            problems.append(f"{_name(ax)}: colours computed by hand (no colour map, so no colour bar can say "
                            "what they mean)")
        elif not any(_same_scale(artist, bar) for bar in bars):
            problems.append(f"{_name(ax)}: colour encodes a value ({artist.get_cmap().name}) but no colour bar "
                            "shows its scale")
    return problems


def check_figure(fig) -> list[str]:
    """All four checks on ``fig`` (drawn once): the problems found, empty when it passes."""
    texts = drawn_texts(fig)
    return (text_overlaps(fig, texts) + text_outside(fig, texts) + missing_labels(fig, texts)
            + missing_colour_bars(fig))


@contextlib.contextmanager
def checking_saved_figures():
    """Within the block, each ``Figure.savefig`` first runs :func:`check_figure`; yields ``[(fname, problems)]``.

    The figure is still saved as before; the caller asserts on the list.
    """
    import matplotlib.figure  # optional: the `plot` extra

    original = matplotlib.figure.Figure.savefig
    found = []

    def savefig(self, fname, *args, **kwargs):
        found.append((str(fname), check_figure(self)))
        return original(self, fname, *args, **kwargs)

    matplotlib.figure.Figure.savefig = savefig
    try:
        yield found
    finally:
        matplotlib.figure.Figure.savefig = original
