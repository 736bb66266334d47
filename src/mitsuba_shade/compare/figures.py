"""Teaching figures: the phenomena a shading course shows, rendered by the rasterizer, with their numbers.

:func:`make_figures` writes four PNGs (and ``figures.json`` with every
caption and number) into a folder:

* ``mach_bands.png``: the flat-shaded icosphere with one scanline marked, the
  intensity along it (a staircase, one step per face crossed, beside Gouraud's
  piecewise-linear profile and Phong's smooth one), and Chevreul's staircase of
  uniform grey bands, where the eye sees light and dark edges, above its true,
  flat-stepped profile.
* ``gouraud_highlight.png``: the brightest pixel of a sharp highlight
  against the icosphere subdivision, for flat, Gouraud and Phong shading,
  with the analytic peak ``ks I`` as reference.
* ``toon_bands.png``: the band function ``Q(cos)`` of :func:`brdf.toon.band_quantize`
  for 2 to 5 bands, hard and with ramps, against the cosine it replaces.
* ``shading_grid.png``: one object rendered at the three shading frequencies
  times the three shading models.

All images come from :class:`mitsuba_shade.raster.Renderer` on scenes built in
code (trimesh icospheres, one directional light, no ambient term), at one
sample per pixel so that flat shading stays exactly piecewise constant.
Matplotlib is the optional ``plot`` extra; it is imported inside the functions.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mitsuba_shade import io
from mitsuba_shade.compare import plotting
from mitsuba_shade.io import InputError

#: The files :func:`make_figures` writes, in order.
FIGURE_FILES = ("mach_bands.png", "gouraud_highlight.png", "toon_bands.png", "shading_grid.png")
INDEX_FILE = "figures.json"

#: Icosphere subdivisions of the highlight figure (12 to 10242 vertices).
HIGHLIGHT_SUBDIVISIONS = (0, 1, 2, 3, 4, 5)
#: Blinn exponent of the highlight figure: (n.h)^200 falls to half at 4.8 degrees
#: from the peak, less than the vertex spacing up to subdivision 3 (about 9 degrees).
HIGHLIGHT_EXPONENT = 200.0
HIGHLIGHT_KS = 1.0
LIGHT_INTENSITY = 1.0
#: Icosphere subdivision of the Mach-band sphere (320 faces: steps a few pixels wide).
MACH_SUBDIVISION = 2
MACH_SIZE = 240
TOON_BANDS = (2, 3, 4, 5)


@dataclass
class Figure:
    """One teaching figure.

    Attributes
    ----------
    path : the PNG written
    title : str
    caption : one or two sentences: what it shows, with the numbers
    numbers : the key numbers behind it (JSON-serialisable)
    """

    path: Path
    title: str
    caption: str
    numbers: dict


def _ensure_variant() -> None:
    """The rasterizer needs a JIT RGB variant; choose llvm_ad_rgb if none (or another kind) is set."""
    import mitsuba as mi

    import mitsuba_shade

    current = mi.variant()
    if current is None or not (current.startswith(("llvm_", "cuda_")) and current.endswith("_rgb")):
        mitsuba_shade.set_variant("llvm_ad_rgb")


# --- scenes built in code ----------------------------------------------------

def icosphere(subdivisions: int, rotation: np.ndarray | None = None):
    """A unit trimesh icosphere, optionally rotated by the (3, 3) matrix ``rotation``."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    if rotation is not None:
        mesh.vertices = np.asarray(mesh.vertices) @ np.asarray(rotation).T
    return mesh


def _camera(size: int, distance: float = 4.0, fov: float = 34.0):
    from mitsuba_shade.raster import Camera

    return Camera.look_at((0, 0, distance), (0, 0, 0), (0, 1, 0), fov, size, size)


