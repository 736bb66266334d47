"""The figure checker (``compare.figure_checks``): each rule rejects a figure broken on purpose, passes a clean one.

These are the negative controls of the figure tests in test_figure_writers.py:
a checker that never fails would let every figure through.
"""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib import cm  # noqa: E402

from mitsuba_shade.compare import figure_checks as fc  # noqa: E402


@pytest.fixture
def new_figure():
    made = []

    def make(*args, **kwargs):
        fig = plt.figure(*args, **kwargs)
        made.append(fig)
        return fig

    yield make
    for fig in made:
        plt.close(fig)


def _clean(fig):
    """A labelled line plot and a titled image with its colour bar: passes every check."""
    a, b = fig.subplots(1, 2)
    a.plot([0, 1], [0, 1])
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    shown = b.imshow(np.arange(16.0).reshape(4, 4))
    b.set_title("values")
    b.set_xticks([])
    b.set_yticks([])
    fig.colorbar(shown, ax=b).set_label("value")
    fig.tight_layout()


def test_a_clean_figure_passes_every_check(new_figure):
    """The positive control: without it, the failures below could be a checker that fails everything."""
    fig = new_figure(figsize=(6, 3))
    _clean(fig)
    assert fc.check_figure(fig) == []


def test_overlapping_texts_are_found(new_figure):
    """Catches colliding text (a colour bar label against the next panel's ticks, 60 crammed tick labels)."""
    fig = new_figure(figsize=(6, 3))
    _clean(fig)
    fig.text(0.1, 0.5, "one label", fontsize=14)
    fig.text(0.12, 0.5, "another label", fontsize=14)
    problems = fc.text_overlaps(fig)
    assert any("'one label' overlaps text 'another label'" in p for p in problems), problems
    fig2 = new_figure(figsize=(3, 2))
    ax = fig2.add_subplot()
    ax.set_yticks(np.linspace(0, 1, 60))
    assert fc.text_overlaps(fig2)


def test_a_tick_label_outside_the_view_does_not_count(new_figure):
    """matplotlib keeps tick labels outside the view limits but does not draw them: they must not be measured."""
    fig = new_figure(figsize=(4, 3))
    ax = fig.add_subplot()
    ax.set_xticks([-100, 0, 0.5, 1])
    ax.set_xlim(0, 1)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    fig.tight_layout()
    assert "-100" not in [t.get_text() for t, _ in fc.drawn_texts(fig)]


def test_text_leaving_the_figure_is_found(new_figure):
    """Catches a title wider than the figure (the fit-image convergence title ran edge to edge)."""
    fig = new_figure(figsize=(4, 3))
    _clean(fig)
    fig.suptitle("a title far too long for a figure four inches wide, running off both edges of it")
    problems = fc.text_outside(fig)
    assert problems and "leaves the figure" in problems[0]


@pytest.mark.parametrize("broken", ["xlabel", "ylabel", "zlabel", "title", "colourbar label"])
def test_a_missing_axis_label_or_image_title_is_found(broken, new_figure):
    """Catches an axis with numbers but no name (the 3D lobe row), an image panel without a title, a bare bar."""
    fig = new_figure(figsize=(8, 3))
    line = fig.add_subplot(1, 3, 1)
    line.plot([0, 1], [0, 1])
    line.set_xlabel("" if broken == "xlabel" else "x")
    line.set_ylabel("" if broken == "ylabel" else "y")
    surface = fig.add_subplot(1, 3, 2, projection="3d")
    surface.plot([0, 1], [0, 1], [0, 1])
    surface.set_xlabel("x")
    surface.set_ylabel("y")
    surface.set_zlabel("" if broken == "zlabel" else "z")
    image = fig.add_subplot(1, 3, 3)
    shown = image.imshow(np.eye(3))
    image.set_axis_off()
    image.set_title("" if broken == "title" else "eye")
    fig.colorbar(shown, ax=image).set_label("" if broken == "colourbar label" else "value")
    problems = fc.missing_labels(fig)
    assert len(problems) == 1, problems
    expected = {"xlabel": "x axis", "ylabel": "y axis", "zlabel": "z axis", "title": "no title",
                "colourbar label": "colour bar has no label"}[broken]
    assert expected in problems[0]


def test_colour_without_a_colour_bar_is_found(new_figure):
    """Catches a mapped image without a colour bar (the sphere |A - reference| panel), and colours computed
    by hand (the 3D lobes' facecolors=cm.viridis(r)), which no colour bar can describe. Control: an RGB image
    (colour is the picture, not a value) and a mapped image with its bar pass."""
    fig = new_figure(figsize=(9, 3))
    mapped, rgb, hand = fig.subplots(1, 3)
    mapped.imshow(np.arange(9.0).reshape(3, 3), cmap="inferno")
    mapped.set_title("difference")
    rgb.imshow(np.random.default_rng(1).random((3, 3, 3)))
    rgb.set_title("rendering")
    values = np.linspace(0, 1, 40)
    hand.scatter(values, values, color=cm.viridis(values))
    hand.set_title("by hand")
    problems = fc.missing_colour_bars(fig)
    assert len(problems) == 2, problems
    assert "'difference': colour encodes a value" in problems[0]
    assert "'by hand': colours computed by hand" in problems[1]
    fixed = new_figure(figsize=(4, 3))
    ax = fixed.add_subplot()
    shown = ax.imshow(np.arange(9.0).reshape(3, 3), cmap="inferno")
    ax.set_title("difference")
    fixed.colorbar(shown, ax=ax).set_label("value")
    assert fc.missing_colour_bars(fixed) == []


def test_a_colour_bar_on_another_scale_does_not_count(new_figure):
    """Two images on different limits and one bar: the second image's colours are not explained by it."""
    fig = new_figure(figsize=(6, 3))
    a, b = fig.subplots(1, 2)
    shown = a.imshow(np.eye(3), vmin=0, vmax=1)
    b.imshow(np.eye(3), vmin=0, vmax=5)
    a.set_title("a")
    b.set_title("b")
    fig.colorbar(shown, ax=[a, b]).set_label("value")
    problems = fc.missing_colour_bars(fig)
    assert len(problems) == 1 and "'b'" in problems[0]


def test_checking_saved_figures_sees_every_save_and_still_saves(tmp_path, new_figure):
    """The hook the writer tests use: a broken figure saved inside it is reported and written all the same."""
    fig = new_figure(figsize=(3, 2))
    fig.add_subplot().plot([0, 1], [0, 1])
    with fc.checking_saved_figures() as found:
        fig.savefig(tmp_path / "broken.png")
    assert (tmp_path / "broken.png").stat().st_size > 0
    assert len(found) == 1 and any("no label" in p for p in found[0][1])
