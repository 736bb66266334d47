"""Pure Dr.Jit shading math shared by the BSDF plugins and the rasterizer.

Every function here works in Mitsuba's local shading frame (z = normal,
``wi`` and ``wo`` pointing away from the surface) on whatever array types the
active variant uses. Mitsuba types are looked up as ``mi.X`` *at call time*,
never bound at import, so one module serves every variant: do not add
module-level aliases such as ``Float = mi.Float``.

Modules
-------
lambert   cosine-weighted diffuse lobe (the reference ``diffuse`` BSDF)
phong     Blinn-Phong (n.h) and modified Phong (r.wo) lobes, normalised
microfacet Beckmann/GGX distributions, Smith and V-cavity shadowing, sampling
fresnel   conductor, dielectric and Schlick Fresnel terms
toon      cel-shading bands and the hard highlight band
classic   the classic (OpenGL-style) and toon formulas of the rasterizer
merl      MERL measured tables: Rusinkiewicz half/difference angles, index mapping, lookup

:func:`safe_divide` is the division every module uses where a denominator
can be 0.

**Non-finite values.** Dr.Jit 1.5 made ``dr.minimum``/``dr.maximum`` (and so
``dr.clip``) propagate NaN: ``dr.maximum(x, 0)`` no longer turns a NaN into 0,
and a NaN turned into an integer index (``mi.UInt32(nan)``) is undefined: an
arbitrary value in the LLVM backend, different from one run to the next, an
out-of-bounds gather, or a ``ValueError`` in the scalar variants. The rule of
this package: a clamp that must hold whatever its input is :func:`clamp`
(NaN gives the lower bound, +-inf the bound on its side), an integer index of a
continuous one is :func:`cell_index`, and a value that leaves a BSDF or a
shading model goes through :func:`finite_or_zero`. A plugin answers a NaN or
infinite direction, sample or time with 0 (``eval``, ``pdf``, ``sample``'s
weight and pdf), never with garbage.
"""

import drjit as dr
import mitsuba as mi


def safe_divide(numerator, denominator):
    """``numerator / denominator``, never raising where the denominator is 0.

    For callers that mask the result where the denominator can be 0 (a
    cosine at grazing incidence, ``wo.h`` for ``wo = -wi``). In the scalar
    variants ``mi.Float`` is a Python float and ``x / 0.0`` raises
    ZeroDivisionError (a Dr.Jit scalar vector raises RuntimeError) even where
    the result would be masked out afterwards: there the denominator is
    replaced by 1 where it is 0 and the result is 0. In JIT variants the
    division is plain IEEE arithmetic (inf or NaN only in lanes the caller
    masks), the same kernel as Mitsuba's C++ plugins, so no instruction is
    added per sample.
    """
    if dr.is_jit_v(numerator) or dr.is_jit_v(denominator):
        return numerator / denominator
    nonzero = denominator != 0
    return dr.select(nonzero, numerator / dr.select(nonzero, denominator, 1.0), 0.0)


def clamp(x, low, high=None):
    """``x`` clamped to ``[low, high]``, with NaN mapped to ``low`` (Dr.Jit 1.4's ``dr.clip``).

    ``dr.fmax``/``dr.fmin`` return the other operand where one is NaN, so a NaN
    ``x`` gives ``low`` and +-inf gives the bound on its side. ``high=None``:
    only the lower bound. Works on Python floats and on every Dr.Jit array type.
    """
    x = dr.fmax(x, low)
    return x if high is None else dr.fmin(x, high)


def finite_or_zero(x):
    """``x`` where it is finite, 0 where it is NaN or +-inf (per channel for colours)."""
    return dr.select(dr.isfinite(x), x, 0.0)


def is_finite_vector(v):
    """Mask: all three components of the vector ``v`` are finite."""
    return dr.isfinite(v.x) & dr.isfinite(v.y) & dr.isfinite(v.z)


def cell_index(u, size: int):
    """``floor(u)`` as an ``mi.Int32`` in ``[0, size - 1]``; NaN gives 0, +-inf the end on its side.

    The clamp happens in floating point, *before* the conversion to an
    integer: converting a NaN or a float beyond the int32 range is undefined
    (see the module docstring), so clamping the integer afterwards is too late.
    """
    return mi.Int32(clamp(dr.floor(u), 0.0, float(size - 1)))
