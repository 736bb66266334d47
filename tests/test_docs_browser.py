"""The built documentation site in a real browser (Debian's headless Chromium, tests/browser.py).

The site is built once for this module, into a temporary folder, from a copy
of ``docs/`` and ``examples/gallery/`` (the build writes generated pages into
its source folder; the tree must stay clean). The gallery's examples are not
executed here (``-D plot_gallery=0``): ``.ci/run`` builds the full site with
``-W`` after the tests, and running the examples twice would double the
cost. The plugin pictures are reused from ``docs/plugins/_generated`` when a
previous build left them (they are keyed by the plugin's source), so this
test costs one Sphinx build, about a minute on 2 loaded cores.

Checked: the cooktorrance page shows its parameter table (every declared
parameter, with types and flags), its images load (the render, the lobes),
its formula is MathML and its XML / Python tabs switch; the CLI reference has
every command; no page names an external URL, and the pages Chromium opens
load nothing but local files.
"""

from __future__ import annotations

import html.parser
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import browser as browser_helper

ROOT = Path(__file__).resolve().parents[1]
#: Attributes through which a page links to or loads another resource.
URL_ATTRIBUTES = ("href", "src", "srcset", "action", "formaction", "poster", "data", "background", "cite")
#: The CSS ways of loading a resource.
CSS_URL = re.compile(r"url\(\s*['\"]?([^'\")]+)|@import\s+['\"]([^'\"]+)")


def external(url: str) -> bool:
    """A URL that leaves the site: any scheme other than a local one, or a protocol-relative ``//host``."""
    url = url.strip()
    if url.startswith("//"):
        return True
    scheme = re.match(r"^([a-zA-Z][a-zA-Z0-9+.-]*):", url)
    return bool(scheme) and scheme.group(1).lower() not in ("file", "data", "javascript", "mailto", "about")


