"""Reading and validating plugin parameters at load time.

Every check raises :class:`ParameterError` naming the plugin, the parameter,
the offending value and what is allowed, so that a bad scene fails when it is
loaded rather than producing NaNs later. Values of spatially varying textures
cannot all be inspected; their ``max()`` is checked where a bound exists.
"""

from __future__ import annotations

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
        fail(plugin, name, f"is '{value}'; allowed: {', '.join(allowed)}")
    return value.lower()


def uniform_values(texture) -> np.ndarray | None:
    """Channel values of a texture that is not spatially varying, else ``None``.

    In spectral variants the RGB-to-spectrum mapping makes channel values
    meaningless; there only ``max()`` is available and ``None`` is returned.
    """
    if texture.is_spatially_varying() or mi.is_spectral:
        return None
    si = dr.zeros(mi.SurfaceInteraction3f)
    return np.atleast_1d(np.array(texture.eval(si), dtype=np.float64)).ravel()


def texture_max(texture) -> float:
    """Largest value a texture takes (per channel for uniform RGB ones)."""
    values = uniform_values(texture)
    if values is not None:
        return float(values.max())
    return float(np.max(np.array(texture.max(), dtype=np.float64)))


def _shown(values: np.ndarray) -> str:
    """Channel values for a message: one number when all channels agree."""
    return f"{values[0]:g}" if np.all(values == values[0]) else str([float(v) for v in values])


def check_nonnegative(plugin: str, name: str, texture) -> None:
    values = uniform_values(texture)
    if values is not None and (np.any(values < 0) or not np.all(np.isfinite(values))):
        fail(plugin, name, f"is {_shown(values)}; allowed: finite values >= 0")


def check_positive(plugin: str, name: str, texture) -> None:
    values = uniform_values(texture)
    if values is not None and (np.any(values <= 0) or not np.all(np.isfinite(values))):
        fail(plugin, name, f"is {_shown(values)}; allowed: finite values > 0")
