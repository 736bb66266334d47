"""RGL measured-BRDF files (``.bsdf``, Dupuy & Jakob 2018): reading and checking them, and writing any BSDF into one.

The container (Mitsuba's ``tensor_file``)
    12 bytes ``b"tensor_file\\0"``, two version bytes ``1 0``, a little-endian
    uint32 field count; per field: uint16 name length, the UTF-8 name, uint16
    rank, uint8 dtype (Mitsuba's ``Struct::Type``: 1 uint8 ... 10 float32, 11
    float64), uint64 byte offset of the data, ``rank`` uint64 sizes; then the
    data, C order, each field at its offset.

The fields Mitsuba's ``measured`` plugin reads (and checks, in these shapes)
    ``description`` uint8 (n,), UTF-8 text; ``jacobian`` uint8 (1,), 0 or 1;
    ``theta_i`` float32 (T,) and ``phi_i`` float32 (P,), the incident
    directions of the slices (P <= 2: isotropic); ``ndf`` and ``sigma``
    float32 (Ny, Nx), the microfacet distribution D(m) and its projected area
    sigma(w) = integral D(m) <m, w>+ dm; ``vndf`` float32 (P, T, Vy, Vx), the
    visible-normal distribution per slice; ``luminance`` float32 (P, T, S, S);
    and either ``rgb`` float32 (P, T, 3, S, S) or ``spectra`` float32
    (P, T, L, S, S) with ``wavelengths`` float32 (L,) in nm.

The parameterisation (the paper's)
    A direction is ``(u_theta, u_phi)`` in the unit square with
    ``theta = u_theta^2 * pi / 2`` (resolution where lobes are sharp) and
    ``phi = (2 u_phi - 1) * pi``. ``ndf`` and ``sigma`` are bilinear
    interpolants over that square (x = u_theta, y = u_phi; ``sigma`` at wi,
    ``ndf`` at the half vector m). ``vndf`` is, per slice, a density over the
    square of m (normalised by Mitsuba; isotropic files store m's azimuth
    relative to wi's) proportional to ``<wi, m>+ D(m) / sigma(wi)`` times the
    Jacobian ``2 pi^2 u_theta sin(theta_m)``. Its warp maps a *sample* point
    of a second square onto m; ``luminance`` (a density over that sample
    square) refines it, and ``rgb``/``spectra`` hold the data at the nodes of
    the sample square. Mitsuba evaluates ``f cos(theta_o)`` as
    ``data(sample(m)) * [jacobian: ndf(m) / (4 sigma(wi))]``, and samples
    ``wo`` by luminance, then vndf, then reflection about m.

This module
    :func:`read` checks a file against all of that (truncated, wrong magic or
    version, a missing field, a wrong dtype or dimension, NaN/Inf, negative
    densities, empty slices) and returns an :class:`RGLFile`; every defect is
    an :class:`RGLFileError` naming the file and the field. :func:`write`
    stores fields; :func:`tabulate` writes any Mitsuba BSDF (its NDF found by
    the paper's power iteration on the retro-reflection); :func:`info`
    summarises a file, with its directional albedo against theta_i.
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsuba_shade
from mitsuba_shade.errors import InputError, RGLFileError  # noqa: F401 (importable from here)

SUFFIX = ".bsdf"
MAGIC = b"tensor_file\0"
VERSION = (1, 0)
#: Mitsuba's Struct::Type codes of the tensor file.
DTYPES = {1: np.uint8, 2: np.int8, 3: np.uint16, 4: np.int16, 5: np.uint32, 6: np.int32, 7: np.uint64,
          8: np.int64, 9: np.float16, 10: np.float32, 11: np.float64}
DTYPE_CODES = {np.dtype(v): k for k, v in DTYPES.items()}
#: The fixed part of the header: magic, version, field count.
PREFIX_BYTES = 12 + 2 + 4
COMMON_FIELDS = ("description", "jacobian", "theta_i", "phi_i", "ndf", "sigma", "vndf", "luminance")

# The tabulation's resolutions (each a named knob: the file size grows with their product).
#: Incident elevations of the slices (uniform in theta from 0 to THETA_I_MAX_DEG).
THETA_I_NODES = 16
#: Incident azimuths of an anisotropic file's slices, over the full circle [-pi, pi].
PHI_I_NODES = 9
#: Nodes per side of the sample square (rgb/spectra and luminance), of the VNDF grid, and of ndf and sigma.
SAMPLE_RES = 32
VNDF_RES = 64
NDF_RES = 64
#: The last slice: at exactly 90 degrees a BSDF's eval is 0 (cos theta_i = 0), which would dim the
#: interpolation towards grazing; the slice at 89 degrees stands in for the last degree (the warps clamp).
THETA_I_MAX_DEG = 89.0
#: Share of the microfacet distribution given to a uniform floor (D = 1/pi): it keeps D > 0 everywhere,
#: so the stored data (f cos * 4 sigma / D) stays finite and the warps put some samples on a diffuse base.
NDF_FLOOR_SHARE = 0.05
#: Power iterations for the NDF (the paper's eigenvector problem D = c * retro * sigma[D]); 8 converge
#: to < 1e-4 for the lobes tried (roughconductor alpha 0.05-1, phong, diffuse).
POWER_ITERATIONS = 8
#: Quadrature (u_theta x u_phi midpoints) for sigma and the NDF's normalisation.
QUADRATURE = (128, 128)
#: A slice's luminance floor, relative to its mean: every sample-square cell keeps a sampling density.
LUMINANCE_FLOOR = 1e-3
#: Wavelengths (nm) of a spectral tabulation.
WAVELENGTHS = tuple(float(w) for w in range(360, 831, 10))
#: Rec. 709 luminance weights of the RGB data (the sampling density of an RGB file).
LUMINANCE_WEIGHTS = (0.2126, 0.7152, 0.0722)
#: Relative difference of eval under a rotation about the normal below which a BSDF counts as isotropic.
ISOTROPY_TOLERANCE = 1e-4


@dataclass
class RGLFile:
    """A checked RGL file: ``fields`` name -> numpy array (as stored), plus what they mean."""

    path: Path | None
    fields: dict = field(repr=False)

    @property
    def description(self) -> str:
        return bytes(self.fields["description"]).decode("utf-8", errors="replace")

    @property
    def spectral(self) -> bool:
        return "wavelengths" in self.fields

    @property
    def data(self) -> np.ndarray:
        """(P, T, channels, S, S) float32: the rgb or spectra field."""
        return self.fields["spectra" if self.spectral else "rgb"]

    @property
    def isotropic(self) -> bool:
        return self.fields["phi_i"].shape[0] <= 2

    @property
    def jacobian(self) -> bool:
        return bool(self.fields["jacobian"][0])


def _fail(path, what: str):
    raise RGLFileError(f"RGL file '{path}': {what}")


# ---------------------------------------------------------------------------
# the container


def write(path, fields: dict, *, force: bool = False, align: int = 8) -> Path:
    """Store ``fields`` (name -> numpy array or str) as a tensor file, atomically (an existing one only with ``force``).

    Every array must be of a dtype in :data:`DTYPES`; a ``str`` is stored as
    uint8 UTF-8 bytes. Data start at multiples of ``align`` bytes.
    """
    from mitsuba_shade import io  # cycle: io imports meshcheck, which imports this module

    path = io.check_output(path, force, extensions=(SUFFIX,))
    arrays = {}
    for name, value in fields.items():
        array = np.frombuffer(value.encode("utf-8"), np.uint8) if isinstance(value, str) else np.asarray(value)
        if array.dtype not in DTYPE_CODES:
            raise ValueError(f"field '{name}': dtype {array.dtype} has no tensor-file code")
        arrays[name] = np.ascontiguousarray(array.astype(array.dtype.newbyteorder("<"), copy=False))
    header_size = PREFIX_BYTES + sum(2 + len(n.encode()) + 2 + 1 + 8 + 8 * a.ndim for n, a in arrays.items())
    offsets, position = {}, header_size
    for name, array in arrays.items():
        position = -(-position // align) * align
        offsets[name] = position
        position += array.nbytes
    header = bytearray(MAGIC + bytes(VERSION) + struct.pack("<I", len(arrays)))
    for name, array in arrays.items():
        label = name.encode("utf-8")
        header += struct.pack("<H", len(label)) + label
        header += struct.pack("<HBQ", array.ndim, DTYPE_CODES[array.dtype], offsets[name])
        header += struct.pack(f"<{array.ndim}Q", *array.shape)
    with io.atomic_output(path, force) as tmp:
        with open(tmp, "wb") as out:
            out.write(header)
            for name, array in arrays.items():
                out.write(b"\0" * (offsets[name] - out.tell()))
                out.write(array.tobytes())
    return path


def _read_fields(path: Path) -> dict:
    """The raw fields of a tensor file, after checking the header and that every field lies inside the file."""
    if not path.is_file():
        _fail(path, "is not a file" if path.exists() else "does not exist")
    try:
        with open(path, "rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            prefix = stream.read(PREFIX_BYTES)
            if len(prefix) < PREFIX_BYTES:
                _fail(path, f"truncated: {size} bytes, too short for the {PREFIX_BYTES}-byte tensor_file header")
            if prefix[:12] != MAGIC:
                _fail(path, f"wrong magic {prefix[:12]!r}: not a tensor_file (an RGL .bsdf starts with "
                            f"{MAGIC!r})")
            if tuple(prefix[12:14]) != VERSION:
                _fail(path, f"tensor_file version {prefix[12]}.{prefix[13]}; only 1.0 is read")
            count = struct.unpack("<I", prefix[14:18])[0]
            # Each field header takes at least 2 + 1 + 2 + 1 + 8 bytes: a count the file cannot hold is refused unread.
            if count == 0 or count * 14 > size:
                _fail(path, f"header says {count} fields, which a {size}-byte file cannot hold (truncated?)")
            headers = {}
            for index in range(count):
                raw = stream.read(2)
                if len(raw) < 2:
                    _fail(path, f"truncated in the header of field {index + 1} of {count}")
                name_bytes = stream.read(struct.unpack("<H", raw)[0])
                rest = stream.read(2 + 1 + 8)
                if len(rest) < 11:
                    _fail(path, f"truncated in the header of field {index + 1} of {count}")
                name = name_bytes.decode("utf-8", errors="replace")
                ndim, code, offset = struct.unpack("<HBQ", rest)
                dims = stream.read(8 * ndim)
                if len(dims) < 8 * ndim:
                    _fail(path, f"field '{name}': truncated in its header ({ndim} sizes)")
                shape = struct.unpack(f"<{ndim}Q", dims)
                if code not in DTYPES:
                    _fail(path, f"field '{name}': unknown dtype code {code}")
                itemsize = np.dtype(DTYPES[code]).itemsize
                elements = math.prod(shape)
                end = offset + elements * itemsize
                if end > size:
                    _fail(path, f"field '{name}': truncated: its {' x '.join(map(str, shape)) or 'scalar'} "
                                f"{np.dtype(DTYPES[code]).name} data end at byte {end:,}, the file has {size:,}")
                headers[name] = (code, offset, shape)
            fields = {}
            for name, (code, offset, shape) in headers.items():
                stream.seek(offset)
                dtype = np.dtype(DTYPES[code]).newbyteorder("<")
                count_bytes = math.prod(shape) * dtype.itemsize
                data = stream.read(count_bytes)
                if len(data) != count_bytes:
                    _fail(path, f"field '{name}': changed while being read")
                fields[name] = np.frombuffer(data, dtype).reshape(shape)
    except OSError as exc:
        _fail(path, f"cannot be read ({exc.strerror or exc})")
    return fields


def read(path) -> RGLFile:
    """Read and check an RGL ``.bsdf`` file as Mitsuba's ``measured`` plugin will use it.

    Raises :class:`RGLFileError` (an ``InputError``) naming the file and the
    field for: a missing or unreadable file, a truncated file or field, a
    wrong magic or version, a missing field, a wrong dtype or rank, sizes that
    disagree between fields (e.g. ``vndf``'s first two against ``phi_i`` and
    ``theta_i``), a grid side below 2, ``jacobian`` not 0 or 1, unsorted
    ``theta_i``/``phi_i``, NaN or Inf anywhere, negative densities (``ndf``,
    ``sigma``, ``vndf``, ``luminance``), ``sigma`` 0 with the jacobian on, and
    a ``vndf`` or ``luminance`` slice without mass (its warp would divide by 0).
    """
    path = Path(path)
    f = _read_fields(path)
    spectral = "wavelengths" in f
    data_name = "spectra" if spectral else "rgb"
    for name in COMMON_FIELDS + ((data_name, "wavelengths") if spectral else (data_name,)):
        if name not in f:
            extra = " (nor 'wavelengths' + 'spectra')" if name == "rgb" else ""
            _fail(path, f"field '{name}' is missing{extra}; an RGL file has {', '.join(COMMON_FIELDS)} and "
                        "rgb, or spectra + wavelengths")
    ranks = {"description": 1, "jacobian": 1, "theta_i": 1, "phi_i": 1, "wavelengths": 1, "ndf": 2, "sigma": 2,
             "vndf": 4, "luminance": 4, data_name: 5}
    for name, rank in ranks.items():
        if name not in f:
            continue
        want = np.uint8 if name in ("description", "jacobian") else np.float32
        if f[name].dtype != np.dtype(want):
            _fail(path, f"field '{name}' is {f[name].dtype.name}; Mitsuba reads it as {np.dtype(want).name}")
        if f[name].ndim != rank:
            _fail(path, f"field '{name}' has {f[name].ndim} dimensions {f[name].shape}; it needs {rank}")
    P, T = f["phi_i"].shape[0], f["theta_i"].shape[0]
    if P < 1 or T < 1:
        _fail(path, f"field '{'phi_i' if P < 1 else 'theta_i'}' is empty")
    if f["jacobian"].shape != (1,) or f["jacobian"][0] > 1:
        _fail(path, f"field 'jacobian' is {f['jacobian'].tolist()}; it holds one byte, 0 or 1")
    data = f[data_name]
    channels = f["wavelengths"].shape[0] if spectral else 3
    expected = {"vndf": (P, T) + f["vndf"].shape[2:], "luminance": (P, T) + data.shape[3:],
                data_name: (P, T, channels, data.shape[3], data.shape[3])}
    for name, shape in expected.items():
        if f[name].shape != shape:
            _fail(path, f"field '{name}' has wrong dimensions {f[name].shape}; with {P} phi_i, {T} theta_i"
                        f"{f', {channels} wavelengths' if spectral else ''} and a {data.shape[3]}-node sample "
                        f"square it must be {shape}")
    for name, shape in (("ndf", f["ndf"].shape), ("sigma", f["sigma"].shape), ("vndf", f["vndf"].shape[2:]),
                        (data_name, data.shape[3:])):
        if min(shape) < 2:
            _fail(path, f"field '{name}': grid of {shape[-2]} x {shape[-1]} nodes; each side needs at least 2")
    for name, values in f.items():
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            bad = np.argwhere(~np.isfinite(values))
            _fail(path, f"field '{name}': {len(bad):,} NaN or Inf values, the first at index {tuple(bad[0].tolist())}")
    for name in ("theta_i", "phi_i") + (("wavelengths",) if spectral else ()):
        if f[name].shape[0] > 1 and not np.all(np.diff(f[name]) > 0):
            _fail(path, f"field '{name}' is not strictly increasing: {np.round(f[name], 4).tolist()[:8]}")
    for name in ("ndf", "sigma", "vndf", "luminance"):
        if (f[name] < 0).any():
            _fail(path, f"field '{name}': {int((f[name] < 0).sum()):,} negative values; it is a density")
    if f["jacobian"][0] and not (f["sigma"] > 0).all():
        _fail(path, "field 'sigma': zeros, which the jacobian (data * ndf / (4 sigma)) divides by")
    for name in ("vndf", "luminance"):
        empty = ~(f[name].reshape(P * T, -1) > 0).any(axis=1)
        if empty.any():
            p, t = np.unravel_index(int(np.argmax(empty)), (P, T))
            _fail(path, f"field '{name}': the slice phi_i index {p}, theta_i index {t} is all 0; "
                        "its warp cannot be normalised")
    try:
        bytes(f["description"]).decode("utf-8")
    except UnicodeDecodeError:
        _fail(path, "field 'description' is not UTF-8 text")
    return RGLFile(path, f)


def check_variant(rgl: RGLFile, variant: str) -> None:
    """Refuse, in one line that names the fix, a file the ``measured`` plugin cannot read in ``variant``.

    Mitsuba reads RGB data only in RGB variants and spectral data only in
    spectral ones (polarised variants not at all).
    """
    if "polarized" in variant:
        raise RGLFileError(f"RGL file '{rgl.path}': Mitsuba's measured plugin does not run in the polarised "
                           f"variant '{variant}'; use {variant.replace('_polarized', '')}")
    if rgl.spectral and "spectral" not in variant:
        raise RGLFileError(f"RGL file '{rgl.path}' holds spectral data ('spectra' + 'wavelengths'), which Mitsuba "
                           f"reads only in a spectral variant, not '{variant}': use the variant "
                           f"{variant.split('_')[0]}_ad_spectral (or tabulate an RGB file)")
    if not rgl.spectral and "rgb" not in variant:
        raise RGLFileError(f"RGL file '{rgl.path}' holds RGB data (field 'rgb'), which Mitsuba reads only in an RGB "
                           f"variant, not '{variant}': use the variant {variant.split('_')[0]}_ad_rgb (or tabulate "
                           "a spectral file in the variant llvm_ad_spectral)")


# ---------------------------------------------------------------------------
# the parameterisation


def u_to_theta(u):
    return np.square(u) * (math.pi / 2)


def theta_to_u(theta):
    return np.sqrt(np.maximum(theta, 0.0) * (2 / math.pi))


def u_to_phi(u):
    return (2 * np.asarray(u) - 1) * math.pi


def phi_to_u(phi):
    return (np.asarray(phi) + math.pi) / (2 * math.pi)


def direction(theta, phi):
    """(..., 3) float64 unit vectors at polar ``theta`` and azimuth ``phi``."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, np.float64), np.asarray(phi, np.float64))
    s = np.sin(theta)
    return np.stack([s * np.cos(phi), s * np.sin(phi), np.cos(theta)], -1)


