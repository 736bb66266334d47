"""The documentation's bookkeeping, without building the site (fast).

* ``docs/readme_map.md`` records where each section of the former long README
  went: every row's page exists and carries that heading (or the replacement
  the row names), so nothing the README said was lost on the way to the site.
* Every ``##``/``###`` heading of the landing README is a row of the map or one
  of the landing page's own headings listed there (a section added to the
  README and not mapped fails here).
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


def headings(markdown: str, top: int = 2) -> list[tuple[int, str]]:
    """``(level, title)`` of every heading of level ``top`` or deeper outside fenced code blocks."""
    found, fence = [], False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence:
            m = re.match(r"^(#{%d,6}) (.+?)\s*$" % top, line)
            if m:
                found.append((len(m.group(1)), m.group(2)))
    return found


def readme_map(text: str) -> dict[tuple[int, str], tuple[str, str]]:
    """``{(level, heading): (page, heading on the page)}`` of the table in ``docs/readme_map.md``;
    the page's heading is the README's unless the row's fourth column names a replacement."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"^\| (#{2,6}) \| (.+?) \| \[[^\]]*\]\(([^)]+)\) \|(?:\s*(.*?)\s*\|)?$", line)
        if m:
            title = m.group(2).replace("\\|", "|")
            rows[(len(m.group(1)), title)] = (m.group(3), (m.group(4) or "").strip() or title)
    return rows


def landing_headings(text: str) -> set[tuple[int, str]]:
    """The README's own headings, listed as ``- `## Title``` under "Headings of the landing page"."""
    part = text.split("## Headings of the landing page", 1)
    found = re.findall(r"^- `(#{2,6}) (.+?)`$", part[1], re.M) if len(part) == 2 else []
    return {(len(hashes), title) for hashes, title in found}


def lost_sections(mapping: dict, docs: Path) -> list[str]:
    """Rows of the map whose page is missing or does not carry the section's heading."""
    problems = []
    for (level, title), (page, on_page) in mapping.items():
        path = docs / page
        if not path.is_file():
            problems.append(f"README heading {title!r} maps to {page}, which does not exist")
        elif on_page not in {t for _, t in headings(path.read_text(), top=1)}:
            problems.append(f"README heading {title!r}: {page} has no heading {on_page!r}")
    return problems


def unmapped(readme: str, mapping: dict, landing: set) -> list[str]:
    """Headings of the README that are neither a row of the map nor a listed landing heading,
    and listed landing headings the README no longer has."""
    found = headings(readme)
    problems = [f"README heading {'#' * level} {title!r} is not in docs/readme_map.md"
                for level, title in found if (level, title) not in mapping and (level, title) not in landing]
    problems += [f"landing heading {'#' * level} {title!r} listed in docs/readme_map.md is not in the README"
                 for level, title in sorted(landing - set(found))]
    return problems


def test_every_former_readme_section_is_on_its_page():
    """Catches a README section lost on its way into the site: a page removed or renamed, or a
    page that no longer carries the section (its heading gone without a stated replacement)."""
    mapping = readme_map((DOCS / "readme_map.md").read_text())
    assert len(mapping) >= 20, "the map parser found almost nothing: the check would be vacuous"
    assert lost_sections(mapping, DOCS) == []


def test_every_heading_of_the_readme_is_mapped_or_the_landing_pages_own():
    """Catches a section added to the README that no page holds, and a stale landing list."""
    text = (DOCS / "readme_map.md").read_text()
    readme = (ROOT / "README.md").read_text()
    landing = landing_headings(text)
    assert len(landing) >= 5 and len(headings(readme)) >= 5, "parsers found almost nothing: vacuous check"
    assert unmapped(readme, readme_map(text), landing) == []


def test_the_map_checks_see_a_lost_section_a_new_one_and_a_missing_page(tmp_path):
    """Negative controls: a page without the section's heading, a page that is gone, an added README
    section and a listed landing heading the README lacks are all reported; a stated replacement
    heading is accepted, and a heading inside a code fence (a shell comment) is not a section."""
    table = ("| ## | Kept | [kept.md](kept.md) | |\n| ## | Gone page | [gone.md](gone.md) | |\n"
             "| ### | Lost | [kept.md](kept.md) | |\n| ## | Old name | [kept.md](kept.md) | New name |\n"
             "\n## Headings of the landing page\n\n- `## Landing`\n- `## Stale`\n")
    mapping, landing = readme_map(table), landing_headings(table)
    assert mapping[(2, "Old name")] == ("kept.md", "New name") and landing == {(2, "Landing"), (2, "Stale")}
    (tmp_path / "kept.md").write_text("# Kept\n```\n## Lost\n```\n## New name\n")
    lost = lost_sections(mapping, tmp_path)
    assert len(lost) == 2 and "gone.md" in lost[0] and "'Lost'" in lost[1]
    readme = "# title\n## Kept\n```\n## not a heading\n```\n## Landing\n## New section\n"
    problems = unmapped(readme, mapping, landing)
    assert len(problems) == 2 and "New section" in problems[0] and "Stale" in problems[1]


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
