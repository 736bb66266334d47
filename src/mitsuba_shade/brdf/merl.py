r"""The MERL measured-BRDF table: half/difference angles, the index mapping, the lookup.

One module for every use of the table: the ``merl`` plugin looks values up
with it, :func:`mitsuba_shade.merl.tabulate` writes a table at the directions
:func:`sample_directions` gives, and the plugin's importance sampling uses its
theta_h cells. Works on the active variant's types (scalar and JIT).

**Rusinkiewicz angles** (Rusinkiewicz 1998). For a pair ``(wi, wo)`` in the
local frame (z = normal), the half vector is ``h = normalize(wi + wo)`` with
polar angle ``theta_h = acos(h.z)`` and azimuth ``phi_h = atan2(h.y, h.x)``.
The difference vector ``d`` is ``wi`` seen from the frame of ``h``: rotated by
``-phi_h`` about z, then by ``-theta_h`` about y,

.. math::

    d = R_y(-\theta_h)\, R_z(-\phi_h)\, \omega_i, \qquad
    \theta_d = \operatorname{acos} d_z, \qquad \phi_d = \operatorname{atan2}(d_y, d_x).

An isotropic BRDF depends on ``(theta_h, theta_d, phi_d)`` only; swapping
``wi`` and ``wo`` (reciprocity) maps ``phi_d`` to ``phi_d + pi``, so MERL
stores ``phi_d`` in ``[0, pi)`` and adds ``pi`` to a negative one.

**The table**: 90 x 90 x 180 samples, ``theta_h`` slowest and ``phi_d``
fastest, flat index ``(i * 90 + j) * 180 + k``. Continuous indices:

.. math::

    u_h = 90 \sqrt{\theta_h / (\pi/2)}, \qquad u_d = 90\, \theta_d / (\pi/2), \qquad u_\phi = 180\, \phi_d / \pi,

so sample ``(i, j, k)`` stands for ``theta_h = (i/90)^2 * 90 deg``,
``theta_d = j deg`` and ``phi_d = k deg``. The square root is MERL's
non-linear theta_h mapping: it puts the cells close together near the
specular peak (cell 1 starts at 0.011 deg, cell 89 at 88.0 deg).

**Lookup** (:func:`lookup`):

* ``nearest``: the sample at ``floor(u)`` of each index, clamped to the
  table: exactly the lookup of MERL's reference reader (``BRDFRead.cpp``);
* ``trilinear``: linear in each continuous index between the neighbouring
  samples. At the theta edges (``u_h`` or ``u_d`` above 89, i.e. theta_h
  beyond 88.0 deg or theta_d beyond 89 deg) the last sample is held; ``phi_d``
  wraps around (sample 179 neighbours sample 0, since ``phi_d + pi`` is the
  same configuration).

Negative values mean "no data" (configurations not measured, and those with
a direction below the horizon in a table written by ``tabulate``); a sample
has data when all three channels are non-negative. Nearest gives 0 there.
Trilinear averages only the corner samples with data, with their weights
renormalised, and gives 0 where none of the eight corners has data.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.brdf import cell_index
# The angles have one implementation (Dr.Jit and NumPy twins); their names stay importable here.
from mitsuba_shade.brdf.rusinkiewicz import (directions, half_diff_angles, half_diff_angles_numpy,  # noqa: F401
                                             theta_h_of)

#: Samples in theta_h, theta_d and phi_d, the order of the file.
THETA_H_RES, THETA_D_RES, PHI_D_RES = 90, 90, 180
DIMENSIONS = (THETA_H_RES, THETA_D_RES, PHI_D_RES)
SAMPLE_COUNT = THETA_H_RES * THETA_D_RES * PHI_D_RES
#: MERL's per-channel factors from stored numbers to BRDF values (red, green, blue).
SCALES = (1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0)
INTERPOLATIONS = ("trilinear", "nearest")


# ---------------------------------------------------------------------------
# angles


def sample_angles(i, j, k):
    """The angles ``(theta_h, theta_d, phi_d)`` that sample ``(i, j, k)`` of the table stands for."""
    u_h = mi.Float(i) / THETA_H_RES
    theta_h = u_h * u_h * (dr.pi / 2)
    theta_d = mi.Float(j) * (dr.pi / 2 / THETA_D_RES)
    phi_d = mi.Float(k) * (dr.pi / PHI_D_RES)
    return theta_h, theta_d, phi_d


def sample_directions():
    """``(wi, wo)`` of every sample of the table, in file order (JIT variants: arrays of width 1,458,000)."""
    n = dr.arange(mi.UInt32, SAMPLE_COUNT)
    k = n % PHI_D_RES
    j = (n // PHI_D_RES) % THETA_D_RES
    i = n // (PHI_D_RES * THETA_D_RES)
    return directions(*sample_angles(i, j, k))


def continuous_indices(theta_h, theta_d, phi_d):
    """``(u_h, u_d, u_phi)``: the continuous table indices of the angles (sample i sits at u = i)."""
    u_h = dr.safe_sqrt(theta_h * (2 / dr.pi)) * THETA_H_RES
    u_d = theta_d * (2 / dr.pi * THETA_D_RES)
    u_phi = phi_d * (PHI_D_RES / dr.pi)
    return u_h, u_d, u_phi


def theta_h_cell(theta_h):
    """The theta_h index of MERL's reference reader: ``floor(u_h)`` clamped to [0, 89] (Int32).

    0 for a NaN angle (``wo = -wi`` has no half vector): the clamp happens
    before the conversion to an integer (:func:`mitsuba_shade.brdf.cell_index`).
    """
    u_h = dr.safe_sqrt(theta_h * (2 / dr.pi)) * THETA_H_RES
    return cell_index(u_h, THETA_H_RES)


def theta_i_bin(cos_theta_i, bins: int):
    """Index of wi's polar angle among ``bins`` equal bins of [0, 90] degrees (Int32), for
    quantities of the sampler that depend on the incident angle only; 0 for a NaN cosine."""
    theta_i = dr.safe_acos(cos_theta_i)
    return cell_index(theta_i * (2 / dr.pi * bins), bins)


def theta_h_edges() -> np.ndarray:
    """Lower edges of the 90 theta_h cells and the last upper edge, ``(91,) float64`` radians:
    ``(i / 90)^2 * pi / 2``; cell ``i`` holds the theta_h whose :func:`theta_h_cell` is ``i``."""
    return (np.arange(THETA_H_RES + 1, dtype=np.float64) / THETA_H_RES) ** 2 * (math.pi / 2)


# ---------------------------------------------------------------------------
# the same mapping in NumPy float64, for statistics of a table at load time
# (a Python loop over the scalar variants' types would take seconds); the
# test suite checks that both give the same indices.


def nearest_indices_numpy(theta_h, theta_d, phi_d):
    """The ``nearest`` lookup's sample ``(i, j, k)`` (int arrays) of NumPy angles."""
    i = np.clip(np.floor(np.sqrt(np.maximum(theta_h, 0) * (2 / np.pi)) * THETA_H_RES), 0, THETA_H_RES - 1)
    j = np.clip(np.floor(theta_d * (2 / np.pi * THETA_D_RES)), 0, THETA_D_RES - 1)
    k = np.floor(phi_d * (PHI_D_RES / np.pi)) % PHI_D_RES
    return i.astype(np.int64), j.astype(np.int64), k.astype(np.int64)


