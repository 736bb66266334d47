"""``.. cli-reference::``: the command line reference, built from the argparse parsers themselves.

The directive calls :func:`mitsuba_shade.commands.build_parser` and writes,
for the top-level parser and each subcommand, a section with the command's
one-line help and its complete ``--help`` text (at a fixed width of
:data:`WIDTH` columns). Nothing is copied by hand, so the page cannot drift
from the commands.
"""

from __future__ import annotations

import argparse
import os

from docutils import nodes
from docutils.parsers.rst import Directive

#: Help text width: argparse reads it from $COLUMNS.
WIDTH = 86


def _subcommands(parser):
    for action in parser._actions:  # argparse keeps its subparsers only here
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help for choice in action._choices_actions}
            return [(name, sub, helps.get(name, "")) for name, sub in action.choices.items()]
    return []


def _help(parser) -> str:
    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)
    try:
        return parser.format_help()
    finally:
        if saved is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = saved


class CLIReference(Directive):
    has_content = False

    def run(self):
        from mitsuba_shade.commands import build_parser

        parser = build_parser()
        commands = _subcommands(parser)
        summary = nodes.bullet_list()
        for name, _, help_line in commands:
            ref = nodes.reference("", "", internal=True, refid=f"cli-{name}")
            ref += nodes.literal(text=f"{parser.prog} {name}")
            item = nodes.paragraph()
            item += ref
            item += nodes.Text(f": {help_line}")
            summary += nodes.list_item("", item)
        result = [summary, nodes.literal_block(text=_help(parser), language="text")]
        for name, sub, help_line in commands:
            section = nodes.section(ids=[f"cli-{name}"], names=[f"cli-{name}"])
            section += nodes.title(text=f"{parser.prog} {name}")
            section += nodes.paragraph(text=help_line[:1].upper() + help_line[1:] + ".")
            section += nodes.literal_block(text=_help(sub), language="text")
            self.state.document.note_implicit_target(section)
            result.append(section)
        return result


def setup(app):
    app.add_directive("cli-reference", CLIReference)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