def bilinear(grid, ux, uy):
    """Mitsuba's interpolant of a (Ny, Nx) node grid over the unit square at (ux, uy) (clamped): float64."""
    grid = np.asarray(grid, np.float64)
    ny, nx = grid.shape
    x = np.clip(np.asarray(ux, np.float64), 0, 1) * (nx - 1)
    y = np.clip(np.asarray(uy, np.float64), 0, 1) * (ny - 1)
    x0 = np.minimum(np.floor(x).astype(int), nx - 2)
    y0 = np.minimum(np.floor(y).astype(int), ny - 2)
    fx, fy = x - x0, y - y0
    return ((1 - fy) * ((1 - fx) * grid[y0, x0] + fx * grid[y0, x0 + 1])
            + fy * ((1 - fx) * grid[y0 + 1, x0] + fx * grid[y0 + 1, x0 + 1]))


def _quadrature_points(quadrature=QUADRATURE):
    """Midpoints m (n, 3), their (u_theta, u_phi), and solid-angle weights (n,), over the upper hemisphere."""
    nt, npf = quadrature
    ut = (np.arange(nt) + 0.5) / nt
    up = (np.arange(npf) + 0.5) / npf
    ut, up = np.meshgrid(ut, up, indexing="ij")
    theta, phi = u_to_theta(ut), u_to_phi(up)
    weight = 2 * math.pi ** 2 * ut * np.sin(theta) / (nt * npf)  # d omega = 2 pi^2 u sin(theta) du_theta du_phi
    return direction(theta, phi).reshape(-1, 3), ut.ravel(), up.ravel(), weight.ravel()


