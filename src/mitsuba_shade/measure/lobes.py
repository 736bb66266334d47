"""The numbers behind the ``lobes`` views (no plotting): in-plane curves, the 3D lobe, the slice, the
albedo curve, the rasterized sphere and the relative L2 metric.

:func:`compute_views` gathers them for :mod:`mitsuba_shade.compare.lobes`,
which draws and writes them; the viewer (:mod:`mitsuba_shade.view`) calls the
same functions, so the page and the figures show the same numbers. Angles are
in degrees here (``theta_i_deg``), as on the command line. See
:mod:`mitsuba_shade.compare.lobes` for what each view shows.
"""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np

from mitsuba_shade import raster
from mitsuba_shade import environment as env
from mitsuba_shade.brdf.rusinkiewicz import directions_numpy
from mitsuba_shade.errors import InputError
from mitsuba_shade.measure.albedo import albedo
from mitsuba_shade.measure.quadrature import QUADRATURE_MU, QUADRATURE_PHI, direction, fcos, hemisphere_quadrature
from mitsuba_shade.measure.quadrature import incident as _incident

__all__ = ["VIEWS", "albedo_curve", "compute_views", "describe", "lobe3d_angle", "lobe_curves", "lobe_surface",
           "format_metric", "hemisphere_quadrature", "relative_l2", "rusinkiewicz_directions", "slice_image",
           "sphere_image", "undefined_metrics"]

VIEWS = ("polar", "3d", "slice", "albedo", "sphere")
#: Resolution of the slice image (theta_h x theta_d), of the 3D lobe (theta_o x phi_o) and of the sphere.
SLICE_RES, LOBE3D_RES, SPHERE_RES = 90, (31, 73), 96
#: Nodes (cos theta_o x phi_o) of the albedo view's quadrature, and its incident angles (degrees).
ALBEDO_NODES = (64, 128)
ALBEDO_THETAS = tuple(np.linspace(0.0, 88.0, 23))


#: Mitsuba's C++ class names of built-in BSDFs whose XML ``type`` differs from the lower-cased class name
#: (``class_name()`` of ``{"type": "diffuse"}`` is ``SmoothDiffuse``).
XML_NAMES = {"SmoothDiffuse": "diffuse", "SmoothConductor": "conductor", "SmoothPlastic": "plastic",
             "SmoothDielectric": "dielectric", "TwoSidedBRDF": "twosided", "PolarizedPlastic": "pplastic"}


def describe(bsdf) -> str:
    """A short label naming a loaded BSDF's type and its scalar parameters, e.g. ``roughconductor(alpha=0.2)``.

    Choices of the plugins (lobe, distribution, shadowing, material) come from
    their attributes; numbers from ``mi.traverse`` (single values and colours;
    long spectra such as a conductor's eta and k are left out).
    """
    name = type(bsdf).__name__
    if name == "BSDF":  # a built-in: its C++ class name, shown as the XML type users write
        name = bsdf.class_name()
        name = XML_NAMES.get(name, name)
    name = name.removesuffix("BSDF").lower()
    parts = []
    for attribute in ("m_lobe", "m_distribution", "m_shadowing", "m_material", "m_bands", "m_smooth"):
        value = getattr(bsdf, attribute, None)
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            parts.append(f"{attribute[2:]}={value:.3g}" if isinstance(value, float) else f"{attribute[2:]}={value}")
    params = mi.traverse(bsdf)
    for key in params.keys():
        if key.split(".")[0] in ("eta", "k"):
            continue
        try:  # numbers and colours; a texture's transform (to_uv) or a bitmap's data are no label
            value = np.asarray(params[key], dtype=np.float64).ravel()
        except (TypeError, ValueError):
            continue
        short = key.removesuffix(".value")
        if value.size == 1:
            parts.append(f"{short}={value[0]:.3g}")
        elif value.size == 3:
            parts.append(f"{short}=({', '.join(f'{v:.2g}' for v in value)})")
    return f"{name}({', '.join(parts)})" if parts else name


# ---------------------------------------------------------------------------


def _eval(bsdf, wi, wo) -> np.ndarray:
    """Channel-averaged ``f cos(theta_o)`` (n,) float64 for directions ``wo`` (n, 3); one ``wi`` (3,) is broadcast."""
    return fcos(bsdf, wi, wo).mean(axis=1)


