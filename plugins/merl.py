r"""
.. _bsdf-merl:

MERL measured BRDF (:monosp:`merl`)
-----------------------------------

.. pluginparameters::

 * - filename
   - |string|
   - A MERL ``.binary`` file (90 x 90 x 180 float64 samples per RGB channel,
     as in the MERL BRDF database), or one written by
     ``mitsuba_shade.merl.tabulate`` / ``mitsuba-shade merl tabulate``. A
     relative path is resolved as Mitsuba resolves scene files. (Required)

 * - interpolation
   - |string|
   - ``trilinear``: linear in the three continuous table indices between
     neighbouring samples; ``nearest``: the sample MERL's reference reader
     looks up (the floor of each index). (Default: ``trilinear``)

Renders a measured isotropic BRDF stored in the format of the MERL database
(Matusik et al. 2003). A pair of directions is mapped to Rusinkiewicz's
half/difference angles (theta_h, theta_d, phi_d), and the table is looked up
at the continuous indices

.. math::

    u_h = 90 \sqrt{\theta_h / (\pi/2)}, \qquad u_d = 90\, \theta_d / (\pi/2), \qquad u_\phi = 180\, \phi_d / \pi

(phi_d folded into [0, pi) by reciprocity); the square root is MERL's
non-linear theta_h mapping, dense near the specular peak. The stored numbers
times 1/1500, 1.15/1500 and 1.66/1500 (red, green, blue) are the BRDF f;
``eval`` returns f cos(theta_o), as every Mitsuba BSDF does, for wi and wo
above the surface (0 otherwise).

*Edges and missing data.* Negative table entries mean "no data". Beyond the
last sample (theta_h above 88.0 degrees, theta_d above 89 degrees)
``trilinear`` holds the last sample's value; phi_d wraps around (phi_d and
phi_d + pi are the same configuration). ``nearest`` gives 0 in a cell without
data; ``trilinear`` averages only the corners with data (weights
renormalised) and gives 0 where none of the eight has data; a sample has data
when all three of its channels are non-negative.

*Sampling*: a mixture of cosine-hemisphere sampling and a half-vector lobe
tabulated from the data: its density over the 90 theta_h cells follows the
data's specular excess above its diffuse floor at small theta_d
(``mitsuba_shade.merl.sampling_profile``), wo is the reflection of wi about
the sampled half vector. The lobe is chosen with ``sample1`` with a
probability that depends on the incident angle (16 bins of theta_i): the
share of the table's directional albedo above its diffuse floor, clamped to
[0.02, 0.95], or 0 everywhere for a table without a lobe. ``pdf`` is exactly
the mixture's density wherever the table gives f > 0; where it gives f = 0 a
sampled direction carries weight 0 (a rejected sample, as one below the
surface) and ``pdf`` is 0, so it is the density of the samples that count,
and emitter sampling and MIS see one consistent BSDF.

Isotropic, front side only (wrap it in ``twosided`` for two-sided use), one
glossy component. RGB variants only (scalar and JIT): mono, spectral and
polarized variants are refused at load, since the table holds RGB values. A
bad file (missing, wrong size, wrong dimensions, truncated, NaN or Inf
entries, no data) is refused at load with a message naming the file and the
defect.

.. tabs::
    .. code-tab:: xml

        <bsdf type="merl">
            <string name="filename" value="gold-metallic-paint.binary"/>
            <string name="interpolation" value="trilinear"/>
        </bsdf>

    .. code-tab:: python

        'type': 'merl',
        'filename': 'gold-metallic-paint.binary',
"""

import threading
from collections import OrderedDict
from pathlib import Path
from typing import NamedTuple

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade import _params, _plugin
from mitsuba_shade import declaration as d
from mitsuba_shade import merl as merl_file
from mitsuba_shade.brdf import merl as merl_math