def _scene(mesh, material, toward_light, size: int, distance: float = 4.0, fov: float = 34.0):
    """A RasterScene of one trimesh under one directional light coming from ``toward_light`` (no ambient)."""
    from mitsuba_shade.raster import Light, RasterScene, mesh_from_trimesh

    toward_light = np.asarray(toward_light, dtype=np.float64)
    light = Light("directional", -toward_light, LIGHT_INTENSITY)
    return RasterScene([mesh_from_trimesh(mesh, "icosphere")], [material], [light], _camera(size, distance, fov))


def _luminance(image: np.ndarray) -> np.ndarray:
    """The grey value of a render whose materials are grey (all channels equal): channel 0."""
    return np.asarray(image[..., 0], dtype=np.float64)


def _rotation_between(a, b) -> np.ndarray:
    """The rotation matrix turning unit vector ``a`` onto unit vector ``b`` (Rodrigues)."""
    a, b = (np.asarray(v, dtype=np.float64) / np.linalg.norm(v) for v in (a, b))
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        return np.eye(3) if c > 0 else -np.eye(3)
    k = axis / s
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * cross + (1 - c) * cross @ cross


# --- 1. Mach bands -----------------------------------------------------------

#: Direction toward the light of the Mach-band figure: from the right, slightly above and in front.
MACH_LIGHT = np.array([0.8, 0.25, 0.55])


def mach_profiles(size: int = MACH_SIZE, subdivisions: int = MACH_SUBDIVISION) -> dict:
    """The middle scanline of a diffuse icosphere lit from the side, at each shading frequency.

    Returns ``{"flat" | "gouraud" | "phong": (size,) float array, "covered": bool mask,
    "row": int, "image": the flat render (size, size, 3), "faces": int}``. Diffuse only (kd 0.8, ks 0): the flat profile is kd I (l.n_f)
    per face crossed, a staircase.
    """
    from mitsuba_shade.raster import Material, Renderer

    # A slight tilt so that the scanline does not run along a row of edges.
    tilt = _rotation_between([0, 0, 1], [0.15, 0.2, 1.0])
    scene = _scene(icosphere(subdivisions, tilt), Material(kd=0.8, ks=0.0), MACH_LIGHT, size)
    renderer = Renderer(scene)
    row = size // 2
    images = {freq: renderer.render(freq, "classic") for freq in ("flat", "gouraud", "phong")}
    profiles = {freq: _luminance(image)[row] for freq, image in images.items()}
    profiles["image"] = images["flat"]
    profiles["faces"] = len(scene.meshes[0].faces)
    background = np.asarray(scene.background)[0]
    # Covered pixels: those the sphere's silhouette covers (ray test against the mesh, not the intensity,
    # since a face turned away from the light is black like the background).
    profiles["covered"] = _scanline_faces(scene, row) >= 0
    profiles["row"] = row
    profiles["background"] = float(background)
    return profiles


