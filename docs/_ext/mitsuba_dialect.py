"""Mitsuba's documentation dialect, as the plugin docstrings use it, rendered offline.

Mitsuba's own site renders its plugins' docstrings with a private set of
directives and substitutions; this extension implements the subset our
``plugins/*.py`` docstrings use:

* ``.. pluginparameters::``: a list-table whose rows are
  ``name(s) | type | description [| flags]``, rendered as a four-column table
  (class ``pluginparameters``) with the parameter names in code;
* the substitutions ``|spectrum|``, ``|texture|``, ``|float|``, ``|int|``,
  ``|bool|``, ``|string|``, ... (a parameter's type) and ``|exposed|``,
  ``|differentiable|``, ``|discontinuous|`` (its flags: reachable through
  ``mi.traverse``, differentiable, discontinuous) with a tooltip, as
  Mitsuba's site shows them;
* ``.. tabs::`` with ``.. code-tab:: xml`` / ``.. code-tab:: python``: the XML
  and ``mi.load_dict`` forms of the example, as tabs (a small local script
  switches them; without scripts both are shown, each with its label);
* the role ``:monosp:`` (monospace text);
* math as MathML (docutils' LaTeX to MathML converter, rendered natively by
  the browser): Sphinx's default, MathJax, is fetched from a CDN, and this
  site loads nothing from the network. ``\\texttt`` becomes ``\\mathtt``.
"""

from __future__ import annotations

from docutils import nodes
from docutils.parsers.rst import Directive, directives
from docutils.utils.math import latex2mathml
from docutils.utils.math import MathError

#: The parameter types of Mitsuba's docs (``|name|``), and the flags with their tooltips.
TYPES = ("spectrum", "texture", "float", "int", "bool", "string", "rgb", "transform", "point", "vector",
         "tensor", "volume")
FLAGS = {
    "exposed": ("P", "exposed: reachable through mi.traverse() and writable"),
    "differentiable": ("\u2202", "differentiable: gradients flow through it"),
    "discontinuous": ("D", "discontinuous: changing it moves discontinuities (visibility)"),
}

PROLOG = "\n".join([f".. |{t}| replace:: :paramtype:`{t}`" for t in TYPES]
                   + [f".. |{f}| replace:: :paramflag:`{f}`" for f in FLAGS]) + "\n"


def paramtype_role(name, rawtext, text, lineno, inliner, options=None, content=None):
    return [nodes.literal(rawtext, text, classes=["paramtype"])], []


def paramflag_role(name, rawtext, text, lineno, inliner, options=None, content=None):
    if text not in FLAGS:
        msg = inliner.reporter.error(f"unknown parameter flag '{text}'; known: {', '.join(FLAGS)}", line=lineno)
        return [inliner.problematic(rawtext, rawtext, msg)], [msg]
    symbol, explanation = FLAGS[text]
    return [nodes.abbreviation(rawtext, symbol, explanation=explanation, classes=["paramflag", text])], []


def monosp_role(name, rawtext, text, lineno, inliner, options=None, content=None):
    return [nodes.literal(rawtext, text)], []


class PluginParameters(Directive):
    """The parameter table of a plugin: rows ``* - names`` ``- type`` ``- description`` ``[- flags]``."""

    has_content = True
    HEADER = ("Parameter", "Type", "Description", "Flags")

    def run(self):
        holder = nodes.Element()
        self.state.nested_parse(self.content, self.content_offset, holder)
        rows = holder.children[0] if len(holder.children) == 1 else None
        if not isinstance(rows, nodes.bullet_list):
            return [self.state_machine.reporter.error(
                "pluginparameters: expected one list of rows (' * - name', '   - type', ...)", line=self.lineno)]
        body_rows = []
        for item in rows.children:
            cells = item.children[0] if len(item.children) == 1 else None
            if not isinstance(cells, nodes.bullet_list) or not 3 <= len(cells.children) <= 4:
                return [self.state_machine.reporter.error(
                    "pluginparameters: each row needs 3 or 4 cells (names, type, description[, flags])",
                    line=self.lineno)]
            entries = [list(cell.children) for cell in cells.children]
            names = entries[0][0].astext() if entries[0] else ""
            name_cell = nodes.paragraph()
            for i, n in enumerate(x.strip() for x in names.split(",")):
                if i:
                    name_cell += nodes.Text(", ")
                name_cell += nodes.literal(n, n, classes=["paramname"])
            entries[0] = [name_cell]
            entries += [[]] * (4 - len(entries))
            body_rows.append(entries)
        return [self._table(body_rows)]

    def _table(self, body_rows):
        table = nodes.table(classes=["pluginparameters"])
        group = nodes.tgroup(cols=4)
        table += group
        for width in (18, 16, 56, 10):
            group += nodes.colspec(colwidth=width)
        head = nodes.thead()
        group += head
        head += self._row([[nodes.paragraph(text=t)] for t in self.HEADER])
        body = nodes.tbody()
        group += body
        for entries in body_rows:
            body += self._row(entries)
        return table

    @staticmethod
    def _row(entries):
        row = nodes.row()
        for content in entries:
            entry = nodes.entry()
            entry.extend(content)
            row += entry
        return row


class Tabs(Directive):
    """A set of tabs; each child ``code-tab`` is one."""

    has_content = True

    def run(self):
        box = nodes.container(classes=["ms-tabs"])
        self.state.nested_parse(self.content, self.content_offset, box)
        return [box]


class CodeTab(Directive):
    """One tab of ``tabs``: a code block in the named language (xml, python)."""

    has_content = True
    required_arguments = 1
    LABELS = {"xml": "XML", "python": "Python (mi.load_dict)", "py": "Python (mi.load_dict)"}

    def run(self):
        language = self.arguments[0].lower()
        code = "\n".join(self.content)
        tab = nodes.container(classes=["ms-tab"])
        tab += nodes.paragraph(text=self.LABELS.get(language, language), classes=["ms-tab-label"])
        block = nodes.literal_block(code, code, language=language)
        tab += block
        return [tab]


# --- math as MathML ------------------------------------------------------------

def _mathml(self, node, block: bool) -> str:
    tex = node.astext().replace("\\texttt{", "\\mathtt{")
    try:
        return latex2mathml.tex2mathml(tex, as_block=block)
    except MathError as exc:
        logger = __import__("sphinx.util", fromlist=["logging"]).logging.getLogger(__name__)
        logger.warning(f"math not rendered ({exc}): {tex}", location=node)
        return f'<code class="math">{self.encode(tex)}</code>'


def visit_math_inline(self, node):
    self.body.append(_mathml(self, node, block=False))
    raise nodes.SkipNode


def visit_math_block(self, node):
    self.body.append('<div class="math-block">' + _mathml(self, node, block=True) + "</div>")
    raise nodes.SkipNode


def _add_prolog(app, config):
    config.rst_prolog = (config.rst_prolog or "") + "\n" + PROLOG


def setup(app):
    app.add_role("paramtype", paramtype_role)
    app.add_role("paramflag", paramflag_role)
    app.add_role("monosp", monosp_role)
    app.add_directive("pluginparameters", PluginParameters)
    app.add_directive("tabs", Tabs)
    app.add_directive("code-tab", CodeTab)
    app.add_html_math_renderer("mathml", (visit_math_inline, None), (visit_math_block, None))
    app.connect("config-inited", _add_prolog)
    app.add_css_file("mitsuba_dialect.css")
    app.add_js_file("mitsuba_dialect.js")
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
