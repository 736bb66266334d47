"""Refusing a bad option of a library call, in the library's words, and the plain parsers of fit options.

A library function refuses a bad option with :class:`OptionError`, which
names the option by its keyword argument (``init``, ``fix``, ``iterations``,
``keys`` ...), never by a command-line flag: the message is
``"OPTION: WHY"``; other options the reason mentions are written
``{name}`` in it and listed in ``mentions``. A command that exposes the option under a flag wraps its
library call in :func:`flag_names`, which re-raises the error as an
``InputError`` whose message starts with the flag (``--init: WHY``).
"""

from __future__ import annotations

import math
from contextlib import contextmanager

from mitsuba_shade.io import InputError


class OptionError(InputError):
    """An option of a library call is refused.

    ``option`` is the keyword argument's name, ``detail`` why (and what is
    allowed); ``str(error)`` is ``"OPTION: DETAIL"``.
    """

    def __init__(self, option: str, detail: str, mentions: tuple[str, ...] = ()):
        self.option, self.detail, self.mentions = option, detail, tuple(mentions)
        super().__init__(self.text({}))

    def text(self, flags: dict) -> str:
        """The message with ``option`` and each ``{name}`` of ``mentions`` in ``detail`` written as
        ``flags`` names them (a name missing from ``flags`` is written as it is)."""
        detail = self.detail
        for name in self.mentions:
            detail = detail.replace("{" + name + "}", flags.get(name, name))
        return f"{flags.get(self.option, self.option)}: {detail}"


@contextmanager
def flag_names(flags: dict):
    """Re-raise an :class:`OptionError` of the block as an ``InputError`` that names the option's flag.

    ``flags``: option name -> flag (``{"init": "--init", "learning_rate": "--learning-rate"}``); an
    option that is not in ``flags`` keeps its name. Other options that the detail mentions
    (``OptionError.mentions``) are rewritten the same way.
    """
    try:
        yield
    except OptionError as exc:
        raise InputError(exc.text(flags)) from None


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
