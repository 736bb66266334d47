"""BRDF lobe comparisons: several views of BSDFs side by side, their difference and a metric.

A BSDF is given as ``TYPE:name=value,...``, as an XML snippet file
(``<bsdf type="...">...</bsdf>``, loaded with ``mi.load_string``) or as a JSON
file holding a ``mi.load_dict`` dictionary (``{"type": "phong", ...}``);
built-in BSDFs and the plugins alike, all read by :mod:`mitsuba_shade.spec`
(:func:`parse_bsdf_spec` and :func:`read_bsdf_argument` are importable from
here too). The views (:data:`VIEWS`):

``polar``
    ``f . cos(theta_o)`` (Mitsuba's ``eval``) along the plane of incidence,
    ``theta_o`` from -90 degrees (the side of ``wi``) to +90 degrees (the
    mirror side), one half-disc per incident angle, linear or logarithmic.
    With two or more BSDFs a row below shows each one's difference from the
    first (the reference) in the same plane.
``3d``
    the 3D lobe: the surface ``r(wo) = f(wi, wo) cos(theta_o)`` over the
    hemisphere of ``wo`` at one incident angle, one panel per BSDF, the same
    axis limits in every panel.
``slice``
    the Rusinkiewicz (half/difference angle) slice as BRDF Explorer shows it:
    ``f`` (no cosine) as an image over ``theta_h`` in [0, 90] degrees
    (horizontal) and ``theta_d`` in [0, 90] degrees (vertical) at
    ``phi_d = 90`` degrees, on one logarithmic colour scale shared by the
    panels (at ``phi_d = 90`` degrees both directions are above the surface
    for every cell: ``cos theta_i = cos theta_o = cos theta_h cos theta_d``).
    With two or more BSDFs: ``log10(f / f_reference)`` on a diverging scale.
``albedo``
    the directional albedo ``integral f cos dwo`` against the incident angle,
    by :func:`mitsuba_shade.measure.albedo` (quadrature, 64 x 128 nodes; its
    error is stated there).
``sphere``
    a unit sphere rendered by the rasterizer's ``bsdf`` model (the BSDF
    evaluated per fragment, Phong frequency) under one directional light
    plus an environment (default ``studio``; ``sunsky``, ``none``), the
    environment's term rendered by Mitsuba's ``direct`` integrator because
    the rasterizer has no image lights; with two or more BSDFs also
    ``|image - reference|``.

With two or more BSDFs :func:`relative_l2` gives each one's cosine-weighted
relative L2 difference from the first at every incident angle; it is printed,
drawn in a panel of its own, and written beside the figure as JSON (``null``
where it is undefined: :func:`undefined_metrics`).

The numbers come from :mod:`mitsuba_shade.measure.lobes` (no plotting; its
names are importable from here too); this module draws them, writes the
figure, the metrics JSON and the CSV. The demo's ready-made comparisons are
in :mod:`mitsuba_shade.demo`.
"""

from __future__ import annotations

import csv as csv_module
import math
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi
import numpy as np

from mitsuba_shade import _registry, io
from mitsuba_shade.compare import plotting
from mitsuba_shade.declaration import SpecError
from mitsuba_shade.io import InputError
# The numbers behind the views are measured in mitsuba_shade.measure.lobes; the view module, the fit
# report, the verify MERL check, the benches and tests read them under these names too.
from mitsuba_shade.measure.lobes import (LOBE3D_RES, SLICE_RES, SPHERE_BACKGROUND,  # noqa: F401
                                         SPHERE_LIGHT_DIRECTION, SPHERE_LIGHT_IRRADIANCE, SPHERE_RES, VIEWS,
                                         albedo_curve, compute_views, describe, format_metric,
                                         hemisphere_quadrature, lobe3d_angle, lobe_curves, lobe_surface,
                                         relative_l2, rusinkiewicz_directions, slice_image, sphere_image,
                                         undefined_metrics)
# BSDF specs (text, XML snippet, JSON dictionary) have one parser, mitsuba_shade.spec; its names stay importable here.
from mitsuba_shade.spec import SPEC_FILE_SUFFIXES, BSDFSource, parse_bsdf_spec, read_bsdf_argument, shown  # noqa: F401

#: The log views show this many decades below the peak.
LOG_DECADES = 4


# ---------------------------------------------------------------------------
# CSV

