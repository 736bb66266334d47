"""``mitsuba-shade lab`` in a real browser: Debian's headless Chromium under Selenium (tests/browser.py).

One server per module, started as the user would (``mitsuba-shade lab --port 0 --no-browser --size
SIZE``) and stopped with Ctrl-C (SIGINT) by the last test. The page's Bokeh models are read with
their names; sliders are driven with the keyboard on their handles, clicks land on a panel.

Without Chromium the tests skip with a message naming the packages, and fail where ``CI=true``.
Set ``MITSUBA_SHADE_LAB_SCREENSHOT=docs/images/lab.png`` to write the README's screenshot.
"""

from __future__ import annotations

import http.client
import os
import re
import signal
import statistics
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import browser as browser_helper

#: Panel side in pixels here: smaller than the default 384 so that the suite stays fast (printed with the
#: latency; ``bench/bench_lab.py`` times 384^2 on the server).
SIZE = 160
#: Seconds to wait for the page to change after an input.
PATIENCE = 30.0
PANELS = [f"{f}_{m}" for f in ("flat", "gouraud", "phong") for m in ("classic", "toon", "bsdf")]

FIND_JS = """
function model(name) {
    const found = [...Bokeh.documents[0]._all_models.values()].filter(m => m.name == name);
    return found.length ? found[found.length - 1] : null;
}
"""
LOADED_JS = FIND_JS + """
const doc = window.Bokeh && Bokeh.documents.length ? Bokeh.documents[0] : null;
const m = doc ? model('panel_phong_bsdf') : null;
return !!(m && m.data.image && m.data.image[0].length > 16);
"""
ELEMENT_JS = FIND_JS + """
const v = Bokeh.index.find_one(model(arguments[0]));
return v ? v.shadow_el.querySelector(arguments[1]) : null;
"""
#: Checksums of every panel's pixels (one number each).
CHECKSUMS_JS = FIND_JS + """
const out = {};
for (const name of arguments[0]) {
    const a = model('panel_' + name).data.image[0];
    let s = 0;
    for (let i = 0; i < a.length; i++) { s = (s * 31 + a[i]) % 1000000007; }
    out[name] = s;
}
return out;
"""
#: Timestamps in the page: the input's event and the arrival of new pixels in each of the named panels.
LATENCY_JS = FIND_JS + """
const [target, event, names] = arguments;
const lat = window.__latency = {down: null, panels: {}};
target.addEventListener(event, () => { lat.down = performance.now(); lat.panels = {}; });
for (const name of names) {
    const m = model('panel_' + name);
    m.connect(m.properties.data.change, () => { if (lat.down !== null) { lat.panels[name] = performance.now(); } });
}
"""
MODEL_JS = FIND_JS + "return model(arguments[0])[arguments[1]];"
SET_JS = FIND_JS + "model(arguments[0])[arguments[1]] = arguments[2];"
#: The shown text of the message box.
MESSAGE_JS = FIND_JS + """
const root = Bokeh.index.find_one(model('message')).shadow_el;
return [...root.children].filter(e => e.tagName != 'STYLE' && e.tagName != 'LINK').map(e => e.innerText).join('').trim();
"""
#: One row (0: top) of a panel as its red bytes, and the profile's column of a frequency.
ROW_JS = FIND_JS + """
const [panel, row, size] = arguments;
const a = model('panel_' + panel).data.image[0];
const out = [];
const r = size - 1 - row;  // image_rgba rows are bottom-up
for (let x = 0; x < size; x++) { out.push(a[r * size + x] & 255); }
return out;
"""
FRAME_JS = FIND_JS + """
const v = Bokeh.index.find_one(model(arguments[0]));
const b = v.frame.bbox, r = v.el.getBoundingClientRect();
return [v.el, {x: b.x0, y: b.y0, width: b.width, height: b.height}, {width: r.width, height: r.height}];
"""


def _read_lines(stream, lines, ready):
    for line in stream:
        lines.append(line)
        if "serving http" in line:
            ready.set()


