"""The CLI reference page is the parser's: every command and every option, as --help has it."""

from __future__ import annotations

import pytest

pytest.importorskip(
    "sphinx", reason='the site\'s tests need the docs extra: pip install -e ".[docs]"'
)

import argparse

from docutils import nodes
from site_extensions import DOCS, load

from fivebar_smc.toolbox.app.cli import COMMANDS, build_parser

cli_reference = load("cli_reference")


def _subparser(command: str) -> argparse.ArgumentParser:
    parser = build_parser(command)
    [sub] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices[command]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_of_every_command_is_rendered_with_its_help(command):
    [section] = cli_reference.command_nodes(command)
    assert section["ids"] == [f"cli-{command}"]
    assert section[0].astext() == f"fivebar-smc {command}"
    terms = [t.astext() for t in section.findall(nodes.term)]
    text = section.astext()
    parser = _subparser(command)
    for action in parser._actions:
        for option in action.option_strings:
            assert any(option in t.replace(",", " ").split() for t in terms), option
        if action.help and action.help != argparse.SUPPRESS:
            # The help as --help prints it: %(default)s and the like expanded.
            first_words = " ".join(parser._get_formatter()._expand_help(action).split()[:6])
            assert first_words in " ".join(text.split()), (command, action.dest)
    usage = parser.format_usage()
    assert f"fivebar-smc {command}" in usage and "fivebar-smc " + command in text


def test_the_commands_that_take_a_user_controller_say_so():
    says = [c for c in COMMANDS if "Takes a controller of your own"
            in cli_reference.command_nodes(c)[0].astext()]  # fmt: skip
    # docs/controllers.md's list: every command with --controller takes a user's class.
    assert says == ["simulate", "sweep", "tune", "export"]


def test_the_usage_does_not_depend_on_the_terminal(monkeypatch):
    monkeypatch.setenv("COLUMNS", "40")
    narrow = cli_reference.command_nodes("simulate")[0].astext()
    monkeypatch.setenv("COLUMNS", "300")
    assert cli_reference.command_nodes("simulate")[0].astext() == narrow


def test_the_page_renders_every_command_in_the_help_order():
    titles = [s[0].astext() for s in cli_reference.reference_nodes()]
    assert titles == [f"fivebar-smc {c}" for c in COMMANDS]
    assert "```{cli-reference}" in (DOCS / "cli.md").read_text()