CSV_COLUMNS = ("view", "bsdf", "theta_i_deg", "u_name", "u", "v_name", "v", "quantity", "value")


def csv_rows(data: dict):
    """One row per number behind the figure, in :data:`CSV_COLUMNS` (long format).

    The ``bsdf`` column holds the panel names of the figure (``reference``,
    ``A``, ``B``...; the label itself for one BSDF); the first rows, view
    ``legend``, give each name's full label in ``value``. Metric rows name the
    pair as ``A vs reference``.
    """
    labels = _labels(data)
    names = {label: _panel_name(j, labels) for j, label in enumerate(labels)}
    for label in labels:
        yield ("legend", names[label], "", "", "", "", "", "label", label)
    for row in _csv_number_rows(data):
        yield (row[0], names.get(row[1], row[1])) + tuple(row[2:])
    for j, values in enumerate(data.get("metrics", {}).values(), start=1):
        for theta_i, value in values.items():
            yield ("metric", f"{_panel_name(j, labels)} vs reference", theta_i, "", "", "", "", "relative_l2",
                   value if math.isfinite(value) else "")  # blank where undefined: read_csv gives None


def _csv_number_rows(data: dict):
    if "polar" in data:
        d = data["polar"]
        for label, curves in d["curves"].items():
            for theta_i, row in zip(d["theta_i_deg"], curves):
                for theta_o, value in zip(d["theta_o_deg"], row):
                    yield ("polar", label, theta_i, "theta_o_deg", theta_o, "", "", "f_cos", value)
    if "3d" in data:
        d = data["3d"]
        for label, surface in d["surfaces"].items():
            for i, theta_o in enumerate(d["theta_o_deg"]):
                for j, phi_o in enumerate(d["phi_o_deg"]):
                    yield ("3d", label, d["theta_i_deg"], "theta_o_deg", theta_o, "phi_o_deg", phi_o, "f_cos",
                           surface[i, j])
    if "slice" in data:
        d = data["slice"]
        for label, image in d["images"].items():
            for j, theta_d in enumerate(d["theta_d_deg"]):
                for i, theta_h in enumerate(d["theta_h_deg"]):
                    yield ("slice", label, "", "theta_h_deg", theta_h, "theta_d_deg", theta_d, "f", image[j, i])
    if "albedo" in data:
        d = data["albedo"]
        for label, curve in d["curves"].items():
            for theta_i, value in zip(d["theta_i_deg"], curve):
                yield ("albedo", label, theta_i, "", "", "", "", "albedo", value)
    if "sphere" in data:
        for label, image in data["sphere"]["images"].items():
            luminance = image.mean(axis=2)
            for y in range(luminance.shape[0]):
                for x in range(luminance.shape[1]):
                    yield ("sphere", label, "", "x", x, "y", y, "radiance_mean_rgb", luminance[y, x])


def write_csv(data: dict, path: Path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv_module.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for row in csv_rows(data):
            writer.writerow([f"{v:.9g}" if isinstance(v, (float, np.floating)) else v for v in row])


def read_csv(path) -> list[dict]:
    """The rows of a CSV written by :func:`write_csv`, numbers as floats (None where blank; legend labels stay text)."""
    with open(path, newline="") as handle:
        rows = list(csv_module.DictReader(handle))
    for row in rows:
        for key in ("theta_i_deg", "u", "v", "value"):
            if key == "value" and row["view"] == "legend":
                continue
            row[key] = float(row[key]) if row[key] != "" else None
    return rows


# ---------------------------------------------------------------------------
# the figure

STYLES = ("-", "--", ":", "-.")
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def plot(data: dict, path, log: bool = False, title: str = "") -> None:
    """Write the figure of :func:`compute_views`'s ``data`` (PNG/PDF/SVG by extension): one row per view."""
    plt = plotting.pyplot("lobe plots")
    fig = figure(data, log, title)
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)


FIGURE_DPI = 110


