"""What every figure-writing tool shares: matplotlib on the Agg backend, and linear images shown in sRGB.

matplotlib is the optional ``plot`` extra, so it is imported here, when a
figure is drawn, never at module import.
"""

from __future__ import annotations

import numpy as np

from mitsuba_shade.brdf import colour
from mitsuba_shade.io import InputError


def pyplot(purpose: str = "figures"):
    """``matplotlib.pyplot`` on the non-interactive Agg backend, or an InputError naming the extra to install."""
    try:
        import matplotlib  # optional: the `plot` extra
    except ImportError:
        raise InputError(f"the {purpose} need matplotlib, which is not installed; "
                         "install it with pip install 'mitsuba-shade[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # optional: the `plot` extra, after the Agg backend is chosen

    return plt


def srgb(linear) -> np.ndarray:
    """Linear radiance, clipped to [0, 1], encoded with the sRGB transfer curve for display (``imshow``)."""
    return colour.encode(linear)