class _URLs(html.parser.HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.urls = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if value is None:
                continue
            if name in URL_ATTRIBUTES:
                candidates = [part.split()[0] for part in value.split(",") if part.strip()] if name == "srcset" \
                    else [value]
                self.urls += [(tag, name, v) for v in candidates]
            elif name == "style":
                self.urls += [(tag, "style", a or b) for a, b in CSS_URL.findall(value)]


def external_urls(page_html: str) -> list:
    """``(tag, attribute, url)`` of every external URL a page links to or loads (``xmlns`` names are not URLs)."""
    parser = _URLs()
    parser.feed(page_html)
    found = [u for u in parser.urls if external(u[2])]
    for block in re.findall(r"<style[^>]*>(.*?)</style>", page_html, re.S):
        found += [("style", "css", a or b) for a, b in CSS_URL.findall(block) if external(a or b)]
    return found


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built from a copy of the tree's docs: the folder of ``index.html``."""
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    pytest.importorskip("sphinx_gallery")
    work = tmp_path_factory.mktemp("site")
    source = work / "src"
    shutil.copytree(ROOT / "docs", source / "docs",
                    ignore=shutil.ignore_patterns("_build", "auto_examples", "*.binary"))
    shutil.copytree(ROOT / "examples" / "gallery", source / "examples" / "gallery")
    (source / "scenes").symlink_to(ROOT / "scenes")
    out = work / "html"
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                           "-D", "plot_gallery=0", str(source / "docs"), str(out)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"the docs build failed (-W):\n{done.stderr[-4000:]}"
    return out


@pytest.fixture(scope="module")
def chromium():
    browser_helper.need_browser("the docs browser test")
    with browser_helper.opened_browser(1200, 1000) as driver:
        yield driver


def test_external_url_detection_has_teeth():
    """Negative control: a CDN script, a stylesheet, a protocol-relative image, a CSS url() and a plain
    external link are all found; MathML's xmlns, local files and anchors are not."""
    page = ('<math xmlns="http://www.w3.org/1998/Math/MathML"></math><a href="#x">x</a>'
            '<img src="../_images/a.png"><script src="https://cdn.example.org/x.js"></script>'
            '<link rel="stylesheet" href="http://fonts.example.org/f.css"><img src="//img.example.org/a.png">'
            '<div style="background: url(https://x.example.org/b.png)"></div><a href="https://example.org">e</a>'
            '<style>@import "https://fonts.example.org/y.css";</style>')
    found = [u[2] for u in external_urls(page)]
    assert found == ["https://cdn.example.org/x.js", "http://fonts.example.org/f.css", "//img.example.org/a.png",
                     "https://x.example.org/b.png", "https://example.org", "https://fonts.example.org/y.css"]


def test_no_page_names_an_external_url(site):
    """Catches a theme, extension or page that fetches fonts or scripts from the network (MathJax from a
    CDN, sphinx-gallery's timing page with jQuery and DataTables) or links out of the offline site."""
    pages = sorted(site.rglob("*.html"))
    assert len(pages) > 30, "the site has fewer pages than expected"
    offending = {str(p.relative_to(site)): external_urls(p.read_text(errors="replace")) for p in pages}
    for css in site.rglob("*.css"):
        offending[str(css.relative_to(site))] = [("css", "url", a or b) for a, b in CSS_URL.findall(css.read_text())
                                                 if external(a or b)]
    assert {page: urls for page, urls in offending.items() if urls} == {}


def test_cooktorrance_page_has_its_parameter_table_images_and_formula(site, chromium):
    """Catches a dialect that stops rendering (the table comes out as a raw list or an error box, the
    substitutions as |text|), a picture that fails to load, and math that is not rendered."""
    from mitsuba_shade import _registry

    page = site / "plugins" / "cooktorrance.html"
    chromium.get(page.as_uri())
    table = chromium.execute_script("""
        const t = document.querySelector('table.pluginparameters');
        if (!t) return null;
        return {head: [...t.querySelectorAll('thead th')].map(th => th.textContent.trim()),
                rows: [...t.querySelectorAll('tbody tr')].map(tr => ({
                    names: [...tr.cells[0].querySelectorAll('code.paramname')].map(c => c.textContent.trim()),
                    types: [...tr.cells[1].querySelectorAll('code.paramtype')].map(c => c.textContent.trim()),
                    flags: [...tr.cells[3].querySelectorAll('abbr.paramflag')].map(a => a.className)}))};
    """)
    assert table is not None, "no parameter table on the cooktorrance page"
    assert table["head"] == ["Parameter", "Type", "Description", "Flags"]
    names = [n for row in table["rows"] for n in row["names"]]
    assert sorted(names) == sorted(_registry.declaration("cooktorrance").names)
    alpha = next(row for row in table["rows"] if "alpha" in row["names"])
    assert alpha["types"] == ["texture", "float"] and any("differentiable" in f for f in alpha["flags"])
    text = chromium.execute_script("return document.body.innerText;")
    assert "|spectrum|" not in text and "|exposed|" not in text, "a substitution was left unrendered"

    images = chromium.execute_script("""
        return [...document.images].map(i => ({src: i.getAttribute('src'), alt: i.alt, complete: i.complete,
                                               width: i.naturalWidth, height: i.naturalHeight}));
    """)
    alts = {i["alt"] for i in images}
    assert {"cooktorrance rendered", "cooktorrance lobes"} <= alts
    broken = [i["src"] for i in images if not (i["complete"] and i["width"] > 0 and i["height"] > 0)]
    assert broken == [], f"images that did not load: {broken}"

    assert chromium.execute_script("return document.querySelectorAll('math').length;") >= 3
    tabs = chromium.execute_script("""
        const box = document.querySelector('div.ms-tabs');
        const buttons = [...box.querySelectorAll('.ms-tab-bar button')];
        const shown = () => [...box.querySelectorAll('div.ms-tab')].map(t => getComputedStyle(t).display);
        const before = shown();
        buttons[1].click();
        return {labels: buttons.map(b => b.textContent), before: before, after: shown()};
    """)
    assert tabs["labels"] == ["XML", "Python (mi.load_dict)"]
    assert tabs["before"] == ["block", "none"] and tabs["after"] == ["none", "block"]

    loaded = chromium.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name).concat([location.href]);")
    assert [u for u in loaded if not u.startswith("file://")] == [], "the page loaded something from the network"
    screenshot = os.environ.get("MITSUBA_SHADE_DOCS_SCREENSHOT")
    if screenshot:  # to look at the page: MITSUBA_SHADE_DOCS_SCREENSHOT=/tmp/cooktorrance.png
        chromium.save_screenshot(screenshot)


def test_every_plugin_and_command_has_its_page_section(site):
    """Catches a plugin or a command left out of the generated reference (both lists are generated)."""
    from mitsuba_shade import _registry
    from mitsuba_shade.commands import COMMANDS

    index = (site / "plugins" / "index.html").read_text()
    for name in {**_registry.PLUGINS, **_registry.TEXTURES}:
        assert (site / "plugins" / f"{name}.html").is_file() and f'href="{name}.html"' in index, name
    cli = (site / "cli.html").read_text()
    for name in COMMANDS:
        assert f'id="cli-{name}"' in cli and f"usage: mitsuba-shade {name}" in cli, name
