"""Reading and validating plugin parameters at load time.

Every check raises :class:`ParameterError` naming the plugin, the parameter,
the offending value and what is allowed (``"PLUGIN: parameter 'NAME' is
VALUE; allowed: ..."``), so that a bad scene fails when it is loaded rather
than producing NaNs, crashes or runaway memory later.

The readers take their default, range and choices from the plugin's
declaration (:mod:`mitsuba_shade.declaration`): :func:`read` reads one declared
parameter, :func:`check` re-checks a texture against its declared range (in
``parameters_changed``). A message is always one line, and names a value it
cannot show (a texture given for a number) by its class, never by its repr
(a nested texture's repr spans lines, and the last line of a loader error is
what a command shows).

Textures: a uniform texture (a number, ``rgb``, ``spectrum``) is checked
value by value. A spatially varying one (``bitmap``, ``checkerboard``, a
Python-defined texture) cannot be inspected texel by texel: its ``max()`` is
checked where the texture provides one (``bitmap`` does; ``checkerboard`` and
most Python textures raise "not implemented", and their range is then
unknown: :func:`texture_max` returns ``None``). The plugins clamp the
parameters whose range they need (exponent, roughness) at evaluation, so an
unknown texture cannot produce a NaN or a negative pdf.
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsuba_shade.errors import ParameterError  # noqa: F401 (raised here; importable from here)


def fail(plugin: str, name: str, message: str):
    """Raise the ParameterError ``"PLUGIN: parameter 'NAME' MESSAGE"``, on one line."""
    raise ParameterError(" ".join(f"{plugin}: parameter '{name}' {message}".split()))


def read_roughness(props, declaration):
    """``(anisotropic, alpha_u, alpha_v)``: a microfacet roughness given as ``alpha`` alone (isotropic:
    ``alpha_u`` and ``alpha_v`` are the same texture) or as ``alpha_u`` and ``alpha_v`` together, as
    Mitsuba's rough plugins take it. One of a pair alone, or both forms at once, is refused naming it."""
    has_u, has_v = "alpha_u" in props, "alpha_v" in props
    if not (has_u or has_v):
        alpha = read(props, declaration, "alpha")
        return False, alpha, alpha
    if not (has_u and has_v):
        fail(declaration.name, "alpha_u" if has_u else "alpha_v",
             "is given without its partner; allowed: both alpha_u and alpha_v, or alpha alone")
    if "alpha" in props:
        fail(declaration.name, "alpha", "is given together with alpha_u/alpha_v; allowed: one of the two forms")
    return True, read(props, declaration, "alpha_u"), read(props, declaration, "alpha_v")


def read(props, declaration, name: str):
    """The value of the declared parameter ``name``, read and checked as its declaration says.

    ``spectrum``/``texture``: a texture (``None`` when not given and the
    declared default is ``None``), its values checked against the declared
    range where they can be known (:func:`check_range`); ``float``/``int``:
    a number in the range; ``bool``; ``string`` with choices (lower-cased);
    ``string``/``file``: a non-empty string. A parameter declared
    ``required`` must be given. Every refusal names the plugin, the
    parameter and what is allowed.
    """
    p = declaration.parameter(name)
    plugin = declaration.name
    if p.required and name not in props:
        fail(plugin, name, f"is missing; allowed: {p.allowed()}")
    if p.kind in ("spectrum", "texture"):
        if p.default is None and name not in props:
            return None
        texture = get_texture(props, plugin, name, p.default, unbounded=p.unbounded)
        check(declaration, name, texture)
        return texture
    if p.kind == "bool":
        return get_bool(props, plugin, name, p.default)
    if p.choices is not None:
        return get_choice(props, plugin, name, p.default, p.choices)
    if p.kind in ("string", "file"):
        value = props.get(name, p.default)
        if not isinstance(value, str) or not value:
            fail(plugin, name, f"is {_quoted(value)}; allowed: {p.allowed()}")
        return value
    low, high = (p.range.low, p.range.high) if p.range is not None else (-math.inf, math.inf)
    if p.kind == "int":
        return get_int(props, plugin, name, p.default, low, high)
    return get_float(props, plugin, name, p.default, low, high,
                     low_inclusive=p.range is None or not p.range.low_open,
                     high_inclusive=p.range is None or not p.range.high_open)


def check(declaration, name: str, texture) -> None:
    """Values of ``texture`` within the declared range of ``name`` (where they can be known)."""
    p = declaration.parameter(name)
    if p.range is not None and texture is not None:
        check_range(declaration.name, name, texture, p.range.low, p.range.high, low_inclusive=not p.range.low_open)


def get_choice(props, plugin: str, name: str, default: str, allowed) -> str:
    """A string parameter restricted to ``allowed`` (case-insensitive)."""
    value = props.get(name, default)
    if not isinstance(value, str) or value.lower() not in allowed:
        fail(plugin, name, f"is {_quoted(value)}; allowed: {', '.join(allowed)}")
    return value.lower()