# ---------------------------------------------------------------------------
# gathers that work in every variant


class Table:
    """Rows of float32 values for gathers in the active variant.

    JIT variants hold one flat ``mi.Float`` (``dr.gather``; rows of 4 are
    loaded as one packet); scalar variants keep the NumPy array and index it
    (``dr.gather`` has no scalar form).

    Parameters
    ----------
    values : (n, c) or (n,) float32, c = 1 or 4
    """

    def __init__(self, values: np.ndarray):
        values = np.ascontiguousarray(values, dtype=np.float32)
        self.channels = 1 if values.ndim == 1 else values.shape[1]
        if self.channels not in (1, 4):
            raise ValueError(f"Table rows hold 1 or 4 values, not {self.channels}")
        self.rows = values.shape[0]
        self._jit = dr.is_jit_v(mi.Float)
        self.data = mi.Float(values.ravel()) if self._jit else values.reshape(self.rows, self.channels)

    def gather(self, index, active=True):
        """Row(s) ``index`` (UInt32/Int32): a Vector4f for 4 channels, a Float for 1; 0 where inactive."""
        kind = mi.Vector4f if self.channels == 4 else mi.Float
        if self._jit:
            return dr.gather(kind, self.data, mi.UInt32(index), active)
        if not active:
            return dr.zeros(kind)
        row = self.data[int(index)]
        return mi.Vector4f(*map(float, row)) if self.channels == 4 else float(row[0])