def figure(data: dict, log: bool = False, title: str = ""):
    """The matplotlib figure of :func:`compute_views`'s ``data``: a legend, then one row per view (and the metric)."""
    plt = plotting.pyplot("lobe plots")
    import matplotlib.lines  # optional: the `plot` extra

    views = [v for v in VIEWS if v in data]
    labels = _labels(data)
    n_bsdf = len(labels)
    compare = n_bsdf >= 2
    n_theta = len(data["polar"]["theta_i_deg"]) if "polar" in data else 0
    polar_rows = math.ceil(n_theta / POLAR_COLUMNS) if n_theta else 1
    heights = {"polar": POLAR_HEADER + polar_rows * (POLAR_HEIGHT + (POLAR_DIFFERENCE_HEIGHT if compare else 0)),
               "3d": 4.0, "slice": 3.2, "albedo": 2.8, "sphere": 2.8}
    rows = views + (["metric"] if compare else [])
    heights["metric"] = 2.4
    width = 12.0
    legend_height = 0.3 + 0.22 * n_bsdf
    fig = plt.figure(figsize=(width, legend_height + sum(heights[r] for r in rows) + 0.4), dpi=FIGURE_DPI)
    subfigs = fig.subfigures(len(rows) + 1, 1, height_ratios=[legend_height] + [heights[r] for r in rows])
    handles = [matplotlib.lines.Line2D([], [], color=COLOURS[j % len(COLOURS)], ls=STYLES[j % len(STYLES)], lw=1.8)
               for j in range(n_bsdf)]
    names = [f"{'reference' if compare and j == 0 else chr(ord('A') + j - 1) if compare else ''}"
             f"{': ' if compare else ''}{label}" for j, label in enumerate(labels)]
    subfigs[0].legend(handles, names, loc="center", ncol=1, fontsize=8.5, frameon=False)
    subfigs[0].suptitle(title or "BRDF lobes", fontsize=11, y=0.98)
    for sub, row in zip(subfigs[1:], rows):
        {"polar": _plot_polar, "3d": _plot_3d, "slice": _plot_slice, "albedo": _plot_albedo,
         "sphere": _plot_sphere, "metric": _plot_metric}[row](sub, data, labels, log)
    return fig


def plot_lobes(theta_o_deg, curves, theta_i_deg, path, title: str = "", log: bool = False) -> None:
    """The polar view alone, from :func:`lobe_curves`'s output."""
    plot({"polar": {"theta_i_deg": list(theta_i_deg), "theta_o_deg": theta_o_deg, "curves": curves}}, path,
         log=log, title=title)


def _labels(data) -> list:
    for view in VIEWS:
        if view in data:
            d = data[view]
            return list((d.get("curves") or d.get("surfaces") or d.get("images")).keys())
    return []


def _style(j):
    return {"color": COLOURS[j % len(COLOURS)], "ls": STYLES[j % len(STYLES)], "lw": 1.6}


def _log_radius(values, floor):
    """Decades above ``floor`` (0 at or below it): a log radial scale that starts at the origin."""
    return np.log10(np.maximum(values, floor) / floor)


#: The polar view's half-discs per row (two: each about half the figure wide, readable at README width),
#: and the heights (inches) of one row of half-discs and of the difference plots under them.
POLAR_COLUMNS = 2
POLAR_HEIGHT = 3.4
POLAR_DIFFERENCE_HEIGHT = 1.5
#: Inches above the polar row for its two-line title.
POLAR_HEADER = 0.9

SUPERSCRIPTS = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def decade_label(exponent: int) -> str:
    """``10⁻²`` for -2; ``peak`` for 0: the ring labels of the log polar view (decades below the panel's peak)."""
    return "peak" if exponent == 0 else f"10{str(exponent).translate(SUPERSCRIPTS)}"


def _half_disc_box(ax, cell, sub):
    """Give the half-disc polar ``ax`` a 2:1 box as large as its gridspec ``cell`` allows, on the cell's floor.

    A polar axes keeps a square box, and a half disc fills only its upper half, so the cell is half empty;
    with ``aspect="auto"`` the wedge fills its box, so a 2:1 box gives a circular half disc twice the size.
    Margins (inches) keep the title and the angle labels above it, the ring labels below it.
    """
    width_in, height_in = sub.bbox.width / sub.dpi, sub.bbox.height / sub.dpi
    cell_w, cell_h = cell.width * width_in, cell.height * height_in
    top, bottom, sides = 0.55, 0.25, 0.35
    w = max(0.5, min(cell_w - 2 * sides, 2 * (cell_h - top - bottom)))
    ax.set_aspect("auto")
    ax.set_position([cell.x0 + (cell.width - w / width_in) / 2, cell.y0 + bottom / height_in,
                     w / width_in, w / 2 / height_in])