def describe(value) -> str:
    """A value for a one-line message: a string quoted, a Mitsuba object by its class."""
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, mi.Object):
        kind = "a texture" if isinstance(value, mi.Texture) else "an object"
        return f"{kind} ({value.class_name()})"
    return " ".join(repr(value).split())


_quoted = describe


def is_number(value) -> bool:
    # bool is an int in Python, but true/false for a number is a mistake, not a value.
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def get_bool(props, plugin: str, name: str, default: bool) -> bool:
    """A boolean parameter: XML ``<boolean>`` or a Python ``bool``, nothing else.

    A string ("false") or a number would otherwise be taken by its truth value,
    so ``"false"`` would silently mean True.
    """
    value = props.get(name, default)
    if not isinstance(value, bool):
        fail(plugin, name, f"is {_quoted(value)}; allowed: true or false (a boolean, e.g. "
             f"<boolean name=\"{name}\" value=\"false\"/>)")
    return value


def get_float(props, plugin: str, name: str, default: float, low: float, high: float,
              low_inclusive: bool = True, high_inclusive: bool = True) -> float:
    """A finite float parameter in the interval [low, high] (ends as given)."""
    value = props.get(name, default)
    ok = is_number(value) and math.isfinite(value)
    if ok:
        ok = (value >= low if low_inclusive else value > low) and (value <= high if high_inclusive else value < high)
    if not ok:
        interval = f"{'[' if low_inclusive else '('}{low:g}, {high:g}{']' if high_inclusive else ')'}"
        fail(plugin, name, f"is {_quoted(value)}; allowed: a finite number in {interval}")
    return float(value)


def get_int(props, plugin: str, name: str, default: int, low: int, high: int) -> int:
    """An integer parameter in [low, high]; an integral float (``4.0``) is accepted."""
    value = props.get(name, default)
    ok = is_number(value) and math.isfinite(value) and float(value).is_integer() and low <= value <= high
    if not ok:
        fail(plugin, name, f"is {_quoted(value)}; allowed: an integer in [{low}, {high}]")
    return int(value)


def get_texture(props, plugin: str, name: str, default=None, unbounded: bool = False):
    """A texture parameter (a number, ``rgb``, ``spectrum`` or any texture plugin).

    Mitsuba's own "wrong type" error (a string or a bool given for a texture)
    names the property but not the plugin; it becomes a ParameterError in the
    usual form. ``unbounded`` reads values outside [0, 1] (exponent, IORs).
    """
    getter = props.get_unbounded_texture if unbounded else props.get_texture
    try:
        return getter(name) if default is None else getter(name, default)
    except RuntimeError as exc:
        if "wrong type" not in str(exc):
            raise
        value = props.get(name)
        fail(plugin, name, f"is {_quoted(value)} (a {type(value).__name__}); allowed: a number, "
             "an rgb or spectrum, or a texture")


def uniform_values(texture) -> np.ndarray | None:
    """Channel values of a texture that is not spatially varying, else ``None``.

    In spectral variants the RGB-to-spectrum mapping makes channel values
    meaningless; there only ``max()`` is available and ``None`` is returned,
    except for a plain number (``uniform``, the same value at every
    wavelength), whose one value is exact: without it a lower bound (a
    negative ``alpha`` or ``rate``, an ``exponent`` of 0) went unchecked there.
    """
    if texture.is_spatially_varying():
        return None
    if mi.is_spectral:
        if texture.class_name() != "UniformSpectrum":
            return None
        return np.atleast_1d(np.array(texture.eval_1(dr.zeros(mi.SurfaceInteraction3f)), dtype=np.float64)).ravel()
    si = dr.zeros(mi.SurfaceInteraction3f)
    return np.atleast_1d(np.array(texture.eval(si), dtype=np.float64)).ravel()


def _provided(texture, method: str) -> float | None:
    """``texture.max()`` / ``texture.mean()`` as a float, or ``None`` where the texture does not provide it.

    Mitsuba's base ``Texture`` raises "not implemented" (``checkerboard``, and
    ``bitmap``'s ``max()``), a Python texture without the method raises "pure
    virtual function"; both are RuntimeErrors and mean "unknown", never a
    failure of the plugin.
    """
    try:
        value = getattr(texture, method)()
    except RuntimeError:
        return None
    array = np.array(value, dtype=np.float64)
    return float(np.max(array)) if array.size else None


#: Largest bitmap whose texels are all evaluated at load in the scalar variants
#: (one Python call per texel there); larger ones count as of unknown range.
SCALAR_BITMAP_TEXELS = 1 << 16