def lobe_curves(bsdfs: dict, theta_i_deg, samples: int = 721, phi_i_deg: float = 0.0):
    """In-plane ``f cos`` of each BSDF.

    Parameters
    ----------
    bsdfs : {label: loaded BSDF}
    theta_i_deg : sequence of incident polar angles in degrees, each in [0, 90)
    samples : int, number of outgoing angles in [-90, 90] degrees
    phi_i_deg : azimuth of ``wi`` and of the plane of incidence (0: the x-z plane); it matters
        only for anisotropic BSDFs

    Returns
    -------
    theta_o_deg : (samples,) float64
    curves : {label: (len(theta_i_deg), samples) float64}, channel-averaged
    """
    theta_o = np.linspace(-90.0, 90.0, samples)
    # Positive theta_o lies on the mirror side (azimuth pi from wi at azimuth 0).
    phi = np.radians(phi_i_deg)
    wo = direction(np.radians(np.abs(theta_o)), np.where(theta_o >= 0, np.pi + phi, phi))
    incident = [_incident(t, phi_i_deg) for t in theta_i_deg]
    return theta_o, {label: np.array([_eval(bsdf, wi, wo) for wi in incident]) for label, bsdf in bsdfs.items()}


def relative_l2(bsdf, reference, theta_i_deg, n_mu: int = QUADRATURE_MU, n_phi: int = QUADRATURE_PHI,
                phi_i_deg: float = 0.0) -> dict:
    """Cosine-weighted relative L2 difference of ``bsdf`` from ``reference`` at each incident angle.

    ``e(theta_i) = sqrt( integral (f - f_ref)^2 cos(theta_o) dwo / integral f_ref^2 cos(theta_o) dwo )``
    over the upper hemisphere of ``wo``, ``f`` the channel-averaged BSDF value
    (``eval / cos(theta_o)``) at ``wi = (sin theta_i, 0, cos theta_i)``. It is 0
    for identical BSDFs, and ``|c - 1|`` for ``f = c f_ref``; 1 means a
    difference as large as the reference itself. Integrated with
    :func:`hemisphere_quadrature` (128 x 256 nodes), not sampled, so it is
    deterministic. Accuracy, measured by doubling both node counts: for the
    demo's smooth lobes (Blinn and mirror phong n = 30, roughplastic alpha =
    0.25, GGX alpha = 0.2 with Smith or V-cavity shadowing) it changes by less
    than 1e-3 relative; for toon's hard band edges (a discontinuous
    integrand) by up to 5% at theta_i = 80 degrees, 0.7% below; a much sharper
    lobe (alpha < 0.05, n > 1000) needs more nodes. Values below ~1e-6 are
    float32 noise of ``eval`` (identical BSDFs give ~2e-7).

    Returns ``{theta_i_deg: e}`` (floats). ``e`` is undefined, and returned as
    ``nan``, where the reference is 0 at every node (a lobe too sharp for the
    quadrature, ``roughconductor`` with ``alpha = 1e-4``) or either integral is
    not finite; :func:`undefined_metrics` lists those, the JSON says ``null``.
    """
    wo, mu, weight = hemisphere_quadrature(n_mu, n_phi)
    out = {}
    with np.errstate(over="ignore", invalid="ignore"):
        for theta in theta_i_deg:
            wi = _incident(theta, phi_i_deg)
            f = _eval(bsdf, wi, wo) / mu
            f_ref = _eval(reference, wi, wo) / mu
            numerator = np.sum((f - f_ref) ** 2 * mu * weight)
            denominator = np.sum(f_ref ** 2 * mu * weight)
            defined = np.isfinite(numerator) and np.isfinite(denominator) and denominator > 0
            out[float(theta)] = float(np.sqrt(numerator / denominator)) if defined else math.nan
    return out


def undefined_metrics(metrics: dict) -> dict:
    """``{pair: [theta_i_deg, ...]}`` of the metrics (as :func:`compute_views` gives them) that are undefined."""
    out = {pair: [t for t, v in values.items() if not math.isfinite(v)] for pair, values in metrics.items()}
    return {pair: thetas for pair, thetas in out.items() if thetas}


