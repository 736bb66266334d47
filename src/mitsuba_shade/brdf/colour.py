"""The sRGB transfer curve (IEC 61966-2-1), both ways: the one copy every tool uses.

``encode`` turns linear values in [0, 1] into the display encoding (PNG
panels, colour pickers, the viewer's images); ``decode`` is its inverse
(a colour picker's ``#rrggbb`` back to a linear reflectance). NumPy in,
NumPy out (a Python float gives a 0-d array; ``float()`` it); values are
clipped to [0, 1] first, and a NaN reads as 0, so no NaN reaches a pixel.
Images written to disk go through ``mi.Bitmap`` (``srgb_gamma=True``),
which applies the same curve.
"""

from __future__ import annotations

import numpy as np

#: Where the curve's linear segment ends, in linear and in encoded values.
LINEAR_KNEE, ENCODED_KNEE = 0.0031308, 0.04045


def encode(linear) -> np.ndarray:
    """Linear values, clipped to [0, 1] (NaN as 0), in the sRGB encoding (float64, same shape)."""
    x = np.clip(np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.where(x <= LINEAR_KNEE, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def decode(encoded) -> np.ndarray:
    """sRGB-encoded values, clipped to [0, 1] (NaN as 0), back to linear (float64, same shape)."""
    c = np.clip(np.nan_to_num(np.asarray(encoded, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.where(c <= ENCODED_KNEE, c / 12.92, np.power((c + 0.055) / 1.055, 2.4))