@pytest.fixture(scope="module")
def server():
    """``{url, process, stdout, stderr}`` of a lab server on a free port, stopped at the end."""
    browser_helper.need_browser("the lab's browser test")
    pytest.importorskip("bokeh", reason="the lab needs Bokeh: pip install -e '.[view]'")
    process = subprocess.Popen([sys.executable, "-m", "mitsuba_shade.cli", "lab", "--port", "0", "--no-browser",
                                "--size", str(SIZE)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines, errors, ready = [], [], threading.Event()
    threading.Thread(target=_read_lines, args=(process.stdout, lines, ready), daemon=True).start()
    threading.Thread(target=lambda: errors.extend(process.stderr), daemon=True).start()
    try:
        if not ready.wait(120):
            raise AssertionError(f"the server did not start: {''.join(lines)} {''.join(errors)}")
        url = re.search(r"(http://\S+/)", "".join(lines)).group(1)
        yield {"url": url, "process": process, "stdout": lines, "stderr": errors}
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.fixture(scope="module")
def page(server):
    with browser_helper.opened_browser(1500, 1500) as driver:
        open_page(driver, server["url"])
        yield driver


def wait_for(condition, what: str, timeout: float = PATIENCE):
    return browser_helper.wait_for(condition, what, timeout)


def open_page(driver, url):
    driver.get(url)
    wait_for(lambda: driver.execute_script(LOADED_JS), "the page to load")


def checksums(page):
    return page.execute_script(CHECKSUMS_JS, PANELS)


def message(page):
    return page.execute_script(MESSAGE_JS)


def handle(page, name):
    found = page.execute_script(ELEMENT_JS, name, ".noUi-handle")
    assert found is not None, f"no slider handle for {name}"
    return found


def click_panel(page, panel, fx, fy):
    """Click a panel at fractions (fx, fy) of its frame from its top-left corner."""
    from selenium.webdriver.common.action_chains import ActionChains

    host, frame, rect = page.execute_script(FRAME_JS, f"panel_plot_{panel}")
    x = frame["x"] + frame["width"] * fx - rect["width"] / 2
    y = frame["y"] + frame["height"] * fy - rect["height"] / 2
    ActionChains(page).move_to_element_with_offset(host, int(x), int(y)).click().perform()


def timed_changes(page, act, target, event, expected, what):
    """Do ``act`` (k) a few times; each time exactly the ``expected`` panels change; returns the latencies
    (ms, from the input's event to the last expected panel's new pixels, timed in the page)."""
    page.execute_script(LATENCY_JS, target, event, list(expected))
    latencies = []
    for k in range(4):
        before = checksums(page)
        act(k)
        wait_for(lambda: all(checksums(page)[p] != before[p] for p in expected), f"{what}: the panels to change")
        time.sleep(0.3)  # anything else that would change has arrived
        after = checksums(page)
        assert {p for p in PANELS if after[p] != before[p]} == set(expected), what
        stamps = page.execute_script("return window.__latency;")
        latencies.append(max(stamps["panels"].values()) - stamps["down"])
    return latencies


def test_each_control_changes_its_panels_only(page, capsys):
    """kd (classic and toon), the toon bands (toon), the BSDF's exponent (bsdf) and a click that moves the
    light (all nine): each changes exactly its panels. The time from the key press or click to the last of
    them in the page is the end-to-end latency (printed, not asserted). Catches a control wired to the
    wrong panels, or a page update that pushes every panel whatever changed."""
    from selenium.webdriver.common.keys import Keys

    def keys(name, up=Keys.ARROW_RIGHT, down=Keys.ARROW_LEFT):
        h = handle(page, name)
        return h, lambda k: h.send_keys(up if k % 2 == 0 else down)

    # Page keys: five steps of kd, so that the toon panels' few grey levels change by an 8-bit level too
    h, act = keys("classic_kd", Keys.PAGE_UP, Keys.PAGE_DOWN)
    kd = timed_changes(page, act, h, "keydown", [p for p in PANELS if not p.endswith("bsdf")], "kd")
    h, act = keys("classic_bands")
    timed_changes(page, act, h, "keydown", [p for p in PANELS if p.endswith("toon")], "bands")
    h, act = keys("bsdf_exponent")
    timed_changes(page, act, h, "keydown", [p for p in PANELS if p.endswith("bsdf")], "BSDF exponent")
    host = page.execute_script(FRAME_JS, "panel_plot_phong_classic")[0]
    points = ((0.3, 0.3), (0.7, 0.35), (0.35, 0.6), (0.65, 0.7))
    light = timed_changes(page, lambda k: click_panel(page, "phong_classic", *points[k]), host, "pointerdown",
                          PANELS, "light")
    with capsys.disabled():
        print(f"\nlab, end to end in Chromium ({SIZE}^2 panels): kd slider key -> 6 panels median "
              f"{statistics.median(kd):.0f} ms (max {max(kd):.0f}); light click -> 9 panels median "
              f"{statistics.median(light):.0f} ms (max {max(light):.0f})")
    assert not message(page)


def srgb8(linear):
    """The sRGB encoding (IEC 61966-2-1) to 8 bits, written here independently of the package."""
    c = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    encoded = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.round(encoded * 255.0).astype(int)


def test_scanline_profile_equals_the_image_row(page):
    """After moving the scanline, each frequency's profile (the grey phong object: luminance = each channel)
    encodes to the very bytes of that row of the panel, and the dashed line sits on that row. Catches a
    profile of another row (counted from the bottom), panel or model."""
    from selenium.webdriver.common.keys import Keys

    row_before = page.execute_script(MODEL_JS, "scanline", "value")
    for _ in range(7):
        handle(page, "scanline").send_keys(Keys.ARROW_UP)
    wait_for(lambda: page.execute_script(FIND_JS + "return model('profile_plot').title.text")
             .startswith(f"scanline row {row_before + 7}:"), "the profile of the new row")
    row = row_before + 7
    data = page.execute_script(FIND_JS + "const d = model('profile').data; "
                               "return [Array.from(d.flat), Array.from(d.gouraud), Array.from(d.phong)];")
    for frequency, profile in zip(("flat", "gouraud", "phong"), data):
        shown = np.asarray(page.execute_script(ROW_JS, f"{frequency}_classic", row, SIZE))
        assert np.max(np.abs(srgb8(profile) - shown)) <= 1, frequency
    other = np.asarray(page.execute_script(ROW_JS, "flat_classic", row + 20, SIZE))
    assert np.max(np.abs(srgb8(data[0]) - other)) > 1  # negative control: another row does not match
    assert page.execute_script(MODEL_JS, "scanline_flat_classic", "location") == pytest.approx(SIZE - row - 0.5)


def test_bad_values_show_a_message_and_change_nothing(page):
    """Values a crafted page can send (a slider at 1e308, NaN, a menu entry that is not offered): the
    message says what is allowed, no panel changes and the widget shows the value in force again; a valid
    value afterwards clears the message. Catches a value applied before its check."""
    before = checksums(page)
    kd = page.execute_script(MODEL_JS, "classic_kd", "value")
    page.execute_script(SET_JS, "classic_kd", "value", 1e308)
    wait_for(lambda: "allowed: [0, 1]" in message(page), "the range message")
    wait_for(lambda: page.execute_script(MODEL_JS, "classic_kd", "value") == kd, "the slider put back")
    page.execute_script(SET_JS, "tessellation", "value", "../../etc/passwd")
    wait_for(lambda: "allowed: icosphere 0" in message(page), "the menu message")
    page.execute_script(SET_JS, "bsdf_lobe", "value", "__import__('os')")
    wait_for(lambda: "'lobe' is" in message(page), "the lobe message")
    time.sleep(0.3)
    assert checksums(page) == before
    page.execute_script(SET_JS, "classic_kd", "value", 0.3)
    wait_for(lambda: message(page) == "" and checksums(page)["flat_classic"] != before["flat_classic"],
             "the valid value to apply")


def test_two_tabs_are_independent(page, server):
    """A second tab has its own lab: its kd slider changes neither the first tab's slider nor its panels.
    Catches one Lab shared by every session."""
    from selenium.webdriver.common.keys import Keys

    first = page.current_window_handle
    kd_first = page.execute_script(MODEL_JS, "classic_kd", "value")
    panels_first = checksums(page)
    page.switch_to.new_window("tab")
    try:
        open_page(page, server["url"])
        before = checksums(page)
        handle(page, "classic_kd").send_keys(Keys.ARROW_RIGHT)
        wait_for(lambda: checksums(page)["flat_classic"] != before["flat_classic"], "tab 2's panels")
        assert page.execute_script(MODEL_JS, "classic_kd", "value") != kd_first
    finally:
        page.close()
        page.switch_to.window(first)
    assert page.execute_script(MODEL_JS, "classic_kd", "value") == kd_first
    assert checksums(page) == panels_first


def _get(port, host):
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        connection.putrequest("GET", "/", skip_host=True)
        connection.putheader("Host", host)
        connection.endheaders()
        response = connection.getresponse()
        return response.status, response.read().decode("utf-8", "replace")
    finally:
        connection.close()


def test_foreign_host_is_refused(server):
    """DNS rebinding: a request naming another site's Host gets 403 with a one-line reason; the page's own
    name gets 200 (the positive control). Catches a lab server started without the guard."""
    port = int(server["url"].rstrip("/").rsplit(":", 1)[1])
    status, body = _get(port, f"attacker.example:{port}")
    assert status == 403 and "not this server" in body and body.count("\n") == 1
    assert _get(port, f"127.0.0.1:{port}")[0] == 200


def test_screenshot_with_overlays_and_path_tracing(page, tmp_path):
    """With the wireframe on, a light from the upper right and the path-traced panel refining, the page
    still logs no error; its screenshot (the README's picture when MITSUBA_SHADE_LAB_SCREENSHOT names
    where) is a PNG. Catches a path-traced panel that never arrives."""
    page.execute_script(SET_JS, "overlay_wireframe", "active", True)
    click_panel(page, "phong_bsdf", 0.68, 0.3)
    page.execute_script(ELEMENT_JS, "trace", "button").click()
    wait_for(lambda: "16 spp" in (page.execute_script(FIND_JS + "return model('traced_plot').title.text") or ""),
             "the path-traced panel to refine", timeout=90)
    time.sleep(0.5)
    browser_helper.save_checked_screenshot(page, os.environ.get("MITSUBA_SHADE_LAB_SCREENSHOT") or tmp_path / "lab.png")


def test_ctrl_c_stops_cleanly(server, page):
    """Ctrl-C (SIGINT) stops the server: exit status 0, 'stopped', no traceback, the port closed."""
    browser_helper.assert_server_stops_cleanly(server, timeout=20)
