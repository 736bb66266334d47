"""Debian's Chromium under Selenium, for the tests that check pages in a real browser.

``need_browser(what)`` skips a test (or, where ``CI=true``, fails it) with a
message naming the Debian packages ``chromium`` and ``chromium-driver`` (and
Selenium) when they are missing; CI installs them (``.ci/run``).
``start_browser`` starts headless Chromium with a fresh profile.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
INSTALL = "apt-get install chromium chromium-driver"


def need_browser(what: str = "this browser test") -> None:
    """Skip (or, with CI=true, fail) naming the package when Chromium or Selenium is missing."""
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    problem = None
    if missing:
        problem = f"{what} needs {', '.join(missing)}: as root run '{INSTALL}'"
    else:
        try:
            import selenium  # noqa: F401
        except ImportError:
            problem = f"{what} needs Selenium: .venv/bin/python -m pip install -e '.[test]'"
    if problem:
        if os.environ.get("CI") == "true":
            pytest.fail(problem)
        pytest.skip(problem)


def start_browser(width: int = 1200, height: int = 900):
    """Headless Debian Chromium under Selenium, with a fresh profile; returns ``(driver, profile folder)``."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 # lets the page's own file:// images be read back through a canvas (else "tainted")
                 "--allow-file-access-from-files", f"--window-size={width},{height}"):
        options.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="mitsuba-shade-chromium-")
    options.add_argument(f"--user-data-dir={profile}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options), profile


@contextlib.contextmanager
def opened_browser(width: int = 1200, height: int = 900):
    """:func:`start_browser` for the ``with`` block: the driver, quit and its profile removed on exit."""
    driver, profile = start_browser(width, height)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def wait_for(condition, what: str, timeout: float, poll: float = 0.005):
    """The first truthy value of ``condition()``, polled every ``poll`` seconds; AssertionError naming
    ``what`` after ``timeout`` seconds."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        value = condition()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for {what}")


def save_checked_screenshot(page, target) -> None:
    """Save the page's screenshot to ``target`` after checking the browser logged no SEVERE error, and
    check that a PNG was written (a failed capture writes nothing or an error page)."""
    problems = [e["message"] for e in page.get_log("browser") if e["level"] == "SEVERE"]
    assert not problems, problems
    page.save_screenshot(str(target))
    with open(target, "rb") as handle:
        assert handle.read(8) == b"\x89PNG\r\n\x1a\n"


def assert_server_stops_cleanly(server: dict, timeout: float) -> None:
    """Ctrl-C (SIGINT) stops a server started by the tests' ``server`` fixture: exit status 0, 'stopped'
    on stdout, no traceback on stderr, and its port closed afterwards."""
    import signal
    import socket
    import time

    process = server["process"]
    port = int(server["url"].rstrip("/").rsplit(":", 1)[1])
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout) == 0
    time.sleep(0.2)
    assert any("stopped" in line for line in server["stdout"])
    assert "Traceback" not in "".join(server["stderr"]), "".join(server["stderr"])
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