def projected_area(ndf, directions, quadrature=QUADRATURE, chunk: int = 256) -> np.ndarray:
    """sigma(w) = integral D(m) <m, w>+ dm for (n, 3) directions, D the bilinear ``ndf`` grid: (n,) float64."""
    m, ut, up, weight = _quadrature_points(quadrature)
    dw = bilinear(ndf, ut, up) * weight
    directions = np.asarray(directions, np.float64).reshape(-1, 3)
    out = np.empty(len(directions))
    for start in range(0, len(directions), chunk):
        dots = np.maximum(directions[start:start + chunk] @ m.T, 0.0)
        out[start:start + chunk] = dots @ dw
    return out


def _grid_directions(ny: int, nx: int):
    ux, uy = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny))
    return ux, uy, direction(u_to_theta(ux), u_to_phi(uy))


# ---------------------------------------------------------------------------
# tabulating a BSDF


def _eval(bsdf, wi, wo, wavelengths=None) -> np.ndarray:
    """``bsdf.eval`` (f cos) at (n, 3) float64 pairs: (n, 3) in RGB, (n, L) at ``wavelengths`` in spectral variants."""
    n = len(wi)
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(*(np.ascontiguousarray(wi[:, k], np.float32) for k in range(3)))
    si.uv = mi.Point2f(0.5, 0.5)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    wo_v = mi.Vector3f(*(np.ascontiguousarray(wo[:, k], np.float32) for k in range(3)))
    if not mi.is_spectral:
        return np.array(bsdf.eval(mi.BSDFContext(), si, wo_v), np.float64).T.reshape(n, -1)[:, :3]
    groups = []
    for start in range(0, len(wavelengths), 4):
        chunk = list(wavelengths[start:start + 4])
        chunk += [chunk[-1]] * (4 - len(chunk))
        si.wavelengths = mi.UnpolarizedSpectrum(*chunk)
        value = np.array(bsdf.eval(mi.BSDFContext(), si, wo_v), np.float64).T.reshape(n, 4)
        groups.append(value[:, :min(4, len(wavelengths) - start)])
    return np.concatenate(groups, axis=1)


