"""``mitsuba-shade view`` in a real browser: Debian's headless Chromium under Selenium (tests/browser.py).

One server per module, started as the user would (``mitsuba-shade view ... --port 0 --no-browser
--data DIR``) and stopped with Ctrl-C (SIGINT) by the last test. The page's Bokeh models are read with
``Bokeh.documents[0].get_model_by_name`` and its widgets found through their views' shadow DOM; the
widgets are driven with the keyboard as a user would (arrow keys on a slider's handle, typing into a
text field, choosing in a menu).

Without Chromium the tests skip with a message naming the packages, and fail where ``CI=true``.
Set ``MITSUBA_SHADE_VIEW_SCREENSHOT=docs/images/view.png`` to write the README's screenshot.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time

import mitsuba as mi
import pytest

import browser as browser_helper
from mitsuba_shade.view import data

SPECS = ("phong:exponent=30", "roughplastic:alpha=0.25")
#: Seconds to wait for a view to change after an input.
PATIENCE = 20.0

#: The named model that is on the page: BokehJS may keep the models of replaced controls (the edited BSDF's
#: controls are rebuilt when another BSDF is chosen), so a name can match an old model without a view.
FIND_JS = """
function model(name) {
    const found = [...Bokeh.documents[0]._all_models.values()].filter(m => m.name == name);
    const shown = found.filter(m => Bokeh.index.find_one(m));
    return shown.length ? shown[shown.length - 1] : (found.length ? found[found.length - 1] : null);
}
function on_page(name) {
    return [...Bokeh.documents[0]._all_models.values()].some(m => m.name == name && Bokeh.index.find_one(m));
}
"""
LOADED_JS = FIND_JS + """
const doc = window.Bokeh && Bokeh.documents.length ? Bokeh.documents[0] : null;
const m = doc ? model('polar_0') : null;
return !!(m && m.data.y && m.data.y.length && model('metric').text.length);
"""
#: The DOM element (inside the widget's shadow root) of a named model's view: arguments (name, selector).
ELEMENT_JS = FIND_JS + """
const m = model(arguments[0]);
const v = Bokeh.index.find_one(m);
return v ? v.shadow_el.querySelector(arguments[1]) : null;
"""
#: A checksum of a named source's column (a curve's y, or the sphere's pixels).
CHECKSUM_JS = FIND_JS + """
const m = model(arguments[0]);
let a = m.data[arguments[1]];
if (arguments[1] == 'image') { a = a[0]; }
let s = 0;
for (let i = 0; i < a.length; i++) { s = (s * 31 + Number(a[i]) * 1e6) % 1e12; }
return [a.length, s];
"""
#: Timestamps in the page (performance.now()): an input's event (a slider handle's keydown, a menu's change),
#: and the arrival of new data in the slot's curve and sphere sources: the end-to-end latency without
#: WebDriver's own round trips. Arguments: (element, event name, slot).
LATENCY_JS = FIND_JS + """
const [handle, event, slot] = arguments;
const lat = window.__latency = {down: null, polar: null, sphere: null};
handle.addEventListener(event, () => { lat.down = performance.now(); lat.polar = lat.sphere = null; });
for (const name of ['polar', 'sphere']) {
    const m = model(name + '_' + slot);
    m.connect(m.properties.data.change, () => { if (lat.down !== null) { lat[name] = performance.now(); } });
}
"""
#: A plot's host element, its frame's box (relative to the host) and the host's size.
FRAME_JS = FIND_JS + """
const v = Bokeh.index.find_one(model(arguments[0]));
const b = v.frame.bbox, r = v.el.getBoundingClientRect();
return [v.el, {x: b.x0, y: b.y0, width: b.width, height: b.height}, {width: r.width, height: r.height}];
"""
MODEL_JS = FIND_JS + "return model(arguments[0])[arguments[1]];"
#: The text a named Div shows (its rendered DOM, not the model).
SHOWN_TEXT_JS = FIND_JS + """
const m = model(arguments[0]);
const root = Bokeh.index.find_one(m).shadow_el;
return [...root.children].filter(e => e.tagName != 'STYLE' && e.tagName != 'LINK').map(e => e.innerText).join('').trim();
"""


def _read_line(stream, lines: list, event: threading.Event):
    for line in stream:
        lines.append(line)
        if "serving http" in line:
            event.set()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """``(url, process, stdout lines, data folder)`` of a viewer server on a free port, stopped at the end."""
    browser_helper.need_browser("the viewer's browser test")
    from test_view_data import need_bokeh

    need_bokeh()
    folder = tmp_path_factory.mktemp("view-data")
    (folder / "inside.bsdf").write_bytes(b"not a measured BSDF")
    process = subprocess.Popen([sys.executable, "-m", "mitsuba_shade.cli", "view", *SPECS, "--port", "0",
                                "--no-browser", "--data", str(folder)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines, ready = [], threading.Event()
    threading.Thread(target=_read_line, args=(process.stdout, lines, ready), daemon=True).start()
    errors = []
    threading.Thread(target=lambda: errors.extend(process.stderr), daemon=True).start()
    try:
        if not ready.wait(90):
            raise AssertionError(f"the server did not start: {''.join(lines)} {''.join(errors)}")
        url = re.search(r"(http://\S+/)", "".join(lines)).group(1)
        yield {"url": url, "process": process, "stdout": lines, "stderr": errors, "data": folder}
    finally:
        if process.poll() is None:  # a test failed before the stop test: stop it the same way
            process.send_signal(signal.SIGINT)
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.fixture(scope="module")
def driver(server):
    with browser_helper.opened_browser(1500, 1000) as driver:
        yield driver


def wait_for(condition, what: str, timeout: float = PATIENCE):
    return browser_helper.wait_for(condition, what, timeout, poll=0.002)


def open_page(driver, url):
    driver.get(url)
    wait_for(lambda: driver.execute_script(LOADED_JS), "the page to load")


def element(driver, name, selector):
    found = driver.execute_script(ELEMENT_JS, name, selector)
    assert found is not None, f"no {selector} in the view of {name}"
    return found


def type_into(driver, name, text):
    from selenium.webdriver.common.keys import Keys

    field = element(driver, name, "input")
    # Erase and type in one go, as a user would: clear() would first send an empty value of its own.
    old = field.get_attribute("value") or ""
    field.send_keys(Keys.END + Keys.BACK_SPACE * len(old) + text + Keys.ENTER)


def message(driver):
    return driver.execute_script(SHOWN_TEXT_JS, "message")


@pytest.fixture(scope="module")
def page(driver, server):
    open_page(driver, server["url"])
    return driver


def _non_loopback_address():
    """An IPv4 address of this machine other than 127.x, or None. The host name often resolves to 127.0.1.1
    (Debian's /etc/hosts), so also ask which address a datagram towards the network would leave from
    (connect() on UDP sends nothing)."""
    candidates = []
    try:
        candidates.append(socket.gethostbyname(socket.gethostname()))
    except OSError:
        pass
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("10.255.255.255", 9))
            candidates.append(probe.getsockname()[0])
        except OSError:  # no route at all: only the loopback
            pass
    return next((a for a in candidates if not a.startswith("127.") and a != "0.0.0.0"), None)


def test_server_says_where_it_listens(server):
    """It binds 127.0.0.1 by default and says so; another address of this machine is not served.
    Catches a server bound to every interface (0.0.0.0) by default."""
    line = "".join(server["stdout"])
    assert "bound to 127.0.0.1 only" in line and server["url"].startswith("http://127.0.0.1:")
    port = int(server["url"].rstrip("/").rsplit(":", 1)[1])
    other = _non_loopback_address()
    if other:
        with pytest.raises(OSError):
            socket.create_connection((other, port), timeout=2).close()
    socket.create_connection(("127.0.0.1", port), timeout=2).close()  # the positive control


def test_page_loads_without_console_errors_or_outside_resources(page, server):
    """No console error or warning; every script and style sheet comes from the server itself (nothing
    from the network). Catches BokehJS loaded from a CDN, and a JavaScript error in the page's models."""
    problems = [e["message"] for e in page.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    assert not problems
    urls = page.execute_script("return [...document.querySelectorAll('script[src], link[href]')]"
                               ".map(e => e.src || e.href)")
    assert urls and all(u.startswith(server["url"]) for u in urls), urls


def test_slider_changes_curve_and_sphere(page, capsys):
    """Arrow keys on the exponent slider's handle change the curve's data and the sphere's image; the time
    from the key press to both arriving in the page is the end-to-end latency (printed, not asserted).
    Catches a slider whose callback updates one view only, or none."""
    from selenium.webdriver.common.keys import Keys

    handle = element(page, "param_exponent_slider", ".noUi-handle")
    page.execute_script(LATENCY_JS, handle, "keydown", 0)
    latencies = []
    for k in range(6):
        before = (page.execute_script(CHECKSUM_JS, "polar_0", "y"), page.execute_script(CHECKSUM_JS, "sphere_0",
                                                                                           "image"))
        handle.send_keys(Keys.ARROW_RIGHT if k % 2 == 0 else Keys.ARROW_LEFT)
        wait_for(lambda: page.execute_script(CHECKSUM_JS, "polar_0", "y") != before[0]
                 and page.execute_script(CHECKSUM_JS, "sphere_0", "image") != before[1],
                 "the curve and the sphere to change")
        stamps = page.execute_script("return window.__latency;")
        latencies.append(max(stamps["polar"], stamps["sphere"]) - stamps["down"])
        time.sleep(0.25)  # past the slow views' update: each move measured on its own
    with capsys.disabled():
        print(f"\nview, end to end in Chromium (slider key -> new curve and 256^2 sphere in the page): "
              f"median {statistics.median(latencies):.0f} ms, max {max(latencies):.0f} ms "
              f"over {len(latencies)} moves")
    assert not message(page)


def click_sphere(page, dx, dy):
    """Click the reference's sphere plot at (dx, dy) frame widths from its centre (dy < 0: up)."""
    from selenium.webdriver.common.action_chains import ActionChains

    host, frame, rect = page.execute_script(FRAME_JS, "sphere_plot_0")
    # from the host element's centre to the frame's centre, then the fraction of the frame
    x = frame["x"] + frame["width"] * (0.5 + dx) - rect["width"] / 2
    y = frame["y"] + frame["height"] * (0.5 + dy) - rect["height"] / 2
    ActionChains(page).move_to_element_with_offset(host, int(x), int(y)).click().perform()


def test_change_of_bsdf_type(page, capsys):
    """Choosing another type for BSDF A (cooktorrance, then back to roughplastic) replaces its curve and
    sphere; the time from the menu's change to both (timed in the page) is printed, not asserted.
    Catches a type menu whose callback leaves the old BSDF in place."""
    from selenium.webdriver.support.ui import Select

    menu = element(page, "type_1", "select")
    page.execute_script(LATENCY_JS, menu, "change", 1)
    times = []
    for bsdf_type in ("cooktorrance", "roughplastic"):
        before = (page.execute_script(CHECKSUM_JS, "polar_1", "y"), page.execute_script(CHECKSUM_JS, "sphere_1",
                                                                                           "image"))
        Select(menu).select_by_visible_text(bsdf_type)
        wait_for(lambda: page.execute_script(CHECKSUM_JS, "polar_1", "y") != before[0]
                 and page.execute_script(CHECKSUM_JS, "sphere_1", "image") != before[1], "the new BSDF")
        stamps = page.execute_script("return window.__latency;")
        times.append(max(stamps["polar"], stamps["sphere"]) - stamps["down"])
        assert page.execute_script(MODEL_JS, "edit", "value") == "1"
        time.sleep(0.3)  # past the slow views
    with capsys.disabled():
        print(f"\nview, end to end in Chromium (BSDF type menu -> new curve and sphere, timed in the page): median "
              f"{statistics.median(times):.0f} ms, max {max(times):.0f} ms over {len(times)} changes "
              "(the first of each type compiles its kernels)")
    Select(element(page, "edit", "select")).select_by_index(0)  # back to editing the reference
    wait_for(lambda: page.execute_script(FIND_JS + "return on_page('param_exponent_text')"),
             "the reference's controls")
    assert not message(page)


def test_click_on_the_sphere_moves_its_light(page):
    """A click near the right rim of the reference's sphere puts its light on the right (azimuth ~0, low
    elevation) and changes the image; a click at the top puts it above (azimuth ~90). Catches the click's
    coordinates mapped with y flipped or not at all."""
    for dx, dy, azimuth in ((0.40, 0.0, 0.0), (0.0, -0.40, 90.0)):
        before = page.execute_script(CHECKSUM_JS, "sphere_0", "image")
        click_sphere(page, dx, dy)
        wait_for(lambda: page.execute_script(CHECKSUM_JS, "sphere_0", "image") != before, "the sphere to change")
        shown = page.execute_script(MODEL_JS, "light_azimuth", "value")
        assert min(abs(shown - azimuth), 360 - abs(shown - azimuth)) <= 15, (dx, dy, shown)
        assert page.execute_script(MODEL_JS, "light_elevation", "value") < 45


def edited_bsdf(page, index):
    """The page's BSDF in slot ``index``, loaded here from the XML the page shows for it (9 digits)."""
    from selenium.webdriver.support.ui import Select

    Select(element(page, "edit", "select")).select_by_index(index)
    wait_for(lambda: page.execute_script(MODEL_JS, "xml", "tags") == [index], "the edited BSDF's snippet")
    xml = page.execute_script(MODEL_JS, "xml", "text")
    return mi.load_string(xml.replace("<bsdf ", '<bsdf version="3.0.0" ', 1))


def test_metric_shown_equals_python(page):
    """The relative L2 the page shows for BSDF A equals the one computed here, in Python, for the BSDFs and
    angle the page holds. Catches a metric of stale BSDFs (after a slider move) or of the wrong pair."""
    other = edited_bsdf(page, 1)
    reference = edited_bsdf(page, 0)
    theta = float(page.execute_script(MODEL_JS, "theta_i", "value"))
    expected = data.metric(other, reference, theta)

    def shown():
        text = page.execute_script(SHOWN_TEXT_JS, "metric")
        match = re.search(r"BSDF A vs reference\s*([0-9.e+-]+)", text)
        return match and float(match.group(1))

    value = wait_for(lambda: (v := shown()) and abs(v - expected) <= 1e-5 * expected and v,
                     f"the metric {expected:.6g} (shown: {shown()})")
    assert value == pytest.approx(expected, rel=1e-5)


def test_nan_and_out_of_range_show_the_message(page):
    """NaN and an out-of-range exponent typed into the page: the message says what is allowed, the curve
    keeps its data, and the server still answers (a valid value clears the message and updates)."""
    before = page.execute_script(CHECKSUM_JS, "polar_0", "y")
    type_into(page, "param_exponent_text", "nan")
    wait_for(lambda: "allowed: a finite number" in message(page), "the NaN message")
    type_into(page, "param_exponent_text", "1e9")
    wait_for(lambda: "allowed: finite values in (0, 1e+06]" in message(page), "the range message")
    assert page.execute_script(CHECKSUM_JS, "polar_0", "y") == before
    type_into(page, "param_exponent_text", "45")
    wait_for(lambda: message(page) == "" and page.execute_script(CHECKSUM_JS, "polar_0", "y") != before,
             "the valid value to apply")


def test_two_tabs_are_independent(page, server):
    """A second tab gets its own state: moving its theta_i slider changes neither the first tab's slider
    nor its curve, and the first tab keeps working. Catches one Viewer shared by every session."""
    from selenium.webdriver.common.keys import Keys

    first = page.current_window_handle
    theta_first = page.execute_script(MODEL_JS, "theta_i", "value")
    curve_first = page.execute_script(CHECKSUM_JS, "polar_0", "y")
    page.switch_to.new_window("tab")
    try:
        open_page(page, server["url"])
        before = page.execute_script(CHECKSUM_JS, "polar_0", "y")
        element(page, "theta_i", ".noUi-handle").send_keys(Keys.ARROW_RIGHT)
        wait_for(lambda: page.execute_script(CHECKSUM_JS, "polar_0", "y") != before, "tab 2's curve")
        theta_second = page.execute_script(MODEL_JS, "theta_i", "value")
        assert theta_second != theta_first
    finally:
        page.close()
        page.switch_to.window(first)
    assert page.execute_script(MODEL_JS, "theta_i", "value") == theta_first
    assert page.execute_script(CHECKSUM_JS, "polar_0", "y") == curve_first
    element(page, "param_exponent_slider", ".noUi-handle").send_keys(Keys.ARROW_RIGHT)
    wait_for(lambda: page.execute_script(CHECKSUM_JS, "polar_0", "y") != curve_first, "tab 1 still working")


def test_file_outside_data_is_refused(page, server):
    """A measured BSDF in slot B: a file outside --data is refused on the page; one inside reaches Mitsuba
    (which says the file is not a measured BSDF): the refusal is the file rule, not a load failure."""
    from selenium.webdriver.support.ui import Select

    Select(element(page, "type_2", "select")).select_by_visible_text("measured")
    wait_for(lambda: page.execute_script(FIND_JS + "return on_page('param_filename_text')"),
             "the filename field")
    type_into(page, "param_filename_text", "/etc/hostname")
    wait_for(lambda: "refused to read '/etc/hostname'" in message(page), "the refusal")
    type_into(page, "param_filename_text", str(server["data"] / "inside.bsdf"))
    wait_for(lambda: message(page) and "refused" not in message(page), "Mitsuba's own message")
    assert "measured" in message(page).lower() or "bsdf" in message(page).lower()


#: Per legend: its entries' labels, whether it sits below its plot (outside the frame), and the XML snippet's
#: <pre>: its content width, its visible width, and the right edges of the snippet and of the controls column.
LAYOUT_JS = FIND_JS + """
const labels = (name) => model(name).items.map(i => i.label.value ?? i.label);
const xml = Bokeh.index.find_one(model('xml'));
const pre = xml.shadow_el.querySelector('pre');
const root = Bokeh.index.find_one(model('root'));
const controls = root.child_views[0].el.getBoundingClientRect();
return {polar: labels('polar_plot_legend'), albedo: labels('albedo_plot_legend'),
        albedo_below: model('albedo_plot').below.includes(model('albedo_plot_legend')),
        pre_scroll: pre.scrollWidth, pre_client: pre.clientWidth,
        xml_right: Math.max(xml.el.getBoundingClientRect().right, pre.getBoundingClientRect().right),
        controls_right: controls.right};
"""


def test_legends_list_loaded_slots_and_the_xml_fits(page):
    """The bugs: legends listed greyed-out entries for empty slots; the albedo legend sat on the reference
    curve (top left, where every albedo starts near its maximum); the exported XML's long lines ran past the
    controls column, clipped. Now: one entry per loaded slot, the albedo legend below its plot, and the
    snippet's <pre> as wide as its content (no hidden overflow) inside the column, also for a long line."""
    layout = wait_for(lambda: (lambda r: r if r["polar"] else None)(page.execute_script(LAYOUT_JS)), "legends")
    loaded = [i for i in range(4) if page.execute_script(MODEL_JS, f"sphere_plot_{i}", "visible")]
    expected = ["reference" if i == 0 else f"BSDF {chr(ord('A') + i - 1)}" for i in loaded]
    assert layout["polar"] == layout["albedo"] == expected and len(expected) < 4  # an empty slot exists
    assert layout["albedo_below"]
    # the longest lines a snippet has: a measured BSDF's file path (set in the page, as the server would)
    snippet = page.execute_script(MODEL_JS, "xml", "text")
    long_line = '<bsdf type="measured">\n    <string name="filename" value="/data/merl/' + "x" * 40 + '.binary"/>\n</bsdf>'
    page.execute_script(FIND_JS + "model('xml').text = arguments[0];", long_line)
    time.sleep(0.3)
    layout = page.execute_script(LAYOUT_JS)
    page.execute_script(FIND_JS + "model('xml').text = arguments[0];", snippet)
    assert layout["pre_scroll"] <= layout["pre_client"] + 1, layout
    assert layout["xml_right"] <= layout["controls_right"] + 1, layout


def test_environment_choice_relights_the_sphere(page):
    """The environment menu beside the light: choosing none changes the reference sphere's picture (the
    studio's light leaves it), choosing studio again brings the same picture back."""
    from selenium.webdriver.support.ui import Select

    def picture():  # a checksum of the picture BokehJS holds (the array itself is 256x256 pixels)
        return page.execute_script(FIND_JS + """
const d = model('sphere_0').data, a = (d instanceof Map ? d.get('image') : d.image)[0];
const v = a.array ?? a;
let s = 0;
for (let k = 0; k < v.length; k += 3) { s = (s * 31 + v[k]) >>> 0; }
return s;""")

    assert page.execute_script(MODEL_JS, "environment", "value") == "studio"
    studio = picture()
    Select(element(page, "environment", "select")).select_by_visible_text("none")
    wait_for(lambda: picture() != studio, "the sphere without the environment")
    Select(element(page, "environment", "select")).select_by_visible_text("studio")
    wait_for(lambda: picture() == studio, "the studio-lit sphere again")


def test_screenshot_and_no_errors_after_use(page, server, tmp_path):
    """After all of the above (and with the path-traced sphere refining in the page) the console is still
    free of errors; the screenshot of the page (the README's picture when MITSUBA_SHADE_VIEW_SCREENSHOT
    names where) is a real PNG of the page."""
    from selenium.webdriver.support.ui import Select

    Select(element(page, "type_2", "select")).select_by_visible_text("(none)")
    wait_for(lambda: not page.execute_script(FIND_JS + "return on_page('param_filename_text')")
             or page.execute_script(MODEL_JS, "edit", "value") == "0", "slot B removed")
    click_sphere(page, 0.22, -0.25)  # a light from the upper right, in front, for the picture
    element(page, "trace", "button").click()  # the path-traced sphere beside the rasterized ones
    wait_for(lambda: "16 spp" in (page.execute_script(FIND_JS + "return model('traced_plot').title.text") or ""),
             "the path-traced sphere to refine")
    page.set_window_size(1560, 1240)
    time.sleep(0.5)
    browser_helper.save_checked_screenshot(page, os.environ.get("MITSUBA_SHADE_VIEW_SCREENSHOT") or tmp_path / "view.png")


def test_stop_cleanly(server, driver):
    """Ctrl-C (SIGINT) stops the server: exit status 0, 'stopped', no traceback, the port closed."""
    browser_helper.assert_server_stops_cleanly(server, timeout=15)