def _bitmap_range(texture) -> tuple[float, float] | None:
    """``(min, max)`` over the texels of a ``bitmap`` texture, or ``None``.

    Mitsuba's bitmap provides no ``max()``, but its texels can be evaluated:
    the texture at each texel centre is that texel's value (bilinear and
    nearest filtering alike), and filtering only forms convex combinations of
    texels, so these bound every value it takes. Spectral variants store
    spectral coefficients, not values: ``None`` there.
    """
    if mi.is_spectral or not texture.class_name().startswith("BitmapTexture"):
        return None
    params = mi.traverse(texture)
    if "data" not in params.keys() or "to_uv" not in params.keys():
        return None
    shape = np.array(params["data"]).shape
    height, width = shape[0], shape[1]
    count = height * width
    if not dr.is_jit_v(mi.Float) and count > SCALAR_BITMAP_TEXELS:
        return None
    to_uv = np.array(params["to_uv"].matrix, dtype=np.float64).reshape(3, 3)
    j, i = np.mgrid[0:height, 0:width]
    centres = np.stack([(i.ravel() + 0.5) / width, (j.ravel() + 0.5) / height, np.ones(count)])
    uv = np.linalg.solve(to_uv, centres)[:2]  # the surface uv that maps onto each texel centre
    if dr.is_jit_v(mi.Float):
        si = dr.zeros(mi.SurfaceInteraction3f, count)
        si.uv = mi.Point2f(mi.Float(uv[0].astype(np.float32)), mi.Float(uv[1].astype(np.float32)))
        values = np.array(texture.eval(si), dtype=np.float64)
    else:
        si = dr.zeros(mi.SurfaceInteraction3f)
        values = []
        for u, v in uv.T:
            si.uv = mi.Point2f(float(u), float(v))
            values.append(np.array(texture.eval(si), dtype=np.float64).ravel())
        values = np.array(values)
    return float(values.min()), float(values.max())


def texture_range(texture) -> tuple[float | None, float | None] | None:
    """``(min, max)`` of the values a texture takes, as far as they can be known.

    Uniform textures: their channel values. ``bitmap``: over its texels
    (:func:`_bitmap_range`). Other textures: ``(None, max())`` where they
    provide a ``max()``; a texture with a ``value_range()`` method (``timevarying``:
    over all times) gives its own. ``None`` where nothing is known (``checkerboard``,
    most Python textures).
    """
    values = uniform_values(texture)
    if values is not None:
        return float(values.min()), float(values.max())
    bitmap = _bitmap_range(texture)
    if bitmap is not None:
        return bitmap
    own = getattr(texture, "value_range", None)  # a texture that knows its range (timevarying: over all times)
    if callable(own):
        return own()
    top = _provided(texture, "max")
    return None if top is None else (None, top)


def texture_max(texture) -> float | None:
    """Largest value a texture takes (over channels), or ``None`` where it cannot be known."""
    known = texture_range(texture)
    return None if known is None else known[1]


def texture_mean(texture) -> float | None:
    """Mean value of a texture (over channels and texels), or ``None`` where it cannot be known."""
    values = uniform_values(texture)
    if values is not None:
        return float(values.mean())
    return _provided(texture, "mean")


def _shown(values: np.ndarray) -> str:
    """Channel values for a message: one number when all channels agree."""
    return f"{values[0]:g}" if np.all(values == values[0]) else str([float(v) for v in values])


def check_range(plugin: str, name: str, texture, low: float, high: float, low_inclusive: bool = True) -> None:
    """Values of ``texture`` finite and in [low, high] (or (low, high]) where they can be known.

    Uniform textures are checked per channel, bitmaps over their texels, other
    textures through their ``max()`` where they provide one (upper bound only).
    """
    values = uniform_values(texture)
    interval = f"{'[' if low_inclusive else '('}{low:g}, {high:g}]"
    if values is not None:
        bad_low = np.any(values < low) if low_inclusive else np.any(values <= low)
        if bad_low or np.any(values > high) or not np.all(np.isfinite(values)):
            fail(plugin, name, f"is {_shown(values)}; allowed: finite values in {interval}")
        return
    known = texture_range(texture)
    if known is None:
        return
    bottom, top = known
    if bottom is not None and not (math.isfinite(bottom) and (bottom >= low if low_inclusive else bottom > low)):
        fail(plugin, name, f"reaches {bottom:.4g} (the texture's min); allowed: finite values in {interval}")
    if not (math.isfinite(top) and top <= high):
        fail(plugin, name, f"reaches {top:.4g} (the texture's max); allowed: finite values in {interval}")


def check_nonnegative(plugin: str, name: str, texture) -> None:
    check_range(plugin, name, texture, 0.0, math.inf)


def check_positive(plugin: str, name: str, texture) -> None:
    check_range(plugin, name, texture, 0.0, math.inf, low_inclusive=False)