def is_isotropic(bsdf, n: int = 4096, seed: int = 0) -> bool:
    """Whether ``bsdf.eval`` is unchanged (to :data:`ISOTROPY_TOLERANCE`) when both directions rotate about the normal."""
    rng = np.random.default_rng(seed)
    theta = np.arccos(rng.uniform(0.05, 1, (2, n)))
    phi = rng.uniform(-math.pi, math.pi, (2, n))
    rot = rng.uniform(0.3, 2 * math.pi - 0.3, n)
    wi, wo = direction(theta[0], phi[0]), direction(theta[1], phi[1])
    wi_r, wo_r = direction(theta[0], phi[0] + rot), direction(theta[1], phi[1] + rot)
    wl = [550.0] if mi.is_spectral else None
    a, b = _eval(bsdf, wi, wo, wl), _eval(bsdf, wi_r, wo_r, wl)
    scale = max(float(np.abs(a).max()), 1e-12)
    return bool(np.abs(a - b).max() <= ISOTROPY_TOLERANCE * scale + 1e-6 * scale)


def microfacet_distribution(bsdf, isotropic: bool, resolution: int = NDF_RES, wavelengths=None):
    """The NDF grid (Ny, Nx) of ``bsdf`` by the paper's power iteration on its retro-reflection.

    With the Smith model at retro-reflection (G2(w, w) = G1(w) = cos / sigma),
    ``f(w, w) cos(theta) = F D(w) / (4 sigma(w))``, so D is proportional to
    ``P(w) sigma[D](w)`` with P the luminance of ``eval(w, w)``; iterating
    ``D <- P sigma[D]``, normalised to ``integral D cos = 1``, finds it. A
    uniform floor (:data:`NDF_FLOOR_SHARE`) is mixed in. Returns float64.
    """
    ny = 2 if isotropic else resolution
    ux, uy, w = _grid_directions(ny, resolution)
    # The retro-reflection at theta = 90 degrees is 0 (cos theta_i = 0): take it just above the horizon.
    theta = np.minimum(u_to_theta(ux), math.radians(THETA_I_MAX_DEG))
    w = direction(theta, u_to_phi(uy))
    flat = w.reshape(-1, 3)
    value = _eval(bsdf, flat, flat, wavelengths)
    retro = np.maximum(_luminance(value, wavelengths), 0.0).reshape(ny, resolution)
    uniform = np.full((ny, resolution), 1 / math.pi)
    if not (retro > 0).any() or not np.isfinite(retro).all():
        return uniform
    m, ut, up, weight = _quadrature_points()
    cos_m = m[:, 2]
    ndf = retro.copy()
    for _ in range(POWER_ITERATIONS):
        ndf /= float((bilinear(ndf, ut, up) * cos_m * weight).sum())
        sigma = projected_area(ndf, flat).reshape(ny, resolution)
        ndf = retro * sigma
    ndf /= float((bilinear(ndf, ut, up) * cos_m * weight).sum())
    return (1 - NDF_FLOOR_SHARE) * ndf + NDF_FLOOR_SHARE * uniform