def _scanline_faces(scene, row: int) -> np.ndarray:
    """Index of the triangle seen through each pixel centre of ``row`` (-1: none), by ray casting.

    Independent of the rasterizer (trimesh's ray-triangle test on the pixel rays
    of :class:`~mitsuba_shade.raster.Camera`'s model), so it can count the faces a
    scanline crosses for a check of the flat staircase.
    """
    camera, mesh = scene.camera, scene.meshes[0]
    f = camera.focal_pixels
    px = np.arange(camera.width) + 0.5
    py = np.full_like(px, row + 0.5)
    # Inverse of px = W/2 - f x/z, py = H/2 - f y/z (camera space, +x to the left), z = 1.
    local = np.stack([(camera.width / 2 - px) / f, (camera.height / 2 - py) / f, np.ones_like(px)], axis=1)
    directions = local @ camera.to_world[:3, :3].T
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    # Moller-Trumbore, every ray against every triangle (a few hundred of each).
    p0, p1, p2 = (mesh.positions[mesh.faces[:, k]].astype(np.float64) for k in range(3))
    e1, e2 = p1 - p0, p2 - p0
    d = directions[:, None, :]
    pvec = np.cross(d, e2[None])
    det = np.einsum("rfk,fk->rf", pvec, e1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = camera.origin[None, :] - p0
    u = np.einsum("rfk,fk->rf", pvec, tvec) * inv
    qvec = np.cross(tvec[None], e1[None])  # (1, f, 3)
    v = np.einsum("rk,fk->rf", directions, qvec[0]) * inv
    dist = np.einsum("fk,fk->f", e2, qvec[0])[None, :] * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (dist > 0)
    dist = np.where(hit, dist, np.inf)
    faces = np.argmin(dist, axis=1)
    return np.where(np.isfinite(dist.min(axis=1)), faces, -1)


def steps(profile: np.ndarray, covered: np.ndarray, tolerance: float = 1e-6):
    """The runs of equal values of ``profile`` over the covered pixels: list of (start, end, value)."""
    runs = []
    for i in np.flatnonzero(covered):
        if runs and runs[-1][1] == i and abs(profile[i] - runs[-1][2]) <= tolerance:
            runs[-1][1] = i + 1
        else:
            runs.append([int(i), int(i) + 1, float(profile[i])])
    return [tuple(r) for r in runs]


#: The Chevreul staircase of the Mach-band figure: this many uniform vertical bands, display values evenly
#: spaced from CHEVREUL_RANGE[0] to CHEVREUL_RANGE[1] (sRGB, as shown on the screen).
CHEVREUL_BANDS = 8
CHEVREUL_RANGE = (0.18, 0.82)
CHEVREUL_BAND_PIXELS = 40


def chevreul_staircase(bands: int = CHEVREUL_BANDS, band_pixels: int = CHEVREUL_BAND_PIXELS, height: int = 120):
    """Chevreul's illusion: ``bands`` uniform vertical bands of increasing grey.

    Returns ``(image, values)``: the display-referred (sRGB) ``(height, bands band_pixels, 3)`` image and
    the ``(bands band_pixels,)`` value along any row: exact flat steps, with no overshoot at the edges (the
    light and dark edge bands the eye sees are not in the picture).
    """
    levels = np.linspace(*CHEVREUL_RANGE, bands)
    values = np.repeat(levels, band_pixels)
    image = np.broadcast_to(values[None, :, None], (height, len(values), 3)).copy()
    return image, values


def mach_band_figure(path: Path, force: bool = False) -> Figure:
    plt = plotting.pyplot("teaching figures")
    data = mach_profiles()
    covered = data["covered"]
    runs = steps(data["flat"], covered)
    x = np.arange(len(covered))
    row = data["row"]
    chevreul, chevreul_values = chevreul_staircase()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.4), constrained_layout=True,
                             gridspec_kw=dict(height_ratios=[1.25, 1], width_ratios=[1, 1.15]))
    # Top left: what is rendered, with the scanline that the plot below reads.
    ax = axes[0, 0]
    ax.imshow(plotting.srgb(data["image"]), interpolation="nearest")
    ax.axhline(row, color="tab:red", lw=1.0, ls=(0, (4, 3)))
    ax.set_title(f"flat-shaded icosphere, subdivision {MACH_SUBDIVISION} ({data['faces']} triangles),\n"
                 f"rasterized; dashed: scanline y = {row}", fontsize=10, pad=8)
    ax.set_xlabel("pixel column")
    ax.set_ylabel("pixel row")
    # Bottom left: the measured luminance along it: a staircase, no overshoot.
    ax = axes[1, 0]
    for name, style in (("phong", dict(color="0.55", lw=1.1, label="Phong: smooth")),
                        ("gouraud", dict(color="tab:blue", lw=1.1, label="Gouraud: piecewise linear")),
                        ("flat", dict(color="tab:red", lw=1.7, drawstyle="steps-mid",
                                      label=f"flat: {len(runs)} constant steps"))):
        ax.plot(x, np.where(covered, data[name], np.nan), **style)
    ax.set_xlim(-0.5, len(covered) - 0.5)  # the columns of the image above
    ax.set_xlabel(f"pixel column along the scanline y = {row}")
    ax.set_ylabel("linear intensity kd I (l.n)")
    ax.set_title("measured along the scanline: flat steps", fontsize=10)
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    ax.grid(alpha=0.25)
    # Top right: Chevreul's staircase: uniform bands, yet each looks lighter at its darker neighbour's edge.
    ax = axes[0, 1]
    ax.imshow(chevreul, interpolation="nearest", vmin=0, vmax=1, aspect="auto")
    ax.set_title(f"Chevreul staircase: {CHEVREUL_BANDS} uniform bands; the eye sees light and dark\n"
                 "edges at every step (Mach bands)", fontsize=10, pad=8)
    ax.set_xlabel("pixel column")
    ax.set_ylabel("pixel row")
    # Bottom right: its true profile: flat steps, nothing at the edges.
    ax = axes[1, 1]
    columns = np.arange(len(chevreul_values))
    ax.plot(columns, chevreul_values, color="k", lw=1.6, drawstyle="steps-mid", label="true value: flat steps")
    ax.set_xlim(-0.5, len(columns) - 0.5)
    ax.set_ylim(0, 1)
    ax.set_xlabel("pixel column of the staircase above")
    ax.set_ylabel("displayed grey value (sRGB)")
    ax.set_title("its luminance has no bands: they are made by the eye", fontsize=10)
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    ax.grid(alpha=0.25)
    fig.suptitle("Mach bands: light and dark edges seen where the luminance only steps", fontsize=12)
    jumps = np.abs(np.diff([r[2] for r in runs]))
    with io.atomic_output(path, force) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    numbers = {"steps": len(runs), "row": row, "subdivisions": MACH_SUBDIVISION, "triangles": data["faces"],
               "step_values": [round(r[2], 5) for r in runs],
               "step_starts": [r[0] for r in runs],
               "largest_jump": round(float(jumps.max()), 5) if len(jumps) else 0.0,
               "median_jump": round(float(np.median(jumps)), 5) if len(jumps) else 0.0,
               "chevreul_levels": [round(float(v), 4) for v in np.unique(chevreul_values)]}
    caption = (f"One scanline across a flat-shaded icosphere (subdivision {MACH_SUBDIVISION}, {data['faces']} "
               f"triangles) lit from the right: {len(runs)} constant steps, one per face crossed (the faces "
               f"turned away from the light share the step at 0), jumps up to {numbers['largest_jump']:.3f} "
               f"(median {numbers['median_jump']:.3f}). Beside it Chevreul's staircase of {CHEVREUL_BANDS} "
               "uniform bands, whose plotted value is exactly flat: the light and dark edges seen at every "
               "step are the eye's lateral inhibition (Mach bands), not in the image, and the flat-shaded "
               "sphere shows them at its face edges. Gouraud removes the steps but keeps kinks in the slope, "
               "where bands are still seen.")
    return Figure(path, "Mach bands on a flat-shaded sphere", caption, numbers)


