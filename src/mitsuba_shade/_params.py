"""Reading and validating plugin parameters at load time.

Every check raises :class:`ParameterError` naming the plugin, the parameter,
the offending value and what is allowed (``"PLUGIN: parameter 'NAME' is
VALUE; allowed: ..."``), so that a bad scene fails when it is loaded rather
than producing NaNs, crashes or runaway memory later.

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


class ParameterError(ValueError):
    """A plugin parameter has a value the plugin does not allow."""


def fail(plugin: str, name: str, message: str):
    raise ParameterError(f"{plugin}: parameter '{name}' {message}")


def get_choice(props, plugin: str, name: str, default: str, allowed) -> str:
    """A string parameter restricted to ``allowed`` (case-insensitive)."""
    value = props.get(name, default)
    if not isinstance(value, str) or value.lower() not in allowed:
        fail(plugin, name, f"is {_quoted(value)}; allowed: {', '.join(allowed)}")
    return value.lower()


def _quoted(value) -> str:
    return f"'{value}'" if isinstance(value, str) else repr(value)


def _is_number(value) -> bool:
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
    ok = _is_number(value) and math.isfinite(value)
    if ok:
        ok = (value >= low if low_inclusive else value > low) and (value <= high if high_inclusive else value < high)
    if not ok:
        interval = f"{'[' if low_inclusive else '('}{low:g}, {high:g}{']' if high_inclusive else ')'}"
        fail(plugin, name, f"is {_quoted(value)}; allowed: a finite number in {interval}")
    return float(value)


def get_int(props, plugin: str, name: str, default: int, low: int, high: int) -> int:
    """An integer parameter in [low, high]; an integral float (``4.0``) is accepted."""
    value = props.get(name, default)
    ok = _is_number(value) and math.isfinite(value) and float(value).is_integer() and low <= value <= high
    if not ok:
        fail(plugin, name, f"is {_quoted(value)}; allowed: an integer in [{low}, {high}]")
    return int(value)


def uniform_values(texture) -> np.ndarray | None:
    """Channel values of a texture that is not spatially varying, else ``None``.

    In spectral variants the RGB-to-spectrum mapping makes channel values
    meaningless; there only ``max()`` is available and ``None`` is returned.
    """
    if texture.is_spatially_varying() or mi.is_spectral:
        return None
    si = dr.zeros(mi.SurfaceInteraction3f)
    return np.atleast_1d(np.array(texture.eval(si), dtype=np.float64)).ravel()


def _provided(texture, method: str) -> float | None:
    """``texture.max()`` / ``texture.mean()`` as a float, or ``None`` where the texture does not provide it.

    Mitsuba's base ``Texture`` raises "not implemented" (``checkerboard``), a
    Python texture without the method raises "pure virtual function"; both are
    RuntimeErrors and mean "unknown", never a failure of the plugin.
    """
    try:
        value = getattr(texture, method)()
    except RuntimeError:
        return None
    array = np.array(value, dtype=np.float64)
    return float(np.max(array)) if array.size else None


def texture_max(texture) -> float | None:
    """Largest value a texture takes (over channels), or ``None`` where it cannot be known."""
    values = uniform_values(texture)
    if values is not None:
        return float(values.max())
    return _provided(texture, "max")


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

    Uniform textures are checked per channel; spatially varying ones through
    their ``max()`` where provided (the lower bound of a bitmap is not known).
    """
    values = uniform_values(texture)
    interval = f"{'[' if low_inclusive else '('}{low:g}, {high:g}]"
    if values is not None:
        bad_low = np.any(values < low) if low_inclusive else np.any(values <= low)
        if bad_low or np.any(values > high) or not np.all(np.isfinite(values)):
            fail(plugin, name, f"is {_shown(values)}; allowed: finite values in {interval}")
        return
    top = _provided(texture, "max")
    if top is not None and not (math.isfinite(top) and top <= high):
        fail(plugin, name, f"reaches {top:.4g} (the texture's max); allowed: finite values in {interval}")


def check_nonnegative(plugin: str, name: str, texture) -> None:
    values = uniform_values(texture)
    if values is not None and (np.any(values < 0) or not np.all(np.isfinite(values))):
        fail(plugin, name, f"is {_shown(values)}; allowed: finite values >= 0")
    top = _provided(texture, "max") if values is None else None
    if top is not None and not math.isfinite(top):
        fail(plugin, name, f"reaches {top:g} (the texture's max); allowed: finite values >= 0")


def check_positive(plugin: str, name: str, texture) -> None:
    values = uniform_values(texture)
    if values is not None and (np.any(values <= 0) or not np.all(np.isfinite(values))):
        fail(plugin, name, f"is {_shown(values)}; allowed: finite values > 0")
