"""The checks as a public API: for a user's own test suite, no CLI needed.

Stable names::

    from mitsuba_shade.testing import (check_bsdf, assert_bsdf_valid, assert_bsdf_equal,
                                       render_batches, assert_render_matches)

* :func:`check_bsdf` runs the checks of ``mitsuba-shade verify SPEC`` on one
  BSDF in the active variant and returns a report;
  :func:`assert_bsdf_valid` raises :class:`BSDFCheckError` on any failed check.
* :func:`assert_bsdf_equal` compares two BSDFs' eval, pdf and sample.
* :func:`render_batches` renders a scene as independent batches (mean and
  batch variance); :func:`assert_render_matches` applies ``regress``'s
  statistical test (per-pixel Welch t-test, Šidák level) to two such renders
  and raises :class:`RenderMismatchError` with the p-values and the mask of
  failing pixels.

A BSDF may be given loaded (``mi.load_dict(...)``), as a ``load_dict``
dictionary, or as a ``"TYPE:name=value,..."`` string. Example::

    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    from mitsuba_shade.testing import assert_bsdf_valid
    assert_bsdf_valid({"type": "diffuse", "reflectance": 0.5}, checks=["chi2", "weight", "energy"])
"""

from __future__ import annotations

from pathlib import Path

import mitsuba as mi
import numpy as np

from mitsuba_shade import io
from mitsuba_shade.compare import regress, verify
from mitsuba_shade.errors import BSDFCheckError, RenderMismatchError  # noqa: F401 (public here)
from mitsuba_shade.io import atomic_output, write_image

from mitsuba_shade.compare.verify import CHECKS, SMALL, BSDFReport, CheckResult, Sizes  # noqa: F401 (public)

__all__ = ["CHECKS", "SMALL", "BSDFCheckError", "BSDFReport", "CheckResult", "RenderMismatchError", "Sizes",
           "assert_bsdf_equal", "assert_bsdf_valid", "assert_render_matches", "check_bsdf", "render_batches"]


def _as_bsdf(bsdf):
    if isinstance(bsdf, str):
        return verify.read_bsdf_text(bsdf).load()
    if isinstance(bsdf, dict):
        return mi.load_dict(bsdf)
    return bsdf


def check_bsdf(bsdf, checks=None, *, reference=None, claims=None, sizes: Sizes | None = None,
               rtol: float = 1e-4, keep_dir=None) -> BSDFReport:
    """The checks of :data:`CHECKS` on ``bsdf`` in the active variant (see
    :func:`mitsuba_shade.compare.verify.check_bsdf`); ``sizes=SMALL`` for fast unit tests."""
    return verify.check_bsdf(_as_bsdf(bsdf), checks=checks, reference=None if reference is None else _as_bsdf(reference),
                             claims=claims, sizes=sizes or Sizes(), rtol=rtol,
                             keep_dir=None if keep_dir is None else Path(keep_dir))


def assert_bsdf_valid(bsdf, checks=None, **kwargs) -> BSDFReport:
    """:func:`check_bsdf`, raising :class:`BSDFCheckError` if any check fails; returns the report."""
    report = check_bsdf(bsdf, checks, **kwargs)
    if not report.passed:
        raise BSDFCheckError(report)
    return report


def assert_bsdf_equal(a, b, rtol: float = 1e-4, sizes: Sizes | None = None) -> BSDFReport:
    """Raise :class:`BSDFCheckError` unless ``a``'s eval, pdf and sample equal ``b``'s within ``rtol``
    (relative, absolute below 1e-4); the message names the (theta_i, theta_o) where they differ most."""
    return assert_bsdf_valid(a, ["reference"], reference=b, rtol=rtol, sizes=sizes)


def render_batches(scene, spp: int = 16, batches: int = 8, seed: int = 0) -> np.ndarray:
    """Render ``scene`` as ``batches`` independent renders of ``spp / batches`` samples each.

    Parameters
    ----------
    scene : a loaded ``mi.Scene``, a scene file path, or a ``load_dict`` dictionary
    spp : total samples per pixel, a multiple of ``batches`` (>= 2)
    seed : batch ``b`` uses seed ``seed + b * 104729``

    Returns
    -------
    (h, w, 2c) float32
        The mean image, then the variance of one batch's mean, channels side
        by side (the layout :func:`assert_render_matches` reads).
    """
    if batches < 2 or spp < batches or spp % batches:
        raise ValueError(f"spp ({spp}) must be a multiple of batches ({batches}), and batches >= 2")
    if isinstance(scene, (str, Path)):
        scene = io.load_scene(scene)
    elif isinstance(scene, dict):
        scene = mi.load_dict(scene)
    images = np.stack([np.asarray(io.render(scene, spp=spp // batches, seed=seed + b * regress.SEED_STRIDE),
                                  np.float64)[..., :3] for b in range(batches)])
    return np.concatenate([images.mean(0), images.var(0, ddof=1)], axis=-1).astype(np.float32)


def _read_batches(value, name):
    if isinstance(value, (str, Path)):
        try:
            value = np.array(mi.Bitmap(str(value)), np.float64)
        except Exception as exc:  # noqa: BLE001  (Mitsuba's reader raises RuntimeError subclasses)
            raise ValueError(f"{name} '{value}' cannot be read: {exc}") from None
    value = np.asarray(value, np.float64)
    if value.ndim != 3 or value.shape[-1] % 2:
        raise ValueError(f"{name} must be (h, w, 2c): mean and batch variance side by side "
                         f"(render it with render_batches), got shape {value.shape}")
    return value


def write_batches(path, array) -> Path:
    """Write a :func:`render_batches` array as a multi-channel EXR (atomically; overwrites)."""
    c = array.shape[-1] // 2
    names = (["R", "G", "B"] if c == 3 else [f"C{i}" for i in range(c)])
    channels = names + [f"batchvar.{n}" for n in names]
    bitmap = mi.Bitmap(np.ascontiguousarray(array, np.float32), mi.Bitmap.PixelFormat.MultiChannel, channels)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path, force=True) as tmp:
        bitmap.write(str(tmp))
    return path