# --- 2. the Gouraud highlight miss --------------------------------------------

HIGHLIGHT_SIZE = 200
#: Direction toward the light of the highlight figure (the camera looks along -z).
HIGHLIGHT_LIGHT = np.array([0.45, 0.35, 1.0])


def highlight_rotation(on_vertex: bool = False) -> np.ndarray:
    """The rotation putting a point inside a base face of the icosphere (away from every vertex) at the highlight.

    The chosen surface direction is a base face's centroid moved a third of the
    way toward one of its edge midpoints, so that no subdivision puts a vertex
    there: the highlight falls between vertices at every level. With
    ``on_vertex`` it is a base vertex instead (a vertex at every level: the
    control under which Gouraud does not miss).
    """
    base = icosphere(0)
    face = np.asarray(base.vertices)[np.asarray(base.faces)[0]]
    centroid = face.mean(axis=0)
    edge_mid = (face[0] + face[1]) / 2
    target = face[0] if on_vertex else centroid + (edge_mid - centroid) / 3
    toward = HIGHLIGHT_LIGHT / np.linalg.norm(HIGHLIGHT_LIGHT)
    half = toward + np.array([0.0, 0.0, 1.0])  # h for a distant viewer on +z
    return _rotation_between(target, half)


def highlight_peaks(subdivisions=HIGHLIGHT_SUBDIVISIONS, exponent: float = HIGHLIGHT_EXPONENT,
                    size: int = HIGHLIGHT_SIZE, on_vertex: bool = False) -> dict:
    """Brightest pixel of a specular-only sphere (kd 0, ks 1, one directional light of I = 1) per frequency and level.

    Returns ``{"flat" | "gouraud" | "phong": [peak per subdivision], "analytic": ks I}``.
    The analytic peak of the true sphere is ``ks I (n.h)^n`` at n = h, i.e. ``ks I``.
    ``on_vertex``: the highlight on a vertex instead (see :func:`highlight_rotation`).
    """
    from mitsuba_shade.raster import Material, Renderer

    rotation = highlight_rotation(on_vertex)
    peaks = {"flat": [], "gouraud": [], "phong": []}
    for level in subdivisions:
        material = Material(kd=0.0, ks=HIGHLIGHT_KS, shininess=exponent)
        # A narrow field of view from afar: the view direction is nearly the same over the sphere.
        renderer = Renderer(_scene(icosphere(level, rotation), material, HIGHLIGHT_LIGHT, size, distance=30.0,
                                   fov=4.6))
        for freq in peaks:
            peaks[freq].append(float(_luminance(renderer.render(freq, "classic")).max()))
    peaks["analytic"] = HIGHLIGHT_KS * LIGHT_INTENSITY
    peaks["subdivisions"] = list(subdivisions)
    return peaks


