r"""The direction pairs a fit compares on, their measure, and the metrics.

Directions
----------
The pairs are the cell centres of a regular grid in Rusinkiewicz's
half/difference angles ``(theta_h, theta_d, phi_d)``, the coordinates MERL's
tables use, with MERL's non-linear ``theta_h = (pi/2) u^2`` (``u`` uniform), so
cells crowd near the specular peak where the BRDF changes fastest. Each pair
carries its cell's measure in ``dwi dwo``: ``dwi dwo = 4 cos(theta_d) dw_h dw_d``,
so ``w = 4 cos theta_d sin theta_h sin theta_d * dtheta_h dtheta_d dphi_d * 2 pi``
(``2 pi`` for the azimuth ``phi_h`` of an isotropic BSDF, and ``phi_d`` runs over
``[0, pi)`` with a factor 2 for the reciprocal half). Pairs with ``theta_i`` or
``theta_o`` beyond :data:`MAX_THETA_DEG` (80 degrees) are left out, as in Ngan
et al.: grazing data are the least reliable in measurements and dominate a
cosine-free metric.

Metrics (:data:`METRICS`)
-------------------------
With ``f`` the model's BRDF, ``f'`` the target's, channel by channel,
``theta_o`` the light direction's polar angle (Mitsuba's ``eval`` returns
``f cos theta_o``) and ``w`` the solid-angle weights above:

``ngan`` (the default)
    The metric of Ngan, Durand and Matusik, *Experimental Analysis of BRDF
    Models*, EGSR 2005: ``E = sqrt( sum w (f cos theta_o - f' cos theta_o)^2 / sum w )``,
    the solid-angle weighted L2 distance of the cosine-weighted BRDF values
    (what a surface lit from ``theta_o`` sends towards ``theta_i``), directions
    beyond 80 degrees excluded. The cosine tempers the grazing values and
    keeps the specular peak from dominating the diffuse part.
``l2``
    ``E = sqrt( sum w (f - f')^2 / sum w )``: the plain BRDF values. A sharp
    highlight dominates it; useful to fit the peak of a glossy lobe.
``log``
    ``E = sqrt( sum w (log(1 + f cos theta_o) - log(1 + f' cos theta_o))^2 / sum w )``
    (after Löw et al., *BRDF models for accurate and efficient rendering of
    glossy surfaces*, 2012): compresses the dynamic range, so the tail of the
    lobe and the diffuse level count as much as the peak.

Every metric is a sum of squares, averaged over the RGB channels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import numpy as np

from mitsuba_shade.brdf.rusinkiewicz import directions_numpy as rusinkiewicz_directions
from mitsuba_shade.errors import OptionError

#: The metrics, the default first.
METRICS = ("ngan", "l2", "log")
DEFAULT_METRIC = "ngan"
#: Pairs with theta_i or theta_o above this are not used (Ngan et al. 2005).
MAX_THETA_DEG = 80.0
#: The grid of :func:`directions`: theta_h (MERL's squared mapping), theta_d, phi_d cells.
GRID = (32, 16, 16)


@dataclass
class Directions:
    """Direction pairs and their weights.

    ``wi``, ``wo`` : (n, 3) float64 unit vectors in the local frame (z = normal);
    ``weight`` : (n,) float64, the measure of each pair's cell in ``dwi dwo``.
    """

    wi: np.ndarray
    wo: np.ndarray
    weight: np.ndarray

    def __len__(self) -> int:
        return len(self.weight)


def directions(grid=GRID, max_theta_deg: float = MAX_THETA_DEG) -> Directions:
    """Cell centres of a ``(theta_h, theta_d, phi_d)`` grid, with their ``dwi dwo`` measure (module docstring).

    ``grid``: cell counts ``(n_theta_h, n_theta_d, n_phi_d)``; the default
    (32, 16, 16) keeps about 5100 pairs below 80 degrees.
    """
    n_h, n_d, n_p = (int(g) for g in grid)
    if min(n_h, n_d, n_p) < 1:
        raise OptionError("grid", f"{grid}: every count must be at least 1")
    if not (math.isfinite(max_theta_deg) and 0 < max_theta_deg <= 90):
        raise OptionError("max_theta_deg", f"{max_theta_deg}: must be in (0, 90] degrees")
    u = (np.arange(n_h) + 0.5) / n_h
    theta_h = 0.5 * np.pi * u ** 2
    d_theta_h = 0.5 * np.pi * 2 * u / n_h  # d(theta_h)/du * du
    theta_d = (np.arange(n_d) + 0.5) * (0.5 * np.pi / n_d)
    phi_d = (np.arange(n_p) + 0.5) * (np.pi / n_p)
    th, td, pd = np.meshgrid(theta_h, theta_d, phi_d, indexing="ij")
    dth = np.broadcast_to(d_theta_h[:, None, None], th.shape)
    weight = (4 * np.cos(td) * np.sin(th) * np.sin(td) * dth * (0.5 * np.pi / n_d) * (np.pi / n_p)
              * 2 * np.pi * 2)
    wi, wo = rusinkiewicz_directions(th.ravel(), td.ravel(), pd.ravel())
    cos_max = math.cos(math.radians(max_theta_deg))
    keep = (wi[:, 2] > max(cos_max, 1e-6)) & (wo[:, 2] > max(cos_max, 1e-6))
    return Directions(wi[keep], wo[keep], weight.ravel()[keep])


def metric_values(eval_values: np.ndarray, wo: np.ndarray, metric: str) -> np.ndarray:
    """The quantity ``m`` a metric compares, from ``eval`` (f cos theta_o) values (n, c) (NumPy)."""
    if metric == "ngan":
        return eval_values
    if metric == "l2":
        return eval_values / wo[:, 2:3]
    return np.log1p(np.maximum(eval_values, 0.0))


def metric_dr(value, cos_theta_o, metric: str):
    """:func:`metric_values` on Dr.Jit arrays (differentiable)."""
    if metric == "ngan":
        return value
    if metric == "l2":
        return value / cos_theta_o
    return dr.log(1.0 + dr.maximum(value, 0.0))


def check_metric(metric) -> None:
    if metric not in METRICS:
        raise OptionError("metric", f"'{metric}'; choose one of: {', '.join(METRICS)}")
