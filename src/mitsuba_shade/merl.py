"""MERL ``.binary`` measured-BRDF files: reading and checking them, and writing any BSDF into one.

The format (Matusik, Pfister, Brand and McMillan 2003, the MERL BRDF
database of 100 materials): three little-endian int32 dimensions
``90 90 180`` (theta_h, theta_d, phi_d), then ``90 * 90 * 180 = 1,458,000``
float64 values of the red plane, then the green and the blue plane, each in
the order of :mod:`mitsuba_shade.brdf.merl` (theta_h slowest, phi_d fastest).
A stored number times the channel's scale, 1/1500, 1.15/1500 or 1.66/1500, is
the BRDF value ``f`` (no cosine); a negative number means "no data". A full
file is 12 + 35,000,000 bytes. The angles, the index mapping and the lookup
are in :mod:`mitsuba_shade.brdf.merl`; this module is the file side:

* :func:`read` checks a file and returns a :class:`MERLTable`; every defect
  (wrong size, wrong dimensions, truncated, NaN or Inf entries, no data at
  all) is a :class:`MERLFileError` naming the file and the defect;
* :func:`write` stores a table of BRDF values, :func:`tabulate` evaluates any
  Mitsuba BSDF (plugin or built-in) at every sample and stores that.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import io, measure
from mitsuba_shade.brdf import merl as merl_math
from mitsuba_shade.errors import InputError, MERLFileError  # noqa: F401 (importable from here)

HEADER_BYTES = 12
FILE_BYTES = HEADER_BYTES + 3 * merl_math.SAMPLE_COUNT * 8
SUFFIX = ".binary"
#: theta_d below which the specular profile of the sampling distribution is averaged (degrees):
#: there wo is close to the mirror direction of wi about h, as in the lobe's core.
PROFILE_THETA_D_MAX_DEG = 30
#: phi_d range of that profile (degrees): around 90, both directions are above the surface for every theta_h.
PROFILE_PHI_D_DEG = (60, 120)
#: Bounds of the probability of sampling the data's half-vector lobe (the rest is cosine sampling),
#: kept away from 0 and 1 so that each strategy covers what the other misses.
LOBE_PROBABILITY_RANGE = (0.02, 0.95)


@dataclass
class MERLTable:
    """A checked MERL table.

    Attributes
    ----------
    path : the file it was read from (``None`` if made in memory)
    values : (90, 90, 180, 3) float32, BRDF values ``f`` (scales applied), negative = no data
    """

    path: Path | None
    values: np.ndarray

    @property
    def has_data(self) -> np.ndarray:
        """(90, 90, 180, 3) bool: where the table holds a measured value."""
        return self.values >= 0

    def data_fraction(self) -> float:
        """Share of the samples with data in every channel."""
        return float(np.all(self.has_data, axis=-1).mean())


def _fail(path, defect: str):
    raise MERLFileError(f"MERL file '{path}': {defect}")


def read(path) -> MERLTable:
    """Read and check a MERL ``.binary`` file.

    Raises :class:`MERLFileError` (an ``InputError``) for a missing or
    unreadable file, a file too short for its header, dimensions other than
    90 x 90 x 180, a file shorter (truncated) or longer (wrong size) than its
    header says, NaN or Inf entries, entries beyond float32's range, and a
    table without a single non-negative value (in all channels, or in one).
    """
    path = Path(path)
    if not path.is_file():
        _fail(path, "is not a file" if path.exists() else "does not exist")
    try:  # the size and the header first: a huge file that is not a table is refused unread
        with open(path, "rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            header = stream.read(HEADER_BYTES)
            body = stream.read(FILE_BYTES - HEADER_BYTES) if size == FILE_BYTES else b""
    except OSError as exc:
        _fail(path, f"cannot be read ({exc.strerror or exc})")
    if len(header) < HEADER_BYTES:
        _fail(path, f"wrong size: {size} bytes, too short for the {HEADER_BYTES}-byte header of three int32 "
                    f"dimensions (a MERL file is {FILE_BYTES:,} bytes)")
    dims = tuple(int(d) for d in np.frombuffer(header, dtype="<i4", count=3))
    if dims != merl_math.DIMENSIONS:
        _fail(path, f"wrong dimensions {dims[0]} x {dims[1]} x {dims[2]} in the header; "
                    f"a MERL table is {' x '.join(map(str, merl_math.DIMENSIONS))} (theta_h, theta_d, phi_d)")
    if size < FILE_BYTES:
        _fail(path, f"truncated: {size:,} bytes, but its 90 x 90 x 180 header needs {FILE_BYTES:,} "
                    f"({HEADER_BYTES} + 3 planes of {merl_math.SAMPLE_COUNT:,} float64)")
    if size > FILE_BYTES:
        _fail(path, f"wrong size: {size:,} bytes, {size - FILE_BYTES:,} more than the {FILE_BYTES:,} of a "
                    "90 x 90 x 180 MERL table (trailing data, or not a MERL file)")
    if len(body) != FILE_BYTES - HEADER_BYTES:
        _fail(path, f"changed while being read: {HEADER_BYTES + len(body):,} of its {FILE_BYTES:,} bytes read")
    planes = np.frombuffer(body, dtype="<f8").reshape(3, merl_math.SAMPLE_COUNT)
    finite = np.isfinite(planes)
    if not finite.all():
        bad = np.argwhere(~finite)
        channel, index = bad[0]
        i, j, k = np.unravel_index(index, merl_math.DIMENSIONS)
        _fail(path, f"{len(bad):,} NaN or Inf entries, the first in the {'RGB'[channel]} plane at "
                    f"theta_h index {i}, theta_d index {j}, phi_d index {k}; a MERL table holds finite numbers "
                    "(negative for no data)")
    has_data = planes >= 0
    if not has_data.any():
        _fail(path, "all entries are negative: the table holds no data")
    for channel in range(3):
        if not has_data[channel].any():
            _fail(path, f"all entries of the {'RGB'[channel]} plane are negative: that channel holds no data")
    scales = np.asarray(merl_math.SCALES)[:, None]
    scaled = np.where(has_data, planes * scales, -1.0)
    too_large = scaled > np.finfo(np.float32).max
    if too_large.any():
        count = int(too_large.sum())
        _fail(path, f"{count:,} entr{'y' if count == 1 else 'ies'} too large for the renderer's float32 "
                    f"(above {np.finfo(np.float32).max:.3g} after the channel scale)")
    values = scaled.astype(np.float32)
    return MERLTable(path, np.ascontiguousarray(values.T).reshape(*merl_math.DIMENSIONS, 3))


def write(path, values, *, force: bool = False) -> Path:
    """Store BRDF values as a MERL file (atomically; an existing file only with ``force``).

    Parameters
    ----------
    values : (90, 90, 180, 3) or (1458000, 3) array of BRDF values ``f``
        (no cosine), negative where there is no data; divided by the channel
        scales on the way out, negative values stored as -1.
    """
    values = np.asarray(values, dtype=np.float64).reshape(merl_math.SAMPLE_COUNT, 3)
    if not np.isfinite(values).all():
        raise ValueError("MERL values must be finite (negative for no data)")
    path = io.check_output(path, force, extensions=(SUFFIX,))
    planes = np.where(values >= 0, values / np.asarray(merl_math.SCALES), -1.0).T
    with io.atomic_output(path, force) as tmp:
        with open(tmp, "wb") as out:
            out.write(np.asarray(merl_math.DIMENSIONS, dtype="<i4").tobytes())
            out.write(np.ascontiguousarray(planes, dtype="<f8").tobytes())
    return path


def tabulate(bsdf, path, *, force: bool = False) -> Path:
    """Evaluate ``bsdf`` at every sample of a MERL table and write the table to ``path``.

    ``bsdf``: a loaded Mitsuba BSDF (a plugin or a built-in) of an RGB JIT
    variant (``llvm_ad_rgb``, ``cuda_ad_rgb``): the 1,458,000 samples are one
    vectorised evaluation (well under a second on the LLVM backend). Each
    sample stores ``f = eval / cos(theta_o)`` at the directions of
    :func:`mitsuba_shade.brdf.merl.sample_directions` (``phi_h = 0``: an
    anisotropic BSDF is tabulated along that azimuth); samples with ``wi`` or
    ``wo`` below the surface store "no data". Delta lobes (e.g. ``plastic``'s
    coating) evaluate to 0 and are not tabulated; a BSDF that is 0 at every
    sample (delta-only, black, or a built-in given e.g. ``alpha=nan``, which
    Mitsuba accepts) is refused. The output is checked before
    any work (the ``.binary`` suffix, an existing file without ``force``, a
    writable folder) and written atomically.

    Returns the path written.
    """
    path = io.check_output(path, force, extensions=(SUFFIX,))
    variant = mi.variant()
    if not (dr.is_jit_v(mi.Float) and mi.is_rgb and not mi.is_polarized):
        raise InputError(f"tabulating into a MERL file needs an RGB JIT variant (llvm_ad_rgb or cuda_ad_rgb), "
                         f"not '{variant}'")
    if not isinstance(bsdf, mi.BSDF):
        raise InputError(f"tabulate needs a loaded mi.BSDF, got {type(bsdf).__name__}")
    wi, wo = merl_math.sample_directions()
    si = dr.zeros(mi.SurfaceInteraction3f, merl_math.SAMPLE_COUNT)
    si.wi = wi
    si.uv = mi.Point2f(0.5, 0.5)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    value = bsdf.eval(mi.BSDFContext(), si, wo)
    above = (wi.z > 0) & (wo.z > 0)
    f = dr.select(above, value / dr.select(above, wo.z, 1.0), -1.0)
    f = np.array(f, dtype=np.float64).T  # (n, 3)
    lit = np.array(above, dtype=bool)
    bad = ~np.isfinite(f[lit])
    if bad.any():
        raise InputError(f"BSDF {bsdf.class_name()} evaluates to NaN or Inf at {int(bad.any(axis=1).sum()):,} of "
                         f"the {int(lit.sum()):,} tabulated direction pairs; nothing was written")
    if (f[lit] < 0).any():
        raise InputError(f"BSDF {bsdf.class_name()} evaluates to negative values at "
                         f"{int((f[lit] < 0).any(axis=1).sum()):,} direction pairs; nothing was written")
    if not (f[lit] > 0).any():
        # A table of zeros reads back as a black material; it comes from a delta-only BSDF (conductor,
        # dielectric) or from parameters the built-in takes without complaint (roughconductor alpha=nan).
        raise InputError(f"BSDF {bsdf.class_name()} evaluates to 0 at every one of the {int(lit.sum()):,} tabulated "
                         "direction pairs (a delta-only or black BSDF, or parameters out of range); nothing was written")
    return write(path, f, force=force)


def info(table: MERLTable) -> dict:
    """A summary of a table: data fraction, per-channel min / max / mean of ``f`` where there is data,
    and the directional albedo at normal incidence (:func:`normal_incidence_albedo`), a quick
    plausibility number (<= 1 for an energy-conserving material, to the quadrature's accuracy: ~1-2% for
    broad lobes such as phong n 30 or roughconductor alpha 0.4, up to ~10% for sharp ones, whose peak
    its 64 x 128 midpoint rule does not resolve: roughconductor alpha 0.1 and 0.2 give 1.09 and 1.05)."""
    values = table.values
    has = values >= 0
    channels = {}
    for c, name in enumerate("RGB"):
        v = values[..., c][has[..., c]]
        channels[name] = {"min": float(v.min()), "max": float(v.max()), "mean": float(v.mean())}
    return {"file": str(table.path) if table.path else None, "dimensions": list(merl_math.DIMENSIONS),
            "data_fraction": table.data_fraction(), "channels": channels,
            "albedo_normal_incidence": normal_incidence_albedo(table).tolist()}


def normal_incidence_albedo(table: MERLTable) -> np.ndarray:
    """``integral f cos dwo`` (3,) at ``wi`` = normal, by :func:`directional_albedo`."""
    return directional_albedo(table.values, 0.0)


#: Quadrature nodes of :func:`directional_albedo` (cos(theta_o) x phi_o).
ALBEDO_QUADRATURE = (64, 128)


def directional_albedo(values, theta_i: float, quadrature=ALBEDO_QUADRATURE) -> np.ndarray:
    """``integral f cos dwo`` over the upper hemisphere at incident polar angle ``theta_i`` (radians).

    ``values``: (90, 90, 180, c) table (no data counts as 0), looked up as the
    ``nearest`` interpolation does, integrated by :func:`mitsuba_shade.measure.albedo`'s quadrature
    (``quadrature`` nodes in ``cos(theta_o)`` x ``phi_o``; its error is stated there). Returns (c,) float64.
    """
    def fcos(wi, wo):
        f = values[merl_math.nearest_indices_numpy(*merl_math.half_diff_angles_numpy(wi, wo))]
        return np.where(f >= 0, f, 0.0) * wo[:, 2:3]

    return measure.albedo(fcos, theta_i, "quadrature", nodes=quadrature).value


# ---------------------------------------------------------------------------
# the sampling distribution of the plugin


@dataclass
class SamplingProfile:
    """What the ``merl`` plugin's importance sampling is built from (see :func:`sampling_profile`).

    Attributes
    ----------
    cell_probability : (90,) float64, probability of each theta_h cell of the half-vector lobe (sums to 1, or all 0)
    cell_density : (90,) float64, that probability per steradian of half-vector directions in the cell
    one_minus_cos_edges : (91,) float64, ``1 - cos`` of the cells' theta_h edges
    lobe_probability : (LOBE_THETA_I_BINS,) float64, probability of sampling the half-vector lobe
        (else cosine sampling) for wi in each bin of theta_i (:func:`mitsuba_shade.brdf.merl.theta_i_bin`)
    """

    cell_probability: np.ndarray
    cell_density: np.ndarray
    one_minus_cos_edges: np.ndarray
    lobe_probability: np.ndarray

    @property
    def has_lobe(self) -> bool:
        return bool(np.any(self.lobe_probability > 0))


#: Bins of the incident angle over which the lobe probability is tabulated.
LOBE_THETA_I_BINS = 16
#: Excess of the profile below this fraction of its peak counts as none (float noise of a flat table).
EXCESS_THRESHOLD = 1e-3


def sampling_profile(table: MERLTable) -> SamplingProfile:
    """A half-vector distribution over the theta_h cells and the lobe probabilities, from the data.

    The profile ``g(theta_h)`` is the mean luminance (mean of R, G, B) of the
    samples with data at theta_d < 30 degrees and phi_d in [60, 120] degrees,
    per theta_h cell; its minimum over the cells stands for a diffuse floor
    (sampled by the cosine strategy), the excess above it for the lobe
    (none where below 1e-3 of the profile's peak). Half vectors are drawn with
    a density per steradian proportional to ``excess * cos(theta_h)`` (the
    cosine of wo is about that of h in the lobe's core), constant within a cell.

    The lobe's probability depends on the incident angle, in 16 bins of
    theta_i: with ``E(theta_i)`` the table's directional albedo (luminance,
    :func:`directional_albedo` at the bin's centre) and ``E_floor = pi floor``,
    it is ``(E - E_floor) / E`` clamped to [0.02, 0.95], so the lobe gets the
    share of the samples that its energy has, and each strategy keeps some;
    it is 0 everywhere (pure cosine sampling) when the profile has no excess.
    """
    values = table.values
    d_max = int(PROFILE_THETA_D_MAX_DEG * merl_math.THETA_D_RES / 90)
    block = values[:, :d_max, PROFILE_PHI_D_DEG[0]:PROFILE_PHI_D_DEG[1] + 1, :]
    valid = np.all(block >= 0, axis=-1)
    luminance = np.where(valid, block.mean(axis=-1), 0.0)
    counts = valid.sum(axis=(1, 2))
    profile = np.where(counts > 0, luminance.sum(axis=(1, 2)) / np.maximum(counts, 1), np.nan)
    edges = merl_math.theta_h_edges()
    # 1 - cos(theta) = 2 sin^2(theta / 2): exact also for the tiny first cells.
    one_minus_cos = 2 * np.sin(edges / 2) ** 2
    solid_angle = 2 * math.pi * np.diff(one_minus_cos)
    no_lobe = SamplingProfile(np.zeros(merl_math.THETA_H_RES), np.zeros(merl_math.THETA_H_RES), one_minus_cos,
                              np.zeros(LOBE_THETA_I_BINS))
    if not np.isfinite(profile).any():
        return no_lobe
    floor = float(np.nanmin(profile))
    excess = np.where(np.isfinite(profile), np.maximum(profile - floor, 0.0), 0.0)
    excess[excess < EXCESS_THRESHOLD * float(np.nanmax(profile))] = 0.0
    mid_cos = np.cos(0.5 * (edges[:-1] + edges[1:]))
    weight = excess * mid_cos * solid_angle
    total = float(weight.sum())
    if total <= 0 or not math.isfinite(total):
        return no_lobe
    probability = weight / total
    luminance_table = np.where(np.all(values >= 0, axis=-1), values.mean(axis=-1), -1.0)[..., None]
    centres = (np.arange(LOBE_THETA_I_BINS) + 0.5) * (math.pi / 2 / LOBE_THETA_I_BINS)
    albedo = np.array([directional_albedo(luminance_table, t)[0] for t in centres])
    floor_energy = math.pi * max(floor, 0.0)
    lobe_share = np.where(albedo > 0, np.maximum(albedo - floor_energy, 0.0) / np.maximum(albedo, 1e-30), 0.0)
    p_lobe = np.clip(lobe_share, *LOBE_PROBABILITY_RANGE)
    return SamplingProfile(probability, probability / solid_angle, one_minus_cos, p_lobe)