def highlight_figure(path: Path, force: bool = False) -> Figure:
    plt = plotting.pyplot("teaching figures")
    peaks = highlight_peaks()
    levels = peaks["subdivisions"]
    meshes = [icosphere(level) for level in levels]
    vertices = [len(m.vertices) for m in meshes]
    triangles = [len(m.faces) for m in meshes]
    fig, ax = plt.subplots(figsize=(8.8, 4.6), constrained_layout=True)
    ax.axhline(peaks["analytic"], color="k", ls="--", lw=1, label="analytic peak ks I = 1")
    for freq, style in (("flat", dict(color="tab:red", marker="s")), ("gouraud", dict(color="tab:blue", marker="o")),
                        ("phong", dict(color="tab:green", marker="^"))):
        ax.plot(levels, peaks[freq], label=freq, lw=1.5, **style)
    ax.set_xticks(levels, [f"subdivision {level}\n{t} triangles" for level, t in zip(levels, triangles)],
                  fontsize=8)
    ax.set_xlabel("mesh: icosphere subdivision (triangle count)")
    ax.set_ylabel("brightest pixel of the highlight")
    ax.set_ylim(-0.03, 1.1)
    ax.set_title(f"The Gouraud highlight miss (Blinn exponent {HIGHLIGHT_EXPONENT:g}, highlight between vertices)")
    ax.legend(loc="lower right", fontsize=9, frameon=False)
    ax.grid(alpha=0.25)
    with io.atomic_output(path, force) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    numbers = {freq: [round(v, 4) for v in peaks[freq]] for freq in ("flat", "gouraud", "phong")}
    numbers.update(analytic=peaks["analytic"], subdivisions=levels, vertices=vertices, triangles=triangles,
                   exponent=HIGHLIGHT_EXPONENT)
    fmt = lambda values: ", ".join(f"{v:.2f}" for v in values)  # noqa: E731
    caption = (f"Peak of a sharp highlight ((n.h)^{HIGHLIGHT_EXPONENT:g}, analytic peak 1) placed between vertices, "
               f"on icospheres of subdivision {levels[0]} to {levels[-1]} ({triangles[0]} to {triangles[-1]} triangles). Gouraud: {fmt(numbers['gouraud'])}: it "
               f"only interpolates the vertices' colours and misses a highlight narrower than the vertex spacing. "
               f"Phong: {fmt(numbers['phong'])}, near 1 from the start since the normal is interpolated per pixel; "
               f"flat: {fmt(numbers['flat'])}, one face normal per facet.")
    return Figure(path, "Gouraud misses the highlight", caption, numbers)


