"""Argparse ``type`` functions for scripts built on the package (the command line's own, made public).

Examples and benchmarks parse their options with these, so that a bad value is
one line naming what is allowed, as ``mitsuba-shade`` says it.
"""

from __future__ import annotations

import argparse
import math

from mitsuba_shade import server_guard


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


def host_address(text: str) -> str:
    """An argparse ``type``: a host name or an IPv4 address, not empty and without blanks (an empty one
    would reach the socket layer as a ValueError). An IPv6 address is refused: the Bokeh server's list of
    allowed websocket origins takes ``host:port`` entries only, so its page could not connect. Whether
    this machine has the address is known only when the server binds it."""
    host = text.strip()
    if not host or any(c.isspace() or c == "\x00" for c in host):
        raise argparse.ArgumentTypeError(f"expected a host name or address such as 127.0.0.1, got {text!r}")
    if ":" in host:
        raise argparse.ArgumentTypeError(f"'{host}' is an IPv6 address, which the Bokeh server's origin check "
                                         "does not take; give an IPv4 address (127.0.0.1) or a host name")

    try:
        server_guard.parse_host_port(host, 0)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return host


def allowed_host(text: str) -> str:
    """An argparse ``type``: another host the page may be opened as, ``HOST`` or ``HOST:PORT`` (no IPv6, no ``*``)."""
    try:
        server_guard.parse_host_port(text, 0)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text.strip()