def _plot_polar(sub, data, labels, log):
    from matplotlib.ticker import MaxNLocator  # optional: the `plot` extra

    d = data["polar"]
    thetas, theta_o = d["theta_i_deg"], np.radians(d["theta_o_deg"])
    compare = len(labels) >= 2
    n = len(thetas)
    columns = min(POLAR_COLUMNS, n)
    block_rows = math.ceil(n / columns)
    per_block = [POLAR_HEIGHT, POLAR_DIFFERENCE_HEIGHT] if compare else [POLAR_HEIGHT]
    height = POLAR_HEADER + block_rows * sum(per_block)
    gs = sub.add_gridspec(block_rows * len(per_block), columns, height_ratios=per_block * block_rows,
                          hspace=0.25, wspace=0.2, left=0.07, right=0.97, top=1 - POLAR_HEADER / height,
                          bottom=0.35 / height)
    peak_all = max(float(c.max()) for c in d["curves"].values()) or 1.0
    reference = d["curves"][labels[0]]
    for k, theta_i in enumerate(thetas):
        row, column = divmod(k, columns)
        ax = sub.add_subplot(gs[row * len(per_block), column], projection="polar")
        _half_disc_box(ax, gs[row * len(per_block), column].get_position(sub), sub)
        peak = max(float(c[k].max()) for c in d["curves"].values()) or 1.0
        floor = peak * 10.0 ** -LOG_DECADES
        for j, label in enumerate(labels):
            values = d["curves"][label][k]
            ax.plot(theta_o, _log_radius(values, floor) if log else values, **_style(j))
        top = LOG_DECADES * 1.05 if log else 1.08 * peak
        ax.plot([np.radians(-theta_i)] * 2, [0, top], color="0.55", lw=0.8)  # the incident direction
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        ax.set_thetamin(-90)
        ax.set_thetamax(90)
        ax.set_rlim(0, top)
        # Radial labels along the horizon on the wi side, away from the curves and the incident line.
        ax.set_rlabel_position(-90 + 6)
        if log:  # one ring per decade below this panel's peak, each labelled
            ticks = list(range(1, LOG_DECADES + 1))
            ax.set_yticks(ticks)
            ax.set_yticklabels([decade_label(e - LOG_DECADES) for e in ticks])
        else:
            ax.yaxis.set_major_locator(MaxNLocator(3))
            ax.yaxis.set_major_formatter(matplotlib_formatter())
        ax.set_xticks(np.radians([-90, -45, 0, 45, 90]))
        ax.tick_params(labelsize=8, pad=2)
        ax.set_title(f"θi = {theta_i:g}°, peak f·cos {peak:.3g}", fontsize=9.5, pad=14)
        if compare:
            # Each panel its own labelled scale: the grazing angles' differences would flatten the others.
            span = max(float(np.abs(d["curves"][lb][k] - reference[k]).max()) for lb in labels[1:]) or 1.0
            ax = sub.add_subplot(gs[row * len(per_block) + 1, column])
            ax.axhline(0, color="0.6", lw=0.7)
            for j, label in enumerate(labels[1:], start=1):
                ax.plot(d["theta_o_deg"], d["curves"][label][k] - reference[k], **_style(j))
            ax.set_xlim(-90, 90)
            ax.set_ylim(-1.1 * span, 1.1 * span)
            ax.set_xticks([-90, -45, 0, 45, 90])
            ax.yaxis.set_major_locator(MaxNLocator(5, symmetric=True, prune="both"))  # none at the corners
            ax.tick_params(labelsize=7.5)
            ax.set_xlabel(f"θo (°) at θi = {theta_i:g}°", fontsize=8, labelpad=1)
            ax.set_ylabel("signed f·cos − ref.", fontsize=8)
            ax.grid(alpha=0.3)
    scale = (f"log: rings are decades below each panel's peak, {LOG_DECADES} shown" if log
             else "linear, each panel scaled to its own peak")
    sub.suptitle(f"polar: f·cos θo in the plane of incidence ({scale}; overall peak {peak_all:.3g})\n"
                 "grey line: ωi; θo < 0 on the side of ωi, > 0 on the mirror side"
                 + ("; below each: the signed difference from the reference" if compare else ""), fontsize=9.5)


def matplotlib_formatter():
    from matplotlib.ticker import FuncFormatter  # optional: the `plot` extra

    return FuncFormatter(lambda v, _: f"{v:.2g}")


