"""The one guard of every web server this package starts (today ``mitsuba-shade view``).

A server bound to 127.0.0.1 is not safe from other web sites by itself. With
DNS rebinding, a page on ``attacker.example`` makes its own name resolve to
127.0.0.1 and then talks to the local server as "same origin": the browser
sends ``Host: attacker.example:PORT`` (and, on a websocket, the matching
``Origin``). Bokeh serves its page for any ``Host``, and its
``allow_websocket_origin`` check lets a websocket through whenever the
``Origin`` equals the ``Host`` (tornado's same-origin rule). So the server
itself checks every request, page, static files and ``/ws`` alike, before it
reaches a handler:

* the ``Host`` header must be one of :attr:`HostGuard.allowed`: the bound
  address, ``localhost`` or ``127.0.0.1``, each with the bound port, or a host
  the user named (``bokeh_server``'s ``host`` and ``extra_hosts``, ``HOST[:PORT]``; a
  host without a port gets the bound port);
* an ``Origin`` header, where the browser sends one (always on a websocket),
  must name one of those same hosts (``Origin: null`` is refused);
* otherwise the answer is ``403 Forbidden`` with a one-line reason.

A request without ``Origin`` (a typed address, ``curl``) is judged by its
``Host`` alone. Serving another machine therefore needs its name given:
``host='0.0.0.0'`` alone answers only ``localhost``/``127.0.0.1``.

Use :func:`bokeh_server` to start a Bokeh server with the guard in place, or
:func:`install` for any other ``tornado.web.Application``. :class:`PeriodicTask`
is the pages' progressive work (a path-traced panel refining) on a document.
"""

from __future__ import annotations

import re
from urllib.parse import urlsplit

#: Hosts always allowed (with the bound port): this machine's loopback names.
LOOPBACK_HOSTS = ("localhost", "127.0.0.1")
#: A host name or IPv4 address as the guard takes it (no IPv6, no wildcard, no user info).
_HOST_NAME = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?")
_DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}


def parse_host_port(text: str, port: int | None = None) -> tuple[str, int]:
    """``(host, port)`` of ``HOST`` or ``HOST:PORT`` (host lower-cased; ``port`` where none is written).

    Raises ``ValueError`` with a one-line reason for anything else (empty, blanks, IPv6, ``*``, a port
    outside 1..65535)."""
    text = str(text).strip()
    host, sep, port_text = text.rpartition(":") if ":" in text else (text, "", "")
    if sep:
        if not port_text.isdigit() or not 0 < int(port_text) < 65536:
            raise ValueError(f"'{text}': the port must be a number in 1..65535")
        port = int(port_text)
    if not _HOST_NAME.fullmatch(host) or ":" in host:
        raise ValueError(f"'{text}' is not a host name or IPv4 address (HOST or HOST:PORT; no IPv6, no wildcard)")
    if port is None:
        raise ValueError(f"'{text}': no port given")
    return host.lower(), port


class HostGuard:
    """Which ``Host`` and ``Origin`` headers a server bound to ``host:port`` answers.

    Parameters
    ----------
    host : the address the server is bound to (``host``)
    port : the port it listens on (the real one, not 0)
    extra : more hosts the user named, ``HOST`` or ``HOST:PORT``
    """

    def __init__(self, host: str, port: int, extra=()):
        names = [parse_host_port(h, port) for h in (host, *LOOPBACK_HOSTS)]
        names += [parse_host_port(h, port) for h in extra]
        #: ``"host:port"`` strings (lower case) this server answers to.
        self.allowed = tuple(dict.fromkeys(f"{h}:{p}" for h, p in names))
        self.port = port

    def _known(self, host: str, port: int) -> bool:
        return f"{host.lower()}:{port}" in self.allowed

    def host_allowed(self, header: str | None) -> bool:
        """Whether a ``Host`` header names this server (no port written: HTTP's default, 80)."""
        if not header:
            return False
        try:
            host, port = parse_host_port(header, 80)
        except ValueError:
            return False
        return self._known(host, port)

    def origin_allowed(self, header: str | None) -> bool:
        """Whether an ``Origin`` header (``scheme://host[:port]``) is a page of this server; none: True."""
        if header is None:
            return True
        try:
            parts = urlsplit(header.strip())
            port = parts.port or _DEFAULT_PORTS.get(parts.scheme.lower())
        except ValueError:  # a port that is not a number
            return False
        if parts.scheme.lower() not in _DEFAULT_PORTS or not parts.hostname or port is None \
                or parts.path not in ("", "/") or parts.username is not None:
            return False
        return self._known(parts.hostname, port)

    def refusal(self, host: str | None, origin: str | None) -> str | None:
        """The one-line reason to refuse a request with these headers, or None to serve it."""
        if not self.host_allowed(host):
            return (f"refused: Host {host!r} is not this server; allowed: {', '.join(self.allowed)} "
                    "(name others as extra hosts of the server)")
        if not self.origin_allowed(origin):
            return f"refused: Origin {origin!r} is another site; allowed: pages of {', '.join(self.allowed)}"
        return None