# --- 3. toon bands against the cosine -----------------------------------------

def toon_curves(bands=TOON_BANDS, samples: int = 1001) -> dict:
    """Q(c) of :func:`mitsuba_shade.brdf.toon.band_quantize` on c in [0, 1]: hard and with ramps (smooth = 0.5/N)."""
    import drjit as dr
    import mitsuba as mi

    from mitsuba_shade.brdf import toon

    c = np.linspace(0.0, 1.0, samples)
    curves = {"cos": c}
    for n in bands:
        smooth = 0.5 / n
        for key, s in ((f"{n}", 0.0), (f"{n} smooth", smooth)):
            q = toon.band_quantize(mi.Float(c.astype(np.float32)), n, s)
            dr.eval(q)
            curves[key] = np.asarray(q, dtype=np.float64)
    return curves


def toon_figure(path: Path, force: bool = False) -> Figure:
    from mitsuba_shade.brdf import toon

    plt = plotting.pyplot("teaching figures")
    curves = toon_curves()
    c = curves["cos"]
    fig, axes = plt.subplots(1, len(TOON_BANDS), figsize=(11, 3.4), sharey=True, constrained_layout=True)
    for ax, n in zip(axes, TOON_BANDS):
        ax.plot(c, c, color="0.6", lw=1, ls="--", label="cos (l.n)")
        ax.plot(c, curves[f"{n} smooth"], color="tab:orange", lw=1.2, label=f"ramps, smooth = 1/(2N) = {0.5 / n:.3g}")
        ax.plot(c, curves[f"{n}"], color="tab:blue", lw=1.8, label="hard bands")
        ax.set_title(f"{n} bands")
        ax.set_xlabel("cos = l.n")
        ax.set_xticks([k / n for k in range(n + 1)], [f"{k}/{n}" for k in range(n + 1)], fontsize=8)
        ax.set_aspect("equal")
        ax.grid(alpha=0.25)
        ax.legend(loc="upper left", fontsize=7, frameon=False)
    axes[0].set_ylabel("Q(cos), the banded cosine")
    with io.atomic_output(path, force) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    numbers = {"bands": list(TOON_BANDS),
               "levels": {str(n): [k / n for k in range(n)] for n in TOON_BANDS},
               "albedo_factor": {str(n): toon.band_albedo_factor(n) for n in TOON_BANDS},
               "mean_gap_to_cos": {str(n): round(float(np.mean(c - curves[f"{n}"])), 4) for n in TOON_BANDS}}
    caption = ("The toon plugin replaces the cosine l.n by the lower end of its band, Q(c) = floor(c N)/N, "
               f"for N = {', '.join(map(str, TOON_BANDS))}; with smooth = s each step becomes a linear ramp "
               "of width s centred on its edge. Q lies below the cosine by 1/(2N) on average "
               f"({', '.join(format(numbers['mean_gap_to_cos'][str(n)], '.3f') for n in TOON_BANDS)}), so "
               "the albedo is (N-1)/N of the diffuse one "
               f"({', '.join(format(numbers['albedo_factor'][str(n)], '.2f') for n in TOON_BANDS)}), ramps or not.")
    return Figure(path, "Toon bands against the cosine", caption, numbers)


# --- 4. frequency x model grid ----------------------------------------------

GRID_SIZE = 160
GRID_SUBDIVISION = 2
GRID_LIGHT = np.array([0.6, 0.55, 0.8])


