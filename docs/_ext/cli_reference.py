"""A Sphinx directive that renders the ``fivebar-smc`` command line from its real parser.

``.. cli-reference::`` (in MyST: ```` ```{cli-reference} ```` ) becomes one section per name
of :data:`fivebar_smc.toolbox.app.cli.COMMANDS`, each built from ``build_parser(command)``:
the one-line summary, the usage, the description and every option with its metavar, help,
choices and default. Nothing is copied by hand, so the page cannot drift from ``--help``.

:func:`command_nodes` is plain docutils: a test renders it without running Sphinx.
"""

from __future__ import annotations

import argparse

from docutils import nodes
from docutils.parsers.rst import Directive

from fivebar_smc.toolbox.app.cli import COMMANDS, build_parser

#: The column width the usage lines are wrapped at (argparse's own default is the terminal's).
USAGE_WIDTH = 88


def _subparser(command: str) -> tuple[argparse.ArgumentParser, str]:
    """``command``'s own parser and the one-line help its parent lists it with."""
    parser = build_parser(command)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            return action.choices[command], helps.get(command, "")
    raise LookupError(f"build_parser({command!r}) defines no subcommands")


def _formatter(parser: argparse.ArgumentParser) -> argparse.HelpFormatter:
    return parser.formatter_class(prog=parser.prog, width=USAGE_WIDTH)


def _option_term(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    """``--dt S`` or ``-h, --help`` or ``FILE`` (a positional), as ``--help`` shows it."""
    return formatter._format_action_invocation(action)


def _option_help(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    """The option's help with ``%(default)s`` and the like expanded, as ``--help`` does."""
    if not action.help or action.help == argparse.SUPPRESS:
        return ""
    return formatter._expand_help(action)


def takes_user_controller(parser: argparse.ArgumentParser) -> bool:
    """Whether the command's ``--controller`` accepts a user's ``package.module:Class``."""
    return any("--controller" in a.option_strings and ":Class" in (a.metavar or "")
               for a in parser._actions)  # fmt: skip


def command_nodes(command: str) -> list[nodes.Node]:
    """The reference of one command as docutils nodes: a section titled ``fivebar-smc
    COMMAND`` with the summary, the usage block, the description and the options.

    Parameters
    ----------
    command : str
        A name of :data:`~fivebar_smc.toolbox.app.cli.COMMANDS`.

    Returns
    -------
    list of docutils.nodes.Node
        One ``section`` (id ``cli-COMMAND``).
    """
    parser, summary = _subparser(command)
    formatter = _formatter(parser)
    section = nodes.section(ids=[f"cli-{command}"], names=[f"fivebar-smc {command}"])
    section += nodes.title(text=f"fivebar-smc {command}")
    if summary:
        section += nodes.paragraph(text=summary[0].upper() + summary[1:] + ".")
    # Wrapped at USAGE_WIDTH, not at the width of the terminal the build runs in.
    usage_formatter = _formatter(parser)
    usage_formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    usage = usage_formatter.format_help().removeprefix("usage: ").strip()
    section += nodes.literal_block(usage, usage, language="text")
    if parser.description:
        section += nodes.paragraph(text=parser.description)
    if takes_user_controller(parser):
        section += nodes.paragraph(
            text="Takes a controller of your own: --controller package.module:Class."
        )
    options = nodes.definition_list(classes=["cli-options"])
    for action in parser._actions:
        if action.help == argparse.SUPPRESS:
            continue
        item = nodes.definition_list_item()
        term = nodes.term()
        term += nodes.literal(text=_option_term(action, formatter))
        item += term
        definition = nodes.definition()
        definition += nodes.paragraph(text=_option_help(action, formatter))
        item += definition
        options += item
    section += options
    if parser.epilog:
        section += nodes.paragraph(text=parser.epilog)
    return [section]


def reference_nodes() -> list[nodes.Node]:
    """Every command's section, in the order ``fivebar-smc --help`` lists them."""
    return [node for command in COMMANDS for node in command_nodes(command)]


class CliReference(Directive):
    """``cli-reference``: the whole command line's reference at this point of the page."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        return reference_nodes()


def setup(app) -> dict:
    app.add_directive("cli-reference", CliReference)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
