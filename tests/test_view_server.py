"""The web servers' guard against other sites (DNS rebinding): :mod:`mitsuba_shade.server_guard`.

Real servers and real HTTP: ``http.client`` requests with a chosen ``Host`` header, and raw websocket
upgrade requests on ``/ws`` carrying the session token the page gave. A rebinding page on
``attacker.example`` (resolved to 127.0.0.1) sends ``Host: attacker.example:PORT`` and, on the websocket,
``Origin: http://attacker.example:PORT``; that must get 403, the right names 200 and 101.

The negative control starts the same Bokeh application with plain ``bokeh.server.server.Server`` and the
origin list the viewer used to pass: the attacker's page and websocket get through there (200, 101), so
these requests do detect the hole. The end-to-end test runs ``mitsuba-shade view`` as a user would.
"""

from __future__ import annotations

import asyncio
import base64
import http.client
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading

import pytest

from mitsuba_shade import server_guard

ATTACKER = "attacker.example"
#: Seconds to wait for a server's answer (the viewer builds its page on each GET).
PATIENCE = 60


def need_bokeh():
    from test_view_data import need_bokeh as need

    need()


def get_page(port: int, host: str, origin: str | None = None):
    """``(status, body)`` of ``GET /`` sent to 127.0.0.1:port with this ``Host`` (and ``Origin``)."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=PATIENCE)
    try:
        connection.putrequest("GET", "/", skip_host=True)
        connection.putheader("Host", host)
        if origin is not None:
            connection.putheader("Origin", origin)
        connection.endheaders()
        response = connection.getresponse()
        return response.status, response.read().decode("utf-8", "replace")
    finally:
        connection.close()


def token_of(body: str) -> str:
    match = re.search(r'"token":\s*"([^"]+)"', body)
    assert match, "the page carries no session token"
    return match.group(1)


def websocket_status(port: int, host: str, origin: str, token: str) -> int:
    """The status of a raw websocket upgrade on /ws (101: the session is live)."""
    key = base64.b64encode(os.urandom(16)).decode()
    request = (f"GET /ws HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Protocol: bokeh, {token}\r\nOrigin: {origin}\r\n\r\n")
    with socket.create_connection(("127.0.0.1", port), timeout=PATIENCE) as s:
        s.sendall(request.encode())
        answer = b""
        while b"\r\n" not in answer:
            chunk = s.recv(4096)
            if not chunk:
                break
            answer += chunk
    return int(answer.split(b" ", 2)[1])


def _in_thread(make):
    """Start ``make(io_loop)``'s server on an IOLoop of its own thread; returns ``(server, loop)``."""
    started: queue.Queue = queue.Queue()

    def main():
        asyncio.set_event_loop(asyncio.new_event_loop())
        from tornado.ioloop import IOLoop

        loop = IOLoop.current()
        try:
            server = make(loop)
            server.start()
        except Exception as exc:  # reported to the test
            started.put(exc)
            return
        started.put((server, loop))
        loop.start()

    threading.Thread(target=main, daemon=True).start()
    result = started.get(timeout=PATIENCE)
    if isinstance(result, Exception):
        raise result
    return result


def _stop(server, loop):
    loop.add_callback(lambda: (server.stop(), loop.stop()))


def _tiny_application():
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler
    from bokeh.models import Div

    return Application(FunctionHandler(lambda doc: doc.add_root(Div(text="a page"))))


@pytest.fixture(scope="module")
def guarded():
    """A Bokeh server started as every server of the package is (server_guard.bokeh_server)."""
    need_bokeh()
    server, loop = _in_thread(lambda loop: server_guard.bokeh_server(
        {"/": _tiny_application()}, "127.0.0.1", 0, extra_hosts=["viewer.lan", "other.lan:1"], io_loop=loop))
    yield server.port
    _stop(server, loop)


@pytest.fixture(scope="module")
def unguarded():
    """The negative control: the same application behind plain Bokeh with the old origin list."""
    need_bokeh()
    from bokeh.server.server import Server

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    origins = [f"127.0.0.1:{port}", f"localhost:{port}"]
    server, loop = _in_thread(lambda loop: Server({"/": _tiny_application()}, address="127.0.0.1", port=port,
                                                  allow_websocket_origin=origins, io_loop=loop))
    yield port
    _stop(server, loop)


# ---------------------------------------------------------------------------
# the rule itself