DECLARATION = d.Declaration(
    name="merl", kind="bsdf", class_name="MERLBSDF",
    parameters=(
        d.Parameter("filename", "file", None, required=True),
        d.Parameter("interpolation", "string", "trilinear", choices=merl_math.INTERPOLATIONS),
    ),
    # Measured data: reciprocal by construction (phi_d folded), energy as measured (not guaranteed <= 1).
    capabilities=d.Capabilities(reciprocal=True, energy_conserving=False),
    # verify: tables tabulated (mitsuba_shade.merl.tabulate) from these sources, read back with trilinear
    # interpolation, within the tabulation error (the largest relative L2 of f.cos over the hemisphere
    # of wo). Measured 2.0e-3 (roughconductor alpha 0.3, at 80 degrees) and 2.1e-4 (phong n 30); the
    # bounds are 1.5x those, as docs/merl.md states.
    verification=(
        d.Verification("tabulate", ({"type": "roughconductor", "alpha": 0.3},), tol=3e-3, name="roughconductor"),
        d.Verification("tabulate", ({"type": "phong", "exponent": 30.0},), tol=3.2e-4, name="phong"),
    ),
)
PLUGIN = DECLARATION.name

#: Tables recently read, by (resolved path, inode, size, mtime): a scene or a test loading the same
#: file many times (or in several variants) reads and checks it once. Each entry is ~17.5 MB.
_CACHE_ENTRIES = 2
_cache: "OrderedDict[tuple, tuple]" = OrderedDict()
_cache_lock = threading.Lock()


def _read_cached(path: Path):
    if not path.is_file():
        merl_file.read(path)  # raises the error naming the file and what is wrong with it
    stat = path.stat()
    # The inode too: a table rewritten in place (atomically: a new inode) within one mtime tick has
    # the same size and may have the same mtime.
    key = (str(path), stat.st_ino, stat.st_size, stat.st_mtime_ns)
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    table = merl_file.read(path)
    entry = (table, merl_file.sampling_profile(table))
    with _cache_lock:
        _cache[key] = entry
        while len(_cache) > _CACHE_ENTRIES:
            _cache.popitem(last=False)
    return entry


class MERLSetup(NamedTuple):
    enabled: bool  # the context enables the glossy component (a Python bool)