def _luminance(values, wavelengths=None) -> np.ndarray:
    """(n, c) -> (n,): Rec. 709 luminance of RGB, the mean of spectral samples."""
    values = np.asarray(values, np.float64)
    if wavelengths is None:
        return values @ np.asarray(LUMINANCE_WEIGHTS)
    return values.mean(axis=-1)


@dataclass
class Resolution:
    """The sizes of a tabulation (see the module's constants for their meaning)."""

    theta_i: int = THETA_I_NODES
    phi_i: int = PHI_I_NODES
    sample: int = SAMPLE_RES
    vndf: int = VNDF_RES
    ndf: int = NDF_RES


def tabulate_fields(bsdf, *, isotropic: bool | None = None, resolution: Resolution | None = None,
                    description: str = "", wavelengths=WAVELENGTHS) -> dict:
    """The fields of an RGL file of ``bsdf`` (a loaded Mitsuba BSDF of a JIT variant).

    In an RGB variant the data is ``rgb``; in a spectral one ``spectra`` at
    ``wavelengths``. ``isotropic=None`` decides by :func:`is_isotropic`. The
    jacobian flag is 1: the data is ``eval * 4 sigma(wi) / D(m)`` with the
    interpolated ``ndf`` and ``sigma`` that Mitsuba will multiply back, so at
    the nodes of the sample square the file reproduces ``eval`` exactly and
    between them interpolates a smooth factor (Fresnel times shadowing for a
    microfacet BSDF) instead of the lobe.
    """
    res = resolution or Resolution()
    spectral = bool(mi.is_spectral)
    wl = list(wavelengths) if spectral else None
    if isotropic is None:
        isotropic = is_isotropic(bsdf)
    ndf = microfacet_distribution(bsdf, isotropic, res.ndf, wl).astype(np.float32)
    ny_s = 2 if isotropic else res.ndf
    _, _, sigma_dirs = _grid_directions(ny_s, res.ndf)
    sigma = projected_area(ndf, sigma_dirs.reshape(-1, 3)).reshape(ny_s, res.ndf).astype(np.float32)

    theta_i = np.linspace(0, math.radians(THETA_I_MAX_DEG), res.theta_i)
    phi_i = np.array([-math.pi, math.pi]) if isotropic else np.linspace(-math.pi, math.pi, res.phi_i)
    P, T, V, S = len(phi_i), len(theta_i), res.vndf, res.sample
    # The slices' incident directions; an isotropic file's slices all stand for wi at phi = 0.
    slice_phi = np.zeros(P) if isotropic else phi_i
    wi_slices = direction(theta_i[None, :], slice_phi[:, None])  # (P, T, 3)
    sigma_wi = bilinear(sigma, theta_to_u(theta_i)[None, :], phi_to_u(slice_phi)[:, None])  # (P, T)

    # vndf: <wi, m>+ D(m) / sigma(wi) times the Jacobian of (u_theta, u_phi) -> m.
    vx, vy = np.meshgrid(np.linspace(0, 1, V), np.linspace(0, 1, V))
    vtheta = u_to_theta(vx)
    jac_u = 2 * math.pi ** 2 * vx * np.sin(vtheta)
    vndf = np.empty((P, T, V, V))
    for p in range(P):
        m = direction(vtheta, u_to_phi(vy) + (slice_phi[p] if isotropic else 0.0))
        d_m = bilinear(ndf, vx, vy)
        for t in range(T):
            vndf[p, t] = np.maximum(m @ wi_slices[p, t], 0.0) * d_m / sigma_wi[p, t] * jac_u
    vndf = vndf.astype(np.float32)
    empty = ~(vndf.reshape(P * T, -1) > 0).any(axis=1)
    vndf.reshape(P * T, -1)[empty] = 1.0  # (never for theta_i < 90 degrees) keep every warp normalisable

    # The sample square's nodes, through Mitsuba's own VNDF warp, to half vectors and wo.
    warp = mi.MarginalContinuous2D2(vndf, [phi_i.astype(np.float32).tolist(), theta_i.astype(np.float32).tolist()])
    sx, sy = np.meshgrid(np.linspace(0, 1, S), np.linspace(0, 1, S))
    pp, tt = np.meshgrid(np.arange(P), np.arange(T), indexing="ij")
    pp = np.repeat(pp.ravel(), S * S)
    tt = np.repeat(tt.ravel(), S * S)
    n = len(pp)
    sample = mi.Point2f(np.tile(sx.ravel(), P * T).astype(np.float32), np.tile(sy.ravel(), P * T).astype(np.float32))
    u_m, _ = warp.sample(sample, [mi.Float(phi_i[pp].astype(np.float32)), mi.Float(theta_i[tt].astype(np.float32))])
    u_m = np.array(u_m, np.float64).T.reshape(n, 2)
    m_theta = u_to_theta(u_m[:, 0])
    m_phi = u_to_phi(u_m[:, 1]) + (slice_phi[pp] if isotropic else 0.0)
    m = direction(m_theta, m_phi)
    wi = wi_slices[pp, tt]
    wo = 2 * np.sum(wi * m, axis=1, keepdims=True) * m - wi
    value = _eval(bsdf, wi, wo, wl)
    above = (wo[:, 2] > 0) & (wi[:, 2] > 0)
    value[~above] = 0.0
    d_interp = bilinear(ndf, u_m[:, 0], u_m[:, 1])
    data = value * (4 * sigma_wi[pp, tt] / np.maximum(d_interp, 1e-30))[:, None]
    if not np.isfinite(data).all():
        raise InputError(f"BSDF {bsdf.class_name()} evaluates to NaN or Inf at "
                         f"{int((~np.isfinite(data)).any(axis=1).sum()):,} tabulated direction pairs; nothing was written")
    if (data[above] < 0).any():
        raise InputError(f"BSDF {bsdf.class_name()} evaluates to negative values; nothing was written")
    if not (data > 0).any():
        raise InputError(f"BSDF {bsdf.class_name()} evaluates to 0 at every tabulated direction pair (a delta-only "
                         "or black BSDF, or parameters out of range); nothing was written")
    channels = data.shape[1]
    data = data.reshape(P, T, S, S, channels).transpose(0, 1, 4, 2, 3)
    lum = np.maximum(_luminance(data.transpose(0, 1, 3, 4, 2), wl), 0.0)
    mean = lum.reshape(P, T, -1).mean(axis=2)[:, :, None, None]
    lum = lum + LUMINANCE_FLOOR * np.where(mean > 0, mean, 1.0)
    fields = {
        "description": description or f"{bsdf.class_name()} tabulated by mitsuba-shade",
        "jacobian": np.array([1], np.uint8),
        "theta_i": theta_i.astype(np.float32), "phi_i": phi_i.astype(np.float32),
        "ndf": ndf, "sigma": sigma, "vndf": vndf, "luminance": lum.astype(np.float32),
    }
    if spectral:
        fields["wavelengths"] = np.asarray(wl, np.float32)
        fields["spectra"] = data.astype(np.float32)
    else:
        fields["rgb"] = data.astype(np.float32)
    return fields


