"""Every matplotlib figure the project writes passes the figure checks (``compare.figure_checks``).

The writers run as the commands run them (small inputs where a knob exists),
inside :func:`figure_checks.checking_saved_figures`, which checks each figure
as it is saved: no overlapping text, no text off the figure, every axis
labelled and every image panel titled, a colour bar wherever colour encodes a
value. The checks' own negative controls are in test_figure_checks.py.
"""

import types

import matplotlib
import mitsuba as mi
import numpy as np
import pytest

from mitsuba_shade.compare import figure_checks, lobes

matplotlib.use("Agg")

#: Two incident angles: enough for a row of panels and a difference row; few so the views compute fast.
THETAS = (0, 60)
TRIPLE = {"diffuse": {"type": "diffuse"}, "roughplastic:alpha=0.25": {"type": "roughplastic", "alpha": 0.25},
          "phong:exponent=30": {"type": "phong", "exponent": 30.0}}


def _assert_clean(found):
    assert found, "no figure was saved"
    bad = {name: problems for name, problems in found if problems}
    assert not bad, "\n".join(f"{name}:\n  " + "\n  ".join(p) for name, p in bad.items())


@pytest.fixture(scope="module")
def lobe_data():
    from conftest import DEFAULT_VARIANT

    mi.set_variant(DEFAULT_VARIANT)  # a module fixture runs before the per-test variant fixture
    bsdfs = {label: mi.load_dict(spec) for label, spec in TRIPLE.items()}
    return lobes.compute_views(bsdfs, lobes.VIEWS, THETAS)


@pytest.mark.parametrize("log", [False, True])
@pytest.mark.parametrize("count", [1, 3])
def test_lobe_figures_pass_the_checks(lobe_data, count, log, tmp_path):
    """Catches the lobe figure's faults: 3D axes without names or colour bar, the sphere difference without a
    bar, difference panels without an axis label; with one BSDF (no difference rows) and three (two)."""
    labels = list(TRIPLE)[:count]
    data = {}
    for view in lobes.VIEWS:
        d = dict(lobe_data[view])
        for key in ("curves", "surfaces", "images"):
            if key in d:
                d[key] = {label: d[key][label] for label in labels}
        data[view] = d
    if count > 1:
        data["metrics"] = {k: v for k, v in lobe_data["metrics"].items() if k.split(" vs ")[0] in labels}
    with figure_checks.checking_saved_figures() as found:
        lobes.plot(data, tmp_path / "lobes.png", log=log, title="diffuse, roughplastic and phong")
    _assert_clean(found)


def test_fit_report_figure_passes_the_checks(lobe_data, tmp_path):
    """The fit report's lobe comparison: its views and its long title (model, target, errors)."""
    from mitsuba_shade.fit.report import REPORT_VIEWS

    labels = list(TRIPLE)[:2]
    data = {v: {k: ({lb: x[lb] for lb in labels} if isinstance(x, dict) else x) for k, x in lobe_data[v].items()}
            for v in REPORT_VIEWS}
    data["metrics"] = {k: v for k, v in lobe_data["metrics"].items() if k.startswith(labels[1])}
    title = ("phong fitted to merl:gold-metallic-paint: l2 error 0.0123, relative 0.0456 (success) "
             "with a long target name")
    with figure_checks.checking_saved_figures() as found:
        lobes.plot(data, tmp_path / "fit.lobes.png", title=title)
    _assert_clean(found)


def test_teaching_figures_pass_the_checks(tmp_path):
    """The four teaching figures as `mitsuba-shade figures` writes them."""
    from mitsuba_shade.compare import figures

    with figure_checks.checking_saved_figures() as found:
        figures.make_figures(tmp_path)
    assert len(found) == len(figures.FIGURE_FILES)
    _assert_clean(found)


@pytest.mark.parametrize("interrupted", [False, True])
def test_convergence_plot_passes_the_checks(interrupted, tmp_path):
    """fit-image's convergence plot with the longest title it allows and the interrupted note."""
    from mitsuba_shade import fit_image

    losses = list(np.geomspace(1.0, 1e-3, 40))
    result = types.SimpleNamespace(losses=losses, best_iteration=38, best_loss=losses[37], interrupted=interrupted)
    label = "fit of scenes/cornell_box.xml: red.reflectance.value, green.reflectance.value, light"
    with figure_checks.checking_saved_figures() as found:
        fit_image.convergence_plot(tmp_path / "convergence.png", result, label, force=False)
    _assert_clean(found)


@pytest.mark.parametrize("passed", [True, False])
def test_regress_difference_figure_passes_the_checks(passed, tmp_path):
    """The report's difference thumbnails (regress): threshold scale with its bar, and the FLIP panel."""
    from mitsuba_shade.compare import regress

    row = regress.RegressionRow("cornell_box", "raster", "phong x bsdf", "max abs", 4e-4 if passed else 0.2,
                                0.01, passed, flip=0.02)
    difference = np.abs(np.random.default_rng(3).normal(0, 0.01, (24, 32)))
    flip = np.random.default_rng(4).random((24, 32))
    with figure_checks.checking_saved_figures() as found:
        regress._difference_figure(tmp_path / "d.png", row, difference, 0.01, "phong x bsdf", flip)
    _assert_clean(found)