def _face_means(values):
    """(n, m) corner values -> the (n-1)(m-1) face values of ``plot_surface(rstride=1, cstride=1)``, in its order."""
    return (0.25 * (values[:-1, :-1] + values[1:, :-1] + values[:-1, 1:] + values[1:, 1:])).ravel()


def _plot_3d(sub, data, labels, log):
    from matplotlib.colors import Normalize  # optional: the `plot` extra

    d = data["3d"]
    t, p = np.meshgrid(np.radians(d["theta_o_deg"]), np.radians(d["phi_o_deg"]), indexing="ij")
    peak = max(float(s.max()) for s in d["surfaces"].values()) or 1.0
    reference = d["surfaces"][labels[0]]
    differences = [d["surfaces"][label] - reference for label in labels[1:]]
    span = max([float(np.abs(x).max()) for x in differences] + [0.0]) or 1.0
    # The BSDFs: radius and colour f cos (one scale). The differences: radius |A - reference|, colour the signed
    # difference on a diverging scale (red: A larger), so the panel is named as the signed difference.
    panels = [(j, d["surfaces"][label], d["surfaces"][label], "viridis", Normalize(0, peak), peak)
              for j, label in enumerate(labels)]
    panels += [(-j, np.abs(x), x, "RdBu_r", Normalize(-span, span), span) for j, x in enumerate(differences, start=1)]
    wi = np.array([np.sin(np.radians(d["theta_i_deg"])), 0, np.cos(np.radians(d["theta_i_deg"]))])
    bsdf_axes, diff_axes, mappables = [], [], {}
    for k, (j, r, value, cmap, norm, top) in enumerate(panels):
        ax = sub.add_subplot(1, len(panels), k + 1, projection="3d")
        x, y, z = r * np.sin(t) * np.cos(p), r * np.sin(t) * np.sin(p), r * np.cos(t)
        surface = ax.plot_surface(x, y, z, cmap=cmap, norm=norm, rstride=1, cstride=1, linewidth=0,
                                  antialiased=False, shade=False)
        surface.set_array(_face_means(value))
        mappables[j >= 0] = surface
        ax.plot([0, top * wi[0]], [0, 0], [0, top * wi[2]], color="0.3", lw=1.2)
        ax.set_xlim(-top, top)
        ax.set_ylim(-top, top)
        ax.set_zlim(0, top)
        ax.set_box_aspect((2, 2, 1), zoom=0.85)
        ax.view_init(elev=22, azim=-70)
        ax.tick_params(labelsize=6.5, pad=0)
        for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y"), (ax.zaxis, "z = n")):
            axis.set_major_locator(matplotlib_locator(2))
            axis.set_major_formatter(matplotlib_formatter())
            axis.set_label_text(name, fontsize=7)
            axis.labelpad = -4
        if j >= 0:
            ax.set_title(_panel_name(j, labels), fontsize=9, color=COLOURS[j % len(COLOURS)])
            bsdf_axes.append(ax)
        else:
            ax.set_title(f"{_panel_name(-j, labels)} − reference\n(radius: its size)", fontsize=9)
            diff_axes.append(ax)
    sub.subplots_adjust(left=0.01, right=0.95, top=0.8, bottom=0.06, wspace=0.05)
    sub.colorbar(mappables[True], ax=bsdf_axes, fraction=0.02, pad=0.01, shrink=0.8).set_label("f·cos θo",
                                                                                               fontsize=8)
    if diff_axes:
        sub.colorbar(mappables[False], ax=diff_axes, fraction=0.03, pad=0.01, shrink=0.8).set_label(
            "signed f·cos − reference", fontsize=8)
    for bar_axes in sub.axes:
        if hasattr(bar_axes, "_colorbar"):
            bar_axes.tick_params(labelsize=7)
    note = "; differences on their own axes" if differences else ""
    sub.suptitle(f"3d: f·cos θo over the hemisphere at θi = {d['theta_i_deg']:g}° (dark line: ωi; "
                 f"same axes and colour scale for the BSDFs, peak {peak:.3g}{note})", fontsize=9.5)


def matplotlib_locator(n):
    from matplotlib.ticker import MaxNLocator  # optional: the `plot` extra

    return MaxNLocator(n)


def _panel_name(j, labels):
    if len(labels) < 2:
        return labels[j]
    return "reference" if j == 0 else chr(ord("A") + j - 1)