def test_guard_rule_names_and_ports():
    """The bound address, localhost and 127.0.0.1 with the bound port, and the named hosts (their port or
    the bound one); any other name, port, scheme, or a missing/`null` header is refused. Catches a rule
    that compares names without the port, or lets an absent Host through."""
    guard = server_guard.HostGuard("127.0.0.1", 5006, ["Viewer.LAN", "other.lan:8080"])
    for host in ("127.0.0.1:5006", "localhost:5006", "LOCALHOST:5006", "viewer.lan:5006", "other.lan:8080"):
        assert guard.refusal(host, None) is None, host
        assert guard.refusal(host, f"http://{host}") is None, host
    for host in (f"{ATTACKER}:5006", "127.0.0.1:5007", "localhost", "other.lan:5006", "[::1]:5006", "",
                 None, "127.0.0.1:5006:1", "127.0.0.1.:5006"):
        assert "Host" in guard.refusal(host, None), host
    for origin in (f"http://{ATTACKER}:5006", "null", "file://", "http://127.0.0.1:5007", "http://127.0.0.1",
                   "ftp://127.0.0.1:5006", "http://x@127.0.0.1:5006", "http://127.0.0.1:abc"):
        assert "Origin" in guard.refusal("127.0.0.1:5006", origin), origin
    assert guard.refusal("localhost:80", None) is not None
    assert server_guard.HostGuard("localhost", 80).refusal("localhost", "http://localhost") is None  # port 80


@pytest.mark.parametrize("text", ["", " ", "*", "::1", "a b", "host:0", "host:70000", "host:x", "-bad"])
def test_named_hosts_are_checked(text):
    with pytest.raises(ValueError):
        server_guard.parse_host_port(text, 1)


# ---------------------------------------------------------------------------
# a real server


def test_foreign_host_is_refused_page_and_websocket(guarded):
    """DNS rebinding: the attacker's Host gets 403 for the page, and its websocket (Origin = Host, which
    Bokeh's own check lets through) 403 too; the right names get 200 and 101 with a real session token."""
    port = guarded
    status, body = get_page(port, f"127.0.0.1:{port}")
    assert status == 200
    token = token_of(body)
    for host in (f"localhost:{port}", f"viewer.lan:{port}", "other.lan:1"):
        assert get_page(port, host)[0] == 200, host
    assert websocket_status(port, f"127.0.0.1:{port}", f"http://127.0.0.1:{port}", token) == 101

    status, body = get_page(port, f"{ATTACKER}:{port}")
    assert status == 403 and "not this server" in body and "\n" == body[-1] and body.count("\n") == 1
    evil = f"{ATTACKER}:{port}"
    assert websocket_status(port, evil, f"http://{evil}", token) == 403
    # the right Host, but a foreign page's Origin (a cross-site websocket or POST)
    assert websocket_status(port, f"127.0.0.1:{port}", f"http://{evil}", token) == 403
    assert get_page(port, f"127.0.0.1:{port}", origin=f"http://{evil}")[0] == 403
    assert get_page(port, f"127.0.0.1:{port + 1}")[0] == 403  # the bound name with another port


def test_negative_control_plain_bokeh_lets_the_attacker_in(unguarded):
    """Without the guard (the viewer's server before the fix): the attacker's page is served and its
    websocket whose Origin equals its Host is accepted. Shows the requests above can see the hole."""
    port = unguarded
    evil = f"{ATTACKER}:{port}"
    status, body = get_page(port, evil)
    assert status == 200
    assert websocket_status(port, evil, f"http://{evil}", token_of(body)) == 101


# ---------------------------------------------------------------------------
# the viewer as a user starts it


def test_view_command_refuses_other_sites():
    """``mitsuba-shade view --port 0 --allow-websocket-origin viewer.lan``: the page and /ws refuse the
    attacker's Host (403), serve 127.0.0.1, localhost and the named host (200, 101), say which names they
    answer, and stop on Ctrl-C with status 0."""
    need_bokeh()
    process = subprocess.Popen([sys.executable, "-m", "mitsuba_shade.cli", "view", "diffuse", "--port", "0",
                                "--no-browser", "--allow-websocket-origin", "viewer.lan"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    ready = threading.Event()

    def read():
        for line in process.stdout:
            lines.append(line)
            if "answering only" in line:
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        assert ready.wait(120), "".join(lines)
        port = int(re.search(r"http://127\.0\.0\.1:(\d+)/", "".join(lines)).group(1))
        assert f"viewer.lan:{port}" in lines[-1] and f"localhost:{port}" in lines[-1]
        evil = f"{ATTACKER}:{port}"
        assert get_page(port, evil)[0] == 403
        status, body = get_page(port, f"localhost:{port}")
        assert status == 200
        token = token_of(body)
        assert websocket_status(port, evil, f"http://{evil}", token) == 403
        assert websocket_status(port, f"viewer.lan:{port}", f"http://viewer.lan:{port}", token) == 101
    finally:
        process.send_signal(signal.SIGINT)
        try:
            code = process.wait(60)
        except subprocess.TimeoutExpired:
            process.kill()
            raise
    assert code == 0, process.stderr.read()


@pytest.mark.parametrize("argv, message", [
    (["--allow-websocket-origin", "*"], "argument --allow-websocket-origin: '*' is not a host name"),
    (["--allow-websocket-origin", "a.lan:99999"], "the port must be a number in 1..65535"),
    (["--host", "bad_name"], "argument --host: 'bad_name' is not a host name"),
])
def test_bad_host_names_are_one_line(argv, message, capsys):
    """A wildcard (which would switch the guard off) or a malformed name: one line, exit status 2."""
    from mitsuba_shade.cli import main

    assert main(["view", "--no-browser", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err