def tabulate(bsdf, path, *, force: bool = False, isotropic: bool | None = None,
             resolution: Resolution | None = None, description: str = "",
             wavelengths=WAVELENGTHS) -> Path:
    """Write ``bsdf`` (a loaded Mitsuba BSDF: a plugin, a built-in, a MERL table) into the RGL file ``path``.

    Needs a JIT variant (``llvm_ad_rgb`` gives an RGB file, ``llvm_ad_spectral``
    a spectral one). The output is checked before any work (the ``.bsdf``
    suffix, an existing file without ``force``, a writable folder), the
    fields are checked by :func:`read`'s rules on the way out, and the file is
    written atomically. ``wavelengths`` (nm, increasing) are those of a
    spectral file. Returns the path written.
    """
    from mitsuba_shade import io  # cycle: io imports meshcheck, which imports this module

    path = io.check_output(path, force, extensions=(SUFFIX,))
    variant = mi.variant()
    if not dr.is_jit_v(mi.Float) or mi.is_polarized or not (mi.is_rgb or mi.is_spectral):
        raise InputError(f"tabulating into an RGL file needs an RGB or spectral JIT variant (llvm_ad_rgb, "
                         f"llvm_ad_spectral), not '{variant}'")
    if not isinstance(bsdf, mi.BSDF):
        raise InputError(f"tabulate needs a loaded mi.BSDF, got {type(bsdf).__name__}")
    fields = tabulate_fields(bsdf, isotropic=isotropic, resolution=resolution, description=description,
                             wavelengths=wavelengths)
    return write(path, fields, force=force)


