"""Argparse ``type`` functions for scripts built on the package (the command line's own, made public).

Examples and benchmarks parse their options with these, so that a bad value is
one line naming what is allowed, as ``mitsuba-shade`` says it.
"""

from __future__ import annotations

import argparse
import math


def bounded_int(low: int, high: int):
    """An argparse ``type``: an integer in ``[low, high]``, else a one-line error saying so."""

    def parse(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer from {low} to {high}, got '{text}'") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be from {low} to {high}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def finite_float(text: str) -> float:
    """An argparse ``type``: a finite float (refuses nan and inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got '{text}'")
    return value


__all__ = ["bounded_int", "finite_float"]