def _plot_slice(sub, data, labels, log):
    from matplotlib.colors import LogNorm, TwoSlopeNorm  # optional: the `plot` extra

    d = data["slice"]
    compare = len(labels) >= 2
    images = d["images"]
    finite = np.concatenate([im[np.isfinite(im) & (im > 0)] for im in images.values()] + [np.array([1.0])])
    vmax = float(finite.max())
    vmin = max(vmax * 10.0 ** -LOG_DECADES, float(finite.min()))
    panels = len(labels) + (len(labels) - 1 if compare else 0)
    extent = (0, 90, 0, 90)
    axes = sub.subplots(1, panels, squeeze=False)[0]
    sub.subplots_adjust(left=0.05, right=0.93, top=0.80, bottom=0.17, wspace=0.6 if compare else 0.35)
    mappable = None
    for j, label in enumerate(labels):
        ax = axes[j]
        image = np.where(images[label] > 0, images[label], vmin)
        mappable = ax.imshow(image, origin="lower", extent=extent, norm=LogNorm(vmin, vmax), cmap="magma",
                             aspect="equal")
        ax.set_title(_panel_name(j, labels), fontsize=8, color=COLOURS[j % len(COLOURS)])
    sub.colorbar(mappable, ax=list(axes[:len(labels)]), fraction=0.025, pad=0.02).set_label("f (1/sr, log)",
                                                                                           fontsize=7, labelpad=1)
    if compare:
        reference = images[labels[0]]
        ratios = []
        for label in labels[1:]:
            with np.errstate(divide="ignore", invalid="ignore"):
                ratios.append(np.log10(np.maximum(images[label], vmin) / np.maximum(reference, vmin)))
        span = max(float(np.nanmax(np.abs(r))) if np.isfinite(r).any() else 0.0 for r in ratios) or 1.0
        for j, ratio in enumerate(ratios, start=1):
            ax = axes[len(labels) + j - 1]
            m = ax.imshow(ratio, origin="lower", extent=extent, cmap="RdBu_r",
                          norm=TwoSlopeNorm(0.0, -span, span), aspect="equal")
            ax.set_title(f"log10({_panel_name(j, labels)} / reference)", fontsize=8)
        sub.colorbar(m, ax=list(axes[len(labels):]), fraction=0.025, pad=0.02).set_label("decades", fontsize=7)
    for k, ax in enumerate(axes):
        ax.set_xticks([0, 30, 60, 90])
        ax.set_yticks([0, 30, 60, 90])
        ax.tick_params(labelsize=6.5)
        ax.set_xlabel("θh (°)", fontsize=7, labelpad=1)
        ax.set_ylabel("θd (°)", fontsize=7, labelpad=1)
        ax.set_facecolor("0.85")
    sub.suptitle("slice: f over half angle θh × difference angle θd at φd = 90° "
                 "(Rusinkiewicz coordinates; shared log scale)", fontsize=9)


def _plot_albedo(sub, data, labels, log):
    d = data["albedo"]
    compare = len(labels) >= 2
    axes = sub.subplots(1, 2 if compare else 1, squeeze=False)[0]
    sub.subplots_adjust(left=0.07, right=0.98, top=0.82, bottom=0.2, wspace=0.25)
    for j, label in enumerate(labels):
        axes[0].plot(d["theta_i_deg"], d["curves"][label], **_style(j))
    axes[0].set_ylim(bottom=0)
    axes[0].set_ylabel("albedo ∫ f cos dωo", fontsize=7)
    if compare:
        reference = d["curves"][labels[0]]
        axes[1].axhline(0, color="0.6", lw=0.7)
        for j, label in enumerate(labels[1:], start=1):
            axes[1].plot(d["theta_i_deg"], d["curves"][label] - reference, **_style(j))
        axes[1].set_ylabel("albedo − reference", fontsize=7)
    for ax in axes:
        ax.set_xlim(0, 90)
        ax.set_xticks([0, 15, 30, 45, 60, 75, 90])
        ax.set_xlabel("incident angle θi (°)", fontsize=7, labelpad=1)
        ax.tick_params(labelsize=6.5)
        ax.grid(alpha=0.3)
    sub.suptitle("albedo: directional albedo against the incident angle (quadrature, 64 × 128 nodes)", fontsize=9)