def grid_images(size: int = GRID_SIZE) -> dict:
    """``{(frequency, model): (size, size, 3) image}`` of one phong-plugin icosphere (subdivision 2)."""
    import mitsuba as mi

    from mitsuba_shade import raster
    from mitsuba_shade.raster import Renderer
    from mitsuba_shade.raster.scene import material_from_bsdf

    bsdf = mi.load_dict({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": [0.55, 0.12, 0.08]},
                         "specular_reflectance": 0.35, "exponent": 40.0})
    material = material_from_bsdf(bsdf)
    scene = _scene(icosphere(GRID_SUBDIVISION), material, GRID_LIGHT, size)
    scene.ambient = np.full(3, 0.04)
    renderer = Renderer(scene)
    return {(f, m): renderer.render(f, m) for f in raster.FREQUENCIES for m in raster.MODELS}


def grid_figure(path: Path, force: bool = False) -> Figure:
    from mitsuba_shade import raster

    plt = plotting.pyplot("teaching figures")
    images = grid_images()
    freqs, models = raster.FREQUENCIES, raster.MODELS
    fig, axes = plt.subplots(len(models), len(freqs), figsize=(7.2, 7.4), constrained_layout=True)
    peaks = {}
    for i, model in enumerate(models):
        for j, freq in enumerate(freqs):
            ax = axes[i, j]
            image = images[(freq, model)]
            peaks[f"{freq} x {model}"] = round(float(image.max()), 4)
            ax.imshow(plotting.srgb(image), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{freq} × {model}", fontsize=10)  # every panel named: frequency × model
    fig.suptitle(f"Shading frequency (columns) x model (rows): phong plugin, icosphere subdivision {GRID_SUBDIVISION}",
                 fontsize=10)
    with io.atomic_output(path, force) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    numbers = {"peak": peaks, "frequencies": list(freqs), "models": list(models), "subdivisions": GRID_SUBDIVISION}
    caption = ("One icosphere (subdivision 2, 320 faces) with the phong plugin (kd 0.55/0.12/0.08, ks 0.35, n 40) "
               "under one directional light: columns flat, Gouraud, Phong; rows the classic formula, toon bands and "
               "the plugin's own BSDF. Brightest pixel per panel: "
               + ", ".join(f"{k} {v:.2f}" for k, v in peaks.items()) + ".")
    return Figure(path, "Shading frequency x model", caption, numbers)


# --- the set -----------------------------------------------------------------

FIGURE_MAKERS = dict(zip(FIGURE_FILES, (mach_band_figure, highlight_figure, toon_figure, grid_figure)))


def check_outputs(out_dir: Path, force: bool = False) -> list[Path]:
    """The figure paths in ``out_dir``, after refusing (InputError) a bad folder or existing files without force."""
    from mitsuba_shade import io

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"figures output folder '{out_dir}' is a file; give a folder (it is created if missing)")
    io.check_output_folder(out_dir, f"figures output folder '{out_dir}'")
    paths = [io.check_output(out_dir / name, force) for name in FIGURE_FILES]
    io.check_output(out_dir / INDEX_FILE, force, extensions=(".json",))
    return paths


def make_figures(out_dir: Path, force: bool = False, progress=None) -> list[Figure]:
    """Write the teaching figures (:data:`FIGURE_FILES`) and ``figures.json`` into ``out_dir``.

    Refuses (:class:`InputError`, before any work) a missing matplotlib, an
    output folder that is a file or not writable, and existing figures without
    ``force``. ``progress(done, total)`` is called after each figure.
    The rasterizer needs a JIT RGB variant: the current one is kept if it is
    one, else ``llvm_ad_rgb`` is set (and stays set).
    """
    plotting.pyplot("teaching figures")
    paths = check_outputs(out_dir, force)
    _ensure_variant()
    figures = []
    total = len(paths)
    if progress:
        progress(0, total)
    for done, path in enumerate(paths, 1):
        figures.append(FIGURE_MAKERS[path.name](path, force))
        if progress:
            progress(done, total)
    from mitsuba_shade import io

    index = [{**asdict(f), "path": f.path.name} for f in figures]
    with io.atomic_output(Path(out_dir) / INDEX_FILE, force) as tmp:
        Path(tmp).write_text(json.dumps(index, indent=2) + "\n")
    return figures