def format_metric(value) -> str:
    """A relative L2 for print: ``0.1234``, or ``undefined`` where it has no value (see :func:`relative_l2`)."""
    return f"{value:.4g}" if value is not None and math.isfinite(value) else "undefined"


def albedo_curve(bsdf, theta_i_deg, n_mu: int = ALBEDO_NODES[0], n_phi: int = ALBEDO_NODES[1],
                 phi_i_deg: float = 0.0) -> np.ndarray:
    """Channel-averaged directional albedo at each incident angle (degrees): :func:`mitsuba_shade.measure.albedo`
    by quadrature (``n_mu`` x ``n_phi`` nodes; its error is stated there). Returns (k,) float64."""
    for t in theta_i_deg:
        _incident(t, phi_i_deg)
    thetas = np.radians(np.asarray(theta_i_deg, dtype=np.float64)).reshape(-1)
    value, _ = albedo(bsdf, thetas, "quadrature", nodes=(n_mu, n_phi), phi_i=math.radians(phi_i_deg))
    return value.mean(axis=1)


#: ``(wi, wo)`` of half/difference angles: :func:`mitsuba_shade.brdf.rusinkiewicz.directions_numpy`.
rusinkiewicz_directions = directions_numpy


def slice_image(bsdf, res: int = SLICE_RES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f`` over ``theta_h`` x ``theta_d`` in [0, 90] degrees at ``phi_d = 90`` degrees.

    Returns ``(theta_h_deg (res,), theta_d_deg (res,), f (res_d, res_h))``:
    row ``j`` is ``theta_d[j]``, column ``i`` is ``theta_h[i]`` (cell centres);
    NaN where ``wi`` or ``wo`` is below the surface (no cell at ``phi_d = 90`` degrees).
    """
    centres = (np.arange(res) + 0.5) * (90.0 / res)
    th, td = np.meshgrid(np.radians(centres), np.radians(centres), indexing="xy")  # rows: theta_d
    wi, wo = directions_numpy(th, td)
    wi, wo = wi.reshape(-1, 3), wo.reshape(-1, 3)
    above = (wi[:, 2] > 1e-6) & (wo[:, 2] > 1e-6)
    f = np.full(len(wi), np.nan)
    if above.any():
        f[above] = _eval(bsdf, wi[above], wo[above]) / wo[above, 2]
    return centres, centres.copy(), f.reshape(res, res)


def lobe_surface(bsdf, theta_i_deg: float, res=LOBE3D_RES, phi_i_deg: float = 0.0):
    """``f cos`` over the hemisphere of ``wo`` at one incident angle (azimuth ``phi_i_deg`` of ``wi``).

    Returns ``(theta_o_deg (m,), phi_o_deg (k,), fcos (m, k))``, ``phi_o`` from
    0 to 360 degrees in the surface's own frame (0: the x axis, the side of ``wi``
    when ``phi_i_deg`` is 0), so the lobe turns with ``wi``.
    """
    theta_o = np.linspace(0.0, 90.0, res[0])
    phi_o = np.linspace(0.0, 360.0, res[1])
    t, p = np.meshgrid(np.radians(theta_o), np.radians(phi_o), indexing="ij")
    wo = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    return theta_o, phi_o, _eval(bsdf, _incident(theta_i_deg, phi_i_deg), wo).reshape(t.shape)


#: The sphere view's light: it travels along this direction (it comes from the upper right, in front), irradiance pi
#: so that a white Lambertian surface facing it shows radiance 1.
SPHERE_LIGHT_DIRECTION = (-1.0, -1.0, -1.5)
SPHERE_LIGHT_IRRADIANCE = math.pi
SPHERE_BACKGROUND = 0.02


def sphere_image(bsdf, res: int = SPHERE_RES, environment: str = "studio") -> np.ndarray:
    """A unit icosphere (trimesh, 4 subdivisions) rendered by the rasterizer's ``bsdf`` model, Phong frequency.

    One directional light (:data:`SPHERE_LIGHT_DIRECTION`, irradiance
    :data:`SPHERE_LIGHT_IRRADIANCE`), camera on +z, plus the light of ``environment``
    (``studio``, ``sunsky`` or ``none``: :class:`mitsuba_shade.environment.SphereEnvironment`, Mitsuba's
    ``direct`` integrator on the same sphere: a metal reflects something besides the one light).
    Returns the linear RGB image (res, res, 3) float32.
    """
    env.sphere_emitters(environment)  # an unknown name is refused before any work
    import trimesh  # start-up: trimesh pulls in SciPy (~0.6 s), and fit imports this module (raster's fitted phong)

    mesh = raster.mesh_from_trimesh(trimesh.creation.icosphere(subdivisions=4), "sphere", use_normals=True)
    camera = raster.Camera.look_at([0, 0, 4.0], [0, 0, 0], [0, 1, 0], 40.0, res, res)
    light = raster.Light("directional", SPHERE_LIGHT_DIRECTION, SPHERE_LIGHT_IRRADIANCE)
    # A dark grey background: the unlit side of the sphere stays black and its outline visible.
    scene = raster.RasterScene([mesh], [raster.Material(bsdf=bsdf)], [light], camera,
                               background=np.full(3, SPHERE_BACKGROUND))
    image = np.asarray(raster.Renderer(scene).render("phong", "bsdf"), dtype=np.float32)
    if environment != "none":
        image = image + env.SphereEnvironment(bsdf, environment, res, 4.0, 40.0).render()
    return image


def compute_views(bsdfs: dict, views=VIEWS, theta_i_deg=(0, 30, 60, 80), sphere_environment: str = "studio") -> dict:
    """The numbers behind every view (see the module docstring), and the metrics with two or more BSDFs.

    Returns a dict with one entry per view and ``"metrics"``:
    ``polar``: ``{"theta_o_deg", "curves": {label: (n_theta_i, m)}}``;
    ``3d``: ``{"theta_i_deg", "theta_o_deg", "phi_o_deg", "surfaces": {label: (m, k)}}``;
    ``slice``: ``{"theta_h_deg", "theta_d_deg", "images": {label: (res_d, res_h)}}``;
    ``albedo``: ``{"theta_i_deg", "curves": {label: (n,)}}``;
    ``sphere``: ``{"images": {label: (res, res, 3)}}``;
    ``metrics``: ``{"label vs reference": {theta_i: relative L2}}``.
    """
    unknown = [v for v in views if v not in VIEWS]
    if unknown:
        raise InputError(f"unknown view {', '.join(map(repr, unknown))}; choose from {', '.join(VIEWS)}")
    if not bsdfs:
        raise InputError("give at least one BSDF")
    theta_i_deg = [float(t) for t in theta_i_deg]
    for t in theta_i_deg:
        _incident(t)
    data = {}
    if "polar" in views:
        theta_o, curves = lobe_curves(bsdfs, theta_i_deg)
        data["polar"] = {"theta_i_deg": theta_i_deg, "theta_o_deg": theta_o, "curves": curves}
    if "3d" in views:
        theta_3d = lobe3d_angle(theta_i_deg)
        surfaces = {}
        for label, bsdf in bsdfs.items():
            theta_o, phi_o, surfaces[label] = lobe_surface(bsdf, theta_3d)
        data["3d"] = {"theta_i_deg": theta_3d, "theta_o_deg": theta_o, "phi_o_deg": phi_o, "surfaces": surfaces}
    if "slice" in views:
        images = {}
        for label, bsdf in bsdfs.items():
            theta_h, theta_d, images[label] = slice_image(bsdf)
        data["slice"] = {"theta_h_deg": theta_h, "theta_d_deg": theta_d, "images": images}
    if "albedo" in views:
        angles = np.array(ALBEDO_THETAS)
        data["albedo"] = {"theta_i_deg": angles, "curves": {k: albedo_curve(b, angles) for k, b in bsdfs.items()}}
    if "sphere" in views:
        data["sphere"] = {"environment": sphere_environment,
                          "images": {label: sphere_image(bsdf, environment=sphere_environment)
                                     for label, bsdf in bsdfs.items()}}
    labels = list(bsdfs)
    data["metrics"] = {f"{label} vs {labels[0]}": relative_l2(bsdfs[label], bsdfs[labels[0]], theta_i_deg)
                       for label in labels[1:]}
    return data


def lobe3d_angle(theta_i_deg) -> float:
    """The incident angle of the 3D view: the requested one nearest 45 degrees (lobes lean visibly there)."""
    return float(min(theta_i_deg, key=lambda t: abs(t - 45)))