# ---------------------------------------------------------------------------
# summaries


#: Incident angles (degrees) of the albedo table of :func:`info`, and the quadrature used there.
ALBEDO_THETA_DEG = (0, 15, 30, 45, 60, 75, 85)
ALBEDO_QUADRATURE = (128, 128)


def directional_albedo(bsdf, theta_deg=ALBEDO_THETA_DEG, quadrature=ALBEDO_QUADRATURE,
                       wavelengths=WAVELENGTHS) -> np.ndarray:
    """``integral eval dwo`` at each incident angle: (len(theta_deg), channels) float64.

    A midpoint rule in the paper's ``(u_theta, u_phi)`` of ``wo`` (dense
    near the normal), on any loaded BSDF of the active JIT variant; in a
    spectral variant the channels are ``wavelengths`` (nm).
    """
    wo, _, _, weight = _quadrature_points(quadrature)
    rows = []
    for theta in theta_deg:
        wi = np.broadcast_to(direction(math.radians(theta), 0.0), wo.shape)
        value = _eval(bsdf, np.ascontiguousarray(wi), wo, list(wavelengths) if mi.is_spectral else None)
        rows.append((value * weight[:, None]).sum(axis=0))
    return np.array(rows)


def info(rgl: RGLFile, albedo: bool = True) -> dict:
    """A summary: fields and shapes, description, kind, resolution, and (``albedo``) the albedo against theta_i.

    The albedo loads the file in Mitsuba's ``measured`` plugin, in
    ``llvm_ad_rgb`` or ``llvm_ad_spectral`` as the data needs (RGB: per
    channel; spectral: the mean over the file's wavelengths).
    """
    summary = {
        "file": str(rgl.path) if rgl.path else None,
        "description": rgl.description,
        "kind": "spectral" if rgl.spectral else "rgb",
        "isotropic": rgl.isotropic,
        "jacobian": rgl.jacobian,
        "fields": {name: {"dtype": a.dtype.name, "shape": list(a.shape)} for name, a in rgl.fields.items()},
        "theta_i_deg": [round(math.degrees(float(t)), 3) for t in rgl.fields["theta_i"]],
    }
    if rgl.spectral:
        w = rgl.fields["wavelengths"]
        summary["wavelengths_nm"] = [float(w[0]), float(w[-1]), int(len(w))]
    if albedo:
        mitsuba_shade.set_variant("llvm_ad_spectral" if rgl.spectral else "llvm_ad_rgb")
        bsdf = mi.load_dict({"type": "measured", "filename": str(rgl.path)})
        values = directional_albedo(bsdf)
        if rgl.spectral:
            # Mitsuba's measured interpolates the spectra at the given wavelengths: outside the file's range it clamps.
            values = values.mean(axis=1, keepdims=True)
        summary["albedo"] = {f"{t:g}": [round(float(v), 5) for v in row] for t, row in zip(ALBEDO_THETA_DEG, values)}
    return summary