def assert_render_matches(image, reference, batches: int = 8, reference_batches: int | None = None,
                          out=None, name: str = "render") -> None:
    """Raise :class:`RenderMismatchError` unless ``image`` equals ``reference`` up to noise.

    ``image``, ``reference`` : :func:`render_batches` arrays ``(h, w, 2c)`` or
    EXR files of them (:func:`write_batches`). The test is ``regress``'s: a
    Welch t-test per pixel-channel on the batch means, each at the level that
    keeps the chance of any false alarm at 1% (Šidák); the render fails where
    more than 0.25% of the pixel-channels are below it. With ``out`` (a folder)
    a failure writes ``NAME.obtained``, ``.reference``, ``.difference`` and
    ``.p_value`` (``-log10 p``) as EXR and PNG there and names them.
    """
    test, ref = _read_batches(image, "image"), _read_batches(reference, "reference")
    if test.shape != ref.shape:
        raise ValueError(f"image is {test.shape[1]}x{test.shape[0]}, reference {ref.shape[1]}x{ref.shape[0]} "
                         f"({test.shape[-1]} vs {ref.shape[-1]} channels): a changed film is a stale reference")
    c = test.shape[-1] // 2
    p_values = regress.welch_p_values(test[..., :c], test[..., c:], batches, ref[..., :c], ref[..., c:],
                                      reference_batches or batches)
    failing, allowed = regress.pixels_off(p_values)
    if failing <= allowed:
        return
    level = regress.pixel_level(p_values.size)
    mask = (p_values < level).any(axis=-1)
    p = regress.sidak(p_values)
    files = {}
    if out is not None:
        files = write_failure_pictures(Path(out), name, test[..., :c], ref[..., :c], p_values, level,
                                       np.sqrt(test[..., c:] / batches + ref[..., c:] / (reference_batches or batches)))
    listing = "".join(f"\n  {kind}: {path}" for kind, path in files.items())
    raise RenderMismatchError(
        f"{name}: {failing} of {p_values.size} pixel-channels differ from the reference beyond noise "
        f"(allowed {allowed}; per-test level {level:.1e}; Sidak p {p:.3g}); {int(mask.sum())} pixels in the mask"
        + listing, p_values, mask, failing, allowed, p, files)


def write_failure_pictures(out: Path, name: str, image, reference, p_values, level: float,
                           standard_error) -> dict:
    """``obtained``, ``reference``, ``difference`` (|mean difference|) and ``p_value`` (-log10 p of each
    pixel's most significant channel) as ``NAME.KIND.exr`` and ``.png`` in ``out``; returns ``{kind: exr path}``.

    The PNGs of the two maps are on ``regress``'s fixed false-colour scale, tied to what the test judges:
    the p-value map's blue is the per-test ``level`` (-log10), the difference's is the median standard
    error of the difference of the means (``standard_error``, per pixel-channel) times 3."""
    out.mkdir(parents=True, exist_ok=True)
    difference = np.abs(image - reference)
    significance = -np.log10(np.maximum(p_values.min(axis=-1), 1e-300))
    data = {"obtained": image, "reference": reference, "difference": difference,
            "p_value": significance[..., None].repeat(3, axis=-1)}
    noise = float(np.median(np.nan_to_num(standard_error)))
    looks = {"obtained": image, "reference": reference,
             "difference": regress.false_colour(difference.max(axis=-1), 3 * noise if noise > 0 else 1e-6),
             "p_value": regress.false_colour(significance, -np.log10(level))}
    files = {}
    for kind in data:
        exr = out / f"{name}.{kind}.exr"
        write_image(exr, np.nan_to_num(data[kind]).astype(np.float32), force=True)
        write_image(out / f"{name}.{kind}.png", np.clip(np.nan_to_num(looks[kind]), 0, None).astype(np.float32),
                    force=True)
        files[kind] = str(exr)
    return files