class MERLBSDF(_plugin.plugin_base()):
    declaration = DECLARATION
    plugin_name = PLUGIN

    def __init__(self, props):
        super().__init__(props)
        if not mi.is_rgb:
            raise _params.ParameterError(
                f"{PLUGIN}: the MERL table holds RGB values; variant {mi.variant()} is "
                f"{'spectral' if mi.is_spectral else 'monochrome'}: use an RGB variant (scalar_rgb, llvm_ad_rgb, "
                "cuda_ad_rgb)")
        if "filename" not in props:
            _params.fail(PLUGIN, "filename", "is missing; allowed: the path of a MERL .binary file")
        filename = props.get("filename")
        if not isinstance(filename, str) or not filename:
            _params.fail(PLUGIN, "filename", f"is {_params.describe(filename)}; allowed: the path of a MERL "
                         ".binary file")
        self.m_interpolation = _params.read(props, DECLARATION, "interpolation")
        path = Path(str(mi.file_resolver().resolve(filename)))
        table, profile = _read_cached(path)
        self.m_filename = str(path)
        self.m_table = merl_math.Table(merl_math.lookup_rows(table.values))
        self.m_lobe_probabilities = profile.lobe_probability
        self.m_lobe_probability = merl_math.Table(profile.lobe_probability.astype("float32"))
        self.m_cell_density = merl_math.Table(profile.cell_density.astype("float32"))
        self.m_one_minus_cos = merl_math.Table(profile.one_minus_cos_edges.astype("float32"))
        self.m_cells = (mi.DiscreteDistribution(profile.cell_probability.astype("float32"))
                        if profile.has_lobe else None)

        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [glossy]
        self.m_flags = glossy

    # --- public accessors ----------------------------------------------------

    @property
    def filename(self) -> str:
        """The resolved path of the table."""
        return self.m_filename

    @property
    def interpolation(self) -> str:
        """``'trilinear'`` or ``'nearest'``."""
        return self.m_interpolation

    @property
    def lobe_probabilities(self):
        """(16,) NumPy: probability that ``sample`` draws from the half-vector lobe (else cosine),
        for wi in each of 16 equal bins of theta_i over [0, 90] degrees."""
        return self.m_lobe_probabilities.copy()

    def _lobe_probability(self, cos_theta_i, active):
        bins = len(self.m_lobe_probabilities)
        return self.m_lobe_probability.gather(merl_math.theta_i_bin(cos_theta_i, bins), active)

    # --- shared pieces -------------------------------------------------------

    def _setup(self, ctx, si, active):
        return MERLSetup(ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 0))

    def _half_vector_density(self, h, active):
        """Density per steradian of the tabulated half-vector lobe at ``h`` (a table with a lobe only)."""
        cell = merl_math.theta_h_cell(merl_math.theta_h_of(h))
        return dr.select(active & (h.z > 0), self.m_cell_density.gather(cell, active), 0.0)

    def _eval_pdf(self, ctx, si, wo, setup, active, want_pdf=True):
        """``(f cos, pdf)``: the table's value, and the density of the sampling mixture."""
        wi = si.wi
        cos_theta_i = mi.Frame3f.cos_theta(wi)
        cos_theta_o = mi.Frame3f.cos_theta(wo)
        active = active & (cos_theta_i > 0) & (cos_theta_o > 0)
        theta_h, theta_d, phi_d = merl_math.half_diff_angles(wi, wo)
        f = merl_math.lookup(self.m_table, theta_h, theta_d, phi_d, self.m_interpolation, active)
        value = dr.select(active, f * cos_theta_o, 0.0)
        if not want_pdf:
            return value, mi.Float(0.0)
        if self.m_cells is None:
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
        else:
            p_lobe = self._lobe_probability(cos_theta_i, active)
            pdf = (1 - p_lobe) * mi.warp.square_to_cosine_hemisphere_pdf(wo)
            h = dr.normalize(wi + wo)
            wo_dot_h = dr.dot(wo, h)
            lobe = self._half_vector_density(h, active) / (4 * dr.select(wo_dot_h > 0, wo_dot_h, 1.0))
            pdf = pdf + p_lobe * dr.select(wo_dot_h > 0, lobe, 0.0)
        # Where the table gives f = 0 a sample carries weight 0, i.e. it is rejected (as Mitsuba's
        # samplers reject a direction below the surface): pdf is the density of the samples that
        # count, so it is 0 there too, and the chi-square test of sample against pdf holds.
        counts = active & dr.any(f > 0)
        return value, dr.select(counts, pdf, 0.0)

    def _sample_half_vector(self, sample2, active):
        """A half vector from the tabulated lobe: the theta_h cell by its probability, uniform in
        solid angle within the cell (uniform in 1 - cos theta_h, kept exact near the normal)."""
        cell, u = self.m_cells.sample_reuse(sample2.x, active)
        low = self.m_one_minus_cos.gather(cell, active)
        high = self.m_one_minus_cos.gather(cell + 1, active)
        one_minus_cos = dr.fma(high - low, u, low)
        cos_h = 1 - one_minus_cos
        sin_h = dr.safe_sqrt(one_minus_cos * (2 - one_minus_cos))
        sin_phi, cos_phi = dr.sincos(2 * dr.pi * sample2.y)
        return mi.Vector3f(sin_h * cos_phi, sin_h * sin_phi, cos_h)

    def _sample(self, ctx, si, sample1, sample2, setup, active):
        wi = si.wi
        active = active & (mi.Frame3f.cos_theta(wi) > 0)
        wo = mi.warp.square_to_cosine_hemisphere(sample2)
        if self.m_cells is not None:
            choose_lobe = sample1 < self._lobe_probability(mi.Frame3f.cos_theta(wi), active)
            h = self._sample_half_vector(sample2, active & choose_lobe)
            wo = dr.select(choose_lobe, 2 * dr.dot(wi, h) * h - wi, wo)
        value, pdf = self._eval_pdf(ctx, si, wo, setup, active)
        active = active & (pdf > 0)

        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = wo
        bs.pdf = pdf
        bs.eta = 1.0
        bs.sampled_component = mi.UInt32(0)
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
        weight = value / dr.select(active, pdf, 1.0)
        return bs, dr.select(active, weight, 0.0)

    def _diffuse_reflectance(self, si, active):
        return dr.zeros(mi.Spectrum)

    def traverse(self, callback):
        pass  # measured data: nothing to optimise

    def to_string(self):
        return (
            f"MERLBSDF[\n"
            f"  filename = \"{self.m_filename}\",\n"
            f"  interpolation = {self.m_interpolation},\n"
            f"  lobe_probabilities = {np.array2string(self.m_lobe_probabilities, precision=2)}\n"
            f"]"
        )