def install(app, guard: HostGuard) -> None:
    """Put ``guard`` in front of every route of the ``tornado.web.Application`` ``app``: a refused request
    gets ``403`` and its reason, and no handler of ``app`` (page, static file, websocket) sees it."""
    # optional: tornado comes with bokeh, the `view` extra
    from tornado.routing import Matcher, Rule
    from tornado.web import RequestHandler

    class Refused(Matcher):
        def match(self, request):
            reason = guard.refusal(request.headers.get("Host"), request.headers.get("Origin"))
            return None if reason is None else {}

    class Refuse(RequestHandler):
        SUPPORTED_METHODS = ("GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS")

        def prepare(self):
            reason = guard.refusal(self.request.headers.get("Host"), self.request.headers.get("Origin"))
            self.set_status(403)
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.finish((reason or "refused") + "\n")

    app.default_router.rules.insert(0, Rule(Refused(), Refuse))


def bokeh_server(applications, host: str = "127.0.0.1", port: int = 0, extra_hosts=(), io_loop=None):
    """A Bokeh server on ``host:port`` (0: a free port) behind a :class:`HostGuard`, not started.

    ``applications`` maps URL paths to Bokeh ``Application`` objects, as for
    ``bokeh.server.server.Server``. Bokeh's own websocket origin list is set to
    the same hosts. Binding errors (``OSError``, ``socket.gaierror``) propagate
    with nothing left listening. Returns a ``bokeh.server.server.BaseServer``
    (``.port``, ``.start()``, ``.stop()``) whose ``guard`` attribute is the guard.
    """
    # optional: bokeh (and its tornado), the `view` extra
    from bokeh.resources import server_url
    from bokeh.server.server import BaseServer
    from bokeh.server.tornado import BokehTornado
    from bokeh.server.util import bind_sockets
    from tornado.httpserver import HTTPServer
    from tornado.ioloop import IOLoop

    sockets, port = bind_sockets(host, port)
    try:
        guard = HostGuard(host, port, extra_hosts)
        app = BokehTornado(applications, extra_websocket_origins=list(guard.allowed),
                           absolute_url=server_url(host, port))
        install(app, guard)
        http = HTTPServer(app, xheaders=False)
        http.start(1)
        http.add_sockets(sockets)
    except Exception:
        for s in sockets:
            s.close()
        raise
    server = BaseServer(io_loop or IOLoop.current(), app, http)
    server.guard = guard
    return server


__all__ = ["HostGuard", "LOOPBACK_HOSTS", "bokeh_server", "install", "parse_host_port"]


class PeriodicTask:
    """A periodic callback of a Bokeh document that can be started and stopped any number of times.

    ``start`` adds it once however often it is called; ``stop`` removes it, also when Bokeh already
    dropped it (a closed session: ``remove_periodic_callback`` then raises ``ValueError``).
    """

    def __init__(self, doc, callback, period_ms: int):
        self.doc, self.callback, self.period_ms = doc, callback, period_ms
        self._handle = None

    @property
    def running(self) -> bool:
        return self._handle is not None

    def start(self) -> None:
        if self._handle is None:
            self._handle = self.doc.add_periodic_callback(self.callback, self.period_ms)

    def stop(self) -> None:
        if self._handle is not None:
            try:
                self.doc.remove_periodic_callback(self._handle)
            except ValueError:
                pass
            self._handle = None