def lookup_rows(values: np.ndarray) -> np.ndarray:
    """The rows :func:`lookup` reads, (n, 4) float32, from table values (..., 3) (negative = no data):
    R, G, B with 0 where a sample has no data, and 1 or 0 for "has data". A sample has data when all
    its channels are non-negative. The fourth value lets trilinear interpolation renormalise its
    weights without a test per corner, and makes each row one aligned packet of 16 bytes."""
    values = np.asarray(values, np.float32).reshape(-1, 3)
    has_data = np.all(values >= 0, axis=1)
    rows = np.zeros((len(values), 4), np.float32)
    rows[has_data, :3] = values[has_data]
    rows[:, 3] = has_data
    return rows


def flat_index(i, j, k):
    return (mi.UInt32(i) * THETA_D_RES + mi.UInt32(j)) * PHI_D_RES + mi.UInt32(k)


def lookup(table: Table, theta_h, theta_d, phi_d, interpolation: str, active=True):
    """The BRDF value (Color3f, no cosine) of ``table`` (rows of :func:`lookup_rows`) at the angles,
    0 where there is no data.

    ``interpolation``: ``"nearest"`` or ``"trilinear"`` (see the module
    docstring for the edges and the samples without data).
    """
    u_h, u_d, u_phi = continuous_indices(theta_h, theta_d, phi_d)
    # Inactive lanes, and any lane without a half vector, may hold NaN or infinite angles: park
    # them on sample 0. The indices are clamped before they become integers (cell_index): a NaN
    # converted to an integer is undefined (an out-of-bounds gather in LLVM, a ValueError in scalar).
    u_h, u_d, u_phi = (dr.select(active & dr.isfinite(u), u, 0.0) for u in (u_h, u_d, u_phi))
    f_h, f_d, f_phi = dr.floor(u_h), dr.floor(u_d), dr.floor(u_phi)
    i0 = cell_index(u_h, THETA_H_RES)
    j0 = cell_index(u_d, THETA_D_RES)
    k0 = cell_index(u_phi, PHI_D_RES + 1) % PHI_D_RES  # phi_d = pi (u_phi = 180) is sample 0 again
    if interpolation == "nearest":
        row = table.gather(flat_index(i0, j0, k0), active)
        return mi.Color3f(row.x, row.y, row.z)  # 0 where there is no data
    if interpolation != "trilinear":
        raise ValueError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, not '{interpolation}'")
    i1 = dr.minimum(i0 + 1, THETA_H_RES - 1)
    j1 = dr.minimum(j0 + 1, THETA_D_RES - 1)
    k1 = (k0 + 1) % PHI_D_RES
    t_h, t_d, t_phi = u_h - f_h, u_d - f_d, u_phi - f_phi
    total = dr.zeros(mi.Vector4f)  # sum of w * (R, G, B, has data)
    for i, w_h in ((i0, 1 - t_h), (i1, t_h)):
        for j, w_d in ((j0, 1 - t_d), (j1, t_d)):
            w_hd = w_h * w_d
            for k, w_phi in ((k0, 1 - t_phi), (k1, t_phi)):
                total = dr.fma(table.gather(flat_index(i, j, k), active), w_hd * w_phi, total)
    weight = total.w
    has_any = weight > 0
    scale = dr.select(has_any, dr.rcp(dr.select(has_any, weight, 1.0)), 0.0)
    return mi.Color3f(total.x, total.y, total.z) * scale
