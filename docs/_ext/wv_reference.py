"""Sphinx directives that generate documentation from the package itself.

``.. windrower-reference:: config`` / ``checks``
    the configuration reference (from ``config/domains.py``) and the check reference
    (from the catalogue), :mod:`windrower_verify.reference`;
``.. windrower-help:: COMMAND``
    the command's ``--help`` text as the parser prints it.
"""

from __future__ import annotations

import os

from docutils import nodes
from docutils.parsers.rst import Directive
from docutils.statemachine import StringList


class Reference(Directive):
    required_arguments = 1

    def run(self):
        from windrower_verify.reference import PAGES

        name = self.arguments[0]
        if name not in PAGES:
            raise self.error(f"windrower-reference: expected one of {', '.join(PAGES)}, got {name!r}")
        node = nodes.section()
        node.document = self.state.document
        self.state.nested_parse(StringList(PAGES[name]().splitlines(), source=f"<windrower-reference {name}>"),
                                self.content_offset, node, match_titles=True)
        return node.children


class Help(Directive):
    required_arguments = 1

    def run(self):
        from windrower_verify.reference import command_help

        try:
            text = command_help(self.arguments[0])
        except KeyError as exc:
            raise self.error(str(exc)) from None
        return [nodes.literal_block(text, text)]


def setup(app):
    os.environ.setdefault("COLUMNS", "88")
    app.add_directive("windrower-reference", Reference)
    app.add_directive("windrower-help", Help)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