def _plot_sphere(sub, data, labels, log):
    images = data["sphere"]["images"]
    compare = len(labels) >= 2
    panels = len(labels) + (len(labels) - 1 if compare else 0)
    axes = sub.subplots(1, panels, squeeze=False)[0]
    sub.subplots_adjust(left=0.02, right=0.92 if compare else 0.98, top=0.80, bottom=0.04, wspace=0.08)
    for j, label in enumerate(labels):
        axes[j].imshow(plotting.srgb(images[label]))
        axes[j].set_title(_panel_name(j, labels), fontsize=8, color=COLOURS[j % len(COLOURS)])
    if compare:
        reference = images[labels[0]]
        diffs = [np.abs(images[label] - reference).mean(axis=2) for label in labels[1:]]
        top = max(float(x.max()) for x in diffs) or 1.0
        for j, diff in enumerate(diffs, start=1):
            shown = axes[len(labels) + j - 1].imshow(diff, cmap="inferno", vmin=0, vmax=top)
            axes[len(labels) + j - 1].set_title(f"|{_panel_name(j, labels)} − reference|", fontsize=8)
        bar = sub.colorbar(shown, ax=list(axes[len(labels):]), fraction=0.03, pad=0.02)
        bar.set_label("|difference| (radiance)", fontsize=7)
        bar.ax.tick_params(labelsize=6.5)
    for ax in axes:
        ax.set_axis_off()
    lit = {"none": "", "studio": " + studio environment", "sunsky": " + sun and sky"}.get(
        data["sphere"].get("environment", "none"), "")
    sub.suptitle("sphere: rasterized, bsdf model per fragment, one directional light from the upper right"
                 f"{lit} (sRGB, clipped at 1)", fontsize=9)


def _plot_metric(sub, data, labels, log):
    ax = sub.subplots(1, 1)
    sub.subplots_adjust(left=0.07, right=0.98, top=0.80, bottom=0.2)
    for j, (pair, values) in enumerate(data["metrics"].items(), start=1):
        x, y = list(values), list(values.values())
        ax.plot(x, y, marker="o", **_style(j))
        for xi, yi in zip(x, y):  # labels of alternate curves above and below their points: no overlap
            if not math.isfinite(yi):  # no point to draw: say so on the axis, where the point would be
                ax.plot([xi], [0], marker="x", linestyle="none", clip_on=False, color=COLOURS[j % len(COLOURS)])
                ax.annotate("undefined", (xi, 0), textcoords="offset points", xytext=(0, 6 + 10 * (j - 1)),
                            ha="center", fontsize=7, color=COLOURS[j % len(COLOURS)])
                continue
            ax.annotate(f"{yi:.2g}", (xi, yi), textcoords="offset points", xytext=(0, 6 if j % 2 else -11),
                        ha="center",
                        fontsize=7, color=COLOURS[j % len(COLOURS)])
    ax.set_xlim(-3, 92)
    ax.set_ylim(bottom=0, top=max([1e-3] + [1.25 * v for vs in data["metrics"].values()
                                                for v in vs.values() if math.isfinite(v)]))
    ax.set_xlabel("incident angle θi (°)", fontsize=7, labelpad=1)
    ax.set_ylabel("relative L2", fontsize=7)
    ax.tick_params(labelsize=6.5)
    ax.grid(alpha=0.3)
    sub.suptitle("metric: √(∫(f − f_ref)² cos θo dωo / ∫ f_ref² cos θo dωo) over the hemisphere, per θi",
                 fontsize=9)


# ---------------------------------------------------------------------------
# the whole comparison


@dataclass
class Comparison:
    """One comparison written to disk.

    ``metrics``: ``{"label vs reference_label": {theta_i_deg: relative L2}}``
    (:func:`relative_l2`); ``data``: the numbers behind every view
    (:func:`compute_views`).
    """

    name: str
    title: str
    figure: Path
    csv: Path | None
    metrics: dict
    metrics_json: Path | None = None
    data: dict = field(default_factory=dict, repr=False)


def metrics_path(figure) -> Path:
    """Where the metrics of a figure are written: ``FIGURE.metrics.json`` beside it."""
    figure = Path(figure)
    return figure.with_name(figure.stem + ".metrics.json")