#: Random direction pairs of :func:`tabulation_error` (upper hemisphere, uniform in solid angle), and its floor.
ERROR_PAIRS = 100_000
ERROR_FLOOR = 1e-3


def tabulation_error(source, tabulated, n: int = ERROR_PAIRS, seed: int = 0) -> dict:
    """How far ``tabulated`` (e.g. ``measured`` on a file) is from ``source``, on ``n`` random pairs.

    Returns ``l1`` = sum |f_tab - f_src| / sum |f_src| (of eval, all channels:
    the error of the light a render receives), ``albedo_ratio`` = sum f_tab /
    sum f_src, and ``median``/``p90`` of the per-pair relative error where the
    source's eval is above :data:`ERROR_FLOOR` times its mean. Both BSDFs
    are of the active RGB JIT variant.
    """
    # cycle and start-up: bsdf_checks -> measure -> raster -> io -> meshcheck -> rgl; measure pulls trimesh
    from mitsuba_shade.compare import bsdf_checks

    wi, wo = bsdf_checks.upper_hemisphere_pairs(n, seed=seed)
    a = bsdf_checks.evaluate(source, wi, wo)["eval"].astype(np.float64)
    b = bsdf_checks.evaluate(tabulated, wi, wo)["eval"].astype(np.float64)
    total = float(np.abs(a).sum())
    lum_a, lum_b = a.mean(axis=1), b.mean(axis=1)
    lit = lum_a > ERROR_FLOOR * max(float(lum_a.mean()), 1e-30)
    relative = np.abs(lum_b[lit] - lum_a[lit]) / lum_a[lit]
    return {"pairs": int(n), "l1": float(np.abs(b - a).sum() / total) if total > 0 else float("nan"),
            "albedo_ratio": float(b.sum() / total) if total > 0 else float("nan"),
            "median": float(np.median(relative)) if relative.size else float("nan"),
            "p90": float(np.quantile(relative, 0.9)) if relative.size else float("nan")}
