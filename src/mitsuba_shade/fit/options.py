"""The plain parsers of fit options.

A bad option is refused with :class:`mitsuba_shade.errors.OptionError`, which
names it by its keyword argument (``init``, ``fix``, ``iterations`` ...); the
command line maps the name to its flag. ``OptionError`` and :func:`flag_names`
are re-exported here for the callers of ``mitsuba_shade.fit``.
"""

from __future__ import annotations

import math

from mitsuba_shade.errors import OptionError, flag_names

__all__ = ["OptionError", "flag_names", "parse_assignments", "parse_names"]


def parse_assignments(text, option: str = "init") -> dict:
    """``"alpha=0.3,eta=0.2:0.9:1.1"`` (or a dict) -> ``{"alpha": 0.3, "eta": [0.2, 0.9, 1.1]}``.

    A value is one number (every channel) or three separated by ``:`` (R:G:B).
    ``option`` names the option in the :class:`OptionError` of a bad item.
    """
    if text is None:
        return {}
    if isinstance(text, dict):
        return dict(text)
    out = {}
    for item in filter(None, (t.strip() for t in str(text).split(","))):
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise OptionError(option, f"'{item}' is not name=value (e.g. alpha=0.3 or eta=0.2:0.9:1.1)")
        try:
            numbers = [float(v) for v in value.split(":")]
        except ValueError:
            raise OptionError(option, f"'{item}': the value must be a number or R:G:B numbers") from None
        if len(numbers) not in (1, 3) or not all(math.isfinite(v) for v in numbers):
            raise OptionError(option, f"'{item}': give one finite number or three (R:G:B)")
        out[name.strip()] = numbers[0] if len(numbers) == 1 else numbers
    return out


def parse_names(text) -> list[str]:
    """``"alpha,eta"`` (or a list) -> ``["alpha", "eta"]``."""
    if text is None:
        return []
    items = text if isinstance(text, (list, tuple, set)) else str(text).split(",")
    return [t.strip() for t in items if t and t.strip()]
