"""The documentation's bookkeeping, without building the site (fast).

* Every ``##``/``###`` heading of the README is listed in ``docs/readme_map.md``
  with a page that exists: the README becomes a landing page and nothing it
  says may be lost on the way (a section added to the README and not mapped
  fails here).
* Every plugin the registry finds gets a generated page whose example can be
  read (the docs extension's parsing of the docstring).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))


def headings(markdown: str) -> list[tuple[int, str]]:
    """``(level, title)`` of every ``##``/``###``... heading outside fenced code blocks."""
    found, fence = [], False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence:
            m = re.match(r"^(#{2,6}) (.+?)\s*$", line)
            if m:
                found.append((len(m.group(1)), m.group(2)))
    return found


def readme_map(text: str) -> dict[tuple[int, str], str]:
    """``{(level, heading): page}`` of the table in ``docs/readme_map.md``."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"^\| (#{2,6}) \| (.+?) \| \[[^\]]*\]\(([^)]+)\) \|$", line)
        if m:
            rows[(len(m.group(1)), m.group(2).replace("\\|", "|"))] = m.group(3)
    return rows


def unmapped(readme: str, mapping: dict, docs: Path) -> list[str]:
    problems = []
    for level, title in headings(readme):
        page = mapping.get((level, title))
        if page is None:
            problems.append(f"README heading {'#' * level} {title!r} is not in docs/readme_map.md")
        elif not (docs / page).is_file():
            problems.append(f"README heading {title!r} maps to {page}, which does not exist")
    return problems


def test_every_readme_section_maps_to_an_existing_page():
    """Catches a README section that would be lost when the README becomes a landing page."""
    readme = (ROOT / "README.md").read_text()
    mapping = readme_map((DOCS / "readme_map.md").read_text())
    assert len(headings(readme)) >= 10, "the heading parser found almost nothing: the check would be vacuous"
    assert unmapped(readme, mapping, DOCS) == []


def test_the_map_check_sees_a_new_section_and_a_missing_page(tmp_path):
    """Negative controls: an added README section, a renamed one and a page that is gone are all reported;
    a heading inside a code fence (a shell comment) is not a section."""
    mapping = {(2, "Kept"): "kept.md", (2, "Gone page"): "gone.md"}
    (tmp_path / "kept.md").write_text("# Kept\n")
    readme = "# title\n## Kept\n```\n## not a heading\n```\n## New section\n## Gone page\n"
    problems = unmapped(readme, mapping, tmp_path)
    assert len(problems) == 2
    assert "New section" in problems[0] and "gone.md" in problems[1]


def test_every_registered_plugin_has_an_example_to_render():
    """Catches a plugin whose docstring lost its XML example (its page would have no picture), and a
    docs extension that stopped finding plugins (the list must be the registry's, not a fixed one)."""
    import plugin_pages

    from mitsuba_shade import _registry

    names = sorted({**_registry.PLUGINS, **_registry.TEXTURES})
    assert {"phong", "toon", "cooktorrance", "merl", "timevarying", "ward"} <= set(names)
    for name in names:
        xml = plugin_pages.xml_example(plugin_pages.plugin_docstring(name))
        assert xml is not None and xml.startswith("<bsdf") and xml.rstrip().endswith("</bsdf>"), name


def test_xml_example_takes_the_first_whole_element():
    """Negative control of the example parser: a nested ``<bsdf>`` does not end the example early,
    and the Python tab is not part of it."""
    import plugin_pages

    doc = ("Text\n\n.. tabs::\n    .. code-tab:: xml\n\n        <bsdf type=\"twosided\">\n"
           "            <bsdf type=\"phong\">\n            </bsdf>\n        </bsdf>\n\n"
           "        <bsdf type=\"other\"/>\n\n    .. code-tab:: python\n\n        'type': 'twosided',\n")
    xml = plugin_pages.xml_example(doc)
    assert xml.startswith('<bsdf type="twosided">') and xml.count("</bsdf>") == 2 and "'type'" not in xml