def check_outputs(out, csv=None, force: bool = False, with_metrics: bool = True) -> list[Path]:
    """Refuse (before any work) existing outputs without ``force``, unwritable folders, bad extensions."""
    paths = [io.check_output(out, force, extensions=(".png", ".pdf", ".svg"))]
    if with_metrics:
        paths.append(io.check_output(metrics_path(out), force, extensions=(".json",)))
    if csv is not None:
        paths.append(io.check_output(csv, force, extensions=(".csv",)))
    if len({p.resolve() for p in paths}) != len(paths):
        raise InputError(f"the outputs {', '.join(map(str, paths))} must be different files")
    return paths


def checked(source: BSDFSource) -> BSDFSource:
    """``source`` (a spec or a JSON dictionary) checked against its plugin's declaration, ours or a
    built-in's (:func:`mitsuba_shade._registry.validate_spec`), before anything is loaded: so
    ``roughplastic:alpha=-1``, which Mitsuba accepts and turns into NaN lobes, is refused as our plugins'
    bad values are, with the plugin, the parameter and what is allowed. A type without a declaration
    (``twosided``, ``principled``...) and an XML snippet are left to Mitsuba's loader.
    """
    if source.kind in ("spec", "json") and isinstance(source.content, dict):
        try:
            _registry.declaration(source.content.get("type"))
        except KeyError:
            return source
        try:
            _registry.validate_spec(source.content)
        except SpecError as exc:
            raise InputError(f"BSDF '{shown(source.text)}': {exc}") from None
    return source


def read_checked(text: str) -> BSDFSource:
    """One BSDF argument read (:func:`mitsuba_shade.spec.read_bsdf_argument`) and :func:`checked`."""
    return checked(read_bsdf_argument(text))


def _as_bsdf(label, value):
    """A loaded BSDF as is; a ``mi.load_dict`` dictionary or a spec string / file name, :func:`checked`, loaded."""
    if isinstance(value, mi.BSDF):
        return value
    if isinstance(value, dict):
        return checked(BSDFSource(label, "json", value)).load()
    if isinstance(value, (str, Path)):
        return read_checked(str(value)).load()
    raise InputError(f"BSDF '{label}' must be a loaded mi.BSDF, a load_dict dictionary or a spec, "
                     f"not {type(value).__name__}")


def compare(bsdfs: dict, out: Path, views=VIEWS, theta_i_deg=(0, 30, 60, 80), log=False,
            csv: Path | None = None, title: str = "", force: bool = False, name: str | None = None,
            echo=None, sphere_environment: str = "studio") -> Comparison:
    """Compute every view of ``bsdfs`` ({label: BSDF}; the first is the reference), write the figure
    ``out``, with two or more BSDFs the metrics beside it (:func:`metrics_path`), and ``csv`` if given.

    ``bsdfs`` values: loaded ``mi.BSDF`` objects, ``mi.load_dict`` dictionaries
    or spec strings / file names as on the command line.
    ``echo``: a ``print``-like callable for the metric lines (None: silent).
    ``sphere_environment``: what the sphere view reflects besides its light (``studio``, ``sunsky``, ``none``).
    """
    out = Path(out)
    csv = Path(csv) if csv is not None else None
    with_metrics = len(bsdfs) >= 2
    check_outputs(out, csv, force, with_metrics)
    bsdfs = {label: _as_bsdf(label, value) for label, value in bsdfs.items()}
    data = compute_views(bsdfs, views, theta_i_deg, sphere_environment)
    with io.atomic_output(out, force) as tmp:
        plot(data, tmp, log=log, title=title)
    json_path = None
    if with_metrics:
        json_path = metrics_path(out)
        with io.atomic_output(json_path, force) as tmp:
            tmp.write_text(io.json_text({"definition": "relative L2 = sqrt(int (f - f_ref)^2 cos dw / "
                                                       "int f_ref^2 cos dw) over the hemisphere of wo, per theta_i "
                                                       "(degrees); null where undefined (the reference's integral "
                                                       "is 0 or not finite)",
                                         "reference": next(iter(bsdfs)), "metrics": data["metrics"]}, indent=2))
    if csv is not None:
        with io.atomic_output(csv, force) as tmp:
            write_csv(data, tmp)
    if echo is not None:
        for pair, values in data["metrics"].items():
            echo(f"relative L2, {pair}: " + ", ".join(f"θi={t:g}°: {format_metric(v)}" for t, v in values.items()))
    return Comparison(name or out.stem, title, out, csv, data["metrics"], json_path, data)
